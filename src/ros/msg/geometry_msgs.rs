//! geometry_msgs: points, orientations, poses and vectors.

use ros2_client::Message;
use serde::{Deserialize, Serialize};

use super::{Header, RosMessage};

/// A position in 3-D space (m).
///
/// [geometry_msgs/msg/Point](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/Point.msg)
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// z (m).
    pub z: f64,
}

ros_message!(
    Point,
    "geometry_msgs",
    "Point",
    "RIHS01_6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881"
);

/// An orientation as a unit quaternion; the `.msg` default (and ours) is the identity.
///
/// [geometry_msgs/msg/Quaternion](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/Quaternion.msg)
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
    /// w (scalar) component.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion::IDENTITY
    }
}

impl Quaternion {
    /// No rotation (the `.msg` default `w = 1`).
    pub const IDENTITY: Quaternion = Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// The rotation by `yaw` (rad) about +z.
    pub fn from_yaw(yaw: f64) -> Self {
        let (s, c) = (0.5 * yaw).sin_cos();
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// The yaw (rad, in `(-pi, pi]`) of this rotation: the heading of its x axis projected on the
    /// xy plane. Works for non-normalised quaternions (the ratio cancels the norm).
    pub fn yaw(&self) -> f64 {
        let siny = 2.0 * (self.w * self.z + self.x * self.y);
        let cosy = 1.0 - 2.0 * (self.y * self.y + self.z * self.z);
        siny.atan2(cosy)
    }
}

ros_message!(
    Quaternion,
    "geometry_msgs",
    "Quaternion",
    "RIHS01_8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684"
);

/// A position and orientation.
///
/// [geometry_msgs/msg/Pose](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/Pose.msg)
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position (m).
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

ros_message!(
    Pose,
    "geometry_msgs",
    "Pose",
    "RIHS01_d501954e9476cea2996984e812054b68026ae0bfae789d9a10b23daf35cc90fa"
);

/// A pose with stamp and frame.
///
/// [geometry_msgs/msg/PoseStamped](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/PoseStamped.msg)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Stamp and frame of `pose`.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

ros_message!(
    PoseStamped,
    "geometry_msgs",
    "PoseStamped",
    "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"
);

/// Poses sharing one stamp and frame.
///
/// [geometry_msgs/msg/PoseArray](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/PoseArray.msg)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseArray {
    /// Stamp and frame of every pose.
    pub header: Header,
    /// The poses.
    pub poses: Vec<Pose>,
}

ros_message!(
    PoseArray,
    "geometry_msgs",
    "PoseArray",
    "RIHS01_af0cc36d190e104d546d168d6b39df04fa4b4ccecf59cb4c9ed328d3d5004aa0"
);

/// A 3-D vector (a scale, in Marker).
///
/// [geometry_msgs/msg/Vector3](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/Vector3.msg)
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

ros_message!(
    Vector3,
    "geometry_msgs",
    "Vector3",
    "RIHS01_cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d"
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_round_trips_through_quaternion_including_pi() {
        for yaw in [
            0.0,
            0.3,
            -2.0,
            std::f64::consts::PI,
            -std::f64::consts::FRAC_PI_2,
        ] {
            let q = Quaternion::from_yaw(yaw);
            let back = q.yaw();
            let d = (back - yaw + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
                - std::f64::consts::PI;
            assert!(d.abs() < 1e-12, "yaw {yaw} came back as {back}");
        }
    }
}
