//! The one validation of a parameter value against its declaration, and the error a command
//! line or parameter the node cannot start with is reported as.

use std::path::PathBuf;

use ros2_client::parameters::ParameterValue;
use thiserror::Error;

use super::declare::{declaration, num, Spec, PARAMETERS};
use crate::error::ConfigError;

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

#[cfg(test)]
mod tests {
    use super::super::testing::err;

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
}
