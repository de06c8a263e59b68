//! No GPU object leaks on an error path: each stage's construction is made to fail at its first,
//! second, ... object creation (`Context::fail_creation_after`) until it succeeds, under the
//! validation layer, whose report of objects alive at device destruction fails the test
//! (`with_gpu`); descriptor sets, which the pool's destruction frees silently, are counted.

use arlight_tests::{material, uv_sphere, with_gpu, with_gpu_desc};
use glam::{DQuat, Vec3};
use renderer::ash::{ext, khr, vk};
use renderer::capture::{Capture, CaptureSettings, FrameDesc};
use renderer::context::{Context, ContextDesc};
use renderer::convolve::{Diffuse, Glossy, Ibl, IblDesc};
use renderer::environment::Environment;
use renderer::envmap::Equirect;
use renderer::forward::{ForwardPass, OutputFormat};
use renderer::frame::FrameSlot;
use renderer::gpu::{self, Destroy};
use renderer::render::{self, FrameSettings, Shadows};
use renderer::shadows::{self, LuminanceBound, ShadowGpu, ShadowSettings};
use renderer::spheres::Sphere;
use renderer::swapchain::Swapchain;
use renderer::virtual_phone::{self, PhoneSettings};

/// Runs `build` with the n-th object creation failing, for n = 0, 1, ... until it succeeds; each
/// failure must be the injected one and leave no descriptor set behind. Returns how many
/// creations the successful run made.
fn fail_at_every_creation<T: Destroy>(
    ctx: &Context,
    stage: &str,
    mut build: impl FnMut(&Context) -> anyhow::Result<T>,
) -> u32 {
    let sets = ctx.live_descriptor_sets();
    for n in 0..10_000 {
        ctx.fail_creation_after(Some(n));
        let result = build(ctx);
        ctx.fail_creation_after(None);
        match result {
            Ok(value) => {
                gpu::destroy(ctx, value);
                assert_eq!(ctx.live_descriptor_sets(), sets, "{stage}: sets leaked");
                println!("{stage}: {n} creations, each one failed in turn without a leak");
                assert!(
                    n > 0,
                    "{stage} created nothing: the test would prove nothing"
                );
                return n;
            }
            Err(e) => {
                let message = format!("{e:#}");
                assert!(
                    message.contains("failed on purpose"),
                    "{stage}, creation {n}: another error than the injected one: {message}"
                );
                assert_eq!(
                    ctx.live_descriptor_sets(),
                    sets,
                    "{stage}: descriptor sets leaked when creation {n} failed ({message})"
                );
            }
        }
    }
    panic!("{stage}: never succeeded");
}

fn sky() -> Equirect {
    let mut eq = Equirect::constant(64, 32, [0.5, 0.6, 0.8]);
    eq.texels[5 * 64 + 20] = [500.0, 450.0, 400.0];
    eq
}

fn small_ibl(diffuse: Diffuse) -> IblDesc {
    IblDesc {
        diffuse,
        irradiance_size: 8,
        irradiance_source_size: 8,
        specular_size: 16,
        dfg_size: 16,
        dfg_samples: 64,
        ..Default::default()
    }
}

#[test]
fn environment_and_convolve_free_everything_on_failure() {
    let eq = sky();
    with_gpu(|ctx| {
        fail_at_every_creation(ctx, "environment", |ctx| Environment::new(ctx, 16));
        // Environment + upload + every convolution, recorded and run.
        fail_at_every_creation(ctx, "prepare_lighting", |ctx| {
            let desc = small_ibl(Diffuse::BruteForce);
            Ok(render::prepare_lighting(ctx, &eq, Some(16), desc)?.0)
        });
        let env = Environment::new(ctx, 16)?;
        for diffuse in [
            Diffuse::BruteForce,
            Diffuse::AllFaces { patches: 4 },
            Diffuse::Sh9 { hanning: 0.0 },
            Diffuse::Lights(Default::default()),
        ] {
            let stage = format!("convolve ({diffuse:?})");
            fail_at_every_creation(ctx, &stage, |ctx| Ibl::new(ctx, &env, small_ibl(diffuse)));
        }
        // The glossy chain the fitted filter replaced, kept as the baseline.
        fail_at_every_creation(ctx, "convolve (the GGX prefiltered chain)", |ctx| {
            let desc = IblDesc {
                glossy: Glossy::Prefiltered,
                ..small_ibl(Diffuse::BruteForce)
            };
            Ibl::new(ctx, &env, desc)
        });
        gpu::destroy(ctx, env);
        Ok(())
    });
}

#[test]
fn capture_frees_everything_on_failure_and_survives_a_failed_frame() {
    with_gpu(|ctx| {
        let env = Environment::new(ctx, 16)?;
        fail_at_every_creation(ctx, "capture", |ctx| {
            Capture::new(ctx, &env, CaptureSettings::default())
        });
        // A frame whose upload fails part-way (a bigger frame buffer, the decoded image, its
        // sets) leaves the stage usable: the same frame then goes through.
        let eq = sky();
        let phone = PhoneSettings::session(32, 24);
        let frame = virtual_phone::capture_frame(&eq, DQuat::IDENTITY, &phone, 0);
        let planes = frame.planes();
        let (desc, camera): (&FrameDesc, _) = (&frame.desc, &frame.camera);
        let mut cap = Capture::new(ctx, &env, CaptureSettings::default())?;
        let mut failures = 0;
        for n in 0..100 {
            ctx.fail_creation_after(Some(n));
            let r = cap.submit_frame(ctx, "frame", desc, &planes, camera);
            ctx.fail_creation_after(None);
            match r {
                Ok(_) => break,
                Err(e) => {
                    assert!(format!("{e:#}").contains("failed on purpose"), "{e:#}");
                    failures += 1;
                }
            }
        }
        assert!(failures > 0, "the frame upload created nothing");
        cap.submit_frame(ctx, "frame", desc, &planes, camera)?;
        println!("capture frame: {failures} creation failures survived");
        gpu::destroy(ctx, cap);
        gpu::destroy(ctx, env);
        Ok(())
    });
}

#[test]
fn shadows_forward_and_frame_slot_free_everything_on_failure() {
    let eq = sky();
    let model = uv_sphere(
        Vec3::new(0.0, 0.5, 0.0),
        0.5,
        8,
        12,
        material([0.8; 3], 0.0, 0.5),
    );
    let spheres = [Sphere {
        centre: [0.0, 0.5, 0.0],
        radius: 0.5,
    }];
    let settings = ShadowSettings::default();
    let layout = shadows::layout_shadows(
        &spheres,
        0.0,
        &LuminanceBound::from_equirect(&eq),
        &settings,
    )
    .unwrap();
    with_gpu(|ctx| {
        let desc = small_ibl(Diffuse::BruteForce);
        let (lighting, _) = render::prepare_lighting(ctx, &eq, Some(16), desc)?;
        fail_at_every_creation(ctx, "shadows", |ctx| {
            ShadowGpu::new(ctx, &layout, &lighting, &settings)
        });
        fail_at_every_creation(ctx, "forward pass", |ctx| {
            ForwardPass::new(
                ctx,
                OutputFormat::Srgb8,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                &lighting.env,
                &lighting.ibl,
                None,
            )
        });
        // The whole frame: pass, scene upload, target, shadows, readback, timestamps, submit.
        let shadows = Shadows {
            layout: layout.clone(),
            settings,
        };
        let frame = FrameSettings {
            width: 24,
            height: 16,
            ..FrameSettings::default()
        };
        fail_at_every_creation(ctx, "render_frame", |ctx| {
            render::render_frame_with(ctx, &lighting, &model, Some(&shadows), &frame)?;
            Ok(None::<gpu::Buffer>)
        });
        fail_at_every_creation(ctx, "frame slot", |ctx| FrameSlot::new(ctx, "test"));
        gpu::destroy(ctx, lighting);
        Ok(())
    });
}

#[test]
fn swapchain_frees_everything_on_failure() {
    // A headless surface (VK_EXT_headless_surface, which Mesa's WSI offers on every driver):
    // a real swapchain without a window. It offers UNORM images only: the sRGB views need the
    // mutable-format swapchain.
    let desc = ContextDesc {
        instance_extensions: vec![khr::surface::NAME, ext::headless_surface::NAME],
        device_extensions: vec![
            khr::swapchain::NAME,
            khr::swapchain_mutable_format::NAME,
            khr::image_format_list::NAME,
        ],
        ..Default::default()
    };
    let eq = sky();
    with_gpu_desc(desc, |ctx| {
        let headless = ext::headless_surface::Instance::new(&ctx.entry, &ctx.instance);
        let info = vk::HeadlessSurfaceCreateInfoEXT::default();
        let surface = unsafe { headless.create_headless_surface(&info, None)? };
        let surface_loader = khr::surface::Instance::new(&ctx.entry, &ctx.instance);
        let result = (|| {
            let ibl = small_ibl(Diffuse::BruteForce);
            let (lighting, _) = render::prepare_lighting(ctx, &eq, Some(16), ibl)?;
            let lighting = gpu::guard(ctx, lighting);
            let pass = ForwardPass::new(
                ctx,
                OutputFormat::Bgra8Srgb,
                vk::ImageLayout::PRESENT_SRC_KHR,
                &lighting.env,
                &lighting.ibl,
                None,
            )?;
            let pass = gpu::guard(ctx, pass);
            let n = fail_at_every_creation(ctx, "swapchain", |ctx| {
                Swapchain::new(ctx, &surface_loader, surface, &pass, 32, 24)
            });
            // The swapchain, then per image a view, a depth (+ MSAA) image and a framebuffer.
            assert!(n >= 4, "{n} creations");
            Ok(())
        })();
        unsafe { surface_loader.destroy_surface(surface, None) };
        result
    });
}
