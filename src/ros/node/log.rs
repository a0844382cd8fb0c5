//! The logger: rosout stamped with ROS time and stderr, with throttling.

use std::time::{Duration, Instant};

use ros2_client::log::LogLevel;
use ros2_client::rosout::{NodeLoggingHandle, RosoutRaw};

use crate::ros::msg::Time;
use crate::ros::params::{LogLevel as ParamsLogLevel, LogSettings};

/// The same kind of refusal is logged to rosout at most this often (the counters count all).
pub(super) const LOG_THROTTLE: Duration = Duration::from_secs(1);

/// rosout logging stamped with ROS time, echoed on stderr in rclcpp's console format;
/// `--log-level`, `--disable-rosout-logs` and `--disable-stdout-logs` apply.
pub(super) struct Logger {
    /// `None` in the unit tests, which run without DDS.
    pub(super) handle: Option<NodeLoggingHandle>,
    pub(super) name: String,
    pub(super) settings: LogSettings,
    pub(super) last: Vec<(&'static str, Instant)>,
}

impl Logger {
    pub(super) fn log(&self, level: LogLevel, stamp: Time, msg: &str) {
        let min = match self.settings.level {
            ParamsLogLevel::Debug => LogLevel::Debug,
            ParamsLogLevel::Info => LogLevel::Info,
            ParamsLogLevel::Warn => LogLevel::Warn,
            ParamsLogLevel::Error => LogLevel::Error,
            ParamsLogLevel::Fatal => LogLevel::Fatal,
        };
        // LogLevel's discriminants are the rcl severities (10 debug .. 50 fatal).
        if (level as u8) < (min as u8) {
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
        if let Some(handle) = self.handle.as_ref().filter(|_| self.settings.rosout) {
            handle.rosout_raw(stamp.into(), level, &self.name, msg, file!(), "", line!());
        }
    }

    /// Logs unless the same `kind` was logged within [`LOG_THROTTLE`].
    pub(super) fn log_throttled(
        &mut self,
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
        self.log(level, stamp, msg);
    }
}
