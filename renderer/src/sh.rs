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
//!   components as they are (right-handed, +Y up, see [`crate::reference`]), so Y1-1 ∝ world y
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

use crate::envmap::Equirect;
use crate::reference::{
    cube_texel_dir, cube_texel_solid_angle, equirect_texel_solid_angle, fibonacci_sphere,
};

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
mod tests {
    use super::*;
    use crate::envmap::load_equirect;
    use crate::reference::{cube_texel_from_equirect, irradiance_many};
    use glam::DMat3;
    use std::path::{Path, PathBuf};

    fn data_dir() -> PathBuf {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
        assert!(
            dir.join("tables").is_dir() && dir.join("env").is_dir(),
            "test data missing: expected {}/tables and {}/env (the shared data set)",
            dir.display(),
            dir.display()
        );
        dir
    }

    fn read_data(rel: &str) -> String {
        let path = data_dir().join(rel);
        std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("test data missing: {}: {e}", path.display()))
    }

    fn load_env(file: &str) -> Equirect {
        let path = data_dir().join("env").join(file);
        assert!(path.is_file(), "test data missing: {}", path.display());
        load_equirect(&path).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Every map in data/env: the *.hdr files and grace_latlong.exr.
    fn every_map() -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(data_dir().join("env"))
            .unwrap()
            .map(|entry| entry.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".hdr"))
            .collect();
        names.push("grace_latlong.exr".to_string());
        names.sort();
        names
    }

    fn max_abs(l: &Sh9, from: usize) -> f64 {
        l[from..]
            .iter()
            .flatten()
            .fold(0.0f64, |m, c| m.max(c.abs()))
    }

    /// Least-squares s minimising Σ (want − s·got)², and max |want − s·got|.
    fn fit_scale(want: &Sh9, got: &Sh9) -> (f64, f64) {
        let pairs = || want.iter().flatten().zip(got.iter().flatten());
        let s = pairs().map(|(w, g)| w * g).sum::<f64>() / pairs().map(|(_, g)| g * g).sum::<f64>();
        let worst = pairs().fold(0.0f64, |m, (w, g)| m.max((w - s * g).abs()));
        (s, worst)
    }

    #[test]
    fn sh_basis_constants_and_orthonormality() {
        // The paper's printed constants are the full-precision ones rounded to 6 digits.
        let printed = [0.282095, 0.488603, 1.092548, 0.315392, 0.546274];
        for (k, p) in [K00, K1, K2, K20, K22].into_iter().zip(printed) {
            assert!((k - p).abs() < 5e-7, "{k} vs {p}");
        }
        let sqrt_pi = PI.sqrt();
        assert!((K00 - 0.5 / sqrt_pi).abs() < 1e-16);
        assert!((K1 - 3f64.sqrt() / (2.0 * sqrt_pi)).abs() < 1e-16);
        assert!((K2 - 15f64.sqrt() / (2.0 * sqrt_pi)).abs() < 1e-15);
        assert!((K20 - 5f64.sqrt() / (4.0 * sqrt_pi)).abs() < 1e-16);
        assert!((K22 - 15f64.sqrt() / (4.0 * sqrt_pi)).abs() < 1e-16);
        // ∫ Y_i Y_j dω = δ_ij (midpoint rule on 512×256: O(h²)).
        let (w, h) = (512, 256);
        let mut gram = [[0.0f64; 9]; 9];
        for row in 0..h {
            let omega = equirect_texel_solid_angle(w, h, row);
            for col in 0..w {
                let d = crate::reference::equirect_dir(
                    (col as f64 + 0.5) / w as f64,
                    (row as f64 + 0.5) / h as f64,
                );
                let y = sh9_basis(d);
                for i in 0..9 {
                    for j in 0..9 {
                        gram[i][j] += y[i] * y[j] * omega;
                    }
                }
            }
        }
        for (i, gram_row) in gram.iter().enumerate() {
            for (j, g) in gram_row.iter().enumerate() {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((g - want).abs() < 1e-4, "<Y{i}, Y{j}> = {g}");
            }
        }
    }

    #[test]
    fn sh_exact_texel_integrals_match_the_midpoint_rule() {
        // Per texel, ∫Y dω over the texel ≈ Y(centre)·Ω to O(h²) (relative to Ω); the Y00 part
        // is exactly K00·Ω.
        let (w, h) = (64, 32);
        for row in 0..h {
            let t0 = row as f64 * PI / h as f64;
            let t1 = (row + 1) as f64 * PI / h as f64;
            let t = definite(theta_antiderivatives, t0, t1);
            let omega = equirect_texel_solid_angle(w, h, row);
            for col in 0..w {
                let p0 = 2.0 * PI * (col as f64 / w as f64 - 0.5);
                let p1 = 2.0 * PI * ((col + 1) as f64 / w as f64 - 0.5);
                let exact = texel_basis_integrals(&t, &definite(phi_antiderivatives, p0, p1));
                let d = crate::reference::equirect_dir(
                    (col as f64 + 0.5) / w as f64,
                    (row as f64 + 0.5) / h as f64,
                );
                let mid = sh9_basis(d).map(|y| y * omega);
                assert!((exact[0] - mid[0]).abs() < 1e-13 * omega);
                for i in 0..9 {
                    // O(h²) with h = π/32, worst (1.8% of Ω) in the pole rows.
                    let tol = 0.03 * omega;
                    assert!(
                        (exact[i] - mid[i]).abs() < tol,
                        "row {row} col {col} Y{i}: {} vs {}",
                        exact[i],
                        mid[i]
                    );
                }
            }
        }
    }

    #[test]
    fn sh_constant_map_gives_the_constant() {
        // (a): only L00 = c·√(4π) survives, and E/π = Â0/π·L00·Y00 = c.
        let rgb = [0.25f32, 1.0, 4.0];
        let want = radiance(rgb);
        let e = Equirect::constant(1024, 512, rgb);
        let l = project_equirect(&e);
        let directional = max_abs(&l, 1);
        println!("constant map {rgb:?}: max |L1|,|L2| = {directional:.2e}");
        assert!(directional < 1e-12, "{l:?}");
        let mut worst = 0.0f64;
        let mut normals = fibonacci_sphere(500);
        normals.extend([
            DVec3::X,
            DVec3::Y,
            DVec3::Z,
            -DVec3::X,
            -DVec3::Y,
            -DVec3::Z,
        ]);
        for n in normals {
            for window in [Window::None, Window::Hanning(3.0), Window::Lanczos(3.0)] {
                let got = irradiance_sh9(&l, n, window);
                worst = worst.max(((got - want) / want).abs().max_element());
            }
        }
        println!("constant map: max relative irradiance error {worst:.2e}");
        assert!(worst < 1e-9);
        // The cube projection of a constant cube is exact too (the cube's symmetry).
        let cube = vec![[rgb[0], rgb[1], rgb[2], 1.0]; 6 * 32 * 32];
        let lc = project_cube(&cube, 32);
        assert!(max_abs(&lc, 1) < 1e-12, "{lc:?}");
        let got = irradiance_sh9(&lc, DVec3::new(0.3, -0.5, 0.8), Window::None);
        assert!(((got - want) / want).abs().max_element() < 1e-9, "{got}");
    }

    #[test]
    fn sh_band_limited_map_is_exact() {
        // (b): L = 1 + 0.5·y + 0.3·(3y² − 1) lies in bands 0–2, so SH9 irradiance is its exact
        // convolution: E/π = 1 + (2/3)·0.5·n.y + (1/4)·0.3·(3n.y² − 1) (the paper's Â_l/π).
        let f = |d: DVec3| 1.0 + 0.5 * d.y + 0.3 * (3.0 * d.y * d.y - 1.0);
        let e = Equirect::from_fn(512, 256, "band-2 sky", |d| {
            [f(d) as f32, (2.0 * f(d)) as f32, 0.5 * f(d) as f32]
        });
        let l = project_equirect(&e);
        let normals = fibonacci_sphere(400);
        let truth = irradiance_many(&e, &normals);
        let (mut worst_ref, mut worst_analytic) = (0.0f64, 0.0f64);
        for (n, t) in normals.iter().zip(truth) {
            let got = irradiance_sh9(&l, *n, Window::None);
            worst_ref = worst_ref.max(((got - t) / t).abs().max_element());
            let a = 1.0 + 0.5 * (2.0 / 3.0) * n.y + 0.25 * 0.3 * (3.0 * n.y * n.y - 1.0);
            let analytic = DVec3::new(a, 2.0 * a, 0.5 * a);
            worst_analytic = worst_analytic.max(((got - analytic) / analytic).abs().max_element());
        }
        println!(
            "band-2 map: SH9 vs reference::irradiance {worst_ref:.2e}, vs analytic {worst_analytic:.2e}"
        );
        assert!(worst_ref < 1e-3);
        // f32 texels: 6e-8; piecewise-constant texels: O(h²).
        assert!(worst_analytic < 1e-4);
    }

    #[test]
    fn sh_irradiance_equals_papers_quadratic_form() {
        // The paper's eq. 13 with its printed constants c1..c5 (E, not E/π), an independent
        // transcription of the convolution.
        let (c1, c2, c3, c4, c5) = (0.429043, 0.511664, 0.743125, 0.886227, 0.247708);
        let e = load_env("courtyard.hdr");
        let l = project_equirect(&e);
        let at = |i: usize| DVec3::from(l[i]);
        let mut worst = 0.0f64;
        for n in fibonacci_sphere(300) {
            let (x, y, z) = (n.x, n.y, n.z);
            let eq13 = c1 * at(8) * (x * x - y * y) + c3 * at(6) * z * z + c4 * at(0) - c5 * at(6)
                + 2.0 * c1 * (at(4) * x * y + at(7) * x * z + at(5) * y * z)
                + 2.0 * c2 * (at(3) * x + at(1) * y + at(2) * z);
            let got = irradiance_sh9(&l, n, Window::None);
            worst = worst.max((got - eq13 / PI).length() / got.length());
        }
        // The printed constants have 6 digits: measured 2.2e-6.
        assert!(worst < 1e-5, "{worst:e}");
    }

    #[test]
    fn sh_grace_cathedral_reproduces_table_1() {
        // (c): the paper's Table 1 for Grace Cathedral, in its frame, after a least-squares scale.
        let mut table: Sh9 = [[f64::NAN; 3]; 9];
        for line in read_data("tables/ramamoorthi_hanrahan_2001_table1_sh9.csv").lines() {
            // environment,coef,l,m,R,G,B,in_paper_table1,source
            let f: Vec<&str> = line.split(',').collect();
            if f[0] != "grace_cathedral" {
                continue;
            }
            let i = SH9_NAMES.iter().position(|n| *n == f[1]).unwrap();
            table[i] = std::array::from_fn(|c| f[4 + c].parse().unwrap());
        }
        assert!(table.iter().flatten().all(|c| c.is_finite()), "{table:?}");

        let e = load_env("grace_latlong.exr");
        let paper = project_equirect_with(&e, |row, col| {
            paper_frame_texel_dir(e.width, e.height, row, col)
        });
        let (scale, worst) = fit_scale(&table, &paper);
        println!("Grace Cathedral vs Table 1: scale {scale:.4}, max |table − s·ours| = {worst:.4}");
        for (i, name) in SH9_NAMES.iter().enumerate() {
            println!(
                "  {name:5} table {:?}  ours·s [{:.4}, {:.4}, {:.4}]",
                table[i],
                scale * paper[i][0],
                scale * paper[i][1],
                scale * paper[i][2]
            );
        }
        // grace_sh9_crosscheck.csv: scale 9.9353, max deviation 0.0068.
        assert!((scale - 9.9353).abs() < 0.01, "{scale}");
        assert!(worst < 0.01, "{worst}");

        // Our frame turned into the paper's by the sign rule gives the same coefficients (the
        // two differ by the midpoint rule's O(h²) only).
        let turned = to_paper_frame(&project_equirect(&e));
        let mut diff = 0.0f64;
        for (a, b) in turned.iter().flatten().zip(paper.iter().flatten()) {
            diff = diff.max((a - b).abs());
        }
        println!("  to_paper_frame vs the CSV's pixel mapping: max |Δ| = {diff:.2e}");
        assert!(diff < 1e-5 * paper[0][0], "{diff}");
        // And the directions agree texel by texel.
        let ours = e.texel_dir(100, 300);
        let theirs = paper_frame_texel_dir(e.width, e.height, 100, 300);
        let turned = DVec3::new(ours.x, -ours.y, -ours.z);
        assert!((theirs - turned).length() < 1e-12, "{theirs} vs {turned}");
    }

    /// Filament cmgen's `--sh-output` text: one "( r, g, b); // L.." line per coefficient.
    fn read_cmgen(rel: &str) -> Sh9 {
        parse_cmgen_sh(&read_data(rel)).unwrap_or_else(|e| panic!("{rel}: {e:#}"))
    }

    /// The 48 signed permutation matrices (rows: the output axes).
    fn signed_permutations() -> Vec<DMat3> {
        let perms = [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ];
        let mut out = Vec::new();
        for p in perms {
            for signs in 0..8 {
                let mut rows = [DVec3::ZERO; 3];
                for (r, row) in rows.iter_mut().enumerate() {
                    let s = if signs & (1 << r) != 0 { -1.0 } else { 1.0 };
                    row[p[r]] = s;
                }
                out.push(DMat3::from_cols(rows[0], rows[1], rows[2]).transpose());
            }
        }
        out
    }

    #[test]
    fn sh_courtyard_matches_filament_cmgen() {
        // (d): cmgen 1.9.25's radiance SH9 of courtyard. Fit its frame over the 48 signed axis
        // permutations of ours (cmgen direction = P·ours) and a scale, then check that the
        // irradiance file is the radiance file times Â_l (E, not E/π).
        let cmgen =
            read_cmgen("tables/filament_cmgen_sh/blender-data__courtyard__radiance_sh9.txt");
        let cmgen_irr =
            read_cmgen("tables/filament_cmgen_sh/blender-data__courtyard__irradiance_sh9.txt");
        let e = load_env("courtyard.hdr");
        let mut fits: Vec<(f64, f64, DMat3)> = signed_permutations()
            .into_iter()
            .map(|p| {
                let l = project_equirect_with(&e, |row, col| p * e.texel_dir(row, col));
                let (scale, worst) = fit_scale(&cmgen, &l);
                (worst / cmgen[0][0], scale, p)
            })
            .collect();
        fits.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (rel, scale, p) in &fits[..3] {
            println!(
                "cmgen frame candidate: cmgen = P·ours with rows {:?} {:?} {:?}: scale {scale:.5}, \
                 max |Δ|/L00_R = {rel:.2e}",
                p.row(0),
                p.row(1),
                p.row(2)
            );
        }
        let (rel, scale, p) = fits[0];
        // cmgen's frame: (x, y, z)_cmgen = (x, −y, −z)_ours — the paper's frame, as for Grace in
        // grace_sh9_crosscheck.csv — and its radiance SH is the plain projection ∫L·Y dω
        // (scale 1: not premultiplied by Â_l, nor by 1/π, nor windowed).
        let paper = DMat3::from_diagonal(DVec3::new(1.0, -1.0, -1.0));
        assert!(p.abs_diff_eq(paper, 0.0), "best frame {p}");
        assert!(
            fits[1].0 > 20.0 * rel,
            "frame fit not distinct: {:?}",
            fits[1]
        );
        // Measured: scale 1.0073, max |Δ| after it 7.3e-3 of L00_R (the next best frame: 0.71).
        assert!((scale - 1.0).abs() < 0.02, "{scale}");
        assert!(rel < 0.015, "{rel}");
        // Unscaled, through to_paper_frame and the exact projection:
        let ours = to_paper_frame(&project_equirect(&e));
        let mut worst = 0.0f64;
        for (a, b) in ours.iter().flatten().zip(cmgen.iter().flatten()) {
            worst = worst.max((a - b).abs());
        }
        println!(
            "courtyard vs cmgen, to_paper_frame(project_equirect), no scale: max |Δ| = {worst:.4} \
             ({:.2e} of L00_R)",
            worst / cmgen[0][0]
        );
        for (i, name) in SH9_NAMES.iter().enumerate() {
            println!("  {name:5} cmgen {:8.4?} ours {:8.4?}", cmgen[i], ours[i]);
        }
        // Measured 9.9e-3.
        assert!(worst / cmgen[0][0] < 0.02);
        // Grace Cathedral, where cmgen read the very file we read (grace_sh9_crosscheck.csv):
        // measured 1.16e-2 of L00_R, unscaled.
        let grace = read_cmgen("tables/filament_cmgen_sh/pbrt-v2__grace_latlong__radiance_sh9.txt");
        let ours = to_paper_frame(&project_equirect(&load_env("grace_latlong.exr")));
        let mut worst = 0.0f64;
        for (a, b) in ours.iter().flatten().zip(grace.iter().flatten()) {
            worst = worst.max((a - b).abs());
        }
        println!(
            "grace_latlong.exr vs cmgen, no scale: max |Δ| = {worst:.5} ({:.2e} of L00_R)",
            worst / grace[0][0]
        );
        assert!(worst / grace[0][0] < 0.02);
        // The irradiance file: Â_l·L_lm (E itself, not E/π).
        for i in 0..9 {
            let a_l = PI * A_OVER_PI[SH9_BAND[i]];
            for c in 0..3 {
                let want = a_l * cmgen[i][c];
                assert!(
                    (cmgen_irr[i][c] - want).abs() < 1e-5 * want.abs().max(1.0),
                    "{} {c}: {} vs {want}",
                    SH9_NAMES[i],
                    cmgen_irr[i][c]
                );
            }
        }
    }

    #[test]
    fn sh_cube_projection_matches_equirect() {
        // (e): a cube resampled from the equirect as the GPU pass does (4×4 bilinear taps per
        // texel), rounded to fp16 as read_cube_level returns it, projected with project_cube.
        let e = load_env("courtyard.hdr");
        let want = project_equirect(&e);
        for n in [32, 64] {
            let mut faces = Vec::with_capacity(6 * n * n);
            for face in 0..6 {
                for j in 0..n {
                    for i in 0..n {
                        let t = cube_texel_from_equirect(&e, face, n, i, j, 4);
                        let h = |x: f64| half::f16::from_f64(x).to_f32();
                        faces.push([h(t.x), h(t.y), h(t.z), 1.0]);
                    }
                }
            }
            let got = project_cube(&faces, n);
            let mut worst = 0.0f64;
            for (g, w) in got.iter().zip(&want) {
                for c in 0..3 {
                    worst = worst.max((g[c] - w[c]).abs() / want[0][c]);
                }
            }
            println!("cube {n}² vs equirect 1024×512 (courtyard): max |ΔL_i|/L00 = {worst:.2e}");
            // Measured 3.9e-3 (32²) and 3.6e-4 (64²).
            let bound = if n == 32 { 8e-3 } else { 1e-3 };
            assert!(worst < bound, "{n}: {worst}");
        }
    }

    #[test]
    fn sh_never_negative_fixes_sunrise_and_grace() {
        // (f): raw SH9 irradiance goes negative on sunrise (a bright low sun opposite a dark
        // ground) and Grace Cathedral, not on sunset (its lowest E/π is 18% of its mean); the
        // fixed coefficients are ≥ 0 on the 4096 directions and on a denser set, and a map that
        // never goes negative is left alone.
        let check = fibonacci_sphere(4096);
        let dense = fibonacci_sphere(100_000);
        for (file, goes_negative) in [
            ("sunrise.hdr", true),
            ("grace_latlong.exr", true),
            ("sunset.hdr", false),
        ] {
            let e = load_env(file);
            let l = project_equirect(&e);
            for window in [Window::None, Window::Hanning(4.0)] {
                let min_on = |l: &Sh9, dirs: &[DVec3]| {
                    dirs.iter()
                        .map(|n| irradiance_sh9(l, *n, window))
                        .fold(DVec3::INFINITY, DVec3::min)
                };
                let raw = min_on(&l, &check);
                let fixed = sh9_never_negative(&l, window);
                let fixed_min = min_on(&fixed, &check);
                let fixed_dense = min_on(&fixed, &dense);
                let mean = DVec3::from(l[0]) * K00;
                let scales: Vec<f64> = (0..3).map(|c| fixed[1][c] / l[1][c]).collect();
                println!(
                    "{file} {window:?}: raw min E/π {raw:.4} (mean {mean:.4}); L1/L2 scaled by \
                     {scales:.4?}; fixed min {:.2e} (4096), {:.2e} (100k)",
                    fixed_min.min_element(),
                    fixed_dense.min_element()
                );
                if window == Window::None {
                    assert_eq!(
                        raw.min_element() < 0.0,
                        goes_negative,
                        "{file}: raw min {raw}"
                    );
                }
                if raw.min_element() > 0.0 {
                    assert_eq!(fixed, l, "{file}: changed although never negative");
                }
                assert!(fixed_min.min_element() >= 0.0, "{file}: {fixed_min}");
                assert!(fixed_dense.min_element() >= 0.0, "{file}: {fixed_dense}");
                // L00 is kept; a fixed map needs no further fix.
                assert_eq!(fixed[0], l[0]);
                assert_eq!(sh9_never_negative(&fixed, window), fixed);
                assert!(sh9_minimum(&fixed, window).min_element() >= 0.0);
            }
        }
    }

    #[test]
    fn sh_windows_and_gpu_coefficients() {
        assert_eq!(Window::None.band_factor(2), 1.0);
        let h3: Vec<f64> = (0..4)
            .map(|l| Window::Hanning(3.0).band_factor(l))
            .collect();
        for (got, want) in h3.iter().zip([1.0, 0.75, 0.25, 0.0]) {
            assert!((got - want).abs() < 1e-15, "{h3:?}");
        }
        let l3 = Window::Lanczos(3.0);
        assert_eq!(l3.band_factor(0), 1.0);
        let x = PI / 3.0;
        assert!((l3.band_factor(1) - x.sin() / x).abs() < 1e-15);
        assert_eq!(l3.band_factor(3), 0.0);
        // The shader's sum Σ c_i·Y_i(n) is irradiance_sh9 (to f32).
        let l = project_equirect(&load_env("courtyard.hdr"));
        for window in [Window::None, Window::Hanning(4.0)] {
            let gpu = sh9_to_gpu(&l, window);
            for n in fibonacci_sphere(50) {
                let y = sh9_basis(n);
                let shader: DVec3 = (0..9)
                    .map(|i| {
                        DVec3::new(gpu[i][0] as f64, gpu[i][1] as f64, gpu[i][2] as f64) * y[i]
                    })
                    .sum();
                let want = irradiance_sh9(&l, n, window);
                assert!((shader - want).length() < 1e-6 * want.length(), "{n}");
                assert!(gpu.iter().all(|c| c[3] == 0.0));
            }
        }
    }

    /// Measurement, not an assertion: SH9 irradiance against the full float64 sum over every texel,
    /// 2000 Fibonacci normals, per-normal relative error |ΔE|/|E| (RGB norm). Long (25 s), so kept
    /// out of the suite: `cargo test --release -p renderer --lib -- --ignored sh9_error`.
    #[test]
    #[ignore = "a measurement; run with --ignored"]
    fn sh9_error_against_reference_on_every_map() {
        let normals = fibonacci_sphere(2000);
        // The fix: none, sh9_never_negative, or the alternative it rejects (raise L00 per channel
        // by the deficit), for comparison.
        #[derive(Clone, Copy, PartialEq)]
        enum Fix {
            Raw,
            ScaleBands,
            RaiseL00,
        }
        let variants = [
            ("none", Window::None, Fix::Raw),
            ("nonneg", Window::None, Fix::ScaleBands),
            ("raiseL00", Window::None, Fix::RaiseL00),
            ("hann3", Window::Hanning(3.0), Fix::Raw),
            ("hann4", Window::Hanning(4.0), Fix::Raw),
            ("hann8", Window::Hanning(8.0), Fix::Raw),
            ("lanczos3", Window::Lanczos(3.0), Fix::Raw),
            ("lanczos8", Window::Lanczos(8.0), Fix::Raw),
        ];
        println!("SH9 irradiance vs reference::irradiance, 2000 normals: rel RMS / max (RGB norm)");
        for file in every_map() {
            let e = load_env(&file);
            let truth = irradiance_many(&e, &normals);
            let l = project_equirect(&e);
            let mut line = format!("  {file:18}");
            for (name, window, fix) in variants {
                let l = match fix {
                    Fix::Raw => l,
                    Fix::ScaleBands => sh9_never_negative(&l, window),
                    Fix::RaiseL00 => {
                        let deficit = (-sh9_minimum(&l, window)).max(DVec3::ZERO);
                        let mut raised = l;
                        raised[0] = (DVec3::from(l[0]) + deficit / K00).to_array();
                        raised
                    }
                };
                let (mut sum2, mut worst) = (0.0f64, 0.0f64);
                for (n, t) in normals.iter().zip(&truth) {
                    let rel = (irradiance_sh9(&l, *n, window) - *t).length() / t.length();
                    sum2 += rel * rel;
                    worst = worst.max(rel);
                }
                let rms = (sum2 / normals.len() as f64).sqrt();
                line += &format!(" | {name} {:.2}% / {:.1}%", 100.0 * rms, 100.0 * worst);
            }
            // Lowest E/π over the mean, per channel (the worst channel): SH9 and the truth.
            let mean = DVec3::from(l[0]) * K00;
            let sh_min = sh9_minimum(&l, Window::None) / mean;
            let true_min = truth.iter().fold(DVec3::INFINITY, |m, t| m.min(*t)) / mean;
            line += &format!(
                " | min/mean SH9 {:.3} true {:.3}",
                sh_min.min_element(),
                true_min.min_element()
            );
            // Filament cmgen's radiance SH9 of the same map, in the paper's frame, unscaled.
            let stem = file.split('.').next().unwrap();
            let cmgen_file = if stem == "grace_latlong" {
                "pbrt-v2__grace_latlong__radiance_sh9.txt".to_string()
            } else {
                format!("blender-data__{stem}__radiance_sh9.txt")
            };
            let cmgen = read_cmgen(&format!("tables/filament_cmgen_sh/{cmgen_file}"));
            let ours = to_paper_frame(&l);
            let worst = ours
                .iter()
                .flatten()
                .zip(cmgen.iter().flatten())
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            let (scale, _) = fit_scale(&cmgen, &ours);
            line += &format!(
                " | cmgen max|Δ|/L00 {:.2e} lsq scale {scale:.4}",
                worst / l[0].iter().fold(0.0f64, |m, c| m.max(*c))
            );
            println!("{line}");
        }
    }
}
