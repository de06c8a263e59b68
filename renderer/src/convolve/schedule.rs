//! The lighting update of a live session, spread over frames: every frame whose capture changed a
//! face still gets its MIP update, but the convolutions run as a cycle of `frames` slices of about
//! equal cost — the irradiance (the dominant lights and half their residual's sum, and the glossy
//! residual that subtracts those lights) in the first, the residual's other half and the compose
//! in the second, the fitted glossy filter's other pieces (`glossy::GlossyPiece`, cut by cost) in
//! the rest — one slice per frame.
//! A face changed during a cycle starts another when it ends, so a scan keeps cycling and a still
//! scene stops after at most two cycles. A cycle over an unchanged environment gives exactly what
//! the whole update gives (`tests/tests/lighting_update.rs`).
//!
//! Why: the whole update is most of an AR frame (`arlight profile`: the glossy filter alone was
//! 75% of the GPU frame), and it ran in every frame of a scan. Sliced, a frame pays one slice and
//! the lighting lags the capture by up to two cycles.

use super::glossy::GlossyPiece;
use super::specular::{record_glossy_pieces, SpecularDispatch};
use super::*;
use crate::environment::Faces;

/// Frames per cycle in a live session (`arlight profile`, `arlight view`, the Android app). On
/// lavapipe (`arlight profile --frames 200`) a glossy slice then costs about as much as one of the
/// irradiance's two halves (12 and 14 ms) and the lighting is ~13.5% of the GPU frame; 16 frames
/// gave 7.5% and twice the latency.
pub const SESSION_FRAMES: usize = 8;

/// One frame's share of a cycle.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Slice {
    pub irradiance: Option<IrradiancePart>,
    pub glossy: GlossySlice,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub enum GlossySlice {
    #[default]
    None,
    /// Every level (the chain, `Glossy::Prefiltered`, is not divided).
    Whole,
    Pieces(Vec<GlossyPiece>),
}

pub struct LightingSchedule {
    slices: Vec<Slice>,
    /// The slice the running cycle records next (None: no cycle running).
    next: Option<usize>,
    /// A face changed since the running cycle began (or since the last one ended).
    pending: bool,
    /// The part of the irradiance the last `record` recorded (None: none).
    last_part: Option<IrradiancePart>,
    /// No cycle has ended yet: what lights the first frames (and the shadow's first bake) is
    /// still the lighting this schedule was made over, a fresh `Ibl`'s black or a start's.
    first_cycle: bool,
}

impl LightingSchedule {
    /// A cycle of `frames` slices: the irradiance (for the dominant lights with the fitted glossy
    /// filter, from 3 frames on, in two slices, whole in the first slice of the schedule's first
    /// cycle; the chain's and the other methods' whole), then the glossy levels cut into the other
    /// slices at equal cost. `frames` ≤ 1: one slice, the whole update (as without a schedule).
    /// `Ibl::new` leaves every output black and sampled (and the residuals are written before
    /// anything samples them), so the first cycle may start from nothing.
    pub fn new(lighting: &Lighting, frames: usize) -> LightingSchedule {
        let slice = |irradiance, glossy| Slice { irradiance, glossy };
        let whole = Some(IrradiancePart::Whole);
        let slices = match &lighting.ibl.specular_dispatch {
            _ if frames <= 1 => vec![slice(whole, GlossySlice::Whole)],
            SpecularDispatch::Chain(_) => vec![
                slice(whole, GlossySlice::None),
                slice(None, GlossySlice::Whole),
            ],
            SpecularDispatch::Fitted(path, _) => {
                // The residual (the environment less the lights) goes with the lights it
                // subtracts, into the irradiance's slice: a face changed in between would
                // otherwise count a light twice or lose it for the cycle.
                let (residual, rest): (Vec<_>, Vec<_>) = path
                    .work()
                    .into_iter()
                    .partition(|w| w.piece == GlossyPiece::Residual);
                let first = match residual.is_empty() {
                    true => GlossySlice::None,
                    false => GlossySlice::Pieces(vec![GlossyPiece::Residual]),
                };
                // The dominant lights' residual sum is most of the irradiance (lavapipe, 64²
                // cube: 14.5 of 18 ms): its second half and the compose take a frame of their
                // own, so that no frame carries it whole.
                let split = lighting.ibl.irradiance_splits() && frames >= 3;
                let (head, second) = match split {
                    true => (Some(IrradiancePart::First), Some(IrradiancePart::Second)),
                    false => (whole, None),
                };
                let rest = cut(&rest, frames - 1 - usize::from(split)).into_iter();
                std::iter::once(slice(head, first))
                    .chain(second.map(|s| slice(Some(s), GlossySlice::None)))
                    .chain(rest.map(|p| slice(None, GlossySlice::Pieces(p))))
                    .collect()
            }
        };
        LightingSchedule {
            slices,
            next: None,
            pending: false,
            last_part: None,
            first_cycle: true,
        }
    }

    /// The slices of one cycle, in order.
    pub fn slices(&self) -> &[Slice] {
        &self.slices
    }

    /// Whether the last `record` recomputed the irradiance and the lights: what the shadow, which
    /// reads them, must follow (`frame::record_frame`).
    pub fn relit(&self) -> bool {
        // What the shadow reads, the lights and the irradiance, is all new once the second part
        // (or the whole) ran: the first part leaves the irradiance as it was.
        matches!(
            self.last_part,
            Some(IrradiancePart::Whole | IrradiancePart::Second)
        )
    }

    /// Whether the last `record` left the irradiance between its two parts: the lights are the
    /// new ones and the irradiance the old one, so what reads both (the shadow) waits a frame.
    pub fn halfway(&self) -> bool {
        self.last_part == Some(IrradiancePart::First)
    }

    /// Records this frame's part of the lighting update after a capture that changed `changed`:
    /// their MIP chains, then the next slice of the running cycle (starting one if a change is
    /// pending). Returns how many passes were recorded.
    pub fn record(
        &mut self,
        ctx: &Context,
        cmd: vk::CommandBuffer,
        lighting: &Lighting,
        changed: Faces,
        ts: &mut gpu::Timestamps,
    ) -> usize {
        let (env, ibl) = (&lighting.env, &lighting.ibl);
        let mut passes = 0;
        self.last_part = None;
        if !changed.is_empty() {
            ts.pass(ctx, cmd, "cube MIP update", || {
                crate::environment::record_mip_update(ctx, cmd, env, changed)
            });
            self.pending = true;
            passes += 1;
        }
        if self.next.is_none() && std::mem::take(&mut self.pending) {
            self.next = Some(0);
        }
        let Some(k) = self.next else {
            return passes;
        };
        let slice = &self.slices[k];
        // The first cycle has its irradiance whole in its first frame: a session's first frames
        // are lit by it, and the shadow is first written whole against it, at once.
        let irradiance = match (self.first_cycle, slice.irradiance) {
            (true, Some(IrradiancePart::First)) => Some(IrradiancePart::Whole),
            (true, Some(IrradiancePart::Second)) => None,
            (_, part) => part,
        };
        if let Some(part) = irradiance {
            ts.pass(ctx, cmd, "irradiance", || {
                record_irradiance_part(ctx, cmd, ibl, part)
            });
            self.last_part = Some(part);
            passes += 1;
        }
        match &slice.glossy {
            GlossySlice::None => {}
            GlossySlice::Whole => {
                ts.pass(ctx, cmd, "GGX prefilter", || {
                    record_prefilter(ctx, cmd, ibl)
                });
                passes += 1;
            }
            GlossySlice::Pieces(pieces) => {
                ts.pass(ctx, cmd, "GGX prefilter", || {
                    record_glossy_pieces(ctx, cmd, ibl, pieces)
                });
                passes += 1;
            }
        }
        self.next = Some(k + 1).filter(|&n| n < self.slices.len());
        self.first_cycle &= self.next.is_some();
        passes
    }
}

/// Records what a frame must redo after level 0 of `changed` faces was rewritten (by capture, or
/// any per-face source): their MIP chains, then the convolutions. Nothing at all when no face
/// changed. Every irradiance texel and every prefiltered texel depends on all six faces (the
/// all-faces and brute-force sums run over the whole sphere; wide GGX lobes too), so one changed
/// face costs the full convolution: measured as the "irradiance" and "GGX prefilter" passes.
/// Returns how many passes were recorded (0 or 3). The whole update in one frame: a live session
/// spreads it over frames instead (`LightingSchedule`).
pub fn record_lighting_update(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    lighting: &Lighting,
    changed: crate::environment::Faces,
    ts: &mut gpu::Timestamps,
) -> usize {
    if changed.is_empty() {
        return 0;
    }
    let (env, ibl) = (&lighting.env, &lighting.ibl);
    ts.pass(ctx, cmd, "cube MIP update", || {
        crate::environment::record_mip_update(ctx, cmd, env, changed)
    });
    ts.pass(ctx, cmd, "irradiance", || record_irradiance(ctx, cmd, ibl));
    ts.pass(ctx, cmd, "GGX prefilter", || {
        record_prefilter(ctx, cmd, ibl)
    });
    3
}

/// `work` (in order, each piece's texels at their cost) cut into `slices` runs of about equal
/// total cost; a residual is not divided, a range of texels is.
pub fn cut(work: &[glossy::GlossyWork], slices: usize) -> Vec<Vec<GlossyPiece>> {
    let texels = |p: &GlossyPiece| match p {
        GlossyPiece::Residual => 1,
        GlossyPiece::Sums(r) | GlossyPiece::Taps(r) => r.len() as u64,
    };
    let total: f64 = work.iter().map(|w| w.cost * texels(&w.piece) as f64).sum();
    let target = total / slices.max(1) as f64;
    let last = slices.max(1) - 1;
    let slice_of = |spent: f64| ((spent / target + 1e-9).floor() as usize).min(last);
    let mut out = vec![Vec::new(); last + 1];
    let mut spent = 0.0;
    for w in work {
        let range = match &w.piece {
            GlossyPiece::Residual => {
                out[slice_of(spent)].push(GlossyPiece::Residual);
                spent += w.cost;
                continue;
            }
            GlossyPiece::Sums(r) | GlossyPiece::Taps(r) => r.clone(),
        };
        let mut start = range.start;
        while start < range.end {
            let k = slice_of(spent);
            let left = range.end - start;
            let n = if k == last {
                left
            } else {
                let room = (k + 1) as f64 * target - spent;
                ((room / w.cost).ceil() as u32).clamp(1, left)
            };
            let part = start..start + n;
            out[k].push(match w.piece {
                GlossyPiece::Sums(_) => GlossyPiece::Sums(part),
                _ => GlossyPiece::Taps(part),
            });
            spent += f64::from(n) * w.cost;
            start += n;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use glossy::GlossyWork;

    fn work() -> Vec<GlossyWork> {
        vec![
            GlossyWork {
                piece: GlossyPiece::Residual,
                cost: 500.0,
            },
            GlossyWork {
                piece: GlossyPiece::Taps(0..1000),
                cost: 1.0,
            },
            GlossyWork {
                piece: GlossyPiece::Sums(0..300),
                cost: 40.0,
            },
            GlossyWork {
                piece: GlossyPiece::Taps(1000..1300),
                cost: 40.0,
            },
        ]
    }

    /// Every texel of every piece lands in exactly one slice, in the work's order, and the
    /// slices' costs are equal to within one texel's cost (the residual aside, which is whole).
    #[test]
    fn a_cut_covers_the_work_once_in_order_at_equal_cost() {
        for slices in [1, 2, 3, 7, 15, 40] {
            let cut = cut(&work(), slices);
            assert_eq!(cut.len(), slices);
            let flat: Vec<&GlossyPiece> = cut.iter().flatten().collect();
            let (mut taps, mut sums) = (Vec::new(), Vec::new());
            for p in &flat {
                match p {
                    GlossyPiece::Taps(r) => taps.extend(r.clone()),
                    GlossyPiece::Sums(r) => sums.extend(r.clone()),
                    GlossyPiece::Residual => {}
                }
            }
            assert_eq!(taps, (0..1300).collect::<Vec<_>>(), "{slices} slices");
            assert_eq!(sums, (0..300).collect::<Vec<_>>(), "{slices} slices");
            assert_eq!(flat[0], &GlossyPiece::Residual);
            let cost = |s: &Vec<GlossyPiece>| -> f64 {
                s.iter()
                    .map(|p| match p {
                        GlossyPiece::Residual => 500.0,
                        GlossyPiece::Taps(r) if r.start >= 1000 => 40.0 * r.len() as f64,
                        GlossyPiece::Taps(r) => r.len() as f64,
                        GlossyPiece::Sums(r) => 40.0 * r.len() as f64,
                    })
                    .sum()
            };
            let total = 500.0 + 1000.0 + 40.0 * 600.0;
            let target = total / slices as f64;
            for s in &cut {
                let c = cost(s);
                assert!(
                    (c - target).abs() <= 500.0 + 40.0,
                    "{slices} slices: a slice of {c}, target {target}"
                );
            }
        }
    }
}
