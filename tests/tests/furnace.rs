//! White furnace: under a constant environment, a white diffuse sphere and white metals of any
//! roughness reflect exactly the environment (energy conservation of the IBL, multiple scattering
//! included). Also the seed's six-colour cube (Fig. 4): it renders finite everywhere.

use arlight_tests::{material, rel_err, uv_sphere, with_gpu};
use glam::Vec3;
use renderer::convolve::IblDesc;
use renderer::envmap::Equirect;
use renderer::forward::OutputFormat;
use renderer::model::Material;
use renderer::reference;
use renderer::render::{self, FrameSettings};

const L: f32 = 0.5;

fn small_ibl() -> IblDesc {
    IblDesc {
        irradiance_size: 16,
        irradiance_source_size: 32,
        specular_size: 32,
        specular_levels: 6,
        ..Default::default()
    }
}

/// Renders the sphere under `eq` (linear HDR output) once per material.
fn render_spheres(eq: &Equirect, materials: &[Material], size: u32) -> Vec<Vec<[f32; 4]>> {
    with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting(ctx, eq, Some(32), small_ibl())?;
        let settings = FrameSettings {
            width: size,
            height: size,
            format: OutputFormat::LinearHdr,
            ..Default::default()
        };
        let mut frames = Vec::new();
        for m in materials {
            let model = uv_sphere(Vec3::new(0.0, 0.15, 0.0), 0.15, 32, 64, m.clone());
            match render::render_frame(ctx, &lighting, &model, &settings) {
                Ok((f, _)) => frames.push(f.linear),
                Err(e) => {
                    renderer::gpu::destroy(ctx, lighting);
                    return Err(e);
                }
            }
        }
        renderer::gpu::destroy(ctx, lighting);
        Ok(frames)
    })
}

#[test]
fn white_furnace_returns_the_albedo() {
    let eq = Equirect::constant(64, 32, [L; 3]);
    let materials = [
        material([0.0; 3], 0.0, 0.5), // black dielectric: finds the sphere's pixels
        material([1.0; 3], 0.0, 0.5), // white diffuse (dielectric, F0 = 0.04)
        material([1.0; 3], 0.0, 1.0), // white, fully rough
        material([1.0; 3], 1.0, 1.0), // rough white metal
        material([1.0; 3], 1.0, 0.5), // white metal
        material([1.0; 3], 1.0, 0.05), // polished white metal
    ];
    let frames = render_spheres(&eq, &materials, 96);
    let sphere: Vec<usize> = (0..frames[0].len())
        .filter(|&i| frames[0][i][0] < 0.8 * L)
        .collect();
    assert!(
        sphere.len() > 96 * 96 / 20,
        "the sphere covers only {} pixels",
        sphere.len()
    );
    for (m, frame) in materials.iter().zip(&frames).skip(1) {
        let mut worst = 0.0f32;
        for &i in &sphere {
            for v in &frame[i][..3] {
                worst = worst.max((v - L).abs() / L);
            }
        }
        println!(
            "furnace metallic {} roughness {}: worst relative deviation {:.3}% over {} pixels",
            m.metallic_factor,
            m.roughness_factor,
            worst * 100.0,
            sphere.len()
        );
        assert!(
            worst <= 0.01,
            "metallic {} roughness {}: deviates {worst} from the albedo",
            m.metallic_factor,
            m.roughness_factor
        );
    }
}

#[test]
fn six_colour_cube_renders_finite_and_its_irradiance_matches_float64() {
    let eq = Equirect::six_colour(256, 128);
    let frames = render_spheres(&eq, &[material([1.0; 3], 0.0, 0.8)], 64);
    for p in &frames[0] {
        assert!(
            p.iter().all(|v| v.is_finite() && *v >= 0.0),
            "non-finite or negative pixel {p:?}"
        );
    }
    // Irradiance at spread normals and at the face centres / edges / corners, against float64.
    let mut normals = reference::fibonacci_sphere(300);
    for face in 0..6 {
        for (s, t) in [(0.5, 0.5), (0.0, 0.5), (0.0, 0.0)] {
            normals.push(reference::cube_dir(face, s, t));
        }
    }
    let truth = reference::irradiance_many(&eq, &normals);
    let got = arlight_tests::gpu_irradiance(&eq, Some(64), &normals);
    let mut worst = 0.0f64;
    for (g, t) in got.iter().zip(&truth) {
        worst = worst.max(rel_err(*g, *t));
    }
    println!(
        "six-colour cube: max relative irradiance error {:.3}%",
        worst * 100.0
    );
    assert!(worst < 0.01, "six-colour irradiance error {worst}");
}
