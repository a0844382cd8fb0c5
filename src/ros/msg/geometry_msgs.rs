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

/// A 3-D vector: a translation (m), a velocity, a Marker's scale.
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

/// A rigid transform between two frames: a translation and a rotation.
///
/// [geometry_msgs/msg/Transform](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/Transform.msg)
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// The child frame's origin in the parent frame (m).
    pub translation: Vector3,
    /// The child frame's orientation in the parent frame.
    pub rotation: Quaternion,
}

ros_message!(
    Transform,
    "geometry_msgs",
    "Transform",
    "RIHS01_beb83fbe698636351461f6f35d1abb20010c43d55374d81bd041f1ba2581fddc"
);

/// The pose of frame `child_frame_id` in frame `header.frame_id` at `header.stamp`: one edge of
/// the TF tree, `header.frame_id` the parent.
///
/// The `.msg` calls it the transform "from `header.frame_id` to `child_frame_id`" (it moves the
/// parent's axes onto the child's); applied to coordinates it takes a point's child coordinates
/// to its parent coordinates, which tf2's `lookupTransform(target = header.frame_id, source =
/// child_frame_id)` calls the transform from source to target. probmap's `tf` module uses tf2's
/// words.
///
/// [geometry_msgs/msg/TransformStamped](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/TransformStamped.msg)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// When the transform holds, and the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child's pose in the parent.
    pub transform: Transform,
}

ros_message!(
    TransformStamped,
    "geometry_msgs",
    "TransformStamped",
    "RIHS01_0a241f87d04668d94099cbb5ba11691d5ad32c2f29682e4eb5653424bd275206"
);

/// A velocity: linear (m/s) and angular (rad/s) parts.
///
/// [geometry_msgs/msg/Twist](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/Twist.msg)
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity (m/s).
    pub linear: Vector3,
    /// Angular velocity about x, y, z (rad/s).
    pub angular: Vector3,
}

ros_message!(
    Twist,
    "geometry_msgs",
    "Twist",
    "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
);

/// A pose with its uncertainty.
///
/// [geometry_msgs/msg/PoseWithCovariance](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/PoseWithCovariance.msg)
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// The 6 x 6 covariance, row-major, of (x, y, z, rotation about x, about y, about z), the
    /// rotations about fixed axes (m^2, m rad, rad^2).
    #[serde(with = "float64_36")]
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        PoseWithCovariance {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

ros_message!(
    PoseWithCovariance,
    "geometry_msgs",
    "PoseWithCovariance",
    "RIHS01_9a7c0fd234b7f45c6098745ecccd773ca1085670e64107135397aee31c02e1bb"
);

/// A velocity with its uncertainty.
///
/// [geometry_msgs/msg/TwistWithCovariance](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/TwistWithCovariance.msg)
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The velocity.
    pub twist: Twist,
    /// The 6 x 6 covariance, row-major, of (vx, vy, vz, wx, wy, wz).
    #[serde(with = "float64_36")]
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        TwistWithCovariance {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

ros_message!(
    TwistWithCovariance,
    "geometry_msgs",
    "TwistWithCovariance",
    "RIHS01_49f574f033f095d8b6cd1beaca5ca7925e296e84af1716d16c89d38b059c8c18"
);

/// A `float64[36]` as CDR has it: 36 doubles and no length, as serde's tuples. (serde derives
/// arrays of at most 32 elements.)
mod float64_36 {
    use std::fmt;

    use serde::de::{Error, SeqAccess, Visitor};
    use serde::ser::SerializeTuple;
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(a: &[f64; 36], serializer: S) -> Result<S::Ok, S::Error> {
        let mut tuple = serializer.serialize_tuple(36)?;
        for x in a {
            tuple.serialize_element(x)?;
        }
        tuple.end()
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<[f64; 36], D::Error> {
        struct Array;

        impl<'de> Visitor<'de> for Array {
            type Value = [f64; 36];

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("36 float64")
            }

            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[f64; 36], A::Error> {
                let mut a = [0.0; 36];
                for (i, x) in a.iter_mut().enumerate() {
                    *x = seq
                        .next_element()?
                        .ok_or_else(|| A::Error::invalid_length(i, &self))?;
                }
                Ok(a)
            }
        }

        deserializer.deserialize_tuple(36, Array)
    }
}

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
