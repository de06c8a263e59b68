//! The split-sum environment BRDF (Karis 2013) in float64, and the tables the convolve stage
//! uploads once from it and the split sum's fitted correction (`reference` re-exports the float64
//! part beside the other float64 truths).

use super::split_sum::SplitSumFit;
use crate::context::Context;
use crate::gpu::{self, state, Image, ImageDesc};
use anyhow::Result;
use ash::vk;
use glam::DVec3;
use std::f64::consts::PI;

/// GGX / Trowbridge-Reitz normal distribution D(h) = α² / (π·((n·h)²(α² − 1) + 1)²), α the
/// linear roughness (perceptual roughness squared).
pub fn ggx_d(n_dot_h: f64, alpha: f64) -> f64 {
    let a2 = alpha * alpha;
    let d = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0;
    a2 / (PI * d * d)
}

/// Height-correlated Smith visibility for GGX, V = G₂ / (4·(n·l)(n·v)) (Heitz 2014, eq. 99):
/// V = 0.5 / (n·l·√((n·v)²(1 − α²) + α²) + n·v·√((n·l)²(1 − α²) + α²)).
pub fn smith_ggx_correlated_v(n_dot_v: f64, n_dot_l: f64, alpha: f64) -> f64 {
    let a2 = alpha * alpha;
    let gv = n_dot_l * (n_dot_v * n_dot_v * (1.0 - a2) + a2).sqrt();
    let gl = n_dot_v * (n_dot_l * n_dot_l * (1.0 - a2) + a2).sqrt();
    0.5 / (gv + gl)
}

/// Point `i` of the `n`-point Hammersley set: (i/n, radical inverse of i in base 2).
fn hammersley(i: usize, n: usize) -> (f64, f64) {
    let bits = (i as u32).reverse_bits();
    (i as f64 / n as f64, bits as f64 / 4_294_967_296.0)
}

/// Karis 2013 ("Real Shading in Unreal Engine 4") split-sum environment BRDF: the scale A and bias
/// B of F0 with ∫ f_spec(l, v)·(n·l) dl ≈ F0·A + B, for GGX with height-correlated Smith
/// visibility, α = perceptual_roughness², Schlick Fresnel (F90 = 1). Monte Carlo with `samples`
/// Hammersley points importance-sampling the GGX half vector: pdf(l) = D·(n·h)/(4·(v·h)), so each
/// sample contributes V·4·(n·l)·(v·h)/(n·h), split by (1 − Fc) and Fc with Fc = (1 − v·h)⁵.
/// `n_dot_v` in (0, 1].
pub fn dfg_split_sum(n_dot_v: f64, perceptual_roughness: f64, samples: usize) -> (f64, f64) {
    let alpha = perceptual_roughness * perceptual_roughness;
    // n = +Z, v in the xz plane.
    let v = DVec3::new((1.0 - n_dot_v * n_dot_v).max(0.0).sqrt(), 0.0, n_dot_v);
    let (mut a, mut b) = (0.0, 0.0);
    for i in 0..samples {
        let (u1, u2) = hammersley(i, samples);
        // Inverse CDF of D(h)·(n·h) in cos²θ (Karis 2013, ImportanceSampleGGX).
        let phi = 2.0 * PI * u1;
        let cos_t = ((1.0 - u2) / (1.0 + (alpha * alpha - 1.0) * u2)).sqrt();
        let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
        let h = DVec3::new(sin_t * phi.cos(), sin_t * phi.sin(), cos_t);
        let v_dot_h = v.dot(h);
        let l = 2.0 * v_dot_h * h - v;
        let (n_dot_l, n_dot_h) = (l.z, h.z);
        if n_dot_l > 0.0 && v_dot_h > 0.0 {
            let weight =
                smith_ggx_correlated_v(n_dot_v, n_dot_l, alpha) * 4.0 * n_dot_l * v_dot_h / n_dot_h;
            let fc = (1.0 - v_dot_h).powi(5);
            a += (1.0 - fc) * weight;
            b += fc * weight;
        }
    }
    (a / samples as f64, b / samples as f64)
}

/// The split-sum DFG table, `size`×`size`: entry `j * size + i` holds (A, B) at
/// n·v = (i + 0.5)/size and perceptual roughness (j + 0.5)/size (texel centres, as a shader
/// sampling at (n·v, roughness) sees them). Rows are computed on all cores.
pub fn dfg_lut(size: usize, samples: usize) -> Vec<[f32; 2]> {
    let rows: Vec<usize> = (0..size).collect();
    use rayon::prelude::*;
    rows.par_chunks(1)
        .flat_map_iter(|chunk| {
            let mut out = Vec::with_capacity(chunk.len() * size);
            for &j in chunk {
                let roughness = (j as f64 + 0.5) / size as f64;
                for i in 0..size {
                    let n_dot_v = (i as f64 + 0.5) / size as f64;
                    let (a, b) = dfg_split_sum(n_dot_v, roughness, samples);
                    out.push([a as f32, b as f32]);
                }
            }
            out
        })
        .collect()
}

/// The split-sum tables shading reads at (n·v, roughness), both `size`×`size` at the texel centres
/// of `dfg_lut`: R16G16B16A16_SFLOAT (A, B) from `dfg_lut` with `samples` and the lookup
/// correction (f, s) of `fit`; and R16_SFLOAT the irradiance weight w of `fit`.
pub fn upload(ctx: &Context, size: u32, samples: u32, fit: &SplitSumFit) -> Result<(Image, Image)> {
    let lut = dfg_lut(size as usize, samples as usize);
    let centre = |i: usize| (i as f64 + 0.5) / size as f64;
    let correction: Vec<(f64, f64, f64)> = (0..lut.len())
        .map(|k| fit.at(centre(k % size as usize), centre(k / size as usize)))
        .collect();
    let to_half = |x: f32| half::f16::from_f32(x).to_bits();
    let dfg: Vec<u16> = lut
        .iter()
        .zip(&correction)
        .flat_map(|(ab, &(f, s, _))| [ab[0], ab[1], f as f32, s as f32].map(to_half))
        .collect();
    let weight: Vec<u16> = correction.iter().map(|c| to_half(c.2 as f32)).collect();
    let dfg = gpu::guard(
        ctx,
        upload_table(
            ctx,
            "dfg table",
            vk::Format::R16G16B16A16_SFLOAT,
            size,
            &dfg,
        )?,
    );
    let weight = upload_table(
        ctx,
        "split-sum irradiance weight",
        vk::Format::R16_SFLOAT,
        size,
        &weight,
    )?;
    Ok((dfg.keep(), weight))
}

/// A `size`² sampled image of `format` holding `halves`, left SHADER_READ_ONLY_OPTIMAL.
fn upload_table(
    ctx: &Context,
    name: &str,
    format: vk::Format,
    size: u32,
    halves: &[u16],
) -> Result<Image> {
    let usage = vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST;
    let desc = ImageDesc::new_2d(name, format, size, size, usage);
    let image = gpu::guard(ctx, gpu::create_image(ctx, &desc)?);
    let bytes: Vec<u8> = halves.iter().flat_map(|h| h.to_le_bytes()).collect();
    // Freed when this returns, on every path (run_commands waits for the GPU).
    let mut staging = gpu::guard(ctx, None);
    ctx.run_commands(|cmd| {
        *staging = Some(gpu::record_upload_image(ctx, cmd, &image, &bytes)?);
        let range = gpu::full_range(&image);
        let (from, to) = (state::TRANSFER_DST, state::SAMPLED);
        gpu::image_barrier(ctx, cmd, image.handle, range, from, to);
        Ok(())
    })?;
    Ok(image.keep())
}
