//! Float64 ground truth on the CPU: direction conventions, exact solid angles, irradiance by
//! direct summation, tone mapping and the split-sum environment BRDF. Every GPU stage is tested
//! against these functions, so they favour clarity and accuracy over speed.
//!
//! # Conventions (the GLSL side uses exactly these)
//! - World: right-handed, +Y up (glTF), metres.
//! - Equirect maps: see [`crate::envmap`]. θ = π·v from +Y, φ = 2π·(u − 0.5),
//!   d = (sinθ·sinφ, cosθ, −sinθ·cosφ); row 0 at the top; texel centres at ((j+½)/W, (i+½)/H).
//! - Cube maps: faces in Vulkan order 0..5 = +X, −X, +Y, −Y, +Z, −Z, oriented by the Vulkan spec's
//!   "Cube Map Face Selection" table. Face coordinates (s, t) ∈ [0,1]², u = 2s − 1, v = 2t − 1,
//!   unnormalised directions:
//!   +X (1, −v, −u); −X (−1, −v, u); +Y (u, 1, v); −Y (u, −1, −v); +Z (u, −v, 1); −Z (−u, −v, −1).
//!   Texel (column i, row j) of an N×N face has its centre at s = (i+½)/N, t = (j+½)/N.
//!   Direction → face: the largest |component| (ties: x, then y, then z, so it is deterministic;
//!   the Vulkan spec leaves ties to the implementation), then the table inverted.
//! - "Irradiance" means E(n)/π = (1/π)∫ L(ω) max(0, ω·n) dω: the radiance leaving a white
//!   Lambertian surface, so a constant environment L gives exactly L.

use std::f64::consts::PI;

use glam::DVec3;

use crate::envmap::Equirect;

/// The conventions every stage shares, with the float64 references that use them; the colour
/// curves, the split-sum BRDF table and the texel walk the runtime uses too.
pub use crate::color::{srgb_decode, srgb_encode};
pub use crate::convolve::dfg::{dfg_lut, dfg_split_sum, ggx_d, smith_ggx_correlated_v};
pub use crate::directions::*;
pub use crate::envmap::for_each_texel;

/// Bilinear equirect lookup exactly as the GPU equirect→cube shader does it with texelFetch:
/// x = u·W − 0.5, y = v·H − 0.5, x0 = ⌊x⌋, y0 = ⌊y⌋, fx = x − x0, fy = y − y0; columns wrap
/// modulo W (the φ seam), rows clamp to [0, H−1] (the poles); the four texels are lerped.
pub fn sample_equirect_bilinear(e: &Equirect, d: DVec3) -> DVec3 {
    let (u, v) = equirect_uv(d);
    let x = u * e.width as f64 - 0.5;
    let y = v * e.height as f64 - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let w = e.width as i64;
    let h = e.height as i64;
    let col0 = (x0 as i64).rem_euclid(w) as usize;
    let col1 = (x0 as i64 + 1).rem_euclid(w) as usize;
    let row0 = (y0 as i64).clamp(0, h - 1) as usize;
    let row1 = (y0 as i64 + 1).clamp(0, h - 1) as usize;
    let texel = |row: usize, col: usize| DVec3::from(e.texel(row, col).map(f64::from));
    let top = texel(row0, col0).lerp(texel(row0, col1), fx);
    let bottom = texel(row1, col0).lerp(texel(row1, col1), fx);
    top.lerp(bottom, fy)
}

// ---------------------------------------------------------------------------------------------
// Diffuse irradiance

/// One texel of the map ready for the irradiance sum: its centre direction times its exact solid
/// angle, and its radiance.
struct WeightedTexel {
    dir_omega: DVec3,
    radiance: DVec3,
}

fn weighted_texels(e: &Equirect) -> Vec<WeightedTexel> {
    let mut out = Vec::with_capacity(e.width * e.height);
    for row in 0..e.height {
        let omega = equirect_texel_solid_angle(e.width, e.height, row);
        for col in 0..e.width {
            out.push(WeightedTexel {
                dir_omega: e.texel_dir(row, col) * omega,
                radiance: DVec3::from(e.texel(row, col).map(f64::from)),
            });
        }
    }
    out
}

/// Normals summed together in one pass over the texels: the texel array (25 MB at 1024×512) is
/// then streamed from memory once per `TILE` normals instead of once per normal.
const TILE: usize = 8;

/// E(n)/π for up to `TILE` normals, as a normalised direct sum over every texel:
/// Σ L_k·w_k / Σ w_k with w_k = max(0, d_k·n)·Ω_k (d_k the texel centre, Ω_k its exact solid
/// angle). Σ w_k is the quadrature of ∫max(0, ω·n)dω = π; dividing by it instead of π makes a
/// constant map come out exact for every normal (the plain sum is off by O(h²), up to 4.7e-6 at
/// 1024×512 (n = ±Y), from the midpoint rule and the horizon cutting through texels), and changes
/// any other map's result by no more than that.
fn irradiance_tile(texels: &[WeightedTexel], normals: &[DVec3]) -> Vec<DVec3> {
    assert!(normals.len() <= TILE);
    let mut n = [DVec3::ZERO; TILE];
    for (dst, src) in n.iter_mut().zip(normals) {
        *dst = src.normalize();
    }
    let mut sum = [DVec3::ZERO; TILE];
    let mut weight = [0.0f64; TILE];
    for t in texels {
        for ((n, sum), weight) in n.iter().zip(&mut sum).zip(&mut weight) {
            let w = t.dir_omega.dot(*n).max(0.0);
            *sum += t.radiance * w;
            *weight += w;
        }
    }
    (0..normals.len()).map(|k| sum[k] / weight[k]).collect()
}

/// Float64 GGX-prefiltered radiance in direction `r` (n = v = r, Karis 2013), over every texel of
/// the map: sum L D(h) (r.l) dw / sum D(h) (r.l) dw with h = normalize(r + l): the integral that the
/// prefiltered specular cube stores at perceptual roughness `roughness` (alpha = roughness^2).
pub fn prefiltered_ggx(e: &Equirect, r: DVec3, roughness: f64) -> DVec3 {
    let alpha = (roughness * roughness).max(1e-4);
    let (mut num, mut den) = (DVec3::ZERO, 0.0);
    for_each_texel(e, |l, omega, radiance| {
        let w = prefilter_weight(r, l, omega, alpha);
        num += radiance * w;
        den += w;
    });
    if den > 0.0 {
        num / den
    } else {
        DVec3::ZERO
    }
}

/// `prefiltered_ggx` over texels gathered once (`texels`): for callers that evaluate it many
/// times on one map.
pub fn prefiltered_ggx_over(texels: &[Texel], r: DVec3, roughness: f64) -> DVec3 {
    let alpha = (roughness * roughness).max(1e-4);
    let (mut num, mut den) = (DVec3::ZERO, 0.0);
    for t in texels {
        let w = prefilter_weight(r, t.dir, t.omega, alpha);
        num += t.radiance * w;
        den += w;
    }
    if den > 0.0 {
        num / den
    } else {
        DVec3::ZERO
    }
}

/// The weight of light from `l` (solid angle `omega`) in the prefiltered lobe around `r`:
/// D(r·h) (r·l) dw, 0 behind r.
fn prefilter_weight(r: DVec3, l: DVec3, omega: f64, alpha: f64) -> f64 {
    let r_dot_l = r.dot(l);
    if r_dot_l > 0.0 {
        ggx_d(r.dot((r + l).normalize()), alpha) * r_dot_l * omega
    } else {
        0.0
    }
}

/// One texel of an equirect map: its direction, exact solid angle and radiance.
#[derive(Clone, Copy, Debug)]
pub struct Texel {
    pub dir: DVec3,
    pub omega: f64,
    pub radiance: DVec3,
}

/// Every texel of `e`, row by row.
pub fn texels(e: &Equirect) -> Vec<Texel> {
    let mut out = Vec::with_capacity(e.width * e.height);
    for_each_texel(e, |dir, omega, radiance| {
        out.push(Texel {
            dir,
            omega,
            radiance,
        })
    });
    out
}

/// Float64 single-scattering GGX specular reflection at (n, v): the full lobe integral
/// sum_texels L(l) D(h) V(n.v, n.l) F(v.h) (n.l) dw over every texel of the map, with Smith
/// height-correlated V and Schlick's Fresnel from `f0` (alpha = roughness^2). What the split sum
/// (prefiltered radiance times F0 A + B) approximates.
pub fn ggx_lobe_integral(e: &Equirect, n: DVec3, v: DVec3, roughness: f64, f0: DVec3) -> DVec3 {
    let alpha = (roughness * roughness).max(1e-4);
    let n_dot_v = n.dot(v).max(1e-4);
    let mut sum = DVec3::ZERO;
    for_each_texel(e, |l, omega, radiance| {
        let n_dot_l = n.dot(l);
        if n_dot_l > 0.0 {
            let h = (v + l).normalize();
            let f = f0 + (DVec3::ONE - f0) * (1.0 - v.dot(h).clamp(0.0, 1.0)).powi(5);
            let w = ggx_d(n.dot(h).max(0.0), alpha)
                * smith_ggx_correlated_v(n_dot_v, n_dot_l, alpha)
                * n_dot_l
                * omega;
            sum += radiance * f * w;
        }
    });
    sum
}

/// Direction pairs `2 eps` radians apart straddling every cube-face edge (16 per edge), flattened
/// (pair k is entries 2k and 2k+1): the probes of the seam metric.
pub fn cube_edge_pairs(eps: f64) -> Vec<DVec3> {
    let mut dirs = Vec::new();
    for face in 0..6 {
        for k in 0..16 {
            let t = (k as f64 + 0.5) / 16.0;
            for (s0, t0) in [(0.0, t), (1.0, t), (t, 0.0), (t, 1.0)] {
                let d = cube_dir(face, s0, t0);
                let out = (d - cube_dir(face, 0.5, 0.5)).normalize();
                let tangent = (out - d * d.dot(out)).normalize();
                dirs.push((d - tangent * eps).normalize());
                dirs.push((d + tangent * eps).normalize());
            }
        }
    }
    dirs
}

/// The seam metric: the largest relative jump |a - b| / |(a + b)/2| between the values at the two
/// directions of each `cube_edge_pairs` pair.
pub fn largest_jump(values: &[DVec3]) -> f64 {
    values
        .chunks(2)
        .filter(|p| p.len() == 2)
        .map(|p| (p[0] - p[1]).length() / (0.5 * (p[0] + p[1])).length().max(1e-12))
        .fold(0.0, f64::max)
}

/// `prefiltered_ggx` for many (direction, roughness) pairs, on every core.
pub fn prefiltered_ggx_many(e: &Equirect, queries: &[(DVec3, f64)]) -> Vec<DVec3> {
    use rayon::prelude::*;
    queries
        .par_iter()
        .map(|q| prefiltered_ggx(e, q.0, q.1))
        .collect()
}

/// Exact (1/pi) * integral of max(0, n.w) over the spherical polygon with great-circle edges through
/// the unit directions `poly` (either winding): Lambert's formula after clipping to the horizon of
/// `n`. The float64 twin of lambert.glsl, used for the all-faces diffuse.
pub fn polygon_form_factor(n: DVec3, poly: &[DVec3]) -> f64 {
    let h: Vec<f64> = poly.iter().map(|v| n.dot(*v)).collect();
    let mut clipped = Vec::with_capacity(poly.len() + 1);
    for i in 0..poly.len() {
        let j = (i + 1) % poly.len();
        if h[i] >= 0.0 {
            clipped.push(poly[i]);
        }
        if (h[i] >= 0.0) != (h[j] >= 0.0) {
            let t = h[i] / (h[i] - h[j]);
            clipped.push(poly[i].lerp(poly[j], t).normalize());
        }
    }
    let mut sum = 0.0;
    for i in 0..clipped.len() {
        let (a, b) = (clipped[i], clipped[(i + 1) % clipped.len()]);
        let c = a.cross(b);
        let s = c.length();
        if s > 0.0 {
            sum += s.atan2(a.dot(b)) * n.dot(c) / s;
        }
    }
    sum.abs() / (2.0 * PI)
}

/// The four corners (unit directions, in order) of patch (`i`, `j`) of a face split into `k` x `k`.
pub fn cube_patch_corners(face: usize, k: usize, i: usize, j: usize) -> [DVec3; 4] {
    let c = |a: usize, b: usize| cube_dir(face, a as f64 / k as f64, b as f64 / k as f64);
    [c(i, j), c(i + 1, j), c(i + 1, j + 1), c(i, j + 1)]
}

/// Cube texel (`face`, column `i`, row `j`) of an `n`x`n` face resampled from `e`: the mean of
/// `ss`x`ss` bilinear taps at evenly spread points of the texel (what equirect_to_cube.comp does).
pub fn cube_texel_from_equirect(
    e: &Equirect,
    face: usize,
    n: usize,
    i: usize,
    j: usize,
    ss: usize,
) -> DVec3 {
    let mut acc = DVec3::ZERO;
    for sj in 0..ss {
        for si in 0..ss {
            let s = (i as f64 + (si as f64 + 0.5) / ss as f64) / n as f64;
            let t = (j as f64 + (sj as f64 + 0.5) / ss as f64) / n as f64;
            acc += sample_equirect_bilinear(e, cube_dir(face, s, t));
        }
    }
    acc / (ss * ss) as f64
}

/// Diffuse irradiance E(n)/π of the full-resolution map for a unit normal `n`
/// (see [`irradiance_tile`] for the exact sum).
pub fn irradiance(e: &Equirect, n: DVec3) -> DVec3 {
    irradiance_tile(&weighted_texels(e), &[n])[0]
}

/// [`irradiance`] for many normals, on all cores. Bit-identical to calling [`irradiance`] per
/// normal (each normal's sum runs over the texels in the same order).
pub fn irradiance_many(e: &Equirect, normals: &[DVec3]) -> Vec<DVec3> {
    let texels = weighted_texels(e);
    parallel_chunks(normals, TILE, |chunk| {
        chunk
            .chunks(TILE)
            .flat_map(|tile| irradiance_tile(&texels, tile))
            .collect()
    })
}

/// Runs `f` on contiguous chunks of `items` (lengths a multiple of `align`, except the last) on
/// rayon's pool and concatenates the results in order.
fn parallel_chunks<I: Sync, O: Send>(
    items: &[I],
    align: usize,
    f: impl Fn(&[I]) -> Vec<O> + Sync + Send,
) -> Vec<O> {
    use rayon::prelude::*;
    items.par_chunks(align.max(1)).flat_map_iter(f).collect()
}

/// `n` well-spread unit directions: the Fibonacci (golden-angle) spiral, equal-area bands in y.
pub fn fibonacci_sphere(n: usize) -> Vec<DVec3> {
    let golden_angle = PI * (3.0 - 5.0f64.sqrt());
    (0..n)
        .map(|i| {
            let y = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
            let r = (1.0 - y * y).max(0.0).sqrt();
            let (sin_p, cos_p) = (golden_angle * i as f64).sin_cos();
            DVec3::new(r * cos_p, y, r * sin_p)
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Display

/// Khronos PBR Neutral tone mapper, per its specification (KhronosGroup/ToneMapping,
/// PBR_Neutral/README.md). Input: non-negative linear Rec. 709; output: linear Rec. 709 in [0, 1].
/// F90 = 0.04, Ks = 0.8 − F90 (start of highlight compression), Kd = 0.15 (desaturation speed).
pub fn pbr_neutral(rgb: DVec3) -> DVec3 {
    const F90: f64 = 0.04;
    const KS: f64 = 0.8 - F90;
    const KD: f64 = 0.15;
    // Offset f: removes the F90 Fresnel floor from dark colours; the quadratic x − x²/(4·F90)
    // below 2·F90 meets F90 there with zero slope, and keeps black black.
    let x = rgb.min_element();
    let f = if x <= 2.0 * F90 {
        x - x * x / (4.0 * F90)
    } else {
        F90
    };
    let c = rgb - DVec3::splat(f);
    let p = c.max_element();
    if p <= KS {
        return c;
    }
    // Highlight compression of the peak to p_n < 1, then desaturation towards the grey of the
    // compressed peak (g = 1 keeps the hue, g → 0 whitens). The spec mixes towards [p_n, p_n, p_n],
    // not white, so the largest channel of the output is exactly p_n.
    let p_n = 1.0 - (1.0 - KS) * (1.0 - KS) / (p + 1.0 - 2.0 * KS);
    let g = 1.0 / (KD * (p - p_n) + 1.0);
    c * (p_n / p * g) + DVec3::splat(p_n * (1.0 - g))
}

/// (1/π)∫_{cap ∩ H²} (ω·n) dω exactly, for the cap of directions from `p` that hit the sphere,
/// n = +Y: the fraction of a constant environment's irradiance the sphere blocks.
///
/// Derivation. ∫ (ω·n) dω over a region of the upper hemisphere is the area of its orthographic
/// projection onto the plane ⟂ n (the unit disk). Put the centre direction at angle β from n
/// (the seed's ω) in the x–n plane; the cap's boundary circle (centre cos α·axis, radius sin α)
/// projects to an ellipse with centre x_c = sin β cos α and semi-axes a_x = sin α cos β (along x)
/// and a_y = sin α.
/// - β + α ≤ 90°: the cap is above the horizon and projects onto the whole ellipse,
///   area π sin²α cos β: eq. (3).
/// - β − α ≥ 90°: the cap is below the horizon: 0.
/// - Otherwise the cap crosses the horizon. On the horizon (|ω| = 1 in the disk) the cap is
///   x ≥ x₀ = cos α / sin β, and the ellipse touches the unit circle at x = x₀. The projected
///   region is bounded by the part of the ellipse on the zenith side of x = x₀ and by the unit
///   circle for x ≥ x₀, so its area is
///   a_x a_y [π − acos u + u√(1 − u²)] + [acos x₀ − x₀√(1 − x₀²)], u = (x₀ − x_c)/a_x = cot α cot β
///   (the first term an ellipse segment with signed a_x: for β > 90° it subtracts the part of
///   the disk segment that lies outside the cap; the second the unit disk's segment x ≥ x₀).
///   Both terms are continuous at the case boundaries (u = x₀ = 1 at β + α = 90°).
///
/// Inside or on the sphere (d ≤ r) every ray is blocked: 1.
pub fn cap_cosine_integral_clipped(p: DVec3, centre: DVec3, radius: f64) -> f64 {
    let v = centre - p;
    let d2 = v.length_squared();
    if d2 <= radius * radius {
        return 1.0;
    }
    let d = d2.sqrt();
    let sin_a = radius / d;
    let sin2_a = radius * radius / d2;
    let cos_a = (1.0 - sin2_a).sqrt();
    let cos_b = v.dot(DVec3::Y) / d;
    if cos_b >= sin_a {
        return cos_b * sin2_a;
    }
    if cos_b <= -sin_a {
        return 0.0;
    }
    // Crossing the horizon: sin β > cos α ≥ 0, so sin β > 0.
    let sin_b = (v - DVec3::Y * v.dot(DVec3::Y)).length() / d;
    let x0 = (cos_a / sin_b).clamp(-1.0, 1.0);
    let u = (cos_a * cos_b / (sin_a * sin_b)).clamp(-1.0, 1.0);
    let ellipse = sin2_a * cos_b * (PI - u.acos() + u * (1.0 - u * u).sqrt());
    let disk = x0.acos() - x0 * (1.0 - x0 * x0).sqrt();
    ((ellipse + disk) / PI).clamp(0.0, 1.0)
}

pub mod glossy_fit;
pub mod split_sum_fit;

#[cfg(test)]
mod tests;
