//! Wire structs of the standard ROS 2 messages the node speaks, as plain serde structs.
//!
//! Each struct has the fields of its ROS 2 Kilted `.msg` definition in `.msg` order, with the
//! `.msg` scalar types mapped to their CDR equivalents (`float64` = `f64`, `byte` = `u8`,
//! `int8[]` = `Vec<i8>`, `string` = `String`, `T[]` = `Vec<T>`): CDR is not self-describing, so
//! the field order and types *are* the wire format. Nothing here computes: conversions from and to
//! the estimator's types live in `convert.rs`. Only the two big sequences, `OccupancyGrid.data`
//! and `Float32MultiArray.data`, have their own `Serialize`, which writes the same bytes in
//! blocks (`blocks.rs`).
//!
//! One file per ROS package (`geometry_msgs.rs`, `nav_msgs.rs`, ...); every struct is re-exported
//! here, so its path is `probmap::ros::msg::<Type>` whatever file holds it.
//!
//! Every struct implements [`RosMessage`], which carries the ROS type name (for
//! [`MessageTypeName`]) and its REP-2016 type hash (`RIHS01_...`), copied from the `type_hashes`
//! of the installed Kilted `share/<package>/msg/<Type>.json`. The DDS backend of ros2-client does
//! not advertise type hashes (rmw_fastrtps matches topics by DDS type name alone, and an absent
//! `typehash=` in USER_DATA reads as "unknown" on the rclpy side), so the hashes are informative:
//! `tests/test_cdr_rosbags.py` checks them against the installed definitions, which also catches
//! a changed `.msg` in a future distribution.
//!
//! [`to_cdr`] and [`from_cdr`] are the byte-level encoding DDS uses for these messages: the
//! 4-byte encapsulation header followed by plain CDR.

use ros2_client::{Message, MessageTypeName};

/// A ROS 2 message type: its package, name and REP-2016 type hash.
pub trait RosMessage: Message {
    /// The ROS package, e.g. `geometry_msgs`.
    const PACKAGE: &'static str;
    /// The type name within the package's `msg` namespace, e.g. `PoseStamped`.
    const NAME: &'static str;
    /// The REP-2016 type hash `RIHS01_<64 hex digits>` of the Kilted definition.
    const TYPE_HASH: &'static str;

    /// The type name ros2-client needs to create a topic of this type.
    fn type_name() -> MessageTypeName {
        MessageTypeName::new(Self::PACKAGE, Self::NAME)
    }

    /// The full ROS name, e.g. `geometry_msgs/msg/PoseStamped`.
    fn full_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }
}

/// Implements [`Message`] and [`RosMessage`] for a wire struct.
macro_rules! ros_message {
    ($ty:ty, $package:literal, $name:literal, $hash:literal) => {
        impl Message for $ty {}
        impl RosMessage for $ty {
            const PACKAGE: &'static str = $package;
            const NAME: &'static str = $name;
            const TYPE_HASH: &'static str = $hash;
        }
    };
}

mod blocks;
mod builtin_interfaces;
mod cdr;
mod diagnostic_msgs;
mod geometry_msgs;
mod nav_msgs;
mod rosgraph_msgs;
mod sensor_msgs;
mod std_msgs;
mod tf2_msgs;
mod visualization_msgs;

pub use builtin_interfaces::*;
pub use cdr::*;
pub use diagnostic_msgs::*;
pub use geometry_msgs::*;
pub use nav_msgs::*;
pub use rosgraph_msgs::*;
pub use sensor_msgs::*;
pub use std_msgs::*;
pub use tf2_msgs::*;
pub use visualization_msgs::*;
