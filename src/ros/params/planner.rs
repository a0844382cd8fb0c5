//! The example planner's declared parameters and the settings `probmap_planner` runs with.
//!
//! [`PLANNER_PARAMETERS`] is the planner's one declaration table, read by the same parser,
//! checks, `--help` and parameter services as the node's. The planning parameters' defaults are
//! [`PlannerConfig::default`]'s (a test holds them together).

use ros2_client::parameters::{Parameter, ParameterValue};

use super::args::{LogSettings, Remap};
use super::check::ParamError;
use super::declare::{boolean, double, integer, text, Declaration, Executable, Range, Spec};
use super::help::parameters_help;
use super::names::{fully_qualified, resolve_name};
use super::{CommandLine, Invocation, Values};
use crate::error::ConfigError;
use crate::planner::PlannerConfig;

/// The planner's executable: `probmap_planner`, node `probmap_planner`.
pub const PROBMAP_PLANNER: Executable = Executable {
    program: "probmap_planner",
    node_name: "probmap_planner",
    parameters: PLANNER_PARAMETERS,
};

/// Most horizons the planner subscribes (as many as the node predicts).
pub const MAX_HORIZONS: usize = 10;

/// Every parameter of `probmap_planner`, in docs/INTERFACE.md order.
pub const PLANNER_PARAMETERS: &[Declaration] = &[
    text(
        "frame_id",
        "map",
        &[],
        "Map frame: of the maps, the pose, the goal and the plan",
    ),
    Declaration {
        name: "horizons",
        spec: Spec::DoubleArray {
            default: &[],
            range: Range::left_open(0.0, 30.0),
            max_len: MAX_HORIZONS,
        },
        unit: "s",
        description: "The node's prediction.horizons: predicted/map_<ms>ms is subscribed for each \
                      (ms = round(1000 h), each its own)",
        beyond_interface: false,
    },
    double(
        "vehicle_speed",
        8.0,
        Range::POSITIVE,
        "m/s",
        "Speed of the vehicle along the plan",
    ),
    double(
        "vehicle_radius",
        1.0,
        Range::NON_NEGATIVE,
        "m",
        "Radius of the disc that collides: the cells whose centres lie within it are covered",
    ),
    double(
        "risk_weight",
        100.0,
        Range::NON_NEGATIVE,
        "s",
        "Price of one expected collision in travel time: the plan minimises time + risk_weight \
         x expected collisions",
    ),
    boolean(
        "hover",
        true,
        "Whether the vehicle may wait in place to let an obstacle pass",
    ),
    double(
        "blocking_probability",
        1.0,
        Range::left_open(0.0, 1.0),
        "",
        "Occupancy probability from which a cell is a wall the plan never enters",
    ),
    integer(
        "max_expansions",
        1_000_000,
        (1, 1_000_000_000),
        "Most search states expanded before the planner gives up",
    ),
    double(
        "unknown_probability",
        1.0,
        Range::closed(0.0, 1.0),
        "",
        "Occupancy probability of a cell the map marks unknown (-1); 1 makes it a wall",
    ),
    double(
        "map_timeout",
        0.5,
        Range::left_open(0.0, 60.0),
        "s",
        "How long, from the first of them, the maps of one base time may take to arrive (wall \
         time)",
    ),
];

/// The millisecond name of horizon `h` (s): `round(1000 h)`, as in `predicted/map_<ms>ms`.
pub fn horizon_ms(h: f64) -> u64 {
    (1000.0 * h).round() as u64
}

/// Everything the planner runs with.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerParams {
    /// Node name (`-r __node:=NAME`, default `probmap_planner`).
    pub node_name: String,
    /// Node namespace, absolute (`-r __ns:=/NS`, default `/`).
    pub namespace: String,
    /// Topic and service remaps, in command-line order (first match wins).
    pub remaps: Vec<Remap>,
    /// Logging switches.
    pub log: LogSettings,
    /// A params file with no entry for this node, in words.
    pub warnings: Vec<String>,
    /// Map frame (`frame_id`).
    pub frame_id: String,
    /// The horizons (s), ascending, each with a millisecond name of its own (`horizons`).
    pub horizons: Vec<f64>,
    /// The search's configuration (`vehicle_speed`, ..., `max_expansions`).
    pub planner: PlannerConfig,
    /// Probability of an unknown cell (`unknown_probability`).
    pub unknown_probability: f64,
    /// How long the maps of one base time may take to arrive (s, `map_timeout`).
    pub map_timeout: f64,
    /// Every declared parameter's value, in [`PLANNER_PARAMETERS`] order.
    values: Values,
}

impl PlannerParams {
    /// Parses the command line (without the program name) and checks every parameter, as
    /// [`super::NodeParams::from_args`] does for the node, then the horizons' names and the
    /// search's configuration.
    pub fn from_args<I, S>(args: I) -> Result<Invocation<PlannerParams>, ParamError>
    where
        I: IntoIterator<Item = S>,
        S: AsRef<str>,
    {
        let Some(line) = CommandLine::read(&PROBMAP_PLANNER, args)? else {
            return Ok(Invocation::Help);
        };
        Self::from_line(line).map(|p| Invocation::Run(Box::new(p)))
    }

    /// The defaults of every parameter, node `probmap_planner` in `/`.
    pub fn defaults() -> PlannerParams {
        match Self::from_args(std::iter::empty::<&str>()) {
            Ok(Invocation::Run(p)) => *p,
            other => unreachable!("the defaults are valid, got {other:?}"),
        }
    }

    fn from_line(line: CommandLine) -> Result<PlannerParams, ParamError> {
        let v = &line.values;
        let planner = PlannerConfig {
            vehicle_speed: v.f64("vehicle_speed"),
            vehicle_radius: v.f64("vehicle_radius"),
            risk_weight: v.f64("risk_weight"),
            hover: v.bool("hover"),
            blocking_probability: v.f64("blocking_probability"),
            max_expansions: v.count("max_expansions"),
        };
        planner.validate()?;
        Ok(PlannerParams {
            frame_id: v.str("frame_id").to_string(),
            horizons: horizons(v.get("horizons"))?,
            planner,
            unknown_probability: v.f64("unknown_probability"),
            map_timeout: v.f64("map_timeout"),
            node_name: line.parsed.node_name,
            namespace: line.parsed.namespace,
            remaps: line.parsed.remaps,
            log: line.parsed.log,
            warnings: line.warnings,
            values: line.values,
        })
    }

    /// The value of a declared parameter (`None` for an undeclared name).
    pub fn value(&self, name: &str) -> Option<&ParameterValue> {
        self.values.find(name)
    }

    /// Every declared parameter with its value, as the parameter services serve them.
    pub fn ros_parameters(&self) -> Vec<Parameter> {
        self.values.ros_parameters()
    }

    /// The node's fully qualified name, e.g. `/probmap_planner`.
    pub fn fully_qualified_name(&self) -> String {
        fully_qualified(&self.namespace, &self.node_name)
    }

    /// The fully qualified name of topic `name` for this node, as
    /// [`super::NodeParams::resolve_name`] resolves the node's.
    pub fn resolve_name(&self, name: &str) -> String {
        resolve_name(name, &self.namespace, &self.node_name, &self.remaps)
    }
}

/// The horizons ascending, refused when two share a millisecond name (one topic).
fn horizons(value: &ParameterValue) -> Result<Vec<f64>, ParamError> {
    let ParameterValue::DoubleArray(given) = value else {
        unreachable!("horizons is declared a double array, holds {value:?}")
    };
    let mut sorted = given.clone();
    sorted.sort_by(f64::total_cmp);
    if let Some(pair) = sorted
        .windows(2)
        .find(|w| horizon_ms(w[0]) == horizon_ms(w[1]))
    {
        return Err(ConfigError::Invalid {
            name: "horizons",
            reason: format!(
                "{} s and {} s are one topic, predicted/map_{}ms",
                pair[0],
                pair[1],
                horizon_ms(pair[0])
            ),
        }
        .into());
    }
    Ok(sorted)
}

/// The `--help` text of `probmap_planner`.
pub fn planner_help_text() -> String {
    let mut s = String::from(
        "probmap_planner: an example of consuming probmap's maps, a risk-aware path planner.\n\n\
         It subscribes `probability_map` and, for each of `horizons`, `predicted/map_<ms>ms`\n\
         (nav_msgs/OccupancyGrid), `pose` (geometry_msgs/PoseStamped, the vehicle) and `goal`\n\
         (PoseStamped, map frame), and\n\
         publishes `plan` (nav_msgs/Path, each pose stamped with the time the vehicle is planned\n\
         to be there) whenever the maps of a new base time or a new goal arrive. The plan\n\
         minimises travel time + risk_weight x expected collisions (time-expanded A*).\n\n\
         Usage:\n  probmap_planner [--help] [--ros-args [--params-file FILE] [-p NAME:=VALUE]...\n\
         \x20                 [-r FROM:=TO]... [-r __node:=NAME] [-r __ns:=/NS] [--log-level LEVEL]]\n\n\
         A params file is ROS 2 parameter YAML (`probmap_planner:` or `/**:`, then\n\
         `ros__parameters:`). Later -p and params files override earlier ones. A double\n\
         parameter also accepts an integer.\n\nParameters:\n",
    );
    s.push_str(&parameters_help(PLANNER_PARAMETERS));
    s
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::super::help::markdown_rows;
    use super::super::testing::temp_file;
    use super::*;

    fn run(args: &[&str]) -> Result<PlannerParams, ParamError> {
        match PlannerParams::from_args(args)? {
            Invocation::Run(p) => Ok(*p),
            Invocation::Help => panic!("asked for help"),
        }
    }

    fn err(args: &[&str]) -> String {
        let text = run(args).expect_err("should be refused").to_string();
        assert!(!text.contains('\n'), "error is one line: {text}");
        text
    }

    #[test]
    fn the_defaults_are_the_libraries() {
        let p = PlannerParams::defaults();
        assert_eq!(p.planner, PlannerConfig::default());
        assert_eq!(
            (p.node_name.as_str(), p.fully_qualified_name()),
            ("probmap_planner", "/probmap_planner".to_string())
        );
        assert_eq!(p.frame_id, "map");
        assert!(p.horizons.is_empty());
        assert_eq!((p.unknown_probability, p.map_timeout), (1.0, 0.5));
        assert_eq!(p.ros_parameters().len(), PLANNER_PARAMETERS.len());
        for d in PLANNER_PARAMETERS {
            assert_eq!(
                PROBMAP_PLANNER.check_value(d.name, &d.spec.default_value()),
                Ok(d.spec.default_value())
            );
        }
    }

    #[test]
    fn values_reach_the_settings_and_horizons_are_sorted() {
        let p = run(&[
            "--ros-args",
            "-p",
            "horizons:=[2.0, 0.5, 1.0]",
            "-p",
            "vehicle_speed:=4",
            "-p",
            "hover:=false",
            "-p",
            "max_expansions:=500",
            "-p",
            "unknown_probability:=0.25",
            "-r",
            "__ns:=/uav1",
            "-r",
            "goal:=/goal_pose",
        ])
        .unwrap();
        assert_eq!(p.horizons, [0.5, 1.0, 2.0]);
        assert_eq!(
            p.value("horizons"),
            Some(&ParameterValue::DoubleArray(vec![2.0, 0.5, 1.0]))
        );
        assert_eq!(p.planner.vehicle_speed, 4.0);
        assert!(!p.planner.hover);
        assert_eq!(p.planner.max_expansions, 500);
        assert_eq!(p.unknown_probability, 0.25);
        assert_eq!(p.resolve_name("plan"), "/uav1/plan");
        assert_eq!(p.resolve_name("goal"), "/goal_pose");
    }

    #[test]
    fn bad_parameters_are_named_on_one_line() {
        for (arg, name) in [
            ("vehicle_speed:=0", "vehicle_speed"),
            ("vehicle_radius:=-1.0", "vehicle_radius"),
            ("risk_weight:=.nan", "risk_weight"),
            ("blocking_probability:=0", "blocking_probability"),
            ("max_expansions:=0", "max_expansions"),
            ("unknown_probability:=1.5", "unknown_probability"),
            ("map_timeout:=0", "map_timeout"),
            ("horizons:=[0.5, 31.0]", "horizons[1]"),
            ("horizons:=[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]", "horizons"),
            ("hover:=3", "hover"),
        ] {
            let e = err(&["--ros-args", "-p", arg]);
            assert!(e.contains(name), "{arg}: {e}");
        }
        assert_eq!(
            err(&["--ros-args", "-p", "horizons:=[0.5, 0.5004]"]),
            "Parameter horizons: 0.5 s and 0.5004 s are one topic, predicted/map_500ms"
        );
        // The node's parameters are not the planner's, and the hint names the planner.
        assert_eq!(
            err(&["--ros-args", "-p", "dt:=0.5"]),
            "Unknown parameter dt (probmap_planner --help lists the parameters)"
        );
        assert!(
            err(&["--ros-args", "-p", "vehicle_sped:=2.0"]).contains("did you mean vehicle_speed")
        );
        assert!(err(&["extra"]).contains("probmap_planner takes no arguments"));
    }

    #[test]
    fn a_params_file_is_read_for_the_planners_name() {
        let path = temp_file(
            "planner.yaml",
            "probmap:\n  ros__parameters:\n    dt: 0.5\n\
             probmap_planner:\n  ros__parameters:\n    horizons: []\n    risk_weight: 10\n",
        );
        let p = run(&["--ros-args", "--params-file", path.to_str().unwrap()]).unwrap();
        assert!(p.horizons.is_empty() && p.warnings.is_empty());
        assert_eq!(p.planner.risk_weight, 10.0);
        assert_eq!(PlannerParams::from_args(["--help"]), Ok(Invocation::Help));
    }

    #[test]
    fn help_lists_every_parameter_with_its_default() {
        let help = planner_help_text();
        let width = PLANNER_PARAMETERS
            .iter()
            .map(|d| d.name.len())
            .max()
            .unwrap();
        for d in PLANNER_PARAMETERS {
            let (name, ty, default) = (d.name, d.spec.type_name(), d.spec.default_text());
            let line = format!("  {name:width$}  {ty} = {default}");
            assert!(
                help.contains(line.trim_end()),
                "{} missing from --help:\n{help}",
                d.name
            );
        }
        assert!(help.contains("--params-file") && help.starts_with("probmap_planner: "));
    }

    /// docs/INTERFACE.md's planner parameter table is the declarations' (between the lines
    /// `<!-- planner-parameters:begin -->` and `<!-- planner-parameters:end -->`).
    #[test]
    fn the_interface_table_is_rendered_from_the_declarations() {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/INTERFACE.md");
        let doc = std::fs::read_to_string(path).unwrap();
        let (begin, end) = (
            "<!-- planner-parameters:begin -->\n",
            "<!-- planner-parameters:end -->",
        );
        let start = doc
            .find(begin)
            .expect("docs/INTERFACE.md has the begin marker")
            + begin.len();
        let len = doc[start..].find(end).expect("and the end marker after it");
        let rows = markdown_rows(PLANNER_PARAMETERS);
        assert!(
            doc[start..start + len] == rows,
            "docs/INTERFACE.md's planner table differs from the declarations; they give:\n{rows}"
        );
    }
}
