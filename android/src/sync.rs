//! Matching rotation-vector samples to camera frame timestamps.
//!
//! Sensor events are stamped in `elapsedRealtimeNanos` (CLOCK_BOOTTIME). Camera frames
//! (`AImage_getTimestamp`, = `ACAMERA_SENSOR_TIMESTAMP`, the start of exposure) are in the same
//! base when `ACAMERA_SENSOR_INFO_TIMESTAMP_SOURCE` is REALTIME; when it is UNKNOWN they are only
//! monotonic (CLOCK_MONOTONIC on every device seen) and are shifted by boottime - monotonic, which
//! grows only while the device sleeps.

use glam::DQuat;
use std::collections::VecDeque;

/// A camera timestamp in the sensor events' time base.
pub fn camera_time_to_sensor_time(
    camera_ns: i64,
    source_is_realtime: bool,
    boottime_minus_monotonic_ns: i64,
) -> i64 {
    if source_is_realtime {
        camera_ns
    } else {
        camera_ns + boottime_minus_monotonic_ns
    }
}

/// How an orientation was found for a time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Match {
    /// Interpolated (slerp) between the samples either side.
    Interpolated,
    /// The time is after the newest sample by this much (ns): the newest one is used.
    Held(i64),
}

/// The last rotation-vector samples, oldest first, timestamps strictly increasing.
#[derive(Clone, Debug)]
pub struct OrientationHistory {
    samples: VecDeque<(i64, DQuat)>,
    capacity: usize,
    /// Times later than the newest sample by more than this get no orientation.
    pub max_hold_ns: i64,
}

impl OrientationHistory {
    /// Room for `capacity` samples (at 200 Hz, 64 samples cover 320 ms; camera timestamps lag
    /// delivery by one or two frames).
    pub fn new(capacity: usize, max_hold_ns: i64) -> OrientationHistory {
        OrientationHistory {
            samples: VecDeque::with_capacity(capacity),
            capacity: capacity.max(2),
            max_hold_ns,
        }
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    pub fn newest(&self) -> Option<(i64, DQuat)> {
        self.samples.back().copied()
    }

    /// Adds a sample; one not newer than the newest is dropped (sensor batches can repeat).
    pub fn push(&mut self, t_ns: i64, q: DQuat) {
        if self.samples.back().is_some_and(|(t, _)| *t >= t_ns) {
            return;
        }
        if self.samples.len() == self.capacity {
            self.samples.pop_front();
        }
        self.samples.push_back((t_ns, q));
    }

    pub fn clear(&mut self) {
        self.samples.clear();
    }

    /// The orientation at `t_ns`: interpolated between the samples around it, the newest one if
    /// `t_ns` is at most `max_hold_ns` after it, `None` before the oldest sample or too late.
    pub fn at(&self, t_ns: i64) -> Option<(DQuat, Match)> {
        let (t_new, q_new) = *self.samples.back()?;
        if t_ns >= t_new {
            let age = t_ns - t_new;
            return (age <= self.max_hold_ns).then_some((q_new, Match::Held(age)));
        }
        // First sample later than t_ns; the one before it is at or before t_ns.
        let i = self.samples.partition_point(|(t, _)| *t <= t_ns);
        if i == 0 {
            return None;
        }
        let (t0, q0) = self.samples[i - 1];
        let (t1, q1) = self.samples[i];
        let s = (t_ns - t0) as f64 / (t1 - t0) as f64;
        Some((q0.slerp(q1, s).normalize(), Match::Interpolated))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn angle_between(a: DQuat, b: DQuat) -> f64 {
        a.angle_between(b)
    }

    #[test]
    fn interpolates_holds_and_refuses() {
        let mut h = OrientationHistory::new(4, 20_000_000);
        assert!(h.at(0).is_none());
        let q = |deg: f64| DQuat::from_axis_angle(DVec3::Z, deg.to_radians());
        h.push(1_000, q(0.0));
        h.push(2_000, q(10.0));
        h.push(2_000, q(99.0)); // repeated timestamp: dropped
        h.push(1_500, q(99.0)); // older: dropped
        assert_eq!(h.len(), 2);
        let (m, how) = h.at(1_250).unwrap();
        assert_eq!(how, Match::Interpolated);
        assert!(angle_between(m, q(2.5)) < 1e-9);
        assert!(angle_between(h.at(1_000).unwrap().0, q(0.0)) < 1e-12);
        let (m, how) = h.at(2_000 + 5_000_000).unwrap();
        assert_eq!(how, Match::Held(5_000_000));
        assert!(angle_between(m, q(10.0)) < 1e-12);
        assert!(h.at(2_000 + 20_000_001).is_none());
        assert!(h.at(999).is_none());
        // Capacity: the oldest samples go.
        for i in 3..=6 {
            h.push(i * 1_000, q(10.0 * i as f64));
        }
        assert_eq!(h.len(), 4);
        assert!(h.at(2_500).is_none());
        assert!(angle_between(h.at(5_500).unwrap().0, q(55.0)) < 1e-9);
    }

    /// The rotation vector's sign is arbitrary (q and -q are the same rotation): interpolation
    /// must take the short way.
    #[test]
    fn sign_flips_take_the_short_way() {
        let mut h = OrientationHistory::new(8, 0);
        let a = DQuat::from_axis_angle(DVec3::X, 0.1);
        let b = -DQuat::from_axis_angle(DVec3::X, 0.3);
        h.push(0, a);
        h.push(100, b);
        let (m, _) = h.at(50).unwrap();
        assert!(angle_between(m, DQuat::from_axis_angle(DVec3::X, 0.2)) < 1e-9);
    }

    #[test]
    fn clock_bases() {
        assert_eq!(camera_time_to_sensor_time(5_000, true, 777), 5_000);
        assert_eq!(camera_time_to_sensor_time(5_000, false, 777), 5_777);
    }
}
