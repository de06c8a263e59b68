//! Shared helpers of arlight's GPU tests: a validated context that fails the test on any validation
//! message, the shared real data, and small procedural scenes with known answers.

use glam::{DVec3, Vec3};
use renderer::context::{Context, ContextDesc};
use renderer::convolve::glossy;
use renderer::convolve::split_sum::SplitSumFit;
use renderer::convolve::{self, IblDesc, Probe};
use renderer::envmap::Equirect;
pub use renderer::model::uv_sphere;
use renderer::model::Material;
use renderer::render;
use std::path::PathBuf;
use std::sync::Mutex;

/// `../shared/data` beside the repository (real maps and models; CI lays it there too).
pub fn shared_data() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    assert!(
        p.is_dir(),
        "the shared data folder {} is missing (it sits beside the repository)",
        p.display()
    );
    p
}

static GPU: Mutex<()> = Mutex::new(());

/// Runs `f` with a Vulkan context under the Khronos validation layer (synchronization validation
/// on), one test at a time (lavapipe already uses every core). Fails the test on any validation
/// message, including those emitted while the context is destroyed (leaked objects).
pub fn with_gpu<R>(f: impl FnOnce(&Context) -> anyhow::Result<R>) -> R {
    with_gpu_desc(ContextDesc::default(), f)
}

/// `with_gpu` with extensions or a device named in `desc` (validation is always on).
pub fn with_gpu_desc<R>(desc: ContextDesc, f: impl FnOnce(&Context) -> anyhow::Result<R>) -> R {
    let _guard = GPU.lock().unwrap_or_else(|e| e.into_inner());
    let ctx = Context::new(&ContextDesc {
        validation: true,
        ..desc
    })
    .unwrap_or_else(|e| panic!("creating a validated Vulkan context: {e:#}"));
    let log = ctx.message_log();
    let result = f(&ctx);
    drop(ctx);
    let messages = log.lock().unwrap().clone();
    assert!(
        messages.is_empty(),
        "{} validation message(s):\n{}",
        messages.len(),
        messages.join("\n")
    );
    result.unwrap_or_else(|e| panic!("{e:#}"))
}

/// Diffuse probes (roughness 0) at `normals`, for `convolve::probe`.
pub fn probes(normals: &[DVec3]) -> Vec<Probe> {
    normals
        .iter()
        .map(|n| Probe {
            n_roughness: [n.x as f32, n.y as f32, n.z as f32, 0.0],
            ..Default::default()
        })
        .collect()
}

/// The irradiance cube of `eq` (default convolution, cube faces `face_size` or the map's own)
/// read at `normals` through the forward pass's own lookup (probe_ibl.comp → ibl.glsl), under the
/// validation layer.
pub fn gpu_irradiance(eq: &Equirect, face_size: Option<u32>, normals: &[DVec3]) -> Vec<DVec3> {
    let got = with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting(ctx, eq, face_size, IblDesc::default())?;
        let r = convolve::probe(ctx, &lighting.env, &lighting.ibl, &probes(normals));
        renderer::gpu::destroy(ctx, lighting);
        r
    });
    got.iter().map(|g| rgb(g.irradiance)).collect()
}

/// The rgb of a GPU result, in float64.
pub fn rgb(v: [f32; 4]) -> DVec3 {
    DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

pub fn material(base: [f32; 3], metallic: f32, roughness: f32) -> Material {
    Material {
        base_color_factor: [base[0], base[1], base[2], 1.0],
        metallic_factor: metallic,
        roughness_factor: roughness,
        ..Material::default()
    }
}

/// The eye ray through the centre of pixel (x, y) of a `width` x `height` frame (Vulkan: y down).
pub fn pixel_ray(
    view_proj: glam::Mat4,
    eye: Vec3,
    x: u32,
    y: u32,
    width: u32,
    height: u32,
) -> DVec3 {
    let ndc = glam::Vec4::new(
        (x as f32 + 0.5) / width as f32 * 2.0 - 1.0,
        (y as f32 + 0.5) / height as f32 * 2.0 - 1.0,
        1.0,
        1.0,
    );
    let far = view_proj.inverse() * ndc;
    (far.truncate() / far.w - eye).as_dvec3().normalize()
}

/// First intersection of a ray with a sphere.
pub fn ray_sphere(origin: DVec3, dir: DVec3, centre: DVec3, radius: f64) -> Option<DVec3> {
    let oc = origin - centre;
    let b = oc.dot(dir);
    let c = oc.length_squared() - radius * radius;
    let disc = b * b - c;
    (disc >= 0.0).then(|| origin + dir * (-b - disc.sqrt()))
}

/// |a - b| / |b| with the Euclidean norm over RGB.
pub fn rel_err(a: DVec3, b: DVec3) -> f64 {
    (a - b).length() / b.length().max(1e-12)
}

/// Float64 twin of ibl.glsl's ibl_shade (occlusion 1), with the float64 irradiance, prefiltered
/// radiance and split-sum terms.
pub fn shade_reference(
    e: &renderer::envmap::Equirect,
    n: DVec3,
    v: DVec3,
    base: DVec3,
    metallic: f64,
    roughness: f64,
    lookup: &glossy::SpecularLookup,
) -> DVec3 {
    use renderer::reference as r;
    let n_dot_v = n.dot(v).clamp(1e-4, 1.0);
    let f0 = DVec3::splat(0.04).lerp(base, metallic);
    let diffuse_color = base * (1.0 - metallic);
    let (a, b) = r::dfg_split_sum(n_dot_v, roughness, 4096);
    // ibl.glsl's ibl_split_sum_radiance: the mirror direction pulled towards n by f, read at
    // roughness · s, mixed with the irradiance by w, (f, s, w) from the shipped fit; a read between
    // two stored roughnesses of `lookup`'s layout is glossy.glsl's blend of the two.
    let irr = r::irradiance(e, n);
    let prefiltered = |d: DVec3, level: f64| r::prefiltered_ggx(e, d, level);
    let table = SplitSumFit::shipped();
    let prefiltered =
        r::split_sum_fit::split_sum_radiance(prefiltered, irr, n, v, roughness, table, lookup);
    let fr = DVec3::splat(1.0 - roughness).max(f0) - f0;
    let k_s = f0 + fr * (1.0 - n_dot_v).powi(5);
    let fss_ess = k_s * a + DVec3::splat(b);
    let ess = a + b;
    let ems = 1.0 - ess;
    let f_avg = f0 + (DVec3::ONE - f0) / 21.0;
    let fms_ems = ems * fss_ess * f_avg / (DVec3::ONE - f_avg * ems);
    let k_d = diffuse_color * (DVec3::ONE - fss_ess - fms_ems);
    fss_ess * prefiltered + (fms_ems + k_d) * irr
}

/// Each of `models` rendered with `settings` under one lighting prepared from `eq` (`face_size`,
/// `desc` as `render::prepare_lighting` takes them), freed on every path; with the specular lookup
/// the frames were shaded with (what `shade_reference` needs).
pub fn render_models(
    ctx: &Context,
    eq: &Equirect,
    face_size: Option<u32>,
    desc: IblDesc,
    models: &[&renderer::model::Model],
    settings: &render::FrameSettings,
) -> anyhow::Result<(Vec<render::Frame>, glossy::SpecularLookup)> {
    let (lighting, _) = render::prepare_lighting(ctx, eq, face_size, desc)?;
    let lookup = lighting.ibl.specular_lookup();
    let frames: anyhow::Result<Vec<_>> = models
        .iter()
        .map(|m| Ok(render::render_frame(ctx, &lighting, m, settings)?.0))
        .collect();
    renderer::gpu::destroy(ctx, lighting);
    Ok((frames?, lookup))
}
