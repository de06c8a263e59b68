//! Self-describing kernels: every compute stage's reflected bindings, push-constant size and
//! local size, and the errors a mismatched push struct or descriptor list gives at creation,
//! with nothing left allocated (the validation layer reports leaks at device destruction).

use arlight_tests::with_gpu;
use renderer::ash::vk;
use renderer::gpu::{self, Bind, Kernel};
use renderer::shaders;

#[test]
fn every_stage_is_reflected() {
    assert!(shaders::ALL.len() >= 20, "{} stages", shaders::ALL.len());
    for s in shaders::ALL {
        let compute = s.name.ends_with(".comp");
        assert_eq!(
            s.local_size.iter().all(|&l| l > 0),
            compute,
            "{}: local size {:?}",
            s.name,
            s.local_size
        );
        assert_eq!(
            s.push_bytes % 4,
            0,
            "{}: push block {}",
            s.name,
            s.push_bytes
        );
        assert!(s.spirv.len() > 20 && s.spirv.len() % 4 == 0, "{}", s.name);
        if compute {
            for (i, b) in s.bindings.iter().enumerate() {
                assert_eq!(b.binding, i as u32, "{}: bindings not 0..n", s.name);
                assert_eq!(b.count, 1, "{}", s.name);
            }
        }
    }
    // Known answers from the GLSL sources.
    let e = &shaders::EQUIRECT_TO_CUBE_COMP;
    assert_eq!(e.local_size, [8, 8, 1]);
    assert_eq!(e.push_bytes, 20);
    let types: Vec<_> = e.bindings.iter().map(|b| b.descriptor_type()).collect();
    assert_eq!(
        types,
        [
            vk::DescriptorType::STORAGE_BUFFER,
            vk::DescriptorType::STORAGE_IMAGE
        ]
    );
    assert_eq!(shaders::SH_PROJECT_COMP.local_size, [64, 1, 1]);
    assert_eq!(shaders::SH_PROJECT_COMP.push_bytes, 32);
    assert_eq!(shaders::CAPTURE_DECODE_COMP.push_bytes, 4);
    assert_eq!(shaders::config::SH_GROUPS, 48);
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct FiveWords {
    a: [u32; 5],
}

#[test]
fn mismatches_are_errors_at_creation_and_leak_nothing() {
    with_gpu(|ctx| {
        // A push struct of the wrong size names the shader, both sizes and the Rust type.
        let e = Kernel::<[u32; 3]>::new(ctx, &shaders::EQUIRECT_TO_CUBE_COMP)
            .err()
            .expect("a 12-byte push struct for a 20-byte block");
        let msg = format!("{e:#}");
        assert!(
            msg.contains("equirect_to_cube.comp") && msg.contains("20 bytes") && msg.contains("12"),
            "{msg}"
        );
        // A missing push struct, and a graphics stage, are refused too.
        assert!(Kernel::<()>::new(ctx, &shaders::CAPTURE_DECODE_COMP).is_err());
        let e = Kernel::<()>::new(ctx, &shaders::BACKGROUND_VERT)
            .err()
            .unwrap();
        assert!(format!("{e:#}").contains("not a compute shader"), "{e:#}");

        // The right struct creates it; descriptor lists are checked against the bindings.
        let k = Kernel::<FiveWords>::new(ctx, &shaders::EQUIRECT_TO_CUBE_COMP)?;
        assert_eq!(k.shader.name, "equirect_to_cube.comp");
        let buffer = gpu::create_buffer_with_data(
            ctx,
            &[0u32; 4],
            vk::BufferUsageFlags::STORAGE_BUFFER,
            "test",
        )?;
        let too_few = k.set(ctx, &[Bind::StorageBuffer(buffer.handle)]);
        let wrong = k.set(
            ctx,
            &[
                Bind::StorageBuffer(buffer.handle),
                Bind::StorageBuffer(buffer.handle),
            ],
        );
        gpu::destroy(ctx, buffer);
        gpu::destroy(ctx, k);
        let msg = format!("{:#}", too_few.err().unwrap());
        assert!(
            msg.contains("1 descriptors given, the shader declares 2"),
            "{msg}"
        );
        let msg = format!("{:#}", wrong.err().unwrap());
        assert!(msg.contains("binding 1 is STORAGE_IMAGE"), "{msg}");
        Ok(())
    });
}

#[test]
fn graphics_layouts_are_checked_against_their_stages() {
    use vk::DescriptorType as D;
    let s = D::COMBINED_IMAGE_SAMPLER;
    let (frame, material, shadow) = renderer::forward::SET_LAYOUTS;
    let stages = renderer::forward::GRAPHICS_STAGES;
    let push = shaders::FORWARD_FRAG.push_bytes;
    // What the forward pass creates passes; set 2 (the shadow) is reflected from a stage.
    gpu::check_graphics_layout(&stages, &[&frame, &material, &shadow], push).unwrap();
    let set_2 = |sh: &&renderer::gpu::Shader| sh.bindings.iter().any(|b| b.set == 2);
    assert!(stages.iter().any(set_2));
    // A material set one texture short, a wrong type, a wrong push size: each named.
    let msg = |r: anyhow::Result<()>| format!("{:#}", r.expect_err("a mismatch"));
    let short = msg(gpu::check_graphics_layout(
        &stages,
        &[&frame, &material[..5], &shadow],
        push,
    ));
    assert!(
        short.contains("forward.frag: set 1 binding 5") && short.contains("None"),
        "{short}"
    );
    let typed = msg(gpu::check_graphics_layout(
        &stages,
        &[
            &frame,
            &material,
            &[D::UNIFORM_BUFFER, D::STORAGE_BUFFER, s],
        ],
        push,
    ));
    assert!(
        typed.contains("set 2 binding 0 is STORAGE_BUFFER"),
        "{typed}"
    );
    let pushed = msg(gpu::check_graphics_layout(
        &stages,
        &[&frame, &material, &shadow],
        push + 4,
    ));
    assert!(
        pushed.contains("forward.frag: the push-constant block"),
        "{pushed}"
    );
}
