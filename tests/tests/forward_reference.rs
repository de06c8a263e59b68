//! The forward pass against a CPU float64 reference of the same shading, pixel by pixel: a sphere
//! (analytic ray hit → n, v) lit by the shipped courtyard map, and the background pixels (the
//! environment seen through the camera). A broken pass, a flipped axis or a wrong tone curve
//! cannot stay green.

use arlight_tests::{
    material, pixel_ray, ray_sphere, rel_err, render_models, shade_reference, uv_sphere, with_gpu,
};
use glam::{DVec3, Vec3};
use renderer::convolve::{Glossy, IblDesc};
use renderer::envmap::load_equirect;
use renderer::forward::OutputFormat;
use renderer::reference::{pbr_neutral, sample_equirect_bilinear, srgb_encode};
use renderer::render::FrameSettings;

const W: u32 = 160;
const H: u32 = 120;

/// The 8-bit value the pass should write for linear radiance `c`.
fn display(c: DVec3) -> DVec3 {
    let t = pbr_neutral(c);
    DVec3::new(srgb_encode(t.x), srgb_encode(t.y), srgb_encode(t.z)) * 255.0
}

#[test]
fn sphere_and_background_match_the_float64_shading() {
    // The fitted glossy levels (the default) are 1-3% RMS off the lobe, their worst texels ~10%
    // beside the sun. The split sum's correction reads them sharper than the surface (roughness ·
    // s, s down to 0.5 where the irradiance weight takes the lobe's wide part: the glossy metal's
    // 0.4 is read at 0.24-0.40, most of the sphere below 0.35, where the levels are 3.3% RMS,
    // worst 11.7%): ±10% of radiance (the glossy metal's worst pixel is 0.79 of it; with the (f, s)
    // lookup alone it was 0.70 of ±7%). The chain keeps its ±3% (worst 0.65 of it, 0.41 before:
    // the sharper reads fall between its 0.2 and 0.4 levels).
    check_glossy(Glossy::Fitted, 0.10);
    check_glossy(Glossy::Prefiltered, 0.03);
}

/// Renders the two spheres with the `glossy` levels and compares every pixel within ±`rel` of
/// radiance plus 2 codes.
fn check_glossy(glossy: Glossy, rel: f64) {
    let eq = load_equirect(&renderer::default_environment_path()).unwrap();
    let desc = IblDesc {
        glossy,
        ..IblDesc::default()
    };
    let centre = Vec3::new(0.0, 0.15, 0.0);
    let radius = 0.15f32;
    // Roughness on the chain's levels (m / 5): between them its trilinear blend of two lobes adds
    // its own error, measured separately (specular.rs).
    let cases = [
        ("rough dielectric", [0.8, 0.6, 0.4], 0.0, 0.6),
        ("glossy metal", [0.95, 0.93, 0.88], 1.0, 0.4),
    ];
    let settings = FrameSettings {
        width: W,
        height: H,
        format: OutputFormat::Srgb8,
        ..Default::default()
    };
    // A fine tessellation: the interpolated normal stays within 0.1° of the true sphere's.
    let models: Vec<_> = cases
        .iter()
        .map(|&(_, base, metallic, roughness)| {
            uv_sphere(centre, radius, 96, 192, material(base, metallic, roughness))
        })
        .collect();
    let models: Vec<_> = models.iter().collect();
    let (frames, lookup) = with_gpu(|ctx| render_models(ctx, &eq, None, desc, &models, &settings));
    for ((name, base, metallic, roughness), frame) in cases.iter().zip(&frames) {
        let cam = frame.camera;
        let vp = cam.view_proj(W as f32 / H as f32);
        let eye = cam.eye.as_dvec3();
        let (mut object_px, mut background_px, mut worst_obj, mut worst_bg) =
            (0, 0, 0.0f64, 0.0f64);
        for y in (2..H).step_by(4) {
            for x in (2..W).step_by(4) {
                let d = pixel_ray(vp, cam.eye, x, y, W, H);
                let i = 4 * (y * W + x) as usize;
                let got = DVec3::new(
                    frame.rgba8[i] as f64,
                    frame.rgba8[i + 1] as f64,
                    frame.rgba8[i + 2] as f64,
                );
                match ray_sphere(eye, d, centre.as_dvec3(), radius as f64) {
                    Some(p) => {
                        let n = (p - centre.as_dvec3()).normalize();
                        let v = -d;
                        if n.dot(v) < 0.35 {
                            continue; // near the silhouette: MSAA edge pixels, skip
                        }
                        let c = shade_reference(
                            &eq,
                            n,
                            v,
                            Vec3::from(*base).as_dvec3(),
                            *metallic as f64,
                            *roughness as f64,
                            &lookup,
                        );
                        let want = display(c);
                        // ±rel in radiance (irradiance ≤1%, the rest the glossy levels), 8-bit output.
                        let tol = (display(c * (1.0 + rel)) - display(c * (1.0 - rel))).abs() * 0.5
                            + DVec3::splat(2.0);
                        let err = (got - want).abs();
                        worst_obj = worst_obj.max((err / tol).max_element());
                        assert!(
                            err.cmple(tol).all(),
                            "{name}: object pixel ({x},{y}) n={n:.3}: GPU {got:.1} vs float64 {want:.1} (tolerance {tol:.1})"
                        );
                        object_px += 1;
                    }
                    None => {
                        // The background samples the cube map, a second bilinear resampling of
                        // the map (256² faces from 1024 columns): compare where the map is smooth
                        // at the scale of a cube texel, so the test measures the pass, not the blur.
                        let c = sample_equirect_bilinear(&eq, d);
                        let t1 = d.cross(DVec3::Y).normalize();
                        let t2 = d.cross(t1);
                        let step = 2.0 / 256.0;
                        let spread = [t1, -t1, t2, -t2]
                            .iter()
                            .map(|t| {
                                rel_err(
                                    sample_equirect_bilinear(&eq, (d + *t * step).normalize()),
                                    c,
                                )
                            })
                            .fold(0.0f64, f64::max);
                        if spread > 0.03 {
                            continue;
                        }
                        let want = display(c);
                        let tol =
                            (display(c * 1.10) - display(c * 0.90)).abs() * 0.5 + DVec3::splat(2.0);
                        let err = (got - want).abs();
                        worst_bg = worst_bg.max((err / tol).max_element());
                        assert!(
                            err.cmple(tol).all(),
                            "{name}: background pixel ({x},{y}) dir={d:.3}: GPU {got:.1} vs float64 {want:.1} (tolerance {tol:.1})"
                        );
                        background_px += 1;
                    }
                }
            }
        }
        println!(
            "{glossy:?} {name}: {object_px} object pixels (worst {worst_obj:.2} of tolerance), {background_px} background pixels (worst {worst_bg:.2})"
        );
        assert!(
            object_px >= 10 && background_px >= 10,
            "too few pixels compared"
        );
    }
}
