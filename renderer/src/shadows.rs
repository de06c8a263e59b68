//! The seed's one-sphere shadow factor (supplemental §1.2, eqs. 3–4) as the GPU evaluates it:
//! `shaders-glsl/shadow.glsl`, shared by the forward pass and the `shadow_probe.comp` harness that
//! [`probe_shadow`] runs (float64 twins in `shadow_reference`).

use crate::context::Context;
use crate::gpu;
use crate::shaders;
use anyhow::Result;

/// One query of the `shadow_probe.comp` harness.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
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
#[derive(Clone, Copy, Debug, Default)]
pub struct ShadowResult {
    /// Evaluated in fp32.
    pub fp32: [f32; 4],
    /// Evaluated in an fp16 emulation of mediump: inputs and every intermediate rounded to the
    /// nearest fp16 (overflow to infinity).
    pub fp16: [f32; 4],
}

/// Runs `shadow_probe.comp` on `queries`, one invocation each.
pub fn probe_shadow(ctx: &Context, queries: &[ShadowQuery]) -> Result<Vec<ShadowResult>> {
    let push: [u32; 1] = [queries.len() as u32];
    gpu::run_queries(
        ctx,
        shaders::SHADOW_PROBE_COMP,
        "shadow_probe",
        &[],
        queries,
        &push,
    )
}
