//! The ground shadow texture: where it lies on the ground ([`texture_warp`]), the shadow update
//! that writes F into it ([`record_shadow_update`], `shaders-glsl/shadow_bake.comp`) when the
//! spheres or the lighting change, spread over frames in a live session ([`ShadowGpu::schedule`]),
//! and the probes that read F back at any ground point ([`probe_ground`]).

use super::{Combine, ShadowLayout, ShadowSettings};
use crate::context::Context;
use crate::convolve::Lighting;
use crate::environment::Faces;
use crate::gpu::{self, state, Bind, Buffer, Destroy, Image, ImageDesc, Kernel};
use anyhow::Result;
use ash::vk;
#[cfg(feature = "lab")]
use glam::DVec3;

/// How the ground shadow texture maps the ground (`shadow_scene.glsl`, `shadow_uv`): with m the
/// Chebyshev distance of a ground point from `centre`, its texture coordinate is
/// q = (p − centre) / (k + m) over q ∈ [−q_max, q_max]². A texel spans Δq·(k + m)²/k on the ground:
/// finest under the object, growing with the distance as F's own scale does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowWarp {
    /// The centre of the spheres' footprint on the ground (x, z).
    pub centre: [f64; 2],
    /// The footprint's half-width (m): the Chebyshev distance where a texel is 4× its size at the
    /// centre. Choosing k = the half-width minimises the texels the footprint needs.
    pub k: f64,
    /// The half-width of the texture in q: the layout's region fits inside it.
    pub q_max: f64,
    /// Texels per side.
    pub texels: u32,
}

impl ShadowWarp {
    /// The ground length that one texel spans at Chebyshev distance `m` from the centre.
    pub fn texel_at(&self, m: f64) -> f64 {
        2.0 * self.q_max / f64::from(self.texels) * (self.k + m).powi(2) / self.k
    }
}

/// The ground shadow texture's map and size for `layout`: at least `texels_per_feature` texels
/// across the smallest feature of F anywhere over the spheres' footprint, at most `max_texels`
/// per side (and at least 16).
///
/// F is smooth on the scale of a sphere's distance from the points it shades: the cap seen from a
/// ground point at distance d ≥ h (the centre's height above the ground) changes by a fraction of
/// itself over a step of a fraction of d, and a sphere touching or crossing the ground changes F
/// fastest near its contact, on the scale of its radius r. The smallest feature is therefore
/// f = min over the spheres of max(h, r) (and of a quarter of the radius of each contact disc, for
/// the signed distance to its edge), and the footprint's edge (m = k, where a texel is 4× the
/// centre's) must still resolve it: N = 2·q_max·4k·texels_per_feature / f. Away from the footprint
/// the texels grow as (k + m)², while F's curvature falls faster (its magnitude as d⁻³), so the
/// interpolation error falls with the distance; `tests/tests/shadow_scene.rs` measures it.
pub fn texture_warp(layout: &ShadowLayout, settings: &ShadowSettings) -> ShadowWarp {
    let g = f64::from(layout.ground_y);
    let casting: Vec<(f64, f64, f64, f64)> = layout
        .spheres
        .iter()
        .map(|s| {
            let c = s.centre.map(f64::from);
            (c[0], c[2], c[1] - g, f64::from(s.radius))
        })
        .filter(|&(_, _, h, r)| h + r > 0.0)
        .collect();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    let mut feature = f64::INFINITY;
    for &(x, z, h, r) in &casting {
        lo = [lo[0].min(x - r), lo[1].min(z - r)];
        hi = [hi[0].max(x + r), hi[1].max(z + r)];
        feature = feature.min(h.max(r));
        // A sphere that cuts the ground: the texture's signed distance to the contact disc's edge
        // (shadow_scene.glsl, shadow_contact) is bilinear across a curved edge, off by about
        // texel² / (8 ρ) for a disc of radius ρ; ρ / 4 as the feature keeps that under ρ / 2000.
        if h.abs() < r {
            feature = feature.min((r * r - h * h).sqrt() / 4.0);
        }
    }
    if casting.is_empty() {
        return ShadowWarp {
            centre: [0.0; 2],
            k: 1.0,
            q_max: 0.5,
            texels: 16,
        };
    }
    let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    let k = (0.5 * (hi[0] - lo[0]).max(hi[1] - lo[1])).max(feature);
    let [x0, z0, x1, z1] = layout.region.map(f64::from);
    let reach = [
        x0 - centre[0],
        x1 - centre[0],
        z0 - centre[1],
        z1 - centre[1],
    ]
    .iter()
    .fold(0.0f64, |m, v| m.max(v.abs()));
    let q_max = reach / (k + reach);
    let n = (2.0 * q_max * 4.0 * k * settings.texels_per_feature / feature).ceil();
    let texels = if n.is_finite() {
        (n as u32).clamp(16, settings.max_texels.max(16))
    } else {
        16
    };
    ShadowWarp {
        centre,
        k,
        q_max,
        texels,
    }
}

/// std430 twin of the header of `ShadowSpheres` in shadow_scene.glsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
struct ShadowHeader {
    region: [f32; 4],
    counts: [u32; 4],
    params: [f32; 4],
    warp: [f32; 4],
}

/// The layout's buffers, the ground shadow texture and the shadow update that writes it, for one
/// `Lighting` (the update samples its cubes).
pub struct ShadowGpu {
    spheres: Buffer,
    cells: Buffer,
    /// F over the layout's region, RGBA16F: F less the sharp light's part, the signed distance to
    /// the nearest contact disc's edge, the sharp light's edge coordinate and its share
    /// (`shadow_bake.comp`, `shadow_texture_factor` in shadow_scene.glsl).
    texture: Image,
    sampler: vk::Sampler,
    update: Kernel<UpdatePush>,
    update_set: vk::DescriptorSet,
    /// How `texture` maps the ground, and its size ([`texture_warp`]).
    pub warp: ShadowWarp,
    /// Whether any cell lists a sphere; nothing is drawn otherwise.
    pub active: bool,
    /// Whether an update was ever recorded (the texture's old contents are then being sampled).
    written: bool,
    /// Whether the texture must be rewritten whole whatever the lighting did: after the upload,
    /// or after `invalidate`.
    stale: bool,
    /// Bands of rows a lighting change is spread over, the next band to write, and how many bands
    /// still hold an older lighting.
    slices: u32,
    next_slice: u32,
    pending: u32,
    set: Option<vk::DescriptorSet>,
}

/// What the caps of shadow_scene.glsl see: with dominant lights, the residual they leave (an
/// environment of its own, with its MIP chain), the lights (`Ibl::lights`) added exactly;
/// without, the environment cube.
fn cap_environment(lighting: &Lighting) -> &crate::environment::Environment {
    lighting.ibl.light_residual().unwrap_or(&lighting.env)
}

impl ShadowGpu {
    /// Uploads `layout` and makes its shadow texture and shadow update for `lighting`.
    pub fn new(
        ctx: &Context,
        layout: &ShadowLayout,
        lighting: &Lighting,
        settings: &ShadowSettings,
    ) -> Result<ShadowGpu> {
        let caps = cap_environment(lighting);
        let (env_size, env_levels) = (caps.size, caps.levels());
        let cell_count = layout.cells_x * layout.cells_z;
        let warp = texture_warp(layout, settings);
        let header = ShadowHeader {
            region: layout.region,
            counts: [
                layout.cells_x,
                layout.cells_z,
                layout.spheres.len() as u32,
                match settings.combine {
                    Combine::Product => 0,
                    Combine::Pairwise => 1,
                    Combine::Union => 2,
                },
            ],
            params: [
                layout.ground_y,
                settings.lod_bias,
                // Mean level-0 texel solid angle, 4 pi / (6 N^2).
                (4.0 * std::f64::consts::PI / (6.0 * f64::from(env_size).powi(2))) as f32,
                env_levels.saturating_sub(1) as f32,
            ],
            warp: [
                warp.centre[0] as f32,
                warp.centre[1] as f32,
                warp.k as f32,
                warp.q_max as f32,
            ],
        };
        let mut words: Vec<[f32; 4]> = vec![
            header.region,
            header.counts.map(f32::from_bits),
            header.params,
            header.warp,
        ];
        words.extend(
            layout
                .spheres
                .iter()
                .map(|s| [s.centre[0], s.centre[1], s.centre[2], s.radius]),
        );
        let mut cells: Vec<u32> = vec![0; 2 * cell_count as usize];
        for (i, list) in layout.cells.iter().enumerate() {
            cells[2 * i] = cells.len() as u32;
            cells[2 * i + 1] = list.len() as u32;
            cells.extend_from_slice(list);
        }
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let spheres = gpu::create_buffer_with_data(ctx, &words, usage, "shadow spheres")?;
        let spheres = gpu::guard(ctx, spheres);
        let cells = gpu::create_buffer_with_data(ctx, &cells, usage, "shadow cells")?;
        let cells = gpu::guard(ctx, cells);
        let texture = gpu::create_image(
            ctx,
            &ImageDesc::new_2d(
                "ground shadow texture",
                vk::Format::R16G16B16A16_SFLOAT,
                warp.texels,
                warp.texels,
                vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::SAMPLED,
            ),
        )?;
        let texture = gpu::guard(ctx, texture);
        let sampler = gpu::create_sampler(
            ctx,
            vk::SamplerAddressMode::CLAMP_TO_EDGE,
            0.0,
            "ground shadow texture",
        )?;
        let sampler = gpu::guard(ctx, sampler);
        let update = gpu::guard(ctx, Kernel::new(ctx, &crate::shaders::SHADOW_BAKE_COMP)?);
        let update_set = update.set(
            ctx,
            &[
                Bind::Sampled(caps.cube.view, caps.sampler),
                Bind::Sampled(lighting.ibl.irradiance.view, lighting.ibl.sampler),
                Bind::StorageBuffer(spheres.handle),
                Bind::StorageBuffer(cells.handle),
                Bind::StorageImage(texture.view),
                Bind::StorageBuffer(lighting.ibl.lights().handle),
            ],
        )?;
        Ok(ShadowGpu {
            update_set,
            update: update.keep(),
            sampler: sampler.keep(),
            texture: texture.keep(),
            cells: cells.keep(),
            spheres: spheres.keep(),
            warp,
            active: layout.active_cells() > 0,
            written: false,
            stale: true,
            slices: settings.update_slices.clamp(1, warp.texels),
            next_slice: 0,
            pending: 0,
            set: None,
        })
    }

    /// The rows of the texture that a frame whose lighting update changed `changed` faces must
    /// rewrite (`record_shadow_update`), or None. A stale texture is rewritten whole. A change of
    /// the environment (L(S) and L(H²) both come from it) restarts a round of `update_slices`
    /// bands, one per frame, which goes on while the lighting is still: the texture converges
    /// `update_slices` frames after the last change. The caller records what it returns.
    pub fn schedule(&mut self, changed: Faces) -> Option<std::ops::Range<u32>> {
        if !self.active {
            return None;
        }
        let n = self.warp.texels;
        if self.stale {
            self.stale = false;
            self.pending = 0;
            return Some(0..n);
        }
        if changed != Faces::NONE {
            self.pending = self.slices;
        }
        if self.pending == 0 {
            return None;
        }
        self.pending -= 1;
        let k = self.next_slice;
        self.next_slice = (k + 1) % self.slices;
        Some(k * n / self.slices..(k + 1) * n / self.slices)
    }

    /// `schedule` for a frame whose lighting update is between the irradiance's two parts
    /// (`LightingSchedule::halfway`: the lights new, the irradiance still the old one): the
    /// texture waits for the next frame, which relights it, except a stale one, which this
    /// frame's forward pass reads: written whole now and left stale, so whole again then.
    pub fn schedule_halfway(&self) -> Option<std::ops::Range<u32>> {
        (self.active && self.stale).then_some(0..self.warp.texels)
    }

    /// Makes the next frame record a shadow update: for a lighting changed outside
    /// `frame::record_frame` (and for benchmarks of the update).
    pub fn invalidate(&mut self) {
        self.stale = true;
    }

    /// Frees the set `set` made, before its layout (a forward pass's) is destroyed: the spec lets
    /// commands on a set reach its layout. No pending command may use the set.
    pub fn drop_set(&mut self, ctx: &Context) {
        gpu::destroy(ctx, self.set.take());
    }

    /// The descriptor set of `set_layout` (spheres at binding 0, cells at 1, the shadow texture
    /// at 2), allocated once.
    pub fn set(
        &mut self,
        ctx: &Context,
        set_layout: vk::DescriptorSetLayout,
    ) -> Result<vk::DescriptorSet> {
        if let Some(s) = self.set {
            return Ok(s);
        }
        let s = gpu::allocate_set(
            ctx,
            set_layout,
            &[
                Bind::StorageBuffer(self.spheres.handle),
                Bind::StorageBuffer(self.cells.handle),
                Bind::Sampled(self.texture.view, self.sampler),
            ],
        )?;
        self.set = Some(s);
        Ok(s)
    }
}

/// Push constants of `shadow_bake.comp`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct UpdatePush {
    first_row: u32,
    end_row: u32,
}

/// Records the shadow update of `rows` (from `ShadowGpu::schedule`): F of their texels from the
/// spheres and the lighting's current cubes (which earlier commands left SAMPLED), the texture
/// left SAMPLED for the forward pass and the probes. Earlier reads of the texture (the last
/// frame's forward pass) finish first; the other rows keep their contents.
pub fn record_shadow_update(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    shadows: &mut ShadowGpu,
    rows: std::ops::Range<u32>,
) {
    let range = gpu::full_range(&shadows.texture);
    let old = if shadows.written {
        state::SAMPLED
    } else {
        state::UNDEFINED
    };
    let t = shadows.texture.handle;
    gpu::image_barrier(ctx, cmd, t, range, old, state::COMPUTE_WRITE);
    let push = UpdatePush {
        first_row: rows.start,
        end_row: rows.end,
    };
    let (set, n) = (shadows.update_set, shadows.warp.texels);
    shadows
        .update
        .dispatch(ctx, cmd, set, &push, [n, rows.len() as u32, 1]);
    gpu::image_barrier(ctx, cmd, t, range, state::COMPUTE_WRITE, state::SAMPLED);
    shadows.written = true;
}

impl Destroy for ShadowGpu {
    unsafe fn destroy(self, ctx: &Context) {
        self.set.destroy(ctx);
        self.update_set.destroy(ctx);
        self.update.destroy(ctx);
        self.sampler.destroy(ctx);
        self.texture.destroy(ctx);
        self.spheres.destroy(ctx);
        self.cells.destroy(ctx);
    }
}

/// What [`probe_ground`] returns per point.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg(feature = "lab")]
pub struct GroundResult {
    /// F at the point from the spheres of its cell, as the shadow update computes it per texel.
    pub f: f32,
    /// Spheres listed by the point's cell (0 outside the region).
    pub listed: f32,
    /// L(H²): the luminance of the irradiance at +Y.
    pub l_hemi: f32,
    /// F as the forward pass shades with it: the bilinear fetch of the ground shadow texture at
    /// the point (1 outside the region, where no ground is drawn).
    pub textured: f32,
}

/// Evaluates `shadow_scene.glsl`'s `ground_shadow` and the ground shadow texture at `points` (y is
/// replaced by the ground height) through `shadow_ground.comp`, after the shadow updates the
/// texture still waits for.
#[cfg(feature = "lab")]
pub fn probe_ground(
    ctx: &Context,
    lighting: &Lighting,
    shadows: &mut ShadowGpu,
    points: &[[f32; 3]],
) -> Result<Vec<GroundResult>> {
    // Whatever is still to write (a new layout, bands of a lighting change).
    ctx.run_commands(|cmd| {
        while let Some(rows) = shadows.schedule(Faces::NONE) {
            record_shadow_update(ctx, cmd, shadows, rows);
        }
        Ok(())
    })?;
    let queries: Vec<[f32; 4]> = points.iter().map(|p| [p[0], p[1], p[2], 0.0]).collect();
    let push = gpu::QueryCount::of(&queries);
    let caps = cap_environment(lighting);
    let bound = [
        Bind::Sampled(caps.cube.view, caps.sampler),
        Bind::Sampled(lighting.ibl.irradiance.view, lighting.ibl.sampler),
        Bind::StorageBuffer(shadows.spheres.handle),
        Bind::StorageBuffer(shadows.cells.handle),
        Bind::Sampled(shadows.texture.view, shadows.sampler),
        Bind::StorageBuffer(lighting.ibl.lights().handle),
    ];
    gpu::run_queries(
        ctx,
        &crate::shaders::SHADOW_GROUND_COMP,
        &bound,
        &queries,
        &push,
    )
}

/// F at ground `points` for `layout` (uploaded for the call, then freed), both ways at once:
/// `direct`, `ground_shadow` at the point itself (what the shadow update stores per texel), and
/// `textured`, the ground shadow texture's bilinear fetch (what the forward pass shades with).
#[cfg(feature = "lab")]
pub struct GroundFactors {
    pub direct: Vec<f64>,
    pub textured: Vec<f64>,
}

/// [`GroundFactors`] of `points`.
#[cfg(feature = "lab")]
pub fn ground_factors(
    ctx: &Context,
    lighting: &Lighting,
    layout: &ShadowLayout,
    settings: &ShadowSettings,
    points: &[DVec3],
) -> Result<GroundFactors> {
    let mut g = gpu::guard(ctx, ShadowGpu::new(ctx, layout, lighting, settings)?);
    let pts: Vec<[f32; 3]> = points.iter().map(|p| p.as_vec3().into()).collect();
    let r = probe_ground(ctx, lighting, &mut g, &pts)?;
    Ok(GroundFactors {
        direct: r.iter().map(|r| f64::from(r.f)).collect(),
        textured: r.iter().map(|r| f64::from(r.textured)).collect(),
    })
}
