//! Dominant lights: the bright, compact part of an environment taken out as a few lights (flux,
//! mean direction, solid angle), each shaded as a uniform disc — a spherical cap — whose
//! clamped-cosine integral is exact, horizon clipping included; what is left is smooth enough for
//! a coarse sum. Float64 (this file, lab) first: the extraction and the cap irradiance that the
//! GPU passes will reproduce.

use crate::color::luminance;
use glam::DVec3;
use std::f64::consts::PI;

/// One light: `flux` is ∫ L dω over it (RGB), so a cap of solid angle Ω has radiance flux / Ω.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Unit direction towards its centre.
    pub dir: DVec3,
    /// Solid angle of the cap, in (0, 2π].
    pub solid_angle: f64,
    pub flux: DVec3,
}

impl Light {
    /// Its irradiance at normal `n` as the convolve stage stores it, E(n)/π. A light of no
    /// extent (a single texel's excess) is a point: flux · max(0, n·d) / π.
    pub fn irradiance(&self, n: DVec3) -> DVec3 {
        let cos_t = n.dot(self.dir);
        if self.solid_angle < 1e-12 {
            return self.flux * cos_t.max(0.0) / PI;
        }
        let radiance = self.flux / self.solid_angle;
        radiance * cap_cosine_integral(cos_t, self.solid_angle) / PI
    }
}

/// ∫ max(0, n·ω) dω over a spherical cap of solid angle `solid_angle` (at most a hemisphere)
/// whose centre is at cos θ = `cos_theta` from n: π sin²α cos θ while the cap is wholly above the
/// horizon, 0 wholly below, the exact horizon-clipped integral in between. One definition with
/// the shadow stage: π times shadow_reference::cap_cosine_integral_clipped for a sphere of radius
/// sin α at unit distance (the float64 twin of shadow.glsl's cap_cosine_clipped, which a GPU pass
/// will call for the lights too).
pub fn cap_cosine_integral(cos_theta: f64, solid_angle: f64) -> f64 {
    // 1 − cos α = Ω / 2π, and sin²α = (1 − cos α)(1 + cos α) without cancellation.
    // Below a hemisphere by 1e-6 in cos α: the sphere of the twin stays outside the origin.
    let one_minus_cos = (solid_angle / (2.0 * PI)).clamp(0.0, 1.0 - 1e-6);
    let sin_a = (one_minus_cos * (2.0 - one_minus_cos)).sqrt();
    let cos_t = cos_theta.clamp(-1.0, 1.0);
    let centre = DVec3::new((1.0 - cos_t * cos_t).sqrt(), cos_t, 0.0);
    PI * crate::shadow_reference::cap_cosine_integral_clipped(DVec3::ZERO, centre, sin_a)
}

/// How `extract` picks its lights.
#[derive(Clone, Copy, Debug)]
pub struct ExtractSettings {
    /// A texel is bright above this multiple of the map's mean luminance.
    pub threshold: f64,
    /// At most this many lights.
    pub max_lights: usize,
    /// Bright texels within this angle (radians) of a light's brightest texel join it.
    pub cluster_radius: f64,
    /// A light must carry at least this share of the map's flux (luminance).
    pub min_share: f64,
}

impl Default for ExtractSettings {
    fn default() -> Self {
        ExtractSettings {
            threshold: 16.0,
            max_lights: 8,
            cluster_radius: 5.0f64.to_radians(),
            min_share: 0.02,
        }
    }
}

pub use crate::reference::{texels, Texel};

/// E(n)/π of `texels` by direct summation (the brute force the residual takes).
pub fn sum_irradiance(texels: &[Texel], n: DVec3) -> DVec3 {
    let mut e = DVec3::ZERO;
    for t in texels {
        e += t.radiance * (n.dot(t.dir).max(0.0) * t.omega);
    }
    e / PI
}

/// Takes the dominant lights out of `texels` (changed in place into the residual): texels brighter
/// than `threshold` x the mean luminance are cut down to it (hue kept), the excess of those within
/// `cluster_radius` of the brightest one becomes a light — flux the excess's integral, direction
/// its luminance-weighted mean, solid angle the cap whose mean cosine to that direction matches
/// the excess's — and so on, brightest first. The residual plus the lights' flux is the map's flux
/// exactly, and where a light is wholly above the horizon its irradiance is the excess's exactly
/// (the clamped cosine is linear there and a cap's mean cosine is matched).
pub fn extract(texels: &mut [Texel], settings: &ExtractSettings) -> Vec<Light> {
    let total: f64 = texels.iter().map(|t| luminance(t.radiance) * t.omega).sum();
    let area: f64 = texels.iter().map(|t| t.omega).sum();
    if !(total > 0.0 && total.is_finite()) {
        return Vec::new();
    }
    let tau = settings.threshold * total / area;
    let cos_r = settings.cluster_radius.cos();
    let mut lights = Vec::new();
    let mut taken = vec![false; texels.len()];
    while lights.len() < settings.max_lights {
        let Some(peak) = (0..texels.len())
            .filter(|&i| !taken[i] && luminance(texels[i].radiance) > tau)
            .max_by(|&a, &b| {
                luminance(texels[a].radiance).total_cmp(&luminance(texels[b].radiance))
            })
        else {
            break;
        };
        let centre = texels[peak].dir;
        let (mut flux, mut m, mut w_sum) = (DVec3::ZERO, DVec3::ZERO, 0.0);
        let mut members = Vec::new();
        for (i, t) in texels.iter().enumerate() {
            let y = luminance(t.radiance);
            if !taken[i] && y > tau && t.dir.dot(centre) >= cos_r {
                let excess = t.radiance * (1.0 - tau / y);
                flux += excess * t.omega;
                let w = luminance(excess) * t.omega;
                m += t.dir * w;
                w_sum += w;
                members.push(i);
            }
        }
        if luminance(flux) < settings.min_share * total {
            break;
        }
        for &i in &members {
            taken[i] = true;
            let y = luminance(texels[i].radiance);
            texels[i].radiance *= tau / y;
        }
        let mean = m / w_sum;
        // A uniform cap of half-angle α has mean cosine (1 + cos α) / 2 to its centre, so
        // Ω = 2π (1 − cos α) = 4π (1 − |mean|).
        let solid_angle = (4.0 * PI * (1.0 - mean.length())).clamp(0.0, 2.0 * PI);
        lights.push(Light {
            dir: mean.normalize(),
            solid_angle,
            flux,
        });
    }
    lights
}

#[cfg(test)]
mod tests;
