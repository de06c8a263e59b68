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
