//! A `nav_msgs/Odometry` as the vehicle's pose in the map frame (`pose_source: odometry`).
//!
//! The contract (docs/INTERFACE.md, "Inputs"): the odometry's `header.frame_id` is the map frame
//! `frame_id`, its `child_frame_id` the vehicle frame `base_frame` or empty (a sender that does
//! not name it); anything else is refused, since the pose would be some other frame's pose in
//! some other frame. (A robot whose odometry is in `odom` gives its map pose through TF:
//! `pose_source: tf`.) The pose then goes through the same checks as a `PoseStamped` on `pose`;
//! the covariance and the twist are not used.

use thiserror::Error;

use crate::grid::Pose2;
use crate::ros::clock::Nanos;
use crate::ros::convert::{self, InputError};
use crate::ros::msg::Odometry;

/// Why an odometry message gives no vehicle pose.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum OdometryError {
    /// `header.frame_id` is not the map frame.
    #[error("Odometry frame {frame:?} is not the map frame {map_frame:?}")]
    Frame {
        /// The message's `header.frame_id`.
        frame: String,
        /// `frame_id`.
        map_frame: String,
    },
    /// `child_frame_id` is neither the vehicle frame nor empty.
    #[error("Odometry child frame {child:?} is not the vehicle frame {base_frame:?}")]
    ChildFrame {
        /// The message's `child_frame_id`.
        child: String,
        /// `base_frame`.
        base_frame: String,
    },
    /// The pose's numbers are refused as a `pose` message's would be.
    #[error(transparent)]
    Pose(#[from] InputError),
}

/// The stamp (ns of ROS time) and the vehicle's planar pose in the map frame (x, y in m, yaw in
/// rad in [0, 2*pi)) of an odometry message whose frames are `map_frame` (`frame_id`) and
/// `base_frame` (or empty), checked as [`convert::pose2_of`] checks a pose.
pub fn vehicle_pose(
    msg: &Odometry,
    map_frame: &str,
    base_frame: &str,
) -> Result<(Nanos, Pose2), OdometryError> {
    if msg.header.frame_id != map_frame {
        return Err(OdometryError::Frame {
            frame: msg.header.frame_id.clone(),
            map_frame: map_frame.into(),
        });
    }
    if !(msg.child_frame_id.is_empty() || msg.child_frame_id == base_frame) {
        return Err(OdometryError::ChildFrame {
            child: msg.child_frame_id.clone(),
            base_frame: base_frame.into(),
        });
    }
    let pose = convert::pose2_of(&msg.pose.pose)?;
    Ok((msg.header.stamp.to_nanos(), pose))
}

#[cfg(test)]
mod tests {
    use std::f64::consts::FRAC_PI_2;

    use super::*;
    use crate::ros::msg::{Header, Point, Quaternion, Time};

    fn odometry(frame: &str, child: &str) -> Odometry {
        let mut msg = Odometry {
            header: Header {
                stamp: Time {
                    sec: 12,
                    nanosec: 500_000_000,
                },
                frame_id: frame.into(),
            },
            child_frame_id: child.into(),
            ..Default::default()
        };
        msg.pose.pose.position = Point {
            x: 1.5,
            y: -2.0,
            z: 9.0,
        };
        // 90 degrees left.
        msg.pose.pose.orientation = Quaternion::from_yaw(FRAC_PI_2);
        msg
    }

    #[test]
    fn odometry_in_the_map_frame_gives_the_vehicle_pose() {
        for child in ["base_link", ""] {
            let (stamp, pose) = vehicle_pose(&odometry("map", child), "map", "base_link").unwrap();
            assert_eq!(stamp, 12_500_000_000);
            assert_eq!((pose.x, pose.y), (1.5, -2.0));
            assert!((pose.yaw - FRAC_PI_2).abs() < 1e-12);
        }
    }

    #[test]
    fn other_frames_are_refused_by_name() {
        assert_eq!(
            vehicle_pose(&odometry("odom", "base_link"), "map", "base_link")
                .unwrap_err()
                .to_string(),
            "Odometry frame \"odom\" is not the map frame \"map\""
        );
        assert_eq!(
            vehicle_pose(&odometry("map", "base_footprint"), "map", "base_link")
                .unwrap_err()
                .to_string(),
            "Odometry child frame \"base_footprint\" is not the vehicle frame \"base_link\""
        );
    }

    #[test]
    fn bad_numbers_are_refused_as_a_pose_is() {
        let mut msg = odometry("map", "base_link");
        msg.pose.pose.orientation = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        assert!(matches!(
            vehicle_pose(&msg, "map", "base_link"),
            Err(OdometryError::Pose(InputError::BadQuaternion { .. }))
        ));
        msg.pose.pose.position.x = f64::NAN;
        assert_eq!(
            vehicle_pose(&msg, "map", "base_link")
                .unwrap_err()
                .to_string(),
            "Position is not finite"
        );
    }
}
