//! The YAML of params files and `-p` values, typed as rcl types it.
//!
//! A params file is standard ROS 2 parameter YAML. Its top-level keys (nested maps joined with
//! `/`) name nodes, with `*` matching one name token and `**` any number; under each,
//! `ros__parameters` holds the values, nested keys flattened with dots: `field: {length: 60.0}`
//! is `field.length`. yaml-rust2's events are built into a small tree that keeps each scalar's
//! style, because a quoted `"1"` is a string in rcl, not an integer.

use std::path::Path;

use ros2_client::parameters::ParameterValue;
use yaml_rust2::parser::{Event, MarkedEventReceiver, Parser};
use yaml_rust2::scanner::{Marker, TScalarStyle};

use super::check::ParamError;
use super::declare::{Executable, Spec};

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

/// The value of a map pair whose value has not been parsed yet.
fn placeholder() -> Yaml {
    Yaml::Scalar {
        text: String::new(),
        quoted: false,
        string_tag: false,
        line: usize::MAX,
    }
}

/// Whether `y` is a [`placeholder`].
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

/// The documents of `text`, as trees.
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

/// A decimal or `0x` hex integer with an optional sign; `None` beyond i64.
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
            list_value(values, *line)
        }
        Yaml::Map(_, line) => Err(format!("a map is not a parameter value (line {})", line)),
    }
}

/// A list of scalars as the array of their one type; rcl refuses a list that mixes types
/// (integers and doubles too) and an empty one, whose type it cannot tell.
fn list_value(values: Vec<ParameterValue>, line: usize) -> Result<ParameterValue, String> {
    let mixed = || format!("a list mixes types (line {})", line);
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
    Ok(match values.first() {
        None => return Err(empty_list(line)),
        Some(ParameterValue::Boolean(_)) => ParameterValue::BooleanArray(all!(Boolean)?),
        Some(ParameterValue::Integer(_)) => ParameterValue::IntegerArray(all!(Integer)?),
        Some(ParameterValue::Double(_)) => ParameterValue::DoubleArray(all!(Double)?),
        Some(ParameterValue::String(_)) => ParameterValue::StringArray(all!(String)?),
        Some(_) => return Err(format!("lists of lists are not parameters (line {})", line)),
    })
}

/// The error of an empty list where its type cannot be told.
fn empty_list(line: usize) -> String {
    format!("an empty list has no type (line {})", line)
}

/// The value of a parameter declared as `declared` (`None`: not declared) given as YAML `y`.
/// An empty list, which YAML leaves without an element type, takes the declared list type;
/// for any other parameter it is refused, as rcl refuses it.
fn parameter_value(declared: Option<&Spec>, y: &Yaml) -> Result<ParameterValue, String> {
    match y {
        Yaml::Seq(items, line) if items.is_empty() => declared
            .and_then(Spec::empty_array)
            .ok_or_else(|| empty_list(*line)),
        _ => yaml_to_value(y),
    }
}

/// The value text of `-p NAME:=VALUE` for a parameter declared as `declared`, typed as YAML.
pub(super) fn parse_value_text(
    declared: Option<&Spec>,
    text: &str,
) -> Result<ParameterValue, String> {
    if text.is_empty() {
        return Err("the value is empty".into());
    }
    let docs = parse_yaml(text)?;
    match docs.as_slice() {
        [one] => parameter_value(declared, one),
        _ => Err("the value is not one YAML value".into()),
    }
}

/// One `<node pattern>: ros__parameters: {...}` entry of a params file.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct FileEntry {
    /// The node-name key, tokens joined with `/` (`**`, `probmap`, `robot1/mapper`).
    pub pattern: String,
    /// The values, names flattened with dots, in file order.
    pub params: Vec<(String, ParameterValue)>,
}

/// The node entries of the params file at `path`, its values typed by `exe`'s declarations, its
/// read and YAML errors naming it.
pub(super) fn read_params_file(
    path: &Path,
    exe: &Executable,
) -> Result<Vec<FileEntry>, ParamError> {
    let file_error = |reason: String| ParamError::ParamsFile {
        path: path.to_path_buf(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| file_error(e.to_string()))?;
    parse_params_yaml(&text, exe).map_err(file_error)
}

/// Parses the text of a params file into its node entries, nested keys flattened with dots (an
/// empty list takes the type `exe` declares).
fn parse_params_yaml(text: &str, exe: &Executable) -> Result<Vec<FileEntry>, String> {
    let docs = parse_yaml(text)?;
    let mut entries = Vec::new();
    for doc in &docs {
        collect_nodes(doc, exe, &mut Vec::new(), &mut entries)?;
    }
    Ok(entries)
}

/// A map key as text; params files have only text keys.
fn key_text(key: &Yaml) -> Result<&str, String> {
    match key {
        Yaml::Scalar { text, .. } => Ok(text),
        other => Err(format!("a key must be text (line {})", other.line())),
    }
}

/// Walks the node-name levels down to `ros__parameters`.
fn collect_nodes(
    node: &Yaml,
    exe: &Executable,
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
            flatten_params(v, exe, &mut String::new(), &mut params)?;
            out.push(FileEntry {
                pattern: path.join("/"),
                params,
            });
        } else {
            path.push(key.trim_matches('/').to_string());
            collect_nodes(v, exe, path, out)?;
            path.pop();
        }
    }
    Ok(())
}

/// The values under `node`, their names `prefix` and the keys down to them joined with dots.
fn flatten_params(
    node: &Yaml,
    exe: &Executable,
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
                flatten_params(v, exe, prefix, out)?;
                prefix.truncate(saved);
            }
            Ok(())
        }
        leaf => {
            let declared = exe.declaration(prefix).map(|d| &d.spec);
            let value =
                parameter_value(declared, leaf).map_err(|e| format!("parameter {prefix}: {e}"))?;
            out.push((prefix.clone(), value));
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::MotionKind;
    use crate::ros::params::testing::{err, run, temp_file, HORIZONS, NAMES};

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
            parse_value_text(None, "[1, 2, 3]"),
            Ok(V::IntegerArray(vec![1, 2, 3]))
        );
        assert!(parse_value_text(None, "[1, a]")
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
    fn lists_parse_from_flow_and_block_sequences_and_empty_ones_take_the_declared_type() {
        use ParameterValue as V;
        let horizons = Some(&HORIZONS.spec);
        assert_eq!(
            parse_value_text(horizons, "[1.0, 2.5]"),
            Ok(V::DoubleArray(vec![1.0, 2.5]))
        );
        assert_eq!(parse_value_text(horizons, "[]"), Ok(V::DoubleArray(vec![])));
        assert_eq!(
            parse_value_text(Some(&NAMES.spec), "[]"),
            Ok(V::StringArray(vec![]))
        );
        assert_eq!(
            parse_value_text(Some(&NAMES.spec), "[a, 'b c']"),
            Ok(V::StringArray(vec!["a".into(), "b c".into()]))
        );
        // rcl refuses a list mixing integers and doubles; the check then converts [1, 2].
        assert!(parse_value_text(horizons, "[1, 2.5]")
            .unwrap_err()
            .contains("mixes types"));
        let dt = crate::ros::params::declaration("dt").map(|d| &d.spec);
        assert!(parse_value_text(dt, "[]")
            .unwrap_err()
            .contains("an empty list has no type"));
        assert!(parse_value_text(None, "[]")
            .unwrap_err()
            .contains("an empty list has no type"));

        let entries = parse_params_yaml(
            "probmap:\n  ros__parameters:\n    a: [p, q]\n    b:\n      - 1.0\n      - 2.5\n",
            &crate::ros::params::PROBMAP_NODE,
        )
        .unwrap();
        assert_eq!(
            entries[0].params,
            [
                (
                    "a".to_string(),
                    V::StringArray(vec!["p".into(), "q".into()])
                ),
                ("b".to_string(), V::DoubleArray(vec![1.0, 2.5])),
            ]
        );
    }

    #[test]
    fn an_empty_list_in_a_params_file_for_a_scalar_parameter_is_refused() {
        let path = temp_file("empty.yaml", "probmap:\n  ros__parameters:\n    dt: []\n");
        let e = err(&["--ros-args", "--params-file", path.to_str().unwrap()]);
        assert!(
            e.contains("empty.yaml") && e.contains("parameter dt: an empty list has no type"),
            "{e}"
        );
    }
}
