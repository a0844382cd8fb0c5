//! The node's command line (`--ros-args`) and its declared parameters, checked at start.
//!
//! [`PARAMETERS`] is the one table of declared parameters (docs/INTERFACE.md): name, type, default,
//! allowed values, unit and meaning, rclrs-style. The `--help` text, the validation, the values
//! served on the parameter services and the [`NodeParams`] the node runs with are all derived from
//! it.
//!
//! The command line follows rcl: `--ros-args` opens a section of ROS arguments that runs to `--`
//! or the end; several sections may appear. Inside, in order:
//! - `--params-file FILE`: standard ROS 2 parameter YAML. The top-level keys (nested maps are
//!   joined with `/`) name nodes, with `*` matching one name token and `**` any number; every key
//!   matching the node's fully qualified name (e.g. `probmap`, `/probmap`, `/**`, `/ns/probmap`)
//!   has its `ros__parameters` applied, in file order. Nested keys are flattened with dots:
//!   `field: {length: 60.0}` is `field.length`.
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
//! direction (`-p heading_bins:=36.0`) is a type error.

use std::collections::BTreeMap;
use std::f64::consts::{FRAC_PI_3, TAU};
use std::fmt;
use std::path::{Path, PathBuf};

pub use ros2_client::parameters::ParameterValue;
use ros2_client::parameters::{NumericRange, Parameter, ParameterDescriptor, ParameterType};
use thiserror::Error;
use yaml_rust2::parser::{Event, MarkedEventReceiver, Parser};
use yaml_rust2::scanner::{Marker, TScalarStyle};

use crate::association::AssociationSpace;
use crate::error::ConfigError;
use crate::estimator::{EstimatorConfig, EstimatorTuning};
use crate::grid::Grid;
use crate::motion::{MotionKind, MotionParams};
use crate::sensor::SensorParams;

/// The node name when no `-r __node:=NAME` is given.
pub const DEFAULT_NODE_NAME: &str = "probmap";

// ---------------------------------------------------------------------------------------------
// The declaration table

/// An interval of allowed numbers; each end open or closed, infinite ends allowed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lower end.
    pub min: f64,
    /// Whether `min` itself is allowed.
    pub min_inclusive: bool,
    /// Upper end.
    pub max: f64,
    /// Whether `max` itself is allowed.
    pub max_inclusive: bool,
}

impl Range {
    /// Every finite number.
    pub const FINITE: Range = Range::closed(f64::NEG_INFINITY, f64::INFINITY);
    /// `(0, inf)`.
    pub const POSITIVE: Range = Range {
        min: 0.0,
        min_inclusive: false,
        max: f64::INFINITY,
        max_inclusive: false,
    };
    /// `[0, inf)`.
    pub const NON_NEGATIVE: Range = Range::closed(0.0, f64::INFINITY);

    /// `[min, max]` (infinite ends stay open: the value must be finite anyway).
    pub const fn closed(min: f64, max: f64) -> Range {
        Range {
            min,
            min_inclusive: true,
            max,
            max_inclusive: true,
        }
    }

    /// `(min, max]`.
    pub const fn left_open(min: f64, max: f64) -> Range {
        Range {
            min,
            min_inclusive: false,
            max,
            max_inclusive: true,
        }
    }

    /// Whether `v` lies in the interval (NaN never does).
    pub fn contains(&self, v: f64) -> bool {
        let above = if self.min_inclusive {
            v >= self.min
        } else {
            v > self.min
        };
        let below = if self.max_inclusive {
            v <= self.max
        } else {
            v < self.max
        };
        above && below
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.min == f64::NEG_INFINITY && self.max == f64::INFINITY {
            return f.write_str("the finite numbers");
        }
        let lo = if self.min_inclusive && self.min.is_finite() {
            '['
        } else {
            '('
        };
        let hi = if self.max_inclusive && self.max.is_finite() {
            ']'
        } else {
            ')'
        };
        write!(f, "{lo}{}, {}{hi}", num(self.min), num(self.max))
    }
}

/// A number as a user would type it: `-inf`, `inf`, `0.5`, `60`.
fn num(v: f64) -> String {
    if v == f64::INFINITY {
        "inf".into()
    } else if v == f64::NEG_INFINITY {
        "-inf".into()
    } else {
        // Debug keeps the decimal point (60.0), so a double reads as one.
        format!("{v:?}")
    }
}

/// The type, default and allowed values of one parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Spec {
    /// `true` / `false`.
    Bool {
        /// Default value.
        default: bool,
    },
    /// A whole number in `[min, max]`.
    Integer {
        /// Default value.
        default: i64,
        /// Smallest allowed.
        min: i64,
        /// Largest allowed.
        max: i64,
    },
    /// A finite number in `range`; an integer is accepted and converted.
    Double {
        /// Default value.
        default: f64,
        /// Allowed values.
        range: Range,
    },
    /// A non-empty text, one of `allowed` unless that is empty.
    Text {
        /// Default value.
        default: &'static str,
        /// The allowed values; empty = any non-empty text.
        allowed: &'static [&'static str],
    },
}

impl Spec {
    /// The ROS parameter type.
    pub fn parameter_type(&self) -> ParameterType {
        match self {
            Spec::Bool { .. } => ParameterType::Bool,
            Spec::Integer { .. } => ParameterType::Integer,
            Spec::Double { .. } => ParameterType::Double,
            Spec::Text { .. } => ParameterType::String,
        }
    }

    /// The type's name as ROS tools print it.
    pub fn type_name(&self) -> &'static str {
        match self {
            Spec::Bool { .. } => "bool",
            Spec::Integer { .. } => "integer",
            Spec::Double { .. } => "double",
            Spec::Text { .. } => "string",
        }
    }

    /// The default value.
    pub fn default_value(&self) -> ParameterValue {
        match *self {
            Spec::Bool { default } => ParameterValue::Boolean(default),
            Spec::Integer { default, .. } => ParameterValue::Integer(default),
            Spec::Double { default, .. } => ParameterValue::Double(default),
            Spec::Text { default, .. } => ParameterValue::String(default.to_string()),
        }
    }

    /// The allowed values in words: `[1, 720]`, `(0, inf)`, `roboflag | constant_velocity`.
    pub fn allowed(&self) -> String {
        match self {
            Spec::Bool { .. } => "true | false".into(),
            Spec::Integer { min, max, .. } => format!("[{min}, {max}]"),
            Spec::Double { range, .. } => range.to_string(),
            Spec::Text { allowed: [], .. } => "non-empty".into(),
            Spec::Text { allowed, .. } => allowed.join(" | "),
        }
    }
}

/// One declared parameter: its name, type with default and allowed values, unit and meaning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Declaration {
    /// Full name, dots for nesting (`field.length`).
    pub name: &'static str,
    /// Type, default, allowed values.
    pub spec: Spec,
    /// Unit (`m`, `s`, `1/s`, ...), empty if none.
    pub unit: &'static str,
    /// What it means, one sentence.
    pub description: &'static str,
}

const fn double(
    name: &'static str,
    default: f64,
    range: Range,
    unit: &'static str,
    description: &'static str,
) -> Declaration {
    Declaration {
        name,
        spec: Spec::Double { default, range },
        unit,
        description,
    }
}

const fn integer(
    name: &'static str,
    default: i64,
    (min, max): (i64, i64),
    description: &'static str,
) -> Declaration {
    Declaration {
        name,
        spec: Spec::Integer { default, min, max },
        unit: "",
        description,
    }
}

const fn boolean(name: &'static str, default: bool, description: &'static str) -> Declaration {
    Declaration {
        name,
        spec: Spec::Bool { default },
        unit: "",
        description,
    }
}

const fn text(
    name: &'static str,
    default: &'static str,
    allowed: &'static [&'static str],
    description: &'static str,
) -> Declaration {
    Declaration {
        name,
        spec: Spec::Text { default, allowed },
        unit: "",
        description,
    }
}

/// Values of `motion.model`.
pub const MOTION_MODELS: &[&str] = &["roboflag", "constant_velocity"];
/// Values of `association.space`.
pub const ASSOCIATION_SPACES: &[&str] = &["xyt", "xy"];
/// Values of `input_qos`.
pub const INPUT_QOS: &[&str] = &["best_effort", "reliable"];

/// Every declared parameter, in docs/INTERFACE.md order, then the additions beyond it (`coarse.*`).
/// Defaults are the paper's simulation (docs/INTERFACE.md), for `sensor.*` [`SensorParams::default`]
/// and for `coarse.*` [`EstimatorTuning::default`].
pub const PARAMETERS: &[Declaration] = &[
    text(
        "frame_id",
        "map",
        &[],
        "Map frame: of the outputs, of map-frame scans and of the pose",
    ),
    text(
        "base_frame",
        "base_link",
        &[],
        "Vehicle frame: scans in it are transformed by the pose at their stamp",
    ),
    double(
        "dt",
        0.5,
        Range::POSITIVE,
        "s",
        "Prediction step; the maps are published after each",
    ),
    double(
        "field.length",
        60.0,
        Range::POSITIVE,
        "m",
        "Field extent along x",
    ),
    double(
        "field.width",
        40.0,
        Range::POSITIVE,
        "m",
        "Field extent along y",
    ),
    double(
        "field.origin_x",
        -30.0,
        Range::FINITE,
        "m",
        "x of the field's lower-left corner",
    ),
    double(
        "field.origin_y",
        -20.0,
        Range::FINITE,
        "m",
        "y of the field's lower-left corner",
    ),
    double(
        "resolution",
        1.0,
        Range::POSITIVE,
        "m",
        "Cell side; field.length and field.width must be whole multiples of it",
    ),
    integer("heading_bins", 36, (1, 3600), "Heading bins over [0, 2*pi)"),
    integer(
        "obstacle_count",
        8,
        (1, 100_000),
        "l, the number of obstacles in the field",
    ),
    text(
        "motion.model",
        "roboflag",
        MOTION_MODELS,
        "A-priori obstacle motion: the paper's RoboFlag model or constant velocity",
    ),
    double(
        "motion.speed",
        5.0,
        Range::NON_NEGATIVE,
        "m/s",
        "Obstacle speed v_m",
    ),
    double(
        "motion.switch_rate",
        1.6,
        Range::NON_NEGATIVE,
        "1/s",
        "Retargeting rate lambda of the Poisson process",
    ),
    double(
        "motion.position_noise",
        0.0,
        Range::NON_NEGATIVE,
        "m/sqrt(s)",
        "Extra position diffusion: standard deviation after one second",
    ),
    double(
        "motion.heading_noise",
        0.0,
        Range::NON_NEGATIVE,
        "rad/sqrt(s)",
        "Extra heading diffusion (the random walk of constant_velocity)",
    ),
    double(
        "sensor.range",
        10.0,
        Range::POSITIVE,
        "m",
        "Sensor cone radius R_s",
    ),
    double(
        "sensor.angle",
        FRAC_PI_3,
        Range::left_open(0.0, TAU),
        "rad",
        "Sensor cone full aperture Omega_r",
    ),
    double(
        "sensor.sigma_xy",
        0.5,
        Range::POSITIVE,
        "m",
        "Standard deviation of a detection's position",
    ),
    double(
        "sensor.sigma_theta",
        0.2,
        Range::POSITIVE,
        "rad",
        "Standard deviation of a detection's heading (wrapped normal)",
    ),
    double(
        "sensor.detection_probability",
        0.9,
        Range::left_open(0.0, 1.0),
        "",
        "P_d, the probability that an obstacle inside the cone is detected",
    ),
    text(
        "association.space",
        "xyt",
        ASSOCIATION_SPACES,
        "Where p_i is integrated: full state (threshold 1/(2*pi*|R|)) or x, y (1/|R|)",
    ),
    integer(
        "association.confirm_new_after",
        1,
        (1, 1000),
        "Detections a new obstacle needs before it is confirmed (1 = at once, the paper)",
    ),
    boolean(
        "negative_information",
        true,
        "Whether a scan that misses an obstacle lowers its mass inside the cone",
    ),
    double(
        "obstacle_radius",
        0.0,
        Range::NON_NEGATIVE,
        "m",
        "Footprint radius for the map (0 = obstacle centres only)",
    ),
    double(
        "max_scan_age",
        1.0,
        Range::NON_NEGATIVE,
        "s",
        "How much older than the beliefs a scan may be and still be applied",
    ),
    text(
        "input_qos",
        "best_effort",
        INPUT_QOS,
        "Reliability of the pose and detections subscriptions (keep-last 10)",
    ),
    boolean(
        "use_sim_time",
        false,
        "Take time from /clock (rosgraph_msgs/Clock) instead of the system",
    ),
    boolean(
        "publish.raw",
        true,
        "Publish probability_map_raw and beliefs_raw (Float32MultiArray)",
    ),
    boolean(
        "publish.belief_grids",
        true,
        "Publish beliefs/obstacle_<i> (one OccupancyGrid per obstacle)",
    ),
    // Beyond docs/INTERFACE.md: the estimator's coarse level (`EstimatorTuning`).
    double(
        "coarse.cell",
        1.0,
        Range::NON_NEGATIVE,
        "m",
        "Cell side of the coarse level spread beliefs are held at (0 = none; none either when \
         it is under two field cells)",
    ),
    integer(
        "coarse.heading_bins",
        36,
        (4, 3600),
        "Fewest heading bins of the coarse level (heading_bins pooled by a divisor)",
    ),
    double(
        "coarse.spread",
        2.0,
        Range::closed(0.5, f64::INFINITY),
        "coarse cells",
        "Position spread (standard deviation, narrower axis) from which a belief is coarse",
    ),
];

/// The declaration of `name`, if it is declared.
pub fn declaration(name: &str) -> Option<&'static Declaration> {
    PARAMETERS.iter().find(|d| d.name == name)
}

// ---------------------------------------------------------------------------------------------
// Errors

/// A command line or parameter the node cannot start with. Display is one line naming the
/// parameter or argument.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    /// A parameter that is not declared.
    #[error("Unknown parameter {name}{}", suggestion(.name))]
    Unknown {
        /// The name given.
        name: String,
    },
    /// A value of the wrong type.
    #[error("Parameter {name} must be {expected}, got {got}")]
    WrongType {
        /// The parameter.
        name: &'static str,
        /// `a double`, `an integer`, ...
        expected: &'static str,
        /// The value given, with its type.
        got: String,
    },
    /// A number outside its allowed range, or not finite.
    #[error("Parameter {name} = {value} is outside {allowed}")]
    OutOfRange {
        /// The parameter.
        name: &'static str,
        /// The value given.
        value: String,
        /// The allowed values.
        allowed: String,
    },
    /// A text that is not one of the allowed values.
    #[error("Parameter {name} = {value:?} is not one of {allowed}")]
    NotAllowed {
        /// The parameter.
        name: &'static str,
        /// The value given.
        value: String,
        /// The allowed values.
        allowed: String,
    },
    /// The estimator refused the combination (e.g. a field not tiled by the resolution).
    #[error(transparent)]
    Estimator(#[from] ConfigError),
    /// A malformed or unsupported command-line argument.
    #[error("Bad argument {arg}: {reason}")]
    Argument {
        /// The argument (or option) at fault.
        arg: String,
        /// What is wrong.
        reason: String,
    },
    /// A params file that cannot be read or is not parameter YAML.
    #[error("Params file {}: {reason}", .path.display())]
    ParamsFile {
        /// The file.
        path: PathBuf,
        /// What is wrong (with the line, where known).
        reason: String,
    },
}

/// ` (did you mean field.length?)` for a name close to a declared one, else nothing.
fn suggestion(name: &str) -> String {
    PARAMETERS
        .iter()
        .map(|d| (edit_distance(name, d.name), d.name))
        .filter(|(dist, _)| *dist <= 3)
        .min()
        .map(|(_, n)| format!(" (did you mean {n}?)"))
        .unwrap_or_else(|| " (probmap_node --help lists the parameters)".into())
}

/// Levenshtein distance, for suggestions.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

fn arg_error(arg: &str, reason: impl Into<String>) -> ParamError {
    ParamError::Argument {
        arg: arg.to_string(),
        reason: reason.into(),
    }
}

/// A value with its type, as an error message shows it: `string "abc"`, `double 0.5`.
fn describe_value(v: &ParameterValue) -> String {
    match v {
        ParameterValue::NotSet => "no value".into(),
        ParameterValue::Boolean(b) => format!("bool {b}"),
        ParameterValue::Integer(i) => format!("integer {i}"),
        ParameterValue::Double(d) => format!("double {}", num(*d)),
        ParameterValue::String(s) => format!("string {s:?}"),
        ParameterValue::ByteArray(a) => format!("byte array of {}", a.len()),
        ParameterValue::BooleanArray(a) => format!("bool array {a:?}"),
        ParameterValue::IntegerArray(a) => format!("integer array {a:?}"),
        ParameterValue::DoubleArray(a) => format!("double array {a:?}"),
        ParameterValue::StringArray(a) => format!("string array {a:?}"),
    }
}

/// Checks `value` against the declaration of `name` and returns it in its declared type (an
/// integer given for a double becomes a double). This is the one validation, used at start and
/// for sets through the parameter services.
pub fn check_value(name: &str, value: &ParameterValue) -> Result<ParameterValue, ParamError> {
    let decl = declaration(name).ok_or_else(|| ParamError::Unknown {
        name: name.to_string(),
    })?;
    let name = decl.name;
    let wrong = |expected| ParamError::WrongType {
        name,
        expected,
        got: describe_value(value),
    };
    match (decl.spec, value) {
        (Spec::Bool { .. }, ParameterValue::Boolean(_)) => Ok(value.clone()),
        (Spec::Bool { .. }, _) => Err(wrong("a bool (true or false)")),
        (Spec::Integer { min, max, .. }, ParameterValue::Integer(i)) => {
            if (min..=max).contains(i) {
                Ok(value.clone())
            } else {
                Err(ParamError::OutOfRange {
                    name,
                    value: i.to_string(),
                    allowed: decl.spec.allowed(),
                })
            }
        }
        (Spec::Integer { .. }, _) => Err(wrong("an integer")),
        (Spec::Double { range, .. }, ParameterValue::Double(_) | ParameterValue::Integer(_)) => {
            let v = match *value {
                ParameterValue::Double(d) => d,
                ParameterValue::Integer(i) => i as f64,
                _ => unreachable!("matched above"),
            };
            if v.is_finite() && range.contains(v) {
                Ok(ParameterValue::Double(v))
            } else {
                Err(ParamError::OutOfRange {
                    name,
                    value: num(v),
                    allowed: range.to_string(),
                })
            }
        }
        (Spec::Double { .. }, _) => Err(wrong("a double")),
        (Spec::Text { allowed, .. }, ParameterValue::String(s)) => {
            if (allowed.is_empty() && !s.is_empty()) || allowed.contains(&s.as_str()) {
                Ok(value.clone())
            } else {
                Err(ParamError::NotAllowed {
                    name,
                    value: s.clone(),
                    allowed: decl.spec.allowed(),
                })
            }
        }
        (Spec::Text { .. }, _) => Err(wrong("a string")),
    }
}

// ---------------------------------------------------------------------------------------------
// The result: what the node runs with

/// Reliability of the input subscriptions (`input_qos`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputQos {
    /// Best effort, keep-last 10: matches reliable and sensor-data publishers alike.
    BestEffort,
    /// Reliable, keep-last 10: matches reliable publishers only.
    Reliable,
}

/// A log severity, as `--log-level` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum LogLevel {
    /// Everything.
    Debug,
    /// Normal operation (the default).
    Info,
    /// Something may be wrong.
    Warn,
    /// Something is wrong.
    Error,
    /// The node cannot go on.
    Fatal,
}

impl LogLevel {
    fn parse(s: &str) -> Option<LogLevel> {
        match s.to_ascii_lowercase().as_str() {
            "debug" => Some(LogLevel::Debug),
            "info" => Some(LogLevel::Info),
            "warn" | "warning" => Some(LogLevel::Warn),
            "error" => Some(LogLevel::Error),
            "fatal" => Some(LogLevel::Fatal),
            _ => None,
        }
    }
}

/// The logging switches of the command line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogSettings {
    /// `--log-level LEVEL` (or `--log-level probmap:=LEVEL`); default info.
    pub level: LogLevel,
    /// Publish log lines on `/rosout` (`--disable-rosout-logs` turns off).
    pub rosout: bool,
    /// Print log lines on stdout/stderr (`--disable-stdout-logs` turns off).
    pub stdout: bool,
}

impl Default for LogSettings {
    fn default() -> Self {
        LogSettings {
            level: LogLevel::Info,
            rosout: true,
            stdout: true,
        }
    }
}

/// A name remap rule `-r [NODE:]FROM:=TO`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Remap {
    /// Only for the node of this name (`NODE:` prefix), else for every node.
    pub node: Option<String>,
    /// The name to replace, as given.
    pub from: String,
    /// Its replacement, as given.
    pub to: String,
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
    /// Input subscriptions' reliability (`input_qos`).
    pub input_qos: InputQos,
    /// Time from `/clock` (`use_sim_time`).
    pub use_sim_time: bool,
    /// Publish the Float32MultiArray topics (`publish.raw`).
    pub publish_raw: bool,
    /// Publish one OccupancyGrid per obstacle (`publish.belief_grids`).
    pub publish_belief_grids: bool,
    /// Logging switches.
    pub log: LogSettings,
    /// Things worth a WARN at start that are not errors (a params file with no entry for this
    /// node).
    pub warnings: Vec<String>,
    /// Every declared parameter's value, in [`PARAMETERS`] order.
    values: Vec<(&'static str, ParameterValue)>,
}

/// What the command line asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum Invocation {
    /// Run the node with these parameters.
    Run(Box<NodeParams>),
    /// Print [`help_text`] and exit.
    Help,
}

impl NodeParams {
    /// Parses the command line (without the program name) and checks every parameter.
    pub fn from_args<I, S>(args: I) -> Result<Invocation, ParamError>
    where
        I: IntoIterator<Item = S>,
        S: AsRef<str>,
    {
        let args: Vec<String> = args.into_iter().map(|a| a.as_ref().to_string()).collect();
        let parsed = parse_args(&args)?;
        if parsed.help {
            return Ok(Invocation::Help);
        }
        let mut warnings = Vec::new();
        // Values per parameter; later sources override earlier ones.
        let mut given: BTreeMap<String, ParameterValue> = BTreeMap::new();
        let fqn = fully_qualified(&parsed.namespace, &parsed.node_name);
        for source in &parsed.sources {
            match source {
                Source::File(path) => {
                    let entries = read_params_file(path)?;
                    let mut matched = false;
                    for entry in entries {
                        if node_pattern_matches(&entry.pattern, &fqn) {
                            matched = true;
                            for (name, value) in entry.params {
                                given.insert(name, value);
                            }
                        }
                    }
                    if !matched {
                        warnings.push(format!(
                            "Params file {} has no entry for node {fqn}: nothing taken from it",
                            path.display()
                        ));
                    }
                }
                Source::Param { node, name, value } => {
                    if node.as_deref().is_none_or(|n| n == parsed.node_name) {
                        given.insert(name.clone(), value.clone());
                    }
                }
            }
        }
        Self::from_values(parsed, given, warnings).map(|p| Invocation::Run(Box::new(p)))
    }

    /// The defaults of every parameter, node `probmap` in `/`: what an empty command line gives.
    pub fn defaults() -> NodeParams {
        match Self::from_args(std::iter::empty::<&str>()) {
            Ok(Invocation::Run(p)) => *p,
            other => unreachable!("the defaults are valid, got {other:?}"),
        }
    }

    fn from_values(
        parsed: ParsedArgs,
        given: BTreeMap<String, ParameterValue>,
        warnings: Vec<String>,
    ) -> Result<NodeParams, ParamError> {
        // Unknown names first, so that a typo is reported as such and not as a missing value.
        let mut checked: BTreeMap<&'static str, ParameterValue> = BTreeMap::new();
        for (name, value) in &given {
            let v = check_value(name, value)?;
            let decl = declaration(name).expect("check_value accepted it");
            checked.insert(decl.name, v);
        }
        let values: Vec<(&'static str, ParameterValue)> = PARAMETERS
            .iter()
            .map(|d| {
                let v = checked
                    .remove(d.name)
                    .unwrap_or_else(|| d.spec.default_value());
                (d.name, v)
            })
            .collect();
        let get = Getter(&values);

        let grid = Grid::new(
            get.f64("field.length"),
            get.f64("field.width"),
            get.f64("field.origin_x"),
            get.f64("field.origin_y"),
            get.f64("resolution"),
            get.i64("heading_bins") as usize,
        )?;
        let motion = MotionParams {
            model: match get.str("motion.model") {
                "constant_velocity" => MotionKind::ConstantVelocity,
                _ => MotionKind::RoboFlag,
            },
            speed: get.f64("motion.speed"),
            switch_rate: get.f64("motion.switch_rate"),
            position_noise: get.f64("motion.position_noise"),
            heading_noise: get.f64("motion.heading_noise"),
        };
        let sensor = SensorParams {
            range: get.f64("sensor.range"),
            angle: get.f64("sensor.angle"),
            sigma_xy: get.f64("sensor.sigma_xy"),
            sigma_theta: get.f64("sensor.sigma_theta"),
            detection_probability: get.f64("sensor.detection_probability"),
        };
        let tuning = EstimatorTuning {
            coarse_cell: get.f64("coarse.cell"),
            coarse_heading_bins: get.i64("coarse.heading_bins") as usize,
            coarsen_spread: get.f64("coarse.spread"),
            ..EstimatorTuning::default()
        };
        tuning.validate()?;
        let estimator = EstimatorConfig {
            grid,
            obstacle_count: get.i64("obstacle_count") as usize,
            dt: get.f64("dt"),
            motion,
            sensor,
            association_space: match get.str("association.space") {
                "xy" => AssociationSpace::Xy,
                _ => AssociationSpace::Xyt,
            },
            confirm_new_after: get.i64("association.confirm_new_after") as usize,
            negative_information: get.bool("negative_information"),
            obstacle_radius: get.f64("obstacle_radius"),
            max_scan_age: get.f64("max_scan_age"),
            tuning,
        };
        Ok(NodeParams {
            estimator,
            tuning,
            frame_id: get.str("frame_id").to_string(),
            base_frame: get.str("base_frame").to_string(),
            input_qos: match get.str("input_qos") {
                "reliable" => InputQos::Reliable,
                _ => InputQos::BestEffort,
            },
            use_sim_time: get.bool("use_sim_time"),
            publish_raw: get.bool("publish.raw"),
            publish_belief_grids: get.bool("publish.belief_grids"),
            node_name: parsed.node_name,
            namespace: parsed.namespace,
            remaps: parsed.remaps,
            log: parsed.log,
            warnings,
            values,
        })
    }

    /// The value of a declared parameter (`None` for an undeclared name).
    pub fn value(&self, name: &str) -> Option<&ParameterValue> {
        self.values.iter().find(|(n, _)| *n == name).map(|(_, v)| v)
    }

    /// Every declared parameter with its value, as ros2-client declares them
    /// (`NodeOptions::declare_parameter`) and serves them.
    pub fn ros_parameters(&self) -> Vec<Parameter> {
        self.values
            .iter()
            .map(|(name, value)| Parameter {
                name: name.to_string(),
                value: value.clone(),
            })
            .collect()
    }

    /// The node's fully qualified name, e.g. `/probmap` or `/robot1/probmap`.
    pub fn fully_qualified_name(&self) -> String {
        fully_qualified(&self.namespace, &self.node_name)
    }

    /// The fully qualified name of topic or service `name` for this node: a relative name is
    /// put in the node's namespace, `~` stands for the node's own name, and the first matching
    /// remap rule (compared after the same expansion) replaces it.
    pub fn resolve_name(&self, name: &str) -> String {
        let expanded = expand_name(name, &self.namespace, &self.node_name);
        for rule in &self.remaps {
            if rule.node.as_deref().is_some_and(|n| n != self.node_name) {
                continue;
            }
            if expand_name(&rule.from, &self.namespace, &self.node_name) == expanded {
                return expand_name(&rule.to, &self.namespace, &self.node_name);
            }
        }
        expanded
    }
}

/// Reads the checked values by name; the table guarantees each name and type.
struct Getter<'a>(&'a [(&'static str, ParameterValue)]);

impl Getter<'_> {
    fn get(&self, name: &str) -> &ParameterValue {
        &self
            .0
            .iter()
            .find(|(n, _)| *n == name)
            .unwrap_or_else(|| panic!("{name} is not in PARAMETERS"))
            .1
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
    fn bool(&self, name: &str) -> bool {
        match self.get(name) {
            ParameterValue::Boolean(b) => *b,
            other => panic!("{name} is declared bool, holds {other:?}"),
        }
    }
    fn str(&self, name: &str) -> &str {
        match self.get(name) {
            ParameterValue::String(s) => s,
            other => panic!("{name} is declared string, holds {other:?}"),
        }
    }
}

/// The descriptors of every declared parameter for the `describe_parameters` service: type,
/// description with unit, allowed values and range. All are read-only: the node reads its
/// parameters at start.
pub fn descriptors() -> Vec<ParameterDescriptor> {
    PARAMETERS
        .iter()
        .map(|d| {
            let range = match d.spec {
                Spec::Integer { min, max, .. } => NumericRange::IntegerRange {
                    from_value: min,
                    to_value: max,
                    step: 1,
                },
                Spec::Double { range, .. } => NumericRange::FloatingPointRange {
                    from_value: range.min.max(f64::MIN),
                    to_value: range.max.min(f64::MAX),
                    step: 0.0,
                },
                _ => NumericRange::NotSpecified,
            };
            ParameterDescriptor {
                name: d.name.to_string(),
                param_type: d.spec.parameter_type(),
                description: if d.unit.is_empty() {
                    d.description.to_string()
                } else {
                    format!("{} ({})", d.description, d.unit)
                },
                additional_constraints: format!("allowed: {}", d.spec.allowed()),
                read_only: true,
                dynamic_typing: false,
                range,
            }
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// --help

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

// ---------------------------------------------------------------------------------------------
// The command line

/// A source of parameter values, in command-line order.
#[derive(Debug, Clone, PartialEq)]
enum Source {
    File(PathBuf),
    Param {
        node: Option<String>,
        name: String,
        value: ParameterValue,
    },
}

#[derive(Debug, Clone, PartialEq)]
struct ParsedArgs {
    help: bool,
    node_name: String,
    namespace: String,
    remaps: Vec<Remap>,
    sources: Vec<Source>,
    log: LogSettings,
}

fn parse_args(args: &[String]) -> Result<ParsedArgs, ParamError> {
    let mut parsed = ParsedArgs {
        help: false,
        node_name: DEFAULT_NODE_NAME.to_string(),
        namespace: "/".to_string(),
        remaps: Vec::new(),
        sources: Vec::new(),
        log: LogSettings::default(),
    };
    let mut in_ros = false;
    let mut it = args.iter();
    while let Some(arg) = it.next() {
        if !in_ros {
            match arg.as_str() {
                "--ros-args" => in_ros = true,
                "-h" | "--help" => parsed.help = true,
                _ => return Err(arg_error(
                    arg,
                    "probmap_node takes no arguments of its own; ROS arguments go after --ros-args",
                )),
            }
            continue;
        }
        let mut operand = |what: &str| {
            it.next()
                .cloned()
                .ok_or_else(|| arg_error(arg, format!("needs {what}")))
        };
        match arg.as_str() {
            "--" => in_ros = false,
            "--ros-args" => {}
            "-h" | "--help" => parsed.help = true,
            "--params-file" => {
                parsed.sources.push(Source::File(operand("a file")?.into()));
            }
            "-p" | "--param" => {
                let rule = operand("NAME:=VALUE")?;
                let (node, name, value) = split_rule(&rule)
                    .ok_or_else(|| arg_error(&rule, "a parameter is given as NAME:=VALUE"))?;
                let value = parse_value_text(&value).map_err(|reason| ParamError::Argument {
                    arg: format!("-p {rule}"),
                    reason,
                })?;
                parsed.sources.push(Source::Param { node, name, value });
            }
            "-r" | "--remap" => {
                let rule = operand("FROM:=TO")?;
                let (node, from, to) = split_rule(&rule)
                    .ok_or_else(|| arg_error(&rule, "a remap is given as FROM:=TO"))?;
                // A `NODE:__node:=` rule for another node of the process is not ours; a prefixed
                // topic rule is kept and matched against the final name in `resolve_name`.
                let special = from.starts_with("__");
                if special && node.as_deref().is_some_and(|n| n != DEFAULT_NODE_NAME) {
                    continue;
                }
                match from.as_str() {
                    "__node" | "__name" => {
                        if !valid_token(&to) {
                            return Err(arg_error(
                                &format!("-r {rule}"),
                                "a node name is letters, digits and _, not starting with a digit",
                            ));
                        }
                        parsed.node_name = to;
                    }
                    "__ns" => {
                        if !valid_namespace(&to) {
                            return Err(arg_error(
                                &format!("-r {rule}"),
                                "a namespace is absolute (/NS), its tokens letters, digits and _",
                            ));
                        }
                        parsed.namespace = if to.len() > 1 {
                            to.trim_end_matches('/').to_string()
                        } else {
                            to
                        };
                    }
                    _ if from.starts_with("__") => {
                        return Err(arg_error(&format!("-r {rule}"), "unknown special remap"));
                    }
                    _ => {
                        for n in [&from, &to] {
                            if !valid_name(n) {
                                return Err(arg_error(
                                    &format!("-r {rule}"),
                                    format!("{n:?} is not a valid topic name"),
                                ));
                            }
                        }
                        parsed.remaps.push(Remap { node, from, to });
                    }
                }
            }
            "--log-level" => {
                let level = operand("a level (debug, info, warn, error, fatal)")?;
                // `LOGGER:=LEVEL` sets one logger; only ours is ours to honour.
                let text = match level.split_once(":=") {
                    Some((_, l)) => l.to_string(),
                    None => level.clone(),
                };
                parsed.log.level = LogLevel::parse(&text).ok_or_else(|| {
                    arg_error(
                        &format!("--log-level {level}"),
                        "the level is one of debug, info, warn, error, fatal",
                    )
                })?;
            }
            "--enable-rosout-logs" => parsed.log.rosout = true,
            "--disable-rosout-logs" => parsed.log.rosout = false,
            "--enable-stdout-logs" => parsed.log.stdout = true,
            "--disable-stdout-logs" => parsed.log.stdout = false,
            "--enable-external-lib-logs" | "--disable-external-lib-logs" => {}
            "-e" | "--enclave" => {
                return Err(arg_error(
                    arg,
                    "DDS security enclaves are not supported by this node",
                ))
            }
            "--log-config-file" => {
                return Err(arg_error(
                    arg,
                    "log configuration files are not supported; use --log-level",
                ))
            }
            other => return Err(arg_error(other, "not a ROS argument this node knows")),
        }
    }
    Ok(parsed)
}

/// Splits `[NODE:]FROM:=TO` into its parts; `None` without `:=` or with an empty name.
fn split_rule(rule: &str) -> Option<(Option<String>, String, String)> {
    let (lhs, rhs) = rule.split_once(":=")?;
    let (node, name) = match lhs.split_once(':') {
        Some((node, name)) => (Some(node.to_string()), name),
        None => (None, lhs),
    };
    if name.is_empty() {
        return None;
    }
    Some((node, name.to_string(), rhs.to_string()))
}

/// A name token: `[A-Za-z_][A-Za-z0-9_]*`.
fn valid_token(s: &str) -> bool {
    let mut chars = s.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

fn valid_namespace(s: &str) -> bool {
    s == "/"
        || s.strip_prefix('/')
            .is_some_and(|rest| rest.trim_end_matches('/').split('/').all(valid_token))
}

/// A topic name: tokens separated by `/`, optionally absolute or starting with `~`.
fn valid_name(s: &str) -> bool {
    let rest = s
        .strip_prefix("~/")
        .or_else(|| s.strip_prefix('/'))
        .unwrap_or(s);
    s == "~" || (!rest.is_empty() && rest.split('/').all(valid_token))
}

fn fully_qualified(namespace: &str, name: &str) -> String {
    if namespace == "/" {
        format!("/{name}")
    } else {
        format!("{namespace}/{name}")
    }
}

/// The fully qualified form of topic `name` in `namespace` for node `node`.
fn expand_name(name: &str, namespace: &str, node: &str) -> String {
    if name.starts_with('/') {
        name.to_string()
    } else if let Some(rest) = name.strip_prefix('~') {
        format!("{}{rest}", fully_qualified(namespace, node))
    } else {
        fully_qualified(namespace, name)
    }
}

/// Whether params-file key `pattern` (tokens joined with `/`, `*` = one token, `**` = any
/// number) names the node `fqn`.
fn node_pattern_matches(pattern: &str, fqn: &str) -> bool {
    fn matches(pat: &[&str], name: &[&str]) -> bool {
        match pat.split_first() {
            None => name.is_empty(),
            Some((&"**", rest)) => (0..=name.len()).any(|k| matches(rest, &name[k..])),
            Some((&p, rest)) => {
                !name.is_empty() && (p == "*" || p == name[0]) && matches(rest, &name[1..])
            }
        }
    }
    let pat: Vec<&str> = pattern.split('/').filter(|t| !t.is_empty()).collect();
    let name: Vec<&str> = fqn.split('/').filter(|t| !t.is_empty()).collect();
    matches(&pat, &name)
}

// ---------------------------------------------------------------------------------------------
// YAML

/// A YAML node with the scalar style kept (quoted scalars are strings, as in rcl).
#[derive(Debug, Clone, PartialEq)]
enum Yaml {
    Scalar {
        text: String,
        quoted: bool,
        string_tag: bool,
        line: usize,
    },
    Seq(Vec<Yaml>, usize),
    Map(Vec<(Yaml, Yaml)>, usize),
}

impl Yaml {
    fn line(&self) -> usize {
        match self {
            Yaml::Scalar { line, .. } | Yaml::Seq(_, line) | Yaml::Map(_, line) => *line,
        }
    }
}

/// Builds [`Yaml`] trees from parser events.
#[derive(Default)]
struct Builder {
    stack: Vec<Yaml>,
    docs: Vec<Yaml>,
    error: Option<String>,
}

impl Builder {
    fn push(&mut self, node: Yaml) {
        match self.stack.last_mut() {
            Some(Yaml::Seq(items, _)) => items.push(node),
            Some(Yaml::Map(pairs, _)) => match pairs.last_mut() {
                // A pair whose value is still missing gets this node as its value.
                Some((_, v @ Yaml::Scalar { .. })) if is_placeholder(v) => *v = node,
                _ => pairs.push((node, placeholder())),
            },
            _ => self.docs.push(node),
        }
    }
}

fn placeholder() -> Yaml {
    Yaml::Scalar {
        text: String::new(),
        quoted: false,
        string_tag: false,
        line: usize::MAX,
    }
}

fn is_placeholder(y: &Yaml) -> bool {
    matches!(
        y,
        Yaml::Scalar {
            line: usize::MAX,
            ..
        }
    )
}

impl MarkedEventReceiver for Builder {
    fn on_event(&mut self, ev: Event, mark: Marker) {
        let line = mark.line();
        match ev {
            Event::Scalar(text, style, _, tag) => {
                let quoted = matches!(
                    style,
                    TScalarStyle::SingleQuoted | TScalarStyle::DoubleQuoted
                );
                let string_tag =
                    tag.is_some_and(|t| t.suffix == "str" || t.suffix.ends_with(":str"));
                self.push(Yaml::Scalar {
                    text,
                    quoted,
                    string_tag,
                    line,
                });
            }
            Event::SequenceStart(..) => self.stack.push(Yaml::Seq(Vec::new(), line)),
            Event::MappingStart(..) => self.stack.push(Yaml::Map(Vec::new(), line)),
            Event::SequenceEnd | Event::MappingEnd => {
                if let Some(done) = self.stack.pop() {
                    self.push(done);
                }
            }
            Event::Alias(_) => {
                self.error
                    .get_or_insert_with(|| format!("YAML aliases are not supported (line {line})"));
            }
            _ => {}
        }
    }
}

fn parse_yaml(text: &str) -> Result<Vec<Yaml>, String> {
    let mut builder = Builder::default();
    Parser::new_from_str(text)
        .load(&mut builder, true)
        .map_err(|e| e.to_string())?;
    match builder.error {
        Some(e) => Err(e),
        None => Ok(builder.docs),
    }
}

/// The ROS type of a plain YAML scalar, as rcl's parameter parser decides it: the YAML 1.1
/// booleans (`true`, `yes`, `on`, `y` and their `False`/`NO` forms), then an integer (decimal
/// or `0x` hex), then a double (including `.inf`, `-.inf`, `.nan`), else a string. Quoted or
/// `!!str`-tagged scalars are always strings.
pub fn yaml_scalar(text: &str, quoted: bool) -> ParameterValue {
    if quoted {
        return ParameterValue::String(text.to_string());
    }
    const TRUE: &[&str] = &[
        "y", "Y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON",
    ];
    const FALSE: &[&str] = &[
        "n", "N", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF",
    ];
    if TRUE.contains(&text) {
        return ParameterValue::Boolean(true);
    }
    if FALSE.contains(&text) {
        return ParameterValue::Boolean(false);
    }
    if let Some(i) = parse_int(text) {
        return ParameterValue::Integer(i);
    }
    let special = match text {
        ".nan" | ".NaN" | ".NAN" => Some(f64::NAN),
        ".inf" | ".Inf" | ".INF" | "+.inf" | "+.Inf" | "+.INF" => Some(f64::INFINITY),
        "-.inf" | "-.Inf" | "-.INF" => Some(f64::NEG_INFINITY),
        _ => None,
    };
    if let Some(d) = special {
        return ParameterValue::Double(d);
    }
    // Rust's float syntax is strtod's without hex floats and with "inf"/"nan" words, which
    // strtod also takes; a trailing `.` (`1.`) is valid in both.
    if text.bytes().any(|b| b.is_ascii_digit()) || text.eq_ignore_ascii_case("inf") {
        if let Ok(d) = text.parse::<f64>() {
            return ParameterValue::Double(d);
        }
    }
    ParameterValue::String(text.to_string())
}

fn parse_int(text: &str) -> Option<i64> {
    let (neg, body) = match text.as_bytes().first()? {
        b'-' => (true, &text[1..]),
        b'+' => (false, &text[1..]),
        _ => (false, text),
    };
    let magnitude = if let Some(hex) = body.strip_prefix("0x").or_else(|| body.strip_prefix("0X")) {
        i128::from_str_radix(hex, 16).ok()?
    } else if !body.is_empty() && body.bytes().all(|b| b.is_ascii_digit()) {
        body.parse::<i128>().ok()?
    } else {
        return None;
    };
    i64::try_from(if neg { -magnitude } else { magnitude }).ok()
}

/// A YAML value (scalar or flat sequence of one scalar type) as a parameter value.
fn yaml_to_value(y: &Yaml) -> Result<ParameterValue, String> {
    match y {
        Yaml::Scalar {
            text,
            quoted,
            string_tag,
            line,
        } => {
            if text.is_empty() && !quoted {
                return Err(format!("no value (line {})", line));
            }
            Ok(yaml_scalar(text, *quoted || *string_tag))
        }
        Yaml::Seq(items, line) => {
            let values = items
                .iter()
                .map(yaml_to_value)
                .collect::<Result<Vec<_>, _>>()?;
            let mixed = || format!("a list mixes types (line {})", line);
            if values.is_empty() {
                return Err(format!("an empty list has no type (line {})", line));
            }
            macro_rules! all {
                ($variant:ident) => {
                    values
                        .iter()
                        .map(|v| match v {
                            ParameterValue::$variant(x) => Ok(x.clone()),
                            _ => Err(mixed()),
                        })
                        .collect::<Result<Vec<_>, _>>()
                };
            }
            Ok(match &values[0] {
                ParameterValue::Boolean(_) => ParameterValue::BooleanArray(all!(Boolean)?),
                ParameterValue::Integer(_) => ParameterValue::IntegerArray(all!(Integer)?),
                ParameterValue::Double(_) => ParameterValue::DoubleArray(all!(Double)?),
                ParameterValue::String(_) => ParameterValue::StringArray(all!(String)?),
                _ => return Err(format!("lists of lists are not parameters (line {})", line)),
            })
        }
        Yaml::Map(_, line) => Err(format!("a map is not a parameter value (line {})", line)),
    }
}

/// The value text of `-p NAME:=VALUE`, typed as YAML.
fn parse_value_text(text: &str) -> Result<ParameterValue, String> {
    if text.is_empty() {
        return Err("the value is empty".into());
    }
    let docs = parse_yaml(text)?;
    match docs.as_slice() {
        [one] => yaml_to_value(one),
        _ => Err("the value is not one YAML value".into()),
    }
}

/// One `<node pattern>: ros__parameters: {...}` entry of a params file.
#[derive(Debug, Clone, PartialEq)]
struct FileEntry {
    pattern: String,
    params: Vec<(String, ParameterValue)>,
}

fn read_params_file(path: &Path) -> Result<Vec<FileEntry>, ParamError> {
    let file_error = |reason: String| ParamError::ParamsFile {
        path: path.to_path_buf(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| file_error(e.to_string()))?;
    parse_params_yaml(&text).map_err(file_error)
}

/// Parses the text of a params file into its node entries, nested keys flattened with dots.
fn parse_params_yaml(text: &str) -> Result<Vec<FileEntry>, String> {
    let docs = parse_yaml(text)?;
    let mut entries = Vec::new();
    for doc in &docs {
        collect_nodes(doc, &mut Vec::new(), &mut entries)?;
    }
    Ok(entries)
}

fn key_text(key: &Yaml) -> Result<&str, String> {
    match key {
        Yaml::Scalar { text, .. } => Ok(text),
        other => Err(format!("a key must be text (line {})", other.line())),
    }
}

/// Walks the node-name levels down to `ros__parameters`.
fn collect_nodes(
    node: &Yaml,
    path: &mut Vec<String>,
    out: &mut Vec<FileEntry>,
) -> Result<(), String> {
    let Yaml::Map(pairs, line) = node else {
        return Err(format!(
            "expected `<node name>:` then `ros__parameters:` (line {})",
            node.line()
        ));
    };
    for (k, v) in pairs {
        let key = key_text(k)?;
        if key == "ros__parameters" {
            if path.is_empty() {
                return Err(format!(
                    "ros__parameters must be under a node name such as probmap or /** (line {})",
                    line
                ));
            }
            let mut params = Vec::new();
            flatten_params(v, &mut String::new(), &mut params)?;
            out.push(FileEntry {
                pattern: path.join("/"),
                params,
            });
        } else {
            path.push(key.trim_matches('/').to_string());
            collect_nodes(v, path, out)?;
            path.pop();
        }
    }
    Ok(())
}

fn flatten_params(
    node: &Yaml,
    prefix: &mut String,
    out: &mut Vec<(String, ParameterValue)>,
) -> Result<(), String> {
    match node {
        Yaml::Map(pairs, _) => {
            for (k, v) in pairs {
                let key = key_text(k)?;
                let saved = prefix.len();
                if !prefix.is_empty() {
                    prefix.push('.');
                }
                prefix.push_str(key);
                flatten_params(v, prefix, out)?;
                prefix.truncate(saved);
            }
            Ok(())
        }
        leaf => {
            let value = yaml_to_value(leaf).map_err(|e| format!("parameter {prefix}: {e}"))?;
            out.push((prefix.clone(), value));
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(args: &[&str]) -> Result<NodeParams, ParamError> {
        match NodeParams::from_args(args)? {
            Invocation::Run(p) => Ok(*p),
            Invocation::Help => panic!("asked for help"),
        }
    }

    fn err(args: &[&str]) -> String {
        let e = run(args).expect_err("should be refused");
        let text = e.to_string();
        assert!(!text.contains('\n'), "error is one line: {text}");
        text
    }

    fn temp_file(name: &str, text: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("probmap_params_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path
    }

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
        assert!(!p.use_sim_time && p.publish_raw && p.publish_belief_grids);
        assert_eq!(p.ros_parameters().len(), PARAMETERS.len());
        assert_eq!(p.tuning, EstimatorTuning::default());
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
    fn every_default_passes_its_own_check() {
        for d in PARAMETERS {
            assert_eq!(
                check_value(d.name, &d.spec.default_value()),
                Ok(d.spec.default_value())
            );
        }
        let mut names: Vec<_> = PARAMETERS.iter().map(|d| d.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), PARAMETERS.len(), "a name is declared twice");
    }

    #[test]
    fn dash_p_values_are_typed_as_yaml() {
        let p = run(&[
            "--ros-args",
            "-p",
            "dt:=0.25",
            "-p",
            "heading_bins:=72",
            "-p",
            "negative_information:=false",
            "-p",
            "motion.model:=constant_velocity",
            "-p",
            "frame_id:=world",
        ])
        .unwrap();
        assert_eq!(p.estimator.dt, 0.25);
        assert_eq!(p.estimator.grid.heading_bins, 72);
        assert!(!p.estimator.negative_information);
        assert_eq!(p.estimator.motion.model, MotionKind::ConstantVelocity);
        assert_eq!(p.frame_id, "world");
    }

    #[test]
    fn an_integer_is_accepted_for_a_double() {
        let p = run(&["--ros-args", "-p", "dt:=1", "-p", "field.length:=80"]).unwrap();
        assert_eq!(p.estimator.dt, 1.0);
        assert_eq!(p.estimator.grid.nx, 80);
        assert_eq!(p.value("dt"), Some(&ParameterValue::Double(1.0)));
    }

    #[test]
    fn unknown_parameter_is_named_with_a_suggestion() {
        let e = err(&["--ros-args", "-p", "feild.length:=10.0"]);
        assert!(
            e.contains("feild.length") && e.contains("did you mean field.length"),
            "{e}"
        );
        let e = err(&["--ros-args", "-p", "zzzzzzzzzzzz:=1"]);
        assert!(e.contains("Unknown parameter zzzzzzzzzzzz"), "{e}");
    }

    #[test]
    fn wrong_type_names_the_parameter_and_the_value() {
        let e = err(&["--ros-args", "-p", "dt:=fast"]);
        assert_eq!(e, "Parameter dt must be a double, got string \"fast\"");
        let e = err(&["--ros-args", "-p", "heading_bins:=36.0"]);
        assert_eq!(
            e,
            "Parameter heading_bins must be an integer, got double 36.0"
        );
        let e = err(&["--ros-args", "-p", "publish.raw:=1"]);
        assert!(e.starts_with("Parameter publish.raw must be a bool"), "{e}");
        // Quoted numbers are strings, as in rcl.
        let e = err(&["--ros-args", "-p", "dt:='0.5'"]);
        assert!(
            e.contains("Parameter dt must be a double, got string"),
            "{e}"
        );
    }

    #[test]
    fn out_of_range_names_the_parameter_and_the_range() {
        assert_eq!(
            err(&["--ros-args", "-p", "dt:=0"]),
            "Parameter dt = 0.0 is outside (0.0, inf)"
        );
        assert_eq!(
            err(&["--ros-args", "-p", "sensor.detection_probability:=1.5"]),
            "Parameter sensor.detection_probability = 1.5 is outside (0.0, 1.0]"
        );
        assert_eq!(
            err(&["--ros-args", "-p", "obstacle_count:=0"]),
            "Parameter obstacle_count = 0 is outside [1, 100000]"
        );
        let e = err(&["--ros-args", "-p", "motion.speed:=.nan"]);
        assert!(
            e.starts_with("Parameter motion.speed = NaN is outside"),
            "{e}"
        );
        let e = err(&["--ros-args", "-p", "field.origin_x:=-.inf"]);
        assert!(e.contains("field.origin_x") && e.contains("finite"), "{e}");
        let e = err(&["--ros-args", "-p", "association.space:=xyz"]);
        assert_eq!(
            e,
            "Parameter association.space = \"xyz\" is not one of xyt | xy"
        );
        let e = err(&["--ros-args", "-p", "frame_id:=''"]);
        assert!(e.contains("frame_id"), "{e}");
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
    fn yaml_scalars_follow_rcl_typing() {
        use ParameterValue as V;
        assert_eq!(yaml_scalar("yes", false), V::Boolean(true));
        assert_eq!(yaml_scalar("Off", false), V::Boolean(false));
        assert_eq!(yaml_scalar("true", true), V::String("true".into()));
        assert_eq!(yaml_scalar("-12", false), V::Integer(-12));
        assert_eq!(yaml_scalar("0x10", false), V::Integer(16));
        assert_eq!(yaml_scalar("1e3", false), V::Double(1000.0));
        assert_eq!(yaml_scalar("1.", false), V::Double(1.0));
        assert_eq!(yaml_scalar("-.inf", false), V::Double(f64::NEG_INFINITY));
        assert!(matches!(yaml_scalar(".nan", false), V::Double(d) if d.is_nan()));
        assert_eq!(yaml_scalar("map", false), V::String("map".into()));
        assert_eq!(yaml_scalar("99999999999999999999", false), V::Double(1e20));
        assert_eq!(
            parse_value_text("[1, 2, 3]"),
            Ok(V::IntegerArray(vec![1, 2, 3]))
        );
        assert!(parse_value_text("[1, a]")
            .unwrap_err()
            .contains("mixes types"));
    }

    #[test]
    fn params_file_nesting_flattens_with_dots_and_matches_node_names() {
        let path = temp_file(
            "nested.yaml",
            "# comment\n\
             /**:\n  ros__parameters:\n    dt: 0.25\n    field:\n      length: 80.0\n      origin_x: -40\n\
             other_node:\n  ros__parameters:\n    dt: 9.0\n    not_ours: 1\n\
             probmap:\n  ros__parameters:\n    motion: {speed: 1.5, model: constant_velocity}\n\
                 \x20   sensor:\n      range: 4.0\n",
        );
        let p = run(&["--ros-args", "--params-file", path.to_str().unwrap()]).unwrap();
        assert_eq!(p.estimator.dt, 0.25);
        assert_eq!(p.estimator.grid.length(), 80.0);
        assert_eq!(p.estimator.grid.origin_x, -40.0);
        assert_eq!(p.estimator.motion.speed, 1.5);
        assert_eq!(p.estimator.motion.model, MotionKind::ConstantVelocity);
        assert_eq!(p.estimator.sensor.range, 4.0);
        assert!(p.warnings.is_empty());
    }

    #[test]
    fn params_file_namespaced_keys_follow_the_node_name_and_namespace() {
        let path = temp_file(
            "ns.yaml",
            "robot1:\n  mapper:\n    ros__parameters:\n      dt: 0.1\n\
             /robot2/probmap:\n  ros__parameters:\n    dt: 0.2\n\
             /*/mapper:\n  ros__parameters:\n    obstacle_count: 3\n",
        );
        let file = path.to_str().unwrap();
        let p = run(&[
            "--ros-args",
            "-r",
            "__ns:=/robot1",
            "-r",
            "__node:=mapper",
            "--params-file",
            file,
        ])
        .unwrap();
        assert_eq!((p.estimator.dt, p.estimator.obstacle_count), (0.1, 3));
        assert_eq!(p.fully_qualified_name(), "/robot1/mapper");
        let p = run(&["--ros-args", "--params-file", file, "-r", "__ns:=/robot2"]).unwrap();
        assert_eq!((p.estimator.dt, p.estimator.obstacle_count), (0.2, 8));
        let p = run(&["--ros-args", "--params-file", file]).unwrap();
        assert_eq!(p.estimator.dt, 0.5);
        assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
        assert!(p.warnings[0].contains("no entry for node /probmap"));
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
    fn params_file_errors_name_the_file_and_the_parameter() {
        let path = temp_file("bad.yaml", "probmap:\n  ros__parameters:\n    dt: abc\n");
        let e = err(&["--ros-args", "--params-file", path.to_str().unwrap()]);
        assert_eq!(e, "Parameter dt must be a double, got string \"abc\"");
        let path = temp_file(
            "typo.yaml",
            "/**:\n  ros__parameters:\n    sensor: {rnage: 3.0}\n",
        );
        let e = err(&["--ros-args", "--params-file", path.to_str().unwrap()]);
        assert!(
            e.contains("Unknown parameter sensor.rnage (did you mean sensor.range?)"),
            "{e}"
        );
        let path = temp_file("broken.yaml", "probmap:\n  ros__parameters:\n   dt: [1,\n");
        let e = err(&["--ros-args", "--params-file", path.to_str().unwrap()]);
        assert!(
            e.starts_with("Params file ") && e.contains("broken.yaml"),
            "{e}"
        );
        let e = err(&["--ros-args", "--params-file", "/nonexistent/p.yaml"]);
        assert!(e.contains("/nonexistent/p.yaml"), "{e}");
        let path = temp_file("noval.yaml", "probmap:\n  ros__parameters:\n    dt:\n");
        let e = err(&["--ros-args", "--params-file", path.to_str().unwrap()]);
        assert!(e.contains("parameter dt: no value"), "{e}");
    }

    #[test]
    fn remaps_resolve_relative_absolute_and_private_names() {
        let p = run(&[
            "--ros-args",
            "-r",
            "__ns:=/robot1",
            "-r",
            "detections:=/sensors/scan",
            "-r",
            "/diagnostics:=diag",
            "-r",
            "other:pose:=nowhere",
            "-r",
            "~/x:=y",
        ])
        .unwrap();
        assert_eq!(p.namespace, "/robot1");
        assert_eq!(p.resolve_name("detections"), "/sensors/scan");
        assert_eq!(p.resolve_name("/robot1/detections"), "/sensors/scan");
        assert_eq!(p.resolve_name("/diagnostics"), "/robot1/diag");
        assert_eq!(
            p.resolve_name("pose"),
            "/robot1/pose",
            "rule for another node ignored"
        );
        assert_eq!(p.resolve_name("~/x"), "/robot1/y");
        assert_eq!(p.resolve_name("probability_map"), "/robot1/probability_map");
        assert_eq!(p.remaps.len(), 4);
    }

    #[test]
    fn node_and_namespace_remaps_are_validated() {
        let p = run(&["--ros-args", "-r", "__node:=mapper", "-r", "__ns:=/a/b/"]).unwrap();
        assert_eq!(p.fully_qualified_name(), "/a/b/mapper");
        assert!(err(&["--ros-args", "-r", "__node:=9lives"]).contains("__node:=9lives"));
        assert!(err(&["--ros-args", "-r", "__ns:=relative"]).contains("__ns:=relative"));
        assert!(err(&["--ros-args", "-r", "a b:=c"]).contains("a b:=c"));
    }

    #[test]
    fn ros_args_sections_end_marker_and_other_options() {
        let p = run(&[
            "--ros-args",
            "-p",
            "dt:=0.2",
            "--log-level",
            "debug",
            "--disable-rosout-logs",
            "--",
            "--ros-args",
            "--log-level",
            "probmap:=WARN",
            "-p",
            "dt:=0.3",
        ])
        .unwrap();
        assert_eq!(p.estimator.dt, 0.3);
        assert_eq!(p.log.level, LogLevel::Warn);
        assert!(!p.log.rosout && p.log.stdout);
        assert!(err(&["--ros-args", "-p", "dt:=1", "--", "extra"]).contains("extra"));
        assert!(err(&["--ros-args", "--enclave", "/e"]).contains("enclave"));
        assert!(err(&["--ros-args", "-e", "/e"]).contains("-e"));
        assert!(err(&["--ros-args", "--log-level", "loud"]).contains("--log-level loud"));
        assert!(err(&["--ros-args", "-p"]).contains("-p"));
        assert!(err(&["--ros-args", "-p", "dt=1"]).contains("dt=1"));
        assert!(err(&["--ros-args", "--frobnicate"]).contains("--frobnicate"));
        assert_eq!(NodeParams::from_args(["--help"]), Ok(Invocation::Help));
        assert_eq!(
            NodeParams::from_args(["--ros-args", "-h"]),
            Ok(Invocation::Help)
        );
    }

    #[test]
    fn dash_p_with_a_node_prefix_applies_only_to_that_node() {
        let p = run(&[
            "--ros-args",
            "-p",
            "other:dt:=9.0",
            "-p",
            "probmap:obstacle_count:=2",
        ])
        .unwrap();
        assert_eq!((p.estimator.dt, p.estimator.obstacle_count), (0.5, 2));
    }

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
    fn descriptors_carry_type_and_range() {
        let ds = descriptors();
        assert_eq!(ds.len(), PARAMETERS.len());
        let bins = ds.iter().find(|d| d.name == "heading_bins").unwrap();
        assert_eq!(bins.param_type, ParameterType::Integer);
        assert!(matches!(
            bins.range,
            NumericRange::IntegerRange {
                from_value: 1,
                to_value: 3600,
                step: 1
            }
        ));
        let angle = ds.iter().find(|d| d.name == "sensor.angle").unwrap();
        assert!(angle.description.contains("(rad)"));
        assert!(
            matches!(angle.range, NumericRange::FloatingPointRange { to_value, .. } if to_value == TAU)
        );
    }

    fn config_file(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("config")
            .join(name)
    }

    #[test]
    fn roboflag_config_lists_every_parameter_at_its_default() {
        let path = config_file("roboflag.yaml");
        let entries = read_params_file(&path).unwrap();
        let mut names: Vec<&str> = entries[0].params.iter().map(|(n, _)| n.as_str()).collect();
        names.sort();
        let mut declared: Vec<&str> = PARAMETERS.iter().map(|d| d.name).collect();
        declared.sort();
        assert_eq!(names, declared);
        let p = run(&["--ros-args", "--params-file", path.to_str().unwrap()]).unwrap();
        assert!(p.warnings.is_empty(), "{:?}", p.warnings);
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
            for entry in read_params_file(&config_file(file)).unwrap() {
                for (name, value) in entry.params {
                    let (kind, shown) = match value {
                        ParameterValue::Boolean(b) => ("bool", b.to_string()),
                        ParameterValue::Integer(i) => ("integer", i.to_string()),
                        ParameterValue::Double(d) => ("double", format!("{d:?}")),
                        ParameterValue::String(s) => ("string", s),
                        other => panic!("{name}: unexpected {other:?} in a config file"),
                    };
                    text.push_str(&format!("{name}\t{kind}\t{shown}\n"));
                }
            }
            std::fs::write(out.join(format!("{file}.params")), text).unwrap();
        }
    }
}
