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
        let (split, twin) = gpu_and_twin(
            &e,
            environment::face_size_for(e.width),
            &normals,
            LightSettings::default(),
        );
        let (gpu_lights, gpu) = (split.lights, split.irradiance);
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

/// What the GPU's lights path leaves: its lights and their pieces, its irradiance.
struct GpuSplit {
    lights: Vec<GpuLight>,
    pieces: Vec<GpuLight>,
    irradiance: Vec<DVec3>,
}

/// The lights path (`Diffuse::Lights`) on `eq` at `face`² cube faces: the GPU's lights and
/// pieces, its irradiance cube read at `normals` through the forward pass's lookup, and the
/// float64 twin run on the very extraction level the GPU read (so the two see the same fp16
/// texels).
fn gpu_and_twin(
    eq: &Equirect,
    face: u32,
    normals: &[DVec3],
    settings: LightSettings,
) -> (GpuSplit, BlockSplit) {
    with_gpu(|ctx| {
        let desc = IblDesc {
            diffuse: Diffuse::Lights(settings),
            specular_size: 8,
            ..IblDesc::default()
        };
        let (lighting, _) = render::prepare_lighting(ctx, eq, Some(face), desc)?;
        let run = (|| {
            let lights = lighting
                .ibl
                .read_lights()?
                .expect("the lights path has lights");
            let pieces = lighting.ibl.read_light_pieces()?.expect("and pieces");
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
            let irradiance = got.iter().map(|g| rgb(g.irradiance)).collect();
            Ok((
                GpuSplit {
                    lights,
                    pieces,
                    irradiance,
                },
                twin,
            ))
        })();
        renderer::gpu::destroy(ctx, lighting);
        run
    })
}

/// `got` (GPU lights or pieces) against `want` (the twin's): direction within 0.01°, flux within
/// `tol` (relative), solid angle within 0.1% (+1e-5 sr).
fn assert_same_caps(name: &str, got: &[GpuLight], want: &[lights::Light], tol: f64) {
    assert_eq!(
        got.len(),
        want.len(),
        "{name}: {got:?} vs the twin's {want:?}"
    );
    for (g, t) in got.iter().zip(want) {
        let d = dir_of(g).normalize();
        let angle = d.cross(t.dir).length().atan2(d.dot(t.dir)).to_degrees();
        let flux = flux_of(g);
        assert!(angle < 0.01, "{name}: direction {angle}° off the twin");
        assert!(
            (flux - t.flux).length() < tol * t.flux.length(),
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
}

fn flux_of(l: &GpuLight) -> DVec3 {
    DVec3::new(l.flux[0] as f64, l.flux[1] as f64, l.flux[2] as f64)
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
        let (split, twin) = gpu_and_twin(&eq, 128, &normals, LightSettings::default());
        let (found, got) = (&split.lights, &split.irradiance);
        assert_eq!(found.len(), expected, "{name}: {found:?}");
        assert_same_caps(name, found, &twin.lights, 1e-3);
        // The pieces: the twin's, every light listed, and together each light's flux.
        assert_same_caps(name, &split.pieces, &twin.pieces, 1e-3);
        let counts: Vec<usize> = found.iter().map(|l| l.flux[3] as usize).collect();
        assert_eq!(counts, twin.piece_counts, "{name}");
        assert!(counts.iter().all(|&c| c > 0), "{name}: {counts:?}");
        let pieces: DVec3 = split.pieces.iter().map(flux_of).sum();
        let whole: DVec3 = found.iter().map(flux_of).sum();
        assert!(
            (pieces - whole).length() <= 1e-4 * whole.length(),
            "{name}: pieces {pieces} vs the lights' {whole}"
        );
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
        let (vs_twin, vs_twin_max) = rel_rms(got, &twin_e);
        let (vs_truth, vs_truth_max) = rel_rms(got, &truth);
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

/// The fitted glossy levels of `eq` (lights path, `settings`, 128² faces) read at `normals` and
/// `roughness` through the forward pass's lookup: their relative RMS against the float64 lobe over
/// the map (printed with the worst direction).
fn glossy_error(
    name: &str,
    eq: &Equirect,
    settings: LightSettings,
    normals: &[DVec3],
    roughness: f64,
) -> f64 {
    let got = with_gpu(|ctx| {
        let desc = IblDesc {
            diffuse: Diffuse::Lights(settings),
            ..IblDesc::default()
        };
        let (lighting, _) = render::prepare_lighting(ctx, eq, Some(128), desc)?;
        let probes: Vec<_> = probes(normals)
            .into_iter()
            .map(|mut p| {
                p.n_roughness[3] = roughness as f32;
                p.v_metallic = [p.n_roughness[0], p.n_roughness[1], p.n_roughness[2], 1.0];
                p
            })
            .collect();
        let got = convolve::probe(ctx, &lighting.env, &lighting.ibl, &probes);
        renderer::gpu::destroy(ctx, lighting);
        got
    });
    let got: Vec<DVec3> = got.iter().map(|g| rgb(g.prefiltered)).collect();
    let queries: Vec<(DVec3, f64)> = normals.iter().map(|n| (*n, roughness)).collect();
    let (rms, max) = rel_rms(&got, &reference::prefiltered_ggx_many(eq, &queries));
    println!(
        "{name}: glossy at roughness {roughness}: {:.2}% RMS (max {:.2}%)",
        rms * 100.0,
        max * 100.0
    );
    rms
}

/// A studio's softbox (a rectangle at 2000x the sky, 14° x 42°): several lights of a few blocks
/// each, most of them partly covered. The pieces are the twin's and hold each light's flux; the
/// glossy levels, which add them, against the float64 lobe at the narrowest fitted roughness.
#[test]
fn a_softbox_as_its_pieces() {
    let mut eq = sky(512);
    for row in 40..60 {
        for col in 200..260 {
            eq.texels[row * 512 + col] = [2e3, 1.9e3, 1.8e3];
        }
    }
    let normals = reference::fibonacci_sphere(200);
    let (split, twin) = gpu_and_twin(&eq, 128, &normals, LightSettings::default());
    assert_eq!(split.lights.len(), 6, "{:?}", split.lights);
    assert_same_caps("softbox", &split.lights, &twin.lights, 1e-3);
    assert_same_caps("softbox", &split.pieces, &twin.pieces, 1e-3);
    let counts: Vec<usize> = split.lights.iter().map(|l| l.flux[3] as usize).collect();
    assert_eq!(counts, twin.piece_counts);
    for (k, light) in split.lights.iter().enumerate() {
        let first: usize = counts[..k].iter().sum();
        let pieces: DVec3 = split.pieces[first..first + counts[k]]
            .iter()
            .map(flux_of)
            .sum();
        let whole = flux_of(light);
        assert!(
            (pieces - whole).length() <= 1e-4 * whole.length(),
            "light {k}: {pieces} vs {whole}"
        );
    }
    let rms = glossy_error("softbox", &eq, LightSettings::default(), &normals, 0.2);
    assert!(rms < 0.03, "{rms}");
}

/// More pieces than the lights buffer holds (one light of a 60° cluster over a 50° cap at a cube
/// corner, where the blocks are smallest, brightest at its centre so that the cluster starts
/// there): that light has no pieces listed (flux.w 0), as its twin says, and the glossy levels,
/// which then add its one cap, stay within the bound below of the float64 lobe.
#[test]
fn a_light_with_too_many_pieces_falls_back_to_its_cap() {
    let corner = DVec3::ONE.normalize();
    let eq = Equirect::from_fn(512, 256, "corner cap", |d| {
        let c = d.dot(corner);
        let l = if c > 50f64.to_radians().cos() {
            100.0 + 100.0 * c as f32
        } else {
            1.0
        };
        [l, l, l]
    });
    let settings = LightSettings {
        threshold: 2.0,
        cluster_radius_deg: 60.0,
        ..LightSettings::default()
    };
    let normals = reference::fibonacci_sphere(200);
    let (split, twin) = gpu_and_twin(&eq, 128, &normals, settings);
    assert_same_caps("corner cap", &split.lights, &twin.lights, 1e-3);
    assert_same_caps("corner cap", &split.pieces, &twin.pieces, 1e-3);
    assert_eq!(
        twin.piece_counts.first(),
        Some(&0),
        "{:?}",
        twin.piece_counts
    );
    let counts: Vec<usize> = split.lights.iter().map(|l| l.flux[3] as usize).collect();
    assert_eq!(counts, twin.piece_counts);
    let rms = glossy_error("corner cap", &eq, settings, &normals, 0.3);
    assert!(rms < 0.05, "{rms}");
}

/// The glossy lobe over the lights, in float64 with the residual filtered exactly (the extraction
/// level's 64² texels, the lights' cut to tau): each light as one cap against each light as its
/// pieces (glossy_taps.comp), on the studio, whose softboxes are rectangles, at roughness 0.2
/// (the narrowest fitted level). Measured: one cap per light 4.06% RMS off the lobe over the
/// whole map, the pieces 0.95%, the 64² texels themselves 0.42%.
#[test]
fn a_studio_light_as_its_pieces_against_one_cap() {
    let f = glossy_floor("studio.hdr", 0.2);
    assert!(f.counts.iter().all(|&c| c > 0));
    assert!(f.pieces < 0.012 && f.caps > 3.0 * f.pieces, "{f:?}");
}

/// The same float64 floor on the maps where the GPU's fitted levels are farthest off at roughness
/// 0.2 (docs/IBL_EVAL.md: grace 3.9%, courtyard 3.5%). Measured: grace 0.67% (the 64² texels
/// 0.53%), courtyard 0.41% (0.34%): what the GPU adds is its filtering of the residual (the taps,
/// the tails, the stored levels' sizes), not the lights or the 64² base.
#[test]
fn the_lights_as_pieces_leave_a_floor_under_one_percent() {
    for (map, bound) in [("grace_latlong.exr", 0.008), ("courtyard.hdr", 0.005)] {
        let f = glossy_floor(map, 0.2);
        assert!(f.pieces < bound && f.texels < bound, "{map}: {f:?}");
    }
}

/// Relative RMS against the float64 lobe over the whole map at 300 directions: the 64² texels
/// themselves, the residual plus each light as one cap, and plus each light as its pieces.
#[derive(Debug)]
struct Floor {
    texels: f64,
    caps: f64,
    pieces: f64,
    counts: Vec<usize>,
}

fn glossy_floor(map: &str, roughness: f64) -> Floor {
    let e = load_equirect(&shared_data().join("env").join(map)).unwrap();
    let n = 64;
    let alpha: f64 = roughness * roughness;
    let texels: Vec<DVec3> = (0..6 * n * n)
        .map(|k| reference::cube_texel_from_equirect(&e, k / (n * n), n, k % n, (k / n) % n, 4))
        .collect();
    let split = lights::extract_blocks(&texels, n, 16, &LightSettings::default().into());
    let lobe = |d: DVec3, l: DVec3| {
        let c = d.dot(l);
        if c > 0.0 {
            reference::ggx_d((0.5 + 0.5 * c).sqrt(), alpha) * c
        } else {
            0.0
        }
    };
    // The lobe's mean over a cap: 48 rings of equal area x 64 azimuths.
    let cap_mean = |d: DVec3, l: &lights::Light| {
        if l.solid_angle < 1e-12 {
            return lobe(d, l.dir);
        }
        let t = l.dir.any_orthonormal_vector();
        let b = l.dir.cross(t);
        let one_minus_cos = l.solid_angle / (2.0 * std::f64::consts::PI);
        let mut s = 0.0;
        for q in 0..48 {
            let ct = 1.0 - one_minus_cos * (q as f64 + 0.5) / 48.0;
            let st = (1.0 - ct * ct).max(0.0).sqrt();
            for a in 0..64 {
                let phi = std::f64::consts::TAU * (a as f64 + 0.5) / 64.0;
                s += lobe(d, l.dir * ct + (t * phi.cos() + b * phi.sin()) * st);
            }
        }
        s / (48.0 * 64.0)
    };
    // The residual at the extraction level: a taken block's texels above tau cut to it.
    let block = n / 16;
    let residual: Vec<reference::Texel> = texels
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let (face, i, j) = (k / (n * n), k % n, (k / n) % n);
            let owner = split.owner[(face * 16 + j / block) * 16 + i / block];
            let y = renderer::color::luminance(*l);
            reference::Texel {
                dir: reference::cube_texel_dir(face, n, i, j),
                omega: reference::cube_texel_solid_angle(n, i, j),
                radiance: if owner != 0 && y > split.tau {
                    *l * (split.tau / y)
                } else {
                    *l
                },
            }
        })
        .collect();
    // The 64² texels themselves, uncut.
    let whole: Vec<reference::Texel> = residual
        .iter()
        .zip(&texels)
        .map(|(t, l)| reference::Texel { radiance: *l, ..*t })
        .collect();
    let dirs = reference::fibonacci_sphere(300);
    let queries: Vec<(DVec3, f64)> = dirs.iter().map(|d| (*d, roughness)).collect();
    let truth = reference::prefiltered_ggx_many(&e, &queries);
    let plain: Vec<DVec3> = dirs
        .iter()
        .map(|d| reference::prefiltered_ggx_over(&whole, *d, roughness))
        .collect();
    let (mut caps, mut pieces) = (Vec::new(), Vec::new());
    for d in &dirs {
        let (mut num, mut den) = (DVec3::ZERO, 0.0);
        for t in &residual {
            let w = lobe(*d, t.dir) * t.omega;
            num += t.radiance * w;
            den += w;
        }
        let sum = |ls: &[lights::Light]| ls.iter().map(|l| l.flux * cap_mean(*d, l)).sum::<DVec3>();
        caps.push((num + sum(&split.lights)) / den);
        pieces.push((num + sum(&split.pieces)) / den);
    }
    let floor = Floor {
        texels: rel_rms(&plain, &truth).0,
        caps: rel_rms(&caps, &truth).0,
        pieces: rel_rms(&pieces, &truth).0,
        counts: split.piece_counts.clone(),
    };
    println!(
        "{map}, roughness {roughness}: the 64² texels {:.2}% RMS, {} lights as one cap each {:.2}%, as their {} pieces {:.2}%",
        floor.texels * 100.0,
        split.lights.len(),
        floor.caps * 100.0,
        split.pieces.len(),
        floor.pieces * 100.0
    );
    floor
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
