//! One frame of the pipeline, recorded the same way by every caller (`arlight render`, `profile`,
//! `view`, the desktop AR session and the Android app): the capture of a submitted camera frame,
//! the lighting update of what it changed, the shadow update when the lighting or the shadow
//! layout changed, the forward pass, a readback. Each stage sits between
//! GPU timestamps of its name, inside a debug label (`gpu::Timestamps::pass`). A `FrameSlot` is
//! the per-frame state that goes with it: a command buffer, its fence and its timestamps.

use crate::capture::{self, Capture};
use crate::context::Context;
use crate::convolve::{self, Lighting, LightingSchedule};
use crate::environment::Faces;
use crate::forward::{self, ForwardPass, FrameUniforms, SceneGpu, Target};
use crate::gpu::{self, Buffer, Destroy, Timestamps};
use crate::shadows::{self, ShadowGpu};
use anyhow::{anyhow, bail, Result};
use ash::vk;

/// The forward pass's inputs for one frame.
pub struct ForwardDraw<'a> {
    pub pass: &'a mut ForwardPass,
    pub target: &'a Target,
    pub scene: &'a SceneGpu,
    pub shadows: Option<&'a mut ShadowGpu>,
    pub uniforms: &'a FrameUniforms,
}

/// What one frame records. Stages without their inputs are skipped: no capture without a
/// `Capture` (or without a submitted camera frame), no lighting work when no face changed, no
/// shadow update unless `ShadowGpu::schedule` (`schedule_halfway` between the irradiance's two
/// halves) asks for one, no forward pass without a `ForwardDraw`, no readback without a buffer.
pub struct FrameWork<'a> {
    pub capture: Option<&'a mut Capture>,
    pub lighting: &'a Lighting,
    /// A live session's time-sliced lighting update (`convolve::schedule`); None: the whole
    /// update in the frame whose capture changed a face.
    pub schedule: Option<&'a mut LightingSchedule>,
    pub forward: Option<ForwardDraw<'a>>,
    /// The target's output is copied here after the pass (TRANSFER_SRC_OPTIMAL final layout).
    pub readback: Option<&'a Buffer>,
}

/// A stage of `record_frame`, as its `on_stage` callback sees it begin.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    Capture,
    Lighting,
    Shadows,
    Forward,
    Readback,
    /// Everything is recorded.
    Done,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Capture => "capture",
            Stage::Lighting => "lighting update",
            Stage::Shadows => "shadow update",
            Stage::Forward => "forward",
            Stage::Readback => "readback",
            Stage::Done => "done",
        }
    }
}

/// Records `work` into `cmd` (recording, `ts` reset in it). `on_stage` is called as each stage
/// begins and once at the end (`Stage::Done`): CPU-side tracing of the recording. Returns the
/// faces the capture changed (their MIP chains were recorded too, and the convolutions: whole, or
/// a slice of them with a `LightingSchedule`).
pub fn record_frame(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    ts: &mut Timestamps,
    work: FrameWork,
    on_stage: &mut dyn FnMut(Stage),
) -> Result<Faces> {
    let FrameWork {
        capture,
        lighting,
        schedule,
        forward,
        readback,
    } = work;
    let mut changed = Faces::NONE;
    if let Some(cap) = capture {
        on_stage(Stage::Capture);
        changed = ts.pass(ctx, cmd, "capture", || {
            capture::record_capture(ctx, cmd, cap, &lighting.env)
        });
    }
    on_stage(Stage::Lighting);
    // What the shadow follows: the environment it reads changed, or the lighting it reads was
    // recomputed (a sliced update finishes that in a cycle's second slice, in the schedule's first
    // cycle its first, maybe frames after).
    let (relit, halfway) = match schedule {
        Some(s) => {
            s.record(ctx, cmd, lighting, changed, ts);
            (s.relit(), s.halfway())
        }
        None => (
            convolve::record_lighting_update(ctx, cmd, lighting, changed, ts) > 0,
            false,
        ),
    };
    let shadow_trigger = if relit { Faces::ALL } else { changed };
    if let Some(mut f) = forward {
        if let Some(s) = f.shadows.as_deref_mut() {
            // Between the irradiance's two parts the shadow waits a frame (the next relights
            // it): it reads the lights, new, and the irradiance, still the old one.
            let rows = match halfway {
                true => s.schedule_halfway(),
                false => s.schedule(shadow_trigger),
            };
            if let Some(rows) = rows {
                on_stage(Stage::Shadows);
                ts.pass(ctx, cmd, "shadow update", || {
                    shadows::record_shadow_update(ctx, cmd, s, rows)
                });
            }
        }
        on_stage(Stage::Forward);
        ts.pass(ctx, cmd, "forward", || {
            forward::record_forward(ctx, cmd, f.pass, f.target, f.scene, f.shadows, f.uniforms)
        })?;
        if let Some(buffer) = readback {
            on_stage(Stage::Readback);
            ts.pass(ctx, cmd, "readback", || {
                forward::record_readback(ctx, cmd, f.target, buffer)
            });
        }
    }
    on_stage(Stage::Done);
    Ok(changed)
}

/// The per-frame state of a frame in flight: a command buffer, the fence its submission
/// signals, and the timestamps of its passes (read once the fence is waited for).
pub struct FrameSlot {
    pub cmd: vk::CommandBuffer,
    pub fence: vk::Fence,
    pub ts: Timestamps,
    in_flight: bool,
}

impl FrameSlot {
    /// A slot whose objects are named `name` (RenderDoc, validation messages).
    pub fn new(ctx: &Context, name: &str) -> Result<FrameSlot> {
        ctx.creating(name)?;
        // SAFETY: plain object creation on a live device; the guards free what was made on an
        // error path.
        let cmd = unsafe {
            ctx.device.allocate_command_buffers(
                &vk::CommandBufferAllocateInfo::default()
                    .command_pool(ctx.command_pool)
                    .level(vk::CommandBufferLevel::PRIMARY)
                    .command_buffer_count(1),
            )?[0]
        };
        let cmd = gpu::guard(ctx, cmd);
        ctx.creating(name)?;
        let fence = unsafe {
            ctx.device
                .create_fence(&vk::FenceCreateInfo::default(), None)?
        };
        let fence = gpu::guard(ctx, fence);
        let ts = Timestamps::new(ctx, 8)?;
        ctx.name(*cmd, name);
        ctx.name(*fence, name);
        Ok(FrameSlot {
            cmd: cmd.keep(),
            fence: fence.keep(),
            ts,
            in_flight: false,
        })
    }

    /// Resets the command buffer and begins recording it, with the timestamps reset. The slot
    /// must not be in flight (`wait` first).
    pub fn begin(&mut self, ctx: &Context) -> Result<vk::CommandBuffer> {
        if self.in_flight {
            bail!("a frame slot was begun while its last submission may still run");
        }
        // SAFETY: the command buffer is not pending (not in flight, checked above); its pool
        // allows individual resets (context.rs creates it with RESET_COMMAND_BUFFER).
        unsafe {
            ctx.device
                .reset_command_buffer(self.cmd, vk::CommandBufferResetFlags::empty())?;
            ctx.device.begin_command_buffer(
                self.cmd,
                &vk::CommandBufferBeginInfo::default()
                    .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
            )?;
        }
        self.ts.reset(ctx, self.cmd);
        Ok(self.cmd)
    }

    /// Ends recording and submits, waiting for `waits` (semaphore, stage) and signalling
    /// `signals` and the slot's fence.
    pub fn submit(
        &mut self,
        ctx: &Context,
        waits: &[(vk::Semaphore, vk::PipelineStageFlags)],
        signals: &[vk::Semaphore],
    ) -> Result<()> {
        let (wait_semaphores, wait_stages): (Vec<_>, Vec<_>) = waits.iter().copied().unzip();
        let cmds = [self.cmd];
        let submit = [vk::SubmitInfo::default()
            .wait_semaphores(&wait_semaphores)
            .wait_dst_stage_mask(&wait_stages)
            .command_buffers(&cmds)
            .signal_semaphores(signals)];
        // SAFETY: the buffer is recording (`begin`); the fence is unsignalled (created so, and
        // reset by `wait` after every signal).
        unsafe {
            ctx.device.end_command_buffer(self.cmd)?;
            ctx.device.queue_submit(ctx.queue, &submit, self.fence)?;
        }
        self.in_flight = true;
        Ok(())
    }

    /// Waits (at most `timeout_ns`) for the last submission and resets the fence; false when
    /// nothing was in flight. Its timestamps can be read after a true.
    pub fn wait(&mut self, ctx: &Context, timeout_ns: u64) -> Result<bool> {
        if !self.in_flight {
            return Ok(false);
        }
        // SAFETY: the fence belongs to this device; the wait is bounded.
        match unsafe { ctx.device.wait_for_fences(&[self.fence], true, timeout_ns) } {
            Ok(()) => {}
            Err(vk::Result::TIMEOUT) => bail!(
                "the GPU did not finish a frame within {:.0} s",
                timeout_ns as f64 * 1e-9
            ),
            Err(e) => return Err(anyhow!("waiting for the GPU failed: {e}")),
        }
        // SAFETY: signalled and no longer used by a pending submission.
        unsafe { ctx.device.reset_fences(&[self.fence])? };
        self.in_flight = false;
        Ok(true)
    }

    /// The one-shot use of a slot (headless renders, the virtual phone's session): begins,
    /// records with `record` (the command buffer and the slot's timestamps), submits, waits and
    /// returns the pass times.
    pub fn run(
        &mut self,
        ctx: &Context,
        record: impl FnOnce(vk::CommandBuffer, &mut Timestamps) -> Result<()>,
    ) -> Result<Vec<(&'static str, f64)>> {
        let cmd = self.begin(ctx)?;
        record(cmd, &mut self.ts)?;
        self.submit(ctx, &[], &[])?;
        self.wait(ctx, crate::context::SUBMISSION_TIMEOUT_NS)?;
        self.ts.read(ctx)
    }
}

impl Destroy for FrameSlot {
    /// Waits for the slot's last submission first, so only the caller's other uses of its
    /// objects matter.
    unsafe fn destroy(mut self, ctx: &Context) {
        // A failed wait (a timeout, a lost device): wait for the whole device, which returns
        // once it is idle or lost.
        if self.wait(ctx, 5_000_000_000).is_err() {
            let _ = ctx.device.device_wait_idle();
        }
        self.fence.destroy(ctx);
        self.cmd.destroy(ctx);
        self.ts.destroy(ctx);
    }
}
