//! `arlight report`: regenerates `docs/REPORT.md` from scratch by running every measuring command
//! of the repository on the real data in `../shared/data` and the shipped defaults — the IBL
//! evaluation (with the cmgen, Ramamoorthi & Hanrahan and McGuire comparisons it holds), the shadow
//! evaluation, the durlach capture against the author's stitch, the scaling benchmarks and a
//! profile — each as a child process of this binary, its output kept verbatim in the report with
//! the command line, its duration, the device and driver, the commit and the date.

use anyhow::{bail, Context as _, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args)]
pub struct ReportArgs {
    /// Reduced settings (one map, one model, few points): a check that the report runs (CI).
    #[arg(long)]
    quick: bool,
    /// Where REPORT.md and every table, plot and image go.
    #[arg(long, default_value = "docs")]
    docs: PathBuf,
    /// `../shared/data` [default: beside the repository].
    #[arg(long)]
    data: Option<PathBuf>,
}

/// A path as the report's command lines show it: relative to the current directory (the
/// repository, where `arlight report` runs) where it lies below it or beside it, so the report
/// shows no machine's absolute paths; the child runs share the directory, so the path still works.
fn text(p: &Path) -> String {
    let here = std::env::current_dir().ok();
    let relative = here.as_deref().and_then(|here| {
        // Lexically normalised: `a/b/../c` is `a/c`.
        let mut abs = std::path::PathBuf::new();
        for c in std::path::absolute(p).ok()?.components() {
            match c {
                std::path::Component::ParentDir => {
                    abs.pop();
                }
                std::path::Component::CurDir => {}
                c => abs.push(c),
            }
        }
        if let Ok(r) = abs.strip_prefix(here) {
            return Some(r.to_path_buf());
        }
        let r = abs.as_path().strip_prefix(here.parent()?).ok()?;
        Some(Path::new("..").join(r))
    });
    relative
        .unwrap_or_else(|| p.to_path_buf())
        .display()
        .to_string()
}

fn git_commit() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

fn utc_now() -> String {
    std::process::Command::new("date")
        .args(["-u", "+%Y-%m-%d %H:%M UTC"])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

pub fn run(args: ReportArgs) -> Result<()> {
    let data = args
        .data
        .clone()
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"));
    if !data.is_dir() {
        bail!(
            "{}: the shared data folder is missing (--data)",
            data.display()
        );
    }
    // REPORT.md in --docs, everything it is made of in --docs/report (so the report never
    // overwrites the deeper single studies beside it, e.g. docs/IBL_EVAL.md).
    let sub = args.docs.join("report");
    std::fs::create_dir_all(&sub).with_context(|| format!("creating {}", sub.display()))?;
    let docs = text(&sub);
    let env = |m: &str| text(&data.join("env").join(m));
    let models = |m: &str| text(&data.join("models").join(m));
    let durlach = data.join("camera/durlach");
    let bunny = text(&renderer::default_model_path());
    let all_maps: Vec<String> = renderer::envmap::REAL_MAPS.iter().map(|m| env(m)).collect();
    let device: Vec<String> = crate::gpu_options()
        .device
        .iter()
        .flat_map(|d| ["--device".to_string(), d.clone()])
        .collect();
    let strs = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    // Each step's settings, quick (the test suite's) or full. The full run is sized to finish
    // within 15 minutes on the 2-core lavapipe machine: fewer directions and runs than each
    // command's defaults (those are for deeper single studies).
    let pick = |quick: &[&str], full: &[&str]| strs(if args.quick { quick } else { full });
    let (maps, shadow_models, shadow_envs) = if args.quick {
        (
            vec![env("courtyard.hdr")],
            vec![bunny.clone()],
            vec![env("courtyard.hdr")],
        )
    } else {
        (
            all_maps,
            vec![
                bunny.clone(),
                models("Duck_threejs_reexport.glb"),
                models("pmndrs_suzi.glb"),
            ],
            ["courtyard.hdr", "sunset.hdr", "studio.hdr", "forest.hdr"]
                .map(env)
                .to_vec(),
        )
    };
    let steps: Vec<(&str, Vec<String>)> = vec![
        (
            "Image-based lighting",
            [
                strs(&["eval", "ibl", "--env"]),
                maps,
                pick(
                    &["--directions", "400", "--glossy-directions", "24"],
                    &["--directions", "2000", "--glossy-directions", "100"],
                ),
                strs(&["--runs", "1", "--docs"]),
                vec![docs.clone()],
            ]
            .concat(),
        ),
        (
            "Shadows",
            [
                strs(&["eval", "shadows", "--model"]),
                shadow_models,
                strs(&["--env"]),
                shadow_envs,
                pick(
                    &[
                        "--counts",
                        "1,8",
                        "--samples",
                        "5000",
                        "--grid",
                        "8",
                        "--width",
                        "160",
                        "--height",
                        "90",
                    ],
                    &["--counts", "1,4,16,64,256"],
                ),
                strs(&["--runs", "1", "--docs"]),
                vec![docs.clone()],
            ]
            .concat(),
        ),
        (
            "Capture of real photos (durlach)",
            [
                strs(&["capture", "--size"]),
                pick(&["16"], &["128"]),
                vec![
                    "--frames".into(),
                    text(&durlach),
                    "--poses".into(),
                    text(&durlach.join("hugin_B_commitf1242cf_upright.pto")),
                    "--reference".into(),
                    text(&durlach.join("stitched_equirect_2048x1024.jpg")),
                    "--reference-pto".into(),
                    text(&durlach.join("hugin_A_commit7cbe306_roll180.pto")),
                    "--out".into(),
                    text(&sub.join("durlach_capture.exr")),
                ],
            ]
            .concat(),
        ),
        (
            "Benchmarks",
            [
                strs(&["bench", "all"]),
                pick(&["--quick"], &[]),
                vec!["--docs".into(), docs.clone()],
            ]
            .concat(),
        ),
        (
            "Profile",
            [
                strs(&["profile"]),
                pick(
                    &[
                        "--frames",
                        "3",
                        "--width",
                        "96",
                        "--height",
                        "72",
                        "--cube",
                        "16",
                        "--spheres",
                        "4",
                    ],
                    &[],
                ),
                vec![
                    "--trace".into(),
                    text(&sub.join("profile_trace.json")),
                    "--csv".into(),
                    text(&sub.join("profile.csv")),
                ],
            ]
            .concat(),
        ),
    ];
    let exe = std::env::current_exe().context("finding the arlight binary")?;
    let t0 = Instant::now();
    let mut md = String::from("# arlight: speed against error, every stage\n\n");
    let mut device_line = String::new();
    let mut sections = String::new();
    let n = steps.len();
    for (k, (title, mut argv)) in steps.into_iter().enumerate() {
        argv.extend(device.iter().cloned());
        let line = format!("arlight {}", argv.join(" "));
        // The progress: a bar of the steps done and the elapsed time, redrawn on stderr.
        let bar: String = (0..n).map(|i| if i < k { '#' } else { '.' }).collect();
        eprint!(
            "\r[{bar}] {}/{n} {title} ({:.0} s so far)   ",
            k + 1,
            t0.elapsed().as_secs_f64()
        );
        let t = Instant::now();
        let out = std::process::Command::new(&exe)
            .args(&argv)
            .output()
            .with_context(|| format!("running {line}"))?;
        let secs = t.elapsed().as_secs_f64();
        let stdout = String::from_utf8_lossy(&out.stdout);
        // Validation messages (ARLIGHT_VALIDATION=1) are failures here as everywhere.
        let stderr = String::from_utf8_lossy(&out.stderr);
        if let Some(l) = stderr.lines().find(|l| l.starts_with("vulkan:")) {
            bail!("{line}: {l}");
        }
        if !out.status.success() {
            bail!(
                "{line} failed: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            );
        }
        if device_line.is_empty() {
            if let Some(l) = stdout.lines().find(|l| l.starts_with("device: ")) {
                device_line = l["device: ".len()..].to_string();
            }
        }
        let _ = writeln!(sections, "## {title}\n\n`{line}` ({secs:.0} s)\n");
        // The evaluations write a markdown document: embedded as markdown (headings one level
        // down, links into report/). The other commands' output is kept as printed.
        let doc = match argv.get(1).map(String::as_str) {
            Some("ibl") if argv[0] == "eval" => Some(sub.join("IBL_EVAL.md")),
            Some("shadows") if argv[0] == "eval" => Some(sub.join("SHADOW_EVAL.md")),
            _ => None,
        };
        match doc.map(|p| {
            std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))
        }) {
            Some(text) => {
                for l in text?.lines().skip(1) {
                    let l = if l.starts_with('#') {
                        format!("##{l}")
                    } else {
                        l.to_string()
                    };
                    let _ = writeln!(sections, "{}", l.replace("](", "](report/"));
                }
                let _ = writeln!(sections);
            }
            None => {
                let _ = writeln!(sections, "```");
                for l in stdout.lines().filter(|l| !l.starts_with("device: ")) {
                    let _ = writeln!(sections, "{l}");
                }
                let _ = writeln!(sections, "```\n");
            }
        }
    }
    eprintln!(
        "\r[{}] done in {:.0} s{}",
        "#".repeat(n),
        t0.elapsed().as_secs_f64(),
        " ".repeat(30)
    );
    let _ = writeln!(
        md,
        "Regenerated by `arlight report{}` in {:.0} s on {device_line}{}, commit {}, {}. Each section is \
         the output of the command it names, run as a child process; the detailed tables, plots and \
         images are in [report/](report/): [IBL_EVAL.md](report/IBL_EVAL.md) (diffuse and glossy methods \
         on the real maps, with Filament's cmgen, Ramamoorthi & Hanrahan's SH9 and McGuire et al. \
         2013), [SHADOW_EVAL.md](report/SHADOW_EVAL.md), `bench_*.csv`/`.svg` (scaling curves, each \
         stage as a ratio to a baseline measured in the same run), `profile_trace.json` (Perfetto) and \
         `profile.csv`.\n",
        if args.quick { " --quick" } else { "" },
        t0.elapsed().as_secs_f64(),
        if device_line.contains("llvmpipe") {
            " — lavapipe is CPU emulation of a GPU, not a phone"
        } else {
            ""
        },
        git_commit(),
        utc_now()
    );
    md += &sections;
    let path = args.docs.join("REPORT.md");
    std::fs::write(&path, md).with_context(|| format!("writing {}", path.display()))?;
    println!(
        "wrote {} in {:.0} s",
        path.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
