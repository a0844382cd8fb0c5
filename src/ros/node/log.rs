//! The logger: stderr in rclcpp's console format, and rosout through the [`Sink`], with
//! throttling. A driver without DDS logs to stderr only.

use std::time::{Duration, Instant};

use super::sink::Sink;
use crate::ros::msg::Time;
use crate::ros::params::{LogLevel, LogSettings};

/// The same kind of refusal is logged to rosout at most this often (the counters count all).
const LOG_THROTTLE: Duration = Duration::from_secs(1);

/// Logging stamped with ROS time, echoed on stderr in rclcpp's console format;
/// `--log-level`, `--disable-rosout-logs` and `--disable-stdout-logs` apply.
pub(super) struct Logger {
    name: String,
    settings: LogSettings,
    last: Vec<(&'static str, Instant)>,
}

impl Logger {
    /// A logger named `name` (rcl's dotted form, `ns.node`).
    pub(super) fn new(name: String, settings: LogSettings) -> Self {
        Logger {
            name,
            settings,
            last: Vec::new(),
        }
    }

    pub(super) fn log(&self, sink: &mut impl Sink, level: LogLevel, stamp: Time, msg: &str) {
        if level < self.settings.level {
            return;
        }
        let tag = match level {
            LogLevel::Debug => "DEBUG",
            LogLevel::Info => "INFO",
            LogLevel::Warn => "WARN",
            LogLevel::Error => "ERROR",
            LogLevel::Fatal => "FATAL",
        };
        if self.settings.stdout {
            eprintln!(
                "[{tag}] [{}.{:09}] [{}]: {msg}",
                stamp.sec, stamp.nanosec, self.name
            );
        }
        if self.settings.rosout {
            sink.rosout(level, stamp, &self.name, msg);
        }
    }

    /// Logs unless the same `kind` was logged within [`LOG_THROTTLE`].
    pub(super) fn log_throttled(
        &mut self,
        sink: &mut impl Sink,
        kind: &'static str,
        level: LogLevel,
        stamp: Time,
        msg: &str,
    ) {
        let now = Instant::now();
        match self.last.iter_mut().find(|(k, _)| *k == kind) {
            Some((_, at)) if now.duration_since(*at) < LOG_THROTTLE => return,
            Some((_, at)) => *at = now,
            None => self.last.push((kind, now)),
        }
        self.log(sink, level, stamp, msg);
    }
}
