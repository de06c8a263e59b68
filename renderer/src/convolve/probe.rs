//! The convolve stage measured from outside: the forward pass's IBL lookups at arbitrary probes
//! (`probe_ibl.comp`, the GPU test harness) and the all-faces irradiance evaluated per direction
//! (what a fragment shader evaluating it would cost).

use super::*;

/// One query of the `probe_ibl.comp` harness.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Probe {
    /// Normal (xyz) and perceptual roughness (w).
    pub n_roughness: [f32; 4],
    /// View direction towards the eye (xyz) and metallic (w).
    pub v_metallic: [f32; 4],
    /// Base colour (rgb).
    pub base_color: [f32; 4],
}

/// What `probe_ibl.comp` returns for a probe, all through the forward pass's own `ibl.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ProbeResult {
    /// The irradiance cube at n (E(n)/pi).
    pub irradiance: [f32; 4],
    /// The specular cube at r = n and the probe's roughness.
    pub prefiltered: [f32; 4],
    /// The split-sum (A, B) and the lookup correction (f, s) at (n.v, roughness).
    pub dfg: [f32; 4],
    /// The full IBL shading (ibl_shade) with occlusion 1.
    pub shaded: [f32; 4],
    /// McGuire et al. 2013: the environment's lowest MIP level at n.
    pub mcguire_diffuse: [f32; 4],
    /// McGuire et al. 2013: the environment's box MIP chain at r = n, level from the Blinn-Phong
    /// exponent matching the probe's roughness.
    pub mcguire_glossy: [f32; 4],
    /// The radiance the split sum multiplies by F0 A + B for view v (ibl_split_sum_radiance: the
    /// prefiltered cube at the fitted direction and roughness, mixed with the irradiance by the
    /// fitted weight), and in `[3]` that weight as the shader read it.
    pub specular: [f32; 4],
}

/// `probe_ibl.comp`'s push constants.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ProbePush {
    lookup: SpecularLookup,
    count: u32,
    env_size: f32,
    env_max_lod: f32,
}

/// Evaluates the IBL lookups of the forward pass at arbitrary probes on the GPU (test harness).
pub fn probe(
    ctx: &Context,
    env: &Environment,
    ibl: &Ibl,
    probes: &[Probe],
) -> Result<Vec<ProbeResult>> {
    let push = ProbePush {
        lookup: ibl.specular_lookup(),
        count: probes.len() as u32,
        env_size: env.size as f32,
        env_max_lod: (env.levels() - 1) as f32,
    };
    let samplers = [
        Bind::Sampled(ibl.irradiance.view, ibl.sampler),
        Bind::Sampled(ibl.specular.view, ibl.sampler),
        Bind::Sampled(ibl.dfg.view, ibl.sampler),
        Bind::Sampled(env.cube.view, env.sampler),
        Bind::Sampled(ibl.specular_wide_view(), ibl.sampler),
        Bind::Sampled(ibl.split_weight.view, ibl.sampler),
    ];
    gpu::run_queries(ctx, &shaders::PROBE_IBL_COMP, &samplers, probes, &push)
}

/// The all-faces irradiance evaluated directly at each of `dirs` (the per-pixel variant: what a
/// fragment shader evaluating it would cost), from the `patches` level of `env`. Returns E(n)/pi per
/// direction and the GPU time of the evaluation in ms (None without timestamps).
pub fn allfaces_at(
    ctx: &Context,
    env: &Environment,
    patches: u32,
    dirs: &[[f32; 4]],
) -> Result<(Vec<[f32; 4]>, Option<f64>)> {
    let level = env.level_of_size(patches).with_context(|| {
        format!(
            "all-faces patches {patches}: not a level of the {}² environment cube",
            env.size
        )
    })?;
    // Everything below is freed when this returns, on every path (run_commands waits).
    let kernel = Kernel::<AllFacesPush>::new(ctx, &shaders::ALLFACES_IRRADIANCE_COMP)?;
    let kernel = gpu::guard(ctx, kernel);
    let input = gpu::create_buffer_with_data(
        ctx,
        dirs,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        "allfaces dirs",
    )?;
    let input = gpu::guard(ctx, input);
    let output = gpu::create_buffer(
        ctx,
        (dirs.len() * 16) as u64,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        gpu_allocator::MemoryLocation::GpuToCpu,
        "allfaces results",
    )?;
    let output = gpu::guard(ctx, output);
    // Any 2D-array storage view will do for the unused image binding: mode 1 never writes it.
    let set = kernel.set(
        ctx,
        &[
            Bind::Sampled(env.level_views[level as usize], env.sampler),
            Bind::StorageImage(env.level_views[0]),
            Bind::StorageBuffer(input.handle),
            Bind::StorageBuffer(output.handle),
        ],
    )?;
    let set = gpu::guard(ctx, set);
    let mut ts = gpu::guard(ctx, gpu::Timestamps::new(ctx, 1)?);
    let push = AllFacesPush {
        k: patches,
        dst_size: 0,
        mode: 1,
        count: dirs.len() as u32,
    };
    // Rows of 8 workgroups of 8 x 8 invocations: 64 directions per row of invocations.
    let threads = [64, (dirs.len() as u32).div_ceil(64), 1];
    ctx.run_commands(|cmd| {
        ts.reset(ctx, cmd);
        // The cube's level 0 is SAMPLED; the storage binding needs GENERAL for the (unused, but
        // declared writeonly, so counted as written by synchronization validation) image.
        let range = gpu::level_range(&env.cube, 0);
        let storage = (
            vk::ImageLayout::GENERAL,
            vk::PipelineStageFlags::COMPUTE_SHADER,
            vk::AccessFlags::SHADER_WRITE,
        );
        gpu::image_barrier(ctx, cmd, env.cube.handle, range, state::SAMPLED, storage);
        ts.pass(ctx, cmd, "allfaces per pixel", || {
            kernel.dispatch(ctx, cmd, *set, &push, threads)
        });
        gpu::image_barrier(ctx, cmd, env.cube.handle, range, storage, state::SAMPLED);
        gpu::compute_to_host_barrier(ctx, cmd);
        Ok(())
    })?;
    let values = gpu::read_buffer::<[f32; 4]>(&output, dirs.len())?;
    let ms = ts.read(ctx)?.first().map(|t| t.1);
    Ok((values, ms))
}
