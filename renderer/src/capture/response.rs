//! The photometric camera model that panorama tools solve (Hugin's `ResponseTransform`): a pixel
//! at position p records
//!
//!   I = f(e · V(p) · w · L)
//!
//! for scene radiance L, exposure e (`Exposure`), per-channel white balance w, radial vignetting
//! V and the camera response f. The capture inverts it per pixel on the GPU (yuv.glsl); here are
//! the float64 twins and the table the GPU reads for an EMoR response.

use crate::shaders::config::CAPTURE_RESPONSE_TABLE;
use anyhow::{bail, Context as _, Result};
use glam::DVec2;

/// The camera response f: linear sensor value (0..1) → encoded value (0..1). The capture applies
/// its inverse.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Response {
    /// The sRGB transfer function (IEC 61966-2-1), the default for phone JPEG/YUV output.
    Srgb,
    /// Already linear.
    Linear,
    /// A pure power law: encoded = value^(1/gamma), so linear = encoded^gamma.
    Gamma(f64),
    /// Grossberg & Nayar's Empirical Model of Response (IEEE PAMI 26(10), 2004), as PanoTools and
    /// Hugin use it: f(x) = f0(x) + Σ c_k h_k(x) with the mean curve f0 and the first five
    /// principal components h_k of their database of measured responses (a `.pto`'s `Ra`..`Re`),
    /// each sampled at x = i/1023 and linear between (Hugin's `createEMoRLUT`, its float path: for
    /// 8-bit images Hugin resamples the curve to 256 knots first, which on durlach's curve moves the
    /// inverse of codes 1-5 by 12-149% and of codes 8 and up by under 0.2%). The basis ships in
    /// `renderer/assets/emor.json`. Must rise strictly ([`Response::validate`]; nona instead
    /// clamps a falling curve flat and renders it).
    Emor([f64; 5]),
}

/// Samples of each EMoR curve, at x = i / (EMOR_SAMPLES - 1).
const EMOR_SAMPLES: usize = 1024;

#[derive(serde::Deserialize)]
struct EmorBasis {
    f0: Vec<f64>,
    h: Vec<Vec<f64>>,
}

const EMOR_JSON: &str = include_str!("../../assets/emor.json");

fn emor_basis() -> &'static EmorBasis {
    static BASIS: std::sync::OnceLock<EmorBasis> = std::sync::OnceLock::new();
    BASIS.get_or_init(|| {
        let b: EmorBasis = serde_json::from_str(EMOR_JSON)
            .context("renderer/assets/emor.json")
            .expect("the shipped EMoR basis parses");
        assert!(
            b.f0.len() == EMOR_SAMPLES
                && b.h.len() == 5
                && b.h.iter().all(|h| h.len() == EMOR_SAMPLES),
            "renderer/assets/emor.json: f0 and five components of {EMOR_SAMPLES} samples"
        );
        b
    })
}

/// Sample i of the EMoR curve with coefficients `c`.
fn emor_knot(c: &[f64; 5], i: usize) -> f64 {
    let b = emor_basis();
    b.f0[i] + c.iter().zip(&b.h).map(|(c, h)| c * h[i]).sum::<f64>()
}

fn emor_forward(c: &[f64; 5], x: f64) -> f64 {
    let t = x.clamp(0.0, 1.0) * (EMOR_SAMPLES - 1) as f64;
    let i = (t as usize).min(EMOR_SAMPLES - 2);
    let (a, b) = (emor_knot(c, i), emor_knot(c, i + 1));
    a + (b - a) * (t - i as f64)
}

/// The exact inverse of the piecewise-linear curve (validated to rise strictly): the segment that
/// holds `v` by bisection over the knots, then the point on it.
fn emor_inverse(c: &[f64; 5], v: f64) -> f64 {
    let (first, last) = (emor_knot(c, 0), emor_knot(c, EMOR_SAMPLES - 1));
    if v <= first {
        return 0.0;
    }
    if v >= last {
        return 1.0;
    }
    // Invariant: knot(lo) <= v < knot(hi).
    let (mut lo, mut hi) = (0, EMOR_SAMPLES - 1);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if emor_knot(c, mid) <= v {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let (a, b) = (emor_knot(c, lo), emor_knot(c, hi));
    (lo as f64 + (v - a) / (b - a)) / (EMOR_SAMPLES - 1) as f64
}

impl Response {
    /// Encoded value → linear sensor value (the inverse response), float64.
    pub fn to_linear(&self, v: f64) -> f64 {
        match *self {
            Response::Srgb => crate::color::srgb_decode(v),
            Response::Linear => v,
            Response::Gamma(g) => v.max(0.0).powf(g),
            Response::Emor(c) => emor_inverse(&c, v),
        }
    }

    /// Linear sensor value (0..1) → encoded value: the response itself (what a camera, or the
    /// virtual phone, writes).
    pub fn encode(&self, x: f64) -> f64 {
        match *self {
            Response::Srgb => crate::color::srgb_encode(x),
            Response::Linear => x,
            Response::Gamma(g) => x.max(0.0).powf(1.0 / g),
            Response::Emor(c) => emor_forward(&c, x),
        }
    }

    /// Refuses a response the capture cannot invert: a non-finite or non-positive power, or an
    /// EMoR curve that does not rise strictly (two exposures would give one value).
    pub fn validate(&self, name: &str) -> Result<()> {
        match *self {
            Response::Srgb | Response::Linear => Ok(()),
            Response::Gamma(g) if g.is_finite() && g > 0.0 => Ok(()),
            Response::Gamma(g) => bail!("{name}: response exponent {g} is not positive"),
            Response::Emor(c) => {
                if c.iter().any(|v| !v.is_finite()) {
                    bail!("{name}: EMoR response coefficients {c:?} are not finite");
                }
                let mut previous = emor_knot(&c, 0);
                for i in 1..EMOR_SAMPLES {
                    let k = emor_knot(&c, i);
                    if k <= previous {
                        bail!(
                            "{name}: the EMoR response (Ra..Re {c:?}) is not monotonic: it goes \
                             from {previous:.5} down to {k:.5} at exposure {:.4} of its range; \
                             such a response cannot be inverted, the image is refused",
                            i as f64 / (EMOR_SAMPLES - 1) as f64
                        );
                    }
                    previous = k;
                }
                Ok(())
            }
        }
    }

    /// How the GPU decodes it (camera.glsl `CaptureParams::blend`): (mode, exponent), mode 0 sRGB,
    /// 1 linear, 2 power law, 3 the inverse table.
    pub(crate) fn gpu_mode(&self) -> (f32, f32) {
        match *self {
            Response::Srgb => (0.0, 1.0),
            Response::Linear => (1.0, 1.0),
            Response::Gamma(g) => (2.0, g as f32),
            Response::Emor(_) => (3.0, 1.0),
        }
    }

    /// The inverse as the GPU reads it for an EMoR response (yuv.glsl `inverse_response`):
    /// CAPTURE_RESPONSE_TABLE values of f⁻¹(u²) at u = j / (CAPTURE_RESPONSE_TABLE - 1), linear
    /// between. Indexed by √v: an EMoR curve is steepest at black (its first sample reaches 3
    /// codes of 255), where a table uniform in v put 3.5% errors at the darkest values of the
    /// durlach curve; in √v the worst is 0.95% there and 0.011 of a code mapped back through f
    /// (both measured over v ≤ 250/255 on the durlach curves). Zeros for the other responses.
    pub fn inverse_table(&self) -> Vec<f32> {
        let n = CAPTURE_RESPONSE_TABLE as usize;
        match self {
            Response::Emor(_) => (0..n)
                .map(|j| {
                    let u = j as f64 / (n - 1) as f64;
                    self.to_linear(u * u) as f32
                })
                .collect(),
            _ => vec![0.0; n],
        }
    }
}

/// Radial vignetting, as Hugin models it (`Vm5` in a `.pto`, radial with division): a pixel at
/// position p receives V(r) = Va + Vb r² + Vc r⁴ + Vd r⁶ of the light at the centre, with r the
/// distance from the vignetting centre (the frame's centre shifted by `centre_shift`, pixels) in
/// units of half the frame's diagonal. Pixel centres at +0.5, as everywhere in the capture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vignetting {
    /// Va, Vb, Vc, Vd.
    pub coefficients: [f64; 4],
    /// The centre's offset from the frame's centre (Vx, Vy), pixels.
    pub centre_shift: DVec2,
}

/// The least vignetting accepted anywhere on a frame: a lens passing under 5% of its centre's light
/// there would multiply the pixel's noise and quantisation by more than 20.
pub const MIN_VIGNETTING: f64 = 0.05;

impl Vignetting {
    /// No vignetting: V = 1 everywhere.
    pub const NONE: Vignetting = Vignetting {
        coefficients: [1.0, 0.0, 0.0, 0.0],
        centre_shift: DVec2::ZERO,
    };

    pub fn is_none(&self) -> bool {
        self.coefficients == Vignetting::NONE.coefficients
    }

    /// The centre, in pixels of a `width` × `height` frame.
    pub fn centre(&self, width: u32, height: u32) -> DVec2 {
        DVec2::new(width as f64, height as f64) * 0.5 + self.centre_shift
    }

    /// 1 / (half the frame's diagonal)²: r² per squared pixel.
    pub fn radius_scale(width: u32, height: u32) -> f64 {
        4.0 / ((width as f64).powi(2) + (height as f64).powi(2))
    }

    /// V at pixel position `pixel` of a `width` × `height` frame.
    pub fn factor(&self, width: u32, height: u32, pixel: DVec2) -> f64 {
        let s = (pixel - self.centre(width, height)).length_squared()
            * Self::radius_scale(width, height);
        self.polynomial(s)
    }

    /// V as a cubic in s = r².
    fn polynomial(&self, s: f64) -> f64 {
        let [a, b, c, d] = self.coefficients;
        ((d * s + c) * s + b) * s + a
    }

    /// Refuses vignetting that is not finite, or under [`MIN_VIGNETTING`] somewhere on a `width` ×
    /// `height` frame (the capture divides by it): the cubic in r² is checked at r = 0, at the
    /// farthest corner and where its derivative vanishes in between.
    pub fn validate(&self, width: u32, height: u32, name: &str) -> Result<()> {
        let coefficients = self.coefficients;
        if coefficients.iter().any(|v| !v.is_finite()) || !self.centre_shift.is_finite() {
            bail!("{name}: vignetting {self:?} is not finite");
        }
        let centre = self.centre(width, height);
        let far = [0.0, width as f64]
            .into_iter()
            .flat_map(|x| {
                [0.0, height as f64].map(|y| (DVec2::new(x, y) - centre).length_squared())
            })
            .fold(0.0, f64::max)
            * Self::radius_scale(width, height);
        let [_, b, c, d] = coefficients;
        // V'(s) = 3d s² + 2c s + b: its real roots inside (0, far), by the form that does not
        // cancel when 3d is tiny against 2c (q = -(B + sign(B) √disc) / 2, roots q/A and C/q).
        let mut candidates = vec![0.0, far];
        let (qa, qb, qc) = (3.0 * d, 2.0 * c, b);
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= 0.0 {
            let q = -0.5 * (qb + qb.signum() * disc.sqrt());
            candidates.extend([q / qa, qc / q].into_iter().filter(|s| s.is_finite()));
        }
        for s in candidates.into_iter().filter(|s| (0.0..=far).contains(s)) {
            let v = self.polynomial(s);
            if v.is_nan() || v < MIN_VIGNETTING {
                bail!(
                    "{name}: vignetting Va..Vd {coefficients:?} is {v:.4} at {:.3} of the \
                     half-diagonal from its centre: under {MIN_VIGNETTING} inside the frame",
                    s.sqrt()
                );
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The durlach B project's response (`hugin_B_commitf1242cf_upright.pto`, image 0).
    pub const DURLACH_B: [f64; 5] = [
        -1.19880545139313,
        0.773304641246796,
        0.658584117889404,
        0.124692909419537,
        -0.341045618057251,
    ];

    #[test]
    fn emor_inverts_its_curve() {
        let r = Response::Emor(DURLACH_B);
        r.validate("durlach").unwrap();
        assert_eq!(r.encode(0.0), 0.0);
        assert!((r.encode(1.0) - 1.0).abs() < 1e-6);
        for k in 0..=1000 {
            let x = k as f64 / 1000.0;
            let back = r.to_linear(r.encode(x));
            assert!((back - x).abs() < 1e-12, "{x} -> {back}");
        }
        // The mean curve f0 (all coefficients 0) at its own knot 512.
        let f0 = Response::Emor([0.0; 5]);
        assert!((f0.encode(512.0 / 1023.0) - emor_basis().f0[512]).abs() < 1e-15);
    }

    #[test]
    fn the_table_stays_within_its_stated_error() {
        let r = Response::Emor(DURLACH_B);
        let t = r.inverse_table();
        let n = t.len();
        let mut worst = 0.0f64;
        for k in 1..=20000 {
            let v = k as f64 / 20000.0 * 250.0 / 255.0;
            let u = v.sqrt() * (n - 1) as f64;
            let j = (u as usize).min(n - 2);
            let g = t[j] as f64 + (t[j + 1] as f64 - t[j] as f64) * (u - j as f64);
            let exact = r.to_linear(v);
            worst = worst.max((g - exact).abs() / exact.max(1e-3));
        }
        assert!(worst < 1e-2, "{worst}");
    }

    #[test]
    fn a_falling_response_is_refused() {
        // Rb = 3 bends f0 back down in its first tenth (the basis falls in 34 of its steps).
        let e = Response::Emor([0.0, 3.0, 0.0, 0.0, 0.0])
            .validate("IMG_7.JPG")
            .unwrap_err();
        assert!(
            e.to_string().contains("IMG_7.JPG: the EMoR response"),
            "{e}"
        );
        assert!(e.to_string().contains("not monotonic"), "{e}");
        assert!(Response::Emor([f64::NAN, 0.0, 0.0, 0.0, 0.0])
            .validate("x")
            .is_err());
        assert!(Response::Gamma(0.0).validate("x").is_err());
    }

    #[test]
    fn vignetting_is_checked_where_it_turns() {
        let durlach = Vignetting {
            coefficients: [1.0, -0.213967, 0.487284, -0.455218],
            centre_shift: DVec2::ZERO,
        };
        durlach.validate(2560, 1920, "P1060369.JPG").unwrap();
        let corner = durlach.factor(2560, 1920, DVec2::ZERO);
        assert!((corner - (1.0 - 0.213967 + 0.487284 - 0.455218)).abs() < 1e-12);
        assert_eq!(durlach.factor(2560, 1920, DVec2::new(1280.0, 960.0)), 1.0);
        // Positive at both ends, zero in between (a dip to 0 at r² = 0.5); a cubic that dips to
        // -0.29 at r² = 0.406 while 0.3 and 0.8 at the ends; the same with a tiny cubic term, where
        // the textbook quadratic formula loses the root (it cancels to 0).
        for (c, at) in [
            ([1.0, -4.0, 4.0, 0.0], "0.707"),
            ([0.3, -3.0, 4.0, -0.5], "0.637"),
            ([0.2, -1.0, 1.0, 1e-17], "0.707"),
        ] {
            let dip = Vignetting {
                coefficients: c,
                ..Vignetting::NONE
            };
            let e = dip.validate(64, 48, "dip.jpg").unwrap_err();
            assert!(e.to_string().contains("dip.jpg: vignetting"), "{e}");
            assert!(e.to_string().contains(&format!("at {at} of")), "{c:?}: {e}");
        }
        // A shifted centre puts a corner farther out.
        let shifted = Vignetting {
            coefficients: [1.0, -0.9, 0.0, 0.0],
            centre_shift: DVec2::new(20.0, 0.0),
        };
        assert!(shifted.validate(64, 48, "s").is_err());
        assert!(Vignetting {
            centre_shift: DVec2::ZERO,
            ..shifted
        }
        .validate(64, 48, "s")
        .is_ok());
    }
}
