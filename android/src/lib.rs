//! arlight on Android: a NativeActivity app in which the phone's back camera and rotation sensor
//! drive capture, image-based lighting and shadows live, with all rendering shared with the
//! desktop through `renderer`.
//!
//! The pure logic behind the device code is in host-testable modules (`cargo test --release -p
//! arlight-android` on the desktop):
//! - `background`: the camera frame behind the object, turned and cropped to the display;
//! - `frame`: `AImage` plane strides → the capture pass's `FrameDesc` (I420/YV12/NV12/NV21);
//! - `orientation`: rotation vector + sensor orientation + display rotation → `world_from_camera`;
//! - `intrinsics`: lens calibration or focal length and sensor size → pixels of the frame, turned
//!   and fitted to the display;
//! - `swapchain`: pre-rotation, extents and the other swapchain choices;
//! - `exposure`: capture-result exposure time, sensitivity and aperture → `Exposure`;
//! - `sync`: rotation-vector samples matched to frame timestamps;
//! - `scene`: ground plane, object placement and the view matrices (3-DoF tracking);
//! - `profile`: the per-second logcat summary and the trace JSON.
//!
//! The device code (`app`, compiled for `target_os = "android"` only) holds the raw NDK and Vulkan
//! handles in thin structs and calls these functions.

pub mod background;
pub mod exposure;
pub mod frame;
pub mod intrinsics;
pub mod orientation;
pub mod profile;
pub mod scene;
pub mod swapchain;
pub mod sync;

#[cfg(target_os = "android")]
mod app;
