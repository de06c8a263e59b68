//! Convolve stage: from the environment cube, the two things shading needs:
//! - diffuse: an irradiance cube. By default from the dominant lights, taken out of the cube and
//!   shaded exactly, plus the residual they leave (`convolve/lights.rs`; the lights stay an output
//!   of the stage, for the shadows); or brute force over all six faces of a reduced MIP level with
//!   exact texel solid angles (`convolve_cube.comp`, mode 0), the seed's all-faces form factors,
//!   or SH9 (`Diffuse`);
//! - glossy: a GGX-prefiltered cube whose level m holds perceptual roughness m / (levels - 1):
//!   filtered importance sampling for the narrow lobes (`prefilter_ggx.comp`), the same brute-force
//!   sum as the diffuse for the wide ones (`convolve_cube.comp`, mode 1, from a source level whose
//!   texels are at most a fifth of the lobe's width), plus the split-sum tables (the DFG table and
//!   the correction's irradiance weight, computed once, in float64, on the CPU: `dfg::upload`).

use crate::context::Context;
use crate::environment::{Environment, CUBE_FORMAT};
use crate::gpu::{self, state, Bind, Buffer, Destroy, Image, ImageDesc, Kernel, Pass};
use crate::{directions, shaders};
use anyhow::{bail, Context as _, Result};
use ash::vk;
use split_sum::SplitSumFit;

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
    /// The dominant lights, shaded exactly, plus the rest: its smooth part (SH bands 0-2, 4)
    /// exactly, what that leaves by a coarse sum (convolve/lights.rs). Writes an irradiance cube
    /// of at least LIGHTS_IRRADIANCE_SIZE² (the compose is cheap per texel, and a 32² cube's
    /// interpolation of a bright light's lobe was most of the error: 0.47% RMS of 0.82% on night).
    Lights(LightSettings),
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

use crate::shaders::config::SH_GROUPS;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ShPush {
    mode: u32,
    size: u32,
    dst_size: u32,
    table_offset: u32,
    window: [f32; 4],
}

/// The SH9 path's kernel, buffers and set.
struct ShPath {
    pass: Pass<ShPush>,
    partials: Buffer,
    /// The 9 premultiplied RGB coefficients (vec4 each): E(n)/pi = sum c_i Y_i(n).
    coefficients: Buffer,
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
    /// How the glossy levels are computed and laid out.
    pub glossy: Glossy,
    /// `Glossy::Prefiltered`: face size of the chain's level 0 (`Glossy::Fitted` has its own,
    /// `glossy::GLOSSY_BASE_SIZE`).
    pub specular_size: u32,
    /// `Glossy::Prefiltered`: levels of the chain (roughness 0 ... 1).
    pub specular_levels: u32,
    /// `Glossy::Prefiltered`: GGX samples per importance-sampled texel.
    pub specular_samples: u32,
    /// Size of the DFG table and its float64 sample count.
    pub dfg_size: u32,
    pub dfg_samples: u32,
    /// Where the split sum reads the prefiltered cube.
    pub split_sum: SplitSum,
}

/// How the glossy levels are made.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Glossy {
    /// The fitted few-tap filter (`convolve/glossy.rs`): GLOSSY_STEPS + 1 levels, alpha 1.38x
    /// apart, every level in one dispatch of GLOSSY_TAPS taps per texel.
    Fitted,
    /// The brute-force chain it replaces, kept as the baseline: `specular_levels` levels at
    /// roughness m / (levels - 1), importance sampled below BRUTE_FORCE_MIN_ROUGHNESS, summed over
    /// a whole source level above.
    Prefiltered,
}

/// The split sum's lookup of the prefiltered cube (`split_sum`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SplitSum {
    /// The direction and roughness fitted per (n·v, roughness) (the shipped table).
    Fitted,
    /// Filament's: mix(r, n, alpha²) at the surface's roughness.
    Uncorrected,
}

impl Default for IblDesc {
    fn default() -> Self {
        IblDesc {
            diffuse: Diffuse::Lights(LightSettings::DEFAULT),
            irradiance_size: 32,
            irradiance_source_size: 64,
            glossy: Glossy::Fitted,
            specular_size: 128,
            specular_levels: 6,
            specular_samples: 128,
            dfg_size: 64,
            dfg_samples: 512,
            split_sum: SplitSum::Fitted,
        }
    }
}

/// Speed/accuracy presets, chosen from `arlight eval ibl`'s measurements (docs/IBL_EVAL.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// SH9: a 9-coefficient reduction, 2.4 ms on lavapipe, but 12% mean RMS irradiance error over
    /// the nine real maps (39% on sunrise).
    Low,
    /// Brute force over a 32² source level: 0.69% mean RMS (2.4% worst map), 326 ms on lavapipe;
    /// slower and less accurate than `High`, kept as the baseline it was.
    Medium,
    /// Dominant lights plus the residual (the default): within 0.5% RMS on every real map at
    /// about 1/40 of the 64² brute force's time (18-19 ms against ~800 ms on lavapipe).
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
                diffuse: Diffuse::BruteForce,
                irradiance_source_size: 32,
                ..d
            },
            Quality::High => d,
        }
    }
}

/// The lighting stage's output: the environment cube and its convolutions, ready for shading.
pub struct Lighting {
    pub env: Environment,
    pub ibl: Ibl,
}

impl Destroy for Lighting {
    unsafe fn destroy(self, ctx: &Context) {
        self.ibl.destroy(ctx);
        self.env.destroy(ctx);
    }
}

pub struct Ibl {
    pub desc: IblDesc,
    pub irradiance: Image,
    pub specular: Image,
    /// The fitted layout's wide levels (glossy.glsl); None for the chain.
    pub specular_wide: Option<Image>,
    /// The split-sum table (`dfg::upload`): (A, B) and the lookup correction (f, s).
    pub dfg: Image,
    /// The split sum's irradiance weight w, on the same (n·v, roughness) texels (`dfg::upload`).
    pub split_weight: Image,
    /// Trilinear, clamp-to-edge; shared by the cubes and the tables.
    pub sampler: vk::Sampler,
    /// The level of the environment that the irradiance sum runs over.
    pub irradiance_source_level: u32,
    /// Texel tables (direction, solid angle) of every source size used, back to back.
    table: Buffer,
    convolve_kernel: Kernel<ConvolvePush>,
    prefilter_kernel: Kernel<PrefilterPush>,
    irradiance_dispatch: IrradianceDispatch,
    allfaces_kernel: Kernel<AllFacesPush>,
    /// Stands in for the probe buffers of allfaces_irradiance.comp when it writes a cube.
    dummy: Buffer,
    /// A light count of 0: the lights output of a diffuse method that extracts none.
    no_lights: Buffer,
    irradiance_view: vk::ImageView,
    specular_views: Vec<vk::ImageView>,
    /// How the specular levels are computed.
    specular_dispatch: SpecularDispatch,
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
    Lights(Box<LightsPath>),
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct AllFacesPush {
    k: u32,
    dst_size: u32,
    mode: u32,
    count: u32,
}

/// The smallest irradiance cube of `Diffuse::Lights`.
pub const LIGHTS_IRRADIANCE_SIZE: u32 = 64;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ConvolvePush {
    src_size: u32,
    dst_size: u32,
    table_offset: u32,
    mode: u32,
    alpha: f32,
    /// The dispatch's first face (its z is the face from it).
    face_base: u32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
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
                let d = directions::cube_texel_dir(face, n, i, j);
                let omega = directions::cube_texel_solid_angle(n, i, j);
                table.push([d.x as f32, d.y as f32, d.z as f32, omega as f32]);
            }
        }
    }
    table
}

impl Ibl {
    pub fn new(ctx: &Context, env: &Environment, desc: IblDesc) -> Result<Ibl> {
        // What the user can get wrong is checked before anything is created.
        let allfaces_level = match desc.diffuse {
            Diffuse::AllFaces { patches } => {
                Some(env.level_of_size(patches).with_context(|| {
                    format!(
                        "all-faces patches {patches}: not a level of the {}² environment cube",
                        env.size
                    )
                })?)
            }
            _ => None,
        };
        let mut desc = desc;
        if let Diffuse::Lights(_) = desc.diffuse {
            desc.irradiance_size = desc.irradiance_size.max(LIGHTS_IRRADIANCE_SIZE);
        }
        desc.irradiance_source_size = desc.irradiance_source_size.min(env.size);
        match desc.glossy {
            Glossy::Fitted => {
                desc.specular_size = GLOSSY_BASE_SIZE;
                desc.specular_levels = shaders::config::GLOSSY_NARROW_LEVELS;
            }
            Glossy::Prefiltered => {
                desc.specular_size = desc.specular_size.min(env.size);
                let most = desc.specular_size.trailing_zeros() + 1;
                desc.specular_levels = desc.specular_levels.clamp(1, most);
            }
        }
        let irradiance_source_level = env.level_of_size(desc.irradiance_source_size).unwrap_or(0);
        // TRANSFER_DST: cleared at creation (below).
        let usage = vk::ImageUsageFlags::STORAGE
            | vk::ImageUsageFlags::SAMPLED
            | vk::ImageUsageFlags::TRANSFER_SRC
            | vk::ImageUsageFlags::TRANSFER_DST;
        let cube = |name, size, levels| {
            let desc = ImageDesc::new_cube(name, CUBE_FORMAT, size, levels, usage);
            Ok::<_, anyhow::Error>(gpu::guard(ctx, gpu::create_image(ctx, &desc)?))
        };
        let irradiance = cube("irradiance cube", desc.irradiance_size, 1)?;
        // Two cubes for either layout (the chain fills the first only): shading reads a cube array.
        let specular = ImageDesc::new_cube_array(
            "specular cubes",
            CUBE_FORMAT,
            desc.specular_size,
            desc.specular_levels,
            2,
            usage,
        );
        let specular = gpu::guard(ctx, gpu::create_image(ctx, &specular)?);
        // The fitted layout's wide levels, one GLOSSY_WIDE_SIZE² cube each.
        let specular_wide = match desc.glossy {
            Glossy::Fitted => {
                let wide = ImageDesc::new_cube_array(
                    "specular wide cubes",
                    CUBE_FORMAT,
                    shaders::config::GLOSSY_WIDE_SIZE,
                    1,
                    glossy::GLOSSY_INDICES - shaders::config::GLOSSY_NARROW,
                    usage,
                );
                Some(gpu::create_image(ctx, &wide)?)
            }
            Glossy::Prefiltered => None,
        };
        let specular_wide = gpu::guard(ctx, specular_wide);
        let sampler = gpu::create_sampler(ctx, vk::SamplerAddressMode::CLAMP_TO_EDGE, 16.0, "ibl")?;
        let sampler = gpu::guard(ctx, sampler);
        let uncorrected;
        let fit = match desc.split_sum {
            SplitSum::Fitted => SplitSumFit::shipped(),
            SplitSum::Uncorrected => {
                uncorrected = SplitSumFit::uncorrected(8);
                &uncorrected
            }
        };
        let (dfg, split_weight) = dfg::upload(ctx, desc.dfg_size, desc.dfg_samples, fit)?;
        let (dfg, split_weight) = (gpu::guard(ctx, dfg), gpu::guard(ctx, split_weight));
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
        // The lights' residual sum and the fitted glossy levels' both run over the residual.
        if matches!(desc.diffuse, Diffuse::Lights(_)) || desc.glossy == Glossy::Fitted {
            sources.push(lights::light_sizes(env.size).1);
        }
        let chain = desc.glossy == Glossy::Prefiltered;
        for level in 1..levels {
            let r = roughness_of(level);
            if chain && r >= BRUTE_FORCE_MIN_ROUGHNESS {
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
        let table = gpu::guard(ctx, table);
        let convolve_kernel = gpu::guard(ctx, Kernel::new(ctx, &shaders::CONVOLVE_CUBE_COMP)?);
        let prefilter_kernel = gpu::guard(ctx, Kernel::new(ctx, &shaders::PREFILTER_GGX_COMP)?);
        let convolution = |src_size: u32,
                           dst_view: vk::ImageView,
                           dst_size: u32,
                           mode: u32,
                           alpha: f32|
         -> Result<gpu::Guard<Convolution>> {
            let src_level = env.level_of_size(src_size).unwrap_or(0);
            let set = convolve_kernel.set(
                ctx,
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
                face_base: 0,
            };
            Ok(gpu::guard(ctx, Convolution { set, push }))
        };
        let irradiance_view = gpu::guard(ctx, gpu::cube_level_view(ctx, &irradiance, 0)?);
        let allfaces_kernel = Kernel::new(ctx, &shaders::ALLFACES_IRRADIANCE_COMP)?;
        let allfaces_kernel = gpu::guard(ctx, allfaces_kernel);
        let dummy = gpu::create_buffer_with_data(
            ctx,
            &[[0f32; 4]],
            vk::BufferUsageFlags::STORAGE_BUFFER,
            "dummy",
        )?;
        let dummy = gpu::guard(ctx, dummy);
        let no_lights = gpu::create_buffer_with_data(
            ctx,
            &[0u32; (LIGHTS_BUFFER_BYTES / 4) as usize],
            vk::BufferUsageFlags::STORAGE_BUFFER,
            "no dominant lights",
        )?;
        let no_lights = gpu::guard(ctx, no_lights);
        let irradiance_dispatch = match desc.diffuse {
            Diffuse::BruteForce => IrradianceDispatch::BruteForce(
                convolution(
                    desc.irradiance_source_size,
                    *irradiance_view,
                    desc.irradiance_size,
                    0,
                    0.0,
                )?
                .keep(),
            ),
            Diffuse::AllFaces { patches } => {
                let level = allfaces_level.unwrap_or(0);
                let set = allfaces_kernel.set(
                    ctx,
                    &[
                        Bind::Sampled(env.level_views[level as usize], env.sampler),
                        Bind::StorageImage(*irradiance_view),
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
                let partials =
                    gpu::create_storage_buffer(ctx, (SH_GROUPS * 9 * 16) as u64, "sh9 partials")?;
                let partials = gpu::guard(ctx, partials);
                let coefficients = gpu::create_buffer(
                    ctx,
                    9 * 16,
                    vk::BufferUsageFlags::STORAGE_BUFFER,
                    gpu_allocator::MemoryLocation::GpuToCpu,
                    "sh9 coefficients",
                )?;
                let coefficients = gpu::guard(ctx, coefficients);
                let level = irradiance_source_level;
                let binds = [
                    Bind::Sampled(env.level_views[level as usize], env.sampler),
                    Bind::StorageBuffer(env.solid_angles.handle),
                    Bind::StorageBuffer(partials.handle),
                    Bind::StorageBuffer(coefficients.handle),
                    Bind::StorageImage(*irradiance_view),
                ];
                let pass = Pass::new(ctx, &shaders::SH_PROJECT_COMP, &[binds])?;
                let w = hanning_window(hanning);
                let push = ShPush {
                    mode: 0,
                    size: env.size >> level,
                    dst_size: desc.irradiance_size,
                    table_offset: env.solid_angle_offsets[level as usize],
                    window: [w[0], w[1], w[2], 0.0],
                };
                IrradianceDispatch::Sh9(Box::new(ShPath {
                    pass,
                    partials: partials.keep(),
                    coefficients: coefficients.keep(),
                    push,
                }))
            }
            Diffuse::Lights(settings) => {
                let residual = lights::light_sizes(env.size).1;
                IrradianceDispatch::Lights(Box::new(LightsPath::new(
                    ctx,
                    env,
                    settings,
                    &convolve_kernel,
                    &table,
                    offsets[&residual],
                    *sampler,
                    (*irradiance_view, desc.irradiance_size),
                )?))
            }
        };
        let irradiance_dispatch = gpu::guard(ctx, irradiance_dispatch);
        let mut specular_views = gpu::guard(ctx, Vec::new());
        for l in 0..levels {
            specular_views.push(gpu::cube_level_view(ctx, &specular, l)?);
        }
        let mut chain_levels = gpu::guard(ctx, Vec::new());
        for level in (0..levels).filter(|_| chain) {
            let size = desc.specular_size >> level;
            let r = roughness_of(level);
            if level > 0 && r >= BRUTE_FORCE_MIN_ROUGHNESS {
                let src = ggx_source_size(r * r, desc.irradiance_source_size, env.size);
                let c = convolution(src, specular_views[level as usize], size, 1, r * r)?;
                chain_levels.push(SpecularLevel::BruteForce(c.keep()));
            } else {
                let set = prefilter_kernel.set(
                    ctx,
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
                chain_levels.push(SpecularLevel::Sampled(set, push));
            }
        }
        let specular_dispatch = gpu::guard(
            ctx,
            match desc.glossy {
                Glossy::Prefiltered => SpecularDispatch::Chain(chain_levels.keep()),
                Glossy::Fitted => {
                    let glossy_table = GlossyTable::shipped();
                    let size = desc.specular_size;
                    let split = lights::light_split(&irradiance_dispatch);
                    // The narrow levels' views, then the wide cubes' (freed with the others).
                    if let Some(wide) = &*specular_wide {
                        specular_views.push(gpu::cube_level_view(ctx, wide, 0)?);
                    }
                    let views = &specular_views[..];
                    let coarse_size = lights::light_sizes(env.size).1;
                    let coarse = glossy::CoarseTable {
                        table: &table,
                        offset: offsets[&coarse_size],
                        size: coarse_size,
                    };
                    let path = FittedPath::new(
                        ctx,
                        env,
                        views,
                        size,
                        glossy_table,
                        split,
                        &no_lights,
                        coarse,
                    )?;
                    SpecularDispatch::Fitted(Box::new(path), glossy_table.lookup())
                }
            },
        );
        // Every output black and sampled from the start, so that a time-sliced update
        // (`schedule`) may keep the texels a slice does not write, from its first slice on.
        ctx.run_commands(|cmd| {
            for image in [&*irradiance, &*specular]
                .into_iter()
                .chain(&*specular_wide)
            {
                gpu::record_clear(ctx, cmd, image, state::SAMPLED);
            }
            if let SpecularDispatch::Fitted(path, _) = &*specular_dispatch {
                path.record_clear(ctx, cmd);
            }
            Ok(())
        })?;
        Ok(Ibl {
            desc,
            irradiance_source_level,
            specular_dispatch: specular_dispatch.keep(),
            specular_views: specular_views.keep(),
            irradiance_dispatch: irradiance_dispatch.keep(),
            dummy: dummy.keep(),
            no_lights: no_lights.keep(),
            allfaces_kernel: allfaces_kernel.keep(),
            irradiance_view: irradiance_view.keep(),
            prefilter_kernel: prefilter_kernel.keep(),
            convolve_kernel: convolve_kernel.keep(),
            table: table.keep(),
            dfg: dfg.keep(),
            split_weight: split_weight.keep(),
            sampler: sampler.keep(),
            specular: specular.keep(),
            specular_wide: specular_wide.keep(),
            irradiance: irradiance.keep(),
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
}

impl Destroy for Convolution {
    unsafe fn destroy(self, ctx: &Context) {
        self.set.destroy(ctx);
    }
}

impl Destroy for IrradianceDispatch {
    unsafe fn destroy(self, ctx: &Context) {
        match self {
            IrradianceDispatch::BruteForce(c) => c.destroy(ctx),
            IrradianceDispatch::AllFaces(set, _) => set.destroy(ctx),
            IrradianceDispatch::Sh9(p) => {
                p.pass.destroy(ctx);
                p.partials.destroy(ctx);
                p.coefficients.destroy(ctx);
            }
            IrradianceDispatch::Lights(p) => p.destroy(ctx),
        }
    }
}

impl Destroy for Ibl {
    unsafe fn destroy(self, ctx: &Context) {
        self.specular_dispatch.destroy(ctx);
        self.specular_views.destroy(ctx);
        self.irradiance_dispatch.destroy(ctx);
        self.dummy.destroy(ctx);
        self.no_lights.destroy(ctx);
        self.allfaces_kernel.destroy(ctx);
        self.irradiance_view.destroy(ctx);
        self.prefilter_kernel.destroy(ctx);
        self.convolve_kernel.destroy(ctx);
        self.table.destroy(ctx);
        self.split_weight.destroy(ctx);
        self.dfg.destroy(ctx);
        self.sampler.destroy(ctx);
        self.specular_wide.destroy(ctx);
        self.specular.destroy(ctx);
        self.irradiance.destroy(ctx);
    }
}

/// Records the irradiance convolution. Expects `env` sampled (after `record_mip_chain`); leaves the
/// irradiance cube SHADER_READ_ONLY_OPTIMAL.
pub fn record_irradiance(ctx: &Context, cmd: vk::CommandBuffer, ibl: &Ibl) {
    record_irradiance_part(ctx, cmd, ibl, IrradiancePart::Whole)
}

/// A share of the irradiance update, for a time-sliced one (`schedule`): the dominant lights'
/// path is cut in two, `First` the lights and the first half of their residual's sum, `Second`
/// its other half and the compose (which writes the irradiance); every other method runs whole
/// in `First` and has nothing in `Second`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IrradiancePart {
    Whole,
    First,
    Second,
}

impl Ibl {
    /// Whether `IrradiancePart::Second` has work: the dominant lights' path.
    pub fn irradiance_splits(&self) -> bool {
        matches!(self.irradiance_dispatch, IrradianceDispatch::Lights(_))
    }
}

/// Records `part` of the irradiance update (`record_irradiance`: the whole of it).
pub fn record_irradiance_part(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    ibl: &Ibl,
    part: IrradiancePart,
) {
    if let IrradianceDispatch::Lights(p) = &ibl.irradiance_dispatch {
        if part == IrradiancePart::First {
            // The irradiance is not written until the second part: left as it is, sampled.
            return p.record(ctx, cmd, &ibl.convolve_kernel, part);
        }
    } else if part == IrradiancePart::Second {
        return;
    }
    let range = gpu::full_range(&ibl.irradiance);
    gpu::image_barrier(
        ctx,
        cmd,
        ibl.irradiance.handle,
        range,
        state::REWRITE,
        state::COMPUTE_WRITE,
    );
    let n = ibl.desc.irradiance_size;
    match &ibl.irradiance_dispatch {
        IrradianceDispatch::BruteForce(c) => {
            ibl.convolve_kernel
                .dispatch(ctx, cmd, c.set, &c.push, [n, n, 6])
        }
        IrradianceDispatch::AllFaces(set, push) => {
            ibl.allfaces_kernel
                .dispatch(ctx, cmd, *set, push, [n, n, 6])
        }
        IrradianceDispatch::Sh9(p) => {
            // Mode 0: SH_GROUPS workgroups of partial sums; 1: one workgroup adds them; 2: one
            // invocation per irradiance texel.
            let group = p.pass.kernel.shader.local_size[0];
            p.pass
                .dispatch(ctx, cmd, 0, &p.push, [SH_GROUPS * group, 1, 1]);
            gpu::compute_barrier(ctx, cmd);
            let sum = ShPush { mode: 1, ..p.push };
            p.pass.dispatch(ctx, cmd, 0, &sum, [group, 1, 1]);
            gpu::compute_barrier(ctx, cmd);
            let evaluate = ShPush { mode: 2, ..p.push };
            p.pass.dispatch(ctx, cmd, 0, &evaluate, [6 * n * n, 1, 1]);
        }
        IrradianceDispatch::Lights(p) => p.record(ctx, cmd, &ibl.convolve_kernel, part),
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

pub mod dfg;
pub mod glossy;
mod lights;
pub mod schedule;
mod specular;
pub use glossy::SpecularLookup;
use glossy::{FittedPath, GlossyTable, GLOSSY_BASE_SIZE};
pub use schedule::{record_lighting_update, LightingSchedule};
use specular::{ggx_source_size, SpecularDispatch, SpecularLevel};
pub use specular::{record_prefilter, BRUTE_FORCE_MIN_ROUGHNESS};
// The float64 twins of this stage (lab): the truths its GPU passes are tested against.
#[cfg(feature = "lab")]
pub mod dominant_lights;
#[cfg(feature = "lab")]
pub mod reference;
#[cfg(feature = "lab")]
pub mod sh;
pub mod split_sum;
use lights::LightsPath;
pub use lights::{light_sizes, GpuLight, LightSettings, LIGHTS_BUFFER_BYTES};
// The GPU harness of the lab: the forward pass's IBL lookup and the all-faces sum at given
// directions, for the tests and `arlight eval` (not linked by the Android app).
#[cfg(feature = "lab")]
mod probe;
#[cfg(feature = "lab")]
pub use probe::{allfaces_at, probe, Probe, ProbeResult};
