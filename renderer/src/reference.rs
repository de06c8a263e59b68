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

// ---------------------------------------------------------------------------------------------
// Cube maps

/// The unit direction through face coordinates (`s`, `t`) ∈ [0,1]² of cube `face` (0..5).
pub fn cube_dir(face: usize, s: f64, t: f64) -> DVec3 {
    let u = 2.0 * s - 1.0;
    let v = 2.0 * t - 1.0;
    // Vulkan spec, "Cube Map Face Selection": each face's (sc, tc, ma) solved for the direction.
    let d = match face {
        0 => DVec3::new(1.0, -v, -u),
        1 => DVec3::new(-1.0, -v, u),
        2 => DVec3::new(u, 1.0, v),
        3 => DVec3::new(u, -1.0, -v),
        4 => DVec3::new(u, -v, 1.0),
        5 => DVec3::new(-u, -v, -1.0),
        _ => panic!("cube face {face} out of range 0..6"),
    };
    d.normalize()
}

/// The unit direction through the centre of texel (column `i`, row `j`) of an `n`×`n` face.
pub fn cube_texel_dir(face: usize, n: usize, i: usize, j: usize) -> DVec3 {
    let s = (i as f64 + 0.5) / n as f64;
    let t = (j as f64 + 0.5) / n as f64;
    cube_dir(face, s, t)
}

/// The face and face coordinates (s, t) ∈ [0,1]² a (non-zero) direction hits; the inverse of
/// [`cube_dir`]. Ties between axes go to x, then y, then z.
pub fn dir_to_cube(d: DVec3) -> (usize, f64, f64) {
    let a = d.abs();
    // Vulkan spec table: (face, sc, tc, ma) by major axis and sign.
    let (face, sc, tc, ma) = if a.x >= a.y && a.x >= a.z {
        if d.x >= 0.0 {
            (0, -d.z, -d.y, a.x)
        } else {
            (1, d.z, -d.y, a.x)
        }
    } else if a.y >= a.z {
        if d.y >= 0.0 {
            (2, d.x, d.z, a.y)
        } else {
            (3, d.x, -d.z, a.y)
        }
    } else if d.z >= 0.0 {
        (4, d.x, -d.y, a.z)
    } else {
        (5, -d.x, -d.y, a.z)
    };
    let s = 0.5 * (sc / ma + 1.0);
    let t = 0.5 * (tc / ma + 1.0);
    (face, s, t)
}

/// The exact solid angle of texel (`i`, `j`) of an `n`×`n` cube face (the same on every face).
///
/// On the face plane at distance 1, dω = dx·dy/(1 + x² + y²)^{3/2}, whose antiderivative is
/// A(x, y) = atan2(x·y, √(x² + y² + 1)); the texel [x0,x1]×[y0,y1] then has
/// Ω = A(x0,y0) − A(x0,y1) − A(x1,y0) + A(x1,y1).
pub fn cube_texel_solid_angle(n: usize, i: usize, j: usize) -> f64 {
    fn area(x: f64, y: f64) -> f64 {
        (x * y).atan2((x * x + y * y + 1.0).sqrt())
    }
    let step = 2.0 / n as f64;
    let x0 = i as f64 * step - 1.0;
    let x1 = (i + 1) as f64 * step - 1.0;
    let y0 = j as f64 * step - 1.0;
    let y1 = (j + 1) as f64 * step - 1.0;
    area(x0, y0) - area(x0, y1) - area(x1, y0) + area(x1, y1)
}

// ---------------------------------------------------------------------------------------------
// Equirect maps

/// Normalised equirect coordinates (u, v) ∈ [0,1]² of a (non-zero) direction:
/// u = atan2(d.x, −d.z)/(2π) + 0.5, v = acos(d.y)/π. The direction is normalised first.
pub fn equirect_uv(d: DVec3) -> (f64, f64) {
    let d = d.normalize();
    let u = d.x.atan2(-d.z) / (2.0 * PI) + 0.5;
    let v = d.y.clamp(-1.0, 1.0).acos() / PI;
    (u, v)
}

/// The unit direction at equirect coordinates (u, v): θ = π·v from +Y, φ = 2π·(u − 0.5),
/// d = (sinθ·sinφ, cosθ, −sinθ·cosφ).
pub fn equirect_dir(u: f64, v: f64) -> DVec3 {
    let theta = PI * v;
    let phi = 2.0 * PI * (u - 0.5);
    let (sin_t, cos_t) = theta.sin_cos();
    let (sin_p, cos_p) = phi.sin_cos();
    DVec3::new(sin_t * sin_p, cos_t, -sin_t * cos_p)
}

/// The exact solid angle of any texel of row `row` of a `width`×`height` equirect map:
/// ∫∫ sinθ dθ dφ over the texel = (2π/W)·(cos(iπ/H) − cos((i+1)π/H)).
pub fn equirect_texel_solid_angle(width: usize, height: usize, row: usize) -> f64 {
    let h = height as f64;
    let theta0 = row as f64 * PI / h;
    let theta1 = (row + 1) as f64 * PI / h;
    (2.0 * PI / width as f64) * (theta0.cos() - theta1.cos())
}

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

/// Calls `f(direction, exact solid angle, radiance)` for every texel of `e`, row by row.
pub fn for_each_texel(e: &Equirect, mut f: impl FnMut(DVec3, f64, DVec3)) {
    for row in 0..e.height {
        let omega = equirect_texel_solid_angle(e.width, e.height, row);
        for col in 0..e.width {
            let t = e.texel(row, col);
            f(
                e.texel_dir(row, col),
                omega,
                DVec3::new(t[0] as f64, t[1] as f64, t[2] as f64),
            );
        }
    }
}

/// Float64 GGX-prefiltered radiance in direction `r` (n = v = r, Karis 2013), over every texel of
/// the map: sum L D(h) (r.l) dw / sum D(h) (r.l) dw with h = normalize(r + l): the integral that the
/// prefiltered specular cube stores at perceptual roughness `roughness` (alpha = roughness^2).
pub fn prefiltered_ggx(e: &Equirect, r: DVec3, roughness: f64) -> DVec3 {
    let alpha = (roughness * roughness).max(1e-4);
    let mut num = DVec3::ZERO;
    let mut den = 0.0;
    for_each_texel(e, |l, omega, radiance| {
        let r_dot_l = r.dot(l);
        if r_dot_l > 0.0 {
            let w = ggx_d(r.dot((r + l).normalize()), alpha) * r_dot_l * omega;
            num += radiance * w;
            den += w;
        }
    });
    if den > 0.0 {
        num / den
    } else {
        DVec3::ZERO
    }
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
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .max(1);
    let chunk = queries.len().div_ceil(threads).max(1);
    let mut out = vec![DVec3::ZERO; queries.len()];
    std::thread::scope(|scope| {
        for (qs, os) in queries.chunks(chunk).zip(out.chunks_mut(chunk)) {
            scope.spawn(move || {
                for (q, o) in qs.iter().zip(os.iter_mut()) {
                    *o = prefiltered_ggx(e, q.0, q.1);
                }
            });
        }
    });
    out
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
/// every available core and concatenates the results in order.
fn parallel_chunks<I: Sync, O: Send>(
    items: &[I],
    align: usize,
    f: impl Fn(&[I]) -> Vec<O> + Sync,
) -> Vec<O> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let per_thread = items.len().div_ceil(threads).div_ceil(align).max(1) * align;
    let f = &f;
    std::thread::scope(|scope| {
        let handles: Vec<_> = items
            .chunks(per_thread)
            .map(|chunk| scope.spawn(move || f(chunk)))
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("worker thread panicked"))
            .collect()
    })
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

/// Linear → sRGB-encoded, IEC 61966-2-1 piecewise curve (no clamping).
pub fn srgb_encode(linear: f64) -> f64 {
    if linear <= 0.0031308 {
        12.92 * linear
    } else {
        1.055 * linear.powf(1.0 / 2.4) - 0.055
    }
}

/// sRGB-encoded → linear, IEC 61966-2-1 piecewise curve (no clamping).
pub fn srgb_decode(encoded: f64) -> f64 {
    if encoded <= 0.04045 {
        encoded / 12.92
    } else {
        ((encoded + 0.055) / 1.055).powf(2.4)
    }
}

// ---------------------------------------------------------------------------------------------
// Specular BRDF

/// GGX / Trowbridge-Reitz normal distribution D(h) = α² / (π·((n·h)²(α² − 1) + 1)²), α the
/// linear roughness (perceptual roughness squared).
pub fn ggx_d(n_dot_h: f64, alpha: f64) -> f64 {
    let a2 = alpha * alpha;
    let d = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0;
    a2 / (PI * d * d)
}

/// Height-correlated Smith visibility for GGX, V = G₂ / (4·(n·l)(n·v)) (Heitz 2014, eq. 99):
/// V = 0.5 / (n·l·√((n·v)²(1 − α²) + α²) + n·v·√((n·l)²(1 − α²) + α²)).
pub fn smith_ggx_correlated_v(n_dot_v: f64, n_dot_l: f64, alpha: f64) -> f64 {
    let a2 = alpha * alpha;
    let gv = n_dot_l * (n_dot_v * n_dot_v * (1.0 - a2) + a2).sqrt();
    let gl = n_dot_v * (n_dot_l * n_dot_l * (1.0 - a2) + a2).sqrt();
    0.5 / (gv + gl)
}

/// Point `i` of the `n`-point Hammersley set: (i/n, radical inverse of i in base 2).
fn hammersley(i: usize, n: usize) -> (f64, f64) {
    let bits = (i as u32).reverse_bits();
    (i as f64 / n as f64, bits as f64 / 4_294_967_296.0)
}

/// Karis 2013 ("Real Shading in Unreal Engine 4") split-sum environment BRDF: the scale A and bias
/// B of F0 with ∫ f_spec(l, v)·(n·l) dl ≈ F0·A + B, for GGX with height-correlated Smith
/// visibility, α = perceptual_roughness², Schlick Fresnel (F90 = 1). Monte Carlo with `samples`
/// Hammersley points importance-sampling the GGX half vector: pdf(l) = D·(n·h)/(4·(v·h)), so each
/// sample contributes V·4·(n·l)·(v·h)/(n·h), split by (1 − Fc) and Fc with Fc = (1 − v·h)⁵.
/// `n_dot_v` in (0, 1].
pub fn dfg_split_sum(n_dot_v: f64, perceptual_roughness: f64, samples: usize) -> (f64, f64) {
    let alpha = perceptual_roughness * perceptual_roughness;
    // n = +Z, v in the xz plane.
    let v = DVec3::new((1.0 - n_dot_v * n_dot_v).max(0.0).sqrt(), 0.0, n_dot_v);
    let (mut a, mut b) = (0.0, 0.0);
    for i in 0..samples {
        let (u1, u2) = hammersley(i, samples);
        // Inverse CDF of D(h)·(n·h) in cos²θ (Karis 2013, ImportanceSampleGGX).
        let phi = 2.0 * PI * u1;
        let cos_t = ((1.0 - u2) / (1.0 + (alpha * alpha - 1.0) * u2)).sqrt();
        let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
        let h = DVec3::new(sin_t * phi.cos(), sin_t * phi.sin(), cos_t);
        let v_dot_h = v.dot(h);
        let l = 2.0 * v_dot_h * h - v;
        let (n_dot_l, n_dot_h) = (l.z, h.z);
        if n_dot_l > 0.0 && v_dot_h > 0.0 {
            let weight =
                smith_ggx_correlated_v(n_dot_v, n_dot_l, alpha) * 4.0 * n_dot_l * v_dot_h / n_dot_h;
            let fc = (1.0 - v_dot_h).powi(5);
            a += (1.0 - fc) * weight;
            b += fc * weight;
        }
    }
    (a / samples as f64, b / samples as f64)
}

/// The split-sum DFG table, `size`×`size`: entry `j * size + i` holds (A, B) at
/// n·v = (i + 0.5)/size and perceptual roughness (j + 0.5)/size (texel centres, as a shader
/// sampling at (n·v, roughness) sees them). Rows are computed on all cores.
pub fn dfg_lut(size: usize, samples: usize) -> Vec<[f32; 2]> {
    let rows: Vec<usize> = (0..size).collect();
    parallel_chunks(&rows, 1, |chunk| {
        let mut out = Vec::with_capacity(chunk.len() * size);
        for &j in chunk {
            let roughness = (j as f64 + 0.5) / size as f64;
            for i in 0..size {
                let n_dot_v = (i as f64 + 0.5) / size as f64;
                let (a, b) = dfg_split_sum(n_dot_v, roughness, samples);
                out.push([a as f32, b as f32]);
            }
        }
        out
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::{Path, PathBuf};
    use std::time::Instant;

    const FACES: usize = 6;

    fn data_dir() -> PathBuf {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
        assert!(
            dir.join("tables").is_dir(),
            "test data missing: expected {}/tables (the shared data set)",
            dir.display()
        );
        dir
    }

    fn close(a: DVec3, b: DVec3, tol: f64) -> bool {
        (a - b).abs().max_element() <= tol
    }

    #[test]
    fn cube_round_trip_all_faces() {
        let k = 41;
        for face in 0..FACES {
            for a in 0..k {
                for b in 0..k {
                    // Interior points only: on an edge two faces tie and either is right.
                    let s = (a as f64 + 0.5) / k as f64;
                    let t = (b as f64 + 0.5) / k as f64;
                    let d = cube_dir(face, s, t);
                    assert!((d.length() - 1.0).abs() < 1e-15);
                    let (f2, s2, t2) = dir_to_cube(d);
                    assert_eq!(f2, face, "face {face} s {s} t {t}");
                    assert!((s2 - s).abs() < 1e-12 && (t2 - t).abs() < 1e-12);
                    // Scaling the direction changes nothing.
                    assert_eq!(dir_to_cube(d * 3.5).0, face);
                }
            }
        }
        // Every texel centre maps back to its own texel.
        let n = 16;
        for face in 0..FACES {
            for j in 0..n {
                for i in 0..n {
                    let (f2, s, t) = dir_to_cube(cube_texel_dir(face, n, i, j));
                    let (i2, j2) = ((s * n as f64) as usize, (t * n as f64) as usize);
                    assert_eq!((f2, i2, j2), (face, i, j));
                }
            }
        }
    }

    #[test]
    fn cube_face_orientation_matches_vulkan_table() {
        let axes = [
            DVec3::X,
            -DVec3::X,
            DVec3::Y,
            -DVec3::Y,
            DVec3::Z,
            -DVec3::Z,
        ];
        for (face, axis) in axes.iter().enumerate() {
            assert!(close(cube_dir(face, 0.5, 0.5), *axis, 1e-15));
        }
        assert!(cube_dir(0, 1.0, 0.5).z < 0.0); // +X: s → −Z
        assert!(cube_dir(0, 0.5, 0.0).y > 0.0); // +X: t = 0 is up
        assert!(cube_dir(1, 1.0, 0.5).z > 0.0); // −X: s → +Z
        assert!(cube_dir(2, 0.5, 1.0).z > 0.0); // +Y: t → +Z
        assert!(cube_dir(2, 1.0, 0.5).x > 0.0); // +Y: s → +X
        assert!(cube_dir(3, 0.5, 1.0).z < 0.0); // −Y: t → −Z
        assert!(cube_dir(4, 1.0, 0.5).x > 0.0); // +Z: s → +X
        assert!(cube_dir(4, 0.5, 0.0).y > 0.0); // +Z: t = 0 is up
        assert!(cube_dir(5, 1.0, 0.5).x < 0.0); // −Z: s → −X

        // Ties: x, then y, then z.
        assert_eq!(dir_to_cube(DVec3::new(1.0, 1.0, 1.0)).0, 0);
        assert_eq!(dir_to_cube(DVec3::new(-1.0, 1.0, 0.0)).0, 1);
        assert_eq!(dir_to_cube(DVec3::new(0.0, -1.0, 1.0)).0, 3);
        assert_eq!(dir_to_cube(DVec3::new(0.5, 0.0, -1.0)).0, 5);
    }

    #[test]
    fn cube_solid_angles_sum_to_4pi() {
        for n in [1, 2, 7, 64, 128] {
            let mut sum = 0.0;
            for j in 0..n {
                for i in 0..n {
                    let omega = cube_texel_solid_angle(n, i, j);
                    assert!(omega > 0.0);
                    sum += omega;
                }
            }
            let total = FACES as f64 * sum;
            assert!((total - 4.0 * PI).abs() < 1e-12, "n {n}: {total}");
        }
        // A single face is a sixth of the sphere; texels at the face centre are the largest.
        assert!((cube_texel_solid_angle(1, 0, 0) - 4.0 * PI / 6.0).abs() < 1e-15);
        assert!(cube_texel_solid_angle(8, 3, 4) > cube_texel_solid_angle(8, 0, 0));
    }

    #[test]
    fn equirect_solid_angles_sum_to_4pi() {
        for (w, h) in [(2, 1), (64, 32), (1024, 512)] {
            let total: f64 = (0..h)
                .map(|row| w as f64 * equirect_texel_solid_angle(w, h, row))
                .sum();
            assert!((total - 4.0 * PI).abs() < 1e-12, "{w}x{h}: {total}");
        }
    }

    #[test]
    fn equirect_conventions_and_round_trip() {
        assert!(close(equirect_dir(0.5, 0.5), -DVec3::Z, 1e-15));
        assert!(close(equirect_dir(0.75, 0.5), DVec3::X, 1e-15));
        assert!(close(equirect_dir(0.25, 0.5), -DVec3::X, 1e-15));
        assert!(close(equirect_dir(0.0, 0.5), DVec3::Z, 1e-15));
        assert!(close(equirect_dir(0.3, 0.0), DVec3::Y, 1e-15));
        assert!(close(equirect_dir(0.3, 1.0), -DVec3::Y, 1e-15));
        for d in fibonacci_sphere(500) {
            let (u, v) = equirect_uv(d);
            assert!((0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v));
            assert!(close(equirect_dir(u, v), d, 1e-12), "{d}");
        }
        for a in 1..50 {
            for b in 1..50 {
                let (u, v) = (a as f64 / 50.0, b as f64 / 50.0);
                let (u2, v2) = equirect_uv(equirect_dir(u, v) * 2.0);
                assert!((u2 - u).abs() < 1e-12 && (v2 - v).abs() < 1e-12);
            }
        }
    }

    /// A map whose every texel differs, to catch index mix-ups.
    fn ramp_map(w: usize, h: usize) -> Equirect {
        let mut e = Equirect::constant(w, h, [0.0; 3]);
        for (k, t) in e.texels.iter_mut().enumerate() {
            *t = [k as f32, (k % w) as f32, (k / w) as f32];
        }
        e
    }

    #[test]
    fn bilinear_sampling() {
        let e = ramp_map(32, 16);
        for row in 0..e.height {
            for col in 0..e.width {
                let got = sample_equirect_bilinear(&e, e.texel_dir(row, col));
                let want = DVec3::from(e.texel(row, col).map(f64::from));
                assert!(close(got, want, 1e-9), "({row}, {col}): {got} vs {want}");
            }
        }
        // Half-way between two texel centres along a row: their mean.
        let mid = equirect_dir(11.0 / 32.0, 5.5 / 16.0);
        let want = (DVec3::from(e.texel(5, 10).map(f64::from))
            + DVec3::from(e.texel(5, 11).map(f64::from)))
            / 2.0;
        assert!(close(sample_equirect_bilinear(&e, mid), want, 1e-9));
        // The φ seam (u = 0) wraps: the mean of the last and the first column.
        let seam = equirect_dir(0.0, 5.5 / 16.0);
        let want = (DVec3::from(e.texel(5, 31).map(f64::from))
            + DVec3::from(e.texel(5, 0).map(f64::from)))
            / 2.0;
        assert!(close(sample_equirect_bilinear(&e, seam), want, 1e-9));
        // The pole clamps rows: straight up is the top row, lerped along u.
        let up = sample_equirect_bilinear(&e, DVec3::Y);
        assert!(up.z.abs() < 1e-12, "{up}");
    }

    #[test]
    fn irradiance_of_constant_map_is_the_constant() {
        let rgb = [0.25f32, 1.0, 4.0];
        let e = Equirect::constant(256, 128, rgb);
        let want = DVec3::from(rgb.map(f64::from));
        let mut normals = fibonacci_sphere(64);
        normals.extend([DVec3::Y, -DVec3::Y, DVec3::X, -DVec3::Z]);
        for (n, got) in normals.iter().zip(irradiance_many(&e, &normals)) {
            let rel = ((got - want) / want).abs().max_element();
            assert!(rel < 1e-9, "n {n}: {got} (relative error {rel:e})");
        }
    }

    #[test]
    fn irradiance_quadrature_weights_are_accurate() {
        // Σ max(0, d·n)·Ω over texel centres against its exact value π: the size of the
        // normalisation irradiance_tile divides out.
        let e = Equirect::constant(1024, 512, [1.0; 3]);
        let texels = weighted_texels(&e);
        let mut worst = 0.0f64;
        for n in fibonacci_sphere(50) {
            let w: f64 = texels.iter().map(|t| t.dir_omega.dot(n).max(0.0)).sum();
            worst = worst.max((w / PI - 1.0).abs());
        }
        println!("1024x512: max |Σ w / π − 1| over 50 normals = {worst:.2e}");
        assert!(worst < 1e-4);
    }

    #[test]
    fn irradiance_of_cosine_sky_matches_analytic() {
        // L = max(0, d.y): E/π at n = +Y is (1/π)∫ cos²θ dω over the upper hemisphere = 2/3.
        let e = Equirect::from_fn(512, 256, "cosine sky", |d| [d.y.max(0.0) as f32; 3]);
        let got = irradiance(&e, DVec3::Y);
        assert!(
            (got - DVec3::splat(2.0 / 3.0)).abs().max_element() < 1e-3,
            "{got}"
        );
        // At n = −Y the sky is behind the surface.
        assert!(irradiance(&e, -DVec3::Y).max_element() < 1e-12);
        // Sideways, n = +X: (1/π)∫∫ cosθ·sinθ·sinφ·sinθ dθ dφ over θ < π/2, 0 < φ < π
        // = (1/π)·(1/3)·2 = 2/(3π).
        let side = irradiance(&e, DVec3::X);
        let want = 2.0 / (3.0 * PI);
        assert!(
            (side - DVec3::splat(want)).abs().max_element() < 1e-3,
            "{side}"
        );
    }

    #[test]
    fn polygon_form_factor_matches_brute_force_and_sums_to_one() {
        // Patches of all six faces tile the sphere: their form factors sum to exactly 1 (the
        // cosine-weighted hemisphere is pi).
        for n in [
            DVec3::Y,
            DVec3::new(0.3, -0.5, 0.81).normalize(),
            DVec3::new(1.0, 1.0, 1.0).normalize(),
        ] {
            let mut total = 0.0;
            for face in 0..6 {
                for j in 0..3 {
                    for i in 0..3 {
                        total += polygon_form_factor(n, &cube_patch_corners(face, 3, i, j));
                    }
                }
            }
            assert!((total - 1.0).abs() < 1e-12, "sum {total} for n {n}");
        }
        // One face patch crossing the horizon, against a fine direct sum over its texels.
        let n = DVec3::new(0.6, 0.2, -0.77).normalize();
        let (face, k, i, j) = (4, 2, 1, 0);
        let exact = polygon_form_factor(n, &cube_patch_corners(face, k, i, j));
        let fine = 1024;
        let mut sum = 0.0;
        for tj in j * fine / k..(j + 1) * fine / k {
            for ti in i * fine / k..(i + 1) * fine / k {
                let d = cube_texel_dir(face, fine, ti, tj);
                sum += n.dot(d).max(0.0) * cube_texel_solid_angle(fine, ti, tj);
            }
        }
        let brute = sum / PI;
        assert!(
            (exact - brute).abs() < 1e-5 * brute.max(1e-3),
            "exact {exact} vs brute force {brute}"
        );
    }

    #[test]
    fn irradiance_many_matches_single() {
        let e = Equirect::from_fn(1024, 512, "test sky", |d| {
            let sun = d
                .dot(DVec3::new(0.3, 0.8, -0.5).normalize())
                .max(0.0)
                .powi(64);
            [(0.2 + 50.0 * sun) as f32, (0.3 + d.y.max(0.0)) as f32, 0.5]
        });
        let normals = fibonacci_sphere(200);
        let many = irradiance_many(&e, &normals);
        assert_eq!(many.len(), normals.len());
        for k in [0, 7, 8, 99, 199] {
            assert_eq!(many[k], irradiance(&e, normals[k]), "normal {k}");
        }
    }

    #[test]
    fn fibonacci_points_are_unit_and_spread() {
        let points = fibonacci_sphere(400);
        assert_eq!(points.len(), 400);
        assert!(points.iter().all(|p| (p.length() - 1.0).abs() < 1e-12));
        let mean = points.iter().copied().sum::<DVec3>() / 400.0;
        assert!(mean.length() < 1e-2, "{mean}");
        // No two points closer than half the mean spacing √(4π/n).
        let spacing = (4.0 * PI / 400.0).sqrt();
        for (a, p) in points.iter().enumerate() {
            for q in &points[a + 1..] {
                assert!(p.distance(*q) > 0.5 * spacing);
            }
        }
    }

    #[test]
    fn pbr_neutral_known_values() {
        let grey = |x: f64| pbr_neutral(DVec3::splat(x)).x;
        // Black stays black (the offset rule's quadratic branch at x = 0).
        assert_eq!(pbr_neutral(DVec3::ZERO), DVec3::ZERO);
        // Small values: f = x − 6.25x², so a grey x maps to 6.25x².
        assert!((grey(0.05) - 6.25 * 0.05 * 0.05).abs() < 1e-15);
        let c = pbr_neutral(DVec3::new(0.05, 0.2, 0.3));
        assert!(
            close(c, DVec3::new(0.015625, 0.165625, 0.265625), 1e-15),
            "{c}"
        );
        // Mid tones: only the 0.04 offset (identity up to F90).
        assert!((grey(0.5) - 0.46).abs() < 1e-15);
        assert!((grey(0.78) - 0.74).abs() < 1e-15);
        // Compression: grey 1 → p = 0.96, p_n = 1 − 0.24²/(0.96 + 0.24 − 0.76).
        assert!((grey(1.0) - (1.0 - 0.0576 / 0.44)).abs() < 1e-15);
        // A saturated highlight desaturates towards grey p_n, never past it: (2, 1, 0.5) has
        // p = 1.96, p_n = 1 − 0.0576/1.44 = 0.96, so the output's largest channel is 0.96.
        let hot = pbr_neutral(DVec3::new(2.0, 1.0, 0.5));
        assert!((hot.max_element() - 0.96).abs() < 1e-12, "{hot}");
        assert!(hot.y > 0.96 * 0.96 / 1.96, "desaturated {hot}");
        // Monotonic, continuous at both branch points, within [0, 1].
        let mut prev = -1.0;
        for k in 0..=20000 {
            let x = k as f64 * 1e-3;
            let y = grey(x);
            assert!(y > prev && (0.0..=1.0).contains(&y), "x {x}: {y}");
            prev = y;
        }
        for edge in [0.08, 0.8] {
            assert!((grey(edge + 1e-9) - grey(edge - 1e-9)).abs() < 1e-8);
        }
        assert!(pbr_neutral(DVec3::new(1e6, 3.0, 0.0)).max_element() <= 1.0);
    }

    #[test]
    fn srgb_round_trip() {
        assert_eq!(srgb_encode(0.0), 0.0);
        assert!((srgb_encode(1.0) - 1.0).abs() < 1e-15);
        assert!((srgb_encode(0.0031308) - 0.04045).abs() < 1e-6);
        assert!((srgb_decode(0.5) - 0.214041).abs() < 1e-6);
        assert!((srgb_encode(0.18) - 0.461356).abs() < 1e-6);
        for k in 0..=1000 {
            let x = k as f64 / 1000.0;
            assert!((srgb_decode(srgb_encode(x)) - x).abs() < 1e-12);
            assert!((srgb_encode(srgb_decode(x)) - x).abs() < 1e-12);
        }
    }

    #[test]
    fn ggx_terms() {
        // ∫ D(h)(n·h) dh = 1 over the hemisphere (D is normalised).
        for alpha in [0.1, 0.5, 1.0] {
            let steps = 200_000;
            let dt = 0.5 * PI / steps as f64;
            let total: f64 = (0..steps)
                .map(|k| {
                    let t = (k as f64 + 0.5) * dt;
                    ggx_d(t.cos(), alpha) * t.cos() * t.sin() * 2.0 * PI * dt
                })
                .sum();
            assert!((total - 1.0).abs() < 1e-6, "alpha {alpha}: {total}");
        }
        // As α → 0 nothing is shadowed: V → 1/(4(n·l)(n·v)).
        let v = smith_ggx_correlated_v(0.3, 0.7, 1e-8);
        assert!((v * 4.0 * 0.3 * 0.7 - 1.0).abs() < 1e-12);
        // α = 1, n·v = n·l = 1: 0.5 / (1 + 1).
        assert!((smith_ggx_correlated_v(1.0, 1.0, 1.0) - 0.25).abs() < 1e-15);
    }

    #[test]
    fn dfg_basic_properties() {
        // Smooth and facing: all of F0 comes back.
        let (a, b) = dfg_split_sum(1.0, 0.0, 64);
        assert!((a - 1.0).abs() < 1e-12 && b.abs() < 1e-12, "{a} {b}");
        // Energy never exceeds 1 (single scattering loses some at high roughness).
        for [a, b] in dfg_lut(16, 256) {
            assert!(a >= 0.0 && b >= 0.0 && a + b <= 1.0 + 1e-3, "{a} {b}");
        }
    }

    /// Filament cmgen 1.9.25's 32×32 single-scatter DFG table (RG16F decoded to float).
    fn filament_dfg_32() -> Vec<[f64; 2]> {
        let path = data_dir().join("tables/filament_cmgen_dfg/dfg_ggx_32.csv");
        let text = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("test data missing: {}: {e}", path.display()));
        let mut table = vec![[f64::NAN; 2]; 32 * 32];
        for line in text.lines() {
            if line.starts_with('#') || line.starts_with("i,") || line.trim().is_empty() {
                continue;
            }
            // i,j,NoV,perceptual_roughness,x,y
            let f: Vec<f64> = line.split(',').map(|x| x.trim().parse().unwrap()).collect();
            let (i, j) = (f[0] as usize, f[1] as usize);
            assert!((f[2] - (i as f64 + 0.5) / 32.0).abs() < 1e-6);
            assert!((f[3] - (j as f64 + 0.5) / 32.0).abs() < 1e-6);
            table[j * 32 + i] = [f[4], f[5]];
        }
        assert!(table.iter().all(|e| e[0].is_finite()), "incomplete table");
        table
    }

    #[test]
    fn dfg_lut_matches_filament() {
        // cmgen fills texture row y (from the top) with roughness saturate((h − y + 0.5)/h), and
        // the CSV's j is h − 1 − y: so its row j holds perceptual roughness (j + 1.5)/32, clamped
        // to 1 in the last row, not the (j + 0.5)/32 its header assumes. That is our row j + 1.
        let filament = filament_dfg_32();
        let start = Instant::now();
        let ours = dfg_lut(32, 1024);
        let elapsed = start.elapsed().as_secs_f64();
        let mut worst = [0.0f64; 2];
        let mut worst_as_labelled = 0.0f64;
        for j in 0..32 {
            for i in 0..32 {
                let f = filament[j * 32 + i];
                let ours_same_roughness = if j + 1 < 32 {
                    ours[(j + 1) * 32 + i].map(f64::from)
                } else {
                    let (a, b) = dfg_split_sum((i as f64 + 0.5) / 32.0, 1.0, 1024);
                    [a, b]
                };
                for c in 0..2 {
                    worst[c] = worst[c].max((ours_same_roughness[c] - f[c]).abs());
                    let labelled = (ours[j * 32 + i][c] as f64 - f[c]).abs();
                    worst_as_labelled = worst_as_labelled.max(labelled);
                }
            }
        }
        println!(
            "dfg_lut(32, 1024) in {elapsed:.3} s; vs Filament cmgen at the same roughness: \
             max |ΔA| = {:.2e}, max |ΔB| = {:.2e}; at the CSV's labelled roughness: {:.2e}",
            worst[0], worst[1], worst_as_labelled
        );
        // Filament stores fp16 (half an ulp ≤ 2.5e-4 below 1) and sums in f32; same Hammersley set.
        assert!(worst[0] < 1e-3 && worst[1] < 1e-3, "{worst:?}");
        // The LUT layout: entry j·size + i at n·v = (i + ½)/size, roughness (j + ½)/size.
        let (a, b) = dfg_split_sum(3.5 / 32.0, 20.5 / 32.0, 1024);
        assert_eq!(ours[20 * 32 + 3], [a as f32, b as f32]);
    }
}
