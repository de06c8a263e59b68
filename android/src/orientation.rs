//! Android's rotation-vector sensor + the camera's sensor orientation + the display rotation →
//! `world_from_camera` in the renderer's conventions.
//!
//! Frames, all right-handed:
//! - Android's sensor world (`SensorManager.getRotationMatrixFromVector`): X east, Y north, Z up
//!   (for the game rotation vector, Y is an arbitrary horizontal direction instead of north).
//! - Device: X right, Y up the screen, Z out of the screen, in the natural orientation. The
//!   rotation vector is the unit quaternion (x, y, z, w) = `values[0..4]` that rotates device
//!   directions into the sensor world: v_world = q v_device.
//! - Camera (the renderer's, `renderer::capture`): x right, y down, z forward along the optical
//!   axis, axes of the image as the sensor delivers it. The back camera looks along device -Z.
//! - World (ours): **x east, y up, z south** — the renderer's +Y-up right-handed world, with its
//!   horizontal axes tied to the compass (to the game rotation vector's arbitrary horizontal
//!   reference when the magnetometer is not used).
//!
//! `ACAMERA_SENSOR_ORIENTATION` θ is the clockwise angle the delivered image must be turned by to
//! be upright on the screen in the natural orientation; Android's display rotation r
//! (`Display.getRotation()`) is the angle the graphics are turned by, the opposite of the user's
//! physical rotation (the device turned 90° counter-clockwise gives `ROTATION_90`). Both put an
//! image's axes in the device's XY plane the same way: x = (cos a, -sin a), y (down) =
//! (-sin a, -cos a). With a = θ that is the camera as delivered; with a = r it is the camera as
//! seen on screen, whose image is the delivered one turned clockwise by (θ - r) mod 360.

use glam::{DMat3, DQuat, DVec3};

/// A multiple of 90°: sensor orientation, display rotation or swapchain pre-rotation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Quarter {
    R0,
    R90,
    R180,
    R270,
}

impl Quarter {
    pub const ALL: [Quarter; 4] = [Quarter::R0, Quarter::R90, Quarter::R180, Quarter::R270];

    /// From degrees (any multiple of 90, negative included); `None` otherwise.
    pub fn from_degrees(deg: i32) -> Option<Quarter> {
        (deg % 90 == 0).then(|| Self::from_turns(deg.div_euclid(90)))
    }

    /// From a count of quarter turns (reduced mod 4).
    pub fn from_turns(turns: i32) -> Quarter {
        Self::ALL[turns.rem_euclid(4) as usize]
    }

    /// From Android's `Surface.ROTATION_*` constants (0, 1, 2, 3).
    pub fn from_surface_rotation(rotation: i32) -> Option<Quarter> {
        (0..4)
            .contains(&rotation)
            .then(|| Self::from_turns(rotation))
    }

    pub fn turns(self) -> i32 {
        self as i32
    }

    pub fn degrees(self) -> i32 {
        90 * self.turns()
    }

    pub fn radians(self) -> f64 {
        (self.degrees() as f64).to_radians()
    }

    /// Whether width and height swap.
    pub fn is_odd(self) -> bool {
        self.turns() % 2 == 1
    }

    pub fn minus(self, other: Quarter) -> Quarter {
        Self::from_turns(self.turns() - other.turns())
    }
}

/// The rotation vector's quaternion (device → Android sensor world). `values` are the event's
/// `data[0..4]`; when the scalar part is missing (old HALs report 3 values) it is recovered as
/// sqrt(1 - x² - y² - z²). Returns `None` for non-finite or far-from-unit values.
pub fn rotation_vector_quat(values: &[f32]) -> Option<DQuat> {
    if values.len() < 3 {
        return None;
    }
    let [x, y, z] = [values[0], values[1], values[2]].map(|v| v as f64);
    let w = match values.get(3) {
        Some(&w) => w as f64,
        None => (1.0 - x * x - y * y - z * z).max(0.0).sqrt(),
    };
    let q = DQuat::from_xyzw(x, y, z, w);
    (q.is_finite() && (q.length() - 1.0).abs() < 0.05).then(|| q.normalize())
}

/// Our world (x east, y up, z south) from Android's sensor world (X east, Y north, Z up): a
/// rotation of -90° about the east axis.
pub fn world_from_sensor_world() -> DQuat {
    DQuat::from_mat3(&DMat3::from_cols(DVec3::X, DVec3::NEG_Z, DVec3::Y))
}

/// The device from the axes of a back-facing image turned like `a` (see the module docs): the
/// delivered camera for a = sensor orientation, the on-screen camera for a = display rotation.
pub fn device_from_back_camera(a: Quarter) -> DQuat {
    let (s, c) = a.radians().sin_cos();
    let (s, c) = (s.round(), c.round());
    DQuat::from_mat3(&DMat3::from_cols(
        DVec3::new(c, -s, 0.0),
        DVec3::new(-s, -c, 0.0),
        DVec3::NEG_Z,
    ))
}

/// `world_from_camera` of the back camera's frames as delivered (what the capture pass needs: the
/// planes are in the sensor's orientation), from the rotation vector's quaternion.
pub fn capture_world_from_camera(sensor_from_device: DQuat, sensor_orientation: Quarter) -> DQuat {
    (world_from_sensor_world() * sensor_from_device * device_from_back_camera(sensor_orientation))
        .normalize()
}

/// `world_from_camera` of the camera as the user sees it on screen (image x along the display's
/// right, y down the display): the view the renderer draws, for the display rotation.
pub fn view_world_from_camera(sensor_from_device: DQuat, display_rotation: Quarter) -> DQuat {
    capture_world_from_camera(sensor_from_device, display_rotation)
}

/// How far the delivered image is turned clockwise to appear upright on the display.
pub fn image_to_display(sensor_orientation: Quarter, display_rotation: Quarter) -> Quarter {
    sensor_orientation.minus(display_rotation)
}

/// The delivered camera from the on-screen camera, for an image turned clockwise by `turn`.
pub fn camera_from_view(turn: Quarter) -> DQuat {
    DQuat::from_rotation_z(-turn.radians())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: DVec3, b: DVec3) -> bool {
        (a - b).length() < 1e-9
    }

    /// The camera's axes in our world: (right, down, forward).
    fn axes(q: DQuat) -> [DVec3; 3] {
        [q * DVec3::X, q * DVec3::Y, q * DVec3::Z]
    }

    // Our world directions.
    const EAST: DVec3 = DVec3::X;
    const WEST: DVec3 = DVec3::NEG_X;
    const UP: DVec3 = DVec3::Y;
    const DOWN: DVec3 = DVec3::NEG_Y;
    const NORTH: DVec3 = DVec3::NEG_Z;
    const SOUTH: DVec3 = DVec3::Z;

    /// The rotation vector as the sensor would report it for a device whose X, Y, Z axes point
    /// along the given Android-world (east, north, up) directions.
    fn rv(x: [f64; 3], y: [f64; 3], z: [f64; 3]) -> [f32; 4] {
        let q = DQuat::from_mat3(&DMat3::from_cols(x.into(), y.into(), z.into()));
        [q.x, q.y, q.z, q.w].map(|v| v as f32)
    }

    #[test]
    fn quarter_arithmetic() {
        assert_eq!(Quarter::from_degrees(270), Some(Quarter::R270));
        assert_eq!(Quarter::from_degrees(-90), Some(Quarter::R270));
        assert_eq!(Quarter::from_degrees(450), Some(Quarter::R90));
        assert_eq!(Quarter::from_degrees(45), None);
        assert_eq!(Quarter::from_surface_rotation(3), Some(Quarter::R270));
        assert_eq!(Quarter::from_surface_rotation(4), None);
        assert_eq!(Quarter::R90.minus(Quarter::R180), Quarter::R270);
        assert!(Quarter::R270.is_odd() && !Quarter::R180.is_odd());
    }

    #[test]
    fn world_axes() {
        let w = world_from_sensor_world();
        assert!(close(w * DVec3::X, EAST));
        assert!(close(w * DVec3::Y, NORTH));
        assert!(close(w * DVec3::Z, UP));
        // Right-handed: east × up = south.
        assert!(close(EAST.cross(UP), SOUTH));
    }

    #[test]
    fn rotation_vector_parsing() {
        // Identity in 3-value form: w recovered.
        let q = rotation_vector_quat(&[0.0, 0.0, 0.0]).unwrap();
        assert!((q.w - 1.0).abs() < 1e-12);
        // 90° about Z: (0, 0, sin 45°, cos 45°), with and without w.
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let a = rotation_vector_quat(&[0.0, 0.0, s, s]).unwrap();
        let b = rotation_vector_quat(&[0.0, 0.0, s]).unwrap();
        let near = |u: DVec3, v: DVec3| (u - v).length() < 1e-6; // f32 inputs
        assert!(near(a * DVec3::X, DVec3::Y) && near(b * DVec3::X, DVec3::Y));
        // The fifth value (heading accuracy) is ignored.
        assert!(rotation_vector_quat(&[0.0, 0.0, s, s, 0.1]).is_some());
        assert!(rotation_vector_quat(&[2.0, 0.0, 0.0, 1.0]).is_none());
        assert!(rotation_vector_quat(&[f32::NAN, 0.0, 0.0, 1.0]).is_none());
        assert!(rotation_vector_quat(&[0.0, 0.0]).is_none());
    }

    /// Known answer from Android's definition of the identity rotation vector: device flat on a
    /// table, screen up, top edge pointing north. The back camera looks at the floor.
    #[test]
    fn flat_on_the_table_facing_north() {
        let q = rotation_vector_quat(&[0.0, 0.0, 0.0, 1.0]).unwrap();
        // On-screen camera in portrait: right = east, image down = towards the user = south.
        let [r, d, f] = axes(view_world_from_camera(q, Quarter::R0));
        assert!(close(r, EAST) && close(d, SOUTH) && close(f, DOWN));
        // A sensor mounted at 90° (most back cameras): the delivered image's x runs down the
        // screen (south), its y runs to the screen's left (west).
        let [r, d, f] = axes(capture_world_from_camera(q, Quarter::R90));
        assert!(close(r, SOUTH) && close(d, WEST) && close(f, DOWN));
    }

    /// Known answers for all four display rotations: the user holds the phone upright in front of
    /// them, looking north, turned so that the screen's content is upright — the device itself
    /// turned counter-clockwise by the display rotation. Whatever the rotation, the on-screen
    /// camera must be right = east, down = down, forward = north; the delivered image (sensor at
    /// 90°) turns with the device.
    #[test]
    fn upright_looking_north_in_every_display_rotation() {
        // Portrait, natural orientation: device X east, Y up, Z (out of the screen) south.
        let portrait = DMat3::from_cols(
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
            DVec3::new(0.0, -1.0, 0.0),
        );
        // (display rotation, device axes X, Y, Z in Android world, delivered camera right/down).
        let cases = [
            // ROTATION_0: portrait.
            (
                Quarter::R0,
                [[1., 0., 0.], [0., 0., 1.], [0., -1., 0.]],
                [DOWN, WEST],
            ),
            // ROTATION_90: turned CCW, top edge to the left: X up, Y west.
            (
                Quarter::R90,
                [[0., 0., 1.], [-1., 0., 0.], [0., -1., 0.]],
                [EAST, DOWN],
            ),
            // ROTATION_180: upside down: X west, Y down.
            (
                Quarter::R180,
                [[-1., 0., 0.], [0., 0., -1.], [0., -1., 0.]],
                [UP, EAST],
            ),
            // ROTATION_270: turned CW, top edge to the right: X down, Y east.
            (
                Quarter::R270,
                [[0., 0., -1.], [1., 0., 0.], [0., -1., 0.]],
                [WEST, UP],
            ),
        ];
        for (rot, [x, y, z], [cap_right, cap_down]) in cases {
            // The device pose is portrait turned about its screen normal by the rotation.
            let turned = portrait * DMat3::from_rotation_z(rot.radians());
            assert!(
                close(turned.x_axis, x.into()) && close(turned.y_axis, y.into()),
                "{rot:?}: case table disagrees with the rotation"
            );
            let q = rotation_vector_quat(&rv(x, y, z)).unwrap();
            let [r, d, f] = axes(view_world_from_camera(q, rot));
            assert!(
                close(r, EAST) && close(d, DOWN) && close(f, NORTH),
                "{rot:?}: on-screen camera right {r}, down {d}, forward {f}"
            );
            let [r, d, f] = axes(capture_world_from_camera(q, Quarter::R90));
            assert!(
                close(r, cap_right) && close(d, cap_down) && close(f, NORTH),
                "{rot:?}: delivered camera right {r}, down {d}, forward {f}"
            );
            // At ROTATION_90 a 90° sensor delivers upright images.
            assert_eq!(
                image_to_display(Quarter::R90, rot) == Quarter::R0,
                rot == Quarter::R90
            );
        }
    }

    /// The on-screen camera is the delivered one turned about the optical axis, for every sensor
    /// orientation and display rotation and an arbitrary pose.
    #[test]
    fn view_is_capture_turned_about_the_optical_axis() {
        let q = DQuat::from_euler(glam::EulerRot::ZXY, 0.3, -1.1, 0.7);
        for s in Quarter::ALL {
            for r in Quarter::ALL {
                let cap = capture_world_from_camera(q, s);
                let view = view_world_from_camera(q, r);
                let via = cap * camera_from_view(image_to_display(s, r));
                for v in [DVec3::X, DVec3::Y, DVec3::Z] {
                    assert!(close(view * v, via * v), "sensor {s:?} display {r:?}");
                }
                assert!(close(cap * DVec3::Z, view * DVec3::Z));
            }
        }
    }
}
