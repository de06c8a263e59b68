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
    g.swapchain = Swapchain::new(&g.ctx, &g.surface_loader, g.surface, pass, width, height)?;
    Ok(())
}

pub(super) fn drop_swapchain(g: &mut Gpu) {
    let _ = g.slot.wait(&g.ctx, super::FRAME_TIMEOUT_NS);
    if let Some(sc) = g.swapchain.take() {
        // Waits for the device: the rendering of every image is done. The presentation engine's
        // reads of the last presents are not covered by that wait (Vulkan has no fence for them
        // without VK_EXT_swapchain_maintenance1); destroying the swapchain is allowed with
        // presents outstanding, the images then belong to it.
        gpu::destroy(&g.ctx, sc);
    }
}
