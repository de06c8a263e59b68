//! Camera intrinsics from the camera characteristics, in pixels of the frame as delivered, and
//! their rotation and fit into the display.
//!
//! Camera2 describes geometry in sensor pixels: `ACAMERA_LENS_INTRINSIC_CALIBRATION` is
//! [f_x, f_y, c_x, c_y, s] in pixels of `ACAMERA_SENSOR_INFO_PRE_CORRECTION_ACTIVE_ARRAY_SIZE`
//! ((0, 0) at its top-left corner); `ACAMERA_SENSOR_INFO_PHYSICAL_SIZE` (mm) is the size of the
//! full `ACAMERA_SENSOR_INFO_PIXEL_ARRAY_SIZE`. An output stream at zoom 1 is the active array
//! scaled to the stream's size, cropped symmetrically to the stream's aspect ratio
//! (`ACAMERA_SCALER_CROP_REGION` = the whole array): so a point at array pixel p lands on stream
//! pixel s·p - (s·A - W)/2 per axis, with s = max(W/A_w, H/A_h).

use renderer::capture::Intrinsics;

use crate::orientation::Quarter;

/// The scale and offset that map sensor-array pixels to the pixels of a `width` x `height`
/// stream produced from an `array_w` x `array_h` region (full region, centred crop). The same cover
/// fit puts the turned frame on the display (`fit_cover`, and its inverse in `background`).
pub(crate) fn array_to_stream(
    array_w: f64,
    array_h: f64,
    width: f64,
    height: f64,
) -> (f64, f64, f64) {
    let s = (width / array_w).max(height / array_h);
    (s, 0.5 * (s * array_w - width), 0.5 * (s * array_h - height))
}

/// From `ACAMERA_LENS_INTRINSIC_CALIBRATION` (`cal` = [f_x, f_y, c_x, c_y, skew]) given in pixels
/// of the pre-correction active array (`array_w` x `array_h`), for a `width` x `height` stream.
/// The skew (0 on every device seen so far) is not representable and is dropped. `None` when the
/// values are not positive and finite.
pub fn from_calibration(
    cal: [f32; 5],
    array_w: i32,
    array_h: i32,
    width: u32,
    height: u32,
) -> Option<Intrinsics> {
    let [fx, fy, cx, cy, _skew] = cal.map(|v| v as f64);
    if ![fx, fy, cx, cy].iter().all(|v| v.is_finite())
        || fx <= 0.0
        || fy <= 0.0
        || array_w <= 0
        || array_h <= 0
        || width == 0
        || height == 0
    {
        return None;
    }
    let (s, ox, oy) = array_to_stream(array_w as f64, array_h as f64, width as f64, height as f64);
    Some(Intrinsics {
        fx: s * fx,
        fy: s * fy,
        cx: s * cx - ox,
        cy: s * cy - oy,
    })
}

/// What the characteristics say about the optics when there is no intrinsic calibration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Optics {
    /// `ACAMERA_LENS_FOCAL_LENGTH` of the result, or the first
    /// `ACAMERA_LENS_INFO_AVAILABLE_FOCAL_LENGTHS`, in mm.
    pub focal_length_mm: f32,
    /// `ACAMERA_SENSOR_INFO_PHYSICAL_SIZE`: width, height in mm of the full pixel array.
    pub physical_size_mm: [f32; 2],
    /// `ACAMERA_SENSOR_INFO_PIXEL_ARRAY_SIZE`: width, height in pixels.
    pub pixel_array: [i32; 2],
    /// Width and height of `ACAMERA_SENSOR_INFO_ACTIVE_ARRAY_SIZE` (the region streams come from).
    pub active_array: [i32; 2],
}

/// Pinhole intrinsics from the focal length and the sensor's physical size: the pixel pitch is
/// physical size / pixel array, the focal length in array pixels is f / pitch, the principal
/// point the stream's centre (the lens is assumed centred on the active array).
pub fn from_optics(o: &Optics, width: u32, height: u32) -> Option<Intrinsics> {
    let [pw, ph] = o.physical_size_mm.map(|v| v as f64);
    let [nx, ny] = o.pixel_array.map(|v| v as f64);
    let [ax, ay] = o.active_array.map(|v| v as f64);
    let f = o.focal_length_mm as f64;
    let all = [pw, ph, nx, ny, ax, ay, f];
    if !all.iter().all(|v| v.is_finite() && *v > 0.0) || width == 0 || height == 0 {
        return None;
    }
    let (fx_array, fy_array) = (f * nx / pw, f * ny / ph);
    let (s, ..) = array_to_stream(ax, ay, width as f64, height as f64);
    Some(Intrinsics {
        fx: s * fx_array,
        fy: s * fy_array,
        cx: 0.5 * width as f64,
        cy: 0.5 * height as f64,
    })
}

/// The calibration when present and valid, else the optics; `None` when neither is usable.
pub fn camera_intrinsics(
    calibration: Option<([f32; 5], [i32; 2])>,
    optics: Option<&Optics>,
    width: u32,
    height: u32,
) -> Option<(Intrinsics, &'static str)> {
    calibration
        .and_then(|(cal, [aw, ah])| from_calibration(cal, aw, ah, width, height))
        .map(|i| (i, "lens intrinsic calibration"))
        .or_else(|| {
            optics
                .and_then(|o| from_optics(o, width, height))
                .map(|i| (i, "focal length and sensor size"))
        })
}

/// Intrinsics of the image turned clockwise by `turn` (a `width` x `height` image becomes
/// `height` x `width` for odd turns): a pixel (u, v) moves to (H - v, u) for 90°, (W - u, H - v)
/// for 180°, (v, W - u) for 270°. Returns the turned intrinsics and size.
pub fn rotate(i: &Intrinsics, width: u32, height: u32, turn: Quarter) -> (Intrinsics, u32, u32) {
    let (w, h) = (width as f64, height as f64);
    match turn {
        Quarter::R0 => (*i, width, height),
        Quarter::R90 => (
            Intrinsics {
                fx: i.fy,
                fy: i.fx,
                cx: h - i.cy,
                cy: i.cx,
            },
            height,
            width,
        ),
        Quarter::R180 => (
            Intrinsics {
                fx: i.fx,
                fy: i.fy,
                cx: w - i.cx,
                cy: h - i.cy,
            },
            width,
            height,
        ),
        Quarter::R270 => (
            Intrinsics {
                fx: i.fy,
                fy: i.fx,
                cx: i.cy,
                cy: w - i.cx,
            },
            height,
            width,
        ),
    }
}

/// The intrinsics of a `width` x `height` image shown filling a `display_w` x `display_h`
/// viewport, scaled to cover it and cropped symmetrically (no letterbox bars).
pub fn fit_cover(
    i: &Intrinsics,
    width: u32,
    height: u32,
    display_w: u32,
    display_h: u32,
) -> Intrinsics {
    let (s, ox, oy) = array_to_stream(
        width as f64,
        height as f64,
        display_w as f64,
        display_h as f64,
    );
    Intrinsics {
        fx: s * i.fx,
        fy: s * i.fy,
        cx: s * i.cx - ox,
        cy: s * i.cy - oy,
    }
}

/// Where pixel (u, v) of a `width` x `height` image goes when the image is turned clockwise.
pub fn rotate_pixel(u: f64, v: f64, width: u32, height: u32, turn: Quarter) -> (f64, f64) {
    let (w, h) = (width as f64, height as f64);
    match turn {
        Quarter::R0 => (u, v),
        Quarter::R90 => (h - v, u),
        Quarter::R180 => (w - u, h - v),
        Quarter::R270 => (v, w - u),
    }
}

/// A tilted phone pose and a 640x480 camera's intrinsics (principal point off centre), shared by
/// the projection tests here and in `background`.
#[cfg(test)]
pub(crate) fn test_pose_and_intrinsics() -> (glam::DQuat, Intrinsics) {
    let q = glam::DQuat::from_euler(glam::EulerRot::ZXY, 0.2, -1.3, 0.5);
    let i = Intrinsics {
        fx: 500.0,
        fy: 505.0,
        cx: 331.0,
        cy: 236.0,
    };
    (q, i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::orientation::{capture_world_from_camera, view_world_from_camera};
    use glam::{DVec2, DVec3};
    use renderer::capture::FrameCamera;

    fn near(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9 * (1.0 + b.abs())
    }

    #[test]
    fn calibration_scaled_to_a_16_9_stream() {
        // A 4032x3024 (4:3) array, principal point at its centre, streamed at 1920x1080: the
        // scale is 1920/4032, the 16:9 crop drops (3024 - 2268)/2 array rows top and bottom.
        let i = from_calibration(
            [3000.0, 3000.0, 2016.0, 1512.0, 0.0],
            4032,
            3024,
            1920,
            1080,
        )
        .unwrap();
        let s = 1920.0 / 4032.0;
        assert!(near(i.fx, 3000.0 * s) && near(i.fy, 3000.0 * s));
        assert!(near(i.cx, 960.0) && near(i.cy, 540.0), "{i:?}");
        // An off-centre principal point keeps its offset, scaled.
        let j = from_calibration(
            [3000.0, 3010.0, 2040.0, 1500.0, 0.0],
            4032,
            3024,
            1920,
            1080,
        )
        .unwrap();
        assert!(near(j.cx - 960.0, 24.0 * s) && near(j.cy - 540.0, -12.0 * s));
        assert!(near(j.fy, 3010.0 * s));
        // Same aspect: pure scale.
        let k =
            from_calibration([3000.0, 3000.0, 2016.0, 1512.0, 0.0], 4032, 3024, 640, 480).unwrap();
        assert!(near(k.fx, 3000.0 * 640.0 / 4032.0) && near(k.cy, 240.0));
        // A 1:1 stream crops columns instead.
        let q =
            from_calibration([3000.0, 3000.0, 2016.0, 1512.0, 0.0], 4032, 3024, 480, 480).unwrap();
        assert!(near(q.fx, 3000.0 * 480.0 / 3024.0) && near(q.cx, 240.0));
        assert!(from_calibration([0.0, 1.0, 1.0, 1.0, 0.0], 10, 10, 10, 10).is_none());
        assert!(from_calibration([f32::NAN, 1.0, 1.0, 1.0, 0.0], 10, 10, 10, 10).is_none());
    }

    #[test]
    fn focal_length_and_sensor_size() {
        // A 4.38 mm lens on a 6.17 x 4.55 mm sensor of 4032 x 3024 pixels (a common 1/2.55"
        // phone sensor), streamed at 640x480: f = 4.38 / (6.17/4032) array pixels, then scaled.
        let o = Optics {
            focal_length_mm: 4.38,
            physical_size_mm: [6.17, 4.55],
            pixel_array: [4032, 3024],
            active_array: [4032, 3024],
        };
        let i = from_optics(&o, 640, 480).unwrap();
        let fx = 4.38f32 as f64 * 4032.0 / 6.17f32 as f64 * 640.0 / 4032.0;
        assert!(near(i.fx, fx), "{} vs {fx}", i.fx);
        assert!((i.fx - 454.3).abs() < 0.1);
        assert!(near(i.cx, 320.0) && near(i.cy, 240.0));
        // Horizontal field of view: 2 atan(6.17 / (2 * 4.38)) = 70.3°.
        let hfov = 2.0 * (320.0 / i.fx).atan();
        assert!(
            (hfov.to_degrees() - 70.3).abs() < 0.05,
            "{}",
            hfov.to_degrees()
        );
        assert!(from_optics(
            &Optics {
                focal_length_mm: 0.0,
                ..o
            },
            640,
            480
        )
        .is_none());
        // The calibration wins when present; the optics are the fallback.
        let cal = Some(([3000.0, 3000.0, 2016.0, 1512.0, 0.0], [4032, 3024]));
        assert_eq!(
            camera_intrinsics(cal, Some(&o), 640, 480).unwrap().1,
            "lens intrinsic calibration"
        );
        let bad = Some(([0.0; 5], [4032, 3024]));
        assert_eq!(
            camera_intrinsics(bad, Some(&o), 640, 480).unwrap().1,
            "focal length and sensor size"
        );
        assert!(camera_intrinsics(None, None, 640, 480).is_none());
    }

    #[test]
    fn rotation_and_cover_fit() {
        let i = Intrinsics {
            fx: 500.0,
            fy: 510.0,
            cx: 330.0,
            cy: 235.0,
        };
        let (r, w, h) = rotate(&i, 640, 480, Quarter::R90);
        assert_eq!((w, h), (480, 640));
        assert_eq!(
            (r.fx, r.fy, r.cx, r.cy),
            (510.0, 500.0, 480.0 - 235.0, 330.0)
        );
        // Four quarter turns are the identity; two are 180°.
        let mut j = (i, 640, 480);
        for _ in 0..4 {
            j = rotate(&j.0, j.1, j.2, Quarter::R90);
        }
        assert_eq!(j, (i, 640, 480));
        let (a, ..) = rotate(
            &rotate(&i, 640, 480, Quarter::R90).0,
            480,
            640,
            Quarter::R90,
        );
        assert_eq!(a, rotate(&i, 640, 480, Quarter::R180).0);
        // A 480x640 portrait image filling a 1080x2400 screen: scaled by 2400/640, columns
        // cropped.
        let f = fit_cover(&r, 480, 640, 1080, 2400);
        let s = 2400.0 / 640.0;
        assert!(near(f.fy, 500.0 * s) && near(f.cy, 330.0 * s));
        assert!(near(f.cx, (480.0 - 235.0) * s - 0.5 * (480.0 * s - 1080.0)));
    }

    /// The whole chain against the renderer's own projection: a world direction seen by the
    /// delivered camera at pixel p appears on screen at rotate(p), for every sensor orientation
    /// and display rotation, when the on-screen camera uses the turned intrinsics.
    #[test]
    fn on_screen_projection_matches_the_delivered_frame() {
        let (q, i) = test_pose_and_intrinsics();
        let camera = |world_from_camera, intrinsics, width, height| {
            FrameCamera::ideal(width, height, intrinsics, world_from_camera)
        };
        for s in Quarter::ALL {
            for d in Quarter::ALL {
                let turn = crate::orientation::image_to_display(s, d);
                let cap = camera(capture_world_from_camera(q, s), i, 640, 480);
                let (ri, rw, rh) = rotate(&i, 640, 480, turn);
                let view = camera(view_world_from_camera(q, d), ri, rw, rh);
                let centre = cap.world_from_camera * DVec3::Z;
                for (du, dv) in [(0.0, 0.0), (100.0, -50.0), (-200.0, 180.0)] {
                    let dir = cap.world_from_camera
                        * DVec3::new((du) / i.fx, (dv) / i.fy, 1.0).normalize();
                    let p = cap.project(dir).unwrap();
                    let (u, v) = rotate_pixel(p.x, p.y, 640, 480, turn);
                    let pv = view.project(dir).unwrap();
                    assert!(
                        (pv - DVec2::new(u, v)).length() < 1e-6,
                        "sensor {s:?} display {d:?}: {pv} vs ({u}, {v})"
                    );
                }
                assert!((view.world_from_camera * DVec3::Z - centre).length() < 1e-9);
            }
        }
    }
}
