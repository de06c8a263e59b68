//! The `arlight` command as a user runs it: the default render, and one clear line with exit
//! code 1 for bad input.

use std::process::Command;

fn arlight() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_arlight"));
    c.env("ARLIGHT_VALIDATION", "1");
    c
}

fn shared(rel: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(rel)
}

#[test]
fn default_render_writes_a_png_and_prints_pass_times() {
    let out = std::env::temp_dir().join(format!("arlight-cli-{}.png", std::process::id()));
    let run = arlight()
        .args(["render", "--width", "160", "--height", "120", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        run.status.success(),
        "arlight render failed:\n{stdout}\n{stderr}"
    );
    assert!(
        !stderr.contains("vulkan:"),
        "validation messages:\n{stderr}"
    );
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
    let img = image::open(&out).unwrap().to_rgba8();
    assert_eq!(img.dimensions(), (160, 120));
    let _ = std::fs::remove_file(&out);
}

fn expect_user_error(args: &[&std::ffi::OsStr], needle: &str) {
    let run = arlight().args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(
        run.status.code(),
        Some(1),
        "expected exit code 1, stderr:\n{stderr}"
    );
    assert!(
        stderr.contains(needle),
        "stderr should name {needle:?}:\n{stderr}"
    );
    assert!(!stderr.contains("panicked"), "panic:\n{stderr}");
    assert_eq!(
        stderr.trim().lines().count(),
        1,
        "one clear line expected:\n{stderr}"
    );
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
}

/// The number printed after `label` in `text`.
fn number_after(text: &str, label: &str) -> f64 {
    let at = text
        .find(label)
        .unwrap_or_else(|| panic!("no {label:?} in:\n{text}"));
    text[at + label.len()..]
        .trim_start()
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no number after {label:?} in:\n{text}"))
}

#[test]
fn durlach_photos_reconstruct_the_authors_stitch() {
    let dir = shared("camera/durlach");
    let out = std::env::temp_dir().join(format!("arlight-durlach-{}.exr", std::process::id()));
    let run = arlight()
        .args(["capture", "--size", "32", "--frames"])
        .arg(&dir)
        .arg("--poses")
        .arg(dir.join("poses_from_hugin.csv"))
        .arg("--reference")
        .arg(dir.join("stitched_equirect_2048x1024.jpg"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        run.status.success(),
        "arlight capture failed:\n{stdout}\n{stderr}"
    );
    assert!(
        !stderr.contains("vulkan:"),
        "validation messages:\n{stderr}"
    );
    let coverage = number_after(&stdout, "coverage");
    let rms = number_after(&stdout, "luminance relative RMS");
    let yaw = number_after(&stdout, "yaw origin fitted at");
    println!("coverage {coverage}%, luminance rel RMS {rms}, yaw {yaw}");
    // Measured at 32² faces: coverage 86%, RMS 0.13 (0.16 at 128²); the stitch's yaw origin is
    // 28° from solution B's. Loose bounds: the frames are JPEGs, the response and vignetting
    // Hugin solved are not modelled.
    assert!(coverage > 80.0, "{coverage}");
    assert!(rms < 0.25, "{rms}");
    assert!((yaw + 28.0).abs() < 2.0, "{yaw}");
    let cross = image::open(out.with_extension("png")).unwrap();
    assert_eq!((cross.width(), cross.height()), (128, 96));
    for p in [
        out.clone(),
        out.with_extension("png"),
        out.with_extension("vs_reference.png"),
    ] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn capture_names_a_missing_frame() {
    let dir = std::env::temp_dir().join(format!("arlight-empty-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let poses = shared("camera/durlach/poses_from_hugin.csv");
    expect_user_error(
        &[
            "capture".as_ref(),
            "--frames".as_ref(),
            dir.as_os_str(),
            "--poses".as_ref(),
            poses.as_os_str(),
            "--out".as_ref(),
            dir.join("x.exr").as_os_str(),
        ],
        "P1060369.JPG",
    );
}

#[test]
fn a_virtual_phone_session_renders_the_ar_composite() {
    let out = std::env::temp_dir().join(format!("arlight-session-{}.png", std::process::id()));
    let run = arlight()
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
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "session failed:\n{stdout}\n{stderr}");
    assert!(
        !stderr.contains("vulkan:"),
        "validation messages:\n{stderr}"
    );
    let coverage = number_after(&stdout, "coverage");
    assert!(coverage > 20.0 && coverage <= 100.0, "{coverage}\n{stdout}");
    assert_eq!(stdout.matches("  frame ").count(), 5, "{stdout}");
    let img = image::open(&out).unwrap().to_rgba8();
    assert_eq!(img.dimensions(), (96, 72));
    let _ = std::fs::remove_file(&out);
}

#[test]
fn profile_trace_holds_every_pass_of_every_frame() {
    use renderer::spheres::json;
    let dir = std::env::temp_dir();
    let trace = dir.join(format!("arlight-trace-{}.json", std::process::id()));
    let csv = dir.join(format!("arlight-profile-{}.csv", std::process::id()));
    let frames = 5;
    let run = arlight()
        .args([
            "profile", "--frames", "5", "--width", "96", "--height", "72", "--cube", "16",
        ])
        .args(["--spheres", "4", "--trace"])
        .arg(&trace)
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "profile failed:\n{stdout}\n{stderr}");
    assert!(
        !stderr.contains("vulkan:"),
        "validation messages:\n{stderr}"
    );
    let text = std::fs::read_to_string(&trace).unwrap();
    let root = json::parse(&text).unwrap_or_else(|e| panic!("trace is not JSON: {e}"));
    let events = root
        .as_object()
        .unwrap()
        .iter()
        .find(|(k, _)| k == "traceEvents")
        .unwrap()
        .1
        .as_array()
        .unwrap();
    let field = |e: &json::Value, k: &str| -> Option<String> {
        e.as_object()?
            .iter()
            .find(|(n, _)| n == k)
            .map(|(_, v)| match v {
                json::Value::Number(n) => n.clone(),
                json::Value::String(s) => s.clone(),
                _ => String::new(),
            })
    };
    let passes = [
        "capture",
        "cube MIP update",
        "irradiance",
        "GGX prefilter",
        "forward",
        "readback",
    ];
    let mut gpu: Vec<(String, usize, f64, f64)> = Vec::new();
    for e in events {
        if field(e, "cat").as_deref() != Some("gpu") {
            continue;
        }
        let frame: usize = e
            .as_object()
            .unwrap()
            .iter()
            .find(|(k, _)| k == "args")
            .and_then(|(_, a)| field(a, "frame"))
            .unwrap()
            .parse()
            .unwrap();
        let ts: f64 = field(e, "ts").unwrap().parse().unwrap();
        let dur: f64 = field(e, "dur").unwrap().parse().unwrap();
        gpu.push((field(e, "name").unwrap(), frame, ts, dur));
    }
    for p in passes {
        for f in 0..frames {
            let n = gpu.iter().filter(|g| g.0 == p && g.1 == f).count();
            assert_eq!(n, 1, "{p} of frame {f}: {n} events");
        }
    }
    assert_eq!(gpu.len(), passes.len() * frames);
    for f in 0..frames {
        let mut in_frame: Vec<_> = gpu.iter().filter(|g| g.1 == f).collect();
        in_frame.sort_by(|a, b| a.2.total_cmp(&b.2));
        let order: Vec<&str> = in_frame.iter().map(|g| g.0.as_str()).collect();
        assert_eq!(order, passes, "frame {f} out of order");
        for w in in_frame.windows(2) {
            assert!(
                w[0].3 >= 0.0 && w[1].2 + 1e-3 >= w[0].2 + w[0].3,
                "overlap in frame {f}"
            );
        }
    }
    // The printed medians are the trace's.
    for p in passes {
        let mut d: Vec<f64> = gpu.iter().filter(|g| g.0 == p).map(|g| g.3 / 1e3).collect();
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
    }
    assert!(std::fs::read_to_string(&csv).unwrap().lines().count() > passes.len() * frames);
    let _ = std::fs::remove_file(&trace);
    let _ = std::fs::remove_file(&csv);
}

#[test]
fn a_quick_report_regenerates_every_section() {
    let docs = std::env::temp_dir().join(format!("arlight-report-{}", std::process::id()));
    let run = arlight()
        .args(["report", "--quick", "--docs"])
        .arg(&docs)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "report failed:\n{stdout}\n{stderr}");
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
    let _ = std::fs::remove_dir_all(&docs);
}

/// An Xvfb server on a display of its own for the window tests; killed on drop.
struct Xvfb {
    child: std::process::Child,
    display: String,
}

impl Xvfb {
    fn start() -> Xvfb {
        let display = format!(":{}", 90 + std::process::id() % 100);
        let child = Command::new("Xvfb")
            .args([
                display.as_str(),
                "-screen",
                "0",
                "1024x768x24",
                "-nolisten",
                "tcp",
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("Xvfb (Debian's xvfb, installed by .ci/install-deps)");
        // The server is ready when its socket exists.
        let socket = format!("/tmp/.X11-unix/X{}", &display[1..]);
        for _ in 0..100 {
            if std::path::Path::new(&socket).exists() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        Xvfb { child, display }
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
    let common = ["--width", "160", "--height", "120", "--spheres", "4"];
    let run = arlight()
        .env("DISPLAY", &x.display)
        .args(["view", "--frames", "4", "--still", "--cube", "16"])
        .args(common)
        .arg("--screenshot")
        .arg(&shot)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "view failed:\n{stdout}\n{stderr}");
    assert!(
        !stderr.contains("vulkan:"),
        "validation messages:\n{stderr}"
    );
    assert!(
        stdout.contains("presented 4 frames, 1 swapchain"),
        "{stdout}"
    );
    let run = arlight()
        .args([
            "render",
            "--session",
            "4",
            "--session-path",
            "still",
            "--session-cube",
            "16",
        ])
        .args(["--quality", "low"])
        .args(common)
        .arg("--out")
        .arg(&headless)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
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
    let run = arlight()
        .env("DISPLAY", &x.display)
        .args(["view", "--frames", "12", "--resize-test", "--cube", "16"])
        .args(common)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        run.status.success(),
        "resizing view failed:\n{stdout}\n{stderr}"
    );
    assert!(
        !stderr.contains("vulkan:"),
        "validation messages:\n{stderr}"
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
    let run = arlight()
        .args([
            "profile", "--soak", "--frames", "300", "--width", "64", "--height", "48",
        ])
        .args(["--cube", "16", "--spheres", "4", "--max-growth-mib", "8"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "soak failed:\n{stdout}\n{stderr}");
    assert!(
        !stderr.contains("vulkan:"),
        "validation messages:\n{stderr}"
    );
    assert!(
        number_after(&stdout, "growth after warm-up:") <= 8.0,
        "{stdout}"
    );
}
