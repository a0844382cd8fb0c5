//! What `/diagnostics` reports: the counters of everything received, applied and refused,
//! and the health figures.

use std::time::{Duration, Instant};

use crate::ros::clock::Nanos;

/// Counts of everything the node received, applied and refused, for `/diagnostics`.
#[derive(Debug, Default, Clone)]
pub struct Counters {
    /// Pose messages received.
    pub poses_received: u64,
    /// Poses refused (bad numbers, wrong frame, out of order).
    pub poses_rejected: u64,
    /// Scans received.
    pub scans_received: u64,
    /// Scans applied to the estimator.
    pub scans_applied: u64,
    /// Scans dropped as stale (older than the pose history or than `max_scan_age`).
    pub scans_dropped_stale: u64,
    /// Scans refused whole for any other reason.
    pub scans_rejected: u64,
    /// Scans applied after a newer scan (of another vehicle) was: to the beliefs as they stood.
    pub scans_applied_late: u64,
    /// Detections applied (matched, new, forced or tentative).
    pub detections_applied: u64,
    /// Detections rejected (alone or with their scan).
    pub detections_rejected: u64,
    /// `/clock` messages received.
    pub clock_messages: u64,
    /// Times ROS time jumped back and the node started over.
    pub clock_jumps_back: u64,
    /// Messages that could not be read (bad CDR).
    pub malformed_messages: u64,
    /// Writes that failed (send window full).
    pub publish_failures: u64,
}

/// The health figures `/diagnostics` reports beside the counters.
#[derive(Debug, Default)]
pub struct Health {
    /// Wall time of the last prediction step (s).
    pub step_last: f64,
    /// The longest prediction step since the last report (s).
    pub step_max: f64,
    /// The prediction steps' wall time since the last report (s).
    pub step_sum: f64,
    /// Prediction steps since the last report.
    pub steps: u64,
    /// Wall time of the last scan update (s).
    pub scan_update_last: f64,
    /// Stamp of the newest pose accepted.
    pub last_pose_stamp: Option<Nanos>,
    /// Stamp of the newest scan applied.
    pub last_scan_stamp: Option<Nanos>,
    /// When (wall time) and why input was last refused.
    pub last_refusal: Option<(Instant, String)>,
}

impl Health {
    /// Counts a prediction step of `step` s.
    pub fn record_step(&mut self, step: f64) {
        self.step_last = step;
        self.step_max = self.step_max.max(step);
        self.step_sum += step;
        self.steps += 1;
    }

    /// The mean prediction step since the last report (s), 0 when none ran.
    pub fn mean_step(&self) -> f64 {
        if self.steps > 0 {
            self.step_sum / self.steps as f64
        } else {
            0.0
        }
    }

    /// Starts the per-report step times over (the last step's time stays).
    pub fn reset_step_times(&mut self) {
        self.step_max = 0.0;
        self.step_sum = 0.0;
        self.steps = 0;
    }

    /// The last refusal's reason, if it came within `window` (wall time).
    pub fn recent_refusal(&self, window: Duration) -> Option<&str> {
        self.last_refusal
            .as_ref()
            .filter(|(at, _)| at.elapsed() < window)
            .map(|(_, reason)| reason.as_str())
    }
}
