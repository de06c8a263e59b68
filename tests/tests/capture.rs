//! Capture on the GPU against float64: the projection (with PanoTools distortion), the YUV decode
//! of every Android layout with padded rows, a virtual-phone sweep of a real HDR map, and bad
//! frames that must leave the cube untouched.

use arlight_tests::{shared_data, with_gpu};
use glam::{DQuat, DVec2, DVec3};
use renderer::capture::{
    self, Capture, CaptureSettings, Exposure, FrameCamera, FrameDesc, Intrinsics, PanoToolsRadial,
    Response, Vignetting,
};
use renderer::context::Context;
use renderer::convolve::IblDesc;
use renderer::environment::{self, Environment, Faces};
use renderer::envmap::load_equirect;
use renderer::reference;
use renderer::shadow_reference::downsample_equirect;
use renderer::virtual_phone::{self, PhoneFormat, PhoneSettings};

fn camera(width: u32, height: u32, distortion: PanoToolsRadial, q: DQuat) -> FrameCamera {
    FrameCamera {
        width,
        height,
        intrinsics: Intrinsics::from_hfov(width, height, 68.0, DVec2::new(7.5, -3.25)),
        distortion,
        world_from_camera: q,
        exposure: Exposure::REFERENCE,
        response: Response::Srgb,
        white_balance: [1.0; 3],
        vignetting: Vignetting::NONE,
    }
}

#[test]
fn projection_matches_float64() {
    let q = capture::world_from_panotools(-22.0, 5.4, 0.3);
    let cams = [
        camera(640, 480, PanoToolsRadial::default(), q),
        // The durlach solution's barrel term, and a strong three-term polynomial.
        camera(
            640,
            480,
            PanoToolsRadial {
                a: 0.0,
                b: -0.000976,
                c: 0.0,
            },
            q,
        ),
        camera(
            2560,
            1920,
            PanoToolsRadial {
                a: 0.012,
                b: -0.035,
                c: 0.018,
            },
            q,
        ),
    ];
    let mut dirs = reference::fibonacci_sphere(4000);
    // Hard cases: the optical axis, grazing 89.9 degrees off it, straight behind.
    let fwd = q * DVec3::Z;
    let side = q * DVec3::X;
    dirs.extend([fwd, (fwd + side * 572.0).normalize(), -fwd]);
    with_gpu(|ctx| {
        for cam in &cams {
            let gpu = capture::probe_projection(ctx, cam, &dirs)?;
            let mut worst = 0.0f64;
            let mut inside = 0;
            for (d, g) in dirs.iter().zip(&gpu) {
                let cpu = cam.project(*d);
                let in_frame = cpu.is_some_and(|p| {
                    p.x >= 0.0 && p.y >= 0.0 && p.x < cam.width as f64 && p.y < cam.height as f64
                });
                if !in_frame {
                    continue;
                }
                inside += 1;
                assert_eq!(
                    g[2], 1.0,
                    "{d}: the GPU refused a direction inside the frame: cpu {cpu:?} gpu {g:?}"
                );
                let p = cpu.unwrap();
                worst = worst.max((p - DVec2::new(g[0] as f64, g[1] as f64)).length());
            }
            println!(
                "{:?}: {inside} directions in the frame, worst |Δpixel| {worst:.2e}",
                cam.distortion
            );
            // fp32 at pixel coordinates up to 2560: a few ulps of 2.4e-4.
            assert!(worst < 2e-3 * (cam.width as f64 / 640.0), "worst {worst}");
            assert!(inside > 100);
            // Behind the camera: never projected.
            assert_eq!(gpu[gpu.len() - 1][2], 0.0);
        }
        Ok(())
    });
}

/// Submits one frame and runs the capture into a fresh `size`² cube; returns the decoded frame and
/// its 2x and 4x reductions (written as far as the cube's texels span enough of the frame's
/// pixels: for the test frames, at 8² faces both through a 30° lens, the 2x alone through 68°;
/// neither at 64²).
fn decode_on_gpu(
    ctx: &Context,
    desc: &FrameDesc,
    planes: &[&[u8]],
    cam: &FrameCamera,
    size: u32,
) -> anyhow::Result<[Vec<[f32; 4]>; 3]> {
    let env = renderer::gpu::guard(ctx, Environment::new(ctx, size)?);
    let cap = Capture::new(ctx, &env, CaptureSettings::default())?;
    let mut cap = renderer::gpu::guard(ctx, cap);
    cap.submit_frame(ctx, "test frame", desc, planes, cam)?;
    ctx.run_commands(|cmd| {
        let changed = capture::record_capture(ctx, cmd, &mut cap, &env);
        environment::record_mip_update(ctx, cmd, &env, changed);
        Ok(())
    })?;
    Ok([
        cap.read_decoded(ctx)?,
        cap.read_reduced(ctx, 1)?,
        cap.read_reduced(ctx, 2)?,
    ])
}

#[test]
fn yuv_layouts_decode_like_the_cpu() {
    // 37x23: odd sizes, so the last chroma column and row cover one pixel; rows padded.
    let (w, h) = (37u32, 23u32);
    let rgb: Vec<[u8; 3]> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            [
                (x * 7 % 256) as u8,
                (y * 11 % 256) as u8,
                ((x * y) % 256) as u8,
            ]
        })
        .collect();
    let settings = CaptureSettings::default();
    let mut cam = camera(w, h, PanoToolsRadial::default(), DQuat::IDENTITY);
    cam.exposure = Exposure {
        exposure_time_s: 0.004,
        iso: 250.0,
        f_number: 3.3,
    };
    cam.white_balance = [1.1, 1.0, 0.9];
    // The same camera through a longer lens: more pixels across a texel, both reductions.
    let mut narrow = cam;
    narrow.intrinsics = Intrinsics::from_hfov(w, h, 30.0, DVec2::new(7.5, -3.25));
    let modes = [(&narrow, 8), (&cam, 8), (&cam, 64)].map(|(c, s)| capture::reduction_levels(c, s));
    assert_eq!(
        modes,
        [2, 1, 0],
        "the reductions the three decodes below write"
    );
    // An RGBA32F frame too, with non-finite pixels (unusable) among finite ones.
    let formats = [
        PhoneFormat::I420 { padding: 13 },
        PhoneFormat::Nv12 { padding: 6 },
        PhoneFormat::Nv21 { padding: 64 },
        PhoneFormat::Rgba8,
    ];
    let frames = test_frames(&rgb, w, h, &formats, "RGBA32F", |i| i % 53 == 7);
    for (format, desc, bytes, ranges) in &frames {
        let planes: Vec<&[u8]> = ranges.iter().map(|r| &bytes[r.clone()]).collect();
        let [gpu, half, quarter] = with_gpu(|ctx| decode_on_gpu(ctx, desc, &planes, &narrow, 8));
        // With fewer reductions the decode skips their writes: the same frame, the same 2x.
        let [with_half, half_alone, _] = with_gpu(|ctx| decode_on_gpu(ctx, desc, &planes, &cam, 8));
        let [alone, _, _] = with_gpu(|ctx| decode_on_gpu(ctx, desc, &planes, &cam, 64));
        assert!(
            alone == gpu && with_half == gpu && half_alone == half,
            "{format}: the decode differs with fewer reductions"
        );
        let mut worst = 0.0f64;
        let mut cpu_pixels = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let (cpu, state) = capture::decode_pixel(desc, &planes, &cam, &settings, x, y);
                cpu_pixels.push([cpu[0], cpu[1], cpu[2], f64::from(state)]);
                let g = gpu[(y * w + x) as usize];
                assert_eq!(g[3] as u32, state, "{format} pixel ({x}, {y}) state");
                for c in 0..3 {
                    let rel = (f64::from(g[c]) - cpu[c]).abs() / cpu[c].abs().max(1e-3);
                    worst = worst.max(rel);
                }
            }
        }
        // The reductions against the same means of the CPU's pixels (states as the projection
        // reads them: unusable if any pixel is, else saturated if any is).
        let (half_cpu, hw, hh) = capture::reduce_decoded_2x(&cpu_pixels, w, h);
        let (quarter_cpu, _, _) = capture::reduce_decoded_2x(&half_cpu, hw, hh);
        let mut worst_reduced = 0.0f64;
        for (cpu, gpu) in [(&half_cpu, &half), (&quarter_cpu, &quarter)] {
            assert_eq!(cpu.len(), gpu.len());
            for (i, (c, g)) in cpu.iter().zip(gpu.iter()).enumerate() {
                assert_eq!(f64::from(g[3]), c[3], "{format} reduced texel {i} state");
                for k in 0..3 {
                    let rel = (f64::from(g[k]) - c[k]).abs() / c[k].abs().max(1e-3);
                    worst_reduced = worst_reduced.max(rel);
                }
            }
        }
        let unusable = quarter_cpu.iter().filter(|c| c[3] == 0.0).count();
        println!(
            "{format} ({}): worst relative difference {worst:.2e}, of its 2x / 4x reductions \
             {worst_reduced:.2e} ({unusable} unusable 4x texels)",
            desc.yuv_name(&planes)
        );
        // fp32 arithmetic and the GPU's pow() (Vulkan allows a few ulp); measured 1.0e-5.
        assert!(
            worst < 3e-5 && worst_reduced < 3e-5,
            "{format}: {worst} {worst_reduced}"
        );
    }
}

/// A test frame: its name, description, bytes and the ranges of its planes.
type Frame = (String, FrameDesc, Vec<u8>, Vec<std::ops::Range<usize>>);

/// `rgb` (w × h codes) encoded in each of `formats` as the virtual phone does, then as the
/// RGBA32F frame `float_name` of the codes / 255, the red of pixel i NaN where `nan(i)`.
fn test_frames(
    rgb: &[[u8; 3]],
    w: u32,
    h: u32,
    formats: &[PhoneFormat],
    float_name: &str,
    nan: fn(usize) -> bool,
) -> Vec<Frame> {
    let mut frames: Vec<Frame> = formats
        .iter()
        .map(|&format| {
            let (desc, bytes, ranges) = virtual_phone::encode(rgb, w, h, format);
            (format!("{format:?}"), desc, bytes, ranges)
        })
        .collect();
    let float_bytes: Vec<u8> = rgb
        .iter()
        .enumerate()
        .flat_map(|(i, c)| {
            let v = |k: usize| f32::from(c[k]) / 255.0;
            let r = if nan(i) { f32::NAN } else { v(0) };
            [r, v(1), v(2), 1.0].into_iter().flat_map(f32::to_le_bytes)
        })
        .collect();
    let n = float_bytes.len();
    frames.push((
        float_name.into(),
        FrameDesc::rgba_f32(w, h),
        float_bytes,
        std::iter::once(0..n).collect(),
    ));
    frames
}

/// The durlach B project's response (image 0 of `hugin_B_commitf1242cf_upright.pto`).
const DURLACH_EMOR: [f64; 5] = [
    -1.19880545139313,
    0.773304641246796,
    0.658584117889404,
    0.124692909419537,
    -0.341045618057251,
];

/// The durlach B project's vignetting (0.82 at the corners), its centre moved off the frame's.
fn durlach_vignetting() -> Vignetting {
    Vignetting {
        coefficients: [1.0, -0.213967, 0.487284, -0.455218],
        centre_shift: DVec2::new(3.5, -2.25),
    }
}

#[test]
fn photometric_model_decodes_like_float64() {
    // Every code on a 37x23 frame: the darkest ones, where the EMoR curve is steepest, the
    // saturated ones, and the corners, where the vignetting is strongest.
    let (w, h) = (37u32, 23u32);
    let rgb: Vec<[u8; 3]> = (0..w * h)
        .map(|i| [(i % 256) as u8, (i * 7 % 256) as u8, (255 - i % 256) as u8])
        .collect();
    let settings = CaptureSettings::default();
    let mut cam = camera(w, h, PanoToolsRadial::default(), DQuat::IDENTITY);
    cam.response = Response::Emor(DURLACH_EMOR);
    cam.vignetting = durlach_vignetting();
    cam.white_balance = [1.0 / 0.97, 1.0, 1.0 / 0.99];
    let formats = [PhoneFormat::Nv21 { padding: 6 }, PhoneFormat::Rgba8];
    let frames = test_frames(&rgb, w, h, &formats, "RGBA32F (vignetting only)", |_| false);
    for (format, desc, bytes, ranges) in &frames {
        let planes: Vec<&[u8]> = ranges.iter().map(|r| &bytes[r.clone()]).collect();
        let [gpu, _, _] = with_gpu(|ctx| decode_on_gpu(ctx, desc, &planes, &cam, 64));
        let (mut worst, mut worst_srgb) = (0.0f64, 0.0f64);
        for y in 0..h {
            for x in 0..w {
                let (cpu, state) = capture::decode_pixel(desc, &planes, &cam, &settings, x, y);
                let g = gpu[(y * w + x) as usize];
                assert_eq!(g[3] as u32, state, "{format} pixel ({x}, {y}) state");
                let srgb = FrameCamera {
                    response: Response::Srgb,
                    ..cam
                };
                let (other, _) = capture::decode_pixel(desc, &planes, &srgb, &settings, x, y);
                for c in 0..3 {
                    let floor = cpu[c].abs().max(1e-3);
                    worst = worst.max((f64::from(g[c]) - cpu[c]).abs() / floor);
                    worst_srgb = worst_srgb.max((other[c] - cpu[c]).abs() / floor);
                }
            }
        }
        println!(
            "{format}: worst relative difference from float64 {worst:.2e} (the sRGB decode of \
             the same frame: {worst_srgb:.2e})"
        );
        // The inverse table's interpolation (capture/response.rs bounds it at 1% over a fine
        // grid of values; these frames' worst, 2.4e-4, is NV21's) and fp32; the float frame has
        // no response: fp32 alone.
        let float = format.starts_with("RGBA32F");
        assert!(worst < if float { 3e-5 } else { 1e-3 }, "{format}: {worst}");
        // The test tells the responses apart: the sRGB curve is far from this one.
        assert!(float || worst_srgb > 0.1, "{format}: {worst_srgb}");
    }
}

#[test]
fn virtual_phone_sweep_reconstructs_a_real_map() {
    // Up to 6.9 frame pixels across a texel: the projection samples the frame itself (the decode
    // writes the 2x reduction too: reduction_levels bounds a texel at 12.8 pixels).
    sweep_reconstructs(160, 120, 1, Response::Srgb, Vignetting::NONE);
}

#[test]
fn virtual_phone_sweep_through_an_emor_camera_with_vignetting() {
    // The durlach camera's photometric model: its frames written through its EMoR response and
    // vignetting, the capture inverting both.
    sweep_reconstructs(
        160,
        120,
        1,
        Response::Emor(DURLACH_EMOR),
        durlach_vignetting(),
    );
}

#[test]
fn virtual_phone_sweep_through_the_2x_reduction() {
    // Up to 8.3 pixels across a texel (reduction_levels bounds it at 15.4): the decode writes the
    // 2x reduction alone, and the texels 8 pixels across or more sample it, as at 640×480 into 128²
    // faces.
    sweep_reconstructs(192, 144, 1, Response::Srgb, Vignetting::NONE);
}

#[test]
fn virtual_phone_sweep_through_the_reductions() {
    // 27.7 pixels across a texel at a face's centre, 9 at its corners: the projection samples the
    // frame reduced 4x and 2x (capture_decode.comp), as at 1920x1080 into 128² faces.
    sweep_reconstructs(640, 480, 2, Response::Srgb, Vignetting::NONE);
}

/// The 39-frame virtual-phone sweep of the courtyard into 32² faces, with frames of `width` ×
/// `height` that give the decode `levels` reductions (`capture::reduction_levels`), through a
/// camera with `response` and `vignetting`.
fn sweep_reconstructs(
    width: u32,
    height: u32,
    levels: u32,
    response: Response,
    vignetting: Vignetting,
) {
    let courtyard = load_equirect(&shared_data().join("env/courtyard.hdr")).unwrap();
    let map = downsample_equirect(&courtyard, 2);
    let size = 32u32;
    let phone = PhoneSettings {
        width,
        height,
        format: PhoneFormat::Nv21 { padding: 32 },
        noise: 0.5,
        response,
        vignetting,
        ..Default::default()
    };
    let path = virtual_phone::scan_path(40);
    let (cube, coverage, worked, per_frame_faces, cameras) = with_gpu(|ctx| {
        let env = Environment::new(ctx, size)?;
        let mut cap = Capture::new(ctx, &env, CaptureSettings::default())?;
        let result = (|| {
            let mut worked = 0u64;
            let mut faces = Vec::new();
            let mut cameras = Vec::new();
            for (i, q) in path.iter().enumerate() {
                let f = virtual_phone::capture_frame(&map, *q, &phone, i as u64);
                let report =
                    cap.submit_frame(ctx, &format!("frame {i}"), &f.desc, &f.planes(), &f.camera)?;
                worked += report.texels;
                faces.push(report.faces().count());
                cameras.push(f.camera);
                ctx.run_commands(|cmd| {
                    let changed = capture::record_capture(ctx, cmd, &mut cap, &env);
                    environment::record_mip_update(ctx, cmd, &env, changed);
                    Ok(())
                })?;
            }
            cap.read_counters()?;
            Ok((
                environment::read_cube_level(ctx, &env.cube, 0)?,
                cap.coverage_fraction(),
                worked,
                faces,
                cameras,
            ))
        })();
        renderer::gpu::destroy(ctx, cap);
        renderer::gpu::destroy(ctx, env);
        result
    });
    for c in &cameras {
        assert_eq!(
            capture::reduction_levels(c, size),
            levels,
            "{width}x{height}"
        );
    }
    let n = size as usize;
    let lum = |c: DVec3| 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
    // A texel is within the sensor's range when some frame that sees it could record its brightest
    // channel below clipping; beyond, every frame clipped it and it is only a lower bound.
    let (mut sum2, mut ref2, mut clipped, mut lower_bound_broken) = (0.0, 0.0, 0, 0);
    let mut rel = Vec::new();
    for face in 0..6 {
        for j in 0..n {
            for i in 0..n {
                let truth = reference::cube_texel_from_equirect(&map, face, n, i, j, 8);
                let g = cube[(face * n + j) * n + i];
                let got = DVec3::new(g[0] as f64, g[1] as f64, g[2] as f64);
                let dir = reference::cube_texel_dir(face, n, i, j);
                let headroom = cameras
                    .iter()
                    .filter(|c| c.sees(dir))
                    .map(|c| 1.0 / c.gain()[0])
                    .fold(0.0, f64::max);
                // The brightest point of the texel decides (a sun inside a texel clips even when
                // the texel's mean would fit).
                let mut peak = 0.0f64;
                let mut recordable = DVec3::ZERO;
                for k in 0..64 {
                    let s = (i as f64 + ((k % 8) as f64 + 0.5) / 8.0) / n as f64;
                    let t = (j as f64 + ((k / 8) as f64 + 0.5) / 8.0) / n as f64;
                    let c =
                        reference::sample_equirect_bilinear(&map, reference::cube_dir(face, s, t));
                    peak = peak.max(c.max_element());
                    recordable += c.min(DVec3::splat(headroom)) / 64.0;
                }
                if peak > 0.9 * headroom {
                    clipped += 1;
                    // Saturated samples are "at least this bright": a clipped texel keeps at least
                    // what the best-exposed frame could record of it.
                    if lum(got) < 0.7 * lum(recordable) {
                        lower_bound_broken += 1;
                    }
                    continue;
                }
                let e = lum(got) - lum(truth);
                sum2 += e * e;
                ref2 += lum(truth) * lum(truth);
                rel.push((e / lum(truth).max(1e-3)).abs());
            }
        }
    }
    rel.sort_by(f64::total_cmp);
    let rms = (sum2 / ref2).sqrt();
    let median = rel[rel.len() / 2];
    println!(
        "{} frames {width}x{height} NV21 (read noise 0.5 code) into 32² faces: coverage {:.4} of the sphere \
         ({:.4} of texels); on the {} texels within the sensor's range: luminance relative RMS \
         {rms:.4}, median |rel| {median:.4}, p90 {:.4}; {clipped} texels beyond it (clipped in \
         every frame); projected texels per frame {:.0} of {}; faces per frame {:?}",
        path.len(),
        coverage.0,
        coverage.1,
        rel.len(),
        rel[rel.len() * 9 / 10],
        worked as f64 / path.len() as f64,
        6 * n * n,
        per_frame_faces
    );
    assert!(coverage.1 > 0.999, "coverage {coverage:?}");
    assert!(rms < 0.05 && median < 0.02, "rms {rms} median {median}");
    // Measured: 23 of 1148 (texels the best-exposed frames saw only partly, at their edges).
    println!(
        "{lower_bound_broken} clipped texels below 0.7 of what the best-exposed frame could record"
    );
    assert!(
        lower_bound_broken * 20 < clipped,
        "{lower_bound_broken} of {clipped}"
    );
    assert!(
        per_frame_faces.iter().all(|&f| f <= 5),
        "no frame reaches all six faces"
    );
}

#[test]
fn bad_frames_leave_the_cube_bit_identical() {
    let eq = reference_sky();
    let phone = PhoneSettings {
        width: 64,
        height: 48,
        ..Default::default()
    };
    let good = virtual_phone::capture_frame(
        &eq,
        capture::world_from_panotools(10.0, 5.0, 0.0),
        &phone,
        0,
    );
    with_gpu(|ctx| {
        let env = Environment::new(ctx, 16)?;
        let mut cap = Capture::new(ctx, &env, CaptureSettings::default())?;
        let result = (|| {
            cap.submit_frame(ctx, "good", &good.desc, &good.planes(), &good.camera)?;
            ctx.run_commands(|cmd| {
                let changed = capture::record_capture(ctx, cmd, &mut cap, &env);
                environment::record_mip_update(ctx, cmd, &env, changed);
                Ok(())
            })?;
            let before = environment::read_cube_level(ctx, &env.cube, 0)?;
            // A frame full of NaN.
            let nan: Vec<u8> = (0..64 * 48 * 4)
                .flat_map(|_| f32::NAN.to_le_bytes())
                .collect();
            let e = cap
                .submit_frame(
                    ctx,
                    "nan frame",
                    &FrameDesc::rgba_f32(64, 48),
                    &[&nan],
                    &good.camera,
                )
                .unwrap_err();
            assert!(
                e.to_string().contains("nan frame") && e.to_string().contains("NaN"),
                "{e}"
            );
            // A frame of the wrong size for its camera.
            let small = FrameDesc::rgba8(32, 24);
            let e = cap
                .submit_frame(
                    ctx,
                    "small frame",
                    &small,
                    &[&vec![0u8; 32 * 24 * 4]],
                    &good.camera,
                )
                .unwrap_err();
            assert!(e.to_string().contains("32x24"), "{e}");
            // A short plane.
            let planes = good.planes();
            let short = &planes[2][..planes[2].len() - 1];
            let e = cap
                .submit_frame(
                    ctx,
                    "short frame",
                    &good.desc,
                    &[planes[0], planes[1], short],
                    &good.camera,
                )
                .unwrap_err();
            assert!(e.to_string().contains("plane V"), "{e}");
            // Nothing pending: recording captures nothing.
            let changed = std::cell::Cell::new(Faces::ALL);
            ctx.run_commands(|cmd| {
                changed.set(capture::record_capture(ctx, cmd, &mut cap, &env));
                Ok(())
            })?;
            assert!(changed.get().is_empty());
            let after = environment::read_cube_level(ctx, &env.cube, 0)?;
            let same = before
                .iter()
                .zip(&after)
                .all(|(a, b)| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()));
            assert!(same, "the cube changed");
            Ok(())
        })();
        renderer::gpu::destroy(ctx, cap);
        renderer::gpu::destroy(ctx, env);
        result
    });
}

fn reference_sky() -> renderer::envmap::Equirect {
    renderer::envmap::Equirect::from_fn(128, 64, "sky", |d| {
        let t = d.y.max(0.0) as f32;
        [0.2 + 2.0 * t, 0.25 + 1.6 * t, 0.3 + t]
    })
}

/// The AR background is the decoded camera frame: as it is through the desktop's identity map
/// (same size as the target), and turned a quarter clockwise and cropped to its middle through a
/// phone-like `camera_uv` on a portrait target twice its size, pixel for pixel where the float64
/// twin `forward::background_texel` says (its texel coordinates stay 1/8 texel or more from the
/// texel edges, so f32 rounding cannot pick a neighbour).
#[test]
fn ar_background_is_the_camera_frame() {
    use glam::DAffine2;
    use renderer::convolve::Ibl;
    use renderer::forward::{self, Camera, OutputFormat};
    use renderer::render::{FrameSettings, Lighting};
    // Target uv (u, v) -> frame uv (0.25 + v / 2, 0.75 - u / 2).
    let turned = DAffine2::from_cols_array(&[0.0, -0.5, 0.5, 0.0, 0.25, 0.75]);
    let cases = [(48, 36, DAffine2::IDENTITY), (72, 96, turned)];
    let eq = reference_sky();
    let phone = PhoneSettings {
        width: 48,
        height: 36,
        format: PhoneFormat::I420 { padding: 5 },
        ..Default::default()
    };
    let q = capture::world_from_panotools(30.0, 10.0, 0.0);
    let f = virtual_phone::capture_frame(&eq, q, &phone, 0);
    // A speck far behind the camera: every pixel is background.
    let speck = renderer::model::uv_sphere(
        glam::Vec3::new(0.0, -50.0, 0.0),
        1e-3,
        4,
        8,
        arlight_tests::material([1.0; 3], 0.0, 1.0),
    );
    let (decoded, rendered) = with_gpu(|ctx| {
        let env = Environment::new(ctx, 16)?;
        let ibl = Ibl::new(
            ctx,
            &env,
            IblDesc {
                specular_size: 16,
                ..Default::default()
            },
        )?;
        let lighting = Lighting { env, ibl };
        let mut cap = Capture::new(ctx, &lighting.env, CaptureSettings::default())?;
        let result = (|| {
            cap.submit_frame(ctx, "frame", &f.desc, &f.planes(), &f.camera)?;
            let mut ts = renderer::gpu::Timestamps::new(ctx, 4)?;
            let run = ctx.run_commands(|cmd| {
                ts.reset(ctx, cmd);
                let changed = capture::record_capture(ctx, cmd, &mut cap, &lighting.env);
                // The first frame changes every face (none is complete): full convolutions.
                assert_eq!(changed, Faces::ALL);
                renderer::render::record_lighting_update(ctx, cmd, &lighting, changed, &mut ts);
                Ok(())
            });
            renderer::gpu::destroy(ctx, ts);
            run?;
            let fwd = q * DVec3::Z;
            let camera = Camera {
                eye: glam::Vec3::ZERO,
                target: fwd.as_vec3(),
                vfov_deg: (2.0 * (18.0 / f.camera.intrinsics.fy).atan()).to_degrees() as f32,
                near: 0.05,
                far: 10.0,
            };
            let mut renders = Vec::new();
            for (width, height, camera_uv) in cases {
                let settings = FrameSettings {
                    width,
                    height,
                    format: OutputFormat::LinearHdr,
                    camera: Some(camera),
                    camera_frame: Some(cap.decoded().view),
                    camera_uv,
                    ..Default::default()
                };
                let (frame, _) = renderer::render::render_frame(ctx, &lighting, &speck, &settings)?;
                renders.push(frame.linear);
            }
            Ok((cap.read_decoded(ctx)?, renders))
        })();
        renderer::gpu::destroy(ctx, cap);
        renderer::gpu::destroy(ctx, lighting);
        result
    });
    let mut worst = 0.0f64;
    for ((width, height, camera_uv), render) in cases.iter().zip(&rendered) {
        for y in 0..*height {
            for x in 0..*width {
                let uv = glam::DVec2::new(
                    (x as f64 + 0.5) / *width as f64,
                    (y as f64 + 0.5) / *height as f64,
                );
                let (u, v) = forward::background_texel(camera_uv, uv, 48, 36);
                let d = decoded[(v * 48 + u) as usize];
                let r = render[(y * width + x) as usize];
                for c in 0..3 {
                    let e = (f64::from(d[c]) - f64::from(r[c])).abs() / f64::from(d[c]).max(1e-3);
                    worst = worst.max(e);
                }
            }
        }
    }
    println!("AR background against the decoded frame: worst relative difference {worst:.2e}");
    // The render target is RGBA16F, which lavapipe writes truncated: one fp16 ulp, 2^-10. Any
    // pixel fetched from the wrong place would be off by far more (the frame has gradients).
    assert!(worst < 1e-3, "{worst}");
}
