//! `arlight`: the command-line front end of the renderer.
//!
//! `arlight render` (no arguments needed) draws the shipped bunny under the shipped courtyard map
//! to `arlight.png` and prints each pass's GPU time.

use anyhow::{Context as _, Result};
use clap::{Parser, Subcommand};
use glam::Vec3;
use renderer::context::{Context, ContextDesc};
use renderer::convolve::{IblDesc, Quality};
use renderer::environment;
use renderer::forward::{Camera, OutputFormat};
use renderer::render::{self, FrameSettings, PassTimes};
use renderer::{envmap, model};
use std::path::PathBuf;
use std::time::Instant;

mod assets;
mod bench;
mod bench_forward;
mod capture_cmd;
mod eval_ibl;
mod eval_shadows;
mod exif_exposure;
mod fit_cmd;
mod fit_glossy;
mod json;
mod ops;
mod plot;
mod profile;
mod report;
mod session;
mod spheres_cmd;
mod stats;
mod view;

#[derive(Parser)]
#[command(
    name = "arlight",
    version,
    about = "Image-based lighting for mobile AR, on Vulkan"
)]
struct Cli {
    #[command(flatten)]
    gpu: GpuOptions,
    #[command(subcommand)]
    command: Command,
}

/// The options of every subcommand that opens a GPU (given before or after the subcommand).
#[derive(clap::Args, Clone, Default)]
pub(crate) struct GpuOptions {
    /// Use the first Vulkan device whose name contains this, case-insensitively (`arlight devices`
    /// lists them) [default: discrete > integrated > virtual > CPU].
    #[arg(long, global = true)]
    pub(crate) device: Option<String>,
    /// Enable the Khronos validation layer with synchronization validation; its messages go to
    /// stderr (also: ARLIGHT_VALIDATION=1).
    #[arg(long, global = true)]
    pub(crate) validation: bool,
}

/// The command line's `GpuOptions`, set once in `main`.
static GPU_OPTIONS: std::sync::OnceLock<GpuOptions> = std::sync::OnceLock::new();

pub(crate) fn gpu_options() -> GpuOptions {
    GPU_OPTIONS.get().cloned().unwrap_or_default()
}

/// The context description of the command line's `--device` and `--validation`.
pub(crate) fn context_desc() -> ContextDesc {
    let gpu = gpu_options();
    ContextDesc {
        validation: gpu.validation,
        device_name: gpu.device,
        ..Default::default()
    }
}

#[derive(Subcommand)]
enum Command {
    /// Render a glTF object lit by an HDR environment, headless, to a PNG.
    Render(RenderArgs),
    /// List the Vulkan devices arlight can use.
    Devices,
    /// Decompose a model into spheres for the ground shadows (seed section 1.1).
    Spheres(spheres_cmd::SpheresArgs),
    /// Fill an HDR cube map from real camera frames and their poses (Hugin .pto or CSV).
    Capture(capture_cmd::CaptureArgs),
    /// Compare a stitched panorama (e.g. Hugin's nona output) with a reference as `capture` does.
    StitchCompare(capture_cmd::StitchCompareArgs),
    /// Measure speed against error.
    #[command(subcommand)]
    Eval(EvalCommand),
    /// Per-pass GPU and CPU frame times of a scripted AR session, with a Perfetto trace and a CSV.
    Profile(profile::ProfileArgs),
    /// A live window: an AR session on the desktop (drag to turn the virtual phone).
    View(view::ViewArgs),
    /// Regenerate docs/REPORT.md: every evaluation, benchmark and a profile, on the real data.
    Report(report::ReportArgs),
    /// Benchmarks: each stage as a ratio to a baseline measured in the same run.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Offline fits whose tables the renderer ships.
    #[command(subcommand)]
    Fit(FitCommand),
}

#[derive(Subcommand)]
enum FitCommand {
    /// The split sum's view-dependent correction (renderer/assets/split_sum_fit.json).
    SplitSum(fit_cmd::FitSplitSumArgs),
    /// The few-tap glossy filter and its between-level blend (renderer/assets/glossy_taps.json).
    Glossy(fit_glossy::FitGlossyArgs),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// The capture pass against a copy kernel moving the same bytes.
    Capture(bench::BenchCaptureArgs),
    /// The forward pass with IBL and sphere shadows against the same pass unlit, per sphere
    /// count, with the shadow update's own time.
    Forward(bench_forward::BenchForwardArgs),
    /// Every scaling curve (capture, cube size, sphere count, render size) with its baseline.
    All(bench::BenchAllArgs),
}

#[derive(Subcommand)]
enum EvalCommand {
    /// Every diffuse and glossy IBL method against float64 truth, on real maps.
    Ibl(eval_ibl::EvalIblArgs),
    /// The sphere shadow per sphere count against ray-traced truth (spheres and mesh).
    Shadows(eval_shadows::EvalShadowsArgs),
}

#[derive(clap::Args)]
pub(crate) struct RenderArgs {
    /// Equirectangular environment map (.hdr or .exr) [default: the shipped courtyard.hdr].
    #[arg(long)]
    pub(crate) env: Option<PathBuf>,
    /// glTF 2.0 model (.glb or .gltf) [default: the shipped bunny].
    #[arg(long)]
    model: Option<PathBuf>,
    /// Output PNG.
    #[arg(long, default_value = "arlight.png")]
    pub(crate) out: PathBuf,
    /// Image width in pixels.
    #[arg(long, default_value_t = 1280)]
    pub(crate) width: u32,
    /// Image height in pixels.
    #[arg(long, default_value_t = 720)]
    pub(crate) height: u32,
    /// Exposure multiplier applied before tone mapping.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) exposure: f32,
    /// IBL quality preset (see the README's convolution section).
    #[arg(long, value_enum, default_value_t = QualityArg::High)]
    quality: QualityArg,
    /// Spheres of the ground shadow, decomposed at start (0: no shadow). 16: the lowest mean error
    /// against the ray-traced mesh in docs/SHADOW_EVAL.md.
    #[arg(long, default_value_t = 16)]
    pub(crate) spheres: usize,
    /// Read the spheres from `arlight spheres --out` JSON instead of decomposing.
    #[arg(long)]
    pub(crate) spheres_file: Option<PathBuf>,
    /// How the spheres' shadow factors combine.
    #[arg(long, value_enum, default_value_t = CombineArg::Union)]
    pub(crate) combine: CombineArg,
    /// Run an AR session of this many virtual-phone frames instead: the phone scans the
    /// environment map (yaw sweeps in pitch rows), its frames fill a captured cube map from black,
    /// and the last frame (looking down at the object) is the background of the render.
    #[arg(long, default_value_t = 0)]
    pub(crate) session: usize,
    /// The session's pose path: `scan` (yaw sweeps in pitch rows 0°, ±35°, ±70°, then up and
    /// down), `horizon` (one yaw sweep at eye level) or `still` (every frame at the view pose, as
    /// `arlight view --still`).
    #[arg(long, value_enum, default_value_t = SessionPath::Scan)]
    pub(crate) session_path: SessionPath,
    /// Face size of the session's captured cube map.
    #[arg(long, default_value_t = 64)]
    pub(crate) session_cube: u32,
    /// The virtual phone's auto-exposure key: each frame's log-average luminance is mapped to this
    /// linear value before the 8-bit clip. 0.18 (mid-grey) clips a sunny map's sun and sunlit
    /// walls, as a phone's camera does; 0.05 keeps the shipped map in range.
    #[arg(long, default_value_t = 0.18)]
    pub(crate) session_key: f64,
    /// Frames the session's lighting update is spread over, as `arlight view` and the app do
    /// (`convolve::schedule`; they use 16). 1, the default here: the whole update after every
    /// frame, so that --json measures the lighting of each frame's capture.
    #[arg(long, default_value_t = 1)]
    pub(crate) lighting_frames: usize,
    /// Also write the run's numbers here as JSON. A render: {device, environment, model, width,
    /// height, cube_face, passes: [{name, ms}], total_gpu_ms, out} (passes empty without
    /// timestamps). With --session: {frames, coverage, irradiance_rel_rms, curve}, the irradiance
    /// the object is lit by against the float64 irradiance of the whole map (400 spread normals),
    /// after the last frame and after every frame (`curve`: {frames, coverage, irradiance_rel_rms,
    /// bands: {up, side, down: {ratio, rel_rms}}}, the bands by normal: n.y > 0.5, the rest,
    /// n.y < -0.5).
    #[arg(long)]
    pub(crate) json: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum SessionPath {
    Scan,
    Horizon,
    Still,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum CombineArg {
    Product,
    Pairwise,
    Union,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum QualityArg {
    Low,
    Medium,
    High,
}

fn quality(q: QualityArg) -> Quality {
    match q {
        QualityArg::Low => Quality::Low,
        QualityArg::Medium => Quality::Medium,
        QualityArg::High => Quality::High,
    }
}

pub(crate) fn print_times(times: &PassTimes) {
    let total: f64 = times.iter().map(|t| t.1).sum();
    for (name, ms) in times {
        println!("  {name:<16} {ms:>9.3} ms");
    }
    println!("  {:<16} {total:>9.3} ms", "total GPU");
}

fn render(args: RenderArgs) -> Result<()> {
    let t0 = Instant::now();
    // The header first: the sizes are chosen before a texel is decoded.
    let file = assets::environment_file_header(args.env.as_deref())?;
    let model = assets::model(args.model.as_deref())?;
    let ctx = Context::new(&context_desc())?;
    println!("device: {}", ctx.device_description());
    println!(
        "environment: {} ({}x{}), model: {} ({} triangles)",
        file.name, file.width, file.height, model.name, model.triangle_count
    );
    if args.session > 0 {
        // The virtual phone samples the map once per camera pixel: reduced to what it resolves.
        let phone = renderer::virtual_phone::PhoneSettings::session(args.width, args.height);
        let k = phone.map_reduction_for(file.width, file.height);
        let (eq, words) = assets::reduced(&file, k)?;
        println!(
            "sizes: the virtual phone's {}x{} frames over {}°; map {words}",
            args.width, args.height, phone.hfov_deg
        );
        let desc = IblDesc::for_quality(quality(args.quality));
        return session::run(&ctx, &args, &eq, &model, desc, t0);
    }
    // Sizes from what the view needs, not from the map: the cube's faces from the output's
    // angular resolution, the map reduced while it is decoded to what those faces can use.
    let vfov = Camera::framing(Vec3::from(model.bounds_min), Vec3::from(model.bounds_max)).vfov_deg;
    let face = environment::face_size_for_view(file.width, args.height, vfov);
    let own = environment::face_size_for(file.width);
    let k = environment::map_reduction_for(file.width, file.height, face);
    let (eq, words) = assets::reduced(&file, k)?;
    drop(file);
    println!(
        "sizes: {face}² cube faces for a {}x{} view at {vfov}° (its own resolution would give {own}²); map {words}",
        args.width, args.height,
    );
    let desc = IblDesc::for_quality(quality(args.quality));
    let (lighting, mut times) = render::prepare_lighting(&ctx, &eq, Some(face), desc)?;
    let lighting = renderer::gpu::guard(&ctx, lighting);
    println!("{}", lighting_sizes(&lighting.ibl.desc));
    let settings = FrameSettings {
        width: args.width,
        height: args.height,
        format: OutputFormat::Srgb8,
        exposure: args.exposure,
        ..Default::default()
    };
    let shadows = shadow_setup(
        &args.spheres_file,
        args.spheres,
        args.combine,
        &model,
        &eq,
        None,
    )?;
    let result = render::render_frame_with(&ctx, &lighting, &model, shadows.as_ref(), &settings);
    drop(lighting);
    let (frame, frame_times) = result?;
    times.extend(frame_times);
    frame.save_png(&args.out)?;
    if ctx.timestamp_period_ns.is_some() {
        println!("GPU time per pass (timestamp queries):");
        print_times(&times);
    } else {
        println!("this device's queue has no timestamps: no GPU times");
    }
    print_wrote(&args.out, &frame, t0);
    if let Some(path) = &args.json {
        let timed = ctx.timestamp_period_ns.is_some();
        let passes: Vec<_> = times
            .iter()
            .filter(|_| timed)
            .map(|(name, ms)| serde_json::json!({ "name": name, "ms": ms }))
            .collect();
        let record = serde_json::json!({
            "device": ctx.device_description(),
            "environment": eq.name,
            "model": model.name,
            "width": frame.width,
            "height": frame.height,
            "cube_face": face,
            "passes": passes,
            "total_gpu_ms": if timed { Some(times.iter().map(|t| t.1).sum::<f64>()) } else { None },
            "out": args.out.display().to_string(),
        });
        json::write(path, &record)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// The lighting's sizes, as `render` prints them: they follow the error budgets measured in
/// docs/IBL_EVAL.md (the fitted glossy levels are fitted at their size), not the map.
fn lighting_sizes(desc: &IblDesc) -> String {
    use renderer::convolve::{Diffuse, Glossy};
    let diffuse = match desc.diffuse {
        Diffuse::Sh9 { .. } => "SH9".to_string(),
        Diffuse::Lights(_) => "the dominant lights + the residual".to_string(),
        _ => "a sum".to_string(),
    };
    let glossy = match desc.glossy {
        Glossy::Fitted => format!(
            "the fitted filter's {}² levels and {}² wide ones",
            desc.specular_size,
            renderer::shaders::config::GLOSSY_WIDE_SIZE
        ),
        Glossy::Prefiltered => format!("a {}² chain", desc.specular_size),
    };
    format!(
        "lighting sizes: irradiance {}² ({diffuse} over the {}² level), glossy {glossy}, DFG {}²",
        desc.irradiance_size, desc.irradiance_source_size, desc.dfg_size
    )
}

/// The last line of `arlight render`: what it wrote and how long the whole run took.
pub(crate) fn print_wrote(out: &std::path::Path, frame: &render::Frame, t0: Instant) {
    println!(
        "wrote {} ({}x{}) in {:.2} s",
        out.display(),
        frame.width,
        frame.height,
        t0.elapsed().as_secs_f64()
    );
}

/// The ground shadow of `render`: spheres from a file or decomposed now, binned for the catcher.
pub(crate) fn shadow_setup(
    file: &Option<PathBuf>,
    count: usize,
    combine: CombineArg,
    model: &model::Model,
    eq: &envmap::Equirect,
    bound: Option<renderer::shadows::LuminanceBound>,
) -> Result<Option<render::Shadows>> {
    use renderer::shadows::{self, Combine, LuminanceBound, ShadowSettings};
    use renderer::spheres;
    let t0 = Instant::now();
    let spheres = match file {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            spheres::Decomposition::from_json(&text)
                .with_context(|| format!("{}", path.display()))?
                .spheres
        }
        None if count == 0 => return Ok(None),
        None => {
            spheres::decompose(
                model,
                count,
                50_000,
                1,
                spheres::SphereRule::InsetMean {
                    inset: spheres::DEFAULT_INSET,
                },
                None,
            )?
            .spheres
        }
    };
    let settings = ShadowSettings {
        combine: match combine {
            CombineArg::Product => Combine::Product,
            CombineArg::Pairwise => Combine::Pairwise,
            CombineArg::Union => Combine::Union,
        },
        ..Default::default()
    };
    let layout = shadows::layout_shadows(
        &spheres,
        model.bounds_min[1].min(0.0),
        &bound.unwrap_or_else(|| LuminanceBound::from_equirect(eq)),
        &settings,
    )?;
    println!(
        "shadow: {} spheres ({:.2} s), {} of {} ground cells list a sphere, {:.1} spheres per cell",
        spheres.len(),
        t0.elapsed().as_secs_f64(),
        layout.active_cells(),
        layout.cells.len(),
        layout.mean_spheres_per_cell()
    );
    Ok(Some(render::Shadows { layout, settings }))
}

fn devices() -> Result<()> {
    for d in renderer::context::list_devices()? {
        println!("{d}");
    }
    let ctx = Context::new(&context_desc())?;
    println!("chosen: {}", ctx.device_description());
    Ok(())
}

fn main() {
    let cli = Cli::parse();
    let _ = GPU_OPTIONS.set(cli.gpu);
    let result = match cli.command {
        Command::Render(a) => render(a),
        Command::Devices => devices(),
        Command::Eval(EvalCommand::Ibl(a)) => eval_ibl::run(a),
        Command::Eval(EvalCommand::Shadows(a)) => eval_shadows::run(a),
        Command::Spheres(a) => spheres_cmd::run(a),
        Command::Capture(a) => capture_cmd::run(a),
        Command::StitchCompare(a) => capture_cmd::run_stitch_compare(a),
        Command::Bench(BenchCommand::Capture(a)) => bench::run(a),
        Command::Bench(BenchCommand::Forward(a)) => bench_forward::run(a),
        Command::Bench(BenchCommand::All(a)) => bench::run_all(a),
        Command::Profile(a) => profile::run(a),
        Command::Fit(FitCommand::SplitSum(a)) => fit_cmd::run(a),
        Command::Fit(FitCommand::Glossy(a)) => fit_glossy::run(a),
        Command::Report(a) => report::run(a),
        Command::View(a) => view::run(a),
    };
    if let Err(e) = result {
        // One clear line (the context chain joined), exit code 1: no panic, no backtrace.
        eprintln!("arlight: error: {e:#}");
        std::process::exit(1);
    }
}
