//! On-device profiling without a profiler attached: a one-line summary per second for logcat, and
//! a trace in the Chrome trace-event JSON format (opens in Perfetto's UI, ui.perfetto.dev, and in
//! chrome://tracing) written to the app's files directory.
//!
//! CPU spans are measured with the monotonic clock around each pass's recording and the submit
//! and present calls; GPU spans are the per-pass timestamp-query durations
//! (`renderer::gpu::Timestamps`), placed on a "GPU" track one after the other from the frame's
//! submit time (queries give durations; the placement is approximate, the durations are not).

use std::fmt::Write as _;

/// Mean and maximum of a series.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Series {
    sum: f64,
    max: f64,
    n: u32,
}

impl Series {
    fn add(&mut self, v: f64) {
        self.sum += v;
        self.max = self.max.max(v);
        self.n += 1;
    }

    fn mean(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.sum / self.n as f64
        }
    }
}

/// Per-second statistics for the logcat summary.
#[derive(Clone, Debug)]
pub struct FrameStats {
    window_start_ns: i64,
    frames: u32,
    camera_frames: u32,
    cpu_ms: Series,
    gpu_total_ms: Series,
    /// Per pass, in first-seen order.
    passes: Vec<(&'static str, Series)>,
    orientation_age_ms: Series,
    unmatched: u32,
}

impl FrameStats {
    pub fn new(now_ns: i64) -> FrameStats {
        FrameStats {
            window_start_ns: now_ns,
            frames: 0,
            camera_frames: 0,
            cpu_ms: Series::default(),
            gpu_total_ms: Series::default(),
            passes: Vec::new(),
            orientation_age_ms: Series::default(),
            unmatched: 0,
        }
    }

    /// One presented frame: its CPU time, its GPU passes, and whether it carried a new camera
    /// frame (with the age of the orientation it was matched to, `None` when none matched).
    pub fn frame(&mut self, cpu_ms: f64, gpu: &[(&'static str, f64)], camera: Option<Option<f64>>) {
        self.frames += 1;
        self.cpu_ms.add(cpu_ms);
        if !gpu.is_empty() {
            self.gpu_total_ms.add(gpu.iter().map(|(_, ms)| ms).sum());
        }
        for &(name, ms) in gpu {
            match self.passes.iter_mut().find(|(n, _)| *n == name) {
                Some((_, s)) => s.add(ms),
                None => {
                    let mut s = Series::default();
                    s.add(ms);
                    self.passes.push((name, s));
                }
            }
        }
        if let Some(age) = camera {
            self.camera_frames += 1;
            match age {
                Some(ms) => self.orientation_age_ms.add(ms),
                None => self.unmatched += 1,
            }
        }
    }

    /// The summary line once at least a second has passed since the last one (then restarts).
    pub fn summary(&mut self, now_ns: i64) -> Option<String> {
        let elapsed = (now_ns - self.window_start_ns) as f64 * 1e-9;
        if elapsed < 1.0 {
            return None;
        }
        let mut line = format!(
            "{:.1} fps | cpu {:.2} ms (max {:.2}) | gpu {:.2} ms (max {:.2})",
            self.frames as f64 / elapsed,
            self.cpu_ms.mean(),
            self.cpu_ms.max,
            self.gpu_total_ms.mean(),
            self.gpu_total_ms.max,
        );
        for (name, s) in &self.passes {
            let _ = write!(line, ", {name} {:.2}", s.mean());
        }
        let _ = write!(
            line,
            " | camera {:.1} fps, orientation age {:.1} ms",
            self.camera_frames as f64 / elapsed,
            self.orientation_age_ms.mean()
        );
        if self.unmatched > 0 {
            let _ = write!(
                line,
                ", {} frame(s) not captured (no orientation or exposure)",
                self.unmatched
            );
        }
        *self = FrameStats::new(now_ns);
        Some(line)
    }
}

/// Which track an event goes on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Track {
    Cpu = 1,
    Gpu = 2,
    Camera = 3,
}

#[derive(Clone, Debug, PartialEq)]
struct Event {
    name: &'static str,
    track: Track,
    start_ns: i64,
    dur_ns: i64,
    frame: u64,
}

/// Trace events, kept in memory (bounded) and written as Chrome trace-event JSON.
#[derive(Clone, Debug)]
pub struct Trace {
    events: Vec<Event>,
    capacity: usize,
    dropped: u64,
    origin_ns: Option<i64>,
}

impl Trace {
    /// Keeps at most `capacity` events (later ones are counted as dropped).
    pub fn new(capacity: usize) -> Trace {
        Trace {
            events: Vec::new(),
            capacity,
            dropped: 0,
            origin_ns: None,
        }
    }

    pub fn len(&self) -> usize {
        self.events.len()
    }

    pub fn is_empty(&self) -> bool {
        self.events.is_empty()
    }

    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// A span from `start_ns` to `end_ns` (monotonic clock).
    pub fn span(
        &mut self,
        name: &'static str,
        track: Track,
        start_ns: i64,
        end_ns: i64,
        frame: u64,
    ) {
        if self.events.len() >= self.capacity {
            self.dropped += 1;
            return;
        }
        self.origin_ns.get_or_insert(start_ns);
        self.events.push(Event {
            name,
            track,
            start_ns,
            dur_ns: (end_ns - start_ns).max(0),
            frame,
        });
    }

    /// A frame's GPU passes, laid end to end from `submit_ns`.
    pub fn gpu_passes(&mut self, submit_ns: i64, passes: &[(&'static str, f64)], frame: u64) {
        let mut t = submit_ns;
        for &(name, ms) in passes {
            let d = (ms * 1e6).round() as i64;
            self.span(name, Track::Gpu, t, t + d, frame);
            t += d;
        }
    }

    /// The trace as Chrome trace-event JSON (serde_json: escaped strings, no bare NaN);
    /// `metadata` (device, driver, settings) goes into the top-level "metadata" object. Times are
    /// integer nanoseconds until written, so a reader's ts + dur is exactly the event's end.
    pub fn to_json(&self, metadata: &[(&str, String)]) -> String {
        use serde_json::{json, Value};
        let origin = self.origin_ns.unwrap_or(0);
        let micros = |ns: i64| Value::from(ns as f64 / 1000.0);
        let names = [
            (Track::Cpu, "CPU (render thread)"),
            (Track::Gpu, "GPU (timestamp queries)"),
            (Track::Camera, "camera"),
        ];
        let mut events: Vec<Value> = names
            .iter()
            .map(|(track, name)| {
                json!({"name": "thread_name", "ph": "M", "pid": 1, "tid": *track as u32,
                       "args": {"name": name}})
            })
            .collect();
        events.extend(self.events.iter().map(|e| {
            json!({"name": e.name, "cat": "arlight", "ph": "X", "pid": 1, "tid": e.track as u32,
                   "ts": micros(e.start_ns - origin), "dur": micros(e.dur_ns),
                   "args": {"frame": e.frame}})
        }));
        let mut meta = serde_json::Map::new();
        meta.insert("dropped_events".into(), self.dropped.into());
        for (k, v) in metadata {
            meta.insert((*k).into(), v.as_str().into());
        }
        json!({"displayTimeUnit": "ms", "traceEvents": events, "metadata": meta}).to_string()
    }

    /// Writes the JSON to `path` through a temporary file and a rename, so that a reader never
    /// sees half a file.
    pub fn write(
        &self,
        path: &std::path::Path,
        metadata: &[(&str, String)],
    ) -> std::io::Result<()> {
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, self.to_json(metadata))?;
        std::fs::rename(&tmp, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_summary_per_second() {
        let mut s = FrameStats::new(0);
        let gpu = [("capture", 1.0), ("forward", 3.0)];
        for i in 0..30 {
            s.frame(
                10.0 + i as f64 * 0.1,
                &gpu,
                (i % 2 == 0).then_some(Some(4.0)),
            );
            assert!(s.summary(i * 30_000_000).is_none());
        }
        s.frame(20.0, &gpu[..1], Some(None));
        let line = s.summary(1_000_000_000).unwrap();
        assert!(line.starts_with("31.0 fps | cpu "), "{line}");
        assert!(line.contains("(max 20.00)"), "{line}");
        assert!(line.contains("gpu 3.90 ms (max 4.00)"), "{line}");
        assert!(line.contains(", capture 1.00, forward 3.00"), "{line}");
        assert!(
            line.contains("camera 16.0 fps, orientation age 4.0 ms"),
            "{line}"
        );
        assert!(
            line.ends_with("1 frame(s) not captured (no orientation or exposure)"),
            "{line}"
        );
        // Restarted.
        assert!(s.summary(1_500_000_000).is_none());
        let line = s.summary(2_000_000_000).unwrap();
        assert!(line.starts_with("0.0 fps"), "{line}");
    }

    #[test]
    fn trace_is_valid_chrome_json() {
        let mut t = Trace::new(5);
        t.span("record", Track::Cpu, 1_000_000, 1_500_000, 7);
        t.gpu_passes(2_000_000, &[("capture", 0.25), ("forward", 1.5)], 7);
        t.span("frame \"odd\"\n", Track::Camera, 3_000_000, 2_000_000, 8);
        t.span("x", Track::Cpu, 0, 1, 9);
        t.span("over", Track::Cpu, 0, 1, 9);
        assert_eq!((t.len(), t.dropped()), (5, 1));
        let json = t.to_json(&[("device", "Adreno \\ 740".to_string())]);
        let v: serde_json::Value = serde_json::from_str(&json).unwrap();
        let events = v["traceEvents"].as_array().unwrap();
        assert_eq!(events.len(), 3 + 5);
        let spans: Vec<_> = events.iter().filter(|e| e["ph"] == "X").collect();
        assert_eq!(spans[0]["ts"], 0.0);
        assert_eq!(spans[0]["dur"], 500.0);
        // GPU passes end to end from the submit time.
        assert_eq!(
            (spans[1]["name"].as_str(), spans[1]["ts"].as_f64()),
            (Some("capture"), Some(1000.0))
        );
        assert_eq!(spans[2]["ts"], 1250.0);
        assert_eq!(spans[2]["dur"], 1500.0);
        assert_eq!(spans[2]["tid"], Track::Gpu as u32);
        assert_eq!(spans[3]["name"], "frame \"odd\"\n");
        assert_eq!(spans[3]["dur"], 0.0);
        assert_eq!(spans[3]["args"]["frame"], 8);
        assert_eq!(v["metadata"]["device"], "Adreno \\ 740");
        assert_eq!(v["metadata"]["dropped_events"], 1);
        let dir = std::env::temp_dir().join(format!("arlight-trace-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("arlight-trace.json");
        t.write(&path, &[]).unwrap();
        let back: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(back["traceEvents"].as_array().unwrap().len(), 8);
        assert!(!path.with_extension("json.tmp").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
