//! probmap_replay: replay a recorded bag through the node's state machine into a new bag.
//!
//! `probmap_replay IN OUT [--ros-args ...]`; see `probmap::ros::replay` and docs/INTERFACE.md
//! "probmap_replay". Exit codes as probmap_node's: 0 on success (or `--help`); 2 for a bad
//! command line or parameter, with one line on stderr naming it; 1 when the replay fails (a
//! bag that cannot be read, a missing or mistyped input topic, OUT existing), nothing written.

use std::io::{IsTerminal, Write};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use probmap::ros::params::help_text;
use probmap::ros::params::Invocation;
use probmap::ros::replay::{self, Progress, ReplayError};

const USAGE: &str = "usage: probmap_replay IN OUT [--ros-args ...]

Replays the node's inputs recorded in IN (a rosbag2 directory or .mcap file: pose, or odom, or
/tf and /tf_static, as pose_source says; detections and /clock, resolved with the namespace and
-r remaps) through the node's estimator, offline and
deterministically, and writes every message the node would publish into OUT (a rosbag2
directory, or a lone file if OUT ends in .mcap). OUT must not exist. The parameters are the
node's:

";

fn main() -> ExitCode {
    let args = match replay::parse_args(std::env::args().skip(1)) {
        Ok(Invocation::Help) => {
            print!("{USAGE}{}", help_text());
            return ExitCode::SUCCESS;
        }
        Ok(Invocation::Run(args)) => args,
        Err(e) => {
            eprintln!("probmap_replay: {e}");
            return ExitCode::from(2);
        }
    };
    let mut line = ProgressLine::new();
    let result = replay::replay(&args, &mut |p| line.show(p));
    line.clear();
    match result {
        Ok(summary) => {
            let c = &summary.counters;
            eprintln!(
                "probmap_replay: wrote {} messages to {} from {} inputs ({} scans applied, {} rejected, {} dropped stale; {} poses rejected; {} malformed)",
                summary.outputs,
                summary.output.display(),
                summary.inputs,
                c.scans_applied,
                c.scans_rejected,
                c.scans_dropped_stale,
                c.poses_rejected,
                c.malformed_messages,
            );
            ExitCode::SUCCESS
        }
        Err(e @ (ReplayError::Usage(_) | ReplayError::Params(_) | ReplayError::Node(_))) => {
            eprintln!("probmap_replay: {e}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("probmap_replay: {e}");
            ExitCode::from(1)
        }
    }
}

/// One line on stderr, rewritten at most ten times a second, when stderr is a terminal.
struct ProgressLine {
    tty: bool,
    last: Option<Instant>,
}

impl ProgressLine {
    fn new() -> Self {
        ProgressLine {
            tty: std::io::stderr().is_terminal(),
            last: None,
        }
    }

    fn show(&mut self, p: Progress) {
        let due = self
            .last
            .is_none_or(|t| t.elapsed() >= Duration::from_millis(100));
        if !self.tty || !due {
            return;
        }
        self.last = Some(Instant::now());
        let percent = if p.total > 0 {
            100.0 * p.done as f64 / p.total as f64
        } else {
            100.0
        };
        let now = p
            .now
            .map_or_else(|| "-".to_string(), |t| format!("{:.1} s", t as f64 * 1e-9));
        let mut err = std::io::stderr();
        let _ = write!(
            err,
            "\r\x1b[Kprobmap_replay: {percent:5.1} % ({} of {} inputs), ROS time {now}",
            p.done, p.total
        );
        let _ = err.flush();
    }

    fn clear(&self) {
        if self.tty && self.last.is_some() {
            let _ = write!(std::io::stderr(), "\r\x1b[K");
        }
    }
}
