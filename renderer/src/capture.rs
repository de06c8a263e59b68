//! Capture: camera frames (RGBA8 or Android's YUV_420_888) fill the HDR environment cube, frame
//! after frame (the first half of the seed's pipeline).
//!
//! This part describes a frame as the camera delivers it — its pixel layout with every plane's
//! strides, and the camera model (intrinsics, PanoTools radial distortion, orientation, exposure,
//! inverse response) — and checks a frame against its description before anything is uploaded.
//!
//! Camera space is the computer-vision one: x right, y down, z forward along the optical axis, so a
//! direction (x, y, z) with z > 0 lands on pixel (fx x/z + cx, fy y/z + cy). World space is the
//! renderer's: +Y up, right-handed. `world_from_camera` rotates camera-space directions into it.

use crate::context::Context;
use crate::environment::{self, Environment, Faces};
use crate::gpu::{self, state, Bind, Buffer, Image, ImageDesc, Kernel};
use crate::shaders;
use anyhow::{bail, Result};
use ash::vk;
use glam::{DMat3, DQuat, DVec2, DVec3};
use gpu_allocator::MemoryLocation;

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

/// Pinhole intrinsics, in pixels of the frame as delivered.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// From a horizontal field of view (PanoTools `v`, rectilinear), centred, plus a principal-point
    /// shift in pixels (PanoTools `d`, `e`).
    pub fn from_hfov(width: u32, height: u32, hfov_deg: f64, shift: DVec2) -> Intrinsics {
        let f = 0.5 * width as f64 / (0.5 * hfov_deg.to_radians()).tan();
        Intrinsics {
            fx: f,
            fy: f,
            cx: 0.5 * width as f64 + shift.x,
            cy: 0.5 * height as f64 + shift.y,
        }
    }
}

/// PanoTools radial distortion (Helmut Dersch's lens model, used by Hugin): a point at radius
/// r_ideal from the principal point, in units of half the frame's smaller side, is found in the
/// photo at r_photo = (a r^3 + b r^2 + c r + d) r with d = 1 - a - b - c.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct PanoToolsRadial {
    pub a: f64,
    pub b: f64,
    pub c: f64,
}

impl PanoToolsRadial {
    pub fn scale(&self, r: f64) -> f64 {
        let d = 1.0 - self.a - self.b - self.c;
        ((self.a * r + self.b) * r + self.c) * r + d
    }

    /// d/dr (r · scale(r)) = 4a r³ + 3b r² + 2c r + d: the mapping is one-to-one while positive.
    pub fn slope(&self, r: f64) -> f64 {
        let d = 1.0 - self.a - self.b - self.c;
        ((4.0 * self.a * r + 3.0 * self.b) * r + 2.0 * self.c) * r + d
    }

    pub fn is_identity(&self) -> bool {
        self.a == 0.0 && self.b == 0.0 && self.c == 0.0
    }
}

/// Exposure settings of one frame; `relative()` is what scales linear sensor values to radiance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exposure {
    pub exposure_time_s: f64,
    pub iso: f64,
    pub f_number: f64,
}

impl Exposure {
    /// The reference exposure: 1/100 s, ISO 100, f/1 (relative exposure 0.01).
    pub const REFERENCE: Exposure = Exposure {
        exposure_time_s: 0.01,
        iso: 100.0,
        f_number: 1.0,
    };

    /// Sensor response per unit scene radiance: t · (S/100) / N^2 (ISO 12232 saturation-based
    /// speed; the lens's transmittance and vignetting are a constant absorbed into the scale).
    pub fn relative(&self) -> f64 {
        self.exposure_time_s * (self.iso / 100.0) / (self.f_number * self.f_number)
    }

    /// Exposure value at ISO 100: EV = log2(N^2 / t) - log2(S/100).
    pub fn ev100(&self) -> f64 {
        (self.f_number * self.f_number / self.exposure_time_s).log2() - (self.iso / 100.0).log2()
    }

    pub fn is_valid(&self) -> bool {
        [self.exposure_time_s, self.iso, self.f_number]
            .iter()
            .all(|v| v.is_finite() && *v > 0.0)
    }
}

/// The inverse camera response: encoded 8-bit value → linear sensor value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Response {
    /// The sRGB transfer function (IEC 61966-2-1), the default for phone JPEG/YUV output.
    Srgb,
    /// Already linear.
    Linear,
    /// A pure power law, value^gamma.
    Gamma(f64),
}

impl Response {
    pub fn to_linear(&self, v: f64) -> f64 {
        match *self {
            Response::Srgb => crate::reference::srgb_decode(v),
            Response::Linear => v,
            Response::Gamma(g) => v.max(0.0).powf(g),
        }
    }
}

/// Everything about the camera for one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameCamera {
    pub width: u32,
    pub height: u32,
    pub intrinsics: Intrinsics,
    pub distortion: PanoToolsRadial,
    /// Rotates camera-space directions (x right, y down, z forward) into world space (+Y up).
    pub world_from_camera: DQuat,
    pub exposure: Exposure,
    pub response: Response,
    /// Per-channel gains applied after linearisation (white balance; 1 = none).
    pub white_balance: [f64; 3],
}

impl FrameCamera {
    /// Checks the camera for values that would poison the cube map.
    pub fn validate(&self, name: &str) -> Result<()> {
        let i = &self.intrinsics;
        if ![i.fx, i.fy, i.cx, i.cy].iter().all(|v| v.is_finite()) || i.fx <= 0.0 || i.fy <= 0.0 {
            bail!("{name}: camera intrinsics {i:?} are not finite positive focal lengths");
        }
        let q = self.world_from_camera;
        if !q.is_finite() || (q.length() - 1.0).abs() > 1e-3 {
            bail!("{name}: camera orientation {q:?} is not a unit quaternion");
        }
        if !self.exposure.is_valid() {
            bail!(
                "{name}: exposure {:?} is not positive and finite",
                self.exposure
            );
        }
        let d = &self.distortion;
        if ![d.a, d.b, d.c].iter().all(|v| v.is_finite()) {
            bail!("{name}: distortion {d:?} is not finite");
        }
        if self
            .white_balance
            .iter()
            .any(|g| !g.is_finite() || *g <= 0.0)
        {
            bail!(
                "{name}: white balance {:?} is not positive",
                self.white_balance
            );
        }
        Ok(())
    }

    /// Half the frame's smaller side: PanoTools' unit of distortion radius.
    pub fn distortion_unit(&self) -> f64 {
        0.5 * self.width.min(self.height) as f64
    }

    /// Float64 projection of a world direction into the photo: the pixel position (continuous,
    /// pixel centres at +0.5) it is seen at, or None behind the camera or where the distortion
    /// polynomial has folded back. Distortion applies to the ideal pinhole position (PanoTools
    /// convention).
    pub fn project(&self, world_dir: DVec3) -> Option<DVec2> {
        let c = self.world_from_camera.inverse() * world_dir;
        if c.z <= 1e-9 * c.length() {
            return None;
        }
        let i = &self.intrinsics;
        let ideal = DVec2::new(i.fx * c.x / c.z, i.fy * c.y / c.z);
        let unit = self.distortion_unit();
        let r = ideal.length() / unit;
        // Past the radius where r * scale(r) stops growing the polynomial folds back over the
        // frame: directions far outside the field of view would land inside it.
        if self.distortion.slope(r) <= 0.0 {
            return None;
        }
        let photo = ideal * self.distortion.scale(r);
        Some(photo + DVec2::new(i.cx, i.cy))
    }

    /// The world-from-camera rotation as a matrix.
    pub fn rotation(&self) -> DMat3 {
        DMat3::from_quat(self.world_from_camera)
    }
}

/// Hugin/PanoTools yaw, pitch, roll (degrees) → world-from-camera rotation.
///
/// PanoTools places image (yaw 0, pitch 0, roll 0) looking at the panorama's centre, and applies
/// roll about the optical axis, then pitch (positive looks up), then yaw (positive turns right),
/// the order nona uses when it maps panorama directions back into an image. Our world looks along
/// -Z at the panorama's centre (the equirect convention of `reference`), +Y up, +X right.
pub fn world_from_panotools(yaw_deg: f64, pitch_deg: f64, roll_deg: f64) -> DQuat {
    // Camera space (x right, y down, z forward) → world at yaw = pitch = roll = 0: forward is -Z,
    // right is +X, down is -Y.
    let base = DQuat::from_mat3(&DMat3::from_cols(DVec3::X, DVec3::NEG_Y, DVec3::NEG_Z));
    let yaw = DQuat::from_axis_angle(DVec3::Y, -yaw_deg.to_radians());
    let pitch = DQuat::from_axis_angle(DVec3::X, pitch_deg.to_radians());
    let roll = DQuat::from_axis_angle(DVec3::NEG_Z, roll_deg.to_radians());
    (yaw * pitch * roll * base).normalize()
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

/// Float64 radiance of pixel (x, y) of a validated frame, as capture_decode.comp computes it:
/// (rgb, state) with state 1 valid, 2 saturated, 0 unusable.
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
    (
        [lin[0] * gain[0], lin[1] * gain[1], lin[2] * gain[2]],
        if saturated { 2 } else { 1 },
    )
}

impl FrameCamera {
    /// Per-channel factor from linear sensor value to radiance: white balance times the exposure
    /// normalisation relative to [`Exposure::REFERENCE`] (a frame at the reference exposure maps
    /// linear 1.0 to radiance 1.0).
    pub fn gain(&self) -> [f64; 3] {
        let k = Exposure::REFERENCE.relative() / self.exposure.relative();
        self.white_balance.map(|w| w * k)
    }

    /// The ideal (undistorted) world direction through pixel position `pixel`.
    pub fn unproject_ideal(&self, pixel: DVec2) -> DVec3 {
        let i = &self.intrinsics;
        let c = DVec3::new((pixel.x - i.cx) / i.fx, (pixel.y - i.cy) / i.fy, 1.0);
        (self.world_from_camera * c).normalize()
    }

    /// Whether `world_dir` projects inside the frame.
    pub fn sees(&self, world_dir: DVec3) -> bool {
        self.project(world_dir).is_some_and(|p| {
            p.x >= 0.0 && p.y >= 0.0 && p.x < self.width as f64 && p.y < self.height as f64
        })
    }
}

/// Copies level 0 (`layers` layers) of an RGBA32F image to the host, and leaves it in
/// `state_now`, the state it is in.
fn read_image(
    ctx: &Context,
    image: &Image,
    layers: u32,
    state_now: (vk::ImageLayout, vk::PipelineStageFlags, vk::AccessFlags),
) -> Result<Vec<[f32; 4]>> {
    let e = image.extent;
    let count = (e.width * e.height * layers) as usize;
    let buffer = gpu::create_buffer(
        ctx,
        (count * 16) as u64,
        vk::BufferUsageFlags::TRANSFER_DST,
        MemoryLocation::GpuToCpu,
        "capture readback",
    )?;
    let range = gpu::full_range(image);
    let run = ctx.run_commands(|cmd| {
        gpu::image_barrier(
            ctx,
            cmd,
            image.handle,
            range,
            state_now,
            state::TRANSFER_SRC,
        );
        let region = vk::BufferImageCopy::default()
            .image_subresource(vk::ImageSubresourceLayers {
                aspect_mask: vk::ImageAspectFlags::COLOR,
                mip_level: 0,
                base_array_layer: 0,
                layer_count: layers,
            })
            .image_extent(vk::Extent3D {
                width: e.width,
                height: e.height,
                depth: 1,
            });
        unsafe {
            ctx.device.cmd_copy_image_to_buffer(
                cmd,
                image.handle,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                buffer.handle,
                &[region],
            )
        };
        gpu::image_barrier(
            ctx,
            cmd,
            image.handle,
            range,
            state::TRANSFER_SRC,
            state_now,
        );
        gpu::compute_to_host_barrier(ctx, cmd);
        Ok(())
    });
    let out = run.and_then(|_| gpu::read_buffer::<[f32; 4]>(&buffer, count));
    gpu::destroy_buffer(ctx, buffer);
    out
}

// ---------------------------------------------------------------------------------------------
// Which cube texels a frame can touch

/// A rectangle of texels [x0, x1) × [y0, y1) of one face.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FaceRect {
    pub face: u32,
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl FaceRect {
    pub fn texels(&self) -> u64 {
        u64::from(self.x1 - self.x0) * u64::from(self.y1 - self.y0)
    }
}

/// Grid cells per face side of [`face_rects`].
const RECT_GRID: u32 = 16;

/// The part of each face a frame can touch, conservatively: the face is sampled on a 17×17 grid of
/// directions (and the frame's border is sampled back onto the faces), every grid cell with a
/// corner inside the frame is kept, and the kept cells' bounding box grows by one cell. Faces the
/// frame cannot see get no rectangle and no work.
pub fn face_rects(camera: &FrameCamera, size: u32) -> Vec<FaceRect> {
    let g = RECT_GRID as usize;
    let mut marked = [[false; RECT_GRID as usize * RECT_GRID as usize]; 6];
    for (face, cells) in marked.iter_mut().enumerate() {
        for j in 0..=g {
            for i in 0..=g {
                let dir =
                    crate::reference::cube_dir(face, i as f64 / g as f64, j as f64 / g as f64);
                if !camera.sees(dir) {
                    continue;
                }
                for (ci, cj) in [(i, j), (i.wrapping_sub(1), j), (i, j.wrapping_sub(1))]
                    .into_iter()
                    .chain([(i.wrapping_sub(1), j.wrapping_sub(1))])
                {
                    if ci < g && cj < g {
                        cells[cj * g + ci] = true;
                    }
                }
            }
        }
    }
    // A narrow frame may fall between grid points: its border, mapped onto the faces, marks too.
    let (w, h) = (camera.width as f64, camera.height as f64);
    for k in 0..=32 {
        let t = k as f64 / 32.0;
        for p in [
            DVec2::new(t * w, 0.0),
            DVec2::new(t * w, h),
            DVec2::new(0.0, t * h),
            DVec2::new(w, t * h),
            DVec2::new(0.5 * w, 0.5 * h),
        ] {
            let dir = camera.unproject_ideal(p);
            let (face, s, tt) = crate::reference::dir_to_cube(dir);
            let ci = ((s * g as f64) as usize).min(g - 1);
            let cj = ((tt * g as f64) as usize).min(g - 1);
            marked[face][cj * g + ci] = true;
        }
    }
    let cell = size.div_ceil(RECT_GRID);
    let mut rects = Vec::new();
    for (face, cells) in marked.iter().enumerate() {
        let (mut lo_i, mut lo_j, mut hi_i, mut hi_j) = (g, g, 0, 0);
        for j in 0..g {
            for i in 0..g {
                if cells[j * g + i] {
                    lo_i = lo_i.min(i);
                    lo_j = lo_j.min(j);
                    hi_i = hi_i.max(i + 1);
                    hi_j = hi_j.max(j + 1);
                }
            }
        }
        if lo_i >= hi_i {
            continue;
        }
        let grow = |lo: usize, hi: usize| (lo.saturating_sub(1), (hi + 1).min(g));
        let (lo_i, hi_i) = grow(lo_i, hi_i);
        let (lo_j, hi_j) = grow(lo_j, hi_j);
        rects.push(FaceRect {
            face: face as u32,
            x0: (lo_i as u32 * cell).min(size),
            y0: (lo_j as u32 * cell).min(size),
            x1: (hi_i as u32 * cell).min(size),
            y1: (hi_j as u32 * cell).min(size),
        });
    }
    rects
}

// ---------------------------------------------------------------------------------------------
// On the GPU

/// How frames blend into the cube.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CaptureSettings {
    /// Width of the confidence falloff towards the frame's edges, as a fraction of its smaller side.
    pub border: f32,
    /// Largest accumulated weight: past it each frame moves a texel by w / max_weight towards what
    /// it sees (the temporal factor).
    pub max_weight: f32,
    /// An encoded value at or above this (0..1) in any channel marks the pixel saturated.
    pub saturation: f32,
}

impl Default for CaptureSettings {
    fn default() -> Self {
        CaptureSettings {
            border: 0.1,
            max_weight: 8.0,
            saturation: 250.0 / 255.0,
        }
    }
}

/// std140 twin of `CaptureParams` in shaders-glsl/camera.glsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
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
        let (response, exponent) = match camera.response {
            Response::Srgb => (0.0, 1.0),
            Response::Linear => (1.0, 1.0),
            Response::Gamma(e) => (2.0, e as f32),
        };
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
        }
    }
}

/// What a submitted frame will do.
#[derive(Clone, Debug)]
pub struct FrameReport {
    /// The face rectangles the projection will run over.
    pub rects: Vec<FaceRect>,
    /// Texels in them (the projection's work).
    pub texels: u64,
    /// RGBA32F pixels skipped as non-finite.
    pub non_finite_pixels: usize,
}

struct Pending {
    rects: Vec<FaceRect>,
    width: u32,
    height: u32,
    taps: u32,
}

/// Sub-samples per side of a cube texel for a frame: about the frame pixels across one texel at a
/// face's centre (90° / size against the frame's horizontal pixel angle), 1..=8.
pub fn texel_taps(camera: &FrameCamera, size: u32) -> u32 {
    let pixel =
        (0.5 * camera.width as f64 / camera.intrinsics.fx).atan() * 2.0 / camera.width as f64;
    let texel = std::f64::consts::FRAC_PI_2 / size as f64;
    ((texel / pixel).ceil() as u32).clamp(1, 8)
}

/// The capture stage's GPU state: the accumulation cube (mean radiance and weight per texel), the
/// coverage cube (the push-pull pyramid), the frame's upload buffer and decoded image.
pub struct Capture {
    pub size: u32,
    pub settings: CaptureSettings,
    params: Buffer,
    frame: Buffer,
    decoded: Image,
    accum: Image,
    accum_view: vk::ImageView,
    pub coverage: Environment,
    coverage_face_views: Vec<vk::ImageView>,
    env_face_views: Vec<vk::ImageView>,
    counters: Buffer,
    decode: Kernel,
    project: Kernel,
    cover: Kernel,
    fill: Kernel,
    frame_sets: Option<[vk::DescriptorSet; 2]>,
    cover_sets: Vec<vk::DescriptorSet>,
    fill_sets: Vec<vk::DescriptorSet>,
    pending: Option<Pending>,
    /// Texels seen so far per face, and their solid angle (sr).
    seen: [u64; 6],
    seen_sr: [f64; 6],
    counters_pending: bool,
    decoded_generation: u64,
}

fn face_view(ctx: &Context, image: &Image, face: u32) -> Result<vk::ImageView> {
    let info = vk::ImageViewCreateInfo::default()
        .image(image.handle)
        .view_type(vk::ImageViewType::TYPE_2D_ARRAY)
        .format(image.format)
        .subresource_range(vk::ImageSubresourceRange {
            aspect_mask: vk::ImageAspectFlags::COLOR,
            base_mip_level: 0,
            level_count: 1,
            base_array_layer: face,
            layer_count: 1,
        });
    Ok(unsafe { ctx.device.create_image_view(&info, None)? })
}

fn face_range(image: &Image, face: u32) -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange {
        base_array_layer: face,
        layer_count: 1,
        ..gpu::level_range(image, 0)
    }
}

const DECODED_FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

/// Storage images that compute shaders both read and write (GENERAL).
const GENERAL_RW: (vk::ImageLayout, vk::PipelineStageFlags, vk::AccessFlags) = (
    vk::ImageLayout::GENERAL,
    vk::PipelineStageFlags::COMPUTE_SHADER,
    vk::AccessFlags::from_raw(
        vk::AccessFlags::SHADER_READ.as_raw() | vk::AccessFlags::SHADER_WRITE.as_raw(),
    ),
);

impl Capture {
    /// The capture stage writing into `env` (which must outlive it). Clears `env` to "nothing seen"
    /// (black, coverage 0) and builds its MIP chain, so convolutions can run from the first frame.
    pub fn new(ctx: &Context, env: &Environment, settings: CaptureSettings) -> Result<Capture> {
        let valid = settings.max_weight >= 1.0
            && settings.max_weight.is_finite()
            && (0.0..0.5).contains(&settings.border)
            && settings.saturation > 0.0
            && settings.saturation <= 1.0;
        if !valid {
            bail!("capture settings {settings:?}: max_weight >= 1, border in [0, 0.5), saturation in (0, 1]");
        }
        let size = env.size;
        use vk::DescriptorType as D;
        let decode = gpu::create_kernel(
            ctx,
            shaders::CAPTURE_DECODE_COMP,
            "capture_decode",
            &[D::UNIFORM_BUFFER, D::STORAGE_BUFFER, D::STORAGE_IMAGE],
            0,
        )?;
        let project = gpu::create_kernel(
            ctx,
            shaders::CAPTURE_PROJECT_COMP,
            "capture_project",
            &[
                D::UNIFORM_BUFFER,
                D::STORAGE_IMAGE,
                D::STORAGE_IMAGE,
                D::STORAGE_BUFFER,
                D::STORAGE_BUFFER,
            ],
            28,
        )?;
        let cover = gpu::create_kernel(
            ctx,
            shaders::CAPTURE_COVER_COMP,
            "capture_cover",
            &[D::STORAGE_IMAGE, D::STORAGE_IMAGE],
            8,
        )?;
        let fill = gpu::create_kernel(
            ctx,
            shaders::CAPTURE_FILL_COMP,
            "capture_fill",
            &[
                D::STORAGE_IMAGE,
                D::COMBINED_IMAGE_SAMPLER,
                D::STORAGE_IMAGE,
            ],
            12,
        )?;
        let params = gpu::create_buffer(
            ctx,
            std::mem::size_of::<CaptureParams>() as u64,
            vk::BufferUsageFlags::UNIFORM_BUFFER,
            MemoryLocation::CpuToGpu,
            "capture params",
        )?;
        let frame = gpu::create_buffer(
            ctx,
            4,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::CpuToGpu,
            "camera frame",
        )?;
        let decoded = gpu::create_image(
            ctx,
            &ImageDesc::new_2d(
                "decoded frame",
                DECODED_FORMAT,
                1,
                1,
                vk::ImageUsageFlags::STORAGE
                    | vk::ImageUsageFlags::SAMPLED
                    | vk::ImageUsageFlags::TRANSFER_SRC,
            ),
        )?;
        let accum = gpu::create_image(
            ctx,
            &ImageDesc::new_cube(
                "capture accumulation",
                vk::Format::R32G32B32A32_SFLOAT,
                size,
                1,
                vk::ImageUsageFlags::STORAGE
                    | vk::ImageUsageFlags::TRANSFER_DST
                    | vk::ImageUsageFlags::TRANSFER_SRC,
            ),
        )?;
        let accum_view = gpu::cube_level_view(ctx, &accum, 0)?;
        let coverage = Environment::new(ctx, size)?;
        let coverage_face_views = (0..6)
            .map(|f| face_view(ctx, &coverage.cube, f))
            .collect::<Result<Vec<_>>>()?;
        let env_face_views = (0..6)
            .map(|f| face_view(ctx, &env.cube, f))
            .collect::<Result<Vec<_>>>()?;
        let counters = gpu::create_buffer_with_data(
            ctx,
            &[0u32; 12],
            vk::BufferUsageFlags::STORAGE_BUFFER,
            "capture counters",
        )?;
        let mut cover_sets = Vec::new();
        let mut fill_sets = Vec::new();
        for f in 0..6 {
            cover_sets.push(gpu::allocate_set(
                ctx,
                cover.set_layout,
                &[
                    Bind::StorageImage(accum_view),
                    Bind::StorageImage(coverage_face_views[f]),
                ],
            )?);
            fill_sets.push(gpu::allocate_set(
                ctx,
                fill.set_layout,
                &[
                    Bind::StorageImage(accum_view),
                    Bind::Sampled(coverage.cube.view, coverage.sampler),
                    Bind::StorageImage(env_face_views[f]),
                ],
            )?);
        }
        let cap = Capture {
            size,
            settings,
            params,
            frame,
            decoded,
            accum,
            accum_view,
            coverage,
            coverage_face_views,
            env_face_views,
            counters,
            decode,
            project,
            cover,
            fill,
            frame_sets: None,
            cover_sets,
            fill_sets,
            pending: None,
            seen: [0; 6],
            seen_sr: [0.0; 6],
            counters_pending: false,
            decoded_generation: 0,
        };
        // Nothing seen: accumulation 0, coverage 0, the environment black, every chain built.
        let init = ctx.run_commands(|cmd| {
            let range = gpu::full_range(&cap.accum);
            gpu::image_barrier(
                ctx,
                cmd,
                cap.accum.handle,
                range,
                state::UNDEFINED,
                state::TRANSFER_DST,
            );
            unsafe {
                ctx.device.cmd_clear_color_image(
                    cmd,
                    cap.accum.handle,
                    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                    &vk::ClearColorValue { float32: [0.0; 4] },
                    &[range],
                )
            };
            gpu::image_barrier(
                ctx,
                cmd,
                cap.accum.handle,
                range,
                state::TRANSFER_DST,
                GENERAL_RW,
            );
            for f in 0..6 {
                gpu::image_barrier(
                    ctx,
                    cmd,
                    cap.coverage.cube.handle,
                    face_range(&cap.coverage.cube, f),
                    state::UNDEFINED,
                    state::COMPUTE_WRITE,
                );
            }
            cap.record_cover(ctx, cmd, Faces::ALL);
            environment::record_mip_chain(ctx, cmd, &cap.coverage);
            for f in 0..6 {
                gpu::image_barrier(
                    ctx,
                    cmd,
                    env.cube.handle,
                    face_range(&env.cube, f),
                    state::UNDEFINED,
                    state::COMPUTE_WRITE,
                );
            }
            cap.record_fill(ctx, cmd, Faces::ALL);
            environment::record_mip_chain(ctx, cmd, env);
            Ok(())
        });
        match init {
            Ok(()) => Ok(cap),
            Err(e) => {
                cap.destroy(ctx);
                Err(e)
            }
        }
    }

    pub fn destroy(self, ctx: &Context) {
        let d = &ctx.device;
        for s in self.frame_sets.into_iter().flatten() {
            gpu::free_set(ctx, s);
        }
        for s in self.cover_sets.into_iter().chain(self.fill_sets) {
            gpu::free_set(ctx, s);
        }
        unsafe {
            for v in self
                .coverage_face_views
                .into_iter()
                .chain(self.env_face_views)
            {
                d.destroy_image_view(v, None);
            }
            d.destroy_image_view(self.accum_view, None);
        }
        for k in [self.decode, self.project, self.cover, self.fill] {
            gpu::destroy_kernel(ctx, k);
        }
        gpu::destroy_image(ctx, self.accum);
        gpu::destroy_image(ctx, self.decoded);
        self.coverage.destroy(ctx);
        for b in [self.params, self.frame, self.counters] {
            gpu::destroy_buffer(ctx, b);
        }
    }

    /// The decoded frame of the last `record_capture`: exposure-normalised radiance (RGBA32F,
    /// alpha = 1 valid, 2 saturated, 0 unusable), SHADER_READ_ONLY_OPTIMAL after the capture pass
    /// (the forward pass can show it as the AR background). Replaced when the frame size changes.
    pub fn decoded(&self) -> &Image {
        &self.decoded
    }

    /// Which texels have been seen (face-major, rows top to bottom), read from the accumulation
    /// cube after the last capture completed. Waits for the GPU.
    pub fn read_seen(&self, ctx: &Context) -> Result<Vec<bool>> {
        let texels = read_image(ctx, &self.accum, 6, GENERAL_RW)?;
        Ok(texels.iter().map(|t| t[3] != 0.0).collect())
    }

    /// Reads the decoded frame back (RGBA per pixel, rows top to bottom) after a `record_capture`
    /// run has completed. For tests; waits for the GPU.
    pub fn read_decoded(&self, ctx: &Context) -> Result<Vec<[f32; 4]>> {
        read_image(ctx, &self.decoded, 1, state::SAMPLED)
    }

    /// Counts the decoded images made (one per frame size): a forward pass that binds `decoded`
    /// must be rebuilt when it changes. 0: no frame submitted yet.
    pub fn decoded_generation(&self) -> u64 {
        self.decoded_generation
    }

    /// Fraction of the sphere's solid angle seen so far, and of the texels.
    pub fn coverage_fraction(&self) -> (f64, f64) {
        let sr: f64 = self.seen_sr.iter().sum();
        let texels: u64 = self.seen.iter().sum();
        (
            sr / (4.0 * std::f64::consts::PI),
            texels as f64 / (6 * self.size as u64 * self.size as u64) as f64,
        )
    }

    /// Faces whose every texel has been seen.
    pub fn complete_faces(&self) -> Faces {
        let full = self.size as u64 * self.size as u64;
        Faces((0..6).fold(0u8, |m, f| m | (((self.seen[f] >= full) as u8) << f)))
    }

    /// Folds the counters of the last recorded frame into the coverage. The caller must have
    /// waited for that frame's commands (`submit_frame` does this first).
    pub fn read_counters(&mut self) -> Result<()> {
        if !self.counters_pending {
            return Ok(());
        }
        let c = gpu::read_buffer::<u32>(&self.counters, 12)?;
        for f in 0..6 {
            self.seen[f] += u64::from(c[f]);
            self.seen_sr[f] += f64::from(c[6 + f]) * 1e-8;
        }
        gpu::write_buffer(&mut self.counters, &[0u32; 12])?;
        self.counters_pending = false;
        Ok(())
    }

    /// Checks a frame against its description and its camera, then copies its planes as they are
    /// into the upload buffer and prepares the projection's work. Nothing touches the cube until
    /// `record_capture`; a rejected frame changes nothing. The previous frame's commands must have
    /// completed (the upload buffer is reused). `name` names the frame in errors.
    pub fn submit_frame(
        &mut self,
        ctx: &Context,
        name: &str,
        desc: &FrameDesc,
        planes: &[&[u8]],
        camera: &FrameCamera,
    ) -> Result<FrameReport> {
        desc.validate(name, planes)?;
        camera.validate(name)?;
        if (camera.width, camera.height) != (desc.width, desc.height) {
            bail!(
                "{name}: the frame is {}x{} but its camera describes {}x{}",
                desc.width,
                desc.height,
                camera.width,
                camera.height
            );
        }
        let non_finite = desc.non_finite_pixels(planes);
        if non_finite as u64 == desc.width as u64 * desc.height as u64 {
            bail!("{name}: every pixel is NaN or infinite; the frame is refused");
        }
        self.read_counters()?;
        // The planes, each at a 4-byte-aligned offset, exactly the bytes the description covers.
        let lengths = desc.required_plane_lengths();
        let mut offsets = [0u32; 3];
        let mut total = 0u64;
        for (k, len) in lengths.iter().enumerate() {
            offsets[k] = total as u32;
            total = (total + len).div_ceil(4) * 4;
        }
        if total > u64::from(u32::MAX) {
            bail!("{name}: {total} bytes of planes is more than one upload can hold");
        }
        if self.frame.size < total {
            let bigger = gpu::create_buffer(
                ctx,
                total,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::CpuToGpu,
                "camera frame",
            )?;
            let old = std::mem::replace(&mut self.frame, bigger);
            gpu::destroy_buffer(ctx, old);
            self.drop_frame_sets(ctx);
        }
        let mut bytes = vec![0u8; total as usize];
        for (k, len) in lengths.iter().enumerate() {
            let o = offsets[k] as usize;
            bytes[o..o + *len as usize].copy_from_slice(&planes[k][..*len as usize]);
        }
        gpu::write_buffer(&mut self.frame, &bytes)?;
        if self.decoded.extent
            != (vk::Extent2D {
                width: desc.width,
                height: desc.height,
            })
        {
            let image = gpu::create_image(
                ctx,
                &ImageDesc::new_2d(
                    "decoded frame",
                    DECODED_FORMAT,
                    desc.width,
                    desc.height,
                    vk::ImageUsageFlags::STORAGE
                        | vk::ImageUsageFlags::SAMPLED
                        | vk::ImageUsageFlags::TRANSFER_SRC,
                ),
            )?;
            let old = std::mem::replace(&mut self.decoded, image);
            gpu::destroy_image(ctx, old);
            self.drop_frame_sets(ctx);
            self.decoded_generation += 1;
        }
        let params = CaptureParams::new(desc, camera, &self.settings, offsets);
        gpu::write_buffer(&mut self.params, std::slice::from_ref(&params))?;
        if self.frame_sets.is_none() {
            let decode_set = gpu::allocate_set(
                ctx,
                self.decode.set_layout,
                &[
                    Bind::UniformBuffer(self.params.handle),
                    Bind::StorageBuffer(self.frame.handle),
                    Bind::StorageImage(self.decoded.view),
                ],
            )?;
            let project_set = gpu::allocate_set(
                ctx,
                self.project.set_layout,
                &[
                    Bind::UniformBuffer(self.params.handle),
                    Bind::StorageImage(self.decoded.view),
                    Bind::StorageImage(self.accum_view),
                    Bind::StorageBuffer(self.counters.handle),
                    Bind::StorageBuffer(self.coverage.solid_angles.handle),
                ],
            )?;
            self.frame_sets = Some([decode_set, project_set]);
        }
        let rects = face_rects(camera, self.size);
        let texels = rects.iter().map(FaceRect::texels).sum();
        self.pending = Some(Pending {
            rects: rects.clone(),
            width: desc.width,
            height: desc.height,
            taps: texel_taps(camera, self.size),
        });
        Ok(FrameReport {
            rects,
            texels,
            non_finite_pixels: non_finite,
        })
    }

    fn drop_frame_sets(&mut self, ctx: &Context) {
        for s in self.frame_sets.take().into_iter().flatten() {
            gpu::free_set(ctx, s);
        }
    }

    fn record_cover(&self, ctx: &Context, cmd: vk::CommandBuffer, faces: Faces) {
        let g = gpu::groups(self.size, 8);
        for f in 0..6u32 {
            if faces.0 & (1 << f) != 0 {
                gpu::dispatch(
                    ctx,
                    cmd,
                    &self.cover,
                    self.cover_sets[f as usize],
                    &[f, self.size],
                    [g, g, 1],
                );
            }
        }
    }

    fn record_fill(&self, ctx: &Context, cmd: vk::CommandBuffer, faces: Faces) {
        let g = gpu::groups(self.size, 8);
        let levels = self.coverage.levels();
        for f in 0..6u32 {
            if faces.0 & (1 << f) != 0 {
                gpu::dispatch(
                    ctx,
                    cmd,
                    &self.fill,
                    self.fill_sets[f as usize],
                    &[f, self.size, levels],
                    [g, g, 1],
                );
            }
        }
    }
}

/// Records the capture of the submitted frame into `env` (the one `capture` was created with):
/// decode, projection over the frame's face rectangles, the coverage pyramid of the faces it
/// touched, and the push-pull fill of level 0 of every face that changed. Returns those faces:
/// the ones the frame touched, plus, when it touched any, the faces not yet completely seen
/// (their filled texels depend on the coverage pyramid). Their level 0 is left written (GENERAL)
/// for `render::record_lighting_update`, which rebuilds their MIP chains and the convolutions.
/// Records nothing and returns no face without a submitted frame.
pub fn record_capture(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    capture: &mut Capture,
    env: &Environment,
) -> Faces {
    let Some(pending) = capture.pending.take() else {
        return Faces::NONE;
    };
    let Some([decode_set, project_set]) = capture.frame_sets else {
        return Faces::NONE;
    };
    let range = gpu::full_range(&capture.decoded);
    gpu::image_barrier(
        ctx,
        cmd,
        capture.decoded.handle,
        range,
        state::UNDEFINED,
        GENERAL_RW,
    );
    gpu::dispatch(
        ctx,
        cmd,
        &capture.decode,
        decode_set,
        &[0u32; 0],
        [
            gpu::groups(pending.width, 8),
            gpu::groups(pending.height, 8),
            1,
        ],
    );
    // The decoded frame, and the previous frame's accumulation writes, before the projection.
    gpu::compute_barrier(ctx, cmd);
    let mut touched = 0u8;
    for r in &pending.rects {
        let push = [r.face, r.x0, r.y0, r.x1, r.y1, capture.size, pending.taps];
        gpu::dispatch(
            ctx,
            cmd,
            &capture.project,
            project_set,
            &push,
            [gpu::groups(r.x1 - r.x0, 8), gpu::groups(r.y1 - r.y0, 8), 1],
        );
        touched |= 1 << r.face;
    }
    capture.counters_pending = true;
    // The decoded frame stays readable for the forward pass (the AR background).
    gpu::image_barrier(
        ctx,
        cmd,
        capture.decoded.handle,
        range,
        GENERAL_RW,
        state::SAMPLED,
    );
    let touched = Faces(touched);
    if touched.is_empty() {
        return Faces::NONE;
    }
    gpu::compute_barrier(ctx, cmd);
    for f in 0..6 {
        if touched.0 & (1 << f) != 0 {
            gpu::image_barrier(
                ctx,
                cmd,
                capture.coverage.cube.handle,
                face_range(&capture.coverage.cube, f),
                state::SAMPLED,
                state::COMPUTE_WRITE,
            );
        }
    }
    capture.record_cover(ctx, cmd, touched);
    environment::record_mip_update(ctx, cmd, &capture.coverage, touched);
    let changed = Faces(touched.0 | (!capture.complete_faces().0 & 0x3f));
    for f in 0..6 {
        if changed.0 & (1 << f) != 0 {
            gpu::image_barrier(
                ctx,
                cmd,
                env.cube.handle,
                face_range(&env.cube, f),
                state::SAMPLED,
                state::COMPUTE_WRITE,
            );
        }
    }
    capture.record_fill(ctx, cmd, changed);
    changed
}

/// Runs `capture_probe.comp`: camera.glsl's projection of `dirs` for `camera`, as (pixel x, pixel
/// y, 1 if in front and unfolded else 0).
pub fn probe_projection(
    ctx: &Context,
    camera: &FrameCamera,
    dirs: &[DVec3],
) -> Result<Vec<[f32; 4]>> {
    let desc = FrameDesc::rgba8(camera.width, camera.height);
    let params = CaptureParams::new(&desc, camera, &CaptureSettings::default(), [0; 3]);
    let ubo = gpu::create_buffer_with_data(
        ctx,
        std::slice::from_ref(&params),
        vk::BufferUsageFlags::UNIFORM_BUFFER,
        "capture probe params",
    )?;
    let queries: Vec<[f32; 4]> = dirs
        .iter()
        .map(|d| [d.x as f32, d.y as f32, d.z as f32, 0.0])
        .collect();
    let push = [queries.len() as u32];
    let r = gpu::run_queries_with_uniform(
        ctx,
        shaders::CAPTURE_PROBE_COMP,
        "capture_probe",
        ubo.handle,
        &queries,
        &push,
    );
    gpu::destroy_buffer(ctx, ubo);
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn yuv(w: u32, h: u32, ys: u32, cs: u32, cp: u32) -> FrameDesc {
        FrameDesc {
            width: w,
            height: h,
            layout: PixelLayout::Yuv420 {
                y: PlaneLayout {
                    row_stride: ys,
                    pixel_stride: 1,
                },
                u: PlaneLayout {
                    row_stride: cs,
                    pixel_stride: cp,
                },
                v: PlaneLayout {
                    row_stride: cs,
                    pixel_stride: cp,
                },
                range: YuvRange::Full,
            },
        }
    }

    #[test]
    fn plane_lengths_and_layout_names() {
        // 5x3 NV21 with 8-byte rows: chroma 3x2, interleaved.
        let d = yuv(5, 3, 8, 8, 2);
        assert_eq!(
            d.required_plane_lengths(),
            vec![2 * 8 + 5, 8 + 2 * 2 + 1, 8 + 5]
        );
        let y = vec![0u8; 21];
        let vu = [0u8; 14];
        let planes: [&[u8]; 3] = [&y, &vu[1..], &vu[..13]];
        assert_eq!(d.yuv_name(&planes), "NV21");
        d.validate("nv21", &planes).unwrap();
        let planes: [&[u8]; 3] = [&y, &vu[..13], &vu[1..]];
        assert_eq!(d.yuv_name(&planes), "NV12");
        let i420 = yuv(5, 3, 5, 3, 1);
        let buf = [0u8; 15 + 6 + 6];
        let planes: [&[u8]; 3] = [&buf[..15], &buf[15..21], &buf[21..]];
        assert_eq!(i420.yuv_name(&planes), "I420");
        i420.validate("i420", &planes).unwrap();
    }

    #[test]
    fn bad_frames_are_named() {
        let d = yuv(6, 4, 6, 3, 1);
        let y = vec![0u8; 24];
        let c = vec![0u8; 6];
        let short = vec![0u8; 5];
        let e = d.validate("frame 3", &[&y, &c, &short]).unwrap_err();
        assert!(e.to_string().contains("frame 3") && e.to_string().contains("plane V"));
        let e = d.validate("frame 3", &[&y, &c]).unwrap_err();
        assert!(e.to_string().contains("3 plane(s), 2 were given"), "{e}");
        let narrow = yuv(6, 4, 5, 3, 1);
        let e = narrow.validate("f", &[&y, &c, &c]).unwrap_err();
        assert!(e.to_string().contains("row stride 5"), "{e}");
        let e = FrameDesc::rgba8(0, 4).validate("f", &[&y]).unwrap_err();
        assert!(e.to_string().contains("0x4"), "{e}");
    }

    #[test]
    fn panotools_orientation_known_answers() {
        let fwd = |q: DQuat| q * DVec3::Z;
        let near = |a: DVec3, b: DVec3| (a - b).length() < 1e-12;
        assert!(near(fwd(world_from_panotools(0.0, 0.0, 0.0)), DVec3::NEG_Z));
        // Yaw 90: looking right (+X); pitch 90: looking up.
        assert!(near(fwd(world_from_panotools(90.0, 0.0, 0.0)), DVec3::X));
        assert!(near(fwd(world_from_panotools(0.0, 90.0, 0.0)), DVec3::Y));
        // Camera down (+y) is world down at zero angles.
        assert!(near(
            world_from_panotools(0.0, 0.0, 0.0) * DVec3::Y,
            DVec3::NEG_Y
        ));
    }

    #[test]
    fn projection_centre_and_distortion() {
        let cam = FrameCamera {
            width: 640,
            height: 480,
            intrinsics: Intrinsics::from_hfov(640, 480, 90.0, DVec2::ZERO),
            distortion: PanoToolsRadial {
                a: 0.0,
                b: -0.01,
                c: 0.0,
            },
            world_from_camera: world_from_panotools(0.0, 0.0, 0.0),
            exposure: Exposure::REFERENCE,
            response: Response::Srgb,
            white_balance: [1.0; 3],
        };
        let p = cam.project(DVec3::NEG_Z).unwrap();
        assert!((p - DVec2::new(320.0, 240.0)).length() < 1e-9);
        assert!(cam.project(DVec3::Z).is_none());
        // 45 degrees right: ideal x = fx = 320 from the centre, r = 320/240; distorted by scale(r).
        let p = cam.project(DVec3::new(1.0, 0.0, -1.0)).unwrap();
        let r = 320.0 / 240.0;
        let s = -0.01 * r * r + 1.01;
        assert!((p.x - (320.0 + 320.0 * s)).abs() < 1e-9, "{p}");
    }
}
