//! Thin GPU resources (raw ash handles plus their allocation) and the free functions that create,
//! fill and synchronise them. Whoever creates a resource frees it explicitly (`own`: the
//! `Destroy` trait, the constructors' guards, and `destroy`, which waits for the device first).
//! Compute kernels, which describe themselves from their reflected SPIR-V, are in `kernel`; pass
//! timestamps and labels in `timestamps`.

mod kernel;
mod own;
mod timestamps;

pub use own::{destroy, guard, Destroy, Guard};

pub use kernel::{
    allocate_set, bind_census, check_graphics_layout, create_set_layout, run_queries,
    shader_module, Bind, Binding, Kernel, Pass, QueryCount, Shader,
};
pub use timestamps::{Span, Timestamps};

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
    /// Its debug name (validation messages, RenderDoc); its views are named after it.
    pub name: String,
    pub handle: vk::Image,
    /// View of every level and layer (CUBE for cube maps, 2D otherwise).
    pub view: vk::ImageView,
    pub memory: ImageMemory,
    pub format: vk::Format,
    pub extent: vk::Extent2D,
    pub levels: u32,
    pub layers: u32,
}

/// A storage buffer of `size` bytes that only the GPU reads and writes: a pass's scratch or its
/// output for the next pass.
pub fn create_storage_buffer(ctx: &Context, size: u64, name: &str) -> Result<Buffer> {
    let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
    create_buffer(ctx, size, usage, MemoryLocation::GpuOnly, name)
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
    ctx.creating(name)?;
    let info = vk::BufferCreateInfo::default()
        .size(size.max(4))
        .usage(usage);
    let handle = guard(ctx, unsafe { device.create_buffer(&info, None)? });
    let requirements = unsafe { device.get_buffer_memory_requirements(*handle) };
    ctx.creating(name)?;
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
    let buffer = guard(
        ctx,
        Buffer {
            handle: handle.keep(),
            allocation: Some(allocation),
            size,
        },
    );
    let a = buffer.allocation.as_ref().expect("just allocated");
    unsafe { device.bind_buffer_memory(buffer.handle, a.memory(), a.offset())? };
    ctx.name(buffer.handle, name);
    Ok(buffer.keep())
}

/// A host-visible buffer holding `data` (vertex, index, storage or uniform data read by the GPU).
pub fn create_buffer_with_data<T: bytemuck::Pod>(
    ctx: &Context,
    data: &[T],
    usage: vk::BufferUsageFlags,
    name: &str,
) -> Result<Buffer> {
    let bytes = std::mem::size_of_val(data) as u64;
    let mut buffer = guard(
        ctx,
        create_buffer(ctx, bytes, usage, MemoryLocation::CpuToGpu, name)?,
    );
    write_buffer(&mut buffer, data)?;
    Ok(buffer.keep())
}

pub fn write_buffer<T: bytemuck::Pod>(buffer: &mut Buffer, data: &[T]) -> Result<()> {
    let src: &[u8] = bytemuck::cast_slice(data);
    let bytes = src.len();
    if bytes as u64 > buffer.size {
        bail!("write of {bytes} bytes into a buffer of {}", buffer.size);
    }
    mapped_bytes_mut(buffer)?[..bytes].copy_from_slice(src);
    Ok(())
}

/// The mapping of a host-visible buffer, to write into in place.
pub fn mapped_bytes_mut(buffer: &mut Buffer) -> Result<&mut [u8]> {
    buffer
        .allocation
        .as_mut()
        .and_then(|a| a.mapped_slice_mut())
        .context("buffer is not host visible")
}

/// Reads a host-visible buffer back as `T`s.
pub fn read_buffer<T: bytemuck::Pod>(buffer: &Buffer, count: usize) -> Result<Vec<T>> {
    let bytes = count * std::mem::size_of::<T>();
    let mapped = buffer
        .allocation
        .as_ref()
        .and_then(|a| a.mapped_slice())
        .context("buffer is not host visible")?;
    if bytes > mapped.len() {
        bail!("read of {bytes} bytes from a buffer of {}", mapped.len());
    }
    // The mapping's alignment is the allocation's, not T's: copy, do not cast in place.
    Ok(bytemuck::pod_collect_to_vec(&mapped[..bytes]))
}

impl Destroy for Buffer {
    unsafe fn destroy(self, ctx: &Context) {
        ctx.device.destroy_buffer(self.handle, None);
        if let Some(a) = self.allocation {
            let _ = ctx.allocator.lock().unwrap().free(a);
        }
    }
}

#[derive(Clone, Copy)]
pub struct ImageDesc<'a> {
    pub name: &'a str,
    pub format: vk::Format,
    pub extent: vk::Extent2D,
    pub levels: u32,
    /// 0: a 2D image; 1: a cube map (view CUBE); more: that many cubes (view CUBE_ARRAY, which
    /// needs the `imageCubeArray` feature the context enables).
    pub cubes: u32,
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
            cubes: 0,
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
            cubes: 1,
            samples: vk::SampleCountFlags::TYPE_1,
            usage,
        }
    }

    /// `cubes` cube maps in one image (array layers 6 c + face), sampled as a cube array.
    pub fn new_cube_array(
        name: &'a str,
        format: vk::Format,
        size: u32,
        levels: u32,
        cubes: u32,
        usage: vk::ImageUsageFlags,
    ) -> Self {
        ImageDesc {
            cubes,
            ..ImageDesc::new_cube(name, format, size, levels, usage)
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
    let layers = (6 * desc.cubes).max(1);
    let info = vk::ImageCreateInfo::default()
        .flags(if desc.cubes > 0 {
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
    ctx.creating(desc.name)?;
    let handle = unsafe { device.create_image(&info, None) }
        .with_context(|| format!("creating image {} ({:?})", desc.name, desc.format))?;
    let handle = guard(ctx, handle);
    let requirements = unsafe { device.get_image_memory_requirements(*handle) };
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
    ctx.creating(desc.name)?;
    let memory = if let Some(type_index) = lazy {
        let info = vk::MemoryAllocateInfo::default()
            .allocation_size(requirements.size)
            .memory_type_index(type_index);
        ImageMemory::Dedicated(unsafe { device.allocate_memory(&info, None)? })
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
        ImageMemory::Allocator(allocation)
    };
    let mut image = guard(
        ctx,
        Image {
            name: desc.name.to_string(),
            handle: handle.keep(),
            view: vk::ImageView::null(),
            memory,
            format: desc.format,
            extent: desc.extent,
            levels: desc.levels,
            layers,
        },
    );
    let (memory, offset) = match &image.memory {
        ImageMemory::Allocator(a) => (unsafe { a.memory() }, a.offset()),
        ImageMemory::Dedicated(m) => (*m, 0),
    };
    unsafe { device.bind_image_memory(image.handle, memory, offset)? };
    image.view = create_view(
        ctx,
        image.handle,
        desc.format,
        match desc.cubes {
            0 => vk::ImageViewType::TYPE_2D,
            1 => vk::ImageViewType::CUBE,
            _ => vk::ImageViewType::CUBE_ARRAY,
        },
        0,
        desc.levels,
        layers,
    )?;
    ctx.name(image.handle, desc.name);
    ctx.name(image.view, desc.name);
    Ok(image.keep())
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
    ctx.creating("an image view")?;
    Ok(unsafe { ctx.device.create_image_view(&info, None)? })
}

/// A 2D-array view of one level of a cube map: how compute shaders address its six faces.
pub fn cube_level_view(ctx: &Context, image: &Image, level: u32) -> Result<vk::ImageView> {
    let view = create_view(
        ctx,
        image.handle,
        image.format,
        vk::ImageViewType::TYPE_2D_ARRAY,
        level,
        1,
        image.layers,
    )?;
    ctx.name(view, &format!("{}, level {level}", image.name));
    Ok(view)
}

impl Destroy for Image {
    /// Also frees its view (a null view, while `create_image` is still making it, is a no-op:
    /// Vulkan allows destroying VK_NULL_HANDLE).
    unsafe fn destroy(self, ctx: &Context) {
        ctx.device.destroy_image_view(self.view, None);
        ctx.device.destroy_image(self.handle, None);
        match self.memory {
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

/// Records a clear of every texel of `image` to zero, then a transition to `then`. The image
/// needs TRANSFER_DST usage; its contents before are discarded (from UNDEFINED).
pub fn record_clear(ctx: &Context, cmd: vk::CommandBuffer, image: &Image, then: state::State) {
    let range = full_range(image);
    image_barrier(
        ctx,
        cmd,
        image.handle,
        range,
        state::UNDEFINED,
        state::TRANSFER_DST,
    );
    // SAFETY: the image is in TRANSFER_DST_OPTIMAL (the barrier above) and was created with
    // TRANSFER_DST usage (the caller's condition; validation names a miss).
    unsafe {
        ctx.device.cmd_clear_color_image(
            cmd,
            image.handle,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            &vk::ClearColorValue { float32: [0.0; 4] },
            &[range],
        )
    };
    image_barrier(ctx, cmd, image.handle, range, state::TRANSFER_DST, then);
}

/// Common (layout, stage, access) triples for `image_barrier`.
pub mod state {
    use ash::vk::{AccessFlags as A, ImageLayout as L, PipelineStageFlags as S};
    /// What an image is in between two barriers: its layout, and the stage and access that last
    /// used it (or will use it next).
    pub type State = (L, S, A);
    pub const UNDEFINED: (L, S, A) = (L::UNDEFINED, S::TOP_OF_PIPE, A::empty());
    /// Contents discarded, after the shader reads before it (earlier dispatches of this frame or
    /// the last frame's pass may still sample the image): a write-after-read needs only that
    /// execution dependency (Vulkan spec, "Execution and Memory Dependencies").
    pub const REWRITE: (L, S, A) = (
        L::UNDEFINED,
        S::from_raw(S::COMPUTE_SHADER.as_raw() | S::FRAGMENT_SHADER.as_raw()),
        A::empty(),
    );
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
    let region = layers_copy(image.extent, 0, (0, 1), 0);
    record_copy_to_image(ctx, cmd, &staging, image.handle, region);
    Ok(staging)
}

/// The copy of `layers` (first, count) of one `level` of a colour image whose level 0 is
/// `extent`, packed tightly in a buffer from byte `offset`.
pub fn layers_copy(
    extent: vk::Extent2D,
    level: u32,
    (base_array_layer, layer_count): (u32, u32),
    offset: u64,
) -> vk::BufferImageCopy {
    vk::BufferImageCopy::default()
        .buffer_offset(offset)
        .image_subresource(vk::ImageSubresourceLayers {
            aspect_mask: vk::ImageAspectFlags::COLOR,
            mip_level: level,
            base_array_layer,
            layer_count,
        })
        .image_extent(level_extent(extent, level))
}

/// The extent of MIP level `level` of a 2D image whose level 0 is `extent`.
fn level_extent(extent: vk::Extent2D, level: u32) -> vk::Extent3D {
    vk::Extent3D {
        width: (extent.width >> level).max(1),
        height: (extent.height >> level).max(1),
        depth: 1,
    }
}

/// Records `region` of `image` (TRANSFER_SRC_OPTIMAL) into `buffer`.
pub fn record_copy_to_buffer(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    image: vk::Image,
    region: vk::BufferImageCopy,
    buffer: &Buffer,
) {
    // SAFETY: `cmd` is recording; the caller has the image in TRANSFER_SRC_OPTIMAL (Vulkan spec
    // 20.4 "Copying Data Between Buffers and Images": srcImageLayout must be its layout).
    unsafe {
        ctx.device.cmd_copy_image_to_buffer(
            cmd,
            image,
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            buffer.handle,
            &[region],
        )
    };
}

/// Records a copy of level `src_level` of `src` (TRANSFER_SRC_OPTIMAL) into level `dst_level`
/// of `dst` (TRANSFER_DST_OPTIMAL), every layer of `dst`: `src` must have those layers, and the
/// two levels one extent and a size-compatible format.
pub fn record_copy_level(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    (src, src_level): (vk::Image, u32),
    (dst, dst_level): (&Image, u32),
) {
    let layers = |mip_level| vk::ImageSubresourceLayers {
        aspect_mask: aspect_of(dst.format),
        mip_level,
        base_array_layer: 0,
        layer_count: dst.layers,
    };
    let region = vk::ImageCopy {
        src_subresource: layers(src_level),
        dst_subresource: layers(dst_level),
        extent: level_extent(dst.extent, dst_level),
        ..Default::default()
    };
    // SAFETY: `cmd` is recording; the caller has the levels in the layouts named (Vulkan spec
    // 20.3 "Copying Data Between Images": srcImageLayout / dstImageLayout must be theirs), of one
    // extent and a size-compatible format, and both images live until the command completes.
    unsafe {
        ctx.device.cmd_copy_image(
            cmd,
            src,
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            dst.handle,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            &[region],
        )
    };
}

/// Records `region` of `buffer` into `image` (TRANSFER_DST_OPTIMAL).
pub fn record_copy_to_image(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    buffer: &Buffer,
    image: vk::Image,
    region: vk::BufferImageCopy,
) {
    // SAFETY: as `record_copy_to_buffer`, with the image in TRANSFER_DST_OPTIMAL.
    unsafe {
        ctx.device.cmd_copy_buffer_to_image(
            cmd,
            buffer.handle,
            image,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            &[region],
        )
    };
}

/// Copies `layers` of one `level` of `image` to the host as `T` texels (one `T` per texel, as the
/// image's format stores it), waiting for the GPU. The image is in `state_now` and is left there.
pub fn read_image_level<T: bytemuck::Pod>(
    ctx: &Context,
    image: &Image,
    level: u32,
    layers: u32,
    state_now: (vk::ImageLayout, vk::PipelineStageFlags, vk::AccessFlags),
) -> Result<Vec<T>> {
    let region = layers_copy(image.extent, level, (0, layers), 0);
    let count = (region.image_extent.width * region.image_extent.height * layers) as usize;
    let buffer = create_buffer(
        ctx,
        (count * std::mem::size_of::<T>()) as u64,
        vk::BufferUsageFlags::TRANSFER_DST,
        MemoryLocation::GpuToCpu,
        "readback",
    )?;
    let range = vk::ImageSubresourceRange {
        layer_count: layers,
        ..level_range(image, level)
    };
    let run = ctx.run_commands(|cmd| {
        image_barrier(
            ctx,
            cmd,
            image.handle,
            range,
            state_now,
            state::TRANSFER_SRC,
        );
        record_copy_to_buffer(ctx, cmd, image.handle, region, &buffer);
        image_barrier(
            ctx,
            cmd,
            image.handle,
            range,
            state::TRANSFER_SRC,
            state_now,
        );
        compute_to_host_barrier(ctx, cmd);
        Ok(())
    });
    let texels = run.and_then(|_| read_buffer::<T>(&buffer, count));
    destroy(ctx, buffer);
    texels
}

pub fn create_sampler(
    ctx: &Context,
    address: vk::SamplerAddressMode,
    max_lod: f32,
    name: &str,
) -> Result<vk::Sampler> {
    create_sampler_from(ctx, &linear_sampler_info(address, max_lod), name)
}

/// What `create_sampler` makes: linear within and between MIP levels, `address` on every axis,
/// levels 0..=`max_lod`; a caller changes what differs before `create_sampler_from`.
pub fn linear_sampler_info(
    address: vk::SamplerAddressMode,
    max_lod: f32,
) -> vk::SamplerCreateInfo<'static> {
    vk::SamplerCreateInfo::default()
        .mag_filter(vk::Filter::LINEAR)
        .min_filter(vk::Filter::LINEAR)
        .mipmap_mode(vk::SamplerMipmapMode::LINEAR)
        .address_mode_u(address)
        .address_mode_v(address)
        .address_mode_w(address)
        .min_lod(0.0)
        .max_lod(max_lod)
}

pub fn create_sampler_from(
    ctx: &Context,
    info: &vk::SamplerCreateInfo,
    name: &str,
) -> Result<vk::Sampler> {
    ctx.creating(name)?;
    let s = unsafe { ctx.device.create_sampler(info, None)? };
    ctx.name(s, name);
    Ok(s)
}
