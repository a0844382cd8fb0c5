//! The one validation of a parameter value against its declaration, and the error a command
//! line or parameter the node cannot start with is reported as.

use std::path::PathBuf;

use ros2_client::parameters::ParameterValue;
use thiserror::Error;

use super::declare::{num, texts_allowed, Declaration, Executable, Range, Spec, PROBMAP_NODE};
use crate::error::ConfigError;

/// A command line or parameter the node cannot start with. Display is one line naming the
/// parameter or argument.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    /// A parameter that is not declared.
    #[error("Unknown parameter {name}{}", hint(*.suggestion, .program))]
    Unknown {
        /// The name given.
        name: String,
        /// The declared name closest to it, if one is close.
        suggestion: Option<&'static str>,
        /// The program whose `--help` lists the parameters.
        program: &'static str,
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
    /// A list with more elements than allowed.
    #[error("Parameter {name} has {len} elements, at most {max_len} allowed")]
    TooLong {
        /// The parameter.
        name: &'static str,
        /// The elements given.
        len: usize,
        /// The most allowed.
        max_len: usize,
    },
    /// An element of a list outside its allowed range, or not finite.
    #[error("Parameter {name}[{index}] = {value} is outside {allowed}")]
    ElementOutOfRange {
        /// The parameter.
        name: &'static str,
        /// The element's index, from 0.
        index: usize,
        /// The element given.
        value: String,
        /// The allowed values of an element.
        allowed: String,
    },
    /// An element of a list of texts that is not one of the allowed values.
    #[error("Parameter {name}[{index}] = {value:?} is not one of {allowed}")]
    ElementNotAllowed {
        /// The parameter.
        name: &'static str,
        /// The element's index, from 0.
        index: usize,
        /// The element given.
        value: String,
        /// The allowed values of an element.
        allowed: String,
    },
    /// A bad `vehicles` list or per-vehicle parameter (`vehicles.<name>.sensor.*`), in words
    /// naming it.
    #[error("{message}")]
    Vehicle {
        /// The whole line.
        message: String,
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

/// ` (did you mean field.length?)` for a near miss, else where the parameters are listed.
fn hint(suggestion: Option<&str>, program: &str) -> String {
    match suggestion {
        Some(n) => format!(" (did you mean {n}?)"),
        None => format!(" ({program} --help lists the parameters)"),
    }
}

/// The declared name within three edits of `name`, the closest one.
fn suggestion(exe: &Executable, name: &str) -> Option<&'static str> {
    exe.parameters
        .iter()
        .map(|d| (edit_distance(name, d.name), d.name))
        .filter(|(dist, _)| *dist <= 3)
        .min()
        .map(|(_, n)| n)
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

/// Checks `value` against the declaration of node parameter `name`; see
/// [`Executable::check_value`].
pub fn check_value(name: &str, value: &ParameterValue) -> Result<ParameterValue, ParamError> {
    PROBMAP_NODE.check_value(name, value)
}

impl Executable {
    /// Checks `value` against the declaration of `name` and returns it in its declared type (an
    /// integer given for a double becomes a double). This is the one validation, used at start
    /// and for sets through the parameter services.
    pub fn check_value(
        &self,
        name: &str,
        value: &ParameterValue,
    ) -> Result<ParameterValue, ParamError> {
        let decl = self.declaration(name).ok_or_else(|| ParamError::Unknown {
            name: name.to_string(),
            suggestion: suggestion(self, name),
            program: self.program,
        })?;
        decl.check(value)
    }
}

impl Declaration {
    /// Checks `value` against this declaration: its type, then its range or allowed values
    /// (for a list, its length, then each element). Returns it in the declared type: an
    /// integer (or a list of them) given for a double (list) becomes a double (list).
    pub fn check(&self, value: &ParameterValue) -> Result<ParameterValue, ParamError> {
        let wrong = |expected| ParamError::WrongType {
            name: self.name,
            expected,
            got: describe_value(value),
        };
        match (self.spec, value) {
            (Spec::Bool { .. }, ParameterValue::Boolean(_)) => Ok(value.clone()),
            (Spec::Bool { .. }, _) => Err(wrong("a bool (true or false)")),
            (Spec::Integer { min, max, .. }, ParameterValue::Integer(i)) => {
                if (min..=max).contains(i) {
                    Ok(value.clone())
                } else {
                    Err(self.out_of_range(i.to_string()))
                }
            }
            (Spec::Integer { .. }, _) => Err(wrong("an integer")),
            (Spec::Double { range, .. }, _) => match as_double(value) {
                Some(v) if allows_double(range, v) => Ok(ParameterValue::Double(v)),
                Some(v) => Err(self.out_of_range(num(v))),
                None => Err(wrong("a double")),
            },
            (Spec::Text { allowed, .. }, ParameterValue::String(s)) => {
                if allows_text(allowed, s) {
                    Ok(value.clone())
                } else {
                    Err(self.not_allowed(s))
                }
            }
            (Spec::Text { .. }, _) => Err(wrong("a string")),
            (Spec::DoubleArray { range, max_len, .. }, _) => match as_doubles(value) {
                Some(items) => self.check_doubles(range, max_len, items),
                None => Err(wrong("a double array")),
            },
            (
                Spec::TextArray {
                    allowed, max_len, ..
                },
                ParameterValue::StringArray(items),
            ) => self.check_texts(allowed, max_len, items),
            (Spec::TextArray { .. }, _) => Err(wrong("a string array")),
        }
    }

    /// Each element of a double list in `range`, at most `max_len` of them.
    fn check_doubles(
        &self,
        range: Range,
        max_len: usize,
        items: Vec<f64>,
    ) -> Result<ParameterValue, ParamError> {
        self.check_len(items.len(), max_len)?;
        match items.iter().position(|&v| !allows_double(range, v)) {
            None => Ok(ParameterValue::DoubleArray(items)),
            Some(index) => Err(ParamError::ElementOutOfRange {
                name: self.name,
                index,
                value: num(items[index]),
                allowed: range.to_string(),
            }),
        }
    }

    /// Each element of a text list allowed, at most `max_len` of them.
    fn check_texts(
        &self,
        allowed: &'static [&'static str],
        max_len: usize,
        items: &[String],
    ) -> Result<ParameterValue, ParamError> {
        self.check_len(items.len(), max_len)?;
        match items.iter().position(|s| !allows_text(allowed, s)) {
            None => Ok(ParameterValue::StringArray(items.to_vec())),
            Some(index) => Err(ParamError::ElementNotAllowed {
                name: self.name,
                index,
                value: items[index].clone(),
                allowed: texts_allowed(allowed),
            }),
        }
    }

    fn check_len(&self, len: usize, max_len: usize) -> Result<(), ParamError> {
        if len <= max_len {
            Ok(())
        } else {
            Err(ParamError::TooLong {
                name: self.name,
                len,
                max_len,
            })
        }
    }

    fn out_of_range(&self, value: String) -> ParamError {
        ParamError::OutOfRange {
            name: self.name,
            value,
            allowed: self.spec.allowed(),
        }
    }

    fn not_allowed(&self, value: &str) -> ParamError {
        ParamError::NotAllowed {
            name: self.name,
            value: value.to_string(),
            allowed: self.spec.allowed(),
        }
    }
}

/// A double, or an integer taken as one.
fn as_double(value: &ParameterValue) -> Option<f64> {
    match *value {
        ParameterValue::Double(d) => Some(d),
        ParameterValue::Integer(i) => Some(i as f64),
        _ => None,
    }
}

/// A list of doubles, or of integers taken as doubles.
fn as_doubles(value: &ParameterValue) -> Option<Vec<f64>> {
    match value {
        ParameterValue::DoubleArray(items) => Some(items.clone()),
        ParameterValue::IntegerArray(items) => Some(items.iter().map(|&i| i as f64).collect()),
        _ => None,
    }
}

/// Finite and in `range` (NaN and the infinities never are).
fn allows_double(range: Range, v: f64) -> bool {
    v.is_finite() && range.contains(v)
}

/// One of `allowed`, or any non-empty text when that is empty.
fn allows_text(allowed: &[&str], s: &str) -> bool {
    (allowed.is_empty() && !s.is_empty()) || allowed.contains(&s)
}

#[cfg(test)]
mod tests {
    use super::super::testing::{err, HORIZONS, NAMES, SOURCES};
    use super::*;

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
    fn a_double_list_is_checked_for_length_then_element_by_element() {
        use ParameterValue as V;
        let check = |v: V| HORIZONS.check(&v).map_err(|e| e.to_string());
        assert_eq!(check(V::DoubleArray(vec![])), Ok(V::DoubleArray(vec![])));
        assert_eq!(
            check(V::DoubleArray(vec![0.5, 30.0])),
            Ok(V::DoubleArray(vec![0.5, 30.0]))
        );
        // Integers are taken as doubles, as for a double parameter.
        assert_eq!(
            check(V::IntegerArray(vec![1, 2])),
            Ok(V::DoubleArray(vec![1.0, 2.0]))
        );
        assert_eq!(
            check(V::DoubleArray(vec![1.0, 30.5])),
            Err("Parameter test.horizons[1] = 30.5 is outside (0.0, 30.0]".into())
        );
        assert_eq!(
            check(V::DoubleArray(vec![f64::NAN])),
            Err("Parameter test.horizons[0] = NaN is outside (0.0, 30.0]".into())
        );
        assert_eq!(
            check(V::DoubleArray(vec![1.0; 4])),
            Err("Parameter test.horizons has 4 elements, at most 3 allowed".into())
        );
        assert_eq!(
            check(V::Double(1.0)),
            Err("Parameter test.horizons must be a double array, got double 1.0".into())
        );
        assert!(check(V::StringArray(vec!["1".into()]))
            .unwrap_err()
            .starts_with("Parameter test.horizons must be a double array, got string array"));
    }

    #[test]
    fn a_text_list_is_checked_element_by_element() {
        use ParameterValue as V;
        let names = |v: &[&str]| V::StringArray(v.iter().map(|s| s.to_string()).collect());
        assert_eq!(NAMES.check(&names(&[])), Ok(names(&[])));
        assert_eq!(NAMES.check(&names(&["a", "b"])), Ok(names(&["a", "b"])));
        assert_eq!(
            NAMES.check(&names(&["a", ""])).unwrap_err().to_string(),
            "Parameter test.names[1] = \"\" is not one of non-empty"
        );
        assert_eq!(
            SOURCES
                .check(&names(&["tf", "gps"]))
                .unwrap_err()
                .to_string(),
            "Parameter test.sources[1] = \"gps\" is not one of pose | tf"
        );
        assert_eq!(
            SOURCES.check(&names(&["tf"; 3])).unwrap_err().to_string(),
            "Parameter test.sources has 3 elements, at most 2 allowed"
        );
        assert_eq!(
            NAMES.check(&V::String("a".into())).unwrap_err().to_string(),
            "Parameter test.names must be a string array, got string \"a\""
        );
    }

    #[test]
    fn a_list_given_for_a_scalar_is_a_type_error() {
        assert_eq!(
            err(&["--ros-args", "-p", "dt:=[0.5, 1.0]"]),
            "Parameter dt must be a double, got double array [0.5, 1.0]"
        );
        let e = err(&["--ros-args", "-p", "dt:=[]"]);
        assert!(
            e.contains("-p dt:=[]") && e.contains("an empty list has no type"),
            "{e}"
        );
    }
}
