//! A short history of vehicle poses, to find the pose at a scan's stamp.
//!
//! A scan needs the vehicle pose at its stamp twice: for the sensor cone (negative information)
//! and, for a vehicle-frame scan, to bring its detections into the map frame. Poses and scans
//! arrive on separate topics at their own rates, so the pose at a stamp is interpolated between
//! the two poses around it (position linearly, yaw along the shorter arc). A stamp after the
//! newest pose gets the newest pose if it is at most `hold` newer (zero-order hold: the
//! vehicle pose usually arrives just before or just after the scan of the same instant; no hold
//! limit at all for a fixed sensor whose pose is published once); a stamp before the oldest pose
//! kept is refused, as is any stamp when no pose came yet.

use std::collections::VecDeque;

use thiserror::Error;

use crate::grid::{angle_diff, wrap_angle, Pose2};
use crate::ros::clock::{secs_from_nanos, Nanos};

/// Why there is no pose at a stamp.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PoseLookupError {
    /// No pose has been received (since the start or the last reset).
    #[error("No vehicle pose received yet")]
    Empty,
    /// The stamp is before the oldest pose kept.
    #[error("Stamp is {age:.3} s older than the pose history (oldest pose kept)")]
    OlderThanHistory {
        /// How much older than the oldest pose (s).
        age: f64,
    },
    /// The stamp is newer than the newest pose by more than the hold time (`pose_timeout`).
    #[error(
        "Newest vehicle pose is {gap:.3} s older than the stamp, beyond pose_timeout \
         ({hold:.3} s): raise pose_timeout, or set it to 0 to hold the newest pose forever"
    )]
    NoRecentPose {
        /// Stamp minus newest pose stamp (s).
        gap: f64,
        /// The hold time (s).
        hold: f64,
    },
}

/// Why a pose was not added.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PoseOrderError {
    /// Older than the newest pose already kept (best-effort delivery may reorder).
    #[error("Pose stamp is {behind:.3} s older than the newest pose")]
    OutOfOrder {
        /// Newest stamp minus this stamp (s).
        behind: f64,
    },
}

/// Vehicle poses in the map frame, oldest first, covering the last `span` of ROS time.
#[derive(Debug, Clone)]
pub struct PoseHistory {
    poses: VecDeque<(Nanos, Pose2)>,
    span: Nanos,
    /// `None`: the newest pose stands for every later stamp.
    hold: Option<Nanos>,
    capacity: usize,
}

impl PoseHistory {
    /// A history keeping poses up to `span` older than the newest (at most `capacity` of them),
    /// and holding the newest pose for stamps up to `hold` after it (`None`: for any later stamp).
    pub fn new(span: Nanos, hold: Option<Nanos>, capacity: usize) -> Self {
        let capacity = capacity.max(2);
        PoseHistory {
            poses: VecDeque::with_capacity(capacity),
            span,
            hold,
            capacity,
        }
    }

    /// Forgets every pose (after ROS time jumped back).
    pub fn clear(&mut self) {
        self.poses.clear();
    }

    /// The newest pose and its stamp.
    pub fn newest(&self) -> Option<(Nanos, Pose2)> {
        self.poses.back().copied()
    }

    /// Number of poses kept.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether no pose is kept.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Adds a pose; one with the newest stamp replaces it, an older one is refused. Poses older
    /// than `span` behind the newest are dropped, and the oldest beyond `capacity`.
    pub fn push(&mut self, stamp: Nanos, pose: Pose2) -> Result<(), PoseOrderError> {
        if let Some(&(newest, _)) = self.poses.back() {
            if stamp < newest {
                return Err(PoseOrderError::OutOfOrder {
                    behind: secs_from_nanos(newest - stamp),
                });
            }
            if stamp == newest {
                self.poses.pop_back();
            }
        }
        if self.poses.len() == self.capacity {
            self.poses.pop_front();
        }
        self.poses.push_back((stamp, pose));
        // Keep one pose at or before (newest - span), so that a stamp exactly `span` old still
        // has a pose on each side.
        while self.poses.len() > 2 && self.poses[1].0 <= stamp - self.span {
            self.poses.pop_front();
        }
        Ok(())
    }

    /// The vehicle pose at `stamp`.
    pub fn at(&self, stamp: Nanos) -> Result<Pose2, PoseLookupError> {
        let (&(oldest, first), &(newest, last)) = match (self.poses.front(), self.poses.back()) {
            (Some(a), Some(b)) => (a, b),
            _ => return Err(PoseLookupError::Empty),
        };
        if stamp >= newest {
            return match self.hold {
                Some(hold) if stamp - newest > hold => Err(PoseLookupError::NoRecentPose {
                    gap: secs_from_nanos(stamp - newest),
                    hold: secs_from_nanos(hold),
                }),
                _ => Ok(last),
            };
        }
        if stamp < oldest {
            return Err(PoseLookupError::OlderThanHistory {
                age: secs_from_nanos(oldest - stamp),
            });
        }
        if stamp == oldest {
            return Ok(first);
        }
        // The first pose strictly after the stamp; the one before it is at or before the stamp.
        let after = self.poses.partition_point(|&(t, _)| t <= stamp);
        let (t0, p0) = self.poses[after - 1];
        let (t1, p1) = self.poses[after];
        Ok(interpolate(p0, p1, (stamp - t0) as f64 / (t1 - t0) as f64))
    }
}

/// The pose a fraction `s` in [0, 1] of the way from `a` to `b`: position linearly, yaw along the
/// shorter arc (through +-pi when that is shorter).
pub fn interpolate(a: Pose2, b: Pose2, s: f64) -> Pose2 {
    Pose2 {
        x: a.x + s * (b.x - a.x),
        y: a.y + s * (b.y - a.y),
        yaw: wrap_angle(a.yaw + s * angle_diff(b.yaw, a.yaw)),
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;
    use crate::ros::clock::NANOS_PER_SEC;

    const S: Nanos = NANOS_PER_SEC;

    fn history() -> PoseHistory {
        PoseHistory::new(2 * S, Some(S / 2), 100)
    }

    #[test]
    fn empty_history_has_no_pose() {
        assert_eq!(history().at(0), Err(PoseLookupError::Empty));
    }

    #[test]
    fn poses_between_samples_are_interpolated_with_yaw_across_pi() {
        let mut h = history();
        h.push(10 * S, Pose2::new(0.0, 0.0, PI - 0.1)).unwrap();
        h.push(11 * S, Pose2::new(2.0, -4.0, -PI + 0.1)).unwrap();
        let p = h.at(10 * S + S / 4).unwrap();
        assert!((p.x - 0.5).abs() < 1e-12 && (p.y + 1.0).abs() < 1e-12);
        // A quarter of the 0.2 rad arc through pi, not of the 2*pi - 0.2 rad one.
        assert!(
            (angle_diff(p.yaw, PI - 0.05)).abs() < 1e-12,
            "yaw {}",
            p.yaw
        );
        assert_eq!(h.at(10 * S).unwrap().x, 0.0);
        assert_eq!(h.at(11 * S).unwrap().x, 2.0);
    }

    #[test]
    fn newest_pose_is_held_for_the_hold_time_only() {
        let mut h = history();
        h.push(10 * S, Pose2::new(1.0, 2.0, 0.3)).unwrap();
        assert_eq!(h.at(10 * S + S / 2).unwrap(), Pose2::new(1.0, 2.0, 0.3));
        assert!(matches!(
            h.at(10 * S + S / 2 + 1),
            Err(PoseLookupError::NoRecentPose { .. })
        ));
    }

    #[test]
    fn with_no_hold_limit_the_newest_pose_stands_for_any_later_stamp_only() {
        let mut h = PoseHistory::new(2 * S, None, 100);
        h.push(10 * S, Pose2::new(1.0, 2.0, 0.3)).unwrap();
        assert_eq!(h.at(10 * S + 3600 * S).unwrap(), Pose2::new(1.0, 2.0, 0.3));
        // Still no pose before the first one: the hold runs forward only.
        assert!(matches!(
            h.at(10 * S - 1),
            Err(PoseLookupError::OlderThanHistory { .. })
        ));
    }

    #[test]
    fn the_refusal_beyond_the_hold_names_the_parameter_to_raise() {
        let mut h = history();
        h.push(10 * S, Pose2::default()).unwrap();
        let text = h.at(11 * S).unwrap_err().to_string();
        assert_eq!(
            text,
            "Newest vehicle pose is 1.000 s older than the stamp, beyond pose_timeout (0.500 s): \
             raise pose_timeout, or set it to 0 to hold the newest pose forever"
        );
    }

    #[test]
    fn stamps_older_than_the_history_are_refused_and_old_poses_dropped() {
        let mut h = history();
        for k in 0..=10 {
            h.push(k * S, Pose2::new(k as f64, 0.0, 0.0)).unwrap();
        }
        // span 2 s: poses at 8, 9, 10 kept.
        assert_eq!(h.len(), 3);
        assert!((h.at(8 * S + S / 2).unwrap().x - 8.5).abs() < 1e-12);
        assert!(matches!(
            h.at(8 * S - 1),
            Err(PoseLookupError::OlderThanHistory { .. })
        ));
    }

    #[test]
    fn out_of_order_poses_are_refused_and_equal_stamps_replace() {
        let mut h = history();
        h.push(5 * S, Pose2::new(1.0, 0.0, 0.0)).unwrap();
        assert!(matches!(
            h.push(4 * S, Pose2::default()),
            Err(PoseOrderError::OutOfOrder { .. })
        ));
        h.push(5 * S, Pose2::new(3.0, 0.0, 0.0)).unwrap();
        assert_eq!(h.len(), 1);
        assert_eq!(h.newest().unwrap().1.x, 3.0);
    }

    #[test]
    fn capacity_bounds_the_history() {
        let mut h = PoseHistory::new(100 * S, Some(0), 4);
        for k in 0..10 {
            h.push(k, Pose2::default()).unwrap();
        }
        assert_eq!(h.len(), 4);
        assert!(h.at(5).is_err() && h.at(6).is_ok());
    }
}
