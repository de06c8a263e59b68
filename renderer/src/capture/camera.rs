//! The camera model of a frame (intrinsics, PanoTools radial distortion, orientation, exposure,
//! and the photometric model of response.rs) and which cube texels a frame can touch.

use super::{Response, Vignetting};
use anyhow::{bail, Result};
use glam::{DMat3, DQuat, DVec2, DVec3};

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
    /// The lens's radial fall-off, divided out after linearisation.
    pub vignetting: Vignetting,
}

impl FrameCamera {
    /// An ideal camera: no distortion, the reference exposure, the sRGB response, no white
    /// balance, no vignetting. Fields are public: set what differs.
    pub fn ideal(
        width: u32,
        height: u32,
        intrinsics: Intrinsics,
        world_from_camera: DQuat,
    ) -> Self {
        FrameCamera {
            width,
            height,
            intrinsics,
            distortion: PanoToolsRadial::default(),
            world_from_camera,
            exposure: Exposure::REFERENCE,
            response: Response::Srgb,
            white_balance: [1.0; 3],
            vignetting: Vignetting::NONE,
        }
    }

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
        self.response.validate(name)?;
        self.vignetting.validate(self.width, self.height, name)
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

// ---------------------------------------------------------------------------------------------
// Which cube texels a frame can touch

pub use crate::environment::FaceRect;

/// Grid cells per face side of [`face_rects`].
const RECT_GRID: u32 = 32;

/// How much larger than its rows' spans a band of [`face_rects`] may be.
const BAND_SLACK: f64 = 1.15;

/// The part of each face a frame can touch, conservatively, as rectangles that do not overlap: the
/// face is sampled on a (RECT_GRID + 1)² grid of directions (and the frame's border is sampled
/// back onto the faces), every grid cell with a corner inside the frame is kept, each row of cells
/// takes the span of its kept cells and its neighbour rows', grown by one cell, and consecutive
/// texel rows are bands while a band's rectangle is within `BAND_SLACK` of their spans (the
/// frame's footprint on a face is a quadrilateral, rolled with the phone). At 640×480 into 256²
/// faces along the scan path: 43 648 texels a frame, against 53 248 for one bounding box per face
/// on a 16×16 grid (`arlight bench capture`). Faces the frame cannot see get no rectangle.
pub fn face_rects(camera: &FrameCamera, size: u32) -> Vec<FaceRect> {
    let g = RECT_GRID as usize;
    let mut marked = [[false; RECT_GRID as usize * RECT_GRID as usize]; 6];
    for (face, cells) in marked.iter_mut().enumerate() {
        for j in 0..=g {
            for i in 0..=g {
                let dir =
                    crate::directions::cube_dir(face, i as f64 / g as f64, j as f64 / g as f64);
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
            let (face, s, tt) = crate::directions::dir_to_cube(dir);
            let ci = ((s * g as f64) as usize).min(g - 1);
            let cj = ((tt * g as f64) as usize).min(g - 1);
            marked[face][cj * g + ci] = true;
        }
    }
    let n = size as usize;
    let mut rects = Vec::new();
    for (face, cells) in marked.iter().enumerate() {
        // Each row's span of kept cells, grown by one cell sideways.
        let span = |j: usize| {
            let row = &cells[j * g..(j + 1) * g];
            let lo = row.iter().position(|&c| c)?;
            let hi = g - row.iter().rev().position(|&c| c)?;
            Some((lo.saturating_sub(1), (hi + 1).min(g)))
        };
        let spans: Vec<Option<(usize, usize)>> = (0..g).map(span).collect();
        // Each texel row takes the spans of the cell rows it overlaps and of their neighbours (one
        // cell up and down), in texels rounded outwards (grid line k lies at texel k·size/g).
        let rows: Vec<Option<(usize, usize)>> = (0..n)
            .map(|y| {
                let (j0, j1) = (y * g / n, ((y + 1) * g).div_ceil(n).min(g));
                (j0.saturating_sub(1)..(j1 + 1).min(g))
                    .filter_map(|k| spans[k])
                    .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
                    .map(|(lo, hi)| (lo * n / g, (hi * n).div_ceil(g)))
            })
            .collect();
        // Consecutive rows merge into one rectangle while it stays within BAND_SLACK of the rows'
        // own area: one dispatch per band, each texel in at most one band.
        // The band being grown, and its rows' own area.
        let mut band: Option<(FaceRect, u64)> = None;
        for (y, row) in rows.iter().enumerate() {
            let Some((lo, hi)) = *row else {
                rects.extend(band.take().map(|b| b.0));
                continue;
            };
            let this = FaceRect {
                face: face as u32,
                x0: lo as u32,
                y0: y as u32,
                x1: hi as u32,
                y1: y as u32 + 1,
            };
            band = Some(match band {
                None => (this, this.texels()),
                Some((b, area)) => {
                    let grown = FaceRect {
                        x0: b.x0.min(this.x0),
                        x1: b.x1.max(this.x1),
                        y1: this.y1,
                        ..b
                    };
                    let area = area + this.texels();
                    if grown.texels() as f64 <= BAND_SLACK * area as f64 {
                        (grown, area)
                    } else {
                        rects.push(b);
                        (this, this.texels())
                    }
                }
            });
        }
        rects.extend(band.map(|b| b.0));
    }
    rects
}

/// How many reductions of the frame (0, 1: 2x, 2: 2x and 4x) a texel of `size`² faces can use:
/// capture_project.comp samples the 2x one from `2 × CAPTURE_LEVEL_PIXELS` of the frame's pixels
/// across a texel and the 4x one from twice that. Counted at the largest texel (at a face's
/// centre: 2·atan(1/size), 4/π of the mean 90° / size) where the frame's pixels are densest (its
/// corners: along the radius a pinhole puts f / cos²θ pixels per radian there). The lens's
/// distortion, the principal point's offset and fy beyond fx are not counted: the projection caps
/// its level at what the decode wrote (`ProjectPush::max_level`), so an underestimate only keeps
/// some texels on a finer level. Fewer levels, fewer writes for the decode (without any, the
/// reductions were 5/16 more of its writes for no texel at 640×480 into 256² faces) and fewer
/// images for the projection to choose from (lavapipe runs every side of a divergent branch).
pub fn reduction_levels(camera: &FrameCamera, size: u32) -> u32 {
    let i = &camera.intrinsics;
    let corner = ((0.5 * camera.width as f64 / i.fx).powi(2)
        + (0.5 * camera.height as f64 / i.fy).powi(2))
    .sqrt();
    let density = i.fx * (1.0 + corner * corner);
    let across = density * 2.0 * (1.0 / size as f64).atan();
    let pixels = f64::from(crate::shaders::config::CAPTURE_LEVEL_PIXELS);
    // Two at most: the decode writes the 2x and 4x reductions, no more.
    if across >= 4.0 * pixels {
        2
    } else if across >= 2.0 * pixels {
        1
    } else {
        0
    }
}
