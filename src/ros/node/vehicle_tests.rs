//! Several vehicles on one map, without DDS: their scans in stamp order within the window and
//! late beyond it, the `vehicle` key, each vehicle's sensor, a scan in another vehicle's frame,
//! and the per-vehicle `/diagnostics`.

use super::sink::Topic;
use super::state::Probmap;
use super::tests::{clock, pose, recording_probmap_with, scan, Recorder, Waiting};
use crate::estimator::{Estimator, Scan};
use crate::grid::Pose2;
use crate::map;
use crate::ros::msg::{DiagnosticStatus, PoseArray};
use crate::ros::params::{Invocation, NodeParams};
use crate::sensor::{Detection, SensorParams};

/// The node with `vehicles: [a, b]` and the extra `-p` arguments, on simulated time.
fn two_vehicles(extra: &[&str]) -> Probmap<Recorder> {
    let mut args = vec!["--ros-args", "-p", "vehicles:=[a, b]"];
    for p in extra {
        args.extend(["-p", p]);
    }
    let Invocation::Run(settings) = NodeParams::from_args(args).unwrap() else {
        panic!("asked for help")
    };
    recording_probmap_with(*settings)
}

/// Started at 10 s, both vehicles at (-10, 0) facing +x since 9.9 s.
fn started(extra: &[&str]) -> Probmap<Recorder> {
    let mut node = two_vehicles(extra);
    node.on_vehicle_pose(0, pose(9.9));
    node.on_vehicle_pose(1, pose(9.9));
    node.on_clock(clock(10.0), &mut Waiting::default());
    node.sink.published.clear();
    node
}

/// The value of `key` in `status`.
fn value<'a>(status: &'a DiagnosticStatus, key: &str) -> Option<&'a str> {
    status
        .values
        .iter()
        .find(|kv| kv.key == key)
        .map(|kv| kv.value.as_str())
}

/// (vehicle, scan_stamp) of the first status of each association message, in order.
fn applied_order(node: &Probmap<Recorder>) -> Vec<(String, String)> {
    node.sink
        .statuses(Topic::Association)
        .iter()
        .map(|(msg, _)| {
            let s = &msg.status[0];
            let key = |k| value(s, k).unwrap_or("-").to_string();
            (key("vehicle"), key("scan_stamp"))
        })
        .collect()
}

fn named(vehicle: &str, stamp: &str) -> (String, String) {
    (vehicle.to_string(), stamp.to_string())
}

/// Test idea: b's scan at 10.2 s comes first; a's older one at 10.15 s comes 50 ms later,
/// within the 0.1 s window. b's waits, a's is applied first, then b's when its window ends:
/// stamp order, none late.
#[test]
fn scans_out_of_order_within_the_window_are_applied_in_stamp_order() {
    let mut node = started(&[]);
    let mut waiting = Waiting::default();
    node.on_clock(clock(10.2), &mut waiting);
    node.on_vehicle_scan(1, scan(10.2));
    assert_eq!(node.scans.len(), 1, "b's scan waits for a's");
    node.on_clock(clock(10.25), &mut waiting);
    node.on_vehicle_scan(0, scan(10.15));
    // a's scan goes at once (b has sent one as new); b's still waits for a.
    assert_eq!(applied_order(&node), [named("a", "10.150000000")]);
    node.on_clock(clock(10.3), &mut waiting);
    assert_eq!(
        applied_order(&node),
        [named("a", "10.150000000"), named("b", "10.200000000")]
    );
    assert_eq!(node.counters.scans_applied, 2);
    assert_eq!(node.counters.scans_applied_late, 0);
    assert_eq!(node.scans.len(), 0);
}

/// Test idea: a's scan at 10.15 s comes 150 ms after b's at 10.2 s, beyond the window: b's
/// was applied when its window ended, a's is applied late on arrival, and counted so.
#[test]
fn a_scan_beyond_the_window_is_applied_late_and_counted() {
    let mut node = started(&[]);
    let mut waiting = Waiting::default();
    node.on_clock(clock(10.2), &mut waiting);
    node.on_vehicle_scan(1, scan(10.2));
    node.on_clock(clock(10.35), &mut waiting);
    assert_eq!(applied_order(&node), [named("b", "10.200000000")]);
    node.on_vehicle_scan(0, scan(10.15));
    assert_eq!(
        applied_order(&node),
        [named("b", "10.200000000"), named("a", "10.150000000")]
    );
    assert_eq!(node.counters.scans_applied_late, 1);
    assert_eq!(node.vehicles[0].counts.scans_applied, 1);
    assert_eq!(node.vehicles[1].counts.scans_applied, 1);
}

/// With the window 0 every scan is applied on arrival, in arrival order.
#[test]
fn a_zero_window_applies_each_scan_on_arrival() {
    let mut node = started(&["scan_reorder_window:=0.0"]);
    node.on_clock(clock(10.2), &mut Waiting::default());
    node.on_vehicle_scan(1, scan(10.2));
    node.on_vehicle_scan(0, scan(10.15));
    assert_eq!(
        applied_order(&node),
        [named("b", "10.200000000"), named("a", "10.150000000")]
    );
    assert_eq!(node.counters.scans_applied_late, 1);
}

/// A tick predicting past a waiting scan applies it first: it would be late after the tick.
#[test]
fn a_tick_applies_the_scans_waiting_before_it() {
    let mut node = started(&[]);
    let mut waiting = Waiting::default();
    node.on_clock(clock(10.45), &mut waiting);
    node.on_vehicle_pose(1, pose(10.4));
    node.on_vehicle_scan(1, scan(10.45));
    assert_eq!(node.scans.len(), 1);
    // The /clock to 10.5 s is within the scan's window and due the tick at 10.5 s.
    node.on_clock(clock(10.5), &mut waiting);
    assert_eq!(node.scans.len(), 0);
    let topics = node.sink.topics();
    let status = topics
        .iter()
        .position(|t| *t == Topic::Association)
        .unwrap();
    assert_eq!(
        topics.iter().filter(|t| **t == Topic::Map).count(),
        2,
        "{topics:?}"
    );
    assert_eq!(topics[status + 1], Topic::Map, "the scan's maps first");
}

/// The association statuses of a vehicle's scan carry `vehicle` right after `scan_stamp`; the
/// one default vehicle's carry none (docs/INTERFACE.md).
#[test]
fn each_status_names_its_vehicle_after_the_scan_stamp() {
    let mut node = started(&["scan_reorder_window:=0.0"]);
    node.on_vehicle_scan(1, scan(10.0));
    let (msg, _) = node.sink.statuses(Topic::Association)[0];
    let keys: Vec<&str> = msg.status[0]
        .values
        .iter()
        .map(|kv| kv.key.as_str())
        .collect();
    assert_eq!(keys[..3], ["scan_stamp", "vehicle", "detection_index"]);
    assert_eq!(value(&msg.status[0], "vehicle"), Some("b"));

    let mut one = recording_probmap_with(NodeParams::defaults());
    one.on_pose(pose(9.9));
    one.on_clock(clock(10.0), &mut Waiting::default());
    one.on_scan(scan(10.0));
    let (msg, _) = one.sink.statuses(Topic::Association)[0];
    assert_eq!(value(&msg.status[0], "vehicle"), None);
}

/// Test idea: b's sensor (range 4 m, P_d 0.5) is b's scans' own. The beliefs after b's scan
/// with a detection and b's empty scan are those of a plain estimator configured with b's
/// sensor applying the same two scans, and differ from those of the default sensor (so the
/// override is seen).
#[test]
fn a_vehicles_own_sensor_is_applied_to_its_scans() {
    let mut node = started(&[
        "scan_reorder_window:=0.0",
        "vehicles.b.sensor.range:=4.0",
        "vehicles.b.sensor.detection_probability:=0.5",
    ]);
    node.on_vehicle_pose(1, pose(10.4));
    node.on_vehicle_scan(1, scan(10.0));
    let mut empty = scan(10.2);
    empty.poses.clear();
    node.on_vehicle_scan(1, empty);
    assert_eq!(node.counters.scans_applied, 2);

    let b = SensorParams {
        range: 4.0,
        detection_probability: 0.5,
        ..SensorParams::default()
    };
    let truth = |sensor: SensorParams| {
        let mut config = node.settings.estimator.clone();
        config.sensor = sensor;
        let mut est = Estimator::new(config, node.estimator.time() - 0.2).unwrap();
        let vehicle = Pose2::new(-10.0, 0.0, 0.0);
        let seen = Detection {
            x: -7.0,
            y: 0.0,
            yaw: 0.0,
        };
        for (dt, detections) in [(0.0, vec![seen]), (0.2, vec![])] {
            let stamp = node.estimator.time() - 0.2 + dt;
            let scan = Scan {
                stamp,
                vehicle,
                detections,
            };
            est.apply_scan(&scan).unwrap();
        }
        fused(&est)
    };
    let ours = fused(&node.estimator);
    assert_eq!(ours, truth(b));
    assert_ne!(ours, truth(SensorParams::default()));
}

/// Map_T of `est`.
fn fused(est: &Estimator) -> Vec<f64> {
    let mut out = Vec::new();
    est.fused_map(&mut map::Workspace::new(), &mut out);
    out
}

/// b's scan in a's frame `a/base_link` is refused whole with a status naming both frames and
/// the vehicle; nothing else changes: no obstacle, a's counts and poses untouched.
#[test]
fn a_scan_in_another_vehicles_frame_is_refused_and_touches_nothing_else() {
    let mut node = started(&["scan_reorder_window:=0.0"]);
    let mut wrong = scan(10.0);
    wrong.header.frame_id = "a/base_link".into();
    node.on_vehicle_scan(1, wrong);
    let (msg, _) = node.sink.statuses(Topic::Association)[0];
    let s = &msg.status[0];
    assert_eq!(s.level, DiagnosticStatus::WARN);
    assert!(
        s.message.contains("\"a/base_link\"") && s.message.contains("b/base_link"),
        "{}",
        s.message
    );
    assert_eq!(value(s, "vehicle"), Some("b"));
    assert!(node.estimator.tracks().is_empty());
    assert_eq!(node.vehicles[1].counts.scans_rejected, 1);
    let a = &node.vehicles[0].counts;
    assert_eq!(
        (a.poses_received, a.scans_received, a.scans_rejected),
        (1, 0, 0)
    );
    assert_eq!(node.vehicles[0].poses.len(), 1);
    assert!(node.sink.topics().iter().all(|t| *t == Topic::Association));
    let refusal = node.health.last_refusal.as_ref().unwrap().1.clone();
    assert!(refusal.starts_with("Vehicle b: Scan refused"), "{refusal}");

    // In its own frame, 3 m ahead of b: applied.
    let mut own = scan(10.0);
    own.header.frame_id = "b/base_link".into();
    own.poses[0].position.x = 3.0;
    node.on_vehicle_scan(1, own);
    assert_eq!(node.estimator.tracks().len(), 1);
}

/// `/diagnostics` reports each vehicle's counts and input ages after the node's values.
#[test]
fn diagnostics_report_each_vehicle() {
    let mut node = started(&["scan_reorder_window:=0.0"]);
    node.on_vehicle_scan(0, scan(10.0));
    node.on_clock(clock(10.4), &mut Waiting::default());
    node.publish_diagnostics();
    let (msg, _) = *node.sink.statuses(Topic::Diagnostics).last().unwrap();
    let s = &msg.status[0];
    let keys: Vec<&str> = s.values.iter().map(|kv| kv.key.as_str()).collect();
    assert_eq!(keys[23..25], ["scans_waiting", "scans_applied_late"]);
    assert_eq!(keys.len(), 25 + 2 * 8);
    assert_eq!(value(s, "vehicles.a.scans_applied"), Some("1"));
    assert_eq!(value(s, "vehicles.b.scans_applied"), Some("0"));
    assert_eq!(value(s, "vehicles.a.poses_received"), Some("1"));
    assert_eq!(
        value(s, "vehicles.a.last_scan_age_s"),
        Some("4.000000000e-01")
    );
    assert_eq!(value(s, "vehicles.b.last_scan_age_s"), Some("never"));
    assert_eq!(
        value(s, "vehicles.b.last_pose_age_s"),
        Some("5.000000000e-01")
    );
}

/// Test idea: with `pose_source: tf` a transform whose child frame is `a/base_link` or
/// `b/base_link` counts as that vehicle's pose, its stamp the pose age's source; `map -> odom`
/// and `a/base_link -> a/camera` count only in the node's keys; a refused transform to
/// `b/base_link` (a second parent) in b's `poses_rejected`. Then a's scan at 10.0 s is placed
/// by TF and applied to a alone.
#[test]
fn with_tf_each_vehicles_transforms_are_its_poses() {
    use super::tests::tf_source::edge;
    use crate::ros::tf::Kind;
    let mut node = two_vehicles(&["pose_source:=tf", "scan_reorder_window:=0.0"]);
    node.on_clock(clock(10.0), &mut Waiting::default());
    let at = |x| (x, 0.0, 0.0);
    node.on_tf(&edge(0.0, "map", "odom", at(0.0)), Kind::Static);
    node.on_tf(&edge(9.9, "map", "a/base_link", at(-10.0)), Kind::Dynamic);
    node.on_tf(&edge(0.0, "a/base_link", "a/camera", at(0.5)), Kind::Static);
    node.on_tf(&edge(9.8, "map", "b/base_link", at(-10.0)), Kind::Dynamic);
    node.on_tf(&edge(10.1, "map", "b/base_link", at(-10.0)), Kind::Dynamic);
    node.on_tf(&edge(10.2, "odom", "b/base_link", at(-10.0)), Kind::Dynamic);
    node.on_tf(&edge(10.05, "map", "a/base_link", at(-10.0)), Kind::Dynamic);
    node.on_clock(clock(10.4), &mut Waiting::default());
    node.on_vehicle_scan(0, scan(10.0));
    node.publish_diagnostics();
    let (msg, _) = *node.sink.statuses(Topic::Diagnostics).last().unwrap();
    let s = &msg.status[0];
    assert_eq!(value(s, "poses_received"), Some("7"));
    assert_eq!(value(s, "poses_rejected"), Some("1"));
    assert_eq!(value(s, "vehicles.a.poses_received"), Some("2"));
    assert_eq!(value(s, "vehicles.a.poses_rejected"), Some("0"));
    assert_eq!(value(s, "vehicles.b.poses_received"), Some("3"));
    assert_eq!(value(s, "vehicles.b.poses_rejected"), Some("1"));
    // 10.4 - 10.05 and 10.4 - 10.1: each vehicle's last taken transform, not the other's.
    assert_eq!(
        value(s, "vehicles.a.last_pose_age_s"),
        Some("3.500000000e-01")
    );
    assert_eq!(
        value(s, "vehicles.b.last_pose_age_s"),
        Some("3.000000000e-01")
    );
    // The node's own: the newest of them (10.1), though a's 10.05 was taken after it.
    assert_eq!(value(s, "last_pose_age_s"), Some("3.000000000e-01"));
    assert_eq!(value(s, "vehicles.a.scans_applied"), Some("1"));
    assert_eq!(value(s, "vehicles.b.scans_applied"), Some("0"));
    assert_eq!(
        value(s, "vehicles.a.last_scan_age_s"),
        Some("4.000000000e-01")
    );
}

/// A jump back forgets the waiting scans (dropped as stale) with every vehicle's poses.
#[test]
fn a_jump_back_drops_the_waiting_scans() {
    let mut node = started(&[]);
    node.on_vehicle_scan(1, scan(10.0));
    assert_eq!(node.scans.len(), 1);
    node.on_clock(clock(5.0), &mut Waiting::default());
    assert_eq!(node.scans.len(), 0);
    assert_eq!(node.counters.scans_dropped_stale, 1);
    assert_eq!(node.vehicles[1].counts.scans_dropped_stale, 1);
    assert!(node.vehicles.iter().all(|v| v.poses.is_empty()));
}

/// What the live loop's readers hold for vehicle b are taken for b (`ReadyInputs::*_of`).
#[test]
fn waiting_scans_of_the_second_vehicle_are_taken_for_it() {
    struct Second(Option<PoseArray>);
    impl super::inputs::ReadyInputs for Second {
        fn ready_pose(&mut self) -> Option<Result<crate::ros::msg::PoseStamped, String>> {
            None
        }
        fn ready_scan(&mut self) -> Option<Result<PoseArray, String>> {
            None
        }
        fn ready_scan_of(&mut self, vehicle: usize) -> Option<Result<PoseArray, String>> {
            (vehicle == 1).then(|| self.0.take().map(Ok)).flatten()
        }
    }
    let mut node = started(&["scan_reorder_window:=0.0"]);
    node.on_clock(clock(10.5), &mut Second(Some(scan(10.4))));
    assert_eq!(node.vehicles[1].counts.scans_applied, 1);
    assert_eq!(applied_order(&node), [named("b", "10.400000000")]);
}
