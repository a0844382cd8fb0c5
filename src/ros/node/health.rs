//! What `/diagnostics` reports: the counters of everything received, applied and refused,
//! and the health figures.

use std::time::Instant;

use crate::ros::clock::Nanos;

// Health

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

#[derive(Debug, Default)]
pub(super) struct Health {
    pub(super) step_last: f64,
    pub(super) step_max: f64,
    pub(super) step_sum: f64,
    pub(super) steps: u64,
    pub(super) scan_update_last: f64,
    pub(super) last_pose_stamp: Option<Nanos>,
    pub(super) last_scan_stamp: Option<Nanos>,
    pub(super) last_refusal: Option<(Instant, String)>,
}
