//! A virtual phone for desktop runs and tests: camera frames synthesised from an equirect HDR map
//! along a scanning path, through a plausible sensor — auto-exposure, optional vignetting,
//! highlight clipping, the sRGB (or any) response, optional noise, 8-bit quantisation and YUV
//! 4:2:0 subsampling with padded rows — and with the exact camera (intrinsics, orientation,
//! exposure, response, vignetting) each frame was taken with. What the
//! capture stage gets from it is what it would get from Android's camera.

use crate::capture::{
    Exposure, FrameCamera, FrameDesc, Intrinsics, PanoToolsRadial, PixelLayout, PlaneLayout,
    Response, Vignetting, YuvRange,
};
use crate::convolve::reference::sample_equirect_bilinear;
use crate::envmap::Equirect;
use crate::spheres::Rng;
use glam::{DQuat, DVec2, DVec3};

/// How the virtual phone's frames are encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PhoneFormat {
    Rgba8,
    /// Planar YUV (U before V), chroma rows padded by `padding` bytes.
    I420 {
        padding: u32,
    },
    /// Semi-planar, U first / V first, rows padded by `padding` bytes.
    Nv12 {
        padding: u32,
    },
    Nv21 {
        padding: u32,
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhoneSettings {
    pub width: u32,
    pub height: u32,
    /// Horizontal field of view, degrees (a phone's main camera: 60–70).
    pub hfov_deg: f64,
    pub format: PhoneFormat,
    /// Gaussian read noise in 8-bit code units (0: none).
    pub noise: f64,
    /// Auto-exposure maps the frame's log-average luminance to this linear value.
    pub key: f64,
    pub seed: u64,
    /// The sensor's response (sRGB, as phones deliver) and its lens's vignetting (none): the
    /// frames are written through them and their cameras carry them.
    pub response: Response,
    pub vignetting: Vignetting,
}

impl Default for PhoneSettings {
    fn default() -> Self {
        PhoneSettings {
            width: 640,
            height: 480,
            hfov_deg: 65.0,
            format: PhoneFormat::Nv21 { padding: 64 },
            noise: 0.0,
            key: 0.18,
            seed: 1,
            response: Response::Srgb,
            vignetting: Vignetting::NONE,
        }
    }
}

impl PhoneSettings {
    /// The desktop AR session's phone (`arlight render --session`, `profile`, `view`): the default
    /// camera (NV21 with 64 bytes of row padding) at `width` x `height`, with 0.5 codes of read
    /// noise.
    pub fn session(width: u32, height: u32) -> PhoneSettings {
        PhoneSettings {
            width,
            height,
            noise: 0.5,
            ..Default::default()
        }
    }
}

impl PhoneSettings {
    /// How much a `width`x`height` map can be reduced on load for this phone: the largest power of
    /// two (dividing both sides) that leaves at least one map texel per camera pixel where the
    /// camera's pixels are densest, at the frame's left and right edges (f / cos²(hfov/2) pixels
    /// per radian for a focal length of f pixels). The phone samples the map once per pixel, so a
    /// finer map only aliases. 1: keep the map.
    pub fn map_reduction_for(&self, width: usize, height: usize) -> usize {
        let half = (self.hfov_deg.clamp(1.0, 179.0) / 2.0).to_radians();
        let f = f64::from(self.width) / 2.0 / half.tan();
        let pixels_per_radian = f / (half.cos() * half.cos());
        let mut k = 1;
        while width.is_multiple_of(2 * k)
            && height.is_multiple_of(2 * k)
            && (width / (2 * k)) as f64 / std::f64::consts::TAU >= pixels_per_radian
        {
            k *= 2;
        }
        k
    }
}

/// One synthesised frame: its planes (one buffer; `plane_ranges` slice it), description and camera.
#[derive(Clone, Debug)]
pub struct PhoneFrame {
    pub desc: FrameDesc,
    pub bytes: Vec<u8>,
    pub plane_ranges: Vec<std::ops::Range<usize>>,
    pub camera: FrameCamera,
}

impl PhoneFrame {
    pub fn planes(&self) -> Vec<&[u8]> {
        self.plane_ranges
            .iter()
            .map(|r| &self.bytes[r.clone()])
            .collect()
    }
}

/// A person scanning a room: rows of yaw sweeps at pitches 0°, +35°, −35°, +70°, −70°, then one
/// frame straight up and one straight down, the frames of each row spread evenly in yaw (about
/// `frames` in all, each row's share in proportion to the cosine of its pitch). Returns the
/// world-from-camera rotations (see `capture::world_from_panotools`).
pub fn scan_path(frames: usize) -> Vec<DQuat> {
    let rows = [0.0f64, 35.0, -35.0, 70.0, -70.0];
    let weight: f64 = rows.iter().map(|p| p.to_radians().cos()).sum();
    let budget = frames.saturating_sub(2).max(rows.len()) as f64;
    let mut out = Vec::new();
    for (r, pitch) in rows.iter().enumerate() {
        let n = ((budget * pitch.to_radians().cos() / weight).round() as usize).max(1);
        for k in 0..n {
            // Alternate sweep directions row by row, as a person would.
            let t = if r % 2 == 0 { k } else { n - 1 - k };
            let yaw = -180.0 + 360.0 * (t as f64 + 0.5) / n as f64;
            out.push(crate::capture::world_from_panotools(yaw, *pitch, 0.0));
        }
    }
    out.push(crate::capture::world_from_panotools(0.0, 90.0, 0.0));
    out.push(crate::capture::world_from_panotools(0.0, -90.0, 0.0));
    out
}

/// The scene radiance the phone sees through each pixel centre (no distortion).
pub fn radiance_image(eq: &Equirect, camera: &FrameCamera) -> Vec<DVec3> {
    let (w, h) = (camera.width, camera.height);
    let mut out = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let dir = camera.unproject_ideal(DVec2::new(x as f64 + 0.5, y as f64 + 0.5));
            out.push(sample_equirect_bilinear(eq, dir));
        }
    }
    out
}

/// The pinhole camera of the virtual phone at `pose`, with a placeholder exposure and the
/// settings' response and vignetting.
pub fn phone_camera(settings: &PhoneSettings, pose: DQuat) -> FrameCamera {
    FrameCamera {
        width: settings.width,
        height: settings.height,
        intrinsics: Intrinsics::from_hfov(
            settings.width,
            settings.height,
            settings.hfov_deg,
            DVec2::ZERO,
        ),
        distortion: PanoToolsRadial::default(),
        world_from_camera: pose,
        exposure: Exposure::REFERENCE,
        response: settings.response,
        white_balance: [1.0; 3],
        vignetting: settings.vignetting,
    }
}

/// Auto-exposure: f/1.8 and ISO 100, the exposure time that maps the log-average luminance of
/// `radiance` to `key`, clamped to 1/8000..1/15 s with the ISO raised (up to 3200) past 1/15 s.
pub fn auto_exposure(radiance: &[DVec3], key: f64) -> Exposure {
    let lum = |c: &DVec3| 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
    let log_mean =
        radiance.iter().map(|c| (lum(c) + 1e-4).ln()).sum::<f64>() / radiance.len().max(1) as f64;
    let mean = log_mean.exp();
    // linear = radiance * relative / REFERENCE.relative, so relative = REF * key / mean.
    let relative = Exposure::REFERENCE.relative() * key / mean.max(1e-6);
    let f_number: f64 = 1.8;
    let mut iso = 100.0;
    let mut t = relative * f_number * f_number / (iso / 100.0);
    if t > 1.0 / 15.0 {
        iso = (100.0 * t * 15.0).min(3200.0);
        t = (relative * f_number * f_number / (iso / 100.0)).min(1.0 / 15.0);
    }
    Exposure {
        exposure_time_s: t.max(1.0 / 8000.0),
        iso,
        f_number,
    }
}

/// One frame of `eq` seen from `pose`: radiance → exposure and vignetting → clip → the response →
/// noise → 8 bits → the chosen layout.
pub fn capture_frame(
    eq: &Equirect,
    pose: DQuat,
    settings: &PhoneSettings,
    index: u64,
) -> PhoneFrame {
    let mut camera = phone_camera(settings, pose);
    let radiance = radiance_image(eq, &camera);
    camera.exposure = auto_exposure(&radiance, settings.key);
    let k = camera.exposure.relative() / Exposure::REFERENCE.relative();
    let mut rng = Rng::new(settings.seed ^ index.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let mut gauss = move || {
        // Box-Muller.
        let u1 = rng.next_f64().max(1e-300);
        let u2 = rng.next_f64();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    };
    let noise = settings.noise;
    let (w, h) = (settings.width, settings.height);
    let rgb8: Vec<[u8; 3]> = radiance
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let pixel = DVec2::new((i as u32 % w) as f64 + 0.5, (i as u32 / w) as f64 + 0.5);
            let kv = k * settings.vignetting.factor(w, h, pixel);
            [c.x, c.y, c.z].map(|v| {
                let e = settings.response.encode((v * kv).clamp(0.0, 1.0)) * 255.0;
                let e = if noise > 0.0 { e + noise * gauss() } else { e };
                e.round().clamp(0.0, 255.0) as u8
            })
        })
        .collect();
    let (desc, bytes, plane_ranges) = encode(&rgb8, w, h, settings.format);
    PhoneFrame {
        desc,
        bytes,
        plane_ranges,
        camera,
    }
}

/// BT.601 full range R'G'B' codes → Y'CbCr codes (the inverse of `capture::yuv_to_rgb`).
pub fn rgb_to_yuv(rgb: [f64; 3]) -> [f64; 3] {
    let [r, g, b] = rgb;
    let y = 0.299 * r + 0.587 * g + 0.114 * b;
    [y, 128.0 + (b - y) / 1.772, 128.0 + (r - y) / 1.402]
}

/// Lays 8-bit RGB pixels out as `format` (chroma: the mean of each 2×2 block, odd edges included).
pub fn encode(
    rgb8: &[[u8; 3]],
    w: u32,
    h: u32,
    format: PhoneFormat,
) -> (FrameDesc, Vec<u8>, Vec<std::ops::Range<usize>>) {
    let (wu, hu) = (w as usize, h as usize);
    if format == PhoneFormat::Rgba8 {
        let bytes: Vec<u8> = rgb8.iter().flat_map(|p| [p[0], p[1], p[2], 255]).collect();
        let n = bytes.len();
        return (
            FrameDesc::rgba8(w, h),
            bytes,
            std::iter::once(0..n).collect(),
        );
    }
    let (cw, ch) = (wu.div_ceil(2), hu.div_ceil(2));
    let mut yp = vec![0.0f64; wu * hu];
    let mut up = vec![0.0f64; cw * ch];
    let mut vp = vec![0.0f64; cw * ch];
    let mut count = vec![0.0f64; cw * ch];
    for y in 0..hu {
        for x in 0..wu {
            let p = rgb8[y * wu + x].map(f64::from);
            let [yy, u, v] = rgb_to_yuv(p);
            yp[y * wu + x] = yy;
            let c = (y / 2) * cw + x / 2;
            up[c] += u;
            vp[c] += v;
            count[c] += 1.0;
        }
    }
    let code = |v: f64| v.round().clamp(0.0, 255.0) as u8;
    let (padding, pixel_stride, interleaved_v_first) = match format {
        PhoneFormat::I420 { padding } => (padding, 1u32, None),
        PhoneFormat::Nv12 { padding } => (padding, 2, Some(false)),
        PhoneFormat::Nv21 { padding } => (padding, 2, Some(true)),
        PhoneFormat::Rgba8 => unreachable!(),
    };
    let y_stride = w + padding;
    let c_stride = cw as u32 * pixel_stride + padding;
    let mut bytes = vec![0u8; (y_stride as usize) * hu];
    for y in 0..hu {
        for x in 0..wu {
            bytes[y * y_stride as usize + x] = code(yp[y * wu + x]);
        }
    }
    let y_range = 0..bytes.len() - padding as usize; // the last row is not padded (as Android)
    let chroma_len = (ch - 1) * c_stride as usize + (cw - 1) * pixel_stride as usize + 1;
    let (u_range, v_range);
    match interleaved_v_first {
        None => {
            let u0 = bytes.len();
            bytes.resize(u0 + ch * c_stride as usize, 0);
            let v0 = bytes.len();
            bytes.resize(v0 + ch * c_stride as usize, 0);
            for c in 0..cw * ch {
                let (cx, cy) = (c % cw, c / cw);
                bytes[u0 + cy * c_stride as usize + cx] = code(up[c] / count[c]);
                bytes[v0 + cy * c_stride as usize + cx] = code(vp[c] / count[c]);
            }
            u_range = u0..u0 + chroma_len;
            v_range = v0..v0 + chroma_len;
        }
        Some(v_first) => {
            let base = bytes.len();
            bytes.resize(base + ch * c_stride as usize + 1, 0);
            let (uo, vo) = if v_first { (1, 0) } else { (0, 1) };
            for c in 0..cw * ch {
                let (cx, cy) = (c % cw, c / cw);
                let o = base + cy * c_stride as usize + 2 * cx;
                bytes[o + uo] = code(up[c] / count[c]);
                bytes[o + vo] = code(vp[c] / count[c]);
            }
            u_range = base + uo..base + uo + chroma_len;
            v_range = base + vo..base + vo + chroma_len;
        }
    }
    let desc = FrameDesc {
        width: w,
        height: h,
        layout: PixelLayout::Yuv420 {
            y: PlaneLayout {
                row_stride: y_stride,
                pixel_stride: 1,
            },
            u: PlaneLayout {
                row_stride: c_stride,
                pixel_stride,
            },
            v: PlaneLayout {
                row_stride: c_stride,
                pixel_stride,
            },
            range: YuvRange::Full,
        },
    };
    (desc, bytes, vec![y_range, u_range, v_range])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_layout_validates_and_names_itself() {
        let rgb: Vec<[u8; 3]> = (0..7 * 5)
            .map(|i| [i as u8 * 7, 100, 255 - i as u8])
            .collect();
        for (format, name) in [
            (PhoneFormat::I420 { padding: 3 }, "I420"),
            (PhoneFormat::Nv12 { padding: 5 }, "NV12"),
            (PhoneFormat::Nv21 { padding: 0 }, "NV21"),
            (PhoneFormat::Rgba8, "RGBA8"),
        ] {
            let (desc, bytes, ranges) = encode(&rgb, 7, 5, format);
            let planes: Vec<&[u8]> = ranges.iter().map(|r| &bytes[r.clone()]).collect();
            desc.validate(name, &planes).unwrap();
            assert_eq!(desc.yuv_name(&planes), name);
        }
    }

    #[test]
    fn yuv_round_trip_within_a_code() {
        for rgb in [
            [0.0, 0.0, 0.0],
            [255.0, 255.0, 255.0],
            [200.0, 30.0, 90.0],
            [12.0, 240.0, 77.0],
        ] {
            let [y, u, v] = rgb_to_yuv(rgb);
            let back = crate::capture::yuv_to_rgb(y, u, v, YuvRange::Full);
            for c in 0..3 {
                assert!(
                    (back[c] * 255.0 - rgb[c]).abs() < 1e-9 * 255.0,
                    "{rgb:?} -> {back:?}"
                );
            }
        }
    }

    #[test]
    fn maps_are_reduced_to_the_phones_pixels() {
        // 640 pixels over 65°: f = 502 pixels, 706 per radian at the edges. An 8192-wide map has
        // 1304 texels per radian (kept: halved it would have 652); 16384 halves, 32768 quarters.
        let phone = PhoneSettings::session(640, 480);
        assert_eq!(phone.map_reduction_for(8192, 4096), 1);
        assert_eq!(phone.map_reduction_for(16384, 8192), 2);
        assert_eq!(phone.map_reduction_for(32768, 16384), 4);
        assert_eq!(phone.map_reduction_for(1024, 512), 1);
        // A 160-pixel-wide frame needs a quarter as many texels.
        assert_eq!(
            PhoneSettings::session(160, 120).map_reduction_for(8192, 4096),
            4
        );
    }

    #[test]
    fn scan_path_covers_the_sphere() {
        let path = scan_path(40);
        assert!((38..=44).contains(&path.len()), "{}", path.len());
        let s = PhoneSettings::default();
        // Every direction of a coarse sphere sampling is seen by some frame.
        for d in crate::convolve::reference::fibonacci_sphere(500) {
            assert!(
                path.iter().any(|q| phone_camera(&s, *q).sees(d)),
                "{d} unseen"
            );
        }
    }
}
