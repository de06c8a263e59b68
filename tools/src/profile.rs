//! `arlight profile`: frame-time profiling of a scripted AR session (the virtual phone scanning the
//! environment map, each frame captured, the lighting updated, the object and its shadow drawn
//! over the camera frame, the result read back as a present stands in).
//!
//! GPU times come from timestamp queries around each pass, read one frame later: the CPU prepares
//! frame i + 1 (the phone's frame's upload, its commands) while the GPU runs frame i, and reads frame i's
//! queries only after the fence it waits on anyway before reusing the upload buffers — reading them
//! adds no stall. The phone's frames themselves are rendered ahead, with the GPU idle (`session`).
//! Per pass: median, p95 and p99 in ms and the share of the frame; the CPU frame time
//! likewise. A Chrome/Perfetto trace-event JSON (ui.perfetto.dev, chrome://tracing) holds one
//! event per pass per frame on a "GPU" track and the CPU frames on a "CPU" track. The GPU track
//! keeps the device's own clock (one origin for all frames, so frames queue behind each other as
//! they ran), placed so that the first pass starts when the first frame was submitted (the device
//! clock is not calibrated against the host's). Every time is integer nanoseconds until it is
//! written, so touching events never overlap. A CSV holds the same events; `--json` the summary.

use crate::stats::quantile;
use crate::{shadow_setup, CombineArg};
use anyhow::{bail, Context as _, Result};
use ash::vk;
use glam::DVec3;
use rayon::prelude::*;
use renderer::ash;
use renderer::capture::{Capture, CaptureSettings};
use renderer::context::Context;
use renderer::convolve::{Ibl, IblDesc, Quality};
use renderer::environment::Environment;
use renderer::forward::{ForwardPass, FrameUniforms, OutputFormat, SceneGpu, Target};
use renderer::frame::{self, ForwardDraw, FrameSlot, FrameWork};
use renderer::gpu;
use renderer::render::Lighting;
use renderer::shadows::{LuminanceBound, ShadowGpu};
use renderer::virtual_phone::{self, PhoneFrame, PhoneSettings};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct ProfileArgs {
    /// Frames of the scripted session.
    #[arg(long, default_value_t = 30)]
    frames: usize,
    /// Width of the phone's frames and of the render, in pixels.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Height of the phone's frames and of the render, in pixels.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Face size of the captured cube map.
    #[arg(long, default_value_t = 64)]
    cube: u32,
    /// Spheres of the shadow (0: none).
    #[arg(long, default_value_t = 16)]
    spheres: usize,
    /// Frames one lighting update is spread over (`convolve::schedule`: the dominant lights'
    /// irradiance in two halves, whole in the first cycle, the glossy levels cut by cost into the
    /// rest); 1: the whole update in every frame whose capture changed a face.
    #[arg(long, default_value_t = renderer::convolve::schedule::SESSION_FRAMES)]
    lighting_frames: usize,
    /// Chrome/Perfetto trace-event JSON.
    #[arg(long, default_value = "arlight_trace.json")]
    trace: PathBuf,
    /// The same events as CSV.
    #[arg(long, default_value = "arlight_profile.csv")]
    csv: PathBuf,
    /// Also write the summary as JSON here: {device, frames, gpu_frame_ms: {median, p95, p99},
    /// gpu_frame_less_lighting_ms: {..} (the same frames less their lighting passes),
    /// cpu_frame_ms: {..}, lighting_frames, lighting_ms: {..} (a frame's lighting passes
    /// together), lighting_share: {..} (of its GPU frame), passes: [{name, stage, median_ms,
    /// p95_ms, p99_ms, share}]}, with stage one of capture, lighting, forward, other.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Count instead of timing (`renderer::census`): every pass's ALU operations, texture taps
    /// and memory accesses per frame, and what a 2023 phone GPU's published peak rates make of
    /// them, written here as JSON (`ops.rs` says what is in it). No times, trace or CSV: the
    /// counting slows every shader.
    #[arg(long)]
    ops: Option<PathBuf>,
    /// Environment map the virtual phone looks at [default: the shipped courtyard.hdr].
    #[arg(long)]
    env: Option<PathBuf>,
    /// Model [default: the shipped bunny].
    #[arg(long)]
    model: Option<PathBuf>,
    /// A soak instead: no trace kept, the resident memory sampled 20 times over the run, and an
    /// error if it grows by more than `--max-growth-mib` after the first tenth of the frames.
    #[arg(long)]
    soak: bool,
    /// The soak's bound on the resident memory's growth after warm-up, MiB.
    #[arg(long, default_value_t = 16.0)]
    max_growth_mib: f64,
}

/// Resident set size of this process in MiB (Linux /proc/self/statm), 0 where unknown.
pub fn rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .nth(1)
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map_or(0.0, |pages| pages * 4096.0 / (1024.0 * 1024.0))
}

/// One GPU pass of one frame, in nanoseconds on the trace's clock.
pub struct Event {
    pub frame: usize,
    pub name: &'static str,
    pub start_ns: u64,
    pub dur_ns: u64,
}

impl Event {
    pub fn dur_ms(&self) -> f64 {
        self.dur_ns as f64 * 1e-6
    }
}

/// The stage of the AR pipeline a pass belongs to (`arlight profile --json`'s `stage`).
pub fn stage_of(pass: &str) -> &'static str {
    match pass {
        "capture" => "capture",
        "cube MIP update" | "irradiance" | "GGX prefilter" => "lighting",
        // The forward pass's shadow factor, moved out of the pass into a texture (shadows.rs).
        "forward" | "shadow update" => "forward",
        _ => "other",
    }
}

/// Nanoseconds as trace-event microseconds: exact decimals, so a reader's ts + dur is the end.
fn micros(ns: u64) -> serde_json::Value {
    serde_json::Value::from(ns as f64 / 1000.0)
}

struct InFlight {
    slot: FrameSlot,
    /// When the frame was submitted, ns since the session's start.
    submitted_ns: u64,
}

impl gpu::Destroy for InFlight {
    unsafe fn destroy(self, ctx: &Context) {
        self.slot.destroy(ctx);
    }
}

/// How long a frame may take on the GPU before the run is an error (lavapipe, large frames).
const FRAME_TIMEOUT_NS: u64 = renderer::context::SUBMISSION_TIMEOUT_NS;

/// The same for a census's frames: lavapipe compiles a shader's variant when a dispatch first
/// needs it, and the census's modules (every block counting itself) are large; with an empty
/// Mesa shader cache the first census frame took 3.5 min (`--frames 4 --cube 16 --ops`, the
/// 2-core machine; 120 s timed out), with the cache warm 5 s.
const CENSUS_FRAME_TIMEOUT_NS: u64 = 600_000_000_000;

/// The most the phone's camera frames rendered ahead of the session may hold at once (`session`).
const CAMERA_CHUNK_BYTES: usize = 512 << 20;

pub fn run(args: ProfileArgs) -> Result<()> {
    if args.frames == 0 {
        bail!("--frames must be at least 1");
    }
    // The map reduced while it is decoded to what the virtual phone's frames resolve.
    let file = crate::assets::environment_file_header(args.env.as_deref())?;
    let k =
        PhoneSettings::session(args.width, args.height).map_reduction_for(file.width, file.height);
    let (eq, words) = crate::assets::reduced(&file, k)?;
    drop(file);
    let model = crate::assets::model(args.model.as_deref())?;
    let census = args.ops.is_some();
    if census && args.soak {
        bail!("--ops counts one run, --soak samples memory: one or the other");
    }
    let ctx = Context::new(&renderer::context::ContextDesc {
        census,
        ..crate::context_desc()
    })?;
    let device = ctx.device_description();
    println!("device: {device}");
    println!("environment: {}, map {words}", eq.name);
    if ctx.timestamp_period_ns.is_none() {
        bail!("{device}: its queue has no timestamps, nothing to profile");
    }
    // Freed when this returns, on every path (after `session`'s frames are waited for).
    let env = gpu::guard(&ctx, Environment::new(&ctx, args.cube)?);
    let ibl = Ibl::new(&ctx, &env, IblDesc::for_quality(Quality::High))?;
    let env = env.keep();
    let mut lighting = gpu::guard(&ctx, Lighting { env, ibl });
    let cap = Capture::new(&ctx, &lighting.env, CaptureSettings::default())?;
    let mut cap = gpu::guard(&ctx, cap);
    session(&ctx, &args, &eq, &model, &mut lighting, &mut cap, &device)
}

#[allow(clippy::too_many_arguments)]
fn session(
    ctx: &Context,
    args: &ProfileArgs,
    eq: &renderer::envmap::Equirect,
    model: &renderer::model::Model,
    lighting: &mut Lighting,
    cap: &mut Capture,
    device: &str,
) -> Result<()> {
    let phone = PhoneSettings::session(args.width, args.height);
    let path = virtual_phone::scan_path(args.frames);
    let pose = |i: usize| path[i % path.len()];
    // The first frame is captured before the forward pass exists (it binds the decoded frame).
    let first = virtual_phone::capture_frame(eq, pose(0), &phone, 0);
    cap.submit_frame(
        ctx,
        "phone frame 0",
        &first.desc,
        &first.planes(),
        &first.camera,
    )?;
    // Everything below is freed when this returns, on every path: the slots first, and each
    // slot waits for its frame before it is freed (FrameSlot's Destroy).
    let pass = ForwardPass::new(
        ctx,
        OutputFormat::Srgb8,
        vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
        &lighting.env,
        &lighting.ibl,
        Some(cap.decoded().view),
    )?;
    let mut pass = gpu::guard(ctx, pass);
    let scene = gpu::guard(ctx, SceneGpu::upload(ctx, &pass, model)?);
    let target = gpu::guard(ctx, Target::new(ctx, &pass, args.width, args.height)?);
    let readback = gpu::create_buffer(
        ctx,
        u64::from(args.width * args.height) * 4,
        vk::BufferUsageFlags::TRANSFER_DST,
        gpu::MemoryLocation::GpuToCpu,
        "present stand-in",
    )?;
    let readback = gpu::guard(ctx, readback);
    let shadows = shadow_setup(
        &None,
        args.spheres,
        CombineArg::Union,
        model,
        eq,
        Some(LuminanceBound::UNKNOWN),
    )?;
    let shadow_gpu = shadows
        .as_ref()
        .map(|s| ShadowGpu::new(ctx, &s.layout, lighting, &s.settings))
        .transpose()?;
    let mut shadow_gpu = gpu::guard(ctx, shadow_gpu);
    let mut slots = gpu::guard(ctx, Vec::new());
    for name in ["frame slot 0", "frame slot 1"] {
        slots.push(InFlight {
            slot: FrameSlot::new(ctx, name)?,
            submitted_ns: 0,
        });
    }
    let result = (|| {
        let t0 = Instant::now();
        let ns = |t: Instant| t.duration_since(t0).as_nanos() as u64;
        let mut events: Vec<Event> = Vec::new();
        // (start, duration) of each CPU frame, ns.
        let mut cpu_frames: Vec<(u64, u64)> = Vec::new();
        // The GPU clock's reading at the first pass, and the host time it is placed at.
        let mut gpu_origin: Option<(u64, u64)> = None;
        let mut in_flight: Option<usize> = None;
        let mut memory: Vec<(usize, f64)> = Vec::new();
        let sample_every = (args.frames / 20).max(1);
        let mut collect = |slot: &InFlight, frame: usize, events: &mut Vec<Event>| -> Result<()> {
            for span in slot.slot.ts.read_spans(ctx)? {
                let (gpu0, host0) = *gpu_origin.get_or_insert((span.start_ns, slot.submitted_ns));
                events.push(Event {
                    frame,
                    name: span.name,
                    start_ns: host0 + span.start_ns.saturating_sub(gpu0),
                    dur_ns: span.end_ns - span.start_ns,
                });
            }
            Ok(())
        };
        let mut schedule =
            renderer::convolve::LightingSchedule::new(lighting, args.lighting_frames);
        // The census counts the frames only: what setting up ran is left out. Its running sums
        // after each frame.
        let mut census_frames = Vec::new();
        if let Some(c) = &ctx.census {
            unsafe { ctx.device.device_wait_idle()? };
            c.read()?;
            c.reset();
        }
        // The phone's camera frames ahead of the session, a chunk at a time (`CAMERA_CHUNK_BYTES`).
        let mut ahead: std::collections::VecDeque<PhoneFrame> = Default::default();
        let chunk = (CAMERA_CHUNK_BYTES / first.bytes.len().max(1)).max(1);
        for i in 0..args.frames {
            let mut start = Instant::now();
            // CPU work for frame i overlaps the GPU's frame i - 1: in a soak, the phone's frame.
            let soak_frame = (i > 0 && args.soak)
                .then(|| virtual_phone::capture_frame(eq, pose(i), &phone, i as u64));
            if let Some(k) = in_flight.take() {
                slots[k].slot.wait(ctx, FRAME_TIMEOUT_NS)?;
                if !args.soak {
                    collect(&slots[k], i - 1, &mut events)?;
                }
            }
            if i > 0 && !args.soak && ahead.is_empty() {
                // A phone's camera hands the app finished frames; the virtual phone renders each
                // on the CPU (60-90 ms at 480p, one thread), and under lavapipe that CPU is also
                // the GPU. Rendered beside the GPU's previous frame (as they were), each took one
                // of the two cores from it for most of that frame: in two runs the GPU frame was
                // 75.7 and 74.2 ms median and its p99 1.81x and 1.83x that, every pass slower
                // alike in the frames at the p99; in twelve runs the same day with the frames
                // rendered here, 37.3-61.3 ms and 1.25-1.54x. So they are rendered here, with no
                // frame in flight, and neither clock counts it (a soak, which runs for long,
                // renders each in the loop instead).
                ahead = (i..args.frames.min(i + chunk))
                    .into_par_iter()
                    .map(|i| virtual_phone::capture_frame(eq, pose(i), &phone, i as u64))
                    .collect::<Vec<_>>()
                    .into();
                start = Instant::now();
            }
            let frame = soak_frame.or_else(|| ahead.pop_front());
            if args.soak && i % sample_every == 0 {
                memory.push((i, rss_mib()));
            }
            if let Some(f) = &frame {
                cap.submit_frame(
                    ctx,
                    &format!("phone frame {i}"),
                    &f.desc,
                    &f.planes(),
                    &f.camera,
                )?;
            }
            let cam = frame.as_ref().map_or(&first.camera, |f| &f.camera);
            let camera = crate::session::phone_view(-1.2 * (cam.world_from_camera * DVec3::Z), cam);
            let mut uniforms = FrameUniforms::new(
                &camera,
                target.aspect(),
                1.0,
                lighting.ibl.specular_lookup(),
                OutputFormat::Srgb8,
            );
            uniforms.camera_background = 1;
            let k = i % 2;
            let InFlight { slot, submitted_ns } = &mut slots[k];
            let cmd = slot.begin(ctx)?;
            let work = FrameWork {
                capture: Some(&mut *cap),
                lighting,
                schedule: Some(&mut schedule),
                forward: Some(ForwardDraw {
                    pass: &mut pass,
                    target: &target,
                    scene: &scene,
                    shadows: shadow_gpu.as_mut(),
                    uniforms: &uniforms,
                }),
                readback: Some(&readback),
            };
            frame::record_frame(ctx, cmd, &mut slot.ts, work, &mut |_| {})?;
            if let Some(c) = &ctx.census {
                c.record_to_host(&ctx.device, cmd);
            }
            slot.submit(ctx, &[], &[])?;
            if let Some(c) = &ctx.census {
                // One frame at a time: the counters are read with the device idle.
                slot.wait(ctx, CENSUS_FRAME_TIMEOUT_NS)?;
                census_frames.push(c.read()?);
            }
            *submitted_ns = ns(Instant::now());
            in_flight = Some(k);
            if !args.soak {
                cpu_frames.push((ns(start), ns(Instant::now()) - ns(start)));
            }
        }
        if let Some(k) = in_flight.take() {
            slots[k].slot.wait(ctx, FRAME_TIMEOUT_NS)?;
            if !args.soak {
                collect(&slots[k], args.frames - 1, &mut events)?;
            }
        }
        cap.read_counters()?;
        if let Some(path) = &args.ops {
            return crate::ops::report(args.frames, args.cube, device, &census_frames, path);
        }
        if args.soak {
            memory.push((args.frames, rss_mib()));
            return soak_report(args, device, &memory, ns(Instant::now()) as f64 * 1e-6);
        }
        report(
            args,
            device,
            &events,
            &cpu_frames,
            cap.coverage_fraction().0,
        )
    })();
    result
}

fn soak_report(
    args: &ProfileArgs,
    device: &str,
    memory: &[(usize, f64)],
    total_ms: f64,
) -> Result<()> {
    println!(
        "soak: {} frames in {:.0} s on {device}",
        args.frames,
        total_ms * 1e-3
    );
    for (frame, mib) in memory {
        println!("  frame {frame:>6}: resident {mib:.1} MiB");
    }
    // After the first tenth (pipelines, caches and the allocator's pools warmed up).
    let warm = memory
        .iter()
        .find(|m| m.0 >= args.frames / 10)
        .map_or(0.0, |m| m.1);
    let peak = memory.iter().map(|m| m.1).fold(0.0, f64::max);
    let growth = peak - warm;
    println!(
        "growth after warm-up: {growth:.1} MiB (bound {:.1} MiB)",
        args.max_growth_mib
    );
    if growth > args.max_growth_mib {
        bail!(
            "resident memory grew by {growth:.1} MiB over the soak (bound {:.1})",
            args.max_growth_mib
        );
    }
    Ok(())
}

fn report(
    args: &ProfileArgs,
    device: &str,
    events: &[Event],
    cpu_frames: &[(u64, u64)],
    coverage: f64,
) -> Result<()> {
    let mut names: Vec<&'static str> = Vec::new();
    for e in events {
        if !names.contains(&e.name) {
            names.push(e.name);
        }
    }
    let frames = cpu_frames.len();
    // GPU frame time: the sum of a frame's passes.
    let mut gpu_frame = vec![0.0; frames];
    // And the lighting stage's part of it (all a frame's lighting passes), with its share.
    let mut lighting = vec![0.0; frames];
    for e in events {
        gpu_frame[e.frame] += e.dur_ms();
        if stage_of(e.name) == "lighting" {
            lighting[e.frame] += e.dur_ms();
        }
    }
    let lighting_share: Vec<f64> = lighting
        .iter()
        .zip(&gpu_frame)
        .map(|(l, f)| l / f.max(1e-12))
        .collect();
    // The same frames less their lighting passes: what the capture, the shadow, the forward pass
    // and the machine leave, so a run's p99 / median can be put beside what the lighting adds.
    let rest: Vec<f64> = gpu_frame
        .iter()
        .zip(&lighting)
        .map(|(f, l)| f - l)
        .collect();
    let total_median = quantile(&gpu_frame, 0.5);
    println!(
        "{frames} frames, {}x{} NV21 into {}² faces, {} shadow spheres; coverage {:.1}% at the end",
        args.width,
        args.height,
        args.cube,
        args.spheres,
        100.0 * coverage
    );
    println!(
        "{:<18} {:>10} {:>10} {:>10} {:>7} {:>7}",
        "pass", "median ms", "p95 ms", "p99 ms", "share", "frames"
    );
    let mut csv_summary = String::new();
    let mut passes = Vec::new();
    for name in &names {
        let d: Vec<f64> = events
            .iter()
            .filter(|e| e.name == *name)
            .map(Event::dur_ms)
            .collect();
        let (m, p95, p99) = (quantile(&d, 0.5), quantile(&d, 0.95), quantile(&d, 0.99));
        let share = m / total_median.max(1e-12);
        println!(
            "{name:<18} {m:>10.3} {p95:>10.3} {p99:>10.3} {:>6.1}% {:>7}",
            100.0 * share,
            d.len()
        );
        passes.push(serde_json::json!({
            "name": name,
            "stage": stage_of(name),
            "median_ms": m,
            "p95_ms": p95,
            "p99_ms": p99,
            "share": share,
        }));
        let _ = writeln!(
            csv_summary,
            "# {name}: median {m:.3} ms, p95 {p95:.3}, p99 {p99:.3}"
        );
    }
    let cpu: Vec<f64> = cpu_frames.iter().map(|c| c.1 as f64 * 1e-6).collect();
    println!(
        "{:<18} {:>10.3} {:>10.3} {:>10.3} {:>6.1}%",
        "lighting (frame)",
        quantile(&lighting, 0.5),
        quantile(&lighting, 0.95),
        quantile(&lighting, 0.99),
        100.0 * quantile(&lighting_share, 0.5)
    );
    let row = |label: &str, v: &[f64]| {
        let (m, p95, p99) = (quantile(v, 0.5), quantile(v, 0.95), quantile(v, 0.99));
        println!("{label:<18} {m:>10.3} {p95:>10.3} {p99:>10.3}");
    };
    row("GPU frame (sum)", &gpu_frame);
    row("  less lighting", &rest);
    row("CPU frame", &cpu);
    if let Some(path) = &args.json {
        let quantiles = |v: &[f64]| {
            serde_json::json!({
                "median": quantile(v, 0.5),
                "p95": quantile(v, 0.95),
                "p99": quantile(v, 0.99),
            })
        };
        let summary = serde_json::json!({
            "device": device,
            "frames": frames,
            "gpu_frame_ms": quantiles(&gpu_frame),
            "gpu_frame_less_lighting_ms": quantiles(&rest),
            "cpu_frame_ms": quantiles(&cpu),
            "lighting_frames": args.lighting_frames,
            "lighting_ms": quantiles(&lighting),
            "lighting_share": quantiles(&lighting_share),
            "passes": passes,
        });
        crate::json::write(path, &summary)?;
    }
    // Trace: pid 1, tid 1 = CPU frames, tid 2 = GPU passes. Times in microseconds.
    let complete = |name: &str, cat: &str, tid: u32, start_ns: u64, dur_ns: u64, frame: usize| {
        serde_json::json!({
            "name": name, "cat": cat, "ph": "X", "pid": 1, "tid": tid,
            "ts": micros(start_ns), "dur": micros(dur_ns), "args": {"frame": frame},
        })
    };
    let thread = |tid: u32, name: &str| serde_json::json!({"name": "thread_name", "ph": "M", "pid": 1, "tid": tid, "args": {"name": name}});
    let mut trace_events = vec![
        serde_json::json!({"name": "process_name", "ph": "M", "pid": 1, "args": {"name": "arlight"}}),
        thread(1, "CPU"),
        thread(2, "GPU"),
    ];
    for (i, &(start, dur)) in cpu_frames.iter().enumerate() {
        trace_events.push(complete("frame", "cpu", 1, start, dur, i));
    }
    let mut csv = format!("# {device}\nframe,pass,start_ms,dur_ms\n");
    let ms = |ns: u64| ns as f64 * 1e-6;
    for e in events {
        trace_events.push(complete(e.name, "gpu", 2, e.start_ns, e.dur_ns, e.frame));
        let _ = writeln!(
            csv,
            "{},{},{:.6},{:.6}",
            e.frame,
            e.name,
            ms(e.start_ns),
            ms(e.dur_ns)
        );
    }
    for (i, &(start, dur)) in cpu_frames.iter().enumerate() {
        let _ = writeln!(csv, "{i},cpu frame,{:.6},{:.6}", ms(start), ms(dur));
    }
    let trace = serde_json::json!({
        "displayTimeUnit": "ms",
        "metadata": {"device": device, "frames": frames, "width": args.width, "height": args.height},
        "traceEvents": trace_events,
    });
    crate::json::write(&args.trace, &trace)?;
    csv += &csv_summary;
    std::fs::write(&args.csv, csv).with_context(|| format!("writing {}", args.csv.display()))?;
    println!(
        "wrote {} (open in ui.perfetto.dev or chrome://tracing) and {}",
        args.trace.display(),
        args.csv.display()
    );
    Ok(())
}
