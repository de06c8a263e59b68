//! The forward pass: ONE render pass, one subpass, that draws the object lit by the IBL and the
//! background (the environment through the camera), tone-maps in the fragment shader and resolves
//! MSAA inside the pass.
//!
//! Tile-friendly by construction (what a mobile GPU keeps on chip): the MSAA colour and depth
//! attachments are TRANSIENT (lazily allocated memory where the device has it), cleared on load and
//! never stored (DONT_CARE); only the single-sample resolve target is written to memory. No extra
//! full-screen pass: exposure and Khronos PBR Neutral run per fragment before the resolve.

use crate::context::Context;
use crate::convolve::Ibl;
use crate::environment::Environment;
use crate::gpu::{self, state, Bind, Buffer, Image, ImageDesc};
use crate::model::{AlphaMode, Model, Texture, Vertex};
use crate::shaders;
use crate::shadows::ShadowGpu;
use anyhow::{Context as _, Result};
use ash::vk;
use glam::{Mat4, Vec3};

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

/// std140 twin of `Frame` in shaders-glsl/frame.glsl.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct FrameUniforms {
    pub view_proj: [[f32; 4]; 4],
    pub inv_view_proj: [[f32; 4]; 4],
    pub camera_pos: [f32; 4],
    /// x exposure, y specular max LOD, z tone map (1) or linear (0), w unlit (1: base colour only,
    /// the benchmarks' baseline).
    pub params: [f32; 4],
    /// x: 0 = the irradiance cube, 1 = McGuire et al. 2013's lowest environment level (y: its LOD).
    pub diffuse: [f32; 4],
    /// x: 0 = the environment cube behind the object, 1 = the camera frame (an AR session).
    pub background: [f32; 4],
}

impl FrameUniforms {
    pub fn new(
        camera: &Camera,
        aspect: f32,
        exposure: f32,
        specular_max_lod: f32,
        format: OutputFormat,
    ) -> Self {
        let vp = camera.view_proj(aspect);
        FrameUniforms {
            view_proj: vp.to_cols_array_2d(),
            inv_view_proj: vp.inverse().to_cols_array_2d(),
            camera_pos: [camera.eye.x, camera.eye.y, camera.eye.z, 1.0],
            params: [
                exposure,
                specular_max_lod,
                if format != OutputFormat::LinearHdr {
                    1.0
                } else {
                    0.0
                },
                0.0,
            ],
            diffuse: [0.0; 4],
            background: [0.0; 4],
        }
    }
}

/// Push constants of forward.frag (`Material`).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
struct MaterialPush {
    base_color: [f32; 4],
    emissive_normal_scale: [f32; 4],
    metal_rough_occ_cutoff: [f32; 4],
    flags: u32,
    _pad: [u32; 3],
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
    /// Set 2: the shadow catcher's spheres and cells (`shadows::ShadowGpu`).
    pub shadow_layout: vk::DescriptorSetLayout,
    pipeline_layout: vk::PipelineLayout,
    /// Indexed by (double_sided as usize) + 2 * (blend as usize).
    object_pipelines: [vk::Pipeline; 4],
    background_pipeline: vk::Pipeline,
    ground_pipeline: vk::Pipeline,
    frame_buffer: Buffer,
    frame_set: vk::DescriptorSet,
    no_camera: Option<Image>,
    camera_sampler: vk::Sampler,
}

/// The model's geometry, textures and material descriptor sets on the GPU.
pub struct SceneGpu {
    vertices: Buffer,
    indices: Buffer,
    textures: Vec<Image>,
    defaults: [Image; 2], // white, flat normal
    sampler: vk::Sampler,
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
    /// object when `FrameUniforms::background` asks for it; it must outlive the pass.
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
        use vk::DescriptorType as D;
        let fs = vk::ShaderStageFlags::FRAGMENT;
        let frame_layout = gpu::create_set_layout(
            ctx,
            &[
                D::UNIFORM_BUFFER,
                D::COMBINED_IMAGE_SAMPLER,
                D::COMBINED_IMAGE_SAMPLER,
                D::COMBINED_IMAGE_SAMPLER,
                D::COMBINED_IMAGE_SAMPLER,
                D::COMBINED_IMAGE_SAMPLER,
            ],
            vk::ShaderStageFlags::VERTEX | fs,
        )?;
        let material_layout = gpu::create_set_layout(ctx, &[D::COMBINED_IMAGE_SAMPLER; 5], fs)?;
        let shadow_layout = gpu::create_set_layout(
            ctx,
            &[D::STORAGE_BUFFER; 2],
            vk::ShaderStageFlags::VERTEX | fs,
        )?;
        let set_layouts = [frame_layout, material_layout, shadow_layout];
        let ranges = [vk::PushConstantRange {
            stage_flags: fs,
            offset: 0,
            size: std::mem::size_of::<MaterialPush>() as u32,
        }];
        let pipeline_layout = unsafe {
            d.create_pipeline_layout(
                &vk::PipelineLayoutCreateInfo::default()
                    .set_layouts(&set_layouts)
                    .push_constant_ranges(&ranges),
                None,
            )?
        };
        let modules = [
            gpu::shader_module(ctx, shaders::FORWARD_VERT, "forward.vert")?,
            gpu::shader_module(ctx, shaders::FORWARD_FRAG, "forward.frag")?,
            gpu::shader_module(ctx, shaders::BACKGROUND_VERT, "background.vert")?,
            gpu::shader_module(ctx, shaders::BACKGROUND_FRAG, "background.frag")?,
            gpu::shader_module(ctx, shaders::GROUND_VERT, "ground.vert")?,
            gpu::shader_module(ctx, shaders::GROUND_FRAG, "ground.frag")?,
        ];
        let mut object_pipelines = [vk::Pipeline::null(); 4];
        for (i, p) in object_pipelines.iter_mut().enumerate() {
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
            *p = create_pipeline(ctx, render_pass, pipeline_layout, samples, &spec)?;
        }
        let background_pipeline = create_pipeline(
            ctx,
            render_pass,
            pipeline_layout,
            samples,
            &PipelineSpec {
                vert: modules[2],
                frag: modules[3],
                vertex_input: false,
                cull: vk::CullModeFlags::NONE,
                blend: false,
                depth_write: false,
                depth_compare: vk::CompareOp::LESS_OR_EQUAL,
            },
        )?;
        // The shadow catcher: real depth (the object occludes it, it occludes the background),
        // back faces culled (a camera under the ground sees no catcher).
        let ground_pipeline = create_pipeline(
            ctx,
            render_pass,
            pipeline_layout,
            samples,
            &PipelineSpec {
                vert: modules[4],
                frag: modules[5],
                vertex_input: false,
                cull: vk::CullModeFlags::BACK,
                blend: false,
                depth_write: true,
                depth_compare: vk::CompareOp::LESS,
            },
        )?;
        for m in modules {
            unsafe { d.destroy_shader_module(m, None) };
        }
        let frame_buffer = gpu::create_buffer(
            ctx,
            std::mem::size_of::<FrameUniforms>() as u64,
            vk::BufferUsageFlags::UNIFORM_BUFFER,
            gpu_allocator::MemoryLocation::CpuToGpu,
            "frame uniforms",
        )?;
        // Without a camera frame the binding still needs an image: 1x1 black.
        let no_camera = match camera_frame {
            Some(_) => None,
            None => Some(create_black_texture(ctx)?),
        };
        let camera_view = camera_frame.unwrap_or_else(|| no_camera.as_ref().unwrap().view);
        let camera_sampler = gpu::create_sampler(
            ctx,
            vk::SamplerAddressMode::CLAMP_TO_EDGE,
            0.0,
            "camera frame",
        )?;
        let frame_set = gpu::allocate_set(
            ctx,
            frame_layout,
            &[
                Bind::UniformBuffer(frame_buffer.handle),
                Bind::Sampled(env.cube.view, env.sampler),
                Bind::Sampled(ibl.irradiance.view, ibl.sampler),
                Bind::Sampled(ibl.specular.view, ibl.sampler),
                Bind::Sampled(ibl.dfg.view, ibl.sampler),
                Bind::Sampled(camera_view, camera_sampler),
            ],
        )?;
        ctx.name(render_pass, "forward pass");
        Ok(ForwardPass {
            render_pass,
            samples,
            format,
            depth_format,
            frame_layout,
            material_layout,
            shadow_layout,
            pipeline_layout,
            object_pipelines,
            background_pipeline,
            ground_pipeline,
            frame_buffer,
            frame_set,
            no_camera,
            camera_sampler,
        })
    }

    pub fn destroy(self, ctx: &Context) {
        let d = &ctx.device;
        gpu::free_set(ctx, self.frame_set);
        gpu::destroy_buffer(ctx, self.frame_buffer);
        if let Some(i) = self.no_camera {
            gpu::destroy_image(ctx, i);
        }
        unsafe { d.destroy_sampler(self.camera_sampler, None) };
        unsafe {
            for p in self.object_pipelines {
                d.destroy_pipeline(p, None);
            }
            d.destroy_pipeline(self.background_pipeline, None);
            d.destroy_pipeline(self.ground_pipeline, None);
            d.destroy_descriptor_set_layout(self.shadow_layout, None);
            d.destroy_pipeline_layout(self.pipeline_layout, None);
            d.destroy_descriptor_set_layout(self.frame_layout, None);
            d.destroy_descriptor_set_layout(self.material_layout, None);
            d.destroy_render_pass(self.render_pass, None);
        }
    }
}

fn create_render_pass(
    ctx: &Context,
    color_format: vk::Format,
    depth_format: vk::Format,
    samples: vk::SampleCountFlags,
    final_layout: vk::ImageLayout,
) -> Result<vk::RenderPass> {
    let msaa = samples != vk::SampleCountFlags::TYPE_1;
    let color = vk::AttachmentDescription::default()
        .format(color_format)
        .samples(samples)
        .load_op(vk::AttachmentLoadOp::CLEAR)
        // The multisampled colour never leaves tile memory: only its resolve is stored.
        .store_op(if msaa {
            vk::AttachmentStoreOp::DONT_CARE
        } else {
            vk::AttachmentStoreOp::STORE
        })
        .stencil_load_op(vk::AttachmentLoadOp::DONT_CARE)
        .stencil_store_op(vk::AttachmentStoreOp::DONT_CARE)
        .initial_layout(vk::ImageLayout::UNDEFINED)
        .final_layout(if msaa {
            vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL
        } else {
            final_layout
        });
    let depth = vk::AttachmentDescription::default()
        .format(depth_format)
        .samples(samples)
        .load_op(vk::AttachmentLoadOp::CLEAR)
        .store_op(vk::AttachmentStoreOp::DONT_CARE)
        .stencil_load_op(vk::AttachmentLoadOp::DONT_CARE)
        .stencil_store_op(vk::AttachmentStoreOp::DONT_CARE)
        .initial_layout(vk::ImageLayout::UNDEFINED)
        .final_layout(vk::ImageLayout::DEPTH_STENCIL_ATTACHMENT_OPTIMAL);
    let resolve = vk::AttachmentDescription::default()
        .format(color_format)
        .samples(vk::SampleCountFlags::TYPE_1)
        .load_op(vk::AttachmentLoadOp::DONT_CARE)
        .store_op(vk::AttachmentStoreOp::STORE)
        .stencil_load_op(vk::AttachmentLoadOp::DONT_CARE)
        .stencil_store_op(vk::AttachmentStoreOp::DONT_CARE)
        .initial_layout(vk::ImageLayout::UNDEFINED)
        .final_layout(final_layout);
    let color_ref = [vk::AttachmentReference {
        attachment: 0,
        layout: vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
    }];
    let depth_ref = vk::AttachmentReference {
        attachment: 1,
        layout: vk::ImageLayout::DEPTH_STENCIL_ATTACHMENT_OPTIMAL,
    };
    let resolve_ref = [vk::AttachmentReference {
        attachment: 2,
        layout: vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
    }];
    let mut subpass = vk::SubpassDescription::default()
        .pipeline_bind_point(vk::PipelineBindPoint::GRAPHICS)
        .color_attachments(&color_ref)
        .depth_stencil_attachment(&depth_ref);
    if msaa {
        subpass = subpass.resolve_attachments(&resolve_ref);
    }
    let attachment_stages = vk::PipelineStageFlags::COLOR_ATTACHMENT_OUTPUT
        | vk::PipelineStageFlags::EARLY_FRAGMENT_TESTS
        | vk::PipelineStageFlags::LATE_FRAGMENT_TESTS;
    let attachment_writes =
        vk::AccessFlags::COLOR_ATTACHMENT_WRITE | vk::AccessFlags::DEPTH_STENCIL_ATTACHMENT_WRITE;
    let dependencies = [
        // Earlier use of the attachments (the previous frame, a readback copy, presentation) before
        // this pass clears and writes them.
        vk::SubpassDependency::default()
            .src_subpass(vk::SUBPASS_EXTERNAL)
            .dst_subpass(0)
            .src_stage_mask(attachment_stages | vk::PipelineStageFlags::TRANSFER)
            .dst_stage_mask(attachment_stages)
            .src_access_mask(attachment_writes | vk::AccessFlags::TRANSFER_READ)
            .dst_access_mask(
                attachment_writes
                    | vk::AccessFlags::COLOR_ATTACHMENT_READ
                    | vk::AccessFlags::DEPTH_STENCIL_ATTACHMENT_READ,
            ),
        // The resolved image is then copied out (readback) or presented.
        vk::SubpassDependency::default()
            .src_subpass(0)
            .dst_subpass(vk::SUBPASS_EXTERNAL)
            .src_stage_mask(vk::PipelineStageFlags::COLOR_ATTACHMENT_OUTPUT)
            .dst_stage_mask(vk::PipelineStageFlags::TRANSFER)
            .src_access_mask(vk::AccessFlags::COLOR_ATTACHMENT_WRITE)
            .dst_access_mask(vk::AccessFlags::TRANSFER_READ),
    ];
    let attachments = [color, depth, resolve];
    let count = if msaa { 3 } else { 2 };
    let subpasses = [subpass];
    let info = vk::RenderPassCreateInfo::default()
        .attachments(&attachments[..count])
        .subpasses(&subpasses)
        .dependencies(&dependencies);
    Ok(unsafe { ctx.device.create_render_pass(&info, None)? })
}

struct PipelineSpec {
    vert: vk::ShaderModule,
    frag: vk::ShaderModule,
    vertex_input: bool,
    cull: vk::CullModeFlags,
    blend: bool,
    depth_write: bool,
    depth_compare: vk::CompareOp,
}

fn create_pipeline(
    ctx: &Context,
    render_pass: vk::RenderPass,
    layout: vk::PipelineLayout,
    samples: vk::SampleCountFlags,
    spec: &PipelineSpec,
) -> Result<vk::Pipeline> {
    let stages = [
        vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::VERTEX)
            .module(spec.vert)
            .name(c"main"),
        vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::FRAGMENT)
            .module(spec.frag)
            .name(c"main"),
    ];
    let bindings = [vk::VertexInputBindingDescription {
        binding: 0,
        stride: std::mem::size_of::<Vertex>() as u32,
        input_rate: vk::VertexInputRate::VERTEX,
    }];
    let attr = |location, format, offset| vk::VertexInputAttributeDescription {
        location,
        binding: 0,
        format,
        offset,
    };
    let attributes = [
        attr(0, vk::Format::R32G32B32_SFLOAT, 0),
        attr(1, vk::Format::R32G32B32_SFLOAT, 12),
        attr(2, vk::Format::R32G32_SFLOAT, 24),
        attr(3, vk::Format::R32G32B32A32_SFLOAT, 32),
    ];
    let vertex_input = if spec.vertex_input {
        vk::PipelineVertexInputStateCreateInfo::default()
            .vertex_binding_descriptions(&bindings)
            .vertex_attribute_descriptions(&attributes)
    } else {
        vk::PipelineVertexInputStateCreateInfo::default()
    };
    let input_assembly = vk::PipelineInputAssemblyStateCreateInfo::default()
        .topology(vk::PrimitiveTopology::TRIANGLE_LIST);
    let viewport = vk::PipelineViewportStateCreateInfo::default()
        .viewport_count(1)
        .scissor_count(1);
    // The projection flips y (Vulkan clip space is y-down), which keeps glTF's counter-clockwise
    // front faces counter-clockwise in framebuffer coordinates (Vulkan spec 28.7.1).
    let raster = vk::PipelineRasterizationStateCreateInfo::default()
        .polygon_mode(vk::PolygonMode::FILL)
        .cull_mode(spec.cull)
        .front_face(vk::FrontFace::COUNTER_CLOCKWISE)
        .line_width(1.0);
    let multisample =
        vk::PipelineMultisampleStateCreateInfo::default().rasterization_samples(samples);
    let depth = vk::PipelineDepthStencilStateCreateInfo::default()
        .depth_test_enable(true)
        .depth_write_enable(spec.depth_write)
        .depth_compare_op(spec.depth_compare);
    let blend_attachment = [vk::PipelineColorBlendAttachmentState::default()
        .blend_enable(spec.blend)
        .src_color_blend_factor(vk::BlendFactor::SRC_ALPHA)
        .dst_color_blend_factor(vk::BlendFactor::ONE_MINUS_SRC_ALPHA)
        .color_blend_op(vk::BlendOp::ADD)
        .src_alpha_blend_factor(vk::BlendFactor::ONE)
        .dst_alpha_blend_factor(vk::BlendFactor::ONE_MINUS_SRC_ALPHA)
        .alpha_blend_op(vk::BlendOp::ADD)
        .color_write_mask(vk::ColorComponentFlags::RGBA)];
    let blend = vk::PipelineColorBlendStateCreateInfo::default().attachments(&blend_attachment);
    let dynamic_states = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
    let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic_states);
    let info = [vk::GraphicsPipelineCreateInfo::default()
        .stages(&stages)
        .vertex_input_state(&vertex_input)
        .input_assembly_state(&input_assembly)
        .viewport_state(&viewport)
        .rasterization_state(&raster)
        .multisample_state(&multisample)
        .depth_stencil_state(&depth)
        .color_blend_state(&blend)
        .dynamic_state(&dynamic)
        .layout(layout)
        .render_pass(render_pass)
        .subpass(0)];
    let pipelines = unsafe {
        ctx.device
            .create_graphics_pipelines(vk::PipelineCache::null(), &info, None)
    };
    Ok(pipelines
        .map_err(|(_, e)| e)
        .context("creating a forward pipeline")?[0])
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
        let (handle, view) = (output.handle, output.view);
        match Self::with_output(ctx, pass, handle, view, width, height) {
            Ok(mut t) => {
                t.output = Some(output);
                Ok(t)
            }
            Err(e) => {
                gpu::destroy_image(ctx, output);
                Err(e)
            }
        }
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
        let mut depth_desc = ImageDesc::new_2d(
            "forward depth",
            pass.depth_format,
            width,
            height,
            vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT | transient,
        );
        depth_desc.samples = pass.samples;
        let depth = match gpu::create_image(ctx, &depth_desc) {
            Ok(d) => d,
            Err(e) => {
                if let Some(m) = msaa {
                    gpu::destroy_image(ctx, m);
                }
                return Err(e);
            }
        };
        let views: Vec<vk::ImageView> = match &msaa {
            Some(m) => vec![m.view, depth.view, output_view],
            None => vec![output_view, depth.view],
        };
        let framebuffer = unsafe {
            ctx.device.create_framebuffer(
                &vk::FramebufferCreateInfo::default()
                    .render_pass(pass.render_pass)
                    .attachments(&views)
                    .width(width)
                    .height(height)
                    .layers(1),
                None,
            )
        };
        let framebuffer = match framebuffer {
            Ok(f) => f,
            Err(e) => {
                if let Some(m) = msaa {
                    gpu::destroy_image(ctx, m);
                }
                gpu::destroy_image(ctx, depth);
                return Err(e.into());
            }
        };
        Ok(Target {
            format: pass.format,
            extent,
            samples: pass.samples,
            output: None,
            output_handle,
            msaa,
            depth,
            framebuffer,
        })
    }

    pub fn destroy(self, ctx: &Context) {
        unsafe { ctx.device.destroy_framebuffer(self.framebuffer, None) };
        if let Some(o) = self.output {
            gpu::destroy_image(ctx, o);
        }
        if let Some(m) = self.msaa {
            gpu::destroy_image(ctx, m);
        }
        gpu::destroy_image(ctx, self.depth);
    }

    pub fn aspect(&self) -> f32 {
        self.extent.width as f32 / self.extent.height.max(1) as f32
    }
}

/// A 1x1 black RGBA8 texture, sampled (SHADER_READ_ONLY_OPTIMAL).
fn create_black_texture(ctx: &Context) -> Result<Image> {
    let t = Texture {
        width: 1,
        height: 1,
        rgba8: vec![0, 0, 0, 255],
        srgb: false,
        name: "no camera frame".into(),
    };
    let mut staging = None;
    let image = ctx.run_commands(|cmd| {
        let (image, s) = record_texture(ctx, cmd, &t)?;
        staging = Some(s);
        Ok(image)
    });
    if let Some(s) = staging {
        gpu::destroy_buffer(ctx, s);
    }
    image
}

fn texture_format(t: &Texture) -> vk::Format {
    if t.srgb {
        vk::Format::R8G8B8A8_SRGB
    } else {
        vk::Format::R8G8B8A8_UNORM
    }
}

/// Records the upload of an RGBA8 texture and its MIP chain (blits; R8G8B8A8 UNORM/SRGB support
/// BLIT_SRC/DST and linear filtering on every Vulkan device, spec 34.3). Returns the staging buffer.
fn record_texture(ctx: &Context, cmd: vk::CommandBuffer, t: &Texture) -> Result<(Image, Buffer)> {
    let levels = 32 - t.width.max(t.height).max(1).leading_zeros();
    let image = gpu::create_image(
        ctx,
        &ImageDesc {
            name: &t.name,
            format: texture_format(t),
            extent: vk::Extent2D {
                width: t.width,
                height: t.height,
            },
            levels,
            cube: false,
            samples: vk::SampleCountFlags::TYPE_1,
            usage: vk::ImageUsageFlags::SAMPLED
                | vk::ImageUsageFlags::TRANSFER_DST
                | vk::ImageUsageFlags::TRANSFER_SRC,
        },
    )?;
    let staging = gpu::record_upload_image(ctx, cmd, &image, &t.rgba8)?;
    let (mut w, mut h) = (t.width as i32, t.height as i32);
    for level in 1..levels {
        gpu::image_barrier(
            ctx,
            cmd,
            image.handle,
            gpu::level_range(&image, level - 1),
            state::TRANSFER_DST,
            state::TRANSFER_SRC,
        );
        let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
        let sub = |mip_level| vk::ImageSubresourceLayers {
            aspect_mask: vk::ImageAspectFlags::COLOR,
            mip_level,
            base_array_layer: 0,
            layer_count: 1,
        };
        let blit = vk::ImageBlit::default()
            .src_subresource(sub(level - 1))
            .src_offsets([vk::Offset3D::default(), vk::Offset3D { x: w, y: h, z: 1 }])
            .dst_subresource(sub(level))
            .dst_offsets([vk::Offset3D::default(), vk::Offset3D { x: nw, y: nh, z: 1 }]);
        unsafe {
            ctx.device.cmd_blit_image(
                cmd,
                image.handle,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                image.handle,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &[blit],
                vk::Filter::LINEAR,
            )
        };
        (w, h) = (nw, nh);
    }
    for level in 0..levels {
        let from = if level + 1 == levels {
            state::TRANSFER_DST
        } else {
            state::TRANSFER_SRC
        };
        gpu::image_barrier(
            ctx,
            cmd,
            image.handle,
            gpu::level_range(&image, level),
            from,
            state::FRAGMENT_SAMPLED,
        );
    }
    Ok((image, staging))
}

impl SceneGpu {
    pub fn upload(ctx: &Context, pass: &ForwardPass, model: &Model) -> Result<SceneGpu> {
        let vertices = gpu::create_buffer_with_data(
            ctx,
            &model.vertices,
            vk::BufferUsageFlags::VERTEX_BUFFER,
            "vertices",
        )?;
        let indices = gpu::create_buffer_with_data(
            ctx,
            &model.indices,
            vk::BufferUsageFlags::INDEX_BUFFER,
            "indices",
        )?;
        let white = Texture {
            width: 1,
            height: 1,
            rgba8: vec![255; 4],
            srgb: false,
            name: "default white".into(),
        };
        let flat = Texture {
            width: 1,
            height: 1,
            rgba8: vec![128, 128, 255, 255],
            srgb: false,
            name: "default normal".into(),
        };
        let (textures, defaults) = ctx
            .run_commands(|cmd| {
                let mut staging = Vec::new();
                let mut images = Vec::new();
                for t in model.textures.iter().chain([&white, &flat]) {
                    let (image, s) = record_texture(ctx, cmd, t)?;
                    images.push(image);
                    staging.push(s);
                }
                Ok((images, staging))
            })
            .map(|(mut images, staging)| {
                for s in staging {
                    gpu::destroy_buffer(ctx, s);
                }
                let flat = images.pop().unwrap();
                let white = images.pop().unwrap();
                (images, [white, flat])
            })?;
        let sampler = gpu::create_sampler(
            ctx,
            vk::SamplerAddressMode::REPEAT,
            vk::LOD_CLAMP_NONE,
            "material textures",
        )?;
        let view = |index: Option<usize>, fallback: &Image| {
            index
                .and_then(|i| textures.get(i))
                .map_or(fallback.view, |t| t.view)
        };
        let mut material_sets = Vec::new();
        for m in &model.materials {
            let binds = [
                Bind::Sampled(view(m.base_color_texture, &defaults[0]), sampler),
                Bind::Sampled(view(m.metallic_roughness_texture, &defaults[0]), sampler),
                Bind::Sampled(view(m.normal_texture, &defaults[1]), sampler),
                Bind::Sampled(view(m.occlusion_texture, &defaults[0]), sampler),
                Bind::Sampled(view(m.emissive_texture, &defaults[0]), sampler),
            ];
            material_sets.push(gpu::allocate_set(ctx, pass.material_layout, &binds)?);
        }
        let draws = model
            .primitives
            .iter()
            .map(|p| {
                let m = &model.materials[p.material];
                let cutoff = if m.alpha_mode == AlphaMode::Mask {
                    m.alpha_cutoff
                } else {
                    -1.0
                };
                Draw {
                    first_index: p.first_index,
                    index_count: p.index_count,
                    material: p.material,
                    push: MaterialPush {
                        base_color: m.base_color_factor,
                        emissive_normal_scale: [
                            m.emissive_factor[0],
                            m.emissive_factor[1],
                            m.emissive_factor[2],
                            m.normal_scale,
                        ],
                        metal_rough_occ_cutoff: [
                            m.metallic_factor,
                            m.roughness_factor,
                            m.occlusion_strength,
                            cutoff,
                        ],
                        flags: m.normal_texture.is_some() as u32,
                        _pad: [0; 3],
                    },
                    double_sided: m.double_sided,
                    blend: m.alpha_mode == AlphaMode::Blend,
                }
            })
            .collect();
        Ok(SceneGpu {
            vertices,
            indices,
            textures,
            defaults,
            sampler,
            material_sets,
            draws,
        })
    }

    pub fn destroy(self, ctx: &Context) {
        for s in self.material_sets {
            gpu::free_set(ctx, s);
        }
        unsafe { ctx.device.destroy_sampler(self.sampler, None) };
        for t in self.textures.into_iter().chain(self.defaults) {
            gpu::destroy_image(ctx, t);
        }
        gpu::destroy_buffer(ctx, self.vertices);
        gpu::destroy_buffer(ctx, self.indices);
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
        Some(s) if s.active => Some((s.set(ctx, pass.shadow_layout)?, s.cell_count)),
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
        let draw = |dr: &Draw| {
            let p = pass.object_pipelines[dr.double_sided as usize + 2 * dr.blend as usize];
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, p);
            d.cmd_bind_descriptor_sets(
                cmd,
                vk::PipelineBindPoint::GRAPHICS,
                pass.pipeline_layout,
                1,
                &[scene.material_sets[dr.material]],
                &[],
            );
            let bytes = std::slice::from_raw_parts(
                &dr.push as *const MaterialPush as *const u8,
                std::mem::size_of::<MaterialPush>(),
            );
            d.cmd_push_constants(
                cmd,
                pass.pipeline_layout,
                vk::ShaderStageFlags::FRAGMENT,
                0,
                bytes,
            );
            d.cmd_draw_indexed(cmd, dr.index_count, 1, dr.first_index, 0, 0);
        };
        for dr in scene.draws.iter().filter(|dr| !dr.blend) {
            draw(dr);
        }
        // The ground after the opaque object (early depth rejects what the object hides) and
        // before the background: one quad per cell, empty cells degenerate.
        if let Some((set, cells)) = shadow {
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, pass.ground_pipeline);
            d.cmd_bind_descriptor_sets(
                cmd,
                vk::PipelineBindPoint::GRAPHICS,
                pass.pipeline_layout,
                2,
                &[set],
                &[],
            );
            d.cmd_draw(cmd, 6, cells, 0, 0);
        }
        d.cmd_bind_pipeline(
            cmd,
            vk::PipelineBindPoint::GRAPHICS,
            pass.background_pipeline,
        );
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
    let region = vk::BufferImageCopy::default()
        .image_subresource(vk::ImageSubresourceLayers {
            aspect_mask: vk::ImageAspectFlags::COLOR,
            mip_level: 0,
            base_array_layer: 0,
            layer_count: 1,
        })
        .image_extent(vk::Extent3D {
            width: target.extent.width,
            height: target.extent.height,
            depth: 1,
        });
    unsafe {
        ctx.device.cmd_copy_image_to_buffer(
            cmd,
            target.output_handle,
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            buffer.handle,
            &[region],
        )
    };
    gpu::compute_to_host_barrier(ctx, cmd);
}

/// Bytes per pixel of the output format.
pub fn output_pixel_bytes(format: OutputFormat) -> u64 {
    match format {
        OutputFormat::Srgb8 | OutputFormat::Bgra8Srgb => 4,
        OutputFormat::LinearHdr => 8,
    }
}
