//! Convolve stage, glossy: the fitted few-tap levels (the default) and the GGX-prefiltered chain
//! they replace, each read through the forward pass's own lookup (probe_ibl.comp → ibl.glsl),
//! against the float64 GGX lobe integral over the full map; and the split-sum DFG table against
//! its float64 definition.

use arlight_tests::{rel_err, rgb, with_gpu};
use glam::DVec3;
use renderer::convolve::{self, Glossy, IblDesc, Probe, SplitSum};
use renderer::envmap::load_equirect;
use renderer::{reference, render};

/// (rel_rms, max_rel) of the glossy lookup of `desc` against the float64 GGX lobe integral at
/// `dirs`, for each of `roughs`, grouped as `groups` says (index into the returned list).
fn glossy_errors(
    eq: &renderer::envmap::Equirect,
    desc: IblDesc,
    dirs: &[DVec3],
    roughs: &[(f64, usize)],
    groups: usize,
) -> Vec<(f64, f64)> {
    let mut probes = Vec::new();
    for d in dirs {
        for &(r, _) in roughs {
            probes.push(Probe {
                n_roughness: [d.x as f32, d.y as f32, d.z as f32, r as f32],
                v_metallic: [d.x as f32, d.y as f32, d.z as f32, 1.0],
                base_color: [1.0; 4],
            });
        }
    }
    let got = with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting(ctx, eq, None, desc)?;
        let r = convolve::probe(ctx, &lighting.env, &lighting.ibl, &probes);
        renderer::gpu::destroy(ctx, lighting);
        r
    });
    let mut acc = vec![(0.0f64, 0.0f64, 0usize); groups];
    let mut k = 0;
    for d in dirs {
        for &(r, g) in roughs {
            let want = reference::prefiltered_ggx(eq, *d, r);
            let e = rel_err(rgb(got[k].prefiltered), want);
            acc[g] = (acc[g].0 + e * e, acc[g].1.max(e), acc[g].2 + 1);
            k += 1;
        }
    }
    acc.iter()
        .map(|&(s2, worst, n)| ((s2 / n as f64).sqrt(), worst))
        .collect()
}

#[test]
fn fitted_glossy_levels_match_float64() {
    let eq = load_equirect(&renderer::default_environment_path()).unwrap();
    let dirs = reference::fibonacci_sphere(24);
    // The goal's range, 0.2 ... 1: on the fitted indices' roughness (0.2 * 5^((i-1)/10)) and
    // between them, in three bands.
    let roughs: Vec<(f64, usize)> = [0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
        .iter()
        .map(|&r| {
            (
                r,
                if r < 0.35 {
                    0
                } else if r < 0.65 {
                    1
                } else {
                    2
                },
            )
        })
        .collect();
    let e = glossy_errors(&eq, IblDesc::default(), &dirs, &roughs, 3);
    for (band, (rms, worst)) in ["0.2-0.3", "0.4-0.6", "0.7-1"].iter().zip(&e) {
        println!(
            "fitted glossy, roughness {band}: rel_rms {:.2}% max_rel {:.2}%",
            rms * 100.0,
            worst * 100.0
        );
    }
    // Measured (courtyard, 24 directions): 2.27% RMS (worst 6.6%) at 0.2-0.3, 1.63% (4.8%) at
    // 0.4-0.6, 1.00% (3.6%) at 0.7-1; the chain in the same places is 10-17% at 0.2-0.3 (below).
    // With the wide levels at 16² and every step a two-level blend: 2.27% (6.6%), 1.18% (4.0%),
    // 1.27% (4.5%); the quadratic steps from 0.447 on pass on more of this textured map's level
    // errors at 0.5-0.6 and take the studio's there from 1.56% to 0.64% (docs/IBL_EVAL.md).
    // Before the lights were added as their pieces and the cap table integrated exactly: 3.43%
    // (16.9%), 1.09% (3.5%), 1.27% (4.5%). At 0.2-0.3 the taps over the textured residual are
    // what is left. The bounds are #13's 2% where a band meets it on this map.
    let bounds = [(0.03, 0.09), (0.02, 0.06), (0.013, 0.05)];
    for (i, (&(rms, worst), (b_rms, b_worst))) in e.iter().zip(bounds).enumerate() {
        assert!(
            rms < b_rms && worst < b_worst,
            "band {i}: rms {rms}, max {worst}"
        );
    }
}

/// The lookup between two fitted levels (glossy.glsl's ibl_prefiltered) is its float64 twin's
/// weights (`glossy::level_weights`) over the levels the same lookup reads at their own
/// roughness: the shipped table's quadratic steps and its t^blend steps, at a quarter, half and
/// three quarters of each.
#[test]
fn between_level_lookup_is_its_twins_weights() {
    use renderer::convolve::glossy::{self, GlossyTable, GLOSSY_INDICES};
    let eq = load_equirect(&renderer::default_environment_path()).unwrap();
    let dirs = reference::fibonacci_sphere(16);
    let lookup = GlossyTable::shipped().lookup();
    let steps = GLOSSY_INDICES - 2;
    let quadratic = (1..=steps).filter(|&i| lookup.is_quadratic(i)).count();
    assert!(
        quadratic > 0 && quadratic < steps as usize,
        "the shipped table has both blends (quadratic steps {:#b})",
        lookup.quadratic
    );
    let nodes: Vec<f64> = (1..GLOSSY_INDICES).map(glossy::index_roughness).collect();
    let between: Vec<f64> = (1..=steps)
        .flat_map(|i| [0.25, 0.5, 0.75].map(|t| glossy::roughness_at_index(f64::from(i) + t)))
        .collect();
    let roughs: Vec<f64> = nodes.iter().chain(&between).copied().collect();
    let mut probes = Vec::new();
    for d in &dirs {
        for &r in &roughs {
            probes.push(Probe {
                n_roughness: [d.x as f32, d.y as f32, d.z as f32, r as f32],
                v_metallic: [d.x as f32, d.y as f32, d.z as f32, 1.0],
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
    let mut worst = (0.0f64, 0.0);
    for (k, _) in dirs.iter().enumerate() {
        let row = &got[k * roughs.len()..(k + 1) * roughs.len()];
        let level = |r: f64| {
            let i = nodes.iter().position(|n| (n - r).abs() < 1e-9).unwrap();
            rgb(row[i].prefiltered)
        };
        for (j, &r) in between.iter().enumerate() {
            let want: DVec3 = glossy::level_weights(r, &lookup)
                .iter()
                .filter(|(_, w)| *w != 0.0)
                .map(|&(lr, w)| level(lr) * w)
                .sum();
            let e = rel_err(rgb(row[nodes.len() + j].prefiltered), want);
            if e > worst.0 {
                worst = (e, r);
            }
        }
    }
    println!(
        "between-level lookup against its twin's weights: worst {:.3}% (roughness {:.3})",
        worst.0 * 100.0,
        worst.1
    );
    // fp32 weights against float64 ones over fp16 levels read at the same place.
    assert!(
        worst.0 < 1e-3,
        "worst {:e} at roughness {}",
        worst.0,
        worst.1
    );
}

#[test]
fn prefiltered_chain_still_matches_float64() {
    let eq = load_equirect(&renderer::default_environment_path()).unwrap();
    let dirs = reference::fibonacci_sphere(24);
    // On the chain's levels (roughness m/5) and between them (the trilinear blend of two lobes).
    let roughs: Vec<(f64, usize)> = [0.2, 0.4, 0.6, 0.8, 1.0, 0.1, 0.3, 0.5, 0.7, 0.9]
        .iter()
        .enumerate()
        .map(|(i, &r)| (r, usize::from(i >= 5)))
        .collect();
    let desc = IblDesc {
        glossy: Glossy::Prefiltered,
        ..IblDesc::default()
    };
    let e = glossy_errors(&eq, desc, &dirs, &roughs, 2);
    let ((rms_on, worst_on), (rms_between, worst_between)) = (e[0], e[1]);
    println!(
        "prefiltered chain on levels: rel_rms {:.2}% max_rel {:.2}%; between levels: rel_rms {:.2}% max_rel {:.2}%",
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
    let fit = renderer::convolve::split_sum::SplitSumFit::shipped();
    for (g, &(nv, r)) in got.iter().zip(&checks) {
        let (a, b) = reference::dfg_split_sum(nv, r, 8192);
        let (ea, eb) = ((g.dfg[0] as f64 - a).abs(), (g.dfg[1] as f64 - b).abs());
        // The split sum's correction as the shader reads it (f, s beside A, B; the irradiance
        // weight from its own table) against the table's own bilinear interpolation of its nodes.
        let (f, s, w) = fit.at(nv, r);
        let got_fsw = [g.dfg[2], g.dfg[3], g.specular[3]].map(f64::from);
        println!(
            "n.v {nv} roughness {r}: GPU ({:.4}, {:.4}) float64 ({a:.4}, {b:.4}); (f, s, w) GPU {got_fsw:.3?}, table ({f:.3}, {s:.3}, {w:.3})",
            g.dfg[0], g.dfg[1]
        );
        // 64² table, bilinear: interpolation error of a smooth function plus fp16 storage.
        assert!(
            ea < 0.01 && eb < 0.01,
            "DFG at n.v {nv}, roughness {r}: |ΔA| {ea}, |ΔB| {eb}"
        );
        // The texture's texels sample the node table and the filter interpolates them again: equal
        // inside a cell, a texel's width of blur across the node lines; plus fp16.
        let worst = (got_fsw[0] - f)
            .abs()
            .max((got_fsw[1] - s).abs())
            .max((got_fsw[2] - w).abs());
        assert!(
            worst < 0.01,
            "split-sum correction at n.v {nv}, roughness {r}: GPU {got_fsw:?}, table ({f}, {s}, {w})"
        );
    }
}

/// The split sum as the pass evaluates it (ibl_split_sum_radiance: the prefiltered cube at the
/// fitted lookup mixed with the irradiance by the fitted weight, times F0·A + B from the GPU DFG
/// table, here for a white metal, F0 = 1) against the float64 GGX lobe integral at (n, v,
/// roughness): the error of the whole single-scattering specular approximation, grazing views
/// included, with the fitted correction and with Filament's lookup (mix(r, n, alpha²), no
/// irradiance).
#[test]
fn split_sum_against_the_full_ggx_lobe() {
    let eq = load_equirect(&renderer::default_environment_path()).unwrap();
    // 12 normals, a view 30° and 70° off each in a plane through n, roughness 0.4, 0.6, 0.8 (the
    // views `arlight fit split-sum` checks every map at).
    let cases = reference::split_sum_fit::test_views();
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
    for (name, m) in [("Filament's lookup", before), ("fitted correction", after)] {
        println!(
            "split sum vs full GGX lobe (white metal, roughness 0.4-0.8), {name}: 30° {:.1}%, 70° {:.1}%, all {:.1}% RMS, max {:.1}%",
            m.0 * 100.0,
            m.1 * 100.0,
            m.2 * 100.0,
            m.3 * 100.0
        );
    }
    // Measured on the courtyard map (lavapipe): Filament's lookup 17.5% / 61.9% RMS at 30° / 70°
    // (45.5% over all, worst 201%); the fitted correction 5.7% / 17.2% (12.8%, worst 48.4%), the
    // (f, s) lookup alone before it 11.7% / 27.3%. Issue #13's goals: 10% / 25%.
    assert!(
        before.2 < 0.6 && before.3 < 2.5,
        "uncorrected split sum: {before:?}"
    );
    assert!(
        after.0 < 0.08 && after.1 < 0.22 && after.3 < 0.6,
        "fitted split sum: {after:?}"
    );
    assert!(
        after.2 < 0.4 * before.2,
        "the fit must cut the error: {before:?} → {after:?}"
    );
}
