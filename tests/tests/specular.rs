//! Convolve stage, glossy: the GGX-prefiltered cube, read through the forward pass's own lookup
//! (probe_ibl.comp → ibl.glsl), against the float64 GGX lobe integral over the full map; and the
//! split-sum DFG table against its float64 definition.

use arlight_tests::{rel_err, rgb, with_gpu};
use glam::DVec3;
use renderer::convolve::{self, IblDesc, Probe, SplitSum};
use renderer::envmap::load_equirect;
use renderer::{reference, render};

#[test]
fn prefiltered_levels_match_float64() {
    let eq = load_equirect(&renderer::default_environment_path()).unwrap();
    let dirs = reference::fibonacci_sphere(24);
    // On the levels (roughness m/5) and between them (the trilinear blend of two lobes).
    let on_levels = [0.2, 0.4, 0.6, 0.8, 1.0];
    let between = [0.1, 0.3, 0.5, 0.7, 0.9];
    let roughs: Vec<f64> = on_levels.iter().chain(&between).copied().collect();
    let mut probes = Vec::new();
    for d in &dirs {
        for &r in &roughs {
            let (n, v) = (
                [d.x as f32, d.y as f32, d.z as f32, r as f32],
                [d.x as f32, d.y as f32, d.z as f32, 1.0],
            );
            probes.push(Probe {
                n_roughness: n,
                v_metallic: v,
                base_color: [1.0; 4],
            });
        }
    }
    let got = with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting(ctx, &eq, None, IblDesc::default())?;
        let r = convolve::probe(ctx, &lighting.env, &lighting.ibl, &probes);
        renderer::gpu::destroy(ctx, lighting);
        r
    });
    let (mut worst_on, mut worst_between, mut sum2_on, mut n_on) = (0.0f64, 0.0f64, 0.0, 0);
    let (mut sum2_between, mut n_between) = (0.0, 0);
    let mut k = 0;
    for d in &dirs {
        for &r in &roughs {
            let want = reference::prefiltered_ggx(&eq, *d, r);
            let g = got[k].prefiltered;
            let e = rel_err(DVec3::new(g[0] as f64, g[1] as f64, g[2] as f64), want);
            if on_levels.contains(&r) {
                worst_on = worst_on.max(e);
                sum2_on += e * e;
                n_on += 1;
            } else {
                worst_between = worst_between.max(e);
                sum2_between += e * e;
                n_between += 1;
            }
            k += 1;
        }
    }
    let rms_on = (sum2_on / n_on as f64).sqrt();
    let rms_between = (sum2_between / n_between as f64).sqrt();
    println!(
        "prefiltered on levels: rel_rms {:.2}% max_rel {:.2}%; between levels: rel_rms {:.2}% max_rel {:.2}%",
        rms_on * 100.0,
        worst_on * 100.0,
        rms_between * 100.0,
        worst_between * 100.0
    );
    // Measured (courtyard, 24 directions): on levels 4.1% RMS, worst 19% at roughness 1 (4² faces);
    // between levels the trilinear blend of two lobes is the split sum's known weak point, worst
    // next to the sun at roughness 0.1 (a 0.6° lobe blended from the 128² mirror level).
    assert!(
        rms_on < 0.05 && worst_on < 0.25,
        "on levels: rms {rms_on}, max {worst_on}"
    );
    assert!(
        rms_between < 0.5 && worst_between < 3.0,
        "between levels: rms {rms_between}, max {worst_between}"
    );
}

#[test]
fn dfg_table_matches_float64() {
    let desc = IblDesc::default();
    let checks: Vec<(f64, f64)> = [
        (0.05, 0.1),
        (0.3, 0.3),
        (0.5, 0.5),
        (0.9, 0.2),
        (0.7, 0.9),
        (0.99, 0.99),
    ]
    .to_vec();
    let probes: Vec<Probe> = checks
        .iter()
        .map(|&(nv, r)| {
            // n = +Z, v in the xz plane with n.v = nv.
            let v = [((1.0 - nv * nv) as f32).sqrt(), 0.0, nv as f32, 0.0];
            Probe {
                n_roughness: [0.0, 0.0, 1.0, r as f32],
                v_metallic: v,
                base_color: [1.0; 4],
            }
        })
        .collect();
    let eq = renderer::envmap::Equirect::constant(64, 32, [1.0; 3]);
    let got = with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting(
            ctx,
            &eq,
            Some(16),
            IblDesc {
                specular_size: 16,
                ..desc
            },
        )?;
        let r = convolve::probe(ctx, &lighting.env, &lighting.ibl, &probes);
        renderer::gpu::destroy(ctx, lighting);
        r
    });
    for (g, &(nv, r)) in got.iter().zip(&checks) {
        let (a, b) = reference::dfg_split_sum(nv, r, 8192);
        let (ea, eb) = ((g.dfg[0] as f64 - a).abs(), (g.dfg[1] as f64 - b).abs());
        println!(
            "n.v {nv} roughness {r}: GPU ({:.4}, {:.4}) float64 ({a:.4}, {b:.4})",
            g.dfg[0], g.dfg[1]
        );
        // 64² table, bilinear: interpolation error of a smooth function plus fp16 storage.
        assert!(
            ea < 0.01 && eb < 0.01,
            "DFG at n.v {nv}, roughness {r}: |ΔA| {ea}, |ΔB| {eb}"
        );
    }
}

/// The split sum as the pass evaluates it (ibl_specular_lookup's prefiltered radiance times F0·A + B
/// from the GPU DFG table, here for a white metal, F0 = 1) against the float64 GGX lobe integral at
/// (n, v, roughness): the error of the whole single-scattering specular approximation, grazing
/// views included, with the fitted lookup and with Filament's (mix(r, n, alpha²)).
#[test]
fn split_sum_against_the_full_ggx_lobe() {
    let eq = load_equirect(&renderer::default_environment_path()).unwrap();
    let normals = reference::fibonacci_sphere(12);
    let mut cases = Vec::new();
    for n in &normals {
        // A view 30° and 70° off the normal, in a plane through n.
        let t = n
            .cross(if n.y.abs() < 0.9 { DVec3::Y } else { DVec3::X })
            .normalize();
        for angle in [30f64, 70.0] {
            let v = (*n * angle.to_radians().cos() + t * angle.to_radians().sin()).normalize();
            for r in [0.4, 0.6, 0.8] {
                cases.push((*n, v, r));
            }
        }
    }
    let probes: Vec<Probe> = cases
        .iter()
        .map(|(n, v, r)| Probe {
            n_roughness: [n.x as f32, n.y as f32, n.z as f32, *r as f32],
            v_metallic: [v.x as f32, v.y as f32, v.z as f32, 1.0],
            base_color: [1.0; 4],
        })
        .collect();
    let truth: Vec<DVec3> = cases
        .iter()
        .map(|(n, v, r)| reference::ggx_lobe_integral(&eq, *n, *v, *r, DVec3::ONE))
        .collect();
    let results = with_gpu(|ctx| {
        let mut out = Vec::new();
        for split_sum in [SplitSum::Uncorrected, SplitSum::Fitted] {
            let desc = IblDesc {
                split_sum,
                ..Default::default()
            };
            let (lighting, _) = render::prepare_lighting(ctx, &eq, None, desc)?;
            let r = convolve::probe(ctx, &lighting.env, &lighting.ibl, &probes);
            renderer::gpu::destroy(ctx, lighting);
            out.push(r?);
        }
        Ok(out)
    });
    // (rel_rms at 30°, at 70°, over all, max) of each lookup.
    let measure = |got: &[renderer::convolve::ProbeResult]| {
        let mut by_angle = [(0.0, 0.0); 2];
        let (mut sum2, mut worst) = (0.0, 0.0f64);
        for (i, (n, v, _)) in cases.iter().enumerate() {
            let ab = got[i].dfg;
            let split = rgb(got[i].specular) * (ab[0] + ab[1]) as f64;
            let e = rel_err(split, truth[i]);
            let k = usize::from(n.dot(*v) < 0.5);
            by_angle[k].0 += e * e;
            by_angle[k].1 += 1.0;
            sum2 += e * e;
            worst = worst.max(e);
        }
        let rms = |(s2, n): (f64, f64)| (s2 / n).sqrt();
        (
            rms(by_angle[0]),
            rms(by_angle[1]),
            (sum2 / cases.len() as f64).sqrt(),
            worst,
        )
    };
    let before = measure(&results[0]);
    let after = measure(&results[1]);
    for (name, m) in [("Filament's lookup", before), ("fitted lookup", after)] {
        println!(
            "split sum vs full GGX lobe (white metal, roughness 0.4-0.8), {name}: 30° {:.1}%, 70° {:.1}%, all {:.1}% RMS, max {:.1}%",
            m.0 * 100.0,
            m.1 * 100.0,
            m.2 * 100.0,
            m.3 * 100.0
        );
    }
    // Measured on the courtyard map: Filament's lookup 17.7% / 62.7% RMS at 30° / 70° (46% over
    // all, worst 207%); the fitted lookup 12.7% / 28.2% (21.9%, worst 62%).
    assert!(
        before.2 < 0.6 && before.3 < 2.5,
        "uncorrected split sum: {before:?}"
    );
    assert!(
        after.0 < 0.14 && after.1 < 0.31 && after.3 < 0.7,
        "fitted split sum: {after:?}"
    );
    assert!(
        after.2 < 0.55 * before.2,
        "the fit must cut the error: {before:?} → {after:?}"
    );
}
