//! The rotation-vector sensor (the game rotation vector when there is none) on its own thread and
//! looper, its samples pushed into a shared `OrientationHistory` for matching with camera frames.
//! Started on resume, stopped on pause (no sensor runs while the app is in the background).

use anyhow::{anyhow, bail, Result};
use std::ffi::CString;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;

use crate::orientation::rotation_vector_quat;
use crate::sync::OrientationHistory;

/// The looper identifier of the sensor queue (any positive number: no callback).
const SENSOR_IDENT: i32 = 1;
/// Requested sampling period: 5 ms (200 Hz), or the sensor's minimum delay if that is longer.
const PERIOD_US: i32 = 5_000;

pub struct Sensors {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    pub history: Arc<Mutex<OrientationHistory>>,
    /// "rotation vector" or "game rotation vector (no magnetometer: heading is arbitrary)".
    pub kind: &'static str,
}

struct Thread {
    package: CString,
    stop: Arc<AtomicBool>,
    history: Arc<Mutex<OrientationHistory>>,
}

impl Sensors {
    pub fn start(package: &str) -> Result<Sensors> {
        let package = CString::new(package)?;
        let stop = Arc::new(AtomicBool::new(false));
        // 64 samples at 200 Hz: 320 ms of history; frames may be held 50 ms past the newest one.
        let history = Arc::new(Mutex::new(OrientationHistory::new(64, 50_000_000)));
        let (tx, rx) = mpsc::channel();
        let t = Thread {
            package,
            stop: stop.clone(),
            history: history.clone(),
        };
        let thread = std::thread::Builder::new()
            .name("arlight-sensors".into())
            .spawn(move || run(t, tx))?;
        match rx.recv() {
            Ok(Ok(kind)) => Ok(Sensors {
                stop,
                thread: Some(thread),
                history,
                kind,
            }),
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(e)
            }
            Err(_) => {
                let _ = thread.join();
                bail!("the sensor thread ended before starting")
            }
        }
    }

    pub fn stop(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Sensors {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn run(t: Thread, ready: mpsc::Sender<Result<&'static str>>) {
    // SAFETY: plain NDK calls on this thread's own looper; every handle is released before return.
    unsafe {
        let looper = ndk_sys::ALooper_prepare(ndk_sys::ALOOPER_PREPARE_ALLOW_NON_CALLBACKS as i32);
        let manager = ndk_sys::ASensorManager_getInstanceForPackage(t.package.as_ptr());
        if manager.is_null() {
            let _ = ready.send(Err(anyhow!("ASensorManager_getInstanceForPackage failed")));
            return;
        }
        let rv = ndk_sys::ASENSOR_TYPE_ROTATION_VECTOR;
        let game = ndk_sys::ASENSOR_TYPE_GAME_ROTATION_VECTOR;
        let (sensor, kind, ty) = {
            let s = ndk_sys::ASensorManager_getDefaultSensor(manager, rv);
            if s.is_null() {
                let g = ndk_sys::ASensorManager_getDefaultSensor(manager, game);
                (
                    g,
                    "game rotation vector (no magnetometer: heading is arbitrary)",
                    game,
                )
            } else {
                (s, "rotation vector", rv)
            }
        };
        if sensor.is_null() {
            let _ = ready.send(Err(anyhow!(
                "this device has neither a rotation-vector nor a game-rotation-vector sensor"
            )));
            return;
        }
        let queue = ndk_sys::ASensorManager_createEventQueue(
            manager,
            looper,
            SENSOR_IDENT,
            None,
            std::ptr::null_mut(),
        );
        if queue.is_null() {
            let _ = ready.send(Err(anyhow!("ASensorManager_createEventQueue failed")));
            return;
        }
        if ndk_sys::ASensorEventQueue_enableSensor(queue, sensor) < 0 {
            ndk_sys::ASensorManager_destroyEventQueue(manager, queue);
            let _ = ready.send(Err(anyhow!("enabling the {kind} sensor failed")));
            return;
        }
        let period = PERIOD_US.max(ndk_sys::ASensor_getMinDelay(sensor));
        ndk_sys::ASensorEventQueue_setEventRate(queue, sensor, period);
        let _ = ready.send(Ok(kind));

        let mut events: [ndk_sys::ASensorEvent; 16] = std::mem::zeroed();
        while !t.stop.load(Ordering::Relaxed) {
            ndk_sys::ALooper_pollOnce(
                100,
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                std::ptr::null_mut(),
            );
            loop {
                let n =
                    ndk_sys::ASensorEventQueue_getEvents(queue, events.as_mut_ptr(), events.len());
                if n <= 0 {
                    break;
                }
                let Ok(mut history) = t.history.lock() else {
                    break;
                };
                for e in &events[..n as usize] {
                    if e.type_ != ty {
                        continue;
                    }
                    let d = e.__bindgen_anon_1.__bindgen_anon_1.data;
                    if let Some(q) = rotation_vector_quat(&d[..4]) {
                        history.push(e.timestamp, q);
                    }
                }
            }
        }
        ndk_sys::ASensorEventQueue_disableSensor(queue, sensor);
        ndk_sys::ASensorManager_destroyEventQueue(manager, queue);
    }
}
