//! Turning poses and scans into estimator inputs: frame checks, the pose at the stamp, the
//! vehicle-frame transform, per-detection checks, and the node's refusals.

use std::time::Instant;

use super::sink::Sink;
use super::state::Probmap;
use super::{FUTURE_TOLERANCE, MAX_DETECTIONS_PER_SCAN};
use crate::error::ScanError;
use crate::estimator::{Decision, DecisionKind, Scan};
use crate::ros::clock::secs_from_nanos;
use crate::ros::convert;
use crate::ros::msg::{PoseArray, PoseStamped};
use crate::ros::pose_history::PoseLookupError;
use crate::sensor::Detection;

/// A scan ready for the estimator.
pub(super) struct PreparedScan {
    /// The valid detections, in the map frame, with the vehicle pose at the stamp.
    pub(super) scan: Scan,
    /// The message index of each detection of `scan`.
    pub(super) index: Vec<usize>,
    /// Decisions for the detections the node rejected alone (message indices).
    pub(super) rejected: Vec<Decision>,
}

/// How a scan was refused.
pub(super) enum Refusal {
    /// Counted as rejected.
    Rejected(&'static str, String),
    /// Counted as dropped stale.
    Stale(&'static str, String),
}

/// Poses and scans received but not handled yet: the DDS readers in the node, queues in the
/// unit tests. A tick takes them before it predicts.
pub(super) trait ReadyInputs {
    /// The next pose waiting, if any; `Err` is an unreadable message.
    fn ready_pose(&mut self) -> Option<Result<PoseStamped, String>>;
    /// The next scan waiting, if any; `Err` is an unreadable message.
    fn ready_scan(&mut self) -> Option<Result<PoseArray, String>>;
}

impl<S: Sink> Probmap<S> {
    pub(super) fn on_pose(&mut self, msg: PoseStamped) {
        self.counters.poses_received += 1;
        let result = if msg.header.frame_id != self.settings.frame_id {
            Err(format!(
                "Pose refused: frame {:?} is not the map frame {:?}",
                msg.header.frame_id, self.settings.frame_id
            ))
        } else {
            convert::pose2_of(&msg.pose)
                .map_err(|e| format!("Pose refused: {e}"))
                .and_then(|pose| {
                    let stamp = msg.header.stamp.to_nanos();
                    self.poses
                        .push(stamp, pose)
                        .map(|()| stamp)
                        .map_err(|e| format!("Pose refused: {e}"))
                })
        };
        match result {
            Ok(stamp) => self.health.last_pose_stamp = Some(stamp),
            Err(reason) => {
                self.counters.poses_rejected += 1;
                self.note_refusal("pose", &reason);
            }
        }
    }

    pub(super) fn on_scan(&mut self, msg: PoseArray) {
        self.counters.scans_received += 1;
        let started = Instant::now();
        if msg.poses.len() > MAX_DETECTIONS_PER_SCAN {
            self.counters.scans_rejected += 1;
            self.counters.detections_rejected += msg.poses.len() as u64;
            let reason = format!(
                "Scan refused: {} detections, more than the {MAX_DETECTIONS_PER_SCAN} a scan may hold",
                msg.poses.len()
            );
            self.note_refusal("scan_flood", &reason);
            return;
        }
        let prepared = match self.prepare_scan(&msg) {
            Ok(prepared) => prepared,
            Err(refusal) => return self.refuse_scan(&msg, refusal),
        };
        let mut decisions = match self.estimator.apply_scan(&prepared.scan) {
            Ok(decisions) => decisions,
            Err(e @ ScanError::TooOld { .. }) => {
                let reason = format!("Scan dropped: {e}");
                return self.refuse_scan(&msg, Refusal::Stale("scan_stale", reason));
            }
            Err(e) => {
                let reason = format!("Scan refused: {e}");
                return self.refuse_scan(&msg, Refusal::Rejected("scan", reason));
            }
        };
        // Back to the message's indices, with the detections the node rejected alone.
        for d in &mut decisions {
            d.detection_index = prepared.index[d.detection_index];
        }
        decisions.extend(prepared.rejected);
        decisions.sort_by_key(|d| d.detection_index);

        self.counters.scans_applied += 1;
        let rejected: Vec<&Decision> = decisions
            .iter()
            .filter(|d| d.kind == DecisionKind::Rejected)
            .collect();
        self.counters.detections_rejected += rejected.len() as u64;
        self.counters.detections_applied += (decisions.len() - rejected.len()) as u64;
        if let Some(first) = rejected.first() {
            let reason = format!(
                "{} detection(s) of a scan rejected: {}",
                rejected.len(),
                first.reason.as_deref().unwrap_or("no reason given")
            );
            self.note_refusal("detection", &reason);
        }
        self.health.last_scan_stamp = Some(msg.header.stamp.to_nanos());
        self.health.scan_update_last = started.elapsed().as_secs_f64();
        self.publish_association(msg.header.stamp, &decisions);
        self.publish_maps();
    }

    /// The scan in the map frame with the detections the node rejected alone, or why the whole
    /// scan is refused.
    pub(super) fn prepare_scan(&self, msg: &PoseArray) -> Result<PreparedScan, Refusal> {
        let Some(now) = self.clock.now().filter(|_| self.ticker.is_some()) else {
            return Err(Refusal::Rejected(
                "scan",
                "Scan refused: ROS time has not started (no /clock yet)".into(),
            ));
        };
        let frame = &msg.header.frame_id;
        let in_vehicle_frame = if *frame == self.settings.frame_id {
            false
        } else if *frame == self.settings.base_frame {
            true
        } else {
            return Err(Refusal::Rejected(
                "scan_frame",
                format!(
                    "Scan refused: frame {frame:?} is neither the map frame {:?} nor the vehicle frame {:?}",
                    self.settings.frame_id, self.settings.base_frame
                ),
            ));
        };
        let stamp = msg.header.stamp.to_nanos();
        if stamp - now > FUTURE_TOLERANCE {
            return Err(Refusal::Rejected(
                "scan_future",
                format!(
                    "Scan refused: stamped {:.3} s ahead of ROS time",
                    secs_from_nanos(stamp - now)
                ),
            ));
        }
        let vehicle = self.poses.at(stamp).map_err(|e| match e {
            PoseLookupError::OlderThanHistory { .. } => {
                Refusal::Stale("scan_stale", format!("Scan dropped: {e}"))
            }
            _ => Refusal::Rejected("scan_pose", format!("Scan refused: {e}")),
        })?;

        let grid = &self.settings.estimator.grid;
        let mut detections = Vec::with_capacity(msg.poses.len());
        let mut index = Vec::with_capacity(msg.poses.len());
        let mut rejected = Vec::new();
        for (i, p) in msg.poses.iter().enumerate() {
            let in_map = convert::pose2_of(p).and_then(|local| {
                let pose = if in_vehicle_frame {
                    vehicle.transform(local)
                } else {
                    local
                };
                convert::detection_in_field(grid, pose)
            });
            match in_map {
                Ok(d) => {
                    detections.push(d);
                    index.push(i);
                }
                Err(e) => rejected.push(self.rejected(
                    i,
                    convert::detection_as_received(p),
                    e.to_string(),
                )),
            }
        }
        let scan = Scan {
            stamp: self.timebase.to_secs(stamp),
            vehicle,
            detections,
        };
        Ok(PreparedScan {
            scan,
            index,
            rejected,
        })
    }

    pub(super) fn refuse_scan(&mut self, msg: &PoseArray, refusal: Refusal) {
        let (kind, reason) = match refusal {
            Refusal::Rejected(kind, reason) => {
                self.counters.scans_rejected += 1;
                (kind, reason)
            }
            Refusal::Stale(kind, reason) => {
                self.counters.scans_dropped_stale += 1;
                (kind, reason)
            }
        };
        self.counters.detections_rejected += msg.poses.len() as u64;
        let decisions: Vec<Decision> = msg
            .poses
            .iter()
            .enumerate()
            .map(|(i, p)| self.rejected(i, convert::detection_as_received(p), reason.clone()))
            .collect();
        self.note_refusal(kind, &reason);
        self.publish_association(msg.header.stamp, &decisions);
    }

    /// A detection the node rejected before the estimator saw it.
    pub(super) fn rejected(&self, index: usize, detection: Detection, reason: String) -> Decision {
        Decision {
            detection_index: index,
            detection,
            kind: DecisionKind::Rejected,
            obstacle: None,
            threshold: self.threshold,
            best: None,
            p_best: f64::NAN,
            scores: Vec::new(),
            detected_before: self.estimator.tracks().len(),
            p_error: f64::NAN,
            p_error_bounds: None,
            reason: Some(reason),
        }
    }
}
