//! Why a transform was not taken into the buffer, and why a lookup found none.
//!
//! The texts name the frames and the times (ROS time as exact decimal seconds), so that a status
//! can carry them as they are: "transform from `child` to `parent`" in tf2's words, the `child`
//! being the `child_frame_id` and the `parent` the `header.frame_id` of the `TransformStamped`.

use std::fmt;

use thiserror::Error;

use super::transform::NotRigid;
use super::Kind;
use crate::ros::clock::{secs_from_nanos, Nanos};

/// A ROS time as `sec.nanosec s`, exact to the nanosecond.
struct Stamp(Nanos);

impl fmt::Display for Stamp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sign = if self.0 < 0 { "-" } else { "" };
        let abs = self.0.unsigned_abs();
        write!(
            f,
            "{sign}{}.{:09} s",
            abs / 1_000_000_000,
            abs % 1_000_000_000
        )
    }
}

/// Why a transform was refused. A refused transform changes nothing in the buffer.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum InsertError {
    /// `header.frame_id` or `child_frame_id` is empty.
    #[error("Transform from {child:?} to {parent:?} has an empty frame id")]
    EmptyFrameId {
        /// `header.frame_id`.
        parent: String,
        /// `child_frame_id`.
        child: String,
    },
    /// `header.frame_id` and `child_frame_id` are the same frame.
    #[error("Transform from {frame:?} to itself")]
    SelfTransform {
        /// The frame.
        frame: String,
    },
    /// The numbers are not a rigid transform (non-finite, a zero or non-unit quaternion).
    #[error("Transform from {child:?} to {parent:?} at {} is not rigid: {problem}", Stamp(*.stamp))]
    NotRigid {
        /// `header.frame_id`.
        parent: String,
        /// `child_frame_id`.
        child: String,
        /// `header.stamp` (ns).
        stamp: Nanos,
        /// What is wrong.
        problem: NotRigid,
    },
    /// The child already has another parent: each frame has one parent in the TF tree.
    #[error(
        "Frame {child:?} already has the parent {parent:?}; a transform to {second:?} would give it a second"
    )]
    SecondParent {
        /// The frame.
        child: String,
        /// Its parent.
        parent: String,
        /// The parent the refused transform names.
        second: String,
    },
    /// The parent descends from the child already: the edge would close a loop.
    #[error(
        "Transform from {child:?} to {parent:?} would close a loop in the TF tree: {parent:?} already descends from {child:?}"
    )]
    Loop {
        /// `header.frame_id`.
        parent: String,
        /// `child_frame_id`.
        child: String,
    },
    /// The edge came from the other topic before: an edge is static or dynamic for good.
    #[error(
        "Transform from {child:?} to {parent:?} came on {}, but that edge comes on {}",
        .came.topic(), .edge.topic()
    )]
    KindChanged {
        /// `header.frame_id`.
        parent: String,
        /// `child_frame_id`.
        child: String,
        /// What the edge is.
        edge: Kind,
        /// What the refused transform was.
        came: Kind,
    },
    /// A dynamic transform older than the edge's newest sample by more than the buffer duration.
    #[error(
        "Transform from {child:?} to {parent:?} at {} is {:.3} s older than the newest ({}), beyond the {:.3} s buffer",
        Stamp(*.stamp), secs_from_nanos(.newest - .stamp), Stamp(*.newest), secs_from_nanos(*.duration)
    )]
    OlderThanBuffer {
        /// `header.frame_id`.
        parent: String,
        /// `child_frame_id`.
        child: String,
        /// `header.stamp` (ns).
        stamp: Nanos,
        /// The edge's newest stamp (ns).
        newest: Nanos,
        /// The buffer duration (ns).
        duration: Nanos,
    },
}

/// Why there is no transform between two frames at a stamp.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LookupError {
    /// No transform names the frame (as parent or child).
    #[error("Frame {frame:?} is unknown to TF: no transform names it")]
    UnknownFrame {
        /// The frame.
        frame: String,
    },
    /// The two frames are in different trees.
    #[error(
        "Frames {target_frame:?} and {source_frame:?} are not connected in the TF tree ({target_frame:?} is under {target_root:?}, {source_frame:?} under {source_root:?})"
    )]
    NotConnected {
        /// The frame looked up into (tf2's `target_frame`).
        target_frame: String,
        /// The frame looked up from (tf2's `source_frame`; a field named `source` would be
        /// taken for the error's cause).
        source_frame: String,
        /// The root of the target's tree (itself if it has no parent).
        target_root: String,
        /// The root of the source's tree.
        source_root: String,
    },
    /// The stamp is before the oldest sample of an edge on the path.
    #[error(
        "Stamp {} is {:.3} s older than the oldest transform from {child:?} to {parent:?} kept ({})",
        Stamp(*.stamp), secs_from_nanos(.oldest - .stamp), Stamp(*.oldest)
    )]
    OlderThanBuffer {
        /// The edge's parent frame.
        parent: String,
        /// The edge's child frame.
        child: String,
        /// The stamp looked up (ns).
        stamp: Nanos,
        /// The edge's oldest sample (ns).
        oldest: Nanos,
    },
    /// The stamp is after the newest sample of an edge on the path by more than the tolerance:
    /// the transform would have to be extrapolated, which tf2 refuses and so do we.
    #[error(
        "Stamp {} is {:.3} s newer than the newest transform from {child:?} to {parent:?} ({}), beyond the {:.3} s tolerance",
        Stamp(*.stamp), secs_from_nanos(.stamp - .newest), Stamp(*.newest), secs_from_nanos(*.tolerance)
    )]
    Extrapolation {
        /// The edge's parent frame.
        parent: String,
        /// The edge's child frame.
        child: String,
        /// The stamp looked up (ns).
        stamp: Nanos,
        /// The edge's newest sample (ns).
        newest: Nanos,
        /// The buffer's tolerance (ns).
        tolerance: Nanos,
    },
}

impl LookupError {
    /// For [`LookupError::Extrapolation`], how far the stamp is past the edge's newest sample
    /// (ns): what the caller compares with its `pose_timeout`.
    pub fn ahead(&self) -> Option<Nanos> {
        match self {
            LookupError::Extrapolation { stamp, newest, .. } => Some(stamp - newest),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_print_as_exact_decimal_seconds() {
        assert_eq!(Stamp(12_345_678_901).to_string(), "12.345678901 s");
        assert_eq!(Stamp(-1).to_string(), "-0.000000001 s");
        assert_eq!(Stamp(0).to_string(), "0.000000000 s");
    }

    #[test]
    fn texts_name_frames_and_times() {
        let e = LookupError::Extrapolation {
            parent: "odom".into(),
            child: "base_link".into(),
            stamp: 10_500_000_000,
            newest: 10_200_000_000,
            tolerance: 100_000_000,
        };
        assert_eq!(
            e.to_string(),
            "Stamp 10.500000000 s is 0.300 s newer than the newest transform from \"base_link\" \
             to \"odom\" (10.200000000 s), beyond the 0.100 s tolerance"
        );
        assert_eq!(e.ahead(), Some(300_000_000));
        let e = InsertError::KindChanged {
            parent: "base_link".into(),
            child: "camera".into(),
            edge: Kind::Static,
            came: Kind::Dynamic,
        };
        assert_eq!(
            e.to_string(),
            "Transform from \"camera\" to \"base_link\" came on /tf, but that edge comes on /tf_static"
        );
    }
}
