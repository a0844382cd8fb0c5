//! The `--ros-args` parser: params files, `-p`, `-r` (with `__node` and `__ns`), the logging
//! options, each checked for its form; the values themselves are checked later, against the
//! declarations.

use std::path::PathBuf;

use ros2_client::parameters::ParameterValue;

use super::check::ParamError;
use super::declare::Executable;
use super::names::{valid_name, valid_namespace, valid_token};
use super::yaml::parse_value_text;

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

/// A [`ParamError::Argument`] naming `arg`.
fn arg_error(arg: &str, reason: impl Into<String>) -> ParamError {
    ParamError::Argument {
        arg: arg.to_string(),
        reason: reason.into(),
    }
}

/// A source of parameter values, in command-line order.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Source {
    /// `--params-file FILE`.
    File(PathBuf),
    /// `-p [NODE:]NAME:=VALUE`.
    Param {
        /// Only for the node of this name, else for every node.
        node: Option<String>,
        /// The parameter, as given.
        name: String,
        /// The value, typed as YAML.
        value: ParameterValue,
    },
}

/// The command line, its forms checked.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct ParsedArgs {
    /// The executable whose command line this is.
    pub exe: &'static Executable,
    /// `-h` / `--help` was given.
    pub help: bool,
    /// `-r __node:=NAME`, else the executable's node name.
    pub node_name: String,
    /// `-r __ns:=/NS`, else `/`.
    pub namespace: String,
    /// The topic remaps, in order.
    pub remaps: Vec<Remap>,
    /// The params files and `-p` values, in order.
    pub sources: Vec<Source>,
    /// The logging options.
    pub log: LogSettings,
}

impl ParsedArgs {
    /// An empty command line of `exe`.
    fn new(exe: &'static Executable) -> Self {
        ParsedArgs {
            exe,
            help: false,
            node_name: exe.node_name.to_string(),
            namespace: "/".to_string(),
            remaps: Vec::new(),
            sources: Vec::new(),
            log: LogSettings::default(),
        }
    }
}

/// Which part of the command line an argument is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Section {
    /// Before `--ros-args`, or after `--`: the program's own arguments.
    Program,
    /// After `--ros-args`, up to `--` or the end.
    Ros,
}

/// Parses the command line of `exe` (without the program name). Each option's form is checked
/// here; the parameter values are checked later, against their declarations.
pub(super) fn parse_args(
    args: &[String],
    exe: &'static Executable,
) -> Result<ParsedArgs, ParamError> {
    let mut parsed = ParsedArgs::new(exe);
    let mut section = Section::Program;
    let mut rest = args.iter();
    while let Some(arg) = rest.next() {
        section = match section {
            Section::Program => parsed.program_argument(arg)?,
            Section::Ros => parsed.ros_argument(arg, &mut rest)?,
        };
    }
    Ok(parsed)
}

impl ParsedArgs {
    /// An argument outside `--ros-args`: the node takes none but `--help`.
    fn program_argument(&mut self, arg: &str) -> Result<Section, ParamError> {
        match arg {
            "--ros-args" => Ok(Section::Ros),
            "-h" | "--help" => {
                self.help = true;
                Ok(Section::Program)
            }
            _ => Err(arg_error(
                arg,
                format!(
                    "{} takes no arguments of its own; ROS arguments go after --ros-args",
                    self.exe.program
                ),
            )),
        }
    }

    /// One ROS argument; an option's operand is taken from `rest`.
    fn ros_argument(
        &mut self,
        arg: &str,
        rest: &mut std::slice::Iter<'_, String>,
    ) -> Result<Section, ParamError> {
        let mut operand = |what: &str| {
            rest.next()
                .cloned()
                .ok_or_else(|| arg_error(arg, format!("needs {what}")))
        };
        match arg {
            "--" => return Ok(Section::Program),
            "--ros-args" => {}
            "-h" | "--help" => self.help = true,
            "--params-file" => self.sources.push(Source::File(operand("a file")?.into())),
            "-p" | "--param" => self.param(&operand("NAME:=VALUE")?)?,
            "-r" | "--remap" => self.remap(&operand("FROM:=TO")?)?,
            "--log-level" => {
                self.log.level = log_level(&operand("a level (debug, info, warn, error, fatal)")?)?
            }
            "--enable-rosout-logs" => self.log.rosout = true,
            "--disable-rosout-logs" => self.log.rosout = false,
            "--enable-stdout-logs" => self.log.stdout = true,
            "--disable-stdout-logs" => self.log.stdout = false,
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
        Ok(Section::Ros)
    }

    /// `-p [NODE:]NAME:=VALUE`, the value typed as YAML.
    fn param(&mut self, rule: &str) -> Result<(), ParamError> {
        let (node, name, value) = split_rule(rule)
            .ok_or_else(|| arg_error(rule, "a parameter is given as NAME:=VALUE"))?;
        let declared = self.exe.declaration(&name).map(|d| &d.spec);
        let value = parse_value_text(declared, &value).map_err(|reason| ParamError::Argument {
            arg: format!("-p {rule}"),
            reason,
        })?;
        self.sources.push(Source::Param { node, name, value });
        Ok(())
    }

    /// `-r [NODE:]FROM:=TO`: the node's name (`__node`, `__name`), its namespace (`__ns`), or a
    /// topic remap.
    fn remap(&mut self, rule: &str) -> Result<(), ParamError> {
        let (node, from, to) =
            split_rule(rule).ok_or_else(|| arg_error(rule, "a remap is given as FROM:=TO"))?;
        let arg = format!("-r {rule}");
        // A `NODE:__node:=` rule for another node of the process is not ours; a prefixed topic
        // rule is kept and matched against the final name in `NodeParams::resolve_name`.
        let special = from.starts_with("__");
        if special && node.as_deref().is_some_and(|n| n != self.exe.node_name) {
            return Ok(());
        }
        match from.as_str() {
            "__node" | "__name" => self.node_name = node_name(&arg, to)?,
            "__ns" => self.namespace = namespace(&arg, to)?,
            _ if special => return Err(arg_error(&arg, "unknown special remap")),
            _ => self.remaps.push(topic_remap(&arg, node, from, to)?),
        }
        Ok(())
    }
}

/// The node name of `-r __node:=NAME`: one name token.
fn node_name(arg: &str, name: String) -> Result<String, ParamError> {
    if valid_token(&name) {
        Ok(name)
    } else {
        Err(arg_error(
            arg,
            "a node name is letters, digits and _, not starting with a digit",
        ))
    }
}

/// The namespace of `-r __ns:=/NS`, without a trailing `/`.
fn namespace(arg: &str, ns: String) -> Result<String, ParamError> {
    if !valid_namespace(&ns) {
        return Err(arg_error(
            arg,
            "a namespace is absolute (/NS), its tokens letters, digits and _",
        ));
    }
    Ok(if ns.len() > 1 {
        ns.trim_end_matches('/').to_string()
    } else {
        ns
    })
}

/// A topic remap rule, both names valid topic names.
fn topic_remap(
    arg: &str,
    node: Option<String>,
    from: String,
    to: String,
) -> Result<Remap, ParamError> {
    for n in [&from, &to] {
        if !valid_name(n) {
            return Err(arg_error(arg, format!("{n:?} is not a valid topic name")));
        }
    }
    Ok(Remap { node, from, to })
}

/// The level of `--log-level [LOGGER:=]LEVEL`. `LOGGER:=LEVEL` sets one logger; only ours is
/// ours to honour, so the logger name is not looked at.
fn log_level(operand: &str) -> Result<LogLevel, ParamError> {
    let level = operand.split_once(":=").map_or(operand, |(_, l)| l);
    LogLevel::parse(level).ok_or_else(|| {
        arg_error(
            &format!("--log-level {operand}"),
            "the level is one of debug, info, warn, error, fatal",
        )
    })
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::MotionKind;
    use crate::ros::params::testing::{err, run};
    use crate::ros::params::{Invocation, NodeParams};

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
}
