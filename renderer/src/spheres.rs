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

use std::fmt::Write as _;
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
// Step 2: k-means

/// The result of [`kmeans`].
#[derive(Clone, Debug)]
pub struct KMeansResult {
    /// Cluster centres: the means of the points of the previous assignment (re-seeded clusters:
    /// the point they were moved to).
    pub centres: Vec<DVec3>,
    /// For each point, the index of its nearest centre in `centres` (exact ties: whichever the
    /// last full scan of that point found first, i.e. the lowest index then).
    pub assignment: Vec<u32>,
    /// Lloyd update steps performed.
    pub iterations: usize,
    /// Whether the largest centre movement of the last step fell below the tolerance (and no
    /// cluster was left empty) before `max_iter` steps.
    pub converged: bool,
}

/// Points per block of the assignment step. Partial sums are per block and reduced in block
/// order, so the floating-point result does not depend on how blocks are spread over threads.
const BLOCK: usize = 4096;

/// k-means clustering of `points` into `k` clusters, deterministic for a `seed`, on every
/// available core.
///
/// - Seeding: k-means++ (Arthur and Vassilvitskii 2007): the first centre is a uniformly chosen
///   point, each next one a point chosen with probability proportional to its squared distance
///   to the nearest centre so far (uniform if every point already coincides with a centre).
/// - Lloyd iterations: assign each point to its nearest centre (with Hamerly's distance bounds,
///   which skip points that provably keep their centre), move each centre to the mean of its
///   points. A cluster left empty is re-seeded at the point farthest from its own centre
///   (ties: lowest index), which splits the worst-fitted cluster.
/// - Convergence: the largest centre movement of a step is below `tol` × the diagonal of the
///   points' bounding box (or is exactly zero) and no cluster is empty; at most `max_iter` steps.
/// - `progress(step, max_iter)` is called after every step.
///
/// Errors: `k == 0`, fewer points than clusters, non-finite points.
pub fn kmeans(
    points: &[DVec3],
    k: usize,
    seed: u64,
    max_iter: usize,
    tol: f64,
    progress: Option<&dyn Fn(usize, usize)>,
) -> Result<KMeansResult> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    kmeans_with_threads(points, k, seed, max_iter, tol, progress, threads)
}

/// [`kmeans`] on exactly `threads` threads (≥ 1); the result does not depend on it.
pub fn kmeans_with_threads(
    points: &[DVec3],
    k: usize,
    seed: u64,
    max_iter: usize,
    tol: f64,
    progress: Option<&dyn Fn(usize, usize)>,
    threads: usize,
) -> Result<KMeansResult> {
    ensure!(k > 0, "k-means needs at least one cluster (k = 0)");
    ensure!(
        points.len() >= k,
        "k-means: fewer points ({}) than clusters ({k})",
        points.len()
    );
    if let Some(i) = points.iter().position(|p| !p.is_finite()) {
        bail!("k-means: point {i} is not finite ({:?})", points[i]);
    }
    let centres = kmeans_pp_seed(points, k, &mut Rng::new(seed));
    Ok(lloyd(points, centres, max_iter, tol, progress, threads.max(1)).0)
}

/// k-means++ seeding (see [`kmeans`]).
fn kmeans_pp_seed(points: &[DVec3], k: usize, rng: &mut Rng) -> Vec<DVec3> {
    let mut centres = Vec::with_capacity(k);
    centres.push(points[rng.below(points.len())]);
    let mut nearest2: Vec<f64> = points
        .iter()
        .map(|p| p.distance_squared(centres[0]))
        .collect();
    while centres.len() < k {
        let total: f64 = nearest2.iter().sum();
        let next = if total > 0.0 {
            let target = rng.next_f64() * total;
            let mut acc = 0.0;
            // The first point whose running sum passes the target; a point at distance 0 (a
            // centre already) can never be it. Rounding can leave the loop without a pick: then
            // take the last point with a positive weight.
            let mut pick = None;
            for (i, &w) in nearest2.iter().enumerate() {
                acc += w;
                if acc > target && w > 0.0 {
                    pick = Some(i);
                    break;
                }
            }
            pick.unwrap_or_else(|| nearest2.iter().rposition(|&w| w > 0.0).unwrap_or(0))
        } else {
            rng.below(points.len())
        };
        let c = points[next];
        centres.push(c);
        for (n, p) in nearest2.iter_mut().zip(points) {
            *n = n.min(p.distance_squared(c));
        }
    }
    centres
}

/// The assignment step's output for one block of points.
struct BlockSums {
    sums: Vec<DVec3>,
    counts: Vec<usize>,
}

/// Per-point state of the assignment step (Hamerly 2010, "Making k-means even faster"): the
/// assigned centre, an upper bound on the distance to it and a lower bound on the distance to
/// every other centre. Bounds only ever loosen by how far centres moved (triangle inequality),
/// so a point whose upper bound is below its lower bound, or below half the distance from its
/// centre to the next centre, provably keeps its centre and costs no distance computation.
/// This gives the assignment plain Lloyd would (up to exact ties and rounding; on the bunny the
/// same 177 steps and spheres as a plain implementation), at a fraction of its n·k distances.
struct PointState<'a> {
    assignment: &'a mut [u32],
    upper: &'a mut [f64],
    lower: &'a mut [f64],
}

/// What every point needs to know about the centres in one assignment step.
struct CentreInfo<'a> {
    centres: &'a [DVec3],
    /// How far each centre moved since the previous assignment step.
    moved: &'a [f64],
    /// Half the distance from each centre to its nearest other centre.
    half_gap: Vec<f64>,
    /// Row a (k − 1 entries from a·(k − 1)): the other centres j with their distance D_aj to
    /// centre a, nearest first (ties: lower index).
    neighbours: Vec<(f64, u32)>,
    /// The largest movement, its centre, and the second largest (the lower bound of a point
    /// loosens by the largest movement among the centres other than its own).
    max_moved: (f64, usize, f64),
}

impl<'a> CentreInfo<'a> {
    fn new(centres: &'a [DVec3], moved: &'a [f64]) -> Self {
        let k = centres.len();
        let mut neighbours = Vec::with_capacity(k * k.saturating_sub(1));
        let mut half_gap = Vec::with_capacity(k);
        for (a, ca) in centres.iter().enumerate() {
            let row = neighbours.len();
            for (j, cj) in centres.iter().enumerate() {
                if j != a {
                    neighbours.push((ca.distance(*cj), j as u32));
                }
            }
            neighbours[row..].sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            half_gap.push(neighbours.get(row).map_or(f64::INFINITY, |n| 0.5 * n.0));
        }
        let mut max_moved = (0.0, usize::MAX, 0.0);
        for (j, &m) in moved.iter().enumerate() {
            if m > max_moved.0 {
                max_moved = (m, j, max_moved.0);
            } else if m > max_moved.2 {
                max_moved.2 = m;
            }
        }
        CentreInfo {
            centres,
            moved,
            half_gap,
            neighbours,
            max_moved,
        }
    }

    /// The nearest centre to `p` (exact ties: the lowest index) and the exact distances to it and
    /// to the second nearest, knowing that `p` is at squared distance `u2` from centre `a`.
    ///
    /// Centres are visited in order of their distance D_aj to centre a; by the triangle
    /// inequality |p − c_j| ≥ D_aj − |p − c_a|, so once D_aj ≥ |p − c_a| + (second distance so
    /// far) no remaining centre can be nearest or second nearest, and the scan stops.
    fn nearest_two(&self, p: DVec3, a: usize, u2: f64) -> (usize, f64, f64) {
        let k = self.centres.len();
        let u = u2.sqrt();
        let (mut best, mut best_d2) = (a, u2);
        let (mut second_d2, mut second) = (f64::INFINITY, f64::INFINITY);
        for &(d_aj, j) in &self.neighbours[a * (k - 1)..(a + 1) * (k - 1)] {
            if d_aj >= u + second {
                break;
            }
            let j = j as usize;
            let d2 = p.distance_squared(self.centres[j]);
            if d2 < best_d2 || (d2 == best_d2 && j < best) {
                (second_d2, best_d2, best) = (best_d2, d2, j);
                second = second_d2.sqrt();
            } else if d2 < second_d2 {
                second_d2 = d2;
                second = d2.sqrt();
            }
        }
        (best, best_d2.sqrt(), second)
    }
}

/// The assignment step for one block of points, and the block's per-cluster sums and counts.
fn assign_block(points: &[DVec3], info: &CentreInfo, state: PointState) -> BlockSums {
    let k = info.centres.len();
    let mut out = BlockSums {
        sums: vec![DVec3::ZERO; k],
        counts: vec![0; k],
    };
    let (max_moved, max_index, second_moved) = info.max_moved;
    for (i, p) in points.iter().enumerate() {
        let mut a = state.assignment[i] as usize;
        let mut upper = state.upper[i] + info.moved[a];
        let mut lower = state.lower[i]
            - if a == max_index {
                second_moved
            } else {
                max_moved
            };
        let bound = info.half_gap[a].max(lower);
        if upper > bound {
            let u2 = p.distance_squared(info.centres[a]);
            upper = u2.sqrt();
            if upper > bound {
                (a, upper, lower) = info.nearest_two(*p, a, u2);
            }
        }
        state.assignment[i] = a as u32;
        state.upper[i] = upper;
        state.lower[i] = lower;
        out.sums[a] += *p;
        out.counts[a] += 1;
    }
    out
}

/// The assignment step on `threads` threads: contiguous runs of whole blocks per thread, block
/// results returned in block order. Each point's update depends only on that point and the
/// centres, so the split changes nothing.
fn assign_all(
    points: &[DVec3],
    centres: &[DVec3],
    moved: &[f64],
    state: &mut PointState,
    threads: usize,
) -> Vec<BlockSums> {
    let info = CentreInfo::new(centres, moved);
    let info = &info;
    let blocks = points.len().div_ceil(BLOCK);
    let per_thread = blocks.div_ceil(threads).max(1) * BLOCK;
    std::thread::scope(|scope| {
        let handles: Vec<_> = points
            .chunks(per_thread)
            .zip(state.assignment.chunks_mut(per_thread))
            .zip(state.upper.chunks_mut(per_thread))
            .zip(state.lower.chunks_mut(per_thread))
            .map(|(((p, a), u), l)| {
                scope.spawn(move || {
                    p.chunks(BLOCK)
                        .zip(a.chunks_mut(BLOCK))
                        .zip(u.chunks_mut(BLOCK))
                        .zip(l.chunks_mut(BLOCK))
                        .map(|(((p, assignment), upper), lower)| {
                            let state = PointState {
                                assignment,
                                upper,
                                lower,
                            };
                            assign_block(p, info, state)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("k-means worker thread panicked"))
            .collect()
    })
}

/// Lloyd iterations from the given centres (see [`kmeans`]). Also returns how many empty
/// clusters were re-seeded in total.
fn lloyd(
    points: &[DVec3],
    mut centres: Vec<DVec3>,
    max_iter: usize,
    tol: f64,
    progress: Option<&dyn Fn(usize, usize)>,
    threads: usize,
) -> (KMeansResult, usize) {
    let k = centres.len();
    let (lo, hi) = points.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let threshold = tol * (hi - lo).length();
    // No bounds yet: an infinite upper bound sends every point through a full scan.
    let mut assignment = vec![0u32; points.len()];
    let mut upper = vec![f64::INFINITY; points.len()];
    let mut lower = vec![0.0f64; points.len()];
    let mut state = PointState {
        assignment: &mut assignment,
        upper: &mut upper,
        lower: &mut lower,
    };
    let mut moved = vec![0.0f64; k];
    let mut blocks = assign_all(points, &centres, &moved, &mut state, threads);
    let mut iterations = 0;
    let mut converged = false;
    let mut reseeded = 0;
    while iterations < max_iter {
        // Update step: fixed-order reduction of the block sums.
        let mut sums = vec![DVec3::ZERO; k];
        let mut counts = vec![0usize; k];
        for b in &blocks {
            for j in 0..k {
                sums[j] += b.sums[j];
                counts[j] += b.counts[j];
            }
        }
        let mut new_centres = centres.clone();
        for j in 0..k {
            if counts[j] > 0 {
                new_centres[j] = sums[j] / counts[j] as f64;
            }
        }
        if counts.contains(&0) {
            // Re-seed each empty cluster at the point farthest from its centre (exact distances
            // to the centres of the last assignment), zeroing that distance so that a second
            // empty cluster takes a different point. If every point sits on its centre (fewer
            // distinct points than clusters) the cluster stays empty.
            let mut dist2: Vec<f64> = points
                .iter()
                .zip(state.assignment.iter())
                .map(|(p, &a)| p.distance_squared(centres[a as usize]))
                .collect();
            for j in (0..k).filter(|&j| counts[j] == 0) {
                let (far, far_d) =
                    dist2.iter().enumerate().fold(
                        (0, 0.0),
                        |best, (i, &d)| if d > best.1 { (i, d) } else { best },
                    );
                if far_d > 0.0 {
                    new_centres[j] = points[far];
                    dist2[far] = 0.0;
                    reseeded += 1;
                }
            }
        }
        let mut movement = 0.0f64;
        for ((m, a), b) in moved.iter_mut().zip(&centres).zip(&new_centres) {
            *m = a.distance(*b);
            movement = movement.max(*m);
        }
        centres = new_centres;
        blocks = assign_all(points, &centres, &moved, &mut state, threads);
        iterations += 1;
        if let Some(f) = progress {
            f(iterations, max_iter);
        }
        let any_empty = (0..k).any(|j| blocks.iter().all(|b| b.counts[j] == 0));
        if (movement < threshold || movement == 0.0) && !any_empty {
            converged = true;
            break;
        }
    }
    let result = KMeansResult {
        centres,
        assignment,
        iterations,
        converged,
    };
    (result, reseeded)
}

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

impl Decomposition {
    /// The sphere file: one JSON object,
    /// `{"format": "arlight-spheres-1", "model_name": .., "model_hash": .., "samples": ..,
    /// "skipped_degenerate": .., "iterations": .., "rule": .., "seed": ..,
    /// "spheres": [{"centre": [x, y, z], "radius": r}, ..]}`.
    /// Floats are written in Rust's shortest round-trip form, so [`Decomposition::from_json`]
    /// reads back the same f32 bits; integers (the u64 seed included) are written exactly.
    pub fn to_json(&self) -> String {
        let mut s = String::new();
        s.push_str("{\n");
        let _ = writeln!(s, "  \"format\": {},", json_string(FORMAT));
        let _ = writeln!(s, "  \"model_name\": {},", json_string(&self.model_name));
        let _ = writeln!(s, "  \"model_hash\": {},", json_string(&self.model_hash));
        let _ = writeln!(s, "  \"samples\": {},", self.samples);
        let _ = writeln!(s, "  \"skipped_degenerate\": {},", self.skipped_degenerate);
        let _ = writeln!(s, "  \"iterations\": {},", self.iterations);
        let _ = writeln!(s, "  \"rule\": {},", json_string(&self.rule));
        let _ = writeln!(s, "  \"seed\": {},", self.seed);
        s.push_str("  \"spheres\": [");
        for (i, sp) in self.spheres.iter().enumerate() {
            s.push_str(if i == 0 { "\n" } else { ",\n" });
            let [x, y, z] = sp.centre.map(json_f32);
            let _ = write!(
                s,
                "    {{\"centre\": [{x}, {y}, {z}], \"radius\": {}}}",
                json_f32(sp.radius)
            );
        }
        s.push_str(if self.spheres.is_empty() {
            "]\n}\n"
        } else {
            "\n  ]\n}\n"
        });
        s
    }

    /// Reads [`Decomposition::to_json`]'s format. Any syntax error, missing, repeated or unknown
    /// key, wrong type, non-integer count or non-finite/negative-radius sphere is an error that
    /// says what and where; no input panics.
    pub fn from_json(s: &str) -> Result<Decomposition> {
        let value = json::parse(s).map_err(|e| anyhow!("sphere file: {e}"))?;
        decode(&value).map_err(|e| anyhow!("sphere file: {e:#}"))
    }
}

fn json_f32(x: f32) -> String {
    // JSON has no NaN or infinity: write null, which from_json then rejects by name.
    if x.is_finite() {
        format!("{x}")
    } else {
        "null".to_owned()
    }
}

fn json_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

fn decode(value: &json::Value) -> Result<Decomposition> {
    let fields = value
        .as_object()
        .ok_or_else(|| anyhow!("the top level is not a JSON object"))?;
    const KEYS: [&str; 9] = [
        "format",
        "model_name",
        "model_hash",
        "samples",
        "skipped_degenerate",
        "iterations",
        "rule",
        "seed",
        "spheres",
    ];
    for (i, (key, _)) in fields.iter().enumerate() {
        ensure!(KEYS.contains(&key.as_str()), "unknown key {key:?}");
        ensure!(
            !fields[..i].iter().any(|(k, _)| k == key),
            "key {key:?} appears twice"
        );
    }
    let get = |key: &str| {
        fields
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v)
            .ok_or_else(|| anyhow!("missing key {key:?}"))
    };
    let string = |key: &str| -> Result<String> {
        get(key)?
            .as_str()
            .map(str::to_owned)
            .ok_or_else(|| anyhow!("{key:?} is not a string"))
    };
    let integer = |key: &str| -> Result<u64> {
        get(key)?
            .as_u64()
            .ok_or_else(|| anyhow!("{key:?} is not a non-negative integer (below 2^64)"))
    };
    let size = |key: &str| -> Result<usize> {
        usize::try_from(integer(key)?).map_err(|_| anyhow!("{key:?} is too large"))
    };
    let format = string("format")?;
    ensure!(
        format == FORMAT,
        "format {format:?} is not {FORMAT:?} (not an arlight sphere file, or another version)"
    );
    let rule = string("rule")?;
    SphereRule::from_str(&rule)?;
    let list = get("spheres")?
        .as_array()
        .ok_or_else(|| anyhow!("\"spheres\" is not an array"))?;
    let mut spheres = Vec::with_capacity(list.len());
    for (i, item) in list.iter().enumerate() {
        spheres.push(decode_sphere(item).map_err(|e| anyhow!("sphere {i}: {e:#}"))?);
    }
    Ok(Decomposition {
        model_name: string("model_name")?,
        model_hash: string("model_hash")?,
        spheres,
        samples: size("samples")?,
        skipped_degenerate: size("skipped_degenerate")?,
        iterations: size("iterations")?,
        rule,
        seed: integer("seed")?,
    })
}

fn decode_sphere(item: &json::Value) -> Result<Sphere> {
    let fields = item.as_object().ok_or_else(|| anyhow!("not an object"))?;
    let mut centre = None;
    let mut radius = None;
    for (key, value) in fields {
        match key.as_str() {
            "centre" if centre.is_none() => {
                let xyz = value
                    .as_array()
                    .filter(|a| a.len() == 3)
                    .ok_or_else(|| anyhow!("\"centre\" is not an array of 3 numbers"))?;
                let mut c = [0.0f32; 3];
                for (dst, v) in c.iter_mut().zip(xyz) {
                    *dst = v.as_f32().ok_or_else(|| {
                        anyhow!("\"centre\" has a non-finite or non-number entry")
                    })?;
                }
                centre = Some(c);
            }
            "radius" if radius.is_none() => {
                let r = value
                    .as_f32()
                    .filter(|r| *r >= 0.0)
                    .ok_or_else(|| anyhow!("\"radius\" is not a finite number ≥ 0"))?;
                radius = Some(r);
            }
            "centre" | "radius" => bail!("key {key:?} appears twice"),
            _ => bail!("unknown key {key:?}"),
        }
    }
    Ok(Sphere {
        centre: centre.ok_or_else(|| anyhow!("missing key \"centre\""))?,
        radius: radius.ok_or_else(|| anyhow!("missing key \"radius\""))?,
    })
}

/// A minimal JSON (RFC 8259) reader: enough for the sphere file, strict about syntax, with a
/// nesting limit so hostile input cannot exhaust the stack.
/// A small strict JSON reader (the sphere files; also used to check the profiler's traces).
pub mod json {
    pub enum Value {
        /// true, false or null: the sphere file has none, so their value is not kept.
        Literal,
        /// The number's text, checked against the JSON grammar (converted on use, so that
        /// integers keep all 64 bits and f32 fields are rounded once).
        Number(String),
        String(String),
        Array(Vec<Value>),
        Object(Vec<(String, Value)>),
    }

    impl Value {
        pub fn as_object(&self) -> Option<&[(String, Value)]> {
            match self {
                Value::Object(o) => Some(o),
                _ => None,
            }
        }
        pub fn as_array(&self) -> Option<&[Value]> {
            match self {
                Value::Array(a) => Some(a),
                _ => None,
            }
        }
        pub fn as_str(&self) -> Option<&str> {
            match self {
                Value::String(s) => Some(s),
                _ => None,
            }
        }
        /// Digits only (no sign, fraction or exponent), fitting a u64.
        pub fn as_u64(&self) -> Option<u64> {
            match self {
                Value::Number(n) if n.bytes().all(|b| b.is_ascii_digit()) => n.parse().ok(),
                _ => None,
            }
        }
        /// Any JSON number that rounds to a finite f32.
        pub fn as_f32(&self) -> Option<f32> {
            match self {
                Value::Number(n) => n.parse::<f32>().ok().filter(|x| x.is_finite()),
                _ => None,
            }
        }
    }

    const MAX_DEPTH: usize = 32;

    pub fn parse(text: &str) -> Result<Value, String> {
        let mut p = Parser {
            s: text.as_bytes(),
            pos: 0,
        };
        p.skip_ws();
        let v = p.value(0)?;
        p.skip_ws();
        if p.pos != p.s.len() {
            return Err(p.error("unexpected text after the JSON value"));
        }
        Ok(v)
    }

    struct Parser<'a> {
        s: &'a [u8],
        pos: usize,
    }

    impl Parser<'_> {
        fn error(&self, what: &str) -> String {
            let before = &self.s[..self.pos.min(self.s.len())];
            let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
            let column = before.len()
                - before
                    .iter()
                    .rposition(|&b| b == b'\n')
                    .map_or(0, |i| i + 1)
                + 1;
            format!("invalid JSON at line {line}, column {column}: {what}")
        }

        fn peek(&self) -> Option<u8> {
            self.s.get(self.pos).copied()
        }

        fn skip_ws(&mut self) {
            while matches!(self.peek(), Some(b' ' | b'\t' | b'\n' | b'\r')) {
                self.pos += 1;
            }
        }

        fn expect(&mut self, b: u8) -> Result<(), String> {
            if self.peek() == Some(b) {
                self.pos += 1;
                Ok(())
            } else {
                Err(self.error(&format!("expected '{}'", b as char)))
            }
        }

        fn value(&mut self, depth: usize) -> Result<Value, String> {
            if depth > MAX_DEPTH {
                return Err(self.error("nested too deeply"));
            }
            match self.peek() {
                None => Err(self.error("unexpected end of input")),
                Some(b'{') => self.object(depth),
                Some(b'[') => self.array(depth),
                Some(b'"') => Ok(Value::String(self.string()?)),
                Some(b'-' | b'0'..=b'9') => self.number(),
                Some(b't') => self.literal("true"),
                Some(b'f') => self.literal("false"),
                Some(b'n') => self.literal("null"),
                Some(_) => Err(self.error("expected a JSON value")),
            }
        }

        fn literal(&mut self, word: &str) -> Result<Value, String> {
            if self.s[self.pos..].starts_with(word.as_bytes()) {
                self.pos += word.len();
                Ok(Value::Literal)
            } else {
                Err(self.error("expected a JSON value"))
            }
        }

        fn object(&mut self, depth: usize) -> Result<Value, String> {
            self.expect(b'{')?;
            let mut fields = Vec::new();
            self.skip_ws();
            if self.peek() == Some(b'}') {
                self.pos += 1;
                return Ok(Value::Object(fields));
            }
            loop {
                self.skip_ws();
                if self.peek() != Some(b'"') {
                    return Err(self.error("expected a string key"));
                }
                let key = self.string()?;
                self.skip_ws();
                self.expect(b':')?;
                self.skip_ws();
                let v = self.value(depth + 1)?;
                fields.push((key, v));
                self.skip_ws();
                match self.peek() {
                    Some(b',') => self.pos += 1,
                    Some(b'}') => {
                        self.pos += 1;
                        return Ok(Value::Object(fields));
                    }
                    _ => return Err(self.error("expected ',' or '}'")),
                }
            }
        }

        fn array(&mut self, depth: usize) -> Result<Value, String> {
            self.expect(b'[')?;
            let mut items = Vec::new();
            self.skip_ws();
            if self.peek() == Some(b']') {
                self.pos += 1;
                return Ok(Value::Array(items));
            }
            loop {
                self.skip_ws();
                items.push(self.value(depth + 1)?);
                self.skip_ws();
                match self.peek() {
                    Some(b',') => self.pos += 1,
                    Some(b']') => {
                        self.pos += 1;
                        return Ok(Value::Array(items));
                    }
                    _ => return Err(self.error("expected ',' or ']'")),
                }
            }
        }

        fn hex4(&mut self) -> Result<u32, String> {
            let digits = self
                .s
                .get(self.pos..self.pos + 4)
                .and_then(|d| std::str::from_utf8(d).ok())
                .filter(|d| d.bytes().all(|b| b.is_ascii_hexdigit()))
                .ok_or_else(|| self.error("expected 4 hex digits after \\u"))?;
            let v = u32::from_str_radix(digits, 16).map_err(|_| self.error("bad \\u escape"))?;
            self.pos += 4;
            Ok(v)
        }

        fn string(&mut self) -> Result<String, String> {
            self.expect(b'"')?;
            let mut out = Vec::new();
            loop {
                let Some(b) = self.peek() else {
                    return Err(self.error("unterminated string"));
                };
                self.pos += 1;
                match b {
                    b'"' => break,
                    b'\\' => {
                        let Some(e) = self.peek() else {
                            return Err(self.error("unterminated string"));
                        };
                        self.pos += 1;
                        let c = match e {
                            b'"' => '"',
                            b'\\' => '\\',
                            b'/' => '/',
                            b'b' => '\u{8}',
                            b'f' => '\u{c}',
                            b'n' => '\n',
                            b'r' => '\r',
                            b't' => '\t',
                            b'u' => {
                                let hi = self.hex4()?;
                                let code = if (0xd800..0xdc00).contains(&hi) {
                                    // A UTF-16 surrogate pair: \uD8xx\uDCxx.
                                    if !self.s[self.pos..].starts_with(b"\\u") {
                                        return Err(self.error("unpaired surrogate in \\u escape"));
                                    }
                                    self.pos += 2;
                                    let lo = self.hex4()?;
                                    if !(0xdc00..0xe000).contains(&lo) {
                                        return Err(self.error("unpaired surrogate in \\u escape"));
                                    }
                                    0x10000 + ((hi - 0xd800) << 10) + (lo - 0xdc00)
                                } else {
                                    hi
                                };
                                char::from_u32(code)
                                    .ok_or_else(|| self.error("invalid \\u escape"))?
                            }
                            _ => return Err(self.error("invalid escape in string")),
                        };
                        let mut buf = [0u8; 4];
                        out.extend_from_slice(c.encode_utf8(&mut buf).as_bytes());
                    }
                    0x00..=0x1f => return Err(self.error("control character in string")),
                    _ => out.push(b),
                }
            }
            // The input is a &str, and escapes add whole characters: always valid UTF-8.
            String::from_utf8(out).map_err(|_| self.error("invalid UTF-8 in string"))
        }

        fn number(&mut self) -> Result<Value, String> {
            let start = self.pos;
            let digits = |p: &mut Self| {
                let from = p.pos;
                while matches!(p.peek(), Some(b'0'..=b'9')) {
                    p.pos += 1;
                }
                p.pos - from
            };
            if self.peek() == Some(b'-') {
                self.pos += 1;
            }
            // Integer part: 0, or a non-zero digit followed by digits.
            match self.peek() {
                Some(b'0') => self.pos += 1,
                Some(b'1'..=b'9') => {
                    digits(self);
                }
                _ => return Err(self.error("invalid number")),
            }
            if self.peek() == Some(b'.') {
                self.pos += 1;
                if digits(self) == 0 {
                    return Err(self.error("invalid number: no digits after '.'"));
                }
            }
            if matches!(self.peek(), Some(b'e' | b'E')) {
                self.pos += 1;
                if matches!(self.peek(), Some(b'+' | b'-')) {
                    self.pos += 1;
                }
                if digits(self) == 0 {
                    return Err(self.error("invalid number: no digits in the exponent"));
                }
            }
            let text = std::str::from_utf8(&self.s[start..self.pos])
                .map_err(|_| self.error("invalid number"))?;
            Ok(Value::Number(text.to_owned()))
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::model::{load_model, Primitive, Vertex};
    use std::path::Path;
    use std::time::Instant;

    /// A bare model from positions and a triangle list (no materials are needed here).
    pub(crate) fn mesh(name: &str, positions: &[[f32; 3]], indices: &[u32]) -> Model {
        Model {
            name: name.to_owned(),
            vertices: positions
                .iter()
                .map(|&position| Vertex {
                    position,
                    ..Default::default()
                })
                .collect(),
            indices: indices.to_vec(),
            primitives: vec![Primitive {
                first_index: 0,
                index_count: indices.len() as u32,
                material: 0,
            }],
            materials: Vec::new(),
            textures: Vec::new(),
            bounds_min: [0.0; 3],
            bounds_max: [0.0; 3],
            triangle_count: indices.len() / 3,
            skipped_primitives: 0,
        }
    }

    pub(crate) fn bunny() -> Model {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/models/pmndrs_bunny.glb");
        load_model(&path).unwrap_or_else(|e| panic!("{e:#}"))
    }

    /// Standard normal deviates by Box–Muller.
    fn gaussian(rng: &mut Rng) -> f64 {
        let u1 = 1.0 - rng.next_f64();
        let u2 = rng.next_f64();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    #[test]
    fn rng_is_reproducible_and_uniform() {
        let a: Vec<u64> = (0..4)
            .map({
                let mut r = Rng::new(7);
                move |_| r.next_u64()
            })
            .collect();
        let b: Vec<u64> = (0..4)
            .map({
                let mut r = Rng::new(7);
                move |_| r.next_u64()
            })
            .collect();
        assert_eq!(a, b);
        let mut r = Rng::new(0);
        let n = 100_000;
        let mean: f64 = (0..n).map(|_| r.next_f64()).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.005, "mean {mean}");
        assert!((0..1000).all(|_| r.below(3) < 3));
    }

    #[test]
    fn samples_follow_triangle_area() {
        // Two triangles of area 0.5 and 1.5, one degenerate (repeated vertex) and one collinear.
        let m = mesh(
            "two triangles",
            &[
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [10.0, 0.0, 0.0],
                [13.0, 0.0, 0.0],
                [10.0, 0.0, 1.0],
                [2.0, 2.0, 2.0],
                [3.0, 3.0, 3.0],
            ],
            &[0, 1, 2, 3, 4, 5, 0, 0, 1, 0, 6, 7],
        );
        let set = sample_surface(&m, 40_000, 3).unwrap();
        assert_eq!(set.skipped_degenerate, 2);
        assert_eq!(set.points.len(), 40_000);
        let second = set.points.iter().filter(|p| p.x >= 10.0).count() as f64 / 40_000.0;
        assert!(
            (second - 0.75).abs() < 0.01,
            "fraction on the larger triangle {second}"
        );
        // Inside their triangles, normals from the winding (+z for the first, −y for the second).
        for (p, n) in set.points.iter().zip(&set.normals) {
            if p.x >= 10.0 {
                assert!(p.y == 0.0 && p.z >= 0.0 && (p.x - 10.0) / 3.0 + p.z <= 1.0 + 1e-12);
                assert!((*n - DVec3::NEG_Y).length() < 1e-12);
            } else {
                assert!(p.z == 0.0 && p.x >= 0.0 && p.y >= 0.0 && p.x + p.y <= 1.0 + 1e-12);
                assert!((*n - DVec3::Z).length() < 1e-12);
            }
        }
        // Uniform within a triangle: the mean of the first triangle's samples is its centroid.
        let first: Vec<&DVec3> = set.points.iter().filter(|p| p.x < 10.0).collect();
        let mean = first.iter().fold(DVec3::ZERO, |a, p| a + **p) / first.len() as f64;
        assert!(
            (mean - DVec3::new(1.0 / 3.0, 1.0 / 3.0, 0.0)).length() < 0.01,
            "{mean}"
        );
    }

    #[test]
    fn bad_models_give_clear_errors() {
        let empty = mesh("empty.glb", &[], &[]);
        let e = sample_surface(&empty, 10, 1).unwrap_err().to_string();
        assert!(e.contains("empty.glb") && e.contains("no triangle"), "{e}");

        let flat = mesh(
            "flat.glb",
            &[[0.0; 3], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0]],
            &[0, 1, 2],
        );
        let e = sample_surface(&flat, 10, 1).unwrap_err().to_string();
        assert!(e.contains("flat.glb") && e.contains("1 degenerate"), "{e}");

        let nan = mesh(
            "nan.glb",
            &[[0.0; 3], [1.0, 0.0, 0.0], [0.0, f32::NAN, 0.0]],
            &[0, 1, 2],
        );
        let e = sample_surface(&nan, 10, 1).unwrap_err().to_string();
        assert!(e.contains("nan.glb") && e.contains("NaN"), "{e}");

        let tri = mesh(
            "tri.glb",
            &[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            &[0, 1, 2],
        );
        let e = sample_surface(&tri, 0, 1).unwrap_err().to_string();
        assert!(
            e.contains("tri.glb") && e.contains("at least one sample"),
            "{e}"
        );

        let bad_index = mesh("idx.glb", &[[0.0; 3]], &[0, 1, 2]);
        let e = sample_surface(&bad_index, 10, 1).unwrap_err().to_string();
        assert!(e.contains("idx.glb") && e.contains("vertex 1"), "{e}");

        // Fewer samples than clusters: named by decompose.
        let e = decompose(&tri, 8, 5, 1, SphereRule::MeanDistance, None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("tri.glb") && e.contains("fewer points (5) than clusters (8)"),
            "{e}"
        );

        let e = kmeans(&[DVec3::ZERO], 0, 1, 10, 1e-4, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("k = 0"), "{e}");
        let e = kmeans(&[DVec3::ZERO, DVec3::NAN], 1, 1, 10, 1e-4, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("point 1 is not finite"), "{e}");
    }

    #[test]
    fn kmeans_recovers_separated_blobs() {
        let truth = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(10.0, 0.0, 0.0),
            DVec3::new(0.0, 10.0, 0.0),
            DVec3::new(0.0, 0.0, 10.0),
        ];
        let spread = 0.5;
        let mut rng = Rng::new(42);
        let mut points = Vec::new();
        // Antithetic pairs c ± g: each blob's sample mean is its centre up to rounding, so the
        // test measures k-means, not sampling noise.
        for _ in 0..2500 {
            for c in truth {
                let g = DVec3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng));
                points.push(c + g * spread);
                points.push(c - g * spread);
            }
        }
        let km = kmeans(&points, 4, 9, 100, 1e-9, None).unwrap();
        assert!(km.converged, "{} iterations", km.iterations);
        for c in truth {
            let nearest = km
                .centres
                .iter()
                .map(|k| k.distance(c))
                .fold(f64::INFINITY, f64::min);
            assert!(
                nearest < 0.01 * spread,
                "blob {c}: nearest centre {nearest}"
            );
        }
        // Every point is in the cluster of its own blob.
        for (i, &a) in km.assignment.iter().enumerate() {
            let blob = truth[(i / 2) % 4];
            assert!(km.centres[a as usize].distance(blob) < 0.01 * spread);
        }
    }

    #[test]
    fn kmeans_is_deterministic_and_thread_count_independent() {
        let m = bunny();
        let set = sample_surface(&m, 20_000, 5).unwrap();
        let again = sample_surface(&m, 20_000, 5).unwrap();
        assert_eq!(set.points, again.points);
        let other = sample_surface(&m, 20_000, 6).unwrap();
        assert_ne!(set.points, other.points);
        let run =
            |threads| kmeans_with_threads(&set.points, 24, 11, 50, 1e-6, None, threads).unwrap();
        let one = run(1);
        for threads in [2, 3, 7] {
            let other = run(threads);
            assert_eq!(one.centres, other.centres, "{threads} threads");
            assert_eq!(one.assignment, other.assignment, "{threads} threads");
            assert_eq!(one.iterations, other.iterations);
        }
        let a = decompose(&m, 16, 10_000, 3, SphereRule::MeanDistance, None).unwrap();
        let b = decompose(&m, 16, 10_000, 3, SphereRule::MeanDistance, None).unwrap();
        assert_eq!(a, b);
        let c = decompose(&m, 16, 10_000, 4, SphereRule::MeanDistance, None).unwrap();
        assert_ne!(a.spheres, c.spheres);
    }

    #[test]
    fn empty_clusters_are_reseeded() {
        // 5 distinct points, each repeated; k = 5.
        let distinct = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.0, 2.0, 0.0),
            DVec3::new(0.0, 0.0, 3.0),
            DVec3::new(4.0, 4.0, 4.0),
        ];
        let points: Vec<DVec3> = (0..50).map(|i| distinct[i % 5]).collect();
        // Start Lloyd from centres that all coincide: four clusters are empty after the first
        // assignment (ties go to the lowest index) and must be re-seeded one by one.
        let (km, reseeded) = lloyd(&points, vec![DVec3::ZERO; 5], 20, 1e-9, None, 2);
        assert!(reseeded >= 4, "{reseeded} re-seeded");
        assert!(km.converged);
        let mut found: Vec<DVec3> = km.centres.clone();
        found.sort_by(|a, b| a.to_array().partial_cmp(&b.to_array()).unwrap());
        let mut want = distinct.to_vec();
        want.sort_by(|a, b| a.to_array().partial_cmp(&b.to_array()).unwrap());
        assert_eq!(found, want);
        // The public entry point: k-means++ picks each distinct point once, and every cluster
        // ends up non-empty with radius 0.
        let km = kmeans(&points, 5, 1, 20, 1e-9, None).unwrap();
        assert!(km.converged);
        let normals = vec![DVec3::Y; points.len()];
        let spheres = fit_spheres(&points, &normals, &km, SphereRule::MaxDistance);
        assert_eq!(spheres.len(), 5);
        assert!(spheres.iter().all(|s| s.radius == 0.0));
        // More clusters than distinct points: one stays empty and gives no sphere.
        let km = kmeans(&points, 6, 1, 20, 1e-9, None).unwrap();
        assert_eq!(
            fit_spheres(&points, &normals, &km, SphereRule::MeanDistance).len(),
            5
        );
    }

    #[test]
    fn sphere_rules() {
        // One cluster: four points on a unit circle in the y = 1 plane, normals +Y.
        let points = vec![
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::new(-1.0, 1.0, 0.0),
            DVec3::new(0.0, 1.0, 3.0),
            DVec3::new(0.0, 1.0, -3.0),
        ];
        let normals = vec![DVec3::Y; 4];
        let km = KMeansResult {
            centres: vec![DVec3::ZERO],
            assignment: vec![0; 4],
            iterations: 0,
            converged: true,
        };
        let fit = |rule| fit_spheres(&points, &normals, &km, rule)[0];
        assert_eq!(
            fit(SphereRule::MeanDistance),
            Sphere {
                centre: [0.0, 1.0, 0.0],
                radius: 2.0
            }
        );
        assert_eq!(fit(SphereRule::MaxDistance).radius, 3.0);
        assert_eq!(fit(SphereRule::RmsDistance).radius, 5.0f32.sqrt());
        let inset = fit(SphereRule::InsetMean { inset: 0.25 });
        assert_eq!(
            inset,
            Sphere {
                centre: [0.0, 0.5, 0.0],
                radius: 2.0
            }
        );
        for name in ["mean", "max", "rms", "inset:0.25"] {
            assert_eq!(SphereRule::from_str(name).unwrap().name(), name);
        }
        assert_eq!(
            SphereRule::from_str("inset").unwrap(),
            SphereRule::InsetMean {
                inset: DEFAULT_INSET
            }
        );
        assert!(SphereRule::from_str("median").is_err());
        assert!(SphereRule::from_str("inset:nan").is_err());
    }

    #[test]
    fn bunny_100_spheres_from_100k_samples() {
        let m = bunny();
        let t0 = Instant::now();
        let set = sample_surface(&m, 100_000, 1).unwrap();
        let t_sample = t0.elapsed().as_secs_f64();
        let km = kmeans(&set.points, 100, 1, DECOMPOSE_MAX_ITER, DECOMPOSE_TOL, None).unwrap();
        let t_kmeans = t0.elapsed().as_secs_f64() - t_sample;
        let t1 = Instant::now();
        let d = decompose(&m, 100, 100_000, 1, SphereRule::MeanDistance, None).unwrap();
        let t_decompose = t1.elapsed().as_secs_f64();
        println!(
            "bunny 100k samples / 100 spheres: sampling {:.3} s, k-means {:.3} s ({} iterations, \
             converged {}), decompose {:.3} s on {} threads ({} degenerate triangles skipped)",
            t_sample,
            t_kmeans,
            km.iterations,
            km.converged,
            t_decompose,
            std::thread::available_parallelism().map_or(1, |n| n.get()),
            d.skipped_degenerate
        );
        assert_eq!(d.spheres.len(), 100);
        assert_eq!(d.samples, 100_000);
        let lo = DVec3::from(m.bounds_min.map(f64::from));
        let hi = DVec3::from(m.bounds_max.map(f64::from));
        for s in &d.spheres {
            let c = DVec3::from(s.centre.map(f64::from));
            assert!(s.radius > 0.0 && s.radius < 0.1, "radius {}", s.radius);
            assert!(
                c.cmpge(lo - 1e-6).all() && c.cmple(hi + 1e-6).all(),
                "centre {c}"
            );
        }
    }

    fn sample_decomposition() -> Decomposition {
        Decomposition {
            model_name: "C:\\models\\\"odd\" name\n\u{1}é.glb".to_owned(),
            model_hash: "0123456789abcdef".to_owned(),
            spheres: vec![
                Sphere {
                    centre: [0.1, -2.5e-8, 3.0],
                    radius: 0.012_345_679,
                },
                Sphere {
                    centre: [f32::MIN_POSITIVE, 1e30, -0.0],
                    radius: 0.0,
                },
            ],
            samples: 100_000,
            skipped_degenerate: 3,
            iterations: 42,
            rule: "inset:0.5".to_owned(),
            seed: u64::MAX,
        }
    }

    #[test]
    fn json_round_trip() {
        let d = sample_decomposition();
        let text = d.to_json();
        let back = Decomposition::from_json(&text).unwrap();
        assert_eq!(back, d);
        // Bit-exact floats (−0.0 included).
        assert_eq!(back.spheres[1].centre[2].to_bits(), (-0.0f32).to_bits());
        let empty = Decomposition {
            spheres: Vec::new(),
            ..d
        };
        assert_eq!(Decomposition::from_json(&empty.to_json()).unwrap(), empty);
        // A real decomposition.
        let m = mesh(
            "tri.glb",
            &[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            &[0, 1, 2],
        );
        let real = decompose(&m, 3, 100, 1, SphereRule::RmsDistance, None).unwrap();
        assert_eq!(Decomposition::from_json(&real.to_json()).unwrap(), real);
    }

    #[test]
    fn malformed_json_is_rejected_clearly() {
        let good = sample_decomposition().to_json();
        let cases: Vec<(String, &str)> = vec![
            (String::new(), "unexpected end of input"),
            ("[]".to_owned(), "not a JSON object"),
            (
                good.replace("\"samples\": 100000,", "\"samples\": 100000"),
                "expected ',' or '}'",
            ),
            (good[..good.len() / 2].to_owned(), "invalid JSON"),
            (good.clone() + "x", "unexpected text after"),
            (
                good.replace("\"samples\": 100000", "\"samples\": 1e5"),
                "\"samples\" is not a non-negative integer",
            ),
            (
                good.replace("\"samples\": 100000", "\"samples\": -1"),
                "\"samples\" is not a non-negative integer",
            ),
            (
                good.replace("18446744073709551615", "18446744073709551616"),
                "\"seed\"",
            ),
            (
                good.replace("\"iterations\": 42,", ""),
                "missing key \"iterations\"",
            ),
            (
                good.replace("\"iterations\"", "\"iterationz\""),
                "unknown key \"iterationz\"",
            ),
            (
                good.replace("\"iterations\": 42,", "\"samples\": 1,"),
                "appears twice",
            ),
            (
                good.replace("\"radius\": 0}", "\"radius\": -1}"),
                "sphere 1: \"radius\"",
            ),
            (
                good.replace("\"radius\": 0}", "\"radius\": null}"),
                "sphere 1: \"radius\"",
            ),
            (
                good.replace("[0.1, ", "[0.1, 7, "),
                "sphere 0: \"centre\" is not an array of 3",
            ),
            (
                good.replace("1000000000000000000000000000000,", "1e39,"),
                "non-finite",
            ),
            (good.replace("0.1,", "01,"), "invalid JSON"),
            (good.replace("0.1,", ".1,"), "invalid JSON"),
            (good.replace("0.1,", "0.,"), "no digits after '.'"),
            (good.replace("0.1,", "NaN,"), "expected a JSON value"),
            (
                good.replace("\"inset:0.5\"", "\"bogus\""),
                "unknown sphere rule",
            ),
            (
                good.replace("arlight-spheres-1", "arlight-spheres-2"),
                "not an arlight sphere file",
            ),
            (good.replace("\\\"odd", "\\qodd"), "invalid escape"),
            (good.replace("\\u0001", "\\ud800"), "unpaired surrogate"),
            (good.replace("\\u0001", "\u{1}"), "control character"),
            ("[".repeat(100_000), "nested too deeply"),
            ("{\"format\": tru}".to_owned(), "expected a JSON value"),
        ];
        for (text, want) in cases {
            let result = std::panic::catch_unwind(|| Decomposition::from_json(&text));
            let err = result
                .unwrap_or_else(|_| panic!("panicked on {text:.80}"))
                .expect_err(&format!("accepted {text:.200}"));
            let msg = format!("{err:#}");
            assert!(
                msg.contains(want),
                "for {:.120}: got {msg:?}, want {want:?}",
                text
            );
        }
        // Position reporting.
        let e = Decomposition::from_json("{\n  \"format\": x}")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2, column 13"), "{e}");
    }
}
