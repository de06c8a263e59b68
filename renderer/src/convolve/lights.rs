//! Diffuse by dominant lights (`Diffuse::Lights`), three passes per update:
//! 1. `dominant_lights.comp` takes at most MAX_LIGHTS lights (flux, direction, solid angle) out of
//!    the environment cube's extraction level (at most LIGHT_SOURCE_SIZE²) and leaves the rest,
//!    the residual, at LIGHT_RESIDUAL_SIZE², with its projection on SH bands 0-2 and 4 (the
//!    smooth part);
//! 2. `convolve_cube.comp` sums the irradiance of the residual less its smooth part at that coarse
//!    size (all six faces, exact texel solid angles, as the brute force);
//! 3. `lights_compose.comp` writes the irradiance cube: the smooth part evaluated per texel, the
//!    rest filtered from the coarse sum, plus each light's exact clamped-cosine cap integral.
//!
//! Why the split: the coarse sum read through a 16² cube's bilinear filter alone was 0.4-0.7% RMS
//! off the same residual summed exactly at each normal; evaluating the smooth part per texel and
//! interpolating only the small rest halved that. (The exact 16² sum itself stays 0.25-0.5% off
//! the truth, split or not: that is the residual's resolution, 0.04% at 32² in float64.)
//!
//! The lights stay in a buffer, an output of the lighting stage (`Ibl::lights`). The float64 twin
//! of pass 1 is `crate::convolve::dominant_lights::extract_blocks`.

use super::*;
use crate::shaders::config::{
    LIGHT_RESIDUAL_SIZE, LIGHT_SH, LIGHT_SOURCE_SIZE, MAX_LIGHTS, MAX_LIGHT_PIECES,
};

/// How the lights are picked (the float64 twin takes the same numbers).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSettings {
    /// A texel is bright above this multiple of the map's mean luminance.
    pub threshold: f32,
    /// Blocks whose excess points within this angle of a light's brightest texel join it.
    pub cluster_radius_deg: f32,
    /// A light carries at least this share of the map's luminous flux.
    pub min_share: f32,
    /// At most this many lights (at most MAX_LIGHTS).
    pub max_lights: u32,
}

impl LightSettings {
    pub const DEFAULT: LightSettings = LightSettings {
        threshold: 8.0,
        cluster_radius_deg: 8.0,
        min_share: 0.005,
        max_lights: MAX_LIGHTS,
    };
}

impl Default for LightSettings {
    fn default() -> Self {
        LightSettings::DEFAULT
    }
}

/// One light as the lights buffer holds it (lights.glsl's `Light`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuLight {
    /// Unit direction to the cap's centre (xyz) and its solid angle (w).
    pub dir_solid_angle: [f32; 4],
    /// Its flux, the integral of L over it (rgb); w: a light's number of pieces in the buffer
    /// (0: none listed), 0 for a piece.
    pub flux: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ExtractPush {
    mode: u32,
    src_size: u32,
    block: u32,
    table_offset: u32,
    threshold: f32,
    cos_radius: f32,
    min_share: f32,
    max_lights: u32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ComposePush {
    dst_size: u32,
}

/// The lights buffer (lights.glsl's LIGHTS_BLOCK) in vec4s: a uvec4 of counts (x: lights,
/// z: pieces), MAX_LIGHTS lights, the residual's LIGHT_SH SH irradiance coefficients (bands 0-2
/// and 4, a vec4 each) and MAX_LIGHT_PIECES pieces (the lights' blocks, each a light of its own
/// for the glossy levels). A light is two vec4s.
const LIGHTS_AT: usize = 1;
const PIECES_AT: usize = LIGHTS_AT + 2 * MAX_LIGHTS as usize + LIGHT_SH as usize;
const LIGHTS_BLOCK_VEC4S: usize = PIECES_AT + 2 * MAX_LIGHT_PIECES as usize;
/// Bytes of the lights buffer.
pub const LIGHTS_BUFFER_BYTES: u64 = 16 * LIGHTS_BLOCK_VEC4S as u64;
const _: () = assert!(
    std::mem::size_of::<GpuLight>() == 32,
    "GpuLight is lights.glsl's two vec4s"
);

/// The face sizes of the extraction level and of the residual for a `env_size`² cube.
pub fn light_sizes(env_size: u32) -> (u32, u32) {
    let source = env_size.min(LIGHT_SOURCE_SIZE);
    (source, source.min(LIGHT_RESIDUAL_SIZE))
}

pub(super) struct LightsPath {
    extract: Pass<ExtractPush>,
    compose: Pass<ComposePush>,
    pub(super) blocks: Buffer,
    /// The extraction level's 2D-array view and face size.
    pub(super) source: (vk::ImageView, u32),
    /// LIGHTS_BLOCK: a uvec4 (count), MAX_LIGHTS `GpuLight`s, the residual's SH coefficients.
    pub(super) lights: Buffer,
    /// The residual as an environment of its own, with its MIP chain: what the shadows' caps
    /// see once the lights are taken out.
    pub(super) residual: Environment,
    /// The residual less its smooth part, and that rest's coarse irradiance.
    residual_high: Image,
    residual_high_view: vk::ImageView,
    residual_irradiance: Image,
    residual_irradiance_view: vk::ImageView,
    residual_sum: Convolution,
    push: ExtractPush,
    residual_size: u32,
    dst_size: u32,
}

impl LightsPath {
    /// `table_offset`: where the residual size's texel table starts in `table`; `dst` the
    /// irradiance cube's level view.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        ctx: &Context,
        env: &Environment,
        settings: LightSettings,
        convolve: &Kernel<ConvolvePush>,
        table: &Buffer,
        table_offset: u32,
        sampler: vk::Sampler,
        dst: (vk::ImageView, u32),
    ) -> Result<LightsPath> {
        let (source, residual_size) = light_sizes(env.size);
        let source_level = env.level_of_size(source).unwrap_or(0);
        let top = env.levels() - 1;
        let blocks = gpu::create_storage_buffer(
            ctx,
            6 * (residual_size * residual_size) as u64 * 80,
            "light blocks",
        )?;
        let blocks = gpu::guard(ctx, blocks);
        let lights = gpu::create_buffer(
            ctx,
            LIGHTS_BUFFER_BYTES,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            gpu_allocator::MemoryLocation::GpuToCpu,
            "dominant lights",
        )?;
        let lights = gpu::guard(ctx, lights);
        let usage = vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::SAMPLED;
        let cube = |name, format| {
            let desc = ImageDesc::new_cube(name, format, residual_size, 1, usage);
            Ok::<_, anyhow::Error>(gpu::guard(ctx, gpu::create_image(ctx, &desc)?))
        };
        let residual = gpu::guard(ctx, Environment::new(ctx, residual_size)?);
        let residual_view = residual.level_views[0];
        let residual_high = cube("light residual less its SH part", CUBE_FORMAT)?;
        let residual_irradiance = cube("light residual irradiance less its SH part", CUBE_FORMAT)?;
        let residual_high_view = gpu::guard(ctx, gpu::cube_level_view(ctx, &residual_high, 0)?);
        let residual_irradiance_view =
            gpu::guard(ctx, gpu::cube_level_view(ctx, &residual_irradiance, 0)?);
        let extract_binds = [
            Bind::Sampled(env.level_views[source_level as usize], env.sampler),
            Bind::Sampled(env.level_views[top as usize], env.sampler),
            Bind::StorageBuffer(env.solid_angles.handle),
            Bind::StorageBuffer(blocks.handle),
            Bind::StorageBuffer(lights.handle),
            Bind::StorageImage(residual_view),
            Bind::StorageImage(*residual_high_view),
        ];
        let extract = Pass::new(ctx, &shaders::DOMINANT_LIGHTS_COMP, &[extract_binds])?;
        let extract = gpu::guard(ctx, extract);
        let residual_set = convolve.set(
            ctx,
            &[
                Bind::Sampled(*residual_high_view, sampler),
                Bind::StorageBuffer(table.handle),
                Bind::StorageImage(*residual_irradiance_view),
            ],
        )?;
        let residual_sum = gpu::guard(
            ctx,
            Convolution {
                set: residual_set,
                push: ConvolvePush {
                    src_size: residual_size,
                    dst_size: residual_size,
                    table_offset,
                    mode: 0,
                    alpha: 0.0,
                    face_base: 0,
                },
            },
        );
        let compose_binds = [
            Bind::Sampled(residual_irradiance.view, sampler),
            Bind::StorageBuffer(lights.handle),
            Bind::StorageImage(dst.0),
        ];
        let compose = Pass::new(ctx, &shaders::LIGHTS_COMPOSE_COMP, &[compose_binds])?;
        let push = ExtractPush {
            mode: 0,
            src_size: source,
            block: source / residual_size,
            table_offset: env.solid_angle_offsets[source_level as usize],
            threshold: settings.threshold,
            cos_radius: settings.cluster_radius_deg.to_radians().cos(),
            min_share: settings.min_share,
            max_lights: settings.max_lights.min(MAX_LIGHTS),
        };
        Ok(LightsPath {
            source: (env.level_views[source_level as usize], source),
            residual_sum: residual_sum.keep(),
            residual_irradiance_view: residual_irradiance_view.keep(),
            residual_high_view: residual_high_view.keep(),
            residual_high: residual_high.keep(),
            residual_irradiance: residual_irradiance.keep(),
            residual: residual.keep(),
            lights: lights.keep(),
            blocks: blocks.keep(),
            compose,
            extract: extract.keep(),
            push,
            residual_size,
            dst_size: dst.1,
        })
    }

    /// Records the three passes, or `part` of them: the first part extracts the lights and sums
    /// the residual's first three faces, the second sums the other three and composes. `dst` (the
    /// irradiance cube, written by the compose) is in COMPUTE_WRITE and stays there; the first
    /// part leaves it alone, sampled.
    pub(super) fn record(
        &self,
        ctx: &Context,
        cmd: vk::CommandBuffer,
        convolve: &Kernel<ConvolvePush>,
        part: IrradiancePart,
    ) {
        let r = self.residual_size;
        let faces = match part {
            IrradiancePart::Whole => 0..6,
            IrradiancePart::First => 0..3,
            IrradiancePart::Second => 3..6,
        };
        if part != IrradiancePart::Second {
            self.record_extract(ctx, cmd);
        }
        // The residual's sum over `faces`; the second part's writes the others' beside the
        // first's (disjoint layers of a cube in GENERAL since the first part's barrier).
        let sum = &self.residual_sum;
        let push = ConvolvePush {
            face_base: faces.start,
            ..sum.push
        };
        convolve.dispatch(ctx, cmd, sum.set, &push, [r, r, faces.len() as u32]);
        if part == IrradiancePart::First {
            return;
        }
        // The barrier's first scope holds the first part's dispatch too, a frame earlier on the
        // same queue (Vulkan spec, "Execution and Memory Dependencies": submission order).
        let image = &self.residual_irradiance;
        let range = gpu::full_range(image);
        let (from, to) = (state::COMPUTE_WRITE, state::SAMPLED);
        gpu::image_barrier(ctx, cmd, image.handle, range, from, to);
        let n = self.dst_size;
        let push = ComposePush { dst_size: n };
        self.compose.dispatch(ctx, cmd, 0, &push, [n, n, 6]);
    }

    /// The lights, the residual with its MIP chain and its part above SH (what the sum reads).
    fn record_extract(&self, ctx: &Context, cmd: vk::CommandBuffer) {
        let r = self.residual_size;
        let barrier = |image: &Image, from, to| {
            gpu::image_barrier(ctx, cmd, image.handle, gpu::full_range(image), from, to)
        };
        for image in [
            &self.residual.cube,
            &self.residual_high,
            &self.residual_irradiance,
        ] {
            barrier(image, state::REWRITE, state::COMPUTE_WRITE);
        }
        self.extract
            .dispatch(ctx, cmd, 0, &self.push, [6 * r * r, 1, 1]);
        // The blocks, then the lights and the residual, are read by the next passes.
        gpu::compute_barrier(ctx, cmd);
        let cluster = ExtractPush {
            mode: 1,
            ..self.push
        };
        self.extract.dispatch(ctx, cmd, 0, &cluster, [64, 1, 1]);
        gpu::compute_barrier(ctx, cmd);
        // `Ibl::read_lights` reads the lights on the host after the fence: a fence signal's memory
        // dependency has an empty second access scope (Vulkan spec, "Fence Signaling"), so host
        // reads need this barrier to VK_PIPELINE_STAGE_HOST_BIT / VK_ACCESS_HOST_READ_BIT.
        gpu::compute_to_host_barrier(ctx, cmd);
        barrier(&self.residual_high, state::COMPUTE_WRITE, state::SAMPLED);
        crate::environment::record_mip_chain(ctx, cmd, &self.residual);
    }
}

/// What the glossy taps need to take the lights out of the environment.
pub(super) fn light_split(d: &IrradianceDispatch) -> Option<super::glossy::LightSplit<'_>> {
    let IrradianceDispatch::Lights(p) = d else {
        return None;
    };
    Some(super::glossy::LightSplit {
        source: p.source.0,
        size: p.source.1,
        block: p.push.block,
        blocks: &p.blocks,
        lights: &p.lights,
        coarse: p.residual.level_views[0],
    })
}

/// The lights output of the lighting stage.
impl Ibl {
    /// The dominant lights' buffer (lights.glsl's LIGHTS_BLOCK: the counts, the lights, the
    /// residual's SH coefficients, the lights' pieces); a count of 0 when the diffuse method
    /// extracts none.
    pub fn lights(&self) -> &Buffer {
        match &self.irradiance_dispatch {
            IrradianceDispatch::Lights(p) => &p.lights,
            _ => &self.no_lights,
        }
    }

    /// The residual the dominant lights leave, a LIGHT_RESIDUAL_SIZE² environment with its MIP
    /// chain (SAMPLED after an update), when the diffuse method extracts them.
    pub fn light_residual(&self) -> Option<&Environment> {
        match &self.irradiance_dispatch {
            IrradianceDispatch::Lights(p) => Some(&p.residual),
            _ => None,
        }
    }

    /// The lights of the last update, read on the host (after a submission that has finished).
    pub fn read_lights(&self) -> Result<Option<Vec<GpuLight>>> {
        let IrradianceDispatch::Lights(p) = &self.irradiance_dispatch else {
            return Ok(None);
        };
        let words = gpu::read_buffer::<[u32; 4]>(&p.lights, PIECES_AT)?;
        let count = (words[0][0] as usize).min(MAX_LIGHTS as usize);
        let lights: &[GpuLight] = bytemuck::cast_slice(&words[LIGHTS_AT..LIGHTS_AT + 2 * count]);
        Ok(Some(lights.to_vec()))
    }

    /// The lights' pieces of the last update (lights.glsl: each block a light took, as a cap),
    /// read on the host like `read_lights`.
    pub fn read_light_pieces(&self) -> Result<Option<Vec<GpuLight>>> {
        let IrradianceDispatch::Lights(p) = &self.irradiance_dispatch else {
            return Ok(None);
        };
        let words = gpu::read_buffer::<[u32; 4]>(&p.lights, LIGHTS_BLOCK_VEC4S)?;
        let count = (words[0][2] as usize).min(MAX_LIGHT_PIECES as usize);
        let pieces: &[GpuLight] = bytemuck::cast_slice(&words[PIECES_AT..PIECES_AT + 2 * count]);
        Ok(Some(pieces.to_vec()))
    }
}

impl Destroy for LightsPath {
    unsafe fn destroy(self, ctx: &Context) {
        self.residual_sum.destroy(ctx);
        self.residual_irradiance_view.destroy(ctx);
        self.residual_high_view.destroy(ctx);
        self.residual_high.destroy(ctx);
        self.residual_irradiance.destroy(ctx);
        self.residual.destroy(ctx);
        self.lights.destroy(ctx);
        self.blocks.destroy(ctx);
        self.compose.destroy(ctx);
        self.extract.destroy(ctx);
    }
}
