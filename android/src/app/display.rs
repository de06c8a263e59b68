//! The window's Vulkan surface (VK_KHR_android_surface) and its pre-rotated swapchain, with a
//! forward-pass target per swapchain image. Created on InitWindow, destroyed on TerminateWindow,
//! recreated when out of date, suboptimal (rotation) or resized.

use anyhow::{anyhow, bail, Result};
use ndk::native_window::NativeWindow;
use renderer::ash::{khr, vk};
use renderer::context::Context;
use renderer::forward::{ForwardPass, Target};
use renderer::gpu::{self, Destroy};

use crate::swapchain::{self, SwapchainPlan};

pub struct Display {
    surface_fn: khr::surface::Instance,
    swapchain_fn: khr::swapchain::Device,
    surface: vk::SurfaceKHR,
    swapchain: vk::SwapchainKHR,
    pub plan: SwapchainPlan,
    views: Vec<vk::ImageView>,
    pub targets: Vec<Target>,
    /// Signalled by the frame's submit, waited for by its present; one per image.
    pub rendered: Vec<vk::Semaphore>,
}

impl Display {
    pub fn new(ctx: &Context, pass: &ForwardPass, window: &NativeWindow) -> Result<Display> {
        let android = khr::android_surface::Instance::new(&ctx.entry, &ctx.instance);
        let info = vk::AndroidSurfaceCreateInfoKHR::default().window(window.ptr().as_ptr().cast());
        // SAFETY: the window is alive until TerminateWindow, when the surface is destroyed.
        let surface = unsafe { android.create_android_surface(&info, None)? };
        let surface_fn = khr::surface::Instance::new(&ctx.entry, &ctx.instance);
        // SAFETY: valid handles.
        let supported = unsafe {
            surface_fn.get_physical_device_surface_support(
                ctx.physical_device,
                ctx.queue_family,
                surface,
            )
        };
        if !supported.unwrap_or(false) {
            // SAFETY: created above, not used elsewhere.
            unsafe { surface_fn.destroy_surface(surface, None) };
            bail!("the queue family cannot present to this window");
        }
        let mut d = Display {
            swapchain_fn: khr::swapchain::Device::new(&ctx.instance, &ctx.device),
            surface_fn,
            surface,
            swapchain: vk::SwapchainKHR::null(),
            plan: SwapchainPlan {
                pre_transform: vk::SurfaceTransformFlagsKHR::IDENTITY,
                image_extent: vk::Extent2D::default(),
                display_extent: vk::Extent2D::default(),
                rotation: crate::orientation::Quarter::R0,
            },
            views: Vec::new(),
            targets: Vec::new(),
            rendered: Vec::new(),
        };
        let window_extent = vk::Extent2D {
            width: window.width().max(1) as u32,
            height: window.height().max(1) as u32,
        };
        if let Err(e) = d.recreate(ctx, pass, window_extent) {
            gpu::destroy(ctx, d);
            return Err(e);
        }
        Ok(d)
    }

    /// (Re)creates the swapchain for the surface's current transform and extent. The device must
    /// be idle (no frame in flight uses the old images).
    pub fn recreate(
        &mut self,
        ctx: &Context,
        pass: &ForwardPass,
        window_extent: vk::Extent2D,
    ) -> Result<()> {
        // SAFETY: valid handles; the old swapchain's images are no longer in use.
        unsafe {
            let caps = self
                .surface_fn
                .get_physical_device_surface_capabilities(ctx.physical_device, self.surface)?;
            let formats = self
                .surface_fn
                .get_physical_device_surface_formats(ctx.physical_device, self.surface)?;
            let format = swapchain::choose_format(&formats).ok_or_else(|| {
                anyhow!("the surface offers no R8G8B8A8_SRGB format (offers {formats:?})")
            })?;
            let plan = swapchain::plan(&caps, window_extent);
            self.release_images(ctx);
            let old = self.swapchain;
            let info = vk::SwapchainCreateInfoKHR::default()
                .surface(self.surface)
                .min_image_count(swapchain::image_count(&caps))
                .image_format(format.format)
                .image_color_space(format.color_space)
                .image_extent(plan.image_extent)
                .image_array_layers(1)
                .image_usage(vk::ImageUsageFlags::COLOR_ATTACHMENT)
                .image_sharing_mode(vk::SharingMode::EXCLUSIVE)
                .pre_transform(plan.pre_transform)
                .composite_alpha(swapchain::composite_alpha(&caps))
                .present_mode(vk::PresentModeKHR::FIFO)
                .clipped(true)
                .old_swapchain(old);
            ctx.creating("the swapchain")?;
            let created = self.swapchain_fn.create_swapchain(&info, None);
            if old != vk::SwapchainKHR::null() {
                self.swapchain_fn.destroy_swapchain(old, None);
            }
            self.swapchain = vk::SwapchainKHR::null();
            self.swapchain = created?;
            self.plan = plan;
            ctx.name(self.swapchain, "display swapchain");
            let images = self.swapchain_fn.get_swapchain_images(self.swapchain)?;
            let (w, h) = (plan.image_extent.width, plan.image_extent.height);
            for (i, &image) in images.iter().enumerate() {
                let view = renderer::gpu::create_view(
                    ctx,
                    image,
                    format.format,
                    vk::ImageViewType::TYPE_2D,
                    0,
                    1,
                    1,
                )?;
                self.views.push(view);
                ctx.name(view, &format!("swapchain image {i}"));
                self.targets
                    .push(Target::for_image(ctx, pass, image, view, w, h)?);
                ctx.creating("a present semaphore")?;
                self.rendered.push(
                    ctx.device
                        .create_semaphore(&vk::SemaphoreCreateInfo::default(), None)?,
                );
                ctx.name(self.rendered[i], &format!("image {i} rendered"));
            }
            log::info!(
                "arlight: swapchain {}x{} ({} images), pre-transform {:?}, display {}x{}",
                w,
                h,
                images.len(),
                plan.pre_transform,
                plan.display_extent.width,
                plan.display_extent.height
            );
        }
        Ok(())
    }

    /// The next image to draw into, signalling `acquired`: `Ok(Some((index, suboptimal)))`, or
    /// `Ok(None)` when the swapchain must be recreated first.
    pub fn acquire(&self, acquired: vk::Semaphore) -> Result<Option<(u32, bool)>> {
        // SAFETY: valid handles; `acquired` is unsignalled (its last wait completed).
        let r = unsafe {
            self.swapchain_fn.acquire_next_image(
                self.swapchain,
                1_000_000_000,
                acquired,
                vk::Fence::null(),
            )
        };
        match r {
            Ok((i, suboptimal)) => Ok(Some((i, suboptimal))),
            Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => Ok(None),
            Err(e) => Err(anyhow!("vkAcquireNextImageKHR: {e}")),
        }
    }

    /// Presents image `index` once `rendered[index]` is signalled.
    pub fn present(&self, ctx: &Context, index: u32) -> swapchain::PresentOutcome {
        let waits = [self.rendered[index as usize]];
        let swapchains = [self.swapchain];
        let indices = [index];
        let info = vk::PresentInfoKHR::default()
            .wait_semaphores(&waits)
            .swapchains(&swapchains)
            .image_indices(&indices);
        // SAFETY: valid handles.
        swapchain::outcome(unsafe { self.swapchain_fn.queue_present(ctx.queue, &info) })
    }

    fn release_images(&mut self, ctx: &Context) {
        // SAFETY: the device is idle (every caller's condition).
        unsafe { std::mem::take(&mut self.targets).destroy(ctx) };
        // SAFETY: the device is idle; each object is destroyed once.
        unsafe {
            for v in self.views.drain(..) {
                ctx.device.destroy_image_view(v, None);
            }
            for s in self.rendered.drain(..) {
                ctx.device.destroy_semaphore(s, None);
            }
        }
    }
}

impl Destroy for Display {
    /// The swapchain and the surface (TerminateWindow), after the device is idle.
    unsafe fn destroy(mut self, ctx: &Context) {
        self.release_images(ctx);
        if self.swapchain != vk::SwapchainKHR::null() {
            self.swapchain_fn.destroy_swapchain(self.swapchain, None);
        }
        self.surface_fn.destroy_surface(self.surface, None);
    }
}
