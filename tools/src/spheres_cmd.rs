//! `arlight spheres`: the seed's sphere decomposition of a model (supplemental §1.1), written as
//! a JSON sphere file for the shadow pass.
//!
//! With `--count auto --max-error E` the count is chosen by measured shadow error: the mean
//! |F_spheres − F_mesh| of the seed's eq. (1) over a 16×16 grid of ground points under a uniform
//! white environment, both computed in float64 by `renderer::shadow_reference`.

use std::cell::Cell;
use std::io::Write as _;
use std::path::PathBuf;
use std::str::FromStr;
use std::time::Instant;

use anyhow::{anyhow, ensure, Result};
use glam::DVec3;
use renderer::envmap::Equirect;
use renderer::model::{self, Model};
use renderer::shadow_reference::{self, Bvh, Occluder};
use renderer::spheres::{self, Decomposition, SphereRule};

/// `--count`: a number of spheres, or "auto".
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Count {
    Fixed(usize),
    Auto,
}

impl FromStr for Count {
    type Err = String;

    fn from_str(s: &str) -> Result<Count, String> {
        if s == "auto" {
            return Ok(Count::Auto);
        }
        match s.parse::<usize>() {
            Ok(k) if k > 0 => Ok(Count::Fixed(k)),
            _ => Err(format!(
                "{s:?} is neither a positive number of spheres nor \"auto\""
            )),
        }
    }
}

#[derive(clap::Args)]
pub struct SpheresArgs {
    /// glTF 2.0 model (.glb or .gltf) [default: the shipped bunny].
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Number of spheres, or "auto": the smallest count whose shadow error is below --max-error.
    #[arg(long, default_value = "32")]
    pub count: Count,
    /// Surface samples clustered by k-means.
    #[arg(long, default_value_t = 100_000)]
    pub samples: usize,
    /// Seed of the sampling and k-means (the result is deterministic for a seed).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Sphere radius/centre rule: mean | max | rms | inset (inset:<x> for another inset than 0.5).
    #[arg(long, default_value = "mean")]
    pub rule: SphereRule,
    /// With --count auto: the largest acceptable mean |F_spheres − F_mesh| over the ground grid.
    #[arg(long)]
    pub max_error: Option<f64>,
    /// Output sphere file.
    #[arg(long, default_value = "spheres.json")]
    pub out: PathBuf,
    /// Also render the spheres over the model (translucent, as the seed's Fig. 1) to this PNG.
    #[arg(long)]
    pub image: Option<PathBuf>,
}

/// Counts tried by `--count auto` before bisecting: 1, 2, 4, ..., 256.
const AUTO_COUNTS: [usize; 9] = [1, 2, 4, 8, 16, 32, 64, 128, 256];
/// Ground grid of the auto error: `AUTO_GRID`² points over twice the model's largest side.
const AUTO_GRID: usize = 16;

pub fn run(args: SpheresArgs) -> Result<()> {
    let model = crate::assets::model(args.model.as_deref())?;
    println!("model: {} ({} triangles)", model.name, model.triangle_count);
    let decomposition = match args.count {
        Count::Fixed(count) => {
            ensure!(
                args.max_error.is_none(),
                "--max-error only applies to --count auto"
            );
            decompose_verbose(&model, count, &args)?
        }
        Count::Auto => {
            let max_error = args
                .max_error
                .ok_or_else(|| anyhow!("--count auto needs --max-error E"))?;
            ensure!(
                max_error > 0.0 && max_error.is_finite(),
                "--max-error must be a positive number, not {max_error}"
            );
            auto_count(&model, max_error, &args)?
        }
    };
    std::fs::write(&args.out, decomposition.to_json())
        .map_err(|e| anyhow!("{}: cannot write file: {e}", args.out.display()))?;
    println!(
        "wrote {} ({} spheres, rule {}, model hash {})",
        args.out.display(),
        decomposition.spheres.len(),
        decomposition.rule,
        decomposition.model_hash
    );
    if let Some(path) = &args.image {
        render_overlay(&model, &decomposition.spheres, path)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// The model made translucent with its spheres inside it in opaque blue (the seed's Fig. 1).
pub fn with_spheres(model: &Model, spheres: &[spheres::Sphere]) -> Model {
    use renderer::model::{AlphaMode, Material};
    let material = Material {
        name: "sphere overlay".into(),
        base_color_factor: [0.15, 0.35, 1.0, 1.0],
        metallic_factor: 0.0,
        roughness_factor: 0.5,
        ..Material::default()
    };
    let mut scene = model.clone();
    for m in &mut scene.materials {
        m.alpha_mode = AlphaMode::Blend;
        m.base_color_factor[3] *= 0.35;
        m.double_sided = false;
    }
    for s in spheres {
        let ball = model::uv_sphere(
            glam::Vec3::from(s.centre),
            s.radius,
            16,
            32,
            material.clone(),
        );
        scene = model::merged(&scene, &ball);
    }
    scene
}

/// The model, translucent, under the shipped courtyard map with its spheres inside it in opaque blue.
fn render_overlay(
    model: &Model,
    spheres: &[spheres::Sphere],
    path: &std::path::Path,
) -> Result<()> {
    use renderer::context::Context;
    use renderer::convolve::IblDesc;
    use renderer::render::{self, FrameSettings};
    let scene = with_spheres(model, spheres);
    let eq = crate::assets::environment(None)?;
    let ctx = Context::new(&crate::context_desc())?;
    let (lighting, _) = render::prepare_lighting(&ctx, &eq, Some(128), IblDesc::default())?;
    let settings = FrameSettings {
        width: 800,
        height: 600,
        ..Default::default()
    };
    let r = render::render_frame(&ctx, &lighting, &scene, &settings);
    renderer::gpu::destroy(&ctx, lighting);
    r?.0.save_png(path)
}

/// A one-line text progress bar on stderr, redrawn in place with '\r'.
struct ProgressBar {
    label: String,
    /// The last filled width drawn, so that only changes are written.
    drawn: Cell<Option<usize>>,
}

impl ProgressBar {
    const WIDTH: usize = 30;

    fn new(label: String) -> Self {
        ProgressBar {
            label,
            drawn: Cell::new(None),
        }
    }

    fn draw(&self, step: usize, total: usize) {
        let filled = (step * Self::WIDTH)
            .checked_div(total)
            .unwrap_or(Self::WIDTH);
        if self.drawn.get() == Some(filled) {
            return;
        }
        self.drawn.set(Some(filled));
        let bar = "#".repeat(filled.min(Self::WIDTH))
            + &".".repeat(Self::WIDTH - filled.min(Self::WIDTH));
        let mut err = std::io::stderr();
        let _ = write!(err, "\r{} [{bar}] k-means step {step}/{total}", self.label);
        let _ = err.flush();
    }

    /// Ends the line (k-means usually converges long before its step limit).
    fn finish(&self, text: &str) {
        let _ = writeln!(std::io::stderr(), "\r{} {text:<60}", self.label);
    }
}

/// `decompose` with a progress bar and a summary line.
fn decompose_verbose(model: &Model, count: usize, args: &SpheresArgs) -> Result<Decomposition> {
    let bar = ProgressBar::new(format!("{count:>4} spheres"));
    let draw = |step: usize, total: usize| bar.draw(step, total);
    let t0 = Instant::now();
    let result = spheres::decompose(
        model,
        count,
        args.samples,
        args.seed,
        args.rule,
        Some(&draw),
    );
    let seconds = t0.elapsed().as_secs_f64();
    let d = match result {
        Ok(d) => d,
        Err(e) => {
            bar.finish("failed");
            return Err(e);
        }
    };
    let converged = if d.iterations < spheres::DECOMPOSE_MAX_ITER {
        "converged"
    } else {
        "step limit reached"
    };
    bar.finish(&format!("done in {seconds:.2} s"));
    println!(
        "{count} spheres: {} samples, {} degenerate triangles skipped, {} k-means iterations ({converged}), {seconds:.2} s",
        d.samples, d.skipped_degenerate, d.iterations
    );
    Ok(d)
}

/// The smallest count of 1, 2, 4, ..., 256 whose mean shadow error is below `max_error`, refined
/// by bisection between it and the previous (failing) count. The error need not fall strictly
/// with the count; bisection finds a count that passes with the one below it failing.
fn auto_count(model: &Model, max_error: f64, args: &SpheresArgs) -> Result<Decomposition> {
    let env = Equirect::constant(64, 32, [1.0; 3]);
    let size =
        DVec3::from(model.bounds_max.map(f64::from)) - DVec3::from(model.bounds_min.map(f64::from));
    let points = shadow_reference::ground_grid(size.max_element(), AUTO_GRID);
    let bvh = Bvh::build(model);
    let t0 = Instant::now();
    let mesh = shadow_reference::shadow_grid(&env, &points, Occluder::Mesh(&bvh));
    println!(
        "mesh shadow on a {AUTO_GRID}x{AUTO_GRID} ground grid (±{:.3} m) under a uniform white 64x32 map: {:.2} s",
        size.max_element(),
        t0.elapsed().as_secs_f64()
    );
    let mut table: Vec<(usize, f64)> = Vec::new();
    let mut evaluate = |count: usize| -> Result<(Decomposition, f64)> {
        let d = decompose_verbose(model, count, args)?;
        let f = shadow_reference::shadow_grid(&env, &points, Occluder::Spheres(&d.spheres));
        let error = f.iter().zip(&mesh).map(|(a, b)| (a - b).abs()).sum::<f64>() / f.len() as f64;
        table.push((count, error));
        Ok((d, error))
    };

    let mut last_fail = None;
    let mut pass = None;
    for count in AUTO_COUNTS {
        let (d, error) = evaluate(count)?;
        if error < max_error {
            pass = Some((count, d));
            break;
        }
        last_fail = Some(count);
    }
    let result = match pass {
        None => Err(anyhow!(
            "no sphere count up to {} gives a mean shadow error below {max_error}",
            AUTO_COUNTS[AUTO_COUNTS.len() - 1]
        )),
        Some((mut hi, mut best)) => {
            if let Some(mut lo) = last_fail {
                while hi - lo > 1 {
                    let mid = lo + (hi - lo) / 2;
                    let (d, error) = evaluate(mid)?;
                    if error < max_error {
                        (hi, best) = (mid, d);
                    } else {
                        lo = mid;
                    }
                }
            }
            Ok((hi, best))
        }
    };
    table.sort_by_key(|t| t.0);
    println!("count  mean |F_spheres - F_mesh|");
    for (count, error) in &table {
        let mark = if *error < max_error {
            ""
        } else {
            "  (above --max-error)"
        };
        println!("{count:5}  {error:.5}{mark}");
    }
    let (count, best) = result?;
    println!("chosen: {count} spheres (the smallest count tried with an error below {max_error})");
    Ok(best)
}
