//! Why the node refused a scan or a detection, and the estimator's [`Reason`]s, as the sentences
//! the association statuses and the log say (docs/INTERFACE.md "Bad input").

use crate::error::ScanError;
use crate::estimator::Reason;
use crate::ros::convert::InputError;
use crate::ros::pose_history::PoseLookupError;
use crate::ros::tf::LookupError;

/// Why the node refused a scan whole, every detection of it rejected with it (docs/INTERFACE.md
/// "Bad input"). A stale scan (older than the pose history or than `max_scan_age`) is dropped
/// rather than refused.
#[derive(Debug, Clone, PartialEq)]
pub enum ScanRefusal {
    /// ROS time has not started: no `/clock` yet.
    NoClock,
    /// The scan's frame is neither the map frame nor the vehicle frame.
    Frame {
        /// The scan's frame.
        frame: String,
        /// The map frame (`frame_id`).
        map: String,
        /// The vehicle frame (`base_frame`).
        vehicle: String,
    },
    /// Stamped too far ahead of ROS time.
    Future {
        /// How far ahead (s).
        ahead: f64,
    },
    /// No vehicle pose at the stamp.
    NoPose(PoseLookupError),
    /// `pose_source: tf`: no transform from the vehicle frame, or the scan's frame, to the map
    /// frame at the stamp.
    NoTransform {
        /// The frame looked up from (`base_frame` or the scan's frame).
        frame: String,
        /// Why TF has none.
        error: LookupError,
    },
    /// The estimator refused it.
    Estimator(ScanError),
}

impl ScanRefusal {
    /// Whether the scan came too late (dropped as stale) rather than being refused.
    pub fn is_stale(&self) -> bool {
        matches!(
            self,
            ScanRefusal::NoPose(PoseLookupError::OlderThanHistory { .. })
                | ScanRefusal::Estimator(ScanError::TooOld { .. })
        )
    }
}

impl std::fmt::Display for ScanRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let verb = if self.is_stale() {
            "dropped"
        } else {
            "refused"
        };
        write!(f, "Scan {verb}: ")?;
        match self {
            ScanRefusal::NoClock => write!(f, "ROS time has not started (no /clock yet)"),
            ScanRefusal::Frame {
                frame,
                map,
                vehicle,
            } => write!(
                f,
                "frame {frame:?} is neither the map frame {map:?} nor the vehicle frame \
                 {vehicle:?}"
            ),
            ScanRefusal::Future { ahead } => {
                write!(f, "stamped {ahead:.3} s ahead of ROS time")
            }
            ScanRefusal::NoPose(e) => write!(f, "{e}"),
            ScanRefusal::NoTransform { frame, error } => {
                write!(
                    f,
                    "no TF transform from {frame:?} to the map frame: {error}"
                )
            }
            ScanRefusal::Estimator(e) => write!(f, "{e}"),
        }
    }
}

/// Why a detection was rejected, as its association status says after `rejected: `.
#[derive(Debug, Clone, Copy)]
pub enum Rejection<'a> {
    /// By the estimator ([`Decision::reason`]; `None`: no reason given).
    Estimator(Option<Reason>),
    /// By the node alone: a pose it could not use.
    Input(&'a InputError),
    /// With its whole scan.
    Scan(&'a ScanRefusal),
}

impl std::fmt::Display for Rejection<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejection::Estimator(Some(reason)) => write_reason(f, *reason),
            Rejection::Estimator(None) => write!(f, "no reason given"),
            Rejection::Input(e) => write!(f, "{e}"),
            Rejection::Scan(r) => write!(f, "{r}"),
        }
    }
}

/// Writes an estimator's [`Reason`] as its sentence.
pub fn write_reason(out: &mut impl std::fmt::Write, reason: Reason) -> std::fmt::Result {
    match reason {
        Reason::NotFinite => write!(out, "Detection has a non-finite number"),
        Reason::OutsideField { x, y } => {
            write!(out, "Detection at ({x:.3}, {y:.3}) is outside the field")
        }
        Reason::OutsideCone { x, y } => {
            write!(
                out,
                "Detection at ({x:.3}, {y:.3}) is outside the sensor cone"
            )
        }
        Reason::NoObstacleLeft => write!(
            out,
            "No obstacle left for it: the scan has more detections than l"
        ),
        Reason::Forced { undetected: 0 } => write!(
            out,
            "Forced: no score beat the threshold and no undetected obstacle was left"
        ),
        Reason::Forced { undetected } => {
            write!(out, "Forced: no score beat the threshold and ")?;
            write_forced_case(out, undetected)
        }
        Reason::Reinitialised { obstacle, .. } => write!(
            out,
            "Obstacle {obstacle}'s belief did not overlap the detection; reinitialised from a \
             uniform prior"
        ),
    }
}

/// Writes why no undetected obstacle was left for a forced detection, given |D^c| before the
/// scan: none was undetected, or the joint assignment gave them all to other detections of the
/// scan.
pub(super) fn write_forced_case(
    out: &mut impl std::fmt::Write,
    undetected: usize,
) -> std::fmt::Result {
    match undetected {
        0 => write!(out, "every obstacle is already detected"),
        1 => write!(
            out,
            "the one undetected obstacle went to another detection of the scan"
        ),
        n => write!(
            out,
            "all {n} undetected obstacles went to other detections of the scan"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(why: Rejection) -> String {
        why.to_string()
    }

    /// The estimator's reasons, each as the sentence its status says.
    #[test]
    fn every_reason_has_its_sentence() {
        let reason = |r| text(Rejection::Estimator(Some(r)));
        assert_eq!(
            reason(Reason::NotFinite),
            "Detection has a non-finite number"
        );
        assert_eq!(
            reason(Reason::OutsideField { x: 31.0, y: -0.5 }),
            "Detection at (31.000, -0.500) is outside the field"
        );
        assert_eq!(
            reason(Reason::OutsideCone { x: -5.0, y: 0.0 }),
            "Detection at (-5.000, 0.000) is outside the sensor cone"
        );
        assert_eq!(
            reason(Reason::NoObstacleLeft),
            "No obstacle left for it: the scan has more detections than l"
        );
        assert_eq!(
            reason(Reason::Forced { undetected: 0 }),
            "Forced: no score beat the threshold and no undetected obstacle was left"
        );
        assert_eq!(
            reason(Reason::Forced { undetected: 1 }),
            "Forced: no score beat the threshold and the one undetected obstacle went to another \
             detection of the scan"
        );
        assert_eq!(
            reason(Reason::Forced { undetected: 2 }),
            "Forced: no score beat the threshold and all 2 undetected obstacles went to other \
             detections of the scan"
        );
        assert_eq!(
            reason(Reason::Reinitialised {
                obstacle: 3,
                undetected: 0
            }),
            "Obstacle 3's belief did not overlap the detection; reinitialised from a uniform prior"
        );
        assert_eq!(text(Rejection::Estimator(None)), "no reason given");
    }

    /// The node's refusals of a whole scan, each as the sentence its status says, and which of
    /// them count as stale.
    #[test]
    fn every_refusal_has_its_sentence() {
        let refusal = |r: ScanRefusal| text(Rejection::Scan(&r));
        assert_eq!(
            refusal(ScanRefusal::NoClock),
            "Scan refused: ROS time has not started (no /clock yet)"
        );
        assert_eq!(
            refusal(ScanRefusal::Frame {
                frame: "camera".into(),
                map: "map".into(),
                vehicle: "base_link".into()
            }),
            "Scan refused: frame \"camera\" is neither the map frame \"map\" nor the vehicle frame \
             \"base_link\""
        );
        assert_eq!(
            refusal(ScanRefusal::Future { ahead: 2.5 }),
            "Scan refused: stamped 2.500 s ahead of ROS time"
        );
        assert_eq!(
            refusal(ScanRefusal::NoPose(PoseLookupError::Empty)),
            "Scan refused: No vehicle pose received yet"
        );
        let old = ScanRefusal::NoPose(PoseLookupError::OlderThanHistory { age: 3.0 });
        assert!(old.is_stale());
        assert_eq!(
            refusal(old),
            "Scan dropped: Stamp is 3.000 s older than the pose history (oldest pose kept)"
        );
        let too_old = ScanError::TooOld {
            stamp: 1.0,
            age: 2.0,
            max_age: 1.0,
        };
        assert!(ScanRefusal::Estimator(too_old.clone()).is_stale());
        assert_eq!(
            refusal(ScanRefusal::Estimator(too_old)),
            "Scan dropped: Scan stamped 1.000 s is 2.000 s older than the beliefs, beyond \
             max_scan_age 1.000 s"
        );
        let not_finite = ScanRefusal::Estimator(ScanError::NotFinite { what: "stamp" });
        assert!(!not_finite.is_stale());
        assert_eq!(
            refusal(not_finite),
            "Scan refused: Scan has a non-finite stamp"
        );
    }
}
