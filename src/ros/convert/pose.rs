//! Input poses: a `geometry_msgs/Pose` becomes a planar [`Pose2`] (x, y, yaw; z, roll and
//! pitch are ignored) after its numbers are checked.

use thiserror::Error;

use crate::grid::{wrap_angle, Grid, Pose2};
use crate::ros::msg::{Pose, Quaternion};
use crate::sensor::Detection;

/// How far the norm of an orientation quaternion may be from 1 and still be used (after
/// normalising it). Hand-written or float32-rounded unit quaternions are within 1e-6 of norm 1;
/// 1e-2 also accepts a few digits typed by hand (`z: 0.707, w: 0.707`). Anything further off
/// (or zero, or not finite) is not a rotation the sender meant, and is refused.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-2;

/// Why an input pose or detection was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum InputError {
    /// A number we use is NaN or infinite.
    #[error("{what} is not finite")]
    NotFinite {
        /// Which number.
        what: &'static str,
    },
    /// The orientation is not a unit quaternion within [`QUATERNION_NORM_TOLERANCE`].
    #[error("Orientation quaternion has norm {norm:.6}, not 1 within {QUATERNION_NORM_TOLERANCE}")]
    BadQuaternion {
        /// Its norm.
        norm: f64,
    },
    /// A detection outside the field R: no obstacle can be there.
    #[error("Detection at ({x:.3}, {y:.3}) lies outside the field")]
    OutsideField {
        /// x in the map frame (m).
        x: f64,
        /// y in the map frame (m).
        y: f64,
    },
}

/// The yaw (rad, in [0, 2*pi)) of an orientation, refusing non-rotations.
///
/// A finite quaternion whose norm is within [`QUATERNION_NORM_TOLERANCE`] of 1 is normalised
/// (its yaw does not depend on the norm anyway); roll and pitch are ignored: the estimator is
/// planar.
pub fn yaw_of(q: &Quaternion) -> Result<f64, InputError> {
    if !(q.x.is_finite() && q.y.is_finite() && q.z.is_finite() && q.w.is_finite()) {
        return Err(InputError::NotFinite {
            what: "Orientation",
        });
    }
    let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(InputError::BadQuaternion { norm });
    }
    let unit = Quaternion {
        x: q.x / norm,
        y: q.y / norm,
        z: q.z / norm,
        w: q.w / norm,
    };
    Ok(wrap_angle(unit.yaw()))
}

/// The planar pose (x, y, yaw) of a `geometry_msgs/Pose`; z is ignored.
pub fn pose2_of(p: &Pose) -> Result<Pose2, InputError> {
    if !(p.position.x.is_finite() && p.position.y.is_finite()) {
        return Err(InputError::NotFinite { what: "Position" });
    }
    Ok(Pose2::new(
        p.position.x,
        p.position.y,
        yaw_of(&p.orientation)?,
    ))
}

/// A detection in the map frame, refused outside the closed field rectangle.
pub fn detection_in_field(grid: &Grid, p: Pose2) -> Result<Detection, InputError> {
    if !grid.contains(p.x, p.y) {
        return Err(InputError::OutsideField { x: p.x, y: p.y });
    }
    Ok(Detection {
        x: p.x,
        y: p.y,
        yaw: p.yaw,
    })
}

/// A detection exactly as a message gives it (its own frame, NaN where unreadable), for the
/// association status of a detection rejected before it could be used.
pub fn detection_as_received(p: &Pose) -> Detection {
    Detection {
        x: p.position.x,
        y: p.position.y,
        yaw: p.orientation.yaw(),
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::{FRAC_PI_2, PI};

    use super::*;

    fn quaternion(x: f64, y: f64, z: f64, w: f64) -> Quaternion {
        Quaternion { x, y, z, w }
    }

    #[test]
    fn yaw_is_read_from_unit_and_nearly_unit_quaternions() {
        let q = Quaternion::from_yaw(FRAC_PI_2);
        assert!((yaw_of(&q).unwrap() - FRAC_PI_2).abs() < 1e-12);
        // Three digits typed by hand: norm 0.99985, accepted and normalised.
        let hand = quaternion(0.0, 0.0, 0.707, 0.707);
        assert!((yaw_of(&hand).unwrap() - FRAC_PI_2).abs() < 1e-12);
        // -pi/2 comes back in [0, 2*pi).
        let q = Quaternion::from_yaw(-FRAC_PI_2);
        assert!((yaw_of(&q).unwrap() - 1.5 * PI).abs() < 1e-12);
    }

    #[test]
    fn zero_scaled_and_non_finite_quaternions_are_refused() {
        assert_eq!(
            yaw_of(&quaternion(0.0, 0.0, 0.0, 0.0)),
            Err(InputError::BadQuaternion { norm: 0.0 })
        );
        assert!(matches!(
            yaw_of(&quaternion(0.0, 0.0, 0.0, 2.0)),
            Err(InputError::BadQuaternion { .. })
        ));
        assert!(matches!(
            yaw_of(&quaternion(
                0.0,
                0.0,
                0.0,
                1.0 + 1.5 * QUATERNION_NORM_TOLERANCE
            )),
            Err(InputError::BadQuaternion { .. })
        ));
        assert!(yaw_of(&quaternion(
            0.0,
            0.0,
            0.0,
            1.0 + 0.5 * QUATERNION_NORM_TOLERANCE
        ))
        .is_ok());
        assert!(matches!(
            yaw_of(&quaternion(f64::NAN, 0.0, 0.0, 1.0)),
            Err(InputError::NotFinite { .. })
        ));
    }

    #[test]
    fn poses_with_non_finite_positions_are_refused_z_is_ignored() {
        let mut p = Pose::default();
        p.position.z = f64::NAN;
        assert_eq!(pose2_of(&p).unwrap(), Pose2::new(0.0, 0.0, 0.0));
        p.position.x = f64::INFINITY;
        assert_eq!(
            pose2_of(&p),
            Err(InputError::NotFinite { what: "Position" })
        );
    }

    #[test]
    fn detections_outside_the_closed_field_are_refused() {
        let g = Grid::paper();
        assert!(detection_in_field(&g, Pose2::new(30.0, 20.0, 0.0)).is_ok());
        assert_eq!(
            detection_in_field(&g, Pose2::new(30.5, 0.0, 0.0)),
            Err(InputError::OutsideField { x: 30.5, y: 0.0 })
        );
    }
}
