//! The whole sphere shadow on the GPU (shadow_scene.glsl, what ground.frag shades with) against the
//! float64 ray-traced truth, the catcher's culling against evaluating every sphere everywhere, the
//! forward pass's ground pixels against the harness, and the scene-level hard cases.

use arlight_tests::{shared_data, with_gpu};
use glam::{DVec3, Vec3};
use renderer::convolve::IblDesc;
use renderer::envmap::{load_equirect, Equirect};
use renderer::forward::{Camera, OutputFormat};
use renderer::model::load_model;
use renderer::render::{self, FrameSettings, Shadows};
use renderer::shadow_reference::{self as sref, Bvh, Occluder};
use renderer::shadows::{self, Combine, LuminanceBound, ShadowSettings};
use renderer::spheres::{self, Sphere, SphereRule};

fn bunny_spheres(count: usize) -> (renderer::model::Model, Vec<Sphere>) {
    let model = load_model(&renderer::default_model_path()).unwrap();
    let d = spheres::decompose(
        &model,
        count,
        20_000,
        1,
        SphereRule::InsetMean { inset: 0.5 },
        None,
    )
    .unwrap();
    (model, d.spheres)
}

fn stats(a: &[f64], b: &[f64]) -> (f64, f64) {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| (x - y).abs()).collect();
    (
        d.iter().sum::<f64>() / d.len() as f64,
        d.iter().cloned().fold(0.0, f64::max),
    )
}

fn small_ibl() -> IblDesc {
    IblDesc {
        specular_size: 32,
        ..Default::default()
    }
}

#[test]
fn bunny_shadow_against_ray_traced_truth() {
    let (model, spheres) = bunny_spheres(16);
    let courtyard = load_equirect(&shared_data().join("env/courtyard.hdr")).unwrap();
    let small = sref::downsample_equirect(&courtyard, 8);
    let points = sref::ground_grid(0.3, 12);
    let truth_spheres = sref::shadow_grid(&small, &points, Occluder::Spheres(&spheres));
    let bvh = Bvh::build(&model);
    let truth_mesh = sref::shadow_grid(&small, &points, Occluder::Mesh(&bvh));
    let bound = LuminanceBound::from_equirect(&courtyard);
    let results = with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting(ctx, &courtyard, Some(64), small_ibl())?;
        let mut out = Vec::new();
        for combine in [Combine::Product, Combine::Pairwise] {
            let settings = ShadowSettings {
                combine,
                ..Default::default()
            };
            let layout = shadows::layout_shadows(&spheres, 0.0, &bound, &settings)?;
            out.push(shadows::ground_factors(
                ctx, &lighting, &layout, &settings, &points,
            )?);
        }
        renderer::gpu::destroy(ctx, lighting);
        Ok(out)
    });
    let (sm, sx) = stats(&truth_spheres, &truth_mesh);
    println!("bunny, 16 spheres, courtyard, 12x12 grid over ±0.3 m: |F − F_true| mean / max");
    println!("  decomposition (spheres vs mesh, both ray-traced): {sm:.4} / {sx:.4}");
    let product = stats(&results[0], &truth_spheres);
    let pairwise = stats(&results[1], &truth_spheres);
    let pairwise_mesh = stats(&results[1], &truth_mesh);
    println!("  product  vs spheres {:.4} / {:.4}", product.0, product.1);
    println!(
        "  pairwise vs spheres {:.4} / {:.4}",
        pairwise.0, pairwise.1
    );
    println!(
        "  pairwise vs mesh    {:.4} / {:.4}",
        pairwise_mesh.0, pairwise_mesh.1
    );
    assert!(results.iter().flatten().all(|f| (0.0..=1.0).contains(f)));
    // Measured: product 0.065 / 0.25, pairwise 0.028 / 0.25 against the spheres; pairwise 0.041
    // / 0.60 against the mesh (the max is under the bunny, where the object hides the ground).
    assert!(pairwise.0 < 0.035 && pairwise.1 < 0.3, "{pairwise:?}");
    assert!(pairwise_mesh.0 < 0.05, "{pairwise_mesh:?}");
    assert!(
        pairwise.0 < 0.6 * product.0,
        "pairwise {pairwise:?} product {product:?}"
    );
}

#[test]
fn culling_changes_f_by_at_most_epsilon() {
    let (_, spheres) = bunny_spheres(16);
    let courtyard = load_equirect(&shared_data().join("env/courtyard.hdr")).unwrap();
    let bound = LuminanceBound::from_equirect(&courtyard);
    // Points near the object and out to 3 m.
    let mut points = sref::ground_grid(0.4, 10);
    for i in 0..60 {
        let a = i as f64 * 0.7;
        let r = 0.4 + 2.6 * (i as f64 / 60.0);
        points.push(DVec3::new(r * a.cos(), 0.0, r * a.sin()));
    }
    let culled = ShadowSettings::default();
    let everything = ShadowSettings {
        epsilon: 1e-12,
        grid: 1,
        max_reach: 1000.0,
        ..Default::default()
    };
    let (a, b, la, lb) = with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting(ctx, &courtyard, Some(64), small_ibl())?;
        let la = shadows::layout_shadows(&spheres, 0.0, &bound, &culled)?;
        let lb = shadows::layout_shadows(&spheres, 0.0, &bound, &everything)?;
        let a = shadows::ground_factors(ctx, &lighting, &la, &culled, &points)?;
        let b = shadows::ground_factors(ctx, &lighting, &lb, &everything, &points)?;
        renderer::gpu::destroy(ctx, lighting);
        Ok((a, b, la, lb))
    });
    assert_eq!(
        lb.cells[0].len(),
        spheres.len(),
        "one cell listing every sphere"
    );
    let (mean, max) = stats(&a, &b);
    println!(
        "culled layout: {} of {} cells drawn, {:.1} spheres per drawn cell; |ΔF| mean {mean:.2e} max {max:.2e}",
        la.active_cells(),
        la.cells.len(),
        la.mean_spheres_per_cell()
    );
    assert!(
        la.active_cells() < la.cells.len(),
        "some cells are not drawn"
    );
    assert!(max <= 2.0 * culled.epsilon, "culling moved F by {max}");
}

#[test]
fn hard_cases_of_the_scene() {
    let black = Equirect::constant(64, 32, [0.0; 3]);
    let white = Equirect::constant(64, 32, [1.0; 3]);
    // A sphere cutting the plane, one entirely below it, a tiny one and a huge one far away.
    let spheres = vec![
        Sphere {
            centre: [0.0, 0.05, 0.0],
            radius: 0.1,
        },
        Sphere {
            centre: [0.5, -0.3, 0.0],
            radius: 0.2,
        },
        Sphere {
            centre: [-0.3, 0.01, 0.2],
            radius: 1e-4,
        },
        Sphere {
            centre: [0.0, 30.0, -40.0],
            radius: 20.0,
        },
    ];
    let settings = ShadowSettings::default();
    let bound = LuminanceBound::from_equirect(&white);
    let layout = shadows::layout_shadows(&spheres, 0.0, &bound, &settings).unwrap();
    assert!(
        layout.cells.iter().all(|c| !c.contains(&1)),
        "a sphere below the ground is listed nowhere"
    );
    let points = [
        DVec3::new(0.0, 0.0, 0.0),   // inside the cutting sphere: every ray blocked
        DVec3::new(0.07, 0.0, 0.02), // still inside
        DVec3::new(0.5, 0.0, 0.0),   // above the buried sphere only
        DVec3::new(-0.3, 0.0, 0.2),  // under the tiny sphere
        DVec3::new(3.0, 0.0, 1.0),   // far from everything but the huge sphere
    ];
    let truth = sref::shadow_grid(&white, &points, Occluder::Spheres(&spheres));
    let (f_white, f_black, black_layout) = with_gpu(|ctx| {
        let (lw, _) = render::prepare_lighting(ctx, &white, Some(32), small_ibl())?;
        let fw = shadows::ground_factors(ctx, &lw, &layout, &settings, &points)?;
        renderer::gpu::destroy(ctx, lw);
        let (lb, _) = render::prepare_lighting(ctx, &black, Some(32), small_ibl())?;
        let fb = shadows::ground_factors(ctx, &lb, &layout, &settings, &points)?;
        renderer::gpu::destroy(ctx, lb);
        let black_layout = shadows::layout_shadows(
            &spheres,
            0.0,
            &LuminanceBound::from_equirect(&black),
            &settings,
        )?;
        Ok((fw, fb, black_layout))
    });
    println!(
        "F (gpu / truth): {:?}",
        f_white.iter().zip(&truth).collect::<Vec<_>>()
    );
    assert_eq!(f_white[0], 0.0);
    assert_eq!(f_white[1], 0.0);
    for (f, t) in f_white.iter().zip(&truth).skip(2) {
        assert!((f - t).abs() < 0.01, "F {f} truth {t}");
    }
    assert!(
        f_black.iter().all(|&f| f == 1.0),
        "black environment: {f_black:?}"
    );
    assert_eq!(
        black_layout.active_cells(),
        0,
        "nothing to draw under a black sky"
    );
    // Non-finite spheres are refused, naming the sphere.
    let mut bad = spheres.clone();
    bad[2].centre[1] = f32::NAN;
    let e = shadows::layout_shadows(&bad, 0.0, &bound, &settings).unwrap_err();
    assert!(e.to_string().contains("sphere 2"), "{e}");
}

#[test]
fn ground_pixels_equal_the_harness() {
    let (_, spheres) = bunny_spheres(8);
    // The object itself is a speck far off-screen, so every ground pixel is visible.
    let speck = renderer::model::uv_sphere(
        Vec3::new(0.0, 50.0, 50.0),
        1e-3,
        4,
        8,
        arlight_tests::material([1.0; 3], 0.0, 1.0),
    );
    let eq = Equirect::from_fn(128, 64, "sky", |d| {
        let t = d.y.max(0.0) as f32;
        [0.3 + 2.0 * t, 0.3 + 1.5 * t, 0.35 + t]
    });
    let bound = LuminanceBound::from_equirect(&eq);
    let settings = ShadowSettings::default();
    let layout = shadows::layout_shadows(&spheres, 0.0, &bound, &settings).unwrap();
    let camera = Camera {
        eye: Vec3::new(0.0, 0.6, 0.9),
        target: Vec3::ZERO,
        vfov_deg: 60.0,
        near: 0.05,
        far: 20.0,
    };
    let fs = FrameSettings {
        width: 80,
        height: 60,
        format: OutputFormat::LinearHdr,
        camera: Some(camera),
        ..Default::default()
    };
    let sh = Shadows {
        layout: layout.clone(),
        settings,
    };
    let (lit, plain, harness, hits) = with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting(ctx, &eq, Some(32), small_ibl())?;
        let (lit, _) = render::render_frame_with(ctx, &lighting, &speck, Some(&sh), &fs)?;
        let (plain, _) = render::render_frame_with(ctx, &lighting, &speck, None, &fs)?;
        let vp = camera.view_proj(80.0 / 60.0);
        let mut hits = Vec::new();
        for y in 0..60 {
            for x in 0..80 {
                let dir = arlight_tests::pixel_ray(vp, camera.eye, x, y, 80, 60);
                if dir.y < -1e-3 {
                    let t = -f64::from(camera.eye.y) / dir.y;
                    hits.push(((y * 80 + x) as usize, camera.eye.as_dvec3() + t * dir));
                }
            }
        }
        let pts: Vec<DVec3> = hits.iter().map(|h| h.1).collect();
        let harness = shadows::ground_factors(ctx, &lighting, &layout, &settings, &pts)?;
        renderer::gpu::destroy(ctx, lighting);
        Ok((lit, plain, harness, hits))
    });
    let mut worst = 0.0f64;
    let mut sum = 0.0;
    let mut shadowed = 0;
    for ((i, _), f) in hits.iter().zip(&harness) {
        let (a, b) = (lit.linear[*i], plain.linear[*i]);
        let ratio = f64::from(a[1]) / f64::from(b[1]).max(1e-6);
        let err = (ratio - f).abs();
        worst = worst.max(err);
        sum += err;
        if *f < 0.9 {
            shadowed += 1;
        }
    }
    let mean = sum / hits.len() as f64;
    println!(
        "{} ground pixels ({shadowed} with F < 0.9): |rendered/unshadowed − F_harness| mean {mean:.4} max {worst:.4}",
        hits.len()
    );
    assert!(shadowed > 20, "the shadow is on screen");
    // MSAA averages F over each pixel's samples; the harness takes the pixel centre.
    assert!(mean < 0.005 && worst < 0.05, "mean {mean} max {worst}");
}
