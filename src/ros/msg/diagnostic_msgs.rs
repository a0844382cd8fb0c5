//! diagnostic_msgs: component statuses.

use ros2_client::Message;
use serde::{Deserialize, Serialize};

use super::{Header, RosMessage};

/// A key and its value, both text.
///
/// [diagnostic_msgs/msg/KeyValue](https://github.com/ros2/common_interfaces/blob/kilted/diagnostic_msgs/msg/KeyValue.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyValue {
    /// The key.
    pub key: String,
    /// The value, as text.
    pub value: String,
}

ros_message!(
    KeyValue,
    "diagnostic_msgs",
    "KeyValue",
    "RIHS01_d68081eaa540288c5440753baecef0c4e16e81a5f78ad68902ded5100413bb42"
);

/// The state of one component.
///
/// [diagnostic_msgs/msg/DiagnosticStatus](https://github.com/ros2/common_interfaces/blob/kilted/diagnostic_msgs/msg/DiagnosticStatus.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// One of [`Self::OK`], [`Self::WARN`], [`Self::ERROR`], [`Self::STALE`] (a `byte`).
    pub level: u8,
    /// The component's name, e.g. `probmap/association`.
    pub name: String,
    /// A short human-readable description of the state.
    pub message: String,
    /// The hardware the component runs on, if any.
    pub hardware_id: String,
    /// Named values, as text.
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    /// Level: all is well.
    pub const OK: u8 = 0;
    /// Level: something may be wrong.
    pub const WARN: u8 = 1;
    /// Level: something is wrong.
    pub const ERROR: u8 = 2;
    /// Level: no recent data.
    pub const STALE: u8 = 3;
}

ros_message!(
    DiagnosticStatus,
    "diagnostic_msgs",
    "DiagnosticStatus",
    "RIHS01_b0e3e692ea2d54a8af2f4ef1930e81556a2db55216b771f8a7d2724ed47bf0e4"
);

/// Stamped statuses of several components.
///
/// [diagnostic_msgs/msg/DiagnosticArray](https://github.com/ros2/common_interfaces/blob/kilted/diagnostic_msgs/msg/DiagnosticArray.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    /// Stamp of the report.
    pub header: Header,
    /// One status per component.
    pub status: Vec<DiagnosticStatus>,
}

ros_message!(
    DiagnosticArray,
    "diagnostic_msgs",
    "DiagnosticArray",
    "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e"
);
