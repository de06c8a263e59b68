//! `arlight bench capture`: the capture pass's GPU time per frame at phone frame sizes and cube
//! sizes, as a ratio to a copy kernel that moves the same bytes, measured in the same run
//! (`shaders-glsl/bench_copy.comp`). Virtual-phone NV21 frames of the shipped courtyard map along
//! the scan path; the median over the frames after a warm-up.

use crate::bench_forward;
use crate::stats::median;
use anyhow::{Context as _, Result};
use ash::vk;
use renderer::ash;
use renderer::capture::{self, Capture, CaptureSettings};
use renderer::context::Context;
use renderer::environment::{self, Environment};
use renderer::gpu::{self, Bind, Timestamps};
use renderer::virtual_phone::{self, PhoneFormat, PhoneSettings};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct BenchCaptureArgs {
    /// Frames per configuration (after 2 warm-up frames).
    #[arg(long, default_value_t = 8)]
    frames: usize,
    /// CSV output.
    #[arg(long, default_value = "bench_capture.csv")]
    csv: PathBuf,
    /// Also write the records as JSON here: {device, records: [{frame, faces, capture_ms,
    /// copy_ms, ratio, texels}]} (frame "640x480", faces the cube's face size).
    #[arg(long)]
    json: Option<PathBuf>,
}

pub fn run(args: BenchCaptureArgs) -> Result<()> {
    if args.frames == 0 {
        anyhow::bail!("--frames must be at least 1 (the median of no frame is undefined)");
    }
    let ctx = Context::new(&crate::context_desc())?;
    let device = ctx.device_description();
    println!("device: {device}");
    let eq = crate::assets::environment(None)?;
    let mut csv = String::from("width,height,face,capture_ms,copy_ms,ratio,texels_per_frame\n");
    println!("frame      faces  capture ms  copy ms  ratio  texels/frame");
    let mut records = Vec::new();
    for (w, h) in [(640u32, 480u32), (1280, 720), (1920, 1080)] {
        let phone = PhoneSettings {
            width: w,
            height: h,
            format: PhoneFormat::Nv21 { padding: 64 },
            ..Default::default()
        };
        let path = virtual_phone::scan_path(args.frames + 2);
        let frames: Vec<_> = path
            .iter()
            .take(args.frames + 2)
            .enumerate()
            .map(|(i, q)| virtual_phone::capture_frame(&eq, *q, &phone, i as u64))
            .collect();
        for size in [128u32, 256] {
            let CaptureTiming {
                capture_ms: cap_ms,
                copy_ms,
                ratio,
                texels,
            } = measure(&ctx, &frames, size)?;
            println!("{w:>4}x{h:<5} {size:>4}²  {cap_ms:>10.2}  {copy_ms:>7.2}  {ratio:>5.2}  {texels:>12.0}");
            let _ = writeln!(
                csv,
                "{w},{h},{size},{cap_ms:.3},{copy_ms:.3},{ratio:.2},{texels:.0}"
            );
            records.push(serde_json::json!({
                "frame": format!("{w}x{h}"),
                "faces": size,
                "capture_ms": cap_ms,
                "copy_ms": copy_ms,
                "ratio": ratio,
                "texels": texels,
            }));
        }
    }
    if let Some(dir) = args.csv.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&args.csv, csv)?;
    println!("wrote {} ({device})", args.csv.display());
    if let Some(path) = &args.json {
        crate::json::write(
            path,
            &serde_json::json!({"device": device, "records": records}),
        )?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// `bench_copy.comp`: copies (and expands) `src_words` into `dst_words`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CopyPush {
    src_words: u32,
    dst_words: u32,
    /// Invocations per row of the grid.
    row: u32,
}

/// Medians over the frames after two warm-ups.
struct CaptureTiming {
    capture_ms: f64,
    copy_ms: f64,
    /// The median of each frame's capture / copy (the two run back to back in one submission, so
    /// the machine's drift between frames cancels; the ratio of the medians moved by ±0.2 between
    /// runs on the 2-core machine).
    ratio: f64,
    /// Texels the projection ran over per frame.
    texels: f64,
}

fn measure(
    ctx: &Context,
    frames: &[virtual_phone::PhoneFrame],
    size: u32,
) -> Result<CaptureTiming> {
    // Freed when this returns, on every path (run_commands waits for each frame).
    let env = gpu::guard(ctx, Environment::new(ctx, size)?);
    let mut cap = gpu::guard(ctx, Capture::new(ctx, &env, CaptureSettings::default())?);
    let kernel = gpu::Kernel::<CopyPush>::new(ctx, &renderer::shaders::BENCH_COPY_COMP)?;
    let kernel = gpu::guard(ctx, kernel);
    let mut ts = gpu::guard(ctx, Timestamps::new(ctx, 3)?);
    // The copy's buffers live as long as the capture's images, so both write warm memory: with
    // buffers made per frame the copy wrote fresh pages each frame (1920×1080 into 128² faces on
    // lavapipe: 41–43 ms against 33 ms). Sized for the frame and every texel of the cube; each
    // frame copies its own share.
    let Some(first) = frames.first() else {
        anyhow::bail!("no frame to time");
    };
    let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
    let src = gpu::create_buffer_with_data(ctx, &first.bytes, usage, "copy src")?;
    let mut src = gpu::guard(ctx, src);
    let pixels = u64::from(first.desc.width * first.desc.height);
    let dst_capacity = (pixels + 6 * u64::from(size) * u64::from(size)) * 16;
    let dst = gpu::guard(
        ctx,
        gpu::create_storage_buffer(ctx, dst_capacity, "copy dst")?,
    );
    let set = kernel.set(
        ctx,
        &[
            Bind::StorageBuffer(src.handle),
            Bind::StorageBuffer(dst.handle),
        ],
    )?;
    let set = gpu::guard(ctx, set);
    {
        let (mut cap_ms, mut copy_ms, mut texels) = (Vec::new(), Vec::new(), Vec::new());
        let mut ratios = Vec::new();
        for (i, f) in frames.iter().enumerate() {
            let planes = f.planes();
            let report =
                cap.submit_frame(ctx, &format!("frame {i}"), &f.desc, &planes, &f.camera)?;
            gpu::write_buffer(&mut src, &f.bytes)?;
            let dst_bytes = (f.desc.width * f.desc.height) as u64 * 16 + report.texels * 16;
            // Rows of at most 65535 workgroups (the smallest maxComputeWorkGroupCount), as even
            // as they divide: full rows of 65535 launched up to half of the groups past the end
            // (at 1920×1080 into 256² faces, which made that copy 1.5x slower).
            let dst_words = (dst_bytes / 4) as u32;
            let group = kernel.shader.local_size[0];
            let groups = dst_words.div_ceil(group);
            let rows = groups.div_ceil(65535);
            let threads = [groups.div_ceil(rows) * group, rows, 1];
            let push = CopyPush {
                src_words: (f.bytes.len() / 4) as u32,
                dst_words,
                row: threads[0],
            };
            ctx.run_commands(|cmd| {
                ts.reset(ctx, cmd);
                let mut changed = environment::Faces::NONE;
                ts.pass(ctx, cmd, "capture", || {
                    changed = capture::record_capture(ctx, cmd, &mut cap, &env)
                });
                environment::record_mip_update(ctx, cmd, &env, changed);
                ts.pass(ctx, cmd, "copy", || {
                    kernel.dispatch(ctx, cmd, *set, &push, threads)
                });
                Ok(())
            })?;
            let t = ts.read(ctx)?;
            if i >= 2 {
                cap_ms.push(t[0].1);
                copy_ms.push(t[1].1);
                ratios.push(t[0].1 / t[1].1.max(1e-9));
                texels.push(report.texels as f64);
            }
        }
        Ok(CaptureTiming {
            capture_ms: median(cap_ms),
            copy_ms: median(copy_ms),
            ratio: median(ratios),
            texels: median(texels),
        })
    }
}

#[derive(clap::Args)]
pub struct BenchAllArgs {
    /// One point per curve and fewer frames (for CI).
    #[arg(long)]
    quick: bool,
    /// Where the CSVs and plots go (`arlight report` passes docs/report).
    #[arg(long, default_value = ".")]
    docs: PathBuf,
    /// Also write every table as JSON here: {device, tables: {name: [row, ...]}}, a row per CSV
    /// line keyed by its header (name: the CSV's file stem, e.g. bench_forward_spheres).
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Writes one table of `bench all` as `<name>.csv` in `--docs` and keeps it for `--json`.
fn write_table(
    docs: &Path,
    tables: &mut serde_json::Map<String, serde_json::Value>,
    name: &str,
    csv: &str,
) -> Result<()> {
    let path = docs.join(format!("{name}.csv"));
    std::fs::write(&path, csv).with_context(|| format!("writing {}", path.display()))?;
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    // Every field this command writes is a number (no quoting needed or used).
    let rows = lines
        .map(|line| {
            let row = header.iter().zip(line.split(',')).map(|(key, field)| {
                let value = field
                    .parse::<f64>()
                    .map(serde_json::Value::from)
                    .unwrap_or_else(|_| field.into());
                (key.to_string(), value)
            });
            serde_json::Value::Object(row.collect())
        })
        .collect();
    tables.insert(name.to_string(), serde_json::Value::Array(rows));
    Ok(())
}

/// Every scaling curve, each stage as a ratio to a baseline measured in the same run:
/// capture against the copy kernel (frame 480p…1080p, faces 128² and 256²); the environment and
/// convolution passes per cube face size 32…512, SH9 on the GPU against Filament's cmgen on the
/// same map when it is installed; the forward pass with IBL and shadows against the same pass
/// unlit, per sphere count 1…256 and per render size 480p…1440p. Tables on stdout, CSVs and SVG
/// plots in `--docs`.
pub fn run_all(args: BenchAllArgs) -> Result<()> {
    use crate::plot::{scatter_svg, Series};
    use renderer::convolve::{Diffuse, IblDesc};
    let ctx = Context::new(&crate::context_desc())?;
    let device = ctx.device_description();
    println!("device: {device}");
    std::fs::create_dir_all(&args.docs)?;
    let eq = crate::assets::environment(None)?;
    let model = crate::assets::model(None)?;
    let runs = if args.quick { 1 } else { 3 };
    let mut tables = serde_json::Map::new();

    // 1. Capture against the copy kernel, per frame size.
    let sizes: &[(u32, u32)] = if args.quick {
        &[(640, 480)]
    } else {
        &[(640, 480), (1280, 720), (1920, 1080)]
    };
    let faces: &[u32] = if args.quick { &[128] } else { &[128, 256] };
    let mut csv = String::from("width,height,face,capture_ms,copy_ms,ratio\n");
    let mut capture_series: Vec<Series> = Vec::new();
    println!("\ncapture (NV21 virtual-phone frames) against a copy kernel moving the same bytes");
    for &face in faces {
        let mut points = Vec::new();
        for &(w, h) in sizes {
            let phone = PhoneSettings {
                width: w,
                height: h,
                format: PhoneFormat::Nv21 { padding: 64 },
                ..Default::default()
            };
            let n = if args.quick { 3 } else { 8 };
            let frames: Vec<_> = virtual_phone::scan_path(n)
                .iter()
                .take(n)
                .enumerate()
                .map(|(i, q)| virtual_phone::capture_frame(&eq, *q, &phone, i as u64))
                .collect();
            let t = measure(&ctx, &frames, face)?;
            let (c, k, r) = (t.capture_ms, t.copy_ms, t.ratio);
            println!("  {w}x{h} into {face}²: capture {c:.2} ms, copy {k:.2} ms, ratio {r:.2}");
            let _ = writeln!(csv, "{w},{h},{face},{c:.3},{k:.3},{r:.3}");
            points.push((f64::from(h), r));
        }
        capture_series.push(Series {
            name: format!("{face}² faces"),
            points,
        });
    }
    write_table(&args.docs, &mut tables, "bench_capture_scaling", &csv)?;
    scatter_svg(
        &args.docs.join("bench_capture_scaling.svg"),
        "Capture per frame as a ratio to a copy of the same bytes",
        "frame height (px)",
        "capture / copy",
        false,
        false,
        &capture_series,
    )?;

    // 2. Environment and convolution passes per cube face size; SH9 against cmgen.
    let cube_sizes: &[u32] = if args.quick {
        &[64]
    } else {
        &[32, 64, 128, 256, 512]
    };
    let mut csv = String::from(
        "face,equirect_to_cube_ms,mip_ms,irradiance_brute_ms,irradiance_sh9_ms,irradiance_lights_ms,prefilter_ms\n",
    );
    let mut conv_series = vec![
        Series {
            name: "irradiance, brute force".into(),
            points: Vec::new(),
        },
        Series {
            name: "irradiance, SH9".into(),
            points: Vec::new(),
        },
        Series {
            name: "irradiance, dominant lights".into(),
            points: Vec::new(),
        },
        Series {
            name: "GGX prefilter".into(),
            points: Vec::new(),
        },
        Series {
            name: "equirect→cube".into(),
            points: Vec::new(),
        },
    ];
    println!("\nenvironment and convolution per cube face size (courtyard)");
    let mut sh9_ms = 0.0;
    for &size in cube_sizes {
        let pass =
            |t: &[(&'static str, f64)], n: &str| t.iter().find(|p| p.0 == n).map_or(0.0, |p| p.1);
        let mut brute = Vec::new();
        let mut sh = Vec::new();
        let mut lit = Vec::new();
        for _ in 0..runs {
            let desc = IblDesc {
                diffuse: Diffuse::BruteForce,
                ..IblDesc::default()
            };
            let (l, t) = renderer::render::prepare_lighting(&ctx, &eq, Some(size), desc)?;
            gpu::destroy(&ctx, l);
            brute.push(t);
            let desc = IblDesc {
                diffuse: Diffuse::Sh9 { hanning: 0.0 },
                ..IblDesc::default()
            };
            let (l, t) = renderer::render::prepare_lighting(&ctx, &eq, Some(size), desc)?;
            gpu::destroy(&ctx, l);
            sh.push(t);
            let desc = IblDesc {
                diffuse: Diffuse::Lights(Default::default()),
                ..IblDesc::default()
            };
            let (l, t) = renderer::render::prepare_lighting(&ctx, &eq, Some(size), desc)?;
            gpu::destroy(&ctx, l);
            lit.push(t);
        }
        let m = |v: &[Vec<(&'static str, f64)>], n: &str| {
            median(v.iter().map(|t| pass(t, n)).collect())
        };
        let (e2c, mip, irr, sh9, lights, pre) = (
            m(&brute, "equirect→cube"),
            m(&brute, "cube MIP chain"),
            m(&brute, "irradiance"),
            m(&sh, "irradiance"),
            m(&lit, "irradiance"),
            m(&brute, "GGX prefilter"),
        );
        sh9_ms = sh9;
        println!("  {size:>3}²: equirect→cube {e2c:.2}, MIP {mip:.2}, irradiance brute {irr:.2} / SH9 {sh9:.2} / lights {lights:.2}, prefilter {pre:.2} ms");
        let _ = writeln!(
            csv,
            "{size},{e2c:.3},{mip:.3},{irr:.3},{sh9:.3},{lights:.3},{pre:.3}"
        );
        for (s, v) in conv_series.iter_mut().zip([irr, sh9, lights, pre, e2c]) {
            s.points.push((f64::from(size), v.max(1e-3)));
        }
    }
    write_table(&args.docs, &mut tables, "bench_cube_scaling", &csv)?;
    scatter_svg(
        &args.docs.join("bench_cube_scaling.svg"),
        "Environment and convolution passes per cube face size",
        "cube face size (texels)",
        "GPU ms",
        true,
        true,
        &conv_series,
    )?;
    // cmgen, the peer, on the same map (CPU; SH9 of bands 0..2).
    let cmgen = std::process::Command::new("cmgen")
        .arg("--help")
        .output()
        .is_ok();
    if cmgen {
        let dir = std::env::temp_dir().join(format!("arlight-cmgen-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let t = std::time::Instant::now();
        let out = std::process::Command::new("cmgen")
            .arg("--sh=3")
            .arg(format!("--sh-output={}", dir.join("sh.txt").display()))
            .arg(crate::assets::environment_file(None)?)
            .current_dir(&dir)
            .output()?;
        let cmgen_ms = t.elapsed().as_secs_f64() * 1e3;
        let _ = std::fs::remove_dir_all(&dir);
        if out.status.success() {
            println!(
                "  SH9 on the GPU {sh9_ms:.2} ms against cmgen --sh=3 (CPU, same map, whole process) {cmgen_ms:.0} ms: ratio {:.2e}",
                sh9_ms / cmgen_ms
            );
            let csv = format!(
                "sh9_gpu_ms,cmgen_ms,ratio\n{sh9_ms:.3},{cmgen_ms:.1},{:.4}\n",
                sh9_ms / cmgen_ms
            );
            write_table(&args.docs, &mut tables, "bench_sh9_vs_cmgen", &csv)?;
        } else {
            println!(
                "  cmgen failed: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            );
        }
    } else {
        println!(
            "  cmgen is not installed (apt-get install libfilament-tools): no SH9 peer timing"
        );
    }

    // 3. and 4. The forward pass against the same pass unlit.
    let (lighting, _) =
        renderer::render::prepare_lighting(&ctx, &eq, Some(128), IblDesc::default())?;
    let result = (|| -> Result<()> {
        let counts: &[usize] = if args.quick {
            &[16]
        } else {
            &[1, 4, 16, 64, 100, 256]
        };
        let mut csv = String::from("spheres,forward_ms,unlit_ms,ratio,shadow_update_ms\n");
        println!("\nforward pass with IBL and shadows against the same pass unlit, 1280x720");
        let t = bench_forward::measure(&ctx, &lighting, &model, None, (1280, 720), runs)?;
        let (lit, unlit, ratio) = (t.forward_ms, t.unlit_ms, t.ratio);
        println!("  no shadow: {lit:.2} ms, unlit {unlit:.2} ms, ratio {ratio:.2}");
        let _ = writeln!(csv, "0,{lit:.3},{unlit:.3},{ratio:.3},0");
        let records =
            bench_forward::records(&ctx, &lighting, &model, &eq, counts, (1280, 720), runs)?;
        let mut points = Vec::new();
        let mut updates = Vec::new();
        for r in &records {
            let _ = writeln!(
                csv,
                "{},{:.3},{:.3},{:.3},{:.3}",
                r.spheres, r.forward_ms, r.unlit_ms, r.ratio, r.shadow_update_ms
            );
            points.push((r.spheres as f64, r.ratio));
            updates.push((r.spheres as f64, r.shadow_update_ms / r.unlit_ms.max(1e-9)));
        }
        write_table(&args.docs, &mut tables, "bench_forward_spheres", &csv)?;
        scatter_svg(
            &args.docs.join("bench_forward_spheres.svg"),
            "Forward pass with IBL and shadows as a ratio to the same pass unlit, 1280×720",
            "spheres",
            "forward / unlit",
            true,
            false,
            &[
                Series {
                    name: "forward pass (one texture fetch per ground pixel)".into(),
                    points,
                },
                Series {
                    name: "shadow update, when spheres or lighting change".into(),
                    points: updates,
                },
            ],
        )?;
        let renders: &[(u32, u32)] = if args.quick {
            &[(854, 480)]
        } else {
            &[(854, 480), (1280, 720), (1920, 1080), (2560, 1440)]
        };
        let sh = bench_forward::shadows_for(&model, &eq, 16)?;
        let mut csv = String::from("width,height,forward_ms,unlit_ms,ratio\n");
        let mut points = Vec::new();
        println!("\nforward pass (16 spheres) against the same pass unlit, per render size");
        for &(w, h) in renders {
            let t = bench_forward::measure(&ctx, &lighting, &model, Some(&sh), (w, h), runs)?;
            let (f, u, ratio) = (t.forward_ms, t.unlit_ms, t.ratio);
            println!("  {w}x{h}: {f:.2} ms, unlit {u:.2} ms, ratio {ratio:.2}");
            let _ = writeln!(csv, "{w},{h},{f:.3},{u:.3},{ratio:.3}");
            points.push((f64::from(h), ratio));
        }
        write_table(&args.docs, &mut tables, "bench_forward_sizes", &csv)?;
        scatter_svg(
            &args.docs.join("bench_forward_sizes.svg"),
            "Forward pass (IBL, 16 shadow spheres) as a ratio to the same pass unlit",
            "render height (px)",
            "forward / unlit",
            false,
            false,
            &[Series {
                name: "16 spheres, the default combination".into(),
                points,
            }],
        )?;
        Ok(())
    })();
    gpu::destroy(&ctx, lighting);
    result?;
    println!(
        "\nwrote the bench_*.csv and bench_*.svg files in {} ({device})",
        args.docs.display()
    );
    if let Some(path) = &args.json {
        let record = serde_json::json!({ "device": device, "tables": tables });
        crate::json::write(path, &record)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
