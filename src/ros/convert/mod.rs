//! Every conversion between the estimator's types and the ROS messages, in both directions, with
//! the conventions stated where they are applied.
//!
//! Inputs: a `geometry_msgs/Pose` becomes a planar [`Pose2`] (x, y, yaw; z, roll and pitch are
//! ignored) after its numbers are checked. Outputs: Map_T and P_i(c) become `OccupancyGrid`s and
//! `Float32MultiArray`s, decisions become association `DiagnosticStatus`es, tracks become RViz
//! markers, and the node's refusals ([`ScanRefusal`], [`Rejection`]) become the same statuses
//! through the same key writer. The `fill_*` functions write into a message kept by the caller,
//! so that publishing every tick reuses its buffers instead of allocating new ones.

mod association;
mod diagnostics;
mod grid;
mod markers;
mod outcome;
mod pose;

pub use self::association::{
    association_status, fmt_e9, rejection_status, write_e9, write_stamp, ASSOCIATION_STATUS_NAME,
};
pub use self::diagnostics::{fill_health_diagnostics, Condition, HealthReport};
pub use self::grid::{
    beliefs_layout_dims, fill_belief_grids, fill_beliefs_raw, fill_map_raw, fill_occupancy_grid,
    map_layout_dims, occupancy_value, restamp_occupancy_grid, set_layout, PARALLEL_FILL_MIN_CELLS,
};
pub use self::markers::{
    fill_obstacle_markers, obstacle_color, two_sigma_ellipse, ObstacleView, MARKER_NAMESPACES,
};
pub use self::outcome::{write_reason, Rejection, ScanRefusal};
pub use self::pose::{
    detection_as_received, detection_in_field, pose2_of, yaw_of, InputError,
    QUATERNION_NORM_TOLERANCE,
};
use crate::ros::msg::{Header, Time};

/// Sets a header's stamp and frame, reusing the frame string's buffer.
pub fn set_header(header: &mut Header, stamp: Time, frame_id: &str) {
    header.stamp = stamp;
    if header.frame_id != frame_id {
        header.frame_id.clear();
        header.frame_id.push_str(frame_id);
    }
}
