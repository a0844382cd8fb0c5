//! The `ros2msg` definitions stored as MCAP schemas, so that a bag we write is self-describing.
//!
//! Each text is a message definition followed by those of the types it uses, separated by lines
//! of 80 `=` and headed `MSG: pkg/Name`: the form rosbag2 and `rosbags` store. The texts are
//! the ones `rosbags` generates from its ROS 2 Kilted typestore (the recorder's bags carry the
//! same), so a reader that checks a definition against its type hash, as `rosbags`' AnyReader
//! does, accepts them; `tests/test_bag_rosbags.py` checks each against `rosbags`.

/// The schema encoding of these texts.
pub const ENCODING: &str = "ros2msg";

/// The definitions by full type name, `pkg/msg/Name`: the types probmap publishes or subscribes.
pub const DEFINITIONS: &[(&str, &str)] = &[
    (
        "diagnostic_msgs/msg/DiagnosticArray",
        include_str!("definitions/diagnostic_msgs/DiagnosticArray.msg"),
    ),
    (
        "geometry_msgs/msg/PoseArray",
        include_str!("definitions/geometry_msgs/PoseArray.msg"),
    ),
    (
        "geometry_msgs/msg/PoseStamped",
        include_str!("definitions/geometry_msgs/PoseStamped.msg"),
    ),
    (
        "nav_msgs/msg/OccupancyGrid",
        include_str!("definitions/nav_msgs/OccupancyGrid.msg"),
    ),
    (
        "rosgraph_msgs/msg/Clock",
        include_str!("definitions/rosgraph_msgs/Clock.msg"),
    ),
    (
        "std_msgs/msg/Float32MultiArray",
        include_str!("definitions/std_msgs/Float32MultiArray.msg"),
    ),
    (
        "visualization_msgs/msg/MarkerArray",
        include_str!("definitions/visualization_msgs/MarkerArray.msg"),
    ),
];

/// The definition of `type_name` (`pkg/msg/Name`), if probmap carries it.
pub fn ros2msg(type_name: &str) -> Option<&'static str> {
    DEFINITIONS
        .iter()
        .find(|(name, _)| *name == type_name)
        .map(|(_, text)| *text)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msg::{
        Clock, DiagnosticArray, Float32MultiArray, MarkerArray, OccupancyGrid, PoseArray,
        PoseStamped, RosMessage,
    };

    #[test]
    fn every_topic_type_has_a_definition_headed_by_its_own_fields() {
        let names = [
            Clock::full_name(),
            DiagnosticArray::full_name(),
            Float32MultiArray::full_name(),
            MarkerArray::full_name(),
            OccupancyGrid::full_name(),
            PoseArray::full_name(),
            PoseStamped::full_name(),
        ];
        for name in names {
            let text = ros2msg(&name).unwrap_or_else(|| panic!("no definition of {name}"));
            assert!(!text.starts_with("MSG:"), "{name}");
            assert!(text.ends_with('\n'), "{name}");
        }
        assert_eq!(ros2msg("std_msgs/msg/String"), None);
        let msg = ros2msg("nav_msgs/msg/OccupancyGrid").unwrap();
        assert!(msg.contains(&format!("{}\nMSG: std_msgs/Header\n", "=".repeat(80))));
    }
}
