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
use anyhow::{Context as _, Result};
use ash::vk;

/// How the irradiance cube is computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Diffuse {
    /// Sum over every texel of the `irradiance_source_size` level, exact texel solid angles.
    BruteForce,
    /// The seed's all-faces method: exact clipped form factors of the `patches` x `patches`
    /// texels of each face (allfaces_irradiance.comp).
    AllFaces { patches: u32 },
    /// Ramamoorthi & Hanrahan's SH9, projected from the `irradiance_source_size` level and
    /// evaluated into the irradiance cube (sh_project.comp). `hanning` > 0: Hanning window of that
    /// width against ringing (Sloan 2008, "Stupid Spherical Harmonics Tricks"); 0: none.
    Sh9 { hanning: f32 },
}

/// Hanning window factors for bands 0..2: (1 + cos(pi l / w)) / 2 for l < w, 0 beyond; w <= 0: none.
pub fn hanning_window(width: f32) -> [f32; 3] {
    if width <= 0.0 {
        return [1.0; 3];
    }
    [0, 1, 2].map(|l| {
        if (l as f32) < width {
            0.5 * (1.0 + (std::f32::consts::PI * l as f32 / width).cos())
        } else {
            0.0
        }
    })
}

/// Workgroups of the SH9 projection's first pass.
const SH_GROUPS: u32 = 48;

#[repr(C)]
#[derive(Clone, Copy)]
struct ShPush {
    mode: u32,
    size: u32,
    groups: u32,
    dst_size: u32,
    table_offset: u32,
    _pad: [u32; 3],
    window: [f32; 4],
}

/// The SH9 path's kernel, buffers and set.
struct ShPath {
    kernel: Kernel,
    partials: Buffer,
    /// The 9 premultiplied RGB coefficients (vec4 each): E(n)/pi = sum c_i Y_i(n).
    coefficients: Buffer,
    set: vk::DescriptorSet,
    push: ShPush,
}

/// Resolutions and sample counts of the convolution (the speed/accuracy knobs).
#[derive(Clone, Copy, Debug)]
pub struct IblDesc {
    /// The diffuse method.
    pub diffuse: Diffuse,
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
            diffuse: Diffuse::BruteForce,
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

/// Speed/accuracy presets, chosen from `arlight eval ibl`'s measurements (docs/IBL_EVAL.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// SH9: a 9-coefficient reduction, 2.4 ms on lavapipe, but 12% mean RMS irradiance error over
    /// the nine real maps (39% on sunrise): for environments that change every frame.
    Low,
    /// Brute force over a 32² source level: 0.69% mean RMS (2.4% worst map) at a quarter of
    /// `High`'s cost (326 ms against 1329 ms on lavapipe).
    Medium,
    /// Brute force over a 64² source level: 0.31% mean RMS, 1.0% on the worst map (the default).
    High,
}

impl IblDesc {
    pub fn for_quality(q: Quality) -> IblDesc {
        let d = IblDesc::default();
        match q {
            Quality::Low => IblDesc {
                diffuse: Diffuse::Sh9 { hanning: 0.0 },
                ..d
            },
            Quality::Medium => IblDesc {
                irradiance_source_size: 32,
                ..d
            },
            Quality::High => d,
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
    irradiance_dispatch: IrradianceDispatch,
    allfaces_kernel: Kernel,
    /// Stands in for the probe buffers of allfaces_irradiance.comp when it writes a cube.
    dummy: Buffer,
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

enum IrradianceDispatch {
    BruteForce(Convolution),
    AllFaces(vk::DescriptorSet, AllFacesPush),
    Sh9(Box<ShPath>),
}

#[repr(C)]
#[derive(Clone, Copy)]
pub struct AllFacesPush {
    k: u32,
    dst_size: u32,
    mode: u32,
    count: u32,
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
        let allfaces_kernel = create_allfaces_kernel(ctx)?;
        let dummy = gpu::create_buffer_with_data(
            ctx,
            &[[0f32; 4]],
            vk::BufferUsageFlags::STORAGE_BUFFER,
            "dummy",
        )?;
        let irradiance_dispatch = match desc.diffuse {
            Diffuse::BruteForce => IrradianceDispatch::BruteForce(convolution(
                desc.irradiance_source_size,
                irradiance_view,
                desc.irradiance_size,
                0,
                0.0,
            )?),
            Diffuse::AllFaces { patches } => {
                let level = env.level_of_size(patches).with_context(|| {
                    format!(
                        "all-faces patches {patches}: not a level of the {}² environment cube",
                        env.size
                    )
                })?;
                let set = gpu::allocate_set(
                    ctx,
                    allfaces_kernel.set_layout,
                    &[
                        Bind::Sampled(env.level_views[level as usize], env.sampler),
                        Bind::StorageImage(irradiance_view),
                        Bind::StorageBuffer(dummy.handle),
                        Bind::StorageBuffer(dummy.handle),
                    ],
                )?;
                IrradianceDispatch::AllFaces(
                    set,
                    AllFacesPush {
                        k: patches,
                        dst_size: desc.irradiance_size,
                        mode: 0,
                        count: 0,
                    },
                )
            }
            Diffuse::Sh9 { hanning } => {
                let kernel = gpu::create_kernel(
                    ctx,
                    shaders::SH_PROJECT_COMP,
                    "sh_project",
                    &[
                        D::COMBINED_IMAGE_SAMPLER,
                        D::STORAGE_BUFFER,
                        D::STORAGE_BUFFER,
                        D::STORAGE_BUFFER,
                        D::STORAGE_IMAGE,
                    ],
                    std::mem::size_of::<ShPush>() as u32,
                )?;
                let partials = gpu::create_buffer(
                    ctx,
                    (SH_GROUPS * 9 * 16) as u64,
                    vk::BufferUsageFlags::STORAGE_BUFFER,
                    gpu_allocator::MemoryLocation::GpuOnly,
                    "sh9 partials",
                )?;
                let coefficients = gpu::create_buffer(
                    ctx,
                    9 * 16,
                    vk::BufferUsageFlags::STORAGE_BUFFER,
                    gpu_allocator::MemoryLocation::GpuToCpu,
                    "sh9 coefficients",
                )?;
                let level = irradiance_source_level;
                let set = gpu::allocate_set(
                    ctx,
                    kernel.set_layout,
                    &[
                        Bind::Sampled(env.level_views[level as usize], env.sampler),
                        Bind::StorageBuffer(env.solid_angles.handle),
                        Bind::StorageBuffer(partials.handle),
                        Bind::StorageBuffer(coefficients.handle),
                        Bind::StorageImage(irradiance_view),
                    ],
                )?;
                let w = hanning_window(hanning);
                let push = ShPush {
                    mode: 0,
                    size: env.size >> level,
                    groups: SH_GROUPS,
                    dst_size: desc.irradiance_size,
                    table_offset: env.solid_angle_offsets[level as usize],
                    _pad: [0; 3],
                    window: [w[0], w[1], w[2], 0.0],
                };
                IrradianceDispatch::Sh9(Box::new(ShPath {
                    kernel,
                    partials,
                    coefficients,
                    set,
                    push,
                }))
            }
        };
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
            allfaces_kernel,
            dummy,
            irradiance_view,
            specular_views,
            specular_dispatch,
        })
    }

    /// The SH9 coefficients of the last run (E(n)/pi = sum c_i Y_i(n), windowed), when the diffuse
    /// method is SH9.
    pub fn sh9_coefficients(&self) -> Result<Option<[[f32; 4]; 9]>> {
        match &self.irradiance_dispatch {
            IrradianceDispatch::Sh9(p) => {
                let c = gpu::read_buffer::<[f32; 4]>(&p.coefficients, 9)?;
                Ok(Some(std::array::from_fn(|i| c[i])))
            }
            _ => Ok(None),
        }
    }

    /// The largest LOD of the specular cube: roughness 1 samples it.
    pub fn specular_max_lod(&self) -> f32 {
        (self.desc.specular_levels - 1) as f32
    }

    pub fn destroy(self, ctx: &Context) {
        match self.irradiance_dispatch {
            IrradianceDispatch::BruteForce(c) => gpu::free_set(ctx, c.set),
            IrradianceDispatch::AllFaces(set, _) => gpu::free_set(ctx, set),
            IrradianceDispatch::Sh9(p) => {
                gpu::free_set(ctx, p.set);
                gpu::destroy_kernel(ctx, p.kernel);
                gpu::destroy_buffer(ctx, p.partials);
                gpu::destroy_buffer(ctx, p.coefficients);
            }
        }
        gpu::destroy_kernel(ctx, self.allfaces_kernel);
        gpu::destroy_buffer(ctx, self.dummy);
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
    let g = gpu::groups(ibl.desc.irradiance_size, 8);
    match &ibl.irradiance_dispatch {
        IrradianceDispatch::BruteForce(c) => {
            gpu::dispatch(ctx, cmd, &ibl.convolve_kernel, c.set, &c.push, [g, g, 6])
        }
        IrradianceDispatch::AllFaces(set, push) => {
            gpu::dispatch(ctx, cmd, &ibl.allfaces_kernel, *set, push, [g, g, 6])
        }
        IrradianceDispatch::Sh9(p) => {
            gpu::dispatch(ctx, cmd, &p.kernel, p.set, &p.push, [SH_GROUPS, 1, 1]);
            gpu::compute_barrier(ctx, cmd);
            gpu::dispatch(
                ctx,
                cmd,
                &p.kernel,
                p.set,
                &ShPush { mode: 1, ..p.push },
                [1, 1, 1],
            );
            gpu::compute_barrier(ctx, cmd);
            let texels = 6 * ibl.desc.irradiance_size * ibl.desc.irradiance_size;
            gpu::dispatch(
                ctx,
                cmd,
                &p.kernel,
                p.set,
                &ShPush { mode: 2, ..p.push },
                [gpu::groups(texels, 64), 1, 1],
            );
        }
    }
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
    /// McGuire et al. 2013: the environment's lowest MIP level at n.
    pub mcguire_diffuse: [f32; 4],
    /// McGuire et al. 2013: the environment's box MIP chain at r = n, level from the Blinn-Phong
    /// exponent matching the probe's roughness.
    pub mcguire_glossy: [f32; 4],
}

/// Evaluates the IBL lookups of the forward pass at arbitrary probes on the GPU (test harness).
pub fn probe(
    ctx: &Context,
    env: &Environment,
    ibl: &Ibl,
    probes: &[Probe],
) -> Result<Vec<ProbeResult>> {
    let push: [u32; 4] = [
        probes.len() as u32,
        ibl.specular_max_lod().to_bits(),
        (env.size as f32).to_bits(),
        ((env.levels() - 1) as f32).to_bits(),
    ];
    let samplers = [
        (ibl.irradiance.view, ibl.sampler),
        (ibl.specular.view, ibl.sampler),
        (ibl.dfg.view, ibl.sampler),
        (env.cube.view, env.sampler),
    ];
    gpu::run_queries(
        ctx,
        shaders::PROBE_IBL_COMP,
        "probe_ibl",
        &samplers,
        probes,
        &push,
    )
}

fn create_allfaces_kernel(ctx: &Context) -> Result<Kernel> {
    use vk::DescriptorType as D;
    gpu::create_kernel(
        ctx,
        shaders::ALLFACES_IRRADIANCE_COMP,
        "allfaces_irradiance",
        &[
            D::COMBINED_IMAGE_SAMPLER,
            D::STORAGE_IMAGE,
            D::STORAGE_BUFFER,
            D::STORAGE_BUFFER,
        ],
        std::mem::size_of::<AllFacesPush>() as u32,
    )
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
    let kernel = create_allfaces_kernel(ctx)?;
    let input = gpu::create_buffer_with_data(
        ctx,
        dirs,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        "allfaces dirs",
    )?;
    let output = gpu::create_buffer(
        ctx,
        (dirs.len() * 16) as u64,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        gpu_allocator::MemoryLocation::GpuToCpu,
        "allfaces results",
    )?;
    // Any 2D-array storage view will do for the unused image binding: mode 1 never writes it.
    let set = gpu::allocate_set(
        ctx,
        kernel.set_layout,
        &[
            Bind::Sampled(env.level_views[level as usize], env.sampler),
            Bind::StorageImage(env.level_views[0]),
            Bind::StorageBuffer(input.handle),
            Bind::StorageBuffer(output.handle),
        ],
    )?;
    let mut ts = gpu::Timestamps::new(ctx, 1)?;
    let push = AllFacesPush {
        k: patches,
        dst_size: 0,
        mode: 1,
        count: dirs.len() as u32,
    };
    // Rows of 8 workgroups (64 invocations wide, 8 high): 512 directions per row.
    let gx = 8u32;
    let gy = gpu::groups(dirs.len() as u32, 512);
    let run = ctx.run_commands(|cmd| {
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
            gpu::dispatch(ctx, cmd, &kernel, set, &push, [gx, gy, 1])
        });
        gpu::image_barrier(ctx, cmd, env.cube.handle, range, storage, state::SAMPLED);
        gpu::compute_to_host_barrier(ctx, cmd);
        Ok(())
    });
    let result = run.and_then(|_| {
        let values = gpu::read_buffer::<[f32; 4]>(&output, dirs.len())?;
        let ms = ts.read(ctx)?.first().map(|t| t.1);
        Ok((values, ms))
    });
    ts.destroy(ctx);
    gpu::free_set(ctx, set);
    gpu::destroy_buffer(ctx, input);
    gpu::destroy_buffer(ctx, output);
    gpu::destroy_kernel(ctx, kernel);
    result
}
