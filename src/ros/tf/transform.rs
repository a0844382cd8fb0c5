//! A rigid transform of 3-D space, its composition and interpolation, and its projection onto
//! the map plane.

use nalgebra::{Quaternion as NaQuaternion, UnitQuaternion, Vector3};
use thiserror::Error;

use crate::grid::{wrap_angle, Pose2};
use crate::ros::convert::QUATERNION_NORM_TOLERANCE;
use crate::ros::msg;

/// Why the numbers of a transform or pose message are not a rigid transform.
///
/// `what` names the part as the message calls it: `Translation` and `Rotation` for a
/// `geometry_msgs/Transform`, `Position` and `Orientation` for a `geometry_msgs/Pose` (the texts
/// are then those of a refused pose or detection, `convert::InputError`).
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum NotRigid {
    /// A number is NaN or infinite.
    #[error("{what} is not finite")]
    NotFinite {
        /// Which part.
        what: &'static str,
    },
    /// The quaternion's norm is not 1 within [`QUATERNION_NORM_TOLERANCE`] (zero included).
    #[error("{what} quaternion has norm {norm:.6}, not 1 within {QUATERNION_NORM_TOLERANCE}")]
    NotUnit {
        /// Which part.
        what: &'static str,
        /// Its norm.
        norm: f64,
    },
}

/// A rigid transform: a rotation followed by a translation.
///
/// As the transform *from* frame `source` *to* frame `target` (tf2's words; a
/// `TransformStamped` with `header.frame_id` = target and `child_frame_id` = source), it maps the
/// coordinates of a point in `source` to its coordinates in `target`:
/// `p_target = rotation * p_source + translation`. So `translation` is the source origin in
/// target coordinates (m), and `rotation` turns the target axes onto the source axes; together
/// they are the pose of the source frame in the target frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// The source origin in target coordinates (m).
    pub translation: Vector3<f64>,
    /// The source axes in target coordinates.
    pub rotation: UnitQuaternion<f64>,
}

impl Default for Transform {
    fn default() -> Self {
        Transform::identity()
    }
}

impl std::ops::Mul for Transform {
    type Output = Transform;

    /// `a * b` applies `b`, then `a`: with `a` from B to A and `b` from C to B, the transform
    /// from C to A.
    fn mul(self, b: Transform) -> Transform {
        Transform {
            translation: self.rotation * b.translation + self.translation,
            rotation: self.rotation * b.rotation,
        }
    }
}

impl Transform {
    /// The transform that changes nothing.
    pub fn identity() -> Self {
        Transform {
            translation: Vector3::zeros(),
            rotation: UnitQuaternion::identity(),
        }
    }

    /// A transform from its parts: the source origin in target coordinates (m) and the rotation.
    pub fn new(translation: Vector3<f64>, rotation: UnitQuaternion<f64>) -> Self {
        Transform {
            translation,
            rotation,
        }
    }

    /// The transform of a `geometry_msgs/Transform`, refusing non-finite numbers and a quaternion
    /// whose norm is off 1 by more than [`QUATERNION_NORM_TOLERANCE`] (the one tolerance of every
    /// orientation the node reads); an accepted quaternion is normalised.
    pub fn from_msg(t: &msg::Transform) -> Result<Self, NotRigid> {
        Ok(Transform {
            translation: finite_vector(t.translation.x, t.translation.y, t.translation.z).ok_or(
                NotRigid::NotFinite {
                    what: "Translation",
                },
            )?,
            rotation: unit_rotation(&t.rotation, "Rotation")?,
        })
    }

    /// The pose of a `geometry_msgs/Pose` as the transform from the posed frame to the pose's
    /// frame (a detection given in a sensor frame: compose it after the sensor's transform), with
    /// the checks of [`Self::from_msg`]; z counts here, unlike in `convert::pose2_of`.
    pub fn from_pose(p: &msg::Pose) -> Result<Self, NotRigid> {
        Ok(Transform {
            translation: finite_vector(p.position.x, p.position.y, p.position.z)
                .ok_or(NotRigid::NotFinite { what: "Position" })?,
            rotation: unit_rotation(&p.orientation, "Orientation")?,
        })
    }

    /// The `geometry_msgs/Transform` of this transform.
    pub fn to_msg(&self) -> msg::Transform {
        let t = &self.translation;
        let q = self.rotation.quaternion();
        msg::Transform {
            translation: msg::Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            rotation: msg::Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    }

    /// The transform the other way: from target to source.
    pub fn inverse(&self) -> Self {
        let rotation = self.rotation.inverse();
        Transform {
            translation: -(rotation * self.translation),
            rotation,
        }
    }

    /// The target coordinates (m) of the point at `p` in source coordinates.
    pub fn transform_point(&self, p: Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// Whether every number is finite (a transform built by [`Self::from_msg`] always is).
    pub fn is_finite(&self) -> bool {
        self.translation.iter().all(|x| x.is_finite())
            && self.rotation.coords.iter().all(|x| x.is_finite())
    }

    /// The transform a fraction `s` in [0, 1] of the way from `self` to `b`: the translation
    /// linearly, the rotation by slerp along the shorter arc (q and -q are one rotation), as tf2
    /// interpolates between two samples.
    pub fn interpolate(&self, b: &Transform, s: f64) -> Transform {
        Transform {
            translation: self.translation.lerp(&b.translation, s),
            // `try_slerp` refuses only two quaternions whose half-angle has a sine below the
            // epsilon: the same rotation to f64 precision, where `self`'s is the answer.
            rotation: self
                .rotation
                .try_slerp(&b.rotation, s, 1e-12)
                .unwrap_or(self.rotation),
        }
    }

    /// The yaw (rad, in (-pi, pi]) of the rotation: the heading, in the target's xy plane, of
    /// the source x axis. Roll and pitch do not change it; it is undefined (0) when that axis
    /// points straight along the target z.
    pub fn yaw(&self) -> f64 {
        let x_axis = self.rotation * Vector3::x();
        x_axis.y.atan2(x_axis.x)
    }

    /// The projection onto the target's xy plane, the map plane of the estimator: x and y of the
    /// translation (z dropped) and the [yaw](Self::yaw), wrapped into [0, 2*pi) as
    /// `convert::pose2_of` wraps it.
    ///
    /// A detection seen by a tilted sensor (a camera pitched down at the floor) is handled by
    /// composing first and projecting last: `(map_from_camera * Transform::from_pose(detection))
    /// .to_pose2()`. Its position is carried through the full 3-D rotation, so a point 5 m along
    /// the optical axis lands where the axis meets it, not 5 m ahead on the floor plane; its yaw
    /// is the yaw of the composed rotation, the map heading of the detection's own x axis.
    pub fn to_pose2(&self) -> Pose2 {
        Pose2::new(
            self.translation.x,
            self.translation.y,
            wrap_angle(self.yaw()),
        )
    }
}

fn finite_vector(x: f64, y: f64, z: f64) -> Option<Vector3<f64>> {
    (x.is_finite() && y.is_finite() && z.is_finite()).then(|| Vector3::new(x, y, z))
}

/// The unit quaternion of `q`, normalised, or why it is none.
fn unit_rotation(q: &msg::Quaternion, what: &'static str) -> Result<UnitQuaternion<f64>, NotRigid> {
    if !(q.x.is_finite() && q.y.is_finite() && q.z.is_finite() && q.w.is_finite()) {
        return Err(NotRigid::NotFinite { what });
    }
    let q = NaQuaternion::new(q.w, q.x, q.y, q.z);
    let norm = q.norm();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(NotRigid::NotUnit { what, norm });
    }
    Ok(UnitQuaternion::new_normalize(q))
}

#[cfg(test)]
mod tests {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    use super::*;

    const EPS: f64 = 1e-12;

    fn yaw_transform(x: f64, y: f64, z: f64, yaw: f64) -> Transform {
        Transform::new(
            Vector3::new(x, y, z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    }

    fn assert_vec(got: Vector3<f64>, want: [f64; 3]) {
        for i in 0..3 {
            assert!((got[i] - want[i]).abs() < EPS, "{got:?} != {want:?}");
        }
    }

    /// The midpoint of a 90-degree turn about z is a 45-degree turn, and a quarter of the way
    /// 22.5 degrees; the translation goes linearly.
    #[test]
    fn slerp_at_the_midpoint_of_a_quarter_turn_is_45_degrees() {
        let a = yaw_transform(0.0, 0.0, 0.0, 0.0);
        let b = yaw_transform(2.0, -4.0, 1.0, FRAC_PI_2);
        let mid = a.interpolate(&b, 0.5);
        assert!((mid.rotation.angle() - FRAC_PI_4).abs() < EPS);
        assert!((mid.yaw() - FRAC_PI_4).abs() < EPS);
        assert_vec(mid.translation, [1.0, -2.0, 0.5]);
        assert!((a.interpolate(&b, 0.25).yaw() - PI / 8.0).abs() < EPS);
    }

    /// From yaw 170 degrees to -170 degrees the shorter arc passes through 180, whichever sign
    /// the second quaternion carries.
    #[test]
    fn slerp_takes_the_shorter_arc_through_pi() {
        let a = yaw_transform(0.0, 0.0, 0.0, PI - 0.1);
        let b = yaw_transform(0.0, 0.0, 0.0, -PI + 0.1);
        let negated = Transform::new(
            b.translation,
            UnitQuaternion::new_unchecked(-b.rotation.into_inner()),
        );
        for b in [b, negated] {
            let yaw = a.interpolate(&b, 0.5).yaw();
            assert!((yaw.abs() - PI).abs() < 1e-9, "yaw {yaw}");
        }
    }

    /// A point 1 m ahead of a frame at (1, 2, 0) turned 90 degrees is at (1, 3, 0); the inverse
    /// brings it back, and composing with the inverse is the identity.
    #[test]
    fn composition_and_inverse_by_hand() {
        let t = yaw_transform(1.0, 2.0, 0.0, FRAC_PI_2);
        assert_vec(t.transform_point(Vector3::x()), [1.0, 3.0, 0.0]);
        assert_vec(
            t.inverse().transform_point(Vector3::new(1.0, 3.0, 0.0)),
            [1.0, 0.0, 0.0],
        );
        let id = t * t.inverse();
        assert_vec(id.translation, [0.0, 0.0, 0.0]);
        assert!(id.rotation.angle() < EPS);
        // (a * b) applies b first: b moves 1 along x, then a turns and shifts.
        let b = yaw_transform(1.0, 0.0, 0.0, 0.0);
        assert_vec((t * b).translation, [1.0, 3.0, 0.0]);
    }

    /// A camera 0.5 m up, pitched 90 degrees down (its x axis along the base's -z): a point 2 m
    /// along its x axis is on the floor under it; the projection keeps the base's x, y.
    #[test]
    fn tilted_frame_transforms_in_3d_then_projects() {
        let pitch_down = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2);
        let camera = Transform::new(Vector3::new(0.3, 0.0, 0.5), pitch_down);
        assert_vec(
            camera.transform_point(Vector3::new(0.5, 0.0, 0.0)),
            [0.3, 0.0, 0.0],
        );
        // Pitched 45 degrees down, a detection 1 m along x with a 90-degree yaw of its own:
        // position (0.3 + cos 45, 0, 0.5 - sin 45), yaw 90 degrees (its x axis is the camera's
        // y, which the pitch leaves level).
        let camera = Transform::new(
            Vector3::new(0.3, 0.0, 0.5),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_4),
        );
        let detection = yaw_transform(1.0, 0.0, 0.0, FRAC_PI_2);
        let p = (camera * detection).to_pose2();
        let h = FRAC_PI_4.cos();
        assert!((p.x - (0.3 + h)).abs() < EPS && p.y.abs() < EPS, "{p:?}");
        assert!((p.yaw - FRAC_PI_2).abs() < EPS, "{p:?}");
    }

    #[test]
    fn to_pose2_wraps_yaw_into_0_2pi() {
        let p = yaw_transform(1.0, -2.0, 7.0, -FRAC_PI_2).to_pose2();
        assert_eq!((p.x, p.y), (1.0, -2.0));
        assert!((p.yaw - 1.5 * PI).abs() < EPS);
    }

    #[test]
    fn message_round_trip_and_refusals() {
        let m = msg::Transform {
            translation: msg::Vector3 {
                x: 1.0,
                y: -2.0,
                z: 0.5,
            },
            rotation: msg::Quaternion::from_yaw(0.3),
        };
        let t = Transform::from_msg(&m).unwrap();
        let back = t.to_msg();
        assert_eq!(back.translation, m.translation);
        assert!((back.rotation.yaw() - 0.3).abs() < EPS);

        let zero = msg::Transform {
            rotation: msg::Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 0.0,
            },
            ..m
        };
        assert_eq!(
            Transform::from_msg(&zero),
            Err(NotRigid::NotUnit {
                what: "Rotation",
                norm: 0.0
            })
        );
        let nan = msg::Transform {
            translation: msg::Vector3 {
                z: f64::NAN,
                ..m.translation
            },
            ..m
        };
        assert_eq!(
            Transform::from_msg(&nan).unwrap_err().to_string(),
            "Translation is not finite"
        );
        let pose = msg::Pose {
            orientation: msg::Quaternion {
                w: 2.0,
                ..msg::Quaternion::IDENTITY
            },
            ..Default::default()
        };
        assert_eq!(
            Transform::from_pose(&pose).unwrap_err().to_string(),
            "Orientation quaternion has norm 2.000000, not 1 within 0.01"
        );
    }
}
