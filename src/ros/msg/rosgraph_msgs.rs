//! rosgraph_msgs: the simulation clock.

use ros2_client::Message;
use serde::{Deserialize, Serialize};

use super::{RosMessage, Time};

/// The simulation time, published on `/clock` when `use_sim_time` is true.
///
/// [rosgraph_msgs/msg/Clock](https://github.com/ros2/rcl_interfaces/blob/kilted/rosgraph_msgs/msg/Clock.msg)
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Clock {
    /// The current simulation time.
    pub clock: Time,
}

ros_message!(
    Clock,
    "rosgraph_msgs",
    "Clock",
    "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564"
);
