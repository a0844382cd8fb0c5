//! The `--help` text, rendered from the declaration table.

use ros2_client::parameters::ParameterValue;

use super::declare::{num, PARAMETERS};

/// The `--help` text: what the node does, how to call it, every parameter with its default.
pub fn help_text() -> String {
    let mut s = String::new();
    s.push_str(
        "probmap_node: a probability map of an environment with moving, indistinguishable\n\
         obstacles (Jun & D'Andrea), as a ROS 2 node.\n\n\
         It subscribes `pose` (geometry_msgs/PoseStamped, the vehicle) and `detections`\n\
         (geometry_msgs/PoseArray, one sensor scan; empty = looked, saw nothing), predicts every\n\
         obstacle's belief every `dt`, applies each scan with data association, and publishes\n\
         `probability_map` (nav_msgs/OccupancyGrid, 100 * Map_T), `probability_map_raw`,\n\
         `beliefs/obstacle_<i>`, `beliefs_raw`, `association` and `/diagnostics`\n\
         (diagnostic_msgs/DiagnosticArray) and `obstacles` (visualization_msgs/MarkerArray).\n\n\
         Usage:\n  probmap_node [--help] [--ros-args [--params-file FILE] [-p NAME:=VALUE]...\n\
         \x20              [-r FROM:=TO]... [-r __node:=NAME] [-r __ns:=/NS] [--log-level LEVEL]]\n\n\
         A params file is ROS 2 parameter YAML (`probmap:` or `/**:`, then `ros__parameters:`;\n\
         nested keys join with dots). Later -p and params files override earlier ones. A double\n\
         parameter also accepts an integer.\n\nParameters:\n",
    );
    let width = PARAMETERS.iter().map(|d| d.name.len()).max().unwrap_or(0);
    for d in PARAMETERS {
        let default = match d.spec.default_value() {
            ParameterValue::Double(v) => num(v),
            ParameterValue::Integer(v) => v.to_string(),
            ParameterValue::Boolean(v) => v.to_string(),
            ParameterValue::String(v) => v,
            other => format!("{other:?}"),
        };
        let unit = if d.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", d.unit)
        };
        s.push_str(&format!(
            "  {:width$}  {} = {default}{unit}; allowed: {}\n  {:width$}  {}\n",
            d.name,
            d.spec.type_name(),
            d.spec.allowed(),
            "",
            d.description,
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn help_lists_every_parameter_with_its_default() {
        let help = help_text();
        for d in PARAMETERS {
            let line = help
                .lines()
                .find(|l| l.trim_start().starts_with(&format!("{} ", d.name)))
                .unwrap_or_else(|| panic!("{} missing from --help", d.name));
            assert!(line.contains(d.spec.type_name()), "{line}");
            assert!(help.contains(d.description));
        }
        assert!(help.contains("dt") && help.contains("double = 0.5 s; allowed: (0.0, inf)"));
        assert!(help.contains("--params-file"));
    }
}
