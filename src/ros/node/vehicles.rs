//! The vehicles feeding the one map: the one default vehicle on `pose` and `detections`, or
//! each of `vehicles` on its own topics, with its frame, sensor, pose history and counts.

use super::health::Counters;
use super::sink::Sink;
use super::state::Probmap;
use super::{pose_hold, POSE_HISTORY_CAPACITY, POSE_HISTORY_MARGIN};
use crate::ros::clock::{nanos_from_secs, Nanos};
use crate::ros::msg::PoseArray;
use crate::ros::params::NodeParams;
use crate::ros::pose_history::PoseHistory;
use crate::sensor::SensorParams;

/// One vehicle feeding the map.
#[derive(Debug)]
pub struct Vehicle {
    /// Its name in `vehicles`; `None` for the one default vehicle.
    pub name: Option<String>,
    /// Its frame: `base_frame`, or `<name>/<base_frame>`.
    pub base_frame: String,
    /// Its own sensor; `None`: the estimator's (`sensor.*`).
    pub sensor: Option<SensorParams>,
    /// Its poses (`pose_source` pose or odometry).
    pub poses: PoseHistory,
    /// What it sent: its poses and scans, received, applied and refused (the node's
    /// [`Counters`] for everything of this vehicle's; the others stay 0).
    pub counts: Counters,
    /// Stamp of its newest accepted pose.
    pub last_pose_stamp: Option<Nanos>,
    /// Stamp of its last applied scan.
    pub last_scan_stamp: Option<Nanos>,
}

impl Vehicle {
    /// The vehicles `settings` describe: one per name of `vehicles`, or the one default.
    pub(super) fn all(settings: &NodeParams) -> Vec<Vehicle> {
        let history_span =
            nanos_from_secs(settings.estimator.max_scan_age.max(0.0)) + POSE_HISTORY_MARGIN;
        let new = |name: Option<String>, base_frame: String, sensor| Vehicle {
            name,
            base_frame,
            sensor,
            poses: PoseHistory::new(
                history_span,
                pose_hold(settings.pose_timeout),
                POSE_HISTORY_CAPACITY,
            ),
            counts: Counters::default(),
            last_pose_stamp: None,
            last_scan_stamp: None,
        };
        if settings.vehicles.is_empty() {
            return vec![new(None, settings.base_frame.clone(), None)];
        }
        settings
            .vehicles
            .iter()
            .map(|v| {
                let frame = v.prefixed(&settings.base_frame);
                new(Some(v.name.clone()), frame, Some(v.sensor.clone()))
            })
            .collect()
    }

    /// `reason` as noted for this vehicle: `Vehicle a: ...`, or as it is for the default one.
    pub(super) fn tell(&self, reason: String) -> String {
        match &self.name {
            Some(name) => format!("Vehicle {name}: {reason}"),
            None => reason,
        }
    }
}

impl<S: Sink> Probmap<S> {
    /// Applies a scan of `vehicle` at once when it cannot be out of order (one vehicle, no
    /// window, ROS time not started: refused then), else lets it wait in the queue and applies
    /// the scans now due.
    pub(super) fn queue_scan(&mut self, vehicle: usize, msg: PoseArray) {
        let now = self.clock.now().filter(|_| self.ticker.is_some());
        match now {
            Some(now) if self.vehicles.len() > 1 && self.settings.scan_reorder_window > 0.0 => {
                self.scans.push(vehicle, msg, now);
                self.release_due_scans(now);
            }
            _ => self.apply_vehicle_scan(vehicle, msg),
        }
    }

    /// Applies, oldest first, the waiting scans due at ROS time `now`.
    pub(super) fn release_due_scans(&mut self, now: Nanos) {
        while let Some(w) = self.scans.pop_due(now) {
            self.apply_vehicle_scan(w.vehicle, w.msg);
        }
    }

    /// Applies, oldest first, the waiting scans stamped at or before `t` (a tick to `t`).
    pub(super) fn release_scans_until(&mut self, t: Nanos) {
        while let Some(w) = self.scans.pop_until(t) {
            self.apply_vehicle_scan(w.vehicle, w.msg);
        }
    }

    /// Applies the waiting scans due at ROS time now (the loop's wake-up at
    /// [`Self::next_scan_release`]).
    pub(super) fn release_scans_now(&mut self) {
        if let Some(now) = self.clock.now() {
            self.release_due_scans(now);
        }
    }

    /// When (ROS time) the next waiting scan must be applied, if one waits.
    pub(super) fn next_scan_release(&self) -> Option<Nanos> {
        self.scans.next_deadline()
    }

    /// Counts an applied scan of `vehicle` stamped `stamp`: late when a newer one was applied
    /// before it.
    pub(super) fn count_applied(&mut self, vehicle: usize, stamp: Nanos) {
        let v = &mut self.vehicles[vehicle];
        v.counts.scans_applied += 1;
        v.last_scan_stamp = Some(stamp);
        if self.newest_applied.is_some_and(|newest| stamp < newest) {
            self.counters.scans_applied_late += 1;
        }
        self.newest_applied = Some(self.newest_applied.map_or(stamp, |n| n.max(stamp)));
    }

    /// ROS time jumped back: every vehicle's poses, the waiting scans (counted as dropped
    /// stale) and the newest applied stamp are forgotten.
    pub(super) fn forget_inputs(&mut self) {
        for w in self.scans.clear() {
            self.counters.scans_dropped_stale += 1;
            self.vehicles[w.vehicle].counts.scans_dropped_stale += 1;
        }
        for v in &mut self.vehicles {
            v.poses.clear();
        }
        self.newest_applied = None;
    }
}
