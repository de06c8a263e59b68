//! The operation census (`renderer::census`, `arlight profile --ops`): every module rewritten so
//! that it counts its blocks, the rewritten modules accepted by the validation layer (its SPIR-V
//! validator runs on each), and counts that are known by construction — a kernel's invocations
//! and the accesses of the threads that pass its bounds test, and a frame's fragments.

use arlight_tests::{material, uv_sphere, with_gpu_desc};
use glam::Vec3;
use renderer::census::{spirv, Count};
use renderer::context::{Context, ContextDesc};
use renderer::convolve::IblDesc;
use renderer::envmap::Equirect;
use renderer::forward::OutputFormat;
use renderer::gpu::{self, Bind, Kernel};
use renderer::render::{self, FrameSettings};
use renderer::shaders;

fn census() -> ContextDesc {
    ContextDesc {
        census: true,
        ..Default::default()
    }
}

fn count<'a>(counts: &'a [Count], pass: &str, shader: &str) -> &'a Count {
    counts
        .iter()
        .find(|c| c.pass == pass && c.shader == shader)
        .unwrap_or_else(|| panic!("no census of {shader} in {pass}"))
}

/// Makes the counters visible to the host (a barrier in a later submission covers the earlier
/// ones: spec 7.1, submission order) and reads them.
fn read(ctx: &Context) -> anyhow::Result<Vec<Count>> {
    let c = ctx.census.as_ref().unwrap();
    ctx.run_commands(|cmd| {
        c.record_to_host(&ctx.device, cmd);
        Ok(())
    })?;
    c.read()
}

#[test]
fn every_module_is_rewritten_with_one_counter_per_block() {
    for shader in shaders::ALL {
        let words: Vec<u32> = bytemuck::pod_collect_to_vec(shader.spirv);
        let made =
            spirv::instrument(&words, 1, 0).unwrap_or_else(|e| panic!("{}: {e}", shader.name));
        assert!(!made.blocks.is_empty(), "{}", shader.name);
        assert!(made.entry_block < made.blocks.len(), "{}", shader.name);
        // Per block: an access chain (5 words) and an atomic add (7), and the counters' types,
        // decorations and per-block constants (4 words each).
        assert!(
            made.words.len() >= words.len() + made.blocks.len() * 16,
            "{}",
            shader.name
        );
        // Fragment shaders that neither discard nor write depth get early fragment tests: the
        // counters' atomics would otherwise move the depth test after them.
        if shader.name.ends_with(".frag") {
            let mut at = 5;
            let mut early = false;
            while at < made.words.len() {
                let (count, opcode) = ((made.words[at] >> 16) as usize, made.words[at] & 0xffff);
                // OpExecutionMode %main EarlyFragmentTests.
                early |= opcode == 16 && made.words[at + 2] == 9;
                at += count;
            }
            assert_eq!(early, shader.name != "forward.frag", "{}", shader.name);
        }
        let sampling = made.blocks.iter().map(|b| b.taps).sum::<u32>();
        let declares_images = shader
            .bindings
            .iter()
            .any(|b| b.descriptor_type() == ash::vk::DescriptorType::COMBINED_IMAGE_SAMPLER);
        if declares_images && shader.name.ends_with(".comp") {
            assert!(
                sampling > 0,
                "{} samples images: no tap counted",
                shader.name
            );
        }
    }
}

#[test]
fn every_rewritten_module_passes_the_spirv_validator() {
    // vkCreateShaderModule runs the validation layer's SPIR-V validator on the module: any
    // message fails the test (the lab's probe kernels included, which no census run creates).
    with_gpu_desc(census(), |ctx| {
        for &shader in shaders::ALL {
            let module = gpu::shader_module(ctx, shader)?;
            unsafe { ctx.device.destroy_shader_module(module, None) };
        }
        Ok(())
    })
}

#[test]
fn a_kernel_counts_every_invocation_and_the_accesses_of_the_threads_past_its_bounds_test() {
    with_gpu_desc(census(), |ctx| {
        // bench_copy.comp: dst[i] = src[i % src_words] for i < dst_words, 64 per workgroup.
        let (src_words, dst_words) = (500u32, 1000u32);
        let usage = ash::vk::BufferUsageFlags::STORAGE_BUFFER;
        let src_data: Vec<u32> = (0..src_words).map(|i| i * 7 + 3).collect();
        let src = gpu::guard(
            ctx,
            gpu::create_buffer_with_data(ctx, &src_data, usage, "census src")?,
        );
        let dst = gpu::create_buffer(
            ctx,
            u64::from(dst_words) * 4,
            usage,
            gpu::MemoryLocation::GpuToCpu,
            "census dst",
        )?;
        let dst = gpu::guard(ctx, dst);
        let kernel = gpu::guard(
            ctx,
            Kernel::<[u32; 3]>::new(ctx, &shaders::BENCH_COPY_COMP)?,
        );
        let set = gpu::guard(
            ctx,
            kernel.set(
                ctx,
                &[
                    Bind::StorageBuffer(src.handle),
                    Bind::StorageBuffer(dst.handle),
                ],
            )?,
        );
        let c = ctx.census.as_ref().unwrap();
        c.read()?;
        c.reset();
        ctx.run_commands(|cmd| {
            let outer = c.enter("copy");
            kernel.dispatch(
                ctx,
                cmd,
                *set,
                &[src_words, dst_words, dst_words],
                [dst_words, 1, 1],
            );
            c.enter(outer);
            gpu::compute_to_host_barrier(ctx, cmd);
            Ok(())
        })?;
        let copied = gpu::read_buffer::<u32>(&dst, dst_words as usize)?;
        for (i, v) in copied.iter().enumerate() {
            assert_eq!(*v, src_data[i % src_words as usize], "word {i}");
        }
        let counts = read(ctx)?;
        let copy = count(&counts, "copy", "bench_copy.comp");
        // 1000 threads in whole workgroups of 64: 16 groups, 1024 invocations, 1000 of which
        // load one word and store one.
        assert_eq!(copy.invocations, 1024);
        assert_eq!(copy.buffer_accesses, 2 * u64::from(dst_words));
        assert_eq!(
            (copy.taps, copy.image_writes, copy.shared_accesses),
            (0, 0, 0)
        );
        // At least the bounds test per invocation and the modulo per copy; a handful at most.
        assert!(
            (1024 + 1000..=8 * 1024).contains(&copy.alu),
            "ALU {}",
            copy.alu
        );
        // A second run adds to the same counters.
        ctx.run_commands(|cmd| {
            let outer = c.enter("copy");
            kernel.dispatch(
                ctx,
                cmd,
                *set,
                &[src_words, dst_words, dst_words],
                [dst_words, 1, 1],
            );
            c.enter(outer);
            Ok(())
        })?;
        let twice = read(ctx)?;
        assert_eq!(count(&twice, "copy", "bench_copy.comp").invocations, 2048);
        Ok(())
    })
}

#[test]
fn a_frame_counts_a_fragment_for_every_pixel_and_the_object_where_it_is_drawn() {
    with_gpu_desc(census(), |ctx| {
        let eq = Equirect::constant(64, 32, [0.5; 3]);
        let desc = IblDesc {
            irradiance_size: 8,
            specular_size: 32,
            specular_levels: 6,
            ..Default::default()
        };
        let (lighting, _) = render::prepare_lighting(ctx, &eq, Some(32), desc)?;
        let lighting = gpu::guard(ctx, lighting);
        let (w, h) = (64u32, 48u32);
        let settings = FrameSettings {
            width: w,
            height: h,
            format: OutputFormat::Srgb8,
            ..Default::default()
        };
        let model = uv_sphere(
            Vec3::new(0.0, 0.15, 0.0),
            0.15,
            16,
            32,
            material([0.8; 3], 0.0, 0.5),
        );
        let c = ctx.census.as_ref().unwrap();
        c.read()?;
        c.reset();
        render::render_frame(ctx, &lighting, &model, &settings)?;
        let counts = read(ctx)?;
        let background = count(&counts, "forward", "background.frag");
        let object = count(&counts, "forward", "forward.frag");
        // The background's one triangle covers the frame; where the object covers all of a
        // pixel's samples (4x MSAA), early depth leaves the background out, so together they
        // shade every pixel at least once (edge pixels twice, and each of the sphere's tiny
        // triangles shades every pixel it touches). The framed sphere covers 130 of the 3072
        // pixels whole on lavapipe: without early tests (the census's atomics are side effects)
        // the background would run on all 3072.
        assert!(count(&counts, "forward", "background.vert").invocations >= 3);
        let pixels = u64::from(w * h);
        assert!(
            background.invocations <= pixels - 100,
            "{} background fragments",
            background.invocations
        );
        assert!(object.invocations > 0);
        assert!(
            background.invocations + object.invocations >= pixels,
            "{} + {} < {pixels}",
            background.invocations,
            object.invocations
        );
        // Each object fragment samples its lighting: at least two glossy levels (and the DFG).
        assert!(
            object.taps >= 2 * object.invocations,
            "{} taps",
            object.taps
        );
        // The sphere's 16 × 32 grid: every vertex at least once.
        let vertices = count(&counts, "forward", "forward.vert").invocations;
        assert!(vertices >= 15 * 32, "{vertices} vertices");
        Ok(())
    })
}
