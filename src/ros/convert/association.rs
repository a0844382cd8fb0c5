//! Association decisions as `diagnostic_msgs/DiagnosticStatus`es, every float in C's `%.9e`
//! and every stamp exact: the estimator's decisions and the detections the node rejected itself,
//! through one key writer.

use std::fmt::Write as _;

use super::outcome::{write_forced_case, Rejection};
use crate::estimator::{Decision, DecisionKind, Reason};
use crate::ros::msg::{DiagnosticStatus, KeyValue, Time};
use crate::sensor::Detection;

/// Writes `x` as C's `printf("%.9e")` does: `-1.234567890e+03`, `0.000000000e+00`, `nan`,
/// `inf`, `-inf`. The association status carries every float so.
pub fn write_e9(out: &mut String, x: f64) {
    if x.is_nan() {
        out.push_str("nan");
        return;
    }
    if x.is_infinite() {
        out.push_str(if x > 0.0 { "inf" } else { "-inf" });
        return;
    }
    // -0 (e.g. eq. 11 with nothing detected) is written as 0: the value is zero either way.
    let x = if x == 0.0 { 0.0 } else { x };
    let start = out.len();
    // Rust's `{:e}` rounds exactly like glibc (correctly rounded decimal) but writes the
    // exponent bare (`e3`, `e-5`); C writes a sign and at least two digits.
    write!(out, "{x:.9e}").expect("writing to a String cannot fail");
    let e = start + out[start..].find('e').expect("{:e} writes an exponent");
    let exponent: i32 = out[e + 1..]
        .parse()
        .expect("{:e} writes an integer exponent");
    out.truncate(e);
    let sign = if exponent < 0 { '-' } else { '+' };
    write!(out, "e{sign}{:02}", exponent.abs()).expect("writing to a String cannot fail");
}

/// `x` formatted as `%.9e`; see [`write_e9`].
pub fn fmt_e9(x: f64) -> String {
    let mut s = String::new();
    write_e9(&mut s, x);
    s
}

/// A stamp as exact decimal seconds, `sec.nanosec` with 9 fractional digits.
///
/// The association status's `scan_stamp` is written so, not in `%.9e`: ten significant digits
/// resolve only whole seconds of a system-clock stamp (~1.7e9 s), and a consumer must be able
/// to find the scan by its stamp. Any float parser reads it.
pub fn write_stamp(out: &mut String, stamp: Time) {
    let nanos = stamp.to_nanos();
    let sign = if nanos < 0 { "-" } else { "" };
    let abs = nanos.unsigned_abs();
    write!(
        out,
        "{sign}{}.{:09}",
        abs / 1_000_000_000,
        abs % 1_000_000_000
    )
    .expect("writing to a String cannot fail");
}

/// `name` of every association status.
pub const ASSOCIATION_STATUS_NAME: &str = "probmap/association";

/// Writes one association decision as a `diagnostic_msgs/DiagnosticStatus` (docs/INTERFACE.md):
/// `name` `probmap/association`, `level` OK, WARN for forced and rejected; `message` a short
/// sentence; `values` in this order: `scan_stamp`, `detection_index`, `x`, `y`, `yaw`,
/// `decision`, `obstacle`, `threshold`, `best`, `p_best`, `p_<i>` for every i in D (by id),
/// `detected_before`, `p_error`, and `p_error_lower`, `p_error_upper` when eq. 9's bounds exist
/// (matched; forced too). Floats are `%.9e` ([`write_e9`]), the stamp exact ([`write_stamp`]),
/// integers plain; `obstacle` and `best` are `none` when there is no such obstacle.
pub fn association_status(d: &Decision, scan_stamp: Time) -> DiagnosticStatus {
    let obstacle = d
        .obstacle
        .map_or_else(|| "none".to_string(), |i| i.to_string());
    let (level, message) = match d.kind {
        DecisionKind::Matched => (DiagnosticStatus::OK, format!("matched obstacle {obstacle}")),
        DecisionKind::New => (DiagnosticStatus::OK, format!("new obstacle {obstacle}")),
        DecisionKind::Tentative => (
            DiagnosticStatus::OK,
            format!("tentative new obstacle {obstacle}"),
        ),
        DecisionKind::Forced => {
            let undetected = match d.reason {
                Some(Reason::Forced { undetected } | Reason::Reinitialised { undetected, .. }) => {
                    undetected
                }
                _ => 0,
            };
            let mut message = format!("forced onto obstacle {obstacle}: ");
            write_forced_case(&mut message, undetected).expect("writing to a String cannot fail");
            (DiagnosticStatus::WARN, message)
        }
        DecisionKind::Rejected => (
            DiagnosticStatus::WARN,
            format!("rejected: {}", Rejection::Estimator(d.reason)),
        ),
    };
    let fields = StatusFields {
        index: d.detection_index,
        detection: d.detection,
        kind: d.kind,
        obstacle: d.obstacle,
        threshold: d.threshold,
        best: d.best,
        p_best: d.p_best,
        scores: &d.scores,
        detected_before: d.detected_before,
        p_error: d.p_error,
        p_error_bounds: d.p_error_bounds,
    };
    status(level, message, &fields, scan_stamp)
}

/// The association status of a detection the node rejected before the estimator saw it, alone
/// or with its scan: what [`association_status`] writes of a rejected decision, against D as it
/// stands (`threshold`, m = `detected_before`), with `detection` as received.
pub fn rejection_status(
    index: usize,
    detection: Detection,
    why: Rejection<'_>,
    threshold: f64,
    detected_before: usize,
    scan_stamp: Time,
) -> DiagnosticStatus {
    let fields = StatusFields {
        index,
        detection,
        kind: DecisionKind::Rejected,
        obstacle: None,
        threshold,
        best: None,
        p_best: f64::NAN,
        scores: &[],
        detected_before,
        p_error: f64::NAN,
        p_error_bounds: None,
    };
    let message = format!("rejected: {why}");
    status(DiagnosticStatus::WARN, message, &fields, scan_stamp)
}

/// What an association status says of one detection, whoever decided it: the fields of
/// [`Decision`] that it publishes.
struct StatusFields<'a> {
    index: usize,
    detection: Detection,
    kind: DecisionKind,
    obstacle: Option<usize>,
    threshold: f64,
    best: Option<usize>,
    p_best: f64,
    scores: &'a [(usize, f64)],
    detected_before: usize,
    p_error: f64,
    p_error_bounds: Option<(f64, f64)>,
}

/// The key writer of every association status: `values` in the order of
/// [`association_status`].
fn status(level: u8, message: String, d: &StatusFields, scan_stamp: Time) -> DiagnosticStatus {
    let mut values = Vec::with_capacity(14 + d.scores.len());
    let mut kv = |key: &str, write: &dyn Fn(&mut String)| {
        let mut value = String::new();
        write(&mut value);
        values.push(KeyValue {
            key: key.to_string(),
            value,
        });
    };
    let e9 = |x: f64| move |s: &mut String| write_e9(s, x);
    let id = |i: Option<usize>| {
        move |s: &mut String| match i {
            Some(i) => write!(s, "{i}").expect("writing to a String cannot fail"),
            None => s.push_str("none"),
        }
    };
    kv("scan_stamp", &|s| write_stamp(s, scan_stamp));
    kv("detection_index", &|s| {
        write!(s, "{}", d.index).expect("writing to a String cannot fail")
    });
    kv("x", &e9(d.detection.x));
    kv("y", &e9(d.detection.y));
    kv("yaw", &e9(d.detection.yaw));
    kv("decision", &|s| s.push_str(d.kind.as_str()));
    kv("obstacle", &id(d.obstacle));
    kv("threshold", &e9(d.threshold));
    kv("best", &id(d.best));
    kv("p_best", &e9(d.p_best));
    for &(i, p) in d.scores {
        kv(&format!("p_{i}"), &e9(p));
    }
    kv("detected_before", &|s| {
        write!(s, "{}", d.detected_before).expect("writing to a String cannot fail")
    });
    kv("p_error", &e9(d.p_error));
    if let Some((lower, upper)) = d.p_error_bounds {
        kv("p_error_lower", &e9(lower));
        kv("p_error_upper", &e9(upper));
    }
    DiagnosticStatus {
        level,
        name: ASSOCIATION_STATUS_NAME.to_string(),
        message,
        hardware_id: String::new(),
        values,
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;
    use crate::ros::convert::{InputError, ScanRefusal};

    #[test]
    fn e9_matches_c_printf() {
        // Values worked by hand against `printf '%.9e'`.
        assert_eq!(fmt_e9(0.0), "0.000000000e+00");
        assert_eq!(fmt_e9(-0.0), "0.000000000e+00");
        assert_eq!(fmt_e9(1234.5), "1.234500000e+03");
        assert_eq!(fmt_e9(-6.63145596216231e-5), "-6.631455962e-05");
        assert_eq!(fmt_e9(1.0 / (4800.0 * PI)), "6.631455962e-05");
        assert_eq!(fmt_e9(1e100), "1.000000000e+100");
        assert_eq!(fmt_e9(f64::NAN), "nan");
        assert_eq!(fmt_e9(f64::NEG_INFINITY), "-inf");
        // Rounds to nearest: 9.9999999996 has ten nines after rounding -> next power of ten.
        assert_eq!(fmt_e9(9.9999999996), "1.000000000e+01");
    }

    #[test]
    fn stamps_are_written_exactly() {
        let mut s = String::new();
        write_stamp(
            &mut s,
            Time {
                sec: 1_712_320_496,
                nanosec: 5,
            },
        );
        assert_eq!(s, "1712320496.000000005");
        s.clear();
        write_stamp(&mut s, Time::from_nanos(-1));
        assert_eq!(s, "-0.000000001");
    }

    fn decision(kind: DecisionKind) -> Decision {
        Decision {
            detection_index: 2,
            detection: Detection {
                x: 1.5,
                y: -2.0,
                yaw: 0.25,
            },
            kind,
            obstacle: Some(3),
            threshold: 1.0 / (4800.0 * PI),
            best: Some(3),
            p_best: 1e-3,
            scores: vec![(1, 2e-5), (3, 1e-3)],
            detected_before: 2,
            p_error: 0.125,
            p_error_bounds: Some((0.1, 0.875)),
            reason: None,
        }
    }

    fn value<'a>(s: &'a DiagnosticStatus, key: &str) -> &'a str {
        &s.values
            .iter()
            .find(|kv| kv.key == key)
            .unwrap_or_else(|| panic!("no key {key}"))
            .value
    }

    #[test]
    fn association_status_has_every_key_in_order() {
        let stamp = Time {
            sec: 12,
            nanosec: 500_000_000,
        };
        let s = association_status(&decision(DecisionKind::Matched), stamp);
        let keys: Vec<&str> = s.values.iter().map(|kv| kv.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "scan_stamp",
                "detection_index",
                "x",
                "y",
                "yaw",
                "decision",
                "obstacle",
                "threshold",
                "best",
                "p_best",
                "p_1",
                "p_3",
                "detected_before",
                "p_error",
                "p_error_lower",
                "p_error_upper"
            ]
        );
        assert_eq!(s.name, "probmap/association");
        assert_eq!(s.level, DiagnosticStatus::OK);
        assert_eq!(s.message, "matched obstacle 3");
        assert_eq!(value(&s, "scan_stamp"), "12.500000000");
        assert_eq!(value(&s, "threshold"), "6.631455962e-05");
        assert_eq!(value(&s, "p_3"), "1.000000000e-03");
        assert_eq!(value(&s, "decision"), "matched");
        assert_eq!(value(&s, "detection_index"), "2");
    }

    #[test]
    fn rejected_and_forced_statuses_warn_and_say_why() {
        let d = decision(DecisionKind::Rejected);
        let outside = InputError::OutsideField { x: 99.0, y: 0.0 };
        let why = Rejection::Input(&outside);
        let s = rejection_status(2, d.detection, why, d.threshold, 2, Time::ZERO);
        assert_eq!(s.level, DiagnosticStatus::WARN);
        assert_eq!(
            s.message,
            "rejected: Detection at (99.000, 0.000) lies outside the field"
        );
        assert_eq!(value(&s, "obstacle"), "none");
        assert_eq!(value(&s, "p_error"), "nan");
        assert!(s.values.iter().all(|kv| kv.key != "p_error_lower"));

        let mut d = decision(DecisionKind::Forced);
        d.reason = Some(Reason::Forced { undetected: 0 });
        let s = association_status(&d, Time::ZERO);
        assert_eq!(s.level, DiagnosticStatus::WARN);
        assert_eq!(value(&s, "decision"), "forced");
        assert_eq!(
            s.message,
            "forced onto obstacle 3: every obstacle is already detected"
        );
    }

    /// Regression: a forced status said "every obstacle is already detected" also when D^c was
    /// not empty and the joint assignment had given its obstacles to other detections of the
    /// scan. It now says which case forced it, reinitialised or not.
    #[test]
    fn a_forced_status_says_whether_undetected_obstacles_went_to_other_detections() {
        let forced = |reason| {
            let mut d = decision(DecisionKind::Forced);
            d.reason = Some(reason);
            association_status(&d, Time::ZERO).message
        };
        assert_eq!(
            forced(Reason::Forced { undetected: 1 }),
            "forced onto obstacle 3: the one undetected obstacle went to another detection of the \
             scan"
        );
        assert_eq!(
            forced(Reason::Reinitialised {
                obstacle: 3,
                undetected: 2
            }),
            "forced onto obstacle 3: all 2 undetected obstacles went to other detections of the \
             scan"
        );
        assert_eq!(
            forced(Reason::Reinitialised {
                obstacle: 3,
                undetected: 0
            }),
            "forced onto obstacle 3: every obstacle is already detected"
        );
    }

    /// A detection rejected by the node has the status of one the estimator rejected, but for
    /// its sentence: the same keys in the same order, the same values.
    #[test]
    fn a_node_rejection_is_written_as_a_rejected_decision() {
        let mut d = decision(DecisionKind::Rejected);
        (d.obstacle, d.best, d.p_best) = (None, None, f64::NAN);
        d.scores.clear();
        (d.p_error, d.p_error_bounds) = (f64::NAN, None);
        d.reason = Some(Reason::NotFinite);
        let stamp = Time {
            sec: 3,
            nanosec: 25,
        };
        let decided = association_status(&d, stamp);
        let refused = ScanRefusal::NoClock;
        let why = Rejection::Scan(&refused);
        let node = rejection_status(2, d.detection, why, d.threshold, 2, stamp);
        assert_eq!(node.values, decided.values);
        assert_eq!((node.level, &node.name), (decided.level, &decided.name));
        assert_eq!(
            decided.message,
            "rejected: Detection has a non-finite number"
        );
        assert_eq!(
            node.message,
            "rejected: Scan refused: ROS time has not started (no /clock yet)"
        );
    }
}
