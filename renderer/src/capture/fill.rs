//! What each frame's fill (`capture_fill.comp`) rewrites of the environment cube's level 0.
//!
//! A frame changes seen texels only inside its face rectangles, and the projection writes those
//! into the environment itself (`capture_project.comp`), but every unseen texel's estimate (the
//! coverage pyramid's pull and the hemisphere means) moves a little with every frame. Refilling
//! every unfinished face each frame was about half of the capture's time (640×480 frames into 256²
//! faces, the capture 4.9× a copy of its bytes). So a frame refills one band of an unfinished face
//! in turn (a whole face up to 128² faces): an unseen texel's estimate is at most as many frames
//! old as there are bands (six up to 128², 24 at 256²), the seen texels are always current, and
//! every face is filled until a frame has seen something. [`record_full_fill`] brings every face
//! up to date at once (the offline `arlight capture` does before it writes its cube).

use super::{Capture, FaceRect};
use crate::environment::Faces;

/// Texels of the band of unfinished faces a frame refills: a whole face up to 128², a quarter of a
/// 256² face (an estimate then at most 24 frames old).
const BAND_TEXELS: u32 = 128 * 128;

/// The regions one frame's fill rewrites and the faces they lie on.
pub(super) struct FillPlan {
    pub rects: Vec<FaceRect>,
    pub faces: Faces,
}

impl Capture {
    /// This frame's fill: the next band of an unfinished face, or every face while no earlier
    /// frame saw anything (the estimate is black until one does). Advances the rotation.
    pub(super) fn fill_plan(&mut self) -> FillPlan {
        if self.seen.iter().sum::<u64>() == 0 {
            return self.whole_faces(Faces::ALL);
        }
        let mut plan = FillPlan {
            rects: Vec::new(),
            faces: Faces::NONE,
        };
        // The next band of an unfinished face: BAND_TEXELS texels (a whole face up to 128²).
        let n = self.size;
        let rows = (BAND_TEXELS / n).clamp(1, n);
        let bands = n.div_ceil(rows);
        let unfinished = !self.complete_faces().0 & 0x3f;
        let turn = (0..6 * bands)
            .map(|k| (self.fill_turn + k) % (6 * bands))
            .find(|t| unfinished & (1 << (t / bands)) != 0);
        if let Some(t) = turn {
            self.fill_turn = (t + 1) % (6 * bands);
            let (face, y0) = (t / bands, (t % bands) * rows);
            let band = FaceRect {
                face,
                x0: 0,
                y0,
                x1: n,
                y1: (y0 + rows).min(n),
            };
            plan.rects.push(band);
            plan.faces.0 |= 1 << face;
        }
        plan
    }

    pub(super) fn whole_faces(&self, faces: Faces) -> FillPlan {
        let n = self.size;
        let rects = (0..6)
            .filter(|f| faces.0 & (1 << f) != 0)
            .map(|face| FaceRect {
                face,
                x0: 0,
                y0: 0,
                x1: n,
                y1: n,
            })
            .collect();
        FillPlan { rects, faces }
    }
}

/// Refills every face not yet completely seen from what is seen now (the frames' fills leave an
/// unseen texel's estimate up to 24 frames old). Leaves their level 0 written (GENERAL) and
/// returns them, as `record_capture` does, for `record_lighting_update` or a MIP chain.
pub fn record_full_fill(
    ctx: &crate::context::Context,
    cmd: ash::vk::CommandBuffer,
    capture: &Capture,
    env: &crate::environment::Environment,
) -> Faces {
    let faces = Faces(!capture.complete_faces().0 & 0x3f);
    if !faces.is_empty() {
        super::face_write_barriers(ctx, cmd, &env.cube, faces);
        capture.record_fill(ctx, cmd, &capture.whole_faces(faces).rects);
    }
    faces
}
