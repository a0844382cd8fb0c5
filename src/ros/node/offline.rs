//! The node's state machine driven by a caller that owns time and the inputs, without DDS:
//! `probmap_replay` feeds it a bag's messages in order and writes what it publishes.

use super::health::Counters;
use super::inputs::ReadyInputs;
use super::log::Logger;
use super::sink::Sink;
use super::state::{new_estimator, Probmap};
use super::NodeError;
use crate::ros::clock::Nanos;
use crate::ros::msg::{Clock, Odometry, PoseArray, PoseStamped, TFMessage, Time};
use crate::ros::params::NodeParams;
use crate::ros::tf::Kind;

/// The probmap node on simulated time, every output through `S`: the same `Probmap` the live
/// node runs, its `/clock`, poses and scans handed over one at a time, each as the live node
/// handles it when it arrives.
pub struct OfflineNode<S: Sink> {
    probmap: Probmap<S>,
}

/// Nothing waits in a reader: the caller hands every message over in turn.
struct NoneWaiting;

impl ReadyInputs for NoneWaiting {
    fn ready_pose(&mut self) -> Option<Result<PoseStamped, String>> {
        None
    }

    fn ready_scan(&mut self) -> Option<Result<PoseArray, String>> {
        None
    }
}

impl<S: Sink> OfflineNode<S> {
    /// The node `settings` describe, on simulated time whatever `use_sim_time` says (ROS time
    /// is the caller's `/clock`), publishing through `sink`. Logs its startup line as the
    /// node does; a bad configuration is refused here.
    pub fn new(mut settings: NodeParams, sink: S, startup: &str) -> Result<Self, NodeError> {
        settings.use_sim_time = true;
        let estimator = new_estimator(&settings)?;
        let fqn = settings.fully_qualified_name();
        let log = Logger::new(
            fqn.trim_start_matches('/').replace('/', "."),
            settings.log.clone(),
        );
        let health_name = format!("{}: health", fqn.trim_start_matches('/'));
        let mut probmap = Probmap::new(settings, estimator, sink, log, health_name);
        probmap.start(startup)?;
        Ok(OfflineNode { probmap })
    }

    /// A `/clock` at `t`: time starts, advances (every tick it passes runs) or jumps back.
    pub fn on_clock(&mut self, t: Time) {
        self.probmap.on_clock(Clock { clock: t }, &mut NoneWaiting);
    }

    /// A pose on the node's `pose` input.
    pub fn on_pose(&mut self, msg: PoseStamped) {
        self.probmap.on_pose(msg);
    }

    /// An odometry message on the node's `odom` input (`pose_source: odometry`).
    pub fn on_odometry(&mut self, msg: Odometry) {
        self.probmap.on_odometry(msg);
    }

    /// A `/tf` or `/tf_static` message (`pose_source: tf`), as `kind` says.
    pub fn on_tf(&mut self, msg: &TFMessage, kind: Kind) {
        self.probmap.on_tf(msg, kind);
    }

    /// Runs the pending forecast (`prediction.horizons`) to its end, publishing each horizon's
    /// map: what the live node's loop does stop by stop while no input waits. Called after
    /// each input, it is a node whose forecast always finishes before the next input comes.
    pub fn finish_forecast(&mut self) {
        while self.probmap.forecast_pending() {
            self.probmap.advance_forecast();
        }
    }

    /// A scan on the node's `detections` input.
    pub fn on_scan(&mut self, msg: PoseArray) {
        self.probmap.on_scan(msg);
    }

    /// A pose on `<name>/pose` of vehicle `vehicle` (its index in `vehicles`; 0 is the one
    /// default vehicle's `pose`).
    pub fn on_vehicle_pose(&mut self, vehicle: usize, msg: PoseStamped) {
        self.probmap.on_vehicle_pose(vehicle, msg);
    }

    /// An odometry message on `<name>/odom` of vehicle `vehicle`.
    pub fn on_vehicle_odometry(&mut self, vehicle: usize, msg: Odometry) {
        self.probmap.on_vehicle_odometry(vehicle, msg);
    }

    /// A scan on `<name>/detections` of vehicle `vehicle`: applied, or waiting for the other
    /// vehicles' as the live node's do (`scan_reorder_window`).
    pub fn on_vehicle_scan(&mut self, vehicle: usize, msg: PoseArray) {
        self.probmap.on_vehicle_scan(vehicle, msg);
    }

    /// A message on `topic` that could not be decoded: counted and logged, as the node does.
    pub fn on_malformed(&mut self, topic: &'static str, e: impl std::fmt::Display) {
        self.probmap.on_malformed(topic, e);
    }

    /// ROS time now, `None` before the first `/clock`.
    pub fn now(&self) -> Option<Nanos> {
        self.probmap.clock.now()
    }

    /// What the node received, applied and refused so far.
    pub fn counters(&self) -> &Counters {
        &self.probmap.counters
    }

    /// The sink, for the caller to read or finish.
    pub fn sink(&mut self) -> &mut S {
        &mut self.probmap.sink
    }

    /// Logs `msg` at INFO, as the node does, stamped with ROS time now.
    pub fn log_info(&mut self, msg: &str) {
        self.probmap.log_info(msg);
    }

    /// The sink, the node dropped.
    pub fn into_sink(self) -> S {
        self.probmap.sink
    }
}
