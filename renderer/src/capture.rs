//! Capture: camera frames (RGBA8 or Android's YUV_420_888) fill the HDR environment cube, frame
//! after frame (the first half of the seed's pipeline).
//!
//! This part describes a frame as the camera delivers it — its pixel layout with every plane's
//! strides, and the camera model (intrinsics, PanoTools radial distortion, orientation, exposure,
//! response, white balance, vignetting) — and checks a frame against its description before
//! anything is uploaded.
//!
//! Camera space is the computer-vision one: x right, y down, z forward along the optical axis, so a
//! direction (x, y, z) with z > 0 lands on pixel (fx x/z + cx, fy y/z + cy). World space is the
//! renderer's: +Y up, right-handed. `world_from_camera` rotates camera-space directions into it.

use crate::context::Context;
use crate::environment::{self, Environment, Faces};
use crate::gpu::{self, state, Bind, Buffer, Destroy, Image, ImageDesc, Kernel, Pass};
use crate::shaders;
use anyhow::{bail, Result};
use ash::vk;
use gpu_allocator::MemoryLocation;

mod camera;
mod fill;
pub use fill::{unseen_estimate, UnseenEstimate};
mod frame;
#[cfg(feature = "lab")]
mod probe;
mod response;

pub use camera::*;
pub use fill::record_full_fill;
pub use frame::*;
#[cfg(feature = "lab")]
pub use probe::probe_projection;
pub use response::{Response, Vignetting};

// ---------------------------------------------------------------------------------------------
// On the GPU

/// How frames blend into the cube.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CaptureSettings {
    /// Width of the confidence falloff towards the frame's edges, as a fraction of its smaller side.
    pub border: f32,
    /// Largest accumulated weight: past it each frame moves a texel by w / max_weight towards what
    /// it sees (the temporal factor).
    pub max_weight: f32,
    /// An encoded value at or above this (0..1) in any channel marks the pixel saturated.
    pub saturation: f32,
}

impl Default for CaptureSettings {
    fn default() -> Self {
        CaptureSettings {
            border: 0.1,
            max_weight: 8.0,
            saturation: 250.0 / 255.0,
        }
    }
}

/// What a submitted frame will do.
#[derive(Clone, Debug)]
pub struct FrameReport {
    /// The face rectangles the projection will run over.
    pub rects: Vec<FaceRect>,
    /// Texels in them (the projection's work).
    pub texels: u64,
    /// RGBA32F pixels skipped as non-finite.
    pub non_finite_pixels: usize,
}

impl FrameReport {
    /// The faces the rectangles lie on.
    pub fn faces(&self) -> Faces {
        Faces::of(&self.rects)
    }
}

struct Pending {
    rects: Vec<FaceRect>,
    width: u32,
    height: u32,
    /// How many of the frame's reductions the projection may sample (the decode writes them).
    levels: u32,
    /// Whether the camera needs `decode_photometric`.
    photometric: bool,
}

/// The capture stage's GPU state: the accumulation cube (mean radiance and weight per texel), the
/// coverage cube (the push-pull pyramid), the frame's upload buffer and decoded image.
pub struct Capture {
    pub size: u32,
    pub settings: CaptureSettings,
    params: Buffer,
    frame: Buffer,
    images: FrameImages,
    accum: Image,
    accum_view: vk::ImageView,
    pub coverage: Environment,
    coverage_face_views: Vec<vk::ImageView>,
    env_face_views: Vec<vk::ImageView>,
    counters: Buffer,
    decode: Kernel<u32>,
    /// The decode for a camera with a tabulated response or vignetting (the same bindings).
    decode_photometric: Kernel<u32>,
    project: Kernel<ProjectPush>,
    /// One set per face.
    fill: Pass<RectPush>,
    hemispheres: Pass<RectPush>,
    /// capture_hemispheres.comp's estimate of what is unseen, above and below the horizon.
    estimate: Buffer,
    /// The band of the unfinished faces whose fill is next (`fill.rs`).
    fill_turn: u32,
    /// The two decodes' sets, then the projection's per face (each writes that face of the
    /// coverage and of the environment).
    frame_sets: Option<[vk::DescriptorSet; 8]>,
    pending: Option<Pending>,
    /// Texels seen so far per face, and their solid angle (sr).
    seen: [u64; 6],
    seen_sr: [f64; 6],
    counters_pending: bool,
    decoded_generation: u64,
}

/// `capture_project.comp`: one face rectangle [x0, x1) × [y0, y1) of `size`² faces.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ProjectPush {
    face: u32,
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
    size: u32,
    /// The coarsest level of the decoded frame written this frame (`reduction_levels`).
    max_level: u32,
}

/// `capture_fill.comp`: a rectangle [x0, x1) × [y0, y1) of one face of `size`² texels, pulled
/// through the coverage cube's `levels` levels (`capture_hemispheres.comp` reads `levels` alone).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct RectPush {
    face: u32,
    size: u32,
    levels: u32,
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
}

fn face_view(ctx: &Context, image: &Image, face: u32) -> Result<vk::ImageView> {
    let info = vk::ImageViewCreateInfo::default()
        .image(image.handle)
        .view_type(vk::ImageViewType::TYPE_2D_ARRAY)
        .format(image.format)
        .subresource_range(vk::ImageSubresourceRange {
            aspect_mask: vk::ImageAspectFlags::COLOR,
            base_mip_level: 0,
            level_count: 1,
            base_array_layer: face,
            layer_count: 1,
        });
    ctx.creating("a cube face view")?;
    let view = unsafe { ctx.device.create_image_view(&info, None)? };
    ctx.name(view, &format!("{}, face {face}", image.name));
    Ok(view)
}

/// Level 0 of `faces` of `cube` from sampled to written by a compute pass.
fn face_write_barriers(ctx: &Context, cmd: vk::CommandBuffer, cube: &Image, faces: Faces) {
    for f in 0..6 {
        if faces.0 & (1 << f) != 0 {
            let range = face_range(cube, f);
            gpu::image_barrier(
                ctx,
                cmd,
                cube.handle,
                range,
                state::SAMPLED,
                state::COMPUTE_WRITE,
            );
        }
    }
}

fn face_range(image: &Image, face: u32) -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange {
        base_array_layer: face,
        layer_count: 1,
        ..gpu::level_range(image, 0)
    }
}

const DECODED_FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

/// The decoded frame (width × height) and its 2x and 4x reductions (sizes rounded up; a 4x texel
/// is the mean of the 2x texels it covers), which
/// capture_decode.comp writes and the projection samples where a cube texel covers many pixels.
struct FrameImages {
    decoded: Image,
    reduced: [Image; 2],
}

impl FrameImages {
    fn new(ctx: &Context, width: u32, height: u32) -> Result<FrameImages> {
        let usage = vk::ImageUsageFlags::STORAGE
            | vk::ImageUsageFlags::SAMPLED
            | vk::ImageUsageFlags::TRANSFER_SRC;
        let image = |name, k: u32| {
            let (w, h) = (width.div_ceil(1 << k), height.div_ceil(1 << k));
            gpu::create_image(ctx, &ImageDesc::new_2d(name, DECODED_FORMAT, w, h, usage))
        };
        let decoded = gpu::guard(ctx, image("decoded frame", 0)?);
        let half = gpu::guard(ctx, image("decoded frame, 2x reduced", 1)?);
        let quarter = image("decoded frame, 4x reduced", 2)?;
        Ok(FrameImages {
            decoded: decoded.keep(),
            reduced: [half.keep(), quarter],
        })
    }

    fn all(&self) -> [&Image; 3] {
        [&self.decoded, &self.reduced[0], &self.reduced[1]]
    }
}

impl Destroy for FrameImages {
    unsafe fn destroy(self, ctx: &Context) {
        self.reduced.destroy(ctx);
        self.decoded.destroy(ctx);
    }
}

/// Storage images that compute shaders both read and write (GENERAL).
const GENERAL_RW: (vk::ImageLayout, vk::PipelineStageFlags, vk::AccessFlags) = (
    vk::ImageLayout::GENERAL,
    vk::PipelineStageFlags::COMPUTE_SHADER,
    vk::AccessFlags::from_raw(
        vk::AccessFlags::SHADER_READ.as_raw() | vk::AccessFlags::SHADER_WRITE.as_raw(),
    ),
);

impl Destroy for Capture {
    unsafe fn destroy(self, ctx: &Context) {
        self.frame_sets.destroy(ctx);
        self.counters.destroy(ctx);
        self.env_face_views.destroy(ctx);
        self.coverage_face_views.destroy(ctx);
        self.coverage.destroy(ctx);
        self.accum_view.destroy(ctx);
        self.accum.destroy(ctx);
        self.images.destroy(ctx);
        self.frame.destroy(ctx);
        self.params.destroy(ctx);
        self.fill.destroy(ctx);
        self.hemispheres.destroy(ctx);
        self.estimate.destroy(ctx);
        self.project.destroy(ctx);
        self.decode.destroy(ctx);
        self.decode_photometric.destroy(ctx);
    }
}

impl Capture {
    /// The capture stage writing into `env` (which must outlive it). Clears `env` to "nothing seen"
    /// (black, coverage 0) and builds its MIP chain, so convolutions can run from the first frame.
    pub fn new(ctx: &Context, env: &Environment, settings: CaptureSettings) -> Result<Capture> {
        let valid = settings.max_weight >= 1.0
            && settings.max_weight.is_finite()
            && (0.0..0.5).contains(&settings.border)
            && settings.saturation > 0.0
            && settings.saturation <= 1.0;
        if !valid {
            bail!("capture settings {settings:?}: max_weight >= 1, border in [0, 0.5), saturation in (0, 1]");
        }
        let size = env.size;
        if size < 8 {
            bail!("capture into {size}² faces: the fill's estimate reads the coverage cube's 8² level, so faces of 8² or more");
        }
        let decode = gpu::guard(ctx, Kernel::new(ctx, &shaders::CAPTURE_DECODE_COMP)?);
        let decode_photometric = gpu::guard(
            ctx,
            Kernel::new(ctx, &shaders::CAPTURE_DECODE_PHOTOMETRIC_COMP)?,
        );
        let project = gpu::guard(ctx, Kernel::new(ctx, &shaders::CAPTURE_PROJECT_COMP)?);
        let params = gpu::create_buffer(
            ctx,
            std::mem::size_of::<CaptureParams>() as u64,
            vk::BufferUsageFlags::UNIFORM_BUFFER,
            MemoryLocation::CpuToGpu,
            "capture params",
        )?;
        let params = gpu::guard(ctx, params);
        let frame = gpu::create_buffer(
            ctx,
            4,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::CpuToGpu,
            "camera frame",
        )?;
        let frame = gpu::guard(ctx, frame);
        let images = gpu::guard(ctx, FrameImages::new(ctx, 1, 1)?);
        let accum = gpu::create_image(
            ctx,
            &ImageDesc::new_cube(
                "capture accumulation",
                vk::Format::R32G32B32A32_SFLOAT,
                size,
                1,
                vk::ImageUsageFlags::STORAGE
                    | vk::ImageUsageFlags::TRANSFER_DST
                    | vk::ImageUsageFlags::TRANSFER_SRC,
            ),
        )?;
        let accum = gpu::guard(ctx, accum);
        let accum_view = gpu::guard(ctx, gpu::cube_level_view(ctx, &accum, 0)?);
        let coverage = gpu::guard(ctx, Environment::new(ctx, size)?);
        let mut coverage_face_views = gpu::guard(ctx, Vec::new());
        let mut env_face_views = gpu::guard(ctx, Vec::new());
        for f in 0..6 {
            coverage_face_views.push(face_view(ctx, &coverage.cube, f)?);
            env_face_views.push(face_view(ctx, &env.cube, f)?);
        }
        let counters = gpu::create_buffer_with_data(
            ctx,
            &[0u32; 12],
            vk::BufferUsageFlags::STORAGE_BUFFER,
            "capture counters",
        )?;
        let counters = gpu::guard(ctx, counters);
        let estimate = gpu::create_storage_buffer(ctx, 32, "capture unseen estimate")?;
        let estimate = gpu::guard(ctx, estimate);
        let fill_sets: Vec<_> = (0..6)
            .map(|f| {
                [
                    Bind::StorageImage(*accum_view),
                    Bind::Sampled(coverage.cube.view, coverage.sampler),
                    Bind::StorageImage(env_face_views[f]),
                    Bind::StorageBuffer(estimate.handle),
                ]
            })
            .collect();
        let fill = gpu::guard(
            ctx,
            Pass::new(ctx, &shaders::CAPTURE_FILL_COMP, &fill_sets)?,
        );
        let binds = [[
            Bind::Sampled(coverage.cube.view, coverage.sampler),
            Bind::StorageBuffer(estimate.handle),
        ]];
        let hemispheres = Pass::new(ctx, &shaders::CAPTURE_HEMISPHERES_COMP, &binds)?;
        let cap = Capture {
            size,
            settings,
            counters: counters.keep(),
            env_face_views: env_face_views.keep(),
            coverage_face_views: coverage_face_views.keep(),
            coverage: coverage.keep(),
            accum_view: accum_view.keep(),
            accum: accum.keep(),
            images: images.keep(),
            frame: frame.keep(),
            params: params.keep(),
            fill: fill.keep(),
            hemispheres,
            estimate: estimate.keep(),
            fill_turn: 0,
            project: project.keep(),
            decode: decode.keep(),
            decode_photometric: decode_photometric.keep(),
            frame_sets: None,
            pending: None,
            seen: [0; 6],
            seen_sr: [0.0; 6],
            counters_pending: false,
            decoded_generation: 0,
        };
        let cap = gpu::guard(ctx, cap);
        // Nothing seen: accumulation 0, coverage 0, the environment black, every chain built.
        ctx.run_commands(|cmd| {
            gpu::record_clear(ctx, cmd, &cap.accum, GENERAL_RW);
            gpu::record_clear(ctx, cmd, &cap.coverage.cube, state::SAMPLED);
            for f in 0..6 {
                gpu::image_barrier(
                    ctx,
                    cmd,
                    env.cube.handle,
                    face_range(&env.cube, f),
                    state::UNDEFINED,
                    state::COMPUTE_WRITE,
                );
            }
            cap.record_fill(ctx, cmd, &cap.whole_faces(Faces::ALL).rects);
            environment::record_mip_chain(ctx, cmd, env);
            Ok(())
        })?;
        Ok(cap.keep())
    }

    /// The decoded frame of the last `record_capture`: exposure-normalised radiance (RGBA32F,
    /// alpha = 1 valid, 2 saturated, 0 unusable), SHADER_READ_ONLY_OPTIMAL after the capture pass
    /// (the forward pass can show it as the AR background). Replaced when the frame size changes.
    pub fn decoded(&self) -> &Image {
        &self.images.decoded
    }

    /// Which texels have been seen (face-major, rows top to bottom), read from the accumulation
    /// cube after the last capture completed. Waits for the GPU.
    pub fn read_seen(&self, ctx: &Context) -> Result<Vec<bool>> {
        let texels = gpu::read_image_level::<[f32; 4]>(ctx, &self.accum, 0, 6, GENERAL_RW)?;
        Ok(texels.iter().map(|t| t[3] != 0.0).collect())
    }

    /// Reads the decoded frame back (RGBA per pixel, rows top to bottom) after a `record_capture`
    /// run has completed. For tests; waits for the GPU.
    pub fn read_decoded(&self, ctx: &Context) -> Result<Vec<[f32; 4]>> {
        gpu::read_image_level(ctx, &self.images.decoded, 0, 1, state::SAMPLED)
    }

    /// Reads the decoded frame's 2x (`level` 1) or 4x (2) reduction back, as `read_decoded`
    /// (sizes rounded up; alpha as there). Undefined unless the last frame's `reduction_levels`
    /// reached `level`.
    pub fn read_reduced(&self, ctx: &Context, level: usize) -> Result<Vec<[f32; 4]>> {
        let image = &self.images.reduced[level - 1];
        gpu::read_image_level(ctx, image, 0, 1, GENERAL_RW)
    }

    /// Counts the decoded images made (one per frame size): a forward pass that binds `decoded`
    /// must be rebuilt when it changes. 0: no frame submitted yet.
    pub fn decoded_generation(&self) -> u64 {
        self.decoded_generation
    }

    /// Fraction of the sphere's solid angle seen so far, and of the texels.
    pub fn coverage_fraction(&self) -> (f64, f64) {
        let sr: f64 = self.seen_sr.iter().sum();
        let texels: u64 = self.seen.iter().sum();
        (
            sr / (4.0 * std::f64::consts::PI),
            texels as f64 / (6 * self.size as u64 * self.size as u64) as f64,
        )
    }

    /// Faces whose every texel has been seen.
    pub fn complete_faces(&self) -> Faces {
        let full = self.size as u64 * self.size as u64;
        Faces((0..6).fold(0u8, |m, f| m | (((self.seen[f] >= full) as u8) << f)))
    }

    /// Folds the counters of the last recorded frame into the coverage. The caller must have
    /// waited for that frame's commands (`submit_frame` does this first).
    pub fn read_counters(&mut self) -> Result<()> {
        if !self.counters_pending {
            return Ok(());
        }
        let c = gpu::read_buffer::<u32>(&self.counters, 12)?;
        for f in 0..6 {
            self.seen[f] += u64::from(c[f]);
            self.seen_sr[f] += f64::from(c[6 + f]) * 1e-8;
        }
        gpu::write_buffer(&mut self.counters, &[0u32; 12])?;
        self.counters_pending = false;
        Ok(())
    }

    /// Checks a frame against its description and its camera, then copies its planes as they are
    /// into the upload buffer and prepares the projection's work. Nothing touches the cube until
    /// `record_capture`; a rejected frame changes nothing. The previous frame's commands must have
    /// completed (the upload buffer is reused). `name` names the frame in errors.
    pub fn submit_frame(
        &mut self,
        ctx: &Context,
        name: &str,
        desc: &FrameDesc,
        planes: &[&[u8]],
        camera: &FrameCamera,
    ) -> Result<FrameReport> {
        desc.validate(name, planes)?;
        camera.validate(name)?;
        if (camera.width, camera.height) != (desc.width, desc.height) {
            bail!(
                "{name}: the frame is {}x{} but its camera describes {}x{}",
                desc.width,
                desc.height,
                camera.width,
                camera.height
            );
        }
        let non_finite = desc.non_finite_pixels(planes);
        if non_finite as u64 == desc.width as u64 * desc.height as u64 {
            bail!("{name}: every pixel is NaN or infinite; the frame is refused");
        }
        self.read_counters()?;
        // The planes, each at a 4-byte-aligned offset, exactly the bytes the description covers.
        let lengths = desc.required_plane_lengths();
        let mut offsets = [0u32; 3];
        let mut total = 0u64;
        for (k, len) in lengths.iter().enumerate() {
            offsets[k] = total as u32;
            total = (total + len).div_ceil(4) * 4;
        }
        if total > u64::from(u32::MAX) {
            bail!("{name}: {total} bytes of planes is more than one upload can hold");
        }
        if self.frame.size < total {
            let bigger = gpu::create_buffer(
                ctx,
                total,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::CpuToGpu,
                "camera frame",
            )?;
            let old = std::mem::replace(&mut self.frame, bigger);
            // Rare (a bigger frame than any before): waiting for the device is the simple way.
            gpu::destroy(ctx, old);
            self.drop_frame_sets(ctx);
        }
        let mut bytes = vec![0u8; total as usize];
        for (k, len) in lengths.iter().enumerate() {
            let o = offsets[k] as usize;
            bytes[o..o + *len as usize].copy_from_slice(&planes[k][..*len as usize]);
        }
        gpu::write_buffer(&mut self.frame, &bytes)?;
        if self.images.decoded.extent
            != (vk::Extent2D {
                width: desc.width,
                height: desc.height,
            })
        {
            let images = FrameImages::new(ctx, desc.width, desc.height)?;
            let old = std::mem::replace(&mut self.images, images);
            gpu::destroy(ctx, old);
            self.drop_frame_sets(ctx);
            self.decoded_generation += 1;
        }
        let params = CaptureParams::new(desc, camera, &self.settings, offsets);
        gpu::write_buffer(&mut self.params, std::slice::from_ref(&params))?;
        if self.frame_sets.is_none() {
            let decode_binds = [
                Bind::UniformBuffer(self.params.handle),
                Bind::StorageBuffer(self.frame.handle),
                Bind::StorageImage(self.images.decoded.view),
                Bind::StorageImage(self.images.reduced[0].view),
                Bind::StorageImage(self.images.reduced[1].view),
            ];
            let decode_set = gpu::guard(ctx, self.decode.set(ctx, &decode_binds)?);
            let mut sets = gpu::guard(ctx, vec![decode_set.keep()]);
            sets.push(self.decode_photometric.set(ctx, &decode_binds)?);
            for f in 0..6 {
                sets.push(self.project.set(
                    ctx,
                    &[
                        Bind::UniformBuffer(self.params.handle),
                        Bind::StorageImage(self.images.decoded.view),
                        Bind::StorageImage(self.accum_view),
                        Bind::StorageBuffer(self.counters.handle),
                        Bind::StorageBuffer(self.coverage.solid_angles.handle),
                        Bind::StorageImage(self.coverage_face_views[f]),
                        Bind::StorageImage(self.env_face_views[f]),
                        Bind::StorageImage(self.images.reduced[0].view),
                        Bind::StorageImage(self.images.reduced[1].view),
                    ],
                )?);
            }
            let sets: [vk::DescriptorSet; 8] = sets.keep().try_into().expect("eight sets");
            self.frame_sets = Some(sets);
        }
        let rects = face_rects(camera, self.size);
        let texels = rects.iter().map(FaceRect::texels).sum();
        self.pending = Some(Pending {
            rects: rects.clone(),
            width: desc.width,
            height: desc.height,
            levels: camera::reduction_levels(camera, self.size),
            photometric: matches!(camera.response, Response::Emor(_))
                || !camera.vignetting.is_none(),
        });
        Ok(FrameReport {
            rects,
            texels,
            non_finite_pixels: non_finite,
        })
    }

    fn drop_frame_sets(&mut self, ctx: &Context) {
        gpu::destroy(ctx, self.frame_sets.take());
    }

    fn rect_push(&self, r: &FaceRect) -> RectPush {
        RectPush {
            face: r.face,
            size: self.size,
            levels: self.coverage.levels(),
            x0: r.x0,
            y0: r.y0,
            x1: r.x1,
            y1: r.y1,
        }
    }

    fn record_fill(&self, ctx: &Context, cmd: vk::CommandBuffer, rects: &[FaceRect]) {
        // Reads `levels` alone.
        let whole = FaceRect {
            face: 0,
            x0: 0,
            y0: 0,
            x1: self.size,
            y1: self.size,
        };
        let push = self.rect_push(&whole);
        // One workgroup: an invocation per texel of the coverage cube's 8² level, on all six faces.
        self.hemispheres.dispatch(ctx, cmd, 0, &push, [64, 1, 1]);
        gpu::compute_barrier(ctx, cmd);
        for r in rects {
            self.fill
                .dispatch(ctx, cmd, r.face as usize, &self.rect_push(r), r.threads());
        }
    }
}

/// Each face's bounding box of `rects`, in face order.
fn face_bounds(rects: &[FaceRect]) -> Vec<FaceRect> {
    (0..6)
        .filter_map(|face| {
            let on_face = rects.iter().filter(|r| r.face == face).copied();
            on_face.reduce(|a, b| FaceRect {
                face,
                x0: a.x0.min(b.x0),
                y0: a.y0.min(b.y0),
                x1: a.x1.max(b.x1),
                y1: a.y1.max(b.y1),
            })
        })
        .collect()
}

/// Records the capture of the submitted frame into `env` (the one `capture` was created with):
/// decode, projection over the frame's face rectangles, the coverage pyramid of the faces it
/// touched, and the push-pull fill of level 0 (`fill.rs`: one band of an unfinished face in turn;
/// every face until a frame has seen something; the projection writes the seen texels). Returns
/// the faces it rewrote: the ones the frame touched and, when it touched any, the band's. Their level 0 is
/// left written (GENERAL)
/// for `render::record_lighting_update`, which rebuilds their MIP chains and the convolutions.
/// Records nothing and returns no face without a submitted frame.
pub fn record_capture(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    capture: &mut Capture,
    env: &Environment,
) -> Faces {
    let Some(pending) = capture.pending.take() else {
        return Faces::NONE;
    };
    let Some(sets) = capture.frame_sets else {
        return Faces::NONE;
    };
    let project_sets = &sets[2..];
    for image in capture.images.all() {
        let range = gpu::full_range(image);
        // The last frame's projection read the reductions, its forward pass sampled the frame.
        gpu::image_barrier(ctx, cmd, image.handle, range, state::REWRITE, GENERAL_RW);
    }
    // One invocation per 4x4 block; the reductions only when a texel can use them
    // (capture_decode.comp).
    let levels = pending.levels;
    let frame_size = [pending.width.div_ceil(4), pending.height.div_ceil(4), 1];
    // The photometric model's decode only where the camera has one: lavapipe runs every side of a
    // branch, and the table and vignetting put 640x480 into 256² faces at 1.33-1.49x the copy
    // kernel against 1.14-1.30x without them (`arlight bench capture`, four runs each).
    let (decode, set) = if pending.photometric {
        (&capture.decode_photometric, sets[1])
    } else {
        (&capture.decode, sets[0])
    };
    decode.dispatch(ctx, cmd, set, &levels, frame_size);
    // The decoded frame, and the previous frame's accumulation writes, before the projection.
    gpu::compute_barrier(ctx, cmd);
    // The projection also writes the coverage cube's and the environment's level 0 where it
    // changes the accumulation (the pull pyramid's base: (L, 1) seen, (0, 0) not; and the seen
    // radiance; capture_project.comp).
    let touched = Faces::of(&pending.rects);
    face_write_barriers(ctx, cmd, &capture.coverage.cube, touched);
    face_write_barriers(ctx, cmd, &env.cube, touched);
    for r in &pending.rects {
        let push = ProjectPush {
            face: r.face,
            x0: r.x0,
            y0: r.y0,
            x1: r.x1,
            y1: r.y1,
            size: capture.size,
            max_level: pending.levels,
        };
        let set = project_sets[r.face as usize];
        capture.project.dispatch(ctx, cmd, set, &push, r.threads());
    }
    capture.counters_pending = true;
    // The decoded frame stays readable for the forward pass (the AR background).
    let decoded = &capture.images.decoded;
    let range = gpu::full_range(decoded);
    gpu::image_barrier(ctx, cmd, decoded.handle, range, GENERAL_RW, state::SAMPLED);
    if touched.is_empty() {
        return Faces::NONE;
    }
    gpu::compute_barrier(ctx, cmd);
    // Per face one region: the bands' footprints would overlap at the coarse levels.
    let bounds = face_bounds(&pending.rects);
    environment::record_mip_update_rects(ctx, cmd, &capture.coverage, &bounds);
    // One band of an unfinished face in turn (fill.rs); the projection wrote the seen texels.
    let plan = capture.fill_plan();
    face_write_barriers(ctx, cmd, &env.cube, Faces(plan.faces.0 & !touched.0));
    capture.record_fill(ctx, cmd, &plan.rects);
    Faces(plan.faces.0 | touched.0)
}

#[cfg(test)]
mod tests;
