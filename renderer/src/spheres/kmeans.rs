//! Step 2 of the decomposition: k-means (k-means++ seeding, then Lloyd iterations), with the
//! assignment step spread over rayon's pool in fixed blocks, so the result does not depend on how
//! many threads the pool has.

use super::Rng;
use anyhow::{bail, ensure, Result};
use glam::DVec3;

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

/// k-means clustering of `points` into `k` clusters, deterministic for a `seed`, on rayon's
/// current pool (any number of threads: the same result).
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
    Ok(lloyd(points, centres, max_iter, tol, progress).0)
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

/// The assignment step, one block of points per task, block results in block order. Each point's
/// update depends only on that point and the centres, so how the blocks are spread over threads
/// changes nothing.
fn assign_all(
    points: &[DVec3],
    centres: &[DVec3],
    moved: &[f64],
    state: &mut PointState,
) -> Vec<BlockSums> {
    use rayon::prelude::*;
    let info = CentreInfo::new(centres, moved);
    points
        .par_chunks(BLOCK)
        .zip(state.assignment.par_chunks_mut(BLOCK))
        .zip(state.upper.par_chunks_mut(BLOCK))
        .zip(state.lower.par_chunks_mut(BLOCK))
        .map(|(((p, assignment), upper), lower)| {
            let state = PointState {
                assignment,
                upper,
                lower,
            };
            assign_block(p, &info, state)
        })
        .collect()
}

/// Lloyd iterations from the given centres (see [`kmeans`]). Also returns how many empty
/// clusters were re-seeded in total.
pub(super) fn lloyd(
    points: &[DVec3],
    mut centres: Vec<DVec3>,
    max_iter: usize,
    tol: f64,
    progress: Option<&dyn Fn(usize, usize)>,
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
    let mut blocks = assign_all(points, &centres, &moved, &mut state);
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
        blocks = assign_all(points, &centres, &moved, &mut state);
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
