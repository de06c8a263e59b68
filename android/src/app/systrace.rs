//! ATrace sections (libandroid's `ATrace_beginSection` / `ATrace_endSection`): they show as
//! slices on the app's thread in Perfetto / systrace captures with the `app` category
//! (`atrace --app=org.arlight` or Perfetto's "atrace userspace annotations"). Sections nest and
//! must end on the thread that began them; a guard ends its section when dropped. Cheap when no
//! trace is being captured.

use std::ffi::CStr;

/// Ends its section when dropped.
pub struct Section(());

impl Section {
    pub fn begin(name: &CStr) -> Section {
        // SAFETY: a valid NUL-terminated string; ATrace copies it.
        unsafe { ndk_sys::ATrace_beginSection(name.as_ptr()) };
        Section(())
    }
}

impl Drop for Section {
    fn drop(&mut self) {
        // SAFETY: pairs with the begin in `Section::begin` on this thread.
        unsafe { ndk_sys::ATrace_endSection() };
    }
}

/// Runs `f` inside a section named `name`.
pub fn section<R>(name: &CStr, f: impl FnOnce() -> R) -> R {
    let _s = Section::begin(name);
    f()
}

fn clock_ns(clock: u32) -> i64 {
    let mut ts = ndk_sys::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid out pointer; these clocks always exist on Linux.
    unsafe { ndk_sys::clock_gettime(clock as ndk_sys::clockid_t, &mut ts) };
    ts.tv_sec * 1_000_000_000 + ts.tv_nsec
}

/// CLOCK_MONOTONIC, ns: the base of the trace's CPU spans (`System.nanoTime`).
pub fn monotonic_ns() -> i64 {
    clock_ns(ndk_sys::CLOCK_MONOTONIC)
}

/// CLOCK_BOOTTIME, ns: the base of sensor events (`elapsedRealtimeNanos`).
pub fn boottime_ns() -> i64 {
    clock_ns(ndk_sys::CLOCK_BOOTTIME)
}
