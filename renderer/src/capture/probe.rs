//! The GPU harness of camera.glsl's projection (lab): the tests compare it with the float64
//! camera model.

use super::{CaptureParams, CaptureSettings, FrameCamera, FrameDesc};
use crate::context::Context;
use crate::gpu::{self, Bind};
use crate::shaders;
use anyhow::Result;
use ash::vk;

/// Runs `capture_probe.comp`: camera.glsl's projection of `dirs` for `camera`, as (pixel x, pixel
/// y, 1 if in front and unfolded else 0).
pub fn probe_projection(
    ctx: &Context,
    camera: &FrameCamera,
    dirs: &[glam::DVec3],
) -> Result<Vec<[f32; 4]>> {
    let desc = FrameDesc::rgba8(camera.width, camera.height);
    let params = CaptureParams::new(&desc, camera, &CaptureSettings::default(), [0; 3]);
    let ubo = gpu::create_buffer_with_data(
        ctx,
        std::slice::from_ref(&params),
        vk::BufferUsageFlags::UNIFORM_BUFFER,
        "capture probe params",
    )?;
    let queries: Vec<[f32; 4]> = dirs
        .iter()
        .map(|d| [d.x as f32, d.y as f32, d.z as f32, 0.0])
        .collect();
    let push = gpu::QueryCount::of(&queries);
    let r = gpu::run_queries(
        ctx,
        &shaders::CAPTURE_PROBE_COMP,
        &[Bind::UniformBuffer(ubo.handle)],
        &queries,
        &push,
    );
    gpu::destroy(ctx, ubo);
    r
}
