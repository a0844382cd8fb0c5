//! The QoS profiles of docs/INTERFACE.md.

use ros2_client::qos::{Durability, History, QosProfile, Reliability, WhenFull};

use super::INPUT_DEPTH;
use crate::ros::tf::Kind;

/// Inputs: best-effort (matching reliable and sensor-data publishers alike, as Nav2 does) or,
/// with `input_qos: reliable`, reliable; volatile, keep-last 10.
pub fn input_qos(reliable: bool) -> QosProfile {
    let q = QosProfile::subscription_default().history(History::KeepLast { depth: INPUT_DEPTH });
    if reliable {
        q.reliability_reliable(WhenFull::DEFAULT)
    } else {
        q.reliability_best_effort()
    }
}

/// Reliable, volatile, keep-last `depth`. A full send window (8192 samples unacknowledged: a
/// reader that stopped) fails the write at once instead of stalling the loop.
pub fn reliable_qos(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// The maps: reliable, transient local, depth 1, so a late subscriber gets the latest map.
pub fn latched_qos() -> QosProfile {
    reliable_qos(1).durability(Durability::TransientLocal)
}

/// `/tf` and `/tf_static` as tf2's listeners take them: reliable keep-last 100, `/tf_static`
/// transient local (the static transforms are published once, latched).
pub fn tf_qos(kind: Kind) -> QosProfile {
    let q = QosProfile::subscription_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .history(History::KeepLast { depth: 100 });
    match kind {
        Kind::Dynamic => q.durability(Durability::Volatile),
        Kind::Static => q.durability(Durability::TransientLocal),
    }
}

/// `/clock`: best-effort keep-last 10 matches both rclcpp's clock QoS (best-effort) and
/// reliable publishers.
pub fn clock_qos() -> QosProfile {
    QosProfile::subscription_default()
        .history(History::KeepLast { depth: 10 })
        .reliability(Reliability::BestEffort)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn qos_profiles_follow_the_interface() {
        assert_eq!(input_qos(false).reliability, Reliability::BestEffort);
        assert_eq!(input_qos(false).history, History::KeepLast { depth: 10 });
        assert!(matches!(
            input_qos(true).reliability,
            Reliability::Reliable { .. }
        ));
        let latched = latched_qos();
        assert!(matches!(latched.reliability, Reliability::Reliable { .. }));
        assert_eq!(latched.durability, Durability::TransientLocal);
        assert_eq!(latched.history, History::KeepLast { depth: 1 });
        assert_eq!(reliable_qos(50).durability, Durability::Volatile);
        assert_eq!(reliable_qos(50).history, History::KeepLast { depth: 50 });
    }
}
