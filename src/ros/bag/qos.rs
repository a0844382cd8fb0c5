//! The offered QoS a rosbag2 bag stores per topic, and its YAML form (rosbag2 format version 9).
//!
//! rosbag2 keeps each topic's publisher QoS as YAML text, in the MCAP channel's metadata under
//! `offered_qos_profiles` and in `metadata.yaml`, so that `ros2 bag play` can offer it again (a
//! transient-local map stays latched on replay). Version 9 writes the policies by name
//! (`keep_last`, `reliable`, ...); durations are `{sec, nsec}`, where 0/0 means the default
//! (infinite), as `rosbags` writes them and as `tests/harness/recorder.py` records.

use std::fmt::Write as _;
use std::time::Duration;

use ros2_client::qos::{self, QosProfile};

/// One publisher's QoS as rosbag2 records it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Qos {
    /// History kind.
    pub history: History,
    /// History depth (samples kept for keep-last; 0 for keep-all).
    pub depth: u32,
    /// Reliability kind.
    pub reliability: Reliability,
    /// Durability kind.
    pub durability: Durability,
    /// Deadline; zero means none (infinite).
    pub deadline: Duration,
    /// Lifespan; zero means infinite.
    pub lifespan: Duration,
    /// Liveliness kind.
    pub liveliness: Liveliness,
    /// Liveliness lease; zero means infinite.
    pub liveliness_lease_duration: Duration,
    /// Whether the topic name bypasses ROS naming (always false for probmap's topics).
    pub avoid_ros_namespace_conventions: bool,
}

/// rmw history kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum History {
    /// Keep the last `depth` samples.
    KeepLast,
    /// Keep every sample.
    KeepAll,
}

/// rmw reliability kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reliability {
    /// Lost samples are resent.
    Reliable,
    /// Samples may be lost.
    BestEffort,
}

/// rmw durability kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Durability {
    /// Only samples published while a subscriber is matched reach it.
    Volatile,
    /// Late subscribers get the last `depth` samples (latched).
    TransientLocal,
}

/// rmw liveliness kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Liveliness {
    /// The middleware asserts liveliness.
    Automatic,
    /// The publisher asserts liveliness per topic.
    ManualByTopic,
}

impl From<&QosProfile> for Qos {
    /// The QoS a ros2-client publisher with `profile` offers, as rosbag2 records it.
    fn from(profile: &QosProfile) -> Self {
        let (history, depth) = match profile.history {
            qos::History::KeepLast { depth } => (History::KeepLast, depth as u32),
            qos::History::KeepAll => (History::KeepAll, 0),
        };
        Qos {
            history,
            depth,
            reliability: match profile.reliability {
                qos::Reliability::BestEffort => Reliability::BestEffort,
                qos::Reliability::Reliable { .. } => Reliability::Reliable,
            },
            durability: match profile.durability {
                qos::Durability::Volatile => Durability::Volatile,
                qos::Durability::TransientLocal => Durability::TransientLocal,
            },
            deadline: profile.deadline.unwrap_or(Duration::ZERO),
            lifespan: profile.lifespan.unwrap_or(Duration::ZERO),
            liveliness: match profile.liveliness {
                qos::Liveliness::Automatic => Liveliness::Automatic,
                qos::Liveliness::ManualByTopic => Liveliness::ManualByTopic,
            },
            liveliness_lease_duration: profile.liveliness_lease.unwrap_or(Duration::ZERO),
            avoid_ros_namespace_conventions: false,
        }
    }
}

impl History {
    fn name(self) -> &'static str {
        match self {
            History::KeepLast => "keep_last",
            History::KeepAll => "keep_all",
        }
    }
}

impl Reliability {
    fn name(self) -> &'static str {
        match self {
            Reliability::Reliable => "reliable",
            Reliability::BestEffort => "best_effort",
        }
    }
}

impl Durability {
    fn name(self) -> &'static str {
        match self {
            Durability::Volatile => "volatile",
            Durability::TransientLocal => "transient_local",
        }
    }
}

impl Liveliness {
    fn name(self) -> &'static str {
        match self {
            Liveliness::Automatic => "automatic",
            Liveliness::ManualByTopic => "manual_by_topic",
        }
    }
}

/// `profiles` as a YAML block sequence, each line after the first indented by `indent` spaces
/// (the first line is not indented: it follows a key or starts the text); `[]` when empty.
/// The keys are in rosbag2's order.
pub(crate) fn to_yaml(profiles: &[Qos], indent: usize) -> String {
    if profiles.is_empty() {
        return "[]".to_owned();
    }
    let pad = " ".repeat(indent);
    let mut out = String::new();
    for (i, q) in profiles.iter().enumerate() {
        let first = if i == 0 { "" } else { pad.as_str() };
        let lines = [
            format!("{first}- history: {}", q.history.name()),
            format!("{pad}  depth: {}", q.depth),
            format!("{pad}  reliability: {}", q.reliability.name()),
            format!("{pad}  durability: {}", q.durability.name()),
            time_yaml(&pad, "deadline", q.deadline),
            time_yaml(&pad, "lifespan", q.lifespan),
            format!("{pad}  liveliness: {}", q.liveliness.name()),
            time_yaml(
                &pad,
                "liveliness_lease_duration",
                q.liveliness_lease_duration,
            ),
            format!(
                "{pad}  avoid_ros_namespace_conventions: {}",
                q.avoid_ros_namespace_conventions
            ),
        ];
        for line in lines {
            if !out.is_empty() {
                out.push('\n');
            }
            out.push_str(&line);
        }
    }
    out
}

fn time_yaml(pad: &str, key: &str, d: Duration) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "{pad}  {key}:\n{pad}    sec: {}\n{pad}    nsec: {}",
        d.as_secs(),
        d.subsec_nanos()
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use ros2_client::qos::WhenFull;

    fn latched() -> QosProfile {
        QosProfile::publisher_default()
            .reliability_reliable(WhenFull::Fail)
            .durability(qos::Durability::TransientLocal)
            .history(qos::History::KeepLast { depth: 1 })
    }

    #[test]
    fn a_latched_publisher_is_recorded_as_reliable_transient_local_depth_1() {
        let q = Qos::from(&latched());
        assert_eq!(q.history, History::KeepLast);
        assert_eq!(q.depth, 1);
        assert_eq!(q.reliability, Reliability::Reliable);
        assert_eq!(q.durability, Durability::TransientLocal);
        assert_eq!(q.deadline, Duration::ZERO);
    }

    #[test]
    fn yaml_has_rosbag2_keys_in_order_and_indents_every_line_after_the_first() {
        let q = Qos::from(&latched());
        let text = to_yaml(&[q, q], 4);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "- history: keep_last");
        assert_eq!(lines[1], "      depth: 1");
        assert_eq!(lines[3], "      durability: transient_local");
        assert_eq!(lines[4], "      deadline:");
        assert_eq!(lines[5], "        sec: 0");
        assert_eq!(lines[14], "      avoid_ros_namespace_conventions: false");
        assert_eq!(lines[15], "    - history: keep_last");
        assert_eq!(lines.len(), 30);
        assert_eq!(to_yaml(&[], 0), "[]");
    }

    #[test]
    fn yaml_parses_back_to_the_same_values() {
        let mut q = Qos::from(&latched());
        q.deadline = Duration::new(2, 500);
        let doc = &yaml_rust2::YamlLoader::load_from_str(&to_yaml(&[q], 0)).unwrap()[0];
        let item = &doc[0];
        assert_eq!(item["history"].as_str(), Some("keep_last"));
        assert_eq!(item["depth"].as_i64(), Some(1));
        assert_eq!(item["deadline"]["sec"].as_i64(), Some(2));
        assert_eq!(item["deadline"]["nsec"].as_i64(), Some(500));
        assert_eq!(
            item["avoid_ros_namespace_conventions"].as_bool(),
            Some(false)
        );
    }
}
