use super::*;
use crate::convolve::reference::{cube_texel_from_equirect, irradiance_many};
use crate::envmap::load_equirect;
use glam::DMat3;
use std::path::{Path, PathBuf};

fn data_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    assert!(
        dir.join("tables").is_dir() && dir.join("env").is_dir(),
        "test data missing: expected {}/tables and {}/env (the shared data set)",
        dir.display(),
        dir.display()
    );
    dir
}

fn read_data(rel: &str) -> String {
    let path = data_dir().join(rel);
    std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("test data missing: {}: {e}", path.display()))
}

fn load_env(file: &str) -> Equirect {
    let path = data_dir().join("env").join(file);
    assert!(path.is_file(), "test data missing: {}", path.display());
    load_equirect(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Every map in data/env: the *.hdr files and grace_latlong.exr.
fn every_map() -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(data_dir().join("env"))
        .unwrap()
        .map(|entry| entry.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".hdr"))
        .collect();
    names.push("grace_latlong.exr".to_string());
    names.sort();
    names
}

fn max_abs(l: &Sh9, from: usize) -> f64 {
    l[from..]
        .iter()
        .flatten()
        .fold(0.0f64, |m, c| m.max(c.abs()))
}

/// Least-squares s minimising Σ (want − s·got)², and max |want − s·got|.
fn fit_scale(want: &Sh9, got: &Sh9) -> (f64, f64) {
    let pairs = || want.iter().flatten().zip(got.iter().flatten());
    let s = pairs().map(|(w, g)| w * g).sum::<f64>() / pairs().map(|(_, g)| g * g).sum::<f64>();
    let worst = pairs().fold(0.0f64, |m, (w, g)| m.max((w - s * g).abs()));
    (s, worst)
}

#[test]
fn sh_basis_constants_and_orthonormality() {
    // The paper's printed constants are the full-precision ones rounded to 6 digits.
    let printed = [0.282095, 0.488603, 1.092548, 0.315392, 0.546274];
    for (k, p) in [K00, K1, K2, K20, K22].into_iter().zip(printed) {
        assert!((k - p).abs() < 5e-7, "{k} vs {p}");
    }
    let sqrt_pi = PI.sqrt();
    assert!((K00 - 0.5 / sqrt_pi).abs() < 1e-16);
    assert!((K1 - 3f64.sqrt() / (2.0 * sqrt_pi)).abs() < 1e-16);
    assert!((K2 - 15f64.sqrt() / (2.0 * sqrt_pi)).abs() < 1e-15);
    assert!((K20 - 5f64.sqrt() / (4.0 * sqrt_pi)).abs() < 1e-16);
    assert!((K22 - 15f64.sqrt() / (4.0 * sqrt_pi)).abs() < 1e-16);
    // ∫ Y_i Y_j dω = δ_ij (midpoint rule on 512×256: O(h²)).
    let (w, h) = (512, 256);
    let mut gram = [[0.0f64; 9]; 9];
    for row in 0..h {
        let omega = equirect_texel_solid_angle(w, h, row);
        for col in 0..w {
            let d = crate::convolve::reference::equirect_dir(
                (col as f64 + 0.5) / w as f64,
                (row as f64 + 0.5) / h as f64,
            );
            let y = sh9_basis(d);
            for i in 0..9 {
                for j in 0..9 {
                    gram[i][j] += y[i] * y[j] * omega;
                }
            }
        }
    }
    for (i, gram_row) in gram.iter().enumerate() {
        for (j, g) in gram_row.iter().enumerate() {
            let want = if i == j { 1.0 } else { 0.0 };
            assert!((g - want).abs() < 1e-4, "<Y{i}, Y{j}> = {g}");
        }
    }
}

#[test]
fn sh_exact_texel_integrals_match_the_midpoint_rule() {
    // Per texel, ∫Y dω over the texel ≈ Y(centre)·Ω to O(h²) (relative to Ω); the Y00 part
    // is exactly K00·Ω.
    let (w, h) = (64, 32);
    for row in 0..h {
        let t0 = row as f64 * PI / h as f64;
        let t1 = (row + 1) as f64 * PI / h as f64;
        let t = definite(theta_antiderivatives, t0, t1);
        let omega = equirect_texel_solid_angle(w, h, row);
        for col in 0..w {
            let p0 = 2.0 * PI * (col as f64 / w as f64 - 0.5);
            let p1 = 2.0 * PI * ((col + 1) as f64 / w as f64 - 0.5);
            let exact = texel_basis_integrals(&t, &definite(phi_antiderivatives, p0, p1));
            let d = crate::convolve::reference::equirect_dir(
                (col as f64 + 0.5) / w as f64,
                (row as f64 + 0.5) / h as f64,
            );
            let mid = sh9_basis(d).map(|y| y * omega);
            assert!((exact[0] - mid[0]).abs() < 1e-13 * omega);
            for i in 0..9 {
                // O(h²) with h = π/32, worst (1.8% of Ω) in the pole rows.
                let tol = 0.03 * omega;
                assert!(
                    (exact[i] - mid[i]).abs() < tol,
                    "row {row} col {col} Y{i}: {} vs {}",
                    exact[i],
                    mid[i]
                );
            }
        }
    }
}

#[test]
fn sh_constant_map_gives_the_constant() {
    // (a): only L00 = c·√(4π) survives, and E/π = Â0/π·L00·Y00 = c.
    let rgb = [0.25f32, 1.0, 4.0];
    let want = radiance(rgb);
    let e = Equirect::constant(1024, 512, rgb);
    let l = project_equirect(&e);
    let directional = max_abs(&l, 1);
    println!("constant map {rgb:?}: max |L1|,|L2| = {directional:.2e}");
    assert!(directional < 1e-12, "{l:?}");
    let mut worst = 0.0f64;
    let mut normals = fibonacci_sphere(500);
    normals.extend([
        DVec3::X,
        DVec3::Y,
        DVec3::Z,
        -DVec3::X,
        -DVec3::Y,
        -DVec3::Z,
    ]);
    for n in normals {
        for window in [Window::None, Window::Hanning(3.0), Window::Lanczos(3.0)] {
            let got = irradiance_sh9(&l, n, window);
            worst = worst.max(((got - want) / want).abs().max_element());
        }
    }
    println!("constant map: max relative irradiance error {worst:.2e}");
    assert!(worst < 1e-9);
    // The cube projection of a constant cube is exact too (the cube's symmetry).
    let cube = vec![[rgb[0], rgb[1], rgb[2], 1.0]; 6 * 32 * 32];
    let lc = project_cube(&cube, 32);
    assert!(max_abs(&lc, 1) < 1e-12, "{lc:?}");
    let got = irradiance_sh9(&lc, DVec3::new(0.3, -0.5, 0.8), Window::None);
    assert!(((got - want) / want).abs().max_element() < 1e-9, "{got}");
}

#[test]
fn sh_band_limited_map_is_exact() {
    // (b): L = 1 + 0.5·y + 0.3·(3y² − 1) lies in bands 0–2, so SH9 irradiance is its exact
    // convolution: E/π = 1 + (2/3)·0.5·n.y + (1/4)·0.3·(3n.y² − 1) (the paper's Â_l/π).
    let f = |d: DVec3| 1.0 + 0.5 * d.y + 0.3 * (3.0 * d.y * d.y - 1.0);
    let e = Equirect::from_fn(512, 256, "band-2 sky", |d| {
        [f(d) as f32, (2.0 * f(d)) as f32, 0.5 * f(d) as f32]
    });
    let l = project_equirect(&e);
    let normals = fibonacci_sphere(400);
    let truth = irradiance_many(&e, &normals);
    let (mut worst_ref, mut worst_analytic) = (0.0f64, 0.0f64);
    for (n, t) in normals.iter().zip(truth) {
        let got = irradiance_sh9(&l, *n, Window::None);
        worst_ref = worst_ref.max(((got - t) / t).abs().max_element());
        let a = 1.0 + 0.5 * (2.0 / 3.0) * n.y + 0.25 * 0.3 * (3.0 * n.y * n.y - 1.0);
        let analytic = DVec3::new(a, 2.0 * a, 0.5 * a);
        worst_analytic = worst_analytic.max(((got - analytic) / analytic).abs().max_element());
    }
    println!(
        "band-2 map: SH9 vs reference::irradiance {worst_ref:.2e}, vs analytic {worst_analytic:.2e}"
    );
    assert!(worst_ref < 1e-3);
    // f32 texels: 6e-8; piecewise-constant texels: O(h²).
    assert!(worst_analytic < 1e-4);
}

#[test]
fn sh_irradiance_equals_papers_quadratic_form() {
    // The paper's eq. 13 with its printed constants c1..c5 (E, not E/π), an independent
    // transcription of the convolution.
    let (c1, c2, c3, c4, c5) = (0.429043, 0.511664, 0.743125, 0.886227, 0.247708);
    let e = load_env("courtyard.hdr");
    let l = project_equirect(&e);
    let at = |i: usize| DVec3::from(l[i]);
    let mut worst = 0.0f64;
    for n in fibonacci_sphere(300) {
        let (x, y, z) = (n.x, n.y, n.z);
        let eq13 = c1 * at(8) * (x * x - y * y) + c3 * at(6) * z * z + c4 * at(0) - c5 * at(6)
            + 2.0 * c1 * (at(4) * x * y + at(7) * x * z + at(5) * y * z)
            + 2.0 * c2 * (at(3) * x + at(1) * y + at(2) * z);
        let got = irradiance_sh9(&l, n, Window::None);
        worst = worst.max((got - eq13 / PI).length() / got.length());
    }
    // The printed constants have 6 digits: measured 2.2e-6.
    assert!(worst < 1e-5, "{worst:e}");
}

#[test]
fn sh_grace_cathedral_reproduces_table_1() {
    // (c): the paper's Table 1 for Grace Cathedral, in its frame, after a least-squares scale.
    let mut table: Sh9 = [[f64::NAN; 3]; 9];
    for line in read_data("tables/ramamoorthi_hanrahan_2001_table1_sh9.csv").lines() {
        // environment,coef,l,m,R,G,B,in_paper_table1,source
        let f: Vec<&str> = line.split(',').collect();
        if f[0] != "grace_cathedral" {
            continue;
        }
        let i = SH9_NAMES.iter().position(|n| *n == f[1]).unwrap();
        table[i] = std::array::from_fn(|c| f[4 + c].parse().unwrap());
    }
    assert!(table.iter().flatten().all(|c| c.is_finite()), "{table:?}");

    let e = load_env("grace_latlong.exr");
    let paper = project_equirect_with(&e, |row, col| {
        paper_frame_texel_dir(e.width, e.height, row, col)
    });
    let (scale, worst) = fit_scale(&table, &paper);
    println!("Grace Cathedral vs Table 1: scale {scale:.4}, max |table − s·ours| = {worst:.4}");
    for (i, name) in SH9_NAMES.iter().enumerate() {
        println!(
            "  {name:5} table {:?}  ours·s [{:.4}, {:.4}, {:.4}]",
            table[i],
            scale * paper[i][0],
            scale * paper[i][1],
            scale * paper[i][2]
        );
    }
    // grace_sh9_crosscheck.csv: scale 9.9353, max deviation 0.0068.
    assert!((scale - 9.9353).abs() < 0.01, "{scale}");
    assert!(worst < 0.01, "{worst}");

    // Our frame turned into the paper's by the sign rule gives the same coefficients (the
    // two differ by the midpoint rule's O(h²) only).
    let turned = to_paper_frame(&project_equirect(&e));
    let mut diff = 0.0f64;
    for (a, b) in turned.iter().flatten().zip(paper.iter().flatten()) {
        diff = diff.max((a - b).abs());
    }
    println!("  to_paper_frame vs the CSV's pixel mapping: max |Δ| = {diff:.2e}");
    assert!(diff < 1e-5 * paper[0][0], "{diff}");
    // And the directions agree texel by texel.
    let ours = e.texel_dir(100, 300);
    let theirs = paper_frame_texel_dir(e.width, e.height, 100, 300);
    let turned = DVec3::new(ours.x, -ours.y, -ours.z);
    assert!((theirs - turned).length() < 1e-12, "{theirs} vs {turned}");
}

/// Filament cmgen's `--sh-output` text: one "( r, g, b); // L.." line per coefficient.
fn read_cmgen(rel: &str) -> Sh9 {
    parse_cmgen_sh(&read_data(rel)).unwrap_or_else(|e| panic!("{rel}: {e:#}"))
}

/// The 48 signed permutation matrices (rows: the output axes).
fn signed_permutations() -> Vec<DMat3> {
    let perms = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    let mut out = Vec::new();
    for p in perms {
        for signs in 0..8 {
            let mut rows = [DVec3::ZERO; 3];
            for (r, row) in rows.iter_mut().enumerate() {
                let s = if signs & (1 << r) != 0 { -1.0 } else { 1.0 };
                row[p[r]] = s;
            }
            out.push(DMat3::from_cols(rows[0], rows[1], rows[2]).transpose());
        }
    }
    out
}

#[test]
fn sh_courtyard_matches_filament_cmgen() {
    // (d): cmgen 1.9.25's radiance SH9 of courtyard. Fit its frame over the 48 signed axis
    // permutations of ours (cmgen direction = P·ours) and a scale, then check that the
    // irradiance file is the radiance file times Â_l (E, not E/π).
    let cmgen = read_cmgen("tables/filament_cmgen_sh/blender-data__courtyard__radiance_sh9.txt");
    let cmgen_irr =
        read_cmgen("tables/filament_cmgen_sh/blender-data__courtyard__irradiance_sh9.txt");
    let e = load_env("courtyard.hdr");
    let mut fits: Vec<(f64, f64, DMat3)> = signed_permutations()
        .into_iter()
        .map(|p| {
            let l = project_equirect_with(&e, |row, col| p * e.texel_dir(row, col));
            let (scale, worst) = fit_scale(&cmgen, &l);
            (worst / cmgen[0][0], scale, p)
        })
        .collect();
    fits.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (rel, scale, p) in &fits[..3] {
        println!(
            "cmgen frame candidate: cmgen = P·ours with rows {:?} {:?} {:?}: scale {scale:.5}, \
             max |Δ|/L00_R = {rel:.2e}",
            p.row(0),
            p.row(1),
            p.row(2)
        );
    }
    let (rel, scale, p) = fits[0];
    // cmgen's frame: (x, y, z)_cmgen = (x, −y, −z)_ours — the paper's frame, as for Grace in
    // grace_sh9_crosscheck.csv — and its radiance SH is the plain projection ∫L·Y dω
    // (scale 1: not premultiplied by Â_l, nor by 1/π, nor windowed).
    let paper = DMat3::from_diagonal(DVec3::new(1.0, -1.0, -1.0));
    assert!(p.abs_diff_eq(paper, 0.0), "best frame {p}");
    assert!(
        fits[1].0 > 20.0 * rel,
        "frame fit not distinct: {:?}",
        fits[1]
    );
    // Measured: scale 1.0073, max |Δ| after it 7.3e-3 of L00_R (the next best frame: 0.71).
    assert!((scale - 1.0).abs() < 0.02, "{scale}");
    assert!(rel < 0.015, "{rel}");
    // Unscaled, through to_paper_frame and the exact projection:
    let ours = to_paper_frame(&project_equirect(&e));
    let mut worst = 0.0f64;
    for (a, b) in ours.iter().flatten().zip(cmgen.iter().flatten()) {
        worst = worst.max((a - b).abs());
    }
    println!(
        "courtyard vs cmgen, to_paper_frame(project_equirect), no scale: max |Δ| = {worst:.4} \
         ({:.2e} of L00_R)",
        worst / cmgen[0][0]
    );
    for (i, name) in SH9_NAMES.iter().enumerate() {
        println!("  {name:5} cmgen {:8.4?} ours {:8.4?}", cmgen[i], ours[i]);
    }
    // Measured 9.9e-3.
    assert!(worst / cmgen[0][0] < 0.02);
    // Grace Cathedral, where cmgen read the very file we read (grace_sh9_crosscheck.csv):
    // measured 1.16e-2 of L00_R, unscaled.
    let grace = read_cmgen("tables/filament_cmgen_sh/pbrt-v2__grace_latlong__radiance_sh9.txt");
    let ours = to_paper_frame(&project_equirect(&load_env("grace_latlong.exr")));
    let mut worst = 0.0f64;
    for (a, b) in ours.iter().flatten().zip(grace.iter().flatten()) {
        worst = worst.max((a - b).abs());
    }
    println!(
        "grace_latlong.exr vs cmgen, no scale: max |Δ| = {worst:.5} ({:.2e} of L00_R)",
        worst / grace[0][0]
    );
    assert!(worst / grace[0][0] < 0.02);
    // The irradiance file: Â_l·L_lm (E itself, not E/π).
    for i in 0..9 {
        let a_l = PI * A_OVER_PI[SH9_BAND[i]];
        for c in 0..3 {
            let want = a_l * cmgen[i][c];
            assert!(
                (cmgen_irr[i][c] - want).abs() < 1e-5 * want.abs().max(1.0),
                "{} {c}: {} vs {want}",
                SH9_NAMES[i],
                cmgen_irr[i][c]
            );
        }
    }
}

#[test]
fn sh_cube_projection_matches_equirect() {
    // (e): a cube resampled from the equirect as the GPU pass does (4×4 bilinear taps per
    // texel), rounded to fp16 as read_cube_level returns it, projected with project_cube.
    let e = load_env("courtyard.hdr");
    let want = project_equirect(&e);
    for n in [32, 64] {
        let mut faces = Vec::with_capacity(6 * n * n);
        for face in 0..6 {
            for j in 0..n {
                for i in 0..n {
                    let t = cube_texel_from_equirect(&e, face, n, i, j, 4);
                    let h = |x: f64| half::f16::from_f64(x).to_f32();
                    faces.push([h(t.x), h(t.y), h(t.z), 1.0]);
                }
            }
        }
        let got = project_cube(&faces, n);
        let mut worst = 0.0f64;
        for (g, w) in got.iter().zip(&want) {
            for c in 0..3 {
                worst = worst.max((g[c] - w[c]).abs() / want[0][c]);
            }
        }
        println!("cube {n}² vs equirect 1024×512 (courtyard): max |ΔL_i|/L00 = {worst:.2e}");
        // Measured 3.9e-3 (32²) and 3.6e-4 (64²).
        let bound = if n == 32 { 8e-3 } else { 1e-3 };
        assert!(worst < bound, "{n}: {worst}");
    }
}

#[test]
fn sh_never_negative_fixes_sunrise_and_grace() {
    // (f): raw SH9 irradiance goes negative on sunrise (a bright low sun opposite a dark
    // ground) and Grace Cathedral, not on sunset (its lowest E/π is 18% of its mean); the
    // fixed coefficients are ≥ 0 on the 4096 directions and on a denser set, and a map that
    // never goes negative is left alone.
    let check = fibonacci_sphere(4096);
    let dense = fibonacci_sphere(100_000);
    for (file, goes_negative) in [
        ("sunrise.hdr", true),
        ("grace_latlong.exr", true),
        ("sunset.hdr", false),
    ] {
        let e = load_env(file);
        let l = project_equirect(&e);
        for window in [Window::None, Window::Hanning(4.0)] {
            let min_on = |l: &Sh9, dirs: &[DVec3]| {
                dirs.iter()
                    .map(|n| irradiance_sh9(l, *n, window))
                    .fold(DVec3::INFINITY, DVec3::min)
            };
            let raw = min_on(&l, &check);
            let fixed = sh9_never_negative(&l, window);
            let fixed_min = min_on(&fixed, &check);
            let fixed_dense = min_on(&fixed, &dense);
            let mean = DVec3::from(l[0]) * K00;
            let scales: Vec<f64> = (0..3).map(|c| fixed[1][c] / l[1][c]).collect();
            println!(
                "{file} {window:?}: raw min E/π {raw:.4} (mean {mean:.4}); L1/L2 scaled by \
                 {scales:.4?}; fixed min {:.2e} (4096), {:.2e} (100k)",
                fixed_min.min_element(),
                fixed_dense.min_element()
            );
            if window == Window::None {
                assert_eq!(
                    raw.min_element() < 0.0,
                    goes_negative,
                    "{file}: raw min {raw}"
                );
            }
            if raw.min_element() > 0.0 {
                assert_eq!(fixed, l, "{file}: changed although never negative");
            }
            assert!(fixed_min.min_element() >= 0.0, "{file}: {fixed_min}");
            assert!(fixed_dense.min_element() >= 0.0, "{file}: {fixed_dense}");
            // L00 is kept; a fixed map needs no further fix.
            assert_eq!(fixed[0], l[0]);
            assert_eq!(sh9_never_negative(&fixed, window), fixed);
            assert!(sh9_minimum(&fixed, window).min_element() >= 0.0);
        }
    }
}

#[test]
fn sh_windows_and_gpu_coefficients() {
    assert_eq!(Window::None.band_factor(2), 1.0);
    let h3: Vec<f64> = (0..4)
        .map(|l| Window::Hanning(3.0).band_factor(l))
        .collect();
    for (got, want) in h3.iter().zip([1.0, 0.75, 0.25, 0.0]) {
        assert!((got - want).abs() < 1e-15, "{h3:?}");
    }
    let l3 = Window::Lanczos(3.0);
    assert_eq!(l3.band_factor(0), 1.0);
    let x = PI / 3.0;
    assert!((l3.band_factor(1) - x.sin() / x).abs() < 1e-15);
    assert_eq!(l3.band_factor(3), 0.0);
    // The shader's sum Σ c_i·Y_i(n) is irradiance_sh9 (to f32).
    let l = project_equirect(&load_env("courtyard.hdr"));
    for window in [Window::None, Window::Hanning(4.0)] {
        let gpu = sh9_to_gpu(&l, window);
        for n in fibonacci_sphere(50) {
            let y = sh9_basis(n);
            let shader: DVec3 = (0..9)
                .map(|i| DVec3::new(gpu[i][0] as f64, gpu[i][1] as f64, gpu[i][2] as f64) * y[i])
                .sum();
            let want = irradiance_sh9(&l, n, window);
            assert!((shader - want).length() < 1e-6 * want.length(), "{n}");
            assert!(gpu.iter().all(|c| c[3] == 0.0));
        }
    }
}

/// Measurement, not an assertion: SH9 irradiance against the full float64 sum over every texel,
/// 2000 Fibonacci normals, per-normal relative error |ΔE|/|E| (RGB norm). Long (25 s), so kept
/// out of the suite: `cargo test --release -p renderer --lib -- --ignored sh9_error`.
#[test]
#[ignore = "a measurement; run with --ignored"]
fn sh9_error_against_reference_on_every_map() {
    let normals = fibonacci_sphere(2000);
    // The fix: none, sh9_never_negative, or the alternative it rejects (raise L00 per channel
    // by the deficit), for comparison.
    #[derive(Clone, Copy, PartialEq)]
    enum Fix {
        Raw,
        ScaleBands,
        RaiseL00,
    }
    let variants = [
        ("none", Window::None, Fix::Raw),
        ("nonneg", Window::None, Fix::ScaleBands),
        ("raiseL00", Window::None, Fix::RaiseL00),
        ("hann3", Window::Hanning(3.0), Fix::Raw),
        ("hann4", Window::Hanning(4.0), Fix::Raw),
        ("hann8", Window::Hanning(8.0), Fix::Raw),
        ("lanczos3", Window::Lanczos(3.0), Fix::Raw),
        ("lanczos8", Window::Lanczos(8.0), Fix::Raw),
    ];
    println!("SH9 irradiance vs reference::irradiance, 2000 normals: rel RMS / max (RGB norm)");
    for file in every_map() {
        let e = load_env(&file);
        let truth = irradiance_many(&e, &normals);
        let l = project_equirect(&e);
        let mut line = format!("  {file:18}");
        for (name, window, fix) in variants {
            let l = match fix {
                Fix::Raw => l,
                Fix::ScaleBands => sh9_never_negative(&l, window),
                Fix::RaiseL00 => {
                    let deficit = (-sh9_minimum(&l, window)).max(DVec3::ZERO);
                    let mut raised = l;
                    raised[0] = (DVec3::from(l[0]) + deficit / K00).to_array();
                    raised
                }
            };
            let (mut sum2, mut worst) = (0.0f64, 0.0f64);
            for (n, t) in normals.iter().zip(&truth) {
                let rel = (irradiance_sh9(&l, *n, window) - *t).length() / t.length();
                sum2 += rel * rel;
                worst = worst.max(rel);
            }
            let rms = (sum2 / normals.len() as f64).sqrt();
            line += &format!(" | {name} {:.2}% / {:.1}%", 100.0 * rms, 100.0 * worst);
        }
        // Lowest E/π over the mean, per channel (the worst channel): SH9 and the truth.
        let mean = DVec3::from(l[0]) * K00;
        let sh_min = sh9_minimum(&l, Window::None) / mean;
        let true_min = truth.iter().fold(DVec3::INFINITY, |m, t| m.min(*t)) / mean;
        line += &format!(
            " | min/mean SH9 {:.3} true {:.3}",
            sh_min.min_element(),
            true_min.min_element()
        );
        // Filament cmgen's radiance SH9 of the same map, in the paper's frame, unscaled.
        let stem = file.split('.').next().unwrap();
        let cmgen_file = if stem == "grace_latlong" {
            "pbrt-v2__grace_latlong__radiance_sh9.txt".to_string()
        } else {
            format!("blender-data__{stem}__radiance_sh9.txt")
        };
        let cmgen = read_cmgen(&format!("tables/filament_cmgen_sh/{cmgen_file}"));
        let ours = to_paper_frame(&l);
        let worst = ours
            .iter()
            .flatten()
            .zip(cmgen.iter().flatten())
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        let (scale, _) = fit_scale(&cmgen, &ours);
        line += &format!(
            " | cmgen max|Δ|/L00 {:.2e} lsq scale {scale:.4}",
            worst / l[0].iter().fold(0.0f64, |m, c| m.max(*c))
        );
        println!("{line}");
    }
}

#[test]
fn band_4_is_orthonormal_with_itself_and_bands_0_to_2() {
    // A midpoint rule in (cos θ, φ): within 2e-4 here; a wrong constant is off by far more.
    let (nt, np) = (400, 800);
    let mut gram = [[0.0f64; 18]; 18];
    for i in 0..nt {
        let z = -1.0 + 2.0 * (i as f64 + 0.5) / nt as f64;
        let r = (1.0 - z * z).sqrt();
        for j in 0..np {
            let phi = 2.0 * std::f64::consts::PI * (j as f64 + 0.5) / np as f64;
            let d = glam::DVec3::new(r * phi.cos(), r * phi.sin(), z);
            let y: Vec<f64> = sh9_basis(d).into_iter().chain(sh_band4_basis(d)).collect();
            let w = 4.0 * std::f64::consts::PI / (nt * np) as f64;
            for a in 0..18 {
                for b in 0..18 {
                    gram[a][b] += y[a] * y[b] * w;
                }
            }
        }
    }
    for (a, row) in gram.iter().enumerate() {
        for (b, g) in row.iter().enumerate() {
            let want = if a == b { 1.0 } else { 0.0 };
            assert!((g - want).abs() < 1e-3, "<Y{a}, Y{b}> = {g}");
        }
    }
}

#[test]
fn band_4_irradiance_factor_matches_the_clamped_cosine() {
    // ∫ max(0, cos θ) P4(cos θ) dω / ∫ P4² dω · (2l+1)/4π form: Â_l = 2π ∫_0^1 μ P_l(μ) dμ.
    let p4 = |m: f64| (35.0 * m.powi(4) - 30.0 * m * m + 3.0) / 8.0;
    let steps = 200_000;
    let a4: f64 = (0..steps)
        .map(|i| {
            let m = (i as f64 + 0.5) / steps as f64;
            m * p4(m)
        })
        .sum::<f64>()
        * 2.0
        * std::f64::consts::PI
        / steps as f64;
    assert!(
        (a4 / std::f64::consts::PI - A4_OVER_PI).abs() < 1e-9,
        "{a4}"
    );
}
