//! `Probmap`: the estimator and everything around it that the loop feeds, one owner, no
//! locks, no DDS. Every message goes out through a [`Sink`].

use std::time::Instant;

use super::health::{Counters, Health};
use super::inputs::ReadyInputs;
use super::log::Logger;
use super::outputs::Outputs;
use super::sink::Sink;
use super::{pose_hold, INPUT_DEPTH, POSE_HISTORY_CAPACITY, POSE_HISTORY_MARGIN};
use crate::error::ConfigError;
use crate::estimator::{Estimator, ScanOutcome};
use crate::map::{self, Occupancies};
use crate::ros::clock::{secs_from_nanos, ClockUpdate, Nanos, RosClock, Ticker, TimeBase};
use crate::ros::msg::{Clock, Odometry, PoseArray, PoseStamped, Time};
use crate::ros::params::{LogLevel, NodeParams};
use crate::ros::pose_history::PoseHistory;

/// The estimator and everything around it that the loop feeds: one owner, no locks.
pub(super) struct Probmap<S: Sink> {
    pub(super) settings: NodeParams,
    pub(super) estimator: Estimator,
    pub(super) timebase: TimeBase,
    pub(super) clock: RosClock,
    pub(super) ticker: Option<Ticker>,
    pub(super) poses: PoseHistory,
    pub(super) outputs: Outputs,
    pub(super) sink: S,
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

impl<S: Sink> Probmap<S> {
    /// The node's state before time starts: no tick yet, empty pose history and buffers.
    pub(super) fn new(
        settings: NodeParams,
        estimator: Estimator,
        sink: S,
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
            outputs: Outputs::new(&settings),
            sink,
            log,
            counters: Counters::default(),
            health: Health::default(),
            health_name,
            settings,
        }
    }

    /// Starts the estimator if ROS time has started (the system clock; `/clock` starts it at
    /// its first message), then logs `startup` and the parameters' warnings.
    pub(super) fn start(&mut self, startup: &str) -> Result<(), ConfigError> {
        if let Some(now) = self.clock.now() {
            self.start_at(now)?;
        }
        self.log_info(startup);
        for warning in self.settings.warnings.clone() {
            let stamp = self.now_stamp();
            self.log
                .log(&mut self.sink, LogLevel::Warn, stamp, &warning);
        }
        Ok(())
    }

    /// Logs `msg` at INFO, stamped with ROS time now.
    pub(super) fn log_info(&mut self, msg: &str) {
        let stamp = self.now_stamp();
        self.log.log(&mut self.sink, LogLevel::Info, stamp, msg);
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
        self.log
            .log_throttled(&mut self.sink, kind, LogLevel::Warn, stamp, reason);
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
                self.log
                    .log(&mut self.sink, LogLevel::Info, Time::from_nanos(t), why);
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
            let Some(taken) = inputs.ready_odometry() else {
                break;
            };
            self.on_odometry_taken(taken);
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

    /// An odometry as its reader gave it: handled, or counted as unreadable.
    pub(super) fn on_odometry_taken(&mut self, taken: Result<Odometry, impl std::fmt::Display>) {
        match taken {
            Ok(msg) => self.on_odometry(msg),
            Err(e) => self.on_malformed("odom", e),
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
        h.record_step(step);
        self.publish_maps();
    }

    /// When the system-clock timer is due (ns of system time); `None` on simulated time, where
    /// `/clock` drives the timer, and before time starts.
    pub(super) fn next_system_tick(&self) -> Option<Nanos> {
        if self.clock.is_sim() {
            return None;
        }
        Some(self.ticker.as_ref()?.next())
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

    use super::*;
    use crate::ros::clock::NANOS_PER_SEC;
    use crate::ros::convert;
    use crate::ros::msg::{
        DiagnosticArray, DiagnosticStatus, Float32MultiArray, Header, MarkerArray, OccupancyGrid,
        Point, Pose, Quaternion,
    };
    use crate::ros::node::sink::{Message, PublishError, Topic};
    use crate::ros::params::NodeParams;

    /// One message a [`Recorder`] received.
    #[derive(Debug, Clone)]
    enum Recorded {
        Grid(OccupancyGrid),
        Array(Float32MultiArray),
        Statuses(DiagnosticArray),
        Markers(MarkerArray),
    }

    /// A sink that keeps every message, with its topic and ROS time, and every rosout line.
    #[derive(Default)]
    struct Recorder {
        published: Vec<(Topic, Recorded, Time)>,
        rosout: Vec<(LogLevel, String)>,
    }

    impl Sink for Recorder {
        fn publish(
            &mut self,
            topic: Topic,
            msg: Message<'_>,
            now: Time,
        ) -> Result<(), PublishError> {
            let msg = match msg {
                Message::Grid(m) => Recorded::Grid((**m).clone()),
                Message::Array(m) => Recorded::Array((**m).clone()),
                Message::Statuses(m) => Recorded::Statuses((**m).clone()),
                Message::Markers(m) => Recorded::Markers((**m).clone()),
            };
            self.published.push((topic, msg, now));
            Ok(())
        }

        fn rosout(&mut self, level: LogLevel, _stamp: Time, _name: &str, text: &str) {
            self.rosout.push((level, text.to_string()));
        }
    }

    impl Recorder {
        /// The topics published, in order.
        fn topics(&self) -> Vec<Topic> {
            self.published.iter().map(|(t, _, _)| *t).collect()
        }

        /// The statuses of every message on `topic`, with its ROS time.
        fn statuses(&self, topic: Topic) -> Vec<(&DiagnosticArray, Time)> {
            self.published
                .iter()
                .filter(|(t, _, _)| *t == topic)
                .filter_map(|(_, m, now)| match m {
                    Recorded::Statuses(s) => Some((s, *now)),
                    _ => None,
                })
                .collect()
        }
    }

    /// The node's owner of the estimator on simulated time, without DDS: outputs go to a
    /// [`Recorder`], logging nowhere but the recorder's rosout; no raw arrays, no belief grids
    /// unless `per_obstacle`.
    fn recording_probmap(per_obstacle: bool) -> Probmap<Recorder> {
        let mut settings = NodeParams::defaults();
        settings.use_sim_time = true;
        settings.log.stdout = false;
        settings.publish_raw = per_obstacle;
        settings.publish_belief_grids = per_obstacle;
        let estimator = new_estimator(&settings).unwrap();
        let log = Logger::new("probmap".into(), settings.log.clone());
        Probmap::new(
            settings,
            estimator,
            Recorder::default(),
            log,
            "probmap: health".into(),
        )
    }

    fn detached_probmap() -> Probmap<Recorder> {
        recording_probmap(false)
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
    fn health_level(node: &Probmap<Recorder>) -> u8 {
        node.outputs.diagnostics.status[0].level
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
        let status = &node.outputs.diagnostics.status[0];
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
        let mut node = recording_probmap(true);
        let l = node.settings.estimator.obstacle_count;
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
                assert_eq!(**out, expected, "obstacle {id} at {t} s");
                raw.extend(p.iter().map(|&p| p as f32));
            }
            let published = node.outputs.beliefs_raw.as_ref().unwrap();
            assert_eq!(published.data, raw);
            // And the sink received that array, on beliefs_raw.
            let sent = node
                .sink
                .published
                .iter()
                .rev()
                .find_map(|(topic, msg, _)| match (topic, msg) {
                    (Topic::BeliefsRaw, Recorded::Array(a)) => Some(a),
                    _ => None,
                });
            assert_eq!(sent.map(|a| &a.data), Some(&raw));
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
    /// The header stamp of a recorded map, grid or marker message.
    fn stamp_of(msg: &Recorded) -> Time {
        match msg {
            Recorded::Grid(g) => g.header.stamp,
            Recorded::Markers(m) => m.markers[0].header.stamp,
            Recorded::Statuses(s) => s.header.stamp,
            Recorded::Array(_) => panic!("a raw array has no header"),
        }
    }

    /// Test idea: the sink sees what the node publishes, in order. A pose then a scan give the
    /// scan's association status, stamped with the scan, then Map_T and the markers, stamped
    /// with the beliefs' time; all published at ROS time now.
    #[test]
    fn a_pose_then_a_scan_publish_a_status_then_the_maps_with_their_stamps() {
        let mut node = detached_probmap();
        let mut waiting = Waiting::default();
        node.on_pose(pose(49.9));
        node.on_clock(clock(50.0), &mut waiting);
        assert_eq!(node.sink.topics(), [Topic::Map, Topic::Markers]);
        node.sink.published.clear();

        node.on_scan(scan(50.0));
        assert_eq!(
            node.sink.topics(),
            [Topic::Association, Topic::Map, Topic::Markers]
        );
        let at = Time::from_secs_f64(50.0);
        let (statuses, _) = node.sink.statuses(Topic::Association)[0];
        assert_eq!(statuses.status.len(), 1);
        assert_eq!(statuses.status[0].level, DiagnosticStatus::OK);
        assert_eq!(node.estimator.tracks().len(), 1);
        for (topic, msg, now) in &node.sink.published {
            assert_eq!(stamp_of(msg), at, "{topic:?}");
            assert_eq!(*now, at, "{topic:?}");
        }
    }

    /// Test idea: a scan with no vehicle pose at its stamp is refused whole, every detection
    /// with a WARN status saying why, and no map follows; before the first `/clock` the status
    /// says ROS time has not started.
    #[test]
    fn a_scan_without_a_pose_is_refused_with_the_reason_in_its_status() {
        let mut node = detached_probmap();
        let mut waiting = Waiting::default();
        node.on_scan(scan(49.0));
        let (statuses, _) = node.sink.statuses(Topic::Association)[0];
        assert_eq!(
            statuses.status[0].message,
            "rejected: Scan refused: ROS time has not started (no /clock yet)"
        );

        node.on_clock(clock(50.0), &mut waiting);
        node.sink.published.clear();
        node.on_scan(scan(50.0));
        assert_eq!(node.sink.topics(), [Topic::Association]);
        let (statuses, _) = node.sink.statuses(Topic::Association)[0];
        let status = &statuses.status[0];
        assert_eq!(status.level, DiagnosticStatus::WARN);
        assert_eq!(
            status.message,
            "rejected: Scan refused: No vehicle pose received yet"
        );
        assert_eq!(statuses.header.stamp, Time::from_secs_f64(50.0));
        assert_eq!(node.counters.scans_rejected, 2);
        assert_eq!(node.counters.detections_rejected, 2);
        assert!(node
            .sink
            .rosout
            .iter()
            .any(|(level, text)| *level == LogLevel::Warn && text.starts_with("Scan refused")));
    }
}
