//! The command line (`--ros-args`) of the package's executables and their declared parameters,
//! checked at start.
//!
//! [`PARAMETERS`] is the node's one table of declared parameters (docs/INTERFACE.md): name, type,
//! default, allowed values, unit and meaning, rclrs-style. The `--help` text, the validation, the
//! values served on the parameter services and the [`NodeParams`] the node runs with are all
//! derived from it. Each executable has one such table, named with it in an [`Executable`]:
//! [`PROBMAP_NODE`] for `probmap_node`, [`planner::PROBMAP_PLANNER`] for `probmap_planner`
//! (whose settings are [`PlannerParams`]); the parser and the checks below serve both.
//!
//! The command line follows rcl: `--ros-args` opens a section of ROS arguments that runs to `--`
//! or the end; several sections may appear. Inside, in order:
//! - `--params-file FILE`: standard ROS 2 parameter YAML. Every top-level key matching the node's
//!   fully qualified name (e.g. `probmap`, `/probmap`, `/**`, `/ns/probmap`) has its
//!   `ros__parameters` applied, in file order; nested keys are flattened with dots.
//! - `-p NAME:=VALUE` (`--param`), optionally `NODE:NAME:=VALUE`: the value is YAML typed as rcl
//!   types it (see [`yaml_scalar`]).
//! - `-r FROM:=TO` (`--remap`), optionally `NODE:FROM:=TO`; `__node:=NAME` and `__ns:=/NS` rename
//!   the node.
//! - `--log-level [LOGGER:=]LEVEL`, `--enable-rosout-logs`, `--disable-rosout-logs`,
//!   `--enable-stdout-logs`, `--disable-stdout-logs`, `--enable-external-lib-logs`,
//!   `--disable-external-lib-logs`: accepted; the level and the rosout/stdout switches go to
//!   [`LogSettings`].
//! - `-e`/`--enclave`, `--log-config-file`: refused with a clear error (no DDS security, no log
//!   configuration files in ros2-client).
//!
//! Params files and `-p` are applied in command-line order, the later value winning (rcl merges
//! them into one store in the same order).
//!
//! Typing: a parameter declared `double` also accepts an integer (`-p dt:=1` is 1.0), which ROS
//! itself refuses; users type integers for doubles all the time and nothing is lost. The other
//! direction (`-p heading_bins:=36.0`) is a type error. Likewise a list of integers is taken for
//! a double list. A list parameter is given as a YAML sequence (`-p x:=[1.0, 2.5]`, or a block
//! sequence in a params file); an empty list `[]`, which YAML leaves without an element type,
//! takes the declared list type (rcl leaves it untyped, rclcpp refuses it).
//!
//! The parts, in the order a command line goes through them:
//!
//! | module | job |
//! |---|---|
//! | `declare` | the declaration table: [`Declaration`], [`Spec`], [`Range`], [`PARAMETERS`], [`Executable`] |
//! | `args` | the `--ros-args` parser: options and their forms, in command-line order |
//! | `names` | ROS name rules: tokens, namespaces, expansion, params-file node patterns |
//! | `yaml` | params files and `-p` values as rcl types them |
//! | `check` | the one validation of a value against its declaration, and [`ParamError`] |
//! | this module | [`CommandLine`]: the sources merged and checked; [`NodeParams`]: the node's settings |
//! | [`planner`] | the planner's declarations and [`PlannerParams`] |
//! | `help` | the `--help` text and the README's parameter table |
//! | [`services`] | the six `rcl_interfaces` parameter services answered from the table |

use std::collections::BTreeMap;
use std::path::Path;

use ros2_client::parameters::Parameter;
pub use ros2_client::parameters::ParameterValue;

use crate::association::{AssociationMethod, AssociationSpace};
use crate::error::ConfigError;
use crate::estimator::{EstimatorConfig, EstimatorTuning};
use crate::grid::Grid;
use crate::motion::{MotionKind, MotionParams, ShiftScheme};
use crate::sensor::SensorParams;

mod args;
mod check;
mod declare;
mod help;
mod names;
pub mod planner;
mod range;
pub mod services;
#[cfg(test)]
mod testing;
pub mod vehicles;
mod yaml;

use args::{parse_args, ParsedArgs, Source};
pub use args::{LogLevel, LogSettings, Remap};
pub use check::{check_value, ParamError};
pub use declare::{
    declaration, descriptors, Declaration, Executable, Range, Spec, ASSOCIATION_SPACES, INPUT_QOS,
    MOTION_MODELS, PARAMETERS, PROBMAP_NODE,
};
pub use help::{help_text, markdown_table};
use names::{fully_qualified, node_pattern_matches, resolve_name};
pub use planner::PlannerParams;
pub use vehicles::VehicleParams;
use yaml::read_params_file;
pub use yaml::yaml_scalar;

/// The node name when no `-r __node:=NAME` is given.
pub const DEFAULT_NODE_NAME: &str = "probmap";

/// Where the vehicle pose comes from (`pose_source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseSource {
    /// geometry_msgs/PoseStamped on `pose`, in `frame_id`.
    Pose,
    /// nav_msgs/Odometry on `odom`, `frame_id` to `base_frame` (or an empty child frame).
    Odometry,
    /// `/tf` and `/tf_static`: `base_frame`'s transform to `frame_id` at each scan's stamp.
    Tf,
}

/// Reliability of the input subscriptions (`input_qos`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputQos {
    /// Best effort, keep-last 10: matches reliable and sensor-data publishers alike.
    BestEffort,
    /// Reliable, keep-last 10: matches reliable publishers only.
    Reliable,
}

/// Everything the node runs with: the estimator's configuration, the node's own settings, its
/// name, namespace and remaps, and every declared parameter's value.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeParams {
    /// Node name (`-r __node:=NAME`, default `probmap`).
    pub node_name: String,
    /// Node namespace, absolute (`-r __ns:=/NS`, default `/`).
    pub namespace: String,
    /// Topic and service remaps, in command-line order (first match wins).
    pub remaps: Vec<Remap>,
    /// The estimator's configuration.
    pub estimator: EstimatorConfig,
    /// The estimator's tuning: the coarse level from `coarse.*`, the rest its defaults.
    pub tuning: EstimatorTuning,
    /// Map frame (`frame_id`).
    pub frame_id: String,
    /// Vehicle frame (`base_frame`).
    pub base_frame: String,
    /// How much newer than the newest pose a scan may be (s, `pose_timeout`; 0 = no limit).
    pub pose_timeout: f64,
    /// Where the vehicle pose comes from (`pose_source`).
    pub pose_source: PoseSource,
    /// How much `/tf` history is kept (s, `tf_buffer_duration`).
    pub tf_buffer_duration: f64,
    /// The vehicles of `vehicles`, each with its sensor; empty = the one vehicle on `pose` and
    /// `detections`, with `sensor.*`.
    pub vehicles: Vec<VehicleParams>,
    /// How long a scan waits for an older one of another vehicle (s, `scan_reorder_window`).
    pub scan_reorder_window: f64,
    /// Input subscriptions' reliability (`input_qos`).
    pub input_qos: InputQos,
    /// Time from `/clock` (`use_sim_time`).
    pub use_sim_time: bool,
    /// Publish the Float32MultiArray topics (`publish.raw`).
    pub publish_raw: bool,
    /// Publish one OccupancyGrid per obstacle (`publish.belief_grids`).
    pub publish_belief_grids: bool,
    /// The horizons of the predicted maps (s, ascending, each with a millisecond name of its
    /// own; `prediction.horizons`).
    pub prediction_horizons: Vec<f64>,
    /// Logging switches.
    pub log: LogSettings,
    /// Things worth a WARN at start that are not errors (a params file with no entry for this
    /// node).
    pub warnings: Vec<String>,
    /// Every declared parameter's value, in [`PARAMETERS`] order.
    values: Values,
    /// The per-vehicle parameters' values ([`vehicles::declared_values`]).
    per_vehicle: Vec<(String, ParameterValue)>,
}

/// The millisecond name of horizon `h` (s): `round(1000 h)`, as in `predicted/map_<ms>ms`.
pub fn horizon_ms(h: f64) -> u64 {
    (1000.0 * h).round() as u64
}

/// The topic of the map predicted for horizon `h` (s): `predicted/map_<ms>ms`, ms =
/// round(1000 h); its f32 twin adds `_raw`.
pub fn predicted_map_topic(h: f64) -> String {
    format!("predicted/map_{}ms", horizon_ms(h))
}

/// What the command line asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum Invocation<P = NodeParams> {
    /// Run the executable with these parameters.
    Run(Box<P>),
    /// Print its help text (for the node, [`help_text`]) and exit.
    Help,
}

/// A command line read for one executable: its forms checked, its sources merged in
/// command-line order, every value checked against the executable's declarations.
#[derive(Debug, Clone, PartialEq)]
struct CommandLine {
    /// The node name, namespace, remaps and logging switches.
    parsed: ParsedArgs,
    /// Every declared parameter's value.
    values: Values,
    /// A params file with no entry for this node, in words.
    warnings: Vec<String>,
    /// The per-vehicle values given (`vehicles.<name>.sensor.*`), checked with `vehicles`.
    per_vehicle: BTreeMap<String, ParameterValue>,
}

impl CommandLine {
    /// Reads `args` (without the program name) for `exe`; `None` when they ask for help.
    fn read<I, S>(exe: &'static Executable, args: I) -> Result<Option<CommandLine>, ParamError>
    where
        I: IntoIterator<Item = S>,
        S: AsRef<str>,
    {
        let args: Vec<String> = args.into_iter().map(|a| a.as_ref().to_string()).collect();
        let parsed = parse_args(&args, exe)?;
        if parsed.help {
            return Ok(None);
        }
        let given = Given::merge(&parsed)?;
        let (declared, per_vehicle) = vehicles::split_given(exe, given.values);
        let values = Values::check(exe, &declared)?;
        Ok(Some(CommandLine {
            parsed,
            values,
            warnings: given.warnings,
            per_vehicle,
        }))
    }
}

impl NodeParams {
    /// Parses the command line (without the program name) and checks every parameter: the
    /// arguments' forms, then the values given (params files and `-p` merged in command-line
    /// order) against their declarations, then the combination the estimator is built from.
    pub fn from_args<I, S>(args: I) -> Result<Invocation, ParamError>
    where
        I: IntoIterator<Item = S>,
        S: AsRef<str>,
    {
        let Some(line) = CommandLine::read(&PROBMAP_NODE, args)? else {
            return Ok(Invocation::Help);
        };
        Self::from_values(line).map(|p| Invocation::Run(Box::new(p)))
    }

    /// The defaults of every parameter, node `probmap` in `/`: what an empty command line gives.
    pub fn defaults() -> NodeParams {
        match Self::from_args(std::iter::empty::<&str>()) {
            Ok(Invocation::Run(p)) => *p,
            other => unreachable!("the defaults are valid, got {other:?}"),
        }
    }

    fn from_values(line: CommandLine) -> Result<NodeParams, ParamError> {
        let (parsed, values, warnings) = (line.parsed, line.values, line.warnings);
        let estimator = values.estimator()?;
        let vehicles = vehicles::vehicle_params(
            &PROBMAP_NODE,
            values.strs(vehicles::VEHICLES),
            &estimator.sensor,
            &line.per_vehicle,
        )?;
        Ok(NodeParams {
            estimator,
            tuning: values.tuning()?,
            frame_id: values.str("frame_id").to_string(),
            base_frame: values.str("base_frame").to_string(),
            pose_timeout: values.f64("pose_timeout"),
            pose_source: match values.str("pose_source") {
                "odometry" => PoseSource::Odometry,
                "tf" => PoseSource::Tf,
                _ => PoseSource::Pose,
            },
            tf_buffer_duration: values.f64("tf_buffer_duration"),
            scan_reorder_window: values.f64("scan_reorder_window"),
            input_qos: match values.str("input_qos") {
                "reliable" => InputQos::Reliable,
                _ => InputQos::BestEffort,
            },
            use_sim_time: values.bool("use_sim_time"),
            publish_raw: values.bool("publish.raw"),
            publish_belief_grids: values.bool("publish.belief_grids"),
            prediction_horizons: values.horizons("prediction.horizons")?,
            node_name: parsed.node_name,
            namespace: parsed.namespace,
            remaps: parsed.remaps,
            log: parsed.log,
            warnings,
            values,
            per_vehicle: vehicles::declared_values(&vehicles),
            vehicles,
        })
    }

    /// The value of a declared parameter (`None` for an undeclared name), the per-vehicle
    /// ones included.
    pub fn value(&self, name: &str) -> Option<&ParameterValue> {
        self.values.find(name).or_else(|| {
            let per_vehicle = self.per_vehicle.iter().find(|(n, _)| n == name);
            per_vehicle.map(|(_, v)| v)
        })
    }

    /// Every declared parameter with its value, as ros2-client declares them
    /// (`NodeOptions::declare_parameter`) and serves them: the table's, then each vehicle's
    /// `vehicles.<name>.sensor.*`.
    pub fn ros_parameters(&self) -> Vec<Parameter> {
        let mut all = self.values.ros_parameters();
        all.extend(self.per_vehicle.iter().map(|(name, value)| Parameter {
            name: name.clone(),
            value: value.clone(),
        }));
        all
    }

    /// The node's fully qualified name, e.g. `/probmap` or `/robot1/probmap`.
    pub fn fully_qualified_name(&self) -> String {
        fully_qualified(&self.namespace, &self.node_name)
    }

    /// The fully qualified name of topic or service `name` for this node: a relative name is
    /// put in the node's namespace, `~` stands for the node's own name, and the first matching
    /// remap rule (compared after the same expansion) replaces it.
    pub fn resolve_name(&self, name: &str) -> String {
        resolve_name(name, &self.namespace, &self.node_name, &self.remaps)
    }
}

/// The values given on the command line for this node, not yet checked.
struct Given {
    /// Per name, the last value given (later sources override earlier ones).
    values: BTreeMap<String, ParameterValue>,
    /// A params file with no entry for this node, in words.
    warnings: Vec<String>,
}

impl Given {
    /// Merges the params files and `-p` values meant for this node, in command-line order.
    fn merge(parsed: &ParsedArgs) -> Result<Given, ParamError> {
        let mut given = Given {
            values: BTreeMap::new(),
            warnings: Vec::new(),
        };
        let fqn = fully_qualified(&parsed.namespace, &parsed.node_name);
        for source in &parsed.sources {
            match source {
                Source::File(path) => given.take_file(path, parsed.exe, &fqn)?,
                Source::Param { node, name, value } => {
                    if node.as_deref().is_none_or(|n| n == parsed.node_name) {
                        given.values.insert(name.clone(), value.clone());
                    }
                }
            }
        }
        Ok(given)
    }

    /// Takes the values of every entry of the params file at `path` that names node `fqn`, in
    /// file order; a file without one is a warning, not an error (rcl says nothing).
    fn take_file(&mut self, path: &Path, exe: &Executable, fqn: &str) -> Result<(), ParamError> {
        let mut matched = false;
        for entry in read_params_file(path, exe)? {
            if node_pattern_matches(&entry.pattern, fqn) {
                matched = true;
                self.values.extend(entry.params);
            }
        }
        if !matched {
            self.warnings.push(format!(
                "Params file {} has no entry for node {fqn}: nothing taken from it",
                path.display()
            ));
        }
        Ok(())
    }
}

/// Every declared parameter's checked value, in declaration order. The accessors panic on an
/// undeclared name or a value of another type: the table and [`check_value`] rule both out.
#[derive(Debug, Clone, PartialEq)]
struct Values(Vec<(&'static str, ParameterValue)>);

impl Values {
    /// Checks each given value against its declaration, the others taking their defaults.
    /// Every given name is checked before any is used, so that a typo is reported as such.
    fn check(
        exe: &Executable,
        given: &BTreeMap<String, ParameterValue>,
    ) -> Result<Values, ParamError> {
        let mut checked: BTreeMap<&'static str, ParameterValue> = BTreeMap::new();
        for (name, value) in given {
            let v = exe.check_value(name, value)?;
            let decl = exe.declaration(name).expect("check_value accepted it");
            checked.insert(decl.name, v);
        }
        let values = exe.parameters.iter().map(|d| {
            let v = checked
                .remove(d.name)
                .unwrap_or_else(|| d.spec.default_value());
            (d.name, v)
        });
        Ok(Values(values.collect()))
    }

    fn find(&self, name: &str) -> Option<&ParameterValue> {
        self.0.iter().find(|(n, _)| *n == name).map(|(_, v)| v)
    }

    /// Every value as ros2-client declares and serves it.
    fn ros_parameters(&self) -> Vec<Parameter> {
        self.0
            .iter()
            .map(|(name, value)| Parameter {
                name: name.to_string(),
                value: value.clone(),
            })
            .collect()
    }

    fn get(&self, name: &str) -> &ParameterValue {
        self.find(name)
            .unwrap_or_else(|| panic!("{name} is not declared"))
    }

    fn f64(&self, name: &str) -> f64 {
        match self.get(name) {
            ParameterValue::Double(d) => *d,
            other => panic!("{name} is declared double, holds {other:?}"),
        }
    }

    fn i64(&self, name: &str) -> i64 {
        match self.get(name) {
            ParameterValue::Integer(i) => *i,
            other => panic!("{name} is declared integer, holds {other:?}"),
        }
    }

    /// An integer parameter whose range is non-negative, as a count.
    /// The horizons of double array `name`, ascending; refused when two share a millisecond
    /// name (one topic, `predicted/map_<ms>ms`).
    fn horizons(&self, name: &'static str) -> Result<Vec<f64>, ParamError> {
        let ParameterValue::DoubleArray(given) = self.get(name) else {
            unreachable!(
                "{name} is declared a double array, holds {:?}",
                self.get(name)
            )
        };
        let mut sorted = given.clone();
        sorted.sort_by(f64::total_cmp);
        if let Some(pair) = sorted
            .windows(2)
            .find(|w| horizon_ms(w[0]) == horizon_ms(w[1]))
        {
            return Err(ConfigError::Invalid {
                name,
                reason: format!(
                    "{} s and {} s are one topic, {}",
                    pair[0],
                    pair[1],
                    predicted_map_topic(pair[0])
                ),
            }
            .into());
        }
        Ok(sorted)
    }

    fn count(&self, name: &str) -> usize {
        usize::try_from(self.i64(name))
            .unwrap_or_else(|_| panic!("{name} is declared with a non-negative range"))
    }

    fn bool(&self, name: &str) -> bool {
        match self.get(name) {
            ParameterValue::Boolean(b) => *b,
            other => panic!("{name} is declared bool, holds {other:?}"),
        }
    }

    fn strs(&self, name: &str) -> &[String] {
        match self.get(name) {
            ParameterValue::StringArray(s) => s,
            other => panic!("{name} is declared string array, holds {other:?}"),
        }
    }

    fn str(&self, name: &str) -> &str {
        match self.get(name) {
            ParameterValue::String(s) => s,
            other => panic!("{name} is declared string, holds {other:?}"),
        }
    }

    /// `field.*`, `resolution`, `heading_bins`; the grid refuses a field its cells do not tile.
    fn grid(&self) -> Result<Grid, ParamError> {
        Ok(Grid::new(
            self.f64("field.length"),
            self.f64("field.width"),
            self.f64("field.origin_x"),
            self.f64("field.origin_y"),
            self.f64("resolution"),
            self.count("heading_bins"),
        )?)
    }

    /// `motion.*`.
    fn motion(&self) -> MotionParams {
        MotionParams {
            model: match self.str("motion.model") {
                "constant_velocity" => MotionKind::ConstantVelocity,
                _ => MotionKind::RoboFlag,
            },
            speed: self.f64("motion.speed"),
            switch_rate: self.f64("motion.switch_rate"),
            position_noise: self.f64("motion.position_noise"),
            heading_noise: self.f64("motion.heading_noise"),
            shift: match self.str("motion.shift") {
                "bilinear" => ShiftScheme::Bilinear,
                "linear_limited" => ShiftScheme::LinearLimited,
                _ => ShiftScheme::Parabolic,
            },
        }
    }

    /// `sensor.*`.
    fn sensor(&self) -> SensorParams {
        SensorParams {
            range: self.f64("sensor.range"),
            angle: self.f64("sensor.angle"),
            sigma_xy: self.f64("sensor.sigma_xy"),
            sigma_theta: self.f64("sensor.sigma_theta"),
            detection_probability: self.f64("sensor.detection_probability"),
        }
    }

    /// The estimator's configuration: the grid, the motion and sensor models, association.
    fn estimator(&self) -> Result<EstimatorConfig, ParamError> {
        Ok(EstimatorConfig {
            grid: self.grid()?,
            obstacle_count: self.count("obstacle_count"),
            dt: self.f64("dt"),
            motion: self.motion(),
            sensor: self.sensor(),
            association_space: match self.str("association.space") {
                "xy" => AssociationSpace::Xy,
                _ => AssociationSpace::Xyt,
            },
            association_method: match self.str("association.method") {
                "nearest" => AssociationMethod::Nearest,
                _ => AssociationMethod::Joint,
            },
            confirm_new_after: self.count("association.confirm_new_after"),
            negative_information: self.bool("negative_information"),
            obstacle_radius: self.f64("obstacle_radius"),
            max_scan_age: self.f64("max_scan_age"),
            tuning: self.tuning()?,
        })
    }

    /// `coarse.*`, the rest of the tuning its defaults; the tuning checks the combination.
    fn tuning(&self) -> Result<EstimatorTuning, ParamError> {
        let tuning = EstimatorTuning {
            coarse_cell: self.f64("coarse.cell"),
            coarse_heading_bins: self.count("coarse.heading_bins"),
            coarsen_spread: self.f64("coarse.spread"),
            ..EstimatorTuning::default()
        };
        tuning.validate()?;
        Ok(tuning)
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::testing::{config_file, err, run, temp_file};
    use super::*;
    use crate::motion::MotionParams;
    use crate::sensor::SensorParams;

    #[test]
    fn defaults_are_the_papers_scenario_and_sensor_defaults() {
        let p = NodeParams::defaults();
        assert_eq!(p.estimator, EstimatorConfig::paper());
        assert_eq!(p.estimator.sensor, SensorParams::default());
        assert_eq!(p.estimator.motion, MotionParams::default());
        assert_eq!(
            (p.node_name.as_str(), p.namespace.as_str()),
            ("probmap", "/")
        );
        assert_eq!(
            (p.frame_id.as_str(), p.base_frame.as_str()),
            ("map", "base_link")
        );
        assert_eq!(p.input_qos, InputQos::BestEffort);
        assert_eq!(p.pose_source, PoseSource::Pose);
        assert!(!p.use_sim_time && p.publish_raw && p.publish_belief_grids);
        assert_eq!(p.ros_parameters().len(), PARAMETERS.len());
        assert_eq!(p.tuning, EstimatorTuning::default());
    }

    /// `prediction.horizons` reaches the settings sorted (none by default); a horizon not in
    /// (0, 30], more than ten, or two with one millisecond name are refused naming it.
    #[test]
    fn prediction_horizons_are_sorted_and_bad_ones_refused_by_name() {
        assert!(NodeParams::defaults().prediction_horizons.is_empty());
        let p = run(&["--ros-args", "-p", "prediction.horizons:=[3.0, 0.5, 1.5]"]).unwrap();
        assert_eq!(p.prediction_horizons, [0.5, 1.5, 3.0]);
        assert_eq!(
            p.value("prediction.horizons"),
            Some(&ParameterValue::DoubleArray(vec![3.0, 0.5, 1.5]))
        );
        let eleven = format!("prediction.horizons:=[{}]", ["1.0"; 11].join(", "));
        for arg in [
            "prediction.horizons:=[0.0]",
            "prediction.horizons:=[-1.0]",
            "prediction.horizons:=[30.5]",
            "prediction.horizons:=[.nan]",
            "prediction.horizons:=[1.0, 1.0004]",
            "prediction.horizons:=1.0",
            eleven.as_str(),
        ] {
            let e = err(&["--ros-args", "-p", arg]);
            assert!(
                e.contains("prediction.horizons") && !e.contains('\n'),
                "{arg}: {e}"
            );
        }
        let e = err(&["--ros-args", "-p", "prediction.horizons:=[1.0, 1.0004]"]);
        assert!(e.contains("predicted/map_1000ms"), "{e}");
    }

    #[test]
    fn the_shift_scheme_reaches_the_motion_model_and_an_unknown_one_is_refused() {
        for (value, scheme) in [
            ("bilinear", ShiftScheme::Bilinear),
            ("linear_limited", ShiftScheme::LinearLimited),
            ("parabolic", ShiftScheme::Parabolic),
        ] {
            let arg = format!("motion.shift:={value}");
            let p = run(&["--ros-args", "-p", &arg]).unwrap();
            assert_eq!(p.estimator.motion.shift, scheme);
        }
        let e = err(&["--ros-args", "-p", "motion.shift:=cubic"]);
        assert!(e.contains("motion.shift") && e.contains("bilinear"), "{e}");
    }

    #[test]
    fn the_pose_source_is_pose_odometry_or_tf() {
        let p = run(&["--ros-args", "-p", "pose_source:=odometry"]).unwrap();
        assert_eq!(p.pose_source, PoseSource::Odometry);
        let p = run(&["--ros-args", "-p", "pose_source:=tf"]).unwrap();
        assert_eq!(
            (p.pose_source, p.tf_buffer_duration),
            (PoseSource::Tf, 10.0)
        );
        let e = err(&["--ros-args", "-p", "pose_source:=gps"]);
        assert!(e.contains("pose_source") && e.contains("odometry"), "{e}");
    }

    #[test]
    fn the_association_method_reaches_the_estimator() {
        let p = run(&["--ros-args", "-p", "association.method:=nearest"]).unwrap();
        assert_eq!(p.estimator.association_method, AssociationMethod::Nearest);
        let p = NodeParams::defaults();
        assert_eq!(p.estimator.association_method, AssociationMethod::Joint);
        let e = err(&["--ros-args", "-p", "association.method:=hungarian"]);
        assert!(
            e.contains("association.method") && e.contains("nearest"),
            "{e}"
        );
    }

    #[test]
    fn coarse_parameters_reach_the_tuning_and_bad_ones_are_refused_by_name() {
        let p = run(&[
            "--ros-args",
            "-p",
            "coarse.cell:=2",
            "-p",
            "coarse.heading_bins:=18",
            "-p",
            "coarse.spread:=3.5",
        ])
        .unwrap();
        let expected = EstimatorTuning {
            coarse_cell: 2.0,
            coarse_heading_bins: 18,
            coarsen_spread: 3.5,
            ..EstimatorTuning::default()
        };
        assert_eq!(p.tuning, expected);
        assert_eq!(p.value("coarse.cell"), Some(&ParameterValue::Double(2.0)));
        let off = run(&["--ros-args", "-p", "coarse.cell:=0.0"]).unwrap();
        assert_eq!(off.tuning.coarse_cell, 0.0);
        for (arg, name) in [
            ("coarse.cell:=-1.0", "coarse.cell"),
            ("coarse.cell:=.nan", "coarse.cell"),
            ("coarse.heading_bins:=3", "coarse.heading_bins"),
            ("coarse.heading_bins:=36.0", "coarse.heading_bins"),
            ("coarse.spread:=0.4", "coarse.spread"),
            ("coarse.spread:=true", "coarse.spread"),
        ] {
            let e = err(&["--ros-args", "-p", arg]);
            assert!(e.contains(name) && !e.contains('\n'), "{arg}: {e}");
        }
    }

    #[test]
    fn an_integer_is_accepted_for_a_double() {
        let p = run(&["--ros-args", "-p", "dt:=1", "-p", "field.length:=80"]).unwrap();
        assert_eq!(p.estimator.dt, 1.0);
        assert_eq!(p.estimator.grid.nx, 80);
        assert_eq!(p.value("dt"), Some(&ParameterValue::Double(1.0)));
    }

    #[test]
    fn estimator_consistency_errors_name_the_parameter() {
        let e = err(&["--ros-args", "-p", "field.length:=60.5"]);
        assert!(
            e.contains("field.length") && e.contains("resolution"),
            "{e}"
        );
    }

    #[test]
    fn later_sources_override_earlier_ones() {
        let path = temp_file("order.yaml", "probmap:\n  ros__parameters:\n    dt: 0.25\n");
        let file = path.to_str().unwrap();
        let p = run(&["--ros-args", "-p", "dt:=2.0", "--params-file", file]).unwrap();
        assert_eq!(p.estimator.dt, 0.25);
        let p = run(&["--ros-args", "--params-file", file, "-p", "dt:=2.0"]).unwrap();
        assert_eq!(p.estimator.dt, 2.0);
    }

    #[test]
    fn roboflag_config_lists_every_parameter_at_its_default() {
        let path = config_file("roboflag.yaml");
        let entries = read_params_file(&path, &PROBMAP_NODE).unwrap();
        let mut names: Vec<&str> = entries[0].params.iter().map(|(n, _)| n.as_str()).collect();
        names.sort();
        let mut declared: Vec<&str> = PARAMETERS.iter().map(|d| d.name).collect();
        declared.sort();
        assert_eq!(names, declared);
        let p = run(&["--ros-args", "--params-file", path.to_str().unwrap()]).unwrap();
        assert!(p.warnings.is_empty(), "{:?}", p.warnings);
        for d in PARAMETERS {
            let default = d.spec.default_value();
            assert_eq!(
                p.value(d.name),
                Some(&default),
                "{} in roboflag.yaml",
                d.name
            );
        }
        assert_eq!(p, NodeParams::defaults());
    }

    #[test]
    fn indoor_config_is_a_400_by_400_hall() {
        let path = config_file("indoor.yaml");
        let p = run(&["--ros-args", "--params-file", path.to_str().unwrap()]).unwrap();
        assert!(p.warnings.is_empty(), "{:?}", p.warnings);
        let grid = &p.estimator.grid;
        assert_eq!((grid.nx, grid.ny, grid.resolution), (400, 400, 0.1));
        assert_eq!(p.estimator.motion.speed, 1.0);
        assert_eq!(p.estimator.confirm_new_after, 2);
        assert!(p.estimator.sensor.range < NodeParams::defaults().estimator.sensor.range);
        // The default coarse level: 1 m cells of 10 x 10 field cells, every heading bin kept.
        assert_eq!(p.tuning, EstimatorTuning::default());
        assert_eq!(
            grid.coarse_level(p.tuning.coarse_cell, p.tuning.coarse_heading_bins),
            crate::grid::Level { xy: 10, heading: 1 }
        );
    }

    /// Writes what our parser reads from each file of config/ (name, type, value per line) to
    /// `$PROBMAP_PARAMS_OUT/<file>.params`, for tests/test_config_files.py to hold against
    /// rclpy's own loader.
    #[test]
    #[ignore = "run by tests/test_config_files.py with PROBMAP_PARAMS_OUT"]
    fn dump_config_files() {
        let out =
            PathBuf::from(std::env::var_os("PROBMAP_PARAMS_OUT").expect("PROBMAP_PARAMS_OUT"));
        for file in ["roboflag.yaml", "indoor.yaml"] {
            let mut text = String::new();
            for entry in read_params_file(&config_file(file), &PROBMAP_NODE).unwrap() {
                for (name, value) in entry.params {
                    let (kind, shown) = match value {
                        ParameterValue::Boolean(b) => ("bool", b.to_string()),
                        ParameterValue::Integer(i) => ("integer", i.to_string()),
                        ParameterValue::Double(d) => ("double", format!("{d:?}")),
                        ParameterValue::String(s) => ("string", s),
                        ParameterValue::DoubleArray(v) => ("double array", format!("{v:?}")),
                        ParameterValue::StringArray(v) => ("string array", format!("{v:?}")),
                        other => panic!("{name}: unexpected {other:?} in a config file"),
                    };
                    text.push_str(&format!("{name}\t{kind}\t{shown}\n"));
                }
            }
            std::fs::write(out.join(format!("{file}.params")), text).unwrap();
        }
    }
}
