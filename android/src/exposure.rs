//! Exposure of a camera frame from its capture result → `renderer::capture::Exposure`.

use renderer::capture::Exposure;

/// The capture-result values that set a frame's exposure.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ExposureMetadata {
    /// `ACAMERA_SENSOR_EXPOSURE_TIME`, nanoseconds.
    pub exposure_time_ns: Option<i64>,
    /// `ACAMERA_SENSOR_SENSITIVITY`, ISO 12232 arithmetic speed.
    pub sensitivity: Option<i32>,
    /// `ACAMERA_CONTROL_POST_RAW_SENSITIVITY_BOOST`, in units of 1/100 (100 = no boost): the gain
    /// the ISP applies after RAW, part of the effective sensitivity of YUV output.
    pub post_raw_boost: Option<i32>,
    /// `ACAMERA_LENS_APERTURE` of the result (f-number).
    pub aperture: Option<f32>,
}

/// The exposure, or `None` when the time or sensitivity is missing or not positive. A missing
/// aperture falls back to `fixed_aperture` (the first `ACAMERA_LENS_INFO_AVAILABLE_APERTURES`:
/// phone lenses mostly have one).
pub fn exposure(m: &ExposureMetadata, fixed_aperture: Option<f32>) -> Option<Exposure> {
    let t = m.exposure_time_ns.filter(|t| *t > 0)? as f64 * 1e-9;
    let iso = m.sensitivity.filter(|s| *s > 0)? as f64;
    let boost = m.post_raw_boost.filter(|b| *b > 0).unwrap_or(100) as f64 / 100.0;
    let n = m
        .aperture
        .or(fixed_aperture)
        .filter(|n| n.is_finite() && *n > 0.0)? as f64;
    let e = Exposure {
        exposure_time_s: t,
        iso: iso * boost,
        f_number: n,
    };
    e.is_valid().then_some(e)
}

/// The forward pass's exposure that shows captured radiance as the camera exposed it: the capture
/// pass divides linear values by the frame's exposure relative to `Exposure::REFERENCE`
/// (`FrameCamera::gain`), so multiplying by the same ratio gives the camera's picture back.
pub fn display_exposure(e: &Exposure) -> f64 {
    e.relative() / Exposure::REFERENCE.relative()
}

/// Exposure changes eased in the log domain (the auto-exposure of a phone steps in 1/3 EV and
/// jitters): `alpha` of the way from `previous` towards `new` per frame; the first value as is.
pub fn smooth_exposure(previous: Option<f64>, new: f64, alpha: f64) -> f64 {
    match previous {
        Some(p) if p > 0.0 && new > 0.0 => (p.ln() + alpha * (new.ln() - p.ln())).exp(),
        _ => new,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn near(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9 * (1.0 + b.abs())
    }

    #[test]
    fn from_a_capture_result() {
        // 1/30 s at ISO 400, f/1.8: EV100 = log2(1.8² · 30) - log2(4).
        let m = ExposureMetadata {
            exposure_time_ns: Some(33_333_333),
            sensitivity: Some(400),
            post_raw_boost: Some(100),
            aperture: Some(1.8),
        };
        let e = exposure(&m, None).unwrap();
        assert!(near(e.exposure_time_s, 0.033_333_333));
        assert!(near(e.iso, 400.0) && near(e.f_number, 1.8f32 as f64));
        let expected = ((1.8f32 as f64).powi(2) / 0.033_333_333).log2() - 2.0;
        assert!((e.ev100() - expected).abs() < 1e-9, "{}", e.ev100());
        assert!((e.ev100() - 4.603).abs() < 1e-3);
        // A post-RAW boost of 2x doubles the effective sensitivity.
        let b = exposure(
            &ExposureMetadata {
                post_raw_boost: Some(200),
                ..m
            },
            None,
        )
        .unwrap();
        assert!(near(b.iso, 800.0) && near(b.relative(), 2.0 * e.relative()));
    }

    #[test]
    fn fallbacks_and_refusals() {
        let m = ExposureMetadata {
            exposure_time_ns: Some(10_000_000),
            sensitivity: Some(100),
            post_raw_boost: None,
            aperture: None,
        };
        // No aperture in the result: the lens's fixed one.
        let e = exposure(&m, Some(2.0)).unwrap();
        assert!(near(e.f_number, 2.0) && near(e.iso, 100.0));
        assert!(near(e.relative(), 0.01 / 4.0));
        assert!(exposure(&m, None).is_none());
        let zero_time = ExposureMetadata {
            exposure_time_ns: Some(0),
            ..m
        };
        assert!(exposure(&zero_time, Some(2.0)).is_none());
        let no_iso = ExposureMetadata {
            sensitivity: None,
            ..m
        };
        assert!(exposure(&no_iso, Some(2.0)).is_none());
        assert!(exposure(&m, Some(f32::NAN)).is_none());
    }

    #[test]
    fn display_exposure_undoes_the_capture_gain() {
        assert!(near(display_exposure(&Exposure::REFERENCE), 1.0));
        let e = Exposure {
            exposure_time_s: 0.02,
            iso: 400.0,
            f_number: 2.0,
        };
        // 2x time, 4x sensitivity, 1/4 from f/2: 2.
        assert!(near(display_exposure(&e), 2.0));
        let camera = renderer::capture::FrameCamera {
            width: 1,
            height: 1,
            intrinsics: renderer::capture::Intrinsics {
                fx: 1.0,
                fy: 1.0,
                cx: 0.5,
                cy: 0.5,
            },
            distortion: Default::default(),
            world_from_camera: glam::DQuat::IDENTITY,
            exposure: e,
            response: renderer::capture::Response::Srgb,
            white_balance: [1.0; 3],
            vignetting: renderer::capture::Vignetting::NONE,
        };
        assert!(near(camera.gain()[0] * display_exposure(&e), 1.0));
    }

    #[test]
    fn smoothing_in_stops() {
        assert_eq!(smooth_exposure(None, 3.0, 0.2), 3.0);
        assert!(near(smooth_exposure(Some(1.0), 4.0, 0.5), 2.0));
        assert!(near(smooth_exposure(Some(2.0), 2.0, 0.1), 2.0));
        assert_eq!(smooth_exposure(Some(0.0), 4.0, 0.5), 4.0);
    }
}
