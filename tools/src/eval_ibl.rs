//! `arlight eval ibl`: every diffuse and glossy method, speed against error, on real maps.
//!
//! For each map: the float64 truth (`reference::irradiance_many` over every texel of the full map
//! at spread normals; `reference::prefiltered_ggx_many` for the glossy lobes), each method's GPU
//! time (timestamp queries, median of `--runs`, the methods of one kind timed in turns), its error
//! read through the forward pass's own lookups (`convolve::probe`), and a seam metric: the largest
//! relative jump of the value between two directions 2e-3 rad apart straddling a cube-face edge
//! (the truth's own largest jump over the same pairs is printed beside it).

use crate::plot::{self, Series};
use crate::stats::median;
use anyhow::{Context as _, Result};
use glam::DVec3;
use renderer::context::Context;
use renderer::convolve::{self, Diffuse, Glossy, Ibl, IblDesc, Probe, ProbeResult};
use renderer::environment::{self, Environment};
use renderer::envmap::{self, Equirect};
use renderer::gpu::Timestamps;
use renderer::reference;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct EvalIblArgs {
    /// Equirect maps to evaluate [default: the shipped courtyard.hdr].
    #[arg(long, num_args = 1..)]
    env: Vec<PathBuf>,
    /// Also write the records as JSON here (ibl_eval.json in --docs is always written).
    #[arg(long)]
    json: Option<PathBuf>,
    /// Spread normals for the diffuse error.
    #[arg(long, default_value_t = 10_000)]
    directions: usize,
    /// Spread directions per roughness for the glossy error.
    #[arg(long, default_value_t = 400)]
    glossy_directions: usize,
    /// GPU runs per timing (the median is reported).
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Where the table, plots and images go (`arlight report` passes docs/report).
    #[arg(long, default_value = ".")]
    docs: PathBuf,
}

/// One measured (map, method, setting).
#[derive(serde::Serialize)]
struct Record {
    map: String,
    kind: &'static str, // "diffuse" or "glossy"
    method: &'static str,
    setting: String,
    /// Pre-pass GPU time in ms (0 for methods without one).
    gpu_ms: f64,
    /// Per-pixel evaluation cost of a 1280x720 frame in ms, for per-pixel methods.
    per_frame_ms: Option<f64>,
    rel_rms: f64,
    max_rel: f64,
    seam: Option<f64>,
}

pub(crate) fn rgb(v: [f32; 4]) -> DVec3 {
    DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

/// (relative RMS, largest relative error) of `got` against `truth`.
pub(crate) fn errors(got: impl Iterator<Item = DVec3>, truth: &[DVec3]) -> (f64, f64) {
    let (mut sum2, mut max, mut n) = (0.0, 0.0f64, 0usize);
    for (g, t) in got.zip(truth) {
        let e = (g - *t).length() / t.length().max(1e-12);
        sum2 += e * e;
        max = max.max(e);
        n += 1;
    }
    ((sum2 / n.max(1) as f64).sqrt(), max)
}

/// The seam metric's probe pairs (2e-3 rad apart across every cube-face edge).
pub fn edge_pairs() -> Vec<DVec3> {
    reference::cube_edge_pairs(1e-3)
}

use reference::largest_jump;

pub(crate) fn probes_of(dirs: &[DVec3], roughness: f64) -> Vec<Probe> {
    dirs.iter()
        .map(|n| {
            let (x, y, z) = (n.x as f32, n.y as f32, n.z as f32);
            Probe {
                n_roughness: [x, y, z, roughness as f32],
                v_metallic: [x, y, z, 1.0],
                base_color: [1.0; 4],
            }
        })
        .collect()
}

/// Times passes 0..count, `record(k, cmd)` recording pass k (median of `runs` submissions each,
/// after one warm-up), in turns: round r times every pass once, so each sees the same machine.
/// lavapipe on a shared 2-core machine runs at two speeds 1.6x apart for seconds at a time (one
/// core or both); one pass timed after another saw different ones, which moved a ratio of two
/// passes by up to 2x.
fn time_passes(
    ctx: &Context,
    runs: usize,
    count: usize,
    mut record: impl FnMut(usize, renderer::ash::vk::CommandBuffer),
) -> Result<Vec<f64>> {
    let mut ts = renderer::gpu::guard(ctx, Timestamps::new(ctx, 1)?);
    let mut times = vec![Vec::new(); count];
    for i in 0..runs + 1 {
        for (k, times) in times.iter_mut().enumerate() {
            ctx.run_commands(|cmd| {
                ts.reset(ctx, cmd);
                ts.pass(ctx, cmd, "pass", || record(k, cmd));
                Ok(())
            })?;
            if i > 0 {
                times.extend(ts.read(ctx)?.into_iter().map(|t| t.1));
            }
        }
    }
    Ok(times.into_iter().map(median).collect())
}

/// The environment cube of `eq` with its MIP chain.
pub(crate) fn environment_of(ctx: &Context, eq: &Equirect) -> Result<Environment> {
    let env = Environment::new(ctx, environment::face_size_for(eq.width))?;
    let env = renderer::gpu::guard(ctx, env);
    let src = renderer::gpu::guard(ctx, environment::upload_equirect(ctx, &env, eq)?);
    ctx.run_commands(|cmd| {
        environment::record_equirect_to_cube(ctx, cmd, &src, &env);
        environment::record_mip_chain(ctx, cmd, &env);
        Ok(())
    })?;
    Ok(env.keep())
}

struct Probed {
    ms: f64,
    values: Vec<ProbeResult>,
}

/// Builds an IBL per desc, times their irradiance (or prefilter) passes in turns
/// (`time_passes`), and probes each.
fn run_ibls(
    ctx: &Context,
    env: &Environment,
    descs: &[IblDesc],
    runs: usize,
    glossy: bool,
    probes: &[Probe],
) -> Result<Vec<Probed>> {
    let mut ibls = Vec::new();
    let result = (|| {
        for desc in descs {
            ibls.push(Ibl::new(ctx, env, *desc)?);
        }
        ctx.run_commands(|cmd| {
            for ibl in &ibls {
                convolve::record_irradiance(ctx, cmd, ibl);
                convolve::record_prefilter(ctx, cmd, ibl);
            }
            Ok(())
        })?;
        let ms = time_passes(ctx, runs, ibls.len(), |k, cmd| match glossy {
            true => convolve::record_prefilter(ctx, cmd, &ibls[k]),
            false => convolve::record_irradiance(ctx, cmd, &ibls[k]),
        })?;
        ibls.iter()
            .zip(ms)
            .map(|(ibl, ms)| {
                Ok(Probed {
                    ms,
                    values: convolve::probe(ctx, env, ibl, probes)?,
                })
            })
            .collect()
    })();
    for ibl in ibls {
        renderer::gpu::destroy(ctx, ibl);
    }
    result
}

/// Filament's cmgen on the same map, when it is installed (Debian: libfilament-tools): its SH9 and
/// its wall time (whole process, median of 3) against our float64 projection of the same map.
fn cmgen_peer(path: &Path, eq: &Equirect) -> Option<String> {
    let out = std::env::temp_dir().join(format!("arlight-cmgen-{}.txt", std::process::id()));
    let mut times = Vec::new();
    for _ in 0..3 {
        let t = std::time::Instant::now();
        let status = std::process::Command::new("cmgen")
            .arg("--sh=3")
            .arg("--sh-window=no")
            .arg(format!("--sh-output={}", out.display()))
            .arg(path)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .status()
            .ok()?;
        if !status.success() {
            return Some(format!("cmgen failed on {}", path.display()));
        }
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let theirs = renderer::sh::parse_cmgen_sh(&std::fs::read_to_string(&out).ok()?).ok()?;
    let _ = std::fs::remove_file(&out);
    let ours = renderer::sh::to_paper_frame(&renderer::sh::project_equirect(eq));
    let l00 = ours[0].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst = (0..9)
        .flat_map(|i| (0..3).map(move |c| (i, c)))
        .map(|(i, c)| (ours[i][c] - theirs[i][c]).abs())
        .fold(0.0, f64::max);
    Some(format!(
        "cmgen --sh=3 --sh-window=no: {:.0} ms wall (whole process, CPU); its SH9 vs our float64 projection: max |Δ| = {:.2e} of |L00|",
        median(times),
        worst / l00
    ))
}

fn evaluate_map(
    ctx: &Context,
    path: &Path,
    args: &EvalIblArgs,
    records: &mut Vec<Record>,
    peers: &mut Vec<String>,
) -> Result<()> {
    let eq = envmap::load_equirect(path)?;
    let map = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("map")
        .to_string();
    if let Some(line) = cmgen_peer(path, &eq) {
        eprintln!("{map}: {line}");
        peers.push(format!("- {map}: {line}"));
    }
    eprintln!("{map}: float64 truth at {} normals ...", args.directions);
    let dirs = reference::fibonacci_sphere(args.directions);
    let seam_dirs = edge_pairs();
    let all_dirs: Vec<DVec3> = dirs.iter().chain(&seam_dirs).copied().collect();
    let truth_all = reference::irradiance_many(&eq, &all_dirs);
    let (truth, truth_seam) = truth_all.split_at(dirs.len());
    eprintln!(
        "{map}: truth's own largest jump across face edges {:.2e}",
        largest_jump(truth_seam)
    );
    let env = environment_of(ctx, &eq)?;
    let result = (|| {
        let probes = probes_of(&all_dirs, 0.0);
        let small = IblDesc {
            specular_size: 8,
            ..IblDesc::default()
        };
        let mut diffuse_configs: Vec<(&'static str, String, IblDesc)> = Vec::new();
        for src in [16u32, 32, 64] {
            diffuse_configs.push((
                "brute force",
                format!("{src}² source"),
                IblDesc {
                    diffuse: Diffuse::BruteForce,
                    irradiance_source_size: src,
                    ..small
                },
            ));
        }
        for k in [4u32, 8, 16, 32] {
            diffuse_configs.push((
                "all-faces cube",
                format!("K={k}"),
                IblDesc {
                    diffuse: Diffuse::AllFaces { patches: k },
                    ..small
                },
            ));
        }
        for (name, w) in [("SH9", 0.0f32), ("SH9 Hanning", 3.0)] {
            diffuse_configs.push((
                name,
                if w > 0.0 {
                    format!("w={w}")
                } else {
                    "raw".into()
                },
                IblDesc {
                    diffuse: Diffuse::Sh9 { hanning: w },
                    ..small
                },
            ));
        }
        diffuse_configs.push((
            "dominant lights",
            format!(
                "≤{} lights + {}² residual",
                convolve::LightSettings::default().max_lights,
                convolve::light_sizes(env.size).1
            ),
            IblDesc { ..small },
        ));
        let mut mcguire: Option<Vec<ProbeResult>> = None;
        eprintln!(
            "{map}: {} diffuse methods, timed in turns",
            diffuse_configs.len()
        );
        let descs: Vec<IblDesc> = diffuse_configs.iter().map(|c| c.2).collect();
        let probed = run_ibls(ctx, &env, &descs, args.runs, false, &probes)?;
        for ((method, setting, _), p) in diffuse_configs.into_iter().zip(probed) {
            let got: Vec<DVec3> = p.values.iter().map(|v| rgb(v.irradiance)).collect();
            let (rel_rms, max_rel) = errors(got[..dirs.len()].iter().copied(), truth);
            let seam = largest_jump(&got[dirs.len()..]);
            records.push(Record {
                map: map.clone(),
                kind: "diffuse",
                method,
                setting,
                gpu_ms: p.ms,
                per_frame_ms: None,
                rel_rms,
                max_rel,
                seam: Some(seam),
            });
            mcguire.get_or_insert(p.values);
        }
        // McGuire et al. 2013: no pre-pass, the lowest MIP level in the normal's direction.
        let m = mcguire.context("no diffuse run")?;
        let got: Vec<DVec3> = m.iter().map(|v| rgb(v.mcguire_diffuse)).collect();
        let (rel_rms, max_rel) = errors(got[..dirs.len()].iter().copied(), truth);
        records.push(Record {
            map: map.clone(),
            kind: "diffuse",
            method: "McGuire 2013",
            setting: "1×1 level".into(),
            gpu_ms: 0.0,
            per_frame_ms: None,
            rel_rms,
            max_rel,
            seam: Some(largest_jump(&got[dirs.len()..])),
        });
        // All-faces per pixel: the cost of evaluating it in the fragment shader of a 720p frame.
        for k in [4u32, 8, 16] {
            eprintln!("{map}: all-faces per pixel K={k}");
            let d4: Vec<[f32; 4]> = all_dirs
                .iter()
                .map(|d| [d.x as f32, d.y as f32, d.z as f32, 0.0])
                .collect();
            let mut times = Vec::new();
            let mut values = Vec::new();
            for _ in 0..args.runs.clamp(1, 3) {
                let (v, ms) = convolve::allfaces_at(ctx, &env, k, &d4)?;
                times.push(ms.unwrap_or(f64::NAN));
                values = v;
            }
            let got: Vec<DVec3> = values.iter().map(|v| rgb(*v)).collect();
            let (rel_rms, max_rel) = errors(got[..dirs.len()].iter().copied(), truth);
            let per_frame = median(times) * (1280.0 * 720.0) / all_dirs.len() as f64;
            records.push(Record {
                map: map.clone(),
                kind: "diffuse",
                method: "all-faces per pixel",
                setting: format!("K={k}"),
                gpu_ms: 0.0,
                per_frame_ms: Some(per_frame),
                rel_rms,
                max_rel,
                seam: Some(largest_jump(&got[dirs.len()..])),
            });
        }
        // Glossy: the fitted filter and today's chain, on their levels and between them, against
        // the box MIP chain read at McGuire's level.
        let gdirs = reference::fibonacci_sphere(args.glossy_directions);
        let roughness = [0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0];
        eprintln!("{map}: glossy: float64 truth");
        let queries: Vec<(DVec3, f64)> = roughness
            .iter()
            .flat_map(|&r| gdirs.iter().map(move |d| (*d, r)))
            .collect();
        let truth_g = reference::prefiltered_ggx_many(&eq, &queries);
        let gprobes: Vec<Probe> = roughness
            .iter()
            .flat_map(|&r| probes_of(&gdirs, r))
            .collect();
        let methods = [
            (Glossy::Fitted, "fitted taps"),
            (Glossy::Prefiltered, "GGX prefiltered"),
        ];
        let descs = methods.map(|(glossy, _)| IblDesc {
            glossy,
            ..IblDesc::default()
        });
        let probed = run_ibls(ctx, &env, &descs, args.runs, true, &gprobes)?;
        for ((glossy, method), p) in methods.into_iter().zip(probed) {
            for (i, r) in roughness.iter().enumerate() {
                let range = i * gdirs.len()..(i + 1) * gdirs.len();
                let vals = &p.values[range.clone()];
                let (rel_rms, max_rel) = errors(
                    vals.iter().map(|v| rgb(v.prefiltered)),
                    &truth_g[range.clone()],
                );
                let setting = format!("roughness {r}");
                records.push(Record {
                    map: map.clone(),
                    kind: "glossy",
                    method,
                    setting: setting.clone(),
                    gpu_ms: p.ms,
                    per_frame_ms: None,
                    rel_rms,
                    max_rel,
                    seam: None,
                });
                if glossy != Glossy::Prefiltered {
                    continue;
                }
                let (rel_rms, max_rel) =
                    errors(vals.iter().map(|v| rgb(v.mcguire_glossy)), &truth_g[range]);
                records.push(Record {
                    map: map.clone(),
                    kind: "glossy",
                    method: "McGuire box MIP",
                    setting,
                    gpu_ms: 0.0,
                    per_frame_ms: None,
                    rel_rms,
                    max_rel,
                    seam: None,
                });
            }
        }
        Ok(())
    })();
    renderer::gpu::destroy(ctx, env);
    result
}

fn json(records: &[Record], device: &str) -> serde_json::Value {
    serde_json::json!({ "device": device, "records": records })
}

fn table(records: &[Record]) -> String {
    let mut s = String::from("| map | kind | method | setting | pre-pass GPU ms | 720p per-pixel ms | rel_rms | max_rel | seam |\n|---|---|---|---|---|---|---|---|---|\n");
    for r in records {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.2} | {} | {:.3}% | {:.2}% | {} |",
            r.map,
            r.kind,
            r.method,
            r.setting,
            r.gpu_ms,
            r.per_frame_ms.map_or("–".into(), |v| format!("{v:.1}")),
            r.rel_rms * 100.0,
            r.max_rel * 100.0,
            r.seam.map_or("–".into(), |v| format!("{v:.1e}"))
        );
    }
    s
}

/// Mean over maps of (time, rel_rms) for each (method, setting), as plot series.
fn series(records: &[Record], kind: &str) -> Vec<Series> {
    let mut out: Vec<Series> = Vec::new();
    let mut keys: Vec<(&str, String)> = Vec::new();
    for r in records.iter().filter(|r| r.kind == kind) {
        if !keys.iter().any(|k| k.0 == r.method && k.1 == r.setting) {
            keys.push((r.method, r.setting.clone()));
        }
    }
    for (method, setting) in keys {
        let rs: Vec<&Record> = records
            .iter()
            .filter(|r| r.kind == kind && r.method == method && r.setting == setting)
            .collect();
        let n = rs.len() as f64;
        let t = rs
            .iter()
            .map(|r| r.per_frame_ms.unwrap_or(r.gpu_ms))
            .sum::<f64>()
            / n;
        let e = rs.iter().map(|r| r.rel_rms).sum::<f64>() / n;
        let name = method.to_string();
        match out.iter_mut().find(|s| s.name == name) {
            Some(s) => s.points.push((t.max(1e-3), e.max(1e-6))),
            None => out.push(Series {
                name,
                points: vec![(t.max(1e-3), e.max(1e-6))],
            }),
        }
    }
    out
}

/// The seed's Fig. 4: a white diffuse sphere under the six-colour cube, McGuire et al. 2013's
/// diffuse against the all-faces method, as an image pair; returns each image's seam metric.
fn fig4(ctx: &Context, docs: &Path) -> Result<(f64, f64)> {
    use renderer::forward::OutputFormat;
    use renderer::render::{self, EnvSource, FrameSettings};
    let texels = environment::six_colour_texels(16);
    let desc = IblDesc {
        diffuse: Diffuse::AllFaces { patches: 1 },
        irradiance_source_size: 16,
        specular_size: 16,
        ..IblDesc::default()
    };
    let (lighting, _) = render::prepare_lighting_from(
        ctx,
        EnvSource::Cube {
            size: 16,
            texels: &texels,
        },
        None,
        desc,
    )?;
    let sphere = renderer::model::uv_sphere(
        glam::Vec3::new(0.0, 0.15, 0.0),
        0.15,
        96,
        192,
        renderer::model::Material {
            roughness_factor: 1.0,
            metallic_factor: 0.0,
            ..Default::default()
        },
    );
    let result = (|| {
        let mut seams = Vec::new();
        for (name, mcguire) in [("fig4_mcguire.png", true), ("fig4_allfaces.png", false)] {
            // Looking down a cube corner: three faces light the sphere, three are behind it.
            let centre = glam::Vec3::new(0.0, 0.15, 0.0);
            let camera = renderer::forward::Camera {
                eye: centre + glam::Vec3::new(1.0, 0.8, 1.0).normalize() * 0.7,
                target: centre,
                vfov_deg: 40.0,
                near: 0.05,
                far: 10.0,
            };
            let settings = FrameSettings {
                width: 384,
                height: 384,
                format: OutputFormat::Srgb8,
                mcguire_diffuse: mcguire,
                camera: Some(camera),
                ..Default::default()
            };
            let (frame, _) = render::render_frame(ctx, &lighting, &sphere, &settings)?;
            frame.save_png(&docs.join(name))?;
        }
        // The seam metric of each diffuse lookup on this environment.
        let dirs = edge_pairs();
        let values = convolve::probe(ctx, &lighting.env, &lighting.ibl, &probes_of(&dirs, 0.0))?;
        seams.push(largest_jump(
            &values
                .iter()
                .map(|v| rgb(v.mcguire_diffuse))
                .collect::<Vec<_>>(),
        ));
        seams.push(largest_jump(
            &values.iter().map(|v| rgb(v.irradiance)).collect::<Vec<_>>(),
        ));
        Ok((seams[0], seams[1]))
    })();
    renderer::gpu::destroy(ctx, lighting);
    result
}

pub fn run(args: EvalIblArgs) -> Result<()> {
    let maps = if args.env.is_empty() {
        vec![crate::assets::environment_file(None)?]
    } else {
        args.env.clone()
    };
    let ctx = Context::new(&crate::context_desc())?;
    let device = ctx.device_description();
    eprintln!("device: {device}");
    let mut records = Vec::new();
    let mut peers = Vec::new();
    for m in &maps {
        evaluate_map(&ctx, m, &args, &mut records, &mut peers)
            .with_context(|| format!("evaluating {}", m.display()))?;
    }
    std::fs::create_dir_all(&args.docs)
        .with_context(|| format!("creating {}", args.docs.display()))?;
    let t = table(&records);
    println!("{t}");
    let header = format!(
        "# IBL methods: speed against error\n\nGenerated by `arlight eval ibl --env {}` on {device}. Errors against the float64 truth \
         ({} spread normals for diffuse, {} directions per roughness for glossy; rel = |Δ|/|truth| over RGB). \
         'seam' is the largest relative jump between two directions 2e-3 rad apart across a cube-face edge. \
         Times are GPU timestamps, median of {} runs, the methods of one kind (diffuse, glossy) timed in turns \
         (one run of each, then the next round: each sees the same state of the machine); per-pixel methods are \
         scaled to a 1280×720 frame.\n\n",
        maps.iter().map(|m| m.display().to_string()).collect::<Vec<_>>().join(" "),
        args.directions,
        args.glossy_directions,
        args.runs
    );
    std::fs::write(args.docs.join("IBL_EVAL.md"), header + &t)?;
    let j = json(&records, &device);
    crate::json::write(&args.docs.join("ibl_eval.json"), &j)?;
    if let Some(p) = &args.json {
        crate::json::write(p, &j)?;
    }
    plot::scatter_svg(
        &args.docs.join("ibl_diffuse_speed_vs_error.svg"),
        &format!(
            "Diffuse irradiance: GPU time against error (mean over {} maps, {})",
            maps.len(),
            ctx.device_name()
        ),
        "GPU ms (pre-pass, or per-pixel cost of a 720p frame)",
        "relative RMS error",
        true,
        true,
        &series(&records, "diffuse"),
    )?;
    plot::scatter_svg(
        &args.docs.join("ibl_glossy_speed_vs_error.svg"),
        &format!(
            "Glossy (roughness 0.2-0.8): GPU time against error (mean over {} maps, {})",
            maps.len(),
            ctx.device_name()
        ),
        "GPU ms (pre-pass)",
        "relative RMS error",
        true,
        true,
        &series(&records, "glossy"),
    )?;
    let (seam_mcguire, seam_allfaces) = fig4(&ctx, &args.docs)?;
    let fig = format!(
        "\n## The seed's Fig. 4\n\nA white diffuse sphere under the six-colour cube: `fig4_mcguire.png` (McGuire et al. 2013, diffuse from \
         the lowest MIP level) and `fig4_allfaces.png` (all faces contribute, K = 1 exact form factors). Largest relative jump \
         across a face edge: McGuire {seam_mcguire:.3}, all-faces {seam_allfaces:.2e}.\n"
    );
    println!("{fig}");
    let mut md = std::fs::read_to_string(args.docs.join("IBL_EVAL.md"))?;
    md += &fig;
    if !peers.is_empty() {
        md += &format!(
            "\n## Peer: Filament cmgen (same machine)\n\n{}\n",
            peers.join("\n")
        );
    }
    std::fs::write(args.docs.join("IBL_EVAL.md"), md)?;
    eprintln!(
        "wrote {}/IBL_EVAL.md, ibl_eval.json, the plots and the Fig. 4 pair",
        args.docs.display()
    );
    Ok(())
}
