//! The offline fit behind `split_sum::SplitSumFit` (lab): per node of the (n·v, roughness) grid,
//! the lookup direction factor `f` and roughness factor `s` that minimise the relative RMS error
//! of the white-metal split sum — the float64 prefiltered radiance at the corrected lookup times
//! A + B — against the float64 full GGX lobe integral, over views at that n·v on every map given.

use crate::convolve::glossy::{level_blend, GlossyTable, SpecularLookup};
use crate::convolve::reference::{self as r, Texel};
use crate::convolve::split_sum::SplitSumFit;
use crate::envmap::Equirect;
use glam::DVec3;
use rayon::prelude::*;

#[derive(Clone, Copy, Debug)]
pub struct FitSettings {
    /// Nodes per axis of the table.
    pub nodes: usize,
    /// Normals per map at which each node's views are taken.
    pub normals: usize,
    /// Below this roughness the lobes are too narrow for the fit's reduced maps: the node keeps
    /// the uncorrected lookup.
    pub min_roughness: f64,
    /// How the shader reads the glossy levels (the default: the shipped fitted layout): a lookup
    /// between two stored roughnesses is glossy.glsl's blend of them, and the fit models exactly
    /// that.
    pub lookup: SpecularLookup,
}

impl Default for FitSettings {
    fn default() -> Self {
        FitSettings {
            nodes: 8,
            normals: 8,
            min_roughness: 0.3,
            lookup: GlossyTable::shipped().lookup(),
        }
    }
}

/// One view of the fit: its map's texels, n, v and the full lobe integral there.
struct View {
    map: usize,
    n: DVec3,
    v: DVec3,
    truth: DVec3,
}

/// Fits the table on `maps` (use reduced maps: every candidate costs a pass over every texel).
pub fn fit(maps: &[Equirect], settings: &FitSettings, generated_by: &str) -> SplitSumFit {
    let texels: Vec<Vec<Texel>> = maps.iter().map(r::texels).collect();
    let n = settings.nodes;
    let normals = r::fibonacci_sphere(settings.normals);
    let cells: Vec<(usize, usize)> = (0..n).flat_map(|j| (0..n).map(move |i| (i, j))).collect();
    let fitted: Vec<(f64, f64, Option<f64>, Option<f64>)> = cells
        .par_iter()
        .map(|&(i, j)| {
            let n_dot_v = (i as f64 + 0.5) / n as f64;
            let roughness = (j as f64 + 0.5) / n as f64;
            let f0 = roughness.powi(4);
            if roughness < settings.min_roughness {
                return (f0, 1.0, None, None);
            }
            let views = views(maps, &normals, n_dot_v, roughness);
            let (a, b) = r::dfg_split_sum(n_dot_v, roughness, 1024);
            let lookup = settings.lookup;
            let error = |f: f64, s: f64| rms(&texels, &views, &lookup, roughness, a + b, f, s);
            let before = error(f0, 1.0);
            // A coarse grid, then two refinements around the best point.
            let mut best = (before, f0, 1.0);
            let consider = |f: f64, s: f64, best: &mut (f64, f64, f64)| {
                let (f, s) = (f.clamp(0.0, 1.0), s.clamp(0.3, 2.0));
                let e = error(f, s);
                if e < best.0 {
                    *best = (e, f, s);
                }
            };
            for fi in 0..=16 {
                for si in 0..=11 {
                    consider(fi as f64 / 16.0, 0.5 + si as f64 * 0.1, &mut best);
                }
            }
            for (df, ds) in [(1.0 / 32.0, 0.05), (1.0 / 64.0, 0.025)] {
                let (_, f, s) = best;
                for a in -1..=1 {
                    for b in -1..=1 {
                        consider(f + a as f64 * df, s + b as f64 * ds, &mut best);
                    }
                }
            }
            (best.1, best.2, Some(before), Some(best.0))
        })
        .collect();
    SplitSumFit {
        generated_by: generated_by.to_string(),
        nodes: n,
        f: fitted.iter().map(|c| c.0).collect(),
        roughness_scale: fitted.iter().map(|c| c.1).collect(),
        rms_before: fitted.iter().map(|c| c.2).collect(),
        rms_after: fitted.iter().map(|c| c.3).collect(),
    }
}

/// Views at `n_dot_v` around each normal on each map (the azimuth turns by the golden angle from
/// one normal to the next), with their float64 full-lobe truth.
fn views(maps: &[Equirect], normals: &[DVec3], n_dot_v: f64, roughness: f64) -> Vec<View> {
    let sin_v = (1.0 - n_dot_v * n_dot_v).sqrt();
    let mut out = Vec::new();
    for (m, e) in maps.iter().enumerate() {
        for (k, &n) in normals.iter().enumerate() {
            let up = if n.y.abs() < 0.9 { DVec3::Y } else { DVec3::X };
            let t0 = n.cross(up).normalize();
            let b0 = n.cross(t0);
            let phi = k as f64 * 2.399_963;
            let t = t0 * phi.cos() + b0 * phi.sin();
            let v = (n * n_dot_v + t * sin_v).normalize();
            let truth = r::ggx_lobe_integral(e, n, v, roughness, DVec3::ONE);
            out.push(View {
                map: m,
                n,
                v,
                truth,
            });
        }
    }
    out
}

/// The white-metal split sum's relative RMS error over `views` for lookup factors (f, s), the
/// lookup blending the two stored roughnesses around roughness · s as the shader does.
fn rms(
    texels: &[Vec<Texel>],
    views: &[View],
    lookup: &SpecularLookup,
    roughness: f64,
    dfg: f64,
    f: f64,
    s: f64,
) -> f64 {
    let (lo, hi, t) = level_blend((roughness * s).min(1.0), lookup);
    let sum: f64 = views
        .iter()
        .map(|w| {
            let mirror = (2.0 * w.n.dot(w.v) * w.n - w.v).normalize();
            let dir = mirror.lerp(w.n, f).normalize();
            let at =
                |level_roughness| r::prefiltered_ggx_over(&texels[w.map], dir, level_roughness);
            let blend = if t > 0.0 {
                at(lo) * (1.0 - t) + at(hi) * t
            } else {
                at(lo)
            };
            let p = blend * dfg;
            (p - w.truth).length_squared() / w.truth.length_squared().max(1e-24)
        })
        .sum();
    (sum / views.len() as f64).sqrt()
}
