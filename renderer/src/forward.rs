//! The forward pass: ONE render pass, one subpass, that draws the object lit by the IBL and the
//! background (the environment through the camera), tone-maps in the fragment shader and resolves
//! MSAA inside the pass.
//!
//! Tile-friendly by construction (what a mobile GPU keeps on chip): the MSAA colour and depth
//! attachments are TRANSIENT (lazily allocated memory where the device has it), cleared on load and
//! never stored (DONT_CARE); only the single-sample resolve target is written to memory. No extra
//! full-screen pass: exposure and Khronos PBR Neutral run per fragment before the resolve.

use crate::context::Context;
use crate::convolve::{Ibl, SpecularLookup};
use crate::environment::Environment;
use crate::gpu::{self, state, Bind, Buffer, Destroy, Image, ImageDesc, Shader};
use crate::model::{AlphaMode, Model, Texture};
use crate::shaders;
use crate::shadows::ShadowGpu;
use anyhow::Result;
use ash::vk;
use glam::{DAffine2, DVec2, Mat4, Vec3};

mod pipeline;
mod scene;

use pipeline::{create_pipeline, create_render_pass, PipelineSpec};
use scene::create_black_texture;

/// What the pass writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputFormat {
    /// Tone-mapped (PBR Neutral), sRGB-encoded 8-bit: what a display shows.
    Srgb8,
    /// The same in BGRA order: the swapchain format X11 and most desktop drivers offer.
    Bgra8Srgb,
    /// Linear exposure-scaled radiance in RGBA16F, no tone mapping (tests, HDR export).
    LinearHdr,
}

impl OutputFormat {
    pub fn vk_format(self) -> vk::Format {
        match self {
            OutputFormat::Srgb8 => vk::Format::R8G8B8A8_SRGB,
            OutputFormat::Bgra8Srgb => vk::Format::B8G8R8A8_SRGB,
            OutputFormat::LinearHdr => vk::Format::R16G16B16A16_SFLOAT,
        }
    }
}

/// A perspective camera looking at a target, +Y up.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    pub eye: Vec3,
    pub target: Vec3,
    /// Vertical field of view in degrees.
    pub vfov_deg: f32,
    pub near: f32,
    pub far: f32,
}

impl Camera {
    /// A phone held at about chest height, a little above the object and looking down at it, far
    /// enough for the object's bounding sphere to fill about 60% of the vertical field of view.
    pub fn framing(bounds_min: Vec3, bounds_max: Vec3) -> Camera {
        let centre = 0.5 * (bounds_min + bounds_max);
        let radius = (0.5 * (bounds_max - bounds_min).length()).max(1e-3);
        let vfov_deg = 60.0f32;
        let distance = radius / (0.3 * vfov_deg.to_radians()).tan();
        let dir = Vec3::new(0.0, 0.35, 1.0).normalize();
        Camera {
            eye: centre + dir * distance,
            target: centre,
            vfov_deg,
            near: distance * 0.05,
            far: distance * 20.0,
        }
    }

    /// Vulkan clip space: y down, depth in [0, 1].
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        use glam::camera::rh::{proj::vulkan, view};
        let view = view::look_at_mat4(self.eye, self.target, Vec3::Y);
        vulkan::perspective(self.vfov_deg.to_radians(), aspect, self.near, self.far) * view
    }
}

/// std140 twin of `Frame` in shaders-glsl/frame.glsl (booleans as 0/1 integers, as GLSL reads them).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct FrameUniforms {
    pub view_proj: [[f32; 4]; 4],
    pub inv_view_proj: [[f32; 4]; 4],
    pub camera_pos: [f32; 4],
    /// How the specular cube array is read (`Ibl::specular_lookup`).
    pub specular: SpecularLookup,
    pub exposure: f32,
    /// 1: tone map (an 8-bit sRGB target), 0: linear HDR.
    pub tone_map: u32,
    /// 1: base colour only, no IBL (the benchmarks' baseline).
    pub unlit: u32,
    /// 1: McGuire et al. 2013's diffuse, the environment's lowest level (at `mcguire_lod`).
    pub mcguire_diffuse: u32,
    pub mcguire_lod: f32,
    /// 1: the camera frame behind the object (an AR session), 0: the environment cube.
    pub camera_background: u32,
    pub _pad: [u32; 2],
    /// Rows of the affine map from the target's uv (where `view_proj` puts a background
    /// direction) to the camera frame's uv: `camera_uv_rows`. The identity on the desktop, whose
    /// camera frame is the target's picture; on a phone, the sensor's image turned and cropped
    /// to the display.
    pub camera_uv: [[f32; 4]; 2],
}

impl FrameUniforms {
    pub fn new(
        camera: &Camera,
        aspect: f32,
        exposure: f32,
        specular: SpecularLookup,
        format: OutputFormat,
    ) -> Self {
        let vp = camera.view_proj(aspect);
        FrameUniforms {
            view_proj: vp.to_cols_array_2d(),
            inv_view_proj: vp.inverse().to_cols_array_2d(),
            camera_pos: [camera.eye.x, camera.eye.y, camera.eye.z, 1.0],
            specular,
            exposure,
            tone_map: (format != OutputFormat::LinearHdr) as u32,
            unlit: 0,
            mcguire_diffuse: 0,
            mcguire_lod: 0.0,
            camera_background: 0,
            _pad: [0; 2],
            camera_uv: camera_uv_rows(&DAffine2::IDENTITY),
        }
    }
}

/// `FrameUniforms::camera_uv` for the map `m` (target uv → camera-frame uv): row k is
/// (m's k-th output from u, from v, the offset, unused), as background.glsl applies it.
pub fn camera_uv_rows(m: &DAffine2) -> [[f32; 4]; 2] {
    let (a, t) = (m.matrix2, m.translation);
    [
        [a.x_axis.x as f32, a.y_axis.x as f32, t.x as f32, 0.0],
        [a.x_axis.y as f32, a.y_axis.y as f32, t.y as f32, 0.0],
    ]
}

/// The camera-frame texel the background shows at target uv `uv`, for a `width` x `height`
/// camera frame: the float64 twin of background.glsl's lookup (map, then the texel under the uv,
/// clamped to the frame; the uv of a pixel centre is (x + 0.5) / target width).
pub fn background_texel(m: &DAffine2, uv: DVec2, width: u32, height: u32) -> (u32, u32) {
    let c = m.transform_point2(uv) * DVec2::new(width as f64, height as f64);
    let texel = |v: f64, n: u32| (v.max(0.0) as u32).min(n - 1);
    (texel(c.x, width), texel(c.y, height))
}

/// The stages of the forward pass's pipelines: the object's, the background's and the shadow
/// catcher's (one pipeline layout for all).
pub const GRAPHICS_STAGES: [&Shader; 5] = [
    &shaders::FORWARD_VERT,
    &shaders::FORWARD_FRAG,
    &shaders::BACKGROUND_VERT,
    &shaders::BACKGROUND_FRAG,
    &shaders::BACKGROUND_SHADOW_FRAG,
];

const SAMPLED: vk::DescriptorType = vk::DescriptorType::COMBINED_IMAGE_SAMPLER;
const UNIFORM: vk::DescriptorType = vk::DescriptorType::UNIFORM_BUFFER;
const STORAGE: vk::DescriptorType = vk::DescriptorType::STORAGE_BUFFER;

/// The forward pass's descriptor sets: 0 the frame (uniforms, environment, irradiance, the two
/// specular arrays, DFG, camera frame, the split sum's irradiance weight), 1 a material (five
/// textures, their uv matrices), 2 the shadow (spheres, lights, ground texture). Checked against
/// GRAPHICS_STAGES' reflection.
pub const SET_LAYOUTS: (
    [vk::DescriptorType; 8],
    [vk::DescriptorType; 6],
    [vk::DescriptorType; 3],
) = (
    [
        UNIFORM, SAMPLED, SAMPLED, SAMPLED, SAMPLED, SAMPLED, SAMPLED, SAMPLED,
    ],
    [SAMPLED, SAMPLED, SAMPLED, SAMPLED, SAMPLED, UNIFORM],
    [STORAGE, STORAGE, SAMPLED],
);

/// Push constants of forward.frag (`Material`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct MaterialPush {
    base_color: [f32; 4],
    emissive_normal_scale: [f32; 4],
    metal_rough_occ_cutoff: [f32; 4],
    flags: u32,
}

/// Attachments and framebuffer of one output size.
pub struct Target {
    pub format: OutputFormat,
    pub extent: vk::Extent2D,
    pub samples: vk::SampleCountFlags,
    /// The single-sample image the pass resolves into (and the only one stored): owned by the
    /// target (headless runs, read back), or a swapchain image (`Target::for_image`).
    pub output: Option<Image>,
    pub output_handle: vk::Image,
    msaa: Option<Image>,
    depth: Image,
    framebuffer: vk::Framebuffer,
}

pub struct ForwardPass {
    pub render_pass: vk::RenderPass,
    pub samples: vk::SampleCountFlags,
    pub format: OutputFormat,
    depth_format: vk::Format,
    frame_layout: vk::DescriptorSetLayout,
    material_layout: vk::DescriptorSetLayout,
    /// Set 2: the shadow catcher's header, cells and ground shadow texture
    /// (`shadows::ShadowGpu`).
    pub shadow_layout: vk::DescriptorSetLayout,
    pipeline_layout: vk::PipelineLayout,
    /// Indexed by (double_sided as usize) + 2 * (blend as usize).
    object_pipelines: [vk::Pipeline; 4],
    background_pipeline: vk::Pipeline,
    /// The background with the shadow catcher (`background_shadow.frag`, set 2 bound).
    shadowed_background_pipeline: vk::Pipeline,
    frame_buffer: Buffer,
    frame_set: vk::DescriptorSet,
    no_camera: Image,
    camera_sampler: vk::Sampler,
}

/// The model's geometry, textures and material descriptor sets on the GPU.
pub struct SceneGpu {
    vertices: Buffer,
    indices: Buffer,
    textures: Vec<Image>,
    defaults: [Image; 2], // white, flat normal
    /// One per distinct glTF sampler the materials use.
    samplers: Vec<vk::Sampler>,
    /// Per material: its texture slots' uv matrices and coordinate sets (forward.frag set 1, binding 5).
    texcoords: Vec<Buffer>,
    material_sets: Vec<vk::DescriptorSet>,
    draws: Vec<Draw>,
}

struct Draw {
    first_index: u32,
    index_count: u32,
    material: usize,
    push: MaterialPush,
    double_sided: bool,
    blend: bool,
}

/// 4x MSAA where the device supports it for both colour and depth, else the most it has below.
pub fn choose_samples(ctx: &Context) -> vk::SampleCountFlags {
    let l = &ctx.properties.limits;
    let both = l.framebuffer_color_sample_counts & l.framebuffer_depth_sample_counts;
    [vk::SampleCountFlags::TYPE_4, vk::SampleCountFlags::TYPE_2]
        .into_iter()
        .find(|s| both.contains(*s))
        .unwrap_or(vk::SampleCountFlags::TYPE_1)
}

fn choose_depth_format(ctx: &Context) -> vk::Format {
    for f in [
        vk::Format::D32_SFLOAT,
        vk::Format::X8_D24_UNORM_PACK32,
        vk::Format::D16_UNORM,
    ] {
        let p = unsafe {
            ctx.instance
                .get_physical_device_format_properties(ctx.physical_device, f)
        };
        if p.optimal_tiling_features
            .contains(vk::FormatFeatureFlags::DEPTH_STENCIL_ATTACHMENT)
        {
            return f;
        }
    }
    vk::Format::D16_UNORM // mandatory (Vulkan spec 34.3, required format support)
}

impl ForwardPass {
    /// `final_layout`: TRANSFER_SRC_OPTIMAL for readback, PRESENT_SRC_KHR for a swapchain.
    /// `camera_frame`: the view of an image (RGBA, SHADER_READ_ONLY_OPTIMAL when the pass runs)
    /// holding the camera frame for AR sessions (`capture::Capture::decoded`), shown behind the
    /// object when `FrameUniforms::camera_background` asks for it; it must outlive the pass (or
    /// be replaced first, `bind_camera_frame`).
    pub fn new(
        ctx: &Context,
        format: OutputFormat,
        final_layout: vk::ImageLayout,
        env: &Environment,
        ibl: &Ibl,
        camera_frame: Option<vk::ImageView>,
    ) -> Result<ForwardPass> {
        let d = &ctx.device;
        let samples = choose_samples(ctx);
        let depth_format = choose_depth_format(ctx);
        let render_pass =
            create_render_pass(ctx, format.vk_format(), depth_format, samples, final_layout)?;
        let render_pass = gpu::guard(ctx, render_pass);
        use vk::DescriptorType as D;
        let fs = vk::ShaderStageFlags::FRAGMENT;
        let vs_fs = vk::ShaderStageFlags::VERTEX | fs;
        let layout = |bindings: &[D], stages| {
            let l = gpu::create_set_layout(ctx, bindings, stages)?;
            Ok::<_, anyhow::Error>(gpu::guard(ctx, l))
        };
        // Sets 0 (frame), 1 (material), 2 (shadow), checked against what the stages declare.
        let (frame_set, material_set, shadow_set) = SET_LAYOUTS;
        let stages = GRAPHICS_STAGES;
        let push_bytes = std::mem::size_of::<MaterialPush>() as u32;
        gpu::check_graphics_layout(
            &stages,
            &[&frame_set, &material_set, &shadow_set],
            push_bytes,
        )?;
        let frame_layout = layout(&frame_set, vs_fs)?;
        let material_layout = layout(&material_set, fs)?;
        let shadow_layout = layout(&shadow_set, fs)?;
        let mut set_layouts = vec![*frame_layout, *material_layout, *shadow_layout];
        // The census's counters are set 3 (census::GRAPHICS_SET) when it runs.
        set_layouts.extend(ctx.census.as_ref().map(|c| c.set_layout));
        let ranges = [vk::PushConstantRange {
            stage_flags: fs,
            offset: 0,
            size: push_bytes,
        }];
        ctx.creating("the forward pipeline layout")?;
        let pipeline_layout = unsafe {
            d.create_pipeline_layout(
                &vk::PipelineLayoutCreateInfo::default()
                    .set_layouts(&set_layouts)
                    .push_constant_ranges(&ranges),
                None,
            )?
        };
        let pipeline_layout = gpu::guard(ctx, pipeline_layout);
        // Only needed while the pipelines are created: the guard frees them on every path.
        let mut modules = gpu::guard(ctx, Vec::new());
        for shader in stages {
            modules.push(gpu::shader_module(ctx, shader)?);
        }
        let pipeline = |spec: &PipelineSpec| {
            let p = create_pipeline(ctx, *render_pass, *pipeline_layout, samples, spec)?;
            Ok::<_, anyhow::Error>(gpu::guard(ctx, p))
        };
        let mut object_pipelines = gpu::guard(ctx, [vk::Pipeline::null(); 4]);
        for i in 0..4 {
            let spec = PipelineSpec {
                vert: modules[0],
                frag: modules[1],
                vertex_input: true,
                cull: if i & 1 == 1 {
                    vk::CullModeFlags::NONE
                } else {
                    vk::CullModeFlags::BACK
                },
                blend: i & 2 == 2,
                // Blended primitives keep writing depth: without sorting, a double-sided blended
                // mesh (the shipped bunny is one) would otherwise show its back faces through its
                // front faces wherever they happen to be drawn later.
                depth_write: true,
                depth_compare: vk::CompareOp::LESS,
            };
            object_pipelines[i] = pipeline(&spec)?.keep();
        }
        let background = PipelineSpec {
            vert: modules[2],
            frag: modules[3],
            vertex_input: false,
            cull: vk::CullModeFlags::NONE,
            blend: false,
            depth_write: false,
            depth_compare: vk::CompareOp::LESS_OR_EQUAL,
        };
        let background_pipeline = pipeline(&background)?;
        // The same triangle with the shadow catcher: the ground's shadow darkens the background
        // where the pixel's ray meets the ground.
        let shadowed_background_pipeline = pipeline(&PipelineSpec {
            frag: modules[4],
            ..background
        })?;
        drop(modules);
        let frame_buffer = gpu::create_buffer(
            ctx,
            std::mem::size_of::<FrameUniforms>() as u64,
            vk::BufferUsageFlags::UNIFORM_BUFFER,
            gpu_allocator::MemoryLocation::CpuToGpu,
            "frame uniforms",
        )?;
        let frame_buffer = gpu::guard(ctx, frame_buffer);
        // Without a camera frame the binding still needs an image: 1x1 black, kept for
        // `bind_camera_frame(None)`.
        let no_camera = gpu::guard(ctx, create_black_texture(ctx)?);
        let camera_view = camera_frame.unwrap_or(no_camera.view);
        let camera_sampler = gpu::create_sampler(
            ctx,
            vk::SamplerAddressMode::CLAMP_TO_EDGE,
            0.0,
            "camera frame",
        )?;
        let camera_sampler = gpu::guard(ctx, camera_sampler);
        let frame_set = gpu::allocate_set(
            ctx,
            *frame_layout,
            &[
                Bind::UniformBuffer(frame_buffer.handle),
                Bind::Sampled(env.cube.view, env.sampler),
                Bind::Sampled(ibl.irradiance.view, ibl.sampler),
                Bind::Sampled(ibl.specular.view, ibl.sampler),
                Bind::Sampled(ibl.dfg.view, ibl.sampler),
                Bind::Sampled(camera_view, *camera_sampler),
                Bind::Sampled(ibl.specular_wide_view(), ibl.sampler),
                Bind::Sampled(ibl.split_weight.view, ibl.sampler),
            ],
        )?;
        ctx.name(*render_pass, "forward pass");
        ctx.name(*pipeline_layout, "forward pass");
        ctx.name(*frame_layout, "forward frame (set 0)");
        ctx.name(*material_layout, "forward material (set 1)");
        ctx.name(*shadow_layout, "forward shadow (set 2)");
        ctx.name(frame_set, "forward frame");
        for (i, &p) in object_pipelines.iter().enumerate() {
            let name = [
                "object",
                "object, double-sided",
                "object, blended",
                "object, blended, double-sided",
            ][i];
            ctx.name(p, name);
        }
        ctx.name(*background_pipeline, "background");
        ctx.name(
            *shadowed_background_pipeline,
            "background with the shadow catcher",
        );
        Ok(ForwardPass {
            samples,
            format,
            depth_format,
            frame_set,
            camera_sampler: camera_sampler.keep(),
            no_camera: no_camera.keep(),
            frame_buffer: frame_buffer.keep(),
            shadowed_background_pipeline: shadowed_background_pipeline.keep(),
            background_pipeline: background_pipeline.keep(),
            object_pipelines: object_pipelines.keep(),
            pipeline_layout: pipeline_layout.keep(),
            shadow_layout: shadow_layout.keep(),
            material_layout: material_layout.keep(),
            frame_layout: frame_layout.keep(),
            render_pass: render_pass.keep(),
        })
    }
}

impl ForwardPass {
    /// Binds another camera frame (same requirements as `new`'s), or the black image for `None`:
    /// for an app whose capture stage, and so its decoded image, starts or changes size after the
    /// pass was made. No submitted frame that uses the pass may still be pending.
    pub fn bind_camera_frame(&mut self, ctx: &Context, camera_frame: Option<vk::ImageView>) {
        let info = [vk::DescriptorImageInfo {
            sampler: self.camera_sampler,
            image_view: camera_frame.unwrap_or(self.no_camera.view),
            image_layout: vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
        }];
        let write = vk::WriteDescriptorSet::default()
            .dst_set(self.frame_set)
            .dst_binding(5)
            .descriptor_type(vk::DescriptorType::COMBINED_IMAGE_SAMPLER)
            .image_info(&info);
        // SAFETY: binding 5 of the frame set is the camera frame's (see `new`); the caller
        // guarantees that no pending command buffer uses the set.
        unsafe { ctx.device.update_descriptor_sets(&[write], &[]) };
    }
}

impl Destroy for ForwardPass {
    unsafe fn destroy(self, ctx: &Context) {
        self.frame_set.destroy(ctx);
        self.camera_sampler.destroy(ctx);
        self.no_camera.destroy(ctx);
        self.frame_buffer.destroy(ctx);
        self.shadowed_background_pipeline.destroy(ctx);
        self.background_pipeline.destroy(ctx);
        self.object_pipelines.destroy(ctx);
        self.pipeline_layout.destroy(ctx);
        self.shadow_layout.destroy(ctx);
        self.material_layout.destroy(ctx);
        self.frame_layout.destroy(ctx);
        self.render_pass.destroy(ctx);
    }
}

impl Target {
    /// Attachments for `pass` at `width` x `height`; the output can be copied out (TRANSFER_SRC).
    pub fn new(ctx: &Context, pass: &ForwardPass, width: u32, height: u32) -> Result<Target> {
        let output = gpu::create_image(
            ctx,
            &ImageDesc::new_2d(
                "forward output",
                pass.format.vk_format(),
                width,
                height,
                vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC,
            ),
        )?;
        let output = gpu::guard(ctx, output);
        let mut t = Self::with_output(ctx, pass, output.handle, output.view, width, height)?;
        t.output = Some(output.keep());
        Ok(t)
    }

    /// Attachments for `pass` resolving into an image the caller owns (a swapchain image, of the
    /// pass's format, `width` x `height`); the target does not free it.
    pub fn for_image(
        ctx: &Context,
        pass: &ForwardPass,
        image: vk::Image,
        view: vk::ImageView,
        width: u32,
        height: u32,
    ) -> Result<Target> {
        Self::with_output(ctx, pass, image, view, width, height)
    }

    fn with_output(
        ctx: &Context,
        pass: &ForwardPass,
        output_handle: vk::Image,
        output_view: vk::ImageView,
        width: u32,
        height: u32,
    ) -> Result<Target> {
        let extent = vk::Extent2D { width, height };
        let transient = vk::ImageUsageFlags::TRANSIENT_ATTACHMENT;
        let msaa = if pass.samples != vk::SampleCountFlags::TYPE_1 {
            let mut desc = ImageDesc::new_2d(
                "forward msaa colour",
                pass.format.vk_format(),
                width,
                height,
                vk::ImageUsageFlags::COLOR_ATTACHMENT | transient,
            );
            desc.samples = pass.samples;
            Some(gpu::create_image(ctx, &desc)?)
        } else {
            None
        };
        let msaa = gpu::guard(ctx, msaa);
        let mut depth_desc = ImageDesc::new_2d(
            "forward depth",
            pass.depth_format,
            width,
            height,
            vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT | transient,
        );
        depth_desc.samples = pass.samples;
        let depth = gpu::guard(ctx, gpu::create_image(ctx, &depth_desc)?);
        let views: Vec<vk::ImageView> = match &*msaa {
            Some(m) => vec![m.view, depth.view, output_view],
            None => vec![output_view, depth.view],
        };
        ctx.creating("forward target")?;
        let framebuffer = unsafe {
            ctx.device.create_framebuffer(
                &vk::FramebufferCreateInfo::default()
                    .render_pass(pass.render_pass)
                    .attachments(&views)
                    .width(width)
                    .height(height)
                    .layers(1),
                None,
            )?
        };
        ctx.name(framebuffer, "forward target");
        Ok(Target {
            format: pass.format,
            extent,
            samples: pass.samples,
            output: None,
            output_handle,
            msaa: msaa.keep(),
            depth: depth.keep(),
            framebuffer,
        })
    }
}

impl Destroy for Target {
    unsafe fn destroy(self, ctx: &Context) {
        self.framebuffer.destroy(ctx);
        self.output.destroy(ctx);
        self.msaa.destroy(ctx);
        self.depth.destroy(ctx);
    }
}

impl Target {
    pub fn aspect(&self) -> f32 {
        self.extent.width as f32 / self.extent.height.max(1) as f32
    }
}

/// Records the forward pass: opaque and masked primitives, then the background at the far plane
/// (only where nothing was drawn: early depth rejects the rest), then blended primitives.
pub fn record_forward(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    pass: &mut ForwardPass,
    target: &Target,
    scene: &SceneGpu,
    shadows: Option<&mut ShadowGpu>,
    frame: &FrameUniforms,
) -> Result<()> {
    gpu::write_buffer(&mut pass.frame_buffer, std::slice::from_ref(frame))?;
    // The shadow catcher is drawn only when some cell lists a sphere.
    let shadow = match shadows {
        Some(s) if s.active => Some(s.set(ctx, pass.shadow_layout)?),
        _ => None,
    };
    let d = &ctx.device;
    let clear = [
        vk::ClearValue {
            color: vk::ClearColorValue {
                float32: [0.0, 0.0, 0.0, 1.0],
            },
        },
        vk::ClearValue {
            depth_stencil: vk::ClearDepthStencilValue {
                depth: 1.0,
                stencil: 0,
            },
        },
        vk::ClearValue {
            color: vk::ClearColorValue { float32: [0.0; 4] },
        },
    ];
    let area = vk::Rect2D {
        offset: vk::Offset2D::default(),
        extent: target.extent,
    };
    let begin = vk::RenderPassBeginInfo::default()
        .render_pass(pass.render_pass)
        .framebuffer(target.framebuffer)
        .render_area(area)
        .clear_values(&clear);
    let viewport = vk::Viewport {
        x: 0.0,
        y: 0.0,
        width: target.extent.width as f32,
        height: target.extent.height as f32,
        min_depth: 0.0,
        max_depth: 1.0,
    };
    unsafe {
        d.cmd_begin_render_pass(cmd, &begin, vk::SubpassContents::INLINE);
        d.cmd_set_viewport(cmd, 0, &[viewport]);
        d.cmd_set_scissor(cmd, 0, &[area]);
        d.cmd_bind_descriptor_sets(
            cmd,
            vk::PipelineBindPoint::GRAPHICS,
            pass.pipeline_layout,
            0,
            &[pass.frame_set],
            &[],
        );
        d.cmd_bind_vertex_buffers(cmd, 0, &[scene.vertices.handle], &[0]);
        d.cmd_bind_index_buffer(cmd, scene.indices.handle, 0, vk::IndexType::UINT32);
        // With the census, each draw counts under its vertex and fragment shaders.
        let census = |vert: &'static gpu::Shader, frag: &'static gpu::Shader| {
            let point = vk::PipelineBindPoint::GRAPHICS;
            gpu::bind_census(ctx, cmd, point, pass.pipeline_layout, [vert, frag]);
        };
        let draw = |dr: &Draw| {
            let p = pass.object_pipelines[dr.double_sided as usize + 2 * dr.blend as usize];
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, p);
            census(&shaders::FORWARD_VERT, &shaders::FORWARD_FRAG);
            d.cmd_bind_descriptor_sets(
                cmd,
                vk::PipelineBindPoint::GRAPHICS,
                pass.pipeline_layout,
                1,
                &[scene.material_sets[dr.material]],
                &[],
            );
            d.cmd_push_constants(
                cmd,
                pass.pipeline_layout,
                vk::ShaderStageFlags::FRAGMENT,
                0,
                bytemuck::bytes_of(&dr.push),
            );
            d.cmd_draw_indexed(cmd, dr.index_count, 1, dr.first_index, 0, 0);
        };
        for dr in scene.draws.iter().filter(|dr| !dr.blend) {
            draw(dr);
        }
        // The background after the opaque object (early depth rejects what the object hides),
        // with the ground's shadow when there is one.
        let background = match shadow {
            Some(set) => {
                census(&shaders::BACKGROUND_VERT, &shaders::BACKGROUND_SHADOW_FRAG);
                d.cmd_bind_descriptor_sets(
                    cmd,
                    vk::PipelineBindPoint::GRAPHICS,
                    pass.pipeline_layout,
                    2,
                    &[set],
                    &[],
                );
                pass.shadowed_background_pipeline
            }
            None => {
                census(&shaders::BACKGROUND_VERT, &shaders::BACKGROUND_FRAG);
                pass.background_pipeline
            }
        };
        d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, background);
        d.cmd_draw(cmd, 3, 1, 0, 0);
        for dr in scene.draws.iter().filter(|dr| dr.blend) {
            draw(dr);
        }
        d.cmd_end_render_pass(cmd);
    }
    Ok(())
}

/// Records the copy of the target's output (TRANSFER_SRC_OPTIMAL after the pass) into `buffer`.
pub fn record_readback(ctx: &Context, cmd: vk::CommandBuffer, target: &Target, buffer: &Buffer) {
    let region = gpu::layers_copy(target.extent, 0, (0, 1), 0);
    gpu::record_copy_to_buffer(ctx, cmd, target.output_handle, region, buffer);
    gpu::compute_to_host_barrier(ctx, cmd);
}

/// Bytes per pixel of the output format.
pub fn output_pixel_bytes(format: OutputFormat) -> u64 {
    match format {
        OutputFormat::Srgb8 | OutputFormat::Bgra8Srgb => 4,
        OutputFormat::LinearHdr => 8,
    }
}
