//! The offline side of the fitted glossy filter (`convolve::glossy`): the tap pattern of one GGX
//! lobe, built in float64, and the parameters `arlight fit glossy` searches.
//!
//! The lobe of the prefilter around r (n = v = r) weighs light from angle θ off r by
//! w(θ) = D(cos(θ/2)) cos θ per steradian, 0 past the horizon. The pattern cuts the hemisphere
//! into a centre cap of radius `core` times the lobe's median angle and four rings whose bounds
//! grow geometrically from there to 90°; each cell is one tap (the rings of 8, 8, 8 and 7 taps,
//! alternate rings turned by half a tap) at the cell's lobe-weighted mean angle, weighing the
//! cell's share of the lobe, read from the MIP level whose texel has the cell's solid angle times
//! `footprint`. A cell sees a box average where the lobe varies: the fit picks `core` and
//! `footprint` per level against the float64 lobe on real maps, through the GPU's own sampling.

use crate::convolve::dfg::ggx_d;
use crate::convolve::glossy::FittedLevel;
use crate::shaders::config::GLOSSY_TAPS;
use std::f64::consts::{FRAC_PI_2, PI};

/// Taps per ring, outwards; with the centre tap, GLOSSY_TAPS in all.
pub const RINGS: [usize; 4] = [8, 8, 8, 7];
const _: () = assert!(1 + 8 + 8 + 8 + 7 == GLOSSY_TAPS as usize);

/// The tail radius of the narrow levels, in median angles.
pub const TAIL_MEDIANS: f64 = 1.5;

/// The tail radius (in median angles) of index `i`: the narrow levels', or 0 for the wide ones
/// (glossy_taps.comp sums those whole).
pub fn tail_medians(i: u32) -> f64 {
    if i < crate::shaders::config::GLOSSY_FIRST_SUM {
        TAIL_MEDIANS
    } else {
        0.0
    }
}

/// Half-width of the tail's edge: about one texel of the 16² residual it is summed over.
pub const TAIL_EDGE: f64 = 0.1;

/// Steps of the numerical integrals over θ in [0, π/2].
const STEPS: usize = 1 << 14;

/// w(θ) sin θ: the lobe's weight per unit θ (the 2π of the azimuth left out).
fn radial_weight(theta: f64, alpha: f64) -> f64 {
    ggx_d((0.5 * theta).cos(), alpha) * theta.cos() * theta.sin()
}

/// ∫ over [a, b] of f(θ) by the midpoint rule on the shared grid's resolution.
fn integrate(a: f64, b: f64, f: impl Fn(f64) -> f64) -> f64 {
    let n = ((b - a) / FRAC_PI_2 * STEPS as f64).ceil().max(16.0) as usize;
    let h = (b - a) / n as f64;
    (0..n).map(|k| f(a + (k as f64 + 0.5) * h)).sum::<f64>() * h
}

/// The angle off r within which half the lobe's weight lies.
pub fn median_angle(alpha: f64) -> f64 {
    let h = FRAC_PI_2 / STEPS as f64;
    let w: Vec<f64> = (0..STEPS)
        .map(|k| radial_weight((k as f64 + 0.5) * h, alpha))
        .collect();
    let total: f64 = w.iter().sum();
    let mut acc = 0.0;
    for (k, x) in w.iter().enumerate() {
        acc += x;
        if acc >= 0.5 * total {
            return (k as f64 + 1.0) * h;
        }
    }
    FRAC_PI_2
}

/// The GLOSSY_TAPS taps of the lobe at perceptual `roughness` (see the module's doc): the centre
/// cell holds the share `core` of the lobe, each ring an equal share of the rest.
pub fn pattern(roughness: f64, core: f64, footprint: f64) -> Vec<[f32; 4]> {
    pattern_within(roughness, core, footprint, None)
}

/// The tail of a narrow level: beyond `radius` (smooth over ±`edge`), summed by glossy_sums.comp.
#[derive(Clone, Copy, Debug)]
pub struct Tail {
    pub radius: f64,
    pub edge: f64,
}

/// 1 - smoothstep(radius - edge, radius + edge, θ): how much of the lobe at θ the taps cover.
fn core_mask(theta: f64, tail: Option<Tail>) -> f64 {
    let Some(t) = tail else { return 1.0 };
    let x = ((theta - (t.radius - t.edge)) / (2.0 * t.edge)).clamp(0.0, 1.0);
    1.0 - x * x * (3.0 - 2.0 * x)
}

/// The taps of the lobe's core (all of it without a tail); their weights sum to its share.
pub fn pattern_within(
    roughness: f64,
    core: f64,
    footprint: f64,
    tail: Option<Tail>,
) -> Vec<[f32; 4]> {
    let alpha = (roughness * roughness).max(1e-4);
    let radial_weight = |t: f64| radial_weight(t, alpha) * core_mask(t, tail);
    let quantile_angle = |q: f64| quantile_within(alpha, q, tail);
    let outer = tail.map_or(FRAC_PI_2, |t| (t.radius + t.edge).min(FRAC_PI_2));
    let core = core.clamp(0.01, 0.5);
    let b0 = quantile_angle(core).min(0.9 * outer);
    let bounds: Vec<f64> = (0..=RINGS.len())
        .map(|j| b0 * (outer / b0).powf(j as f64 / RINGS.len() as f64))
        .collect();
    let b1 = bounds[0];
    let total = integrate(0.0, FRAC_PI_2, |t| self::radial_weight(t, alpha));
    // One tap: its angle, azimuth, cell solid angle and weight.
    let tap = |theta: f64, phi: f64, omega: f64, weight: f64| {
        // A tap's box must not reach past the lobe's horizon: there the lobe is 0, and a coarse
        // read would average in whatever lies beyond (measured: 1.5-2x too bright on night's
        // dark ground at roughness 1).
        let horizon = FRAC_PI_2 - theta;
        let lod = 0.5 * (omega * footprint).min(PI * horizon * horizon).log2() - 1.0;
        let s = theta.sin();
        [
            (s * phi.cos()) as f32,
            (s * phi.sin()) as f32,
            lod as f32,
            weight as f32,
        ]
    };
    let mut taps = Vec::with_capacity(GLOSSY_TAPS as usize);
    let centre = integrate(0.0, b1, radial_weight) / total;
    taps.push(tap(0.0, 0.0, 2.0 * PI * (1.0 - b1.cos()), centre));
    for (j, &n) in RINGS.iter().enumerate() {
        let (a, b) = (bounds[j], bounds[j + 1]);
        let weight = integrate(a, b, radial_weight);
        let theta = integrate(a, b, |t| t * radial_weight(t)) / weight.max(1e-300);
        let omega = 2.0 * PI * (a.cos() - b.cos()) / n as f64;
        for k in 0..n {
            let phi = 2.0 * PI * (k as f64 + 0.5 * (j % 2) as f64) / n as f64;
            taps.push(tap(theta, phi, omega, weight / total / n as f64));
        }
    }
    // The weights sum to the core's share up to the integrals' rounding: make it exact.
    let share = (integrate(0.0, FRAC_PI_2, radial_weight) / total) as f32;
    let sum: f32 = taps.iter().map(|t| t[3]).sum();
    for t in &mut taps {
        t[3] *= share / sum;
    }
    taps
}

/// `quantile_angle` of the lobe's core.
fn quantile_within(alpha: f64, q: f64, tail: Option<Tail>) -> f64 {
    let h = FRAC_PI_2 / STEPS as f64;
    let w: Vec<f64> = (0..STEPS)
        .map(|k| {
            let t = (k as f64 + 0.5) * h;
            radial_weight(t, alpha) * core_mask(t, tail)
        })
        .collect();
    let total: f64 = w.iter().sum();
    let mut acc = 0.0;
    for (k, x) in w.iter().enumerate() {
        acc += x;
        if acc >= q * total {
            return (k as f64 + 1.0) * h;
        }
    }
    FRAC_PI_2
}

/// The lobe's mean over a cap (radius, and its centre's distance from n, both in steps of half a
/// median angle), per steradian of the cap and over the lobe's whole integral: ∫cap w dω /
/// (Ω_cap ∫ w dω), so a light adds flux x this; smooth in the radius down to a point (radius 0:
/// w(d) / ∫ w). GLOSSY_CAP_RHO x GLOSSY_CAP_D entries, radius-major. Integrated over θ (the angle
/// off n) across the cap's span, each circle of θ taking the exact arc of it inside the cap:
/// a cap far out in the tail spans a few of the lobe's equal-weight rings only, so counting
/// points on rings (as before) put up to 2.7x the lobe's weight on a studio's softboxes seen
/// from a dark direction at roughness 0.2.
pub fn cap_table(alpha: f64, median: f64) -> Vec<f32> {
    use crate::shaders::config::{GLOSSY_CAP_D, GLOSSY_CAP_RHO};
    use rayon::prelude::*;
    const STEPS_CAP: usize = 4096;
    let norm = 2.0 * PI * integrate(0.0, FRAC_PI_2, |t| radial_weight(t, alpha));
    let entries: Vec<(usize, usize)> = (0..GLOSSY_CAP_RHO as usize)
        .flat_map(|j| (0..GLOSSY_CAP_D as usize).map(move |k| (j, k)))
        .collect();
    entries
        .par_iter()
        .map(|&(j, k)| {
            let rho = 0.5 * median * j as f64;
            // Past pi the grid's distance (the wide levels') is no place on the sphere: the
            // antipode's entry, which glossy_taps.comp never reads.
            let d = (0.5 * median * k as f64).min(PI);
            if j == 0 {
                let w = if d < FRAC_PI_2 {
                    ggx_d((0.5 * d).cos(), alpha) * d.cos()
                } else {
                    0.0
                };
                return (w / norm) as f32;
            }
            let (lo, hi) = ((d - rho).max(0.0), (d + rho).min(FRAC_PI_2));
            if hi <= lo {
                return 0.0;
            }
            let h = (hi - lo) / STEPS_CAP as f64;
            let (cos_rho, (sin_d, cos_d)) = (rho.cos(), d.sin_cos());
            let inside: f64 = (0..STEPS_CAP)
                .map(|q| {
                    let theta = lo + (q as f64 + 0.5) * h;
                    let (st, ct) = theta.sin_cos();
                    // The arc of the circle θ inside the cap: cos φ0 = (cos ρ − cos θ cos d) /
                    // (sin θ sin d); the whole circle where it lies within the cap.
                    let arc = if theta + d <= rho {
                        2.0 * PI
                    } else {
                        let c = (cos_rho - ct * cos_d) / (st * sin_d).max(1e-300);
                        2.0 * c.clamp(-1.0, 1.0).acos()
                    };
                    radial_weight(theta, alpha) * arc
                })
                .sum::<f64>()
                * h;
            (inside / (2.0 * PI * (1.0 - cos_rho) * norm)) as f32
        })
        .collect()
}

/// A fitted level with the pattern of (`core`, `footprint`) and no error measured yet.
/// Narrow levels (`tail_radius` > 0, in median angles) leave the lobe beyond that to the tail sum.
pub fn level(roughness: f64, core: f64, footprint: f64, tail_radius: f64) -> FittedLevel {
    let alpha = (roughness * roughness).max(1e-4);
    let caps = cap_table(alpha, median_angle(alpha));
    level_with_caps(roughness, core, footprint, tail_radius, caps)
}

/// `level` with its cap table already made (it depends on the roughness alone).
pub fn level_with_caps(
    roughness: f64,
    core: f64,
    footprint: f64,
    tail_radius: f64,
    caps: Vec<f32>,
) -> FittedLevel {
    let alpha = (roughness * roughness).max(1e-4);
    let norm = 2.0 * PI * integrate(0.0, FRAC_PI_2, |t| radial_weight(t, alpha));
    let median = median_angle(alpha);
    let tail = (tail_radius > 0.0).then_some(Tail {
        radius: tail_radius * median,
        edge: TAIL_EDGE,
    });
    let taps = pattern_within(roughness, core, footprint, tail);
    let share: f64 = taps.iter().map(|t| f64::from(t[3])).sum();
    FittedLevel {
        roughness,
        alpha,
        inv_norm: 1.0 / norm,
        median,
        caps,
        core_share: share,
        tail_radius: tail.map_or(0.0, |t| t.radius),
        tail_edge: tail.map_or(0.0, |t| t.edge),
        core,
        footprint,
        taps,
        rms_mean: None,
        rms_worst: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The pattern's taps reproduce the lobe's own moments: weights sum to 1 and the mean cosine
    /// of the taps is the lobe's, within the cells' quadrature (a few % for the widest lobe).
    #[test]
    fn pattern_holds_the_lobe() {
        for r in [0.2, 0.4, 0.7, 1.0] {
            let alpha = r * r;
            let taps = pattern(r, 0.1, 1.0);
            assert_eq!(taps.len(), GLOSSY_TAPS as usize);
            let sum: f64 = taps.iter().map(|t| f64::from(t[3])).sum();
            assert!((sum - 1.0).abs() < 1e-6, "r {r}: weights sum to {sum}");
            let total = integrate(0.0, FRAC_PI_2, |t| radial_weight(t, alpha));
            let mean_cos = integrate(0.0, FRAC_PI_2, |t| t.cos() * radial_weight(t, alpha)) / total;
            let got: f64 = taps
                .iter()
                .map(|t| {
                    let s2 = f64::from(t[0]).powi(2) + f64::from(t[1]).powi(2);
                    f64::from(t[3]) * (1.0 - s2).max(0.0).sqrt()
                })
                .sum();
            assert!(
                (got - mean_cos).abs() < 0.03,
                "r {r}: mean cosine {got}, lobe {mean_cos}"
            );
        }
    }

    /// Between two fitted levels, the lobes alone (no map): the L1 distance of the lookup's
    /// weighted levels from the GGX lobe at that roughness, for the two blends glossy.glsl has.
    /// Measured: the quadratic blend 0.16-0.64% between every pair of levels from index 2 on,
    /// t^1.35 1.5-3.8% (what the fit's between-level errors on the maps follow where the levels'
    /// own errors are small).
    #[test]
    fn quadratic_blend_meets_the_lobe_between_levels() {
        use crate::convolve::glossy::{
            index_roughness, level_weights, roughness_at_index, SpecularLookup,
        };
        use crate::shaders::config::{GLOSSY_STEPS, SPECULAR_FITTED};
        let lobe = |alpha: f64| {
            let total = integrate(0.0, FRAC_PI_2, |t| radial_weight(t, alpha));
            move |t: f64| radial_weight(t, alpha) / total
        };
        let l1 = |roughness: f64, quadratic: u32| {
            let lookup = SpecularLookup {
                mode: SPECULAR_FITTED,
                max_lod: 0.0,
                blend: 1.35,
                quadratic,
            };
            let want = lobe(roughness * roughness);
            let parts: Vec<_> = level_weights(roughness, &lookup)
                .iter()
                .filter(|p| p.1 != 0.0)
                .map(|&(r, w)| (lobe(r * r), w))
                .collect();
            integrate(0.0, FRAC_PI_2, |t| {
                (want(t) - parts.iter().map(|(k, w)| w * k(t)).sum::<f64>()).abs()
            })
        };
        let (mut quad, mut lin) = ((f64::MAX, 0.0f64), (f64::MAX, 0.0f64));
        for i in 2..=GLOSSY_STEPS {
            for t in [0.25, 0.5, 0.75] {
                let r = roughness_at_index(f64::from(i) + t);
                assert!(r > index_roughness(i) && r < index_roughness(i + 1));
                let (q, l) = (l1(r, !0), l1(r, 0));
                quad = (quad.0.min(q), quad.1.max(q));
                lin = (lin.0.min(l), lin.1.max(l));
                assert!(q < 0.4 * l, "roughness {r}: quadratic {q}, t^blend {l}");
            }
        }
        println!(
            "lobe L1 between levels: quadratic {:.2}-{:.2}%, t^1.35 {:.2}-{:.2}%",
            quad.0 * 100.0,
            quad.1 * 100.0,
            lin.0 * 100.0,
            lin.1 * 100.0
        );
        assert!(quad.1 < 0.01, "quadratic blend up to {}", quad.1);
    }

    /// The median angle grows with alpha and stays below the horizon; the narrowest level's lobe
    /// is a few degrees wide (GGX in l: the half vector's angle is half the light's).
    #[test]
    fn median_angle_grows() {
        let m: Vec<f64> = [0.2, 0.4, 0.7, 1.0]
            .iter()
            .map(|r: &f64| median_angle(r * r))
            .collect();
        assert!(m.windows(2).all(|w| w[0] < w[1]), "{m:?}");
        assert!(m[0] > 0.03 && m[0] < 0.15, "{m:?}");
        assert!(m[3] < FRAC_PI_2, "{m:?}");
    }

    /// The cap table against the lobe summed over each cap directly (a fine grid over the cap:
    /// rings of equal area x 512 azimuths). Caps clear of the lobe's peak (the near edge a
    /// median angle or more from n: a light seen from a dark direction; 256 rings): counting
    /// points on the lobe's rings instead, the table was 0 for some of these and 1.3x for others
    /// at roughness 0.2 (a studio's softboxes 2.7x too bright there). Caps at the peak, n inside
    /// them or within a median angle (what glossy_taps.comp reads the table for; 2048 rings).
    /// Measured: within 0.003% and 0.007% of the direct sums.
    #[test]
    fn cap_table_matches_a_direct_sum_over_the_cap() {
        use crate::shaders::config::{GLOSSY_CAP_D, GLOSSY_CAP_RHO};
        use glam::DVec3;
        let lobe = |n: DVec3, l: DVec3, alpha: f64| {
            let c = n.dot(l);
            if c > 0.0 {
                ggx_d((0.5 + 0.5 * c).sqrt(), alpha) * c
            } else {
                0.0
            }
        };
        let mut worst = [0.0f64; 2];
        for roughness in [0.2, 0.3, 0.6, 1.0] {
            let alpha: f64 = roughness * roughness;
            let (median, norm) = (
                median_angle(alpha),
                1.0 / level(roughness, 0.2, 0.3, 0.0).inv_norm,
            );
            let table = cap_table(alpha, median);
            for j in (1..GLOSSY_CAP_RHO as usize).step_by(3) {
                for k in (0..GLOSSY_CAP_D as usize).step_by(2) {
                    let (rho, d) = (0.5 * median * j as f64, 0.5 * median * k as f64);
                    if d + rho > FRAC_PI_2 {
                        continue;
                    }
                    let near = d - rho < median;
                    let c = DVec3::new(d.sin(), 0.0, d.cos());
                    let (t, b) = (DVec3::new(d.cos(), 0.0, -d.sin()), DVec3::Y);
                    let (rings, azimuths) = (if near { 2048 } else { 256 }, 512);
                    let mut sum = 0.0;
                    for q in 0..rings {
                        let ct = 1.0 - (1.0 - rho.cos()) * (q as f64 + 0.5) / rings as f64;
                        let st = (1.0 - ct * ct).sqrt();
                        for a in 0..azimuths {
                            let phi = 2.0 * PI * (a as f64 + 0.5) / azimuths as f64;
                            let l = c * ct + (t * phi.cos() + b * phi.sin()) * st;
                            sum += lobe(DVec3::Z, l, alpha);
                        }
                    }
                    let want = sum / (rings * azimuths) as f64 / norm;
                    let got = f64::from(table[j * GLOSSY_CAP_D as usize + k]);
                    let e = (got - want).abs() / want;
                    assert!(
                        e < 1e-3,
                        "roughness {roughness}, rho {j}, d {k}: table {got:e}, direct {want:e}"
                    );
                    let w = &mut worst[usize::from(near)];
                    *w = w.max(e);
                }
            }
        }
        println!(
            "cap table against the direct sum: worst {:.3}% clear of the peak, {:.3}% at it",
            worst[0] * 100.0,
            worst[1] * 100.0
        );
    }
}
