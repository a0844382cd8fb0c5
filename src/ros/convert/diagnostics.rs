//! The node's health as its `/diagnostics` status (docs/INTERFACE.md "Diagnostics"): one
//! `diagnostic_msgs/DiagnosticStatus`, its values from the node's counters and health figures
//! and the estimator's state.

use std::time::Instant;

use super::{fmt_e9, set_header, write_stamp};
use crate::ros::clock::{secs_from_nanos, Nanos};
use crate::ros::msg::{DiagnosticArray, DiagnosticStatus, KeyValue, Time};
use crate::ros::node::{Counters, Health, Vehicle};

/// What the health status says before its values.
#[derive(Debug, Clone, Copy)]
pub enum Condition<'a> {
    /// WARN: ROS time has not started (`use_sim_time` and no `/clock` yet).
    WaitingForClock,
    /// WARN: input was refused recently, for this reason.
    RefusedRecently(&'a str),
    /// OK.
    Running,
}

/// Everything the health status reports.
#[derive(Debug, Clone, Copy)]
pub struct HealthReport<'a> {
    /// The status's `name` (`<node>: health`).
    pub name: &'a str,
    /// Its level and message.
    pub condition: Condition<'a>,
    /// The beliefs' time.
    pub belief_time: Time,
    /// |D|.
    pub obstacles_detected: usize,
    /// l.
    pub obstacle_count: usize,
    /// What the node received, applied and refused.
    pub counters: &'a Counters,
    /// Step times, input stamps, the last refusal.
    pub health: &'a Health,
    /// The vehicles of `vehicles`, each reported on its own; empty for the one default vehicle.
    pub vehicles: &'a [Vehicle],
    /// Scans waiting for older ones of other vehicles.
    pub scans_waiting: usize,
    /// ROS time now (input ages), `None` before it starts.
    pub now: Option<Nanos>,
    /// Wall time now (the last refusal's age).
    pub wall_now: Instant,
}

/// Writes the health status into `out`, stamped `stamp` in `frame_id`: level and message from
/// the [`Condition`], then the values in the order docs/INTERFACE.md lists them, floats in
/// `%.9e` ([`fmt_e9`]), ages `never` when there is nothing to age.
pub fn fill_health_diagnostics(
    report: &HealthReport<'_>,
    stamp: Time,
    frame_id: &str,
    out: &mut DiagnosticArray,
) {
    let (level, message) = match report.condition {
        Condition::WaitingForClock => (
            DiagnosticStatus::WARN,
            "waiting for /clock (use_sim_time is true)".to_string(),
        ),
        Condition::RefusedRecently(reason) => (
            DiagnosticStatus::WARN,
            format!("input refused recently: {reason}"),
        ),
        Condition::Running => (DiagnosticStatus::OK, "running".to_string()),
    };
    set_header(&mut out.header, stamp, frame_id);
    out.status.clear();
    out.status.push(DiagnosticStatus {
        level,
        name: report.name.to_string(),
        message,
        hardware_id: String::new(),
        values: health_values(report),
    });
}

/// The age at ROS time `now` of an input stamped `t` (s, `%.9e`), `never` without one.
fn age_at(t: Option<Nanos>, now: Option<Nanos>) -> String {
    match (t, now) {
        (Some(t), Some(now)) => fmt_e9(secs_from_nanos(now - t)),
        _ => "never".to_string(),
    }
}

/// The health status's values, in order.
fn health_values(r: &HealthReport<'_>) -> Vec<KeyValue> {
    let (c, h) = (r.counters, r.health);
    let age = |t| age_at(t, r.now);
    let mut belief_time = String::new();
    write_stamp(&mut belief_time, r.belief_time);
    let values: [(&str, String); 23] = [
        ("belief_time", belief_time),
        ("obstacles_detected", r.obstacles_detected.to_string()),
        ("obstacle_count", r.obstacle_count.to_string()),
        ("step_time_last_s", fmt_e9(h.step_last)),
        ("step_time_mean_s", fmt_e9(h.mean_step())),
        ("step_time_max_s", fmt_e9(h.step_max)),
        ("scan_update_time_last_s", fmt_e9(h.scan_update_last)),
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
        (
            "last_refusal",
            h.last_refusal
                .as_ref()
                .map_or_else(String::new, |(_, reason)| reason.clone()),
        ),
        (
            "last_refusal_age_wall_s",
            h.last_refusal.as_ref().map_or_else(
                || "never".to_string(),
                |(at, _)| fmt_e9(r.wall_now.saturating_duration_since(*at).as_secs_f64()),
            ),
        ),
    ];
    let mut values: Vec<KeyValue> = values
        .into_iter()
        .map(|(key, value)| KeyValue {
            key: key.to_string(),
            value,
        })
        .collect();
    if !r.vehicles.is_empty() {
        vehicle_values(r, &mut values);
    }
    values
}

/// With `vehicles`, after the node's values: `scans_waiting`, `scans_applied_late`, then for
/// each vehicle `vehicles.<name>.<key>` of its counts and input ages.
fn vehicle_values(r: &HealthReport<'_>, out: &mut Vec<KeyValue>) {
    let age = |t| age_at(t, r.now);
    let mut push = |key: String, value: String| out.push(KeyValue { key, value });
    push("scans_waiting".into(), r.scans_waiting.to_string());
    let late = r.counters.scans_applied_late;
    push("scans_applied_late".into(), late.to_string());
    for v in r.vehicles {
        let name = v.name.as_deref().unwrap_or_default();
        let c = &v.counts;
        for (key, value) in [
            ("poses_received", c.poses_received.to_string()),
            ("poses_rejected", c.poses_rejected.to_string()),
            ("scans_received", c.scans_received.to_string()),
            ("scans_applied", c.scans_applied.to_string()),
            ("scans_dropped_stale", c.scans_dropped_stale.to_string()),
            ("scans_rejected", c.scans_rejected.to_string()),
            ("last_pose_age_s", age(v.last_pose_stamp)),
            ("last_scan_age_s", age(v.last_scan_stamp)),
        ] {
            push(format!("vehicles.{name}.{key}"), value);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The keys docs/INTERFACE.md lists, in its order, and the condition as level and message.
    #[test]
    fn health_status_has_every_key_in_order() {
        let counters = Counters {
            scans_applied: 3,
            ..Counters::default()
        };
        let health = Health::default();
        let report = HealthReport {
            name: "probmap: health",
            condition: Condition::RefusedRecently("Scan refused: no"),
            belief_time: Time { sec: 2, nanosec: 5 },
            obstacles_detected: 1,
            obstacle_count: 4,
            counters: &counters,
            health: &health,
            vehicles: &[],
            scans_waiting: 0,
            now: Some(0),
            wall_now: Instant::now(),
        };
        let mut out = DiagnosticArray::default();
        fill_health_diagnostics(&report, Time::ZERO, "map", &mut out);
        let s = &out.status[0];
        assert_eq!(s.level, DiagnosticStatus::WARN);
        assert_eq!(s.message, "input refused recently: Scan refused: no");
        let keys: Vec<&str> = s.values.iter().map(|kv| kv.key.as_str()).collect();
        assert_eq!(
            keys[..3],
            ["belief_time", "obstacles_detected", "obstacle_count"]
        );
        assert_eq!(keys[21..], ["last_refusal", "last_refusal_age_wall_s"]);
        assert_eq!(s.values[0].value, "2.000000005");
        assert_eq!(s.values[8].value, "3");
        assert_eq!(s.values[15].value, "never");
    }
}
