//! Turning poses and scans into estimator inputs: frame checks, the pose at the stamp, the
//! vehicle-frame transform, per-detection checks, and the node's refusals.

use std::time::Instant;

use super::sink::Sink;
use super::state::Probmap;
use super::{FUTURE_TOLERANCE, MAX_DETECTIONS_PER_SCAN};
use crate::estimator::{DecisionKind, Scan};
use crate::grid::Pose2;
use crate::ros::clock::{secs_from_nanos, Nanos};
use crate::ros::convert::{self, InputError, Rejection, ScanRefusal};
use crate::ros::msg::{Odometry, PoseArray, PoseStamped, TFMessage, TransformStamped};
use crate::ros::odometry;
use crate::ros::params::PoseSource;
use crate::ros::tf::{Kind, Transform};
use crate::sensor::Detection;

/// A scan ready for the estimator.
pub(super) struct PreparedScan {
    /// The valid detections, in the map frame, with the vehicle pose at the stamp.
    pub(super) scan: Scan,
    /// The message index of each detection of `scan`.
    pub(super) index: Vec<usize>,
    /// The detections the node rejected alone, in the message's order.
    pub(super) rejected: Vec<RejectedAlone>,
}

/// How a scan's detections reach the map frame.
enum ScanFrame {
    /// They are in it.
    Map,
    /// In `base_frame`: by the vehicle pose at the stamp.
    Vehicle,
    /// `pose_source: tf`: by this transform from the scan's frame to the map frame.
    Tf(Transform),
}

/// A detection the node rejected before the estimator saw it.
pub(super) struct RejectedAlone {
    /// Its index in the message.
    pub(super) index: usize,
    /// As received (in the message's frame).
    pub(super) detection: Detection,
    /// Why.
    pub(super) error: InputError,
}

/// The kind under which a scan refusal is logged (throttled per kind).
fn refusal_kind(refusal: &ScanRefusal) -> &'static str {
    match refusal {
        ScanRefusal::NoClock => "scan",
        ScanRefusal::Frame { .. } => "scan_frame",
        ScanRefusal::Future { .. } => "scan_future",
        stale if stale.is_stale() => "scan_stale",
        ScanRefusal::NoPose(_) => "scan_pose",
        ScanRefusal::NoTransform { .. } => "scan_tf",
        ScanRefusal::Estimator(_) => "scan",
    }
}

/// Poses and scans received but not handled yet: the DDS readers in the node, queues in the
/// unit tests. A tick takes them before it predicts.
pub(super) trait ReadyInputs {
    /// The next pose waiting, if any; `Err` is an unreadable message.
    fn ready_pose(&mut self) -> Option<Result<PoseStamped, String>>;
    /// The next odometry waiting, if any; `Err` is an unreadable message. Only the node with
    /// `pose_source: odometry` reads any.
    fn ready_odometry(&mut self) -> Option<Result<Odometry, String>> {
        None
    }
    /// The next `/tf_static` (first) or `/tf` message waiting, if any, with its kind; `Err` is an
    /// unreadable message. Only the node with `pose_source: tf` reads any.
    fn ready_tf(&mut self) -> Option<(Result<TFMessage, String>, Kind)> {
        None
    }
    /// The next scan waiting, if any; `Err` is an unreadable message.
    fn ready_scan(&mut self) -> Option<Result<PoseArray, String>>;
    /// [`Self::ready_pose`] of vehicle `vehicle` (index in `vehicles`; 0 is the default one).
    fn ready_pose_of(&mut self, vehicle: usize) -> Option<Result<PoseStamped, String>> {
        (vehicle == 0).then(|| self.ready_pose()).flatten()
    }
    /// [`Self::ready_odometry`] of vehicle `vehicle`.
    fn ready_odometry_of(&mut self, vehicle: usize) -> Option<Result<Odometry, String>> {
        (vehicle == 0).then(|| self.ready_odometry()).flatten()
    }
    /// [`Self::ready_scan`] of vehicle `vehicle`.
    fn ready_scan_of(&mut self, vehicle: usize) -> Option<Result<PoseArray, String>> {
        (vehicle == 0).then(|| self.ready_scan()).flatten()
    }
}

impl<S: Sink> Probmap<S> {
    /// A pose on `pose` (`pose_source: pose`) of the first (or only) vehicle.
    pub(super) fn on_pose(&mut self, msg: PoseStamped) {
        self.on_vehicle_pose(0, msg);
    }

    /// An odometry on `odom` of the first (or only) vehicle.
    pub(super) fn on_odometry(&mut self, msg: Odometry) {
        self.on_vehicle_odometry(0, msg);
    }

    /// A scan on `detections` of the first (or only) vehicle.
    pub(super) fn on_scan(&mut self, msg: PoseArray) {
        self.on_vehicle_scan(0, msg);
    }

    /// A pose of `vehicle` on its `pose` (`pose_source: pose`): in the map frame, else refused.
    pub(super) fn on_vehicle_pose(&mut self, vehicle: usize, msg: PoseStamped) {
        let pose = if msg.header.frame_id != self.settings.frame_id {
            Err(format!(
                "Pose refused: frame {:?} is not the map frame {:?}",
                msg.header.frame_id, self.settings.frame_id
            ))
        } else {
            convert::pose2_of(&msg.pose)
                .map(|pose| (msg.header.stamp.to_nanos(), pose))
                .map_err(|e| format!("Pose refused: {e}"))
        };
        self.record_pose(vehicle, pose);
    }

    /// An odometry of `vehicle` on its `odom` (`pose_source: odometry`): from the map frame to
    /// the vehicle's frame (or an unnamed child frame), else refused as a bad pose is
    /// ([`odometry::vehicle_pose`]).
    pub(super) fn on_vehicle_odometry(&mut self, vehicle: usize, msg: Odometry) {
        let (map, base) = (&self.settings.frame_id, &self.vehicles[vehicle].base_frame);
        let pose =
            odometry::vehicle_pose(&msg, map, base).map_err(|e| format!("Pose refused: {e}"));
        self.record_pose(vehicle, pose);
    }

    /// A `/tf` or `/tf_static` message (`pose_source: tf`): each transform is a pose input,
    /// counted in `poses_received`, taken into the TF buffer or refused alone (a loop, a second
    /// parent, not a rigid transform: [`TfBuffer::insert`](crate::ros::tf::TfBuffer::insert)),
    /// counted in `poses_rejected` with the first refusal's reason noted. A refused transform
    /// changes nothing. A transform whose child frame is a vehicle's frame counts as that
    /// vehicle's pose too ([`Self::count_vehicle_transform`]).
    pub(super) fn on_tf(&mut self, msg: &TFMessage, kind: Kind) {
        self.counters.poses_received += msg.transforms.len() as u64;
        let mut first = None;
        for t in &msg.transforms {
            let taken = self.tf.insert_msg(t, kind);
            self.count_vehicle_transform(t, taken.is_ok());
            if let Err(e) = taken {
                self.counters.poses_rejected += 1;
                first.get_or_insert(e);
            }
        }
        if let Some(first) = first {
            let reason = format!("Transform on {} refused: {first}", kind.topic());
            self.note_refusal("tf", &reason);
        }
    }

    /// A transform `t` whose child frame is a vehicle's frame (`<name>/<base_frame>`, as
    /// published; not a frame below it) counts in that vehicle's `poses_received`, and in its
    /// `poses_rejected` unless `taken`; the stamp of the last one taken is its pose's age source
    /// (as a pose's: the buffer, unlike a pose history, may take one older than the newest),
    /// and the newest stamp of any vehicle's is the node's own pose age source.
    fn count_vehicle_transform(&mut self, t: &TransformStamped, taken: bool) {
        let Some(v) = self
            .vehicles
            .iter_mut()
            .find(|v| v.base_frame == t.child_frame_id)
        else {
            return;
        };
        v.counts.poses_received += 1;
        if taken {
            let stamp = t.header.stamp.to_nanos();
            v.last_pose_stamp = Some(stamp);
            self.health.last_pose_stamp = self.health.last_pose_stamp.max(Some(stamp));
        } else {
            v.counts.poses_rejected += 1;
        }
    }

    /// Counts a received pose of `vehicle` and puts it in its history at its stamp, or counts
    /// and notes why it is refused (its own checks' reason, or the history's: older than the
    /// newest). A refused pose touches nothing else.
    fn record_pose(&mut self, vehicle: usize, pose: Result<(Nanos, Pose2), String>) {
        self.counters.poses_received += 1;
        let v = &mut self.vehicles[vehicle];
        v.counts.poses_received += 1;
        let result = pose.and_then(|(stamp, pose)| {
            v.poses
                .push(stamp, pose)
                .map(|()| stamp)
                .map_err(|e| format!("Pose refused: {e}"))
        });
        match result {
            Ok(stamp) => {
                v.last_pose_stamp = Some(stamp);
                self.health.last_pose_stamp = Some(stamp);
            }
            Err(reason) => {
                v.counts.poses_rejected += 1;
                self.counters.poses_rejected += 1;
                let reason = v.tell(reason);
                self.note_refusal("pose", &reason);
            }
        }
    }

    /// A scan of `vehicle`: counted, refused at once as a flood, else applied now or, with
    /// several vehicles, when its turn in stamp order comes ([`ScanQueue`](super::reorder::ScanQueue)).
    pub(super) fn on_vehicle_scan(&mut self, vehicle: usize, msg: PoseArray) {
        self.counters.scans_received += 1;
        self.vehicles[vehicle].counts.scans_received += 1;
        if msg.poses.len() > MAX_DETECTIONS_PER_SCAN {
            self.counters.scans_rejected += 1;
            self.vehicles[vehicle].counts.scans_rejected += 1;
            self.counters.detections_rejected += msg.poses.len() as u64;
            let reason = format!(
                "Scan refused: {} detections, more than the {MAX_DETECTIONS_PER_SCAN} a scan may hold",
                msg.poses.len()
            );
            let reason = self.vehicles[vehicle].tell(reason);
            self.note_refusal("scan_flood", &reason);
            return;
        }
        self.queue_scan(vehicle, msg);
    }

    /// Applies the scan `msg` of `vehicle` (its detections in the map frame, by its sensor),
    /// publishes its statuses and the maps; or refuses it whole.
    pub(super) fn apply_vehicle_scan(&mut self, vehicle: usize, msg: PoseArray) {
        let started = Instant::now();
        let prepared = match self.prepare_scan(vehicle, &msg) {
            Ok(prepared) => prepared,
            Err(refusal) => return self.refuse_scan(vehicle, &msg, refusal),
        };
        let detected_before = self.estimator.tracks().len();
        // The decisions first: the statuses go out before the negative information and the
        // bookkeeping (`Estimator::decide_scan_into`), which wait for them.
        let sensor = self.vehicles[vehicle].sensor.as_ref();
        if let Err(e) = self
            .estimator
            .decide_scan_by(&prepared.scan, sensor, &mut self.outcome)
        {
            return self.refuse_scan(vehicle, &msg, ScanRefusal::Estimator(e));
        }
        // Back to the message's indices.
        for d in &mut self.outcome.decisions {
            d.detection_index = prepared.index[d.detection_index];
        }

        self.counters.scans_applied += 1;
        self.count_applied(vehicle, msg.header.stamp.to_nanos());
        let rejected = self.outcome.rejected() + prepared.rejected.len();
        self.counters.detections_rejected += rejected as u64;
        self.counters.detections_applied += self.outcome.applied() as u64;
        // The first rejected detection in the message's order says why.
        let by_estimator = self
            .outcome
            .decisions
            .iter()
            .find(|d| d.kind == DecisionKind::Rejected);
        let first = match (prepared.rejected.first(), by_estimator) {
            (Some(alone), Some(d)) if d.detection_index < alone.index => {
                Some(Rejection::Estimator(d.reason))
            }
            (Some(alone), _) => Some(Rejection::Input(&alone.error)),
            (None, d) => d.map(|d| Rejection::Estimator(d.reason)),
        };
        if let Some(first) = first {
            let reason = format!("{rejected} detection(s) of a scan rejected: {first}");
            let reason = self.vehicles[vehicle].tell(reason);
            self.note_refusal("detection", &reason);
        }
        self.health.last_scan_stamp = Some(msg.header.stamp.to_nanos());
        // From taking the scan to before publishing (docs/INTERFACE.md), its statuses first.
        self.health.scan_update_last = started.elapsed().as_secs_f64();
        self.publish_applied(
            vehicle,
            msg.header.stamp,
            &prepared.rejected,
            detected_before,
        );
        self.after_statuses(|me| {
            // A tick's maps waiting for these statuses go before the scan's own.
            me.send_tick_maps();
            me.estimator.finish_scan(&mut me.outcome);
            me.publish_maps();
        });
    }

    /// The scan in the map frame with the detections the node rejected alone, or why the whole
    /// scan is refused.
    pub(super) fn prepare_scan(
        &self,
        vehicle: usize,
        msg: &PoseArray,
    ) -> Result<PreparedScan, ScanRefusal> {
        let Some(now) = self.clock.now().filter(|_| self.ticker.is_some()) else {
            return Err(ScanRefusal::NoClock);
        };
        if self.settings.pose_source != PoseSource::Tf {
            // A frame the node cannot place is refused before a stamp ahead of time is.
            self.fixed_frame(vehicle, &msg.header.frame_id)?;
        }
        let stamp = msg.header.stamp.to_nanos();
        if stamp - now > FUTURE_TOLERANCE {
            return Err(ScanRefusal::Future {
                ahead: secs_from_nanos(stamp - now),
            });
        }
        let (pose, frame) = self.placement(vehicle, &msg.header.frame_id, stamp)?;

        let grid = &self.settings.estimator.grid;
        let mut detections = Vec::with_capacity(msg.poses.len());
        let mut index = Vec::with_capacity(msg.poses.len());
        let mut rejected = Vec::new();
        for (i, p) in msg.poses.iter().enumerate() {
            let in_map = convert::pose2_of(p).and_then(|local| {
                let pose = match &frame {
                    ScanFrame::Map => local,
                    ScanFrame::Vehicle => pose.transform(local),
                    // In 3-D, then onto the map plane (a tilted camera: Transform::to_pose2);
                    // pose2_of took the orientation, so only a non-finite z is left to refuse.
                    ScanFrame::Tf(map_from_frame) => Transform::from_pose(p)
                        .map(|d| (*map_from_frame * d).to_pose2())
                        .map_err(|_| InputError::NotFinite { what: "Position" })?,
                };
                convert::detection_in_field(grid, pose)
            });
            match in_map {
                Ok(d) => {
                    detections.push(d);
                    index.push(i);
                }
                Err(error) => rejected.push(RejectedAlone {
                    index: i,
                    detection: convert::detection_as_received(p),
                    error,
                }),
            }
        }
        let scan = Scan {
            stamp: self.timebase.to_secs(stamp),
            vehicle: pose,
            detections,
        };
        Ok(PreparedScan {
            scan,
            index,
            rejected,
        })
    }

    /// The pose of `vehicle` at `stamp` and how its scan in `frame` reaches the map frame.
    ///
    /// With `pose_source` `pose` or `odometry` the pose is the vehicle's history's and the frame
    /// `frame_id` or the vehicle's frame (`base_frame`, `<name>/<base_frame>` with `vehicles`);
    /// with `tf` both are TF's at the stamp: the vehicle pose is the transform `frame_id` <- the
    /// vehicle's frame, and a scan in any frame TF links to `frame_id` (a camera, a lidar) is
    /// carried by the transform `frame_id` <- that frame.
    fn placement(
        &self,
        vehicle: usize,
        frame: &str,
        stamp: Nanos,
    ) -> Result<(Pose2, ScanFrame), ScanRefusal> {
        let (s, base_frame) = (&self.settings, &self.vehicles[vehicle].base_frame);
        if s.pose_source == PoseSource::Tf {
            let map_from = |from: &str| {
                self.tf
                    .lookup(&s.frame_id, from, stamp)
                    .map_err(|error| ScanRefusal::NoTransform {
                        frame: from.to_string(),
                        error,
                    })
            };
            let pose = map_from(base_frame)?.to_pose2();
            let frame = if frame == s.frame_id {
                ScanFrame::Map
            } else {
                ScanFrame::Tf(map_from(frame)?)
            };
            return Ok((pose, frame));
        }
        let frame = self.fixed_frame(vehicle, frame)?;
        let poses = &self.vehicles[vehicle].poses;
        let pose = poses.at(stamp).map_err(ScanRefusal::NoPose)?;
        Ok((pose, frame))
    }

    /// Without TF: a scan of `vehicle` in `frame_id` or the vehicle's frame, else refused.
    fn fixed_frame(&self, vehicle: usize, frame: &str) -> Result<ScanFrame, ScanRefusal> {
        let (s, base_frame) = (&self.settings, &self.vehicles[vehicle].base_frame);
        if frame == s.frame_id {
            Ok(ScanFrame::Map)
        } else if frame == base_frame {
            Ok(ScanFrame::Vehicle)
        } else {
            Err(ScanRefusal::Frame {
                frame: frame.to_string(),
                map: s.frame_id.clone(),
                vehicle: base_frame.clone(),
            })
        }
    }

    /// Counts a scan refused whole (stale scans as dropped), notes why, and publishes a rejected
    /// status for each of its detections, as received.
    pub(super) fn refuse_scan(&mut self, vehicle: usize, msg: &PoseArray, refusal: ScanRefusal) {
        let counts = &mut self.vehicles[vehicle].counts;
        if refusal.is_stale() {
            self.counters.scans_dropped_stale += 1;
            counts.scans_dropped_stale += 1;
        } else {
            self.counters.scans_rejected += 1;
            counts.scans_rejected += 1;
        }
        self.counters.detections_rejected += msg.poses.len() as u64;
        let reason = self.vehicles[vehicle].tell(refusal.to_string());
        self.note_refusal(refusal_kind(&refusal), &reason);
        self.publish_refused(vehicle, msg, &refusal);
    }
}
