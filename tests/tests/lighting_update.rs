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
    if let Some(wide) = &l.ibl.specular_wide {
        out.push(environment::read_cube_level(ctx, wide, 0)?);
    }
    Ok(out)
}

/// The lighting prepared from scratch from `texels` (n² faces): `levels` of it, and how many of
/// those are the environment's own.
fn rebuild(
    ctx: &renderer::context::Context,
    n: usize,
    texels: &[[f32; 4]],
    desc: IblDesc,
) -> anyhow::Result<(Vec<Vec<[f32; 4]>>, usize)> {
    let source = EnvSource::Cube {
        size: n as u32,
        texels,
    };
    let (fresh, _) = render::prepare_lighting_from(ctx, source, None, desc)?;
    let out = levels(ctx, &fresh).map(|l| (l, fresh.env.levels() as usize));
    gpu::destroy(ctx, fresh);
    out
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
        let (rebuilt, _) = rebuild(ctx, n, &after, desc)?;
        Ok((updated, rebuilt))
    });
    for (i, (u, r)) in updated.iter().zip(&rebuilt).enumerate() {
        assert_eq!(u, r, "image {i} (environment levels, irradiance, specular levels) differs after a one-face update");
    }
    // And the update did change something.
    assert_ne!(updated[0][2 * n * n], before[2 * n * n]);
}

/// A live session's time-sliced update (`convolve::schedule`): after a face changes, a cycle of
/// slices over the unchanged environment ends bit-identical to the whole update; then nothing is
/// recorded. Prints the error of the lighting against the converged one after each frame (the
/// README's convergence table): `cargo test --release --test lighting_update -- --nocapture`.
#[test]
fn a_sliced_cycle_converges_to_the_whole_update() {
    let n = 32usize;
    let before: Vec<[f32; 4]> = vec![[0.2, 0.3, 0.4, 1.0]; 6 * n * n];
    // A sun-like spot on face 2 and a brighter face 0: every path of the update has work.
    let mut after = before.clone();
    for (i, t) in after.iter_mut().enumerate() {
        let (face, r) = (i / (n * n), i % (n * n));
        if face == 0 {
            *t = [0.9, 0.7, 0.5, 1.0];
        }
        if face == 2 && (r % n).abs_diff(n / 2) < 2 && (r / n).abs_diff(n / 2) < 2 {
            *t = [500.0, 450.0, 400.0, 1.0];
        }
    }
    let desc = IblDesc::default();
    let frames = renderer::convolve::schedule::SESSION_FRAMES;
    let cycles = with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting_from(
            ctx,
            EnvSource::Cube {
                size: n as u32,
                texels: &before,
            },
            None,
            desc,
        )?;
        let mut schedule = renderer::convolve::LightingSchedule::new(&lighting, frames);
        assert_eq!(schedule.slices().len(), frames);
        let mut ts = Timestamps::new(ctx, 8)?;
        // Two cycles, to `after` then back to `before`: the schedule's first cycle has its
        // irradiance whole in its first frame, the next ones in two halves. Frame 0 of each
        // carries the capture's change; each frame records one slice.
        let mut cycles = Vec::new();
        for texels in [&after, &before] {
            let staging = ctx.run_commands(|cmd| {
                environment::record_cube_from_texels(
                    ctx,
                    cmd,
                    &lighting.env,
                    texels,
                    Faces::ALL,
                    false,
                )
            })?;
            gpu::destroy(ctx, staging);
            let mut steps = Vec::new();
            for frame in 0..frames {
                let changed = if frame == 0 { Faces::ALL } else { Faces::NONE };
                ctx.run_commands(|cmd| {
                    ts.reset(ctx, cmd);
                    schedule.record(ctx, cmd, &lighting, changed, &mut ts);
                    Ok(())
                })?;
                steps.push(levels(ctx, &lighting)?);
            }
            let idle = ctx.run_commands(|cmd| {
                ts.reset(ctx, cmd);
                Ok(schedule.record(ctx, cmd, &lighting, Faces::NONE, &mut ts))
            })?;
            let (rebuilt, env_levels) = rebuild(ctx, n, texels, desc)?;
            cycles.push((steps, rebuilt, idle, env_levels));
        }
        gpu::destroy(ctx, ts);
        gpu::destroy(ctx, lighting);
        Ok(cycles)
    });
    for (steps, rebuilt, idle, _) in &cycles {
        assert_eq!(
            *idle, 0,
            "work recorded after the cycle, with nothing changed"
        );
        let last = steps.last().unwrap();
        for (i, (u, r)) in last.iter().zip(rebuilt).enumerate() {
            assert_eq!(
                u, r,
                "image {i} differs from the whole update after a full cycle"
            );
        }
    }
    // The error of the irradiance and of the specular levels against the converged ones.
    let rel = |a: &[Vec<[f32; 4]>], b: &[Vec<[f32; 4]>]| {
        let (mut d, mut t) = (0.0f64, 0.0f64);
        for (u, r) in a.iter().zip(b) {
            for (p, q) in u.iter().zip(r) {
                for c in 0..3 {
                    d += (p[c] as f64 - q[c] as f64).powi(2);
                    t += (q[c] as f64).powi(2);
                }
            }
        }
        (d / t.max(1e-30)).sqrt()
    };
    for (cycle, (steps, rebuilt, _, irradiance)) in cycles.iter().enumerate() {
        let irradiance = *irradiance;
        for (frame, step) in steps.iter().enumerate() {
            println!(
                "cycle {cycle}, after frame {frame}: irradiance rel RMS {:.4}, specular levels rel RMS {:.4}",
                rel(
                    &step[irradiance..=irradiance],
                    &rebuilt[irradiance..=irradiance]
                ),
                rel(&step[irradiance + 1..], &rebuilt[irradiance + 1..])
            );
        }
        // The first cycle's irradiance is its first slice's; a later one's its first two slices'
        // (the lights and half their residual's sum, then the other half and the compose).
        let done = usize::from(cycle > 0);
        if done > 0 {
            assert_ne!(steps[0][irradiance], rebuilt[irradiance]);
        }
        assert_eq!(steps[done][irradiance], rebuilt[irradiance]);
    }
}
