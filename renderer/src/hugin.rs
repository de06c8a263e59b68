//! Camera poses from panorama tools: Hugin/PanoTools `.pto` projects (the `i` lines) and the
//! per-image CSV of `../shared/data/camera/durlach`, as capture cameras.
//!
//! PanoTools conventions used: `v` is the horizontal field of view (degrees) of a rectilinear lens
//! (`f0`); `y`, `p`, `r` are yaw, pitch and roll in degrees (`capture::world_from_panotools`);
//! `a`, `b`, `c` the radial polynomial; `d`, `e` the principal point's shift in pixels; `Eev` the
//! exposure value; `Er`, `Eb` the red and blue white-balance multipliers; `Ra`..`Re` the EMoR
//! response's coefficients; `Va`..`Vd` the radial vignetting polynomial and `Vx`, `Vy` its
//! centre's shift (`Vm` its mode: radial, bit 1, is the one modelled). `v=0` style values link
//! to image 0's. A project without `Ra`..`Re` gets the sRGB response (Hugin would take the EMoR
//! mean curve); the CSV carries no photometric columns, so its cameras get sRGB and no
//! vignetting.

use crate::capture::{
    world_from_panotools, Exposure, FrameCamera, Intrinsics, PanoToolsRadial, Response, Vignetting,
};
use anyhow::{anyhow, bail, Context as _, Result};
use glam::DVec2;
use std::collections::HashMap;
use std::path::Path;

/// One image of a project: its file name and camera (at the project's image size).
#[derive(Clone, Debug)]
pub struct PoseEntry {
    pub file: String,
    pub camera: FrameCamera,
}

/// The parameters of one `i` line (after links are resolved).
#[derive(Clone, Debug, Default)]
struct ImageParams {
    values: HashMap<String, f64>,
    file: String,
}

const KEYS: [&str; 36] = [
    "TrX", "TrY", "TrZ", "Tpy", "Tpp", "Eev", "Er", "Eb", "Ra", "Rb", "Rc", "Rd", "Re", "Va", "Vb",
    "Vc", "Vd", "Vx", "Vy", "Vm", "w", "h", "f", "v", "y", "p", "r", "a", "b", "c", "d", "e", "g",
    "t", "j", "n",
];

/// The exposure of a PanoTools exposure value: EV = log2(N²/t) at ISO 100, as f/1 and t = 2^-EV.
pub fn exposure_from_ev(ev: f64) -> Exposure {
    Exposure {
        exposure_time_s: (-ev).exp2(),
        iso: 100.0,
        f_number: 1.0,
    }
}

fn camera_from(values: &HashMap<String, f64>, name: &str) -> Result<FrameCamera> {
    let get = |k: &str| {
        values
            .get(k)
            .copied()
            .ok_or_else(|| anyhow!("{name}: no `{k}` value"))
    };
    let (w, h) = (get("w")?, get("h")?);
    if !(w >= 1.0 && h >= 1.0 && w <= 65536.0 && h <= 65536.0) {
        bail!("{name}: image size {w}x{h} is not valid");
    }
    let lens = values.get("f").copied().unwrap_or(0.0);
    if lens != 0.0 {
        bail!("{name}: lens type f{lens} is not rectilinear (f0); only rectilinear is supported");
    }
    let hfov = get("v")?;
    if !(hfov > 0.0 && hfov < 180.0) {
        bail!("{name}: field of view {hfov} is not in (0, 180) degrees");
    }
    let shift = DVec2::new(
        values.get("d").copied().unwrap_or(0.0),
        values.get("e").copied().unwrap_or(0.0),
    );
    let (w, h) = (w as u32, h as u32);
    let er = values.get("Er").copied().unwrap_or(1.0);
    let eb = values.get("Eb").copied().unwrap_or(1.0);
    let emor = ["Ra", "Rb", "Rc", "Rd", "Re"];
    let response = if emor.iter().any(|k| values.contains_key(*k)) {
        Response::Emor(emor.map(|k| values.get(k).copied().unwrap_or(0.0)))
    } else {
        Response::Srgb
    };
    let vignetting = photometric_vignetting(values, name)?;
    let camera = FrameCamera {
        width: w,
        height: h,
        intrinsics: Intrinsics::from_hfov(w, h, hfov, shift),
        distortion: PanoToolsRadial {
            a: values.get("a").copied().unwrap_or(0.0),
            b: values.get("b").copied().unwrap_or(0.0),
            c: values.get("c").copied().unwrap_or(0.0),
        },
        world_from_camera: world_from_panotools(get("y")?, get("p")?, get("r")?),
        exposure: exposure_from_ev(values.get("Eev").copied().unwrap_or(0.0)),
        response,
        // Hugin multiplies the scene by (Er, 1, Eb) before the response: undo it.
        white_balance: [1.0 / er, 1.0, 1.0 / eb],
        vignetting,
    };
    camera.validate(name)?;
    Ok(camera)
}

/// The vignetting of `Vm` (mode bits: 1 radial, 2 flat-field image, 4 divide; Hugin writes 5; the
/// radial bit wins, as in Hugin's `calcVigFactor`) and `Va`..`Vd`, `Vx`, `Vy`. Without `Vm`,
/// radial where any coefficient is given.
fn photometric_vignetting(values: &HashMap<String, f64>, name: &str) -> Result<Vignetting> {
    let keys = ["Va", "Vb", "Vc", "Vd"];
    let mode = values.get("Vm").copied().map(|m| m as i64);
    let radial = match mode {
        Some(m) if m & 1 == 0 && m & 2 != 0 => {
            bail!("{name}: flat-field vignetting (Vm{m}) is not supported, only radial (Vm5)")
        }
        Some(m) => m & 1 != 0,
        None => keys.iter().any(|k| values.contains_key(*k)),
    };
    if !radial {
        return Ok(Vignetting::NONE);
    }
    let none = Vignetting::NONE.coefficients;
    Ok(Vignetting {
        coefficients: std::array::from_fn(|i| values.get(keys[i]).copied().unwrap_or(none[i])),
        centre_shift: DVec2::new(
            values.get("Vx").copied().unwrap_or(0.0),
            values.get("Vy").copied().unwrap_or(0.0),
        ),
    })
}

/// The whitespace-separated tokens of a `.pto` line; a double-quoted part keeps its spaces
/// (`n"my photo.jpg"` is one token). An unclosed quote is an error.
fn pto_tokens(line: &str) -> Result<Vec<&str>, String> {
    let mut tokens = Vec::new();
    let mut start = None;
    let mut quoted = false;
    for (i, c) in line.char_indices() {
        match c {
            '"' => {
                quoted = !quoted;
                start.get_or_insert(i);
            }
            c if c.is_whitespace() && !quoted => {
                if let Some(s) = start.take() {
                    tokens.push(&line[s..i]);
                }
            }
            _ => {
                start.get_or_insert(i);
            }
        }
    }
    if quoted {
        return Err("an unclosed quote".into());
    }
    if let Some(s) = start {
        tokens.push(&line[s..]);
    }
    Ok(tokens)
}

/// Parses the `i` lines of a PanoTools project.
pub fn parse_pto(text: &str, name: &str) -> Result<Vec<PoseEntry>> {
    let mut images: Vec<ImageParams> = Vec::new();
    let mut links: Vec<Vec<(String, usize)>> = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let Some(rest) = line.strip_prefix("i ") else {
            continue;
        };
        let at = format!("{name} line {}", line_no + 1);
        let mut params = ImageParams::default();
        let mut line_links = Vec::new();
        let tokens = pto_tokens(rest).map_err(|e| anyhow!("{at}: {e}"))?;
        for token in tokens {
            let Some(key) = KEYS.iter().find(|k| token.starts_with(**k)) else {
                continue;
            };
            let value = &token[key.len()..];
            if *key == "n" {
                params.file = value.trim_matches('"').to_string();
                continue;
            }
            if let Some(link) = value.strip_prefix('=') {
                let i: usize = link
                    .parse()
                    .map_err(|_| anyhow!("{at}: bad link `{token}`"))?;
                line_links.push((key.to_string(), i));
                continue;
            }
            if value.is_empty() {
                continue;
            }
            let v: f64 = value
                .parse()
                .map_err(|_| anyhow!("{at}: `{token}` is not a number"))?;
            if !v.is_finite() {
                bail!("{at}: `{token}` is not finite");
            }
            params.values.insert(key.to_string(), v);
        }
        if params.file.is_empty() {
            bail!("{at}: an image line without a file name (n\"...\")");
        }
        images.push(params);
        links.push(line_links);
    }
    if images.is_empty() {
        bail!("{name}: no image (`i`) lines: not a PanoTools project");
    }
    for (i, line_links) in links.iter().enumerate() {
        for (key, target) in line_links {
            let v = images
                .get(*target)
                .and_then(|t| t.values.get(key).copied())
                .ok_or_else(|| {
                    anyhow!("{name}: image {i}'s `{key}` links to image {target}, which has none")
                })?;
            images[i].values.insert(key.clone(), v);
        }
    }
    images
        .iter()
        .map(|p| {
            Ok(PoseEntry {
                file: p.file.clone(),
                camera: camera_from(&p.values, &format!("{name}: {}", p.file))?,
            })
        })
        .collect()
}

/// Parses `poses_from_hugin.csv`: `#` comments, a header, one row per (solution, image), fields
/// as RFC 4180 writes them (quoted where they hold commas or quotes); keeps the rows of `solution`
/// (the `pto_solution` column).
pub fn parse_pose_csv(text: &str, name: &str, solution: &str) -> Result<Vec<PoseEntry>> {
    let mut reader = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let cols: Vec<String> = reader
        .headers()
        .map_err(|e| anyhow!("{name}: {e}"))?
        .iter()
        .map(str::to_owned)
        .collect();
    if cols.iter().all(|c| c.is_empty()) {
        bail!("{name}: empty CSV");
    }
    let col = |k: &str| {
        cols.iter()
            .position(|c| c == k)
            .ok_or_else(|| anyhow!("{name}: no `{k}` column"))
    };
    let map = [
        ("w", "width"),
        ("h", "height"),
        ("f", "lens_f"),
        ("v", "hfov_deg"),
        ("y", "yaw_deg"),
        ("p", "pitch_deg"),
        ("r", "roll_deg"),
        ("a", "a"),
        ("b", "b"),
        ("c", "c"),
        ("d", "d_px"),
        ("e", "e_px"),
        ("Eev", "Eev"),
        ("Er", "Er"),
        ("Eb", "Eb"),
    ];
    let indices: Vec<(&str, usize)> = map
        .iter()
        .map(|(k, c)| Ok((*k, col(c)?)))
        .collect::<Result<_>>()?;
    let (sol_col, file_col) = (col("pto_solution")?, col("file")?);
    let mut out = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| anyhow!("{name}: {e}"))?;
        let line = record.position().map_or(0, |p| p.line());
        let at = format!("{name} line {line}");
        if record.len() < cols.len() {
            bail!(
                "{at}: {} fields, the header has {}",
                record.len(),
                cols.len()
            );
        }
        if &record[sol_col] != solution {
            continue;
        }
        let mut values = HashMap::new();
        for (k, i) in &indices {
            let field = &record[*i];
            let v: f64 = field
                .parse()
                .map_err(|_| anyhow!("{at}: `{field}` is not a number"))?;
            if !v.is_finite() {
                bail!("{at}: `{field}` is not finite");
            }
            values.insert(k.to_string(), v);
        }
        let file = record[file_col].to_string();
        out.push(PoseEntry {
            camera: camera_from(&values, &format!("{at}: {file}"))?,
            file,
        });
    }
    if out.is_empty() {
        bail!("{name}: no rows of solution {solution:?}");
    }
    Ok(out)
}

/// Reads poses from a `.pto` or `.csv` file (`solution` selects the CSV's rows).
pub fn load_poses(path: &Path, solution: &str) -> Result<Vec<PoseEntry>> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {name}"))?;
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
    {
        Some(e) if e == "pto" => parse_pto(&text, &name),
        Some(e) if e == "csv" => parse_pose_csv(&text, &name, solution),
        _ => bail!("{name}: poses must be a PanoTools .pto project or a .csv"),
    }
}

/// The camera of `entry` for a frame of `width`×`height` (the photo scaled uniformly, as the
/// durlach frames are 1/4 of the originals): intrinsics and shifts scale, angles and the
/// distortion and vignetting polynomials (in units of the smaller half-side and the half-diagonal)
/// do not.
pub fn scaled_camera(entry: &PoseEntry, width: u32, height: u32) -> Result<FrameCamera> {
    let c = &entry.camera;
    let sx = width as f64 / c.width as f64;
    let sy = height as f64 / c.height as f64;
    if (sx - sy).abs() > 1e-3 * sx {
        bail!(
            "{}: the frame is {width}x{height} but the project's image is {}x{} (not a uniform scale)",
            entry.file,
            c.width,
            c.height
        );
    }
    let i = &c.intrinsics;
    Ok(FrameCamera {
        width,
        height,
        intrinsics: Intrinsics {
            fx: i.fx * sx,
            fy: i.fy * sx,
            cx: i.cx * sx,
            cy: i.cy * sx,
        },
        vignetting: Vignetting {
            centre_shift: c.vignetting.centre_shift * sx,
            ..c.vignetting
        },
        ..*c
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pto_lines_with_links() {
        let text = "p f2 w100 h50 v360\n\
            i w2560 h1920 f0 v69.4 Eev10 Er1 Eb1 r0.3 p5.4 y-22 a0 b-0.001 c0 d28.7 e-3.9 n\"A.JPG\"\n\
            i w2560 h1920 f0 v=0 Eev10.4 Er0.97 Eb0.99 r1.8 p5.2 y19.9 a=0 b=0 c=0 d=0 e=0 n\"B.JPG\"\n";
        let poses = parse_pto(text, "t.pto").unwrap();
        assert_eq!(poses.len(), 2);
        assert_eq!(poses[1].file, "B.JPG");
        let (a, b) = (&poses[0].camera, &poses[1].camera);
        assert_eq!(a.intrinsics.fx, b.intrinsics.fx);
        assert_eq!(b.distortion.b, -0.001);
        assert!((b.intrinsics.cx - (1280.0 + 28.7)).abs() < 1e-9);
        assert!((b.white_balance[0] - 1.0 / 0.97).abs() < 1e-12);
        let s = scaled_camera(&poses[0], 640, 480).unwrap();
        assert!((s.intrinsics.cx - (1280.0 + 28.7) / 4.0).abs() < 1e-9);
        assert!(scaled_camera(&poses[0], 640, 400).is_err());
    }

    #[test]
    fn quoted_names_keep_their_spaces_and_commas() {
        let line = "i w2560 h1920 f0 v69.4 r0 p0 y10 n\"my photo.jpg\"\n";
        let poses = parse_pto(line, "t.pto").unwrap();
        assert_eq!(poses[0].file, "my photo.jpg");
        assert!(
            (poses[0].camera.intrinsics.fx - 1280.0 / (34.7f64).to_radians().tan()).abs() < 1e-9
        );
        let e = parse_pto("i w10 h10 f0 v50 y0 p0 r0 n\"a b\n", "x.pto").unwrap_err();
        assert!(
            e.to_string().contains("x.pto line 1: an unclosed quote"),
            "{e}"
        );
        let csv = "# poses\n\
            pto_solution,file,width,height,lens_f,hfov_deg,yaw_deg,pitch_deg,roll_deg,a,b,c,d_px,e_px,Eev,Er,Eb\n\
            B,\"holiday, day 1.jpg\",2560,1920,0,69.4,10,0,0,0,0,0,0,0,10,1,1\n\
            A,other.jpg,2560,1920,0,69.4,10,0,0,0,0,0,0,0,10,1,1\n";
        let poses = parse_pose_csv(csv, "p.csv", "B").unwrap();
        assert_eq!(poses.len(), 1);
        assert_eq!(poses[0].file, "holiday, day 1.jpg");
        let bad = csv.replace(
            ",69.4,10,0,0,0,0,0,0,0,10,1,1\nA",
            ",69.4,x,0,0,0,0,0,0,0,10,1,1\nA",
        );
        let e = parse_pose_csv(&bad, "p.csv", "B").unwrap_err();
        assert!(
            e.to_string().contains("p.csv line 3: `x` is not a number"),
            "{e}"
        );
    }

    #[test]
    fn photometric_terms_with_links() {
        // The durlach B project's first two lines, shortened: image 1 links its response and
        // vignetting to image 0's.
        let text =
            "i w2560 h1920 f0 v69.4 Ra-1.1988 Rb0.7733 Rc0.6586 Rd0.1247 Re-0.3410 Eev10.09 \
            Er1 Eb1 r0.3 p5.4 y-22 Va1 Vb-0.214 Vc0.487 Vd-0.455 Vx8 Vy-4 Vm5 n\"P1060369.JPG\"\n\
            i w2560 h1920 f0 v=0 Ra=0 Rb=0 Rc=0 Rd=0 Re=0 Eev10.45 Er0.97 Eb0.99 r1.8 p5.2 y19.9 \
            Va=0 Vb=0 Vc=0 Vd=0 Vx=0 Vy=0 Vm5 n\"P1060370.JPG\"\n";
        let poses = parse_pto(text, "b.pto").unwrap();
        let b = &poses[1].camera;
        assert_eq!(
            b.response,
            Response::Emor([-1.1988, 0.7733, 0.6586, 0.1247, -0.3410])
        );
        assert_eq!(b.vignetting.coefficients, [1.0, -0.214, 0.487, -0.455]);
        assert_eq!(b.vignetting.centre_shift, DVec2::new(8.0, -4.0));
        // At a quarter of the size the centre's shift scales, the polynomials do not.
        let s = scaled_camera(&poses[1], 640, 480).unwrap();
        assert_eq!(s.vignetting.centre_shift, DVec2::new(2.0, -1.0));
        assert_eq!(s.vignetting.coefficients, b.vignetting.coefficients);
        // No response terms: sRGB; Vm0: no vignetting.
        let plain = parse_pto("i w64 h48 f0 v50 y0 p0 r0 Vb-0.3 Vm0 n\"a\"\n", "p.pto").unwrap();
        assert_eq!(plain[0].camera.response, Response::Srgb);
        assert!(plain[0].camera.vignetting.is_none());
    }

    #[test]
    fn a_falling_response_or_flat_field_is_refused_by_name() {
        let line = |extra: &str| format!("i w64 h48 f0 v50 y0 p0 r0 {extra} n\"IMG 7.JPG\"\n");
        let e = parse_pto(&line("Ra0 Rb3"), "x.pto").unwrap_err();
        assert!(
            e.to_string()
                .contains("x.pto: IMG 7.JPG: the EMoR response"),
            "{e}"
        );
        let e = parse_pto(&line("Vm6"), "x.pto").unwrap_err();
        assert!(e.to_string().contains("IMG 7.JPG: flat-field"), "{e}");
        // Radial and flat-field bits both set: radial, as Hugin reads it.
        let both = parse_pto(&line("Vb-0.2 Vm7"), "x.pto").unwrap();
        assert_eq!(both[0].camera.vignetting.coefficients[1], -0.2);
        let e = parse_pto(&line("Va1 Vb-2 Vm5"), "x.pto").unwrap_err();
        assert!(e.to_string().contains("IMG 7.JPG: vignetting"), "{e}");
    }

    #[test]
    fn bad_projects_are_named() {
        let e = parse_pto("p f2 w1 h1\n", "x.pto").unwrap_err();
        assert!(e.to_string().contains("x.pto"), "{e}");
        let e = parse_pto("i w10 h10 f0 v=3 y0 p0 r0 n\"a\"\n", "x.pto").unwrap_err();
        assert!(e.to_string().contains("links to image 3"), "{e}");
        let e = parse_pto("i w10 h10 f2 v50 y0 p0 r0 n\"a\"\n", "x.pto").unwrap_err();
        assert!(e.to_string().contains("rectilinear"), "{e}");
    }
}
