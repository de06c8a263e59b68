//! Dominant lights: the bright, compact part of an environment taken out as a few lights (flux,
//! mean direction, solid angle), each shaded as a uniform disc — a spherical cap — whose
//! clamped-cosine integral is exact, horizon clipping included; what is left is smooth enough for
//! a coarse sum. Float64 (this file, lab): `extract` on any texels, and `extract_blocks`, the twin
//! of the convolve stage's GPU passes (`Diffuse::Lights`, dominant_lights.comp), step for step.

use crate::color::luminance;
use crate::directions;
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
    PI * crate::convolve::reference::cap_cosine_integral_clipped(DVec3::ZERO, centre, sin_a)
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

pub use crate::convolve::reference::{texels, Texel};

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

impl From<crate::convolve::LightSettings> for ExtractSettings {
    fn from(s: crate::convolve::LightSettings) -> Self {
        ExtractSettings {
            threshold: s.threshold as f64,
            max_lights: s.max_lights as usize,
            cluster_radius: (s.cluster_radius_deg as f64).to_radians(),
            min_share: s.min_share as f64,
        }
    }
}

/// What `extract_blocks` leaves: the lights, the residual radiance at `residual_size`² faces, and
/// the residual's projection on the SH bands 0-2 and 4 (`sh`, radiance coefficients).
#[derive(Clone, Debug)]
pub struct BlockSplit {
    pub lights: Vec<Light>,
    pub residual: Vec<DVec3>,
    pub residual_size: usize,
    pub sh: [DVec3; 18],
    /// The lights' pieces (lights.glsl): each block a light took, as a cap of its own (its
    /// excess's flux, mean direction and spread), light by light in block order, and how many
    /// each light has (0: its pieces would pass MAX_LIGHT_PIECES, so none are listed).
    pub pieces: Vec<Light>,
    pub piece_counts: Vec<usize>,
    /// Per block (residual texel, face-major): 0, or 1 + the light that took its excess.
    pub owner: Vec<usize>,
    /// The brightness threshold (luminance) above which a texel's excess is a light's.
    pub tau: f64,
}

/// Bands 0-2 and 4 at unit `d`, lights.glsl's `light_sh_basis` order.
fn sh18(d: DVec3) -> [f64; 18] {
    let (a, b) = (
        crate::convolve::sh::sh9_basis(d),
        crate::convolve::sh::sh_band4_basis(d),
    );
    std::array::from_fn(|k| if k < 9 { a[k] } else { b[k - 9] })
}

/// Â_l/π of coefficient k of `sh18`.
fn sh18_factor(k: usize) -> f64 {
    match k {
        0 => 1.0,
        1..=3 => 2.0 / 3.0,
        4..=8 => 0.25,
        _ => crate::convolve::sh::A4_OVER_PI,
    }
}

impl BlockSplit {
    /// E(n)/π as the GPU method computes it, without its cube's interpolation: the smooth part
    /// through each band's clamped-cosine factor, the rest of the residual summed texel by
    /// texel (exact solid angles, as convolve_cube.comp), the lights' exact cap integrals.
    pub fn irradiance(&self, n: DVec3) -> DVec3 {
        let r = self.residual_size;
        let y = sh18(n);
        let mut e = DVec3::ZERO;
        for (k, (c, yk)) in self.sh.iter().zip(y).enumerate() {
            e += *c * (sh18_factor(k) * yk);
        }
        let mut rest = DVec3::ZERO;
        for (k, l) in self.residual.iter().enumerate() {
            let (face, i, j) = (k / (r * r), k % r, (k / r) % r);
            let d = directions::cube_texel_dir(face, r, i, j);
            let yd = sh18(d);
            let smooth: DVec3 = (0..18).map(|m| self.sh[m] * yd[m]).sum();
            rest +=
                (*l - smooth) * (n.dot(d).max(0.0) * directions::cube_texel_solid_angle(r, i, j));
        }
        e + rest / PI + self.lights.iter().map(|l| l.irradiance(n)).sum::<DVec3>()
    }
}

/// One block of `extract_blocks`: the texels under one residual texel.
#[derive(Clone, Copy, Default)]
struct Block {
    clamped: DVec3,
    omega: f64,
    excess: DVec3,
    peak: f64,
    peak_dir: DVec3,
    moment: DVec3,
    weight: f64,
    centroid: DVec3,
}

/// The float64 twin of dominant_lights.comp, on the `n`² cube level `texels` (6·n² radiances,
/// face-major, row-major). Each residual texel's block of (n / residual_size)² texels: texels
/// above τ = threshold × the mean luminance are cut down to τ (hue kept) and their excess
/// recorded (flux, luminance-weighted direction sum, brightest texel). Then, brightest first, the
/// untaken block with the brightest texel seeds a light and every untaken block with excess
/// whose mean direction lies within `cluster_radius` of that texel joins it, until `max_lights`,
/// no excess, or a light under `min_share` of the map's flux. The residual is each block's
/// clamped flux plus its excess where no light took it, per solid angle, and `sh` its projection
/// (each block's flux at the residual texel's centre); the pieces, each block a light took.
pub fn extract_blocks(
    texels: &[DVec3],
    n: usize,
    residual_size: usize,
    settings: &ExtractSettings,
) -> BlockSplit {
    let r = residual_size;
    let b = n / r;
    let mut total = 0.0;
    for (k, l) in texels.iter().enumerate() {
        total += luminance(*l) * directions::cube_texel_solid_angle(n, k % n, (k / n) % n);
    }
    let tau = settings.threshold * total / (4.0 * PI);
    let mut blocks = vec![Block::default(); 6 * r * r];
    for (k, block) in blocks.iter_mut().enumerate() {
        let (face, bx, by) = (k / (r * r), k % r, (k / r) % r);
        for t in 0..b * b {
            let (i, j) = (bx * b + t % b, by * b + t / b);
            let l = texels[(face * n + j) * n + i];
            let omega = directions::cube_texel_solid_angle(n, i, j);
            let y = luminance(l);
            block.omega += omega;
            let d = directions::cube_texel_dir(face, n, i, j);
            block.centroid += d * (y.min(tau) * omega);
            if y > tau {
                let cut = l * (tau / y);
                block.clamped += cut * omega;
                block.excess += (l - cut) * omega;
                let w = (y - tau) * omega;
                block.moment += d * w;
                block.weight += w;
                if y > block.peak {
                    block.peak = y;
                    block.peak_dir = d;
                }
            } else {
                block.clamped += l * omega;
            }
        }
    }
    let mut owner = vec![0usize; blocks.len()];
    let mut lights = Vec::new();
    let cos_r = settings.cluster_radius.cos();
    while lights.len()
        < settings
            .max_lights
            .min(crate::shaders::config::MAX_LIGHTS as usize)
    {
        let Some(seed) = (0..blocks.len())
            .filter(|&i| owner[i] == 0 && blocks[i].peak > 0.0)
            .max_by(|&a, &b| blocks[a].peak.total_cmp(&blocks[b].peak).then(b.cmp(&a)))
        else {
            break;
        };
        let centre = blocks[seed].peak_dir;
        let joins = |i: usize, owner: &[usize]| {
            let x = &blocks[i];
            owner[i] == 0
                && x.peak > 0.0
                && (i == seed || x.moment.normalize().dot(centre) >= cos_r)
        };
        let (mut flux, mut m, mut w) = (DVec3::ZERO, DVec3::ZERO, 0.0);
        for (i, x) in blocks.iter().enumerate() {
            if joins(i, &owner) {
                flux += x.excess;
                m += x.moment;
                w += x.weight;
            }
        }
        if luminance(flux) < settings.min_share * total {
            break;
        }
        let members: Vec<usize> = (0..blocks.len()).filter(|&i| joins(i, &owner)).collect();
        for i in members {
            owner[i] = lights.len() + 1;
        }
        let mean = m / w;
        lights.push(Light {
            dir: mean.normalize(),
            solid_angle: (4.0 * PI * (1.0 - mean.length())).clamp(0.0, 2.0 * PI),
            flux,
        });
    }
    let (mut pieces, mut piece_counts) = (Vec::new(), Vec::new());
    for k in 0..lights.len() {
        let first = pieces.len();
        for (x, _) in blocks.iter().zip(&owner).filter(|(_, &o)| o == k + 1) {
            let mean = x.moment / x.weight;
            pieces.push(Light {
                dir: mean.normalize(),
                solid_angle: (4.0 * PI * (1.0 - mean.length())).clamp(0.0, 2.0 * PI),
                flux: x.excess,
            });
        }
        if pieces.len() > crate::shaders::config::MAX_LIGHT_PIECES as usize {
            pieces.truncate(first);
        }
        piece_counts.push(pieces.len() - first);
    }
    let residual: Vec<DVec3> = blocks
        .iter()
        .zip(&owner)
        .map(|(x, &o)| (x.clamped + if o == 0 { x.excess } else { DVec3::ZERO }) / x.omega)
        .collect();
    let mut sh = [DVec3::ZERO; 18];
    for (k, ((l, x), &o)) in residual.iter().zip(&blocks).zip(&owner).enumerate() {
        // At the block's luminance centroid (dominant_lights.comp says why).
        let c = x.centroid + if o == 0 { x.moment } else { DVec3::ZERO };
        let d = if c.length_squared() > 0.0 {
            c.normalize()
        } else {
            directions::cube_texel_dir(k / (r * r), r, k % r, (k / r) % r)
        };
        let y = sh18(d);
        for m in 0..18 {
            sh[m] += *l * (x.omega * y[m]);
        }
    }
    BlockSplit {
        lights,
        residual,
        residual_size: r,
        sh,
        pieces,
        piece_counts,
        owner,
        tau,
    }
}

#[cfg(test)]
mod tests;
