//! Where the node's outputs go: [`Sink`], implemented over DDS publishers by the live node
//! (`wiring.rs`) and by a recording sink in the unit tests.

use std::sync::Arc;

use thiserror::Error;

use crate::ros::msg::{DiagnosticArray, Float32MultiArray, MarkerArray, OccupancyGrid, Time};
use crate::ros::params::LogLevel;

/// An output topic of docs/INTERFACE.md. A driver resolves each to its name once (namespace,
/// remaps).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// `probability_map`: Map_T as an OccupancyGrid.
    Map,
    /// `probability_map_raw`: Map_T at f32 precision.
    MapRaw,
    /// `beliefs/obstacle_<id>`: P_i(c) of obstacle `id` (1..=l).
    Belief(usize),
    /// `beliefs_raw`: every P_i(c) at f32 precision.
    BeliefsRaw,
    /// `predicted/map_<ms>ms`: the map predicted for horizon `i` of `prediction.horizons`
    /// (by position, ascending).
    Predicted(usize),
    /// `predicted/map_<ms>ms_raw`: the same at f32 precision.
    PredictedRaw(usize),
    /// `association`: one status per detection of a scan.
    Association,
    /// `obstacles`: the RViz markers of the detected obstacles.
    Markers,
    /// `/diagnostics`: the node's health.
    Diagnostics,
}

/// One output message, in the buffer the node keeps for it: a sink that keeps the message
/// clones the `Arc` (the DDS writer drops it once the bytes are made, so the next fill reuses
/// the buffer).
#[derive(Debug, Clone, Copy)]
pub enum Message<'a> {
    /// `nav_msgs/OccupancyGrid`.
    Grid(&'a Arc<OccupancyGrid>),
    /// `std_msgs/Float32MultiArray`.
    Array(&'a Arc<Float32MultiArray>),
    /// `diagnostic_msgs/DiagnosticArray`.
    Statuses(&'a Arc<DiagnosticArray>),
    /// `visualization_msgs/MarkerArray`.
    Markers(&'a Arc<MarkerArray>),
}

/// A write that failed (for DDS: the send window is full).
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{0}")]
pub struct PublishError(pub String);

/// Receives every message the node publishes and every log line it sends to rosout. `Send`:
/// the work after a scan's statuses may run on another thread while the loop waits for it
/// (`Probmap::after_statuses`).
pub trait Sink: Send {
    /// Publishes `msg` on `topic` at ROS time `now`.
    fn publish(&mut self, topic: Topic, msg: Message<'_>, now: Time) -> Result<(), PublishError>;

    /// Sends a log line to rosout, as logger `name` at `level`, stamped `stamp`; the logger has
    /// filtered it by level already. A sink without rosout ignores it.
    fn rosout(&mut self, level: LogLevel, stamp: Time, name: &str, text: &str) {
        let _ = (level, stamp, name, text);
    }
}
