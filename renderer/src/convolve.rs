//! Convolve stage: from the environment cube, the two things shading needs:
//! - diffuse: an irradiance cube, brute force over all six faces of a reduced MIP level with exact
//!   texel solid angles (`convolve_cube.comp`, mode 0);
//! - glossy: a GGX-prefiltered cube whose level m holds perceptual roughness m / (levels - 1):
//!   filtered importance sampling for the narrow lobes (`prefilter_ggx.comp`), the same brute-force
//!   sum as the diffuse for the wide ones (`convolve_cube.comp`, mode 1, from a source level whose
//!   texels are at most a fifth of the lobe's width), plus the split-sum DFG table (computed once, in
//!   float64, on the CPU).

use crate::context::Context;
use crate::environment::{Environment, CUBE_FORMAT};
use crate::gpu::{self, state, Bind, Buffer, Image, ImageDesc, Kernel};
use crate::{reference, shaders};
use anyhow::Result;
use ash::vk;

/// Resolutions and sample counts of the convolution (the speed/accuracy knobs).
#[derive(Clone, Copy, Debug)]
pub struct IblDesc {
    /// Face size of the irradiance cube.
    pub irradiance_size: u32,
    /// Face size of the environment level the irradiance sum runs over (6 x size^2 texels).
    pub irradiance_source_size: u32,
    /// Face size of the prefiltered specular cube's level 0.
    pub specular_size: u32,
    /// Levels of the specular cube (roughness 0 ... 1).
    pub specular_levels: u32,
    /// GGX samples per specular texel.
    pub specular_samples: u32,
    /// Size of the DFG table and its float64 sample count.
    pub dfg_size: u32,
    pub dfg_samples: u32,
}

impl Default for IblDesc {
    fn default() -> Self {
        IblDesc {
            irradiance_size: 32,
            irradiance_source_size: 64,
            specular_size: 128,
            specular_levels: 6,
            specular_samples: 128,
            dfg_size: 64,
            dfg_samples: 512,
        }
    }
}

pub struct Ibl {
    pub desc: IblDesc,
    pub irradiance: Image,
    pub specular: Image,
    pub dfg: Image,
    /// Trilinear, clamp-to-edge; shared by the three.
    pub sampler: vk::Sampler,
    /// The level of the environment that the irradiance sum runs over.
    pub irradiance_source_level: u32,
    /// Texel tables (direction, solid angle) of every source size used, back to back.
    table: Buffer,
    convolve_kernel: Kernel,
    prefilter_kernel: Kernel,
    irradiance_dispatch: Convolution,
    irradiance_view: vk::ImageView,
    specular_views: Vec<vk::ImageView>,
    /// Per specular level: how it is computed.
    specular_dispatch: Vec<SpecularLevel>,
}

/// One `convolve_cube.comp` dispatch: its descriptor set and push constants.
struct Convolution {
    set: vk::DescriptorSet,
    push: ConvolvePush,
}

enum SpecularLevel {
    Sampled(vk::DescriptorSet, PrefilterPush),
    BruteForce(Convolution),
}

/// Perceptual roughness from which a specular level is a brute-force sum rather than importance
/// sampled: the lobe is then wide enough (alpha >= 0.09) for a source level of <= 64^2 texels.
pub const BRUTE_FORCE_MIN_ROUGHNESS: f32 = 0.3;

/// Face size of the source level for a GGX lobe of `alpha` (=roughness^2): texels at most a fifth
/// of the lobe's width (~alpha radians), and never coarser than `min_size`: even the widest lobe
/// (alpha = 1 is the clamped cosine) needs the irradiance's source resolution, or small bright
/// sources near its horizon are misweighted (12% error from an 8^2 source on the courtyard map).
fn ggx_source_size(alpha: f32, min_size: u32, env_size: u32) -> u32 {
    let wanted = (5.0 * std::f32::consts::FRAC_PI_2 / alpha).ceil() as u32;
    wanted.next_power_of_two().max(min_size).min(env_size)
}

#[repr(C)]
#[derive(Clone, Copy)]
struct ConvolvePush {
    src_size: u32,
    dst_size: u32,
    table_offset: u32,
    mode: u32,
    alpha: f32,
}

#[repr(C)]
#[derive(Clone, Copy)]
struct PrefilterPush {
    dst_size: u32,
    samples: u32,
    roughness: f32,
    env_size: f32,
    env_max_lod: f32,
}

/// Direction and exact solid angle of every texel of an n x n cube, face-major, row-major: the
/// table `irradiance.comp` weights each source texel with (float64, rounded once to f32).
pub fn texel_table(n: u32) -> Vec<[f32; 4]> {
    let n = n as usize;
    let mut table = Vec::with_capacity(6 * n * n);
    for face in 0..6 {
        for j in 0..n {
            for i in 0..n {
                let d = reference::cube_texel_dir(face, n, i, j);
                let omega = reference::cube_texel_solid_angle(n, i, j);
                table.push([d.x as f32, d.y as f32, d.z as f32, omega as f32]);
            }
        }
    }
    table
}

impl Ibl {
    pub fn new(ctx: &Context, env: &Environment, desc: IblDesc) -> Result<Ibl> {
        let mut desc = desc;
        desc.irradiance_source_size = desc.irradiance_source_size.min(env.size);
        desc.specular_size = desc.specular_size.min(env.size);
        desc.specular_levels = desc
            .specular_levels
            .clamp(1, desc.specular_size.trailing_zeros() + 1);
        let irradiance_source_level = env.level_of_size(desc.irradiance_source_size).unwrap_or(0);
        let usage = vk::ImageUsageFlags::STORAGE
            | vk::ImageUsageFlags::SAMPLED
            | vk::ImageUsageFlags::TRANSFER_SRC;
        let irradiance = gpu::create_image(
            ctx,
            &ImageDesc::new_cube(
                "irradiance cube",
                CUBE_FORMAT,
                desc.irradiance_size,
                1,
                usage,
            ),
        )?;
        let specular = gpu::create_image(
            ctx,
            &ImageDesc::new_cube(
                "specular cube",
                CUBE_FORMAT,
                desc.specular_size,
                desc.specular_levels,
                usage,
            ),
        )?;
        let sampler = gpu::create_sampler(ctx, vk::SamplerAddressMode::CLAMP_TO_EDGE, 16.0, "ibl")?;
        let dfg = upload_dfg(ctx, desc.dfg_size, desc.dfg_samples)?;
        let levels = desc.specular_levels;
        let roughness_of = |level: u32| {
            if levels > 1 {
                level as f32 / (levels - 1) as f32
            } else {
                0.0
            }
        };
        // Source sizes of every brute-force dispatch, and one texel table for each.
        let mut sources = vec![desc.irradiance_source_size];
        for level in 1..levels {
            let r = roughness_of(level);
            if r >= BRUTE_FORCE_MIN_ROUGHNESS {
                sources.push(ggx_source_size(
                    r * r,
                    desc.irradiance_source_size,
                    env.size,
                ));
            }
        }
        sources.sort();
        sources.dedup();
        let mut table_data = Vec::new();
        let mut offsets = std::collections::HashMap::new();
        for &n in &sources {
            offsets.insert(n, table_data.len() as u32);
            table_data.extend(texel_table(n));
        }
        let table = gpu::create_buffer_with_data(
            ctx,
            &table_data,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            "cube texel tables",
        )?;
        use vk::DescriptorType as D;
        let convolve_kernel = gpu::create_kernel(
            ctx,
            shaders::CONVOLVE_CUBE_COMP,
            "convolve_cube",
            &[
                D::COMBINED_IMAGE_SAMPLER,
                D::STORAGE_BUFFER,
                D::STORAGE_IMAGE,
            ],
            std::mem::size_of::<ConvolvePush>() as u32,
        )?;
        let prefilter_kernel = gpu::create_kernel(
            ctx,
            shaders::PREFILTER_GGX_COMP,
            "prefilter_ggx",
            &[D::COMBINED_IMAGE_SAMPLER, D::STORAGE_IMAGE],
            std::mem::size_of::<PrefilterPush>() as u32,
        )?;
        let convolution = |src_size: u32,
                           dst_view: vk::ImageView,
                           dst_size: u32,
                           mode: u32,
                           alpha: f32|
         -> Result<Convolution> {
            let src_level = env.level_of_size(src_size).unwrap_or(0);
            let set = gpu::allocate_set(
                ctx,
                convolve_kernel.set_layout,
                &[
                    Bind::Sampled(env.level_views[src_level as usize], env.sampler),
                    Bind::StorageBuffer(table.handle),
                    Bind::StorageImage(dst_view),
                ],
            )?;
            let push = ConvolvePush {
                src_size,
                dst_size,
                table_offset: offsets[&src_size],
                mode,
                alpha,
            };
            Ok(Convolution { set, push })
        };
        let irradiance_view = gpu::cube_level_view(ctx, &irradiance, 0)?;
        let irradiance_dispatch = convolution(
            desc.irradiance_source_size,
            irradiance_view,
            desc.irradiance_size,
            0,
            0.0,
        )?;
        let specular_views = (0..levels)
            .map(|l| gpu::cube_level_view(ctx, &specular, l))
            .collect::<Result<Vec<_>>>()?;
        let mut specular_dispatch = Vec::new();
        for level in 0..levels {
            let size = desc.specular_size >> level;
            let r = roughness_of(level);
            if level > 0 && r >= BRUTE_FORCE_MIN_ROUGHNESS {
                let src = ggx_source_size(r * r, desc.irradiance_source_size, env.size);
                specular_dispatch.push(SpecularLevel::BruteForce(convolution(
                    src,
                    specular_views[level as usize],
                    size,
                    1,
                    r * r,
                )?));
            } else {
                let set = gpu::allocate_set(
                    ctx,
                    prefilter_kernel.set_layout,
                    &[
                        Bind::Sampled(env.cube.view, env.sampler),
                        Bind::StorageImage(specular_views[level as usize]),
                    ],
                )?;
                let push = PrefilterPush {
                    dst_size: size,
                    samples: desc.specular_samples,
                    roughness: r,
                    env_size: env.size as f32,
                    env_max_lod: (env.levels() - 1) as f32,
                };
                specular_dispatch.push(SpecularLevel::Sampled(set, push));
            }
        }
        Ok(Ibl {
            desc,
            irradiance,
            specular,
            dfg,
            sampler,
            irradiance_source_level,
            table,
            convolve_kernel,
            prefilter_kernel,
            irradiance_dispatch,
            irradiance_view,
            specular_views,
            specular_dispatch,
        })
    }

    /// The largest LOD of the specular cube: roughness 1 samples it.
    pub fn specular_max_lod(&self) -> f32 {
        (self.desc.specular_levels - 1) as f32
    }

    pub fn destroy(self, ctx: &Context) {
        gpu::free_set(ctx, self.irradiance_dispatch.set);
        for s in self.specular_dispatch {
            match s {
                SpecularLevel::Sampled(set, _) => gpu::free_set(ctx, set),
                SpecularLevel::BruteForce(c) => gpu::free_set(ctx, c.set),
            }
        }
        unsafe {
            ctx.device.destroy_image_view(self.irradiance_view, None);
            for v in self.specular_views {
                ctx.device.destroy_image_view(v, None);
            }
            ctx.device.destroy_sampler(self.sampler, None);
        }
        gpu::destroy_kernel(ctx, self.convolve_kernel);
        gpu::destroy_kernel(ctx, self.prefilter_kernel);
        gpu::destroy_buffer(ctx, self.table);
        gpu::destroy_image(ctx, self.irradiance);
        gpu::destroy_image(ctx, self.specular);
        gpu::destroy_image(ctx, self.dfg);
    }
}

/// The split-sum table (A, B) as R16G16_SFLOAT, computed in float64 (reference::dfg_lut).
fn upload_dfg(ctx: &Context, size: u32, samples: u32) -> Result<Image> {
    let lut = reference::dfg_lut(size as usize, samples as usize);
    let halves: Vec<u16> = lut
        .iter()
        .flat_map(|ab| {
            [
                half::f16::from_f32(ab[0]).to_bits(),
                half::f16::from_f32(ab[1]).to_bits(),
            ]
        })
        .collect();
    let image = gpu::create_image(
        ctx,
        &ImageDesc::new_2d(
            "dfg table",
            vk::Format::R16G16_SFLOAT,
            size,
            size,
            vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST,
        ),
    )?;
    let bytes: Vec<u8> = halves.iter().flat_map(|h| h.to_le_bytes()).collect();
    let staging = ctx.run_commands(|cmd| {
        let staging = gpu::record_upload_image(ctx, cmd, &image, &bytes)?;
        gpu::image_barrier(
            ctx,
            cmd,
            image.handle,
            gpu::full_range(&image),
            state::TRANSFER_DST,
            state::SAMPLED,
        );
        Ok(staging)
    })?;
    gpu::destroy_buffer(ctx, staging);
    Ok(image)
}

/// Records the irradiance convolution. Expects `env` sampled (after `record_mip_chain`); leaves the
/// irradiance cube SHADER_READ_ONLY_OPTIMAL.
pub fn record_irradiance(ctx: &Context, cmd: vk::CommandBuffer, ibl: &Ibl) {
    let range = gpu::full_range(&ibl.irradiance);
    gpu::image_barrier(
        ctx,
        cmd,
        ibl.irradiance.handle,
        range,
        state::UNDEFINED,
        state::COMPUTE_WRITE,
    );
    let c = &ibl.irradiance_dispatch;
    let g = gpu::groups(c.push.dst_size, 8);
    gpu::dispatch(ctx, cmd, &ibl.convolve_kernel, c.set, &c.push, [g, g, 6]);
    gpu::image_barrier(
        ctx,
        cmd,
        ibl.irradiance.handle,
        range,
        state::COMPUTE_WRITE,
        state::SAMPLED,
    );
}

/// Records the GGX prefiltering of every specular level. Expects `env` sampled; leaves the
/// specular cube SHADER_READ_ONLY_OPTIMAL.
pub fn record_prefilter(ctx: &Context, cmd: vk::CommandBuffer, ibl: &Ibl) {
    let range = gpu::full_range(&ibl.specular);
    gpu::image_barrier(
        ctx,
        cmd,
        ibl.specular.handle,
        range,
        state::UNDEFINED,
        state::COMPUTE_WRITE,
    );
    for level in &ibl.specular_dispatch {
        match level {
            SpecularLevel::Sampled(set, push) => {
                let g = gpu::groups(push.dst_size, 8);
                gpu::dispatch(ctx, cmd, &ibl.prefilter_kernel, *set, push, [g, g, 6]);
            }
            SpecularLevel::BruteForce(c) => {
                let g = gpu::groups(c.push.dst_size, 8);
                gpu::dispatch(ctx, cmd, &ibl.convolve_kernel, c.set, &c.push, [g, g, 6]);
            }
        }
    }
    gpu::image_barrier(
        ctx,
        cmd,
        ibl.specular.handle,
        range,
        state::COMPUTE_WRITE,
        state::SAMPLED,
    );
}

/// One query of the `probe_ibl.comp` harness.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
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
#[derive(Clone, Copy, Debug, Default)]
pub struct ProbeResult {
    /// The irradiance cube at n (E(n)/pi).
    pub irradiance: [f32; 4],
    /// The specular cube at r = n and the probe's roughness.
    pub prefiltered: [f32; 4],
    /// The split-sum (A, B) at (n.v, roughness).
    pub dfg: [f32; 4],
    /// The full IBL shading (ibl_shade) with occlusion 1.
    pub shaded: [f32; 4],
}

/// Evaluates the IBL lookups of the forward pass at arbitrary probes on the GPU (test harness).
pub fn probe(ctx: &Context, ibl: &Ibl, probes: &[Probe]) -> Result<Vec<ProbeResult>> {
    use vk::DescriptorType as D;
    let kernel = gpu::create_kernel(
        ctx,
        shaders::PROBE_IBL_COMP,
        "probe_ibl",
        &[
            D::COMBINED_IMAGE_SAMPLER,
            D::COMBINED_IMAGE_SAMPLER,
            D::COMBINED_IMAGE_SAMPLER,
            D::STORAGE_BUFFER,
            D::STORAGE_BUFFER,
        ],
        8,
    )?;
    let input =
        gpu::create_buffer_with_data(ctx, probes, vk::BufferUsageFlags::STORAGE_BUFFER, "probes")?;
    let output = gpu::create_buffer(
        ctx,
        (probes.len() * std::mem::size_of::<ProbeResult>()) as u64,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        gpu_allocator::MemoryLocation::GpuToCpu,
        "probe results",
    )?;
    let set = gpu::allocate_set(
        ctx,
        kernel.set_layout,
        &[
            Bind::Sampled(ibl.irradiance.view, ibl.sampler),
            Bind::Sampled(ibl.specular.view, ibl.sampler),
            Bind::Sampled(ibl.dfg.view, ibl.sampler),
            Bind::StorageBuffer(input.handle),
            Bind::StorageBuffer(output.handle),
        ],
    )?;
    let push: [u32; 2] = [probes.len() as u32, ibl.specular_max_lod().to_bits()];
    let run = ctx.run_commands(|cmd| {
        gpu::dispatch(
            ctx,
            cmd,
            &kernel,
            set,
            &push,
            [gpu::groups(probes.len() as u32, 64), 1, 1],
        );
        gpu::compute_to_host_barrier(ctx, cmd);
        Ok(())
    });
    let results = run.and_then(|_| gpu::read_buffer::<ProbeResult>(&output, probes.len()));
    gpu::free_set(ctx, set);
    gpu::destroy_buffer(ctx, input);
    gpu::destroy_buffer(ctx, output);
    gpu::destroy_kernel(ctx, kernel);
    results
}
