//! The device side: `android_main` and its event loop. Thin structs hold the raw handles
//! (`gpu::Gpu`, `display::Display`, `camera::Camera`, `sensors::Sensors`); the decisions are the
//! host-tested functions of the crate's other modules.
//!
//! Lifecycle:
//! - InitWindow: the renderer (once per `android_main`), then the surface and the pre-rotated
//!   swapchain; TerminateWindow: the GPU drained, swapchain and surface destroyed. After a pause
//!   Android terminates the window and gives a new one on resume, so the surface is recreated.
//! - Resume: the rotation-vector sensor, the CAMERA permission (requested through JNI if needed;
//!   a refusal is said on screen with a toast and in logcat, and the app keeps rendering the
//!   stored environment), the camera. Pause: camera and sensor stopped, the trace written.
//! - Each frame: the newest camera image → frame description, intrinsics, exposure, orientation
//!   at its timestamp → the capture stage; then acquire, record (capture, lighting update,
//!   forward), submit, present; out-of-date and suboptimal swapchains are recreated.

mod camera;
mod display;
mod gpu;
mod java;
mod sensors;
mod systrace;

use android_activity::input::{InputEvent, MotionAction};
use android_activity::{AndroidApp, InputStatus, MainEvent, PollEvent};
use anyhow::{anyhow, Context as _, Result};
use glam::DQuat;
use renderer::ash::vk;
use renderer::capture::{Exposure, FrameCamera, Intrinsics, PanoToolsRadial, Response};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::orientation::{self, Quarter};
use crate::profile::{FrameStats, Trace, Track};
use crate::scene::{self, Scene};
use crate::swapchain::{transform_for_display, PresentOutcome};
use crate::{exposure, frame, intrinsics, sync};
use systrace::{monotonic_ns, section, Section};

const TRACE_FILE: &str = "arlight-trace.json";
/// Trace events kept (about 20 minutes at 30 fps).
const TRACE_EVENTS: usize = 300_000;
/// Vertical field of view of the view before the camera's intrinsics are known.
const DEFAULT_VFOV_DEG: f64 = 60.0;
/// Consecutive frame errors after which the display is given up until the next window.
const MAX_FRAME_ERRORS: u32 = 3;
/// A permission request with no dialog in sight for this long is taken as refused.
const REQUEST_TIMEOUT: Duration = Duration::from_secs(3);
const DENIED: &str = "arlight needs the camera to light the object with your surroundings. \
    Camera permission was refused: showing a stored environment instead. Enable it in Settings > \
    Apps > arlight > Permissions.";

#[no_mangle]
fn android_main(app: AndroidApp) {
    android_logger::init_once(
        android_logger::Config::default()
            .with_max_level(log::LevelFilter::Info)
            .with_tag("arlight"),
    );
    std::panic::set_hook(Box::new(|p| log::error!("arlight panicked: {p}")));
    let mut state = App::new(app);
    state.run();
    state.shutdown();
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Permission {
    Unknown,
    /// Asked; the answer is read when the activity resumes after the dialog.
    Requested,
    Granted,
    Denied,
}

struct App {
    android: AndroidApp,
    gpu: Option<gpu::Gpu>,
    gpu_failed: bool,
    display: Option<display::Display>,
    window_pending: bool,
    display_dirty: bool,
    display_rotation: Quarter,
    camera: Option<camera::Camera>,
    /// The capture intrinsics for the camera's stream (computed once per camera).
    camera_intrinsics: Option<Intrinsics>,
    /// The device's orientation (rotation-vector quaternion) when the last frame the capture
    /// took was exposed: the frame the background shows.
    shown_orientation: Option<DQuat>,
    sensors: Option<sensors::Sensors>,
    permission: Permission,
    resumed: bool,
    quit: bool,
    scene: Option<Scene>,
    touch: Option<(f32, f32)>,
    exposure: Option<f64>,
    last_exposure: Option<Exposure>,
    stats: FrameStats,
    trace: Trace,
    frame: u64,
    camera_frames: u64,
    rejected_frames: u64,
    last_submit_ns: Option<i64>,
    boot_minus_mono_ns: i64,
    package: String,
    /// Set on pause: the trace is written after the event is handled (the Java thread waits for
    /// the handling of Pause; the file can be tens of MB).
    trace_pending: bool,
    /// When the permission was requested while resumed: a request answered without a dialog
    /// ("don't ask again") never pauses the activity, so a long wait means a refusal.
    requested_at: Option<Instant>,
    /// Consecutive failed frames; the display is given up after `MAX_FRAME_ERRORS`.
    frame_errors: u32,
}

impl App {
    fn new(android: AndroidApp) -> App {
        let package = java::package_name(&android).unwrap_or_else(|e| {
            log::warn!("arlight: package name unknown ({e:#})");
            "org.arlight".into()
        });
        App {
            android,
            gpu: None,
            gpu_failed: false,
            display: None,
            window_pending: false,
            display_dirty: false,
            display_rotation: Quarter::R0,
            camera: None,
            camera_intrinsics: None,
            shown_orientation: None,
            sensors: None,
            permission: Permission::Unknown,
            resumed: false,
            quit: false,
            scene: None,
            touch: None,
            exposure: None,
            last_exposure: None,
            stats: FrameStats::new(monotonic_ns()),
            trace: Trace::new(TRACE_EVENTS),
            frame: 0,
            camera_frames: 0,
            rejected_frames: 0,
            last_submit_ns: None,
            boot_minus_mono_ns: systrace::boottime_ns() - monotonic_ns(),
            package,
            trace_pending: false,
            requested_at: None,
            frame_errors: 0,
        }
    }

    fn run(&mut self) {
        while !self.quit {
            let animating = self.resumed && self.display.is_some();
            let timeout = if animating {
                Duration::ZERO
            } else {
                Duration::from_millis(500)
            };
            let android = self.android.clone();
            android.poll_events(Some(timeout), |event| self.on_event(event));
            if self.quit {
                break;
            }
            self.read_input();
            if self.trace_pending {
                self.trace_pending = false;
                self.write_trace();
            }
            if self.window_pending {
                self.window_pending = false;
                self.create_display();
            }
            if self.resumed && self.permission == Permission::Requested {
                self.poll_permission();
            }
            if self.resumed && self.display.is_some() {
                match self.frame() {
                    Ok(()) => self.frame_errors = 0,
                    Err(e) => {
                        self.frame_errors += 1;
                        log::error!("arlight: frame {}: {e:#}", self.frame);
                        // A broken swapchain or surface: start the window over, a few times.
                        self.destroy_display();
                        if self.frame_errors < MAX_FRAME_ERRORS {
                            self.window_pending = self.android.native_window().is_some();
                        } else {
                            java::toast(&self.android, &format!("arlight stopped drawing: {e:#}"));
                        }
                    }
                }
            }
        }
    }

    fn on_event(&mut self, event: PollEvent<'_>) {
        let PollEvent::Main(event) = event else {
            return;
        };
        match event {
            MainEvent::InitWindow { .. } => self.window_pending = true,
            MainEvent::TerminateWindow { .. } => {
                self.window_pending = false;
                self.destroy_display();
            }
            MainEvent::WindowResized { .. }
            | MainEvent::ConfigChanged { .. }
            | MainEvent::ContentRectChanged { .. } => self.display_dirty = true,
            MainEvent::Resume { .. } => {
                self.resumed = true;
                self.on_resume();
            }
            MainEvent::Pause => {
                self.resumed = false;
                self.on_pause();
            }
            MainEvent::LowMemory => log::warn!("arlight: low memory"),
            MainEvent::Destroy => self.quit = true,
            _ => {}
        }
    }

    fn create_display(&mut self) {
        let Some(window) = self.android.native_window() else {
            return;
        };
        if self.gpu.is_none() && !self.gpu_failed {
            match section(c"arlight: renderer start-up", gpu::Gpu::new) {
                Ok(g) => self.gpu = Some(g),
                Err(e) => {
                    self.gpu_failed = true;
                    log::error!("arlight: cannot start the renderer: {e:#}");
                    java::toast(
                        &self.android,
                        &format!("arlight cannot start Vulkan: {e:#}"),
                    );
                }
            }
        }
        self.refresh_display_rotation();
        let Some(gpu) = &self.gpu else {
            return;
        };
        match display::Display::new(&gpu.ctx, &gpu.pass, &window) {
            Ok(d) => {
                self.check_transform(&d);
                self.display = Some(d);
                self.display_dirty = false;
            }
            Err(e) => log::error!("arlight: cannot create the swapchain: {e:#}"),
        }
    }

    fn destroy_display(&mut self) {
        if let (Some(gpu), Some(d)) = (self.gpu.as_mut(), self.display.take()) {
            let _ = gpu.wait();
            // SAFETY: waiting for the device before its swapchain goes away.
            unsafe {
                let _ = gpu.ctx.device.device_wait_idle();
            }
            renderer::gpu::destroy(&gpu.ctx, d);
            if let Err(e) = gpu.renew_acquire_semaphore() {
                log::error!("arlight: {e:#}");
            }
        }
        self.last_submit_ns = None;
    }

    fn refresh_display_rotation(&mut self) {
        match java::display_rotation(&self.android) {
            Ok(r) => self.display_rotation = r,
            Err(e) => log::warn!(
                "arlight: display rotation unknown ({e:#}), keeping {:?}",
                self.display_rotation
            ),
        }
    }

    /// Android reports the display rotation as the surface's current transform; a mismatch
    /// means the projection and the camera image would disagree.
    fn check_transform(&self, d: &display::Display) {
        let expected = transform_for_display(self.display_rotation);
        if d.plan.pre_transform != expected
            && d.plan.pre_transform != vk::SurfaceTransformFlagsKHR::IDENTITY
        {
            log::warn!(
                "arlight: display rotation {:?} but surface transform {:?}",
                self.display_rotation,
                d.plan.pre_transform
            );
        }
    }

    fn on_resume(&mut self) {
        if self.sensors.is_none() {
            match sensors::Sensors::start(&self.package) {
                Ok(s) => {
                    log::info!("arlight: orientation from the {}", s.kind);
                    self.sensors = Some(s);
                }
                Err(e) => {
                    log::error!("arlight: no orientation sensor: {e:#}");
                    java::toast(
                        &self.android,
                        &format!("arlight: no orientation sensor ({e:#})"),
                    );
                }
            }
        }
        let granted = self.camera_granted();
        self.permission = match (self.permission, granted) {
            (_, true) => Permission::Granted,
            (Permission::Unknown, false) => {
                log::info!("arlight: requesting the CAMERA permission");
                java::request_camera_permission(&self.android);
                self.requested_at = Some(Instant::now());
                Permission::Requested
            }
            // Back from the dialog (or from Settings) without the permission.
            (_, false) => self.denied(),
        };
        self.open_camera();
        self.boot_minus_mono_ns = systrace::boottime_ns() - monotonic_ns();
    }

    fn camera_granted(&self) -> bool {
        java::camera_permission_granted(&self.android).unwrap_or_else(|e| {
            log::error!("arlight: checking the CAMERA permission failed: {e:#}");
            false
        })
    }

    /// The refusal, said on screen and in logcat; the app goes on with the stored environment.
    fn denied(&mut self) -> Permission {
        self.requested_at = None;
        log::error!("arlight: {DENIED}");
        java::toast(&self.android, DENIED);
        Permission::Denied
    }

    /// While a request is pending and the activity runs: granted, or refused without a dialog.
    fn poll_permission(&mut self) {
        if self.camera_granted() {
            self.permission = Permission::Granted;
            self.requested_at = None;
            self.open_camera();
        } else if self
            .requested_at
            .is_some_and(|t| t.elapsed() > REQUEST_TIMEOUT)
        {
            self.permission = self.denied();
        }
    }

    fn open_camera(&mut self) {
        if self.permission == Permission::Granted && self.camera.is_none() {
            match section(c"arlight: open camera", camera::Camera::open) {
                Ok(c) => {
                    log::info!(
                        "arlight: camera {} ({}x{} YUV_420_888 from a {}x{} active array, sensor \
                         orientation {}°, {} timestamps)",
                        c.info.id,
                        c.info.stream.0,
                        c.info.stream.1,
                        c.info.active_array.0,
                        c.info.active_array.1,
                        c.info.sensor_orientation.degrees(),
                        if c.info.timestamp_realtime {
                            "realtime"
                        } else {
                            "monotonic"
                        }
                    );
                    self.camera = Some(c);
                }
                Err(e) => {
                    log::error!("arlight: cannot open the camera: {e:#}");
                    java::toast(
                        &self.android,
                        &format!("arlight cannot open the camera: {e:#}"),
                    );
                }
            }
        }
    }

    fn on_pause(&mut self) {
        // A dialog (the permission's) pauses the activity: the answer is read on resume.
        self.requested_at = None;
        self.camera = None;
        self.camera_intrinsics = None;
        self.shown_orientation = None;
        if let Some(s) = self.sensors.take() {
            s.stop();
        }
        self.trace_pending = true;
    }

    fn shutdown(&mut self) {
        self.on_pause();
        self.trace_pending = false;
        self.write_trace();
        self.destroy_display();
        if let Some(g) = self.gpu.take() {
            g.destroy();
        }
    }

    fn trace_path(&self) -> Option<PathBuf> {
        self.android
            .external_data_path()
            .or_else(|| self.android.internal_data_path())
            .map(|d| d.join(TRACE_FILE))
    }

    fn write_trace(&self) {
        if self.trace.is_empty() {
            return;
        }
        let Some(path) = self.trace_path() else {
            log::warn!("arlight: no files directory for the trace");
            return;
        };
        let mut meta = vec![
            ("app", "arlight".to_string()),
            ("frames", self.frame.to_string()),
            ("camera_frames", self.camera_frames.to_string()),
            ("ibl_quality", format!("{:?}", gpu::QUALITY)),
            ("env_face", gpu::ENV_FACE.to_string()),
        ];
        if let Some(g) = &self.gpu {
            meta.push(("device", g.ctx.device_description()));
        }
        match self.trace.write(&path, &meta) {
            Ok(()) => log::info!(
                "arlight: trace of {} events written to {}",
                self.trace.len(),
                path.display()
            ),
            Err(e) => log::error!("arlight: writing {}: {e}", path.display()),
        }
    }

    fn read_input(&mut self) {
        let Ok(mut iter) = self.android.input_events_iter() else {
            return;
        };
        let mut touch = None;
        while iter.next(|event| match event {
            InputEvent::MotionEvent(m) => {
                if matches!(m.action(), MotionAction::Down | MotionAction::Move) {
                    let p = m.pointer_at_index(0);
                    touch = Some((p.x(), p.y()));
                }
                InputStatus::Handled
            }
            _ => InputStatus::Unhandled,
        }) {}
        if touch.is_some() {
            self.touch = touch;
        }
    }

    /// The newest camera image into the capture stage. Returns what the statistics want: `None`
    /// without a new frame, `Some(None)` for a frame with no orientation at its timestamp,
    /// `Some(Some(age_ms))` for a submitted one.
    fn feed_camera(&mut self) -> Result<Option<Option<f64>>> {
        let (Some(cam), Some(gpu)) = (&self.camera, self.gpu.as_mut()) else {
            return Ok(None);
        };
        if let Some(e) = cam.take_error() {
            log::error!("arlight: {e}");
            java::toast(&self.android, &format!("arlight: {e}"));
            self.camera = None;
            return Ok(None);
        }
        let _s = Section::begin(c"arlight: camera frame");
        let t0 = monotonic_ns();
        let Some(image) = cam.latest_image()? else {
            return Ok(None);
        };
        let ts = image
            .timestamp()
            .map_err(|e| anyhow!("AImage_getTimestamp: {e:?}"))?;
        let camera::ImagePlanes {
            width: w,
            height: h,
            data,
            planes,
        } = camera::image_planes(&image)?;
        let (desc, layout) = frame::frame_desc(w, h, &planes)?;
        if self.camera_frames == 0 {
            log::info!(
                "arlight: first camera frame {w}x{h} {} strides {:?}",
                layout.name(),
                planes
                    .iter()
                    .map(|p| (p.row_stride, p.pixel_stride, p.len))
                    .collect::<Vec<_>>()
            );
        }
        self.camera_frames += 1;
        let result = cam.take_result(ts);
        let intr = match self.camera_intrinsics {
            Some(i) => i,
            None => {
                let optics = cam.info.optics.map(|mut o| {
                    if let Some(f) = result.and_then(|r| r.focal_length_mm) {
                        o.focal_length_mm = f;
                    }
                    o
                });
                let (i, source) = intrinsics::camera_intrinsics(
                    cam.info.calibration,
                    optics.as_ref(),
                    w as u32,
                    h as u32,
                )
                .context("the camera reports neither an intrinsic calibration nor its optics")?;
                log::info!("arlight: intrinsics from the {source}: {i:?}");
                self.camera_intrinsics = Some(i);
                i
            }
        };
        let exposure = result
            .and_then(|r| exposure::exposure(&r.exposure, cam.info.fixed_aperture))
            .or(self.last_exposure);
        let Some(exposure) = exposure else {
            return Ok(Some(None));
        };
        self.last_exposure = Some(exposure);
        let sensor_time = sync::camera_time_to_sensor_time(
            ts,
            cam.info.timestamp_realtime,
            self.boot_minus_mono_ns,
        );
        let matched = self
            .sensors
            .as_ref()
            .and_then(|s| s.history.lock().ok().and_then(|h| h.at(sensor_time)));
        let Some((q, how)) = matched else {
            return Ok(Some(None));
        };
        let age_ms = match how {
            sync::Match::Interpolated => 0.0,
            sync::Match::Held(ns) => ns as f64 * 1e-6,
        };
        let camera = FrameCamera {
            width: w as u32,
            height: h as u32,
            intrinsics: intr,
            distortion: PanoToolsRadial::default(),
            world_from_camera: orientation::capture_world_from_camera(
                q,
                cam.info.sensor_orientation,
            ),
            exposure,
            response: Response::Srgb,
            white_balance: [1.0; 3],
            vignetting: renderer::capture::Vignetting::NONE,
        };
        let name = format!("camera frame {}", self.camera_frames);
        match gpu.submit_camera_frame(&name, &desc, &data, &camera) {
            Ok(_) => {
                self.shown_orientation = Some(q);
                self.exposure = Some(exposure::smooth_exposure(
                    self.exposure,
                    exposure::display_exposure(&exposure),
                    0.2,
                ));
            }
            Err(e) => {
                // The frame shown before stays, unless the pass lost it with this one.
                if !gpu.camera_frame_bound() {
                    self.shown_orientation = None;
                }
                self.rejected_frames += 1;
                if self.rejected_frames <= 5 {
                    log::error!("arlight: {e:#}");
                }
            }
        }
        drop(data);
        drop(image);
        self.trace.span(
            "camera frame",
            Track::Camera,
            t0,
            monotonic_ns(),
            self.frame,
        );
        Ok(Some(Some(age_ms)))
    }

    /// The device's orientation when the camera frame behind the object was taken, while the
    /// camera runs and the pass binds that frame (`None`: the environment cube is the background).
    fn background_orientation(&self) -> Option<DQuat> {
        let bound = self.gpu.as_ref().is_some_and(|g| g.camera_frame_bound());
        self.shown_orientation
            .filter(|_| bound && self.camera.is_some())
    }

    /// The on-screen camera, turned for the display: at the orientation of the camera frame
    /// behind the object when there is one, so that the object sits where that frame shows the
    /// ground whatever the camera's latency (the newest sample would run ahead of the picture);
    /// else at the newest orientation sample.
    fn view(&self) -> DQuat {
        let newest = || {
            self.sensors
                .as_ref()
                .and_then(|s| s.history.lock().ok().and_then(|h| h.newest()))
                .map(|(_, q)| q)
        };
        let q = self
            .background_orientation()
            .or_else(newest)
            // No sensor: upright portrait looking at the horizon.
            .unwrap_or_else(|| DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2));
        orientation::view_world_from_camera(q, self.display_rotation)
    }

    /// Intrinsics of the view on a display of `w` x `h`: the camera's, turned and fitted, or a
    /// default field of view before they are known.
    fn view_intrinsics(&self, w: u32, h: u32) -> Intrinsics {
        match (&self.camera, self.camera_intrinsics) {
            (Some(cam), Some(i)) => cam.info.view_intrinsics(&i, self.display_rotation, w, h),
            _ => {
                let f = 0.5 * h as f64 / (0.5 * DEFAULT_VFOV_DEG.to_radians()).tan();
                Intrinsics {
                    fx: f,
                    fy: f,
                    cx: 0.5 * w as f64,
                    cy: 0.5 * h as f64,
                }
            }
        }
    }

    fn frame(&mut self) -> Result<()> {
        let _frame = Section::begin(c"arlight: frame");
        let t_start = monotonic_ns();
        let times = {
            let gpu = self.gpu.as_mut().context("no renderer")?;
            section(c"arlight: wait for GPU", || gpu.wait())?
        };
        if let Some(submit) = self.last_submit_ns.take() {
            self.trace
                .gpu_passes(submit, &times, self.frame.saturating_sub(1));
        }
        // A bad camera frame costs that frame, not the display.
        let camera = self.feed_camera().unwrap_or_else(|e| {
            self.rejected_frames += 1;
            if self.rejected_frames <= 5 {
                log::error!("arlight: camera frame {}: {e:#}", self.camera_frames);
            }
            None
        });

        if self.display_dirty {
            self.display_dirty = false;
            self.refresh_display_rotation();
            let window = self.android.native_window().context("no window")?;
            let (gpu, display) = (
                self.gpu.as_ref().context("no renderer")?,
                self.display.as_mut().context("no display")?,
            );
            // SAFETY: no frame in flight (waited above); the old images may go.
            unsafe { gpu.ctx.device.device_wait_idle()? };
            let extent = vk::Extent2D {
                width: window.width().max(1) as u32,
                height: window.height().max(1) as u32,
            };
            display.recreate(&gpu.ctx, &gpu.pass, extent)?;
        }
        let acquired = self.gpu.as_ref().context("no renderer")?.acquired;
        let acquire = {
            let display = self.display.as_ref().context("no display")?;
            section(c"arlight: acquire", || display.acquire(acquired))?
        };
        let Some((index, suboptimal)) = acquire else {
            self.display_dirty = true;
            return Ok(());
        };

        let plan = self.display.as_ref().context("no display")?.plan;
        let (w, h) = (plan.display_extent.width, plan.display_extent.height);
        let view = self.view();
        let intr = self.view_intrinsics(w, h);
        let model = self.gpu.as_ref().context("no renderer")?.model;
        // The scene is set from the first orientation sample (until then it follows the view).
        let oriented = match &self.sensors {
            None => true,
            Some(s) => s.history.lock().is_ok_and(|h| !h.is_empty()),
        };
        let initial = scene::initial_scene(view, scene::DEVICE_HEIGHT_M, scene::OBJECT_DISTANCE_M);
        if self.scene.is_none() && oriented {
            log::info!(
                "arlight: ground {} m below the device, object at {:?}",
                -initial.ground_y,
                initial.object
            );
            self.scene = Some(initial);
        }
        let scene = self.scene.unwrap_or(initial);
        if let Some((x, y)) = self.touch.take() {
            let window = self.android.native_window();
            let (sx, sy) = window.map_or((1.0, 1.0), |win| {
                (
                    w as f64 / win.width().max(1) as f64,
                    h as f64 / win.height().max(1) as f64,
                )
            });
            if let Some(hit) = scene::ground_hit(
                view,
                &intr,
                x as f64 * sx,
                y as f64 * sy,
                scene.ground_y,
                scene::MAX_PLACE_DISTANCE_M,
            ) {
                if let Some(s) = self.scene.as_mut() {
                    s.object = hit;
                }
            }
        }
        let scene = self.scene.unwrap_or(initial);
        let matrices = scene::view_matrices(
            view,
            &intr,
            w,
            h,
            plan.rotation,
            &model,
            scene.object,
            0.05,
            200.0,
        );
        // The camera frame behind the object, turned and cropped as the view's intrinsics are.
        let shown = self.background_orientation().and(self.camera.as_ref());
        let camera_uv = shown.map(|c| c.info.camera_uv(self.display_rotation, w, h, plan.rotation));
        let exposure = self.exposure.unwrap_or(1.0) as f32;
        let (gpu, display) = (
            self.gpu.as_mut().context("no renderer")?,
            self.display.as_ref().context("no display")?,
        );
        let uniforms = gpu.uniforms(
            &matrices,
            exposure,
            w as f32 / h.max(1) as f32,
            camera_uv.as_ref(),
        );
        gpu.record(
            &display.targets[index as usize],
            &uniforms,
            &mut self.trace,
            self.frame,
        )?;
        let t_submit = monotonic_ns();
        section(c"arlight: submit", || {
            gpu.submit(display.rendered[index as usize])
        })?;
        self.last_submit_ns = Some(t_submit);
        let outcome = section(c"arlight: present", || display.present(&gpu.ctx, index));
        let t_end = monotonic_ns();
        self.trace
            .span("submit + present", Track::Cpu, t_submit, t_end, self.frame);
        self.trace
            .span("frame", Track::Cpu, t_start, t_end, self.frame);
        match outcome {
            PresentOutcome::Ok if !suboptimal => {}
            PresentOutcome::Ok | PresentOutcome::Suboptimal | PresentOutcome::OutOfDate => {
                self.display_dirty = true
            }
            PresentOutcome::SurfaceLost => {
                log::warn!("arlight: surface lost; waiting for a new window");
                self.destroy_display();
            }
            PresentOutcome::Failed(e) => return Err(anyhow!("vkQueuePresentKHR: {e}")),
        }
        self.stats
            .frame((t_end - t_start) as f64 * 1e-6, &times, camera);
        if let Some(line) = self.stats.summary(t_end) {
            let coverage = self
                .gpu
                .as_ref()
                .and_then(|g| g.capture.as_ref())
                .map(|c| c.coverage_fraction().0);
            match coverage {
                Some(c) => log::info!("arlight: {line} | sphere seen {:.0}%", 100.0 * c),
                None => log::info!("arlight: {line}"),
            }
        }
        self.frame += 1;
        Ok(())
    }
}
