//! Headless runs: the stages in order (environment → convolve → forward → readback), each between
//! GPU timestamps. Used by `arlight render` and by the tests.

use crate::context::Context;
use crate::convolve::{self, Ibl, IblDesc};
use crate::environment::{self, Environment};
use crate::envmap::Equirect;
use crate::forward::{self, Camera, ForwardPass, FrameUniforms, OutputFormat, SceneGpu, Target};
use crate::frame::{self, ForwardDraw, FrameSlot, FrameWork};
use crate::gpu::{self, Timestamps};
use crate::model::Model;
use crate::shadows::{ShadowGpu, ShadowLayout, ShadowSettings};
use anyhow::{bail, Result};
use ash::vk;
use glam::{DAffine2, Vec3};

/// GPU time of each pass, in milliseconds, in recording order.
pub type PassTimes = Vec<(&'static str, f64)>;

pub use crate::convolve::{record_lighting_update, Lighting};

/// Where the environment comes from.
#[derive(Clone, Copy)]
pub enum EnvSource<'a> {
    Equirect(&'a Equirect),
    /// Level-0 texels of a cube of `size`² faces (RGBA, face-major), e.g. the six-colour cube.
    Cube {
        size: u32,
        texels: &'a [[f32; 4]],
    },
}

/// Runs the environment and convolve stages for `eq`: equirect → cube (face `face_size`, or
/// `environment::face_size_for`), MIP chain, irradiance, GGX prefilter.
pub fn prepare_lighting(
    ctx: &Context,
    eq: &Equirect,
    face_size: Option<u32>,
    desc: IblDesc,
) -> Result<(Lighting, PassTimes)> {
    prepare_lighting_from(ctx, EnvSource::Equirect(eq), face_size, desc)
}

/// `prepare_lighting` for any `EnvSource`.
pub fn prepare_lighting_from(
    ctx: &Context,
    source: EnvSource,
    face_size: Option<u32>,
    desc: IblDesc,
) -> Result<(Lighting, PassTimes)> {
    let size = match source {
        EnvSource::Equirect(eq) => {
            face_size.unwrap_or_else(|| environment::face_size_for(eq.width))
        }
        EnvSource::Cube { size, .. } => size,
    };
    let env = gpu::guard(ctx, Environment::new(ctx, size)?);
    let ibl = Ibl::new(ctx, &env, desc)?;
    let lighting = gpu::guard(
        ctx,
        Lighting {
            env: env.keep(),
            ibl,
        },
    );
    // Freed when this returns, on every path.
    let src = match source {
        EnvSource::Equirect(eq) => Some(environment::upload_equirect(ctx, &lighting.env, eq)?),
        EnvSource::Cube { .. } => None,
    };
    let src = gpu::guard(ctx, src);
    let mut ts = gpu::guard(ctx, Timestamps::new(ctx, 8)?);
    let mut staging = gpu::guard(ctx, None);
    ctx.run_commands(|cmd| {
        ts.reset(ctx, cmd);
        let (env, ibl) = (&lighting.env, &lighting.ibl);
        match (&*src, source) {
            (Some(src), _) => ts.pass(ctx, cmd, "equirect→cube", || {
                environment::record_equirect_to_cube(ctx, cmd, src, env)
            }),
            (None, EnvSource::Cube { texels, .. }) => {
                *staging = Some(environment::record_cube_from_texels(
                    ctx,
                    cmd,
                    env,
                    texels,
                    environment::Faces::ALL,
                    true,
                )?)
            }
            (None, EnvSource::Equirect(_)) => unreachable!("equirect sources are uploaded"),
        }
        ts.pass(ctx, cmd, "cube MIP chain", || {
            environment::record_mip_chain(ctx, cmd, env)
        });
        ts.pass(ctx, cmd, "irradiance", || {
            convolve::record_irradiance(ctx, cmd, ibl)
        });
        ts.pass(ctx, cmd, "GGX prefilter", || {
            convolve::record_prefilter(ctx, cmd, ibl)
        });
        Ok(())
    })?;
    let times = ts.read(ctx)?;
    Ok((lighting.keep(), times))
}

#[derive(Clone, Copy, Debug)]
pub struct FrameSettings {
    pub width: u32,
    pub height: u32,
    pub format: OutputFormat,
    pub exposure: f32,
    /// `None`: `Camera::framing` of the model's bounds.
    pub camera: Option<Camera>,
    /// Shade the diffuse term the way McGuire et al. 2013 do (the environment's lowest MIP level),
    /// for comparisons such as the seed's Fig. 4.
    pub mcguire_diffuse: bool,
    /// Shade the object with its base colour only, no IBL (the benchmarks' baseline).
    pub unlit: bool,
    /// An AR session: the camera frame behind the object (`capture::Capture::decoded`'s view,
    /// sampled), instead of the environment. The camera must then be the phone's.
    pub camera_frame: Option<vk::ImageView>,
    /// Where the camera frame is looked up: target uv → the frame's uv (`FrameUniforms::
    /// camera_uv`). The identity when the frame is the target's picture, as in the desktop session.
    pub camera_uv: DAffine2,
}

impl Default for FrameSettings {
    fn default() -> Self {
        FrameSettings {
            width: 640,
            height: 480,
            format: OutputFormat::Srgb8,
            exposure: 1.0,
            camera: None,
            mcguire_diffuse: false,
            unlit: false,
            camera_frame: None,
            camera_uv: DAffine2::IDENTITY,
        }
    }
}

/// A read-back frame.
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub format: OutputFormat,
    /// Srgb8: RGBA8 sRGB bytes. LinearHdr: empty.
    pub rgba8: Vec<u8>,
    /// LinearHdr: linear RGBA. Srgb8: empty.
    pub linear: Vec<[f32; 4]>,
    pub camera: Camera,
}

impl Frame {
    /// Writes the frame as an 8-bit sRGB PNG (LinearHdr frames are clamped and encoded).
    pub fn save_png(&self, path: &std::path::Path) -> Result<()> {
        use anyhow::Context as _;
        let bytes = match self.format {
            OutputFormat::Srgb8 => self.rgba8.clone(),
            OutputFormat::Bgra8Srgb => self
                .rgba8
                .chunks_exact(4)
                .flat_map(|p| [p[2], p[1], p[0], p[3]])
                .collect(),
            OutputFormat::LinearHdr => self
                .linear
                .iter()
                .flat_map(|p| {
                    let e = |v: f32| {
                        (crate::color::srgb_encode(v.clamp(0.0, 1.0) as f64) * 255.0).round() as u8
                    };
                    [e(p[0]), e(p[1]), e(p[2]), 255]
                })
                .collect(),
        };
        image::save_buffer(
            path,
            &bytes,
            self.width,
            self.height,
            image::ColorType::Rgba8,
        )
        .with_context(|| format!("writing {}", path.display()))
    }
}

/// The sphere shadows of a frame: where they fall ([`crate::shadows::layout_shadows`]) and how
/// they are evaluated.
#[derive(Clone, Debug)]
pub struct Shadows {
    pub layout: ShadowLayout,
    pub settings: ShadowSettings,
}

/// Renders one frame of `model` under `lighting` and reads it back.
pub fn render_frame(
    ctx: &Context,
    lighting: &Lighting,
    model: &Model,
    settings: &FrameSettings,
) -> Result<(Frame, PassTimes)> {
    render_frame_with(ctx, lighting, model, None, settings)
}

/// `render_frame` with the sphere shadows on the ground plane drawn by the same pass.
pub fn render_frame_with(
    ctx: &Context,
    lighting: &Lighting,
    model: &Model,
    shadows: Option<&Shadows>,
    settings: &FrameSettings,
) -> Result<(Frame, PassTimes)> {
    if settings.width == 0
        || settings.height == 0
        || settings.width > 8192
        || settings.height > 8192
    {
        bail!(
            "image size {}x{} is outside 1..=8192",
            settings.width,
            settings.height
        );
    }
    // Everything below is this call's own, freed when it returns (the slot waits first: it is
    // created last, so freed first).
    let mut pass = gpu::guard(
        ctx,
        ForwardPass::new(
            ctx,
            settings.format,
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            &lighting.env,
            &lighting.ibl,
            settings.camera_frame,
        )?,
    );
    let scene = gpu::guard(ctx, SceneGpu::upload(ctx, &pass, model)?);
    let target = gpu::guard(
        ctx,
        Target::new(ctx, &pass, settings.width, settings.height)?,
    );
    let shadow_gpu = shadows
        .map(|s| ShadowGpu::new(ctx, &s.layout, lighting, &s.settings))
        .transpose()?;
    let mut shadow_gpu = gpu::guard(ctx, shadow_gpu);
    let bytes = settings.width as u64
        * settings.height as u64
        * forward::output_pixel_bytes(settings.format);
    let readback = gpu::create_buffer(
        ctx,
        bytes,
        vk::BufferUsageFlags::TRANSFER_DST,
        gpu_allocator::MemoryLocation::GpuToCpu,
        "frame readback",
    )?;
    let readback = gpu::guard(ctx, readback);
    let camera = settings.camera.unwrap_or_else(|| {
        Camera::framing(Vec3::from(model.bounds_min), Vec3::from(model.bounds_max))
    });
    let mut uniforms = FrameUniforms::new(
        &camera,
        target.aspect(),
        settings.exposure,
        lighting.ibl.specular_lookup(),
        settings.format,
    );
    if settings.mcguire_diffuse {
        uniforms.mcguire_diffuse = 1;
        uniforms.mcguire_lod = (lighting.env.levels() - 1) as f32;
    }
    if settings.camera_frame.is_some() {
        uniforms.camera_background = 1;
        uniforms.camera_uv = forward::camera_uv_rows(&settings.camera_uv);
    }
    if settings.unlit {
        uniforms.unlit = 1;
    }
    let mut slot = gpu::guard(ctx, FrameSlot::new(ctx, "headless frame")?);
    let times = slot.run(ctx, |cmd, ts| {
        let work = FrameWork {
            capture: None,
            lighting,
            schedule: None,
            forward: Some(ForwardDraw {
                pass: &mut pass,
                target: &target,
                scene: &scene,
                shadows: shadow_gpu.as_mut(),
                uniforms: &uniforms,
            }),
            readback: Some(&readback),
        };
        frame::record_frame(ctx, cmd, ts, work, &mut |_| {})?;
        Ok(())
    })?;
    let n = (settings.width * settings.height) as usize;
    let (rgba8, linear) = match settings.format {
        OutputFormat::Srgb8 | OutputFormat::Bgra8Srgb => {
            (gpu::read_buffer::<u8>(&readback, 4 * n)?, Vec::new())
        }
        OutputFormat::LinearHdr => {
            let h = gpu::read_buffer::<[u16; 4]>(&readback, n)?;
            (
                Vec::new(),
                h.into_iter()
                    .map(|p| p.map(|b| half::f16::from_bits(b).to_f32()))
                    .collect(),
            )
        }
    };
    Ok((
        Frame {
            width: settings.width,
            height: settings.height,
            format: settings.format,
            rgba8,
            linear,
            camera,
        },
        times,
    ))
}
