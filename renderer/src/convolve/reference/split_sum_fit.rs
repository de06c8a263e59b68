//! The offline fit behind `split_sum::SplitSumFit` (lab): per node of the (n·v, roughness) grid,
//! the lookup direction factor `f`, roughness factor `s` and irradiance weight `w` that minimise
//! the relative RMS error of the white-metal split sum — mix(the float64 prefiltered radiance at
//! the corrected lookup, E(n)/π, w) times A + B — against the float64 full GGX lobe integral, over
//! views at that n·v on every map given. (f, s) are searched on a grid; for each candidate the
//! best w in [0, 1] is exact (the error is quadratic in it).

use crate::convolve::glossy::{level_weights, GlossyTable, SpecularLookup};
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
    /// E(n)/π: the prefilter at roughness 1 around n (D is constant there, the weight n·l).
    irradiance: DVec3,
}

/// One node's fit: its (f, s, w) and its error before (Filament's lookup) and after (None where
/// not fitted).
struct Node {
    f: f64,
    s: f64,
    w: f64,
    before: Option<f64>,
    after: Option<f64>,
}

/// Fits the table on `maps` (use reduced maps: every candidate costs a pass over every texel).
pub fn fit(maps: &[Equirect], settings: &FitSettings, generated_by: &str) -> SplitSumFit {
    let texels: Vec<Vec<Texel>> = maps.iter().map(r::texels).collect();
    let n = settings.nodes;
    let normals = r::fibonacci_sphere(settings.normals);
    // E(n)/π per map and normal: the same at every node.
    let irradiance: Vec<Vec<DVec3>> = texels
        .iter()
        .map(|t| {
            let at = |n: &DVec3| r::prefiltered_ggx_over(t, *n, 1.0);
            normals.iter().map(at).collect()
        })
        .collect();
    let cells: Vec<(usize, usize)> = (0..n).flat_map(|j| (0..n).map(move |i| (i, j))).collect();
    let fitted: Vec<Node> = cells
        .par_iter()
        .map(|&(i, j)| {
            let n_dot_v = (i as f64 + 0.5) / n as f64;
            let roughness = (j as f64 + 0.5) / n as f64;
            // Filament's pull of the lookup direction towards n: alpha².
            let filament_f = roughness.powi(4);
            if roughness < settings.min_roughness {
                return Node {
                    f: filament_f,
                    s: 1.0,
                    w: 0.0,
                    before: None,
                    after: None,
                };
            }
            let views = views(maps, &irradiance, &normals, n_dot_v, roughness);
            let (a, b) = r::dfg_split_sum(n_dot_v, roughness, 1024);
            let lookup = settings.lookup;
            let error = |f: f64, s: f64| rms(&texels, &views, &lookup, roughness, a + b, f, s);
            let before = error(filament_f, 1.0).unmixed;
            // A coarse grid, then two refinements around the best point: (error, f, s, w).
            let mut best = (before, filament_f, 1.0, 0.0);
            let consider = |f: f64, s: f64, best: &mut (f64, f64, f64, f64)| {
                let (f, s) = (f.clamp(0.0, 1.0), s.clamp(0.3, 2.0));
                let e = error(f, s);
                if e.mixed < best.0 {
                    *best = (e.mixed, f, s, e.w);
                }
            };
            for fi in 0..=16 {
                for si in 0..=11 {
                    consider(fi as f64 / 16.0, 0.5 + si as f64 * 0.1, &mut best);
                }
            }
            for (df, ds) in [(1.0 / 32.0, 0.05), (1.0 / 64.0, 0.025)] {
                let (_, f, s, _) = best;
                for a in -1..=1 {
                    for b in -1..=1 {
                        consider(f + a as f64 * df, s + b as f64 * ds, &mut best);
                    }
                }
            }
            Node {
                f: best.1,
                s: best.2,
                w: best.3,
                before: Some(before),
                after: Some(best.0),
            }
        })
        .collect();
    SplitSumFit {
        generated_by: generated_by.to_string(),
        nodes: n,
        f: fitted.iter().map(|c| c.f).collect(),
        roughness_scale: fitted.iter().map(|c| c.s).collect(),
        irradiance_weight: fitted.iter().map(|c| c.w).collect(),
        rms_before: fitted.iter().map(|c| c.before).collect(),
        rms_after: fitted.iter().map(|c| c.after).collect(),
    }
}

/// Views at `n_dot_v` around each normal on each map (the azimuth turns by the golden angle from
/// one normal to the next), with their float64 full-lobe truth and (from `irradiance`, per map
/// and normal) their irradiance.
fn views(
    maps: &[Equirect],
    irradiance: &[Vec<DVec3>],
    normals: &[DVec3],
    n_dot_v: f64,
    roughness: f64,
) -> Vec<View> {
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
                irradiance: irradiance[m][k],
            });
        }
    }
    out
}

/// The split sum's error over a node's views for one lookup (f, s).
struct Candidate {
    /// Relative RMS with no irradiance mixed in (w = 0), and with the best weight `w` in [0, 1].
    unmixed: f64,
    mixed: f64,
    w: f64,
}

/// The white-metal split sum's relative RMS error over `views` for lookup factors (f, s), the
/// lookup blending the two stored roughnesses around roughness · s as the shader does, without
/// and with the best irradiance weight. With u the error of the lookup alone and g = (A + B)(E/π −
/// lookup) per view, the error at weight w is Σ |u + w g|² / |truth|², least at w = −Σ u·g /
/// |truth|² over Σ |g|² / |truth|².
fn rms(
    texels: &[Vec<Texel>],
    views: &[View],
    lookup: &SpecularLookup,
    roughness: f64,
    dfg: f64,
    f: f64,
    s: f64,
) -> Candidate {
    let terms: Vec<(DVec3, DVec3, f64)> = views
        .iter()
        .map(|view| {
            let prefiltered =
                |d: DVec3, level| r::prefiltered_ggx_over(&texels[view.map], d, level);
            let at = lookup_radiance(prefiltered, view.n, view.v, roughness, (f, s), lookup);
            let u = at * dfg - view.truth;
            let g = (view.irradiance - at) * dfg;
            (u, g, 1.0 / view.truth.length_squared().max(1e-24))
        })
        .collect();
    let (ug, gg) = terms.iter().fold((0.0, 0.0), |(ug, gg), (u, g, k)| {
        (ug + u.dot(*g) * k, gg + g.length_squared() * k)
    });
    let w = if gg > 0.0 {
        (-ug / gg).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mean = |w: f64| {
        let sum: f64 = terms
            .iter()
            .map(|(u, g, k)| (*u + *g * w).length_squared() * k)
            .sum();
        (sum / views.len() as f64).sqrt()
    };
    Candidate {
        unmixed: mean(0.0),
        mixed: mean(w),
        w,
    }
}

/// ibl.glsl's ibl_specular_lookup in float64: `prefiltered(direction, stored roughness)` read in
/// direction mix(r, n, f) at roughness · s, blending the two stored roughnesses of `lookup`'s
/// layout around it as glossy.glsl does.
pub fn lookup_radiance(
    prefiltered: impl Fn(DVec3, f64) -> DVec3,
    n: DVec3,
    v: DVec3,
    roughness: f64,
    (f, s): (f64, f64),
    lookup: &SpecularLookup,
) -> DVec3 {
    let dir = (2.0 * n.dot(v) * n - v).normalize().lerp(n, f).normalize();
    level_weights((roughness * s).min(1.0), lookup)
        .iter()
        .filter(|(_, w)| *w != 0.0)
        .map(|&(r, w)| prefiltered(dir, r) * w)
        .sum()
}

/// ibl.glsl's ibl_split_sum_radiance in float64: `lookup_radiance` at `table`'s (f, s), mixed with
/// the irradiance E(n)/π by its w (what the split sum multiplies by F0·A + B).
pub fn split_sum_radiance(
    prefiltered: impl Fn(DVec3, f64) -> DVec3,
    irradiance: DVec3,
    n: DVec3,
    v: DVec3,
    roughness: f64,
    table: &SplitSumFit,
    lookup: &SpecularLookup,
) -> DVec3 {
    let (f, s, w) = table.at(n.dot(v).clamp(1e-4, 1.0), roughness);
    lookup_radiance(prefiltered, n, v, roughness, (f, s), lookup).lerp(irradiance, w)
}

/// The views of the GPU test `specular::split_sum_against_the_full_ggx_lobe`, as (n, v,
/// roughness): 12 spread normals, a view 30° and one 70° off each in a plane through n, each at
/// roughness 0.4, 0.6 and 0.8.
pub fn test_views() -> Vec<(DVec3, DVec3, f64)> {
    let mut cases = Vec::new();
    for n in r::fibonacci_sphere(12) {
        let t = n
            .cross(if n.y.abs() < 0.9 { DVec3::Y } else { DVec3::X })
            .normalize();
        for angle in [30f64, 70.0] {
            let (sin, cos) = angle.to_radians().sin_cos();
            let v = (n * cos + t * sin).normalize();
            for roughness in [0.4, 0.6, 0.8] {
                cases.push((n, v, roughness));
            }
        }
    }
    cases
}

/// The white-metal split sum of `table` on `map` against the float64 full lobe at `test_views`,
/// in float64 (exact prefiltered levels, the shader's blend between two of `lookup`'s stored
/// roughnesses): relative RMS over the views at n·v ≥ 0.5 (30°) and below (70°).
pub fn test_views_error(
    map: &Equirect,
    table: &SplitSumFit,
    lookup: &SpecularLookup,
) -> (f64, f64) {
    let texels = r::texels(map);
    let errors: Vec<(bool, f64)> = test_views()
        .par_iter()
        .map(|&(n, v, roughness)| {
            let n_dot_v = n.dot(v);
            let truth = r::ggx_lobe_integral(map, n, v, roughness, DVec3::ONE);
            let (a, b) = r::dfg_split_sum(n_dot_v, roughness, 1024);
            let prefiltered = |d: DVec3, level| r::prefiltered_ggx_over(&texels, d, level);
            let irradiance = r::prefiltered_ggx_over(&texels, n, 1.0);
            let split = split_sum_radiance(prefiltered, irradiance, n, v, roughness, table, lookup);
            let e = (split * (a + b) - truth).length() / truth.length().max(1e-24);
            (n_dot_v < 0.5, e)
        })
        .collect();
    let rms = |grazing: bool| {
        let e: Vec<f64> = errors
            .iter()
            .filter(|x| x.0 == grazing)
            .map(|x| x.1)
            .collect();
        (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt()
    };
    (rms(false), rms(true))
}
