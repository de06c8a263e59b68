//! Per-frame work follows the scene: with no changed face nothing is recorded; after one face
//! changes, updating only that face's MIP chain (then the convolutions) gives exactly what a full
//! rebuild gives.

use arlight_tests::with_gpu;
use renderer::convolve::IblDesc;
use renderer::environment::{self, Faces};
use renderer::gpu::{self, Timestamps};
use renderer::render::{self, EnvSource};

fn levels(
    ctx: &renderer::context::Context,
    l: &render::Lighting,
) -> anyhow::Result<Vec<Vec<[f32; 4]>>> {
    let mut out = Vec::new();
    for level in 0..l.env.levels() {
        out.push(environment::read_cube_level(ctx, &l.env.cube, level)?);
    }
    out.push(environment::read_cube_level(ctx, &l.ibl.irradiance, 0)?);
    for level in 0..l.ibl.specular.levels {
        out.push(environment::read_cube_level(ctx, &l.ibl.specular, level)?);
    }
    Ok(out)
}

#[test]
fn one_changed_face_updates_like_a_full_rebuild_and_none_records_nothing() {
    let n = 32usize;
    // A smooth environment, then face 2 (+Y) brightened.
    let before: Vec<[f32; 4]> = (0..6 * n * n)
        .map(|i| {
            let (face, r) = (i / (n * n), i % (n * n));
            let d = renderer::reference::cube_texel_dir(face, n, r % n, r / n);
            [
                (0.5 + 0.4 * d.x) as f32,
                (0.5 + 0.4 * d.y) as f32,
                (0.5 + 0.4 * d.z) as f32,
                1.0,
            ]
        })
        .collect();
    let mut after = before.clone();
    for t in &mut after[2 * n * n..3 * n * n] {
        t[0] *= 3.0;
        t[1] *= 2.0;
    }
    let desc = IblDesc {
        irradiance_source_size: 16,
        specular_size: 16,
        ..Default::default()
    };
    let (updated, rebuilt) = with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting_from(
            ctx,
            EnvSource::Cube {
                size: n as u32,
                texels: &before,
            },
            None,
            desc,
        )?;
        let mut ts = Timestamps::new(ctx, 8)?;
        let none = ctx.run_commands(|cmd| {
            Ok(render::record_lighting_update(
                ctx,
                cmd,
                &lighting,
                Faces::NONE,
                &mut ts,
            ))
        })?;
        assert_eq!(none, 0, "work recorded although no face changed");
        let staging = ctx.run_commands(|cmd| {
            ts.reset(ctx, cmd);
            let s = environment::record_cube_from_texels(
                ctx,
                cmd,
                &lighting.env,
                &after,
                Faces(1 << 2),
                false,
            )?;
            render::record_lighting_update(ctx, cmd, &lighting, Faces(1 << 2), &mut ts);
            Ok(s)
        })?;
        gpu::destroy(ctx, staging);
        gpu::destroy(ctx, ts);
        let updated = levels(ctx, &lighting)?;
        gpu::destroy(ctx, lighting);
        let (fresh, _) = render::prepare_lighting_from(
            ctx,
            EnvSource::Cube {
                size: n as u32,
                texels: &after,
            },
            None,
            desc,
        )?;
        let rebuilt = levels(ctx, &fresh)?;
        gpu::destroy(ctx, fresh);
        Ok((updated, rebuilt))
    });
    for (i, (u, r)) in updated.iter().zip(&rebuilt).enumerate() {
        assert_eq!(u, r, "image {i} (environment levels, irradiance, specular levels) differs after a one-face update");
    }
    // And the update did change something.
    assert_ne!(updated[0][2 * n * n], before[2 * n * n]);
}
