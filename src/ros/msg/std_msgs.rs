//! std_msgs: header, colour and multi-array layout.
//!
//! `Float32MultiArray`'s `Serialize` lives in `blocks.rs` with the other block writer.

use ros2_client::Message;
use serde::{Deserialize, Serialize};

use super::{RosMessage, Time};

/// Stamp and coordinate frame of stamped data.
///
/// [std_msgs/msg/Header](https://github.com/ros2/common_interfaces/blob/kilted/std_msgs/msg/Header.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// When the data was acquired (or computed, for outputs).
    pub stamp: Time,
    /// The frame the data is expressed in, e.g. `map`.
    pub frame_id: String,
}

ros_message!(
    Header,
    "std_msgs",
    "Header",
    "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01"
);

/// A colour with opacity, each channel in `[0, 1]`.
///
/// [std_msgs/msg/ColorRGBA](https://github.com/ros2/common_interfaces/blob/kilted/std_msgs/msg/ColorRGBA.msg)
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRGBA {
    /// Red.
    pub r: f32,
    /// Green.
    pub g: f32,
    /// Blue.
    pub b: f32,
    /// Opacity (alpha): 0 is invisible in RViz.
    pub a: f32,
}

ros_message!(
    ColorRGBA,
    "std_msgs",
    "ColorRGBA",
    "RIHS01_77a7a5b9ae477306097665106e0413ba74440245b1f3d0c6d6405fe5c7813fe8"
);

/// One dimension of a multi-array layout.
///
/// [std_msgs/msg/MultiArrayDimension](https://github.com/ros2/common_interfaces/blob/kilted/std_msgs/msg/MultiArrayDimension.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    /// Name of the dimension, e.g. `row`.
    pub label: String,
    /// Number of entries along this dimension.
    pub size: u32,
    /// Number of data entries spanned by one step of this dimension and all inner ones.
    pub stride: u32,
}

ros_message!(
    MultiArrayDimension,
    "std_msgs",
    "MultiArrayDimension",
    "RIHS01_5e773a60a4c7fc8a54985f307c7837aa2994252a126c301957a24e31282c9cbe"
);

/// The layout of a multi-array: dimensions outermost first.
///
/// [std_msgs/msg/MultiArrayLayout](https://github.com/ros2/common_interfaces/blob/kilted/std_msgs/msg/MultiArrayLayout.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    /// The dimensions, outermost first.
    pub dim: Vec<MultiArrayDimension>,
    /// Number of unused entries at the front of `data`.
    pub data_offset: u32,
}

ros_message!(
    MultiArrayLayout,
    "std_msgs",
    "MultiArrayLayout",
    "RIHS01_4c66e6f78e740ac103a94cf63259f968e48c617e7699e829b63c21a5cb50dac6"
);

/// A multi-dimensional array of `f32`, flattened as its layout says.
///
/// Its `Serialize` writes `data` in blocks (see `Float32Sequence`); it is only ever a whole
/// message (no ROS message embeds it), which that relies on.
///
/// [std_msgs/msg/Float32MultiArray](https://github.com/ros2/common_interfaces/blob/kilted/std_msgs/msg/Float32MultiArray.msg)
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct Float32MultiArray {
    /// How `data` is laid out.
    pub layout: MultiArrayLayout,
    /// The entries, flattened.
    pub data: Vec<f32>,
}

ros_message!(
    Float32MultiArray,
    "std_msgs",
    "Float32MultiArray",
    "RIHS01_0599f6f85b4bfca379873a0b4375a0aca022156bd2d7021275d116ed1fa8bfe0"
);
