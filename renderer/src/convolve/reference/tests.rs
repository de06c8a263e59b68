use super::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

const FACES: usize = 6;

fn data_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    assert!(
        dir.join("tables").is_dir(),
        "test data missing: expected {}/tables (the shared data set)",
        dir.display()
    );
    dir
}

fn close(a: DVec3, b: DVec3, tol: f64) -> bool {
    (a - b).abs().max_element() <= tol
}

#[test]
fn cube_round_trip_all_faces() {
    let k = 41;
    for face in 0..FACES {
        for a in 0..k {
            for b in 0..k {
                // Interior points only: on an edge two faces tie and either is right.
                let s = (a as f64 + 0.5) / k as f64;
                let t = (b as f64 + 0.5) / k as f64;
                let d = cube_dir(face, s, t);
                assert!((d.length() - 1.0).abs() < 1e-15);
                let (f2, s2, t2) = dir_to_cube(d);
                assert_eq!(f2, face, "face {face} s {s} t {t}");
                assert!((s2 - s).abs() < 1e-12 && (t2 - t).abs() < 1e-12);
                // Scaling the direction changes nothing.
                assert_eq!(dir_to_cube(d * 3.5).0, face);
            }
        }
    }
    // Every texel centre maps back to its own texel.
    let n = 16;
    for face in 0..FACES {
        for j in 0..n {
            for i in 0..n {
                let (f2, s, t) = dir_to_cube(cube_texel_dir(face, n, i, j));
                let (i2, j2) = ((s * n as f64) as usize, (t * n as f64) as usize);
                assert_eq!((f2, i2, j2), (face, i, j));
            }
        }
    }
}

#[test]
fn cube_face_orientation_matches_vulkan_table() {
    let axes = [
        DVec3::X,
        -DVec3::X,
        DVec3::Y,
        -DVec3::Y,
        DVec3::Z,
        -DVec3::Z,
    ];
    for (face, axis) in axes.iter().enumerate() {
        assert!(close(cube_dir(face, 0.5, 0.5), *axis, 1e-15));
    }
    assert!(cube_dir(0, 1.0, 0.5).z < 0.0); // +X: s → −Z
    assert!(cube_dir(0, 0.5, 0.0).y > 0.0); // +X: t = 0 is up
    assert!(cube_dir(1, 1.0, 0.5).z > 0.0); // −X: s → +Z
    assert!(cube_dir(2, 0.5, 1.0).z > 0.0); // +Y: t → +Z
    assert!(cube_dir(2, 1.0, 0.5).x > 0.0); // +Y: s → +X
    assert!(cube_dir(3, 0.5, 1.0).z < 0.0); // −Y: t → −Z
    assert!(cube_dir(4, 1.0, 0.5).x > 0.0); // +Z: s → +X
    assert!(cube_dir(4, 0.5, 0.0).y > 0.0); // +Z: t = 0 is up
    assert!(cube_dir(5, 1.0, 0.5).x < 0.0); // −Z: s → −X

    // Ties: x, then y, then z.
    assert_eq!(dir_to_cube(DVec3::new(1.0, 1.0, 1.0)).0, 0);
    assert_eq!(dir_to_cube(DVec3::new(-1.0, 1.0, 0.0)).0, 1);
    assert_eq!(dir_to_cube(DVec3::new(0.0, -1.0, 1.0)).0, 3);
    assert_eq!(dir_to_cube(DVec3::new(0.5, 0.0, -1.0)).0, 5);
}

#[test]
fn cube_solid_angles_sum_to_4pi() {
    for n in [1, 2, 7, 64, 128] {
        let mut sum = 0.0;
        for j in 0..n {
            for i in 0..n {
                let omega = cube_texel_solid_angle(n, i, j);
                assert!(omega > 0.0);
                sum += omega;
            }
        }
        let total = FACES as f64 * sum;
        assert!((total - 4.0 * PI).abs() < 1e-12, "n {n}: {total}");
    }
    // A single face is a sixth of the sphere; texels at the face centre are the largest.
    assert!((cube_texel_solid_angle(1, 0, 0) - 4.0 * PI / 6.0).abs() < 1e-15);
    assert!(cube_texel_solid_angle(8, 3, 4) > cube_texel_solid_angle(8, 0, 0));
}

#[test]
fn equirect_solid_angles_sum_to_4pi() {
    for (w, h) in [(2, 1), (64, 32), (1024, 512)] {
        let total: f64 = (0..h)
            .map(|row| w as f64 * equirect_texel_solid_angle(w, h, row))
            .sum();
        assert!((total - 4.0 * PI).abs() < 1e-12, "{w}x{h}: {total}");
    }
}

#[test]
fn equirect_conventions_and_round_trip() {
    assert!(close(equirect_dir(0.5, 0.5), -DVec3::Z, 1e-15));
    assert!(close(equirect_dir(0.75, 0.5), DVec3::X, 1e-15));
    assert!(close(equirect_dir(0.25, 0.5), -DVec3::X, 1e-15));
    assert!(close(equirect_dir(0.0, 0.5), DVec3::Z, 1e-15));
    assert!(close(equirect_dir(0.3, 0.0), DVec3::Y, 1e-15));
    assert!(close(equirect_dir(0.3, 1.0), -DVec3::Y, 1e-15));
    for d in fibonacci_sphere(500) {
        let (u, v) = equirect_uv(d);
        assert!((0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v));
        assert!(close(equirect_dir(u, v), d, 1e-12), "{d}");
    }
    for a in 1..50 {
        for b in 1..50 {
            let (u, v) = (a as f64 / 50.0, b as f64 / 50.0);
            let (u2, v2) = equirect_uv(equirect_dir(u, v) * 2.0);
            assert!((u2 - u).abs() < 1e-12 && (v2 - v).abs() < 1e-12);
        }
    }
}

/// A map whose every texel differs, to catch index mix-ups.
fn ramp_map(w: usize, h: usize) -> Equirect {
    let mut e = Equirect::constant(w, h, [0.0; 3]);
    for (k, t) in e.texels.iter_mut().enumerate() {
        *t = [k as f32, (k % w) as f32, (k / w) as f32];
    }
    e
}

#[test]
fn bilinear_sampling() {
    let e = ramp_map(32, 16);
    for row in 0..e.height {
        for col in 0..e.width {
            let got = sample_equirect_bilinear(&e, e.texel_dir(row, col));
            let want = DVec3::from(e.texel(row, col).map(f64::from));
            assert!(close(got, want, 1e-9), "({row}, {col}): {got} vs {want}");
        }
    }
    // Half-way between two texel centres along a row: their mean.
    let mid = equirect_dir(11.0 / 32.0, 5.5 / 16.0);
    let want = (DVec3::from(e.texel(5, 10).map(f64::from))
        + DVec3::from(e.texel(5, 11).map(f64::from)))
        / 2.0;
    assert!(close(sample_equirect_bilinear(&e, mid), want, 1e-9));
    // The φ seam (u = 0) wraps: the mean of the last and the first column.
    let seam = equirect_dir(0.0, 5.5 / 16.0);
    let want = (DVec3::from(e.texel(5, 31).map(f64::from))
        + DVec3::from(e.texel(5, 0).map(f64::from)))
        / 2.0;
    assert!(close(sample_equirect_bilinear(&e, seam), want, 1e-9));
    // The pole clamps rows: straight up is the top row, lerped along u.
    let up = sample_equirect_bilinear(&e, DVec3::Y);
    assert!(up.z.abs() < 1e-12, "{up}");
}

#[test]
fn irradiance_of_constant_map_is_the_constant() {
    let rgb = [0.25f32, 1.0, 4.0];
    let e = Equirect::constant(256, 128, rgb);
    let want = DVec3::from(rgb.map(f64::from));
    let mut normals = fibonacci_sphere(64);
    normals.extend([DVec3::Y, -DVec3::Y, DVec3::X, -DVec3::Z]);
    for (n, got) in normals.iter().zip(irradiance_many(&e, &normals)) {
        let rel = ((got - want) / want).abs().max_element();
        assert!(rel < 1e-9, "n {n}: {got} (relative error {rel:e})");
    }
}

#[test]
fn irradiance_quadrature_weights_are_accurate() {
    // Σ max(0, d·n)·Ω over texel centres against its exact value π: the size of the
    // normalisation irradiance_tile divides out.
    let e = Equirect::constant(1024, 512, [1.0; 3]);
    let texels = weighted_texels(&e);
    let mut worst = 0.0f64;
    for n in fibonacci_sphere(50) {
        let w: f64 = texels.iter().map(|t| t.dir_omega.dot(n).max(0.0)).sum();
        worst = worst.max((w / PI - 1.0).abs());
    }
    println!("1024x512: max |Σ w / π − 1| over 50 normals = {worst:.2e}");
    assert!(worst < 1e-4);
}

#[test]
fn irradiance_of_cosine_sky_matches_analytic() {
    // L = max(0, d.y): E/π at n = +Y is (1/π)∫ cos²θ dω over the upper hemisphere = 2/3.
    let e = Equirect::from_fn(512, 256, "cosine sky", |d| [d.y.max(0.0) as f32; 3]);
    let got = irradiance(&e, DVec3::Y);
    assert!(
        (got - DVec3::splat(2.0 / 3.0)).abs().max_element() < 1e-3,
        "{got}"
    );
    // At n = −Y the sky is behind the surface.
    assert!(irradiance(&e, -DVec3::Y).max_element() < 1e-12);
    // Sideways, n = +X: (1/π)∫∫ cosθ·sinθ·sinφ·sinθ dθ dφ over θ < π/2, 0 < φ < π
    // = (1/π)·(1/3)·2 = 2/(3π).
    let side = irradiance(&e, DVec3::X);
    let want = 2.0 / (3.0 * PI);
    assert!(
        (side - DVec3::splat(want)).abs().max_element() < 1e-3,
        "{side}"
    );
}

#[test]
fn polygon_form_factor_matches_brute_force_and_sums_to_one() {
    // Patches of all six faces tile the sphere: their form factors sum to exactly 1 (the
    // cosine-weighted hemisphere is pi).
    for n in [
        DVec3::Y,
        DVec3::new(0.3, -0.5, 0.81).normalize(),
        DVec3::new(1.0, 1.0, 1.0).normalize(),
    ] {
        let mut total = 0.0;
        for face in 0..6 {
            for j in 0..3 {
                for i in 0..3 {
                    total += polygon_form_factor(n, &cube_patch_corners(face, 3, i, j));
                }
            }
        }
        assert!((total - 1.0).abs() < 1e-12, "sum {total} for n {n}");
    }
    // One face patch crossing the horizon, against a fine direct sum over its texels.
    let n = DVec3::new(0.6, 0.2, -0.77).normalize();
    let (face, k, i, j) = (4, 2, 1, 0);
    let exact = polygon_form_factor(n, &cube_patch_corners(face, k, i, j));
    let fine = 1024;
    let mut sum = 0.0;
    for tj in j * fine / k..(j + 1) * fine / k {
        for ti in i * fine / k..(i + 1) * fine / k {
            let d = cube_texel_dir(face, fine, ti, tj);
            sum += n.dot(d).max(0.0) * cube_texel_solid_angle(fine, ti, tj);
        }
    }
    let brute = sum / PI;
    assert!(
        (exact - brute).abs() < 1e-5 * brute.max(1e-3),
        "exact {exact} vs brute force {brute}"
    );
}

#[test]
fn irradiance_many_matches_single() {
    let e = Equirect::from_fn(1024, 512, "test sky", |d| {
        let sun = d
            .dot(DVec3::new(0.3, 0.8, -0.5).normalize())
            .max(0.0)
            .powi(64);
        [(0.2 + 50.0 * sun) as f32, (0.3 + d.y.max(0.0)) as f32, 0.5]
    });
    let normals = fibonacci_sphere(200);
    let many = irradiance_many(&e, &normals);
    assert_eq!(many.len(), normals.len());
    for k in [0, 7, 8, 99, 199] {
        assert_eq!(many[k], irradiance(&e, normals[k]), "normal {k}");
    }
}

#[test]
fn fibonacci_points_are_unit_and_spread() {
    let points = fibonacci_sphere(400);
    assert_eq!(points.len(), 400);
    assert!(points.iter().all(|p| (p.length() - 1.0).abs() < 1e-12));
    let mean = points.iter().copied().sum::<DVec3>() / 400.0;
    assert!(mean.length() < 1e-2, "{mean}");
    // No two points closer than half the mean spacing √(4π/n).
    let spacing = (4.0 * PI / 400.0).sqrt();
    for (a, p) in points.iter().enumerate() {
        for q in &points[a + 1..] {
            assert!(p.distance(*q) > 0.5 * spacing);
        }
    }
}

#[test]
fn pbr_neutral_known_values() {
    let grey = |x: f64| pbr_neutral(DVec3::splat(x)).x;
    // Black stays black (the offset rule's quadratic branch at x = 0).
    assert_eq!(pbr_neutral(DVec3::ZERO), DVec3::ZERO);
    // Small values: f = x − 6.25x², so a grey x maps to 6.25x².
    assert!((grey(0.05) - 6.25 * 0.05 * 0.05).abs() < 1e-15);
    let c = pbr_neutral(DVec3::new(0.05, 0.2, 0.3));
    assert!(
        close(c, DVec3::new(0.015625, 0.165625, 0.265625), 1e-15),
        "{c}"
    );
    // Mid tones: only the 0.04 offset (identity up to F90).
    assert!((grey(0.5) - 0.46).abs() < 1e-15);
    assert!((grey(0.78) - 0.74).abs() < 1e-15);
    // Compression: grey 1 → p = 0.96, p_n = 1 − 0.24²/(0.96 + 0.24 − 0.76).
    assert!((grey(1.0) - (1.0 - 0.0576 / 0.44)).abs() < 1e-15);
    // A saturated highlight desaturates towards grey p_n, never past it: (2, 1, 0.5) has
    // p = 1.96, p_n = 1 − 0.0576/1.44 = 0.96, so the output's largest channel is 0.96.
    let hot = pbr_neutral(DVec3::new(2.0, 1.0, 0.5));
    assert!((hot.max_element() - 0.96).abs() < 1e-12, "{hot}");
    assert!(hot.y > 0.96 * 0.96 / 1.96, "desaturated {hot}");
    // Monotonic, continuous at both branch points, within [0, 1].
    let mut prev = -1.0;
    for k in 0..=20000 {
        let x = k as f64 * 1e-3;
        let y = grey(x);
        assert!(y > prev && (0.0..=1.0).contains(&y), "x {x}: {y}");
        prev = y;
    }
    for edge in [0.08, 0.8] {
        assert!((grey(edge + 1e-9) - grey(edge - 1e-9)).abs() < 1e-8);
    }
    assert!(pbr_neutral(DVec3::new(1e6, 3.0, 0.0)).max_element() <= 1.0);
}

#[test]
fn srgb_round_trip() {
    assert_eq!(srgb_encode(0.0), 0.0);
    assert!((srgb_encode(1.0) - 1.0).abs() < 1e-15);
    assert!((srgb_encode(0.0031308) - 0.04045).abs() < 1e-6);
    assert!((srgb_decode(0.5) - 0.214041).abs() < 1e-6);
    assert!((srgb_encode(0.18) - 0.461356).abs() < 1e-6);
    for k in 0..=1000 {
        let x = k as f64 / 1000.0;
        assert!((srgb_decode(srgb_encode(x)) - x).abs() < 1e-12);
        assert!((srgb_encode(srgb_decode(x)) - x).abs() < 1e-12);
    }
}

#[test]
fn ggx_terms() {
    // ∫ D(h)(n·h) dh = 1 over the hemisphere (D is normalised).
    for alpha in [0.1, 0.5, 1.0] {
        let steps = 200_000;
        let dt = 0.5 * PI / steps as f64;
        let total: f64 = (0..steps)
            .map(|k| {
                let t = (k as f64 + 0.5) * dt;
                ggx_d(t.cos(), alpha) * t.cos() * t.sin() * 2.0 * PI * dt
            })
            .sum();
        assert!((total - 1.0).abs() < 1e-6, "alpha {alpha}: {total}");
    }
    // As α → 0 nothing is shadowed: V → 1/(4(n·l)(n·v)).
    let v = smith_ggx_correlated_v(0.3, 0.7, 1e-8);
    assert!((v * 4.0 * 0.3 * 0.7 - 1.0).abs() < 1e-12);
    // α = 1, n·v = n·l = 1: 0.5 / (1 + 1).
    assert!((smith_ggx_correlated_v(1.0, 1.0, 1.0) - 0.25).abs() < 1e-15);
}

#[test]
fn dfg_basic_properties() {
    // Smooth and facing: all of F0 comes back.
    let (a, b) = dfg_split_sum(1.0, 0.0, 64);
    assert!((a - 1.0).abs() < 1e-12 && b.abs() < 1e-12, "{a} {b}");
    // Energy never exceeds 1 (single scattering loses some at high roughness).
    for [a, b] in dfg_lut(16, 256) {
        assert!(a >= 0.0 && b >= 0.0 && a + b <= 1.0 + 1e-3, "{a} {b}");
    }
}

/// Filament cmgen 1.9.25's 32×32 single-scatter DFG table (RG16F decoded to float).
fn filament_dfg_32() -> Vec<[f64; 2]> {
    let path = data_dir().join("tables/filament_cmgen_dfg/dfg_ggx_32.csv");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("test data missing: {}: {e}", path.display()));
    let mut table = vec![[f64::NAN; 2]; 32 * 32];
    for line in text.lines() {
        if line.starts_with('#') || line.starts_with("i,") || line.trim().is_empty() {
            continue;
        }
        // i,j,NoV,perceptual_roughness,x,y
        let f: Vec<f64> = line.split(',').map(|x| x.trim().parse().unwrap()).collect();
        let (i, j) = (f[0] as usize, f[1] as usize);
        assert!((f[2] - (i as f64 + 0.5) / 32.0).abs() < 1e-6);
        assert!((f[3] - (j as f64 + 0.5) / 32.0).abs() < 1e-6);
        table[j * 32 + i] = [f[4], f[5]];
    }
    assert!(table.iter().all(|e| e[0].is_finite()), "incomplete table");
    table
}

#[test]
fn dfg_lut_matches_filament() {
    // cmgen fills texture row y (from the top) with roughness saturate((h − y + 0.5)/h), and
    // the CSV's j is h − 1 − y: so its row j holds perceptual roughness (j + 1.5)/32, clamped
    // to 1 in the last row, not the (j + 0.5)/32 its header assumes. That is our row j + 1.
    let filament = filament_dfg_32();
    let start = Instant::now();
    let ours = dfg_lut(32, 1024);
    let elapsed = start.elapsed().as_secs_f64();
    let mut worst = [0.0f64; 2];
    let mut worst_as_labelled = 0.0f64;
    for j in 0..32 {
        for i in 0..32 {
            let f = filament[j * 32 + i];
            let ours_same_roughness = if j + 1 < 32 {
                ours[(j + 1) * 32 + i].map(f64::from)
            } else {
                let (a, b) = dfg_split_sum((i as f64 + 0.5) / 32.0, 1.0, 1024);
                [a, b]
            };
            for c in 0..2 {
                worst[c] = worst[c].max((ours_same_roughness[c] - f[c]).abs());
                let labelled = (ours[j * 32 + i][c] as f64 - f[c]).abs();
                worst_as_labelled = worst_as_labelled.max(labelled);
            }
        }
    }
    println!(
        "dfg_lut(32, 1024) in {elapsed:.3} s; vs Filament cmgen at the same roughness: \
         max |ΔA| = {:.2e}, max |ΔB| = {:.2e}; at the CSV's labelled roughness: {:.2e}",
        worst[0], worst[1], worst_as_labelled
    );
    // Filament stores fp16 (half an ulp ≤ 2.5e-4 below 1) and sums in f32; same Hammersley set.
    assert!(worst[0] < 1e-3 && worst[1] < 1e-3, "{worst:?}");
    // The LUT layout: entry j·size + i at n·v = (i + ½)/size, roughness (j + ½)/size.
    let (a, b) = dfg_split_sum(3.5 / 32.0, 20.5 / 32.0, 1024);
    assert_eq!(ours[20 * 32 + 3], [a as f32, b as f32]);
}
