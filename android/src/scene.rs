//! The AR scene with 3-DoF tracking: the device at the world origin (only its rotation is
//! tracked), the ground a horizontal plane at a fixed height below it, the object standing on the
//! ground, placed in front of the user at start and moved by touch.
//!
//! "Down" is the world's -Y: the rotation vector's Z axis is aligned with gravity by Android's
//! sensor fusion, so the plane is horizontal from the first sample. Its height cannot be measured
//! without positional tracking; it is set at start to `DEVICE_HEIGHT_M` below the device (a phone
//! held at chest height by a standing adult).
//!
//! The forward pass shades in model space (it has no model matrix), so the object's placement and
//! scale go into the view: view = camera_from_world · world_from_model, and the eye is given in
//! model space. World and model axes stay parallel (a translation and a uniform scale), so
//! environment directions are the same in both.

use glam::{DMat4, DQuat, DVec3, DVec4};
use renderer::capture::Intrinsics;

use crate::orientation::Quarter;
use crate::swapchain::clip_pre_rotation;

/// Assumed height of the device above the ground, metres.
pub const DEVICE_HEIGHT_M: f64 = 1.4;
/// Initial distance of the object in front of the user, metres (horizontal).
pub const OBJECT_DISTANCE_M: f64 = 1.2;
/// Height the object is scaled to, metres.
pub const OBJECT_HEIGHT_M: f64 = 0.3;
/// Touches hitting the ground farther than this are clamped to it, metres.
pub const MAX_PLACE_DISTANCE_M: f64 = 8.0;

/// How the model's coordinates map to the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelFrame {
    /// The model-space point that stands on the ground: the bottom centre of its bounds.
    pub anchor: DVec3,
    /// World metres per model unit.
    pub scale: f64,
}

impl ModelFrame {
    pub fn new(bounds_min: [f32; 3], bounds_max: [f32; 3], height_m: f64) -> ModelFrame {
        let (lo, hi) = (
            DVec3::from(bounds_min.map(|v| v as f64)),
            DVec3::from(bounds_max.map(|v| v as f64)),
        );
        let h = (hi.y - lo.y).max(1e-6);
        ModelFrame {
            anchor: DVec3::new(0.5 * (lo.x + hi.x), lo.y, 0.5 * (lo.z + hi.z)),
            scale: height_m / h,
        }
    }

    /// World from model, for the object's anchor at `position`.
    pub fn world_from_model(&self, position: DVec3) -> DMat4 {
        DMat4::from_translation(position)
            * DMat4::from_scale(DVec3::splat(self.scale))
            * DMat4::from_translation(-self.anchor)
    }
}

/// Ground height and object position, in world metres (device at the origin).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scene {
    /// The ground plane is y = ground_y (< 0).
    pub ground_y: f64,
    /// Where the object's anchor stands (on the ground).
    pub object: DVec3,
}

/// The world's horizontal direction closest to where the view looks (its up axis when looking
/// straight down or up).
fn horizontal_forward(world_from_view: DQuat) -> DVec3 {
    let f = world_from_view * DVec3::Z;
    let h = DVec3::new(f.x, 0.0, f.z);
    if h.length() > 1e-3 {
        return h.normalize();
    }
    let up = world_from_view * DVec3::NEG_Y;
    let h = DVec3::new(up.x, 0.0, up.z);
    if h.length() > 1e-9 {
        h.normalize()
    } else {
        DVec3::NEG_Z
    }
}

/// The scene at start: the ground `device_height` below the device, the object `distance` ahead.
pub fn initial_scene(world_from_view: DQuat, device_height: f64, distance: f64) -> Scene {
    let ground_y = -device_height.abs();
    Scene {
        ground_y,
        object: horizontal_forward(world_from_view) * distance + DVec3::new(0.0, ground_y, 0.0),
    }
}

/// The world direction through display pixel (u, v) of the on-screen camera.
pub fn pixel_ray(world_from_view: DQuat, i: &Intrinsics, u: f64, v: f64) -> DVec3 {
    (world_from_view * DVec3::new((u - i.cx) / i.fx, (v - i.cy) / i.fy, 1.0)).normalize()
}

/// Where the ray through display pixel (u, v) meets the ground, at most `max_distance` away
/// horizontally; `None` when it points at or above the horizon.
pub fn ground_hit(
    world_from_view: DQuat,
    i: &Intrinsics,
    u: f64,
    v: f64,
    ground_y: f64,
    max_distance: f64,
) -> Option<DVec3> {
    let d = pixel_ray(world_from_view, i, u, v);
    if d.y > -1e-6 {
        return None;
    }
    let hit = d * (ground_y / d.y);
    let h = DVec3::new(hit.x, 0.0, hit.z);
    Some(if h.length() > max_distance {
        h.normalize() * max_distance + DVec3::new(0.0, ground_y, 0.0)
    } else {
        hit
    })
}

/// Vulkan projection (clip y down, depth 0..1) of the camera with intrinsics `i` on a `width` x
/// `height` image: pixel u = fx x/z + cx maps to NDC 2u/W - 1.
pub fn projection(i: &Intrinsics, width: u32, height: u32, near: f64, far: f64) -> DMat4 {
    let (w, h) = (width as f64, height as f64);
    let a = far / (far - near);
    DMat4::from_cols(
        DVec4::new(2.0 * i.fx / w, 0.0, 0.0, 0.0),
        DVec4::new(0.0, 2.0 * i.fy / h, 0.0, 0.0),
        DVec4::new(2.0 * i.cx / w - 1.0, 2.0 * i.cy / h - 1.0, a, 1.0),
        DVec4::new(0.0, 0.0, -a * near, 0.0),
    )
}

/// What the forward pass's frame uniforms need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewMatrices {
    /// Model space → the swapchain's clip space (pre-rotation included).
    pub view_proj: DMat4,
    /// The eye in model space.
    pub eye_model: DVec3,
}

/// The view of the object from the device: `i` are the display intrinsics for a `width` x
/// `height` display (the user's orientation), `rotation` the swapchain's pre-rotation.
#[allow(clippy::too_many_arguments)]
pub fn view_matrices(
    world_from_view: DQuat,
    i: &Intrinsics,
    width: u32,
    height: u32,
    rotation: Quarter,
    model: &ModelFrame,
    object: DVec3,
    near: f64,
    far: f64,
) -> ViewMatrices {
    let world_from_model = model.world_from_model(object);
    let camera_from_world = DMat4::from_quat(world_from_view.inverse());
    let view = camera_from_world * world_from_model;
    let view_proj = clip_pre_rotation(rotation) * projection(i, width, height, near, far) * view;
    let eye_model = world_from_model.inverse().transform_point3(DVec3::ZERO);
    ViewMatrices {
        view_proj,
        eye_model,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::orientation::view_world_from_camera;
    use renderer::capture::FrameCamera;

    fn portrait_looking_north_tilted_down(deg: f64) -> DQuat {
        // Device upright facing north (see orientation tests), pitched down by `deg`.
        let portrait = glam::DMat3::from_cols(
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
            DVec3::new(0.0, -1.0, 0.0),
        );
        let pitch = glam::DMat3::from_rotation_x(-deg.to_radians());
        view_world_from_camera(DQuat::from_mat3(&(portrait * pitch)), Quarter::R0)
    }

    fn intrinsics() -> Intrinsics {
        Intrinsics {
            fx: 1000.0,
            fy: 1000.0,
            cx: 540.0,
            cy: 1200.0,
        }
    }

    #[test]
    fn starts_ahead_on_the_ground() {
        let q = portrait_looking_north_tilted_down(30.0);
        let forward = q * DVec3::Z;
        assert!(forward.z < 0.0 && forward.y < 0.0, "{forward}");
        let s = initial_scene(q, DEVICE_HEIGHT_M, OBJECT_DISTANCE_M);
        assert_eq!(s.ground_y, -1.4);
        assert!(
            (s.object - DVec3::new(0.0, -1.4, -1.2)).length() < 1e-9,
            "{:?}",
            s
        );
        // Looking straight down: "ahead" is where the top of the screen points (north).
        let down = portrait_looking_north_tilted_down(90.0);
        let s = initial_scene(down, DEVICE_HEIGHT_M, 1.0);
        assert!(
            (s.object - DVec3::new(0.0, -1.4, -1.0)).length() < 1e-9,
            "{:?}",
            s
        );
    }

    #[test]
    fn touches_hit_the_ground() {
        let q = portrait_looking_north_tilted_down(45.0);
        let i = intrinsics();
        // The screen centre looks 45° down: it meets the ground 1.4 m ahead.
        let hit = ground_hit(q, &i, 540.0, 1200.0, -1.4, MAX_PLACE_DISTANCE_M).unwrap();
        assert!((hit - DVec3::new(0.0, -1.4, -1.4)).length() < 1e-9, "{hit}");
        // Far up the screen, above the horizon: no hit. Just below it: clamped distance.
        assert!(ground_hit(q, &i, 540.0, 0.0, -1.4, MAX_PLACE_DISTANCE_M).is_none());
        let v = 1200.0 - 1000.0 * (44.9f64).to_radians().tan();
        let far = ground_hit(q, &i, 540.0, v, -1.4, MAX_PLACE_DISTANCE_M).unwrap();
        assert!((DVec3::new(far.x, 0.0, far.z).length() - MAX_PLACE_DISTANCE_M).abs() < 1e-9);
        assert_eq!(far.y, -1.4);
        // Right of centre lands east of the centre's hit.
        let right = ground_hit(q, &i, 740.0, 1200.0, -1.4, MAX_PLACE_DISTANCE_M).unwrap();
        assert!(right.x > 0.1);
    }

    /// The uniforms put the object's anchor exactly where the renderer's float64 camera model
    /// projects its world position, in every pre-rotation, and the eye is the device.
    #[test]
    fn view_projection_agrees_with_the_camera_model() {
        let q = portrait_looking_north_tilted_down(35.0);
        let i = intrinsics();
        let (w, h) = (1080, 2400);
        let model = ModelFrame::new([-0.5, 0.2, -0.4], [0.5, 1.2, 0.6], 0.3);
        assert!((model.anchor - DVec3::new(0.0, 0.2, 0.1)).length() < 1e-7);
        assert!((model.scale - 0.3 / (1.2f32 as f64 - 0.2f32 as f64)).abs() < 1e-12);
        let object = DVec3::new(0.2, -1.4, -1.5);
        let cam = FrameCamera::ideal(w, h, i, q);
        let expected = cam.project(object).unwrap();
        for r in Quarter::ALL {
            let m = view_matrices(q, &i, w, h, r, &model, object, 0.05, 100.0);
            let clip = m.view_proj * model.anchor.extend(1.0);
            let ndc = clip.truncate() / clip.w;
            assert!(ndc.z > 0.0 && ndc.z < 1.0);
            // Undo the pre-rotation to read display pixels.
            let un = clip_pre_rotation(r).inverse() * ndc.extend(1.0);
            let px = (un.x + 1.0) * 0.5 * w as f64;
            let py = (un.y + 1.0) * 0.5 * h as f64;
            assert!(
                (px - expected.x).abs() < 1e-6 && (py - expected.y).abs() < 1e-6,
                "{r:?}: ({px}, {py}) vs {expected}"
            );
            // The eye in model space maps back to the device at the world origin.
            let eye_world = model.world_from_model(object).transform_point3(m.eye_model);
            assert!(eye_world.length() < 1e-9);
        }
        // Depth: near plane at 0, far plane at 1.
        let p = projection(&i, w, h, 0.05, 100.0);
        let z = |d: f64| {
            let c = p * DVec4::new(0.0, 0.0, d, 1.0);
            c.z / c.w
        };
        assert!(z(0.05).abs() < 1e-12 && (z(100.0) - 1.0).abs() < 1e-12);
    }
}
