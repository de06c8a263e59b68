//! Sphere decomposition of a model for the seed's sphere-occlusion shadows (supplemental §1.1).
//!
//! The seed's recipe, step by step:
//! 1. "the surface of the object is sampled relatively to triangle's surface": [`sample_surface`]
//!    picks triangles with probability proportional to their area and a uniform point in each;
//! 2. "the resulting points are organized into clusters with a simple K-Means algorithm":
//!    [`kmeans`] (k-means++ seeding, then Lloyd iterations);
//! 3. "a sphere is created for each cluster ... by minimizing the distance between the sphere's
//!    center and the points belonging to the corresponding cluster": [`fit_spheres`]. The
//!    centroid minimises the sum of squared distances; the seed does not say how the radius is
//!    chosen, so [`SphereRule`] offers several rules and the shadow error decides between them
//!    (see `shadow_reference` and the GPU side).
//!
//! [`decompose`] runs the three steps; a [`Decomposition`] is stored as a small JSON file
//! ([`Decomposition::to_json`], [`Decomposition::from_json`]).
//!
//! Everything is deterministic for a given seed: the random numbers come from the xoshiro256**
//! generator below, and the parallel k-means step reduces per-block partial sums in block order,
//! so the result is bit-identical whatever the number of threads.

use std::str::FromStr;

use anyhow::{anyhow, bail, ensure, Result};
use glam::DVec3;

use crate::model::Model;

/// One occluding sphere, world space (metres, +Y up).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    pub centre: [f32; 3],
    pub radius: f32,
}

// ---------------------------------------------------------------------------------------------
// Random numbers

/// xoshiro256** (Blackman and Vigna), seeded through SplitMix64 as its authors recommend.
/// Small, fast, and the same sequence on every platform.
pub(crate) struct Rng {
    s: [u64; 4],
}

impl Rng {
    pub(crate) fn new(seed: u64) -> Rng {
        // SplitMix64 turns any seed (0 included) into a well-mixed, non-zero state.
        let mut x = seed;
        let mut next = || {
            x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = x;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        };
        Rng {
            s: [next(), next(), next(), next()],
        }
    }

    pub(crate) fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1), 53 random bits.
    pub(crate) fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform integer in [0, n) for n ≥ 1 (multiply-shift; the bias is below 2⁻³² for any n
    /// used here).
    pub(crate) fn below(&mut self, n: usize) -> usize {
        ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }
}

// ---------------------------------------------------------------------------------------------
// Step 1: area-weighted surface samples

/// Points on the surface of a model, with the geometric normal of the triangle each came from.
#[derive(Clone, Debug)]
pub struct SampleSet {
    pub points: Vec<DVec3>,
    /// Unit face normals from the triangle winding (counter-clockwise = front, as glTF and
    /// [`Model::indices`]): outward on a consistently wound closed mesh.
    pub normals: Vec<DVec3>,
    /// Triangles never sampled: zero area (repeated or collinear vertices) or a non-finite area
    /// (infinite coordinates).
    pub skipped_degenerate: usize,
}

/// `samples` points on the surface of `model`, deterministic for a `seed`.
///
/// Each sample picks a triangle with probability proportional to its area (a binary search in
/// the prefix sums of the areas) and a uniform point in it: with r₁, r₂ uniform in [0, 1),
/// p = (1 − √r₁)·a + √r₁(1 − r₂)·b + √r₁·r₂·c has a constant density over the triangle.
///
/// Errors (each naming `model.name`): `samples == 0`, an index outside the vertex buffer, a NaN
/// vertex position in a triangle, or no triangle with a usable (positive, finite) area.
pub fn sample_surface(model: &Model, samples: usize, seed: u64) -> Result<SampleSet> {
    let name = &model.name;
    ensure!(
        samples > 0,
        "{name}: sphere decomposition needs at least one sample"
    );
    let mut triangles: Vec<[DVec3; 3]> = Vec::with_capacity(model.indices.len() / 3);
    let mut normals = Vec::with_capacity(model.indices.len() / 3);
    // prefix[i] = total area of usable triangles 0..=i.
    let mut prefix: Vec<f64> = Vec::with_capacity(model.indices.len() / 3);
    let mut total = 0.0f64;
    let mut skipped = 0usize;
    for (t, tri) in model.indices.chunks_exact(3).enumerate() {
        let mut v = [DVec3::ZERO; 3];
        for (dst, &index) in v.iter_mut().zip(tri) {
            let vertex = model.vertices.get(index as usize).ok_or_else(|| {
                anyhow!(
                    "{name}: triangle {t} uses vertex {index}, but there are only {}",
                    model.vertices.len()
                )
            })?;
            let p = DVec3::from(vertex.position.map(f64::from));
            ensure!(
                !p.is_nan(),
                "{name}: vertex {index} (triangle {t}) has a NaN position"
            );
            *dst = p;
        }
        let cross = (v[1] - v[0]).cross(v[2] - v[0]);
        let area = 0.5 * cross.length();
        let normal = cross / cross.length();
        if !(area > 0.0 && area.is_finite() && normal.is_finite()) {
            skipped += 1;
            continue;
        }
        total += area;
        triangles.push(v);
        normals.push(normal);
        prefix.push(total);
    }
    if triangles.is_empty() {
        bail!(
            "{name}: no triangle with a usable area to sample ({} triangle(s), {skipped} degenerate)",
            model.indices.len() / 3
        );
    }

    let mut rng = Rng::new(seed);
    let mut out = SampleSet {
        points: Vec::with_capacity(samples),
        normals: Vec::with_capacity(samples),
        skipped_degenerate: skipped,
    };
    for _ in 0..samples {
        // The first triangle whose prefix sum exceeds the target; the `min` guards against the
        // target rounding to exactly `total`.
        let target = rng.next_f64() * total;
        let i = prefix
            .partition_point(|&s| s <= target)
            .min(prefix.len() - 1);
        let [a, b, c] = triangles[i];
        let r1 = rng.next_f64().sqrt();
        let r2 = rng.next_f64();
        out.points
            .push(a * (1.0 - r1) + b * (r1 * (1.0 - r2)) + c * (r1 * r2));
        out.normals.push(normals[i]);
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// Step 2: k-means (kmeans.rs)

mod kmeans;
#[cfg(test)]
use kmeans::lloyd;
pub use kmeans::{kmeans, KMeansResult};

// ---------------------------------------------------------------------------------------------
// Step 3: one sphere per cluster

/// How a cluster's sphere is sized and placed. In every rule the starting centre is the
/// cluster's centroid c (the point minimising the sum of squared distances to the cluster's
/// points, the seed's "minimizing the distance between the sphere's center and the points").
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SphereRule {
    /// radius = mean distance of the points to c.
    MeanDistance,
    /// radius = largest distance of a point to c (the sphere encloses the cluster).
    MaxDistance,
    /// radius = root mean square distance to c.
    RmsDistance,
    /// radius = mean distance r̄ to c, centre c − inset·r̄·n̂ with n̂ the cluster's mean (outward)
    /// normal: the sphere sinks into the object instead of standing half outside its surface.
    InsetMean { inset: f64 },
}

/// The inset of `--rule inset` / `"inset"` without a value.
pub const DEFAULT_INSET: f64 = 0.5;

impl SphereRule {
    /// The name stored in [`Decomposition::rule`]: "mean", "max", "rms" or "inset:<inset>";
    /// [`SphereRule::from_str`] reads it back.
    pub fn name(&self) -> String {
        match self {
            SphereRule::MeanDistance => "mean".to_owned(),
            SphereRule::MaxDistance => "max".to_owned(),
            SphereRule::RmsDistance => "rms".to_owned(),
            SphereRule::InsetMean { inset } => format!("inset:{inset}"),
        }
    }
}

impl FromStr for SphereRule {
    type Err = anyhow::Error;

    /// "mean", "max", "rms", "inset" ([`DEFAULT_INSET`]) or "inset:<finite number>".
    fn from_str(s: &str) -> Result<SphereRule> {
        Ok(match s {
            "mean" => SphereRule::MeanDistance,
            "max" => SphereRule::MaxDistance,
            "rms" => SphereRule::RmsDistance,
            "inset" => SphereRule::InsetMean {
                inset: DEFAULT_INSET,
            },
            _ => {
                let value = s.strip_prefix("inset:").ok_or_else(|| {
                    anyhow!(
                        "unknown sphere rule {s:?} (expected mean, max, rms, inset or inset:<x>)"
                    )
                })?;
                let inset: f64 = value
                    .parse()
                    .ok()
                    .filter(|x: &f64| x.is_finite())
                    .ok_or_else(|| anyhow!("sphere rule {s:?}: inset is not a finite number"))?;
                SphereRule::InsetMean { inset }
            }
        })
    }
}

/// One sphere per non-empty cluster of `km` (in cluster order; empty clusters, possible only
/// with fewer distinct points than clusters, give none), sized by `rule`.
///
/// # Panics
/// If `normals` or `km.assignment` do not have one entry per point, or an assignment is out of
/// range of `km.centres`.
pub fn fit_spheres(
    points: &[DVec3],
    normals: &[DVec3],
    km: &KMeansResult,
    rule: SphereRule,
) -> Vec<Sphere> {
    assert_eq!(points.len(), normals.len(), "one normal per point");
    assert_eq!(
        points.len(),
        km.assignment.len(),
        "one assignment per point"
    );
    let k = km.centres.len();
    // Pass 1: centroids and mean normals. Pass 2: distances to the centroids.
    let mut sum = vec![DVec3::ZERO; k];
    let mut normal_sum = vec![DVec3::ZERO; k];
    let mut count = vec![0usize; k];
    for ((p, n), &a) in points.iter().zip(normals).zip(&km.assignment) {
        sum[a as usize] += *p;
        normal_sum[a as usize] += *n;
        count[a as usize] += 1;
    }
    let centroid: Vec<DVec3> = (0..k).map(|j| sum[j] / count[j].max(1) as f64).collect();
    let mut dist_sum = vec![0.0f64; k];
    let mut dist2_sum = vec![0.0f64; k];
    let mut dist_max = vec![0.0f64; k];
    for (p, &a) in points.iter().zip(&km.assignment) {
        let j = a as usize;
        let d2 = p.distance_squared(centroid[j]);
        let d = d2.sqrt();
        dist_sum[j] += d;
        dist2_sum[j] += d2;
        dist_max[j] = dist_max[j].max(d);
    }
    (0..k)
        .filter(|&j| count[j] > 0)
        .map(|j| {
            let n = count[j] as f64;
            let mean = dist_sum[j] / n;
            let (centre, radius) = match rule {
                SphereRule::MeanDistance => (centroid[j], mean),
                SphereRule::MaxDistance => (centroid[j], dist_max[j]),
                SphereRule::RmsDistance => (centroid[j], (dist2_sum[j] / n).sqrt()),
                SphereRule::InsetMean { inset } => {
                    // A cluster whose normals cancel (a thin sheet seen from both sides) has no
                    // inward direction: it stays where it is.
                    let inward = -normal_sum[j].normalize_or_zero();
                    (centroid[j] + inward * (inset * mean), mean)
                }
            };
            Sphere {
                centre: centre.as_vec3().into(),
                radius: radius as f32,
            }
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// The whole decomposition and its file

/// k-means settings of [`decompose`]: at most this many Lloyd steps ...
pub const DECOMPOSE_MAX_ITER: usize = 300;
/// ... stopping when no centre moves by more than this fraction of the samples' bounding-box
/// diagonal (1e-4 of 0.3–0.5 m: a few tens of micrometres).
pub const DECOMPOSE_TOL: f64 = 1e-4;

/// A model's sphere set with what made it.
#[derive(Clone, Debug, PartialEq)]
pub struct Decomposition {
    pub model_name: String,
    /// [`model_hash`] of the model: FNV-1a 64 of its vertex positions and indices (not of the
    /// file bytes: the decomposition sees only the loaded, placed model), 16 hex digits.
    pub model_hash: String,
    pub spheres: Vec<Sphere>,
    pub samples: usize,
    pub skipped_degenerate: usize,
    pub iterations: usize,
    /// [`SphereRule::name`] of the rule used.
    pub rule: String,
    pub seed: u64,
}

/// FNV-1a 64 (offset basis 0xcbf29ce484222325, prime 0x100000001b3) over the little-endian
/// bytes of every vertex position (x, y, z as f32, in vertex order) followed by every index (u32),
/// as 16 lower-case hex digits. Placement is part of the positions, so this identifies the
/// geometry the spheres were fitted to.
pub fn model_hash(model: &Model) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: [u8; 4]| {
        for b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    for v in &model.vertices {
        for x in v.position {
            eat(x.to_le_bytes());
        }
    }
    for &i in &model.indices {
        eat(i.to_le_bytes());
    }
    format!("{h:016x}")
}

/// The seed's decomposition of `model` into `count` spheres from `samples` surface samples:
/// [`sample_surface`], [`kmeans`] ([`DECOMPOSE_MAX_ITER`], [`DECOMPOSE_TOL`]), [`fit_spheres`].
/// `progress(step, max_steps)` follows the k-means steps.
pub fn decompose(
    model: &Model,
    count: usize,
    samples: usize,
    seed: u64,
    rule: SphereRule,
    progress: Option<&dyn Fn(usize, usize)>,
) -> Result<Decomposition> {
    let set = sample_surface(model, samples, seed)?;
    // A different stream for k-means than for the samples.
    let km_seed = seed ^ 0x6b6d_6561_6e73_2b2b;
    let km = kmeans(
        &set.points,
        count,
        km_seed,
        DECOMPOSE_MAX_ITER,
        DECOMPOSE_TOL,
        progress,
    )
    .map_err(|e| anyhow!("{}: {e:#}", model.name))?;
    Ok(Decomposition {
        model_name: model.name.clone(),
        model_hash: model_hash(model),
        spheres: fit_spheres(&set.points, &set.normals, &km, rule),
        samples,
        skipped_degenerate: set.skipped_degenerate,
        iterations: km.iterations,
        rule: rule.name(),
        seed,
    })
}

/// The value of the "format" key of a sphere file.
const FORMAT: &str = "arlight-spheres-1";

/// The sphere file as serde reads and writes it: every key required, none unknown or repeated.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(
    deny_unknown_fields,
    expecting = "an arlight sphere file (a JSON object)"
)]
struct SphereFile {
    format: String,
    model_name: String,
    model_hash: String,
    samples: usize,
    skipped_degenerate: usize,
    iterations: usize,
    rule: String,
    seed: u64,
    spheres: Vec<SphereEntry>,
}

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SphereEntry {
    centre: [f32; 3],
    radius: f32,
}

impl Decomposition {
    /// The sphere file: one JSON object,
    /// `{"format": "arlight-spheres-1", "model_name": .., "model_hash": .., "samples": ..,
    /// "skipped_degenerate": .., "iterations": .., "rule": .., "seed": ..,
    /// "spheres": [{"centre": [x, y, z], "radius": r}, ..]}`.
    /// Floats are written in their shortest round-trip form, so [`Decomposition::from_json`]
    /// reads back the same f32 bits; integers (the u64 seed included) are written exactly; a
    /// non-finite float is written `null`, which `from_json` rejects by name.
    pub fn to_json(&self) -> String {
        let file = SphereFile {
            format: FORMAT.to_owned(),
            model_name: self.model_name.clone(),
            model_hash: self.model_hash.clone(),
            samples: self.samples,
            skipped_degenerate: self.skipped_degenerate,
            iterations: self.iterations,
            rule: self.rule.clone(),
            seed: self.seed,
            spheres: self
                .spheres
                .iter()
                .map(|s| SphereEntry {
                    centre: s.centre,
                    radius: s.radius,
                })
                .collect(),
        };
        // Serialising plain strings, integers and floats into a String cannot fail.
        serde_json::to_string_pretty(&file).expect("sphere file serialises") + "\n"
    }

    /// Reads [`Decomposition::to_json`]'s format. Any syntax error, missing, repeated or unknown
    /// key, wrong type, non-integer count or non-finite/negative-radius sphere is an error that
    /// says what and where (the key's path, line and column); no input panics.
    pub fn from_json(s: &str) -> Result<Decomposition> {
        // serde also reads a struct from an array of its fields: the format is objects only.
        ensure!(
            !matches!(s.trim_start().chars().next(), Some(c) if c != '{'),
            "sphere file: the top level is not a JSON object"
        );
        let mut de = serde_json::Deserializer::from_str(s);
        let file: SphereFile = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            // The key's path where serde knows it ("spheres[1].radius"); "." is the top level,
            // "?" a syntax error inside an object, whose line and column the message gives.
            let path = e.path().to_string();
            match path.as_str() {
                "." | "?" | "" => anyhow!("sphere file: {}", e.into_inner()),
                _ => anyhow!("sphere file: {path}: {}", e.into_inner()),
            }
        })?;
        de.end()
            .map_err(|e| anyhow!("sphere file: after the object: {e}"))?;
        // Each sphere an object too (the typed read above accepted it, so this parse succeeds).
        let value: serde_json::Value = serde_json::from_str(s)?;
        if let Some(i) = value["spheres"]
            .as_array()
            .and_then(|list| list.iter().position(|v| !v.is_object()))
        {
            bail!("sphere file: sphere {i} is not a JSON object");
        }
        decode(file).map_err(|e| anyhow!("sphere file: {e:#}"))
    }
}

fn decode(file: SphereFile) -> Result<Decomposition> {
    ensure!(
        file.format == FORMAT,
        "format {:?} is not {FORMAT:?} (not an arlight sphere file, or another version)",
        file.format
    );
    SphereRule::from_str(&file.rule)?;
    let mut spheres = Vec::with_capacity(file.spheres.len());
    for (i, e) in file.spheres.iter().enumerate() {
        ensure!(
            e.centre.iter().all(|c| c.is_finite()),
            "sphere {i}: \"centre\" has a non-finite entry"
        );
        ensure!(
            e.radius.is_finite() && e.radius >= 0.0,
            "sphere {i}: \"radius\" is not a finite number ≥ 0"
        );
        spheres.push(Sphere {
            centre: e.centre,
            radius: e.radius,
        });
    }
    Ok(Decomposition {
        model_name: file.model_name,
        model_hash: file.model_hash,
        spheres,
        samples: file.samples,
        skipped_degenerate: file.skipped_degenerate,
        iterations: file.iterations,
        rule: file.rule,
        seed: file.seed,
    })
}

#[cfg(test)]
pub(crate) mod tests;
