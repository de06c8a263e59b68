//! The seed's all-faces diffuse (section 2, Fig. 4): exact on an environment constant per face,
//! continuous across face edges, and close to float64 on real maps.

use arlight_tests::{probes, rel_err, with_gpu};
use glam::DVec3;
use renderer::context::Context;
use renderer::convolve::{self, Diffuse, Ibl, IblDesc};
use renderer::environment::{self, Environment};
use renderer::reference;

use renderer::environment::SIX_COLOURS as SIX;

fn six_colour_truth(n: DVec3) -> DVec3 {
    (0..6)
        .map(|f| {
            DVec3::from(SIX[f].map(f64::from))
                * reference::polygon_form_factor(n, &reference::cube_patch_corners(f, 1, 0, 0))
        })
        .sum()
}

/// Six-colour environment cube (16² faces) with its MIP chain and an IBL using `diffuse`.
fn six_colour_ibl(ctx: &Context, diffuse: Diffuse) -> anyhow::Result<(Environment, Ibl)> {
    let n = 16usize;
    let texels = environment::six_colour_texels(n);
    let env = Environment::new(ctx, n as u32)?;
    let ibl = Ibl::new(
        ctx,
        &env,
        IblDesc {
            diffuse,
            irradiance_size: 32,
            irradiance_source_size: 16,
            specular_size: 16,
            ..Default::default()
        },
    )?;
    let staging = ctx.run_commands(|cmd| {
        let staging = environment::record_cube_from_texels(
            ctx,
            cmd,
            &env,
            &texels,
            environment::Faces::ALL,
            true,
        )?;
        environment::record_mip_chain(ctx, cmd, &env);
        convolve::record_irradiance(ctx, cmd, &ibl);
        convolve::record_prefilter(ctx, cmd, &ibl);
        Ok(staging)
    })?;
    renderer::gpu::destroy(ctx, staging);
    Ok((env, ibl))
}

#[test]
fn allfaces_is_exact_on_the_six_colour_cube() {
    let mut dirs = reference::fibonacci_sphere(2000);
    for face in 0..6 {
        for (s, t) in [(0.5, 0.5), (0.0, 0.5), (0.0, 0.0), (0.999, 0.001)] {
            dirs.push(reference::cube_dir(face, s, t));
        }
    }
    let dir4: Vec<[f32; 4]> = dirs
        .iter()
        .map(|d| [d.x as f32, d.y as f32, d.z as f32, 0.0])
        .collect();
    let (direct, cube) = with_gpu(|ctx| {
        let (env, ibl) = six_colour_ibl(ctx, Diffuse::AllFaces { patches: 1 })?;
        let direct = convolve::allfaces_at(ctx, &env, 1, &dir4);
        let cube = convolve::probe(ctx, &env, &ibl, &probes(&dirs));
        renderer::gpu::destroy(ctx, ibl);
        renderer::gpu::destroy(ctx, env);
        Ok((direct?.0, cube?))
    });
    let mut worst_direct = 0.0f64;
    let mut worst_cube = 0.0f64;
    for (i, d) in dirs.iter().enumerate() {
        let truth = six_colour_truth(*d);
        let g = direct[i];
        worst_direct = worst_direct.max(rel_err(
            DVec3::new(g[0] as f64, g[1] as f64, g[2] as f64),
            truth,
        ));
        let c = cube[i].irradiance;
        worst_cube = worst_cube.max(rel_err(
            DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64),
            truth,
        ));
    }
    println!("six-colour cube, all-faces K=1: per direction max rel {worst_direct:.2e}; via the 32² irradiance cube {worst_cube:.2e}");
    // Per direction: f32 arithmetic only (the patch radiance is exact).
    assert!(
        worst_direct <= 1e-4,
        "all-faces per direction: {worst_direct}"
    );
    // Through the 32² cube: fp16 storage and bilinear interpolation between texel centres
    // (measured 5.7e-3).
    assert!(
        worst_cube <= 1e-2,
        "all-faces via the irradiance cube: {worst_cube}"
    );
}

#[test]
fn allfaces_is_seamless_where_mcguire_is_not() {
    let dirs = reference::cube_edge_pairs(1e-3);
    let jumps = |values: &[[f32; 4]]| -> f64 {
        reference::largest_jump(
            &values
                .iter()
                .map(|v| DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64))
                .collect::<Vec<_>>(),
        )
    };
    let dir4: Vec<[f32; 4]> = dirs
        .iter()
        .map(|d| [d.x as f32, d.y as f32, d.z as f32, 0.0])
        .collect();
    let direct = with_gpu(|ctx| {
        let (env, ibl) = six_colour_ibl(ctx, Diffuse::AllFaces { patches: 1 })?;
        let direct = convolve::allfaces_at(ctx, &env, 1, &dir4);
        renderer::gpu::destroy(ctx, ibl);
        renderer::gpu::destroy(ctx, env);
        Ok(direct?.0)
    });
    let allfaces_jump = jumps(&direct);
    // The truth's own change over 2e-3 rad, for scale.
    let truth: Vec<[f32; 4]> = dirs
        .iter()
        .map(|d| {
            let t = six_colour_truth(*d);
            [t.x as f32, t.y as f32, t.z as f32, 0.0]
        })
        .collect();
    let truth_jump = jumps(&truth);
    // McGuire's diffuse is the 1x1 level in the normal's direction: the face colour, a jump of
    // the full colour difference at every edge.
    let mcguire: Vec<[f32; 4]> = dirs
        .iter()
        .map(|d| {
            let f = reference::dir_to_cube(*d).0;
            [SIX[f][0], SIX[f][1], SIX[f][2], 0.0]
        })
        .collect();
    let mcguire_jump = jumps(&mcguire);
    println!("largest relative jump across face edges (2e-3 rad): all-faces {allfaces_jump:.2e}, truth {truth_jump:.2e}, McGuire-style lowest level {mcguire_jump:.2}");
    assert!(
        allfaces_jump < truth_jump + 1e-4,
        "all-faces jumps by {allfaces_jump} across an edge"
    );
    assert!(mcguire_jump > 0.5);
}
