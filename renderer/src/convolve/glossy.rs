//! Convolve stage, glossy: the fitted few-tap filter and the layout it fills (glossy.glsl).
//!
//! Index 0 of the specular cube array is the mirror; index i >= 1 holds the GGX-prefiltered
//! radiance (n = v = r) at `index_roughness(i)`, alpha growing by 25^(1/10) per index from
//! roughness GLOSSY_FIRST_ROUGHNESS to 1. Index i < GLOSSY_NARROW sits in cube i % 2 at MIP level
//! i / 2; the others each have a GLOSSY_WIDE_SIZE² cube of their own.
//! `glossy_taps.comp` writes every index in one dispatch, each texel from GLOSSY_TAPS reads of the
//! environment's MIP chain placed, sized and weighted by a table fitted offline against the float64
//! lobe (`reference::glossy_fit`, `arlight fit glossy`; shipped as `assets/glossy_taps.json`).
//! What the taps leave, the tails of the indices below GLOSSY_FIRST_SUM and the whole lobes from
//! there on, is an exact sum over the 16² residual that `glossy_sums.comp` takes for every index
//! in one loop before.

use crate::context::Context;
use crate::environment::Environment;
use crate::gpu::{self, state, Bind, Buffer, Destroy, Kernel};
use crate::shaders::{self, config};
use anyhow::{bail, Context as _, Result};
use ash::vk;
use serde::{Deserialize, Serialize};

/// std140/push twin of `SpecularLookup` in glossy.glsl: how shading reads the specular cubes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SpecularLookup {
    /// `config::SPECULAR_CHAIN` or `config::SPECULAR_FITTED`.
    pub mode: u32,
    /// SPECULAR_CHAIN: the last level (it holds roughness 1).
    pub max_lod: f32,
    /// SPECULAR_FITTED: the between-level weight is t^blend.
    pub blend: f32,
    /// SPECULAR_FITTED: bit i set (i >= 1), the step from index i to i + 1 is quadratic through
    /// the levels i - 1, i, i + 1 (glossy.glsl's ibl_prefiltered) instead of their t^blend mix.
    pub quadratic: u32,
}

impl SpecularLookup {
    /// Whether the step from index `i` to i + 1 is quadratic (`quadratic`'s bit i, i >= 1).
    pub fn is_quadratic(&self, i: u32) -> bool {
        i > 0 && i < 32 && self.quadratic & (1 << i) != 0
    }
}

/// Indices of the fitted layout: the mirror, then GLOSSY_STEPS + 1 roughness levels.
pub const GLOSSY_INDICES: u32 = config::GLOSSY_STEPS + 2;
const _: () = assert!(config::GLOSSY_NARROW == 2 * config::GLOSSY_NARROW_LEVELS);

/// The base face size of the fitted layout (the mirror, the environment at that size, and
/// roughness 0.2; the narrow levels halve every two indices). Its sizes follow its error budget,
/// not the map's: on the nine maps of docs/IBL_EVAL.md a 64² base (the table refitted there) is
/// within -0.87..+0.30 points of a 128² base's rel RMS at every roughness, in 1/1.6-1/3.7 of the
/// time on lavapipe (the worst single direction -7.4..+13.3 points).
pub const GLOSSY_BASE_SIZE: u32 = 64;

/// Perceptual roughness held by index `i` of the fitted layout (0: the mirror).
pub fn index_roughness(i: u32) -> f64 {
    if i == 0 {
        return 0.0;
    }
    roughness_at_index(f64::from(i))
}

/// Perceptual roughness at continuous index `x` >= 1 (the inverse of `glossy_index` there): the
/// levels' roughness at whole `x`, the lookup's between them.
pub fn roughness_at_index(x: f64) -> f64 {
    let first = f64::from(config::GLOSSY_FIRST_ROUGHNESS);
    first.powf(1.0 - (x - 1.0) / f64::from(config::GLOSSY_STEPS))
}

/// Continuous index of `roughness` (glossy.glsl's glossy_index).
pub fn glossy_index(roughness: f64) -> f64 {
    let r = roughness.clamp(0.0, 1.0);
    let first = f64::from(config::GLOSSY_FIRST_ROUGHNESS);
    if r < first {
        return r / first;
    }
    1.0 + f64::from(config::GLOSSY_STEPS) * (r / first).ln() / (1.0 / first).ln()
}

/// The stored roughnesses a lookup at `roughness` weighs, as (roughness, weight) pairs (the
/// unused ones weigh 0): the float64 twin of glossy.glsl's ibl_prefiltered for either layout.
pub fn level_weights(roughness: f64, lookup: &SpecularLookup) -> [(f64, f64); 3] {
    if lookup.mode == config::SPECULAR_CHAIN {
        let last = f64::from(lookup.max_lod).max(1.0);
        let lod = roughness.clamp(0.0, 1.0) * last;
        let lo = lod.floor().min(last - 1.0);
        let t = lod - lo;
        return [(lo / last, 1.0 - t), ((lo + 1.0) / last, t), (0.0, 0.0)];
    }
    let x = glossy_index(roughness);
    let i = (x.floor() as u32).min(config::GLOSSY_STEPS);
    if lookup.is_quadratic(i) {
        let m = i.clamp(2, config::GLOSSY_STEPS);
        let u = (x - f64::from(m)).clamp(-1.0, 1.0);
        return [
            (index_roughness(m - 1), 0.5 * u * (u - 1.0)),
            (index_roughness(m), 1.0 - u * u),
            (index_roughness(m + 1), 0.5 * u * (u + 1.0)),
        ];
    }
    let t = (x - f64::from(i))
        .clamp(0.0, 1.0)
        .powf(f64::from(lookup.blend));
    [
        (index_roughness(i), 1.0 - t),
        (index_roughness(i + 1), t),
        (0.0, 0.0),
    ]
}

/// Face size of index `i` for a layout of base size `base` (glossy_taps.comp's index_size).
pub fn index_size(base: u32, i: u32) -> u32 {
    if i < config::GLOSSY_NARROW {
        base >> (i / 2)
    } else {
        config::GLOSSY_WIDE_SIZE
    }
}

/// The fitted filter: what `arlight fit glossy` writes and the renderer ships.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GlossyTable {
    /// How the table was made (the command line, the maps).
    pub generated_by: String,
    /// Exponent of the between-level weight (SpecularLookup::blend).
    pub blend: f64,
    /// The steps blended quadratically (SpecularLookup::quadratic).
    pub quadratic: u32,
    /// Per index 1..GLOSSY_INDICES: its roughness, the pattern parameters and the fit's error.
    pub levels: Vec<FittedLevel>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FittedLevel {
    pub roughness: f64,
    /// GGX alpha (roughness²), 1 / the lobe's integral over the sphere (∫ D(h) (n·l) dω at
    /// n = v), and the lobe's median angle (radians): how the kernel adds the lights.
    pub alpha: f64,
    pub inv_norm: f64,
    pub median: f64,
    /// The taps' share of the lobe, and the tail they leave to glossy_sums.comp: beyond
    /// `tail_radius` (radians), smooth over ±`tail_edge` (0: no tail, the taps hold it all).
    pub core_share: f64,
    pub tail_radius: f64,
    pub tail_edge: f64,
    /// The share of the lobe a light's cap holds, by its radius and its distance from n
    /// (`reference::glossy_fit::cap_table`, GLOSSY_CAP_RHO x GLOSSY_CAP_D).
    pub caps: Vec<f32>,
    /// Radius of the centre tap's cell, in units of the lobe's half-width (reference::glossy_fit).
    pub core: f64,
    /// Factor on each tap's cell solid angle before its MIP level is chosen.
    pub footprint: f64,
    /// GLOSSY_TAPS taps: (x, y, lod at a face centre of a 1² level, weight).
    pub taps: Vec<[f32; 4]>,
    /// Relative RMS error of this level alone against the float64 lobe, mean over the fit's
    /// maps, and the worst map (`null` before a fit).
    pub rms_mean: Option<f64>,
    pub rms_worst: Option<f64>,
}

const SHIPPED: &str = include_str!("../../assets/glossy_taps.json");

impl GlossyTable {
    /// The shipped table (`renderer/assets/glossy_taps.json`), checked once.
    pub fn shipped() -> &'static GlossyTable {
        static TABLE: std::sync::OnceLock<GlossyTable> = std::sync::OnceLock::new();
        TABLE.get_or_init(|| {
            GlossyTable::parse(SHIPPED).expect("renderer/assets/glossy_taps.json is valid")
        })
    }

    pub fn parse(json: &str) -> Result<GlossyTable> {
        let table: GlossyTable = serde_json::from_str(json).context("glossy tap table")?;
        table.check()?;
        Ok(table)
    }

    fn check(&self) -> Result<()> {
        if self.levels.len() != (GLOSSY_INDICES - 1) as usize {
            bail!(
                "glossy tap table: {} levels, the layout has {}",
                self.levels.len(),
                GLOSSY_INDICES - 1
            );
        }
        for (i, l) in self.levels.iter().enumerate() {
            let sum: f64 = l.taps.iter().map(|t| f64::from(t[3])).sum();
            if l.taps.len() != config::GLOSSY_TAPS as usize
                || (sum - l.core_share).abs() > 1e-3
                || l.taps.iter().flatten().any(|x| !x.is_finite())
                || l.caps.len() != (config::GLOSSY_CAP_RHO * config::GLOSSY_CAP_D) as usize
            {
                bail!(
                    "glossy tap table: level {} has {} taps weighing {sum} (want {} weighing 1)",
                    i + 1,
                    l.taps.len(),
                    config::GLOSSY_TAPS
                );
            }
        }
        if !(self.blend.is_finite() && self.blend > 0.0) {
            bail!("glossy tap table: blend exponent {}", self.blend);
        }
        Ok(())
    }

    /// Every level's header (alpha, inv_norm, median, 0) and taps, back to back (the kernel's
    /// tap buffer).
    pub fn taps(&self) -> Vec<[f32; 4]> {
        self.levels
            .iter()
            .flat_map(|l| {
                let share = l.core_share as f32;
                let header = [l.alpha as f32, l.inv_norm as f32, l.median as f32, share];
                let tail = [l.tail_radius as f32, l.tail_edge as f32, 0.0, 0.0];
                [header, tail].into_iter().chain(l.taps.iter().copied())
            })
            .collect()
    }

    /// Every level's cap table back to back (the kernel's cap buffer).
    pub fn caps(&self) -> Vec<f32> {
        self.levels
            .iter()
            .flat_map(|l| l.caps.iter().copied())
            .collect()
    }

    pub fn lookup(&self) -> SpecularLookup {
        SpecularLookup {
            mode: config::SPECULAR_FITTED,
            max_lod: (config::GLOSSY_NARROW_LEVELS - 1) as f32,
            blend: self.blend as f32,
            quadratic: self.quadratic,
        }
    }
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GlossyPush {
    base_size: u32,
    total: u32,
    env_size: f32,
    env_max_lod: f32,
    mirror_size: f32,
    /// The dispatch's slice of the flattened texels, first..end (0..total: all of them).
    first: u32,
    end: u32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ResidualPush {
    size: u32,
    block: u32,
}

/// What the dominant lights leave for the glossy taps (`glossy_residual.comp`).
pub(super) struct LightSplit<'a> {
    /// The extraction level (a 2D-array view) and its face size.
    pub source: vk::ImageView,
    pub size: u32,
    /// Texels per block side, and dominant_lights.comp's blocks and lights buffers.
    pub block: u32,
    pub blocks: &'a Buffer,
    pub lights: &'a Buffer,
    /// The residual at LIGHT_RESIDUAL_SIZE², a 2D-array view (what glossy_sums.comp sums).
    pub coarse: vk::ImageView,
}

/// The texel table (`convolve::texel_table`) and where the coarse size's entries start.
pub(super) struct CoarseTable<'a> {
    pub table: &'a Buffer,
    pub offset: u32,
    pub size: u32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct SumsPush {
    coarse_size: u32,
    table_offset: u32,
    first: u32,
    end: u32,
}

/// A piece of the fitted glossy update, in the order the pieces must run: the residual (the
/// environment less the lights, with its MIP chain: whole), then ranges of the sums' texels (one
/// GLOSSY_SUMS_SIZE² cube's: each texel sums every index) and of the taps' flattened texels.
/// `FittedPath::record` runs them all; a time-sliced update spreads them over frames
/// (`convolve::schedule`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum GlossyPiece {
    Residual,
    Sums(std::ops::Range<u32>),
    Taps(std::ops::Range<u32>),
}

/// A run of a piece kind's texels that cost the same: `cost` inner-loop iterations each.
#[derive(Clone, Debug)]
pub struct GlossyWork {
    pub piece: GlossyPiece,
    pub cost: f64,
}

/// Every index's sum over the residual (glossy_sums.comp): the tails below GLOSSY_FIRST_SUM, the
/// whole lobe from there on; one GLOSSY_SUMS_SIZE² cube per index after the mirror.
struct Sums {
    kernel: Kernel<SumsPush>,
    image: crate::gpu::Image,
    view: vk::ImageView,
    set: vk::DescriptorSet,
    push: SumsPush,
}

impl Destroy for Sums {
    unsafe fn destroy(self, ctx: &Context) {
        self.set.destroy(ctx);
        self.view.destroy(ctx);
        self.image.destroy(ctx);
        self.kernel.destroy(ctx);
    }
}

/// The environment less the lights, with its MIP chain, and the kernel that cuts the lights'
/// texels after a copy of the source level.
struct Residual {
    kernel: Kernel<ResidualPush>,
    env: Environment,
    set: vk::DescriptorSet,
    push: ResidualPush,
    /// The environment's cube (not owned: the caller keeps the environment beyond this path) and
    /// its level of the residual's size, the copy's source.
    source: vk::Image,
    source_level: u32,
}

impl Destroy for Residual {
    unsafe fn destroy(self, ctx: &Context) {
        self.set.destroy(ctx);
        self.env.destroy(ctx);
        self.kernel.destroy(ctx);
    }
}

/// The fitted filter's kernel, tap buffer and set: every index in one dispatch.
pub(super) struct FittedPath {
    kernel: Kernel<GlossyPush>,
    taps: Buffer,
    caps: Buffer,
    set: vk::DescriptorSet,
    push: GlossyPush,
    residual: Option<Residual>,
    sums: Sums,
    /// The taps' sampler: bilinear within the one MIP level nearest each tap's footprint.
    taps_sampler: vk::Sampler,
}

impl FittedPath {
    /// `level_views`: 2D-array views of every MIP level of the two narrow cubes, then of the
    /// wide cubes' one level;
    /// `split`: the dominant lights to take out and add exactly (None: filter `env` itself);
    /// `no_lights`: a lights buffer of count 0, for then.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: &Context,
        env: &Environment,
        level_views: &[vk::ImageView],
        base_size: u32,
        table: &GlossyTable,
        split: Option<LightSplit>,
        no_lights: &Buffer,
        coarse: CoarseTable,
    ) -> Result<FittedPath> {
        let kernel = gpu::guard(ctx, Kernel::new(ctx, &shaders::GLOSSY_TAPS_COMP)?);
        let taps = gpu::create_buffer_with_data(
            ctx,
            &table.taps(),
            vk::BufferUsageFlags::STORAGE_BUFFER,
            "glossy taps",
        )?;
        let taps = gpu::guard(ctx, taps);
        let caps = gpu::create_buffer_with_data(
            ctx,
            &table.caps(),
            vk::BufferUsageFlags::STORAGE_BUFFER,
            "glossy cap tables",
        )?;
        let caps = gpu::guard(ctx, caps);
        let residual = match &split {
            Some(s) => {
                let Some(source_level) = env.level_of_size(s.size) else {
                    bail!(
                        "the lights' extraction level {}² is not a level of the environment",
                        s.size
                    );
                };
                let kernel = gpu::guard(ctx, Kernel::new(ctx, &shaders::GLOSSY_RESIDUAL_COMP)?);
                let renv = gpu::guard(ctx, Environment::new(ctx, s.size)?);
                let set = kernel.set(
                    ctx,
                    &[
                        Bind::Sampled(s.source, env.sampler),
                        Bind::StorageBuffer(s.blocks.handle),
                        Bind::StorageBuffer(s.lights.handle),
                        Bind::StorageImage(renv.level_views[0]),
                    ],
                )?;
                let push = ResidualPush {
                    size: s.size,
                    block: s.block,
                };
                Some(gpu::guard(
                    ctx,
                    Residual {
                        kernel: kernel.keep(),
                        env: renv.keep(),
                        set,
                        push,
                        source: env.cube.handle,
                        source_level,
                    },
                ))
            }
            None => None,
        };
        let source = residual.as_ref().map_or(env, |r| &r.env);
        let lights = split.as_ref().map_or(no_lights, |s| s.lights);
        // Each tap reads one MIP level, bilinearly, the level nearest its cell's solid angle:
        // trilinear filtering (two levels) cost a sixth of the update on lavapipe for the same
        // error once the table is refitted (nine maps, level 1: 1.98% mean, 3.60% worst map
        // at the fit's settings, against 1.97%, 3.56%).
        let info =
            gpu::linear_sampler_info(vk::SamplerAddressMode::CLAMP_TO_EDGE, vk::LOD_CLAMP_NONE)
                .mipmap_mode(vk::SamplerMipmapMode::NEAREST);
        let taps_sampler = gpu::guard(
            ctx,
            gpu::create_sampler_from(ctx, &info, "glossy taps (nearest level)")?,
        );
        let mut binds = vec![Bind::Sampled(source.cube.view, *taps_sampler)];
        binds.extend(level_views.iter().map(|v| Bind::StorageImage(*v)));
        binds.push(Bind::StorageBuffer(taps.handle));
        binds.push(Bind::StorageBuffer(lights.handle));
        binds.push(Bind::Sampled(env.cube.view, env.sampler));
        // Without the split, the sums read the environment's own level of that size.
        let coarse_view = match &split {
            Some(s) => s.coarse,
            None => env.level_views[env.level_of_size(coarse.size).unwrap_or(0) as usize],
        };
        let sums = {
            let kernel = gpu::guard(ctx, Kernel::new(ctx, &shaders::GLOSSY_SUMS_COMP)?);
            let usage = vk::ImageUsageFlags::STORAGE
                | vk::ImageUsageFlags::SAMPLED
                | vk::ImageUsageFlags::TRANSFER_DST;
            let desc = crate::gpu::ImageDesc::new_cube_array(
                "glossy sums",
                crate::environment::CUBE_FORMAT,
                config::GLOSSY_SUMS_SIZE,
                1,
                GLOSSY_INDICES - 1,
                usage,
            );
            let image = gpu::guard(ctx, gpu::create_image(ctx, &desc)?);
            let view = gpu::guard(ctx, gpu::cube_level_view(ctx, &image, 0)?);
            let set = kernel.set(
                ctx,
                &[
                    Bind::Sampled(coarse_view, env.sampler),
                    Bind::StorageBuffer(coarse.table.handle),
                    Bind::StorageBuffer(taps.handle),
                    Bind::StorageImage(*view),
                ],
            )?;
            let push = SumsPush {
                coarse_size: coarse.size,
                table_offset: coarse.offset,
                first: 0,
                end: SUMS_TEXELS,
            };
            gpu::guard(
                ctx,
                Sums {
                    kernel: kernel.keep(),
                    view: view.keep(),
                    image: image.keep(),
                    set,
                    push,
                },
            )
        };
        binds.push(Bind::Sampled(sums.image.view, env.sampler));
        binds.push(Bind::StorageBuffer(caps.handle));
        let set = kernel.set(ctx, &binds)?;
        let total = (0..GLOSSY_INDICES)
            .map(|i| 6 * index_size(base_size, i).pow(2))
            .sum();
        let push = GlossyPush {
            base_size,
            total,
            env_size: source.size as f32,
            env_max_lod: (source.levels() - 1) as f32,
            mirror_size: env.size as f32,
            first: 0,
            end: total,
        };
        Ok(FittedPath {
            kernel: kernel.keep(),
            taps: taps.keep(),
            caps: caps.keep(),
            set,
            push,
            residual: residual.map(|r| r.keep()),
            sums: sums.keep(),
            taps_sampler: taps_sampler.keep(),
        })
    }

    /// Replaces the taps (the fit tries candidate tables on one Ibl). The GPU must not be
    /// reading them: call between submissions.
    pub fn set_taps(&mut self, table: &GlossyTable) -> Result<()> {
        table.check()?;
        gpu::write_buffer(&mut self.caps, &table.caps())?;
        gpu::write_buffer(&mut self.taps, &table.taps())
    }

    /// Records the residual (when the lights are split off) and every level. The lights and
    /// blocks must have been written by this update's irradiance pass.
    pub fn record(&self, ctx: &Context, cmd: vk::CommandBuffer) {
        for work in self.work() {
            self.record_piece(ctx, cmd, &work.piece, state::REWRITE);
        }
    }

    /// Records the sums' clear to zero, sampled (the Ibl's creation).
    pub fn record_clear(&self, ctx: &Context, cmd: vk::CommandBuffer) {
        gpu::record_clear(ctx, cmd, &self.sums.image, state::SAMPLED);
    }

    /// The whole update as pieces, with what each of their texels costs (inner-loop iterations
    /// of its kernel: a tap, a summed texel, a light), in an order that keeps what each reads
    /// before it and the sharp lobes first: the residual (from the irradiance's lights; every taps
    /// dispatch binds it), the mirror, the sums (from the lights path's residual, written by the
    /// irradiance), then the other indices' taps.
    pub fn work(&self) -> Vec<GlossyWork> {
        let p = &self.push;
        let coarse = f64::from(6 * self.sums.push.coarse_size.pow(2));
        let lights = f64::from(crate::shaders::config::MAX_LIGHTS);
        let mut work = Vec::new();
        if let Some(r) = &self.residual {
            // A copied texel and its share of the chain; the lights' few cut texels aside.
            let texels = f64::from(6 * r.push.size * r.push.size);
            work.push(GlossyWork {
                piece: GlossyPiece::Residual,
                cost: texels,
            });
        }
        let mut start = 0;
        for i in 0..GLOSSY_INDICES {
            // The sums after the mirror, before any taps that read them.
            if i == 1 {
                work.push(GlossyWork {
                    piece: GlossyPiece::Sums(0..SUMS_TEXELS),
                    cost: coarse * SUMS_ITERATION,
                });
            }
            let n = 6 * index_size(p.base_size, i).pow(2);
            let cost = match i {
                0 => 1.0,
                _ if i >= config::GLOSSY_FIRST_SUM => 1.0 + lights,
                _ => f64::from(config::GLOSSY_TAPS) + 1.0 + lights,
            };
            work.push(GlossyWork {
                piece: GlossyPiece::Taps(start..start + n),
                cost,
            });
            start += n;
        }
        work
    }

    /// Records one piece. `prior`: the state the piece's outputs are in (REWRITE where every
    /// texel is about to be rewritten; SAMPLED for a slice, whose neighbours must be kept). The
    /// narrow and wide output cubes are the caller's to transition (`record_prefilter`).
    pub fn record_piece(
        &self,
        ctx: &Context,
        cmd: vk::CommandBuffer,
        piece: &GlossyPiece,
        prior: state::State,
    ) {
        match piece {
            GlossyPiece::Residual => {
                let Some(r) = &self.residual else { return };
                // dominant_lights.comp's blocks and lights, written before.
                gpu::compute_barrier(ctx, cmd);
                // Level 0 is the source level's copy with the lights' texels cut (one workgroup
                // per block), then the chain (which takes the other levels).
                let (cube, src) = (&r.env.cube, r.source);
                let level_0 = gpu::level_range(cube, 0);
                // The source level: the residual's layers, at the environment's level.
                let src_level = vk::ImageSubresourceRange {
                    base_mip_level: r.source_level,
                    ..level_0
                };
                let (from, to) = (state::SAMPLED, state::TRANSFER_SRC);
                gpu::image_barrier(ctx, cmd, src, src_level, from, to);
                let (from, to) = (state::REWRITE, state::TRANSFER_DST);
                gpu::image_barrier(ctx, cmd, cube.handle, level_0, from, to);
                gpu::record_copy_level(ctx, cmd, (src, r.source_level), (cube, 0));
                let (from, to) = (state::TRANSFER_SRC, state::SAMPLED);
                gpu::image_barrier(ctx, cmd, src, src_level, from, to);
                let (from, to) = (state::TRANSFER_DST, state::COMPUTE_WRITE);
                gpu::image_barrier(ctx, cmd, cube.handle, level_0, from, to);
                let blocks = 6 * (r.push.size / r.push.block).pow(2);
                let local = r.kernel.shader.local_size[0];
                r.kernel
                    .dispatch(ctx, cmd, r.set, &r.push, [blocks * local, 1, 1]);
                crate::environment::record_mip_chain(ctx, cmd, &r.env);
            }
            GlossyPiece::Sums(ids) => {
                let t = &self.sums;
                let range = gpu::full_range(&t.image);
                let image = t.image.handle;
                gpu::image_barrier(ctx, cmd, image, range, prior, state::COMPUTE_WRITE);
                let push = SumsPush {
                    first: ids.start,
                    end: ids.end,
                    ..t.push
                };
                t.kernel
                    .dispatch(ctx, cmd, t.set, &push, [ids.len() as u32, 1, 1]);
                gpu::image_barrier(ctx, cmd, image, range, state::COMPUTE_WRITE, state::SAMPLED);
            }
            GlossyPiece::Taps(ids) => {
                let push = GlossyPush {
                    first: ids.start,
                    end: ids.end,
                    ..self.push
                };
                self.kernel
                    .dispatch(ctx, cmd, self.set, &push, [ids.len() as u32, 1, 1]);
            }
        }
    }
}

/// What one summed texel of glossy_sums.comp costs for all its indices, in units of `work()`'s
/// taps texel (a tap, or a light): calibrated on lavapipe, each piece timed alone in turns
/// (min of 9): 4.4-4.5 ns a summed texel against 6.1 ns (courtyard) to 7.7 ns (grace) a unit of
/// the 64² index's taps, so 0.59-0.72. At 0.4 (a calibration from before the taps read one MIP
/// level each) the AR session's first glossy slices, which hold the sums, took 5.0-7.8 ms where
/// the last took 2.4-2.9. A GPU that is bound by ALU rather than by fetches pays more per index:
/// the census (docs/phone) counts 82% of the glossy pass's ALU operations there, so its slices
/// holding the sums would run longer than the others.
const SUMS_ITERATION: f64 = 0.65;

/// Texels of the sums: one GLOSSY_SUMS_SIZE² cube, each texel summing every index.
const SUMS_TEXELS: u32 = 6 * config::GLOSSY_SUMS_SIZE.pow(2);

impl Destroy for FittedPath {
    unsafe fn destroy(self, ctx: &Context) {
        self.set.destroy(ctx);
        self.taps_sampler.destroy(ctx);
        self.sums.destroy(ctx);
        self.residual.destroy(ctx);
        self.caps.destroy(ctx);
        self.taps.destroy(ctx);
        self.kernel.destroy(ctx);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every step of either kind: weights summing to 1, the level itself at each index, the same
    /// weights from both sides of an index (no jump in roughness), and on a quadratic step any
    /// quadratic of the index reproduced exactly.
    #[test]
    fn level_weights_are_continuous_and_exact_on_levels() {
        let index_of = |r: f64| {
            (1..GLOSSY_INDICES)
                .find(|&i| (index_roughness(i) - r).abs() < 1e-12)
                .map_or(-1.0, f64::from)
        };
        // Every step t^blend, every one quadratic, and a mix.
        for quadratic in [0u32, !0, 0b0101_0110] {
            let lookup = SpecularLookup {
                mode: config::SPECULAR_FITTED,
                max_lod: 0.0,
                blend: 1.35,
                quadratic,
            };
            let f = |x: f64| 3.0 - 0.5 * x + 0.25 * x * x;
            for k in 0..=100 {
                let x = 1.0 + f64::from(config::GLOSSY_STEPS) * f64::from(k) / 100.0;
                let w = level_weights(roughness_at_index(x), &lookup);
                let sum: f64 = w.iter().map(|p| p.1).sum();
                assert!((sum - 1.0).abs() < 1e-12, "x {x}: weights {w:?}");
                let step = (x.floor() as u32).min(config::GLOSSY_STEPS);
                if lookup.is_quadratic(step) {
                    let q: f64 = w
                        .iter()
                        .filter(|p| p.1 != 0.0)
                        .map(|p| p.1 * f(index_of(p.0)))
                        .sum();
                    assert!((q - f(x)).abs() < 1e-9, "x {x}: {q} against {}", f(x));
                }
            }
            for i in 1..GLOSSY_INDICES {
                let x = f64::from(i);
                for side in [-1e-9, 0.0, 1e-9] {
                    let w = level_weights(roughness_at_index(x + side), &lookup);
                    let on: f64 = w.iter().filter(|p| index_of(p.0) == x).map(|p| p.1).sum();
                    assert!((on - 1.0).abs() < 1e-6, "index {i}{side:+e}: {w:?}");
                }
            }
        }
    }
}
