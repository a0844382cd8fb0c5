//! The node: its DDS participant, topics and QoS (docs/INTERFACE.md), and the one loop that owns the
//! estimator.
//!
//! One task on a current-thread tokio runtime (`wiring.rs`) selects over the signals, `/clock`,
//! the pose (or odometry) and detection subscriptions, the prediction timer and the diagnostics timer, and
//! hands each event to `Probmap` (`state.rs`), which owns the estimator and every output buffer
//! and knows nothing of DDS: it publishes through a [`Sink`]. No locks around the math, no copies
//! of the state. The parameter services ([`ParameterServices`](crate::ros::params::services::ParameterServices)) run beside it as a
//! second task on the same thread; they only read the parameters the node started with.
//!
//! Input handling, as documented in docs/INTERFACE.md and counted in `/diagnostics`:
//! - a pose with a non-finite position, a bad quaternion ([`convert::yaw_of`](crate::ros::convert::yaw_of)), a frame other
//!   than `frame_id`, or a stamp older than the newest pose is refused; with `pose_source:
//!   odometry` the pose is an Odometry's on `odom`, refused as well when its frames are not
//!   `frame_id` and `base_frame` (or an empty child) ([`odometry::vehicle_pose`](crate::ros::odometry::vehicle_pose));
//!   with `pose_source: tf` each `/tf` and `/tf_static` transform is a pose input, refused alone as
//!   the [`TfBuffer`](crate::ros::tf::TfBuffer) refuses it (a loop, a second parent), and a scan in a
//!   frame TF does not link to `frame_id` at its stamp is refused whole;
//! - a scan is refused whole (every detection gets a `rejected` status) when ROS time has not
//!   started (no `/clock` yet), when its frame is neither `frame_id` nor `base_frame`, when it is
//!   stamped more than [`FUTURE_TOLERANCE`] ahead of ROS time, when there is no vehicle pose at its
//!   stamp ([`PoseHistory`](crate::ros::pose_history::PoseHistory)), or when the estimator refuses it (`ScanError`); a stale scan
//!   (older than the pose history, or `ScanError::TooOld`) is counted as dropped, not rejected;
//! - a scan of more than [`MAX_DETECTIONS_PER_SCAN`] detections is refused whole without
//!   statuses (a broken sensor; one status per detection would be a flood of its own);
//! - within an accepted scan, a detection with a non-finite position, a bad quaternion, or a
//!   position outside the field is rejected alone by the node; the estimator rejects alone a
//!   detection outside the sensor cone so far that its likelihood has no mass on any cell the
//!   cone covers (one nearer is accepted, its likelihood cut to the cone), and one for which no
//!   obstacle is left (each obstacle takes at most one detection of a scan). The others are
//!   applied, and the scan's negative information with them. An empty scan is negative
//!   information only.
//!
//! With `vehicles` each vehicle has its own `<name>/pose` (or `odom`) and `<name>/detections`,
//! its frame `<name>/<base_frame>`, pose history and sensor ([`Vehicle`]); their scans feed the
//! one estimator in stamp order, each waiting at most `scan_reorder_window` for an older one of
//! another vehicle (`reorder.rs`).
//!
//! Every scan needs the vehicle pose at its stamp, a map-frame one too (the sensor cone);
//! the pose is interpolated in the history, or the newest one held for `pose_timeout`. The status
//! of a detection rejected before the transform carries x, y, yaw as received (in its frame).
//!
//! Time: ROS time is the system clock, or with `use_sim_time` the latest `/clock` (the first
//! one starts the estimator and the timer; a jump back restarts both, clears the pose history
//! and is logged as a WARN that turns `/diagnostics` WARN as a refusal does; poses that came
//! before the first `/clock` are kept). The timer predicts to "now"
//! every dt of ROS time and publishes the maps, stamped with the beliefs' time; so does every
//! applied scan. Before it predicts, a tick handles the poses and scans already waiting in the
//! readers, so that a `/clock` taken ahead of them cannot age a scan into a stale drop.

mod health;
mod inputs;
mod log;
mod offline;
mod outputs;
mod prediction;
mod qos;
mod reorder;
mod sink;
mod state;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod tick_tests;
#[cfg(test)]
mod vehicle_tests;
mod vehicles;
mod wiring;

use std::time::Duration;

use thiserror::Error;

use crate::error::ConfigError;
use crate::ros::clock::{Nanos, NANOS_PER_SEC};
use crate::ros::params::NodeParams;

pub use self::health::{Counters, Health};
pub use self::offline::OfflineNode;
pub use self::qos::{clock_qos, input_qos, latched_qos, reliable_qos};
pub use self::sink::{Message, PublishError, Sink, Topic};
pub use self::vehicles::Vehicle;
pub use self::wiring::{context_from_env, create_node, describe, domain_id, localhost_only};

/// Most detections one scan may hold. More than l detections happen (false alarms), hundreds
/// mean a broken sensor; the joint association's cost grows with the cube of the count.
pub const MAX_DETECTIONS_PER_SCAN: usize = 256;

/// How far ahead of ROS time a scan may be stamped (clock skew between machines); further ahead
/// would predict the beliefs into the future.
pub const FUTURE_TOLERANCE: Nanos = NANOS_PER_SEC;

/// How long after the newest pose a scan may be stamped and still use it (zero-order hold),
/// from `pose_timeout` (s): 0 is no limit, the newest pose held forever (a fixed sensor).
pub(super) fn pose_hold(pose_timeout: f64) -> Option<Nanos> {
    (pose_timeout > 0.0).then(|| crate::ros::clock::nanos_from_secs(pose_timeout))
}

/// How much pose history is kept beyond `max_scan_age` (s): scans that old are still applied,
/// and need the pose at their stamp.
const POSE_HISTORY_MARGIN: Nanos = NANOS_PER_SEC;

/// Most poses kept (bounds the memory of a fast pose publisher).
const POSE_HISTORY_CAPACITY: usize = 4096;

/// History depth of the pose and detection subscriptions; also the most messages of each a
/// tick takes from them before predicting (see [`Probmap::take_ready`]).
const INPUT_DEPTH: usize = 10;

/// Most ticks one `/clock` may run in turn on simulated time (docs/INTERFACE.md "Time"): 1000,
/// 500 s of ROS time at the default dt of 0.5 s. A `/clock` further ahead than that (a simulator
/// skipping ahead, a bag started late) is logged at WARN and predicted to in one tick, as one
/// long prediction (the long-run belief beyond `max_prediction_horizon`); catching up tick by
/// tick would hold the loop, signals included, for seconds.
pub const MAX_CATCH_UP_TICKS: i64 = 1000;

/// A refusal makes `/diagnostics` WARN for this long (wall time).
pub const REFUSAL_WARN_WINDOW: Duration = Duration::from_secs(5);

/// Time given to DDS to announce the node's departure before the participant is dropped.
const SHUTDOWN_GRACE: Duration = Duration::from_millis(250);

/// Period of `/diagnostics` (wall time).
const DIAGNOSTICS_PERIOD: Duration = Duration::from_secs(1);

/// What stops the node from starting or running.
#[derive(Debug, Error)]
pub enum NodeError {
    /// The estimator refused its configuration.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// `ROS_DOMAIN_ID` is not a domain RustDDS can use.
    #[error("ROS_DOMAIN_ID {0:?} is not an integer in 0..=232")]
    DomainId(String),
    /// A node or topic name that ROS does not accept.
    #[error("Invalid ROS name {name:?}: {reason}")]
    Name {
        /// The name.
        name: String,
        /// Why.
        reason: String,
    },
    /// DDS entities could not be created.
    #[error("DDS: {0}")]
    Dds(String),
    /// The runtime or a signal handler could not be set up.
    #[error("Runtime: {0}")]
    Runtime(#[from] std::io::Error),
}

/// A DDS or ros2-client error as the node's error.
pub(crate) fn dds<E: std::fmt::Display>(e: E) -> NodeError {
    NodeError::Dds(e.to_string())
}

// Running

/// Runs the node until SIGINT or SIGTERM; then drops the DDS participant (peers see it leave)
/// and returns.
pub fn run(settings: NodeParams) -> Result<(), NodeError> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(wiring::run_node(settings))
}
