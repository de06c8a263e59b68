//! Convolve stage, diffuse: the irradiance cube, read through the forward pass's own lookup
//! (probe_ibl.comp → ibl.glsl), against the float64 integral over every texel of the full map.

use arlight_tests::{gpu_irradiance, rel_err, shared_data};
use renderer::envmap::{load_equirect, Equirect};
use renderer::reference;

/// (relative RMS error, max relative error) of the GPU irradiance over `count` spread normals.
fn irradiance_error(eq: &Equirect, count: usize) -> (f64, f64) {
    let normals = reference::fibonacci_sphere(count);
    let truth = reference::irradiance_many(eq, &normals);
    let got = gpu_irradiance(eq, None, &normals);
    let mut sum2 = 0.0;
    let mut max = 0.0f64;
    for (g, t) in got.iter().zip(&truth) {
        let e = rel_err(*g, *t);
        sum2 += e * e;
        max = max.max(e);
    }
    ((sum2 / count as f64).sqrt(), max)
}

fn check_map(file: &str, rms_bound: f64, max_bound: f64) {
    let eq = load_equirect(&shared_data().join("env").join(file)).unwrap();
    let (rms, max) = irradiance_error(&eq, 2000);
    println!(
        "{file}: irradiance rel_rms {:.3}% max_rel {:.3}%",
        rms * 100.0,
        max * 100.0
    );
    assert!(
        rms <= rms_bound,
        "{file}: relative RMS error {rms} > {rms_bound}"
    );
    assert!(
        max <= max_bound,
        "{file}: max relative error {max} > {max_bound}"
    );
}

#[test]
fn irradiance_courtyard_within_one_percent() {
    check_map("courtyard.hdr", 0.01, 0.05);
}

#[test]
fn irradiance_interior_within_one_percent() {
    check_map("interior.hdr", 0.01, 0.05);
}

#[test]
fn irradiance_grace_cathedral_within_one_percent() {
    check_map("grace_latlong.exr", 0.01, 0.05);
}

#[test]
fn irradiance_of_a_constant_map_is_the_constant() {
    let eq = Equirect::constant(64, 32, [0.25, 0.5, 1.0]);
    let (rms, max) = irradiance_error(&eq, 500);
    println!("constant map: rel_rms {rms:.2e} max_rel {max:.2e}");
    assert!(max < 2e-3, "constant map: max relative error {max}");
}
