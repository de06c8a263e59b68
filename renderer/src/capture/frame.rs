//! A camera frame as it is delivered: its pixel layout with every plane's strides, checked against
//! its description before anything is uploaded, and the float64 decode (the twin of
//! shaders-glsl/yuv.glsl).

use super::{CaptureSettings, FrameCamera, Vignetting};
use crate::shaders;
use anyhow::{bail, Result};
use glam::DMat3;

/// How 8-bit Y'CbCr codes map to R'G'B' (ITU-R BT.601 matrix, as Android's camera delivers).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum YuvRange {
    /// JFIF full range (0..255 for Y', Cb and Cr): what Android's YUV_420_888 camera frames use.
    Full,
    /// Studio range (Y' 16..235, Cb/Cr 16..240).
    Limited,
}

/// Where one plane's samples are: sample (x, y) of the plane is byte `y * row_stride + x *
/// pixel_stride` of the plane's buffer (Android's `Image.Plane` getRowStride/getPixelStride).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PlaneLayout {
    pub row_stride: u32,
    pub pixel_stride: u32,
}

/// The pixel layout of a camera frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelLayout {
    /// One plane of RGBA8, sRGB-encoded (alpha ignored), `row_stride` bytes per row.
    Rgba8 { row_stride: u32 },
    /// YUV_420_888: three planes, Y at full resolution, U (Cb) and V (Cr) at ceil(w/2) x ceil(h/2).
    /// Covers I420/YV12 (chroma pixel stride 1, separate planes) and NV12/NV21 (pixel stride 2,
    /// U and V interleaved in one buffer, handed over as two overlapping slices).
    Yuv420 {
        y: PlaneLayout,
        u: PlaneLayout,
        v: PlaneLayout,
        range: YuvRange,
    },
    /// One plane of linear RGBA32F radiance (alpha ignored), `row_stride` bytes per row (a multiple
    /// of 4): HDR sources and tests. Non-finite pixels are skipped; a frame with no finite pixel
    /// is refused.
    RgbaF32 { row_stride: u32 },
}

/// A camera frame's size and layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameDesc {
    pub width: u32,
    pub height: u32,
    pub layout: PixelLayout,
}

/// The largest frame side accepted (8K sensors deliver 7680 or 8192).
pub const MAX_FRAME_SIDE: u32 = 8192;

impl FrameDesc {
    /// A tightly packed RGBA8 frame.
    pub fn rgba8(width: u32, height: u32) -> FrameDesc {
        FrameDesc {
            width,
            height,
            layout: PixelLayout::Rgba8 {
                row_stride: 4 * width,
            },
        }
    }

    /// Size of the chroma planes of a 4:2:0 frame.
    pub fn chroma_size(&self) -> (u32, u32) {
        (self.width.div_ceil(2), self.height.div_ceil(2))
    }

    /// Each plane's (name, layout, columns, rows, bytes per sample).
    pub fn planes(&self) -> Vec<(&'static str, PlaneLayout, u32, u32, u32)> {
        match self.layout {
            PixelLayout::Rgba8 { row_stride } => vec![(
                "RGBA",
                PlaneLayout {
                    row_stride,
                    pixel_stride: 4,
                },
                self.width,
                self.height,
                4,
            )],
            PixelLayout::RgbaF32 { row_stride } => vec![(
                "RGBA32F",
                PlaneLayout {
                    row_stride,
                    pixel_stride: 16,
                },
                self.width,
                self.height,
                16,
            )],
            PixelLayout::Yuv420 { y, u, v, .. } => {
                let (cw, ch) = self.chroma_size();
                vec![
                    ("Y", y, self.width, self.height, 1),
                    ("U", u, cw, ch, 1),
                    ("V", v, cw, ch, 1),
                ]
            }
        }
    }

    /// The fewest bytes each plane's buffer must hold: up to the last sample of its last row (an
    /// Android plane's last row is not padded to the row stride).
    pub fn required_plane_lengths(&self) -> Vec<u64> {
        self.planes()
            .into_iter()
            .map(|(_, l, cols, rows, bytes)| {
                (rows as u64 - 1) * l.row_stride as u64
                    + (cols as u64 - 1) * l.pixel_stride as u64
                    + bytes as u64
            })
            .collect()
    }

    /// The common name of the YUV layout: "I420" (U before V, planar), "YV12" (V before U), "NV12"
    /// (interleaved, U first), "NV21" (interleaved, V first), or "YUV_420_888" for anything else.
    /// `planes` are the frame's buffers, used to see which of U and V comes first in memory.
    pub fn yuv_name(&self, planes: &[&[u8]]) -> &'static str {
        let PixelLayout::Yuv420 { u, v, .. } = self.layout else {
            return if matches!(self.layout, PixelLayout::RgbaF32 { .. }) {
                "RGBA32F"
            } else {
                "RGBA8"
            };
        };
        if planes.len() != 3 {
            return "YUV_420_888";
        }
        let (pu, pv) = (planes[1].as_ptr() as usize, planes[2].as_ptr() as usize);
        match (u.pixel_stride, v.pixel_stride) {
            (1, 1) if pu < pv => "I420",
            (1, 1) => "YV12",
            (2, 2) if pv == pu + 1 => "NV12",
            (2, 2) if pu == pv + 1 => "NV21",
            _ => "YUV_420_888",
        }
    }

    /// Checks `planes` against this description: the size, every stride and every plane's length.
    /// `name` names the frame in the error (a file, or "camera frame 17").
    pub fn validate(&self, name: &str, planes: &[&[u8]]) -> Result<()> {
        if self.width == 0
            || self.height == 0
            || self.width > MAX_FRAME_SIDE
            || self.height > MAX_FRAME_SIDE
        {
            bail!(
                "{name}: frame size {}x{} is outside 1..={MAX_FRAME_SIDE}",
                self.width,
                self.height
            );
        }
        let layout = self.planes();
        if planes.len() != layout.len() {
            bail!(
                "{name}: a {} frame has {} plane(s), {} were given",
                if layout.len() == 1 {
                    "single-plane"
                } else {
                    "YUV_420_888"
                },
                layout.len(),
                planes.len()
            );
        }
        let required = self.required_plane_lengths();
        for (((plane, l, cols, _, bytes), data), need) in
            layout.into_iter().zip(planes).zip(required)
        {
            if l.pixel_stride < bytes {
                bail!(
                    "{name}: plane {plane} has pixel stride {} (at least {bytes} needed)",
                    l.pixel_stride
                );
            }
            let row = (cols as u64 - 1) * l.pixel_stride as u64 + bytes as u64;
            if (l.row_stride as u64) < row {
                bail!(
                    "{name}: plane {plane} has row stride {} but a row of {cols} samples at pixel \
                     stride {} spans {row} bytes",
                    l.row_stride,
                    l.pixel_stride
                );
            }
            if bytes == 16 && l.row_stride % 4 != 0 {
                bail!(
                    "{name}: an RGBA32F row stride must be a multiple of 4, not {}",
                    l.row_stride
                );
            }
            if (data.len() as u64) < need {
                bail!(
                    "{name}: plane {plane} holds {} bytes, a {}x{} frame with these strides needs \
                     {need}",
                    data.len(),
                    self.width,
                    self.height
                );
            }
        }
        Ok(())
    }
}

impl FrameDesc {
    /// A tightly packed RGBA32F frame.
    pub fn rgba_f32(width: u32, height: u32) -> FrameDesc {
        FrameDesc {
            width,
            height,
            layout: PixelLayout::RgbaF32 {
                row_stride: 16 * width,
            },
        }
    }

    /// Pixels of an RGBA32F frame whose RGB is not finite (0 for 8-bit layouts, which cannot hold
    /// one). Call after `validate`.
    pub fn non_finite_pixels(&self, planes: &[&[u8]]) -> usize {
        let PixelLayout::RgbaF32 { row_stride } = self.layout else {
            return 0;
        };
        let mut bad = 0;
        for y in 0..self.height as usize {
            for x in 0..self.width as usize {
                let o = y * row_stride as usize + 16 * x;
                let px = &planes[0][o..o + 12];
                if px
                    .chunks_exact(4)
                    .any(|c| !f32::from_le_bytes([c[0], c[1], c[2], c[3]]).is_finite())
                {
                    bad += 1;
                }
            }
        }
        bad
    }
}

// ---------------------------------------------------------------------------------------------
// The float64 decode (the twin of shaders-glsl/yuv.glsl)

/// BT.601 Y'CbCr (8-bit codes) → R'G'B' in [0, 1] (yuv.glsl `yuv_to_rgb`, then clamped).
pub fn yuv_to_rgb(y: f64, u: f64, v: f64, range: YuvRange) -> [f64; 3] {
    let (yy, cb, cr) = match range {
        YuvRange::Full => (y / 255.0, (u - 128.0) / 255.0, (v - 128.0) / 255.0),
        YuvRange::Limited => ((y - 16.0) / 219.0, (u - 128.0) / 224.0, (v - 128.0) / 224.0),
    };
    // Kr = 0.299, Kb = 0.114, Kg = 0.587: R = Y + 2(1 - Kr) Cr, B = Y + 2(1 - Kb) Cb,
    // G = Y - (Kb/Kg) 2(1 - Kb) Cb - (Kr/Kg) 2(1 - Kr) Cr.
    [
        yy + 1.402 * cr,
        yy - (0.114 * 1.772 / 0.587) * cb - (0.299 * 1.402 / 0.587) * cr,
        yy + 1.772 * cb,
    ]
    .map(|c| c.clamp(0.0, 1.0))
}

/// Float64 radiance of pixel (x, y) of a validated frame, as capture_decode.comp computes it —
/// the inverse response, the exposure and white balance, the vignetting divided out: (rgb, state)
/// with state 1 valid, 2 saturated, 0 unusable.
pub fn decode_pixel(
    desc: &FrameDesc,
    planes: &[&[u8]],
    camera: &FrameCamera,
    settings: &CaptureSettings,
    x: u32,
    y: u32,
) -> ([f64; 3], u32) {
    let (x, y) = (x as usize, y as usize);
    let (encoded, is_float) = match desc.layout {
        PixelLayout::Rgba8 { row_stride } => {
            let o = y * row_stride as usize + 4 * x;
            let p = &planes[0];
            (
                [p[o], p[o + 1], p[o + 2]].map(|b| f64::from(b) / 255.0),
                false,
            )
        }
        PixelLayout::RgbaF32 { row_stride } => {
            let o = y * row_stride as usize + 16 * x;
            let f = |k: usize| {
                let b = &planes[0][o + 4 * k..o + 4 * k + 4];
                f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            };
            ([f(0), f(1), f(2)], true)
        }
        PixelLayout::Yuv420 { y: yl, u, v, range } => {
            let at = |plane: &[u8], l: PlaneLayout, px: usize, py: usize| {
                f64::from(plane[py * l.row_stride as usize + px * l.pixel_stride as usize])
            };
            let yy = at(planes[0], yl, x, y);
            let uu = at(planes[1], u, x / 2, y / 2);
            let vv = at(planes[2], v, x / 2, y / 2);
            (yuv_to_rgb(yy, uu, vv, range), false)
        }
    };
    if encoded.iter().any(|v| !v.is_finite()) {
        return ([0.0; 3], 0);
    }
    let gain = camera.gain();
    let lin = encoded.map(|e| {
        if is_float {
            e.max(0.0)
        } else {
            camera.response.to_linear(e)
        }
    });
    let saturated = !is_float
        && encoded.iter().cloned().fold(0.0, f64::max) >= f64::from(settings.saturation) - 1e-6;
    let pixel = glam::DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
    let v = camera.vignetting.factor(camera.width, camera.height, pixel);
    (
        [0, 1, 2].map(|c| lin[c] * gain[c] / v),
        if saturated { 2 } else { 1 },
    )
}

/// The float64 twin of capture_decode.comp's reductions: `texels` (w × h of (rgb, state), as
/// [`decode_pixel`] gives them) reduced 2x, each texel the mean of the (up to) 2×2 it covers,
/// unusable (state 0, black) if any is, else saturated (2) if any is; with its size. Applied twice
/// it gives the 4x reduction.
pub fn reduce_decoded_2x(texels: &[[f64; 4]], w: u32, h: u32) -> (Vec<[f64; 4]>, u32, u32) {
    let (rw, rh) = (w.div_ceil(2), h.div_ceil(2));
    let mut out = Vec::new();
    for y in 0..rh {
        for x in 0..rw {
            let covered: Vec<[f64; 4]> = (0..4)
                .map(|k| (2 * x + k % 2, 2 * y + k / 2))
                .filter(|&(px, py)| px < w && py < h)
                .map(|(px, py)| texels[(py * w + px) as usize])
                .collect();
            let n = covered.len() as f64;
            let state = if covered.iter().any(|t| t[3] == 0.0) {
                0.0
            } else if covered.iter().any(|t| t[3] == 2.0) {
                2.0
            } else {
                1.0
            };
            let mean = |k: usize| covered.iter().map(|t| t[k]).sum::<f64>() / n;
            out.push(if state == 0.0 {
                [0.0; 4]
            } else {
                [mean(0), mean(1), mean(2), state]
            });
        }
    }
    (out, rw, rh)
}

// ---------------------------------------------------------------------------------------------
// What the GPU reads of a frame

// The table is read four entries to a vec4.
const _: () = assert!(shaders::config::CAPTURE_RESPONSE_TABLE.is_multiple_of(4));

/// std140 twin of `CaptureParams` in shaders-glsl/camera.glsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct CaptureParams {
    rot: [[f32; 4]; 3],
    intr: [f32; 4],
    dist: [f32; 4],
    gain: [f32; 4],
    blend: [f32; 4],
    size: [u32; 4],
    plane_offset: [u32; 4],
    row_stride: [u32; 4],
    pixel_stride: [u32; 4],
    vignette: [f32; 4],
    vignette_centre: [f32; 4],
    response_table: [[f32; 4]; shaders::config::CAPTURE_RESPONSE_TABLE as usize / 4],
}

impl CaptureParams {
    /// The parameters of one frame; `offsets` are where its planes start in the frame buffer.
    pub fn new(
        desc: &FrameDesc,
        camera: &FrameCamera,
        settings: &CaptureSettings,
        offsets: [u32; 3],
    ) -> CaptureParams {
        let m = DMat3::from_quat(camera.world_from_camera.inverse());
        let row = |r: usize| {
            let v = m.row(r);
            [v.x as f32, v.y as f32, v.z as f32, 0.0]
        };
        let i = &camera.intrinsics;
        let d = &camera.distortion;
        let g = camera.gain();
        let (response, exponent) = camera.response.gpu_mode();
        let table = camera.response.inverse_table();
        let v = &camera.vignetting;
        let centre = v.centre(camera.width, camera.height);
        let (layout, range) = match desc.layout {
            PixelLayout::Rgba8 { .. } => (0, 0),
            PixelLayout::Yuv420 { range, .. } => (1, (range == YuvRange::Limited) as u32),
            PixelLayout::RgbaF32 { .. } => (2, 0),
        };
        let planes = desc.planes();
        let stride = |k: usize, f: fn(&PlaneLayout) -> u32| planes.get(k).map_or(0, |p| f(&p.1));
        CaptureParams {
            rot: [row(0), row(1), row(2)],
            intr: [i.fx as f32, i.fy as f32, i.cx as f32, i.cy as f32],
            dist: [
                d.a as f32,
                d.b as f32,
                d.c as f32,
                camera.distortion_unit() as f32,
            ],
            gain: [g[0] as f32, g[1] as f32, g[2] as f32, settings.saturation],
            blend: [settings.border, settings.max_weight, response, exponent],
            size: [desc.width, desc.height, layout, range],
            plane_offset: [offsets[0], offsets[1], offsets[2], 0],
            row_stride: [
                stride(0, |p| p.row_stride),
                stride(1, |p| p.row_stride),
                stride(2, |p| p.row_stride),
                0,
            ],
            pixel_stride: [
                stride(0, |p| p.pixel_stride),
                stride(1, |p| p.pixel_stride),
                stride(2, |p| p.pixel_stride),
                0,
            ],
            vignette: v.coefficients.map(|c| c as f32),
            vignette_centre: [
                centre.x as f32,
                centre.y as f32,
                Vignetting::radius_scale(camera.width, camera.height) as f32,
                0.0,
            ],
            response_table: std::array::from_fn(|i| std::array::from_fn(|k| table[4 * i + k])),
        }
    }
}
