//! Shadows: the seed's sphere-occlusion soft shadow on the real ground plane (supplemental §1.2,
//! eqs. 3–4): the shadow update (`shadow_bake.comp`, [`record_shadow_update`]) writes the shadow
//! factor F into a ground shadow texture when the spheres or the lighting change, and the forward
//! pass's shadow catcher (`background_shadow.frag`) reads it with one bilinear fetch per pixel.
//!
//! The CPU decides where the ground can be shadowed at all and which spheres reach each part of
//! it ([`layout_shadows`]); the GPU evaluates eq. (4) per pixel over those spheres only
//! (`shaders-glsl/shadow_scene.glsl`). [`probe_ground`] runs the same GLSL at arbitrary points
//! (the harness behind the tests and `arlight eval shadows`); [`probe_shadow`] runs the
//! one-sphere math of `shadow.glsl`.
//!
//! # Where a sphere can shadow
//! For a sphere of radius r whose centre is h above the ground, seen from a ground point at
//! distance d (sin α = r/d, β from the normal), the clipped cap's cosine integral is at most
//! sin²α · cos(max(β − α, 0)) ≤ (r²/d²) · min(1, (h + r)/d), since cos(β − α) ≤ cos β + sin α.
//! Eq. (4) then gives 1 − F ≤ that bound × L(S)/L(H²). L(S) is bounded by the brightest
//! environment radiance near the sphere's direction ([`LuminanceBound`]), so a cell of the ground
//! grid lists a sphere only where the bound reaches `epsilon` (default 1/512, a quarter of an
//! 8-bit step at mid-grey). The grid covers the union of the spheres' reach; empty cells are not
//! drawn.

use crate::context::Context;
use crate::convolve::Lighting;
use crate::environment::Faces;
use crate::envmap::Equirect;
use crate::gpu::{self, state, Bind, Buffer, Destroy, Image, ImageDesc, Kernel};
use crate::spheres::Sphere;
use anyhow::{bail, Result};
use ash::vk;
use glam::DVec3;

/// One query of the `shadow_probe.comp` harness.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ShadowQuery {
    /// The point on the ground plane (xyz; w unused).
    pub p: [f32; 4],
    /// The sphere: centre (xyz) and radius (w).
    pub sphere: [f32; 4],
    /// Luminance of the cap's (x) and the hemisphere's (y) cosine-weighted mean radiance, and
    /// another sphere's F (z) to combine with this one's by `combine_product`.
    pub light: [f32; 4],
}

/// What the harness returns for a query, each as (`cap_cosine_clipped`, `shadow_factor_one`,
/// `combine_product(light.z, F)`, 0).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ShadowResult {
    /// Evaluated in fp32.
    pub fp32: [f32; 4],
    /// Evaluated in an fp16 emulation of mediump: inputs and every intermediate rounded to the
    /// nearest fp16 (overflow to infinity).
    pub fp16: [f32; 4],
}

/// Runs `shadow_probe.comp` on `queries`, one invocation each.
#[cfg(feature = "lab")]
pub fn probe_shadow(ctx: &Context, queries: &[ShadowQuery]) -> Result<Vec<ShadowResult>> {
    let push = gpu::QueryCount::of(queries);
    gpu::run_queries(ctx, &crate::shaders::SHADOW_PROBE_COMP, &[], queries, &push)
}

// ---------------------------------------------------------------------------------------------
// Where the ground can be shadowed

/// How several spheres' factors combine at a point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Combine {
    /// The product of the per-sphere F (caps treated as independent).
    Product,
    /// Inclusion–exclusion to second order over the caps' pairwise overlaps.
    Pairwise,
}

impl Combine {
    pub fn name(self) -> &'static str {
        match self {
            Combine::Product => "product",
            Combine::Pairwise => "pairwise",
        }
    }
}

/// Settings of the shadow catcher.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowSettings {
    /// Ground points whose F provably stays above 1 − epsilon are not shaded.
    pub epsilon: f64,
    /// Cells per side of the ground grid.
    pub grid: u32,
    /// Largest distance (m) of the ground region from any sphere's foot point: a guard against a
    /// sun of unbounded contrast, far beyond any phone's view of the ground.
    pub max_reach: f64,
    /// Pairwise by default: against the ray-traced sphere set it halves the product's mean error
    /// (bunny, 16 spheres, courtyard: 0.028 against 0.065, tests/tests/shadow_scene.rs).
    pub combine: Combine,
    /// Added to the cone-matched MIP level of the L(S) lookup. -1 (a texel a quarter of the cap's
    /// solid angle: trilinear filtering already spreads a lookup over about two texels) was the
    /// best of -2..+1 against the ray-traced truth (tests/tests/shadow_scene.rs).
    pub lod_bias: f32,
    /// Texels of the ground shadow texture across the smallest feature of the shadow
    /// ([`texture_warp`]).
    pub texels_per_feature: f64,
    /// Most texels per side of the ground shadow texture.
    pub max_texels: u32,
}

impl Default for ShadowSettings {
    fn default() -> Self {
        ShadowSettings {
            epsilon: 1.0 / 512.0,
            grid: 16,
            max_reach: 100.0,
            combine: Combine::Pairwise,
            lod_bias: -1.0,
            texels_per_feature: 4.0,
            max_texels: 256,
        }
    }
}

/// An upper bound of the environment's luminance by direction, relative to L(H²) (the luminance
/// of the cosine-weighted mean radiance over the ground's upper hemisphere).
#[derive(Clone, Debug)]
pub enum LuminanceBound {
    /// No knowledge of the environment (a cube still being captured): L(S)/L(H²) ≤ this.
    Constant(f64),
    /// From a CPU copy of the map: the maximum over `width`×`height` equirect blocks, dilated by
    /// one block (so a cap up to a block wide never sees a brighter texel than its bound), divided
    /// by L(H²).
    Map {
        width: usize,
        height: usize,
        ratio: Vec<f64>,
    },
}

impl LuminanceBound {
    /// The default for an unknown environment: the brightest cap 16× the hemisphere's mean.
    pub const UNKNOWN: LuminanceBound = LuminanceBound::Constant(16.0);

    /// The bound of `e` on a 32×16 grid of blocks.
    pub fn from_equirect(e: &Equirect) -> LuminanceBound {
        let (w, h) = (32usize, 16usize);
        let mut max = vec![0.0f64; w * h];
        let mut hemi = 0.0;
        crate::envmap::for_each_texel(e, |dir, omega, radiance| {
            let y = crate::color::luminance(radiance);
            if dir.y > 0.0 {
                hemi += y * dir.y * omega;
            }
            let (u, v) = crate::directions::equirect_uv(dir);
            let i = ((v * h as f64) as usize).min(h - 1) * w + ((u * w as f64) as usize).min(w - 1);
            max[i] = max[i].max(y);
        });
        let l_hemi = hemi / std::f64::consts::PI;
        if l_hemi.is_nan() || l_hemi <= 0.0 {
            // A black upper hemisphere: F = 1 everywhere (shadow.glsl), nothing to draw.
            return LuminanceBound::Constant(0.0);
        }
        let mut ratio = vec![0.0f64; w * h];
        for row in 0..h {
            for col in 0..w {
                let mut m = 0.0f64;
                for dr in -1i64..=1 {
                    let r = row as i64 + dr;
                    if r < 0 || r >= h as i64 {
                        continue;
                    }
                    for dc in -1i64..=1 {
                        let c = (col as i64 + dc).rem_euclid(w as i64) as usize;
                        m = m.max(max[r as usize * w + c]);
                    }
                }
                // The pole rows touch every block of their row.
                if row == 0 || row == h - 1 {
                    m = m.max(
                        max[row * w..row * w + w]
                            .iter()
                            .cloned()
                            .fold(0.0, f64::max),
                    );
                }
                ratio[row * w + col] = m / l_hemi;
            }
        }
        LuminanceBound::Map {
            width: w,
            height: h,
            ratio,
        }
    }

    /// The bound of L/L(H²) around world direction `dir`.
    pub fn at(&self, dir: DVec3) -> f64 {
        match self {
            LuminanceBound::Constant(c) => *c,
            LuminanceBound::Map {
                width,
                height,
                ratio,
            } => {
                let (u, v) = crate::directions::equirect_uv(dir);
                let row = ((v * *height as f64) as usize).min(height - 1);
                let col = ((u * *width as f64) as usize).min(width - 1);
                ratio[row * width + col]
            }
        }
    }

    /// The largest bound over all directions.
    pub fn max(&self) -> f64 {
        match self {
            LuminanceBound::Constant(c) => *c,
            LuminanceBound::Map { ratio, .. } => ratio.iter().cloned().fold(0.0, f64::max),
        }
    }
}

/// The geometric part of the bound on 1 − F for a sphere (radius r, centre h above the ground) seen
/// from distance d: (r²/d²)·min(1, (h + r)/d); 1 inside the sphere.
pub fn reach_bound(r: f64, h: f64, d: f64) -> f64 {
    if d <= r {
        return 1.0;
    }
    (r * r / (d * d)) * ((h + r) / d).min(1.0)
}

/// The horizontal distance from a sphere's foot point beyond which `reach_bound` × `contrast` is
/// below `epsilon` (0 for a sphere entirely below the ground).
pub fn reach_radius(r: f64, h: f64, contrast: f64, epsilon: f64) -> f64 {
    if h + r <= 0.0 || contrast <= 0.0 {
        return 0.0;
    }
    let k = contrast / epsilon;
    // The smaller of the two distances where each branch of the min falls below epsilon.
    let d = (r * k.sqrt()).min((r * r * (h + r) * k).cbrt());
    (d * d - h * h).max(0.0).sqrt().max(r)
}

/// The ground grid and, per cell, the spheres that can reach it.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadowLayout {
    /// Ground region: min x, min z, max x, max z.
    pub region: [f32; 4],
    pub ground_y: f32,
    pub cells_x: u32,
    pub cells_z: u32,
    /// Per cell (z outer), the sphere indices it lists, most influential first.
    pub cells: Vec<Vec<u32>>,
    pub spheres: Vec<Sphere>,
}

impl ShadowLayout {
    /// Cells that list at least one sphere (those drawn).
    pub fn active_cells(&self) -> usize {
        self.cells.iter().filter(|c| !c.is_empty()).count()
    }

    /// Mean number of spheres per active cell.
    pub fn mean_spheres_per_cell(&self) -> f64 {
        let active = self.active_cells();
        if active == 0 {
            return 0.0;
        }
        self.cells.iter().map(Vec::len).sum::<usize>() as f64 / active as f64
    }

    /// The cell holding ground point (x, z), as the GLSL `shadow_cell`.
    pub fn cell_of(&self, x: f32, z: f32) -> Option<usize> {
        let [x0, z0, x1, z1] = self.region;
        if x < x0 || z < z0 || x >= x1 || z >= z1 {
            return None;
        }
        let cx = (((x - x0) / (x1 - x0) * self.cells_x as f32) as u32).min(self.cells_x - 1);
        let cz = (((z - z0) / (z1 - z0) * self.cells_z as f32) as u32).min(self.cells_z - 1);
        Some((cz * self.cells_x + cx) as usize)
    }
}

/// Bins `spheres` over the ground plane y = `ground_y` (see the module's bound). Spheres with a
/// non-finite centre or a radius that is not positive and finite are an error naming the sphere.
pub fn layout_shadows(
    spheres: &[Sphere],
    ground_y: f32,
    bound: &LuminanceBound,
    settings: &ShadowSettings,
) -> Result<ShadowLayout> {
    for (i, s) in spheres.iter().enumerate() {
        if !(s.centre.iter().all(|c| c.is_finite()) && s.radius > 0.0 && s.radius.is_finite()) {
            bail!(
                "sphere {i} ({:?}, r = {}) is not a finite sphere",
                s.centre,
                s.radius
            );
        }
    }
    if !(settings.epsilon > 0.0 && settings.epsilon < 1.0) || settings.grid == 0 {
        bail!("shadow settings {settings:?}: epsilon must be in (0, 1) and grid at least 1");
    }
    let g = f64::from(ground_y);
    let centre = |s: &Sphere| DVec3::from(s.centre.map(f64::from));
    let contrast = bound.max();
    // The region: the union of every sphere's reach at the largest contrast, clamped.
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for s in spheres {
        let c = centre(s);
        let reach = reach_radius(f64::from(s.radius), c.y - g, contrast, settings.epsilon)
            .min(settings.max_reach);
        if reach <= 0.0 {
            continue;
        }
        lo = lo.min(c - DVec3::splat(reach));
        hi = hi.max(c + DVec3::splat(reach));
    }
    let n = settings.grid;
    let mut layout = ShadowLayout {
        region: [0.0; 4],
        ground_y,
        cells_x: n,
        cells_z: n,
        cells: vec![Vec::new(); (n * n) as usize],
        spheres: spheres.to_vec(),
    };
    if lo.x.is_nan() || lo.x >= hi.x {
        return Ok(layout); // nothing can cast a shadow
    }
    layout.region = [lo.x as f32, lo.z as f32, hi.x as f32, hi.z as f32];
    let (step_x, step_z) = ((hi.x - lo.x) / n as f64, (hi.z - lo.z) / n as f64);
    let mut influence: Vec<Vec<(f64, u32)>> = vec![Vec::new(); (n * n) as usize];
    for (i, s) in spheres.iter().enumerate() {
        let c = centre(s);
        let (r, h) = (f64::from(s.radius), c.y - g);
        if h + r <= 0.0 {
            continue;
        }
        for cz in 0..n {
            for cx in 0..n {
                let (x0, z0) = (lo.x + cx as f64 * step_x, lo.z + cz as f64 * step_z);
                let (x1, z1) = (x0 + step_x, z0 + step_z);
                // The cell's point nearest the foot point bounds the geometry from above.
                let nx = c.x.clamp(x0, x1);
                let nz = c.z.clamp(z0, z1);
                let d = ((nx - c.x).powi(2) + (nz - c.z).powi(2) + h * h).sqrt();
                let geometric = reach_bound(r, h, d);
                // The luminance bound over the directions from the cell towards the sphere.
                let mut contrast = 0.0f64;
                for (px, pz) in [
                    (x0, z0),
                    (x1, z0),
                    (x0, z1),
                    (x1, z1),
                    (nx, nz),
                    (0.5 * (x0 + x1), 0.5 * (z0 + z1)),
                ] {
                    let dir = c - DVec3::new(px, g, pz);
                    contrast = contrast.max(bound.at(dir.normalize_or(DVec3::Y)));
                }
                // Straight above the point, and where the cap may hold the normal.
                if d <= r * 2.0 {
                    contrast = contrast.max(bound.at(DVec3::Y));
                }
                let b = geometric * contrast;
                if b >= settings.epsilon || geometric >= 1.0 {
                    influence[(cz * n + cx) as usize].push((b, i as u32));
                }
            }
        }
    }
    for (cell, mut list) in layout.cells.iter_mut().zip(influence) {
        list.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        *cell = list.into_iter().map(|(_, i)| i).collect();
    }
    Ok(layout)
}

// ---------------------------------------------------------------------------------------------
// The ground shadow texture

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
    /// The texture coordinate q of ground point (x, z), as `shadow_uv` before its affine step.
    pub fn q(&self, x: f64, z: f64) -> [f64; 2] {
        let r = [x - self.centre[0], z - self.centre[1]];
        let m = r[0].abs().max(r[1].abs());
        [r[0] / (self.k + m), r[1] / (self.k + m)]
    }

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
/// f = min over the spheres of max(h, r), and the footprint's edge (m = k, where a texel is 4× the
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
    /// F over the layout's region, RGBA16F (F in every channel: `shadow_bake.comp` says why).
    texture: Image,
    sampler: vk::Sampler,
    update: Kernel,
    update_set: vk::DescriptorSet,
    /// How `texture` maps the ground, and its size ([`texture_warp`]).
    pub warp: ShadowWarp,
    /// Whether any cell lists a sphere; nothing is drawn otherwise.
    pub active: bool,
    /// Whether an update was ever recorded (the texture's old contents are then being sampled).
    written: bool,
    /// Whether the texture must be rewritten whatever the lighting did: after the upload, or
    /// after `invalidate`.
    stale: bool,
    set: Option<vk::DescriptorSet>,
}

impl ShadowGpu {
    /// Uploads `layout` and makes its shadow texture and shadow update for `lighting`.
    pub fn new(
        ctx: &Context,
        layout: &ShadowLayout,
        lighting: &Lighting,
        settings: &ShadowSettings,
    ) -> Result<ShadowGpu> {
        let (env_size, env_levels) = (lighting.env.size, lighting.env.levels());
        let cell_count = layout.cells_x * layout.cells_z;
        let warp = texture_warp(layout, settings);
        let header = ShadowHeader {
            region: layout.region,
            counts: [
                layout.cells_x,
                layout.cells_z,
                layout.spheres.len() as u32,
                (settings.combine == Combine::Pairwise) as u32,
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
                Bind::Sampled(lighting.env.cube.view, lighting.env.sampler),
                Bind::Sampled(lighting.ibl.irradiance.view, lighting.ibl.sampler),
                Bind::StorageBuffer(spheres.handle),
                Bind::StorageBuffer(cells.handle),
                Bind::StorageImage(texture.view),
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
            set: None,
        })
    }

    /// Whether a frame whose lighting update changed `changed` faces must record a shadow
    /// update: after any change of the environment (L(S) and L(H²) both come from it), and once
    /// after the layout was uploaded.
    pub fn needs_update(&self, changed: Faces) -> bool {
        self.active && (self.stale || changed != Faces::NONE)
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

/// Records the shadow update: F of every texel of the ground shadow texture from the spheres and
/// the lighting's current cubes (which earlier commands left SAMPLED), left SAMPLED for the forward
/// pass and the probes. Earlier reads of the texture (the last frame's forward pass) finish first.
pub fn record_shadow_update(ctx: &Context, cmd: vk::CommandBuffer, shadows: &mut ShadowGpu) {
    let range = gpu::full_range(&shadows.texture);
    let old = if shadows.written {
        state::SAMPLED_DISCARDED
    } else {
        state::UNDEFINED
    };
    let t = shadows.texture.handle;
    gpu::image_barrier(ctx, cmd, t, range, old, state::COMPUTE_WRITE);
    let n = shadows.warp.texels;
    shadows
        .update
        .dispatch(ctx, cmd, shadows.update_set, &(), [n, n, 1]);
    gpu::image_barrier(ctx, cmd, t, range, state::COMPUTE_WRITE, state::SAMPLED);
    shadows.written = true;
    shadows.stale = false;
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
/// replaced by the ground height) through `shadow_ground.comp`, after a shadow update if the
/// texture is stale.
#[cfg(feature = "lab")]
pub fn probe_ground(
    ctx: &Context,
    lighting: &Lighting,
    shadows: &mut ShadowGpu,
    points: &[[f32; 3]],
) -> Result<Vec<GroundResult>> {
    if shadows.stale {
        ctx.run_commands(|cmd| {
            record_shadow_update(ctx, cmd, shadows);
            Ok(())
        })?;
    }
    let queries: Vec<[f32; 4]> = points.iter().map(|p| [p[0], p[1], p[2], 0.0]).collect();
    let push = gpu::QueryCount::of(&queries);
    let bound = [
        Bind::Sampled(lighting.env.cube.view, lighting.env.sampler),
        Bind::Sampled(lighting.ibl.irradiance.view, lighting.ibl.sampler),
        Bind::StorageBuffer(shadows.spheres.handle),
        Bind::StorageBuffer(shadows.cells.handle),
        Bind::Sampled(shadows.texture.view, shadows.sampler),
    ];
    gpu::run_queries(
        ctx,
        &crate::shaders::SHADOW_GROUND_COMP,
        &bound,
        &queries,
        &push,
    )
}

/// What [`ground_factors`] evaluates.
#[cfg(feature = "lab")]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GroundValue {
    /// `ground_shadow` at the point itself (what the shadow update stores per texel).
    Direct,
    /// The ground shadow texture's bilinear fetch (what the forward pass shades with).
    Textured,
}

/// F at ground `points` for `layout` (uploaded for the call, then freed).
#[cfg(feature = "lab")]
pub fn ground_factors(
    ctx: &Context,
    lighting: &Lighting,
    layout: &ShadowLayout,
    settings: &ShadowSettings,
    points: &[DVec3],
    value: GroundValue,
) -> Result<Vec<f64>> {
    let mut g = gpu::guard(ctx, ShadowGpu::new(ctx, layout, lighting, settings)?);
    let pts: Vec<[f32; 3]> = points.iter().map(|p| p.as_vec3().into()).collect();
    let r = probe_ground(ctx, lighting, &mut g, &pts)?;
    Ok(r.iter()
        .map(|r| {
            f64::from(match value {
                GroundValue::Direct => r.f,
                GroundValue::Textured => r.textured,
            })
        })
        .collect())
}
