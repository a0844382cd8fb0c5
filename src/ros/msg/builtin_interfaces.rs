//! builtin_interfaces: time and durations on the wire.

use ros2_client::Message;
use serde::{Deserialize, Serialize};

use super::RosMessage;

/// A point in time: seconds and nanoseconds since the epoch of its clock (system or simulation).
///
/// [builtin_interfaces/msg/Time](https://github.com/ros2/rcl_interfaces/blob/kilted/builtin_interfaces/msg/Time.msg)
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Time {
    /// Whole seconds (s); negative before the epoch.
    pub sec: i32,
    /// The non-negative sub-second part (ns), in `[0, 10^9)`.
    pub nanosec: u32,
}

impl Time {
    /// Time zero of the clock (also "no stamp" in many ROS tools).
    pub const ZERO: Time = Time { sec: 0, nanosec: 0 };

    /// The time `nanos` nanoseconds after the epoch, split as rclcpp does (`nanosec` always
    /// non-negative; seconds saturate at the `i32` range).
    pub fn from_nanos(nanos: i64) -> Self {
        let sec = nanos.div_euclid(1_000_000_000);
        let nanosec = nanos.rem_euclid(1_000_000_000) as u32;
        Time {
            sec: sec.clamp(i32::MIN as i64, i32::MAX as i64) as i32,
            nanosec,
        }
    }

    /// Nanoseconds since the epoch.
    pub fn to_nanos(self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }

    /// The time `secs` seconds after the epoch, rounded to the nanosecond.
    pub fn from_secs_f64(secs: f64) -> Self {
        Self::from_nanos((secs * 1e9).round() as i64)
    }

    /// Seconds since the epoch (s).
    pub fn as_secs_f64(self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

impl From<ros2_client::builtin_interfaces::Time> for Time {
    fn from(t: ros2_client::builtin_interfaces::Time) -> Self {
        Time::from_nanos(t.to_nanos())
    }
}

impl From<Time> for ros2_client::builtin_interfaces::Time {
    fn from(t: Time) -> Self {
        ros2_client::builtin_interfaces::Time::from_nanos(t.to_nanos())
    }
}

ros_message!(
    Time,
    "builtin_interfaces",
    "Time",
    "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197"
);

/// A signed span of time: seconds plus a non-negative nanosecond part.
///
/// [builtin_interfaces/msg/Duration](https://github.com/ros2/rcl_interfaces/blob/kilted/builtin_interfaces/msg/Duration.msg)
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Duration {
    /// Whole seconds (s).
    pub sec: i32,
    /// The non-negative sub-second part (ns), in `[0, 10^9)`.
    pub nanosec: u32,
}

impl Duration {
    /// The zero span; as a Marker `lifetime` it means "forever".
    pub const ZERO: Duration = Duration { sec: 0, nanosec: 0 };

    /// The span of `secs` seconds, rounded to the nanosecond.
    pub fn from_secs_f64(secs: f64) -> Self {
        let t = Time::from_secs_f64(secs);
        Duration {
            sec: t.sec,
            nanosec: t.nanosec,
        }
    }

    /// The span in seconds (s).
    pub fn as_secs_f64(self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

ros_message!(
    Duration,
    "builtin_interfaces",
    "Duration",
    "RIHS01_e8d009f659816f758b75334ee1a9ca5b5c0b859843261f14c7f937349599d93b"
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_splits_negative_nanos_with_nonnegative_nanosec() {
        let t = Time::from_nanos(-1);
        assert_eq!((t.sec, t.nanosec), (-1, 999_999_999));
        assert_eq!(t.to_nanos(), -1);
        assert_eq!(
            Time::from_secs_f64(2.25),
            Time {
                sec: 2,
                nanosec: 250_000_000
            }
        );
    }
}
