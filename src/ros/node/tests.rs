//! The node's state machine without DDS: `Probmap` driven by hand, its outputs caught by a
//! recording [`Sink`](super::Sink).

use std::collections::VecDeque;

use super::inputs::ReadyInputs;
use super::log::Logger;
use super::sink::{Message, PublishError, Sink, Topic};
use super::state::{new_estimator, Probmap};
use crate::ros::clock::NANOS_PER_SEC;
use crate::ros::convert;
use crate::ros::msg::{
    Clock, DiagnosticArray, DiagnosticStatus, Float32MultiArray, Header, MarkerArray,
    OccupancyGrid, Point, Pose, PoseArray, PoseStamped, Quaternion, Time,
};
use crate::ros::params::{LogLevel, NodeParams};

/// One message a [`Recorder`] received.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Recorded {
    Grid(OccupancyGrid),
    Array(Float32MultiArray),
    Statuses(DiagnosticArray),
    Markers(MarkerArray),
}

/// A sink that keeps every message, with its topic and ROS time, and every rosout line.
#[derive(Default)]
pub(super) struct Recorder {
    pub(super) published: Vec<(Topic, Recorded, Time)>,
    rosout: Vec<(LogLevel, String)>,
}

impl Sink for Recorder {
    fn publish(&mut self, topic: Topic, msg: Message<'_>, now: Time) -> Result<(), PublishError> {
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
    pub(super) fn topics(&self) -> Vec<Topic> {
        self.published.iter().map(|(t, _, _)| *t).collect()
    }

    /// The statuses of every message on `topic`, with its ROS time.
    pub(super) fn statuses(&self, topic: Topic) -> Vec<(&DiagnosticArray, Time)> {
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
    settings.publish_raw = per_obstacle;
    settings.publish_belief_grids = per_obstacle;
    recording_probmap_with(settings)
}

/// [`recording_probmap`] with `settings`, on simulated time and logging to the recorder.
pub(super) fn recording_probmap_with(mut settings: NodeParams) -> Probmap<Recorder> {
    settings.use_sim_time = true;
    settings.log.stdout = false;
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
pub(super) struct Waiting {
    pub(super) poses: VecDeque<PoseStamped>,
    pub(super) scans: VecDeque<PoseArray>,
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
pub(super) fn pose(secs: f64) -> PoseStamped {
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
pub(super) fn scan(secs: f64) -> PoseArray {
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

pub(super) fn clock(secs: f64) -> Clock {
    Clock {
        clock: Time::from_secs_f64(secs),
    }
}

/// The drop seen on a loaded machine under fast simulated time, made deterministic: a scan
/// (and its pose) waits in the readers while a `/clock` 4 s ahead is handled first (the
/// loop takes `/clock` first). The ticks must not predict past the scan before taking it;
/// predicting to the clock first left the scan 4 s older than the beliefs, beyond
/// `max_scan_age` (1 s), and it was dropped as stale.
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
    assert_eq!(node.vehicles[0].poses.len(), 2);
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
    assert!(node.vehicles[0].poses.is_empty());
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
pub(super) fn stamp_of(msg: &Recorded) -> Time {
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

/// A stationary vehicle's scans of one obstacle moving away from it, at stamps off the dt grid
/// and on it: (stamp in ns, detection x, y).
fn moving_obstacle_scans() -> Vec<(i64, f64, f64)> {
    [
        (100_730_000_000, -7.0, 0.0),
        (101_200_000_000, -6.8, 0.2),
        (102_050_000_000, -6.5, 0.4),
        (103_500_000_000, -6.1, 0.5),
        (104_010_000_000, -5.9, 0.7),
    ]
    .into_iter()
    .collect()
}

/// Feeds a sim-time node the scans of [`moving_obstacle_scans`] (each with the vehicle's pose
/// at its stamp) and `/clock` at `clocks` (ns): each scan and its pose arrive once ROS time has
/// reached its stamp, waiting in the readers if a tick is due, taken at once otherwise (as the
/// select loop does). Returns everything published, without the ROS time of publication.
fn run_with_clock(clocks: &[i64]) -> Vec<(Topic, Recorded)> {
    let mut node = recording_probmap(true);
    let mut waiting = Waiting::default();
    node.on_pose(pose(99.9));
    let mut scans = moving_obstacle_scans().into_iter().peekable();
    for &c in clocks {
        while let Some((t, x, y)) = scans.next_if(|&(t, _, _)| t <= c) {
            let secs = t as f64 / NANOS_PER_SEC as f64;
            let mut msg = scan(secs);
            msg.header.stamp = Time::from_nanos(t);
            (msg.poses[0].position.x, msg.poses[0].position.y) = (x, y);
            let mut p = pose(secs);
            p.header.stamp = Time::from_nanos(t);
            waiting.poses.push_back(p);
            waiting.scans.push_back(msg);
        }
        node.on_clock(
            Clock {
                clock: Time::from_nanos(c),
            },
            &mut waiting,
        );
        while let Some(p) = waiting.poses.pop_front() {
            node.on_pose(p);
        }
        while let Some(s) = waiting.scans.pop_front() {
            node.on_scan(s);
        }
    }
    assert_eq!(node.counters.scans_applied, 5);
    node.sink
        .published
        .into_iter()
        .map(|(t, m, _)| (t, m))
        .collect()
}

/// `/clock` from 100 s to 105 s (both included) in steps of `step` ns.
fn clocks_every(step: i64) -> Vec<i64> {
    let (start, end) = (100 * NANOS_PER_SEC, 105 * NANOS_PER_SEC);
    let mut clocks: Vec<i64> = (0..)
        .map(|k| start + k * step)
        .take_while(|&c| c < end)
        .collect();
    clocks.push(end);
    clocks
}

/// Issue 12 item 1: on simulated time the ticks are ROS time's grid k dt, each predicting to
/// its own t_k, and a `/clock` that jumps several ticks runs each in turn, a waiting scan
/// between the ticks before and after its stamp. So `/clock` every 0.01 s, in 0.35 s jumps
/// (under dt = 0.5 s) and in 1.35 s jumps (two or three ticks each) give the same messages, bit
/// for bit, in the same order: one map per tick stamped k dt, one after each scan stamped with
/// it. (Before, a tick predicted to the `/clock` at which it fired: 100.35, 100.7, ...)
#[test]
fn outputs_do_not_depend_on_the_clock_granularity() {
    let fine = run_with_clock(&clocks_every(10_000_000));
    let dt = node_dt();
    let map_stamps: Vec<i64> = fine
        .iter()
        .filter(|(t, _)| *t == Topic::Map)
        .map(|(_, m)| stamp_of(m).to_nanos())
        .collect();
    let ticks = (0..=10).map(|k| 100 * NANOS_PER_SEC + k * dt);
    let mut expected: Vec<i64> = ticks
        .chain(moving_obstacle_scans().iter().map(|s| s.0))
        .collect();
    expected.sort();
    assert_eq!(map_stamps, expected);
    for step in [350_000_000, 1_350_000_000] {
        let coarse = run_with_clock(&clocks_every(step));
        assert_eq!(coarse.len(), fine.len(), "/clock every {step} ns");
        for (i, (a, b)) in fine.iter().zip(&coarse).enumerate() {
            assert!(
                a == b,
                "message {i} ({:?}) differs at /clock every {step} ns",
                a.0
            );
        }
    }
}

/// The vehicle's pose and a scan of two obstacles, at (-7, -1) and (-6, 1.5) moved `dx` along
/// +x, both stamped `stamp`.
pub(super) fn two_obstacles_seen(stamp: Time, dx: f64) -> (PoseStamped, PoseArray) {
    let mut p = pose(0.0);
    p.header.stamp = stamp;
    let mut msg = scan(0.0);
    msg.header.stamp = stamp;
    let mut second = msg.poses[0];
    (msg.poses[0].position.x, msg.poses[0].position.y) = (-7.0 + dx, -1.0);
    (second.position.x, second.position.y) = (-6.0 + dx, 1.5);
    msg.poses.push(second);
    (p, msg)
}

/// Two obstacles seen from the vehicle every 0.25 s from 100.03 s for 4 s, both moving +x:
/// everything the node publishes, without the ROS time of publication, and |D| at the end.
fn two_obstacles_mission(mut node: Probmap<Recorder>) -> (Vec<(Topic, Recorded)>, usize) {
    let mut idle = Waiting::default();
    for k in 0..16 {
        let stamp = Time::from_nanos(100 * NANOS_PER_SEC + 30_000_000 + k * 250_000_000);
        node.on_clock(Clock { clock: stamp }, &mut idle);
        let (p, msg) = two_obstacles_seen(stamp, 0.1 * k as f64);
        node.on_pose(p);
        node.on_scan(msg);
    }
    assert_eq!(node.counters.scans_applied, 16);
    let detected = node.estimator.tracks().len();
    let published = node.sink.published.into_iter();
    (published.map(|(t, m, _)| (t, m)).collect(), detected)
}

/// The live node runs the work after a scan's statuses (negative information, the maps) on a
/// pool one core short of the machine (`Probmap::leave_a_core_after_statuses`). With every
/// phase split across the workers that it may be (`parallel_min_cells` 1), the global pool
/// splits what the smaller pool runs serially when the machine has two cores; the messages
/// must be the same, bit for bit, and in the same order.
#[test]
fn the_work_after_the_statuses_publishes_the_same_a_core_short() {
    let node = |leave_a_core: bool| {
        let mut settings = NodeParams::defaults();
        settings.estimator.tuning.parallel_min_cells = 1;
        let mut node = recording_probmap_with(settings);
        if leave_a_core {
            node.leave_a_core_after_statuses().unwrap();
        }
        node
    };
    let (every_core, detected) = two_obstacles_mission(node(false));
    let (a_core_short, _) = two_obstacles_mission(node(true));
    assert_eq!(
        detected, 2,
        "both obstacles tracked: the phases split two beliefs"
    );
    assert_eq!(every_core.len(), a_core_short.len());
    for (i, (a, b)) in every_core.iter().zip(&a_core_short).enumerate() {
        assert!(a == b, "message {i} ({:?}) differs a core short", a.0);
    }
}

/// The default dt (0.5 s) in ns.
fn node_dt() -> i64 {
    (NodeParams::defaults().estimator.dt * NANOS_PER_SEC as f64).round() as i64
}

/// A `/clock` [`MAX_CATCH_UP_TICKS`](super::MAX_CATCH_UP_TICKS) ticks ahead runs them all; one
/// tick further is predicted in one tick, to the last grid instant, with a WARN.
#[test]
fn a_clock_too_far_ahead_is_one_tick_and_a_warn() {
    let max = super::MAX_CATCH_UP_TICKS;
    let dt = node_dt();
    let start = 100 * NANOS_PER_SEC;
    let maps = |node: &Probmap<Recorder>| {
        let maps = node
            .sink
            .published
            .iter()
            .filter(|(t, _, _)| *t == Topic::Map);
        maps.map(|(_, m, _)| stamp_of(m).to_nanos())
            .collect::<Vec<_>>()
    };
    let mut node = detached_probmap();
    let mut waiting = Waiting::default();
    node.on_clock(
        Clock {
            clock: Time::from_nanos(start),
        },
        &mut waiting,
    );
    node.sink.published.clear();
    let end = start + max * dt + dt / 2;
    node.on_clock(
        Clock {
            clock: Time::from_nanos(end),
        },
        &mut waiting,
    );
    let expected: Vec<i64> = (1..=max).map(|k| start + k * dt).collect();
    assert_eq!(maps(&node), expected);
    assert!(node
        .sink
        .rosout
        .iter()
        .all(|(level, _)| *level < LogLevel::Warn));

    let mut node = detached_probmap();
    node.on_clock(
        Clock {
            clock: Time::from_nanos(start),
        },
        &mut waiting,
    );
    node.sink.published.clear();
    let end = start + (max + 1) * dt + dt / 2;
    node.on_clock(
        Clock {
            clock: Time::from_nanos(end),
        },
        &mut waiting,
    );
    assert_eq!(maps(&node), [start + (max + 1) * dt]);
    let warn = node
        .sink
        .rosout
        .iter()
        .find(|(level, _)| *level == LogLevel::Warn);
    assert!(
        warn.is_some_and(|(_, text)| text.contains("1001 ticks")),
        "{:?}",
        node.sink.rosout
    );
}

/// The estimator starts on the grid: a first `/clock` at 100.3 s starts it at 100.0 s, as one at
/// 100.0 s does, and the first map is stamped 100.0 s.
#[test]
fn the_first_clock_starts_the_estimator_on_the_grid() {
    for first in [100.0, 100.3] {
        let mut node = detached_probmap();
        node.on_clock(clock(first), &mut Waiting::default());
        assert_eq!(node.timebase.epoch, 100 * NANOS_PER_SEC);
        let (_, map, _) = &node.sink.published[0];
        assert_eq!(stamp_of(map), Time::from_secs_f64(100.0));
    }
}

/// `pose_source: tf`, driven without DDS.
pub(super) mod tf_source {
    use std::f64::consts::FRAC_PI_6;

    use super::*;
    use crate::ros::msg::{TFMessage, Transform as TransformMsg, TransformStamped, Vector3};
    use crate::ros::params::PoseSource;
    use crate::ros::tf::Kind;

    fn tf_probmap() -> Probmap<Recorder> {
        let mut settings = NodeParams::defaults();
        settings.use_sim_time = true;
        settings.log.stdout = false;
        settings.pose_source = PoseSource::Tf;
        let estimator = new_estimator(&settings).unwrap();
        let log = Logger::new("probmap".into(), settings.log.clone());
        Probmap::new(settings, estimator, Recorder::default(), log, "h".into())
    }

    /// `child`'s pose (x, y, yaw) in `parent` at `secs`.
    pub(in crate::ros::node) fn edge(
        secs: f64,
        parent: &str,
        child: &str,
        (x, y, yaw): (f64, f64, f64),
    ) -> TFMessage {
        TFMessage {
            transforms: vec![TransformStamped {
                header: Header {
                    stamp: Time::from_secs_f64(secs),
                    frame_id: parent.into(),
                },
                child_frame_id: child.into(),
                transform: TransformMsg {
                    translation: Vector3 { x, y, z: 0.0 },
                    rotation: Quaternion::from_yaw(yaw),
                },
            }],
        }
    }

    fn scan_in(secs: f64, frame: &str, (x, y): (f64, f64)) -> PoseArray {
        let mut msg = scan(secs);
        msg.header.frame_id = frame.into();
        msg.poses[0].position = Point { x, y, z: 0.0 };
        msg
    }

    /// The last association status's message and its map-frame x, y.
    fn last_status(node: &Probmap<Recorder>) -> (String, f64, f64) {
        let (arr, _) = *node.sink.statuses(Topic::Association).last().unwrap();
        let s = &arr.status[0];
        let v = |k: &str| {
            s.values
                .iter()
                .find(|kv| kv.key == k)
                .unwrap()
                .value
                .clone()
        };
        (
            s.message.clone(),
            v("x").parse().unwrap(),
            v("y").parse().unwrap(),
        )
    }

    /// Test idea: map -> odom (static), odom -> base_link (moving, two samples), base_link ->
    /// camera (static, turned 30 degrees). A scan between the samples is placed by the
    /// interpolated chain, worked by hand: at 50.5 s base_link is at odom (-11, -1), map (-9, 0),
    /// heading 0; the camera at base_link (0.5, -0.5) turned pi/6, so a detection 3 m along its
    /// x axis is at base_link (0.5 + 3 cos pi/6, -0.5 + 3 sin pi/6), map (-8.5 + 3 cos pi/6,
    /// 1). A transform closing a loop is refused and counted; a scan in a frame TF does not
    /// link, or past the newest transform by more than pose_timeout, is refused, saying why;
    /// none of them touches a belief.
    #[test]
    fn scans_are_placed_through_the_tf_chain_at_their_stamp() {
        let mut node = tf_probmap();
        let mut waiting = Waiting::default();
        node.on_clock(clock(50.0), &mut waiting);
        node.on_tf(&edge(0.0, "map", "odom", (2.0, 1.0, 0.0)), Kind::Static);
        node.on_tf(
            &edge(50.0, "odom", "base_link", (-12.0, -1.0, 0.0)),
            Kind::Dynamic,
        );
        node.on_tf(
            &edge(51.0, "odom", "base_link", (-10.0, -1.0, 0.0)),
            Kind::Dynamic,
        );
        let camera = (0.5, -0.5, FRAC_PI_6);
        node.on_tf(&edge(0.0, "base_link", "camera", camera), Kind::Static);
        assert_eq!(node.counters.poses_received, 4);

        node.on_clock(clock(50.5), &mut waiting);
        node.on_scan(scan_in(50.5, "camera", (3.0, 0.0)));
        let (message, x, y) = last_status(&node);
        assert!(message.starts_with("new"), "{message}");
        assert!((x - (-8.5 + 3.0 * FRAC_PI_6.cos())).abs() < 1e-9, "{x}");
        assert!((y - 1.0).abs() < 1e-9, "{y}");
        // The vehicle frame at 50.75 s: base_link (-10.5, -1) in odom, (-8.5, 0) in the map.
        node.on_scan(scan_in(50.75, "base_link", (2.0, 0.0)));
        let (_, x, y) = last_status(&node);
        assert!((x + 6.5).abs() < 1e-9 && y.abs() < 1e-9, "{x} {y}");
        assert_eq!(node.counters.scans_applied, 2);
        let tracks = node.estimator.tracks().len();

        // map under camera would close a loop: refused, counted, noted.
        node.on_tf(&edge(50.5, "camera", "map", (0.0, 0.0, 0.0)), Kind::Dynamic);
        assert_eq!(node.counters.poses_rejected, 1);
        let reason = &node.health.last_refusal.as_ref().unwrap().1;
        assert!(reason.contains("would close a loop"), "{reason}");

        node.on_scan(scan_in(50.75, "lidar", (2.0, 0.0)));
        let (message, _, _) = last_status(&node);
        assert!(
            message.contains("no TF transform from \"lidar\" to the map frame")
                && message.contains("unknown to TF"),
            "{message}"
        );
        // 51.6 s is 0.6 s past the newest odom -> base_link, beyond pose_timeout (0.5 s).
        node.on_clock(clock(51.6), &mut waiting);
        node.on_scan(scan_in(51.6, "base_link", (2.0, 0.0)));
        let (message, _, _) = last_status(&node);
        assert!(
            message.contains("newer than the newest transform"),
            "{message}"
        );
        assert_eq!(node.counters.scans_rejected, 2);
        assert_eq!(node.estimator.tracks().len(), tracks);
    }
}
