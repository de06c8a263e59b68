//! Radiance RGBE (`.hdr`) read one scanline at a time, so a large map can be reduced while it is
//! decoded instead of after (`decode.rs`).
//!
//! The format (Greg Ward, "Real Pixels", Graphics Gems II, and Radiance's `color.c`): a header of
//! text lines from `#?` to an empty line (`FORMAT=32-bit_rle_rgbe`; `#` comments), a resolution
//! line, then `height` scanlines of `width` pixels of four bytes (r, g, b, shared exponent e). A
//! scanline is either flat pixels, where a pixel (1, 1, 1, n) repeats the previous one n times
//! (consecutive markers shift n by 8 bits: the "old" run-length encoding), or, for widths 8..=32767,
//! the "new" encoding: the marker (2, 2, width >> 8, width & 255), then each of the four components
//! as runs (a count byte over 128: one value repeated count − 128 times; otherwise that many
//! literal values).
//!
//! A pixel's value is (r, g, b) · 2^(e − 136) with e = 0 meaning black: exactly what the `image`
//! crate's decoder produces, so the two agree bit for bit (tested on every shipped map). Like it
//! (and like most tools), the header's `EXPOSURE` is not applied: the stored values are taken as
//! the radiance. Only the standard orientation `-Y height +X width` (row 0 at the top, left to
//! right) is read; any other is refused, naming it.

use std::io::BufRead;

use anyhow::{anyhow, bail, Result};

/// A scanline reader over the pixels of a Radiance file, positioned after its header.
pub struct RgbeReader<R> {
    r: R,
    pub width: usize,
    pub height: usize,
    /// Scanlines read so far.
    rows_read: usize,
    pixels: Vec<[u8; 4]>,
}

/// The linear value of one RGBE pixel: (r, g, b) · 2^(e − 136), e = 0 black.
///
/// 2^(e − 128) is built from its bits (for e = 1 as the subnormal 2^-127, which f32's normal
/// exponents 1..=254 cannot write), then scaled by 1/256: the same operations as `image`'s
/// `Rgbe8Pixel::to_hdr`, so the same f32 results.
pub fn rgbe_to_linear(p: [u8; 4]) -> [f32; 3] {
    let e = u32::from(p[3]);
    let scale = f32::from_bits(if e > 1 { (e - 1) << 23 } else { e << 22 }) * (1.0 / 256.0);
    [
        scale * f32::from(p[0]),
        scale * f32::from(p[1]),
        scale * f32::from(p[2]),
    ]
}

/// The RGBE pixel whose value is exactly `t`, if there is one: a texel decoded from a `.hdr` has
/// one (the exponent that puts the largest channel in 128..=255 leaves every channel an integer,
/// since the file's exponent is at least that one); a mean of texels or an EXR value usually has
/// not. Checked by decoding the result, so `None` is never a wrong answer, only a lost saving.
pub fn linear_to_rgbe_exact(t: [f32; 3]) -> Option<[u8; 4]> {
    let max = t[0].max(t[1]).max(t[2]);
    if t == [0.0; 3] {
        return Some([0; 4]);
    }
    if !(max > 0.0 && max.is_finite()) || t.iter().any(|c| *c < 0.0) {
        return None;
    }
    // max = f · 2^x with f in [1, 2): e − 136 = x − 7 puts max / 2^(e − 136) in [128, 256). For a
    // normal f32 x is its biased exponent − 127; a subnormal max (values under 2^-126) takes the
    // slow way.
    let biased = (max.to_bits() >> 23) & 0xff;
    let e = if biased == 0 {
        (f64::from(max).log2().floor() as i64 + 129).max(1) as u32
    } else {
        biased + 2
    };
    if e > 255 {
        return None;
    }
    // 2^(136 − e) exactly, as f64 bits; each channel times it, exact in f64.
    let inverse = f64::from_bits(((136 - e as i64 + 1023) as u64) << 52);
    let mut p = [0u8; 4];
    for (m, c) in p.iter_mut().zip(t) {
        let v = f64::from(c) * inverse;
        *m = v as u8;
        if f64::from(*m) != v {
            return None;
        }
    }
    p[3] = e as u8;
    (rgbe_to_linear(p) == t).then_some(p)
}

/// The widest scanline the new run-length encoding can describe (its width is 15 bits).
const NEW_RLE_MAX_WIDTH: usize = 0x7fff;

impl<R: BufRead> RgbeReader<R> {
    /// Reads the header and the resolution line. `name` is for messages.
    pub fn new(mut r: R, name: &str) -> Result<RgbeReader<R>> {
        let first = read_line(&mut r, name)?;
        if !first.starts_with(b"#?") {
            bail!("{name}: not a Radiance HDR file (it does not start with \"#?\")");
        }
        loop {
            let line = read_line(&mut r, name)?;
            if line.is_empty() {
                break;
            }
            let text = String::from_utf8_lossy(&line);
            if let Some(format) = text.strip_prefix("FORMAT=") {
                if format.trim() != "32-bit_rle_rgbe" {
                    bail!(
                        "{name}: Radiance FORMAT {:?} is not supported (only 32-bit_rle_rgbe, RGB)",
                        format.trim()
                    );
                }
            }
        }
        let resolution = read_line(&mut r, name)?;
        let text = String::from_utf8_lossy(&resolution);
        let fields: Vec<&str> = text.split_whitespace().collect();
        let (height, width) = match fields.as_slice() {
            ["-Y", h, "+X", w] => match (h.parse::<usize>(), w.parse::<usize>()) {
                (Ok(h), Ok(w)) => (h, w),
                _ => bail!("{name}: unreadable resolution line {text:?}"),
            },
            [a, _, b, _] if a.len() == 2 && b.len() == 2 => bail!(
                "{name}: orientation \"{a} {b}\" is not supported (only \"-Y height +X width\", \
                 row 0 at the top)"
            ),
            _ => bail!("{name}: unreadable resolution line {text:?}"),
        };
        if width == 0 || height == 0 || width.checked_mul(height).is_none() {
            bail!("{name}: a {width}x{height} image holds no pixels");
        }
        Ok(RgbeReader {
            r,
            width,
            height,
            rows_read: 0,
            pixels: vec![[0; 4]; width],
        })
    }

    /// Decodes the next scanline into `out` (`width` linear texels). `name` is for messages.
    pub fn read_row(&mut self, out: &mut [[f32; 3]], name: &str) -> Result<()> {
        assert_eq!(
            out.len(),
            self.width,
            "read_row: a buffer of the image's width"
        );
        let row = self.rows_read;
        if row >= self.height {
            bail!("{name}: read past the last of {} scanlines", self.height);
        }
        self.read_pixels()
            .map_err(|e| anyhow!("{name}: scanline {row} of {}: {e}", self.height))?;
        for (dst, p) in out.iter_mut().zip(&self.pixels) {
            *dst = rgbe_to_linear(*p);
        }
        self.rows_read += 1;
        Ok(())
    }

    fn read_pixels(&mut self) -> Result<()> {
        let width = self.width;
        let first = read4(&mut self.r)?;
        let new_rle = (8..=NEW_RLE_MAX_WIDTH).contains(&width)
            && first[0] == 2
            && first[1] == 2
            && first[2] < 128;
        if new_rle {
            let encoded = usize::from(first[2]) << 8 | usize::from(first[3]);
            if encoded != width {
                bail!("its run-length header says {encoded} pixels, the image is {width} wide");
            }
            for c in 0..4 {
                let mut x = 0;
                while x < width {
                    let count = read1(&mut self.r)?;
                    let (n, run) = if count > 128 {
                        (usize::from(count - 128), true)
                    } else {
                        (usize::from(count), false)
                    };
                    if n == 0 || x + n > width {
                        bail!("a run of {n} at pixel {x} of {width} (corrupt run-length data)");
                    }
                    if run {
                        let value = read1(&mut self.r)?;
                        self.pixels[x..x + n].iter_mut().for_each(|p| p[c] = value);
                    } else {
                        let mut literal = [0u8; 128];
                        self.r.read_exact(&mut literal[..n])?;
                        for (p, v) in self.pixels[x..x + n].iter_mut().zip(&literal) {
                            p[c] = *v;
                        }
                    }
                    x += n;
                }
            }
            return Ok(());
        }
        // Flat pixels with the old repeat markers.
        if first[..3] == [1, 1, 1] {
            bail!("the scanline starts with a repeat marker (nothing to repeat)");
        }
        self.pixels[0] = first;
        let (mut x, mut shift) = (1, 0u32);
        while x < width {
            let p = read4(&mut self.r)?;
            if p[..3] == [1, 1, 1] {
                let n = usize::from(p[3]).checked_shl(shift).unwrap_or(usize::MAX);
                if n > width - x {
                    bail!("a repeat of {n} at pixel {x} of {width} (corrupt run-length data)");
                }
                let previous = self.pixels[x - 1];
                self.pixels[x..x + n].fill(previous);
                x += n;
                shift += 8;
            } else {
                self.pixels[x] = p;
                x += 1;
                shift = 0;
            }
        }
        Ok(())
    }
}

fn read1(r: &mut impl BufRead) -> std::io::Result<u8> {
    let mut b = [0u8; 1];
    r.read_exact(&mut b)?;
    Ok(b[0])
}

fn read4(r: &mut impl BufRead) -> std::io::Result<[u8; 4]> {
    let mut b = [0u8; 4];
    r.read_exact(&mut b)?;
    Ok(b)
}

/// One header line without its '\n'. A header line longer than this is not a Radiance header.
fn read_line(r: &mut impl BufRead, name: &str) -> Result<Vec<u8>> {
    const MAX_LINE: u64 = 4096;
    let mut line = Vec::new();
    std::io::Read::take(&mut *r, MAX_LINE)
        .read_until(b'\n', &mut line)
        .map_err(|e| anyhow!("{name}: cannot read the header: {e}"))?;
    if line.last() != Some(&b'\n') {
        bail!("{name}: the Radiance header is truncated or not text");
    }
    line.pop();
    Ok(line)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(w: usize, h: usize) -> Vec<u8> {
        format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n").into_bytes()
    }

    fn decode(bytes: &[u8]) -> Result<Vec<[f32; 3]>> {
        let mut r = RgbeReader::new(bytes, "t.hdr")?;
        let mut out = vec![[0.0; 3]; r.width * r.height];
        for row in out.chunks_exact_mut(r.width) {
            r.read_row(row, "t.hdr")?;
        }
        Ok(out)
    }

    #[test]
    fn the_value_of_a_pixel() {
        assert_eq!(rgbe_to_linear([128, 64, 0, 129]), [1.0, 0.5, 0.0]);
        assert_eq!(rgbe_to_linear([255, 255, 255, 0]), [0.0; 3]);
        // e = 1: 2^-135 per step, a subnormal f32 scale.
        assert_eq!(rgbe_to_linear([1, 0, 0, 1])[0], 2f32.powi(-135));
        assert_eq!(rgbe_to_linear([255, 0, 0, 255])[0], 255.0 * 2f32.powi(119));
    }

    #[test]
    fn exact_values_encode_back_to_their_pixel() {
        // Every exponent and a spread of mantissas, normalised or not (files hold both): the
        // value comes back exactly, from the normalised pixel.
        for e in 1..=255u8 {
            for m in [
                [255, 0, 3],
                [128, 64, 1],
                [1, 1, 1],
                [7, 100, 31],
                [0, 0, 200],
            ] {
                let t = rgbe_to_linear([m[0], m[1], m[2], e]);
                let p = linear_to_rgbe_exact(t).unwrap_or_else(|| panic!("{m:?} e {e}: {t:?}"));
                assert_eq!(rgbe_to_linear(p), t, "{m:?} e {e}");
            }
        }
        assert_eq!(linear_to_rgbe_exact([0.0; 3]), Some([0; 4]));
        // Not RGBE values: more mantissa bits than 8, or channels 2^9 apart with a fraction.
        assert_eq!(linear_to_rgbe_exact([1.0 + f32::EPSILON, 0.0, 0.0]), None);
        assert_eq!(linear_to_rgbe_exact([1.0, 1.0 / 1024.0 * 3.0, 0.0]), None);
        assert_eq!(linear_to_rgbe_exact([f32::NAN, 0.0, 0.0]), None);
    }

    #[test]
    fn flat_old_and_new_run_lengths() {
        // 2x1 flat, then a 8x1 row in the new encoding (a run of 5 and 3 literals per component).
        let mut flat = header(2, 1);
        flat.extend([128, 0, 0, 129, 0, 128, 0, 129]);
        assert_eq!(
            decode(&flat).unwrap(),
            vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
        );
        let mut old = header(4, 1);
        old.extend([128, 128, 128, 129, 1, 1, 1, 3]);
        assert_eq!(decode(&old).unwrap(), vec![[1.0; 3]; 4]);
        let mut new = header(8, 1);
        new.extend([2, 2, 0, 8]);
        for _ in 0..3 {
            new.extend([128 + 5, 64, 3, 128, 128, 128]);
        }
        new.extend([128 + 8, 129]);
        let px = decode(&new).unwrap();
        assert_eq!(px[..5], [[0.5; 3]; 5]);
        assert_eq!(px[5..], [[1.0; 3]; 3]);
    }

    #[test]
    fn bad_files_are_refused_naming_them() {
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (b"P6\n".to_vec(), "not a Radiance"),
            (
                b"#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 1 +X 2\n".to_vec(),
                "xyze",
            ),
            (
                b"#?RADIANCE\n\n+Y 1 +X 2\n".to_vec(),
                "orientation \"+Y +X\"",
            ),
            (b"#?RADIANCE\n\n-Y 0 +X 2\n".to_vec(), "no pixels"),
            (b"#?RADIANCE\nFORMAT=32-bit".to_vec(), "truncated"),
            ([header(2, 1), vec![1, 1, 1, 1]].concat(), "repeat marker"),
            (
                [header(2, 1), vec![9, 9, 9, 9, 1, 1, 1, 5]].concat(),
                "a repeat of 5",
            ),
            ([header(8, 1), vec![2, 2, 0, 9]].concat(), "says 9 pixels"),
            (
                [header(8, 1), vec![2, 2, 0, 8, 128 + 9, 1]].concat(),
                "a run of 9",
            ),
            (
                [header(2, 2), vec![1, 2, 3, 4, 5, 6, 7, 8, 9]].concat(),
                "scanline 1",
            ),
        ];
        for (bytes, words) in cases {
            let msg = decode(&bytes).unwrap_err().to_string();
            assert!(
                msg.starts_with("t.hdr: ") && msg.contains(words),
                "{words}: {msg}"
            );
        }
    }
}
