//! The node's outputs: the message buffers kept from one publication to the next, filled from
//! the estimator (through `convert`) and written through the [`Sink`].

use std::sync::Arc;
use std::time::Instant;

use super::health::Counters;
use super::inputs::RejectedAlone;
use super::sink::{Message, PublishError, Sink, Topic};
use super::state::Probmap;
use super::REFUSAL_WARN_WINDOW;
use crate::ros::convert::{self, Condition, HealthReport, ObstacleView, Rejection, ScanRefusal};
use crate::ros::msg::{
    DiagnosticArray, DiagnosticStatus, Float32MultiArray, KeyValue, MarkerArray, OccupancyGrid,
    PoseArray, Time,
};
use crate::ros::params::NodeParams;

/// The node's output messages, each in a buffer kept from one publication to the next; the
/// optional ones exist when `settings` enable them.
pub(super) struct Outputs {
    pub(super) map: Arc<OccupancyGrid>,
    pub(super) map_raw: Option<Arc<Float32MultiArray>>,
    /// By id - 1.
    pub(super) beliefs: Vec<Arc<OccupancyGrid>>,
    pub(super) beliefs_raw: Option<Arc<Float32MultiArray>>,
    /// By horizon, ascending.
    pub(super) predicted: Vec<Arc<OccupancyGrid>>,
    /// By horizon, ascending; empty without `publish.raw`.
    pub(super) predicted_raw: Vec<Arc<Float32MultiArray>>,
    pub(super) association: Arc<DiagnosticArray>,
    pub(super) markers: Arc<MarkerArray>,
    pub(super) diagnostics: Arc<DiagnosticArray>,
}

impl Outputs {
    /// Empty buffers for the topics `settings` enable (docs/INTERFACE.md).
    pub(super) fn new(settings: &NodeParams) -> Self {
        let l = settings.estimator.obstacle_count;
        let raw = settings.publish_raw;
        let horizons = &settings.prediction_horizons;
        Outputs {
            map: Arc::default(),
            map_raw: raw.then(Arc::default),
            beliefs: if settings.publish_belief_grids {
                (0..l).map(|_| Arc::default()).collect()
            } else {
                Vec::new()
            },
            beliefs_raw: raw.then(Arc::default),
            predicted: horizons.iter().map(|_| Arc::default()).collect(),
            predicted_raw: horizons
                .iter()
                .filter(|_| raw)
                .map(|_| Arc::default())
                .collect(),
            association: Arc::default(),
            markers: Arc::default(),
            diagnostics: Arc::default(),
        }
    }

    /// Whether any per-obstacle output is published.
    fn per_obstacle(&self) -> bool {
        !self.beliefs.is_empty() || self.beliefs_raw.is_some()
    }
}

/// With `vehicles`, each association status says whose scan it is: `vehicle`, the vehicle's
/// name, right after `scan_stamp` (the two name the scan). Nothing for the one default vehicle.
fn tag_vehicle(statuses: &mut [DiagnosticStatus], vehicle: Option<&str>) {
    let Some(name) = vehicle else { return };
    for status in statuses {
        let kv = KeyValue {
            key: "vehicle".into(),
            value: name.to_string(),
        };
        status.values.insert(1.min(status.values.len()), kv);
    }
}

/// The buffer to fill (cloned only if a sink still held it, which the DDS writer does not).
pub(super) fn buffer<T: Clone>(msg: &mut Arc<T>) -> &mut T {
    Arc::make_mut(msg)
}

/// Publishes through `sink`, counting a failed write.
pub(super) fn send(
    sink: &mut impl Sink,
    counters: &mut Counters,
    topic: Topic,
    msg: Message<'_>,
    now: Time,
) -> Result<(), PublishError> {
    sink.publish(topic, msg, now)
        .inspect_err(|_| counters.publish_failures += 1)
}

impl<S: Sink> Probmap<S> {
    /// Publishes the association statuses of an applied scan, in the message's order: the
    /// estimator's decisions (at message indices) and the detections the node `rejected` alone,
    /// the latter against D as it was before the scan (`detected_before`). Nothing for an empty
    /// scan.
    pub(super) fn publish_applied(
        &mut self,
        vehicle: usize,
        stamp: Time,
        rejected: &[RejectedAlone],
        detected_before: usize,
    ) {
        let decisions = &self.outcome.decisions;
        if decisions.is_empty() && rejected.is_empty() {
            return;
        }
        let threshold = self.threshold;
        let out = buffer(&mut self.outputs.association);
        convert::set_header(&mut out.header, stamp, &self.settings.frame_id);
        out.status.clear();
        let (mut alone, mut decided) = (rejected.iter().peekable(), decisions.iter().peekable());
        loop {
            let alone_first = match (alone.peek(), decided.peek()) {
                (None, None) => break,
                (Some(r), Some(d)) => r.index < d.detection_index,
                (r, _) => r.is_some(),
            };
            out.status.push(if alone_first {
                let r = alone.next().expect("peeked");
                let why = Rejection::Input(&r.error);
                convert::rejection_status(
                    r.index,
                    r.detection,
                    why,
                    threshold,
                    detected_before,
                    stamp,
                )
            } else {
                convert::association_status(decided.next().expect("peeked"), stamp)
            });
        }
        tag_vehicle(&mut out.status, self.vehicles[vehicle].name.as_deref());
        self.send_association();
    }

    /// Publishes a rejected status for each detection of a scan `msg` refused whole, as
    /// received, against D as it stands. Nothing for an empty scan.
    pub(super) fn publish_refused(
        &mut self,
        vehicle: usize,
        msg: &PoseArray,
        refusal: &ScanRefusal,
    ) {
        if msg.poses.is_empty() {
            return;
        }
        let (threshold, detected_before) = (self.threshold, self.estimator.tracks().len());
        let stamp = msg.header.stamp;
        let out = buffer(&mut self.outputs.association);
        convert::set_header(&mut out.header, stamp, &self.settings.frame_id);
        out.status.clear();
        out.status
            .extend(msg.poses.iter().enumerate().map(|(i, p)| {
                let detection = convert::detection_as_received(p);
                let why = Rejection::Scan(refusal);
                convert::rejection_status(i, detection, why, threshold, detected_before, stamp)
            }));
        tag_vehicle(&mut out.status, self.vehicles[vehicle].name.as_deref());
        self.send_association();
    }

    /// Publishes the association message as written.
    fn send_association(&mut self) {
        let now = self.now_stamp();
        let msg = Message::Statuses(&self.outputs.association);
        if let Err(e) = send(
            &mut self.sink,
            &mut self.counters,
            Topic::Association,
            msg,
            now,
        ) {
            self.note_refusal("publish", &format!("Publishing association failed: {e}"));
        }
    }

    /// Map_T, the per-obstacle beliefs and the markers, stamped with the beliefs' time.
    pub(super) fn publish_maps(&mut self) {
        let stamp = self.fuse_maps();
        self.send_maps(stamp);
    }

    /// What the maps read of the beliefs, into the outputs' buffers: Map_T (with every P_i(c)
    /// when per-obstacle outputs are on) and the markers. Returns the beliefs' stamp, which
    /// [`Self::send_maps`] takes: the beliefs may change between the two (a scan's prediction),
    /// the messages stay those of the beliefs fused here, as long as nothing fuses meanwhile.
    pub(super) fn fuse_maps(&mut self) -> Time {
        let stamp = self.timebase.to_stamp(self.estimator.time());
        if self.outputs.per_obstacle() {
            // Map_T and every P_i(c) in one pass over the beliefs.
            self.estimator.fused_map_and_occupancy(
                &mut self.map_work,
                &mut self.map_buf,
                &mut self.occupancy_buf,
            );
        } else {
            self.estimator
                .fused_map(&mut self.map_work, &mut self.map_buf);
        }
        self.fill_markers(stamp);
        stamp
    }

    /// The maps [`Self::fuse_maps`] left in the buffers, filled into their messages and
    /// written: `probability_map` (and raw), the belief grids and `beliefs_raw`, the markers.
    pub(super) fn send_maps(&mut self, stamp: Time) {
        let mut failed = self.publish_map(stamp).err();
        if self.outputs.per_obstacle() {
            failed = failed.or(self.publish_beliefs(stamp).err());
        }
        failed = failed.or(self.send_markers().err());
        if let Some(e) = failed {
            self.note_refusal("publish", &format!("Publishing maps failed: {e}"));
        }
    }

    /// Map_T as `probability_map` and, when enabled, `probability_map_raw`; the first failed
    /// write's error, every write tried.
    fn publish_map(&mut self, stamp: Time) -> Result<(), PublishError> {
        let (grid, frame) = (&self.settings.estimator.grid, &self.settings.frame_id);
        let now = self.now_stamp();
        let out = &mut self.outputs;
        convert::fill_occupancy_grid(grid, &self.map_buf, stamp, frame, buffer(&mut out.map));
        let (sink, counters) = (&mut self.sink, &mut self.counters);
        let mut failed = send(sink, counters, Topic::Map, Message::Grid(&out.map), now).err();
        if let Some(raw) = &mut out.map_raw {
            convert::fill_map_raw(grid, &self.map_buf, buffer(raw));
            let msg = Message::Array(raw);
            failed = failed.or(send(sink, counters, Topic::MapRaw, msg, now).err());
        }
        failed.map_or(Ok(()), Err)
    }

    /// Every P_i(c) as `beliefs/obstacle_<id>` and `beliefs_raw`, those enabled: every fill
    /// first (across the cores when large), then the writes in id order.
    fn publish_beliefs(&mut self, stamp: Time) -> Result<(), PublishError> {
        let (grid, frame) = (&self.settings.estimator.grid, &self.settings.frame_id);
        let now = self.now_stamp();
        let min_cells = convert::PARALLEL_FILL_MIN_CELLS;
        let out = &mut self.outputs;
        if !out.beliefs.is_empty() {
            let occupancy = &self.occupancy_buf;
            let holds = &mut self.grid_holds_undetected;
            holds.resize(out.beliefs.len(), false);
            let (mut changed, mut grids) = (Vec::new(), Vec::new());
            for (id, (msg, holds)) in (1..).zip(out.beliefs.iter_mut().zip(holds)) {
                let undetected = occupancy.is_undetected(id);
                if undetected && *holds {
                    convert::restamp_occupancy_grid(buffer(msg), stamp, frame);
                } else {
                    changed.push(occupancy.of(id));
                    grids.push(buffer(msg));
                }
                *holds = undetected;
            }
            convert::fill_belief_grids(grid, &changed, stamp, frame, &mut grids, min_cells);
        }
        let (sink, counters) = (&mut self.sink, &mut self.counters);
        let mut failed = None;
        for (id, msg) in (1..).zip(&out.beliefs) {
            let msg = Message::Grid(msg);
            failed = failed.or(send(sink, counters, Topic::Belief(id), msg, now).err());
        }
        if let Some(raw) = &mut out.beliefs_raw {
            let fields: Vec<&[f64]> = self.occupancy_buf.iter().collect();
            convert::fill_beliefs_raw(grid, &fields, buffer(raw), min_cells);
            let msg = Message::Array(raw);
            failed = failed.or(send(sink, counters, Topic::BeliefsRaw, msg, now).err());
        }
        failed.map_or(Ok(()), Err)
    }

    /// The detected obstacles' markers, into their message.
    fn fill_markers(&mut self, stamp: Time) {
        convert::fill_obstacle_markers(
            &self.settings.estimator.grid,
            self.estimator.tracks().iter().map(ObstacleView::from),
            stamp,
            &self.settings.frame_id,
            buffer(&mut self.outputs.markers),
        );
    }

    /// The markers [`Self::fill_markers`] wrote, on `obstacles`.
    fn send_markers(&mut self) -> Result<(), PublishError> {
        let now = self.now_stamp();
        let msg = Message::Markers(&self.outputs.markers);
        send(&mut self.sink, &mut self.counters, Topic::Markers, msg, now)
    }

    /// Node health on `/diagnostics`: WARN while waiting for `/clock` or when input was refused
    /// within [`REFUSAL_WARN_WINDOW`]. Step times are per report: they start over after it.
    pub(super) fn publish_diagnostics(&mut self) {
        let stamp = self.now_stamp();
        let condition = if self.ticker.is_none() {
            Condition::WaitingForClock
        } else if let Some(reason) = self.health.recent_refusal(REFUSAL_WARN_WINDOW) {
            Condition::RefusedRecently(reason)
        } else {
            Condition::Running
        };
        let report = HealthReport {
            name: &self.health_name,
            condition,
            belief_time: self.timebase.to_stamp(self.estimator.time()),
            obstacles_detected: self.estimator.tracks().len(),
            obstacle_count: self.settings.estimator.obstacle_count,
            counters: &self.counters,
            health: &self.health,
            vehicles: if self.settings.vehicles.is_empty() {
                &[]
            } else {
                &self.vehicles
            },
            scans_waiting: self.scans.len(),
            now: self.clock.now(),
            wall_now: Instant::now(),
        };
        let msg = buffer(&mut self.outputs.diagnostics);
        convert::fill_health_diagnostics(&report, stamp, &self.settings.frame_id, msg);
        self.health.reset_step_times();
        let msg = Message::Statuses(&self.outputs.diagnostics);
        let _ = send(
            &mut self.sink,
            &mut self.counters,
            Topic::Diagnostics,
            msg,
            stamp,
        );
    }
}
