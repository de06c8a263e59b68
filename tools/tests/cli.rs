//! The `arlight` command as a user runs it: the default render, and one clear line with exit
//! code 1 for bad input.

mod common;
use common::*;
use std::process::Command;

#[test]
fn default_render_writes_a_png_and_prints_pass_times() {
    let out = std::env::temp_dir().join(format!("arlight-cli-{}.png", std::process::id()));
    let json = out.with_extension("json");
    let stdout = run_clean(
        arlight()
            .args(["render", "--width", "160", "--height", "120", "--out"])
            .arg(&out)
            .arg("--json")
            .arg(&json),
        "arlight render failed",
    );
    // The same numbers as JSON: every pass printed is listed, the total is their sum.
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap())
        .unwrap_or_else(|e| panic!("render --json is not strict JSON: {e}"));
    let _ = std::fs::remove_file(&json);
    assert_eq!(
        (v["width"].as_u64(), v["cube_face"].as_u64()),
        (Some(160), Some(128))
    );
    let passes = v["passes"].as_array().unwrap();
    let sum: f64 = passes.iter().map(|p| p["ms"].as_f64().unwrap()).sum();
    assert!(
        (sum - v["total_gpu_ms"].as_f64().unwrap()).abs() < 1e-6,
        "{v}"
    );
    for p in passes {
        let name = p["name"].as_str().unwrap();
        assert!(stdout.contains(name), "{name} in the JSON, not on stdout");
    }
    for pass in [
        "equirect→cube",
        "irradiance",
        "GGX prefilter",
        "forward",
        "readback",
    ] {
        assert!(
            stdout.contains(pass),
            "no GPU time for {pass} in:\n{stdout}"
        );
    }
    // Sizes from the view: 120 rows over 60° want 180 texels per 90° face, nearest power of two
    // 128 (the shipped 1024x512 map would give 256).
    assert!(
        stdout.contains("sizes: 128² cube faces for a 160x120 view at 60° (its own resolution would give 256²); map used as it is"),
        "chosen sizes not printed as expected:\n{stdout}"
    );
    let img = image::open(&out).unwrap().to_rgba8();
    assert_eq!(img.dimensions(), (160, 120));
    let _ = std::fs::remove_file(&out);
}

#[test]
fn bad_inputs_give_one_clear_line_and_exit_code_1() {
    let draco = shared("models/negative/pmndrs_bunny_draco.glb");
    expect_user_error(
        &["render".as_ref(), "--model".as_ref(), draco.as_os_str()],
        "KHR_draco_mesh_compression",
    );
    let hdr = std::fs::read(shared("env/sunset.hdr")).unwrap();
    let truncated =
        std::env::temp_dir().join(format!("arlight-truncated-{}.hdr", std::process::id()));
    std::fs::write(&truncated, &hdr[..hdr.len() / 3]).unwrap();
    expect_user_error(
        &["render".as_ref(), "--env".as_ref(), truncated.as_os_str()],
        "arlight-truncated-",
    );
    let _ = std::fs::remove_file(&truncated);
    expect_user_error(
        &[
            "render".as_ref(),
            "--model".as_ref(),
            "/nonexistent/model.glb".as_ref(),
        ],
        "/nonexistent/model.glb",
    );
    expect_user_error(
        &[
            "render".as_ref(),
            "--device".as_ref(),
            "no-such-gpu".as_ref(),
        ],
        "no-such-gpu",
    );
    // The split-sum fit refuses a map its check cannot reduce before it spends a minute fitting.
    let courtyard =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../renderer/assets/courtyard.hdr");
    expect_user_error(
        &[
            "fit".as_ref(),
            "split-sum".as_ref(),
            "--check-reduce".as_ref(),
            "3".as_ref(),
            "--env".as_ref(),
            courtyard.as_os_str(),
        ],
        "courtyard.hdr: 1024x512 is not divisible by --check-reduce 3",
    );
}

#[test]
fn bench_forward_writes_its_records_as_json() {
    let json =
        std::env::temp_dir().join(format!("arlight-bench-forward-{}.json", std::process::id()));
    run_clean(
        arlight()
            .args([
                "bench",
                "forward",
                "--spheres",
                "0,4",
                "--width",
                "160",
                "--height",
                "120",
            ])
            .args(["--runs", "1", "--json"])
            .arg(&json),
        "bench forward failed",
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let _ = std::fs::remove_file(&json);
    assert!(v["device"].as_str().is_some_and(|d| !d.is_empty()), "{v}");
    let records = v["records"].as_array().unwrap();
    assert_eq!(records.len(), 2, "{v}");
    for (r, spheres) in records.iter().zip([0, 4]) {
        let num = |k: &str| {
            r[k].as_f64()
                .unwrap_or_else(|| panic!("{k} missing in {r}"))
        };
        assert_eq!(num("spheres"), f64::from(spheres));
        assert!(num("forward_ms") > 0.0 && num("unlit_ms") > 0.0, "{r}");
        assert!(
            (num("ratio") - num("forward_ms") / num("unlit_ms")).abs() < 1e-9,
            "{r}"
        );
        // No catcher, no update; with spheres, an update in every timed frame.
        assert_eq!(num("shadow_update_ms") > 0.0, spheres > 0, "{r}");
    }
}

/// The number printed after `label` in `text`.
#[test]
fn a_virtual_phone_session_renders_the_ar_composite() {
    let out = std::env::temp_dir().join(format!("arlight-session-{}.png", std::process::id()));
    let stdout = run_clean(
        arlight()
            .args([
                "render",
                "--session",
                "5",
                "--session-cube",
                "16",
                "--quality",
                "low",
                "--width",
                "96",
                "--height",
                "72",
                "--spheres",
                "4",
                "--out",
            ])
            .arg(&out),
        "session failed",
    );
    let coverage = number_after(&stdout, "coverage");
    assert!(coverage > 20.0 && coverage <= 100.0, "{coverage}\n{stdout}");
    assert_eq!(stdout.matches("  frame ").count(), 5, "{stdout}");
    let img = image::open(&out).unwrap().to_rgba8();
    assert_eq!(img.dimensions(), (96, 72));
    let _ = std::fs::remove_file(&out);
}

#[test]
fn profile_ops_counts_every_pass_and_estimates_a_phone_frame() {
    let path = std::env::temp_dir().join(format!("arlight-ops-{}.json", std::process::id()));
    let frames = 4;
    let stdout = run_clean(
        arlight()
            .args([
                "profile", "--frames", "4", "--width", "64", "--height", "48", "--cube", "16",
            ])
            .args(["--spheres", "4", "--lighting-frames", "2", "--ops"])
            .arg(&path),
        "profile --ops failed",
    );
    assert!(stdout.contains("operation census"), "{stdout}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let _ = std::fs::remove_file(&path);
    assert_eq!(json["frames"], frames);
    assert_eq!(json["cube"], 16);
    let passes = json["passes"].as_array().unwrap();
    let pass = |name: &str| {
        passes
            .iter()
            .find(|p| p["name"] == name)
            .unwrap_or_else(|| panic!("no {name} in {passes:?}"))
    };
    // The phone's frame is 64 × 48: the capture decodes every pixel of it (a thread per 4 × 4
    // block) into the full and the half size, one store per texel of each (`reduction_levels`
    // bounds its texels at 8 to 16 of the frame's pixels: the quarter size is not written); and
    // the forward pass's background shades every pixel the object leaves.
    let capture = pass("capture");
    assert_eq!(capture["stage"], "capture");
    let decode = capture["shaders"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "capture_decode.comp")
        .unwrap();
    let of = |key: &str| decode["mean"][key].as_f64().unwrap();
    assert_eq!(of("image_writes"), f64::from(64 * 48 + 32 * 24));
    assert_eq!(of("invocations"), 256.0, "16 × 12 blocks in 8 × 8 groups");
    let forward = pass("forward");
    assert_eq!(forward["stage"], "forward");
    let shaders = forward["shaders"].as_array().unwrap();
    let fragments: f64 = shaders
        .iter()
        .filter(|s| s["name"].as_str().unwrap().ends_with(".frag"))
        .map(|s| s["mean"]["invocations"].as_f64().unwrap())
        .sum();
    assert!(fragments >= 64.0 * 48.0, "{fragments} fragments");
    // The lighting update spread over 2 frames: the irradiance in the first of each cycle, the
    // glossy filter's pieces in both; every lighting pass samples the cube.
    for (name, ran) in [
        ("cube MIP update", 4),
        ("irradiance", 2),
        ("GGX prefilter", 4),
    ] {
        let p = pass(name);
        assert_eq!(p["frames"], ran, "{name}: {p}");
        assert_eq!(p["stage"], "lighting");
        assert!(p["mean"]["taps"].as_f64().unwrap() > 0.0, "{name}: {p}");
        assert!(p["max"]["alu"].as_f64().unwrap() >= p["mean"]["alu"].as_f64().unwrap());
    }
    // The median of the irradiance's two runs a ≤ b is a (nearest rank, as `profile --json`
    // takes it): at most their average, twice the mean over all 4 frames (2 of which it did not
    // run in), and not 0.
    let irradiance = pass("irradiance");
    let (median, mean) = (&irradiance["median"]["alu"], &irradiance["mean"]["alu"]);
    let (median, mean) = (median.as_f64().unwrap(), mean.as_f64().unwrap());
    assert!(
        median > 0.0 && median <= 2.0 * mean * (1.0 + 1e-9),
        "{irradiance}"
    );
    // The frame is the passes together; the estimate is each pass's slowest pipe, summed.
    let frame_alu = json["frame"]["mean"]["alu"].as_f64().unwrap();
    let sum: f64 = passes
        .iter()
        .map(|p| p["mean"]["alu"].as_f64().unwrap())
        .sum();
    assert!((frame_alu - sum).abs() <= 1e-6 * sum.max(1.0) + passes.len() as f64);
    for e in json["estimates"].as_array().unwrap() {
        let rows = e["passes"].as_array().unwrap();
        assert_eq!(rows.len(), passes.len());
        // A frame's estimate is the sum of its passes' slowest pipes: over the frames at least
        // the sum of the mean frame's (the mean of a maximum is at least the maximum of means).
        let total: f64 = rows.iter().map(|r| r["mean_ms"].as_f64().unwrap()).sum();
        let ms = |k: &str| e["frame_ms"][k].as_f64().unwrap();
        assert!(
            ms("mean") > 0.0 && ms("mean") >= total * (1.0 - 1e-9),
            "{e}"
        );
        assert!(ms("median") <= ms("max") && ms("mean") <= ms("max"), "{e}");
        for r in rows {
            let pipe = |k: &str| r[k].as_f64().unwrap();
            let slowest = pipe("alu_ms").max(pipe("sfu_ms")).max(pipe("tex_ms"));
            assert_eq!(pipe("ms"), slowest, "{r}");
        }
    }
    assert!(!json["estimates"].as_array().unwrap().is_empty());
}

#[test]
fn profile_trace_holds_every_pass_of_every_frame() {
    let dir = std::env::temp_dir();
    let trace = dir.join(format!("arlight-trace-{}.json", std::process::id()));
    let csv = dir.join(format!("arlight-profile-{}.csv", std::process::id()));
    let summary = dir.join(format!("arlight-profile-{}.json", std::process::id()));
    let frames = 5;
    let stdout = run_clean(
        arlight()
            .args([
                "profile", "--frames", "5", "--width", "96", "--height", "72", "--cube", "16",
            ])
            // The whole lighting update in every frame: each pass in each frame.
            .args(["--spheres", "4", "--lighting-frames", "1", "--trace"])
            .arg(&trace)
            .arg("--csv")
            .arg(&csv)
            .arg("--json")
            .arg(&summary),
        "profile failed",
    );
    let text = std::fs::read_to_string(&trace).unwrap();
    let root: serde_json::Value =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("trace is not JSON: {e}"));
    let events = root["traceEvents"].as_array().unwrap();
    let passes = [
        "capture",
        "cube MIP update",
        "irradiance",
        "GGX prefilter",
        // Every frame changes the lighting, so every frame rewrites the shadow texture.
        "shadow update",
        "forward",
        "readback",
    ];
    // (name, frame, start ns, duration ns): the trace's microseconds are exact to the nanosecond.
    let ns = |v: &serde_json::Value| {
        let us = v.as_f64().unwrap();
        assert!(us >= 0.0, "negative time {us}");
        (us * 1e3).round() as u64
    };
    let mut gpu: Vec<(String, usize, u64, u64)> = events
        .iter()
        .filter(|e| e["cat"] == "gpu")
        .map(|e| {
            let frame = e["args"]["frame"].as_u64().unwrap() as usize;
            let name = e["name"].as_str().unwrap().to_owned();
            (name, frame, ns(&e["ts"]), ns(&e["dur"]))
        })
        .collect();
    for p in passes {
        for f in 0..frames {
            let n = gpu.iter().filter(|g| g.0 == p && g.1 == f).count();
            assert_eq!(n, 1, "{p} of frame {f}: {n} events");
        }
    }
    assert_eq!(gpu.len(), passes.len() * frames);
    for f in 0..frames {
        let mut in_frame: Vec<_> = gpu.iter().filter(|g| g.1 == f).collect();
        in_frame.sort_by_key(|g| g.2);
        let order: Vec<&str> = in_frame.iter().map(|g| g.0.as_str()).collect();
        assert_eq!(order, passes, "frame {f} out of order");
    }
    // No two GPU events overlap, within a frame or across frames, to the nanosecond.
    gpu.sort_by_key(|g| g.2);
    for w in gpu.windows(2) {
        assert!(
            w[1].2 >= w[0].2 + w[0].3,
            "{} of frame {} overlaps {} of frame {}",
            w[1].0,
            w[1].1,
            w[0].0,
            w[0].1
        );
    }
    // The printed medians are the trace's, and the JSON summary's.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(json["frames"], frames);
    assert!(json["device"].as_str().is_some_and(|d| !d.is_empty()));
    for key in ["gpu_frame_ms", "cpu_frame_ms"] {
        let q = &json[key];
        let (m, p95, p99) = (q["median"].as_f64(), q["p95"].as_f64(), q["p99"].as_f64());
        assert!(
            matches!((m, p95, p99), (Some(m), Some(a), Some(b)) if 0.0 < m && m <= a && a <= b),
            "{key}: {q}"
        );
    }
    // The lighting stage per frame: its passes of that frame together, and their share.
    let mut lighting: Vec<f64> = (0..frames)
        .map(|f| {
            gpu.iter()
                .filter(|g| {
                    g.1 == f
                        && ["cube MIP update", "irradiance", "GGX prefilter"]
                            .contains(&g.0.as_str())
                })
                .map(|g| g.3 as f64 / 1e6)
                .sum()
        })
        .collect();
    // The frame less its lighting passes, per frame (before the lighting is sorted).
    let mut rest: Vec<f64> = (0..frames)
        .map(|f| {
            let frame: f64 = gpu
                .iter()
                .filter(|g| g.1 == f)
                .map(|g| g.3 as f64 / 1e6)
                .sum();
            frame - lighting[f]
        })
        .collect();
    rest.sort_by(f64::total_cmp);
    let rest_median = json["gpu_frame_less_lighting_ms"]["median"]
        .as_f64()
        .unwrap();
    assert!((rest_median - rest[frames.div_ceil(2) - 1]).abs() <= 1e-6 * rest_median);
    assert!(rest_median < json["gpu_frame_ms"]["median"].as_f64().unwrap());
    lighting.sort_by(f64::total_cmp);
    let lighting_median = json["lighting_ms"]["median"].as_f64().unwrap();
    assert!((lighting_median - lighting[frames.div_ceil(2) - 1]).abs() <= 1e-6 * lighting_median);
    let share = json["lighting_share"]["median"].as_f64().unwrap();
    assert!(0.0 < share && share < 1.0, "lighting share {share}");
    assert_eq!(json["lighting_frames"], 1);
    let listed = json["passes"].as_array().unwrap();
    assert_eq!(listed.len(), passes.len());
    let mut shares = 0.0;
    for p in passes {
        let mut d: Vec<f64> = gpu
            .iter()
            .filter(|g| g.0 == p)
            .map(|g| g.3 as f64 / 1e6)
            .collect();
        d.sort_by(f64::total_cmp);
        let median = d[d.len().div_ceil(2) - 1];
        let line = stdout
            .lines()
            .find(|l| l.starts_with(p) && l[p.len()..].starts_with(' '))
            .unwrap();
        let printed: f64 = line[p.len()..]
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(
            (printed - median).abs() <= 1e-3 + 1e-3 * median,
            "{p}: printed {printed}, trace {median}"
        );
        let entry = listed.iter().find(|e| e["name"] == p).unwrap();
        let stage = match p {
            "capture" => "capture",
            "forward" | "shadow update" => "forward",
            "readback" => "other",
            _ => "lighting",
        };
        assert_eq!(entry["stage"], stage, "{p}");
        let json_median = entry["median_ms"].as_f64().unwrap();
        assert!(
            (json_median - median).abs() <= 1e-9 + 1e-9 * median,
            "{p}: {json_median} against {median}"
        );
        assert!(entry["p95_ms"].as_f64().unwrap() >= json_median);
        assert!(entry["p99_ms"].as_f64().unwrap() >= entry["p95_ms"].as_f64().unwrap());
        shares += entry["share"].as_f64().unwrap();
    }
    assert!(
        shares > 0.5,
        "shares of the median frame add up to {shares}"
    );
    assert!(std::fs::read_to_string(&csv).unwrap().lines().count() > passes.len() * frames);
    for f in [&trace, &csv, &summary] {
        let _ = std::fs::remove_file(f);
    }
}

#[test]
fn a_quick_report_regenerates_every_section() {
    let docs = std::env::temp_dir().join(format!("arlight-report-{}", std::process::id()));
    run_clean(
        arlight().args(["report", "--quick", "--docs"]).arg(&docs),
        "report failed",
    );
    let report = std::fs::read_to_string(docs.join("REPORT.md")).unwrap();
    for section in [
        "## Image-based lighting",
        "## Shadows",
        "## Capture of real photos (durlach)",
        "## Benchmarks",
        "## Profile",
        "commit ",
        "luminance relative RMS",
        "mean_err_vs_mesh",
    ] {
        let found = report.contains(section)
            || std::fs::read_to_string(docs.join("report/shadow_eval.json"))
                .is_ok_and(|j| j.contains(section));
        assert!(found, "{section:?} missing from the report");
    }
    for file in [
        "IBL_EVAL.md",
        "SHADOW_EVAL.md",
        "bench_forward_spheres.csv",
        "profile_trace.json",
    ] {
        assert!(
            docs.join("report").join(file).is_file(),
            "{file} not written"
        );
    }
    // Every JSON it wrote parses with a strict parser (serde_json: no NaN, no bare infinities).
    for entry in std::fs::read_dir(docs.join("report")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json") {
            let text = std::fs::read_to_string(&path).unwrap();
            if let Err(e) = serde_json::from_str::<serde_json::Value>(&text) {
                panic!("{} is not strict JSON: {e}", path.display());
            }
        }
    }
    let _ = std::fs::remove_dir_all(&docs);
}

/// An Xvfb server on a display of its own for the window tests; killed on drop.
struct Xvfb {
    child: std::process::Child,
    display: String,
}

impl Xvfb {
    fn start() -> Xvfb {
        use std::io::BufRead;
        // -displayfd: the server picks a free display and writes its number once it accepts
        // connections (a fixed number can meet a stale lock or socket of an earlier server).
        let mut child = Command::new("Xvfb")
            .args([
                "-displayfd",
                "1",
                "-screen",
                "0",
                "1024x768x24",
                "-nolisten",
                "tcp",
            ])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("Xvfb (Debian's xvfb, installed by .ci/install-deps)");
        let mut line = String::new();
        let out = child.stdout.take().unwrap();
        std::io::BufReader::new(out).read_line(&mut line).unwrap();
        let number: u32 = line.trim().parse().expect("Xvfb wrote no display number");
        Xvfb {
            child,
            display: format!(":{number}"),
        }
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn the_window_presents_what_the_headless_session_renders_and_survives_resizes() {
    let x = Xvfb::start();
    let dir = std::env::temp_dir();
    let shot = dir.join(format!("arlight-view-{}.png", std::process::id()));
    let headless = dir.join(format!("arlight-still-{}.png", std::process::id()));
    // Both spread the lighting update over the 4 frames (the view's time-sliced update, driven
    // the same way headless): one whole cycle.
    let common = [
        "--width",
        "160",
        "--height",
        "120",
        "--spheres",
        "4",
        "--lighting-frames",
        "4",
    ];
    let stdout = run_clean(
        arlight()
            .env("DISPLAY", &x.display)
            .args(["view", "--frames", "4", "--still", "--cube", "16"])
            .args(common)
            .arg("--screenshot")
            .arg(&shot),
        "view failed",
    );
    assert!(
        stdout.contains("presented 4 frames, 1 swapchain"),
        "{stdout}"
    );
    run_clean(
        arlight()
            .args([
                "render",
                "--session",
                "4",
                "--session-path",
                "still",
                "--session-cube",
                "16",
            ])
            .args(["--quality", "high"])
            .args(common)
            .arg("--out")
            .arg(&headless),
        "headless render failed",
    );
    let a = image::open(&shot).unwrap().to_rgb8();
    let b = image::open(&headless).unwrap().to_rgb8();
    assert_eq!(a.dimensions(), b.dimensions());
    let (mut worst, mut sum) = (0i32, 0f64);
    for (p, q) in a.pixels().zip(b.pixels()) {
        for c in 0..3 {
            let d = (i32::from(p[c]) - i32::from(q[c])).abs();
            worst = worst.max(d);
            sum += f64::from(d);
        }
    }
    let mean = sum / (3 * a.width() * a.height()) as f64;
    println!("window screenshot vs headless session: worst {worst} of 255, mean {mean:.3}");
    // The same pass on the same device: equal up to the swapchain's BGRA vs RGBA attachment.
    assert!(worst <= 1 && mean < 0.05, "worst {worst}, mean {mean}");
    // Resizes every 3 frames (to odd sizes too) keep presenting, validation-clean.
    let stdout = run_clean(
        arlight()
            .env("DISPLAY", &x.display)
            .args(["view", "--frames", "12", "--resize-test", "--cube", "16"])
            .args(common),
        "resizing view failed",
    );
    assert!(stdout.contains("presented 12 frames"), "{stdout}");
    let swapchains = number_after(&stdout, "frames,");
    assert!(
        swapchains >= 3.0,
        "the resizes recreated no swapchain:\n{stdout}"
    );
    let _ = std::fs::remove_file(&shot);
    let _ = std::fs::remove_file(&headless);
}

#[test]
fn a_short_soak_keeps_memory_flat() {
    // 300 frames here (the 10 000-frame soak is in the README); validation on.
    let stdout = run_clean(
        arlight()
            .args([
                "profile", "--soak", "--frames", "300", "--width", "64", "--height", "48",
            ])
            .args(["--cube", "16", "--spheres", "4", "--max-growth-mib", "8"]),
        "soak failed",
    );
    assert!(
        number_after(&stdout, "growth after warm-up:") <= 8.0,
        "{stdout}"
    );
}
