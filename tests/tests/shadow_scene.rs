//! The whole sphere shadow on the GPU (shadow_scene.glsl through the ground shadow texture, what
//! ground.frag shades with) against the float64 ray-traced truth, the texture's bilinear fetch
//! against evaluating F at the point itself, the catcher's culling against evaluating every sphere
//! everywhere, the forward pass's ground pixels (seen from above and at a grazing angle) against
//! F at the pixels' ground points, and the scene-level hard cases.

use arlight_tests::{shared_data, with_gpu};
use glam::{DVec3, Vec3};
use renderer::convolve::{Diffuse, IblDesc};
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
    let (_, spheres_100) = bunny_spheres(100);
    let courtyard = load_equirect(&shared_data().join("env/courtyard.hdr")).unwrap();
    let small = sref::downsample_equirect(&courtyard, 8);
    let points = sref::ground_grid(0.3, 12);
    let truth_spheres = sref::shadow_grid(&small, &points, Occluder::Spheres(&spheres));
    let bvh = Bvh::build(&model);
    let truth_mesh = sref::shadow_grid(&small, &points, Occluder::Mesh(&bvh));
    let truth_spheres_100 = sref::shadow_grid(&small, &points, Occluder::Spheres(&spheres_100));
    let bound = LuminanceBound::from_equirect(&courtyard);
    let results = with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting(ctx, &courtyard, Some(64), small_ibl())?;
        let mut out = Vec::new();
        for combine in [Combine::Product, Combine::Pairwise, Combine::Union] {
            let settings = ShadowSettings {
                combine,
                ..Default::default()
            };
            let layout = shadows::layout_shadows(&spheres, 0.0, &bound, &settings)?;
            out.push(
                shadows::ground_factors(ctx, &lighting, &layout, &settings, &points)?.textured,
            );
        }
        // More spheres: the union by exclusion must follow the mesh better, not worse.
        let settings = ShadowSettings::default();
        let layout = shadows::layout_shadows(&spheres_100, 0.0, &bound, &settings)?;
        out.push(shadows::ground_factors(ctx, &lighting, &layout, &settings, &points)?.textured);
        renderer::gpu::destroy(ctx, lighting);
        Ok(out)
    });
    let (sm, sx) = stats(&truth_spheres, &truth_mesh);
    println!("bunny, 16 spheres, courtyard, 12x12 grid over ±0.3 m: |F − F_true| mean / max");
    println!("  decomposition (spheres vs mesh, both ray-traced): {sm:.4} / {sx:.4}");
    let product = stats(&results[0], &truth_spheres);
    let pairwise = stats(&results[1], &truth_spheres);
    let pairwise_mesh = stats(&results[1], &truth_mesh);
    let union = stats(&results[2], &truth_spheres);
    let union_mesh = stats(&results[2], &truth_mesh);
    println!("  union    vs spheres {:.4} / {:.4}", union.0, union.1);
    println!(
        "  union    vs mesh    {:.4} / {:.4}",
        union_mesh.0, union_mesh.1
    );
    let union_100_mesh = stats(&results[3], &truth_mesh);
    let union_100 = stats(&results[3], &truth_spheres_100);
    let dec_100 = stats(&truth_spheres_100, &truth_mesh);
    println!(
        "  100 spheres: decomposition {:.4} / {:.4}, union vs spheres {:.4} / {:.4}",
        dec_100.0, dec_100.1, union_100.0, union_100.1
    );
    println!(
        "  union, 100 spheres, vs mesh {:.4} / {:.4}",
        union_100_mesh.0, union_100_mesh.1
    );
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
    // The union by exclusion (the default): measured 0.0065 / 0.097 against the spheres at 16,
    // 0.0049 / 0.041 at 100; 0.021 against the mesh at 16, 0.019 at 100 (the cone-sampled union it
    // replaced: 0.013 / 0.31 and 0.027).
    assert!(union.0 < 0.01 && union.1 < 0.15, "{union:?}");
    assert!(union_100.0 < 0.01 && union_100.1 < 0.15, "{union_100:?}");
    assert!(union_mesh.0 < 0.025, "{union_mesh:?}");
    assert!(
        union_100_mesh.0 <= union_mesh.0,
        "100 spheres {union_100_mesh:?}, 16 {union_mesh:?}"
    );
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
        let a = shadows::ground_factors(ctx, &lighting, &la, &culled, &points)?.direct;
        let b = shadows::ground_factors(ctx, &lighting, &lb, &everything, &points)?.direct;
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
        let fw = shadows::ground_factors(ctx, &lw, &layout, &settings, &points)?.direct;
        renderer::gpu::destroy(ctx, lw);
        let (lb, _) = render::prepare_lighting(ctx, &black, Some(32), small_ibl())?;
        let fb = shadows::ground_factors(ctx, &lb, &layout, &settings, &points)?.textured;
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

/// The forward pass's ground pixels from `camera`: per visible ground pixel, (rendered /
/// unshadowed green, F evaluated at the pixel's ground point itself, F of the texture there).
fn ground_pixels(camera: Camera, spheres: &[Sphere]) -> Vec<(f64, f64, f64)> {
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
    let layout = shadows::layout_shadows(spheres, 0.0, &bound, &settings).unwrap();
    let (w, h) = (80u32, 60u32);
    let fs = FrameSettings {
        width: w,
        height: h,
        format: OutputFormat::LinearHdr,
        camera: Some(camera),
        ..Default::default()
    };
    let sh = Shadows {
        layout: layout.clone(),
        settings,
    };
    with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting(ctx, &eq, Some(32), small_ibl())?;
        let (lit, _) = render::render_frame_with(ctx, &lighting, &speck, Some(&sh), &fs)?;
        let (plain, _) = render::render_frame_with(ctx, &lighting, &speck, None, &fs)?;
        let vp = camera.view_proj(w as f32 / h as f32);
        let mut hits = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let dir = arlight_tests::pixel_ray(vp, camera.eye, x, y, w, h);
                if dir.y < -1e-3 {
                    let t = -f64::from(camera.eye.y) / dir.y;
                    hits.push(((y * w + x) as usize, camera.eye.as_dvec3() + t * dir));
                }
            }
        }
        let pts: Vec<DVec3> = hits.iter().map(|h| h.1).collect();
        let shadows::GroundFactors {
            direct,
            textured: tex,
        } = shadows::ground_factors(ctx, &lighting, &layout, &settings, &pts)?;
        renderer::gpu::destroy(ctx, lighting);
        Ok(hits
            .iter()
            .zip(direct.iter().zip(&tex))
            .map(|((i, _), (&d, &t))| {
                let (a, b) = (lit.linear[*i], plain.linear[*i]);
                (f64::from(a[1]) / f64::from(b[1]).max(1e-6), d, t)
            })
            .collect())
    })
}

#[test]
fn ground_pixels_equal_f_at_their_ground_points() {
    let (_, spheres) = bunny_spheres(8);
    let above = Camera {
        eye: Vec3::new(0.0, 0.6, 0.9),
        target: Vec3::ZERO,
        vfov_deg: 60.0,
        near: 0.05,
        far: 20.0,
    };
    // 4 degrees above the ground: a pixel's footprint is ~14 times longer than wide, so texels
    // or swimming would show here first.
    let grazing = Camera {
        eye: Vec3::new(0.0, 0.07, 1.0),
        target: Vec3::new(0.0, 0.0, 0.0),
        vfov_deg: 40.0,
        near: 0.01,
        far: 20.0,
    };
    for (name, camera) in [("above", above), ("grazing", grazing)] {
        let px = ground_pixels(camera, &spheres);
        let (mut worst_t, mut sum_t, mut worst_d, mut sum_d, mut shadowed) =
            (0.0f64, 0.0, 0.0f64, 0.0, 0);
        for &(ratio, direct, textured) in &px {
            worst_t = worst_t.max((ratio - textured).abs());
            sum_t += (ratio - textured).abs();
            worst_d = worst_d.max((ratio - direct).abs());
            sum_d += (ratio - direct).abs();
            shadowed += (direct < 0.9) as usize;
        }
        let n = px.len() as f64;
        let (mean_t, mean_d) = (sum_t / n, sum_d / n);
        println!(
            "{name}: {} ground pixels ({shadowed} with F < 0.9): |rendered/unshadowed − F| \
             mean / max: against the texture fetch {mean_t:.4} / {worst_t:.4}, against F at the \
             point {mean_d:.4} / {worst_d:.4}",
            px.len()
        );
        assert!(shadowed > 20, "{name}: the shadow is on screen");
        // MSAA averages F over each pixel's samples; the probes take the pixel centre.
        // Measured: 0.0003-0.0004 / 0.0008 against the fetch, 0.0005-0.0009 / 0.004-0.007
        // against F at the point.
        assert!(
            mean_t < 0.002 && worst_t < 0.01,
            "{name}: {mean_t} {worst_t}"
        );
        assert!(
            mean_d < 0.003 && worst_d < 0.03,
            "{name}: {mean_d} {worst_d}"
        );
    }
}

#[test]
fn shadow_texture_against_f_at_the_point() {
    let courtyard = load_equirect(&shared_data().join("env/courtyard.hdr")).unwrap();
    let bound = LuminanceBound::from_equirect(&courtyard);
    let settings = ShadowSettings::default();
    with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting(ctx, &courtyard, Some(64), small_ibl())?;
        for count in [1, 16, 256] {
            let (_, spheres) = bunny_spheres(count);
            let layout = shadows::layout_shadows(&spheres, 0.0, &bound, &settings)?;
            // Points scattered over the region (a lattice incommensurate with the texels).
            let [x0, z0, x1, z1] = layout.region.map(f64::from);
            let points: Vec<DVec3> = (0..4000)
                .map(|i| {
                    let (u, v) = (
                        (i as f64 * 0.618_034).fract(),
                        (i as f64 * 0.754_878).fract(),
                    );
                    DVec3::new(x0 + u * (x1 - x0), 0.0, z0 + v * (z1 - z0))
                })
                .collect();
            let shadows::GroundFactors {
                direct: d,
                textured: t,
            } = shadows::ground_factors(ctx, &lighting, &layout, &settings, &points)?;
            let (mean, max) = stats(&d, &t);
            let w = shadows::texture_warp(&layout, &settings);
            // F jumps to 0 across the circle where a sphere cuts the ground (inside it every
            // ray is blocked): the texture's signed distance to that circle keeps the step where
            // it is (shadow_contact). Printed apart: the points within two texels of a circle.
            let near_a_cut = |p: DVec3| {
                let m = (p.x - w.centre[0]).abs().max((p.z - w.centre[1]).abs());
                let texel = w.texel_at(m);
                spheres.iter().any(|s| {
                    let (c, r) = (DVec3::from(s.centre.map(f64::from)), f64::from(s.radius));
                    let ring = (r * r - c.y * c.y).max(0.0).sqrt();
                    let rho = ((p.x - c.x).powi(2) + (p.z - c.z).powi(2)).sqrt();
                    c.y.abs() < r && (rho - ring).abs() < 2.0 * texel
                })
            };
            let (far_max, worst) = (0..points.len())
                .filter(|&i| !near_a_cut(points[i]))
                .map(|i| ((d[i] - t[i]).abs(), i))
                .fold((0.0f64, 0), |a, b| if b.0 > a.0 { b } else { a });
            println!(
                "{count:>3} spheres: texture {0}x{0} (texel {1:.4} m at the centre) over \
                 {2:.2}x{3:.2} m: |F_texture − F| mean {mean:.5}, max {max:.4} ({far_max:.4} \
                 away from where spheres cut the ground, at {4:?})",
                w.texels,
                w.texel_at(0.0),
                x1 - x0,
                z1 - z0,
                points[worst]
            );
            // Measured over all points, the circles' neighbourhoods included: mean 0.0001-0.0003,
            // max 0.014 (1 sphere, 240 texels), 0.011 (16), 0.037 (256, by a 1 cm sphere under the
            // bunny: the size rule asks 491 texels there, max_texels allows 256). With 128 texels
            // at most and no signed distance: 0.035-0.078 away from the circles, 0.8 beside them.
            assert!(mean < 0.001 && max < 0.05, "{count} spheres: {mean} {max}");
        }
        renderer::gpu::destroy(ctx, lighting);
        Ok(())
    });
}

#[test]
fn a_lighting_change_is_spread_over_bands_of_rows() {
    let (_, spheres) = bunny_spheres(4);
    let sky = Equirect::constant(64, 32, [1.0; 3]);
    let settings = ShadowSettings::default();
    let layout = shadows::layout_shadows(
        &spheres,
        0.0,
        &LuminanceBound::from_equirect(&sky),
        &settings,
    )
    .unwrap();
    with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting(ctx, &sky, Some(16), small_ibl())?;
        let mut g = shadows::ShadowGpu::new(ctx, &layout, &lighting, &settings)?;
        let n = g.warp.texels;
        let none = renderer::environment::Faces::NONE;
        let all = renderer::environment::Faces::ALL;
        // A new layout is written whole, then nothing until the lighting changes; a frame
        // between the irradiance's two parts writes it whole too (the forward pass reads it)
        // and leaves it for the next frame to write whole again, and otherwise waits.
        assert_eq!(g.schedule_halfway(), Some(0..n));
        assert_eq!(g.schedule(all), Some(0..n));
        assert_eq!(g.schedule(none), None);
        assert_eq!(g.schedule_halfway(), None);
        // A change: update_slices bands that tile the rows, one per frame, changed or not.
        let mut covered = vec![0u32; n as usize];
        for frame in 0..settings.update_slices {
            let changed = if frame == 0 { all } else { none };
            let rows = g.schedule(changed).expect("a band per frame");
            for r in rows {
                covered[r as usize] += 1;
            }
        }
        assert!(covered.iter().all(|&c| c == 1), "{covered:?}");
        assert_eq!(g.schedule(none), None, "converged");
        // A change in the middle of a round restarts it.
        g.schedule(all);
        g.schedule(none);
        let mut left = 0;
        while g.schedule(all).is_some() && left < 10 {
            left += 1;
        }
        assert_eq!(left, 10, "a changing lighting keeps the bands going");
        renderer::gpu::destroy(ctx, g);
        renderer::gpu::destroy(ctx, lighting);
        Ok(())
    });
}

/// A sky of 0.5 with a sun disc of radius 2.5° and radiance `sun` at `elevation_deg`.
fn sun_sky(elevation_deg: f64, sun: f32) -> Equirect {
    let e = elevation_deg.to_radians();
    let d = DVec3::new(e.cos(), e.sin(), 0.0);
    let cos_r = 2.5f64.to_radians().cos();
    Equirect::from_fn(512, 256, "sun sky", move |w| {
        if w.dot(d) >= cos_r {
            [sun; 3]
        } else {
            [0.5; 3]
        }
    })
}

#[test]
fn hard_scenes_against_the_ray_traced_spheres() {
    let settings = ShadowSettings::default();
    let pile: Vec<Sphere> = (0..256)
        .map(|i| {
            // 256 spheres all over one ground point: a column of heavily overlapping balls.
            let a = i as f32 * 2.399;
            let r = 0.02 * (i % 7) as f32;
            Sphere {
                centre: [r * a.cos(), 0.15 + 0.001 * i as f32, r * a.sin()],
                radius: 0.08,
            }
        })
        .collect();
    let lifted = vec![Sphere {
        centre: [0.0, 0.6, 0.0],
        radius: 0.15,
    }];
    // A sphere crossing the horizon as seen from the points, with the sun behind it.
    let crossing = vec![Sphere {
        centre: [0.6, 0.05, 0.0],
        radius: 0.2,
    }];
    let cases: Vec<(&str, Equirect, Vec<Sphere>, f64, f64)> = vec![
        (
            "256 spheres over one point, sun 60°",
            sun_sky(60.0, 200.0),
            pile,
            0.008,
            0.06,
        ),
        (
            "object lifted 0.45 m, sun 70°",
            sun_sky(70.0, 200.0),
            lifted,
            0.008,
            0.06,
        ),
        (
            "crossing the horizon, sun 5° behind it",
            sun_sky(5.0, 200.0),
            crossing.clone(),
            0.008,
            0.06,
        ),
        (
            "sun exactly at the horizon",
            sun_sky(0.0, 200.0),
            crossing,
            0.008,
            0.06,
        ),
    ];
    // Measured with the lights: mean 0.0004-0.0048, max 0.006-0.027 (the sun's shadow kept
    // sharp through its edge coordinate); without them 0.002-0.012 / 0.04-0.34, the sun seen
    // through the caps' MIP lookups. With the cone-sampled union: 0.004-0.008 / 0.13-0.20.
    let mut failed: Vec<String> = Vec::new();
    for (name, map, spheres, mean_bound, max_bound) in cases {
        let bound = LuminanceBound::from_equirect(&map);
        let layout = shadows::layout_shadows(&spheres, 0.0, &bound, &settings).unwrap();
        let points: Vec<DVec3> = sref::ground_grid(0.8, 16);
        let truth = sref::shadow_grid(&map, &points, Occluder::Spheres(&spheres));
        // With the lighting stage's dominant lights (the default) and without (the caps see the
        // whole environment, the sun through whichever MIP texel they meet).
        let run = |diffuse: Diffuse| {
            with_gpu(|ctx| {
                let desc = IblDesc {
                    diffuse,
                    ..small_ibl()
                };
                let (lighting, _) = render::prepare_lighting(ctx, &map, Some(128), desc)?;
                let f = shadows::ground_factors(ctx, &lighting, &layout, &settings, &points)
                    .map(|g| g.textured);
                renderer::gpu::destroy(ctx, lighting);
                f
            })
        };
        let f = run(Diffuse::Lights(Default::default()));
        let (mean, max) = stats(&f, &truth);
        let (mean_caps, max_caps) = stats(&run(Diffuse::BruteForce), &truth);
        let darkest = truth.iter().cloned().fold(1.0, f64::min);
        println!("{name}: |F − F_true| mean {mean:.4} max {max:.4}; without the lights {mean_caps:.4} / {max_caps:.4} (darkest truth {darkest:.3})");
        assert!(
            f.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)),
            "{name}"
        );
        if mean >= mean_bound || max >= max_bound {
            failed.push(format!("{name}: mean {mean}, max {max}"));
        }
    }
    assert!(failed.is_empty(), "{failed:?}");
}
