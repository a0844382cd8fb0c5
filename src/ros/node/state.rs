//! `Probmap`: the estimator and everything around it that the loop feeds, one owner, no
//! locks.

use std::time::{Duration, Instant};

use ros2_client::log::LogLevel;

use super::health::{Counters, Health};
use super::inputs::{ReadyInputs, RejectedAlone};
use super::log::Logger;
use super::wiring::{Output, Outputs};
use super::{
    pose_hold, INPUT_DEPTH, POSE_HISTORY_CAPACITY, POSE_HISTORY_MARGIN, REFUSAL_WARN_WINDOW,
};
use crate::error::ConfigError;
use crate::estimator::{Estimator, ScanOutcome};
use crate::map::{self, Occupancies};
use crate::ros::clock::{secs_from_nanos, ClockUpdate, Nanos, RosClock, Ticker, TimeBase};
use crate::ros::convert::{self, ObstacleView, Rejection, ScanRefusal};
use crate::ros::msg::{
    Clock, DiagnosticStatus, KeyValue, PoseArray, PoseStamped, RosMessage, Time,
};
use crate::ros::params::NodeParams;
use crate::ros::pose_history::PoseHistory;

// The owner of the estimator

/// The estimator and everything around it that the loop feeds: one owner, no locks.
pub(super) struct Probmap {
    pub(super) settings: NodeParams,
    pub(super) estimator: Estimator,
    pub(super) timebase: TimeBase,
    pub(super) clock: RosClock,
    pub(super) ticker: Option<Ticker>,
    pub(super) poses: PoseHistory,
    pub(super) outputs: Outputs,
    pub(super) log: Logger,
    pub(super) counters: Counters,
    pub(super) health: Health,
    pub(super) map_buf: Vec<f64>,
    /// The last applied scan's decisions, their buffers reused from scan to scan.
    pub(super) outcome: ScanOutcome,
    /// The map pass's workspace, reused from step to step.
    pub(super) map_work: map::Workspace,
    /// P_i(c) of every obstacle id, at id - 1, reused from step to step.
    pub(super) occupancy_buf: Occupancies,
    /// By id - 1: whether the obstacle's belief grid already holds the undetected obstacles'
    /// P_u(c), which does not change, so that while it stays undetected only its stamp is new.
    pub(super) grid_holds_undetected: Vec<bool>,
    pub(super) threshold: f64,
    pub(super) health_name: String,
}

impl Probmap {
    /// The node's state before time starts: no tick yet, empty pose history and buffers.
    pub(super) fn new(
        settings: NodeParams,
        estimator: Estimator,
        outputs: Outputs,
        log: Logger,
        health_name: String,
    ) -> Self {
        let grid = &settings.estimator.grid;
        let history_span =
            crate::ros::clock::nanos_from_secs(settings.estimator.max_scan_age.max(0.0))
                + POSE_HISTORY_MARGIN;
        Probmap {
            map_buf: Vec::with_capacity(grid.cells_xy()),
            outcome: ScanOutcome::default(),
            map_work: map::Workspace::new(),
            occupancy_buf: Occupancies::new(),
            grid_holds_undetected: Vec::new(),
            threshold: settings.estimator.association_space.threshold(grid),
            estimator,
            timebase: TimeBase { epoch: 0 },
            clock: RosClock::new(settings.use_sim_time),
            ticker: None,
            poses: PoseHistory::new(
                history_span,
                pose_hold(settings.pose_timeout),
                POSE_HISTORY_CAPACITY,
            ),
            outputs,
            log,
            counters: Counters::default(),
            health: Health::default(),
            health_name,
            settings,
        }
    }

    /// ROS time now as a stamp (zero before the first `/clock`).
    pub(super) fn now_stamp(&self) -> Time {
        Time::from_nanos(self.clock.now().unwrap_or(0))
    }

    /// (Re)starts the estimator at ROS time `t`: everything undetected, the timer due at once.
    ///
    /// The pose history is kept: at the first `/clock` it holds the poses that came before it,
    /// which are the vehicle's. Only a jump back clears it ([`Self::on_clock`]).
    pub(super) fn start_at(&mut self, t: Nanos) -> Result<(), ConfigError> {
        self.estimator = new_estimator(&self.settings)?;
        self.timebase = TimeBase { epoch: t };
        self.ticker = Some(Ticker::new(t, period_of_dt(self.settings.estimator.dt)));
        Ok(())
    }

    pub(super) fn note_refusal(&mut self, kind: &'static str, reason: &str) {
        self.health.last_refusal = Some((Instant::now(), reason.to_string()));
        let stamp = self.now_stamp();
        self.log.log_throttled(kind, LogLevel::Warn, stamp, reason);
    }

    // --- inputs ---

    pub(super) fn on_clock(&mut self, msg: Clock, inputs: &mut impl ReadyInputs) {
        self.counters.clock_messages += 1;
        let t = msg.clock.to_nanos();
        match self.clock.on_clock(t) {
            None => {}
            Some(ClockUpdate::Started) => {
                self.restart(t);
                let why = "ROS time started from /clock";
                self.log.log(LogLevel::Info, Time::from_nanos(t), why);
            }
            Some(ClockUpdate::JumpedBack { from }) => {
                self.counters.clock_jumps_back += 1;
                let why = format!(
                    "ROS time jumped back {:.3} s: beliefs and pose history reset",
                    secs_from_nanos(from - t)
                );
                // The poses describe a future that did not happen.
                self.poses.clear();
                self.restart(t);
                // Everything the node knew is gone: a WARN, and /diagnostics WARN for
                // REFUSAL_WARN_WINDOW, as for refused input.
                self.note_refusal("clock_jump", &why);
            }
            Some(ClockUpdate::Advanced) => {}
        }
        self.maybe_tick(inputs);
    }

    pub(super) fn restart(&mut self, t: Nanos) {
        if let Err(e) = self.start_at(t) {
            // The configuration was accepted at start; it cannot fail now.
            unreachable!("estimator refused a configuration it accepted at start: {e}");
        }
    }

    // --- the timer ---

    /// Ticks if the timer is due, after taking the inputs already waiting.
    pub(super) fn maybe_tick(&mut self, inputs: &mut impl ReadyInputs) {
        let Some(now) = self.clock.now() else { return };
        if !self.ticker.is_some_and(|t| t.is_due(now)) {
            return;
        }
        self.take_ready(inputs);
        if self.ticker.as_mut().is_some_and(|t| t.fire(now)) {
            self.tick(now);
        }
    }

    /// Handles the poses, then the scans, that were received before a tick predicts to "now"
    /// (at most [`INPUT_DEPTH`] of each, the most the readers hold, so that a flood cannot
    /// hold the timer back for ever).
    ///
    /// A busy node, or `/clock` faster than real time, can find a scan waiting behind a clock
    /// seconds ahead of it; predicting first would leave the scan older than the beliefs by more
    /// than `max_scan_age`, and it would be dropped as stale though it came in time. Poses go
    /// first, as a waiting scan may need the pose of its own instant.
    pub(super) fn take_ready(&mut self, inputs: &mut impl ReadyInputs) {
        for _ in 0..INPUT_DEPTH {
            let Some(taken) = inputs.ready_pose() else {
                break;
            };
            self.on_pose_taken(taken);
        }
        for _ in 0..INPUT_DEPTH {
            let Some(taken) = inputs.ready_scan() else {
                break;
            };
            self.on_scan_taken(taken);
        }
    }

    /// A pose as its reader gave it: handled, or counted as unreadable.
    pub(super) fn on_pose_taken(&mut self, taken: Result<PoseStamped, impl std::fmt::Display>) {
        match taken {
            Ok(msg) => self.on_pose(msg),
            Err(e) => self.on_malformed("pose", e),
        }
    }

    /// A scan as its reader gave it: handled, or counted as unreadable.
    pub(super) fn on_scan_taken(&mut self, taken: Result<PoseArray, impl std::fmt::Display>) {
        match taken {
            Ok(msg) => self.on_scan(msg),
            Err(e) => self.on_malformed("detections", e),
        }
    }

    /// Predicts to `now` and publishes the maps.
    pub(super) fn tick(&mut self, now: Nanos) {
        let started = Instant::now();
        self.estimator.predict_to(self.timebase.to_secs(now));
        let step = started.elapsed().as_secs_f64();
        let h = &mut self.health;
        h.step_last = step;
        h.step_max = h.step_max.max(step);
        h.step_sum += step;
        h.steps += 1;
        self.publish_maps();
    }

    /// When the system-clock timer is due, as a tokio instant.
    pub(super) fn next_tick_instant(&self) -> Option<tokio::time::Instant> {
        if self.clock.is_sim() {
            return None;
        }
        let next = self.ticker.as_ref()?.next();
        let wait = (next - crate::ros::clock::system_now()).max(0) as u64;
        Some(tokio::time::Instant::now() + Duration::from_nanos(wait))
    }

    // --- outputs ---

    pub(super) fn publish<T: RosMessage + Clone + Default>(
        counters: &mut Counters,
        out: &Output<T>,
    ) -> Result<(), String> {
        out.publish()
            .inspect_err(|_| counters.publish_failures += 1)
    }

    /// Publishes the association statuses of an applied scan, in the message's order: the
    /// estimator's decisions (at message indices) and the detections the node `rejected` alone,
    /// the latter against D as it was before the scan (`detected_before`). Nothing for an empty
    /// scan.
    pub(super) fn publish_applied(
        &mut self,
        stamp: Time,
        rejected: &[RejectedAlone],
        detected_before: usize,
    ) {
        let decisions = &self.outcome.decisions;
        if decisions.is_empty() && rejected.is_empty() {
            return;
        }
        let threshold = self.threshold;
        let out = self.outputs.association.msg_mut();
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
        self.send_association();
    }

    /// Publishes a rejected status for each detection of a scan `msg` refused whole, as
    /// received, against D as it stands. Nothing for an empty scan.
    pub(super) fn publish_refused(&mut self, msg: &PoseArray, refusal: &ScanRefusal) {
        if msg.poses.is_empty() {
            return;
        }
        let (threshold, detected_before) = (self.threshold, self.estimator.tracks().len());
        let stamp = msg.header.stamp;
        let out = self.outputs.association.msg_mut();
        convert::set_header(&mut out.header, stamp, &self.settings.frame_id);
        out.status.clear();
        out.status
            .extend(msg.poses.iter().enumerate().map(|(i, p)| {
                let detection = convert::detection_as_received(p);
                let why = Rejection::Scan(refusal);
                convert::rejection_status(i, detection, why, threshold, detected_before, stamp)
            }));
        self.send_association();
    }

    /// Publishes the association message as written.
    fn send_association(&mut self) {
        if let Err(e) = Self::publish(&mut self.counters, &self.outputs.association) {
            self.note_refusal("publish", &format!("Publishing association failed: {e}"));
        }
    }

    /// Map_T, the per-obstacle beliefs and the markers, stamped with the beliefs' time.
    pub(super) fn publish_maps(&mut self) {
        let s = &self.settings;
        let grid = &s.estimator.grid;
        let stamp = self.timebase.to_stamp(self.estimator.time());
        let per_obstacle = !self.outputs.beliefs.is_empty() || self.outputs.beliefs_raw.is_some();
        if per_obstacle {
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
        convert::fill_occupancy_grid(
            grid,
            &self.map_buf,
            stamp,
            &s.frame_id,
            self.outputs.map.msg_mut(),
        );
        let mut failed = Self::publish(&mut self.counters, &self.outputs.map).err();
        if let Some(raw) = &mut self.outputs.map_raw {
            convert::fill_map_raw(grid, &self.map_buf, raw.msg_mut());
            failed = failed.or(Self::publish(&mut self.counters, raw).err());
        }
        if per_obstacle {
            // Every fill first (across the cores when large), then the writes in id order.
            let min_cells = convert::PARALLEL_FILL_MIN_CELLS;
            if !self.outputs.beliefs.is_empty() {
                let occupancy = &self.occupancy_buf;
                let holds = &mut self.grid_holds_undetected;
                holds.resize(self.outputs.beliefs.len(), false);
                let (mut changed, mut grids) = (Vec::new(), Vec::new());
                for (id, (out, holds)) in (1..).zip(self.outputs.beliefs.iter_mut().zip(holds)) {
                    let undetected = occupancy.is_undetected(id);
                    if undetected && *holds {
                        convert::restamp_occupancy_grid(out.msg_mut(), stamp, &s.frame_id);
                    } else {
                        changed.push(occupancy.of(id));
                        grids.push(out.msg_mut());
                    }
                    *holds = undetected;
                }
                convert::fill_belief_grids(
                    grid,
                    &changed,
                    stamp,
                    &s.frame_id,
                    &mut grids,
                    min_cells,
                );
            }
            for out in &self.outputs.beliefs {
                failed = failed.or(Self::publish(&mut self.counters, out).err());
            }
            if let Some(raw) = &mut self.outputs.beliefs_raw {
                let fields: Vec<&[f64]> = self.occupancy_buf.iter().collect();
                convert::fill_beliefs_raw(grid, &fields, raw.msg_mut(), min_cells);
                failed = failed.or(Self::publish(&mut self.counters, raw).err());
            }
        }
        convert::fill_obstacle_markers(
            grid,
            self.estimator.tracks().iter().map(ObstacleView::from),
            stamp,
            &s.frame_id,
            self.outputs.markers.msg_mut(),
        );
        failed = failed.or(Self::publish(&mut self.counters, &self.outputs.markers).err());
        if let Some(e) = failed {
            self.note_refusal("publish", &format!("Publishing maps failed: {e}"));
        }
    }

    /// Node health on `/diagnostics`: WARN while waiting for `/clock` or when input was refused
    /// within [`REFUSAL_WARN_WINDOW`].
    pub(super) fn publish_diagnostics(&mut self) {
        let now = self.clock.now();
        let stamp = self.now_stamp();
        let c = self.counters.clone();
        let h = &mut self.health;
        let age = |t: Option<Nanos>| match (t, now) {
            (Some(t), Some(now)) => convert::fmt_e9(secs_from_nanos(now - t)),
            _ => "never".to_string(),
        };
        let recent_refusal = h
            .last_refusal
            .as_ref()
            .filter(|(at, _)| at.elapsed() < REFUSAL_WARN_WINDOW);
        let started = self.ticker.is_some();
        let (level, message) = if !started {
            (
                DiagnosticStatus::WARN,
                "waiting for /clock (use_sim_time is true)".to_string(),
            )
        } else if let Some((_, reason)) = recent_refusal {
            (
                DiagnosticStatus::WARN,
                format!("input refused recently: {reason}"),
            )
        } else {
            (DiagnosticStatus::OK, "running".to_string())
        };
        let mean_step = if h.steps > 0 {
            h.step_sum / h.steps as f64
        } else {
            0.0
        };
        let mut values: Vec<(&str, String)> = vec![
            ("belief_time", {
                let mut s = String::new();
                convert::write_stamp(&mut s, self.timebase.to_stamp(self.estimator.time()));
                s
            }),
            (
                "obstacles_detected",
                self.estimator.tracks().len().to_string(),
            ),
            (
                "obstacle_count",
                self.settings.estimator.obstacle_count.to_string(),
            ),
            ("step_time_last_s", convert::fmt_e9(h.step_last)),
            ("step_time_mean_s", convert::fmt_e9(mean_step)),
            ("step_time_max_s", convert::fmt_e9(h.step_max)),
            (
                "scan_update_time_last_s",
                convert::fmt_e9(h.scan_update_last),
            ),
            ("scans_received", c.scans_received.to_string()),
            ("scans_applied", c.scans_applied.to_string()),
            ("scans_dropped_stale", c.scans_dropped_stale.to_string()),
            ("scans_rejected", c.scans_rejected.to_string()),
            ("detections_applied", c.detections_applied.to_string()),
            ("detections_rejected", c.detections_rejected.to_string()),
            ("poses_received", c.poses_received.to_string()),
            ("poses_rejected", c.poses_rejected.to_string()),
            ("last_pose_age_s", age(h.last_pose_stamp)),
            ("last_scan_age_s", age(h.last_scan_stamp)),
            ("clock_messages", c.clock_messages.to_string()),
            ("clock_jumps_back", c.clock_jumps_back.to_string()),
            ("malformed_messages", c.malformed_messages.to_string()),
            ("publish_failures", c.publish_failures.to_string()),
        ];
        values.push((
            "last_refusal",
            h.last_refusal
                .as_ref()
                .map_or_else(String::new, |(_, r)| r.clone()),
        ));
        values.push((
            "last_refusal_age_wall_s",
            h.last_refusal.as_ref().map_or_else(
                || "never".to_string(),
                |(at, _)| convert::fmt_e9(at.elapsed().as_secs_f64()),
            ),
        ));
        // Step times are per report.
        h.step_max = 0.0;
        h.step_sum = 0.0;
        h.steps = 0;

        let name = self.health_name.clone();
        let frame = self.settings.frame_id.clone();
        let msg = self.outputs.diagnostics.msg_mut();
        convert::set_header(&mut msg.header, stamp, &frame);
        msg.status.clear();
        msg.status.push(DiagnosticStatus {
            level,
            name,
            message,
            hardware_id: String::new(),
            values: values
                .into_iter()
                .map(|(key, value)| KeyValue {
                    key: key.to_string(),
                    value,
                })
                .collect(),
        });
        let _ = Self::publish(&mut self.counters, &self.outputs.diagnostics);
    }

    pub(super) fn on_malformed(&mut self, topic: &'static str, e: impl std::fmt::Display) {
        self.counters.malformed_messages += 1;
        self.note_refusal("malformed", &format!("Unreadable message on {topic}: {e}"));
    }
}

/// dt (s) as the timer period (ns), at least 1 ns.
pub(super) fn period_of_dt(dt: f64) -> Nanos {
    crate::ros::clock::nanos_from_secs(dt).max(1)
}

/// The estimator `settings` describe, every obstacle undetected at time 0.
pub(super) fn new_estimator(settings: &NodeParams) -> Result<Estimator, ConfigError> {
    Estimator::new(settings.estimator.clone(), 0.0)
}

#[cfg(test)]
mod tests {
    use std::collections::VecDeque;
    use std::sync::Arc;

    use super::*;
    use crate::ros::clock::NANOS_PER_SEC;
    use crate::ros::msg::{Header, OccupancyGrid, Point, Pose, Quaternion};
    use crate::ros::params::NodeParams;

    impl<T: RosMessage + Clone + Default> Output<T> {
        fn detached() -> Self {
            Output {
                publisher: None,
                msg: Arc::new(T::default()),
            }
        }
    }

    /// The node's owner of the estimator on simulated time, without DDS: outputs fill their
    /// buffers and send nothing, logging goes nowhere.
    fn detached_probmap() -> Probmap {
        let mut settings = NodeParams::defaults();
        settings.use_sim_time = true;
        settings.log.stdout = false;
        let estimator = new_estimator(&settings).unwrap();
        let outputs = Outputs {
            map: Output::detached(),
            map_raw: None,
            beliefs: Vec::new(),
            beliefs_raw: None,
            association: Output::detached(),
            markers: Output::detached(),
            diagnostics: Output::detached(),
        };
        let log = Logger {
            handle: None,
            name: "probmap".into(),
            settings: settings.log.clone(),
            last: Vec::new(),
        };
        Probmap::new(settings, estimator, outputs, log, "probmap: health".into())
    }

    /// Messages received but not handled yet, as the DDS readers hold them.
    #[derive(Default)]
    struct Waiting {
        poses: VecDeque<PoseStamped>,
        scans: VecDeque<PoseArray>,
    }

    impl ReadyInputs for Waiting {
        fn ready_pose(&mut self) -> Option<Result<PoseStamped, String>> {
            self.poses.pop_front().map(Ok)
        }

        fn ready_scan(&mut self) -> Option<Result<PoseArray, String>> {
            self.scans.pop_front().map(Ok)
        }
    }

    fn header(secs: f64) -> Header {
        Header {
            stamp: Time::from_secs_f64(secs),
            frame_id: "map".into(),
        }
    }

    /// The vehicle at (-10, 0) facing +x.
    fn pose(secs: f64) -> PoseStamped {
        PoseStamped {
            header: header(secs),
            pose: Pose {
                position: Point {
                    x: -10.0,
                    y: 0.0,
                    z: 0.0,
                },
                orientation: Quaternion::IDENTITY,
            },
        }
    }

    /// One obstacle seen 3 m ahead of the vehicle.
    fn scan(secs: f64) -> PoseArray {
        PoseArray {
            header: header(secs),
            poses: vec![Pose {
                position: Point {
                    x: -7.0,
                    y: 0.0,
                    z: 0.0,
                },
                orientation: Quaternion::IDENTITY,
            }],
        }
    }

    fn clock(secs: f64) -> Clock {
        Clock {
            clock: Time::from_secs_f64(secs),
        }
    }

    /// The drop seen on a loaded machine under fast simulated time, made deterministic: a scan
    /// (and its pose) waits in the readers while a `/clock` 4 s ahead is handled first (the
    /// loop takes `/clock` first). The tick must take the scan before predicting; predicting
    /// first left the scan 4 s older than the beliefs, beyond `max_scan_age` (1 s), and it was
    /// dropped as stale.
    #[test]
    fn a_scan_waiting_behind_a_clock_far_ahead_is_applied_not_dropped() {
        let mut node = detached_probmap();
        let mut waiting = Waiting::default();
        node.on_pose(pose(99.9));
        node.on_clock(clock(100.0), &mut waiting);
        node.on_scan(scan(100.0));
        assert_eq!(node.counters.scans_applied, 1);

        waiting.poses.push_back(pose(101.0));
        waiting.scans.push_back(scan(101.0));
        node.on_clock(clock(105.0), &mut waiting);
        assert!(waiting.poses.is_empty() && waiting.scans.is_empty());
        assert_eq!(
            (
                node.counters.scans_applied,
                node.counters.scans_dropped_stale
            ),
            (2, 0)
        );
        // And the tick still ran: the beliefs are at the new clock.
        assert_eq!(
            node.timebase.to_nanos(node.estimator.time()),
            105 * NANOS_PER_SEC
        );
    }

    /// Poses received before the first `/clock` stay in the history when ROS time starts, and a
    /// scan waiting at the first `/clock` is applied with them (it came after time started as
    /// far as the node can tell, and before the first prediction).
    #[test]
    fn poses_and_a_scan_before_the_first_clock_are_kept() {
        let mut node = detached_probmap();
        node.on_pose(pose(49.8));
        node.on_pose(pose(49.9));
        let mut waiting = Waiting::default();
        waiting.scans.push_back(scan(50.0));
        node.on_clock(clock(50.0), &mut waiting);
        assert_eq!(node.poses.len(), 2);
        assert_eq!(
            (node.counters.scans_applied, node.counters.scans_rejected),
            (1, 0)
        );
        assert_eq!(node.estimator.tracks().len(), 1);
    }

    /// A jump back still forgets the poses: they lie in a future that did not happen.
    #[test]
    fn a_jump_back_clears_the_pose_history() {
        let mut node = detached_probmap();
        let mut waiting = Waiting::default();
        node.on_clock(clock(50.0), &mut waiting);
        node.on_pose(pose(50.0));
        node.on_clock(clock(10.0), &mut waiting);
        assert!(node.poses.is_empty());
        assert_eq!(node.counters.clock_jumps_back, 1);
    }

    /// The level of the one health status the node last published.
    fn health_level(node: &Probmap) -> u8 {
        node.outputs.diagnostics.msg.status[0].level
    }

    /// Regression: a jump back of ROS time was logged at INFO (through `restart`, as the first
    /// `/clock` is) and never noted as a refusal, so `/diagnostics` stayed OK although the node
    /// had thrown away every belief. Now it is a WARN and `/diagnostics` turns WARN; the first
    /// `/clock` is still no cause for one.
    #[test]
    fn a_jump_back_turns_diagnostics_warn_where_the_first_clock_does_not() {
        let mut node = detached_probmap();
        let mut waiting = Waiting::default();
        node.on_clock(clock(50.0), &mut waiting);
        node.publish_diagnostics();
        assert_eq!(health_level(&node), DiagnosticStatus::OK);
        assert!(node.health.last_refusal.is_none());

        node.on_clock(clock(10.0), &mut waiting);
        node.publish_diagnostics();
        assert_eq!(health_level(&node), DiagnosticStatus::WARN);
        let status = &node.outputs.diagnostics.msg.status[0];
        assert!(
            status.message.contains("ROS time jumped back 40.000 s"),
            "{}",
            status.message
        );
        let last = status.values.iter().find(|kv| kv.key == "last_refusal");
        assert!(last.is_some_and(|kv| kv.value.contains("jumped back")));
    }

    /// With its default outputs the node publishes every obstacle's P_i(c) as its grid and in
    /// beliefs_raw: each the estimator's own occupancy of that id, detected or not.
    #[test]
    fn published_beliefs_are_each_obstacles_occupancy() {
        let mut node = detached_probmap();
        let l = node.settings.estimator.obstacle_count;
        node.outputs.beliefs = (0..l).map(|_| Output::detached()).collect();
        node.outputs.beliefs_raw = Some(Output::detached());
        let mut waiting = Waiting::default();
        node.on_pose(pose(49.9));
        node.on_clock(clock(50.0), &mut waiting);
        // Before, at and after the first detection: an undetected obstacle's grid is written
        // once and restamped after, a detected one's rewritten every tick.
        for (t, tracked) in [(51.0, 0), (52.0, 0), (53.0, 1), (54.0, 1)] {
            if t == 53.0 {
                node.on_pose(pose(52.9));
                node.on_scan(scan(53.0));
            }
            node.on_clock(clock(t), &mut waiting);
            assert_eq!(node.estimator.tracks().len(), tracked);
            let grid = &node.settings.estimator.grid;
            let stamp = node.timebase.to_stamp(node.estimator.time());
            let mut raw = Vec::new();
            for (id, out) in (1..=l).zip(&node.outputs.beliefs) {
                let p = node.estimator.occupancy(id);
                let mut expected = OccupancyGrid::default();
                let frame = &node.settings.frame_id;
                convert::fill_occupancy_grid(grid, &p, stamp, frame, &mut expected);
                assert_eq!(*out.msg, expected, "obstacle {id} at {t} s");
                raw.extend(p.iter().map(|&p| p as f32));
            }
            let published = &node.outputs.beliefs_raw.as_ref().unwrap().msg;
            assert_eq!(published.data, raw);
            assert_eq!(published.layout.dim[0].size as usize, l);
        }
    }

    /// The `coarse.*` parameters are the tuning the node's estimator runs with.
    #[test]
    fn the_estimator_runs_with_the_coarse_parameters() {
        let args = [
            "--ros-args",
            "-p",
            "resolution:=0.25",
            "-p",
            "coarse.cell:=2.0",
            "-p",
            "coarse.spread:=1.5",
        ];
        let Ok(crate::ros::params::Invocation::Run(settings)) = NodeParams::from_args(args) else {
            panic!("valid parameters");
        };
        let estimator = new_estimator(&settings).unwrap();
        assert_eq!(estimator.tuning(), settings.tuning);
        // 2 m over 0.25 m cells: 8 x 8 field cells a coarse one.
        assert_eq!(estimator.coarse_level().map(|l| l.xy), Some(8));
    }
}
