//! A photo's exposure from its EXIF (ExposureTime, FNumber, ISO speed), to check it against the
//! poses file's (`arlight capture`): the poses' exposure is the one used — Hugin's photometric
//! optimiser moves it away from the EXIF to make overlapping photos agree — and a disagreement is
//! said once, naming the frames.

use renderer::capture::Exposure;
use std::path::Path;

/// Frames whose EXIF exposure differs from the poses' by more than this many EV are named.
pub const TOLERANCE_EV: f64 = 1.0 / 3.0;

/// The EXIF exposure of the photo at `path`; None where it has no EXIF or lacks one of the three
/// tags (nothing to compare, nothing said).
pub fn read(path: &Path) -> Option<Exposure> {
    let file = std::fs::File::open(path).ok()?;
    let exif = exif::Reader::new()
        .read_from_container(&mut std::io::BufReader::new(file))
        .ok()?;
    let rational = |tag| match &exif.get_field(tag, exif::In::PRIMARY)?.value {
        exif::Value::Rational(v) => v.first().map(|r| r.to_f64()),
        _ => None,
    };
    let iso = exif
        .get_field(exif::Tag::PhotographicSensitivity, exif::In::PRIMARY)?
        .value
        .get_uint(0)?;
    let e = Exposure {
        exposure_time_s: rational(exif::Tag::ExposureTime)?,
        f_number: rational(exif::Tag::FNumber)?,
        iso: f64::from(iso),
    };
    e.is_valid().then_some(e)
}

/// The one line for the frames whose EXIF EV differs from the poses file's (`source`) by more than
/// TOLERANCE_EV, or None when none does: (file, EXIF EV, poses' EV) per frame with EXIF, of
/// `total` frames.
pub fn disagreement(frames: &[(String, f64, f64)], total: usize, source: &str) -> Option<String> {
    let off: Vec<_> = frames
        .iter()
        .filter(|(_, e, p)| (e - p).abs() > TOLERANCE_EV)
        .collect();
    let worst = off
        .iter()
        .max_by(|a, b| (a.1 - a.2).abs().total_cmp(&(b.1 - b.2).abs()))?;
    Some(format!(
        "exposure: the EXIF of {} of {total} frames differs by more than 1/3 EV from the Eev of \
         {source} (most {}: EXIF EV {:.2}, Eev {:.2}); {source}'s is used",
        off.len(),
        worst.0,
        worst.1,
        worst.2
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_disagreement_is_one_line_naming_the_worst_frame() {
        let frames = vec![
            ("a.jpg".to_string(), 10.0, 10.1),
            ("b.jpg".to_string(), 13.4, 12.2),
            ("c.jpg".to_string(), 11.0, 10.5),
        ];
        let line = disagreement(&frames, 4, "a.pto").unwrap();
        assert!(
            line.contains("2 of 4 frames") && line.contains("most b.jpg"),
            "{line}"
        );
        assert!(disagreement(&frames[..1], 1, "a.pto").is_none());
    }
}
