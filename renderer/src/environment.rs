//! Environment stage: an equirectangular HDR map becomes an RGBA16F cube map (compute), then its MIP
//! chain (compute, solid-angle-weighted 2x2 reduction). Every later stage reads this cube: the
//! convolutions, the background and (later) the shadows.

use crate::context::Context;
use crate::envmap::Equirect;
use crate::gpu::{self, state, Bind, Buffer, Destroy, Image, ImageDesc, Kernel};
use crate::shaders::{self, config};
use crate::{directions, envmap};
use anyhow::{bail, Result};
use ash::vk;

pub const CUBE_FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;

/// The environment cube map and what writes it.
pub struct Environment {
    pub cube: Image,
    /// Face size of level 0 in texels.
    pub size: u32,
    /// 2D-array views of each level, for compute shaders (storage and texelFetch).
    pub level_views: Vec<vk::ImageView>,
    /// Trilinear, clamp-to-edge (cube sampling is seamless across faces in Vulkan).
    pub sampler: vk::Sampler,
    to_cube: Kernel<ToCubePush>,
    downsample: Kernel<DownsamplePush>,
    downsample_sets: Vec<vk::DescriptorSet>,
    /// Exact solid angle of every texel of a face, levels 0..levels-1 back to back (float64,
    /// rounded once): the weights of `cube_downsample.comp`.
    pub solid_angles: Buffer,
    /// Where each level starts in `solid_angles`.
    pub solid_angle_offsets: Vec<u32>,
}

/// An equirect map in a GPU storage buffer, ready to be resampled.
pub struct EquirectGpu {
    pub buffer: Buffer,
    pub width: u32,
    pub height: u32,
    /// `EQUIRECT_RGBE` (one word per texel) or `EQUIRECT_RGB32F` (three floats).
    pub encoding: u32,
    set: vk::DescriptorSet,
}

/// Face size for a map `width` texels wide: about one cube texel per equirect texel at the
/// equator (width / 4), rounded down to a power of two so the MIP chain halves exactly down to 1x1.
pub fn face_size_for(width: usize) -> u32 {
    let quarter = (width / 4).clamp(16, 2048) as u32;
    1 << (31 - quarter.leading_zeros())
}

/// Face size for what a view needs: a 90° face at the angular resolution of an output
/// `out_height` pixels tall under a vertical field of view of `vfov_deg` (out_height / vfov pixels
/// per radian), rounded to the nearest power of two in log scale (at most √2 magnification, so
/// the background is as sharp as the output within one bilinear step), and never more than the
/// map itself holds (`face_size_for` of its `width`).
pub fn face_size_for_view(width: usize, out_height: u32, vfov_deg: f32) -> u32 {
    let vfov = f64::from(vfov_deg)
        .to_radians()
        .clamp(1e-3, std::f64::consts::PI);
    let needed = f64::from(out_height) / vfov * std::f64::consts::FRAC_PI_2;
    let size = 2f64.powf(needed.max(1.0).log2().round()) as u32;
    size.clamp(16, face_size_for(width))
}

/// How much a `width`x`height` map can be reduced on load for `face` cube faces: the largest power of two that
/// still leaves four equirect texels per cube texel across the equator (a face spans width / 4
/// columns), one per tap of the 4x4 supersampled resampling (`SUPERSAMPLING`). Measured on the
/// courtyard at 32² faces (tests/tests/environment_cube.rs): at two texels per cube texel the box
/// mean blurs the cube by about a texel (median texel error 0.5% → 1.7%, p90 3.5% → 14%); at four
/// it keeps the whole map's. 1: keep the map.
pub fn map_reduction_for(width: usize, height: usize, face: u32) -> usize {
    let columns = 4 * SUPERSAMPLING as usize * face as usize;
    let mut k = 1;
    while width.is_multiple_of(2 * k) && height.is_multiple_of(2 * k) && width / (2 * k) >= columns
    {
        k *= 2;
    }
    k
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ToCubePush {
    width: u32,
    height: u32,
    face_size: u32,
    supersampling: u32,
    encoding: u32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct DownsamplePush {
    dst_size: u32,
    table_offset: u32,
    face_base: u32,
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
}

/// Taps per side of each cube texel when resampling the equirect map (see equirect_to_cube.comp).
pub const SUPERSAMPLING: u32 = 4;

impl Environment {
    pub fn new(ctx: &Context, size: u32) -> Result<Environment> {
        if !size.is_power_of_two() || size < 4 {
            bail!("cube face size {size} must be a power of two >= 4");
        }
        let levels = size.trailing_zeros() + 1;
        let cube = gpu::guard(
            ctx,
            gpu::create_image(
                ctx,
                &ImageDesc::new_cube(
                    "environment cube",
                    CUBE_FORMAT,
                    size,
                    levels,
                    vk::ImageUsageFlags::STORAGE
                        | vk::ImageUsageFlags::SAMPLED
                        | vk::ImageUsageFlags::TRANSFER_SRC
                        | vk::ImageUsageFlags::TRANSFER_DST,
                ),
            )?,
        );
        let mut level_views = gpu::guard(ctx, Vec::new());
        for l in 0..levels {
            level_views.push(gpu::cube_level_view(ctx, &cube, l)?);
        }
        let sampler = gpu::create_sampler(
            ctx,
            vk::SamplerAddressMode::CLAMP_TO_EDGE,
            levels as f32,
            "environment",
        )?;
        let sampler = gpu::guard(ctx, sampler);
        let to_cube = gpu::guard(ctx, Kernel::new(ctx, &shaders::EQUIRECT_TO_CUBE_COMP)?);
        let downsample = gpu::guard(ctx, Kernel::new(ctx, &shaders::CUBE_DOWNSAMPLE_COMP)?);
        let mut table = Vec::new();
        let mut solid_angle_offsets = Vec::new();
        for l in 0..levels {
            solid_angle_offsets.push(table.len() as u32);
            let n = (size >> l) as usize;
            for j in 0..n {
                for i in 0..n {
                    table.push(directions::cube_texel_solid_angle(n, i, j) as f32);
                }
            }
        }
        let solid_angles = gpu::create_buffer_with_data(
            ctx,
            &table,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            "cube solid angles",
        )?;
        let solid_angles = gpu::guard(ctx, solid_angles);
        let mut downsample_sets = gpu::guard(ctx, Vec::new());
        for l in 1..levels as usize {
            downsample_sets.push(downsample.set(
                ctx,
                &[
                    Bind::StorageImage(level_views[l - 1]),
                    Bind::StorageImage(level_views[l]),
                    Bind::StorageBuffer(solid_angles.handle),
                ],
            )?);
        }
        Ok(Environment {
            size,
            downsample_sets: downsample_sets.keep(),
            solid_angles: solid_angles.keep(),
            downsample: downsample.keep(),
            to_cube: to_cube.keep(),
            sampler: sampler.keep(),
            level_views: level_views.keep(),
            cube: cube.keep(),
            solid_angle_offsets,
        })
    }

    pub fn levels(&self) -> u32 {
        self.cube.levels
    }

    /// The level whose faces are `size` texels wide.
    pub fn level_of_size(&self, size: u32) -> Option<u32> {
        (0..self.levels()).find(|&l| self.size >> l == size)
    }
}

impl Destroy for Environment {
    unsafe fn destroy(self, ctx: &Context) {
        self.downsample_sets.destroy(ctx);
        self.solid_angles.destroy(ctx);
        self.to_cube.destroy(ctx);
        self.downsample.destroy(ctx);
        self.sampler.destroy(ctx);
        self.level_views.destroy(ctx);
        self.cube.destroy(ctx);
    }
}

/// Uploads the map as RGBA32F texels in a storage buffer.
pub fn upload_equirect(ctx: &Context, env: &Environment, eq: &Equirect) -> Result<EquirectGpu> {
    if eq.texels.len() != eq.width * eq.height || eq.width == 0 {
        bail!(
            "{}: {} texels for a {}x{} map",
            eq.name,
            eq.texels.len(),
            eq.width,
            eq.height
        );
    }
    // Written straight into the mapped buffer, no second copy of a large map in memory: as RGBE
    // words when they hold every texel exactly (a map decoded from a .hdr at its own size: a
    // quarter of the memory of RGBA32F, an 8192x4096 map in 134 MB instead of 537), else as three
    // floats per texel. An EXR map fails the RGBE test at its first texels, so trying costs little.
    let texels = eq.texels.len() as u64;
    let mut encoding = config::EQUIRECT_RGBE;
    const CHUNK: usize = 1 << 16;
    let buffer = match mapped_buffer(ctx, 4 * texels, |words| {
        use rayon::prelude::*;
        words
            .par_chunks_mut(4 * CHUNK)
            .zip(eq.texels.par_chunks(CHUNK))
            .all(|(dst, src)| {
                dst.chunks_exact_mut(4)
                    .zip(src)
                    .all(|(dst, t)| match envmap::linear_to_rgbe_exact(*t) {
                        Some(p) => {
                            dst.copy_from_slice(&p);
                            true
                        }
                        None => false,
                    })
            })
    })? {
        Some(buffer) => buffer,
        None => {
            encoding = config::EQUIRECT_RGB32F;
            mapped_buffer(ctx, 12 * texels, |floats| {
                for (dst, t) in floats.chunks_exact_mut(12).zip(&eq.texels) {
                    dst.copy_from_slice(bytemuck::bytes_of(t));
                }
                true
            })?
            .expect("filled")
        }
    };
    let buffer = gpu::guard(ctx, buffer);
    let set = env.to_cube.set(
        ctx,
        &[
            Bind::StorageBuffer(buffer.handle),
            Bind::StorageImage(env.level_views[0]),
        ],
    )?;
    Ok(EquirectGpu {
        buffer: buffer.keep(),
        width: eq.width as u32,
        height: eq.height as u32,
        encoding,
        set,
    })
}

/// A host-visible storage buffer of `bytes`, filled through its mapping by `fill`; `None` (the
/// buffer freed) when `fill` says it could not.
fn mapped_buffer(
    ctx: &Context,
    bytes: u64,
    fill: impl FnOnce(&mut [u8]) -> bool,
) -> Result<Option<Buffer>> {
    let buffer = gpu::create_buffer(
        ctx,
        bytes,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        gpu::MemoryLocation::CpuToGpu,
        "equirect texels",
    )?;
    let mut buffer = gpu::guard(ctx, buffer);
    Ok(fill(gpu::mapped_bytes_mut(&mut buffer)?).then(|| buffer.keep()))
}

impl Destroy for EquirectGpu {
    unsafe fn destroy(self, ctx: &Context) {
        self.set.destroy(ctx);
        self.buffer.destroy(ctx);
    }
}

/// Records the resampling of `src` into level 0 of `env.cube`; leaves level 0 in GENERAL, written.
pub fn record_equirect_to_cube(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    src: &EquirectGpu,
    env: &Environment,
) {
    gpu::image_barrier(
        ctx,
        cmd,
        env.cube.handle,
        gpu::level_range(&env.cube, 0),
        state::UNDEFINED,
        state::COMPUTE_WRITE,
    );
    let push = ToCubePush {
        width: src.width,
        height: src.height,
        face_size: env.size,
        supersampling: SUPERSAMPLING,
        encoding: src.encoding,
    };
    let n = env.size;
    env.to_cube.dispatch(ctx, cmd, src.set, &push, [n, n, 6]);
}

/// The seed's six-colour cube (supplemental section 2, Fig. 4): one colour per face, in face order
/// +X red, -X cyan, +Y green, -Y magenta, +Z blue, -Z yellow.
pub const SIX_COLOURS: [[f32; 3]; 6] = [
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 1.0],
    [0.0, 1.0, 0.0],
    [1.0, 0.0, 1.0],
    [0.0, 0.0, 1.0],
    [1.0, 1.0, 0.0],
];

/// Level-0 texels of the six-colour cube with `size`² faces (for `record_cube_from_texels`).
pub fn six_colour_texels(size: usize) -> Vec<[f32; 4]> {
    SIX_COLOURS
        .iter()
        .flat_map(|c| std::iter::repeat_n([c[0], c[1], c[2], 1.0], size * size))
        .collect()
}

/// A rectangle of texels [x0, x1) × [y0, y1) of one face.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FaceRect {
    pub face: u32,
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl FaceRect {
    pub fn texels(&self) -> u64 {
        u64::from(self.x1 - self.x0) * u64::from(self.y1 - self.y0)
    }

    /// One thread per texel, for a dispatch over the rectangle.
    pub fn threads(&self) -> [u32; 3] {
        [self.x1 - self.x0, self.y1 - self.y0, 1]
    }
}

/// A set of cube faces, bit f for face f (Vulkan order +X, -X, +Y, -Y, +Z, -Z).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Faces(pub u8);

impl Faces {
    pub const ALL: Faces = Faces(0x3f);
    pub const NONE: Faces = Faces(0);

    pub fn is_empty(self) -> bool {
        self.0 & 0x3f == 0
    }

    pub fn count(self) -> u32 {
        (self.0 & 0x3f).count_ones()
    }

    /// The faces `rects` lie on.
    pub fn of(rects: &[FaceRect]) -> Faces {
        Faces(rects.iter().fold(0, |m, r| m | (1 << r.face)))
    }

    /// Runs of consecutive faces as (first face, count): one barrier and one dispatch each.
    pub fn runs(self) -> Vec<(u32, u32)> {
        let mut runs: Vec<(u32, u32)> = Vec::new();
        for f in 0..6 {
            if self.0 & (1 << f) != 0 {
                match runs.last_mut() {
                    Some(r) if r.0 + r.1 == f => r.1 += 1,
                    _ => runs.push((f, 1)),
                }
            }
        }
        runs
    }
}

fn faces_range(
    env: &Environment,
    level: u32,
    (base, count): (u32, u32),
) -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange {
        base_array_layer: base,
        layer_count: count,
        ..gpu::level_range(&env.cube, level)
    }
}

/// Records a copy of `faces` of `texels` (RGBA, face-major, rows top to bottom, `6 * size * size`
/// of them) into level 0, leaving those faces as `record_equirect_to_cube` does (GENERAL, written).
/// For environments given per face (the seed's six-colour cube) and partial updates. `fresh`: the
/// cube has never been built (UNDEFINED), else it is sampled (after a MIP chain). Returns the
/// staging buffer: free it after the run.
pub fn record_cube_from_texels(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    env: &Environment,
    texels: &[[f32; 4]],
    faces: Faces,
    fresh: bool,
) -> Result<Buffer> {
    let n = env.size as usize;
    if texels.len() != 6 * n * n {
        bail!("{} texels for a cube of 6 x {n}²", texels.len());
    }
    if let Some(bad) = texels.iter().position(|t| t.iter().any(|v| !v.is_finite())) {
        bail!("cube texel {bad} is not finite");
    }
    let halves: Vec<u8> = texels
        .iter()
        .flat_map(|t| t.iter().flat_map(|v| half::f16::from_f32(*v).to_le_bytes()))
        .collect();
    let staging = gpu::create_buffer_with_data(
        ctx,
        &halves,
        vk::BufferUsageFlags::TRANSFER_SRC,
        "cube texels",
    )?;
    let before = if fresh {
        state::UNDEFINED
    } else {
        state::SAMPLED
    };
    for run in faces.runs() {
        let range = faces_range(env, 0, run);
        gpu::image_barrier(
            ctx,
            cmd,
            env.cube.handle,
            range,
            before,
            state::TRANSFER_DST,
        );
        let offset = (run.0 as usize * n * n * 8) as u64;
        let region = gpu::layers_copy(env.cube.extent, 0, run, offset);
        gpu::record_copy_to_image(ctx, cmd, &staging, env.cube.handle, region);
        gpu::image_barrier(
            ctx,
            cmd,
            env.cube.handle,
            range,
            state::TRANSFER_DST,
            state::COMPUTE_WRITE,
        );
    }
    Ok(staging)
}

/// Records the MIP chain from level 0 (GENERAL, written by a compute pass) down to 1x1 for every
/// face, then moves every level to SHADER_READ_ONLY_OPTIMAL for compute and fragment sampling.
pub fn record_mip_chain(ctx: &Context, cmd: vk::CommandBuffer, env: &Environment) {
    record_mip_faces(
        ctx,
        cmd,
        env,
        Faces::ALL,
        &[(0, 6, [0, 0, env.size, env.size])],
        true,
    );
}

/// Records the MIP chain of `faces` only, after their level 0 was rewritten (GENERAL, written)
/// while the rest of the cube stayed sampled: no work for faces a frame did not touch. Leaves the
/// whole cube SHADER_READ_ONLY_OPTIMAL. Nothing is recorded for an empty set.
pub fn record_mip_update(ctx: &Context, cmd: vk::CommandBuffer, env: &Environment, faces: Faces) {
    let whole = |(face_base, count)| (face_base, count, [0, 0, env.size, env.size]);
    record_mip_faces(
        ctx,
        cmd,
        env,
        faces,
        &faces.runs().into_iter().map(whole).collect::<Vec<_>>(),
        false,
    );
}

/// `record_mip_update` of the texels above `rects` only, after level 0 was rewritten there (their
/// faces GENERAL, written): at each level the rectangles' footprints, rounded out.
pub fn record_mip_update_rects(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    env: &Environment,
    rects: &[FaceRect],
) {
    let faces = Faces::of(rects);
    let regions: Vec<_> = rects
        .iter()
        .map(|r| (r.face, 1, [r.x0, r.y0, r.x1, r.y1]))
        .collect();
    record_mip_faces(ctx, cmd, env, faces, &regions, false);
}

/// The MIP levels above `regions` of level 0: (first face, faces, [x0, y0, x1, y1]) each, all
/// within `faces`, whose level 0 was written (`fresh`: the whole cube is new).
fn record_mip_faces(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    env: &Environment,
    faces: Faces,
    regions: &[(u32, u32, [u32; 4])],
    fresh: bool,
) {
    let runs = faces.runs();
    if runs.is_empty() {
        return;
    }
    // The downsample's storage views span all six faces, so every face of every level it touches
    // must be in GENERAL, also the faces it leaves alone (a layout transition keeps their texels).
    let general_rw = (
        vk::ImageLayout::GENERAL,
        vk::PipelineStageFlags::COMPUTE_SHADER,
        vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE,
    );
    if fresh {
        let rest = vk::ImageSubresourceRange {
            base_mip_level: 1,
            level_count: env.levels() - 1,
            ..gpu::full_range(&env.cube)
        };
        if env.levels() > 1 {
            gpu::image_barrier(ctx, cmd, env.cube.handle, rest, state::REWRITE, general_rw);
        }
    } else {
        // Level 0 of `faces` was just written (GENERAL); everything else is sampled.
        let rest = vk::ImageSubresourceRange {
            base_mip_level: 1,
            level_count: env.levels() - 1,
            ..gpu::full_range(&env.cube)
        };
        if env.levels() > 1 {
            gpu::image_barrier(ctx, cmd, env.cube.handle, rest, state::SAMPLED, general_rw);
        }
        for f in 0..6 {
            if faces.0 & (1 << f) == 0 {
                gpu::image_barrier(
                    ctx,
                    cmd,
                    env.cube.handle,
                    faces_range(env, 0, (f, 1)),
                    state::SAMPLED,
                    general_rw,
                );
            }
        }
    }
    for &run in &runs {
        gpu::image_barrier(
            ctx,
            cmd,
            env.cube.handle,
            faces_range(env, 0, run),
            state::COMPUTE_WRITE,
            general_rw,
        );
    }
    for level in 1..env.levels() {
        let dst_size = env.size >> level;
        for &(face_base, count, [x0, y0, x1, y1]) in regions {
            // The region's footprint at this level, rounded out.
            let (x0, y0) = (x0 >> level, y0 >> level);
            let (x1, y1) = (x1.div_ceil(1 << level), y1.div_ceil(1 << level));
            let push = DownsamplePush {
                dst_size,
                table_offset: env.solid_angle_offsets[level as usize - 1],
                face_base,
                x0,
                y0,
                x1,
                y1,
            };
            let set = env.downsample_sets[level as usize - 1];
            env.downsample
                .dispatch(ctx, cmd, set, &push, [x1 - x0, y1 - y0, count]);
        }
        // Level `level` is read by the next dispatch.
        gpu::compute_barrier(ctx, cmd);
    }
    gpu::image_barrier(
        ctx,
        cmd,
        env.cube.handle,
        gpu::full_range(&env.cube),
        general_rw,
        state::SAMPLED,
    );
}

/// Copies every face of one level to a host-visible buffer (RGBA16F, face-major, rows top to
/// bottom) and returns the texels as f32 RGBA. For tests and cube map export; waits for the GPU.
/// Expects the cube in SHADER_READ_ONLY_OPTIMAL and leaves it there.
pub fn read_cube_level(ctx: &Context, cube: &Image, level: u32) -> Result<Vec<[f32; 4]>> {
    let halves = gpu::read_image_level::<[u16; 4]>(ctx, cube, level, 6, state::SAMPLED)?;
    Ok(halves
        .into_iter()
        .map(|t| t.map(|h| half::f16::from_bits(h).to_f32()))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn face_size_follows_the_view_not_the_map() {
        // An 8192-wide map (2048² by its own resolution) for a 640x360 view at 60°: 360 / (π/3)
        // pixels per radian, 540 texels per 90° face, nearest power of two 512.
        assert_eq!(face_size_for(8192), 2048);
        assert_eq!(face_size_for_view(8192, 360, 60.0), 512);
        // 1280x720: 1080 texels → 1024; a 4K view at 40°: 4860 → capped at the map's 2048.
        assert_eq!(face_size_for_view(8192, 720, 60.0), 1024);
        assert_eq!(face_size_for_view(8192, 2160, 40.0), 2048);
        // Never more than the map holds, never under 16.
        assert_eq!(face_size_for_view(1024, 2160, 40.0), 256);
        assert_eq!(face_size_for_view(1024, 8, 90.0), 16);
    }

    #[test]
    fn maps_are_reduced_to_four_texels_per_cube_texel() {
        assert_eq!(map_reduction_for(8192, 4096, 256), 2);
        assert_eq!(map_reduction_for(8192, 4096, 64), 8);
        assert_eq!(map_reduction_for(8192, 4096, 512), 1);
        assert_eq!(map_reduction_for(1024, 512, 32), 2);
        // Only exact divisions: 3000x1500 halves twice (750x375), not three times.
        assert_eq!(map_reduction_for(3000, 1500, 64), 2);
        assert_eq!(map_reduction_for(3000, 1500, 16), 4);
    }
}
