//! Shadows: the seed's sphere-occlusion soft shadow on the real ground plane (supplemental §1.2,
//! eqs. 3–4): the shadow update (`shadow_bake.comp`, [`record_shadow_update`]) writes the shadow
//! factor F into a ground shadow texture when the spheres or the lighting change, and the forward
//! pass's shadow catcher (`background_shadow.frag`) reads it with one bilinear fetch per pixel.
//!
//! The CPU decides where the ground can be shadowed at all and which spheres reach each part of
//! it ([`layout_shadows`]); the GPU evaluates F per texel over those spheres only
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
//! 8-bit step at mid-grey). The grid covers the union of the spheres' reach, and so does the
//! ground shadow texture ([`texture_warp`]); beyond it F = 1.

#[cfg(feature = "lab")]
use crate::context::Context;
use crate::envmap::Equirect;
#[cfg(feature = "lab")]
use crate::gpu;
use crate::spheres::Sphere;
use anyhow::{bail, Result};
use glam::DVec3;

/// One query of the `shadow_probe.comp` harness.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ShadowQuery {
    /// The point on the ground plane (xyz; w unused).
    pub p: [f32; 4],
    /// The sphere: centre (xyz) and radius (w).
    pub sphere: [f32; 4],
    /// Luminance of the cap's (x) and the hemisphere's (y) cosine-weighted mean radiance,
    /// another sphere's F (z) to combine with this one's by `combine_product`, and a disc light's
    /// edge coordinate for `shadow_disc_hidden` (w; with p.w = 1, a hidden fraction for
    /// `shadow_disc_coordinate`).
    pub light: [f32; 4],
}

/// What the harness returns for a query, each as (`cap_cosine_clipped`, `shadow_factor_one`,
/// `combine_product(light.z, F)`, `shadow_disc_hidden(light.w)` or
/// `shadow_disc_coordinate(light.w)`).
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
    /// The union by exclusion: per cap, eq. (4) over the part of it that no earlier cap holds,
    /// on the cap's own directions (`ground_shadow_union` in shadow_scene.glsl).
    Union,
}

impl Combine {
    pub fn name(self) -> &'static str {
        match self {
            Combine::Product => "product",
            Combine::Pairwise => "pairwise",
            Combine::Union => "union",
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
    /// The union by exclusion by default: against the ray-traced sphere set (bunny under the
    /// courtyard, tests/tests/shadow_scene.rs) 0.0065 mean at 16 spheres and 0.0044 at 100,
    /// against the pairwise combination's 0.025 and the product's 0.055 at 16; it costs the
    /// shadow update (not the frame) about 3× the pairwise one at 16 spheres.
    pub combine: Combine,
    /// Added to the MIP level of each environment lookup, the level whose texel solid angle is
    /// the lookup's share of its cap. -1 (a texel a quarter of that: trilinear filtering already
    /// spreads a lookup over about two texels) was the best of -2..+1 against the ray-traced
    /// truth (tests/tests/shadow_scene.rs; for the union by exclusion, `eval shadows` on two
    /// models under studio and courtyard: mean 0.0057 at -1, 0.0065 at 0, 0.0058 at -2).
    pub lod_bias: f32,
    /// Texels of the ground shadow texture across the smallest feature of the shadow
    /// ([`texture_warp`]).
    pub texels_per_feature: f64,
    /// Most texels per side of the ground shadow texture. 256: near a sphere that touches or
    /// cuts the ground, F changes within millimetres, and at 128 the bilinear fetch was up to
    /// 0.23 off F there (`eval shadows`, 7 of 72 (model, map, count) cases over 0.15); at 256 the
    /// worst of those cases is 0.149, for 4× the texels of a full update.
    pub max_texels: u32,
    /// A lighting change rewrites the texture over this many frames, one band of rows each
    /// (`ShadowGpu::schedule`), so a live session pays a fraction of a full update per frame; a
    /// new layout is written whole at once. 32 (four cycles of the lighting update,
    /// `convolve::schedule`, two when it was 16 frames): `arlight profile` (16 spheres, lavapipe)
    /// measured the union's update at 10.2 ms median per frame and a 76 ms GPU frame, against
    /// 19.5 ms and 86 ms in 16 bands (the pairwise combination in 4 bands of a 128² texture, the
    /// session's before: 5.3 ms, 76 ms).
    pub update_slices: u32,
}

impl Default for ShadowSettings {
    fn default() -> Self {
        ShadowSettings {
            epsilon: 1.0 / 512.0,
            grid: 16,
            max_reach: 100.0,
            combine: Combine::Union,
            lod_bias: -1.0,
            texels_per_feature: 4.0,
            max_texels: 256,
            update_slices: 32,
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
        // Row by row: a texel centre's v and its direction's y depend on the row alone and its u
        // on the column alone, so the block of each texel needs no trigonometry (an 8192x4096
        // map took 3.4 s through a direction per texel).
        let block_col: Vec<usize> = (0..e.width)
            .map(|col| ((((col as f64 + 0.5) / e.width as f64) * w as f64) as usize).min(w - 1))
            .collect();
        for row in 0..e.height {
            let v = (row as f64 + 0.5) / e.height as f64;
            let up = crate::directions::equirect_dir(0.5, v).y;
            let omega = crate::directions::equirect_texel_solid_angle(e.width, e.height, row);
            let block_row = ((v * h as f64) as usize).min(h - 1) * w;
            let texels = &e.texels[row * e.width..(row + 1) * e.width];
            for (t, &bc) in texels.iter().zip(&block_col) {
                let y = crate::color::luminance(DVec3::from(t.map(f64::from)));
                if up > 0.0 {
                    hemi += y * up * omega;
                }
                let m = &mut max[block_row + bc];
                *m = m.max(y);
            }
        }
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
    /// Cells that list at least one sphere.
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
        // The pairwise combination keeps the strongest caps in registers: decreasing influence.
        // The union by exclusion takes a fixed order of the spheres, the same in every cell so
        // that F is continuous across cells: increasing index.
        if settings.combine == Combine::Pairwise {
            list.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        } else {
            list.sort_by_key(|a| a.1);
        }
        *cell = list.into_iter().map(|(_, i)| i).collect();
    }
    Ok(layout)
}

/// The float64 twin of this stage (lab): ray-traced spheres and meshes, eq. 4 in float64.
#[cfg(feature = "lab")]
pub mod reference;
mod texture;
pub use texture::*;
