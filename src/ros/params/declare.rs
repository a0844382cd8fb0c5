//! The one declaration table of the node's parameters: name, type, default, allowed values,
//! unit and meaning of each, rclrs-style.
//!
//! Everything else is derived from [`PARAMETERS`]: the validation ([`check_value`]), the
//! `--help` text and the README table, the descriptors and values of the parameter services,
//! and the [`NodeParams`] the node runs with.
//!
//! [`check_value`]: super::check_value
//! [`NodeParams`]: super::NodeParams

use std::f64::consts::{FRAC_PI_3, TAU};

use ros2_client::parameters::{NumericRange, ParameterDescriptor, ParameterType, ParameterValue};

pub(super) use super::range::num;
pub use super::range::Range;

#[cfg(doc)]
use crate::estimator::EstimatorTuning;
#[cfg(doc)]
use crate::sensor::SensorParams;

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
    /// A list of at most `max_len` finite numbers, each in `range`; a list of integers is
    /// accepted and converted.
    DoubleArray {
        /// Default value.
        default: &'static [f64],
        /// Allowed values of each element.
        range: Range,
        /// Most elements allowed.
        max_len: usize,
    },
    /// A list of at most `max_len` non-empty texts, each one of `allowed` unless that is empty.
    TextArray {
        /// Default value.
        default: &'static [&'static str],
        /// The allowed values of each element; empty = any non-empty text.
        allowed: &'static [&'static str],
        /// Most elements allowed.
        max_len: usize,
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
            Spec::DoubleArray { .. } => ParameterType::DoubleArray,
            Spec::TextArray { .. } => ParameterType::StringArray,
        }
    }

    /// The type's name as ROS tools print it.
    pub fn type_name(&self) -> &'static str {
        match self {
            Spec::Bool { .. } => "bool",
            Spec::Integer { .. } => "integer",
            Spec::Double { .. } => "double",
            Spec::Text { .. } => "string",
            Spec::DoubleArray { .. } => "double array",
            Spec::TextArray { .. } => "string array",
        }
    }

    /// The default value.
    pub fn default_value(&self) -> ParameterValue {
        match *self {
            Spec::Bool { default } => ParameterValue::Boolean(default),
            Spec::Integer { default, .. } => ParameterValue::Integer(default),
            Spec::Double { default, .. } => ParameterValue::Double(default),
            Spec::Text { default, .. } => ParameterValue::String(default.to_string()),
            Spec::DoubleArray { default, .. } => ParameterValue::DoubleArray(default.to_vec()),
            Spec::TextArray { default, .. } => {
                ParameterValue::StringArray(default.iter().map(|s| s.to_string()).collect())
            }
        }
    }

    /// The default as a user would type it: `0.5`, `36`, `true`, `map`, `[]`, `[1.0, 2.5]`.
    pub fn default_text(&self) -> String {
        match *self {
            Spec::Bool { default } => default.to_string(),
            Spec::Integer { default, .. } => default.to_string(),
            Spec::Double { default, .. } => num(default),
            Spec::Text { default, .. } => default.to_string(),
            Spec::DoubleArray { default, .. } => {
                let items: Vec<String> = default.iter().map(|&v| num(v)).collect();
                format!("[{}]", items.join(", "))
            }
            Spec::TextArray { default, .. } => format!("[{}]", default.join(", ")),
        }
    }

    /// The value an empty list stands for: YAML gives it no element type, so it takes the
    /// declared one. `None` for the scalar kinds.
    pub fn empty_array(&self) -> Option<ParameterValue> {
        match self {
            Spec::DoubleArray { .. } => Some(ParameterValue::DoubleArray(Vec::new())),
            Spec::TextArray { .. } => Some(ParameterValue::StringArray(Vec::new())),
            _ => None,
        }
    }

    /// The allowed values in words: `[1, 720]`, `(0, inf)`, `roboflag | constant_velocity`,
    /// `at most 10, each in (0.0, 30.0]`.
    pub fn allowed(&self) -> String {
        match self {
            Spec::Bool { .. } => "true | false".into(),
            Spec::Integer { min, max, .. } => format!("[{min}, {max}]"),
            Spec::Double { range, .. } => range.to_string(),
            Spec::Text { allowed, .. } => texts_allowed(allowed),
            Spec::DoubleArray { range, max_len, .. } => {
                format!("{}, each in {range}", how_many(*max_len))
            }
            Spec::TextArray {
                allowed, max_len, ..
            } => match allowed {
                [] => format!("{}, each non-empty", how_many(*max_len)),
                _ => format!(
                    "{}, each one of {}",
                    how_many(*max_len),
                    allowed.join(" | ")
                ),
            },
        }
    }
}

/// `non-empty`, or the allowed texts: `xyt | xy`.
pub(super) fn texts_allowed(allowed: &[&str]) -> String {
    match allowed {
        [] => "non-empty".into(),
        _ => allowed.join(" | "),
    }
}

/// `at most 10`, or `any number` for no limit.
fn how_many(max_len: usize) -> String {
    if max_len == usize::MAX {
        "any number".into()
    } else {
        format!("at most {max_len}")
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
    /// An addition beyond docs/INTERFACE.md (the README marks it so), not part of the
    /// interface's contract.
    pub beyond_interface: bool,
}

// The constructors the table is written with, one per kind.

pub(super) const fn double(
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
        beyond_interface: false,
    }
}

pub(super) const fn integer(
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
        beyond_interface: false,
    }
}

pub(super) const fn boolean(
    name: &'static str,
    default: bool,
    description: &'static str,
) -> Declaration {
    Declaration {
        name,
        spec: Spec::Bool { default },
        unit: "",
        description,
        beyond_interface: false,
    }
}

pub(super) const fn text(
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
        beyond_interface: false,
    }
}

/// Most horizons of the predicted maps: of the node's `prediction.horizons` and of the
/// planner's `horizons`, which subscribes them.
pub const MAX_HORIZONS: usize = 10;

/// A list of horizons of the predicted maps (s): at most [`MAX_HORIZONS`], each in (0, 30],
/// default none. Their millisecond names must differ too ([`super::Values::horizons`]).
pub(super) const fn horizons(name: &'static str, description: &'static str) -> Declaration {
    Declaration {
        name,
        spec: Spec::DoubleArray {
            default: &[],
            range: Range::left_open(0.0, 30.0),
            max_len: MAX_HORIZONS,
        },
        unit: "s",
        description,
        beyond_interface: false,
    }
}

/// `declaration`, marked as an addition beyond docs/INTERFACE.md.
const fn beyond_interface(declaration: Declaration) -> Declaration {
    Declaration {
        beyond_interface: true,
        ..declaration
    }
}

/// Most vehicles `vehicles` may name.
pub const MAX_VEHICLES: usize = 32;

/// Values of `motion.model`.
pub const MOTION_MODELS: &[&str] = &["roboflag", "constant_velocity"];
/// Values of `motion.shift`.
pub const SHIFT_SCHEMES: &[&str] = &["parabolic", "linear_limited", "bilinear"];
/// Values of `association.space`.
pub const ASSOCIATION_SPACES: &[&str] = &["xyt", "xy"];
/// Values of `association.method`.
pub const ASSOCIATION_METHODS: &[&str] = &["joint", "nearest"];
/// Values of `pose_source`.
pub const POSE_SOURCES: &[&str] = &["pose", "odometry", "tf"];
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
        "Prediction step, the timer's period; the maps are published after each",
    ),
    double(
        "field.length",
        60.0,
        Range::POSITIVE,
        "m",
        "Extent of the field R along x (a whole multiple of resolution)",
    ),
    double(
        "field.width",
        40.0,
        Range::POSITIVE,
        "m",
        "Extent of the field R along y (a whole multiple of resolution)",
    ),
    double(
        "field.origin_x",
        -30.0,
        Range::FINITE,
        "m",
        "x of the lower-left corner of R",
    ),
    double(
        "field.origin_y",
        -20.0,
        Range::FINITE,
        "m",
        "y of the lower-left corner of R",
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
    beyond_interface(text(
        "motion.shift",
        "parabolic",
        SHIFT_SCHEMES,
        "How a leg's shift splits a cell's mass: PPM, limited linear, or the bilinear split \
         (the baseline of docs/EVALUATION.md)",
    )),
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
        "Sensor cone radius R_s (the default is our choice: the paper gives none)",
    ),
    double(
        "sensor.angle",
        FRAC_PI_3,
        Range::left_open(0.0, TAU),
        "rad",
        "Sensor cone full aperture Omega_r (the default is our choice: the paper gives none)",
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
    beyond_interface(text(
        "association.method",
        "joint",
        ASSOCIATION_METHODS,
        "Joint assignment on eq. 7 (the paper) or gated nearest neighbour on the beliefs' \
         means (the baseline of docs/EVALUATION.md)",
    )),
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
    double(
        "pose_timeout",
        0.5,
        Range::NON_NEGATIVE,
        "s",
        "How much newer than the newest pose a scan may be and still take it (0 = held forever)",
    ),
    text(
        "pose_source",
        "pose",
        POSE_SOURCES,
        "Vehicle pose from: pose (PoseStamped on pose), odometry (nav_msgs/Odometry on odom) or tf (/tf, /tf_static)",
    ),
    double(
        "tf_buffer_duration",
        10.0,
        Range::POSITIVE,
        "s",
        "With pose_source tf: how much /tf history is kept (before its newest transform)",
    ),
    Declaration {
        name: "vehicles",
        spec: Spec::TextArray {
            default: &[],
            allowed: &[],
            max_len: MAX_VEHICLES,
        },
        unit: "",
        description: "Names of several vehicles on one map: for a, topics a/pose (or a/odom) and \
             a/detections, base frame a/<base_frame>, sensor sensor.* unless vehicles.a.sensor.* \
             says otherwise; [] = one vehicle on pose and detections",
        beyond_interface: false,
    },
    double(
        "scan_reorder_window",
        0.1,
        Range::NON_NEGATIVE,
        "s",
        "With vehicles: how long a scan waits for an older scan of another vehicle before it is \
         applied (later ones are applied late, counted)",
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
    horizons(
        "prediction.horizons",
        "Horizons h of the predicted maps: after each step at belief time T, the map at T + h \
         with no further scan on predicted/map_<ms>ms (ms = round(1000 h), each its own)",
    ),
    // The estimator's coarse level (`EstimatorTuning`), beyond docs/INTERFACE.md.
    beyond_interface(double(
        "coarse.cell",
        1.0,
        Range::NON_NEGATIVE,
        "m",
        "Cell side of the coarse level spread beliefs are held at; 0 = none, and none either \
         when it is under two field cells (so none on the paper's 1 m field)",
    )),
    beyond_interface(integer(
        "coarse.heading_bins",
        36,
        (4, 3600),
        "Fewest heading bins of the coarse level (the field's heading_bins are pooled by a \
         divisor of it)",
    )),
    beyond_interface(double(
        "coarse.spread",
        2.0,
        Range::closed(0.5, f64::INFINITY),
        "coarse cells",
        "Position spread (standard deviation along the narrower axis) from which a belief is \
         held coarse",
    )),
];

/// One executable's command line: its program name, its node's default name and its one table
/// of declared parameters. Each executable of the package declares its own; the parser, the
/// validation, the `--help` entries and the parameter services take the one they are given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Executable {
    /// The program, as errors and `--help` name it (`probmap_node`).
    pub program: &'static str,
    /// The node name when no `-r __node:=NAME` is given.
    pub node_name: &'static str,
    /// Every declared parameter, in the order `--help` and the services list them.
    pub parameters: &'static [Declaration],
}

impl Executable {
    /// The declaration of `name`, if it is declared.
    pub fn declaration(&self, name: &str) -> Option<&'static Declaration> {
        self.parameters.iter().find(|d| d.name == name)
    }

    /// The descriptors of every declared parameter, in declaration order.
    pub fn descriptors(&self) -> Vec<ParameterDescriptor> {
        self.parameters
            .iter()
            .map(Declaration::descriptor)
            .collect()
    }
}

/// The node's executable: `probmap_node`, node `probmap`, parameters [`PARAMETERS`].
pub const PROBMAP_NODE: Executable = Executable {
    program: "probmap_node",
    node_name: super::DEFAULT_NODE_NAME,
    parameters: PARAMETERS,
};

/// The declaration of node parameter `name`, if it is declared.
pub fn declaration(name: &str) -> Option<&'static Declaration> {
    PROBMAP_NODE.declaration(name)
}

impl Declaration {
    /// The descriptor the `describe_parameters` service answers with: type, description with
    /// unit, allowed values and range (of each element, for a list: rclcpp checks a double
    /// array's elements against the floating-point range). Read-only: the node reads its
    /// parameters at start.
    pub fn descriptor(&self) -> ParameterDescriptor {
        let range = match self.spec {
            Spec::Integer { min, max, .. } => NumericRange::IntegerRange {
                from_value: min,
                to_value: max,
                step: 1,
            },
            Spec::Double { range, .. } | Spec::DoubleArray { range, .. } => {
                NumericRange::FloatingPointRange {
                    from_value: range.min.max(f64::MIN),
                    to_value: range.max.min(f64::MAX),
                    step: 0.0,
                }
            }
            _ => NumericRange::NotSpecified,
        };
        ParameterDescriptor {
            name: self.name.to_string(),
            param_type: self.spec.parameter_type(),
            description: if self.unit.is_empty() {
                self.description.to_string()
            } else {
                format!("{} ({})", self.description, self.unit)
            },
            additional_constraints: format!("allowed: {}", self.spec.allowed()),
            read_only: true,
            dynamic_typing: false,
            range,
        }
    }
}

/// The descriptors of every declared node parameter, in [`PARAMETERS`] order.
pub fn descriptors() -> Vec<ParameterDescriptor> {
    PROBMAP_NODE.descriptors()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::params::check_value;
    use crate::ros::params::testing::{HORIZONS, SOURCES};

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

    #[test]
    fn a_list_parameter_is_described_with_its_element_range() {
        let d = HORIZONS.descriptor();
        assert_eq!(d.param_type, ParameterType::DoubleArray);
        assert!(matches!(
            d.range,
            NumericRange::FloatingPointRange { from_value, to_value, .. }
                if from_value == 0.0 && to_value == 30.0
        ));
        assert_eq!(
            d.additional_constraints,
            "allowed: at most 3, each in (0.0, 30.0]"
        );
        assert_eq!(d.description, "Seconds ahead (s)");
        let d = SOURCES.descriptor();
        assert_eq!(d.param_type, ParameterType::StringArray);
        assert!(matches!(d.range, NumericRange::NotSpecified));
        assert_eq!(
            d.additional_constraints,
            "allowed: at most 2, each one of pose | tf"
        );
        assert_eq!(
            SOURCES.spec.default_value(),
            ParameterValue::StringArray(vec!["pose".into()])
        );
        let two = Spec::DoubleArray {
            default: &[1.0, 2.5],
            range: Range::FINITE,
            max_len: 2,
        };
        assert_eq!(two.default_text(), "[1.0, 2.5]");
        assert_eq!(SOURCES.spec.default_text(), "[pose]");
    }
}
