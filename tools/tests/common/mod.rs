//! What the command-line tests share: the binary under the validation layer, a clean run, the
//! shared data, the numbers of its output and its one-line errors.
#![allow(dead_code)] // each test binary uses its own part

use std::process::Command;

pub fn arlight() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_arlight"));
    c.env("ARLIGHT_VALIDATION", "1");
    c
}

/// Runs `cmd`, asserts that it succeeded without a validation message, and returns its stdout.
pub fn run_clean(cmd: &mut Command, what: &str) -> String {
    let run = cmd.output().unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{what}:\n{stdout}\n{stderr}");
    assert!(
        !stderr.contains("vulkan:"),
        "validation messages:\n{stderr}"
    );
    stdout
}

pub fn shared(rel: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(rel)
}

pub fn expect_user_error(args: &[&std::ffi::OsStr], needle: &str) {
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

/// The number after `label` in `text`.
pub fn number_after(text: &str, label: &str) -> f64 {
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
