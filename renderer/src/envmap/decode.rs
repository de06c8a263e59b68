//! Opening an equirect file and decoding it, at its own size or already reduced.
//!
//! [`EquirectFile::open`] reads the header alone, so the caller can choose the sizes from what the
//! view needs before a texel is decoded; [`EquirectFile::decode`] then streams the texels (RGBE a
//! scanline at a time, EXR a block at a time) into the reduced map. Without that a large map was
//! decoded whole and reduced after: an 8192×4096 map is 400 MB of float texels, for a 640×360
//! view that uses a quarter of them.

use std::io::{BufRead, BufReader, Cursor, Read, Seek};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Result};

use super::rgbe::RgbeReader;
use super::Equirect;
use crate::directions;

/// The file formats of an equirect map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapFormat {
    /// Radiance RGBE, read by `rgbe.rs`.
    Hdr,
    /// OpenEXR, read by the `exr` crate (the decoder `image` wraps).
    Exr,
}

/// An equirect map's file, its header read: the size is known, no texel is decoded yet.
pub struct EquirectFile<'a> {
    pub name: String,
    pub format: MapFormat,
    pub width: usize,
    pub height: usize,
    /// EXR: where the data window starts in the display window (pixels are placed by it).
    exr_offset: (i64, i64),
    data: Data<'a>,
}

enum Data<'a> {
    Path(PathBuf),
    Bytes(&'a [u8]),
}

impl EquirectFile<'static> {
    /// Opens a `.hdr` or `.exr` map and reads its header. Every error message names the file.
    pub fn open(path: &Path) -> Result<EquirectFile<'static>> {
        let name = path.display().to_string();
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        // The extension first, so an unsupported file fails fast and clearly.
        let format = map_format(ext, &name)?;
        EquirectFile::with_data(Data::Path(path.to_path_buf()), name, format)
    }
}

impl<'a> EquirectFile<'a> {
    /// A map held in memory: `ext` ("hdr" or "exr", any case) names the format, `name` is used in
    /// messages and stored in [`Equirect::name`].
    pub fn from_bytes(bytes: &'a [u8], name: &str, ext: &str) -> Result<EquirectFile<'a>> {
        let format = map_format(ext, name)?;
        EquirectFile::with_data(Data::Bytes(bytes), name.to_string(), format)
    }

    fn with_data(data: Data<'a>, name: String, format: MapFormat) -> Result<EquirectFile<'a>> {
        let mut file = EquirectFile {
            name,
            format,
            width: 0,
            height: 0,
            exr_offset: (0, 0),
            data,
        };
        let reader = file.reader()?;
        (file.width, file.height) = match format {
            MapFormat::Hdr => {
                let r = RgbeReader::new(reader, &file.name)?;
                (r.width, r.height)
            }
            MapFormat::Exr => {
                let meta = exr::meta::MetaData::read_from_buffered(reader, false)
                    .map_err(|e| file.exr_error(e))?;
                let header = rgb_header(&meta.headers).ok_or_else(|| file.no_rgb())?;
                let display = header.shared_attributes.display_window;
                let offset = header.own_attributes.layer_position - display.position;
                file.exr_offset = (i64::from(offset.x()), i64::from(offset.y()));
                (display.size.width(), display.size.height())
            }
        };
        if file.width != 2 * file.height {
            bail!(
                "{}: a {}×{} image is not an equirectangular map (width must be 2×height)",
                file.name,
                file.width,
                file.height
            );
        }
        Ok(file)
    }

    /// The map reduced `factor`× in both dimensions while it is decoded (1: as it is). Each output
    /// texel is the solid-angle-weighted mean of its source block, summed as
    /// [`super::downsample_equirect`] of the whole map sums it (the same texels, for RGBE bit for
    /// bit: its scanlines arrive in order). Negative values are clamped to 0 and NaN or ±Inf texels are an error (module docs of
    /// `envmap`).
    pub fn decode(&self, factor: usize) -> Result<Equirect> {
        if factor == 0 || !self.width.is_multiple_of(factor) || !self.height.is_multiple_of(factor)
        {
            bail!(
                "{}: a reduction by {factor} does not divide {}x{}",
                self.name,
                self.width,
                self.height
            );
        }
        let sink = match self.format {
            MapFormat::Hdr => {
                let mut sink = Sink::new(self.width, self.height, factor);
                let mut r = RgbeReader::new(self.reader()?, &self.name)?;
                let mut row = vec![[0.0f32; 3]; self.width];
                for y in 0..self.height {
                    r.read_row(&mut row, &self.name)?;
                    for (x, t) in row.iter().enumerate() {
                        sink.add_decoded(y, x, *t);
                    }
                }
                sink
            }
            MapFormat::Exr => self.decode_exr(factor)?,
        };
        if sink.non_finite > 0 {
            bail!(
                "{}: {} texel(s) hold NaN or ±Inf; the map must be finite everywhere",
                self.name,
                sink.non_finite
            );
        }
        let name = if factor > 1 {
            format!("{} (reduced {factor}x on load)", self.name)
        } else {
            self.name.clone()
        };
        Ok(sink.finish(name))
    }

    fn decode_exr(&self, factor: usize) -> Result<Sink> {
        use exr::prelude::*;
        // As `image`'s decoder: the first RGB layer, its display window (pixels of the data
        // window outside it dropped, display pixels it does not cover black), alpha ignored.
        let (w, h, (dx, dy)) = (self.width, self.height, self.exr_offset);
        let image = read()
            .no_deep_data()
            .largest_resolution_level()
            .rgba_channels(
                move |_, _| Sink::new(w, h, factor),
                move |sink: &mut Sink, at: Vec2<usize>, (r, g, b, _a): (f32, f32, f32, f32)| {
                    let (x, y) = (at.x() as i64 + dx, at.y() as i64 + dy);
                    if (0..w as i64).contains(&x) && (0..h as i64).contains(&y) {
                        sink.add_decoded(y as usize, x as usize, [r, g, b]);
                    }
                },
            )
            .first_valid_layer()
            .all_attributes()
            .from_buffered(self.reader()?)
            .map_err(|e| self.exr_error(e))?;
        Ok(image.layer_data.channel_data.pixels)
    }

    /// A buffered reader from the start of the file.
    fn reader(&self) -> Result<Box<dyn ReadSeek + 'a>> {
        Ok(match &self.data {
            Data::Path(path) => {
                let file = std::fs::File::open(path)
                    .map_err(|e| anyhow!("{}: cannot read file: {e}", self.name))?;
                Box::new(BufReader::with_capacity(1 << 16, file))
            }
            Data::Bytes(bytes) => Box::new(Cursor::new(*bytes)),
        })
    }

    fn no_rgb(&self) -> anyhow::Error {
        anyhow!(
            "{}: cannot decode the OpenEXR file: it has no layer with R, G and B channels",
            self.name
        )
    }

    /// An `exr` error as one line naming the file; a compression the decoder does not implement
    /// gets a message that says so and how to fix the file.
    fn exr_error(&self, e: exr::error::Error) -> anyhow::Error {
        let text = e.to_string();
        let lower = text.to_ascii_lowercase();
        let unsupported = lower.contains("unimplemented")
            || lower.contains("not supported")
            || lower.contains("unsupported");
        if unsupported && lower.contains("compression") {
            let method = self.head().ok().and_then(|h| exr_compression(&h));
            return anyhow!(
                "{}: EXR compression {} is not supported by the exr decoder; \
                 re-save the file with ZIP, PIZ or no compression ({text})",
                self.name,
                method.unwrap_or("this")
            );
        }
        anyhow!(
            "{}: cannot decode the OpenEXR file (truncated or corrupt?): {text}",
            self.name
        )
    }

    /// The first 64 KiB of the file, where an EXR's header is.
    fn head(&self) -> Result<Vec<u8>> {
        let mut head = Vec::new();
        self.reader()?.take(1 << 16).read_to_end(&mut head)?;
        Ok(head)
    }
}

trait ReadSeek: BufRead + Seek {}
impl<T: BufRead + Seek> ReadSeek for T {}

/// The header `image` reads: the first flat one with R, G and B channels.
fn rgb_header(headers: &[exr::meta::header::Header]) -> Option<&exr::meta::header::Header> {
    headers.iter().find(|h| {
        !h.deep
            && ["R", "G", "B"]
                .iter()
                .all(|c| h.channels.find_index_of_channel(&(*c).into()).is_some())
    })
}

/// Where texels go: the map itself (factor 1), or float64 sums of radiance × solid angle per
/// output texel, added source texel by source texel in row-major order (the decoders and
/// [`super::downsample_equirect`] both reduce through it).
pub(super) struct Sink {
    width: usize,
    factor: usize,
    texels: Vec<[f32; 3]>,
    sums: Vec<[f64; 3]>,
    /// Exact solid angle of a texel of each source row.
    omegas: Vec<f64>,
    /// Decoded texels refused for holding NaN or ±Inf (`add_decoded`).
    non_finite: usize,
}

impl Sink {
    pub(super) fn new(width: usize, height: usize, factor: usize) -> Sink {
        let out = (width / factor) * (height / factor);
        let (texels, sums) = if factor == 1 {
            (vec![[0.0; 3]; out], Vec::new())
        } else {
            (Vec::new(), vec![[0.0; 3]; out])
        };
        Sink {
            width,
            factor,
            texels,
            sums,
            omegas: (0..height)
                .map(|row| directions::equirect_texel_solid_angle(width, height, row))
                .collect(),
            non_finite: 0,
        }
    }

    /// A texel from a file: NaN or ±Inf counted and left out, negative values clamped to 0.
    fn add_decoded(&mut self, row: usize, col: usize, t: [f32; 3]) {
        if !t.iter().all(|c| c.is_finite()) {
            self.non_finite += 1;
            return;
        }
        self.add(row, col, t.map(|c| c.max(0.0)));
    }

    pub(super) fn add(&mut self, row: usize, col: usize, t: [f32; 3]) {
        let k = self.factor;
        if k == 1 {
            self.texels[row * self.width + col] = t;
            return;
        }
        let omega = self.omegas[row];
        let sum = &mut self.sums[(row / k) * (self.width / k) + col / k];
        for (s, c) in sum.iter_mut().zip(t) {
            *s += f64::from(c) * omega;
        }
    }

    pub(super) fn finish(self, name: String) -> Equirect {
        let (k, width, height) = (self.factor, self.width / self.factor, self.omegas.len());
        if k == 1 {
            return Equirect {
                width,
                height,
                texels: self.texels,
                name,
            };
        }
        // The block's solid angle summed texel by texel.
        let band_omega: Vec<f64> = self
            .omegas
            .chunks_exact(k)
            .map(|rows| {
                let mut sum = 0.0;
                for omega in rows {
                    for _ in 0..k {
                        sum += omega;
                    }
                }
                sum
            })
            .collect();
        let texels = self
            .sums
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let omega = band_omega[i / width];
                s.map(|c| (c / omega) as f32)
            })
            .collect();
        Equirect {
            width,
            height: height / k,
            texels,
            name,
        }
    }
}

fn map_format(ext: &str, name: &str) -> Result<MapFormat> {
    match ext.to_ascii_lowercase().as_str() {
        "hdr" => Ok(MapFormat::Hdr),
        "exr" => Ok(MapFormat::Exr),
        ext => bail!(
            "{name}: unsupported extension {ext:?}: environment maps must be .hdr (Radiance RGBE) or .exr"
        ),
    }
}

/// The name of the `compression` attribute of an EXR's first header, for error messages.
/// OpenEXR file layout: magic 76 2f 31 01, 4 version bytes, then attributes as
/// `name\0 type\0 size:i32le value[size]` until an empty name.
pub(super) fn exr_compression(bytes: &[u8]) -> Option<&'static str> {
    const NAMES: [&str; 12] = [
        "NONE", "RLE", "ZIPS", "ZIP", "PIZ", "PXR24", "B44", "B44A", "DWAA", "DWAB", "HTJ2K256",
        "HTJ2K32",
    ];
    if bytes.get(0..4)? != [0x76, 0x2f, 0x31, 0x01] {
        return None;
    }
    fn cstr<'a>(bytes: &'a [u8], pos: &mut usize) -> Option<&'a [u8]> {
        let start = *pos;
        let len = bytes.get(start..)?.iter().position(|&b| b == 0)?;
        *pos = start + len + 1;
        Some(&bytes[start..start + len])
    }
    let mut pos = 8;
    loop {
        let attr = cstr(bytes, &mut pos)?;
        if attr.is_empty() {
            return None;
        }
        let _type = cstr(bytes, &mut pos)?;
        let size = i32::from_le_bytes(bytes.get(pos..pos + 4)?.try_into().ok()?);
        pos += 4;
        let size = usize::try_from(size).ok()?;
        if attr == b"compression" {
            return NAMES.get(*bytes.get(pos)? as usize).copied();
        }
        pos += size;
    }
}
