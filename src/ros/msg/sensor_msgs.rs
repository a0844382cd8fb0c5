//! sensor_msgs: only what Marker embeds.

use ros2_client::Message;
use serde::{Deserialize, Serialize};

use super::{Header, RosMessage};

/// A compressed image; embedded in [`Marker`] as its texture (empty when unused).
///
/// [sensor_msgs/msg/CompressedImage](https://github.com/ros2/common_interfaces/blob/kilted/sensor_msgs/msg/CompressedImage.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Stamp and frame of the image.
    pub header: Header,
    /// Encoding, e.g. `png`.
    pub format: String,
    /// The compressed bytes.
    pub data: Vec<u8>,
}

ros_message!(
    CompressedImage,
    "sensor_msgs",
    "CompressedImage",
    "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a"
);
