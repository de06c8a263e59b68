//! `arlight profile`: frame-time profiling of a scripted AR session (the virtual phone scanning the
//! environment map, each frame captured, the lighting updated, the object and its shadow drawn
//! over the camera frame, the result read back as a present stands in).
//!
//! GPU times come from timestamp queries around each pass, read one frame later: the CPU prepares
//! frame i + 1 (the phone's frame, its upload) while the GPU runs frame i, and reads frame i's
//! queries only after the fence it waits on anyway before reusing the upload buffers — reading them
//! adds no stall. Per pass: median, p95 and p99 in ms and the share of the frame; the CPU frame time
//! likewise. A Chrome/Perfetto trace-event JSON (ui.perfetto.dev, chrome://tracing) holds one
//! event per pass per frame on a "GPU" track and the CPU frames on a "CPU" track; the GPU track of
//! each frame is placed at the CPU time of its submission (the device clock is not calibrated
//! against the host's). A CSV holds the same events.

use crate::{shadow_setup, CombineArg};
use anyhow::{anyhow, bail, Context as _, Result};
use ash::vk;
use glam::DVec3;
use renderer::ash;
use renderer::capture::{self, Capture, CaptureSettings};
use renderer::context::{Context, ContextDesc};
use renderer::convolve::{Ibl, IblDesc, Quality};
use renderer::environment::{Environment, Faces};
use renderer::forward::{self, ForwardPass, FrameUniforms, OutputFormat, SceneGpu, Target};
use renderer::gpu::{self, Timestamps};
use renderer::render::{self, Lighting};
use renderer::shadows::{LuminanceBound, ShadowGpu};
use renderer::virtual_phone::{self, PhoneFormat, PhoneSettings};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct ProfileArgs {
    /// Frames of the scripted session.
    #[arg(long, default_value_t = 30)]
    frames: usize,
    #[arg(long, default_value_t = 640)]
    width: u32,
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Face size of the captured cube map.
    #[arg(long, default_value_t = 64)]
    cube: u32,
    /// Spheres of the shadow (0: none).
    #[arg(long, default_value_t = 16)]
    spheres: usize,
    /// Chrome/Perfetto trace-event JSON.
    #[arg(long, default_value = "arlight_trace.json")]
    trace: PathBuf,
    /// The same events as CSV.
    #[arg(long, default_value = "arlight_profile.csv")]
    csv: PathBuf,
    /// Environment map the virtual phone looks at [default: the shipped courtyard.hdr].
    #[arg(long)]
    env: Option<PathBuf>,
    /// Model [default: the shipped bunny].
    #[arg(long)]
    model: Option<PathBuf>,
    #[arg(long)]
    device: Option<String>,
    /// A soak instead: no trace kept, the resident memory sampled 20 times over the run, and an
    /// error if it grows by more than `--max-growth-mib` after the first tenth of the frames.
    #[arg(long)]
    soak: bool,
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

/// One GPU pass of one frame, in ms on the trace's clock.
pub struct Event {
    pub frame: usize,
    pub name: &'static str,
    pub start_ms: f64,
    pub dur_ms: f64,
}

/// The q-quantile (nearest rank) of `v`.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len());
    s[rank - 1]
}

struct InFlight {
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
    ts: Timestamps,
    submitted_ms: f64,
}

fn begin(ctx: &Context, slot: &InFlight) -> Result<()> {
    unsafe {
        ctx.device.begin_command_buffer(
            slot.cmd,
            &vk::CommandBufferBeginInfo::default()
                .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
        )?;
    }
    Ok(())
}

fn wait(ctx: &Context, slot: &InFlight) -> Result<()> {
    match unsafe {
        ctx.device
            .wait_for_fences(&[slot.fence], true, 120_000_000_000)
    } {
        Ok(()) => Ok(()),
        Err(vk::Result::TIMEOUT) => bail!("the GPU did not finish a frame within 120 s"),
        Err(e) => Err(anyhow!("waiting for the GPU failed: {e}")),
    }
}

pub fn run(args: ProfileArgs) -> Result<()> {
    if args.frames == 0 {
        bail!("--frames must be at least 1");
    }
    let eq = renderer::envmap::load_equirect(
        &args
            .env
            .clone()
            .unwrap_or_else(renderer::default_environment_path),
    )?;
    let model = renderer::model::load_model(
        &args
            .model
            .clone()
            .unwrap_or_else(renderer::default_model_path),
    )?;
    let ctx = Context::new(&ContextDesc {
        device_name: args.device.clone(),
        ..Default::default()
    })?;
    let device = ctx.device_description();
    println!("device: {device}");
    if ctx.timestamp_period_ns.is_none() {
        bail!("{device}: its queue has no timestamps, nothing to profile");
    }
    let env = Environment::new(&ctx, args.cube)?;
    let ibl = Ibl::new(&ctx, &env, IblDesc::for_quality(Quality::Low))?;
    let mut lighting = Lighting { env, ibl };
    let mut cap = Capture::new(&ctx, &lighting.env, CaptureSettings::default())?;
    let result = session(&ctx, &args, &eq, &model, &mut lighting, &mut cap, &device);
    cap.destroy(&ctx);
    lighting.destroy(&ctx);
    result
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
    let phone = PhoneSettings {
        width: args.width,
        height: args.height,
        format: PhoneFormat::Nv21 { padding: 64 },
        noise: 0.5,
        ..Default::default()
    };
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
    let mut pass = ForwardPass::new(
        ctx,
        OutputFormat::Srgb8,
        vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
        &lighting.env,
        &lighting.ibl,
        Some(cap.decoded().view),
    )?;
    let scene = SceneGpu::upload(ctx, &pass, model)?;
    let target = Target::new(ctx, &pass, args.width, args.height)?;
    let readback = gpu::create_buffer(
        ctx,
        u64::from(args.width * args.height) * 4,
        vk::BufferUsageFlags::TRANSFER_DST,
        gpu::MemoryLocation::GpuToCpu,
        "present stand-in",
    )?;
    let shadows = shadow_setup(
        &None,
        args.spheres,
        CombineArg::Pairwise,
        model,
        eq,
        Some(LuminanceBound::UNKNOWN),
    )?;
    let mut shadow_gpu = shadows
        .as_ref()
        .map(|s| {
            ShadowGpu::new(
                ctx,
                &s.layout,
                lighting.env.size,
                lighting.env.levels(),
                &s.settings,
            )
        })
        .transpose()?;
    let cmds = unsafe {
        ctx.device.allocate_command_buffers(
            &vk::CommandBufferAllocateInfo::default()
                .command_pool(ctx.command_pool)
                .level(vk::CommandBufferLevel::PRIMARY)
                .command_buffer_count(2),
        )?
    };
    let mut slots = Vec::new();
    for &cmd in &cmds {
        slots.push(InFlight {
            cmd,
            fence: unsafe {
                ctx.device
                    .create_fence(&vk::FenceCreateInfo::default(), None)?
            },
            ts: Timestamps::new(ctx, 8)?,
            submitted_ms: 0.0,
        });
    }
    let result = (|| {
        let t0 = Instant::now();
        let ms = |t: Instant| t.duration_since(t0).as_secs_f64() * 1e3;
        let mut events: Vec<Event> = Vec::new();
        let mut cpu_frames: Vec<(f64, f64)> = Vec::new();
        let mut in_flight: Option<usize> = None;
        let mut memory: Vec<(usize, f64)> = Vec::new();
        let sample_every = (args.frames / 20).max(1);
        let collect = |slot: &InFlight, frame: usize, events: &mut Vec<Event>| -> Result<()> {
            let spans = slot.ts.read_spans(ctx)?;
            for (name, a, b) in spans {
                events.push(Event {
                    frame,
                    name,
                    start_ms: slot.submitted_ms + a * 1e-6,
                    dur_ms: (b - a).max(0.0) * 1e-6,
                });
            }
            Ok(())
        };
        for i in 0..args.frames {
            let start = Instant::now();
            // CPU work for frame i overlaps the GPU's frame i - 1.
            let frame = if i == 0 {
                None
            } else {
                Some(virtual_phone::capture_frame(eq, pose(i), &phone, i as u64))
            };
            if let Some(k) = in_flight.take() {
                wait(ctx, &slots[k])?;
                if !args.soak {
                    collect(&slots[k], i - 1, &mut events)?;
                }
            }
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
                lighting.ibl.specular_max_lod(),
                OutputFormat::Srgb8,
            );
            uniforms.background[0] = 1.0;
            let k = i % 2;
            let slot = &mut slots[k];
            unsafe { ctx.device.reset_fences(&[slot.fence])? };
            begin(ctx, slot)?;
            let cmd = slot.cmd;
            let ts = &mut slot.ts;
            ts.reset(ctx, cmd);
            let mut changed = Faces::NONE;
            ts.pass(ctx, cmd, "capture", || {
                changed = capture::record_capture(ctx, cmd, cap, &lighting.env)
            });
            render::record_lighting_update(ctx, cmd, lighting, changed, ts);
            ts.pass(ctx, cmd, "forward", || {
                forward::record_forward(
                    ctx,
                    cmd,
                    &mut pass,
                    &target,
                    &scene,
                    shadow_gpu.as_mut(),
                    &uniforms,
                )
            })?;
            ts.pass(ctx, cmd, "readback", || {
                forward::record_readback(ctx, cmd, &target, &readback)
            });
            unsafe {
                ctx.device.end_command_buffer(cmd)?;
                let c = [cmd];
                let submit = [vk::SubmitInfo::default().command_buffers(&c)];
                ctx.device.queue_submit(ctx.queue, &submit, slot.fence)?;
            }
            slot.submitted_ms = ms(Instant::now());
            in_flight = Some(k);
            if !args.soak {
                cpu_frames.push((ms(start), ms(Instant::now()) - ms(start)));
            }
        }
        if let Some(k) = in_flight.take() {
            wait(ctx, &slots[k])?;
            if !args.soak {
                collect(&slots[k], args.frames - 1, &mut events)?;
            }
        }
        cap.read_counters()?;
        if args.soak {
            memory.push((args.frames, rss_mib()));
            return soak_report(args, device, &memory, ms(Instant::now()));
        }
        report(
            args,
            device,
            &events,
            &cpu_frames,
            cap.coverage_fraction().0,
        )
    })();
    unsafe {
        let _ = ctx.device.device_wait_idle();
    }
    for s in slots {
        unsafe { ctx.device.destroy_fence(s.fence, None) };
        s.ts.destroy(ctx);
    }
    unsafe { ctx.device.free_command_buffers(ctx.command_pool, &cmds) };
    if let Some(s) = shadow_gpu {
        s.destroy(ctx);
    }
    gpu::destroy_buffer(ctx, readback);
    target.destroy(ctx);
    scene.destroy(ctx);
    pass.destroy(ctx);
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
    cpu_frames: &[(f64, f64)],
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
    for e in events {
        gpu_frame[e.frame] += e.dur_ms;
    }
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
    for name in &names {
        let d: Vec<f64> = events
            .iter()
            .filter(|e| e.name == *name)
            .map(|e| e.dur_ms)
            .collect();
        let (m, p95, p99) = (quantile(&d, 0.5), quantile(&d, 0.95), quantile(&d, 0.99));
        println!(
            "{name:<18} {m:>10.3} {p95:>10.3} {p99:>10.3} {:>6.1}% {:>7}",
            100.0 * m / total_median.max(1e-12),
            d.len()
        );
        let _ = writeln!(
            csv_summary,
            "# {name}: median {m:.3} ms, p95 {p95:.3}, p99 {p99:.3}"
        );
    }
    let cpu: Vec<f64> = cpu_frames.iter().map(|c| c.1).collect();
    println!(
        "{:<18} {:>10.3} {:>10.3} {:>10.3}",
        "GPU frame (sum)",
        total_median,
        quantile(&gpu_frame, 0.95),
        quantile(&gpu_frame, 0.99)
    );
    println!(
        "{:<18} {:>10.3} {:>10.3} {:>10.3}",
        "CPU frame",
        quantile(&cpu, 0.5),
        quantile(&cpu, 0.95),
        quantile(&cpu, 0.99)
    );
    // Trace: pid 1, tid 1 = CPU frames, tid 2 = GPU passes. Times in microseconds.
    let mut json = String::from("{\"displayTimeUnit\": \"ms\",\n");
    let _ = writeln!(
        json,
        "\"metadata\": {{\"device\": {device:?}, \"frames\": {frames}, \"width\": {}, \"height\": {}}},",
        args.width, args.height
    );
    json += "\"traceEvents\": [\n";
    json += "  {\"name\": \"process_name\", \"ph\": \"M\", \"pid\": 1, \"args\": {\"name\": \"arlight\"}},\n";
    json += "  {\"name\": \"thread_name\", \"ph\": \"M\", \"pid\": 1, \"tid\": 1, \"args\": {\"name\": \"CPU\"}},\n";
    json += "  {\"name\": \"thread_name\", \"ph\": \"M\", \"pid\": 1, \"tid\": 2, \"args\": {\"name\": \"GPU\"}}";
    for (i, (start, dur)) in cpu_frames.iter().enumerate() {
        let _ = write!(
            json,
            ",\n  {{\"name\": \"frame\", \"cat\": \"cpu\", \"ph\": \"X\", \"pid\": 1, \"tid\": 1, \"ts\": {:.3}, \"dur\": {:.3}, \"args\": {{\"frame\": {i}}}}}",
            start * 1e3,
            dur * 1e3
        );
    }
    let mut csv = format!("# {device}\nframe,pass,start_ms,dur_ms\n");
    for e in events {
        let _ = write!(
            json,
            ",\n  {{\"name\": {:?}, \"cat\": \"gpu\", \"ph\": \"X\", \"pid\": 1, \"tid\": 2, \"ts\": {:.3}, \"dur\": {:.3}, \"args\": {{\"frame\": {}}}}}",
            e.name,
            e.start_ms * 1e3,
            e.dur_ms * 1e3,
            e.frame
        );
        let _ = writeln!(
            csv,
            "{},{},{:.6},{:.6}",
            e.frame, e.name, e.start_ms, e.dur_ms
        );
    }
    for (i, (start, dur)) in cpu_frames.iter().enumerate() {
        let _ = writeln!(csv, "{i},cpu frame,{start:.6},{dur:.6}");
    }
    json += "\n]}\n";
    csv += &csv_summary;
    std::fs::write(&args.trace, json)
        .with_context(|| format!("writing {}", args.trace.display()))?;
    std::fs::write(&args.csv, csv).with_context(|| format!("writing {}", args.csv.display()))?;
    println!(
        "wrote {} (open in ui.perfetto.dev or chrome://tracing) and {}",
        args.trace.display(),
        args.csv.display()
    );
    Ok(())
}
