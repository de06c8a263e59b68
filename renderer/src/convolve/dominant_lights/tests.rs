use super::*;
use crate::envmap::Equirect;

/// ∫ max(0, n·ω) dω over the cap by the midpoint rule in the cap's own (cos, azimuth) coordinates.
fn cap_quadrature(cos_theta: f64, solid_angle: f64, steps: usize) -> f64 {
    let cos_a = 1.0 - solid_angle / (2.0 * PI);
    let sin_t = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    // Cap centre d = (sin θ, 0, cos θ) with n = +Z; ω = μ d + sqrt(1 − μ²)(cos φ e1 + sin φ e2).
    let (d, e1) = (
        DVec3::new(sin_t, 0.0, cos_theta),
        DVec3::new(cos_theta, 0.0, -sin_t),
    );
    let e2 = DVec3::Y;
    let mut sum = 0.0;
    for i in 0..steps {
        let mu = cos_a + (1.0 - cos_a) * (i as f64 + 0.5) / steps as f64;
        let r = (1.0 - mu * mu).max(0.0).sqrt();
        for j in 0..steps {
            let phi = 2.0 * PI * (j as f64 + 0.5) / steps as f64;
            let w = d * mu + (e1 * phi.cos() + e2 * phi.sin()) * r;
            sum += w.z.max(0.0);
        }
    }
    sum * (1.0 - cos_a) * 2.0 * PI / (steps * steps) as f64
}

#[test]
fn cap_integral_matches_quadrature_above_across_and_below_the_horizon() {
    let mut worst = 0.0f64;
    for alpha_deg in [0.5f64, 5.0, 30.0, 60.0, 80.0, 89.0] {
        let alpha = alpha_deg.to_radians();
        let omega = 2.0 * PI * (1.0 - alpha.cos());
        for k in 0..=36 {
            let theta = (k as f64 * 5.0).to_radians();
            let exact = cap_cosine_integral(theta.cos(), omega);
            let q = cap_quadrature(theta.cos(), omega, 600);
            // Relative to the cap's largest value (π sin²α, or π beyond a hemisphere).
            let scale = PI
                * if alpha_deg < 90.0 {
                    alpha.sin().powi(2)
                } else {
                    1.0
                };
            let e = (exact - q).abs() / scale;
            worst = worst.max(e);
            assert!(
                e < 2e-4,
                "α {alpha_deg}°, θ {}°: closed form {exact}, quadrature {q}",
                k * 5
            );
        }
    }
    println!("cap cosine integral vs quadrature: worst {worst:.1e} of the cap's peak");
}

#[test]
fn cap_integral_hard_cases_stay_finite_and_bounded() {
    // A 0.27° sun (the real one) overhead, at the horizon and below it, just past the horizon,
    // almost a hemisphere seen along its axis and from below, an empty cap.
    let sun = 2.0 * PI * (1.0 - 0.27f64.to_radians().cos());
    let almost_half = 2.0 * PI * (1.0 - 1e-6);
    for (cos_t, omega) in [
        (1.0, sun),
        (0.0, sun),
        (-1.0, sun),
        ((90.27f64).to_radians().cos(), sun),
        (1.0, almost_half),
        (-1.0, almost_half),
        (0.3, 0.0),
    ] {
        let i = cap_cosine_integral(cos_t, omega);
        assert!(
            i.is_finite() && (0.0..=PI + 1e-9).contains(&i),
            "cos {cos_t}, Ω {omega}: {i}"
        );
    }
    assert!((cap_cosine_integral(1.0, almost_half) - PI).abs() < 1e-6);
    assert!(cap_cosine_integral(-1.0, almost_half) < 1e-6);
    let overhead = cap_cosine_integral(1.0, sun);
    assert!((overhead - PI * (1.0 - 0.27f64.to_radians().cos().powi(2))).abs() < 1e-15);
}

fn sky(width: usize) -> Equirect {
    // A sky brighter towards the zenith, a dim ground.
    let mut e = Equirect::constant(width, width / 2, [0.0; 3]);
    for row in 0..e.height {
        let v = (row as f32 + 0.5) / e.height as f32;
        let l = if v < 0.5 { 0.5 + (0.5 - v) } else { 0.1 };
        for col in 0..e.width {
            e.texels[row * e.width + col] = [l * 0.8, l * 0.9, l];
        }
    }
    e
}

#[test]
fn no_lights_in_a_smooth_or_uniformly_bright_map() {
    let settings = ExtractSettings::default();
    for e in [sky(64), Equirect::constant(64, 32, [1e4; 3])] {
        let mut t = texels(&e);
        assert!(extract(&mut t, &settings).is_empty(), "{}", e.name);
    }
    let mut black = texels(&Equirect::constant(64, 32, [0.0; 3]));
    assert!(extract(&mut black, &settings).is_empty());
}

#[test]
fn one_texel_sun_at_1e5_times_the_sky_is_one_light_and_the_flux_is_kept() {
    let mut e = sky(128);
    let (row, col) = (20, 37);
    e.texels[row * e.width + col] = [1e5, 0.9e5, 0.8e5];
    let before = texels(&e);
    let mut t = before.clone();
    let lights = extract(&mut t, &ExtractSettings::default());
    assert_eq!(lights.len(), 1, "{lights:?}");
    let l = lights[0];
    assert!(l.dir.dot(e.texel_dir(row, col)) > 1.0 - 1e-9);
    // Flux: residual + light = map, exactly (to rounding).
    let flux = |t: &[Texel]| t.iter().map(|t| t.radiance * t.omega).sum::<DVec3>();
    let kept = flux(&t) + l.flux;
    assert!((kept - flux(&before)).length() < 1e-9 * flux(&before).length());
    // Irradiance where the sun is well above the horizon: the split is exact there (the clamped
    // cosine is linear over the light).
    let n = (e.texel_dir(row, col) + DVec3::Y).normalize();
    let split = sum_irradiance(&t, n) + l.irradiance(n);
    let whole = sum_irradiance(&before, n);
    assert!(
        (split - whole).length() < 1e-6 * whole.length(),
        "{split} vs {whole}"
    );
}

#[test]
fn two_suns_are_two_lights_brightest_first() {
    let mut e = sky(128);
    e.texels[20 * 128 + 10] = [5e4; 3];
    e.texels[25 * 128 + 80] = [2e4; 3];
    let mut t = texels(&e);
    let lights = extract(&mut t, &ExtractSettings::default());
    assert_eq!(lights.len(), 2, "{lights:?}");
    assert!(lights[0].dir.dot(e.texel_dir(20, 10)) > 1.0 - 1e-9);
    assert!(lights[1].dir.dot(e.texel_dir(25, 80)) > 1.0 - 1e-9);
    assert!(luminance(lights[0].flux) > luminance(lights[1].flux));
}
