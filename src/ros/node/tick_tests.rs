//! A scan that comes while a tick predicts goes before the tick's maps are sent
//! (`Probmap::tick_then_a_waiting_scan`), without DDS: the messages are those of the tick then
//! the scan, bit for bit, only the scan's statuses earlier.

use super::sink::Topic;
use super::state::Probmap;
use super::tests::{
    clock, recording_probmap_with, stamp_of, two_obstacles_seen, Recorded, Recorder, Waiting,
};
use crate::ros::clock::{Nanos, NANOS_PER_SEC};
use crate::ros::msg::Time;
use crate::ros::params::NodeParams;

/// How a tick meets the scan (and its pose) that came while it predicted.
#[derive(Clone, Copy, PartialEq)]
enum Meeting {
    /// As before `tick_then_a_waiting_scan`: the tick whole, then the loop takes the pose and
    /// the scan.
    TickFirst,
    /// `tick_then_a_waiting_scan` takes them from the readers.
    ScanBetween,
}

/// The node on simulated time with every output on (raw arrays, belief grids, a predicted map
/// 1 s ahead) and every phase split across the workers that it may be, the work after the
/// statuses a core short, as the live node runs it.
fn node() -> Probmap<Recorder> {
    let mut settings = NodeParams::defaults();
    settings.publish_raw = true;
    settings.publish_belief_grids = true;
    settings.prediction_horizons = vec![1.0];
    settings.estimator.tuning.parallel_min_cells = 1;
    let mut node = recording_probmap_with(settings);
    node.leave_a_core_after_statuses().unwrap();
    node
}

/// ROS time `t` (ns) reached and the tick due then fired, as the loop's timer fires it: a scan
/// stamped 30 ms later (and its pose) came while it predicted, except at the ticks `quiet`;
/// a scan in the middle of the period follows. Every stop of the forecast is run before the
/// next tick. Returns everything published, without the ROS time of publication.
fn mission(meeting: Meeting, quiet: &[usize]) -> Vec<(Topic, Recorded)> {
    let dt = (NodeParams::defaults().estimator.dt * NANOS_PER_SEC as f64).round() as Nanos;
    let start = 100 * NANOS_PER_SEC;
    let mut node = node();
    let mut waiting = Waiting::default();
    node.on_clock(clock(100.0), &mut waiting);
    for k in 1..=8 {
        let t = start + k as Nanos * dt;
        node.clock.on_clock(t);
        let due = node.ticker.as_mut().and_then(|ticker| ticker.next_due(t));
        assert_eq!(due, Some(t), "the tick at {t} ns is due");
        if !quiet.contains(&k) {
            let (p, msg) =
                two_obstacles_seen(Time::from_nanos(t + 30_000_000), 0.05 * (2 * k) as f64);
            waiting.poses.push_back(p);
            waiting.scans.push_back(msg);
        }
        match meeting {
            Meeting::TickFirst => {
                node.tick(t);
                node.take_ready(&mut waiting, t);
            }
            Meeting::ScanBetween => node.tick_then_a_waiting_scan(t, &mut waiting),
        }
        assert!(waiting.poses.is_empty() && waiting.scans.is_empty());
        let half = t + dt / 2;
        node.clock.on_clock(half - 1);
        let (p, msg) = two_obstacles_seen(Time::from_nanos(half - 1), 0.05 * (2 * k + 1) as f64);
        node.on_pose(p);
        node.on_scan(msg);
        while node.forecast_pending() {
            node.advance_forecast();
        }
    }
    assert_eq!(node.counters.scans_applied, 16 - quiet.len() as u64);
    assert_eq!(node.estimator.tracks().len(), 2, "both obstacles tracked");
    let published = node.sink.published.into_iter();
    published.map(|(t, m, _)| (t, m)).collect()
}

/// Everything but the association statuses, in order; and the statuses, in order.
fn without_statuses(published: &[(Topic, Recorded)]) -> (Vec<&(Topic, Recorded)>, Vec<&Recorded>) {
    let (statuses, rest): (Vec<_>, Vec<_>) = published
        .iter()
        .partition(|(t, _)| *t == Topic::Association);
    (rest, statuses.into_iter().map(|(_, m)| m).collect())
}

/// Where in `published` the message on `topic` stamped `stamp` is.
fn position(published: &[(Topic, Recorded)], topic: Topic, stamp: Nanos) -> usize {
    published
        .iter()
        .position(|(t, m)| *t == topic && stamp_of(m).to_nanos() == stamp)
        .unwrap_or_else(|| panic!("no {topic:?} stamped {stamp}"))
}

/// Test idea: the same mission, the scans that come while a tick predicts taken after the tick
/// (as before) and between its fusion and its sends. Both publish the same messages, bit for
/// bit, and, the association statuses aside, in the same order; each such scan's statuses come
/// before its tick's map, where before they came after the tick's markers; at the ticks no scan
/// met, the order is the same; and on every topic the stamps never go back.
#[test]
fn a_scan_meeting_a_tick_goes_before_its_maps_with_the_same_messages() {
    let quiet = [3, 6];
    let tick_first = mission(Meeting::TickFirst, &quiet);
    let scan_between = mission(Meeting::ScanBetween, &quiet);
    assert_eq!(tick_first.len(), scan_between.len());
    let (rest_a, statuses_a) = without_statuses(&tick_first);
    let (rest_b, statuses_b) = without_statuses(&scan_between);
    assert_eq!(statuses_a.len(), 16 - quiet.len());
    assert!(statuses_a == statuses_b, "the statuses differ");
    assert_eq!(rest_a.len(), rest_b.len());
    for (i, (a, b)) in rest_a.iter().zip(&rest_b).enumerate() {
        assert!(a == b, "message {i} ({:?}) differs", a.0);
    }

    let dt = (NodeParams::defaults().estimator.dt * NANOS_PER_SEC as f64).round() as Nanos;
    for k in 1..=8usize {
        let t = 100 * NANOS_PER_SEC + k as Nanos * dt;
        let at = |published: &[(Topic, Recorded)], topic| position(published, topic, t);
        if quiet.contains(&k) {
            // The tick's map and the next scan's statuses where they were: the same order.
            let next = |published: &[(Topic, Recorded)]| {
                position(published, Topic::Association, t + dt / 2 - 1)
            };
            assert_eq!(at(&tick_first, Topic::Map), at(&scan_between, Topic::Map));
            assert_eq!(next(&tick_first), next(&scan_between), "tick {k}");
            continue;
        }
        let status = |published: &[(Topic, Recorded)]| {
            position(published, Topic::Association, t + 30_000_000)
        };
        assert!(
            status(&tick_first) > at(&tick_first, Topic::Markers),
            "tick {k}"
        );
        assert!(
            status(&scan_between) < at(&scan_between, Topic::Map),
            "tick {k}"
        );
    }

    let topics = [
        Topic::Map,
        Topic::Markers,
        Topic::Belief(1),
        Topic::Association,
    ];
    for topic in topics {
        let stamps: Vec<Nanos> = scan_between
            .iter()
            .filter(|(t, _)| *t == topic)
            .map(|(_, m)| stamp_of(m).to_nanos())
            .collect();
        assert!(stamps.len() >= 16 - quiet.len(), "{topic:?}");
        assert!(stamps.is_sorted(), "{topic:?}: {stamps:?}");
    }
}
