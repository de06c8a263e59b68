//! `arlight fit split-sum`: the offline fit of the split sum's view-dependent correction
//! (renderer::convolve::split_sum_fit), written as the table the renderer ships.

use anyhow::{bail, Result};
use renderer::envmap::{self, Equirect};
use renderer::reference::split_sum_fit::{self, FitSettings};
use renderer::shadow_reference::downsample_equirect;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct FitSplitSumArgs {
    /// Equirect maps to fit on (the table ships fitted on every map of ../shared/data/env).
    #[arg(long, num_args = 1.., required = true)]
    env: Vec<PathBuf>,
    /// Each map is reduced by this factor first (every candidate is a pass over every texel).
    #[arg(long, default_value_t = 8)]
    reduce: usize,
    /// Normals per map at which each node's views are taken.
    #[arg(long, default_value_t = 8)]
    normals: usize,
    /// Nodes per axis of the (n·v, roughness) table.
    #[arg(long, default_value_t = 8)]
    nodes: usize,
    /// Where the table goes (the shipped one: renderer/assets/split_sum_fit.json).
    #[arg(long, default_value = "split_sum_fit.json")]
    out: PathBuf,
    /// After the fit, each map reduced by this factor is checked at the GPU test's views (0: no
    /// check).
    #[arg(long, default_value_t = 2)]
    check_reduce: usize,
}

pub fn run(args: FitSplitSumArgs) -> Result<()> {
    if args.nodes < 2 || args.normals == 0 || args.reduce == 0 {
        bail!("--nodes must be at least 2, --normals and --reduce at least 1");
    }
    let t0 = std::time::Instant::now();
    let mut maps: Vec<Equirect> = Vec::new();
    let mut names = Vec::new();
    let mut checked = Vec::new();
    for path in &args.env {
        let e = envmap::load_equirect(path)?;
        names.push(file_name(path));
        maps.push(reduced(&e, path, args.reduce, "--reduce")?);
        if args.check_reduce > 0 {
            checked.push(reduced(&e, path, args.check_reduce, "--check-reduce")?);
        }
    }
    let settings = FitSettings {
        nodes: args.nodes,
        normals: args.normals,
        ..FitSettings::default()
    };
    let generated_by = format!(
        "arlight fit split-sum --reduce {} --normals {} --nodes {} --env {} (the fitted glossy layout)",
        args.reduce,
        args.normals,
        args.nodes,
        names.join(" "),
    );
    let table = split_sum_fit::fit(&maps, &settings, &generated_by);
    let n = table.nodes;
    println!(
        "relative RMS of the white-metal split sum against the full GGX lobe, before → after:"
    );
    for j in (0..n).rev() {
        let r = (j as f64 + 0.5) / n as f64;
        let row: Vec<String> = (0..n)
            .map(|i| {
                let k = j * n + i;
                match (table.rms_before[k], table.rms_after[k]) {
                    (Some(b), Some(a)) => format!("{:5.1}→{:5.1}%", b * 100.0, a * 100.0),
                    _ => "  not fitted".to_string(),
                }
            })
            .collect();
        println!("  roughness {r:.3}: {}", row.join(" "));
    }
    let nv: Vec<String> = (0..n)
        .map(|i| format!("{:>12.3}", (i as f64 + 0.5) / n as f64))
        .collect();
    println!("  n·v:             {}", nv.join(""));
    println!("irradiance weight w (shading mixes the lookup with E(n)/π by it):");
    for j in (0..n).rev() {
        let row: Vec<String> = (0..n)
            .map(|i| format!("{:>12.2}", table.irradiance_weight[j * n + i]))
            .collect();
        println!(
            "  roughness {:.3}:{}",
            (j as f64 + 0.5) / n as f64,
            row.join("")
        );
    }
    crate::json::write(&args.out, &table)?;
    println!(
        "wrote {} in {:.0} s",
        args.out.display(),
        t0.elapsed().as_secs_f64()
    );
    if args.check_reduce > 0 {
        let t1 = std::time::Instant::now();
        check(&args, &checked, &table, &settings)?;
        println!("checked in {:.0} s", t1.elapsed().as_secs_f64());
    }
    Ok(())
}

/// The fitted table against Filament's lookup on every map, at the views of the GPU test
/// (`split_sum_fit::test_views`), in float64.
fn check(
    args: &FitSplitSumArgs,
    maps: &[Equirect],
    table: &renderer::convolve::split_sum::SplitSumFit,
    settings: &FitSettings,
) -> Result<()> {
    let uncorrected = renderer::convolve::split_sum::SplitSumFit::uncorrected(table.nodes);
    println!(
        "at the GPU test's views (12 normals, roughness 0.4, 0.6, 0.8), maps reduced {}x, float64: relative RMS at 30° / 70° views",
        args.check_reduce
    );
    println!(
        "  {:<20} {:>17} {:>17}",
        "map", "Filament's lookup", "fitted"
    );
    for (path, e) in args.env.iter().zip(maps) {
        let before = split_sum_fit::test_views_error(e, &uncorrected, &settings.lookup);
        let after = split_sum_fit::test_views_error(e, table, &settings.lookup);
        let name = file_name(path);
        println!(
            "  {name:<20} {:>7.1}% / {:>5.1}% {:>7.1}% / {:>5.1}%",
            before.0 * 100.0,
            before.1 * 100.0,
            after.0 * 100.0,
            after.1 * 100.0
        );
    }
    Ok(())
}

/// `e` (loaded from `path`) reduced `reduce` times (`flag` names the option in the error).
fn reduced(e: &Equirect, path: &std::path::Path, reduce: usize, flag: &str) -> Result<Equirect> {
    if !e.width.is_multiple_of(reduce) || !e.height.is_multiple_of(reduce) {
        bail!(
            "{}: {}x{} is not divisible by {flag} {reduce}",
            path.display(),
            e.width,
            e.height
        );
    }
    Ok(downsample_equirect(e, reduce))
}

fn file_name(path: &std::path::Path) -> String {
    path.file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
}
