//! `arlight bench capture`: the capture pass's GPU time per frame at phone frame sizes and cube
//! sizes, as a ratio to a copy kernel that moves the same bytes, measured in the same run
//! (`shaders-glsl/bench_copy.comp`). Virtual-phone NV21 frames of the shipped courtyard map along
//! the scan path; the median over the frames after a warm-up.

use anyhow::Result;
use ash::vk;
use renderer::ash;
use renderer::capture::{self, Capture, CaptureSettings};
use renderer::context::{Context, ContextDesc};
use renderer::environment::{self, Environment};
use renderer::gpu::{self, Bind, Timestamps};
use renderer::virtual_phone::{self, PhoneFormat, PhoneSettings};
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct BenchCaptureArgs {
    /// Frames per configuration (after 2 warm-up frames).
    #[arg(long, default_value_t = 8)]
    frames: usize,
    /// CSV output.
    #[arg(long, default_value = "docs/bench_capture.csv")]
    csv: PathBuf,
    #[arg(long)]
    device: Option<String>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

pub fn run(args: BenchCaptureArgs) -> Result<()> {
    let ctx = Context::new(&ContextDesc {
        device_name: args.device.clone(),
        ..Default::default()
    })?;
    let device = ctx.device_description();
    println!("device: {device}");
    let eq = renderer::envmap::load_equirect(&renderer::default_environment_path())?;
    let mut csv = String::from("width,height,face,capture_ms,copy_ms,ratio,texels_per_frame\n");
    println!("frame      faces  capture ms  copy ms  ratio  texels/frame");
    for (w, h) in [(640u32, 480u32), (1920, 1080)] {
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
            let (cap_ms, copy_ms, texels) = measure(&ctx, &frames, size)?;
            let ratio = cap_ms / copy_ms.max(1e-9);
            println!("{w:>4}x{h:<5} {size:>4}²  {cap_ms:>10.2}  {copy_ms:>7.2}  {ratio:>5.1}  {texels:>12.0}");
            let _ = writeln!(
                csv,
                "{w},{h},{size},{cap_ms:.3},{copy_ms:.3},{ratio:.2},{texels:.0}"
            );
        }
    }
    if let Some(dir) = args.csv.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&args.csv, csv)?;
    println!("wrote {} ({device})", args.csv.display());
    Ok(())
}

/// Median capture and copy times over the frames after two warm-ups, and texels per frame.
fn measure(
    ctx: &Context,
    frames: &[virtual_phone::PhoneFrame],
    size: u32,
) -> Result<(f64, f64, f64)> {
    let env = Environment::new(ctx, size)?;
    let mut cap = Capture::new(ctx, &env, CaptureSettings::default())?;
    let kernel = gpu::create_kernel(
        ctx,
        renderer::shaders::BENCH_COPY_COMP,
        "bench_copy",
        &[vk::DescriptorType::STORAGE_BUFFER; 2],
        8,
    )?;
    let result = (|| {
        let (mut cap_ms, mut copy_ms, mut texels) = (Vec::new(), Vec::new(), Vec::new());
        for (i, f) in frames.iter().enumerate() {
            let planes = f.planes();
            let report =
                cap.submit_frame(ctx, &format!("frame {i}"), &f.desc, &planes, &f.camera)?;
            let dst_bytes = (f.desc.width * f.desc.height) as u64 * 16 + report.texels * 16;
            let src = gpu::create_buffer_with_data(
                ctx,
                &f.bytes,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                "copy src",
            )?;
            let dst = gpu::create_buffer(
                ctx,
                dst_bytes,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                gpu::MemoryLocation::GpuOnly,
                "copy dst",
            )?;
            let set = gpu::allocate_set(
                ctx,
                kernel.set_layout,
                &[
                    Bind::StorageBuffer(src.handle),
                    Bind::StorageBuffer(dst.handle),
                ],
            )?;
            let mut ts = Timestamps::new(ctx, 3)?;
            let src_words = (src.size / 4) as u32;
            let dst_words = (dst_bytes / 4) as u32;
            let run = ctx.run_commands(|cmd| {
                ts.reset(ctx, cmd);
                let mut changed = environment::Faces::NONE;
                ts.pass(ctx, cmd, "capture", || {
                    changed = capture::record_capture(ctx, cmd, &mut cap, &env)
                });
                environment::record_mip_update(ctx, cmd, &env, changed);
                let groups = dst_words.div_ceil(64);
                ts.pass(ctx, cmd, "copy", || {
                    gpu::dispatch(
                        ctx,
                        cmd,
                        &kernel,
                        set,
                        &[src_words, dst_words],
                        [groups.min(65535), groups.div_ceil(65535), 1],
                    )
                });
                Ok(())
            });
            let t = run.and_then(|_| ts.read(ctx));
            ts.destroy(ctx);
            gpu::free_set(ctx, set);
            gpu::destroy_buffer(ctx, src);
            gpu::destroy_buffer(ctx, dst);
            let t = t?;
            if i >= 2 {
                cap_ms.push(t[0].1);
                copy_ms.push(t[1].1);
                texels.push(report.texels as f64);
            }
        }
        Ok((median(cap_ms), median(copy_ms), median(texels)))
    })();
    gpu::destroy_kernel(ctx, kernel);
    cap.destroy(ctx);
    env.destroy(ctx);
    result
}
