//! tf2_msgs: the transforms of `/tf` and `/tf_static`.

use ros2_client::Message;
use serde::{Deserialize, Serialize};

use super::{RosMessage, TransformStamped};

/// Transforms between frames, each with its own stamp: what `/tf` and `/tf_static` carry.
///
/// The wheels the tests install do not ship tf2_msgs, so its type hash is checked against
/// rosbags' REP-2016 hash of the Kilted definition instead of an installed `TFMessage.json`.
///
/// [tf2_msgs/msg/TFMessage](https://github.com/ros2/geometry2/blob/kilted/tf2_msgs/msg/TFMessage.msg)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TFMessage {
    /// The transforms, each one edge of the TF tree.
    pub transforms: Vec<TransformStamped>,
}

ros_message!(
    TFMessage,
    "tf2_msgs",
    "TFMessage",
    "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
);
