//! The `--help` text, rendered from the declaration table.

use super::declare::{Declaration, PARAMETERS};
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
        s.push_str(&help_entry(d, width));
    }
    s
}

/// Two lines of `--help` for one parameter, its name padded to `width`:
/// `  dt  double = 0.5 s; allowed: (0.0, inf)`, then its description.
fn help_entry(d: &Declaration, width: usize) -> String {
    let unit = if d.unit.is_empty() {
        String::new()
    } else {
        format!(" {}", d.unit)
    };
    format!(
        "  {:width$}  {} = {}{unit}; allowed: {}\n  {:width$}  {}\n",
        d.name,
        d.spec.type_name(),
        d.spec.default_text(),
        d.spec.allowed(),
        "",
        d.description,
    )
}

#[cfg(test)]
mod tests {
    use super::super::testing::{HORIZONS, NAMES};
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

    #[test]
    fn a_list_parameter_shows_its_default_and_element_rule() {
        // The description goes under the type, past the name's column.
        let under = |width: usize| " ".repeat(2 + width + 2);
        assert_eq!(
            help_entry(&HORIZONS, 13),
            format!(
                "  test.horizons  double array = [] s; allowed: at most 3, each in (0.0, 30.0]\n\
                 {}Seconds ahead\n",
                under(13)
            )
        );
        assert_eq!(
            help_entry(&NAMES, 12),
            format!(
                "  test.names    string array = [a, b]; allowed: any number, each non-empty\n\
                 {}Names\n",
                under(12)
            )
        );
    }
}
