//! A small SVG writer for speed-against-error scatter charts, with no plotting dependency: SVG is
//! plain text, and the viewer renders the text, so there is no font to ship or find.
//!
//! Layout: an 800×500 px canvas; the plot area on the left with ticks and labels on both axes
//! (decades on a log axis, 1-2-5 steps on a linear one); the legend on the right. Each series gets
//! one colour and one marker, and its points are joined in the given order by a thin line.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};

/// One named series of (x, y) points, drawn in the given order.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

const WIDTH: f64 = 800.0;
const HEIGHT: f64 = 500.0;
/// The plot area: left, top, right, bottom edges in px (the legend sits right of it).
const LEFT: f64 = 80.0;
const TOP: f64 = 40.0;
const RIGHT: f64 = 590.0;
const BOTTOM: f64 = 440.0;

/// Distinguishable colours (Tableau 10), cycled with the markers at a different period so that
/// colour and marker together stay unique for 30 series.
const COLOURS: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];
#[derive(Clone, Copy)]
enum Marker {
    Circle,
    Square,
    Triangle,
}
const MARKERS: [Marker; 3] = [Marker::Circle, Marker::Square, Marker::Triangle];

/// One axis: the data range it shows and where its ticks go.
struct Axis {
    log: bool,
    /// The shown range, in log10 units on a log axis.
    lo: f64,
    hi: f64,
    /// (position in the same units as lo/hi, label; empty for a minor tick).
    ticks: Vec<(f64, String)>,
}

impl Axis {
    /// The axis for finite `values` (positive ones on a log axis).
    fn new(values: &[f64], log: bool) -> Axis {
        let values: Vec<f64> = values
            .iter()
            .map(|&v| if log { v.log10() } else { v })
            .collect();
        let (min, max) = values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        let (min, max) = if min.is_finite() {
            (min, max)
        } else {
            (0.0, 1.0)
        };
        if log {
            log_axis(min, max)
        } else {
            linear_axis(min, max)
        }
    }

    /// 0 at `lo`, 1 at `hi`, for a data value (not yet in log units).
    fn frac(&self, v: f64) -> f64 {
        let v = if self.log { v.log10() } else { v };
        (v - self.lo) / (self.hi - self.lo)
    }
}

/// Whole decades covering [min, max] (log10 units), a labelled tick per decade (every k-th when
/// there are more than 10) and minor ticks at 2..9 when there are few decades.
fn log_axis(min: f64, max: f64) -> Axis {
    let lo = min.floor();
    let mut hi = max.ceil();
    if hi <= lo {
        hi = lo + 1.0;
    }
    let decades = (hi - lo) as i64;
    let every = (decades + 9) / 10;
    let mut ticks = Vec::new();
    for k in lo as i64..=hi as i64 {
        let label = if (k - lo as i64) % every == 0 {
            decade_label(k)
        } else {
            String::new()
        };
        ticks.push((k as f64, label));
        if decades <= 6 && k < hi as i64 {
            for m in 2..10 {
                ticks.push((k as f64 + (m as f64).log10(), String::new()));
            }
        }
    }
    Axis {
        log: true,
        lo,
        hi,
        ticks,
    }
}

fn decade_label(k: i64) -> String {
    match k {
        0..=4 => format!("{}", 10i64.pow(k as u32)),
        -3..=-1 => format!("{:.*}", (-k) as usize, 10f64.powi(k as i32)),
        _ => format!("1e{k}"),
    }
}

/// A range rounded out to a 1-2-5 step giving 4 to 10 ticks, each labelled.
fn linear_axis(min: f64, max: f64) -> Axis {
    let (min, max) = if max > min {
        (min, max)
    } else {
        // A single value: a unit-wide (or 10%-wide) range around it.
        let half = if min == 0.0 { 0.5 } else { 0.05 * min.abs() };
        (min - half, max + half)
    };
    let raw = (max - min) / 5.0;
    let decade = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * decade)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * decade);
    let lo = (min / step).floor() * step;
    let hi = (max / step).ceil() * step;
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    let count = ((hi - lo) / step).round() as i64;
    let ticks = (0..=count)
        .map(|k| {
            let v = lo + k as f64 * step;
            let label = if v.abs() >= 1e6 || (v != 0.0 && step < 1e-4) {
                format!("{v:.1e}")
            } else {
                // "-0.0" would read oddly at the origin.
                let v = if v.abs() < 0.5 * step { 0.0 } else { v };
                format!("{v:.decimals$}")
            };
            (v, label)
        })
        .collect();
    Axis {
        log: false,
        lo,
        hi,
        ticks,
    }
}

/// Text for inclusion in SVG character data or an attribute value.
fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            _ => out.push(c),
        }
    }
    out
}

fn marker_svg(out: &mut String, marker: Marker, x: f64, y: f64, colour: &str) {
    // Writing to a String cannot fail.
    let _ = match marker {
        Marker::Circle => writeln!(
            out,
            r#"<circle cx="{x:.1}" cy="{y:.1}" r="3.5" fill="{colour}"/>"#
        ),
        Marker::Square => writeln!(
            out,
            r#"<rect x="{:.1}" y="{:.1}" width="7" height="7" fill="{colour}"/>"#,
            x - 3.5,
            y - 3.5
        ),
        Marker::Triangle => writeln!(
            out,
            r#"<polygon points="{:.1},{:.1} {:.1},{:.1} {:.1},{:.1}" fill="{colour}"/>"#,
            x,
            y - 4.5,
            x - 4.0,
            y + 3.0,
            x + 4.0,
            y + 3.0
        ),
    };
}

/// Writes an 800×500 SVG scatter chart of `series` to `path`. On a log axis, points with a
/// non-positive coordinate cannot be placed and are left out (as are non-finite points); the line
/// then joins the remaining points.
pub fn scatter_svg(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    log_x: bool,
    log_y: bool,
    series: &[Series],
) -> Result<()> {
    // Only points that can be placed on both axes set the ranges.
    let placeable = |v: f64, log: bool| v.is_finite() && (!log || v > 0.0);
    let shown = |s: &Series| -> Vec<(f64, f64)> {
        s.points
            .iter()
            .copied()
            .filter(|&(x, y)| placeable(x, log_x) && placeable(y, log_y))
            .collect()
    };
    let all: Vec<(f64, f64)> = series.iter().flat_map(shown).collect();
    let xs: Vec<f64> = all.iter().map(|p| p.0).collect();
    let ys: Vec<f64> = all.iter().map(|p| p.1).collect();
    let x_axis = Axis::new(&xs, log_x);
    let y_axis = Axis::new(&ys, log_y);
    let px = |x: f64| LEFT + x_axis.frac(x) * (RIGHT - LEFT);
    let py = |y: f64| BOTTOM - y_axis.frac(y) * (BOTTOM - TOP);

    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{HEIGHT}" viewBox="0 0 {WIDTH} {HEIGHT}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(
        s,
        r#"<rect width="{WIDTH}" height="{HEIGHT}" fill="white"/>"#
    );
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="24" text-anchor="middle" font-size="14">{}</text>"#,
        0.5 * (LEFT + RIGHT),
        escape(title)
    );

    // Grid lines and ticks. Positions are in axis units (log10 on a log axis).
    let _ = writeln!(s, r##"<g stroke="#000" stroke-width="1">"##);
    for (v, label) in &x_axis.ticks {
        let x = LEFT + (v - x_axis.lo) / (x_axis.hi - x_axis.lo) * (RIGHT - LEFT);
        let len = if label.is_empty() { 3.0 } else { 6.0 };
        if !label.is_empty() {
            let _ = writeln!(
                s,
                r##"<line x1="{x:.1}" y1="{TOP}" x2="{x:.1}" y2="{BOTTOM}" stroke="#ddd"/>"##
            );
        }
        let _ = writeln!(
            s,
            r#"<line x1="{x:.1}" y1="{BOTTOM}" x2="{x:.1}" y2="{:.1}"/>"#,
            BOTTOM + len
        );
    }
    for (v, label) in &y_axis.ticks {
        let y = BOTTOM - (v - y_axis.lo) / (y_axis.hi - y_axis.lo) * (BOTTOM - TOP);
        let len = if label.is_empty() { 3.0 } else { 6.0 };
        if !label.is_empty() {
            let _ = writeln!(
                s,
                r##"<line x1="{LEFT}" y1="{y:.1}" x2="{RIGHT}" y2="{y:.1}" stroke="#ddd"/>"##
            );
        }
        let _ = writeln!(
            s,
            r#"<line x1="{:.1}" y1="{y:.1}" x2="{LEFT}" y2="{y:.1}"/>"#,
            LEFT - len
        );
    }
    let _ = writeln!(
        s,
        r#"<rect x="{LEFT}" y="{TOP}" width="{}" height="{}" fill="none"/>"#,
        RIGHT - LEFT,
        BOTTOM - TOP
    );
    let _ = writeln!(s, "</g>");

    // Tick labels and axis titles.
    for (v, label) in x_axis.ticks.iter().filter(|t| !t.1.is_empty()) {
        let x = LEFT + (v - x_axis.lo) / (x_axis.hi - x_axis.lo) * (RIGHT - LEFT);
        let _ = writeln!(
            s,
            r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            BOTTOM + 20.0,
            escape(label)
        );
    }
    for (v, label) in y_axis.ticks.iter().filter(|t| !t.1.is_empty()) {
        let y = BOTTOM - (v - y_axis.lo) / (y_axis.hi - y_axis.lo) * (BOTTOM - TOP);
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"#,
            LEFT - 9.0,
            y + 4.0,
            escape(label)
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
        0.5 * (LEFT + RIGHT),
        BOTTOM + 45.0,
        escape(x_label)
    );
    let (yx, yy) = (20.0, 0.5 * (TOP + BOTTOM));
    let _ = writeln!(
        s,
        r#"<text x="{yx}" y="{yy:.1}" text-anchor="middle" transform="rotate(-90 {yx} {yy:.1})">{}</text>"#,
        escape(y_label)
    );

    // The series: a thin line in the given order, then the markers on top.
    for (k, series) in series.iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        let marker = MARKERS[k % MARKERS.len()];
        let placed: Vec<(f64, f64)> = shown(series)
            .into_iter()
            .map(|(x, y)| (px(x), py(y)))
            .collect();
        let _ = writeln!(s, "<g><title>{}</title>", escape(&series.name));
        if placed.len() > 1 {
            let points: Vec<String> = placed
                .iter()
                .map(|(x, y)| format!("{x:.1},{y:.1}"))
                .collect();
            let _ = writeln!(
                s,
                r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="1"/>"#,
                points.join(" ")
            );
        }
        for (x, y) in placed {
            marker_svg(&mut s, marker, x, y, colour);
        }
        let _ = writeln!(s, "</g>");

        // Legend entry: a line with the marker, then the name.
        let ly = TOP + 10.0 + 20.0 * k as f64;
        let lx = RIGHT + 20.0;
        let _ = writeln!(
            s,
            r#"<line x1="{lx}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{colour}" stroke-width="1"/>"#,
            lx + 24.0
        );
        marker_svg(&mut s, marker, lx + 12.0, ly, colour);
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}">{}</text>"#,
            lx + 32.0,
            ly + 4.0,
            escape(&series.name)
        );
    }
    s.push_str("</svg>\n");
    std::fs::write(path, s).with_context(|| format!("{}: cannot write the plot", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scatter_svg_writes_a_well_formed_chart() {
        let series = vec![
            Series {
                name: "SH9 (ours)".to_string(),
                points: vec![(0.05, 0.09), (0.2, 0.03), (1.5, 0.004)],
            },
            Series {
                name: "brute <force> & co".to_string(),
                points: vec![(800.0, 0.001), (0.0, 0.5), (f64::NAN, 1.0)],
            },
        ];
        let path = std::env::temp_dir().join(format!(
            "arlight-plot-test-{}-{}.svg",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos()
        ));
        scatter_svg(
            &path,
            "speed & error",
            "GPU ms",
            "relative RMS error",
            true,
            true,
            &series,
        )
        .unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).unwrap();

        assert!(text.starts_with("<svg"), "{}", &text[..40]);
        assert!(text.contains(r#"width="800" height="500""#));
        assert_eq!(text.matches("<svg").count(), 1);
        assert_eq!(text.matches("</svg>").count(), 1);
        assert!(text.trim_end().ends_with("</svg>"));
        assert!(text.contains("SH9 (ours)"));
        assert!(text.contains("brute &lt;force&gt; &amp; co"));
        assert!(text.contains("speed &amp; error"));
        // Every element opened is closed: tags balance (self-closing ones count as both).
        let opened = text.matches('<').count();
        let closing = text.matches("</").count();
        let self_closed = text.matches("/>").count();
        assert_eq!(opened - closing, closing + self_closed, "unbalanced tags");
        // No raw special characters outside markup: every '&' starts an entity.
        for (i, _) in text.match_indices('&') {
            let rest = &text[i..];
            assert!(
                ["&amp;", "&lt;", "&gt;", "&quot;", "&apos;"]
                    .iter()
                    .any(|e| rest.starts_with(e)),
                "bare & at {i}"
            );
        }
        // Log axes: decades from 1e-3 (error 0.001) to 1e3 (800 ms), labelled.
        for label in [">0.001<", ">1<", ">1000<", ">0.01<"] {
            assert!(text.contains(label), "missing tick label {label}");
        }
        // The first series has 3 placeable points and a line; the second only 1 (0 and NaN
        // cannot go on a log axis), so no line.
        assert_eq!(text.matches("<polyline").count(), 1);
    }

    #[test]
    fn linear_axis_ticks() {
        let a = linear_axis(0.13, 0.87);
        assert_eq!(a.lo, 0.0);
        assert!((a.hi - 1.0).abs() < 1e-12);
        let labels: Vec<&str> = a.ticks.iter().map(|t| t.1.as_str()).collect();
        assert_eq!(labels, ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
        // A single value gets a range around it; negative values work.
        let b = linear_axis(-3.0, -3.0);
        assert!(b.lo < -3.0 && b.hi > -3.0);
        let c = linear_axis(-250.0, 1250.0);
        assert!(c.ticks.iter().any(|t| t.1 == "0"), "{:?}", c.ticks);
        assert_eq!(decade_label(-2), "0.01");
        assert_eq!(decade_label(3), "1000");
        assert_eq!(decade_label(-7), "1e-7");
    }
}
