//! Environment stage against float64: equirect → cube resampling and the MIP chain.

use arlight_tests::{shared_data, with_gpu};
use glam::DVec3;
use renderer::environment::{self, Environment};
use renderer::envmap::{load_equirect, Equirect};
use renderer::gpu::Timestamps;
use renderer::reference;

/// Runs the environment stage and returns every level of the cube as f32 RGBA, and how the map's
/// texels were stored on the GPU.
fn gpu_cube_stored(eq: &Equirect, size: u32) -> (Vec<Vec<[f32; 4]>>, u32) {
    with_gpu(|ctx| {
        let env = Environment::new(ctx, size)?;
        let src = environment::upload_equirect(ctx, &env, eq)?;
        let encoding = src.encoding;
        let mut ts = Timestamps::new(ctx, 2)?;
        ctx.run_commands(|cmd| {
            ts.reset(ctx, cmd);
            environment::record_equirect_to_cube(ctx, cmd, &src, &env);
            environment::record_mip_chain(ctx, cmd, &env);
            Ok(())
        })?;
        let levels = (0..env.levels())
            .map(|l| environment::read_cube_level(ctx, &env.cube, l))
            .collect::<Result<Vec<_>, _>>();
        renderer::gpu::destroy(ctx, ts);
        renderer::gpu::destroy(ctx, src);
        renderer::gpu::destroy(ctx, env);
        Ok((levels?, encoding))
    })
}

fn gpu_cube(eq: &Equirect, size: u32) -> Vec<Vec<[f32; 4]>> {
    gpu_cube_stored(eq, size).0
}

/// The spread (largest minus smallest) of the four bilinear taps for direction d, over channels:
/// the scale of the error a slightly misplaced tap position causes.
fn tap_spread(e: &Equirect, d: DVec3) -> f64 {
    let (u, v) = reference::equirect_uv(d);
    let x = u * e.width as f64 - 0.5;
    let y = v * e.height as f64 - 0.5;
    let (x0, y0) = (x.floor() as i64, y.floor() as i64);
    let (mut lo, mut hi) = (f64::MAX, 0.0f64);
    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
        let col = (x0 + dx).rem_euclid(e.width as i64) as usize;
        let row = (y0 + dy).clamp(0, e.height as i64 - 1) as usize;
        for c in e.texel(row, col) {
            lo = lo.min(c as f64);
            hi = hi.max(c as f64);
        }
    }
    hi - lo
}

/// Both ways the map reaches the GPU: a .hdr map as RGBE words (its own encoding, exact), an EXR
/// map as floats.
#[test]
fn equirect_to_cube_matches_float64_resampling() {
    use renderer::shaders::config::{EQUIRECT_RGB32F, EQUIRECT_RGBE};
    for (map, stored) in [
        ("sunset.hdr", EQUIRECT_RGBE),
        ("grace_latlong.exr", EQUIRECT_RGB32F),
    ] {
        let eq = load_equirect(&shared_data().join("env").join(map)).unwrap();
        let (levels, encoding) = gpu_cube_stored(&eq, 128);
        assert_eq!(
            encoding, stored,
            "{map}: stored as {encoding}, not {stored}"
        );
        let worst = resampling_error(&eq, &levels[0], 128);
        println!("{map}: equirect→cube worst error = {worst:.3} of the allowed bound");
    }
}

/// The worst error of a cube's level 0 against float64 resampling, as a fraction of the bound it is
/// held to (and held to it).
fn resampling_error(eq: &Equirect, level0: &[[f32; 4]], n: usize) -> f64 {
    let mut worst = 0.0f64;
    for face in 0..6 {
        for j in 0..n {
            for i in 0..n {
                let ss = environment::SUPERSAMPLING as usize;
                let want = reference::cube_texel_from_equirect(eq, face, n, i, j, ss);
                let got = level0[face * n * n + j * n + i];
                let mut spread = 0.0f64;
                for sj in 0..ss {
                    for si in 0..ss {
                        let s = (i as f64 + (si as f64 + 0.5) / ss as f64) / n as f64;
                        let t = (j as f64 + (sj as f64 + 0.5) / ss as f64) / n as f64;
                        spread = spread.max(tap_spread(eq, reference::cube_dir(face, s, t)));
                    }
                }
                for c in 0..3 {
                    // fp16 storage: half an ulp, 2^-11 relative (equirect_to_cube.comp rounds to
                    // nearest itself). Tap positions come from f32 arithmetic and equirect.glsl's
                    // own atan (~1e-7 rad): allow 0.1% of a texel of position error, times the
                    // spread of the taps' texels.
                    let allowed = want[c].abs() * 2f64.powi(-11) * 1.01 + spread * 1e-3 + 1e-6;
                    let err = (got[c] as f64 - want[c]).abs();
                    worst = worst.max(err / allowed);
                    assert!(
                        err <= allowed,
                        "{}: face {face} texel ({i},{j}) channel {c}: GPU {} vs float64 {} (allowed {allowed})",
                        eq.name,
                        got[c],
                        want[c]
                    );
                }
            }
        }
    }
    worst
}

#[test]
fn mip_chain_preserves_radiance_times_solid_angle() {
    let eq = load_equirect(&shared_data().join("env/courtyard.hdr")).unwrap();
    let n0 = 64usize;
    let levels = gpu_cube(&eq, n0 as u32);
    assert_eq!(levels.len(), 7);
    let integral = |level: &Vec<[f32; 4]>, n: usize| -> DVec3 {
        let mut s = DVec3::ZERO;
        for face in 0..6 {
            for j in 0..n {
                for i in 0..n {
                    let t = level[face * n * n + j * n + i];
                    s += DVec3::new(t[0] as f64, t[1] as f64, t[2] as f64)
                        * reference::cube_texel_solid_angle(n, i, j);
                }
            }
        }
        s
    };
    let base = integral(&levels[0], n0);
    for (l, level) in levels.iter().enumerate().skip(1) {
        let n = n0 >> l;
        let got = integral(level, n);
        let rel = (got - base).length() / base.length();
        println!("level {l} ({n}²): ∫L dω relative change {rel:.2e}");
        // Exact float64 solid-angle weights: what remains is f32 arithmetic and one fp16 rounding
        // per level, at most 2^-11 relative per texel; it averages out over the many texels of the
        // fine levels but not over the six of the 1x1 level.
        assert!(
            rel < 2f64.powi(-11),
            "level {l}: integral {got} vs level 0 {base} (rel {rel})"
        );
    }
    // The 1x1 level is the mean radiance of its face; all six together: E of a constant map.
    for t in &levels[6] {
        assert!(t.iter().all(|v| v.is_finite()));
    }
}

/// A map reduced on load to what the view's cube can use (`map_reduction_for`: four equirect
/// texels per cube texel, one per resampling tap) gives the whole map's cube: texel by texel, in
/// each face's flux, and around the sun. Truth: each cube texel's mean over 32x32 taps of the
/// whole map.
#[test]
fn a_map_reduced_for_its_cube_keeps_the_cube() {
    let path = shared_data().join("env/courtyard.hdr");
    let eq = load_equirect(&path).unwrap();
    let face = 32u32;
    let k = environment::map_reduction_for(eq.width, eq.height, face);
    let why = "1024 columns for 32² faces: 512 columns are four per cube texel";
    assert_eq!(k, 2, "{why}");
    // Reduced while it is decoded, as `arlight render` loads it.
    let reduced = renderer::envmap::EquirectFile::open(&path)
        .unwrap()
        .decode(k)
        .unwrap();
    let (whole, stored) = gpu_cube_stored(&eq, face);
    let (half, reduced_stored) = gpu_cube_stored(&reduced, face);
    // Means of RGBE texels are not RGBE values: the reduced map travels as floats.
    use renderer::shaders::config::{EQUIRECT_RGB32F, EQUIRECT_RGBE};
    assert_eq!((stored, reduced_stored), (EQUIRECT_RGBE, EQUIRECT_RGB32F));
    let cubes = [whole, half];
    let n = face as usize;
    let texel = |f: usize, i: usize, j: usize| (f * n + j) * n + i;
    let mut truth = Vec::new();
    for f in 0..6 {
        for j in 0..n {
            for i in 0..n {
                truth.push(reference::cube_texel_from_equirect(&eq, f, n, i, j, 32));
            }
        }
    }
    let omega = |t: usize| reference::cube_texel_solid_angle(n, t % n, (t / n) % n);
    // The brightest truth texel and the flux of the 3x3 texels around it (faces' interiors).
    let sun = (0..truth.len())
        .max_by(|&a, &b| truth[a].element_sum().total_cmp(&truth[b].element_sum()))
        .unwrap();
    let (sf, si, sj) = (sun / (n * n), sun % n, (sun / n) % n);
    let around = |values: &dyn Fn(usize) -> DVec3| -> f64 {
        let mut sum = 0.0;
        for j in sj.saturating_sub(1)..(sj + 2).min(n) {
            for i in si.saturating_sub(1)..(si + 2).min(n) {
                let t = texel(sf, i, j);
                sum += values(t).element_sum() * omega(t);
            }
        }
        sum
    };
    let sun_truth = around(&|t| truth[t]);
    for (name, cube) in ["whole map", "reduced"].iter().zip(&cubes) {
        let got = |t: usize| arlight_tests::rgb(cube[0][t]);
        let mut rel: Vec<f64> = (0..truth.len())
            .map(|t| (got(t) - truth[t]).length() / truth[t].length().max(1e-6))
            .collect();
        rel.sort_by(f64::total_cmp);
        let median = rel[rel.len() / 2];
        let p90 = rel[rel.len() * 9 / 10];
        let mut flux_err = 0.0f64;
        for f in 0..6 {
            let range = f * n * n..(f + 1) * n * n;
            let a: f64 = range.clone().map(|t| got(t).element_sum() * omega(t)).sum();
            let b: f64 = range.map(|t| truth[t].element_sum() * omega(t)).sum();
            flux_err = flux_err.max((a - b).abs() / b);
        }
        let sun_err = (around(&got) - sun_truth).abs() / sun_truth;
        println!(
            "courtyard, 32² faces, {name}: texel error median {:.2}%, p90 {:.2}%; face flux within {:.3}%; the sun's 3x3 texels' flux within {:.2}%",
            median * 100.0,
            p90 * 100.0,
            flux_err * 100.0,
            sun_err * 100.0
        );
        assert!(
            median < 0.01 && p90 < 0.05,
            "{name}: median {median}, p90 {p90}"
        );
        assert!(
            flux_err < 0.006 && sun_err < 0.02,
            "{name}: flux {flux_err}, sun {sun_err}"
        );
    }
}

/// `record_mip_update_rects` rebuilds only the texels above a rewritten rectangle, and the cube
/// it leaves is, bit for bit, the one a whole chain of the new level 0 gives (every level).
#[test]
fn a_mip_update_of_a_rectangle_is_the_whole_chain() {
    use renderer::environment::{FaceRect, Faces};
    let n = 32usize;
    let texel = |f: usize, i: usize, j: usize, k: f32| {
        [
            (f + 1) as f32 * 0.1,
            i as f32 / n as f32 + k,
            j as f32 / n as f32,
            1.0,
        ]
    };
    let before: Vec<[f32; 4]> = (0..6 * n * n)
        .map(|t| texel(t / (n * n), t % n, (t / n) % n, 0.0))
        .collect();
    // Face 3, texels [5, 19) x [9, 10): an odd rectangle, rounded out at every level.
    let rect = FaceRect {
        face: 3,
        x0: 5,
        y0: 9,
        x1: 19,
        y1: 10,
    };
    let mut after = before.clone();
    for j in rect.y0..rect.y1 {
        for i in rect.x0..rect.x1 {
            after[(3 * n + j as usize) * n + i as usize] = texel(3, i as usize, j as usize, 7.0);
        }
    }
    let [updated, whole] = with_gpu(|ctx| {
        let mut out = Vec::new();
        for rewrite in [true, false] {
            let env = Environment::new(ctx, n as u32)?;
            let env = renderer::gpu::guard(ctx, env);
            let first = if rewrite { &before } else { &after };
            let mut staging = Vec::new();
            ctx.run_commands(|cmd| {
                staging.push(environment::record_cube_from_texels(
                    ctx,
                    cmd,
                    &env,
                    first,
                    Faces::ALL,
                    true,
                )?);
                environment::record_mip_chain(ctx, cmd, &env);
                if rewrite {
                    staging.push(environment::record_cube_from_texels(
                        ctx,
                        cmd,
                        &env,
                        &after,
                        Faces(1 << 3),
                        false,
                    )?);
                    environment::record_mip_update_rects(ctx, cmd, &env, &[rect]);
                }
                Ok(())
            })?;
            renderer::gpu::destroy(ctx, staging);
            let levels = (0..env.levels())
                .map(|l| environment::read_cube_level(ctx, &env.cube, l))
                .collect::<Result<Vec<_>, _>>()?;
            out.push(levels);
        }
        Ok([out.remove(0), out.remove(0)])
    });
    for (l, (a, b)) in updated.iter().zip(&whole).enumerate() {
        let differ = a.iter().zip(b).filter(|(x, y)| x != y).count();
        assert_eq!(
            differ, 0,
            "level {l}: {differ} texels differ from the whole chain"
        );
    }
}
