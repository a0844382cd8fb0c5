//! nav_msgs: the occupancy grid and its geometry, odometry, paths.

use ros2_client::Message;
use serde::{Deserialize, Serialize};

use super::{Header, Pose, PoseStamped, PoseWithCovariance, RosMessage, Time, TwistWithCovariance};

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

/// An estimate of a vehicle's pose and velocity: the pose of `child_frame_id` in
/// `header.frame_id`, the velocity in `child_frame_id`.
///
/// [nav_msgs/msg/Odometry](https://github.com/ros2/common_interfaces/blob/kilted/nav_msgs/msg/Odometry.msg)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// When the estimate holds, and the frame of the pose (`odom`, `map`).
    pub header: Header,
    /// The frame whose pose this is (`base_link`); the twist is given in it.
    pub child_frame_id: String,
    /// The pose of `child_frame_id` in `header.frame_id`.
    pub pose: PoseWithCovariance,
    /// The velocity, in `child_frame_id`.
    pub twist: TwistWithCovariance,
}

ros_message!(
    Odometry,
    "nav_msgs",
    "Odometry",
    "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
);

/// Poses for a vehicle to follow, in order.
///
/// [nav_msgs/msg/Path](https://github.com/ros2/common_interfaces/blob/kilted/nav_msgs/msg/Path.msg)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Path {
    /// Stamp and frame of the path.
    pub header: Header,
    /// The poses, first to follow first.
    pub poses: Vec<PoseStamped>,
}

ros_message!(
    Path,
    "nav_msgs",
    "Path",
    "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b"
);
