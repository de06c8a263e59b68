//! The back camera through the NDK Camera2 API: ACameraManager → the first back-facing camera →
//! a repeating TEMPLATE_PREVIEW request into an AImageReader of YUV_420_888, and the capture
//! results' exposure matched to the images by timestamp. Opened on resume (with the CAMERA
//! permission), closed on pause.
//!
//! ndk-sys declares the camera2 functions but emits no link directive for them; the empty
//! `#[link(name = "camera2ndk")]` block below links libcamera2ndk.so.

use anyhow::{anyhow, bail, Context as _, Result};
use ndk::media::image_reader::{AcquireResult, Image, ImageFormat, ImageReader};
use ndk::native_window::NativeWindow;
use ndk_sys as sys;
use std::collections::VecDeque;
use std::ffi::{c_void, CStr, CString};
use std::ptr::null_mut;
use std::sync::Mutex;

use crate::background;
use crate::exposure::ExposureMetadata;
use crate::frame::choose_stream_size;
use crate::intrinsics::{self, Optics};
use crate::orientation::{self, Quarter};
use glam::DAffine2;
use renderer::capture::Intrinsics;

#[link(name = "camera2ndk")]
extern "C" {}

/// Stream width asked for: the capture pass needs coverage, not detail.
const MIN_STREAM_WIDTH: i32 = 640;
/// Images the reader holds (one being read, the rest queued by the camera).
const MAX_IMAGES: i32 = 4;

type Tag = sys::acamera_metadata_tag;

/// What the characteristics say about the chosen camera.
#[derive(Clone, Debug)]
pub struct CameraInfo {
    pub id: String,
    pub sensor_orientation: Quarter,
    /// `ACAMERA_LENS_INTRINSIC_CALIBRATION` and the pre-correction active array's size.
    pub calibration: Option<([f32; 5], [i32; 2])>,
    pub optics: Option<Optics>,
    /// First of `ACAMERA_LENS_INFO_AVAILABLE_APERTURES`.
    pub fixed_aperture: Option<f32>,
    /// `ACAMERA_SENSOR_INFO_TIMESTAMP_SOURCE` is REALTIME (same clock as sensor events).
    pub timestamp_realtime: bool,
    pub active_array: (i32, i32),
    pub stream: (i32, i32),
}

impl CameraInfo {
    /// Intrinsics of the view on a `w` x `h` display at `display_rotation`: the stream's `i`
    /// turned upright and scaled to cover the display.
    pub fn view_intrinsics(
        &self,
        i: &Intrinsics,
        display_rotation: Quarter,
        w: u32,
        h: u32,
    ) -> Intrinsics {
        let turn = orientation::image_to_display(self.sensor_orientation, display_rotation);
        let (r, rw, rh) = intrinsics::rotate(i, self.stream.0 as u32, self.stream.1 as u32, turn);
        intrinsics::fit_cover(&r, rw, rh, w, h)
    }

    /// `FrameUniforms::camera_uv` of the stream's frames behind the view of `view_intrinsics`,
    /// in a swapchain pre-rotated by `pre_rotation`.
    pub fn camera_uv(
        &self,
        display_rotation: Quarter,
        w: u32,
        h: u32,
        pre_rotation: Quarter,
    ) -> DAffine2 {
        background::camera_uv(
            self.stream.0 as u32,
            self.stream.1 as u32,
            self.sensor_orientation,
            display_rotation,
            w,
            h,
            pre_rotation,
        )
    }
}

/// One capture result's values, kept until its image arrives.
#[derive(Clone, Copy, Debug)]
pub struct FrameResult {
    pub timestamp_ns: i64,
    pub exposure: ExposureMetadata,
    pub focal_length_mm: Option<f32>,
}

/// State the camera threads write and the render thread reads (behind a stable Box: its address
/// is the callbacks' context).
struct Shared {
    results: Mutex<VecDeque<FrameResult>>,
    error: Mutex<Option<String>>,
}

pub struct Camera {
    manager: *mut sys::ACameraManager,
    device: *mut sys::ACameraDevice,
    session: *mut sys::ACameraCaptureSession,
    container: *mut sys::ACaptureSessionOutputContainer,
    output: *mut sys::ACaptureSessionOutput,
    target: *mut sys::ACameraOutputTarget,
    request: *mut sys::ACaptureRequest,
    // Declared after the camera handles: dropped after `Drop::drop` closed them.
    _window: Option<NativeWindow>,
    reader: Option<ImageReader>,
    shared: Box<Shared>,
    device_callbacks: Box<sys::ACameraDevice_StateCallbacks>,
    session_callbacks: Box<sys::ACameraCaptureSession_stateCallbacks>,
    capture_callbacks: Box<sys::ACameraCaptureSession_captureCallbacks>,
    pub info: CameraInfo,
}

fn check(status: sys::camera_status_t, what: &str) -> Result<()> {
    if status == sys::camera_status_t::ACAMERA_OK {
        Ok(())
    } else {
        Err(anyhow!("{what} failed: camera_status_t {}", status.0))
    }
}

/// A metadata entry with at least one value.
unsafe fn entry(
    meta: *const sys::ACameraMetadata,
    tag: Tag,
) -> Option<sys::ACameraMetadata_const_entry> {
    let mut e: sys::ACameraMetadata_const_entry = std::mem::zeroed();
    let ok =
        sys::ACameraMetadata_getConstEntry(meta, tag.0, &mut e) == sys::camera_status_t::ACAMERA_OK;
    (ok && e.count > 0).then_some(e)
}

unsafe fn i32s(meta: *const sys::ACameraMetadata, tag: Tag) -> Option<Vec<i32>> {
    entry(meta, tag).map(|e| std::slice::from_raw_parts(e.data.i32_, e.count as usize).to_vec())
}

unsafe fn f32s(meta: *const sys::ACameraMetadata, tag: Tag) -> Option<Vec<f32>> {
    entry(meta, tag).map(|e| std::slice::from_raw_parts(e.data.f, e.count as usize).to_vec())
}

unsafe fn i64_0(meta: *const sys::ACameraMetadata, tag: Tag) -> Option<i64> {
    entry(meta, tag).map(|e| *e.data.i64_)
}

unsafe fn u8_0(meta: *const sys::ACameraMetadata, tag: Tag) -> Option<u8> {
    entry(meta, tag).map(|e| *e.data.u8_)
}

/// Reads what the app needs from a camera's characteristics.
unsafe fn camera_info(id: &str, meta: *const sys::ACameraMetadata) -> Result<CameraInfo> {
    let orientation = i32s(meta, Tag::ACAMERA_SENSOR_ORIENTATION)
        .and_then(|v| Quarter::from_degrees(v[0]))
        .context("ACAMERA_SENSOR_ORIENTATION is missing or not a multiple of 90")?;
    // (left, top, width, height); for arrays starting at (0, 0) the same as right, bottom.
    let rect_size = |tag| {
        i32s(meta, tag)
            .filter(|v| v.len() >= 4 && v[2] > 0 && v[3] > 0)
            .map(|v| [v[2], v[3]])
    };
    let active = rect_size(Tag::ACAMERA_SENSOR_INFO_ACTIVE_ARRAY_SIZE)
        .context("ACAMERA_SENSOR_INFO_ACTIVE_ARRAY_SIZE is missing")?;
    let pre_correction =
        rect_size(Tag::ACAMERA_SENSOR_INFO_PRE_CORRECTION_ACTIVE_ARRAY_SIZE).unwrap_or(active);
    let calibration = f32s(meta, Tag::ACAMERA_LENS_INTRINSIC_CALIBRATION)
        .filter(|v| v.len() >= 5)
        .map(|v| ([v[0], v[1], v[2], v[3], v[4]], pre_correction));
    let focal = f32s(meta, Tag::ACAMERA_LENS_INFO_AVAILABLE_FOCAL_LENGTHS).map(|v| v[0]);
    let physical = f32s(meta, Tag::ACAMERA_SENSOR_INFO_PHYSICAL_SIZE).filter(|v| v.len() >= 2);
    let pixels = i32s(meta, Tag::ACAMERA_SENSOR_INFO_PIXEL_ARRAY_SIZE).filter(|v| v.len() >= 2);
    let optics = match (focal, physical, pixels) {
        (Some(f), Some(p), Some(n)) => Some(Optics {
            focal_length_mm: f,
            physical_size_mm: [p[0], p[1]],
            pixel_array: [n[0], n[1]],
            active_array: active,
        }),
        _ => None,
    };
    let fixed_aperture = f32s(meta, Tag::ACAMERA_LENS_INFO_AVAILABLE_APERTURES).map(|v| v[0]);
    let realtime = sys::acamera_metadata_enum_acamera_sensor_info_timestamp_source::ACAMERA_SENSOR_INFO_TIMESTAMP_SOURCE_REALTIME.0;
    let timestamp_realtime = i32s(meta, Tag::ACAMERA_SENSOR_INFO_TIMESTAMP_SOURCE)
        .is_some_and(|v| v[0] as u32 == realtime);
    // (format, width, height, input) quadruples.
    let yuv = sys::AIMAGE_FORMATS::AIMAGE_FORMAT_YUV_420_888.0 as i32;
    let output = sys::acamera_metadata_enum_acamera_scaler_available_stream_configurations::ACAMERA_SCALER_AVAILABLE_STREAM_CONFIGURATIONS_OUTPUT.0 as i32;
    let sizes: Vec<(i32, i32)> = i32s(meta, Tag::ACAMERA_SCALER_AVAILABLE_STREAM_CONFIGURATIONS)
        .unwrap_or_default()
        .chunks_exact(4)
        .filter(|c| c[0] == yuv && c[3] == output)
        .map(|c| (c[1], c[2]))
        .collect();
    let active_array = (active[0], active[1]);
    let stream = choose_stream_size(&sizes, active_array, MIN_STREAM_WIDTH)
        .context("the camera lists no YUV_420_888 output size")?;
    Ok(CameraInfo {
        id: id.to_owned(),
        sensor_orientation: orientation,
        calibration,
        optics,
        fixed_aperture,
        timestamp_realtime,
        active_array,
        stream,
    })
}

unsafe extern "C" fn on_disconnected(context: *mut c_void, _device: *mut sys::ACameraDevice) {
    let shared = &*(context as *const Shared);
    if let Ok(mut e) = shared.error.lock() {
        *e = Some("the camera was disconnected (another app took it?)".into());
    }
}

unsafe extern "C" fn on_error(context: *mut c_void, _device: *mut sys::ACameraDevice, error: i32) {
    let shared = &*(context as *const Shared);
    if let Ok(mut e) = shared.error.lock() {
        *e = Some(format!("camera device error {error}"));
    }
}

unsafe extern "C" fn on_session_state(_context: *mut c_void, _s: *mut sys::ACameraCaptureSession) {}

unsafe extern "C" fn on_capture_completed(
    context: *mut c_void,
    _session: *mut sys::ACameraCaptureSession,
    _request: *mut sys::ACaptureRequest,
    result: *const sys::ACameraMetadata,
) {
    let shared = &*(context as *const Shared);
    let Some(timestamp_ns) = i64_0(result, Tag::ACAMERA_SENSOR_TIMESTAMP) else {
        return;
    };
    let exposure = ExposureMetadata {
        exposure_time_ns: i64_0(result, Tag::ACAMERA_SENSOR_EXPOSURE_TIME),
        sensitivity: i32s(result, Tag::ACAMERA_SENSOR_SENSITIVITY).map(|v| v[0]),
        post_raw_boost: i32s(result, Tag::ACAMERA_CONTROL_POST_RAW_SENSITIVITY_BOOST).map(|v| v[0]),
        aperture: f32s(result, Tag::ACAMERA_LENS_APERTURE).map(|v| v[0]),
    };
    let focal_length_mm = f32s(result, Tag::ACAMERA_LENS_FOCAL_LENGTH).map(|v| v[0]);
    if let Ok(mut r) = shared.results.lock() {
        if r.len() == 32 {
            r.pop_front();
        }
        r.push_back(FrameResult {
            timestamp_ns,
            exposure,
            focal_length_mm,
        });
    }
}

impl Camera {
    /// Opens the first back-facing camera and starts streaming. Needs the CAMERA permission.
    pub fn open() -> Result<Camera> {
        // SAFETY: every handle is checked, owned by the returned Camera and released in Drop
        // (also when a later step fails: the partly built Camera is dropped).
        unsafe {
            let manager = sys::ACameraManager_create();
            if manager.is_null() {
                bail!("ACameraManager_create failed");
            }
            let shared = Box::new(Shared {
                results: Mutex::new(VecDeque::new()),
                error: Mutex::new(None),
            });
            let context = &*shared as *const Shared as *mut c_void;
            let mut camera = Camera {
                manager,
                device: null_mut(),
                session: null_mut(),
                container: null_mut(),
                output: null_mut(),
                target: null_mut(),
                request: null_mut(),
                _window: None,
                reader: None,
                device_callbacks: Box::new(sys::ACameraDevice_StateCallbacks {
                    context,
                    onDisconnected: Some(on_disconnected),
                    onError: Some(on_error),
                }),
                session_callbacks: Box::new(sys::ACameraCaptureSession_stateCallbacks {
                    context,
                    onClosed: Some(on_session_state),
                    onReady: Some(on_session_state),
                    onActive: Some(on_session_state),
                }),
                capture_callbacks: Box::new(sys::ACameraCaptureSession_captureCallbacks {
                    context,
                    onCaptureStarted: None,
                    onCaptureProgressed: None,
                    onCaptureCompleted: Some(on_capture_completed),
                    onCaptureFailed: None,
                    onCaptureSequenceCompleted: None,
                    onCaptureSequenceAborted: None,
                    onCaptureBufferLost: None,
                }),
                shared,
                info: CameraInfo {
                    id: String::new(),
                    sensor_orientation: Quarter::R0,
                    calibration: None,
                    optics: None,
                    fixed_aperture: None,
                    timestamp_realtime: false,
                    active_array: (0, 0),
                    stream: (0, 0),
                },
            };
            camera.info = camera.find_back_camera()?;
            camera.start()?;
            Ok(camera)
        }
    }

    unsafe fn find_back_camera(&self) -> Result<CameraInfo> {
        let mut list: *mut sys::ACameraIdList = null_mut();
        check(
            sys::ACameraManager_getCameraIdList(self.manager, &mut list),
            "ACameraManager_getCameraIdList",
        )?;
        let ids: Vec<CString> = (0..(*list).numCameras as usize)
            .map(|i| CStr::from_ptr(*(*list).cameraIds.add(i)).to_owned())
            .collect();
        sys::ACameraManager_deleteCameraIdList(list);
        let back = sys::acamera_metadata_enum_acamera_lens_facing::ACAMERA_LENS_FACING_BACK.0;
        let mut errors = Vec::new();
        for id in &ids {
            let mut meta: *mut sys::ACameraMetadata = null_mut();
            if sys::ACameraManager_getCameraCharacteristics(self.manager, id.as_ptr(), &mut meta)
                != sys::camera_status_t::ACAMERA_OK
            {
                continue;
            }
            let facing = u8_0(meta, Tag::ACAMERA_LENS_FACING);
            let info = if facing.map(u32::from) == Some(back) {
                Some(camera_info(&id.to_string_lossy(), meta))
            } else {
                None
            };
            sys::ACameraMetadata_free(meta);
            match info {
                Some(Ok(info)) => return Ok(info),
                Some(Err(e)) => errors.push(format!("camera {id:?}: {e:#}")),
                None => {}
            }
        }
        bail!(
            "no usable back-facing camera among {} camera(s){}",
            ids.len(),
            if errors.is_empty() {
                String::new()
            } else {
                format!(": {}", errors.join("; "))
            }
        )
    }

    unsafe fn start(&mut self) -> Result<()> {
        let (w, h) = self.info.stream;
        let reader = ImageReader::new(w, h, ImageFormat::YUV_420_888, MAX_IMAGES)
            .map_err(|e| anyhow!("AImageReader_new({w}x{h}, YUV_420_888): {e:?}"))?;
        let window = reader
            .window()
            .map_err(|e| anyhow!("AImageReader_getWindow: {e:?}"))?;
        let anw = window.ptr().as_ptr();
        self.reader = Some(reader);
        self._window = Some(window);
        let id = CString::new(self.info.id.clone())?;
        check(
            sys::ACameraManager_openCamera(
                self.manager,
                id.as_ptr(),
                &mut *self.device_callbacks,
                &mut self.device,
            ),
            "ACameraManager_openCamera",
        )?;
        check(
            sys::ACaptureSessionOutputContainer_create(&mut self.container),
            "ACaptureSessionOutputContainer_create",
        )?;
        check(
            sys::ACaptureSessionOutput_create(anw, &mut self.output),
            "ACaptureSessionOutput_create",
        )?;
        check(
            sys::ACaptureSessionOutputContainer_add(self.container, self.output),
            "ACaptureSessionOutputContainer_add",
        )?;
        check(
            sys::ACameraOutputTarget_create(anw, &mut self.target),
            "ACameraOutputTarget_create",
        )?;
        check(
            sys::ACameraDevice_createCaptureRequest(
                self.device,
                sys::ACameraDevice_request_template::TEMPLATE_PREVIEW,
                &mut self.request,
            ),
            "ACameraDevice_createCaptureRequest",
        )?;
        check(
            sys::ACaptureRequest_addTarget(self.request, self.target),
            "ACaptureRequest_addTarget",
        )?;
        check(
            sys::ACameraDevice_createCaptureSession(
                self.device,
                self.container,
                &*self.session_callbacks,
                &mut self.session,
            ),
            "ACameraDevice_createCaptureSession",
        )?;
        let mut requests = [self.request];
        check(
            sys::ACameraCaptureSession_setRepeatingRequest(
                self.session,
                &mut *self.capture_callbacks,
                1,
                requests.as_mut_ptr(),
                null_mut(),
            ),
            "ACameraCaptureSession_setRepeatingRequest",
        )?;
        Ok(())
    }

    /// The newest image, dropping older ones (`None` when nothing new arrived).
    pub fn latest_image(&self) -> Result<Option<Image>> {
        let Some(reader) = &self.reader else {
            return Ok(None);
        };
        match reader.acquire_latest_image() {
            Ok(AcquireResult::Image(i)) => Ok(Some(i)),
            Ok(AcquireResult::NoBufferAvailable | AcquireResult::MaxImagesAcquired) => Ok(None),
            Err(e) => Err(anyhow!("AImageReader_acquireLatestImage: {e:?}")),
        }
    }

    /// The capture result of the image stamped `timestamp_ns` (older results are discarded).
    pub fn take_result(&self, timestamp_ns: i64) -> Option<FrameResult> {
        let mut r = self.shared.results.lock().ok()?;
        while r.front().is_some_and(|f| f.timestamp_ns < timestamp_ns) {
            r.pop_front();
        }
        (r.front()?.timestamp_ns == timestamp_ns).then(|| r.pop_front())?
    }

    /// A device error or disconnection reported by the camera service since the last call.
    pub fn take_error(&self) -> Option<String> {
        self.shared.error.lock().ok()?.take()
    }
}

impl Drop for Camera {
    fn drop(&mut self) {
        // SAFETY: each handle is released once, in reverse order of creation; null ones skipped.
        unsafe {
            if !self.session.is_null() {
                sys::ACameraCaptureSession_stopRepeating(self.session);
                sys::ACameraCaptureSession_close(self.session);
            }
            if !self.device.is_null() {
                sys::ACameraDevice_close(self.device);
            }
            if !self.request.is_null() {
                sys::ACaptureRequest_free(self.request);
            }
            if !self.target.is_null() {
                sys::ACameraOutputTarget_free(self.target);
            }
            if !self.container.is_null() {
                sys::ACaptureSessionOutputContainer_free(self.container);
            }
            if !self.output.is_null() {
                sys::ACaptureSessionOutput_free(self.output);
            }
            // The reader (and its window) only after the device stopped writing into it.
            self._window = None;
            self.reader = None;
            if !self.manager.is_null() {
                sys::ACameraManager_delete(self.manager);
            }
        }
    }
}

/// An image's size and planes: the buffers (borrowed from the image) and their strides.
pub struct ImagePlanes<'a> {
    pub width: i32,
    pub height: i32,
    pub data: Vec<&'a [u8]>,
    pub planes: Vec<crate::frame::AndroidPlane>,
}

/// The planes of an image as the frame module describes them, with their buffers.
pub fn image_planes(image: &Image) -> Result<ImagePlanes<'_>> {
    let width = image
        .width()
        .map_err(|e| anyhow!("AImage_getWidth: {e:?}"))?;
    let height = image
        .height()
        .map_err(|e| anyhow!("AImage_getHeight: {e:?}"))?;
    let n = image
        .number_of_planes()
        .map_err(|e| anyhow!("AImage_getNumberOfPlanes: {e:?}"))?;
    let mut data = Vec::new();
    let mut planes = Vec::new();
    for i in 0..n {
        let d = image
            .plane_data(i)
            .map_err(|e| anyhow!("AImage_getPlaneData({i}): {e:?}"))?;
        let rs = image
            .plane_row_stride(i)
            .map_err(|e| anyhow!("AImage_getPlaneRowStride({i}): {e:?}"))?;
        let ps = image
            .plane_pixel_stride(i)
            .map_err(|e| anyhow!("AImage_getPlanePixelStride({i}): {e:?}"))?;
        planes.push(crate::frame::AndroidPlane::of(d, rs, ps));
        data.push(d);
    }
    Ok(ImagePlanes {
        width,
        height,
        data,
        planes,
    })
}
