//! nav_msgs: the occupancy grid and its geometry.

use ros2_client::Message;
use serde::{Deserialize, Serialize};

use super::{Header, Pose, RosMessage, Time};

/// The geometry of an occupancy grid.
///
/// [nav_msgs/msg/MapMetaData](https://github.com/ros2/common_interfaces/blob/kilted/nav_msgs/msg/MapMetaData.msg)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MapMetaData {
    /// When the map was loaded (we put the map's stamp here).
    pub map_load_time: Time,
    /// Cell edge length (m/cell).
    pub resolution: f32,
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
    /// Pose of cell (0, 0)'s outer corner in the header frame (m, rad).
    pub origin: Pose,
}

ros_message!(
    MapMetaData,
    "nav_msgs",
    "MapMetaData",
    "RIHS01_2772d4b2000ef2b35dbaeb80fd3946c1369f817fb4f75677d916d27c17d763c8"
);

/// A 2-D grid of occupancy values: row-major, x fastest, `0..=100` or `-1` for unknown.
///
/// [nav_msgs/msg/OccupancyGrid](https://github.com/ros2/common_interfaces/blob/kilted/nav_msgs/msg/OccupancyGrid.msg)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    /// Stamp and frame of the map.
    pub header: Header,
    /// Geometry of the grid.
    pub info: MapMetaData,
    /// `width * height` cells, row-major starting at `info.origin`.
    #[serde(serialize_with = "super::blocks::serialize_int8_sequence")]
    pub data: Vec<i8>,
}

ros_message!(
    OccupancyGrid,
    "nav_msgs",
    "OccupancyGrid",
    "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7"
);
