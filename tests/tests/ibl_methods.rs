//! Every diffuse method on a real map (courtyard), against the float64 integral over every texel
//! of the full map: the bounds are the errors `arlight eval ibl` measures (docs/IBL_EVAL.md), with
//! margin. 1000 normals here; the evaluation uses 10 000.

use arlight_tests::{rel_err, rgb, with_gpu};
use glam::DVec3;
use renderer::convolve::{self, Diffuse, Ibl, IblDesc};
use renderer::envmap::load_equirect;
use renderer::{reference, render};

fn rms_and_max(got: &[DVec3], truth: &[DVec3]) -> (f64, f64) {
    let e: Vec<f64> = got
        .iter()
        .zip(truth)
        .map(|(g, t)| rel_err(*g, *t))
        .collect();
    (
        (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt(),
        e.iter().fold(0.0, |m, x| m.max(*x)),
    )
}

#[test]
fn diffuse_methods_on_a_real_map_stay_within_their_measured_errors() {
    let eq = load_equirect(&renderer::default_environment_path()).unwrap();
    let dirs = reference::fibonacci_sphere(1000);
    let truth = reference::irradiance_many(&eq, &dirs);
    let probes = arlight_tests::probes(&dirs);
    let d4: Vec<[f32; 4]> = dirs
        .iter()
        .map(|d| [d.x as f32, d.y as f32, d.z as f32, 0.0])
        .collect();
    // (name, diffuse method, rel RMS bound, max bound)
    let cases = [
        ("brute force 32²", Diffuse::BruteForce, 0.003, 0.02),
        (
            "all-faces K=16",
            Diffuse::AllFaces { patches: 16 },
            0.008,
            0.05,
        ),
        ("SH9", Diffuse::Sh9 { hanning: 0.0 }, 0.10, 0.45),
    ];
    let (results, mcguire, direct) = with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting(
            ctx,
            &eq,
            None,
            IblDesc {
                specular_size: 8,
                ..Default::default()
            },
        )?;
        let mut results = Vec::new();
        let mut mcguire = Vec::new();
        for (_, diffuse, _, _) in &cases {
            let ibl = Ibl::new(
                ctx,
                &lighting.env,
                IblDesc {
                    diffuse: *diffuse,
                    irradiance_source_size: 32,
                    specular_size: 8,
                    ..Default::default()
                },
            )?;
            ctx.run_commands(|cmd| {
                convolve::record_irradiance(ctx, cmd, &ibl);
                convolve::record_prefilter(ctx, cmd, &ibl);
                Ok(())
            })?;
            let p = convolve::probe(ctx, &lighting.env, &ibl, &probes);
            renderer::gpu::destroy(ctx, ibl);
            let p = p?;
            mcguire = p.iter().map(|v| rgb(v.mcguire_diffuse)).collect();
            results.push(p.iter().map(|v| rgb(v.irradiance)).collect::<Vec<_>>());
        }
        // All-faces per direction (no cube in between), at two patch resolutions: it must converge.
        let mut direct = Vec::new();
        for k in [8u32, 32] {
            let (v, _) = convolve::allfaces_at(ctx, &lighting.env, k, &d4)?;
            direct.push(v.iter().map(|x| rgb(*x)).collect::<Vec<_>>());
        }
        renderer::gpu::destroy(ctx, lighting);
        Ok((results, mcguire, direct))
    });
    for ((name, _, rms_bound, max_bound), got) in cases.iter().zip(&results) {
        let (rms, max) = rms_and_max(got, &truth);
        println!(
            "{name}: rel_rms {:.3}% max_rel {:.2}%",
            rms * 100.0,
            max * 100.0
        );
        assert!(
            rms <= *rms_bound && max <= *max_bound,
            "{name}: rms {rms} (≤ {rms_bound}), max {max} (≤ {max_bound})"
        );
    }
    let (rms8, _) = rms_and_max(&direct[0], &truth);
    let (rms32, max32) = rms_and_max(&direct[1], &truth);
    println!(
        "all-faces per direction: K=8 rel_rms {:.3}%, K=32 {:.3}% (max {:.2}%)",
        rms8 * 100.0,
        rms32 * 100.0,
        max32 * 100.0
    );
    assert!(
        rms32 < rms8 / 3.0 && rms32 < 0.003,
        "all-faces does not converge with K: {rms8} → {rms32}"
    );
    // McGuire et al. 2013's lowest-level lookup, the seed's baseline, is far off.
    let (rms_m, _) = rms_and_max(&mcguire, &truth);
    println!("McGuire 2013 (1×1 level): rel_rms {:.1}%", rms_m * 100.0);
    assert!(
        rms_m > 0.2,
        "McGuire's diffuse unexpectedly accurate: {rms_m}"
    );
}
