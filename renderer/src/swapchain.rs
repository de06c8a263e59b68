//! A window's swapchain for the forward pass: its images, a view and a forward-pass target per
//! image. Recreated by its owner on resize or when presentation reports it out of date.

use crate::context::Context;
use crate::forward::{ForwardPass, Target};
use crate::gpu::{self, Destroy};
use anyhow::{anyhow, bail, Result};
use ash::{khr, vk};

/// The format every swapchain here uses: the forward pass's `OutputFormat::Bgra8Srgb`.
pub const FORMAT: vk::Format = vk::Format::B8G8R8A8_SRGB;

pub struct Swapchain {
    pub loader: khr::swapchain::Device,
    pub handle: vk::SwapchainKHR,
    pub images: Vec<vk::Image>,
    pub views: Vec<vk::ImageView>,
    pub targets: Vec<Target>,
    pub extent: vk::Extent2D,
}

impl Swapchain {
    /// A FIFO swapchain on `surface` for `pass` (whose format must be `FORMAT`, final layout
    /// PRESENT_SRC_KHR), `width` x `height` unless the surface fixes its extent. `None` while the
    /// surface has a zero extent (a minimised window). Nothing is left allocated on an error.
    pub fn new(
        ctx: &Context,
        surface_loader: &khr::surface::Instance,
        surface: vk::SurfaceKHR,
        pass: &ForwardPass,
        width: u32,
        height: u32,
    ) -> Result<Option<Swapchain>> {
        let pd = ctx.physical_device;
        let caps = unsafe { surface_loader.get_physical_device_surface_capabilities(pd, surface) }?;
        let formats = unsafe { surface_loader.get_physical_device_surface_formats(pd, surface) }?;
        // B8G8R8A8_SRGB images where the surface offers them; else (Mesa's headless surface,
        // some Android devices) B8G8R8A8_UNORM images seen through sRGB views, which needs
        // VK_KHR_swapchain_mutable_format and the image format list it requires (spec:
        // VkSwapchainCreateInfoKHR, MUTABLE_FORMAT_BIT_KHR).
        let offered = |format| formats.iter().find(|f| f.format == format);
        let mutable = ctx.has_device_extension(khr::swapchain_mutable_format::NAME);
        let (f, image_format) = match (offered(FORMAT), offered(vk::Format::B8G8R8A8_UNORM)) {
            (Some(f), _) => (f, FORMAT),
            (None, Some(f)) if mutable => (f, vk::Format::B8G8R8A8_UNORM),
            _ => bail!(
                "the window offers no B8G8R8A8_SRGB swapchain format ({formats:?}){}",
                if mutable {
                    ""
                } else {
                    " and VK_KHR_swapchain_mutable_format is not enabled"
                }
            ),
        };
        let view_formats = [image_format, FORMAT];
        let mut format_list = vk::ImageFormatListCreateInfo::default().view_formats(&view_formats);
        let extent = if caps.current_extent.width != u32::MAX {
            caps.current_extent
        } else {
            vk::Extent2D {
                width: width.clamp(caps.min_image_extent.width, caps.max_image_extent.width),
                height: height.clamp(caps.min_image_extent.height, caps.max_image_extent.height),
            }
        };
        if extent.width == 0 || extent.height == 0 {
            return Ok(None);
        }
        let count = (caps.min_image_count + 1).min(if caps.max_image_count == 0 {
            u32::MAX
        } else {
            caps.max_image_count
        });
        let loader = khr::swapchain::Device::new(&ctx.instance, &ctx.device);
        // FIFO: vsync, the one present mode every device supports.
        let mut info = vk::SwapchainCreateInfoKHR::default()
            .surface(surface)
            .min_image_count(count)
            .image_format(image_format)
            .image_color_space(f.color_space)
            .image_extent(extent)
            .image_array_layers(1)
            .image_usage(vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC)
            .image_sharing_mode(vk::SharingMode::EXCLUSIVE)
            .pre_transform(caps.current_transform)
            .composite_alpha(vk::CompositeAlphaFlagsKHR::OPAQUE)
            .present_mode(vk::PresentModeKHR::FIFO)
            .clipped(true);
        if image_format != FORMAT {
            info = info
                .flags(vk::SwapchainCreateFlagsKHR::MUTABLE_FORMAT)
                .push_next(&mut format_list);
        }
        ctx.creating("the swapchain")?;
        let handle = unsafe { loader.create_swapchain(&info, None) }
            .map_err(|e| anyhow!("creating the swapchain: {e}"))?;
        // From here the swapchain itself is freed on an error path by the guard of `sc`.
        let mut sc = gpu::guard(
            ctx,
            Swapchain {
                loader,
                handle,
                images: Vec::new(),
                views: Vec::new(),
                targets: Vec::new(),
                extent,
            },
        );
        ctx.name(handle, "window swapchain");
        sc.images = unsafe { sc.loader.get_swapchain_images(handle)? };
        for i in 0..sc.images.len() {
            let image = sc.images[i];
            let view = gpu::create_view(ctx, image, FORMAT, vk::ImageViewType::TYPE_2D, 0, 1, 1)?;
            sc.views.push(view);
            ctx.name(image, &format!("swapchain image {i}"));
            ctx.name(view, &format!("swapchain image {i}"));
            let target = Target::for_image(ctx, pass, image, view, extent.width, extent.height)?;
            sc.targets.push(target);
        }
        Ok(Some(sc.keep()))
    }
}

impl Destroy for Swapchain {
    /// The presentation engine may still read an image after its present: the caller waits for
    /// the device (and its last present) first.
    unsafe fn destroy(self, ctx: &Context) {
        self.targets.destroy(ctx);
        self.views.destroy(ctx);
        self.loader.destroy_swapchain(self.handle, None);
    }
}
