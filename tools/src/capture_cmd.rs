//! `arlight capture`: real camera frames (a folder of photos and their poses from a Hugin/PanoTools
//! project or CSV) through the GPU capture stage into an HDR cube map, written as an EXR cross
//! and a PNG cross; with `--reference`, compared with a stitched panorama on the covered texels
//! after one global per-channel exposure/white-balance fit.

use anyhow::{bail, Context as _, Result};
use glam::DVec3;
use renderer::capture::{self, Capture, CaptureSettings, FrameDesc, Response};
use renderer::context::Context;
use renderer::environment::{self, Environment};
use renderer::gpu::Timestamps;
use renderer::reference;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct CaptureArgs {
    /// Folder holding the frames named in the poses file.
    #[arg(long)]
    frames: PathBuf,
    /// Camera poses: a PanoTools/Hugin .pto project, or a CSV like durlach's poses_from_hugin.csv.
    #[arg(long)]
    poses: PathBuf,
    /// Which solution's rows of a CSV to use (its pto_solution column).
    #[arg(long, default_value = "B")]
    solution: String,
    /// The cube map, as an EXR horizontal cross (a PNG cross is written beside it).
    #[arg(long)]
    out: PathBuf,
    /// Face size of the cube (a power of two).
    #[arg(long, default_value_t = 128)]
    size: u32,
    /// A stitched equirect panorama (.hdr, .exr, or an 8-bit .jpg/.png) to compare with.
    #[arg(long)]
    reference: Option<PathBuf>,
    /// The PanoTools project the 8-bit reference was stitched from: it is decoded through the
    /// response of the project's image 0, which is what nona encodes an LDR panorama with, instead
    /// of sRGB.
    #[arg(long)]
    reference_pto: Option<PathBuf>,
    /// Also write the results as JSON here: {coverage, lum_rel_rms, mean_abs_srgb, yaw_deg,
    /// frames, faces} (coverage a fraction of the sphere; lum_rel_rms, mean_abs_srgb and yaw_deg
    /// null without --reference), with --reference also the rest of the fitted frame: pitch_deg,
    /// roll_deg, lon_scale, lat_scale, lat_offset, shear.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Result of a reconstruction compared with a reference panorama.
pub struct Comparison {
    /// The reference's frame relative to the capture's (fitted).
    pub orientation: Orientation,
    pub pixels: usize,
    pub scale: [f64; 3],
    pub luminance_rel_rms: f64,
    pub mean_code_error: f64,
}

/// A stitch's frame in the capture's: turned by `yaw_deg` about +Y after `pitch_deg` about +X
/// after `roll_deg` about +Z (a stitch chooses its yaw origin and its horizon freely), its canvas
/// `lon_scale` × 360° wide and `lat_scale` × 180° high about its centre, moved `lat_offset` of its
/// height down and sheared by `shear` of its width per height (1, 1, 0, 0: an exact equirect; a
/// stitch cropped, resized or straightened after it was rendered is not).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orientation {
    pub yaw_deg: f64,
    pub pitch_deg: f64,
    pub roll_deg: f64,
    pub lon_scale: f64,
    pub lat_scale: f64,
    pub lat_offset: f64,
    pub shear: f64,
}

impl Default for Orientation {
    fn default() -> Self {
        Orientation {
            yaw_deg: 0.0,
            pitch_deg: 0.0,
            roll_deg: 0.0,
            lon_scale: 1.0,
            lat_scale: 1.0,
            lat_offset: 0.0,
            shear: 0.0,
        }
    }
}

impl std::fmt::Display for Comparison {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        let o = &self.orientation;
        write!(
            f,
            "frame fitted at yaw {:.1}°, pitch {:.1}°, roll {:.1}°, canvas {:.3} x 360° by {:.3} x \
             180° moved {:.4} down and sheared {:.4}, {} pixels compared (seen and covered), \
             per-channel fit {:.4?}, luminance relative RMS {:.3}, mean |Δ| {:.1} of 255 sRGB codes",
            o.yaw_deg,
            o.pitch_deg,
            o.roll_deg,
            o.lon_scale,
            o.lat_scale,
            o.lat_offset,
            o.shear,
            self.pixels,
            self.scale,
            self.luminance_rel_rms,
            self.mean_code_error
        )
    }
}

impl Orientation {
    fn rotation(&self) -> glam::DQuat {
        glam::DQuat::from_rotation_y(self.yaw_deg.to_radians())
            * glam::DQuat::from_rotation_x(self.pitch_deg.to_radians())
            * glam::DQuat::from_rotation_z(self.roll_deg.to_radians())
    }

    /// The capture's direction of the reference's equirect position (u, v) (0..1 each).
    fn direction(&self, q: glam::DQuat, u: f64, v: f64) -> DVec3 {
        let u = 0.5 + (u - 0.5) * self.lon_scale + self.shear * (v - 0.5);
        let v = (0.5 + (v - 0.5) * self.lat_scale + self.lat_offset).clamp(0.0, 1.0);
        q * reference::equirect_dir(u.rem_euclid(1.0), v)
    }
}

/// Loads an equirect as linear RGB: HDR formats as they are, 8-bit images through the inverse of
/// `response` (sRGB for an ordinary image).
pub fn load_linear_equirect(path: &Path, response: Response) -> Result<renderer::envmap::Equirect> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    if ext == "hdr" || ext == "exr" {
        return renderer::envmap::load_equirect(path);
    }
    let img = image::open(path)
        .with_context(|| format!("{}: cannot read the image", path.display()))?
        .to_rgb8();
    let (w, h) = img.dimensions();
    if w != 2 * h {
        bail!("{}: {w}x{h} is not a 2:1 equirect panorama", path.display());
    }
    Ok(renderer::envmap::Equirect {
        width: w as usize,
        height: h as usize,
        texels: img
            .pixels()
            .map(|p| p.0.map(|c| response.to_linear(f64::from(c) / 255.0) as f32))
            .collect(),
        name: path.display().to_string(),
    })
}

/// Index of the nearest texel of an n×n-face cube (face-major, rows top to bottom) in direction `d`.
fn cube_texel(n: usize, d: DVec3) -> usize {
    let (face, s, t) = reference::dir_to_cube(d);
    let i = ((s * n as f64) as usize).min(n - 1);
    let j = ((t * n as f64) as usize).min(n - 1);
    (face * n + j) * n + i
}

/// The radiance of the cube's texel `k`.
fn texel_rgb(texels: &[[f32; 4]], k: usize) -> DVec3 {
    DVec3::new(
        texels[k][0].into(),
        texels[k][1].into(),
        texels[k][2].into(),
    )
}

/// The cube's radiance in direction `d` from its nearest texel, where seen.
fn cube_nearest(texels: &[[f32; 4]], seen: &[bool], n: usize, d: DVec3) -> Option<DVec3> {
    let k = cube_texel(n, d);
    seen[k].then(|| texel_rgb(texels, k))
}

/// The cube's radiance in direction `d`, bilinear between the four nearest texels of its face
/// (clamped at the face's edges), where all four were seen; else the nearest texel's, where seen.
fn cube_bilinear(texels: &[[f32; 4]], seen: &[bool], n: usize, d: DVec3) -> Option<DVec3> {
    let (face, s, t) = reference::dir_to_cube(d);
    let (x, y) = (s * n as f64 - 0.5, t * n as f64 - 0.5);
    let (x0, y0) = (x.floor().max(0.0), y.floor().max(0.0));
    let (fx, fy) = ((x - x0).clamp(0.0, 1.0), (y - y0).clamp(0.0, 1.0));
    let at = |i: f64, j: f64| {
        let (i, j) = ((i as usize).min(n - 1), (j as usize).min(n - 1));
        (face * n + j) * n + i
    };
    let corners = [
        (at(x0, y0), (1.0 - fx) * (1.0 - fy)),
        (at(x0 + 1.0, y0), fx * (1.0 - fy)),
        (at(x0, y0 + 1.0), (1.0 - fx) * fy),
        (at(x0 + 1.0, y0 + 1.0), fx * fy),
    ];
    if corners.iter().all(|(k, _)| seen[*k]) {
        return Some(
            corners
                .iter()
                .map(|(k, w)| texel_rgb(texels, *k) * *w)
                .sum(),
        );
    }
    cube_nearest(texels, seen, n, d)
}

/// Compares the cube with `reference` after fitting what a stitch chooses freely: its frame
/// (the yaw origin searched in 1° steps, upright and rolled 180°, then 0.1°; then its horizon's
/// pitch and roll in 0.5° steps within ±3°, then 0.1°; then its canvas's extent in longitude and
/// latitude within ±3% in steps of 0.5%, then 0.1%; then its offset and shear within ±1.2%, then
/// 0.05%, the extent and horizon refined after them, twice; and the yaw again) and one per-channel
/// scale (exposure and white balance, least squares): a coordinate search, each step the best of
/// its grid. See [`compare_at`].
pub fn compare(
    texels: &[[f32; 4]],
    seen: &[bool],
    n: usize,
    reference: &renderer::envmap::Equirect,
) -> Comparison {
    // At the cube's resolution (4n across the equator): finer detail in the reference is not an
    // error of the capture. Solid-angle-weighted box filter, as everywhere else.
    let factor = (1..=reference.width / (4 * n).max(1))
        .rev()
        .find(|&f| {
            (reference.width / f) * f == reference.width
                && (reference.height / f) * f == reference.height
        })
        .unwrap_or(1);
    let small = renderer::shadow_reference::downsample_equirect(reference, factor);
    let reference = &small;
    let rms = |o: Orientation, width: usize| {
        compare_at(texels, seen, n, reference, o, width, false).luminance_rel_rms
    };
    // The best of `candidates` (the first wins ties).
    let best_of = |candidates: Vec<Orientation>, width: usize| {
        candidates
            .into_iter()
            .map(|o| (o, rms(o, width)))
            .fold((Orientation::default(), f64::INFINITY), |a, b| {
                if b.1 < a.1 {
                    b
                } else {
                    a
                }
            })
            .0
    };
    // `o` with two of its parameters (`pick`) moved by up to `k` steps each.
    let grid = |o: Orientation, step: f64, k: [i32; 2], pick: Pick| {
        let mut out = Vec::new();
        for i in -k[0]..=k[0] {
            for j in -k[1]..=k[1] {
                let mut c = o;
                let [a, b] = pick(&mut c);
                *a += step * i as f64;
                *b += step * j as f64;
                out.push(c);
            }
        }
        out
    };
    type Pick = fn(&mut Orientation) -> [&mut f64; 2];
    let yaw: Pick = |o| [&mut o.yaw_deg, &mut o.pitch_deg];
    let tilt: Pick = |o| [&mut o.pitch_deg, &mut o.roll_deg];
    let extent: Pick = |o| [&mut o.lon_scale, &mut o.lat_scale];
    let offset: Pick = |o| [&mut o.lat_offset, &mut o.shear];
    let yaws = |o, step, k| grid(o, step, [k, 0], yaw);
    let tilts = |o, step, k| grid(o, step, [k, k], tilt);
    let extents = |o, step, k| grid(o, step, [k, k], extent);
    // Upright or upside down (a PanoTools project can be solved rolled 180°, as durlach's A is).
    let rolls = [0.0, 180.0].map(|roll_deg| Orientation {
        roll_deg,
        ..Orientation::default()
    });
    let mut o = best_of(rolls.iter().flat_map(|&r| yaws(r, 1.0, 180)).collect(), 256);
    o = best_of(yaws(o, 0.1, 10), 512);
    o = best_of(tilts(o, 0.5, 6), 256);
    o = best_of(tilts(o, 0.1, 5), 512);
    o = best_of(extents(o, 0.005, 6), 256);
    o = best_of(extents(o, 0.001, 5), 512);
    // The offset and shear, then the extent and horizon again: twice.
    for _ in 0..2 {
        o = best_of(grid(o, 0.002, [6, 6], offset), 256);
        o = best_of(grid(o, 0.0005, [4, 4], offset), 512);
        o = best_of(extents(o, 0.001, 4), 512);
        o = best_of(tilts(o, 0.1, 3), 512);
    }
    o = best_of(yaws(o, 0.1, 5), 512);
    compare_at(texels, seen, n, reference, o, reference.width, true)
}

/// The comparison at one orientation, at the reference's pixels (at most `width` across) that the
/// capture saw and the reference covers (not black), after the least-squares per-channel scale;
/// the cube read at each pixel's direction from its nearest texel (the search) or `bilinear`
/// (the result: the nearest texel alone put 0.047 of luminance RMS between the durlach stitch and
/// itself resampled into 128² faces, bilinear 0.034).
pub fn compare_at(
    texels: &[[f32; 4]],
    seen: &[bool],
    n: usize,
    reference: &renderer::envmap::Equirect,
    orientation: Orientation,
    width: usize,
    bilinear: bool,
) -> Comparison {
    let step = (reference.width / width).max(1);
    let q = orientation.rotation();
    let mut pairs = Vec::new();
    for row in (0..reference.height).step_by(step) {
        for col in (0..reference.width).step_by(step) {
            let r = reference.texels[row * reference.width + col];
            if r.iter().all(|v| *v <= 0.0) {
                continue;
            }
            let (u, v) = (
                (col as f64 + 0.5) / reference.width as f64,
                (row as f64 + 0.5) / reference.height as f64,
            );
            let d = orientation.direction(q, u, v);
            let o = if bilinear {
                cube_bilinear(texels, seen, n, d)
            } else {
                cube_nearest(texels, seen, n, d)
            };
            let Some(o) = o else {
                continue;
            };
            pairs.push((o, DVec3::new(r[0] as f64, r[1] as f64, r[2] as f64)));
        }
    }
    let mut scale = [1.0; 3];
    for (c, s) in scale.iter_mut().enumerate() {
        let (num, den) = pairs.iter().fold((0.0, 0.0), |(a, b), (o, r)| {
            (a + o[c] * r[c], b + o[c] * o[c])
        });
        if den > 0.0 {
            *s = num / den;
        }
    }
    let lum = |v: DVec3| 0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z;
    let (mut e2, mut r2, mut codes) = (0.0, 0.0, 0.0);
    for (o, r) in &pairs {
        let fitted = *o * DVec3::from(scale);
        let e = lum(fitted) - lum(*r);
        e2 += e * e;
        r2 += lum(*r) * lum(*r);
        for c in 0..3 {
            let enc = |v: f64| reference::srgb_encode(v.clamp(0.0, 1.0)) * 255.0;
            codes += (enc(fitted[c]) - enc(r[c])).abs() / 3.0;
        }
    }
    Comparison {
        orientation,
        pixels: pairs.len(),
        scale,
        // Too few pixels in common is no match (else a frame that overlaps nothing would win).
        luminance_rel_rms: if pairs.len() < 100 {
            f64::INFINITY
        } else {
            (e2 / r2.max(1e-30)).sqrt()
        },
        mean_code_error: codes / pairs.len().max(1) as f64,
    }
}

/// Writes the cube as a horizontal cross (+Y above +Z; −X, +Z, +X, −Z across; −Y below), 4n×3n:
/// an RGB32F EXR at `path` and, beside it, a PNG tone-mapped by PBR Neutral after scaling the
/// median luminance of the seen texels to 0.18. Unused cross cells are black.
pub fn write_cross(path: &Path, texels: &[[f32; 4]], n: usize) -> Result<PathBuf> {
    let (w, h) = (4 * n, 3 * n);
    let mut rgb = vec![0f32; w * h * 3];
    let cells = [(2, 1), (0, 1), (1, 0), (1, 2), (1, 1), (3, 1)]; // faces 0..5 → (column, row)
    for (face, (cx, cy)) in cells.iter().enumerate() {
        for j in 0..n {
            for i in 0..n {
                let t = texels[(face * n + j) * n + i];
                let o = ((cy * n + j) * w + cx * n + i) * 3;
                rgb[o..o + 3].copy_from_slice(&t[..3]);
            }
        }
    }
    let exr =
        image::Rgb32FImage::from_raw(w as u32, h as u32, rgb.clone()).expect("cross buffer size");
    image::DynamicImage::ImageRgb32F(exr)
        .save(path)
        .with_context(|| format!("writing {}", path.display()))?;
    let lums: Vec<f64> = texels
        .iter()
        .map(|t| 0.2126 * t[0] as f64 + 0.7152 * t[1] as f64 + 0.0722 * t[2] as f64)
        .filter(|l| *l > 0.0)
        .collect();
    // Exposed so the median lit texel is mid-grey (none lit: as it is).
    let middle = crate::stats::median(lums);
    let k = if middle.is_nan() { 1.0 } else { 0.18 / middle };
    let png: Vec<u8> = rgb
        .chunks_exact(3)
        .flat_map(|c| {
            let m = reference::pbr_neutral(DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * k);
            [m.x, m.y, m.z]
                .map(|v| (reference::srgb_encode(v.clamp(0.0, 1.0)) * 255.0).round() as u8)
        })
        .collect();
    let png_path = path.with_extension("png");
    image::save_buffer(&png_path, &png, w as u32, h as u32, image::ColorType::Rgb8)
        .with_context(|| format!("writing {}", png_path.display()))?;
    Ok(png_path)
}

#[derive(clap::Args)]
pub struct StitchCompareArgs {
    /// A panorama in the capture's frame (an equirect .exr, .hdr, .jpg or .png; black where it
    /// covers nothing), such as Hugin's `nona` rendering of the project the capture read: compared
    /// with the reference exactly as `arlight capture` compares its cube.
    #[arg(long)]
    candidate: PathBuf,
    /// The PanoTools project an 8-bit candidate was rendered from (decoded through its image 0's
    /// response, as nona encodes LDR output); sRGB without.
    #[arg(long)]
    candidate_pto: Option<PathBuf>,
    /// The stitched equirect panorama to compare with.
    #[arg(long)]
    reference: PathBuf,
    /// The project the 8-bit reference was stitched from (see `arlight capture --reference-pto`).
    #[arg(long)]
    reference_pto: Option<PathBuf>,
    /// Face size of the cube the candidate is resampled into (a power of two).
    #[arg(long, default_value_t = 128)]
    size: u32,
}

/// The LDR output response of a PanoTools project (its image 0's, what nona encodes with), or
/// sRGB without one.
fn output_response(pto: Option<&Path>, role: &str) -> Result<Response> {
    let Some(pto) = pto else {
        return Ok(Response::Srgb);
    };
    let is_pto = pto
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if is_pto.as_deref() != Some("pto") {
        bail!(
            "{}: the {role}'s project must be a PanoTools .pto (its response decodes the {role})",
            pto.display()
        );
    }
    let project = renderer::hugin::load_poses(pto, "")?;
    // Without Ra..Re the camera model takes sRGB, but nona encodes with the EMoR mean curve.
    let response = match project[0].camera.response {
        Response::Srgb => Response::Emor([0.0; 5]),
        r => r,
    };
    println!(
        "an 8-bit {role} is decoded through {}'s output response ({}'s): {response:?}",
        pto.display(),
        project[0].file,
    );
    Ok(response)
}

/// `arlight stitch-compare`: a panorama resampled into a cube (each texel the mean of 4×4
/// bilinear samples, seen where none is black) and compared as a capture is.
pub fn run_stitch_compare(args: StitchCompareArgs) -> Result<()> {
    if !args.size.is_power_of_two() || !(16..=1024).contains(&args.size) {
        bail!("--size {} must be a power of two in 16..=1024", args.size);
    }
    let candidate = load_linear_equirect(
        &args.candidate,
        output_response(args.candidate_pto.as_deref(), "candidate")?,
    )?;
    let reference = load_linear_equirect(
        &args.reference,
        output_response(args.reference_pto.as_deref(), "reference")?,
    )?;
    let n = args.size as usize;
    let (mut texels, mut seen) = (Vec::new(), Vec::new());
    for face in 0..6 {
        for j in 0..n {
            for i in 0..n {
                let samples: Vec<DVec3> = (0..16)
                    .map(|k| {
                        let s = (i as f64 + ((k % 4) as f64 + 0.5) / 4.0) / n as f64;
                        let t = (j as f64 + ((k / 4) as f64 + 0.5) / 4.0) / n as f64;
                        reference::sample_equirect_bilinear(
                            &candidate,
                            reference::cube_dir(face, s, t),
                        )
                    })
                    .collect();
                let mean = samples.iter().sum::<DVec3>() / 16.0;
                texels.push([mean.x as f32, mean.y as f32, mean.z as f32, 1.0]);
                seen.push(samples.iter().all(|c| c.max_element() > 0.0));
            }
        }
    }
    let c = compare(&texels, &seen, n, &reference);
    println!(
        "{} against {}: {c}",
        args.candidate.display(),
        reference.name
    );
    Ok(())
}

pub fn run(args: CaptureArgs) -> Result<()> {
    if !args.size.is_power_of_two() || !(16..=1024).contains(&args.size) {
        bail!("--size {} must be a power of two in 16..=1024", args.size);
    }
    let poses = renderer::hugin::load_poses(&args.poses, &args.solution)?;
    let response = output_response(args.reference_pto.as_deref(), "reference")?;
    let reference = args
        .reference
        .as_deref()
        .map(|p| load_linear_equirect(p, response))
        .transpose()?;
    let ctx = Context::new(&crate::context_desc())?;
    println!("device: {}", ctx.device_description());
    let env = Environment::new(&ctx, args.size)?;
    let result = (|| {
        let mut cap = Capture::new(&ctx, &env, CaptureSettings::default())?;
        let r = capture_all(&ctx, &env, &mut cap, &poses, &args, reference.as_ref());
        renderer::gpu::destroy(&ctx, cap);
        r
    })();
    renderer::gpu::destroy(&ctx, env);
    result
}

fn capture_all(
    ctx: &Context,
    env: &Environment,
    cap: &mut Capture,
    poses: &[renderer::hugin::PoseEntry],
    args: &CaptureArgs,
    reference: Option<&renderer::envmap::Equirect>,
) -> Result<()> {
    // The poses' exposure is the one used; where the photos' EXIF says otherwise, once.
    let exif: Vec<(String, f64, f64)> = poses
        .iter()
        .filter_map(|entry| {
            let e = crate::exif_exposure::read(&args.frames.join(&entry.file))?;
            Some((entry.file.clone(), e.ev100(), entry.camera.exposure.ev100()))
        })
        .collect();
    let source = args.poses.file_name().unwrap_or_default().to_string_lossy();
    if let Some(line) = crate::exif_exposure::disagreement(&exif, poses.len(), &source) {
        println!("{line}");
    }
    let mut times = Vec::new();
    for entry in poses {
        let path = args.frames.join(&entry.file);
        let img = image::open(&path)
            .with_context(|| format!("{}: cannot read the frame", path.display()))?
            .to_rgba8();
        let (w, h) = img.dimensions();
        let camera = renderer::hugin::scaled_camera(entry, w, h)?;
        let desc = FrameDesc::rgba8(w, h);
        let bytes = img.into_raw();
        let report =
            cap.submit_frame(ctx, &path.display().to_string(), &desc, &[&bytes], &camera)?;
        // Freed when the iteration ends (run_commands waited).
        let mut ts = renderer::gpu::guard(ctx, Timestamps::new(ctx, 2)?);
        let run = ctx.run_commands(|cmd| {
            ts.reset(ctx, cmd);
            let mut changed = environment::Faces::NONE;
            ts.pass(ctx, cmd, "capture", || {
                changed = capture::record_capture(ctx, cmd, cap, env)
            });
            ts.pass(ctx, cmd, "cube MIP update", || {
                environment::record_mip_update(ctx, cmd, env, changed)
            });
            Ok(())
        });
        let t = run.and_then(|_| ts.read(ctx))?;
        times.push(t.first().map(|x| x.1).unwrap_or(0.0));
        println!(
            "  {} ({w}x{h}): {} face(s), {} rectangle(s), {} texels projected, capture {:.2} ms",
            entry.file,
            report.faces().count(),
            report.rects.len(),
            report.texels,
            times[times.len() - 1]
        );
    }
    cap.read_counters()?;
    // The frames' fills leave an unseen texel's estimate a few frames old: all current now.
    ctx.run_commands(|cmd| {
        let faces = capture::record_full_fill(ctx, cmd, cap, env);
        environment::record_mip_update(ctx, cmd, env, faces);
        Ok(())
    })?;
    let (sr, texel_fraction) = cap.coverage_fraction();
    let texels = environment::read_cube_level(ctx, &env.cube, 0)?;
    let seen = cap.read_seen(ctx)?;
    let png = write_cross(&args.out, &texels, args.size as usize)?;
    println!(
        "{} frames into {}² faces: coverage {:.1}% of the sphere ({:.1}% of texels); capture GPU \
         time per frame median {:.2} ms",
        poses.len(),
        args.size,
        100.0 * sr,
        100.0 * texel_fraction,
        crate::stats::median(times.clone())
    );
    println!("wrote {} and {}", args.out.display(), png.display());
    let mut summary = serde_json::json!({
        "coverage": sr,
        "lum_rel_rms": null,
        "mean_abs_srgb": null,
        "yaw_deg": null,
        "frames": poses.len(),
        "faces": args.size,
    });
    if let Some(r) = reference {
        let c = compare(&texels, &seen, args.size as usize, r);
        summary["lum_rel_rms"] = c.luminance_rel_rms.into();
        summary["mean_abs_srgb"] = c.mean_code_error.into();
        summary["yaw_deg"] = c.orientation.yaw_deg.into();
        summary["pitch_deg"] = c.orientation.pitch_deg.into();
        summary["roll_deg"] = c.orientation.roll_deg.into();
        summary["lon_scale"] = c.orientation.lon_scale.into();
        summary["lat_scale"] = c.orientation.lat_scale.into();
        summary["lat_offset"] = c.orientation.lat_offset.into();
        summary["shear"] = c.orientation.shear.into();
        let side = args.out.with_extension("vs_reference.png");
        write_side_by_side(&side, &texels, &seen, args.size as usize, r, &c)?;
        println!(
            "wrote {} (top: the capture, fitted; bottom: the reference)",
            side.display()
        );
        println!("against {}: {c}", r.name);
    }
    if let Some(path) = &args.json {
        crate::json::write(path, &summary)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// The capture resampled to a 1024×512 equirect (unseen texels grey) above the reference at the
/// same size, both sRGB-encoded after the fit.
fn write_side_by_side(
    path: &Path,
    texels: &[[f32; 4]],
    seen: &[bool],
    n: usize,
    reference: &renderer::envmap::Equirect,
    fit: &Comparison,
) -> Result<()> {
    let scale = fit.scale;
    let (w, h) = (1024usize, 512usize);
    let mut out = vec![0u8; w * 2 * h * 3];
    let enc = |v: f64| (reference::srgb_encode(v.clamp(0.0, 1.0)) * 255.0).round() as u8;
    let q = fit.orientation.rotation();
    for row in 0..h {
        for col in 0..w {
            let k = cube_texel(
                n,
                fit.orientation.direction(
                    q,
                    (col as f64 + 0.5) / w as f64,
                    (row as f64 + 0.5) / h as f64,
                ),
            );
            let top = if seen[k] {
                [0, 1, 2].map(|c| enc(texels[k][c] as f64 * scale[c]))
            } else {
                [128; 3]
            };
            let rr = row * reference.height / h;
            let rc = col * reference.width / w;
            let r = reference.texels[rr * reference.width + rc];
            let o = (row * w + col) * 3;
            out[o..o + 3].copy_from_slice(&top);
            let o = ((row + h) * w + col) * 3;
            out[o..o + 3].copy_from_slice(&r.map(|v| enc(v as f64)));
        }
    }
    image::save_buffer(path, &out, w as u32, 2 * h as u32, image::ColorType::Rgb8)
        .with_context(|| format!("writing {}", path.display()))
}
