//! Android `AImage` planes (YUV_420_888) → the capture pass's frame description.
//!
//! An `AImage` of format YUV_420_888 has three planes: Y at full resolution with pixel stride 1,
//! then U (Cb) and V (Cr) at ceil(w/2) × ceil(h/2) with equal row and pixel strides (the NDK
//! guarantees both; `AImage_getPlaneRowStride` / `AImage_getPlanePixelStride`). The plane buffers
//! (`AImage_getPlaneData`) end at the last sample of their last row: the last row is not padded to
//! the row stride. Which classic layout the camera HAL chose shows in the chroma pixel stride and
//! in where the U and V buffers start: planar I420/YV12 (pixel stride 1) or semi-planar NV12/NV21
//! (pixel stride 2, one interleaved buffer handed over as two slices one byte apart).

use anyhow::{bail, Result};
use renderer::capture::{FrameDesc, PixelLayout, PlaneLayout, YuvRange};

/// One plane as the NDK reports it: its strides, its buffer's length and the buffer's address
/// (only compared, never dereferenced: it tells which chroma plane comes first in memory).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AndroidPlane {
    pub row_stride: i32,
    pub pixel_stride: i32,
    pub len: usize,
    pub addr: usize,
}

impl AndroidPlane {
    /// The plane of a real buffer.
    pub fn of(data: &[u8], row_stride: i32, pixel_stride: i32) -> AndroidPlane {
        AndroidPlane {
            row_stride,
            pixel_stride,
            len: data.len(),
            addr: data.as_ptr() as usize,
        }
    }
}

/// The classic layout a YUV_420_888 frame happens to be in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChromaLayout {
    /// Planar, U plane before V plane (pixel stride 1).
    I420,
    /// Planar, V plane before U plane (pixel stride 1).
    Yv12,
    /// Semi-planar, interleaved U V U V … (V starts one byte after U).
    Nv12,
    /// Semi-planar, interleaved V U V U … (U starts one byte after V): most Android cameras.
    Nv21,
    /// Any other stride/address combination YUV_420_888 allows (still described exactly).
    Other,
}

impl ChromaLayout {
    /// The same names `renderer::capture::FrameDesc::yuv_name` uses.
    pub fn name(self) -> &'static str {
        match self {
            ChromaLayout::I420 => "I420",
            ChromaLayout::Yv12 => "YV12",
            ChromaLayout::Nv12 => "NV12",
            ChromaLayout::Nv21 => "NV21",
            ChromaLayout::Other => "YUV_420_888",
        }
    }
}

/// Which classic layout the chroma planes are in, from their pixel strides and addresses.
pub fn chroma_layout(u: &AndroidPlane, v: &AndroidPlane) -> ChromaLayout {
    let disjoint = |a: &AndroidPlane, b: &AndroidPlane| a.addr + a.len <= b.addr;
    match (u.pixel_stride, v.pixel_stride) {
        (1, 1) if disjoint(u, v) => ChromaLayout::I420,
        (1, 1) if disjoint(v, u) => ChromaLayout::Yv12,
        (2, 2) if v.addr == u.addr + 1 => ChromaLayout::Nv12,
        (2, 2) if u.addr == v.addr + 1 => ChromaLayout::Nv21,
        _ => ChromaLayout::Other,
    }
}

/// The capture pass's description of a YUV_420_888 frame of `width` × `height` with `planes`
/// [Y, U, V]: every stride copied as the NDK reports it, full-range BT.601 (what Android cameras
/// deliver in YUV_420_888). Fails, naming the plane, on anything the capture pass could not read
/// safely: a wrong plane count, non-positive sizes or strides, a Y pixel stride other than 1, U and
/// V strides that differ (YUV_420_888 forbids it), a row stride shorter than a row, a buffer
/// shorter than its last sample.
pub fn frame_desc(
    width: i32,
    height: i32,
    planes: &[AndroidPlane],
) -> Result<(FrameDesc, ChromaLayout)> {
    if planes.len() != 3 {
        bail!(
            "a YUV_420_888 image has 3 planes, this one has {}",
            planes.len()
        );
    }
    if width <= 0 || height <= 0 {
        bail!("image size {width}x{height} is not positive");
    }
    for (name, p) in ["Y", "U", "V"].iter().zip(planes) {
        if p.row_stride <= 0 || p.pixel_stride <= 0 {
            bail!(
                "plane {name}: row stride {} and pixel stride {} must be positive",
                p.row_stride,
                p.pixel_stride
            );
        }
    }
    let (y, u, v) = (&planes[0], &planes[1], &planes[2]);
    if y.pixel_stride != 1 {
        bail!(
            "plane Y: pixel stride {} (YUV_420_888 guarantees 1)",
            y.pixel_stride
        );
    }
    if u.row_stride != v.row_stride || u.pixel_stride != v.pixel_stride {
        bail!(
            "planes U and V have different strides (row {} / {}, pixel {} / {}); YUV_420_888 \
             guarantees equal ones",
            u.row_stride,
            v.row_stride,
            u.pixel_stride,
            v.pixel_stride
        );
    }
    let layout = |p: &AndroidPlane| PlaneLayout {
        row_stride: p.row_stride as u32,
        pixel_stride: p.pixel_stride as u32,
    };
    let desc = FrameDesc {
        width: width as u32,
        height: height as u32,
        layout: PixelLayout::Yuv420 {
            y: layout(y),
            u: layout(u),
            v: layout(v),
            range: YuvRange::Full,
        },
    };
    for ((name, _, cols, _, bytes), l) in desc.planes().into_iter().zip(planes) {
        let row = (cols as u64 - 1) * l.pixel_stride as u64 + bytes as u64;
        if (l.row_stride as u64) < row {
            bail!(
                "plane {name}: row stride {} is shorter than a row of {cols} samples at pixel \
                 stride {} ({row} bytes)",
                l.row_stride,
                l.pixel_stride
            );
        }
    }
    for (((name, ..), need), p) in desc
        .planes()
        .into_iter()
        .zip(desc.required_plane_lengths())
        .zip(planes)
    {
        if (p.len as u64) < need {
            bail!(
                "plane {name}: buffer of {} bytes, a {width}x{height} frame with these strides \
                 needs {need}",
                p.len
            );
        }
    }
    Ok((desc, chroma_layout(u, v)))
}

/// The YUV_420_888 output size to stream: the capture pass needs coverage, not resolution. Among
/// the sizes (`ACAMERA_SCALER_AVAILABLE_STREAM_CONFIGURATIONS`, outputs of YUV_420_888) with the
/// active array's aspect ratio (within 1%: no field of view cropped away), the smallest at least
/// `min_width` wide, else the largest of them; with no size of that aspect, the one closest in
/// pixel count to `min_width` at the array's aspect.
pub fn choose_stream_size(
    sizes: &[(i32, i32)],
    active_array: (i32, i32),
    min_width: i32,
) -> Option<(i32, i32)> {
    let sizes: Vec<(i32, i32)> = sizes
        .iter()
        .copied()
        .filter(|&(w, h)| w > 0 && h > 0)
        .collect();
    let aspect = active_array.0 as f64 / active_array.1.max(1) as f64;
    let same: Vec<(i32, i32)> = sizes
        .iter()
        .copied()
        .filter(|&(w, h)| ((w as f64 / h as f64) / aspect - 1.0).abs() < 0.01)
        .collect();
    let area = |s: &(i32, i32)| s.0 as i64 * s.1 as i64;
    if !same.is_empty() {
        return same
            .iter()
            .filter(|s| s.0 >= min_width)
            .min_by_key(|s| area(s))
            .or_else(|| same.iter().max_by_key(|s| area(s)))
            .copied();
    }
    let target = min_width as f64 * min_width as f64 / aspect;
    sizes
        .iter()
        .min_by(|a, b| {
            let da = (area(a) as f64 - target).abs();
            let db = (area(b) as f64 - target).abs();
            da.total_cmp(&db)
        })
        .copied()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(row_stride: i32, pixel_stride: i32, len: usize, addr: usize) -> AndroidPlane {
        AndroidPlane {
            row_stride,
            pixel_stride,
            len,
            addr,
        }
    }

    fn strides(desc: &FrameDesc) -> [(u32, u32); 3] {
        let PixelLayout::Yuv420 { y, u, v, range } = desc.layout else {
            panic!("not YUV");
        };
        assert_eq!(range, YuvRange::Full);
        [y, u, v].map(|p| (p.row_stride, p.pixel_stride))
    }

    #[test]
    fn tight_i420() {
        let (w, h) = (640, 480);
        let y = plane(640, 1, 640 * 480, 0x1000_0000);
        let u = plane(320, 1, 320 * 240, 0x2000_0000);
        let v = plane(320, 1, 320 * 240, 0x2000_0000 + 320 * 240);
        let (desc, layout) = frame_desc(w, h, &[y, u, v]).unwrap();
        assert_eq!(layout, ChromaLayout::I420);
        assert_eq!((desc.width, desc.height), (640, 480));
        assert_eq!(strides(&desc), [(640, 1), (320, 1), (320, 1)]);
        assert_eq!(desc.chroma_size(), (320, 240));
        // YV12: the same planes with V first.
        let v = plane(320, 1, 320 * 240, 0x2000_0000);
        let u = plane(320, 1, 320 * 240, 0x2000_0000 + 320 * 240);
        assert_eq!(frame_desc(w, h, &[y, u, v]).unwrap().1, ChromaLayout::Yv12);
    }

    #[test]
    fn nv21_with_padded_rows_as_qualcomm_delivers() {
        // 1280x720, rows padded to 1536 bytes, chroma interleaved V U, each chroma slice
        // ending at its last sample: (360-1)*1536 + (640-1)*2 + 1 bytes.
        let (w, h) = (1280, 720);
        let clen = 359 * 1536 + 639 * 2 + 1;
        let y = plane(1536, 1, 719 * 1536 + 1280, 0x7000_0000);
        let v = plane(1536, 2, clen, 0x7100_0000);
        let u = plane(1536, 2, clen, 0x7100_0001);
        let (desc, layout) = frame_desc(w, h, &[y, u, v]).unwrap();
        assert_eq!(layout, ChromaLayout::Nv21);
        assert_eq!(strides(&desc), [(1536, 1), (1536, 2), (1536, 2)]);
        assert_eq!(
            desc.required_plane_lengths(),
            vec![719 * 1536 + 1280, clen as u64, clen as u64]
        );
        // NV12 is the same with U first.
        let u = plane(1536, 2, clen, 0x7100_0000);
        let v = plane(1536, 2, clen, 0x7100_0001);
        assert_eq!(frame_desc(w, h, &[y, u, v]).unwrap().1, ChromaLayout::Nv12);
        // Pixel stride 2 in two separate buffers: described exactly, named generically.
        let v = plane(1536, 2, clen, 0x7200_0000);
        assert_eq!(frame_desc(w, h, &[y, u, v]).unwrap().1, ChromaLayout::Other);
    }

    #[test]
    fn odd_width_and_height() {
        // 641x481: chroma is ceil(641/2) x ceil(481/2) = 321 x 241.
        let (w, h) = (641, 481);
        let y = plane(704, 1, 480 * 704 + 641, 0x100);
        let clen = 240 * 704 + 320 * 2 + 1;
        let v = plane(704, 2, clen, 0x100_000);
        let u = plane(704, 2, clen, 0x100_001);
        let (desc, layout) = frame_desc(w, h, &[y, u, v]).unwrap();
        assert_eq!(desc.chroma_size(), (321, 241));
        assert_eq!(layout, ChromaLayout::Nv21);
        // One byte short of the last chroma sample is refused, naming the plane.
        let short = plane(704, 2, clen - 1, 0x100_001);
        let e = frame_desc(w, h, &[y, short, v]).unwrap_err().to_string();
        assert!(
            e.contains("plane U") && e.contains(&clen.to_string()),
            "{e}"
        );
        // Planar odd width: chroma rows of 321 bytes.
        let u = plane(321, 1, 240 * 321 + 321, 0x200_000);
        let v = plane(321, 1, 240 * 321 + 321, 0x300_000);
        assert!(frame_desc(w, h, &[y, u, v]).is_ok());
        let u = plane(320, 1, 241 * 320, 0x200_000);
        let v = plane(320, 1, 241 * 320, 0x300_000);
        let e = frame_desc(w, h, &[y, u, v]).unwrap_err().to_string();
        assert!(e.contains("plane U") && e.contains("row stride 320"), "{e}");
    }

    #[test]
    fn refusals_name_the_problem() {
        let y = plane(64, 1, 64 * 64, 0);
        let c = plane(32, 1, 32 * 32, 1 << 20);
        let c2 = plane(32, 1, 32 * 32, 2 << 20);
        assert!(frame_desc(64, 64, &[y, c])
            .unwrap_err()
            .to_string()
            .contains("3 planes"));
        assert!(frame_desc(0, 64, &[y, c, c2]).is_err());
        let y2 = plane(128, 2, 128 * 64, 0);
        assert!(frame_desc(64, 64, &[y2, c, c2])
            .unwrap_err()
            .to_string()
            .contains("plane Y: pixel stride 2"));
        let c3 = plane(64, 2, 64 * 32, 3 << 20);
        assert!(frame_desc(64, 64, &[y, c, c3])
            .unwrap_err()
            .to_string()
            .contains("different strides"));
        let bad = plane(0, 1, 10, 0);
        assert!(frame_desc(64, 64, &[bad, c, c2])
            .unwrap_err()
            .to_string()
            .contains("must be positive"));
        let y_short = plane(64, 1, 64 * 64 - 1, 0);
        assert!(frame_desc(64, 64, &[y_short, c, c2])
            .unwrap_err()
            .to_string()
            .contains("plane Y"));
    }

    /// Real buffers: the description must pass the renderer's own validation of the same slices,
    /// and the renderer's layout name must agree with ours.
    #[test]
    fn agrees_with_the_renderer_on_real_buffers() {
        let (w, h, rs) = (333usize, 201usize, 384usize);
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        let y = vec![16u8; (h - 1) * rs + w];
        // One interleaved VU buffer; V starts at 0 and U at 1, each slice ends at its last sample.
        let vu = vec![128u8; (ch - 1) * rs + (cw - 1) * 2 + 2];
        let v = &vu[..vu.len() - 1];
        let u = &vu[1..];
        let planes = [
            AndroidPlane::of(&y, rs as i32, 1),
            AndroidPlane::of(u, rs as i32, 2),
            AndroidPlane::of(v, rs as i32, 2),
        ];
        let (desc, layout) = frame_desc(w as i32, h as i32, &planes).unwrap();
        let slices: [&[u8]; 3] = [&y, u, v];
        desc.validate("test frame", &slices).unwrap();
        assert_eq!(layout, ChromaLayout::Nv21);
        assert_eq!(desc.yuv_name(&slices), layout.name());
    }

    #[test]
    fn stream_size_choice() {
        let sizes = [
            (4032, 3024),
            (1920, 1080),
            (1280, 960),
            (640, 480),
            (320, 240),
            (1280, 720),
        ];
        // 4:3 array: the smallest 4:3 size at least 640 wide.
        assert_eq!(
            choose_stream_size(&sizes, (4032, 3024), 640),
            Some((640, 480))
        );
        assert_eq!(
            choose_stream_size(&sizes, (4032, 3024), 700),
            Some((1280, 960))
        );
        // Wider than anything: the largest of that aspect.
        assert_eq!(
            choose_stream_size(&sizes, (4032, 3024), 5000),
            Some((4032, 3024))
        );
        // 16:9 array.
        assert_eq!(
            choose_stream_size(&sizes, (4000, 2250), 640),
            Some((1280, 720))
        );
        // No size of the array's aspect: closest pixel count to 640 wide at that aspect.
        assert_eq!(
            choose_stream_size(&[(1920, 1080), (352, 288)], (3000, 3000), 640),
            Some((352, 288))
        );
        assert_eq!(choose_stream_size(&[], (4032, 3024), 640), None);
        assert_eq!(choose_stream_size(&[(0, 0)], (4032, 3024), 640), None);
    }
}
