//! Spherical harmonics to band 2 ("SH9") for diffuse irradiance, after Ramamoorthi & Hanrahan 2001,
//! "An Efficient Representation for Irradiance Environment Maps" (SIGGRAPH 2001), in float64 on
//! the CPU: projection of an equirect map or of a read-back cube level, the band-wise convolution
//! with the clamped cosine, windowing against ringing, a fix that keeps the irradiance
//! non-negative, and the premultiplied coefficients a shader evaluates.
//!
//! # Basis, order and frame
//! - Coefficients in the paper's order L00, L1-1, L10, L11, L2-2, L2-1, L20, L21, L22 (the index
//!   of [`Sh9`]), RGB per coefficient.
//! - The paper's real basis (its eq. 3): Y00 = 0.282095, Y1-1 = 0.488603·y, Y10 = 0.488603·z,
//!   Y11 = 0.488603·x, Y2-2 = 1.092548·xy, Y2-1 = 1.092548·yz, Y20 = 0.315392·(3z² − 1),
//!   Y21 = 1.092548·xz, Y22 = 0.546274·(x² − y²). The constants are used at full precision
//!   (1/(2√π), √3/(2√π), √15/(2√π), √5/(4√π), √15/(4√π), which round to the printed ones): with
//!   the 6-digit values a constant map would come back 1.5e-6 too bright.
//! - Axis mapping: the identity. (x, y, z) in those polynomials are the WORLD direction's
//!   components as they are (right-handed, +Y up, see [`crate::convolve::reference`]), so Y1-1 ∝ world y
//!   (up), and the zonal Y10 and Y20 have their axis along world +Z (horizontal), not up. This
//!   keeps the shader a literal transcription of the paper's eq. 13 with the world normal, with no
//!   swizzle to get wrong.
//! - The paper's (and its Table 1's) frame is our frame turned 180° about X: see
//!   [`to_paper_frame`] and [`paper_frame_texel_dir`].
//!
//! # Irradiance
//! The paper's eq. 7–9: the clamped cosine has SH coefficients Â_l = π, 2π/3, π/4 for l = 0, 1, 2,
//! so E(n) = Σ Â_l·L_lm·Y_lm(n). As everywhere in arlight, "irradiance" means E(n)/π, the radiance
//! of a white Lambertian surface: a constant map L gives exactly L.

use std::f64::consts::PI;

use glam::DVec3;

use crate::convolve::reference::{
    cube_texel_dir, cube_texel_solid_angle, equirect_texel_solid_angle, fibonacci_sphere,
};
use crate::envmap::Equirect;

/// Nine RGB coefficients in the paper's order L00, L1-1, L10, L11, L2-2, L2-1, L20, L21, L22.
pub type Sh9 = [[f64; 3]; 9];

/// The coefficients' names, in [`Sh9`] order.
pub const SH9_NAMES: [&str; 9] = [
    "L00", "L1-1", "L10", "L11", "L2-2", "L2-1", "L20", "L21", "L22",
];

/// The band l of each coefficient, in [`Sh9`] order.
pub const SH9_BAND: [usize; 9] = [0, 1, 1, 1, 2, 2, 2, 2, 2];

// The paper's eq. 3 constants at full precision (module docs).
const K00: f64 = 0.282_094_791_773_878_14; // 1/(2√π)
const K1: f64 = 0.488_602_511_902_919_9; // √3/(2√π)
const K2: f64 = 1.092_548_430_592_079_2; // √15/(2√π)
const K20: f64 = 0.315_391_565_252_520_05; // √5/(4√π)
const K22: f64 = 0.546_274_215_296_039_6; // √15/(4√π)

/// Â_l/π for l = 0, 1, 2 (the paper's eq. 8–9 divided by π): E(n)/π = Σ (Â_l/π)·L_lm·Y_lm(n).
const A_OVER_PI: [f64; 3] = [1.0, 2.0 / 3.0, 0.25];

/// The nine basis functions at a unit direction `d`, in our world frame (module docs).
pub fn sh9_basis(d: DVec3) -> [f64; 9] {
    let (x, y, z) = (d.x, d.y, d.z);
    [
        K00,
        K1 * y,
        K1 * z,
        K1 * x,
        K2 * x * y,
        K2 * y * z,
        K20 * (3.0 * z * z - 1.0),
        K2 * x * z,
        K22 * (x * x - y * y),
    ]
}

/// The nine band-4 real SH functions at unit `d` (m = -4..4; the standard Cartesian forms):
/// with bands 0-2 (`sh9_basis`) every band whose clamped-cosine factor is not 0 up to band 4
/// (Â_3 = 0), what the dominant lights' residual is projected on (lights.glsl's twin).
pub fn sh_band4_basis(d: DVec3) -> [f64; 9] {
    let (x, y, z) = (d.x, d.y, d.z);
    let pi = std::f64::consts::PI;
    let (x2, y2, z2) = (x * x, y * y, z * z);
    [
        0.75 * (35.0 / pi).sqrt() * x * y * (x2 - y2),
        0.75 * (35.0 / (2.0 * pi)).sqrt() * (3.0 * x2 - y2) * y * z,
        0.75 * (5.0 / pi).sqrt() * x * y * (7.0 * z2 - 1.0),
        0.75 * (5.0 / (2.0 * pi)).sqrt() * y * z * (7.0 * z2 - 3.0),
        (3.0 / 16.0) * (1.0 / pi).sqrt() * (35.0 * z2 * z2 - 30.0 * z2 + 3.0),
        0.75 * (5.0 / (2.0 * pi)).sqrt() * x * z * (7.0 * z2 - 3.0),
        0.375 * (5.0 / pi).sqrt() * (x2 - y2) * (7.0 * z2 - 1.0),
        0.75 * (35.0 / (2.0 * pi)).sqrt() * (x2 - 3.0 * y2) * x * z,
        (3.0 / 16.0) * (35.0 / pi).sqrt() * (x2 * (x2 - 3.0 * y2) - y2 * (3.0 * x2 - y2)),
    ]
}

/// Â_4/π: band 4's clamped-cosine factor (Ramamoorthi & Hanrahan 2001, eq. 8).
pub const A4_OVER_PI: f64 = -1.0 / 24.0;

fn to_sh9(acc: [DVec3; 9]) -> Sh9 {
    acc.map(|c| c.to_array())
}

fn radiance(rgb: [f32; 3]) -> DVec3 {
    DVec3::from(rgb.map(f64::from))
}

// ---------------------------------------------------------------------------------------------
// Projection

/// Antiderivatives in θ of the six θ-factors the monomials of degree ≤ 2 need, with dω's sinθ
/// included: ∫sinθ, ∫sin²θ, ∫cosθ·sinθ, ∫cos²θ·sinθ, ∫sin³θ, ∫sin²θ·cosθ (all dθ).
fn theta_antiderivatives(t: f64) -> [f64; 6] {
    let (s, c) = t.sin_cos();
    [
        -c,
        0.5 * t - 0.25 * (2.0 * t).sin(),
        0.5 * s * s,
        -c * c * c / 3.0,
        -c + c * c * c / 3.0,
        s * s * s / 3.0,
    ]
}

/// Antiderivatives in φ of 1, sinφ, cosφ, sin²φ, cos²φ, sinφ·cosφ (all dφ).
fn phi_antiderivatives(p: f64) -> [f64; 6] {
    let (s, c) = p.sin_cos();
    let s2 = (2.0 * p).sin();
    [
        p,
        -c,
        s,
        0.5 * p - 0.25 * s2,
        0.5 * p + 0.25 * s2,
        0.5 * s * s,
    ]
}

fn definite(f: fn(f64) -> [f64; 6], a: f64, b: f64) -> [f64; 6] {
    let (fa, fb) = (f(a), f(b));
    std::array::from_fn(|k| fb[k] - fa[k])
}

/// ∫ Y_i dω over one equirect texel, exactly, from its θ-factors `t` and φ-factors `p`
/// ([`theta_antiderivatives`], [`phi_antiderivatives`] over the texel's interval).
/// The direction is d = (sinθ·sinφ, cosθ, −sinθ·cosφ) (reference::equirect_dir).
fn texel_basis_integrals(t: &[f64; 6], p: &[f64; 6]) -> [f64; 9] {
    let one = t[0] * p[0];
    let x = t[1] * p[1];
    let y = t[2] * p[0];
    let z = -t[1] * p[2];
    let xx = t[4] * p[3];
    let yy = t[3] * p[0];
    let zz = t[4] * p[4];
    let xy = t[5] * p[1];
    let yz = -t[5] * p[2];
    let xz = -t[4] * p[5];
    [
        K00 * one,
        K1 * y,
        K1 * z,
        K1 * x,
        K2 * xy,
        K2 * yz,
        K20 * (3.0 * zz - one),
        K2 * xz,
        K22 * (xx - yy),
    ]
}

/// The SH9 radiance coefficients L_i = ∫ L(ω)·Y_i(ω) dω of an equirect map, in our world frame.
///
/// Each texel is taken as constant over its footprint (the model behind the exact texel solid
/// angle [`equirect_texel_solid_angle`]) and each basis function is integrated over that footprint
/// exactly (products of closed-form θ and φ integrals), rather than sampled at the texel centre
/// and multiplied by the solid angle. For L00 the two are the same; for band 2 the midpoint rule
/// is off by O(h²) (≈1e-6 of a constant map at 1024×512), which would show as a spurious
/// directional term in a constant environment.
pub fn project_equirect(e: &Equirect) -> Sh9 {
    let (w, h) = (e.width, e.height);
    let theta: Vec<[f64; 6]> = (0..h)
        .map(|row| {
            let t0 = row as f64 * PI / h as f64;
            let t1 = (row + 1) as f64 * PI / h as f64;
            definite(theta_antiderivatives, t0, t1)
        })
        .collect();
    // φ = 2π·(u − ½) with u = col/W at the texel's left edge (reference::equirect_dir).
    let phi: Vec<[f64; 6]> = (0..w)
        .map(|col| {
            let p0 = 2.0 * PI * (col as f64 / w as f64 - 0.5);
            let p1 = 2.0 * PI * ((col + 1) as f64 / w as f64 - 0.5);
            definite(phi_antiderivatives, p0, p1)
        })
        .collect();
    let mut acc = [DVec3::ZERO; 9];
    for (row, t) in theta.iter().enumerate() {
        for (col, p) in phi.iter().enumerate() {
            let l = radiance(e.texel(row, col));
            for (a, y) in acc.iter_mut().zip(texel_basis_integrals(t, p)) {
                *a += l * y;
            }
        }
    }
    to_sh9(acc)
}

/// The SH9 projection Σ L·Y(dir(row, col))·Ω_row of an equirect map with the basis evaluated at
/// a caller-chosen direction per texel (row, col) and the exact texel solid angle Ω_row: the
/// midpoint rule, O(h²) accurate. For other frames, e.g. the paper's ([`paper_frame_texel_dir`]).
pub fn project_equirect_with(e: &Equirect, dir: impl Fn(usize, usize) -> DVec3) -> Sh9 {
    let mut acc = [DVec3::ZERO; 9];
    for row in 0..e.height {
        let omega = equirect_texel_solid_angle(e.width, e.height, row);
        for col in 0..e.width {
            let l = radiance(e.texel(row, col)) * omega;
            for (a, y) in acc.iter_mut().zip(sh9_basis(dir(row, col))) {
                *a += l * y;
            }
        }
    }
    to_sh9(acc)
}

/// The SH9 projection Σ L·Y(d)·Ω of one cube level read back as f32 RGBA (alpha ignored), laid
/// out face-major, rows top to bottom, `n`×`n` per face, as
/// [`crate::environment::read_cube_level`] returns it: texel (face, column i, row j) at
/// `faces[(face·n + j)·n + i]`, direction [`cube_texel_dir`], exact solid angle
/// [`cube_texel_solid_angle`]. The cube's symmetry makes this exact for a constant cube.
pub fn project_cube(faces: &[[f32; 4]], n: usize) -> Sh9 {
    assert_eq!(
        faces.len(),
        6 * n * n,
        "a cube level of {n}×{n} faces has 6·{n}² texels"
    );
    let mut acc = [DVec3::ZERO; 9];
    for face in 0..6 {
        for j in 0..n {
            for i in 0..n {
                let [r, g, b, _] = faces[(face * n + j) * n + i];
                let l = radiance([r, g, b]) * cube_texel_solid_angle(n, i, j);
                for (a, y) in acc.iter_mut().zip(sh9_basis(cube_texel_dir(face, n, i, j))) {
                    *a += l * y;
                }
            }
        }
    }
    to_sh9(acc)
}

// ---------------------------------------------------------------------------------------------
// The paper's frame

/// The paper's direction for pixel (`row` i, `col` j) of a `width`×`height` lat-long image, as the
/// note of data/tables/ramamoorthi_hanrahan_2001_table1_sh9.csv gives it (found there by fitting
/// all 48 signed axis permutations to Table 1): θ = (i+½)π/H, φ = (j+½)2π/W,
/// d = (sinθcosφ, sinθsinφ, cosθ), paper (x, y, z) = (−d.y, −d.z, −d.x).
///
/// In our frame that pixel looks along w = (−d.y, d.z, d.x) ([`Equirect::texel_dir`], whose φ is
/// this φ − π), so the paper's direction is (w.x, −w.y, −w.z): our frame turned 180° about X
/// (a rotation; the "reflection" of the CSV note is the mapping from its d, not from ours).
pub fn paper_frame_texel_dir(width: usize, height: usize, row: usize, col: usize) -> DVec3 {
    let theta = (row as f64 + 0.5) * PI / height as f64;
    let phi = (col as f64 + 0.5) * 2.0 * PI / width as f64;
    let d = DVec3::new(
        theta.sin() * phi.cos(),
        theta.sin() * phi.sin(),
        theta.cos(),
    );
    DVec3::new(-d.y, -d.z, -d.x)
}

/// Coefficients in our frame → the paper's frame (and back: the map is its own inverse).
/// The paper's direction is (x, −y, −z) of ours ([`paper_frame_texel_dir`]), so each basis
/// function only changes sign with the number of y and z factors it has: L1-1 (y), L10 (z),
/// L2-2 (xy) and L21 (xz) flip; L2-1 (yz), L20, L22 and L11 (x) keep their sign.
pub fn to_paper_frame(l: &Sh9) -> Sh9 {
    const SIGN: [f64; 9] = [1.0, -1.0, -1.0, 1.0, -1.0, 1.0, 1.0, -1.0, 1.0];
    std::array::from_fn(|i| l[i].map(|c| SIGN[i] * c))
}

// ---------------------------------------------------------------------------------------------
// Convolution and windowing

/// A per-band window σ_l multiplying band l before the convolution, against ringing
/// (Sloan 2008, "Stupid Spherical Harmonics (SH) Tricks", §"Windowing"). Both windows give
/// σ_0 = 1 (the mean irradiance is kept) and 0 from l = w on.
///
/// Measured on the maps of data/env (sh9_error_against_reference_on_every_map): every window
/// makes SH9 irradiance less accurate — SH9 is already too smooth, the cosine's Â_l having damped
/// band 2 to a quarter — from 3–39% relative RMS unwindowed to 16–91% with Hanning(4) and 5–45%
/// with Hanning(8). Against negative irradiance, [`sh9_never_negative`] with `Window::None` costs
/// far less (sunrise: 39.3% → 38.9%).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Window {
    /// σ_l = 1.
    None,
    /// Hanning of width w: σ_l = (1 + cos(πl/w))/2 for l < w, else 0. For SH9, w = 3 gives
    /// (1, 0.75, 0.25), w = 4 gives (1, 0.854, 0.5).
    Hanning(f64),
    /// Lanczos (sinc) of width w: σ_l = sin(πl/w)/(πl/w) for 0 < l < w, σ_0 = 1, else 0.
    /// For SH9, w = 3 gives (1, 0.827, 0.413).
    Lanczos(f64),
}

impl Window {
    /// σ_l for band `l`.
    pub fn band_factor(self, l: usize) -> f64 {
        let l = l as f64;
        match self {
            Window::None => 1.0,
            Window::Hanning(w) => {
                assert!(w > 0.0, "Hanning window width {w} must be positive");
                if l < w {
                    0.5 * (1.0 + (PI * l / w).cos())
                } else {
                    0.0
                }
            }
            Window::Lanczos(w) => {
                assert!(w > 0.0, "Lanczos window width {w} must be positive");
                if l == 0.0 {
                    1.0
                } else if l < w {
                    let x = PI * l / w;
                    x.sin() / x
                } else {
                    0.0
                }
            }
        }
    }
}

/// c_i = (Â_l/π)·σ_l·L_i, so that E(n)/π = Σ c_i·Y_i(n).
fn premultiplied(l: &Sh9, window: Window) -> [DVec3; 9] {
    std::array::from_fn(|i| {
        let band = SH9_BAND[i];
        DVec3::from(l[i]) * (A_OVER_PI[band] * window.band_factor(band))
    })
}

/// Irradiance E(n)/π at normal `n` (normalised here) of the SH9 radiance `l`: the paper's
/// band-wise convolution (its eq. 7–9) E(n) = Σ Â_l·σ_l·L_lm·Y_lm(n), divided by π.
/// Equal to the paper's quadratic form (its eq. 12–13) for `Window::None`.
pub fn irradiance_sh9(l: &Sh9, n: DVec3, window: Window) -> DVec3 {
    let y = sh9_basis(n.normalize());
    premultiplied(l, window)
        .iter()
        .zip(y)
        .map(|(c, y)| *c * y)
        .sum()
}

/// The coefficients a shader evaluates: c_i = (Â_l/π)·σ_l·L_i in rgb (xyz, w = 0), so that
/// E(n)/π = Σ c_i·Y_i(n) with [`sh9_basis`]'s polynomials and constants at the world normal.
pub fn sh9_to_gpu(l: &Sh9, window: Window) -> [[f32; 4]; 9] {
    premultiplied(l, window).map(|c| [c.x as f32, c.y as f32, c.z as f32, 0.0])
}

// ---------------------------------------------------------------------------------------------
// Non-negative irradiance

/// Number of directions [`sh9_never_negative`] searches before refining the lowest.
pub const NEVER_NEGATIVE_DIRECTIONS: usize = 4096;

/// How far above zero [`sh9_never_negative`] leaves the darkest direction, as a fraction of the
/// channel's mean irradiance: room for rounding, including the f32 of [`sh9_to_gpu`].
const NEVER_NEGATIVE_MARGIN: f64 = 1e-6;

/// The lowest value of `f` on the unit sphere, as far as a search finds it: the best of `dirs`,
/// then a compass search along the tangent plane with halving steps (a smooth band-2 function
/// has a single basin per minimum, far wider than the spacing of a dense `dirs`).
fn minimum_on_sphere(f: impl Fn(DVec3) -> f64, dirs: &[DVec3]) -> (DVec3, f64) {
    let mut best = dirs[0];
    let mut lowest = f(best);
    for &d in &dirs[1..] {
        let v = f(d);
        if v < lowest {
            (best, lowest) = (d, v);
        }
    }
    // Start at about the spacing of the set, √(4π/len).
    let mut step = (4.0 * PI / dirs.len() as f64).sqrt();
    for _ in 0..10_000 {
        if step < 1e-10 {
            break;
        }
        let (t1, t2) = best.any_orthonormal_pair();
        let (sin_s, cos_s) = step.sin_cos();
        let better = [t1, -t1, t2, -t2]
            .into_iter()
            .map(|t| (best * cos_s + t * sin_s).normalize())
            .map(|d| (d, f(d)))
            .find(|&(_, v)| v < lowest);
        match better {
            Some((d, v)) => (best, lowest) = (d, v),
            None => step *= 0.5,
        }
    }
    (best, lowest)
}

/// The lowest irradiance E(n)/π of `l` under `window` per channel, over
/// [`NEVER_NEGATIVE_DIRECTIONS`] Fibonacci directions refined by a local search.
pub fn sh9_minimum(l: &Sh9, window: Window) -> DVec3 {
    let dirs = fibonacci_sphere(NEVER_NEGATIVE_DIRECTIONS);
    let lowest: [f64; 3] =
        std::array::from_fn(|ch| minimum_on_sphere(|n| irradiance_sh9(l, n, window)[ch], &dirs).1);
    DVec3::from(lowest)
}

/// `l` with its bands 1 and 2 scaled down, per channel, just enough that the irradiance under
/// `window` is non-negative: evaluate the result with the SAME window.
///
/// Per channel, E(n)/π = e₀ + h(n), with e₀ = L00·Y00 the mean irradiance (σ_0 = 1) and h the
/// bands 1–2. Scaling L1 and L2 by t scales h by t, so with h_min the lowest h (over
/// [`NEVER_NEGATIVE_DIRECTIONS`] Fibonacci directions, refined by a local search),
/// t = e₀/(−h_min)·(1 − 10⁻⁶) puts the darkest direction at 10⁻⁶·e₀, just above 0; channels that
/// never go negative are left as they are.
///
/// Why scaling rather than adding the deficit to L00: L00 is the map's total energy (the mean
/// irradiance over all normals), which adding to it would raise for every normal — the object gets
/// brighter than the real scene lights it. Scaling keeps that mean exactly and only lowers the
/// directional contrast, in the direction windowing already goes; the error it adds is largest
/// where the raw SH9 was worst anyway (normals facing a dark ground opposite a bright sun).
/// Per channel, because the channels are independent and a channel that stays positive needs no
/// change.
pub fn sh9_never_negative(l: &Sh9, window: Window) -> Sh9 {
    let dirs = fibonacci_sphere(NEVER_NEGATIVE_DIRECTIONS);
    let c = premultiplied(l, window);
    let mut out = *l;
    for ch in 0..3 {
        let mean = c[0][ch] * K00;
        let directional = |n: DVec3| {
            let y = sh9_basis(n);
            (1..9).map(|i| c[i][ch] * y[i]).sum::<f64>()
        };
        let (_, h_min) = minimum_on_sphere(directional, &dirs);
        if mean + h_min < 0.0 {
            let t = (mean / -h_min * (1.0 - NEVER_NEGATIVE_MARGIN)).clamp(0.0, 1.0);
            for coefficient in &mut out[1..] {
                coefficient[ch] *= t;
            }
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------

/// Parses Filament cmgen's `--sh-output` text: one "( r, g, b); // L.." line per coefficient, in
/// the paper's order and frame (see the module tests for the frame fit), not premultiplied.
pub fn parse_cmgen_sh(text: &str) -> anyhow::Result<Sh9> {
    let mut rows = Vec::new();
    for line in text.lines().filter(|l| l.trim_start().starts_with('(')) {
        let (Some(a), Some(b)) = (line.find('('), line.find(')')) else {
            anyhow::bail!("cmgen SH line without parentheses: {line:?}");
        };
        let v = line[a + 1..b]
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<Vec<f64>, _>>()
            .map_err(|e| anyhow::anyhow!("cmgen SH line {line:?}: {e}"))?;
        if v.len() != 3 {
            anyhow::bail!("cmgen SH line {line:?}: expected 3 values");
        }
        rows.push([v[0], v[1], v[2]]);
    }
    if rows.len() != 9 {
        anyhow::bail!("expected 9 cmgen SH coefficients, found {}", rows.len());
    }
    Ok(std::array::from_fn(|i| rows[i]))
}

#[cfg(test)]
mod tests;
