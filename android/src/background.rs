//! The camera frame behind the object: which pixel of the frame as delivered (in the sensor's
//! orientation) the background shows at each pixel of the swapchain image.
//!
//! The forward pass finds a background pixel's place in the camera frame by projecting its
//! direction with `view_proj` (the target's uv) and then mapping that uv with
//! `FrameUniforms::camera_uv` (renderer/src/forward.rs, background.glsl). On the desktop the frame
//! is the target's picture and the map is the identity. On a phone the view's intrinsics are the
//! frame's turned upright for the display and scaled to cover it (`intrinsics::rotate`,
//! `intrinsics::fit_cover`) and the swapchain is pre-rotated (`swapchain::clip_pre_rotation`),
//! so the map undoes the three in turn: target uv → display pixel → upright frame pixel → frame
//! pixel as delivered. Each step is the inverse of the one the view's projection uses, which is
//! what makes the background and the object agree on where the world is.

use glam::{DAffine2, DMat2, DVec2};

use crate::intrinsics::array_to_stream;
use crate::orientation::{image_to_display, Quarter};
use crate::swapchain::clip_pre_rotation;

/// `intrinsics::rotate_pixel` as an affine map: pixel positions of a `width` x `height` image to
/// those of the image turned clockwise by `turn`.
pub fn turn_pixels(width: u32, height: u32, turn: Quarter) -> DAffine2 {
    let (w, h) = (width as f64, height as f64);
    // Columns: where the image's x and y axes go; then where its origin goes.
    let (x, y, origin) = match turn {
        Quarter::R0 => (DVec2::X, DVec2::Y, DVec2::ZERO),
        Quarter::R90 => (DVec2::Y, DVec2::NEG_X, DVec2::new(h, 0.0)),
        Quarter::R180 => (DVec2::NEG_X, DVec2::NEG_Y, DVec2::new(w, h)),
        Quarter::R270 => (DVec2::NEG_Y, DVec2::X, DVec2::new(0.0, w)),
    };
    DAffine2::from_mat2_translation(DMat2::from_cols(x, y), origin)
}

/// Display pixel → pixel of the camera frame as delivered, for a `frame_w` x `frame_h` frame from
/// a sensor at `sensor_orientation`, shown on a `display_w` x `display_h` display (the size the
/// user sees) at `display_rotation`: the inverse of the cover fit, then of the turn upright.
pub fn display_to_frame(
    frame_w: u32,
    frame_h: u32,
    sensor_orientation: Quarter,
    display_rotation: Quarter,
    display_w: u32,
    display_h: u32,
) -> DAffine2 {
    let turn = image_to_display(sensor_orientation, display_rotation);
    let (upright_w, upright_h) = if turn.is_odd() {
        (frame_h, frame_w)
    } else {
        (frame_w, frame_h)
    };
    // The same scale and crop as `intrinsics::fit_cover`: display = s · upright - offset.
    let (s, ox, oy) = array_to_stream(
        upright_w as f64,
        upright_h as f64,
        display_w as f64,
        display_h as f64,
    );
    let upright_from_display = DAffine2::from_mat2_translation(
        DMat2::from_diagonal(DVec2::splat(1.0 / s)),
        DVec2::new(ox, oy) / s,
    );
    turn_pixels(frame_w, frame_h, turn).inverse() * upright_from_display
}

/// `FrameUniforms::camera_uv` of the app: swapchain-image uv (the target, pre-rotated by
/// `pre_rotation` from the display) → uv of the camera frame as delivered. The other arguments
/// are `display_to_frame`'s.
pub fn camera_uv(
    frame_w: u32,
    frame_h: u32,
    sensor_orientation: Quarter,
    display_rotation: Quarter,
    display_w: u32,
    display_h: u32,
    pre_rotation: Quarter,
) -> DAffine2 {
    // NDC is 2 uv - 1 on both images; the pre-rotation turns display NDC into the target's.
    let ndc_from_uv =
        DAffine2::from_mat2_translation(DMat2::from_diagonal(DVec2::splat(2.0)), DVec2::NEG_ONE);
    let m = clip_pre_rotation(pre_rotation);
    let target_from_display_ndc = DAffine2::from_mat2(DMat2::from_cols(
        m.x_axis.truncate().truncate(),
        m.y_axis.truncate().truncate(),
    ));
    let display_uv_from_target_uv =
        ndc_from_uv.inverse() * target_from_display_ndc.inverse() * ndc_from_uv;
    let display_px_from_uv = DAffine2::from_scale(DVec2::new(display_w as f64, display_h as f64));
    let frame_uv_from_px =
        DAffine2::from_scale(DVec2::new(1.0 / frame_w as f64, 1.0 / frame_h as f64));
    frame_uv_from_px
        * display_to_frame(
            frame_w,
            frame_h,
            sensor_orientation,
            display_rotation,
            display_w,
            display_h,
        )
        * display_px_from_uv
        * display_uv_from_target_uv
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::intrinsics::{fit_cover, rotate, rotate_pixel};
    use crate::orientation::{capture_world_from_camera, view_world_from_camera};
    use crate::scene::{self, ModelFrame};
    use glam::DVec3;
    use renderer::capture::FrameCamera;
    use renderer::forward::{self, Camera, FrameUniforms, OutputFormat};

    /// The map the shader gets: `FrameUniforms::camera_uv`'s f32 rows, back as an affine map.
    fn from_rows(rows: &[[f32; 4]; 2]) -> DAffine2 {
        let [u, v] = rows.map(|r| r.map(|x| x as f64));
        DAffine2::from_mat2_translation(
            DMat2::from_cols(DVec2::new(u[0], v[0]), DVec2::new(u[1], v[1])),
            DVec2::new(u[2], v[2]),
        )
    }

    /// The background of a `w` x `h` target over a camera frame of `fw` x `fh` pixel ids (rows
    /// top to bottom), looked up through `rows` at every pixel centre as background.glsl does.
    fn composite(
        rows: &[[f32; 4]; 2],
        frame: &[u32],
        fw: u32,
        fh: u32,
        w: u32,
        h: u32,
    ) -> Vec<u32> {
        let m = from_rows(rows);
        let mut out = Vec::with_capacity((w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                let uv = DVec2::new((x as f64 + 0.5) / w as f64, (y as f64 + 0.5) / h as f64);
                let (u, v) = forward::background_texel(&m, uv, fw, fh);
                out.push(frame[(v * fw + u) as usize]);
            }
        }
        out
    }

    /// The desktop's map, as `FrameUniforms::new` sets it for every desktop caller.
    fn desktop_rows() -> [[f32; 4]; 2] {
        let camera = Camera::framing(glam::Vec3::ZERO, glam::Vec3::ONE);
        // The lookup does not move the background; any will do.
        let lookup = renderer::convolve::SpecularLookup {
            mode: 0,
            max_lod: 0.0,
            blend: 1.0,
            quadratic: 0,
        };
        FrameUniforms::new(&camera, 1.0, 1.0, lookup, OutputFormat::Srgb8).camera_uv
    }

    fn android_rows(
        frame: (u32, u32),
        sensor: Quarter,
        display: Quarter,
        size: (u32, u32),
    ) -> [[f32; 4]; 2] {
        // Android pre-rotates by the display rotation (swapchain::transform_for_display).
        let m = camera_uv(frame.0, frame.1, sensor, display, size.0, size.1, display);
        forward::camera_uv_rows(&m)
    }

    #[test]
    fn turn_pixels_is_rotate_pixel() {
        for turn in Quarter::ALL {
            let m = turn_pixels(8, 6, turn);
            for (u, v) in [(0.0, 0.0), (8.0, 6.0), (1.5, 4.25), (7.0, 0.5)] {
                let (x, y) = rotate_pixel(u, v, 8, 6, turn);
                assert_eq!(
                    m.transform_point2(DVec2::new(u, v)),
                    DVec2::new(x, y),
                    "{turn:?}"
                );
            }
        }
    }

    /// Known answers on a 4x2 frame from a sensor mounted at 90°. In portrait the frame is turned
    /// a quarter clockwise: its bottom-left pixel is the display's top-left, its top-left the
    /// display's top-right. At ROTATION_90 it is upright on the landscape display, and the
    /// pre-rotated swapchain image (the portrait panel) holds the display turned clockwise: the
    /// frame's top-left pixel at the panel's top-right.
    #[test]
    fn known_corners() {
        let texel = |m: DAffine2, x: u32, y: u32, w: u32, h: u32| {
            let uv = DVec2::new((x as f64 + 0.5) / w as f64, (y as f64 + 0.5) / h as f64);
            forward::background_texel(&m, uv, 4, 2)
        };
        let portrait = camera_uv(4, 2, Quarter::R90, Quarter::R0, 2, 4, Quarter::R0);
        assert_eq!(texel(portrait, 0, 0, 2, 4), (0, 1));
        assert_eq!(texel(portrait, 1, 0, 2, 4), (0, 0));
        assert_eq!(texel(portrait, 0, 3, 2, 4), (3, 1));
        assert_eq!(texel(portrait, 1, 3, 2, 4), (3, 0));
        let landscape = camera_uv(4, 2, Quarter::R90, Quarter::R90, 4, 2, Quarter::R90);
        // Target (panel) pixels, 2 x 4.
        assert_eq!(texel(landscape, 1, 0, 2, 4), (0, 0));
        assert_eq!(texel(landscape, 0, 0, 2, 4), (0, 1));
        assert_eq!(texel(landscape, 1, 3, 2, 4), (3, 0));
        assert_eq!(texel(landscape, 0, 3, 2, 4), (3, 1));
    }

    /// Against the desktop composite, for every sensor orientation and display rotation. The
    /// desktop shows an upright camera frame as it is (identity map); here the same scene is
    /// delivered by a sensor that turns with the device, so the frame is the upright picture
    /// turned back by `image_to_display`. The app's background must then be the desktop's
    /// picture exactly: pixel for pixel on the display where it has the upright frame's size,
    /// the desktop's 2x picture cropped to the middle on a square display (cover fit), and in
    /// the swapchain image (the panel) that picture turned by the pre-rotation.
    #[test]
    fn every_rotation_shows_the_desktop_composite() {
        let (fw, fh) = (8u32, 6u32);
        for sensor in Quarter::ALL {
            for display in Quarter::ALL {
                let turn = image_to_display(sensor, display);
                let (tw, th) = if turn.is_odd() { (fh, fw) } else { (fw, fh) };
                // The upright scene: a distinct id per pixel, so any turn, flip or shift shows.
                let scene: Vec<u32> = (0..th)
                    .flat_map(|y| (0..tw).map(move |x| x + 100 * y))
                    .collect();
                let mut frame = vec![0; (fw * fh) as usize];
                for v in 0..fh {
                    for u in 0..fw {
                        let (x, y) = rotate_pixel(u as f64 + 0.5, v as f64 + 0.5, fw, fh, turn);
                        frame[(v * fw + u) as usize] = scene[(y as u32 * tw + x as u32) as usize];
                    }
                }
                // (display size, desktop scale): the upright frame's size, and a square display
                // the frame covers at twice its size, cropped by (2 tw - 12) / 2, (2 th - 12) / 2.
                for ((dw, dh), scale) in [((tw, th), 1), ((12, 12), 2)] {
                    let desktop =
                        composite(&desktop_rows(), &scene, tw, th, scale * tw, scale * th);
                    let (ox, oy) = ((scale * tw - dw) / 2, (scale * th - dh) / 2);
                    let rows = android_rows((fw, fh), sensor, display, (dw, dh));
                    let (pw, ph) = if display.is_odd() { (dh, dw) } else { (dw, dh) };
                    let panel = composite(&rows, &frame, fw, fh, pw, ph);
                    for y in 0..dh {
                        for x in 0..dw {
                            let (px, py) =
                                rotate_pixel(x as f64 + 0.5, y as f64 + 0.5, dw, dh, display);
                            let shown = panel[(py as u32 * pw + px as u32) as usize];
                            let want = desktop[((y + oy) * scale * tw + x + ox) as usize];
                            assert_eq!(
                                shown, want,
                                "sensor {sensor:?} display {display:?} {dw}x{dh}: pixel ({x}, {y})"
                            );
                        }
                    }
                }
            }
        }
    }

    /// The background agrees with the object's projection: a world point drawn by the view
    /// (turned, cover-fitted intrinsics, pre-rotated `view_proj`) at some pixel is where the
    /// background shows the frame pixel the capture camera sees that point at — through the
    /// chain the shader runs (clip → target uv → camera_uv). A phone: 640x480 sensor frames, a
    /// 1080x2400 panel, the sensor at each orientation, the display at each rotation.
    #[test]
    fn background_agrees_with_the_turned_intrinsics() {
        let (q, i) = crate::intrinsics::test_pose_and_intrinsics();
        let model = ModelFrame::new([-1.0, 0.0, -1.0], [1.0, 2.0, 1.0], 0.3);
        let object = DVec3::new(0.3, -1.4, -1.0);
        let world_from_model = model.world_from_model(object);
        for sensor in Quarter::ALL {
            for display in Quarter::ALL {
                let (dw, dh) = if display.is_odd() {
                    (2400, 1080)
                } else {
                    (1080, 2400)
                };
                let turn = image_to_display(sensor, display);
                let (ri, rw, rh) = rotate(&i, 640, 480, turn);
                let vi = fit_cover(&ri, rw, rh, dw, dh);
                let view_q = view_world_from_camera(q, display);
                let m =
                    scene::view_matrices(view_q, &vi, dw, dh, display, &model, object, 0.05, 200.0);
                let uv_map = camera_uv(640, 480, sensor, display, dw, dh, display);
                let cap = FrameCamera::ideal(640, 480, i, capture_world_from_camera(q, sensor));
                let view = FrameCamera::ideal(dw, dh, vi, view_q);
                let corners = [
                    (0.0, 0.0),
                    (dw as f64, 0.0),
                    (0.0, dh as f64),
                    (dw as f64, dh as f64),
                ];
                for (u, v) in [(540.0, 700.0), (17.0, 1000.0), (1070.0, 1075.0)]
                    .into_iter()
                    .chain(corners)
                {
                    let point = 3.0 * scene::pixel_ray(view_q, &vi, u, v);
                    let on_display = view.project(point).unwrap();
                    assert!((on_display - DVec2::new(u, v)).length() < 1e-6);
                    let clip = m.view_proj
                        * world_from_model
                            .inverse()
                            .transform_point3(point)
                            .extend(1.0);
                    let target_uv = clip.truncate().truncate() / clip.w * 0.5 + DVec2::splat(0.5);
                    let shown = uv_map.transform_point2(target_uv) * DVec2::new(640.0, 480.0);
                    let seen = cap.project(point).unwrap();
                    assert!(
                        (shown - seen).length() < 1e-6,
                        "sensor {sensor:?} display {display:?} pixel ({u}, {v}): {shown} vs {seen}"
                    );
                    // Cover fit: every display pixel is inside the frame (no bars).
                    assert!(
                        (-1e-9..=640.0 + 1e-9).contains(&shown.x) && (-1e-9..=480.0 + 1e-9).contains(&shown.y),
                        "sensor {sensor:?} display {display:?}: ({u}, {v}) outside the frame at {shown}"
                    );
                }
            }
        }
    }
}
