//! The window's swapchain: its images, one forward-pass target per image, recreation on resize,
//! and the screenshot readback of a presented image.

use super::*;

pub(super) fn record_screenshot(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    image: vk::Image,
    extent: vk::Extent2D,
) -> Result<gpu::Buffer> {
    let buffer = gpu::create_buffer(
        ctx,
        u64::from(4 * extent.width * extent.height),
        vk::BufferUsageFlags::TRANSFER_DST,
        gpu::MemoryLocation::GpuToCpu,
        "screenshot",
    )?;
    let range = vk::ImageSubresourceRange {
        aspect_mask: vk::ImageAspectFlags::COLOR,
        base_mip_level: 0,
        level_count: 1,
        base_array_layer: 0,
        layer_count: 1,
    };
    let present = (
        vk::ImageLayout::PRESENT_SRC_KHR,
        vk::PipelineStageFlags::COLOR_ATTACHMENT_OUTPUT,
        vk::AccessFlags::COLOR_ATTACHMENT_WRITE,
    );
    let back = (
        vk::ImageLayout::PRESENT_SRC_KHR,
        vk::PipelineStageFlags::TRANSFER,
        vk::AccessFlags::empty(),
    );
    gpu::image_barrier(ctx, cmd, image, range, present, gpu::state::TRANSFER_SRC);
    let region = gpu::layers_copy(extent, 0, (0, 1), 0);
    gpu::record_copy_to_buffer(ctx, cmd, image, region, &buffer);
    gpu::image_barrier(ctx, cmd, image, range, gpu::state::TRANSFER_SRC, back);
    gpu::compute_to_host_barrier(ctx, cmd);
    Ok(buffer)
}

pub(super) fn create_swapchain(g: &mut Gpu, width: u32, height: u32) -> Result<()> {
    let pass = g.pass.as_ref().ok_or_else(|| anyhow!("no forward pass"))?;
    let caps = unsafe {
        g.surface_loader
            .get_physical_device_surface_capabilities(g.ctx.physical_device, g.surface)
    }?;
    let formats = unsafe {
        g.surface_loader
            .get_physical_device_surface_formats(g.ctx.physical_device, g.surface)
    }?;
    let format = vk::Format::B8G8R8A8_SRGB;
    let Some(f) = formats.iter().find(|f| f.format == format) else {
        bail!("the window offers no B8G8R8A8_SRGB swapchain format ({formats:?})");
    };
    let extent = if caps.current_extent.width != u32::MAX {
        caps.current_extent
    } else {
        vk::Extent2D {
            width: width.clamp(caps.min_image_extent.width, caps.max_image_extent.width),
            height: height.clamp(caps.min_image_extent.height, caps.max_image_extent.height),
        }
    };
    if extent.width == 0 || extent.height == 0 {
        return Ok(());
    }
    let count = (caps.min_image_count + 1).min(if caps.max_image_count == 0 {
        u32::MAX
    } else {
        caps.max_image_count
    });
    let loader = khr::swapchain::Device::new(&g.ctx.instance, &g.ctx.device);
    // FIFO: vsync, the one present mode every device supports.
    let info = vk::SwapchainCreateInfoKHR::default()
        .surface(g.surface)
        .min_image_count(count)
        .image_format(format)
        .image_color_space(f.color_space)
        .image_extent(extent)
        .image_array_layers(1)
        .image_usage(vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC)
        .image_sharing_mode(vk::SharingMode::EXCLUSIVE)
        .pre_transform(caps.current_transform)
        .composite_alpha(vk::CompositeAlphaFlagsKHR::OPAQUE)
        .present_mode(vk::PresentModeKHR::FIFO)
        .clipped(true);
    let handle = unsafe { loader.create_swapchain(&info, None) }
        .map_err(|e| anyhow!("creating the swapchain: {e}"))?;
    let images = unsafe { loader.get_swapchain_images(handle)? };
    let mut views = Vec::new();
    let mut targets = Vec::new();
    for &image in &images {
        let view = gpu::create_view(&g.ctx, image, format, vk::ImageViewType::TYPE_2D, 0, 1, 1)?;
        views.push(view);
        targets.push(Target::for_image(
            &g.ctx,
            pass,
            image,
            view,
            extent.width,
            extent.height,
        )?);
    }
    g.swapchain = Some(Swapchain {
        loader,
        handle,
        images,
        views,
        targets,
        extent,
    });
    Ok(())
}

pub(super) fn drop_swapchain(g: &mut Gpu) {
    let _ = g.slot.wait(&g.ctx, super::FRAME_TIMEOUT_NS);
    if let Some(sc) = g.swapchain.take() {
        unsafe {
            let _ = g.ctx.device.device_wait_idle();
        }
        for t in sc.targets {
            t.destroy(&g.ctx);
        }
        for v in sc.views {
            unsafe { g.ctx.device.destroy_image_view(v, None) };
        }
        unsafe { sc.loader.destroy_swapchain(sc.handle, None) };
    }
}
