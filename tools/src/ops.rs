//! `arlight profile --ops FILE`: the operation census of the profiled AR session (what each pass
//! executed, counted on the device by `renderer::census`) and what published peak rates of 2023
//! phone GPUs make of it — an estimate, labelled as one: the largest of the pass's ALU, SFU and
//! texture times at peak (a bound from below; memory bandwidth, occupancy, the tiler and the
//! driver's compiler are not modelled, so a real phone is slower).
//!
//! The JSON: {device, frames, cube, note, passes: [{name, stage, frames, median: OPS, mean: OPS,
//! max: OPS, shaders: [{name, mean: OPS}]}], frame: {median, mean, max: OPS}, estimates: [{gpu,
//! soc, source, cores, clock_mhz, fp32_per_core_clock, sfu_per_core_clock, texels_per_core_clock,
//! passes: [{name, alu_ms, sfu_ms, tex_ms, ms, mean_ms}], frame_ms: {median, mean, max}}]} with OPS =
//! {invocations, alu, sfu, taps, image_writes, buffer_accesses, shared_accesses} per frame. As in
//! `profile --json`, a pass's `frames` are those it ran in and its median is over them (`ms`:
//! the median's estimate, the largest of `alu_ms`, `sfu_ms` and `tex_ms`); `mean` is over every frame, `max`
//! the frame with the most ALU operations and taps.

use crate::profile::stage_of;
use anyhow::Result;
use renderer::census::Count;
use std::path::Path;

/// The counted quantities, in `OPS` order.
const FIELDS: [&str; 7] = [
    "invocations",
    "alu",
    "sfu",
    "taps",
    "image_writes",
    "buffer_accesses",
    "shared_accesses",
];

type Ops = [f64; 7];

fn ops_of(c: &Count) -> Ops {
    [
        c.invocations,
        c.alu,
        c.sfu,
        c.taps,
        c.image_writes,
        c.buffer_accesses,
        c.shared_accesses,
    ]
    .map(|v| v as f64)
}

fn add(a: &mut Ops, b: &Ops) {
    a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
}

fn json_ops(o: &Ops) -> serde_json::Value {
    let map: serde_json::Map<_, _> = FIELDS
        .iter()
        .zip(o)
        .map(|(k, v)| (k.to_string(), serde_json::Value::from(v.round())))
        .collect();
    serde_json::Value::Object(map)
}

/// A phone GPU's published peak rates (per shader core per clock) and its shipping
/// configuration, with where each number is published.
pub struct PhoneGpu {
    pub gpu: &'static str,
    pub soc: &'static str,
    pub cores: f64,
    pub clock_mhz: f64,
    /// FP32 operations issued per core per clock (an FMA is one).
    pub fp32_per_core_clock: f64,
    /// Special-function (transcendental) results per core per clock.
    pub sfu_per_core_clock: f64,
    /// Bilinear texels filtered per core per clock.
    pub texels_per_core_clock: f64,
    pub source: &'static str,
}

/// Arm's own figures: per-core rates from Arm's libGPUInfo product table (FMA per engine 64, two
/// engines, 8 texels) and the G715 counter reference ("8x 2D bilinear texture samples per
/// clock"); the SFU rate is derived from that reference's utilisation formulas (an SFU
/// instruction occupies 4 cycles where an FMA instruction occupies 1/2: 1/8 of the FMA rate).
/// Mali-G715 devices report the same fmaRate 128 and texelRate 8 through
/// VK_ARM_shader_core_properties (vulkan.gpuinfo.org), which `arlight devices` could read on a
/// phone to check them. The configuration from MediaTek's Dimensity 9200 (MT6985) GPU frequency header: 11 shader
/// cores, 981 MHz at the top operating point (a peak; phones throttle under sustained load).
pub const PHONE_GPUS: &[PhoneGpu] = &[PhoneGpu {
    gpu: "Arm Immortalis-G715 MC11",
    soc: "MediaTek Dimensity 9200 (2023)",
    cores: 11.0,
    clock_mhz: 981.0,
    fp32_per_core_clock: 128.0,
    sfu_per_core_clock: 16.0,
    texels_per_core_clock: 8.0,
    source: "github.com/ARM-software/libGPUInfo (source/libgpuinfo.cpp, Immortalis-G715 row); \
             github.com/ARM-software/libGPUCounters (docs/immortalis-g715_and_mali-g715_counter_reference); \
             MediaTek gpufreq_mt6985.h (SHADER_CORE_NUM 11, 981000 kHz)",
}];

/// The time of `ops` on each of `g`'s pipes at its peak rate: (ALU, SFU, texture) in ms. The
/// pipes run side by side (Arm's Valhall shader core: separate FMA, SFU and texture pipelines;
/// the Mali Offline Compiler bounds a shader by its busiest pipe), so the estimate is the largest.
pub fn estimate_ms(g: &PhoneGpu, ops: &Ops) -> [f64; 3] {
    let per_ms = g.cores * g.clock_mhz * 1e3;
    [
        ops[1] / (g.fp32_per_core_clock * per_ms),
        ops[2] / (g.sfu_per_core_clock * per_ms),
        ops[3] / (g.texels_per_core_clock * per_ms),
    ]
}

fn bound(pipes: [f64; 3]) -> f64 {
    pipes.into_iter().fold(0.0, f64::max)
}

/// A pass's counts over the frames: how many frames it ran in (any invocation), each field's
/// median over those frames, the mean over every frame, and the heaviest frame (the most ALU
/// operations and taps together).
struct Summary {
    frames: usize,
    median: Ops,
    mean: Ops,
    max: Ops,
}

/// The median as `profile --json` takes it (`stats::quantile` at 0.5: by nearest rank, the lower
/// middle value of an even count), so a pass's counts and its times describe the same frame.
fn median(v: &[f64]) -> f64 {
    crate::stats::quantile(v, 0.5)
}

fn summary(each: impl Iterator<Item = Ops>) -> Summary {
    let each: Vec<Ops> = each.collect();
    let ran: Vec<&Ops> = each.iter().filter(|o| o[0] > 0.0).collect();
    let mut mean = [0.0; 7];
    each.iter().for_each(|o| add(&mut mean, o));
    mean.iter_mut().for_each(|v| *v /= each.len().max(1) as f64);
    Summary {
        frames: ran.len(),
        median: std::array::from_fn(|i| median(&ran.iter().map(|o| o[i]).collect::<Vec<_>>())),
        mean,
        max: each
            .iter()
            .copied()
            .max_by(|a, b| (a[1] + a[3]).total_cmp(&(b[1] + b[3])))
            .unwrap_or([0.0; 7]),
    }
}

/// The items of `v` whose `keep` is true.
fn kept<T: Copy>(v: &[T], keep: &[bool]) -> Vec<T> {
    v.iter()
        .zip(keep)
        .filter(|(_, k)| **k)
        .map(|(x, _)| *x)
        .collect()
}

/// Per-pass and per-frame counts from `snapshots` (the census's running sums after each frame)
/// written to `path`, with the estimates, and printed.
pub fn report(
    frames: usize,
    cube: u32,
    device: &str,
    snapshots: &[Vec<Count>],
    path: &Path,
) -> Result<()> {
    // Each frame's counts per (pass, shader): the difference of consecutive running sums.
    let mut keys: Vec<(&'static str, &'static str)> = Vec::new();
    for c in snapshots.iter().flatten() {
        if !keys.contains(&(c.pass, c.shader)) {
            keys.push((c.pass, c.shader));
        }
    }
    let sums = |snap: &[Count], key: (&str, &str)| {
        snap.iter()
            .find(|c| (c.pass, c.shader) == key)
            .map_or([0.0; 7], ops_of)
    };
    let mut per_frame: Vec<Vec<Ops>> = Vec::new();
    for (i, snap) in snapshots.iter().enumerate() {
        per_frame.push(
            keys.iter()
                .map(|&k| {
                    let mut o = sums(snap, k);
                    if i > 0 {
                        let before = sums(&snapshots[i - 1], k);
                        o.iter_mut().zip(before).for_each(|(o, b)| *o -= b);
                    }
                    o
                })
                .collect(),
        );
    }
    // What did not run in the frames (the setup's shaders, counted before the first) is left out.
    let ran: Vec<bool> = (0..keys.len())
        .map(|k| per_frame.iter().any(|f| f[k][0] > 0.0))
        .collect();
    let keys = kept(&keys, &ran);
    let per_frame: Vec<Vec<Ops>> = per_frame.iter().map(|f| kept(f, &ran)).collect();
    let n = per_frame.len().max(1) as f64;
    let mut passes: Vec<&'static str> = Vec::new();
    for &(pass, _) in &keys {
        if !passes.contains(&pass) {
            passes.push(pass);
        }
    }
    let frame_of = |f: &[Ops], pass: Option<&str>| {
        let mut o = [0.0; 7];
        for (k, v) in keys.iter().zip(f) {
            if pass.is_none_or(|p| p == k.0) {
                add(&mut o, v);
            }
        }
        o
    };
    let summaries: Vec<Summary> = passes
        .iter()
        .map(|&p| summary(per_frame.iter().map(|f| frame_of(f, Some(p)))))
        .collect();

    println!("operation census, {frames} frames into {cube}² faces on {device}");
    println!("per frame it ran in, median (ALU: scalar operations; SFU: transcendentals)");
    println!(
        "{:<18} {:>9} {:>6} {:>12} {:>11} {:>11} {:>11}",
        "pass", "stage", "frames", "invocations", "ALU", "SFU", "taps"
    );
    let mut pass_json = Vec::new();
    for (&pass, s) in passes.iter().zip(&summaries) {
        let m = &s.median;
        println!(
            "{pass:<18} {:>9} {:>6} {:>12.3e} {:>11.3e} {:>11.3e} {:>11.3e}",
            stage_of(pass),
            s.frames,
            m[0],
            m[1],
            m[2],
            m[3]
        );
        let shaders: Vec<_> = keys
            .iter()
            .enumerate()
            .filter(|(_, k)| k.0 == pass)
            .map(|(i, k)| {
                let mut m = [0.0; 7];
                per_frame.iter().for_each(|f| add(&mut m, &f[i]));
                m.iter_mut().for_each(|v| *v /= n);
                serde_json::json!({"name": k.1, "mean": json_ops(&m)})
            })
            .collect();
        pass_json.push(serde_json::json!({
            "name": pass,
            "stage": stage_of(pass),
            "frames": s.frames,
            "median": json_ops(&s.median),
            "mean": json_ops(&s.mean),
            "max": json_ops(&s.max),
            "shaders": shaders,
        }));
    }
    let whole = summary(per_frame.iter().map(|f| frame_of(f, None)));
    let mut estimates = Vec::new();
    for g in PHONE_GPUS {
        println!(
            "estimate, {} ({}, {} cores at {} MHz), peak rates, median frame it ran in:",
            g.gpu, g.soc, g.cores, g.clock_mhz
        );
        let mut rows = Vec::new();
        for (&pass, s) in passes.iter().zip(&summaries) {
            let pipes = estimate_ms(g, &s.median);
            let [alu, sfu, tex] = pipes;
            println!(
                "  {pass:<18} ALU {alu:>7.3}  SFU {sfu:>7.3}  texture {tex:>7.3}  -> {:>7.3} ms",
                bound(pipes)
            );
            rows.push(
                serde_json::json!({"name": pass, "alu_ms": alu, "sfu_ms": sfu,
                "tex_ms": tex, "ms": bound(pipes), "mean_ms": bound(estimate_ms(g, &s.mean))}),
            );
        }
        // Per frame: each pass bound by its own limit, the passes one after another.
        let each: Vec<f64> = per_frame
            .iter()
            .map(|f| {
                passes
                    .iter()
                    .map(|&p| bound(estimate_ms(g, &frame_of(f, Some(p)))))
                    .sum::<f64>()
            })
            .collect();
        let (median_ms, max_ms) = (median(&each), each.iter().copied().fold(0.0, f64::max));
        let mean_ms = each.iter().sum::<f64>() / n;
        println!(
            "  frame: {median_ms:.3} ms median, {mean_ms:.3} ms mean, {max_ms:.3} ms the heaviest"
        );
        estimates.push(serde_json::json!({
            "gpu": g.gpu, "soc": g.soc, "source": g.source, "cores": g.cores,
            "clock_mhz": g.clock_mhz, "fp32_per_core_clock": g.fp32_per_core_clock,
            "sfu_per_core_clock": g.sfu_per_core_clock,
            "texels_per_core_clock": g.texels_per_core_clock,
            "passes": rows,
            "frame_ms": {"median": median_ms, "mean": mean_ms, "max": max_ms},
        }));
    }
    crate::json::write(
        path,
        &serde_json::json!({
            "device": device,
            "frames": frames,
            "cube": cube,
            "note": "counted per frame by renderer::census (every basic block's executions × its \
                     scalar operations); the estimates are peak-rate bounds, not measurements",
            "passes": pass_json,
            "frame": {"median": json_ops(&whole.median), "mean": json_ops(&whole.mean),
                      "max": json_ops(&whole.max)},
            "estimates": estimates,
        }),
    )?;
    println!("wrote {}", path.display());
    Ok(())
}
