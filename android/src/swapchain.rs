//! Swapchain choices: the pre-rotation (render in the display's orientation instead of letting the
//! compositor rotate), the image extent, the format, present mode and image count.
//!
//! On Android `currentTransform` is the rotation the compositor would apply to reach the display
//! panel's orientation, and `currentExtent` is the window's size in the *current* (rotated)
//! orientation. Pre-rotating means: create the swapchain with `preTransform = currentTransform`
//! and images in the panel's natural orientation (width and height swapped for 90° and 270°), and
//! rotate clip space by the same angle so the picture lands upright on the panel. Vulkan's
//! `ROTATE_90` means "content rotated 90° clockwise"; in Vulkan's clip space (x right, y down) a
//! clockwise quarter turn is (x, y) → (-y, x), glam's `from_rotation_z(+90°)`.

use crate::orientation::Quarter;
use glam::DMat4;
use renderer::ash::vk;

/// What the swapchain is created with and how the frame must be rotated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SwapchainPlan {
    pub pre_transform: vk::SurfaceTransformFlagsKHR,
    /// The swapchain images' size (the panel's natural orientation when pre-rotating).
    pub image_extent: vk::Extent2D,
    /// The size the user sees (the display's current orientation): the projection's aspect and
    /// the space of touch coordinates.
    pub display_extent: vk::Extent2D,
    /// Clockwise quarter turns applied to clip space (`clip_pre_rotation`).
    pub rotation: Quarter,
}

/// The quarter turn of a pure rotation transform; `None` for mirrored or inherited ones.
pub fn transform_rotation(t: vk::SurfaceTransformFlagsKHR) -> Option<Quarter> {
    use vk::SurfaceTransformFlagsKHR as T;
    [
        (T::IDENTITY, Quarter::R0),
        (T::ROTATE_90, Quarter::R90),
        (T::ROTATE_180, Quarter::R180),
        (T::ROTATE_270, Quarter::R270),
    ]
    .into_iter()
    .find(|(f, _)| *f == t)
    .map(|(_, q)| q)
}

/// The transform Android reports for a display rotation (`Display.getRotation()`): the compositor
/// turns content clockwise by the display rotation.
pub fn transform_for_display(rotation: Quarter) -> vk::SurfaceTransformFlagsKHR {
    use vk::SurfaceTransformFlagsKHR as T;
    [T::IDENTITY, T::ROTATE_90, T::ROTATE_180, T::ROTATE_270][rotation.turns() as usize]
}

/// Chooses the pre-transform and extents from the surface capabilities. `window` is the native
/// window's size in the current orientation, used only when the surface leaves the extent to the
/// swapchain (0xFFFFFFFF). A mirrored or unsupported current transform falls back to identity
/// (the compositor then rotates, at its cost).
pub fn plan(caps: &vk::SurfaceCapabilitiesKHR, window: vk::Extent2D) -> SwapchainPlan {
    let current = caps.current_transform;
    let (pre_transform, rotation) = match transform_rotation(current) {
        Some(q) if caps.supported_transforms.contains(current) => (current, q),
        _ if caps
            .supported_transforms
            .contains(vk::SurfaceTransformFlagsKHR::IDENTITY) =>
        {
            (vk::SurfaceTransformFlagsKHR::IDENTITY, Quarter::R0)
        }
        _ => (current, transform_rotation(current).unwrap_or(Quarter::R0)),
    };
    let current_extent = if caps.current_extent.width == u32::MAX {
        window
    } else {
        caps.current_extent
    };
    // What the user sees is currentExtent as reported; the images are in the panel's orientation
    // when we rotate.
    let swap = |e: vk::Extent2D| vk::Extent2D {
        width: e.height,
        height: e.width,
    };
    let mut image_extent = if rotation.is_odd() {
        swap(current_extent)
    } else {
        current_extent
    };
    let (lo, hi) = (caps.min_image_extent, caps.max_image_extent);
    if hi.width > 0 && hi.height > 0 {
        image_extent.width = image_extent.width.clamp(lo.width.max(1), hi.width);
        image_extent.height = image_extent.height.clamp(lo.height.max(1), hi.height);
    }
    let display_extent = if rotation.is_odd() {
        swap(image_extent)
    } else {
        image_extent
    };
    SwapchainPlan {
        pre_transform,
        image_extent,
        display_extent,
        rotation,
    }
}

/// Clip-space rotation that turns a picture rendered for the display's orientation into the
/// panel's: apply as `clip_pre_rotation(r) * projection * view`.
pub fn clip_pre_rotation(r: Quarter) -> DMat4 {
    let m = DMat4::from_rotation_z(r.radians());
    // Exact zeros and ones (sin 180° is 1.2e-16 in floating point).
    DMat4::from_cols_array(&m.to_cols_array().map(|v| v.round()))
}

/// R8G8B8A8_SRGB (the forward pass's `OutputFormat::Srgb8`), which every Android swapchain
/// offers; `None` if this surface lacks it.
pub fn choose_format(formats: &[vk::SurfaceFormatKHR]) -> Option<vk::SurfaceFormatKHR> {
    formats
        .iter()
        .find(|f| {
            f.format == vk::Format::R8G8B8A8_SRGB
                && f.color_space == vk::ColorSpaceKHR::SRGB_NONLINEAR
        })
        .copied()
}

/// Three images where allowed (one being shown, one queued, one drawn), within the limits.
pub fn image_count(caps: &vk::SurfaceCapabilitiesKHR) -> u32 {
    let want = (caps.min_image_count + 1).max(3);
    if caps.max_image_count > 0 {
        want.min(caps.max_image_count)
    } else {
        want
    }
}

/// Opaque when supported (the AR view covers the screen), else the first supported mode.
pub fn composite_alpha(caps: &vk::SurfaceCapabilitiesKHR) -> vk::CompositeAlphaFlagsKHR {
    use vk::CompositeAlphaFlagsKHR as A;
    [A::OPAQUE, A::INHERIT, A::PRE_MULTIPLIED, A::POST_MULTIPLIED]
        .into_iter()
        .find(|a| caps.supported_composite_alpha.contains(*a))
        .unwrap_or(A::OPAQUE)
}

/// What to do after acquire or present returned `result`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PresentOutcome {
    Ok,
    /// Still presentable but no longer matching the surface (rotation): recreate after this frame.
    Suboptimal,
    /// Unusable: recreate before drawing again.
    OutOfDate,
    /// The surface is gone (window destroyed): wait for a new window.
    SurfaceLost,
    Failed(vk::Result),
}

pub fn outcome(result: Result<bool, vk::Result>) -> PresentOutcome {
    match result {
        Ok(false) => PresentOutcome::Ok,
        Ok(true) | Err(vk::Result::SUBOPTIMAL_KHR) => PresentOutcome::Suboptimal,
        Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => PresentOutcome::OutOfDate,
        Err(vk::Result::ERROR_SURFACE_LOST_KHR) => PresentOutcome::SurfaceLost,
        Err(e) => PresentOutcome::Failed(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec4;
    use vk::SurfaceTransformFlagsKHR as T;

    fn caps(current: T, w: u32, h: u32) -> vk::SurfaceCapabilitiesKHR {
        vk::SurfaceCapabilitiesKHR {
            min_image_count: 2,
            max_image_count: 0,
            current_extent: vk::Extent2D {
                width: w,
                height: h,
            },
            min_image_extent: vk::Extent2D {
                width: 1,
                height: 1,
            },
            max_image_extent: vk::Extent2D {
                width: 4096,
                height: 4096,
            },
            max_image_array_layers: 1,
            supported_transforms: T::IDENTITY | T::ROTATE_90 | T::ROTATE_180 | T::ROTATE_270,
            current_transform: current,
            supported_composite_alpha: vk::CompositeAlphaFlagsKHR::INHERIT,
            supported_usage_flags: vk::ImageUsageFlags::COLOR_ATTACHMENT,
        }
    }

    fn ext(width: u32, height: u32) -> vk::Extent2D {
        vk::Extent2D { width, height }
    }

    #[test]
    fn pre_rotation_for_each_transform() {
        // A 1080x2400 portrait panel. Landscape: the window is 2400x1080 and the images stay
        // 1080x2400.
        let window = ext(0, 0);
        let p = plan(&caps(T::IDENTITY, 1080, 2400), window);
        assert_eq!(
            (
                p.pre_transform,
                p.image_extent,
                p.display_extent,
                p.rotation
            ),
            (T::IDENTITY, ext(1080, 2400), ext(1080, 2400), Quarter::R0)
        );
        for (t, q) in [(T::ROTATE_90, Quarter::R90), (T::ROTATE_270, Quarter::R270)] {
            let p = plan(&caps(t, 2400, 1080), window);
            assert_eq!(
                (
                    p.pre_transform,
                    p.image_extent,
                    p.display_extent,
                    p.rotation
                ),
                (t, ext(1080, 2400), ext(2400, 1080), q)
            );
        }
        let p = plan(&caps(T::ROTATE_180, 1080, 2400), window);
        assert_eq!(
            (
                p.pre_transform,
                p.image_extent,
                p.display_extent,
                p.rotation
            ),
            (
                T::ROTATE_180,
                ext(1080, 2400),
                ext(1080, 2400),
                Quarter::R180
            )
        );
    }

    #[test]
    fn fallbacks() {
        // Unsupported rotation: identity, the compositor rotates, no swap.
        let mut c = caps(T::ROTATE_90, 2400, 1080);
        c.supported_transforms = T::IDENTITY;
        let p = plan(&c, ext(0, 0));
        assert_eq!(
            (p.pre_transform, p.image_extent, p.rotation),
            (T::IDENTITY, ext(2400, 1080), Quarter::R0)
        );
        // A mirrored transform is not something we render for.
        let mut c = caps(T::HORIZONTAL_MIRROR, 1080, 2400);
        c.supported_transforms |= T::HORIZONTAL_MIRROR;
        assert_eq!(plan(&c, ext(0, 0)).pre_transform, T::IDENTITY);
        // Extent left to the swapchain: the window's size, swapped for 90°; clamped to limits.
        let mut c = caps(T::ROTATE_90, u32::MAX, u32::MAX);
        let p = plan(&c, ext(2400, 1080));
        assert_eq!(
            (p.image_extent, p.display_extent),
            (ext(1080, 2400), ext(2400, 1080))
        );
        c.max_image_extent = ext(2000, 2000);
        assert_eq!(plan(&c, ext(2400, 1080)).image_extent, ext(1080, 2000));
    }

    /// Logical (display-orientation) clip corners land where the panel needs them: ROTATE_90 is
    /// content turned clockwise, so the display's top-left corner is the panel's top-right.
    #[test]
    fn clip_rotation_known_answers() {
        let corner = |r: Quarter, x: f64, y: f64| {
            let v = clip_pre_rotation(r) * DVec4::new(x, y, 0.5, 1.0);
            (v.x, v.y, v.z, v.w)
        };
        assert_eq!(corner(Quarter::R0, -1.0, -1.0), (-1.0, -1.0, 0.5, 1.0));
        assert_eq!(corner(Quarter::R90, -1.0, -1.0), (1.0, -1.0, 0.5, 1.0));
        assert_eq!(corner(Quarter::R90, 1.0, 0.0), (0.0, 1.0, 0.5, 1.0)); // right → down
        assert_eq!(corner(Quarter::R180, -1.0, -1.0), (1.0, 1.0, 0.5, 1.0));
        assert_eq!(corner(Quarter::R270, -1.0, -1.0), (-1.0, 1.0, 0.5, 1.0));
        assert_eq!(
            clip_pre_rotation(Quarter::R90) * clip_pre_rotation(Quarter::R270),
            DMat4::IDENTITY
        );
        for r in Quarter::ALL {
            assert_eq!(transform_rotation(transform_for_display(r)), Some(r));
        }
        assert_eq!(transform_rotation(T::INHERIT), None);
    }

    #[test]
    fn format_count_alpha_and_outcomes() {
        let f = |format, color_space| vk::SurfaceFormatKHR {
            format,
            color_space,
        };
        let srgb = vk::ColorSpaceKHR::SRGB_NONLINEAR;
        let list = [
            f(vk::Format::R8G8B8A8_UNORM, srgb),
            f(vk::Format::R8G8B8A8_SRGB, srgb),
        ];
        assert_eq!(choose_format(&list), Some(list[1]));
        assert_eq!(choose_format(&list[..1]), None);
        let mut c = caps(T::IDENTITY, 1, 1);
        assert_eq!(image_count(&c), 3);
        c.max_image_count = 2;
        assert_eq!(image_count(&c), 2);
        c.min_image_count = 3;
        c.max_image_count = 0;
        assert_eq!(image_count(&c), 4);
        assert_eq!(composite_alpha(&c), vk::CompositeAlphaFlagsKHR::INHERIT);
        c.supported_composite_alpha |= vk::CompositeAlphaFlagsKHR::OPAQUE;
        assert_eq!(composite_alpha(&c), vk::CompositeAlphaFlagsKHR::OPAQUE);
        assert_eq!(outcome(Ok(false)), PresentOutcome::Ok);
        assert_eq!(outcome(Ok(true)), PresentOutcome::Suboptimal);
        assert_eq!(
            outcome(Err(vk::Result::ERROR_OUT_OF_DATE_KHR)),
            PresentOutcome::OutOfDate
        );
        assert_eq!(
            outcome(Err(vk::Result::ERROR_SURFACE_LOST_KHR)),
            PresentOutcome::SurfaceLost
        );
        assert_eq!(
            outcome(Err(vk::Result::ERROR_DEVICE_LOST)),
            PresentOutcome::Failed(vk::Result::ERROR_DEVICE_LOST)
        );
    }
}
