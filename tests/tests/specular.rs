//! Convolve stage, glossy: the GGX-prefiltered cube, read through the forward pass's own lookup
//! (probe_ibl.comp → ibl.glsl), against the float64 GGX lobe integral over the full map; and the
//! split-sum DFG table against its float64 definition.

use arlight_tests::{rel_err, with_gpu};
use glam::DVec3;
use renderer::convolve::{self, IblDesc, Probe};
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

/// The split sum as the pass evaluates it (GPU prefiltered radiance times F0·A + B from the GPU DFG
/// table, here for a white metal, F0 = 1) against the float64 GGX lobe integral at (n, v,
/// roughness): the error of the whole single-scattering specular approximation, grazing views
/// included.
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
        .map(|(n, v, r)| {
            // ibl.glsl's ibl_specular_dir: the mirror direction pulled towards n by alpha².
            let r: f64 = *r;
            let f = (r * r) * (r * r);
            let refl = (2.0 * n.dot(*v) * *n - *v)
                .normalize()
                .lerp(*n, f)
                .normalize();
            // n_roughness carries the lookup direction: the prefiltered lookup happens there.
            Probe {
                n_roughness: [refl.x as f32, refl.y as f32, refl.z as f32, r as f32],
                v_metallic: [v.x as f32, v.y as f32, v.z as f32, 1.0],
                base_color: [1.0; 4],
            }
        })
        .collect();
    // The DFG lookup needs n.v: a second probe set with the true normal.
    let dfg_probes: Vec<Probe> = cases
        .iter()
        .map(|(n, v, r)| Probe {
            n_roughness: [n.x as f32, n.y as f32, n.z as f32, *r as f32],
            v_metallic: [v.x as f32, v.y as f32, v.z as f32, 1.0],
            base_color: [1.0; 4],
        })
        .collect();
    let (got, dfg) = with_gpu(|ctx| {
        let (lighting, _) = render::prepare_lighting(ctx, &eq, None, IblDesc::default())?;
        let a = convolve::probe(ctx, &lighting.env, &lighting.ibl, &probes);
        let b = convolve::probe(ctx, &lighting.env, &lighting.ibl, &dfg_probes);
        renderer::gpu::destroy(ctx, lighting);
        Ok((a?, b?))
    });
    let (mut sum2, mut worst) = (0.0, 0.0f64);
    let mut by_angle = [(0.0, 0.0, 0.0f64); 2]; // 30°, 70°: (sum of squares, count, max)
    for (i, (n, v, r)) in cases.iter().enumerate() {
        let truth = reference::ggx_lobe_integral(&eq, *n, *v, *r, DVec3::ONE);
        let p = got[i].prefiltered;
        let ab = dfg[i].dfg;
        let split = DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64) * (ab[0] + ab[1]) as f64;
        let e = rel_err(split, truth);
        let k = usize::from(n.dot(*v) < 0.5);
        by_angle[k].0 += e * e;
        by_angle[k].1 += 1.0;
        by_angle[k].2 = by_angle[k].2.max(e);
        sum2 += e * e;
        worst = worst.max(e);
    }
    let rms = (sum2 / cases.len() as f64).sqrt();
    for (k, angle) in ["30°", "70°"].iter().enumerate() {
        let (s2, n, m) = by_angle[k];
        println!(
            "split sum vs full GGX lobe, view {angle} off the normal: rel_rms {:.1}% max {:.1}%",
            (s2 / n).sqrt() * 100.0,
            m * 100.0
        );
    }
    println!(
        "split sum vs full GGX lobe (white metal, roughness 0.4-0.8): rel_rms {:.1}% max {:.1}%",
        rms * 100.0,
        worst * 100.0
    );
    // Measured on the courtyard map: 47% RMS, worst 209% at 70° views; the split sum's known
    // weakness (the lobe stretches at grazing views and n = v = r is assumed when prefiltering).
    assert!(
        rms < 0.6 && worst < 2.5,
        "split sum: rms {rms}, max {worst}"
    );
}
