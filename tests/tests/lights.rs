//! Dominant lights plus a coarse residual against the float64 irradiance: on the real maps, what
//! the lights buy over a coarse brute-force sum of the same 2048 texels in float64, and the GPU
//! method (`Diffuse::Lights`) against the truth; on hard cases, the GPU passes against their
//! float64 twin (`lights::extract_blocks`). The float64 method's own hard cases are unit tests in
//! renderer/src/convolve/dominant_lights.

use arlight_tests::shared_data;
use glam::DVec3;
use renderer::envmap::{downsample_equirect, load_equirect, Equirect};
use renderer::lights::{self, ExtractSettings};
use renderer::reference;

fn rel_rms(got: &[DVec3], truth: &[DVec3]) -> (f64, f64) {
    let (mut s2, mut worst) = (0.0, 0.0f64);
    for (g, t) in got.iter().zip(truth) {
        let e = (*g - *t).length() / t.length().max(1e-12);
        s2 += e * e;
        worst = worst.max(e);
    }
    ((s2 / got.len() as f64).sqrt(), worst)
}

#[test]
fn lights_plus_a_coarse_residual_on_the_real_maps() {
    let normals = reference::fibonacci_sphere(400);
    let mut worst_map = 0.0f64;
    let mut worst_gpu = 0.0f64;
    for name in renderer::envmap::REAL_MAPS {
        let e = load_equirect(&shared_data().join("env").join(name)).unwrap();
        let truth = reference::irradiance_many(&e, &normals);
        // The residual at 64x32 (2048 texels, the cost of a 6x18² cube sum).
        let coarse = |m: &Equirect| lights::texels(&downsample_equirect(m, m.width / 64));
        let plain: Vec<DVec3> = {
            let t = coarse(&e);
            normals
                .iter()
                .map(|n| lights::sum_irradiance(&t, *n))
                .collect()
        };
        let mut texels = lights::texels(&e);
        let found = lights::extract(&mut texels, &ExtractSettings::default());
        let mut residual = e.clone();
        for (dst, t) in residual.texels.iter_mut().zip(&texels) {
            *dst = t.radiance.as_vec3().into();
        }
        let rt = coarse(&residual);
        let split: Vec<DVec3> = normals
            .iter()
            .map(|n| {
                lights::sum_irradiance(&rt, *n)
                    + found.iter().map(|l| l.irradiance(*n)).sum::<DVec3>()
            })
            .collect();
        let (p_rms, p_max) = rel_rms(&plain, &truth);
        let (s_rms, s_max) = rel_rms(&split, &truth);
        worst_map = worst_map.max(s_rms);
        // The GPU method (Diffuse::Lights) on the same normals, and its float64 twin.
        let (gpu_lights, gpu, twin) =
            gpu_and_twin(&e, environment::face_size_for(e.width), &normals);
        let twin_e: Vec<DVec3> = normals.iter().map(|n| twin.irradiance(*n)).collect();
        let (g_rms, g_max) = rel_rms(&gpu, &truth);
        worst_gpu = worst_gpu.max(g_rms);
        println!(
            "{name:<18} GPU: {} light(s), {:.3}% RMS (max {:.2}%); its twin {:.3}%",
            gpu_lights.len(),
            g_rms * 100.0,
            g_max * 100.0,
            rel_rms(&twin_e, &truth).0 * 100.0
        );
        assert!(s_rms <= p_rms + 1e-12, "{name}: the lights made it worse");
        println!(
            "{name:<18} {} light(s): 64x32 sum {:.3}% RMS (max {:.2}%); lights + 64x32 residual {:.3}% (max {:.2}%)",
            found.len(),
            p_rms * 100.0,
            p_max * 100.0,
            s_rms * 100.0,
            s_max * 100.0
        );
    }
    // Measured: 0.07-0.30% RMS on every map (worst night, 5 lights; 2.7% without them), against
    // 0.16-2.7% for the plain 64x32 sum and 0.13-0.99% for the GPU's 6x64² brute force.
    assert!(worst_map < 0.005, "worst map {worst_map}");
    // The GPU method, measured: 0.08-0.47% RMS (night worst; the GPU's 64² brute force 0.07-1.0%).
    assert!(worst_gpu < 0.005, "GPU, worst map {worst_gpu}");
}

use arlight_tests::{probes, rgb, with_gpu};
use renderer::convolve::{self, Diffuse, GpuLight, IblDesc, LightSettings};
use renderer::lights::BlockSplit;
use renderer::{environment, render};

/// The lights path (`Diffuse::Lights`) on `eq` at `face`² cube faces: the GPU's lights, its
/// irradiance cube read at `normals` through the forward pass's lookup, and the float64 twin run
/// on the very extraction level the GPU read (so the two see the same fp16 texels).
fn gpu_and_twin(
    eq: &Equirect,
    face: u32,
    normals: &[DVec3],
) -> (Vec<GpuLight>, Vec<DVec3>, BlockSplit) {
    let settings = LightSettings::default();
    with_gpu(|ctx| {
        let desc = IblDesc {
            diffuse: Diffuse::Lights(settings),
            specular_size: 8,
            ..IblDesc::default()
        };
        let (lighting, _) = render::prepare_lighting(ctx, eq, Some(face), desc)?;
        let run = (|| {
            let found = lighting
                .ibl
                .read_lights()?
                .expect("the lights path has lights");
            let got = convolve::probe(ctx, &lighting.env, &lighting.ibl, &probes(normals))?;
            let (source, residual) = convolve::light_sizes(face);
            let level = lighting
                .env
                .level_of_size(source)
                .expect("extraction level");
            let texels: Vec<DVec3> = environment::read_cube_level(ctx, &lighting.env.cube, level)?
                .iter()
                .map(|t| DVec3::new(t[0] as f64, t[1] as f64, t[2] as f64))
                .collect();
            let twin = lights::extract_blocks(
                &texels,
                source as usize,
                residual as usize,
                &settings.into(),
            );
            Ok((found, got.iter().map(|g| rgb(g.irradiance)).collect(), twin))
        })();
        renderer::gpu::destroy(ctx, lighting);
        run
    })
}

fn dir_of(l: &GpuLight) -> DVec3 {
    DVec3::new(
        l.dir_solid_angle[0] as f64,
        l.dir_solid_angle[1] as f64,
        l.dir_solid_angle[2] as f64,
    )
}

/// The hard cases of the GPU passes against their float64 twin and against the float64 truth of
/// the map: a one-texel sun at 10⁵× the sky above the horizon and one on it, two suns, an
/// all-bright map and a black one. Lights: the same count, direction within 0.01°, flux within
/// 0.1%; irradiance finite, and within the bounds below of the twin and of the truth.
#[test]
fn gpu_lights_match_their_float64_twin_on_the_hard_cases() {
    let normals = reference::fibonacci_sphere(200);
    let sun = |row: usize, col: usize, rgb: [f32; 3]| {
        let mut e = sky(512);
        let w = e.width;
        e.texels[row * w + col] = rgb;
        e
    };
    let mut two = sun(60, 100, [3e4, 2.8e4, 2.5e4]);
    two.texels[90 * 512 + 400] = [1e4; 3];
    let cases = [
        (
            "sun 1e5x the sky, 48° up",
            sun(60, 100, [5e4, 4.5e4, 4e4]),
            1,
        ),
        ("sun on the horizon", sun(128, 300, [5e4, 4.5e4, 4e4]), 1),
        ("two suns", two, 2),
        ("all bright", Equirect::constant(512, 256, [1e4; 3]), 0),
        ("black", Equirect::constant(512, 256, [0.0; 3]), 0),
    ];
    for (name, eq, expected) in cases {
        let (found, got, twin) = gpu_and_twin(&eq, 128, &normals);
        assert_eq!(found.len(), expected, "{name}: {found:?}");
        assert_eq!(
            found.len(),
            twin.lights.len(),
            "{name}: twin {:?}",
            twin.lights
        );
        for (g, t) in found.iter().zip(&twin.lights) {
            let d = dir_of(g).normalize();
            let angle = d.cross(t.dir).length().atan2(d.dot(t.dir)).to_degrees();
            let flux = DVec3::new(g.flux[0] as f64, g.flux[1] as f64, g.flux[2] as f64);
            assert!(angle < 0.01, "{name}: direction {angle}° off the twin");
            assert!(
                (flux - t.flux).length() < 1e-3 * t.flux.length(),
                "{name}: flux {flux} vs {}",
                t.flux
            );
            let omega = g.dir_solid_angle[3] as f64;
            assert!(
                (omega - t.solid_angle).abs() < 1e-5 + 1e-3 * t.solid_angle,
                "{name}: Ω {omega} vs {}",
                t.solid_angle
            );
        }
        let truth = reference::irradiance_many(&eq, &normals);
        let twin_e: Vec<DVec3> = normals.iter().map(|n| twin.irradiance(*n)).collect();
        // Finite, never negative, never above the whole map's flux over pi (fp32 lights, fp16 cube).
        let flux: f64 = reference::texels(&eq)
            .iter()
            .map(|t| renderer::color::luminance(t.radiance) * t.omega)
            .sum();
        assert!(
            got.iter().all(|g| g.is_finite()
                && g.min_element() >= 0.0
                && renderer::color::luminance(*g) <= 1.01 * flux / std::f64::consts::PI),
            "{name}"
        );
        if expected == 0 && eq.texels[0][0] == 0.0 {
            assert!(
                got.iter().all(|g| *g == DVec3::ZERO),
                "{name}: black map, non-zero irradiance"
            );
            continue;
        }
        let (vs_twin, vs_twin_max) = rel_rms(&got, &twin_e);
        let (vs_truth, vs_truth_max) = rel_rms(&got, &truth);
        let (twin_truth, _) = rel_rms(&twin_e, &truth);
        println!(
            "{name:<26} {} light(s): GPU vs twin {:.3}% RMS (max {:.2}%), vs truth {:.3}% (max {:.2}%); twin vs truth {:.3}%",
            found.len(),
            vs_twin * 100.0,
            vs_twin_max * 100.0,
            vs_truth * 100.0,
            vs_truth_max * 100.0,
            twin_truth * 100.0
        );
        // Measured: 0.07-0.14% RMS against the twin (the irradiance cube's interpolation), 0.20-0.34%
        // against the truth.
        assert!(
            vs_twin < 0.003 && vs_truth < 0.005,
            "{name}: {vs_twin} {vs_truth}"
        );
    }
}

/// A sky brighter towards the zenith over a dim ground.
fn sky(width: usize) -> Equirect {
    Equirect::from_fn(width, width / 2, "sky", |d| {
        let l = if d.y > 0.0 {
            0.5 + 0.5 * d.y as f32
        } else {
            0.1
        };
        [l * 0.8, l * 0.9, l]
    })
}
