//! Equirectangular (latitude-longitude) HDR environment maps, loaded on the CPU.
//!
//! # Conventions (the GLSL side uses exactly these)
//! - World: right-handed, +Y up (glTF), metres.
//! - An equirect image is `width`×`height` texels, row-major, row 0 at the top.
//! - For normalised (u, v) in [0,1]²: θ = π·v (polar angle from +Y), φ = 2π·(u − 0.5),
//!   direction d = (sinθ·sinφ, cosθ, −sinθ·cosφ). The image centre (u = v = 0.5) looks along −Z;
//!   u increasing turns right (towards +X) for a viewer looking along −Z.
//!   Inverse: u = atan2(d.x, −d.z)/(2π) + 0.5, v = acos(clamp(d.y, −1, 1))/π.
//! - Texel (row i, col j) has its centre at u = (j + 0.5)/W, v = (i + 0.5)/H and the exact solid
//!   angle (2π/W)·(cos(iπ/H) − cos((i + 1)π/H)).
//!
//! The direction maths lives in [`crate::directions`] (`equirect_dir`, `equirect_uv`, ...), so the
//! loader and the float64 references cannot disagree.
//!
//! # What the loader accepts
//! Radiance RGBE (`.hdr`, `rgbe.rs`) and OpenEXR (`.exr`, the `exr` crate), with width = 2·height,
//! decoded at their own size or reduced while they are decoded (`decode.rs`).
//! Alpha is dropped. Negative values are clamped to 0: RGBE cannot hold them, but EXRs sometimes do
//! (ringing from lossy compression or resampling), and a negative radiance has no physical meaning.
//! NaN or ±Inf texels are an error: one of them poisons every integral over the map.

use std::path::Path;

use anyhow::Result;
use glam::DVec3;

use crate::directions;

mod decode;
mod rgbe;

pub use decode::{EquirectFile, MapFormat};
pub use rgbe::{linear_to_rgbe_exact, rgbe_to_linear};

/// A linear-radiance equirectangular environment map (see the module docs for the layout).
#[derive(Clone, Debug)]
pub struct Equirect {
    pub width: usize,
    pub height: usize,
    /// Row-major linear RGB, row 0 at the top; `texels[row * width + col]`.
    pub texels: Vec<[f32; 3]>,
    /// Where the map came from (a file path or a synthetic name), for messages.
    pub name: String,
}

/// The nine real maps of `../shared/data/env` that the evaluations and the accuracy tests run
/// over (file names in that folder).
pub const REAL_MAPS: [&str; 9] = [
    "city.hdr",
    "courtyard.hdr",
    "forest.hdr",
    "grace_latlong.exr",
    "interior.hdr",
    "night.hdr",
    "studio.hdr",
    "sunrise.hdr",
    "sunset.hdr",
];

/// Loads a `.hdr` (Radiance RGBE) or `.exr` equirect map at its own size. Every error message
/// names the file. [`EquirectFile`] reads the header first and can decode a reduced map.
pub fn load_equirect(path: &Path) -> Result<Equirect> {
    EquirectFile::open(path)?.decode(1)
}

/// Decodes an equirect map from the bytes of a file; `ext` ("hdr" or "exr", any case) picks the
/// decoder and `name` is used in messages and stored in [`Equirect::name`].
pub fn decode_equirect(bytes: &[u8], name: &str, ext: &str) -> Result<Equirect> {
    EquirectFile::from_bytes(bytes, name, ext)?.decode(1)
}

impl Equirect {
    /// A synthetic map: `f` evaluated at each texel-centre direction (see [`Equirect::texel_dir`]).
    pub fn from_fn(width: usize, height: usize, name: &str, f: impl Fn(DVec3) -> [f32; 3]) -> Self {
        let mut texels = Vec::with_capacity(width * height);
        for row in 0..height {
            for col in 0..width {
                let v = (row as f64 + 0.5) / height as f64;
                let u = (col as f64 + 0.5) / width as f64;
                texels.push(f(directions::equirect_dir(u, v)));
            }
        }
        Equirect {
            width,
            height,
            texels,
            name: name.to_string(),
        }
    }

    /// The same radiance in every direction.
    pub fn constant(width: usize, height: usize, rgb: [f32; 3]) -> Self {
        Equirect {
            width,
            height,
            texels: vec![rgb; width * height],
            name: format!("constant {rgb:?}"),
        }
    }

    /// The seed's Fig. 4 test environment: a cube map with one flat colour per face, here as an
    /// equirect. Each texel gets the colour of the face its centre direction's major axis picks
    /// (ties: x, then y, then z, as [`directions::dir_to_cube`]): +X red, −X cyan, +Y green,
    /// −Y magenta, +Z blue, −Z yellow.
    pub fn six_colour(width: usize, height: usize) -> Self {
        const FACE_COLOURS: [[f32; 3]; 6] = [
            [1.0, 0.0, 0.0], // +X red
            [0.0, 1.0, 1.0], // −X cyan
            [0.0, 1.0, 0.0], // +Y green
            [1.0, 0.0, 1.0], // −Y magenta
            [0.0, 0.0, 1.0], // +Z blue
            [1.0, 1.0, 0.0], // −Z yellow
        ];
        Self::from_fn(width, height, "six colour cube", |d| {
            FACE_COLOURS[directions::dir_to_cube(d).0]
        })
    }

    /// The unit direction through the centre of texel (`row`, `col`).
    pub fn texel_dir(&self, row: usize, col: usize) -> DVec3 {
        let u = (col as f64 + 0.5) / self.width as f64;
        let v = (row as f64 + 0.5) / self.height as f64;
        directions::equirect_dir(u, v)
    }

    /// The texel at (`row`, `col`).
    pub fn texel(&self, row: usize, col: usize) -> [f32; 3] {
        self.texels[row * self.width + col]
    }
}

/// A `factor`× smaller copy of `e` (both dimensions): a map reduced on load to what the view needs,
/// or a small map for the float64 sums.
///
/// Each output texel is the solid-angle-weighted mean of its `factor`×`factor` source block,
/// L = Σ L_i Ω_i / Σ Ω_i. The block covers exactly the output texel (the output's rows are unions
/// of source rows), so Σ Ω_i is its exact solid angle and radiance × solid angle is preserved per
/// texel, hence per row band and in total, up to the f32 rounding of the stored radiance. (A
/// plain mean would shift energy towards the poles, where a row's texels are smaller.)
///
/// # Panics
/// If `factor` is 0 or does not divide both dimensions.
pub fn downsample_equirect(e: &Equirect, factor: usize) -> Equirect {
    assert!(
        factor > 0
            && e.width / factor * factor == e.width
            && e.height / factor * factor == e.height,
        "{}: downsample factor {factor} must divide {}x{}",
        e.name,
        e.width,
        e.height
    );
    // The same sums as a map reduced while it is decoded (`EquirectFile::decode`).
    let mut sink = decode::Sink::new(e.width, e.height, factor);
    for (i, t) in e.texels.iter().enumerate() {
        sink.add(i / e.width, i % e.width, *t);
    }
    sink.finish(format!("{} (downsampled {factor}x)", e.name))
}

/// Calls `f(direction, exact solid angle, radiance)` for every texel of `e`, row by row.
pub fn for_each_texel(e: &Equirect, mut f: impl FnMut(DVec3, f64, DVec3)) {
    for row in 0..e.height {
        let omega = crate::directions::equirect_texel_solid_angle(e.width, e.height, row);
        for col in 0..e.width {
            let t = e.texel(row, col);
            f(
                e.texel_dir(row, col),
                omega,
                DVec3::new(t[0] as f64, t[1] as f64, t[2] as f64),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn data_dir() -> PathBuf {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
        assert!(
            dir.join("env").is_dir(),
            "test data missing: expected {}/env (the shared data set)",
            dir.display()
        );
        dir
    }

    /// A path under the system temp directory that no other test (or process) uses.
    fn temp_path(stem: &str, ext: &str) -> PathBuf {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos();
        std::env::temp_dir().join(format!(
            "arlight-{stem}-{}-{nanos}.{ext}",
            std::process::id()
        ))
    }

    fn write_exr(path: &Path, width: u32, height: u32, data: Vec<f32>) {
        let img = image::Rgb32FImage::from_raw(width, height, data).unwrap();
        image::DynamicImage::ImageRgb32F(img)
            .save_with_format(path, image::ImageFormat::OpenExr)
            .unwrap();
    }

    fn mean_luminance(e: &Equirect) -> f64 {
        let sum: f64 = e
            .texels
            .iter()
            .map(|t| 0.2126 * t[0] as f64 + 0.7152 * t[1] as f64 + 0.0722 * t[2] as f64)
            .sum();
        sum / e.texels.len() as f64
    }

    fn assert_sane(e: &Equirect) {
        assert_eq!(e.texels.len(), e.width * e.height);
        assert!(e
            .texels
            .iter()
            .all(|t| t.iter().all(|c| c.is_finite() && *c >= 0.0)));
        assert!(mean_luminance(e) > 0.0, "{}: black map", e.name);
    }

    #[test]
    fn loads_hdr_and_exr() {
        let env = data_dir().join("env");
        let hdr = load_equirect(&env.join("courtyard.hdr")).unwrap();
        assert_eq!((hdr.width, hdr.height), (1024, 512));
        assert_sane(&hdr);
        let exr = load_equirect(&env.join("grace_latlong.exr")).unwrap();
        assert_eq!((exr.width, exr.height), (1024, 512));
        assert_sane(&exr);
        // The RGBE copy of Grace is derived from the EXR: same picture to RGBE precision.
        let grace_hdr = load_equirect(&env.join("grace_latlong.hdr")).unwrap();
        let (a, b) = (mean_luminance(&exr), mean_luminance(&grace_hdr));
        assert!((a - b).abs() < 0.01 * a, "grace exr {a} vs hdr {b}");
    }

    /// The `image` crate's decode of a map file, the oracle of the streaming decoders.
    fn image_decode(path: &Path) -> Vec<[f32; 3]> {
        let rgb = image::open(path).unwrap().into_rgb32f();
        rgb.into_raw()
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]].map(|v| v.max(0.0)))
            .collect()
    }

    #[test]
    fn streaming_decoders_match_image_bit_for_bit() {
        let env = data_dir().join("env");
        let mut files: Vec<PathBuf> = REAL_MAPS.iter().map(|m| env.join(m)).collect();
        files.push(env.join("synthetic/sun_1e7.hdr"));
        for path in files {
            let ours = load_equirect(&path).unwrap();
            let theirs = image_decode(&path);
            assert_eq!(ours.texels.len(), theirs.len(), "{}", path.display());
            let differ = ours
                .texels
                .iter()
                .zip(&theirs)
                .filter(|(a, b)| a != b)
                .count();
            assert_eq!(differ, 0, "{}: {differ} texels differ", path.display());
        }
    }

    #[test]
    fn a_map_reduced_while_decoded_is_the_map_reduced_after() {
        let env = data_dir().join("env");
        for (map, factor) in [
            ("courtyard.hdr", 2),
            ("sunrise.hdr", 8),
            ("grace_latlong.exr", 4),
        ] {
            let path = env.join(map);
            let file = EquirectFile::open(&path).unwrap();
            assert_eq!((file.width, file.height), (1024, 512));
            let streamed = file.decode(factor).unwrap();
            let after = downsample_equirect(&load_equirect(&path).unwrap(), factor);
            assert_eq!(
                (streamed.width, streamed.height),
                (after.width, after.height)
            );
            // The same float64 sums in the same order for RGBE (scanlines arrive in order); EXR
            // blocks may arrive in another order when decompressed in parallel: one f32 rounding.
            let worst = streamed
                .texels
                .iter()
                .zip(&after.texels)
                .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs() / y.max(1e-30)))
                .fold(0.0f32, f32::max);
            let bound = if map.ends_with(".hdr") {
                0.0
            } else {
                2.0 * f32::EPSILON
            };
            assert!(worst <= bound, "{map}: worst relative difference {worst}");
        }
        let msg = EquirectFile::open(&env.join("courtyard.hdr"))
            .unwrap()
            .decode(3)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("courtyard.hdr") && msg.contains("by 3"),
            "{msg}"
        );
    }

    #[test]
    fn dwab_exr_loads_or_fails_clearly() {
        // The data README records that the `exr` crate could not decode DWAB; exr 1.74 added a DWA
        // decoder. Either outcome is acceptable, but it must be the right one: a clear
        // "compression not supported" error, or the same picture as the RGBE copy derived from it.
        let env = data_dir().join("env");
        let path = env.join("unsupported/courtyard_dwab.exr");
        match load_equirect(&path) {
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.contains("courtyard_dwab.exr"), "{msg}");
                assert!(
                    msg.contains("DWAB") && msg.contains("not supported"),
                    "{msg}"
                );
                assert!(msg.contains("ZIP"), "{msg}");
            }
            Ok(dwab) => {
                let hdr = load_equirect(&env.join("courtyard.hdr")).unwrap();
                assert_eq!((dwab.width, dwab.height), (hdr.width, hdr.height));
                // RGBE keeps an 8-bit mantissa shared by the texel's channels: a step of up to
                // 2⁻⁷ of the largest channel. Measured (exr 1.74.3): worst 0.0089 of it, 6 texels
                // over one step; the RGBE copy's mean is ≈0.4% low (truncation, data README).
                let mut worst = 0.0f32;
                for (a, b) in dwab.texels.iter().zip(&hdr.texels) {
                    let scale = a.iter().chain(b).fold(1e-6f32, |m, c| m.max(*c));
                    for (x, y) in a.iter().zip(b) {
                        worst = worst.max((x - y).abs() / scale);
                    }
                }
                assert!(worst < 2.0 / 128.0, "DWAB vs RGBE copy: worst {worst}");
                let (a, b) = (mean_luminance(&dwab), mean_luminance(&hdr));
                assert!((a - b).abs() < 0.01 * a, "mean luminance {a} vs {b}");
            }
        }
    }

    #[test]
    fn unsupported_exr_compression_is_a_clear_error() {
        // Grace's EXR with its compression attribute patched to HTJ2K256 (enum value 10), which the
        // `exr` crate does not decode.
        let mut bytes = std::fs::read(data_dir().join("env/grace_latlong.exr")).unwrap();
        let key = b"compression\0compression\0";
        let at = bytes
            .windows(key.len())
            .position(|w| w == key)
            .expect("compression attribute");
        let value = at + key.len() + 4;
        assert_eq!(decode::exr_compression(&bytes), Some("ZIP"));
        bytes[value] = 10;
        assert_eq!(decode::exr_compression(&bytes), Some("HTJ2K256"));
        let msg = decode_equirect(&bytes, "patched_htj2k.exr", "exr")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("patched_htj2k.exr"), "{msg}");
        assert!(
            msg.contains("HTJ2K256") && msg.contains("not supported"),
            "{msg}"
        );
        assert!(msg.contains("ZIP, PIZ or no compression"), "{msg}");
    }

    #[test]
    fn truncated_hdr_is_an_error() {
        let bytes = std::fs::read(data_dir().join("env/courtyard.hdr")).unwrap();
        let path = temp_path("truncated", "hdr");
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let result = load_equirect(&path);
        std::fs::remove_file(&path).unwrap();
        let msg = result.unwrap_err().to_string();
        assert!(msg.contains(&path.display().to_string()), "{msg}");
    }

    #[test]
    fn unsupported_extension_is_an_error() {
        let msg = load_equirect(Path::new("/nowhere/sky.png"))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("/nowhere/sky.png") && msg.contains("unsupported extension"),
            "{msg}"
        );
    }

    #[test]
    fn non_finite_exr_is_an_error() {
        let (w, h) = (8u32, 4u32);
        let mut data = vec![0.5f32; (w * h * 3) as usize];
        data[7] = f32::NAN;
        data[18] = f32::INFINITY;
        data[19] = f32::NAN; // the same texel (6) as data[18]: counted once
        let path = temp_path("nan", "exr");
        write_exr(&path, w, h, data);
        let result = load_equirect(&path);
        std::fs::remove_file(&path).unwrap();
        let msg = result.unwrap_err().to_string();
        assert!(msg.contains(&path.display().to_string()), "{msg}");
        assert!(msg.contains("2 texel(s)") && msg.contains("NaN"), "{msg}");
    }

    #[test]
    fn negative_exr_values_are_clamped() {
        let (w, h) = (8u32, 4u32);
        let mut data = vec![0.25f32; (w * h * 3) as usize];
        data[4] = -3.0;
        let path = temp_path("negative", "exr");
        write_exr(&path, w, h, data);
        let result = load_equirect(&path);
        std::fs::remove_file(&path).unwrap();
        let e = result.unwrap();
        assert_eq!(e.texels[1], [0.25, 0.0, 0.25]);
        assert_eq!(e.texels[0], [0.25; 3]);
    }

    #[test]
    fn wrong_aspect_is_an_error() {
        let path = temp_path("square", "exr");
        write_exr(&path, 4, 4, vec![1.0; 48]);
        let result = load_equirect(&path);
        std::fs::remove_file(&path).unwrap();
        let msg = result.unwrap_err().to_string();
        assert!(
            msg.contains(&path.display().to_string()) && msg.contains("2×height"),
            "{msg}"
        );
    }

    #[test]
    fn synthetic_maps() {
        let c = Equirect::constant(16, 8, [1.0, 2.0, 3.0]);
        assert_eq!(c.texels.len(), 128);
        assert!(c.texels.iter().all(|t| *t == [1.0, 2.0, 3.0]));

        let e = Equirect::from_fn(16, 8, "y", |d| [d.y as f32, 0.0, 0.0]);
        assert_eq!(e.texel(0, 3)[0] as f64, e.texel_dir(0, 3).y as f32 as f64);
        // Row 0 is the top (+Y), the last row the bottom.
        assert!(e.texel(0, 0)[0] > 0.9 && e.texel(7, 0)[0] < -0.9);

        let six = Equirect::six_colour(64, 32);
        assert_eq!(six.texel(0, 10), [0.0, 1.0, 0.0]); // top row: +Y green
        assert_eq!(six.texel(31, 10), [1.0, 0.0, 1.0]); // bottom row: −Y magenta
        assert_eq!(six.texel(16, 32), [1.0, 1.0, 0.0]); // centre: −Z yellow
        assert_eq!(six.texel(16, 48), [1.0, 0.0, 0.0]); // u = 0.75: +X red
        assert_eq!(six.texel(16, 16), [0.0, 1.0, 1.0]); // u = 0.25: −X cyan
        assert_eq!(six.texel(16, 0), [0.0, 0.0, 1.0]); // u ≈ 0: +Z blue
    }
}
