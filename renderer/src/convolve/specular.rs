//! The glossy half of the convolve stage: how the specular levels are computed (the fitted
//! few-tap filter of `glossy.rs`, or the brute-force chain kept as its baseline), how shading
//! reads them, and their recording.

use super::glossy::GlossyPiece;
use super::*;

pub(super) enum SpecularDispatch {
    /// Per level of the chain, how it is computed.
    Chain(Vec<SpecularLevel>),
    Fitted(Box<FittedPath>, SpecularLookup),
}

pub(super) enum SpecularLevel {
    Sampled(vk::DescriptorSet, PrefilterPush),
    BruteForce(Convolution),
}

/// Perceptual roughness from which a specular level is a brute-force sum rather than importance
/// sampled: the lobe is then wide enough (alpha >= 0.09) for a source level of <= 64^2 texels.
pub const BRUTE_FORCE_MIN_ROUGHNESS: f32 = 0.3;

/// Face size of the source level for a GGX lobe of `alpha` (=roughness^2): texels at most a fifth
/// of the lobe's width (~alpha radians), and never coarser than `min_size`: even the widest lobe
/// (alpha = 1 is the clamped cosine) needs the irradiance's source resolution, or small bright
/// sources near its horizon are misweighted (12% error from an 8^2 source on the courtyard map).
pub(super) fn ggx_source_size(alpha: f32, min_size: u32, env_size: u32) -> u32 {
    let wanted = (5.0 * std::f32::consts::FRAC_PI_2 / alpha).ceil() as u32;
    wanted.next_power_of_two().max(min_size).min(env_size)
}

impl Ibl {
    /// A barrier on the specular outputs: the narrow cubes, and the fitted layout's wide ones.
    fn barrier_specular(
        &self,
        ctx: &Context,
        cmd: vk::CommandBuffer,
        from: state::State,
        to: state::State,
    ) {
        for image in std::iter::once(&self.specular).chain(&self.specular_wide) {
            gpu::image_barrier(ctx, cmd, image.handle, gpu::full_range(image), from, to);
        }
    }

    /// The view shading binds as `specular_wide` (the chain's own cube when it has none).
    pub fn specular_wide_view(&self) -> vk::ImageView {
        self.specular_wide.as_ref().unwrap_or(&self.specular).view
    }

    /// How shading reads the specular cubes (glossy.glsl).
    pub fn specular_lookup(&self) -> SpecularLookup {
        match &self.specular_dispatch {
            SpecularDispatch::Fitted(_, lookup) => *lookup,
            SpecularDispatch::Chain(_) => SpecularLookup {
                mode: shaders::config::SPECULAR_CHAIN,
                max_lod: (self.desc.specular_levels - 1) as f32,
                blend: 1.0,
                quadratic: 0,
            },
        }
    }

    /// Replaces the fitted filter's taps and lookup (what `arlight fit glossy` tries); an error
    /// for the chain. The GPU must not be using this Ibl.
    pub fn set_glossy_table(&mut self, table: &GlossyTable) -> Result<()> {
        match &mut self.specular_dispatch {
            SpecularDispatch::Fitted(path, lookup) => {
                path.set_taps(table)?;
                *lookup = table.lookup();
                Ok(())
            }
            SpecularDispatch::Chain(_) => bail!("the GGX prefiltered chain has no tap table"),
        }
    }
}

impl Destroy for SpecularDispatch {
    unsafe fn destroy(self, ctx: &Context) {
        match self {
            SpecularDispatch::Chain(levels) => levels.destroy(ctx),
            SpecularDispatch::Fitted(path, _) => path.destroy(ctx),
        }
    }
}

impl Destroy for SpecularLevel {
    unsafe fn destroy(self, ctx: &Context) {
        match self {
            SpecularLevel::Sampled(set, _) => set.destroy(ctx),
            SpecularLevel::BruteForce(c) => c.destroy(ctx),
        }
    }
}

/// Records the GGX prefiltering of every specular level. Expects `env` sampled; leaves the
/// specular cube SHADER_READ_ONLY_OPTIMAL.
pub fn record_prefilter(ctx: &Context, cmd: vk::CommandBuffer, ibl: &Ibl) {
    // Every texel is rewritten: discarded, after the last frame's reads.
    ibl.barrier_specular(ctx, cmd, state::REWRITE, state::COMPUTE_WRITE);
    let levels = match &ibl.specular_dispatch {
        SpecularDispatch::Fitted(path, _) => {
            path.record(ctx, cmd);
            &[][..]
        }
        SpecularDispatch::Chain(levels) => &levels[..],
    };
    for level in levels {
        match level {
            SpecularLevel::Sampled(set, push) => {
                let n = push.dst_size;
                ibl.prefilter_kernel
                    .dispatch(ctx, cmd, *set, push, [n, n, 6]);
            }
            SpecularLevel::BruteForce(c) => {
                let n = c.push.dst_size;
                ibl.convolve_kernel
                    .dispatch(ctx, cmd, c.set, &c.push, [n, n, 6]);
            }
        }
    }
    ibl.barrier_specular(ctx, cmd, state::COMPUTE_WRITE, state::SAMPLED);
}

/// Records `pieces` of the fitted glossy update (a time slice, `convolve::schedule`): its output
/// cubes stay as they are outside the pieces' texels, so they go from SAMPLED to written and back
/// rather than from UNDEFINED. The cubes and the sums are sampled from `Ibl::new` on (cleared
/// black); the residual is written by its own piece before any taps piece. Nothing for the chain.
pub(super) fn record_glossy_pieces(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    ibl: &Ibl,
    pieces: &[GlossyPiece],
) {
    let SpecularDispatch::Fitted(path, _) = &ibl.specular_dispatch else {
        return;
    };
    ibl.barrier_specular(ctx, cmd, state::SAMPLED, state::COMPUTE_WRITE);
    for piece in pieces {
        path.record_piece(ctx, cmd, piece, state::SAMPLED);
    }
    ibl.barrier_specular(ctx, cmd, state::COMPUTE_WRITE, state::SAMPLED);
}
