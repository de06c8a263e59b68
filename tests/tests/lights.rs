//! Dominant lights plus a coarse residual against the float64 irradiance, on the real maps: what
//! the lights buy over a coarse brute-force sum of the same 2048 texels (a twelfth of the 6x64²
//! brute force), in float64. The method's own hard cases are unit tests in
//! renderer/src/lights.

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
    for name in [
        "city.hdr",
        "courtyard.hdr",
        "forest.hdr",
        "grace_latlong.exr",
        "interior.hdr",
        "night.hdr",
        "studio.hdr",
        "sunrise.hdr",
        "sunset.hdr",
    ] {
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
}
