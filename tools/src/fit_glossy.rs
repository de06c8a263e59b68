//! `arlight fit glossy`: the offline fit of the few-tap glossy filter (renderer::convolve::glossy),
//! written as the table the renderer ships. Every candidate runs on the GPU through the filter and
//! the forward pass's own lookup (the probe harness), against the float64 GGX lobe on each map.

use crate::eval_ibl::{environment_of, probes_of};
use anyhow::{bail, Result};
use glam::DVec3;
use renderer::context::Context;
use renderer::convolve::glossy::{self, GlossyTable, GLOSSY_INDICES};
use renderer::convolve::{self, Ibl, IblDesc};
use renderer::envmap::{self, Equirect};
use renderer::reference::{self, glossy_fit};
use renderer::shadow_reference::downsample_equirect;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct FitGlossyArgs {
    /// Equirect maps to fit on (the table ships fitted on every map of ../shared/data/env).
    #[arg(long, num_args = 1.., required = true)]
    env: Vec<PathBuf>,
    /// Each map is reduced to at most this width first (the float64 lobes sum every texel).
    #[arg(long, default_value_t = 1024)]
    width: usize,
    /// Spread directions per roughness at which each candidate is measured.
    #[arg(long, default_value_t = 300)]
    directions: usize,
    /// Where the table goes (the shipped one: renderer/assets/glossy_taps.json).
    #[arg(long, default_value = "glossy_taps.json")]
    out: PathBuf,
}

/// The starting grid of (core, footprint); then a finer one around each level's best.
const CORES: [f64; 3] = [0.12, 0.2, 0.3];
const FOOTPRINTS: [f64; 3] = [0.2, 0.3, 0.45];
/// Tail radii of the narrow levels, in median angles (glossy_fit::tail_medians for the others).
const TAILS: [f64; 3] = [1.5, 2.5, 4.0];
const BLENDS: [f64; 8] = [0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.35, 1.5];

struct Map {
    name: String,
    eq: Equirect,
}

fn rel_rms(got: &[DVec3], truth: &[DVec3]) -> f64 {
    let s: f64 = got
        .iter()
        .zip(truth)
        .map(|(g, t)| ((*g - *t).length() / t.length().max(1e-12)).powi(2))
        .sum();
    (s / got.len().max(1) as f64).sqrt()
}

/// Per map: the prefiltered values of `table` at `roughness` for each direction, through the GPU.
fn measure(
    ctx: &Context,
    ibls: &mut [(Ibl, renderer::environment::Environment)],
    table: &GlossyTable,
    dirs: &[DVec3],
    roughness: &[f64],
) -> Result<Vec<Vec<DVec3>>> {
    let probes: Vec<_> = roughness.iter().flat_map(|&r| probes_of(dirs, r)).collect();
    let mut out = Vec::new();
    for (ibl, env) in ibls.iter_mut() {
        ibl.set_glossy_table(table)?;
        ctx.run_commands(|cmd| {
            // The glossy taps read the lights the irradiance pass extracts.
            convolve::record_irradiance(ctx, cmd, ibl);
            convolve::record_prefilter(ctx, cmd, ibl);
            Ok(())
        })?;
        let values = convolve::probe(ctx, env, ibl, &probes)?;
        out.push(
            values
                .iter()
                .map(|v| {
                    DVec3::new(
                        v.prefiltered[0] as f64,
                        v.prefiltered[1] as f64,
                        v.prefiltered[2] as f64,
                    )
                })
                .collect(),
        );
    }
    Ok(out)
}

pub fn run(args: FitGlossyArgs) -> Result<()> {
    if args.directions == 0 || args.width < 64 {
        bail!("--directions must be at least 1 and --width at least 64");
    }
    let t0 = std::time::Instant::now();
    let mut maps = Vec::new();
    for path in &args.env {
        let e = envmap::load_equirect(path)?;
        let mut factor = 1;
        while e.width / factor > args.width || e.width % factor != 0 || e.height % factor != 0 {
            factor += 1;
        }
        let name = path
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        maps.push(Map {
            name,
            eq: if factor > 1 {
                downsample_equirect(&e, factor)
            } else {
                e
            },
        });
    }
    let dirs = reference::fibonacci_sphere(args.directions);
    let levels: Vec<f64> = (1..GLOSSY_INDICES).map(glossy::index_roughness).collect();
    // Between-level roughnesses at a quarter, half and three quarters of each step.
    let between: Vec<f64> = (1..GLOSSY_INDICES - 1)
        .flat_map(|i| [0.25, 0.5, 0.75].map(|f| glossy::roughness_at_index(f64::from(i) + f)))
        .collect();
    eprintln!(
        "float64 lobes: {} maps x {} roughnesses x {} directions",
        maps.len(),
        levels.len() + between.len(),
        dirs.len()
    );
    let all: Vec<f64> = levels.iter().chain(&between).copied().collect();
    let truth: Vec<Vec<Vec<DVec3>>> = maps
        .iter()
        .map(|m| {
            let texels = reference::texels(&m.eq);
            let queries: Vec<(DVec3, f64)> = all
                .iter()
                .flat_map(|&r| dirs.iter().map(move |d| (*d, r)))
                .collect();
            use rayon::prelude::*;
            let v: Vec<DVec3> = queries
                .par_iter()
                .map(|q| reference::prefiltered_ggx_over(&texels, q.0, q.1))
                .collect();
            v.chunks(dirs.len()).map(|c| c.to_vec()).collect()
        })
        .collect();
    eprintln!("float64 lobes done in {:.0} s", t0.elapsed().as_secs_f64());
    let ctx = Context::new(&crate::context_desc())?;
    let mut ibls = Vec::new();
    for m in &maps {
        let env = environment_of(&ctx, &m.eq)?;
        let ibl = Ibl::new(&ctx, &env, IblDesc::default())?;
        ibls.push((ibl, env));
    }
    let result = fit(
        &ctx, &mut ibls, &maps, &dirs, &levels, &between, &truth, &args, t0,
    );
    for (ibl, env) in ibls {
        renderer::gpu::destroy(&ctx, ibl);
        renderer::gpu::destroy(&ctx, env);
    }
    result
}

/// (mean over maps, worst map) of the relative RMS per level of `table`.
fn level_errors(
    ctx: &Context,
    ibls: &mut [(Ibl, renderer::environment::Environment)],
    table: &GlossyTable,
    dirs: &[DVec3],
    levels: &[f64],
    truth: &[Vec<Vec<DVec3>>],
) -> Result<Vec<(f64, f64)>> {
    let got = measure(ctx, ibls, table, dirs, levels)?;
    Ok((0..levels.len())
        .map(|l| {
            let e: Vec<f64> = got
                .iter()
                .zip(truth)
                .map(|(g, t)| rel_rms(&g[l * dirs.len()..(l + 1) * dirs.len()], &t[l]))
                .collect();
            (
                e.iter().sum::<f64>() / e.len() as f64,
                e.iter().cloned().fold(0.0, f64::max),
            )
        })
        .collect())
}

#[allow(clippy::too_many_arguments)]
fn fit(
    ctx: &Context,
    ibls: &mut [(Ibl, renderer::environment::Environment)],
    maps: &[Map],
    dirs: &[DVec3],
    levels: &[f64],
    between: &[f64],
    truth: &[Vec<Vec<DVec3>>],
    args: &FitGlossyArgs,
    t0: std::time::Instant,
) -> Result<()> {
    eprintln!("cap tables");
    let caps: Vec<Vec<f32>> = levels
        .iter()
        .map(|&r| {
            let alpha = r * r;
            glossy_fit::cap_table(alpha, glossy_fit::median_angle(alpha))
        })
        .collect();
    let table_of = |params: &[(f64, f64, f64)], blend: f64, quadratic: u32| GlossyTable {
        generated_by: String::new(),
        blend,
        quadratic,
        levels: levels
            .iter()
            .zip(params)
            .enumerate()
            .map(|(k, (&r, &(c, f, t)))| {
                let tail = if glossy_fit::tail_medians(k as u32 + 1) > 0.0 {
                    t
                } else {
                    0.0
                };
                glossy_fit::level_with_caps(r, c, f, tail, caps[k].clone())
            })
            .collect(),
    };
    // Per level: the best (worst-map error, mean, core, footprint, tail) so far.
    type Best = (f64, f64, f64, f64, f64);
    let mut best: Vec<Best> = vec![(f64::MAX, f64::MAX, 0.2, 0.3, 2.5); levels.len()];
    let mut consider = |params: Vec<(f64, f64, f64)>, best: &mut Vec<Best>| -> Result<()> {
        let e = level_errors(ctx, ibls, &table_of(&params, 1.0, 0), dirs, levels, truth)?;
        for (l, ((mean, worst), (c, f, t))) in e.into_iter().zip(params).enumerate() {
            if worst < best[l].0 {
                best[l] = (worst, mean, c, f, t);
            }
        }
        Ok(())
    };
    for &t in &TAILS {
        for &c in &CORES {
            for &f in &FOOTPRINTS {
                consider(vec![(c, f, t); levels.len()], &mut best)?;
            }
        }
    }
    for step in [1.2f64, 1.08] {
        let centre: Vec<(f64, f64, f64)> = best.iter().map(|b| (b.2, b.3, b.4)).collect();
        for dc in [-1.0, 0.0, 1.0] {
            for df in [-1.0, 0.0, 1.0] {
                for dt in [-1.0, 0.0, 1.0] {
                    if dc == 0.0 && df == 0.0 && dt == 0.0 {
                        continue;
                    }
                    let p = centre
                        .iter()
                        .map(|&(c, f, t)| (c * step.powf(dc), f * step.powf(df), t * step.powf(dt)))
                        .collect();
                    consider(p, &mut best)?;
                }
            }
        }
    }
    eprintln!("levels fitted in {:.0} s", t0.elapsed().as_secs_f64());
    let params: Vec<(f64, f64, f64)> = best.iter().map(|b| (b.2, b.3, b.4)).collect();
    // The between-level weight's exponent: the worst map's error over every between point.
    let truth_between: Vec<Vec<Vec<DVec3>>> =
        truth.iter().map(|t| t[levels.len()..].to_vec()).collect();
    let mut between_errors = |table: &GlossyTable| -> Result<Vec<f64>> {
        let got = measure(ctx, ibls, table, dirs, between)?;
        Ok((0..between.len())
            .map(|k| {
                got.iter()
                    .zip(&truth_between)
                    .map(|(g, t)| rel_rms(&g[k * dirs.len()..(k + 1) * dirs.len()], &t[k]))
                    .fold(0.0, f64::max)
            })
            .collect())
    };
    let mut blend = (f64::MAX, 1.0, Vec::new());
    for &b in &BLENDS {
        let per_point = between_errors(&table_of(&params, b, 0))?;
        let worst = per_point.iter().cloned().fold(0.0, f64::max);
        eprintln!("blend {b}: worst between-level error {:.2}%", worst * 100.0);
        if worst < blend.0 {
            blend = (worst, b, per_point);
        }
    }
    // Then per step, the quadratic blend through three levels where its worst map is better
    // over the step's between points: it meets the lobe between levels more closely and passes
    // on more of the levels' own errors. (Through the step's levels and the one after instead of
    // the one before measured no better on any step.)
    let all_quadratic = between_errors(&table_of(&params, blend.1, !0))?;
    let mut quadratic = 0u32;
    let mut per_point = blend.2.clone();
    let worst = |e: &[f64]| e.iter().cloned().fold(0.0, f64::max);
    for step in 0..per_point.len() / 3 {
        let points = 3 * step..3 * step + 3;
        if worst(&all_quadratic[points.clone()]) < worst(&blend.2[points.clone()]) {
            quadratic |= 1 << (step + 1);
            per_point[points.clone()].copy_from_slice(&all_quadratic[points]);
        }
    }
    let names: Vec<&str> = maps.iter().map(|m| m.name.as_str()).collect();
    let mut table = table_of(&params, blend.1, quadratic);
    table.generated_by = format!(
        "arlight fit glossy --width {} --directions {} --env {}",
        args.width,
        args.directions,
        names.join(" ")
    );
    println!("level  roughness  core  footprint  tail  rel RMS mean  worst map");
    for (l, (lvl, b)) in table.levels.iter_mut().zip(&best).enumerate() {
        lvl.rms_worst = Some(b.0);
        lvl.rms_mean = Some(b.1);
        println!(
            "{:5}  {:9.3}  {:4.2}  {:9.3}  {:4.2}  {:11.2}%  {:8.2}%",
            l + 1,
            lvl.roughness,
            lvl.core,
            lvl.footprint,
            b.4,
            b.1 * 100.0,
            b.0 * 100.0
        );
    }
    println!(
        "between levels (blend exponent {}, quadratic steps {quadratic:#b}):",
        blend.1
    );
    let lookup = table.lookup();
    for (k, (r, e)) in between.iter().zip(&per_point).enumerate() {
        let kind = if lookup.is_quadratic(k as u32 / 3 + 1) {
            "quadratic"
        } else {
            "t^blend"
        };
        println!(
            "  roughness {r:.3}: worst map {:.2}% ({kind}; t^blend {:.2}%, quadratic {:.2}%)",
            e * 100.0,
            blend.2[k] * 100.0,
            all_quadratic[k] * 100.0
        );
    }
    crate::json::write(&args.out, &table)?;
    println!(
        "wrote {} in {:.0} s",
        args.out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
