//! Thin GPU resources (raw ash handles plus their allocation) and the free functions that create,
//! fill, synchronise and free them. No ownership magic: whoever creates a resource destroys it with
//! the matching `destroy_*` call.

use crate::context::Context;
use anyhow::{bail, Context as _, Result};
use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
pub use gpu_allocator::MemoryLocation;

pub struct Buffer {
    pub handle: vk::Buffer,
    pub allocation: Option<Allocation>,
    pub size: u64,
}

pub struct Image {
    pub handle: vk::Image,
    /// View of every level and layer (CUBE for cube maps, 2D otherwise).
    pub view: vk::ImageView,
    pub memory: ImageMemory,
    pub format: vk::Format,
    pub extent: vk::Extent2D,
    pub levels: u32,
    pub layers: u32,
}

pub enum ImageMemory {
    Allocator(Allocation),
    /// Lazily allocated memory (tile memory on mobile GPUs) bound by hand: gpu-allocator does not
    /// place transient attachments in LAZILY_ALLOCATED types.
    Dedicated(vk::DeviceMemory),
}

pub fn create_buffer(
    ctx: &Context,
    size: u64,
    usage: vk::BufferUsageFlags,
    location: MemoryLocation,
    name: &str,
) -> Result<Buffer> {
    let device = &ctx.device;
    let handle = unsafe {
        device.create_buffer(
            &vk::BufferCreateInfo::default()
                .size(size.max(4))
                .usage(usage),
            None,
        )?
    };
    let requirements = unsafe { device.get_buffer_memory_requirements(handle) };
    let allocation = ctx
        .allocator
        .lock()
        .unwrap()
        .allocate(&AllocationCreateDesc {
            name,
            requirements,
            location,
            linear: true,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        })
        .with_context(|| format!("allocating buffer {name} ({size} bytes)"))?;
    unsafe { device.bind_buffer_memory(handle, allocation.memory(), allocation.offset())? };
    ctx.name(handle, name);
    Ok(Buffer {
        handle,
        allocation: Some(allocation),
        size,
    })
}

/// A host-visible buffer holding `data` (vertex, index, storage or uniform data read by the GPU).
pub fn create_buffer_with_data<T: Copy>(
    ctx: &Context,
    data: &[T],
    usage: vk::BufferUsageFlags,
    name: &str,
) -> Result<Buffer> {
    let bytes = std::mem::size_of_val(data) as u64;
    let mut buffer = create_buffer(ctx, bytes, usage, MemoryLocation::CpuToGpu, name)?;
    write_buffer(&mut buffer, data)?;
    Ok(buffer)
}

pub fn write_buffer<T: Copy>(buffer: &mut Buffer, data: &[T]) -> Result<()> {
    let bytes = std::mem::size_of_val(data);
    if bytes as u64 > buffer.size {
        bail!("write of {bytes} bytes into a buffer of {}", buffer.size);
    }
    let mapped = buffer
        .allocation
        .as_mut()
        .and_then(|a| a.mapped_slice_mut())
        .context("buffer is not host visible")?;
    // SAFETY: T is Copy (plain data) and the destination holds at least `bytes` bytes.
    let src = unsafe { std::slice::from_raw_parts(data.as_ptr() as *const u8, bytes) };
    mapped[..bytes].copy_from_slice(src);
    Ok(())
}

/// Reads a host-visible buffer back as `T`s.
pub fn read_buffer<T: Copy + Default>(buffer: &Buffer, count: usize) -> Result<Vec<T>> {
    let bytes = count * std::mem::size_of::<T>();
    let mapped = buffer
        .allocation
        .as_ref()
        .and_then(|a| a.mapped_slice())
        .context("buffer is not host visible")?;
    if bytes > mapped.len() {
        bail!("read of {bytes} bytes from a buffer of {}", mapped.len());
    }
    let mut out = vec![T::default(); count];
    // SAFETY: both ranges hold `bytes` bytes; T is plain data.
    unsafe {
        std::ptr::copy_nonoverlapping(mapped.as_ptr(), out.as_mut_ptr() as *mut u8, bytes);
    }
    Ok(out)
}

pub fn destroy_buffer(ctx: &Context, buffer: Buffer) {
    unsafe { ctx.device.destroy_buffer(buffer.handle, None) };
    if let Some(a) = buffer.allocation {
        let _ = ctx.allocator.lock().unwrap().free(a);
    }
}

#[derive(Clone, Copy)]
pub struct ImageDesc<'a> {
    pub name: &'a str,
    pub format: vk::Format,
    pub extent: vk::Extent2D,
    pub levels: u32,
    pub cube: bool,
    pub samples: vk::SampleCountFlags,
    pub usage: vk::ImageUsageFlags,
}

impl<'a> ImageDesc<'a> {
    pub fn new_2d(
        name: &'a str,
        format: vk::Format,
        width: u32,
        height: u32,
        usage: vk::ImageUsageFlags,
    ) -> Self {
        ImageDesc {
            name,
            format,
            extent: vk::Extent2D { width, height },
            levels: 1,
            cube: false,
            samples: vk::SampleCountFlags::TYPE_1,
            usage,
        }
    }

    pub fn new_cube(
        name: &'a str,
        format: vk::Format,
        size: u32,
        levels: u32,
        usage: vk::ImageUsageFlags,
    ) -> Self {
        ImageDesc {
            name,
            format,
            extent: vk::Extent2D {
                width: size,
                height: size,
            },
            levels,
            cube: true,
            samples: vk::SampleCountFlags::TYPE_1,
            usage,
        }
    }
}

pub fn aspect_of(format: vk::Format) -> vk::ImageAspectFlags {
    match format {
        vk::Format::D16_UNORM | vk::Format::D32_SFLOAT | vk::Format::X8_D24_UNORM_PACK32 => {
            vk::ImageAspectFlags::DEPTH
        }
        vk::Format::D24_UNORM_S8_UINT
        | vk::Format::D32_SFLOAT_S8_UINT
        | vk::Format::D16_UNORM_S8_UINT => vk::ImageAspectFlags::DEPTH,
        _ => vk::ImageAspectFlags::COLOR,
    }
}

pub fn create_image(ctx: &Context, desc: &ImageDesc) -> Result<Image> {
    let device = &ctx.device;
    let layers = if desc.cube { 6 } else { 1 };
    let info = vk::ImageCreateInfo::default()
        .flags(if desc.cube {
            vk::ImageCreateFlags::CUBE_COMPATIBLE
        } else {
            vk::ImageCreateFlags::empty()
        })
        .image_type(vk::ImageType::TYPE_2D)
        .format(desc.format)
        .extent(vk::Extent3D {
            width: desc.extent.width,
            height: desc.extent.height,
            depth: 1,
        })
        .mip_levels(desc.levels)
        .array_layers(layers)
        .samples(desc.samples)
        .tiling(vk::ImageTiling::OPTIMAL)
        .usage(desc.usage)
        .initial_layout(vk::ImageLayout::UNDEFINED);
    let handle = unsafe { device.create_image(&info, None) }
        .with_context(|| format!("creating image {} ({:?})", desc.name, desc.format))?;
    let requirements = unsafe { device.get_image_memory_requirements(handle) };
    // Transient attachments live in lazily allocated memory where the device has it (tile memory on
    // mobile GPUs: never backed by RAM). Vulkan spec 11.2.1: such memory may only back images with
    // TRANSIENT_ATTACHMENT usage.
    let lazy = desc
        .usage
        .contains(vk::ImageUsageFlags::TRANSIENT_ATTACHMENT)
        .then(|| {
            ctx.find_memory_type(
                requirements.memory_type_bits,
                vk::MemoryPropertyFlags::LAZILY_ALLOCATED,
            )
        })
        .flatten();
    let memory = if let Some(type_index) = lazy {
        let memory = unsafe {
            device.allocate_memory(
                &vk::MemoryAllocateInfo::default()
                    .allocation_size(requirements.size)
                    .memory_type_index(type_index),
                None,
            )?
        };
        unsafe { device.bind_image_memory(handle, memory, 0)? };
        ImageMemory::Dedicated(memory)
    } else {
        let allocation = ctx
            .allocator
            .lock()
            .unwrap()
            .allocate(&AllocationCreateDesc {
                name: desc.name,
                requirements,
                location: MemoryLocation::GpuOnly,
                linear: false,
                allocation_scheme: AllocationScheme::GpuAllocatorManaged,
            })
            .with_context(|| format!("allocating image {}", desc.name))?;
        unsafe { device.bind_image_memory(handle, allocation.memory(), allocation.offset())? };
        ImageMemory::Allocator(allocation)
    };
    let view = create_view(
        ctx,
        handle,
        desc.format,
        if desc.cube {
            vk::ImageViewType::CUBE
        } else {
            vk::ImageViewType::TYPE_2D
        },
        0,
        desc.levels,
        layers,
    )?;
    ctx.name(handle, desc.name);
    ctx.name(view, desc.name);
    Ok(Image {
        handle,
        view,
        memory,
        format: desc.format,
        extent: desc.extent,
        levels: desc.levels,
        layers,
    })
}

pub fn create_view(
    ctx: &Context,
    image: vk::Image,
    format: vk::Format,
    ty: vk::ImageViewType,
    base_level: u32,
    levels: u32,
    layers: u32,
) -> Result<vk::ImageView> {
    let info = vk::ImageViewCreateInfo::default()
        .image(image)
        .view_type(ty)
        .format(format)
        .subresource_range(vk::ImageSubresourceRange {
            aspect_mask: aspect_of(format),
            base_mip_level: base_level,
            level_count: levels,
            base_array_layer: 0,
            layer_count: layers,
        });
    Ok(unsafe { ctx.device.create_image_view(&info, None)? })
}

/// A 2D-array view of one level of a cube map: how compute shaders address its six faces.
pub fn cube_level_view(ctx: &Context, image: &Image, level: u32) -> Result<vk::ImageView> {
    create_view(
        ctx,
        image.handle,
        image.format,
        vk::ImageViewType::TYPE_2D_ARRAY,
        level,
        1,
        6,
    )
}

pub fn destroy_image(ctx: &Context, image: Image) {
    unsafe {
        ctx.device.destroy_image_view(image.view, None);
        ctx.device.destroy_image(image.handle, None);
        match image.memory {
            ImageMemory::Allocator(a) => {
                let _ = ctx.allocator.lock().unwrap().free(a);
            }
            ImageMemory::Dedicated(m) => ctx.device.free_memory(m, None),
        }
    }
}

pub fn full_range(image: &Image) -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange {
        aspect_mask: aspect_of(image.format),
        base_mip_level: 0,
        level_count: image.levels,
        base_array_layer: 0,
        layer_count: image.layers,
    }
}

pub fn level_range(image: &Image, level: u32) -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange {
        base_mip_level: level,
        level_count: 1,
        ..full_range(image)
    }
}

/// One image layout transition / memory dependency (Vulkan spec 7.6.2, image memory barriers).
#[allow(clippy::too_many_arguments)]
pub fn image_barrier(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    image: vk::Image,
    range: vk::ImageSubresourceRange,
    (old_layout, src_stage, src_access): (vk::ImageLayout, vk::PipelineStageFlags, vk::AccessFlags),
    (new_layout, dst_stage, dst_access): (vk::ImageLayout, vk::PipelineStageFlags, vk::AccessFlags),
) {
    let barrier = vk::ImageMemoryBarrier::default()
        .src_access_mask(src_access)
        .dst_access_mask(dst_access)
        .old_layout(old_layout)
        .new_layout(new_layout)
        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .image(image)
        .subresource_range(range);
    unsafe {
        ctx.device.cmd_pipeline_barrier(
            cmd,
            src_stage,
            dst_stage,
            vk::DependencyFlags::empty(),
            &[],
            &[],
            &[barrier],
        )
    };
}

/// Common (layout, stage, access) triples for `image_barrier`.
pub mod state {
    use ash::vk::{AccessFlags as A, ImageLayout as L, PipelineStageFlags as S};
    pub const UNDEFINED: (L, S, A) = (L::UNDEFINED, S::TOP_OF_PIPE, A::empty());
    pub const COMPUTE_WRITE: (L, S, A) = (L::GENERAL, S::COMPUTE_SHADER, A::SHADER_WRITE);
    pub const COMPUTE_READ: (L, S, A) = (L::GENERAL, S::COMPUTE_SHADER, A::SHADER_READ);
    pub const COMPUTE_SAMPLED: (L, S, A) = (
        L::SHADER_READ_ONLY_OPTIMAL,
        S::COMPUTE_SHADER,
        A::SHADER_READ,
    );
    pub const FRAGMENT_SAMPLED: (L, S, A) = (
        L::SHADER_READ_ONLY_OPTIMAL,
        S::FRAGMENT_SHADER,
        A::SHADER_READ,
    );
    /// Sampled by compute and fragment shaders alike (the cube maps).
    pub const SAMPLED: (L, S, A) = (
        L::SHADER_READ_ONLY_OPTIMAL,
        S::from_raw(S::COMPUTE_SHADER.as_raw() | S::FRAGMENT_SHADER.as_raw()),
        A::SHADER_READ,
    );
    pub const TRANSFER_DST: (L, S, A) = (L::TRANSFER_DST_OPTIMAL, S::TRANSFER, A::TRANSFER_WRITE);
    pub const TRANSFER_SRC: (L, S, A) = (L::TRANSFER_SRC_OPTIMAL, S::TRANSFER, A::TRANSFER_READ);
}

/// Orders compute dispatches that write and then read the same buffers or storage images.
pub fn compute_barrier(ctx: &Context, cmd: vk::CommandBuffer) {
    let barrier = vk::MemoryBarrier::default()
        .src_access_mask(vk::AccessFlags::SHADER_WRITE | vk::AccessFlags::SHADER_READ)
        .dst_access_mask(vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE);
    unsafe {
        ctx.device.cmd_pipeline_barrier(
            cmd,
            vk::PipelineStageFlags::COMPUTE_SHADER,
            vk::PipelineStageFlags::COMPUTE_SHADER,
            vk::DependencyFlags::empty(),
            &[barrier],
            &[],
            &[],
        )
    };
}

/// Makes earlier compute writes to buffers visible to later compute reads and to the host.
pub fn compute_to_host_barrier(ctx: &Context, cmd: vk::CommandBuffer) {
    let barrier = vk::MemoryBarrier::default()
        .src_access_mask(vk::AccessFlags::SHADER_WRITE | vk::AccessFlags::TRANSFER_WRITE)
        .dst_access_mask(vk::AccessFlags::HOST_READ);
    unsafe {
        ctx.device.cmd_pipeline_barrier(
            cmd,
            vk::PipelineStageFlags::COMPUTE_SHADER | vk::PipelineStageFlags::TRANSFER,
            vk::PipelineStageFlags::HOST,
            vk::DependencyFlags::empty(),
            &[barrier],
            &[],
            &[],
        )
    };
}

/// Copies `bytes` into a 2D image (level 0, layer 0) through a staging buffer and leaves the image
/// in TRANSFER_DST_OPTIMAL. The staging buffer is returned: free it once the commands ran.
pub fn record_upload_image(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    image: &Image,
    bytes: &[u8],
) -> Result<Buffer> {
    let staging =
        create_buffer_with_data(ctx, bytes, vk::BufferUsageFlags::TRANSFER_SRC, "staging")?;
    image_barrier(
        ctx,
        cmd,
        image.handle,
        full_range(image),
        state::UNDEFINED,
        state::TRANSFER_DST,
    );
    let region = vk::BufferImageCopy::default()
        .image_subresource(vk::ImageSubresourceLayers {
            aspect_mask: vk::ImageAspectFlags::COLOR,
            mip_level: 0,
            base_array_layer: 0,
            layer_count: 1,
        })
        .image_extent(vk::Extent3D {
            width: image.extent.width,
            height: image.extent.height,
            depth: 1,
        });
    unsafe {
        ctx.device.cmd_copy_buffer_to_image(
            cmd,
            staging.handle,
            image.handle,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            &[region],
        )
    };
    Ok(staging)
}

pub fn create_sampler(
    ctx: &Context,
    address: vk::SamplerAddressMode,
    max_lod: f32,
    name: &str,
) -> Result<vk::Sampler> {
    let info = vk::SamplerCreateInfo::default()
        .mag_filter(vk::Filter::LINEAR)
        .min_filter(vk::Filter::LINEAR)
        .mipmap_mode(vk::SamplerMipmapMode::LINEAR)
        .address_mode_u(address)
        .address_mode_v(address)
        .address_mode_w(address)
        .min_lod(0.0)
        .max_lod(max_lod);
    let s = unsafe { ctx.device.create_sampler(&info, None)? };
    ctx.name(s, name);
    Ok(s)
}

/// A compute pipeline with its one descriptor set layout (set 0) and push constant range.
pub struct Kernel {
    pub pipeline: vk::Pipeline,
    pub layout: vk::PipelineLayout,
    pub set_layout: vk::DescriptorSetLayout,
}

pub fn shader_module(ctx: &Context, spirv: &[u8], name: &str) -> Result<vk::ShaderModule> {
    let words = ash::util::read_spv(&mut std::io::Cursor::new(spirv)).context("reading SPIR-V")?;
    let module = unsafe {
        ctx.device
            .create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&words), None)?
    };
    ctx.name(module, name);
    Ok(module)
}

pub fn create_set_layout(
    ctx: &Context,
    bindings: &[vk::DescriptorType],
    stages: vk::ShaderStageFlags,
) -> Result<vk::DescriptorSetLayout> {
    let b: Vec<_> = bindings
        .iter()
        .enumerate()
        .map(|(i, &ty)| {
            vk::DescriptorSetLayoutBinding::default()
                .binding(i as u32)
                .descriptor_type(ty)
                .descriptor_count(1)
                .stage_flags(stages)
        })
        .collect();
    Ok(unsafe {
        ctx.device.create_descriptor_set_layout(
            &vk::DescriptorSetLayoutCreateInfo::default().bindings(&b),
            None,
        )?
    })
}

pub fn create_kernel(
    ctx: &Context,
    spirv: &[u8],
    name: &str,
    bindings: &[vk::DescriptorType],
    push_bytes: u32,
) -> Result<Kernel> {
    let set_layout = create_set_layout(ctx, bindings, vk::ShaderStageFlags::COMPUTE)?;
    let ranges = [vk::PushConstantRange {
        stage_flags: vk::ShaderStageFlags::COMPUTE,
        offset: 0,
        size: push_bytes,
    }];
    let set_layouts = [set_layout];
    let mut layout_info = vk::PipelineLayoutCreateInfo::default().set_layouts(&set_layouts);
    if push_bytes > 0 {
        layout_info = layout_info.push_constant_ranges(&ranges);
    }
    let layout = unsafe { ctx.device.create_pipeline_layout(&layout_info, None)? };
    let module = shader_module(ctx, spirv, name)?;
    let stage = vk::PipelineShaderStageCreateInfo::default()
        .stage(vk::ShaderStageFlags::COMPUTE)
        .module(module)
        .name(c"main");
    let info = [vk::ComputePipelineCreateInfo::default()
        .stage(stage)
        .layout(layout)];
    let pipeline = unsafe {
        ctx.device
            .create_compute_pipelines(vk::PipelineCache::null(), &info, None)
    };
    unsafe { ctx.device.destroy_shader_module(module, None) };
    let pipeline = pipeline
        .map_err(|(_, e)| e)
        .with_context(|| format!("creating compute pipeline {name}"))?[0];
    ctx.name(pipeline, name);
    Ok(Kernel {
        pipeline,
        layout,
        set_layout,
    })
}

pub fn destroy_kernel(ctx: &Context, k: Kernel) {
    unsafe {
        ctx.device.destroy_pipeline(k.pipeline, None);
        ctx.device.destroy_pipeline_layout(k.layout, None);
        ctx.device.destroy_descriptor_set_layout(k.set_layout, None);
    }
}

/// One descriptor of a set, in binding order.
#[derive(Clone, Copy)]
pub enum Bind {
    StorageBuffer(vk::Buffer),
    UniformBuffer(vk::Buffer),
    StorageImage(vk::ImageView),
    Sampled(vk::ImageView, vk::Sampler),
}

pub fn allocate_set(
    ctx: &Context,
    layout: vk::DescriptorSetLayout,
    binds: &[Bind],
) -> Result<vk::DescriptorSet> {
    let layouts = [layout];
    let set = unsafe {
        ctx.device.allocate_descriptor_sets(
            &vk::DescriptorSetAllocateInfo::default()
                .descriptor_pool(ctx.descriptor_pool)
                .set_layouts(&layouts),
        )?[0]
    };
    let mut buffer_infos = Vec::new();
    let mut image_infos = Vec::new();
    for b in binds {
        match *b {
            Bind::StorageBuffer(buf) | Bind::UniformBuffer(buf) => {
                buffer_infos.push([vk::DescriptorBufferInfo {
                    buffer: buf,
                    offset: 0,
                    range: vk::WHOLE_SIZE,
                }])
            }
            Bind::StorageImage(view) => image_infos.push([vk::DescriptorImageInfo {
                sampler: vk::Sampler::null(),
                image_view: view,
                image_layout: vk::ImageLayout::GENERAL,
            }]),
            Bind::Sampled(view, sampler) => image_infos.push([vk::DescriptorImageInfo {
                sampler,
                image_view: view,
                image_layout: vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            }]),
        }
    }
    let (mut bi, mut ii) = (0, 0);
    let writes: Vec<_> = binds
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let w = vk::WriteDescriptorSet::default()
                .dst_set(set)
                .dst_binding(i as u32);
            match b {
                Bind::StorageBuffer(_) | Bind::UniformBuffer(_) => {
                    let ty = if matches!(b, Bind::StorageBuffer(_)) {
                        vk::DescriptorType::STORAGE_BUFFER
                    } else {
                        vk::DescriptorType::UNIFORM_BUFFER
                    };
                    bi += 1;
                    w.descriptor_type(ty).buffer_info(&buffer_infos[bi - 1])
                }
                Bind::StorageImage(_) | Bind::Sampled(..) => {
                    let ty = if matches!(b, Bind::StorageImage(_)) {
                        vk::DescriptorType::STORAGE_IMAGE
                    } else {
                        vk::DescriptorType::COMBINED_IMAGE_SAMPLER
                    };
                    ii += 1;
                    w.descriptor_type(ty).image_info(&image_infos[ii - 1])
                }
            }
        })
        .collect();
    unsafe { ctx.device.update_descriptor_sets(&writes, &[]) };
    Ok(set)
}

pub fn free_set(ctx: &Context, set: vk::DescriptorSet) {
    unsafe {
        let _ = ctx.device.free_descriptor_sets(ctx.descriptor_pool, &[set]);
    }
}

/// Records one dispatch of `kernel` with `set` and push constants `push`.
pub fn dispatch<P: Copy>(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    kernel: &Kernel,
    set: vk::DescriptorSet,
    push: &P,
    groups: [u32; 3],
) {
    let d = &ctx.device;
    unsafe {
        d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, kernel.pipeline);
        d.cmd_bind_descriptor_sets(
            cmd,
            vk::PipelineBindPoint::COMPUTE,
            kernel.layout,
            0,
            &[set],
            &[],
        );
        let bytes =
            std::slice::from_raw_parts(push as *const P as *const u8, std::mem::size_of::<P>());
        if !bytes.is_empty() {
            d.cmd_push_constants(cmd, kernel.layout, vk::ShaderStageFlags::COMPUTE, 0, bytes);
        }
        d.cmd_dispatch(cmd, groups[0], groups[1], groups[2]);
    }
}

pub fn groups(n: u32, size: u32) -> u32 {
    n.div_ceil(size)
}

/// GPU timestamps around named passes: two queries per pass, read after the commands ran.
pub struct Timestamps {
    pub pool: vk::QueryPool,
    pub names: Vec<&'static str>,
    capacity: u32,
}

impl Timestamps {
    pub fn new(ctx: &Context, max_passes: u32) -> Result<Timestamps> {
        let pool = unsafe {
            ctx.device.create_query_pool(
                &vk::QueryPoolCreateInfo::default()
                    .query_type(vk::QueryType::TIMESTAMP)
                    .query_count(2 * max_passes),
                None,
            )?
        };
        Ok(Timestamps {
            pool,
            names: Vec::new(),
            capacity: max_passes,
        })
    }

    /// Resets the pool; call at the start of a command buffer.
    pub fn reset(&mut self, ctx: &Context, cmd: vk::CommandBuffer) {
        self.names.clear();
        unsafe {
            ctx.device
                .cmd_reset_query_pool(cmd, self.pool, 0, 2 * self.capacity)
        };
    }

    /// Records `f`'s commands between two timestamps named `name`.
    pub fn pass<R>(
        &mut self,
        ctx: &Context,
        cmd: vk::CommandBuffer,
        name: &'static str,
        f: impl FnOnce() -> R,
    ) -> R {
        let i = self.names.len() as u32;
        let enabled = ctx.timestamp_period_ns.is_some() && i < self.capacity;
        if enabled {
            self.names.push(name);
            // BOTTOM_OF_PIPE on both ends: the interval runs from the end of all earlier work to
            // the end of this pass's work (Vulkan spec 18.5 "Timestamp Queries").
            unsafe {
                ctx.device.cmd_write_timestamp(
                    cmd,
                    vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                    self.pool,
                    2 * i,
                )
            };
        }
        let r = f();
        if enabled {
            unsafe {
                ctx.device.cmd_write_timestamp(
                    cmd,
                    vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                    self.pool,
                    2 * i + 1,
                )
            };
        }
        r
    }

    /// (name, milliseconds) per pass, once the commands have completed.
    pub fn read(&self, ctx: &Context) -> Result<Vec<(&'static str, f64)>> {
        Ok(self
            .read_spans(ctx)?
            .into_iter()
            .map(|(n, start, end)| (n, (end - start).max(0.0) * 1e-6))
            .collect())
    }

    /// Each pass as (name, start, end) in nanoseconds since the first pass's start, waiting for
    /// the results (traces; `read` gives the durations).
    pub fn read_spans(&self, ctx: &Context) -> Result<Vec<(&'static str, f64, f64)>> {
        let Some(period) = ctx.timestamp_period_ns else {
            return Ok(Vec::new());
        };
        if self.names.is_empty() {
            return Ok(Vec::new());
        }
        let mut data = vec![0u64; 2 * self.names.len()];
        unsafe {
            ctx.device.get_query_pool_results(
                self.pool,
                0,
                &mut data,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )?
        };
        Ok(self
            .names
            .iter()
            .enumerate()
            .map(|(i, &n)| {
                // Relative to the first query, in integers first: raw ticks can exceed f64's 53 bits.
                let at = |k: usize| data[k].saturating_sub(data[0]) as f64 * period;
                (n, at(2 * i), at(2 * i + 1))
            })
            .collect())
    }

    pub fn destroy(self, ctx: &Context) {
        unsafe { ctx.device.destroy_query_pool(self.pool, None) };
    }
}

/// Runs a query kernel (a test harness or an evaluation): `spirv` reads `samplers` at bindings
/// 0..n, its queries at binding n and writes one `R` per query at binding n+1, 64 invocations per
/// workgroup, with push constants `push`. Everything it creates is freed, on errors too.
pub fn run_queries<Q: Copy, R: Copy + Default, P: Copy>(
    ctx: &Context,
    spirv: &[u8],
    name: &str,
    samplers: &[(vk::ImageView, vk::Sampler)],
    queries: &[Q],
    push: &P,
) -> Result<Vec<R>> {
    run_queries_with(ctx, spirv, name, samplers, &[], queries, push)
}

/// `run_queries` for a kernel that reads a uniform buffer at binding 0 (queries at 1, results
/// at 2).
pub fn run_queries_with_uniform<Q: Copy, R: Copy + Default, P: Copy>(
    ctx: &Context,
    spirv: &[u8],
    name: &str,
    uniform: vk::Buffer,
    queries: &[Q],
    push: &P,
) -> Result<Vec<R>> {
    run_queries_bound(
        ctx,
        spirv,
        name,
        &[Bind::UniformBuffer(uniform)],
        queries,
        push,
    )
}

/// `run_queries` with storage `buffers` the kernel reads, bound after the samplers (bindings
/// n..n+m), the queries and results after them.
pub fn run_queries_with<Q: Copy, R: Copy + Default, P: Copy>(
    ctx: &Context,
    spirv: &[u8],
    name: &str,
    samplers: &[(vk::ImageView, vk::Sampler)],
    buffers: &[vk::Buffer],
    queries: &[Q],
    push: &P,
) -> Result<Vec<R>> {
    let mut binds: Vec<Bind> = samplers.iter().map(|&(v, s)| Bind::Sampled(v, s)).collect();
    binds.extend(buffers.iter().map(|&b| Bind::StorageBuffer(b)));
    run_queries_bound(ctx, spirv, name, &binds, queries, push)
}

/// The common runner: `bound` at bindings 0..n, then the queries and the results.
fn run_queries_bound<Q: Copy, R: Copy + Default, P: Copy>(
    ctx: &Context,
    spirv: &[u8],
    name: &str,
    bound: &[Bind],
    queries: &[Q],
    push: &P,
) -> Result<Vec<R>> {
    if queries.is_empty() {
        return Ok(Vec::new());
    }
    let mut types: Vec<vk::DescriptorType> = bound
        .iter()
        .map(|b| match b {
            Bind::StorageBuffer(_) => vk::DescriptorType::STORAGE_BUFFER,
            Bind::UniformBuffer(_) => vk::DescriptorType::UNIFORM_BUFFER,
            Bind::StorageImage(_) => vk::DescriptorType::STORAGE_IMAGE,
            Bind::Sampled(..) => vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        })
        .collect();
    types.extend([vk::DescriptorType::STORAGE_BUFFER; 2]);
    let kernel = create_kernel(ctx, spirv, name, &types, std::mem::size_of::<P>() as u32)?;
    let mut input = None;
    let mut output = None;
    let mut set = None;
    let result = (|| {
        let i = input.insert(create_buffer_with_data(
            ctx,
            queries,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            name,
        )?);
        let o = output.insert(create_buffer(
            ctx,
            std::mem::size_of_val(&R::default()) as u64 * queries.len() as u64,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuToCpu,
            name,
        )?);
        let mut binds: Vec<Bind> = bound.to_vec();
        binds.extend([Bind::StorageBuffer(i.handle), Bind::StorageBuffer(o.handle)]);
        let s = *set.insert(allocate_set(ctx, kernel.set_layout, &binds)?);
        ctx.run_commands(|cmd| {
            dispatch(
                ctx,
                cmd,
                &kernel,
                s,
                push,
                [groups(queries.len() as u32, 64), 1, 1],
            );
            compute_to_host_barrier(ctx, cmd);
            Ok(())
        })?;
        read_buffer::<R>(o, queries.len())
    })();
    if let Some(s) = set {
        free_set(ctx, s);
    }
    for b in [input, output].into_iter().flatten() {
        destroy_buffer(ctx, b);
    }
    destroy_kernel(ctx, kernel);
    result
}
