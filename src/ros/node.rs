//! The node: its DDS participant, topics and QoS (docs/INTERFACE.md), and the one loop that owns the
//! estimator.
//!
//! One task on a current-thread tokio runtime selects over the signals, `/clock`, the pose and
//! detection subscriptions, the prediction timer and the diagnostics timer, and hands each event
//! to `Probmap`, which owns the estimator and every output buffer: no locks around the math,
//! no copies of the state. The parameter services ([`ParameterServices`]) run beside it as a
//! second task on the same thread; they only read the parameters the node started with.
//!
//! Input handling, as documented in docs/INTERFACE.md and counted in `/diagnostics`:
//! - a pose with a non-finite position, a bad quaternion ([`convert::yaw_of`]), a frame other
//!   than `frame_id`, or a stamp older than the newest pose is refused;
//! - a scan is refused whole (every detection gets a `rejected` status) when ROS time has not
//!   started (no `/clock` yet), when its frame is neither `frame_id` nor `base_frame`, when it is
//!   stamped more than [`FUTURE_TOLERANCE`] ahead of ROS time, when there is no vehicle pose at its
//!   stamp ([`PoseHistory`]), or when the estimator refuses it (`ScanError`); a stale scan
//!   (older than the pose history, or `ScanError::TooOld`) is counted as dropped, not rejected;
//! - a scan of more than [`MAX_DETECTIONS_PER_SCAN`] detections is refused whole without
//!   statuses (a broken sensor; one status per detection would be a flood of its own);
//! - within an accepted scan, a detection with a non-finite position, a bad quaternion, or a
//!   position outside the field is rejected alone; the others are applied, and the scan's
//!   negative information with them. An empty scan is negative information only.
//!
//! Every scan needs the vehicle pose at its stamp, a map-frame one too (the sensor cone);
//! the pose is interpolated in the history, or the newest one held for [`POSE_HOLD`]. The status
//! of a detection rejected before the transform carries x, y, yaw as received (in its frame).
//!
//! Time: ROS time is the system clock, or with `use_sim_time` the latest `/clock` (the first
//! one starts the estimator and the timer; a jump back restarts both, clears the pose history
//! and is logged as a WARN that turns `/diagnostics` WARN as a refusal does; poses that came
//! before the first `/clock` are kept). The timer predicts to "now"
//! every dt of ROS time and publishes the maps, stamped with the beliefs' time; so does every
//! applied scan. Before it predicts, a tick handles the poses and scans already waiting in the
//! readers, so that a `/clock` taken ahead of them cannot age a scan into a stale drop.

use std::net::Ipv4Addr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::log::LogLevel;
use ros2_client::qos::{Durability, History, QosProfile, Reliability, WhenFull};
use ros2_client::rosout::{NodeLoggingHandle, RosoutRaw};
use ros2_client::{Context, Name, Node, NodeName, NodeOptions, Publisher, Subscription};
use serde::{Serialize, Serializer};
use thiserror::Error;
use tokio::signal::unix::{signal, SignalKind};

use crate::error::ConfigError;
use crate::estimator::{DecisionKind, Estimator, Scan, ScanOutcome};
use crate::map::Occupancies;
use crate::ros::clock::{
    secs_from_nanos, ClockUpdate, Nanos, RosClock, Ticker, TimeBase, NANOS_PER_SEC,
};
use crate::ros::convert::{self, InputError, ObstacleView, Rejection, ScanRefusal};
use crate::ros::msg::{
    Clock, DiagnosticArray, DiagnosticStatus, Float32MultiArray, KeyValue, MarkerArray,
    OccupancyGrid, PoseArray, PoseStamped, RosMessage, Time,
};
use crate::ros::params::services::{ParameterServices, ParameterTable};
use crate::ros::params::{InputQos, LogLevel as ParamsLogLevel, LogSettings, NodeParams};
use crate::ros::pose_history::PoseHistory;
use crate::sensor::Detection;

/// Most detections one scan may hold. More than l detections happen (false alarms), hundreds
/// mean a broken sensor; the joint association's cost grows with the cube of the count.
pub const MAX_DETECTIONS_PER_SCAN: usize = 256;

/// How far ahead of ROS time a scan may be stamped (clock skew between machines); further ahead
/// would predict the beliefs into the future.
pub const FUTURE_TOLERANCE: Nanos = NANOS_PER_SEC;

/// How long after the newest pose a scan may be stamped and still use it (zero-order hold).
pub const POSE_HOLD: Nanos = NANOS_PER_SEC / 2;

/// How much pose history is kept beyond `max_scan_age` (s): scans that old are still applied,
/// and need the pose at their stamp.
const POSE_HISTORY_MARGIN: Nanos = NANOS_PER_SEC;

/// Most poses kept (bounds the memory of a fast pose publisher).
const POSE_HISTORY_CAPACITY: usize = 4096;

/// History depth of the pose and detection subscriptions; also the most messages of each a
/// tick takes from them before predicting (see [`Probmap::take_ready`]).
const INPUT_DEPTH: usize = 10;

/// A refusal makes `/diagnostics` WARN for this long (wall time).
pub const REFUSAL_WARN_WINDOW: Duration = Duration::from_secs(5);

/// The same kind of refusal is logged to rosout at most this often (the counters count all).
const LOG_THROTTLE: Duration = Duration::from_secs(1);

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

fn dds<E: std::fmt::Display>(e: E) -> NodeError {
    NodeError::Dds(e.to_string())
}

// ---------------------------------------------------------------------------------------------
// Environment: domain and discovery range

/// The DDS domain from `ROS_DOMAIN_ID` (unset or empty: 0). RustDDS maps domains to UDP ports
/// 7400 + 250 * domain + ..., which fit in 16 bits up to domain 232.
pub fn domain_id(value: Option<&str>) -> Result<u16, NodeError> {
    match value.map(str::trim) {
        None | Some("") => Ok(0),
        Some(v) => v
            .parse::<u16>()
            .ok()
            .filter(|&d| d <= 232)
            .ok_or_else(|| NodeError::DomainId(v.to_string())),
    }
}

/// Whether discovery and traffic must stay on the loopback interface:
/// `ROS_AUTOMATIC_DISCOVERY_RANGE` `LOCALHOST` (or `OFF`, which we cannot do more strictly), or,
/// when that variable is unset, the older `ROS_LOCALHOST_ONLY=1` (as rmw does since Jazzy).
pub fn localhost_only(discovery_range: Option<&str>, localhost_only: Option<&str>) -> bool {
    match discovery_range.map(str::trim).filter(|v| !v.is_empty()) {
        Some(range) => matches!(range.to_ascii_uppercase().as_str(), "LOCALHOST" | "OFF"),
        None => localhost_only.map(str::trim) == Some("1"),
    }
}

/// The ros2-client context on a RustDDS participant in `ROS_DOMAIN_ID`, restricted to the
/// loopback interface when the environment asks for it.
///
/// ros2-client's `ContextOptions` knows only the domain id, so the participant is built with
/// RustDDS's `DomainParticipantBuilder::with_only_networks([127.0.0.1])`: multicast joins and
/// sends, and the unicast locators advertised in discovery, use loopback only (RustDDS still
/// binds its unicast sockets to the wildcard address, so it does not refuse datagrams that reach
/// another interface; nothing tells a peer to send them there).
pub fn context_from_env() -> Result<Context, NodeError> {
    let var = |name: &str| std::env::var(name).ok();
    let domain = domain_id(var("ROS_DOMAIN_ID").as_deref())?;
    let mut builder = DomainParticipantBuilder::new(domain);
    if localhost_only(
        var("ROS_AUTOMATIC_DISCOVERY_RANGE").as_deref(),
        var("ROS_LOCALHOST_ONLY").as_deref(),
    ) {
        builder = builder.with_only_networks([Ipv4Addr::LOCALHOST]);
    }
    let participant = builder.build().map_err(dds)?;
    Context::from_domain_participant(participant).map_err(dds)
}

// ---------------------------------------------------------------------------------------------
// QoS (docs/INTERFACE.md)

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

/// `/clock`: best-effort keep-last 10 matches both rclcpp's clock QoS (best-effort) and
/// reliable publishers.
pub fn clock_qos() -> QosProfile {
    QosProfile::subscription_default()
        .history(History::KeepLast { depth: 10 })
        .reliability(Reliability::BestEffort)
}

// ---------------------------------------------------------------------------------------------
// Publishing from kept buffers

/// A message published from a buffer the node keeps: serialising reads it in place, and the
/// writer drops its handle once the bytes are made, so the next fill reuses the buffer.
struct Shared<T>(Arc<T>);

impl<T: Serialize> Serialize for Shared<T> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(serializer)
    }
}

/// A publisher with its message buffer.
struct Output<T: Serialize> {
    /// `None` in the unit tests, which run without DDS: the buffer is filled, nothing is sent.
    publisher: Option<Publisher<Shared<T>>>,
    msg: Arc<T>,
}

impl<T: RosMessage + Clone + Default> Output<T> {
    fn new(node: &mut Node, topic: &Name, qos: &QosProfile) -> Result<Self, NodeError> {
        let topic = node.create_topic(topic, T::type_name(), qos).map_err(dds)?;
        let publisher = node
            .create_publisher(&topic, Some(qos.clone()))
            .map_err(dds)?;
        Ok(Output {
            publisher: Some(publisher),
            msg: Arc::new(T::default()),
        })
    }

    /// The buffer to fill (cloned only if a write still held it, which RustDDS does not do).
    fn msg_mut(&mut self) -> &mut T {
        Arc::make_mut(&mut self.msg)
    }

    fn publish(&self) -> Result<(), String> {
        match &self.publisher {
            Some(publisher) => publisher
                .publish(Shared(Arc::clone(&self.msg)))
                .map_err(|e| e.to_string()),
            None => Ok(()),
        }
    }
}

/// Every output topic.
struct Outputs {
    map: Output<OccupancyGrid>,
    map_raw: Option<Output<Float32MultiArray>>,
    beliefs: Vec<Output<OccupancyGrid>>,
    beliefs_raw: Option<Output<Float32MultiArray>>,
    association: Output<DiagnosticArray>,
    markers: Output<MarkerArray>,
    diagnostics: Output<DiagnosticArray>,
}

// ---------------------------------------------------------------------------------------------
// Logging

/// rosout logging stamped with ROS time, echoed on stderr in rclcpp's console format;
/// `--log-level`, `--disable-rosout-logs` and `--disable-stdout-logs` apply.
struct Logger {
    /// `None` in the unit tests, which run without DDS.
    handle: Option<NodeLoggingHandle>,
    name: String,
    settings: LogSettings,
    last: Vec<(&'static str, Instant)>,
}

impl Logger {
    fn log(&self, level: LogLevel, stamp: Time, msg: &str) {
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
    fn log_throttled(&mut self, kind: &'static str, level: LogLevel, stamp: Time, msg: &str) {
        let now = Instant::now();
        match self.last.iter_mut().find(|(k, _)| *k == kind) {
            Some((_, at)) if now.duration_since(*at) < LOG_THROTTLE => return,
            Some((_, at)) => *at = now,
            None => self.last.push((kind, now)),
        }
        self.log(level, stamp, msg);
    }
}

// ---------------------------------------------------------------------------------------------
// Health

/// Counts of everything the node received, applied and refused, for `/diagnostics`.
#[derive(Debug, Default, Clone)]
pub struct Counters {
    /// Pose messages received.
    pub poses_received: u64,
    /// Poses refused (bad numbers, wrong frame, out of order).
    pub poses_rejected: u64,
    /// Scans received.
    pub scans_received: u64,
    /// Scans applied to the estimator.
    pub scans_applied: u64,
    /// Scans dropped as stale (older than the pose history or than `max_scan_age`).
    pub scans_dropped_stale: u64,
    /// Scans refused whole for any other reason.
    pub scans_rejected: u64,
    /// Detections applied (matched, new, forced or tentative).
    pub detections_applied: u64,
    /// Detections rejected (alone or with their scan).
    pub detections_rejected: u64,
    /// `/clock` messages received.
    pub clock_messages: u64,
    /// Times ROS time jumped back and the node started over.
    pub clock_jumps_back: u64,
    /// Messages that could not be read (bad CDR).
    pub malformed_messages: u64,
    /// Writes that failed (send window full).
    pub publish_failures: u64,
}

#[derive(Debug, Default)]
struct Health {
    step_last: f64,
    step_max: f64,
    step_sum: f64,
    steps: u64,
    scan_update_last: f64,
    last_pose_stamp: Option<Nanos>,
    last_scan_stamp: Option<Nanos>,
    last_refusal: Option<(Instant, String)>,
}

/// A scan ready for the estimator.
struct PreparedScan {
    /// The valid detections, in the map frame, with the vehicle pose at the stamp.
    scan: Scan,
    /// The message index of each detection of `scan`.
    index: Vec<usize>,
    /// The detections the node rejected alone, in the message's order.
    rejected: Vec<RejectedAlone>,
}

/// A detection the node rejected before the estimator saw it.
struct RejectedAlone {
    /// Its index in the message.
    index: usize,
    /// As received (in the message's frame).
    detection: Detection,
    /// Why.
    error: InputError,
}

/// The kind under which a scan refusal is logged (throttled per kind).
fn refusal_kind(refusal: &ScanRefusal) -> &'static str {
    match refusal {
        ScanRefusal::NoClock => "scan",
        ScanRefusal::Frame { .. } => "scan_frame",
        ScanRefusal::Future { .. } => "scan_future",
        stale if stale.is_stale() => "scan_stale",
        ScanRefusal::NoPose(_) => "scan_pose",
        ScanRefusal::Estimator(_) => "scan",
    }
}

// ---------------------------------------------------------------------------------------------
// Inputs waiting

/// Poses and scans received but not handled yet: the DDS readers in the node, queues in the
/// unit tests. A tick takes them before it predicts.
trait ReadyInputs {
    /// The next pose waiting, if any; `Err` is an unreadable message.
    fn ready_pose(&mut self) -> Option<Result<PoseStamped, String>>;
    /// The next scan waiting, if any; `Err` is an unreadable message.
    fn ready_scan(&mut self) -> Option<Result<PoseArray, String>>;
}

/// The node's input subscriptions, read without waiting.
struct Subscriptions<'a> {
    pose: &'a Subscription<PoseStamped>,
    scan: &'a Subscription<PoseArray>,
}

impl ReadyInputs for Subscriptions<'_> {
    fn ready_pose(&mut self) -> Option<Result<PoseStamped, String>> {
        ready(self.pose.take())
    }

    fn ready_scan(&mut self) -> Option<Result<PoseArray, String>> {
        ready(self.scan.take())
    }
}

/// A non-blocking take as "a message, an unreadable one, or nothing waiting".
fn ready<M, I, E: std::fmt::Display>(
    taken: Result<Option<(M, I)>, E>,
) -> Option<Result<M, String>> {
    match taken {
        Ok(Some((msg, _))) => Some(Ok(msg)),
        Ok(None) => None,
        Err(e) => Some(Err(e.to_string())),
    }
}

// ---------------------------------------------------------------------------------------------
// The owner of the estimator

/// The estimator and everything around it that the loop feeds: one owner, no locks.
struct Probmap {
    settings: NodeParams,
    estimator: Estimator,
    timebase: TimeBase,
    clock: RosClock,
    ticker: Option<Ticker>,
    poses: PoseHistory,
    outputs: Outputs,
    log: Logger,
    counters: Counters,
    health: Health,
    map_buf: Vec<f64>,
    /// The last applied scan's decisions, their buffers reused from scan to scan.
    outcome: ScanOutcome,
    /// P_i(c) of every obstacle id, at id - 1, reused from step to step.
    occupancy_buf: Occupancies,
    /// By id - 1: whether the obstacle's belief grid already holds the undetected obstacles'
    /// P_u(c), which does not change, so that while it stays undetected only its stamp is new.
    grid_holds_undetected: Vec<bool>,
    threshold: f64,
    health_name: String,
}

impl Probmap {
    /// The node's state before time starts: no tick yet, empty pose history and buffers.
    fn new(
        settings: NodeParams,
        estimator: Estimator,
        outputs: Outputs,
        log: Logger,
        health_name: String,
    ) -> Self {
        let grid = &settings.estimator.grid;
        let history_span =
            crate::ros::clock::nanos_from_secs(settings.estimator.max_scan_age.max(0.0))
                + POSE_HISTORY_MARGIN;
        Probmap {
            map_buf: Vec::with_capacity(grid.cells_xy()),
            outcome: ScanOutcome::default(),
            occupancy_buf: Occupancies::new(),
            grid_holds_undetected: Vec::new(),
            threshold: settings.estimator.association_space.threshold(grid),
            estimator,
            timebase: TimeBase { epoch: 0 },
            clock: RosClock::new(settings.use_sim_time),
            ticker: None,
            poses: PoseHistory::new(history_span, POSE_HOLD, POSE_HISTORY_CAPACITY),
            outputs,
            log,
            counters: Counters::default(),
            health: Health::default(),
            health_name,
            settings,
        }
    }

    /// ROS time now as a stamp (zero before the first `/clock`).
    fn now_stamp(&self) -> Time {
        Time::from_nanos(self.clock.now().unwrap_or(0))
    }

    /// (Re)starts the estimator at ROS time `t`: everything undetected, the timer due at once.
    ///
    /// The pose history is kept: at the first `/clock` it holds the poses that came before it,
    /// which are the vehicle's. Only a jump back clears it ([`Self::on_clock`]).
    fn start_at(&mut self, t: Nanos) -> Result<(), ConfigError> {
        self.estimator = new_estimator(&self.settings)?;
        self.timebase = TimeBase { epoch: t };
        self.ticker = Some(Ticker::new(t, period_of_dt(self.settings.estimator.dt)));
        Ok(())
    }

    fn note_refusal(&mut self, kind: &'static str, reason: &str) {
        self.health.last_refusal = Some((Instant::now(), reason.to_string()));
        let stamp = self.now_stamp();
        self.log.log_throttled(kind, LogLevel::Warn, stamp, reason);
    }

    // --- inputs ---

    fn on_clock(&mut self, msg: Clock, inputs: &mut impl ReadyInputs) {
        self.counters.clock_messages += 1;
        let t = msg.clock.to_nanos();
        match self.clock.on_clock(t) {
            None => {}
            Some(ClockUpdate::Started) => {
                self.restart(t);
                let why = "ROS time started from /clock";
                self.log.log(LogLevel::Info, Time::from_nanos(t), why);
            }
            Some(ClockUpdate::JumpedBack { from }) => {
                self.counters.clock_jumps_back += 1;
                let why = format!(
                    "ROS time jumped back {:.3} s: beliefs and pose history reset",
                    secs_from_nanos(from - t)
                );
                // The poses describe a future that did not happen.
                self.poses.clear();
                self.restart(t);
                // Everything the node knew is gone: a WARN, and /diagnostics WARN for
                // REFUSAL_WARN_WINDOW, as for refused input.
                self.note_refusal("clock_jump", &why);
            }
            Some(ClockUpdate::Advanced) => {}
        }
        self.maybe_tick(inputs);
    }

    fn restart(&mut self, t: Nanos) {
        if let Err(e) = self.start_at(t) {
            // The configuration was accepted at start; it cannot fail now.
            unreachable!("estimator refused a configuration it accepted at start: {e}");
        }
    }

    fn on_pose(&mut self, msg: PoseStamped) {
        self.counters.poses_received += 1;
        let result = if msg.header.frame_id != self.settings.frame_id {
            Err(format!(
                "Pose refused: frame {:?} is not the map frame {:?}",
                msg.header.frame_id, self.settings.frame_id
            ))
        } else {
            convert::pose2_of(&msg.pose)
                .map_err(|e| format!("Pose refused: {e}"))
                .and_then(|pose| {
                    let stamp = msg.header.stamp.to_nanos();
                    self.poses
                        .push(stamp, pose)
                        .map(|()| stamp)
                        .map_err(|e| format!("Pose refused: {e}"))
                })
        };
        match result {
            Ok(stamp) => self.health.last_pose_stamp = Some(stamp),
            Err(reason) => {
                self.counters.poses_rejected += 1;
                self.note_refusal("pose", &reason);
            }
        }
    }

    fn on_scan(&mut self, msg: PoseArray) {
        self.counters.scans_received += 1;
        let started = Instant::now();
        if msg.poses.len() > MAX_DETECTIONS_PER_SCAN {
            self.counters.scans_rejected += 1;
            self.counters.detections_rejected += msg.poses.len() as u64;
            let reason = format!(
                "Scan refused: {} detections, more than the {MAX_DETECTIONS_PER_SCAN} a scan may hold",
                msg.poses.len()
            );
            self.note_refusal("scan_flood", &reason);
            return;
        }
        let prepared = match self.prepare_scan(&msg) {
            Ok(prepared) => prepared,
            Err(refusal) => return self.refuse_scan(&msg, refusal),
        };
        let detected_before = self.estimator.tracks().len();
        if let Err(e) = self
            .estimator
            .apply_scan_into(&prepared.scan, &mut self.outcome)
        {
            return self.refuse_scan(&msg, ScanRefusal::Estimator(e));
        }
        // Back to the message's indices.
        for d in &mut self.outcome.decisions {
            d.detection_index = prepared.index[d.detection_index];
        }

        self.counters.scans_applied += 1;
        let rejected = self.outcome.rejected() + prepared.rejected.len();
        self.counters.detections_rejected += rejected as u64;
        self.counters.detections_applied += self.outcome.applied() as u64;
        // The first rejected detection in the message's order says why.
        let by_estimator = self
            .outcome
            .decisions
            .iter()
            .find(|d| d.kind == DecisionKind::Rejected);
        let first = match (prepared.rejected.first(), by_estimator) {
            (Some(alone), Some(d)) if d.detection_index < alone.index => {
                Some(Rejection::Estimator(d.reason))
            }
            (Some(alone), _) => Some(Rejection::Input(&alone.error)),
            (None, d) => d.map(|d| Rejection::Estimator(d.reason)),
        };
        if let Some(first) = first {
            let reason = format!("{rejected} detection(s) of a scan rejected: {first}");
            self.note_refusal("detection", &reason);
        }
        self.health.last_scan_stamp = Some(msg.header.stamp.to_nanos());
        self.health.scan_update_last = started.elapsed().as_secs_f64();
        self.publish_applied(msg.header.stamp, &prepared.rejected, detected_before);
        self.publish_maps();
    }

    /// The scan in the map frame with the detections the node rejected alone, or why the whole
    /// scan is refused.
    fn prepare_scan(&self, msg: &PoseArray) -> Result<PreparedScan, ScanRefusal> {
        let Some(now) = self.clock.now().filter(|_| self.ticker.is_some()) else {
            return Err(ScanRefusal::NoClock);
        };
        let frame = &msg.header.frame_id;
        let in_vehicle_frame = if *frame == self.settings.frame_id {
            false
        } else if *frame == self.settings.base_frame {
            true
        } else {
            return Err(ScanRefusal::Frame {
                frame: frame.clone(),
                map: self.settings.frame_id.clone(),
                vehicle: self.settings.base_frame.clone(),
            });
        };
        let stamp = msg.header.stamp.to_nanos();
        if stamp - now > FUTURE_TOLERANCE {
            return Err(ScanRefusal::Future {
                ahead: secs_from_nanos(stamp - now),
            });
        }
        let vehicle = self.poses.at(stamp).map_err(ScanRefusal::NoPose)?;

        let grid = &self.settings.estimator.grid;
        let mut detections = Vec::with_capacity(msg.poses.len());
        let mut index = Vec::with_capacity(msg.poses.len());
        let mut rejected = Vec::new();
        for (i, p) in msg.poses.iter().enumerate() {
            let in_map = convert::pose2_of(p).and_then(|local| {
                let pose = if in_vehicle_frame {
                    vehicle.transform(local)
                } else {
                    local
                };
                convert::detection_in_field(grid, pose)
            });
            match in_map {
                Ok(d) => {
                    detections.push(d);
                    index.push(i);
                }
                Err(error) => rejected.push(RejectedAlone {
                    index: i,
                    detection: convert::detection_as_received(p),
                    error,
                }),
            }
        }
        let scan = Scan {
            stamp: self.timebase.to_secs(stamp),
            vehicle,
            detections,
        };
        Ok(PreparedScan {
            scan,
            index,
            rejected,
        })
    }

    /// Counts a scan refused whole (stale scans as dropped), notes why, and publishes a rejected
    /// status for each of its detections, as received.
    fn refuse_scan(&mut self, msg: &PoseArray, refusal: ScanRefusal) {
        if refusal.is_stale() {
            self.counters.scans_dropped_stale += 1;
        } else {
            self.counters.scans_rejected += 1;
        }
        self.counters.detections_rejected += msg.poses.len() as u64;
        let reason = refusal.to_string();
        self.note_refusal(refusal_kind(&refusal), &reason);
        if msg.poses.is_empty() {
            return;
        }
        let (threshold, detected_before) = (self.threshold, self.estimator.tracks().len());
        let stamp = msg.header.stamp;
        let out = self.outputs.association.msg_mut();
        convert::set_header(&mut out.header, stamp, &self.settings.frame_id);
        out.status.clear();
        out.status
            .extend(msg.poses.iter().enumerate().map(|(i, p)| {
                let detection = convert::detection_as_received(p);
                let why = Rejection::Scan(&refusal);
                convert::rejection_status(i, detection, why, threshold, detected_before, stamp)
            }));
        self.send_association();
    }

    /// Publishes the association statuses of an applied scan, in the message's order: the
    /// estimator's decisions (at message indices) and the detections the node `rejected` alone,
    /// the latter against D as it was before the scan (`detected_before`). Nothing for an empty
    /// scan.
    fn publish_applied(&mut self, stamp: Time, rejected: &[RejectedAlone], detected_before: usize) {
        let decisions = &self.outcome.decisions;
        if decisions.is_empty() && rejected.is_empty() {
            return;
        }
        let threshold = self.threshold;
        let out = self.outputs.association.msg_mut();
        convert::set_header(&mut out.header, stamp, &self.settings.frame_id);
        out.status.clear();
        let (mut alone, mut decided) = (rejected.iter().peekable(), decisions.iter().peekable());
        loop {
            let alone_first = match (alone.peek(), decided.peek()) {
                (None, None) => break,
                (Some(r), Some(d)) => r.index < d.detection_index,
                (r, _) => r.is_some(),
            };
            out.status.push(if alone_first {
                let r = alone.next().expect("peeked");
                let why = Rejection::Input(&r.error);
                convert::rejection_status(
                    r.index,
                    r.detection,
                    why,
                    threshold,
                    detected_before,
                    stamp,
                )
            } else {
                convert::association_status(decided.next().expect("peeked"), stamp)
            });
        }
        self.send_association();
    }

    /// Publishes the association message as written.
    fn send_association(&mut self) {
        if let Err(e) = Self::publish(&mut self.counters, &self.outputs.association) {
            self.note_refusal("publish", &format!("Publishing association failed: {e}"));
        }
    }

    // --- the timer ---

    /// Ticks if the timer is due, after taking the inputs already waiting.
    fn maybe_tick(&mut self, inputs: &mut impl ReadyInputs) {
        let Some(now) = self.clock.now() else { return };
        if !self.ticker.is_some_and(|t| t.is_due(now)) {
            return;
        }
        self.take_ready(inputs);
        if self.ticker.as_mut().is_some_and(|t| t.fire(now)) {
            self.tick(now);
        }
    }

    /// Handles the poses, then the scans, that were received before a tick predicts to "now"
    /// (at most [`INPUT_DEPTH`] of each, the most the readers hold, so that a flood cannot
    /// hold the timer back for ever).
    ///
    /// A busy node, or `/clock` faster than real time, can find a scan waiting behind a clock
    /// seconds ahead of it; predicting first would leave the scan older than the beliefs by more
    /// than `max_scan_age`, and it would be dropped as stale though it came in time. Poses go
    /// first, as a waiting scan may need the pose of its own instant.
    fn take_ready(&mut self, inputs: &mut impl ReadyInputs) {
        for _ in 0..INPUT_DEPTH {
            let Some(taken) = inputs.ready_pose() else {
                break;
            };
            self.on_pose_taken(taken);
        }
        for _ in 0..INPUT_DEPTH {
            let Some(taken) = inputs.ready_scan() else {
                break;
            };
            self.on_scan_taken(taken);
        }
    }

    /// A pose as its reader gave it: handled, or counted as unreadable.
    fn on_pose_taken(&mut self, taken: Result<PoseStamped, impl std::fmt::Display>) {
        match taken {
            Ok(msg) => self.on_pose(msg),
            Err(e) => self.on_malformed("pose", e),
        }
    }

    /// A scan as its reader gave it: handled, or counted as unreadable.
    fn on_scan_taken(&mut self, taken: Result<PoseArray, impl std::fmt::Display>) {
        match taken {
            Ok(msg) => self.on_scan(msg),
            Err(e) => self.on_malformed("detections", e),
        }
    }

    /// Predicts to `now` and publishes the maps.
    fn tick(&mut self, now: Nanos) {
        let started = Instant::now();
        self.estimator.predict_to(self.timebase.to_secs(now));
        let step = started.elapsed().as_secs_f64();
        let h = &mut self.health;
        h.step_last = step;
        h.step_max = h.step_max.max(step);
        h.step_sum += step;
        h.steps += 1;
        self.publish_maps();
    }

    /// When the system-clock timer is due, as a tokio instant.
    fn next_tick_instant(&self) -> Option<tokio::time::Instant> {
        if self.clock.is_sim() {
            return None;
        }
        let next = self.ticker.as_ref()?.next();
        let wait = (next - crate::ros::clock::system_now()).max(0) as u64;
        Some(tokio::time::Instant::now() + Duration::from_nanos(wait))
    }

    // --- outputs ---

    fn publish<T: RosMessage + Clone + Default>(
        counters: &mut Counters,
        out: &Output<T>,
    ) -> Result<(), String> {
        out.publish()
            .inspect_err(|_| counters.publish_failures += 1)
    }

    /// Map_T, the per-obstacle beliefs and the markers, stamped with the beliefs' time.
    fn publish_maps(&mut self) {
        let s = &self.settings;
        let grid = &s.estimator.grid;
        let stamp = self.timebase.to_stamp(self.estimator.time());
        let per_obstacle = !self.outputs.beliefs.is_empty() || self.outputs.beliefs_raw.is_some();
        if per_obstacle {
            // Map_T and every P_i(c) in one pass over the beliefs.
            self.estimator
                .fused_map_and_occupancy(&mut self.map_buf, &mut self.occupancy_buf);
        } else {
            self.estimator.fused_map(&mut self.map_buf);
        }
        convert::fill_occupancy_grid(
            grid,
            &self.map_buf,
            stamp,
            &s.frame_id,
            self.outputs.map.msg_mut(),
        );
        let mut failed = Self::publish(&mut self.counters, &self.outputs.map).err();
        if let Some(raw) = &mut self.outputs.map_raw {
            convert::fill_map_raw(grid, &self.map_buf, raw.msg_mut());
            failed = failed.or(Self::publish(&mut self.counters, raw).err());
        }
        if per_obstacle {
            // Every fill first (across the cores when large), then the writes in id order.
            let min_cells = convert::PARALLEL_FILL_MIN_CELLS;
            if !self.outputs.beliefs.is_empty() {
                let occupancy = &self.occupancy_buf;
                let holds = &mut self.grid_holds_undetected;
                holds.resize(self.outputs.beliefs.len(), false);
                let (mut changed, mut grids) = (Vec::new(), Vec::new());
                for (id, (out, holds)) in (1..).zip(self.outputs.beliefs.iter_mut().zip(holds)) {
                    let undetected = occupancy.is_undetected(id);
                    if undetected && *holds {
                        convert::restamp_occupancy_grid(out.msg_mut(), stamp, &s.frame_id);
                    } else {
                        changed.push(occupancy.of(id));
                        grids.push(out.msg_mut());
                    }
                    *holds = undetected;
                }
                convert::fill_belief_grids(
                    grid,
                    &changed,
                    stamp,
                    &s.frame_id,
                    &mut grids,
                    min_cells,
                );
            }
            for out in &self.outputs.beliefs {
                failed = failed.or(Self::publish(&mut self.counters, out).err());
            }
            if let Some(raw) = &mut self.outputs.beliefs_raw {
                let fields: Vec<&[f64]> = self.occupancy_buf.iter().collect();
                convert::fill_beliefs_raw(grid, &fields, raw.msg_mut(), min_cells);
                failed = failed.or(Self::publish(&mut self.counters, raw).err());
            }
        }
        convert::fill_obstacle_markers(
            grid,
            self.estimator.tracks().iter().map(ObstacleView::from),
            stamp,
            &s.frame_id,
            self.outputs.markers.msg_mut(),
        );
        failed = failed.or(Self::publish(&mut self.counters, &self.outputs.markers).err());
        if let Some(e) = failed {
            self.note_refusal("publish", &format!("Publishing maps failed: {e}"));
        }
    }

    /// Node health on `/diagnostics`: WARN while waiting for `/clock` or when input was refused
    /// within [`REFUSAL_WARN_WINDOW`].
    fn publish_diagnostics(&mut self) {
        let now = self.clock.now();
        let stamp = self.now_stamp();
        let c = self.counters.clone();
        let h = &mut self.health;
        let age = |t: Option<Nanos>| match (t, now) {
            (Some(t), Some(now)) => convert::fmt_e9(secs_from_nanos(now - t)),
            _ => "never".to_string(),
        };
        let recent_refusal = h
            .last_refusal
            .as_ref()
            .filter(|(at, _)| at.elapsed() < REFUSAL_WARN_WINDOW);
        let started = self.ticker.is_some();
        let (level, message) = if !started {
            (
                DiagnosticStatus::WARN,
                "waiting for /clock (use_sim_time is true)".to_string(),
            )
        } else if let Some((_, reason)) = recent_refusal {
            (
                DiagnosticStatus::WARN,
                format!("input refused recently: {reason}"),
            )
        } else {
            (DiagnosticStatus::OK, "running".to_string())
        };
        let mean_step = if h.steps > 0 {
            h.step_sum / h.steps as f64
        } else {
            0.0
        };
        let mut values: Vec<(&str, String)> = vec![
            ("belief_time", {
                let mut s = String::new();
                convert::write_stamp(&mut s, self.timebase.to_stamp(self.estimator.time()));
                s
            }),
            (
                "obstacles_detected",
                self.estimator.tracks().len().to_string(),
            ),
            (
                "obstacle_count",
                self.settings.estimator.obstacle_count.to_string(),
            ),
            ("step_time_last_s", convert::fmt_e9(h.step_last)),
            ("step_time_mean_s", convert::fmt_e9(mean_step)),
            ("step_time_max_s", convert::fmt_e9(h.step_max)),
            (
                "scan_update_time_last_s",
                convert::fmt_e9(h.scan_update_last),
            ),
            ("scans_received", c.scans_received.to_string()),
            ("scans_applied", c.scans_applied.to_string()),
            ("scans_dropped_stale", c.scans_dropped_stale.to_string()),
            ("scans_rejected", c.scans_rejected.to_string()),
            ("detections_applied", c.detections_applied.to_string()),
            ("detections_rejected", c.detections_rejected.to_string()),
            ("poses_received", c.poses_received.to_string()),
            ("poses_rejected", c.poses_rejected.to_string()),
            ("last_pose_age_s", age(h.last_pose_stamp)),
            ("last_scan_age_s", age(h.last_scan_stamp)),
            ("clock_messages", c.clock_messages.to_string()),
            ("clock_jumps_back", c.clock_jumps_back.to_string()),
            ("malformed_messages", c.malformed_messages.to_string()),
            ("publish_failures", c.publish_failures.to_string()),
        ];
        values.push((
            "last_refusal",
            h.last_refusal
                .as_ref()
                .map_or_else(String::new, |(_, r)| r.clone()),
        ));
        values.push((
            "last_refusal_age_wall_s",
            h.last_refusal.as_ref().map_or_else(
                || "never".to_string(),
                |(at, _)| convert::fmt_e9(at.elapsed().as_secs_f64()),
            ),
        ));
        // Step times are per report.
        h.step_max = 0.0;
        h.step_sum = 0.0;
        h.steps = 0;

        let name = self.health_name.clone();
        let frame = self.settings.frame_id.clone();
        let msg = self.outputs.diagnostics.msg_mut();
        convert::set_header(&mut msg.header, stamp, &frame);
        msg.status.clear();
        msg.status.push(DiagnosticStatus {
            level,
            name,
            message,
            hardware_id: String::new(),
            values: values
                .into_iter()
                .map(|(key, value)| KeyValue {
                    key: key.to_string(),
                    value,
                })
                .collect(),
        });
        let _ = Self::publish(&mut self.counters, &self.outputs.diagnostics);
    }

    fn on_malformed(&mut self, topic: &'static str, e: impl std::fmt::Display) {
        self.counters.malformed_messages += 1;
        self.note_refusal("malformed", &format!("Unreadable message on {topic}: {e}"));
    }
}

/// dt (s) as the timer period (ns), at least 1 ns.
fn period_of_dt(dt: f64) -> Nanos {
    crate::ros::clock::nanos_from_secs(dt).max(1)
}

// ---------------------------------------------------------------------------------------------
// Running

/// Runs the node until SIGINT or SIGTERM; then drops the DDS participant (peers see it leave)
/// and returns.
pub fn run(settings: NodeParams) -> Result<(), NodeError> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(run_node(settings))
}

fn topic_name(settings: &NodeParams, name: &str) -> Result<Name, NodeError> {
    let resolved = settings.resolve_name(name);
    Name::parse(&resolved).map_err(|e| NodeError::Name {
        name: resolved.clone(),
        reason: e.to_string(),
    })
}

/// The estimator `settings` describe, every obstacle undetected at time 0.
fn new_estimator(settings: &NodeParams) -> Result<Estimator, ConfigError> {
    Estimator::new(settings.estimator.clone(), 0.0)
}

async fn run_node(settings: NodeParams) -> Result<(), NodeError> {
    // Refuse a bad configuration before touching the network.
    let estimator = new_estimator(&settings)?;
    let mut sigint = signal(SignalKind::interrupt())?;
    let mut sigterm = signal(SignalKind::terminate())?;

    let context = context_from_env()?;
    let node_name =
        NodeName::new(&settings.namespace, &settings.node_name).map_err(|e| NodeError::Name {
            name: format!("{}/{}", settings.namespace, settings.node_name),
            reason: e.to_string(),
        })?;
    // ros2-client's own parameter services are replaced by ours (see param_services), and its
    // Spinner is not run: it would also subscribe `/clock` as builtin_interfaces/Time, which
    // puts a second, wrong type on `/clock` in the ROS graph.
    let options = NodeOptions::new()
        .enable_rosout(settings.log.rosout)
        .start_parameter_services(false);
    let mut node = context.new_node(node_name, options).map_err(dds)?;
    let fqn = node.fully_qualified_name();

    let s = &settings;
    let l = s.estimator.obstacle_count;
    let outputs = Outputs {
        map: Output::new(
            &mut node,
            &topic_name(s, "probability_map")?,
            &latched_qos(),
        )?,
        map_raw: if s.publish_raw {
            Some(Output::new(
                &mut node,
                &topic_name(s, "probability_map_raw")?,
                &latched_qos(),
            )?)
        } else {
            None
        },
        beliefs: if s.publish_belief_grids {
            (1..=l)
                .map(|i| {
                    Output::new(
                        &mut node,
                        &topic_name(s, &format!("beliefs/obstacle_{i}"))?,
                        &latched_qos(),
                    )
                })
                .collect::<Result<_, _>>()?
        } else {
            Vec::new()
        },
        beliefs_raw: if s.publish_raw {
            Some(Output::new(
                &mut node,
                &topic_name(s, "beliefs_raw")?,
                &latched_qos(),
            )?)
        } else {
            None
        },
        association: Output::new(&mut node, &topic_name(s, "association")?, &reliable_qos(50))?,
        markers: Output::new(&mut node, &topic_name(s, "obstacles")?, &reliable_qos(10))?,
        diagnostics: Output::new(
            &mut node,
            &topic_name(s, "/diagnostics")?,
            &reliable_qos(10),
        )?,
    };

    let in_qos = input_qos(s.input_qos == InputQos::Reliable);
    let pose_topic = node
        .create_topic(&topic_name(s, "pose")?, PoseStamped::type_name(), &in_qos)
        .map_err(dds)?;
    let pose_sub: Subscription<PoseStamped> = node
        .create_subscription(&pose_topic, Some(in_qos.clone()))
        .map_err(dds)?;
    let scan_topic = node
        .create_topic(
            &topic_name(s, "detections")?,
            PoseArray::type_name(),
            &in_qos,
        )
        .map_err(dds)?;
    let scan_sub: Subscription<PoseArray> = node
        .create_subscription(&scan_topic, Some(in_qos.clone()))
        .map_err(dds)?;
    let clock_sub: Option<Subscription<Clock>> = if s.use_sim_time {
        let topic = node
            .create_topic(&topic_name(s, "/clock")?, Clock::type_name(), &clock_qos())
            .map_err(dds)?;
        Some(
            node.create_subscription(&topic, Some(clock_qos()))
                .map_err(dds)?,
        )
    } else {
        None
    };

    let log = Logger {
        handle: Some(node.logging_handle()),
        name: fqn.trim_start_matches('/').replace('/', "."),
        settings: settings.log.clone(),
        last: Vec::new(),
    };
    let services = ParameterServices::new(&mut node).map_err(dds)?;
    let service_task = tokio::task::spawn(services.serve(Arc::new(ParameterTable::new(&settings))));

    let health_name = format!("{}: health", fqn.trim_start_matches('/'));
    let mut probmap = Probmap::new(settings, estimator, outputs, log, health_name);
    let startup = format!(
        "{fqn} started: {} x {} cells of {} m, {} heading bins, {} obstacles, dt {} s, {} time",
        probmap.settings.estimator.grid.nx,
        probmap.settings.estimator.grid.ny,
        probmap.settings.estimator.grid.resolution,
        probmap.settings.estimator.grid.heading_bins,
        probmap.settings.estimator.obstacle_count,
        probmap.settings.estimator.dt,
        if probmap.clock.is_sim() {
            "simulated (/clock)"
        } else {
            "system"
        },
    );
    if let Some(now) = probmap.clock.now() {
        probmap.start_at(now)?;
    }
    probmap
        .log
        .log(LogLevel::Info, probmap.now_stamp(), &startup);
    for warning in probmap.settings.warnings.clone() {
        probmap
            .log
            .log(LogLevel::Warn, probmap.now_stamp(), &warning);
    }
    let inputs = || Subscriptions {
        pose: &pose_sub,
        scan: &scan_sub,
    };
    probmap.maybe_tick(&mut inputs());

    let mut diagnostics = tokio::time::interval(DIAGNOSTICS_PERIOD);
    diagnostics.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let stop = loop {
        let next_tick = probmap.next_tick_instant();
        tokio::select! {
            biased;
            _ = sigint.recv() => break "SIGINT",
            _ = sigterm.recv() => break "SIGTERM",
            r = async { clock_sub.as_ref().expect("guarded").async_take().await },
                if clock_sub.is_some() => match r {
                Ok((msg, _)) => probmap.on_clock(msg, &mut inputs()),
                Err(e) => probmap.on_malformed("/clock", e),
            },
            r = pose_sub.async_take() => probmap.on_pose_taken(r.map(|(msg, _)| msg)),
            r = scan_sub.async_take() => probmap.on_scan_taken(r.map(|(msg, _)| msg)),
            _ = async { tokio::time::sleep_until(next_tick.expect("guarded")).await },
                if next_tick.is_some() => probmap.maybe_tick(&mut inputs()),
            _ = diagnostics.tick() => probmap.publish_diagnostics(),
        }
    };
    probmap.log.log(
        LogLevel::Info,
        probmap.now_stamp(),
        &format!("{stop}: shutting down"),
    );

    // Drop every DDS entity, then the node, then the context: the participant's drop tells the
    // peers it left.
    service_task.abort();
    let _ = service_task.await;
    drop(probmap);
    drop((pose_sub, scan_sub, clock_sub));
    drop(node);
    // Dropping the node writes "no nodes here" on ros_discovery_info; give the DDS event loop a
    // moment to send it (and the endpoint disposals) before the participant stops.
    tokio::time::sleep(SHUTDOWN_GRACE).await;
    drop(context);
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::collections::VecDeque;

    use super::*;
    use crate::ros::msg::{Header, Point, Pose, Quaternion};
    use crate::ros::params::NodeParams;

    impl<T: RosMessage + Clone + Default> Output<T> {
        fn detached() -> Self {
            Output {
                publisher: None,
                msg: Arc::new(T::default()),
            }
        }
    }

    /// The node's owner of the estimator on simulated time, without DDS: outputs fill their
    /// buffers and send nothing, logging goes nowhere.
    fn detached_probmap() -> Probmap {
        let mut settings = NodeParams::defaults();
        settings.use_sim_time = true;
        settings.log.stdout = false;
        let estimator = new_estimator(&settings).unwrap();
        let outputs = Outputs {
            map: Output::detached(),
            map_raw: None,
            beliefs: Vec::new(),
            beliefs_raw: None,
            association: Output::detached(),
            markers: Output::detached(),
            diagnostics: Output::detached(),
        };
        let log = Logger {
            handle: None,
            name: "probmap".into(),
            settings: settings.log.clone(),
            last: Vec::new(),
        };
        Probmap::new(settings, estimator, outputs, log, "probmap: health".into())
    }

    /// Messages received but not handled yet, as the DDS readers hold them.
    #[derive(Default)]
    struct Waiting {
        poses: VecDeque<PoseStamped>,
        scans: VecDeque<PoseArray>,
    }

    impl ReadyInputs for Waiting {
        fn ready_pose(&mut self) -> Option<Result<PoseStamped, String>> {
            self.poses.pop_front().map(Ok)
        }

        fn ready_scan(&mut self) -> Option<Result<PoseArray, String>> {
            self.scans.pop_front().map(Ok)
        }
    }

    fn header(secs: f64) -> Header {
        Header {
            stamp: Time::from_secs_f64(secs),
            frame_id: "map".into(),
        }
    }

    /// The vehicle at (-10, 0) facing +x.
    fn pose(secs: f64) -> PoseStamped {
        PoseStamped {
            header: header(secs),
            pose: Pose {
                position: Point {
                    x: -10.0,
                    y: 0.0,
                    z: 0.0,
                },
                orientation: Quaternion::IDENTITY,
            },
        }
    }

    /// One obstacle seen 3 m ahead of the vehicle.
    fn scan(secs: f64) -> PoseArray {
        PoseArray {
            header: header(secs),
            poses: vec![Pose {
                position: Point {
                    x: -7.0,
                    y: 0.0,
                    z: 0.0,
                },
                orientation: Quaternion::IDENTITY,
            }],
        }
    }

    fn clock(secs: f64) -> Clock {
        Clock {
            clock: Time::from_secs_f64(secs),
        }
    }

    /// The drop seen on a loaded machine under fast simulated time, made deterministic: a scan
    /// (and its pose) waits in the readers while a `/clock` 4 s ahead is handled first (the
    /// loop takes `/clock` first). The tick must take the scan before predicting; predicting
    /// first left the scan 4 s older than the beliefs, beyond `max_scan_age` (1 s), and it was
    /// dropped as stale.
    #[test]
    fn a_scan_waiting_behind_a_clock_far_ahead_is_applied_not_dropped() {
        let mut node = detached_probmap();
        let mut waiting = Waiting::default();
        node.on_pose(pose(99.9));
        node.on_clock(clock(100.0), &mut waiting);
        node.on_scan(scan(100.0));
        assert_eq!(node.counters.scans_applied, 1);

        waiting.poses.push_back(pose(101.0));
        waiting.scans.push_back(scan(101.0));
        node.on_clock(clock(105.0), &mut waiting);
        assert!(waiting.poses.is_empty() && waiting.scans.is_empty());
        assert_eq!(
            (
                node.counters.scans_applied,
                node.counters.scans_dropped_stale
            ),
            (2, 0)
        );
        // And the tick still ran: the beliefs are at the new clock.
        assert_eq!(
            node.timebase.to_nanos(node.estimator.time()),
            105 * NANOS_PER_SEC
        );
    }

    /// Poses received before the first `/clock` stay in the history when ROS time starts, and a
    /// scan waiting at the first `/clock` is applied with them (it came after time started as
    /// far as the node can tell, and before the first prediction).
    #[test]
    fn poses_and_a_scan_before_the_first_clock_are_kept() {
        let mut node = detached_probmap();
        node.on_pose(pose(49.8));
        node.on_pose(pose(49.9));
        let mut waiting = Waiting::default();
        waiting.scans.push_back(scan(50.0));
        node.on_clock(clock(50.0), &mut waiting);
        assert_eq!(node.poses.len(), 2);
        assert_eq!(
            (node.counters.scans_applied, node.counters.scans_rejected),
            (1, 0)
        );
        assert_eq!(node.estimator.tracks().len(), 1);
    }

    /// A jump back still forgets the poses: they lie in a future that did not happen.
    #[test]
    fn a_jump_back_clears_the_pose_history() {
        let mut node = detached_probmap();
        let mut waiting = Waiting::default();
        node.on_clock(clock(50.0), &mut waiting);
        node.on_pose(pose(50.0));
        node.on_clock(clock(10.0), &mut waiting);
        assert!(node.poses.is_empty());
        assert_eq!(node.counters.clock_jumps_back, 1);
    }

    /// The level of the one health status the node last published.
    fn health_level(node: &Probmap) -> u8 {
        node.outputs.diagnostics.msg.status[0].level
    }

    /// Regression: a jump back of ROS time was logged at INFO (through `restart`, as the first
    /// `/clock` is) and never noted as a refusal, so `/diagnostics` stayed OK although the node
    /// had thrown away every belief. Now it is a WARN and `/diagnostics` turns WARN; the first
    /// `/clock` is still no cause for one.
    #[test]
    fn a_jump_back_turns_diagnostics_warn_where_the_first_clock_does_not() {
        let mut node = detached_probmap();
        let mut waiting = Waiting::default();
        node.on_clock(clock(50.0), &mut waiting);
        node.publish_diagnostics();
        assert_eq!(health_level(&node), DiagnosticStatus::OK);
        assert!(node.health.last_refusal.is_none());

        node.on_clock(clock(10.0), &mut waiting);
        node.publish_diagnostics();
        assert_eq!(health_level(&node), DiagnosticStatus::WARN);
        let status = &node.outputs.diagnostics.msg.status[0];
        assert!(
            status.message.contains("ROS time jumped back 40.000 s"),
            "{}",
            status.message
        );
        let last = status.values.iter().find(|kv| kv.key == "last_refusal");
        assert!(last.is_some_and(|kv| kv.value.contains("jumped back")));
    }

    /// With its default outputs the node publishes every obstacle's P_i(c) as its grid and in
    /// beliefs_raw: each the estimator's own occupancy of that id, detected or not.
    #[test]
    fn published_beliefs_are_each_obstacles_occupancy() {
        let mut node = detached_probmap();
        let l = node.settings.estimator.obstacle_count;
        node.outputs.beliefs = (0..l).map(|_| Output::detached()).collect();
        node.outputs.beliefs_raw = Some(Output::detached());
        let mut waiting = Waiting::default();
        node.on_pose(pose(49.9));
        node.on_clock(clock(50.0), &mut waiting);
        // Before, at and after the first detection: an undetected obstacle's grid is written
        // once and restamped after, a detected one's rewritten every tick.
        for (t, tracked) in [(51.0, 0), (52.0, 0), (53.0, 1), (54.0, 1)] {
            if t == 53.0 {
                node.on_pose(pose(52.9));
                node.on_scan(scan(53.0));
            }
            node.on_clock(clock(t), &mut waiting);
            assert_eq!(node.estimator.tracks().len(), tracked);
            let grid = &node.settings.estimator.grid;
            let stamp = node.timebase.to_stamp(node.estimator.time());
            let mut raw = Vec::new();
            for (id, out) in (1..=l).zip(&node.outputs.beliefs) {
                let p = node.estimator.occupancy(id);
                let mut expected = OccupancyGrid::default();
                let frame = &node.settings.frame_id;
                convert::fill_occupancy_grid(grid, &p, stamp, frame, &mut expected);
                assert_eq!(*out.msg, expected, "obstacle {id} at {t} s");
                raw.extend(p.iter().map(|&p| p as f32));
            }
            let published = &node.outputs.beliefs_raw.as_ref().unwrap().msg;
            assert_eq!(published.data, raw);
            assert_eq!(published.layout.dim[0].size as usize, l);
        }
    }

    /// The `coarse.*` parameters are the tuning the node's estimator runs with.
    #[test]
    fn the_estimator_runs_with_the_coarse_parameters() {
        let args = [
            "--ros-args",
            "-p",
            "resolution:=0.25",
            "-p",
            "coarse.cell:=2.0",
            "-p",
            "coarse.spread:=1.5",
        ];
        let Ok(crate::ros::params::Invocation::Run(settings)) = NodeParams::from_args(args) else {
            panic!("valid parameters");
        };
        let estimator = new_estimator(&settings).unwrap();
        assert_eq!(estimator.tuning(), settings.tuning);
        // 2 m over 0.25 m cells: 8 x 8 field cells a coarse one.
        assert_eq!(estimator.coarse_level().map(|l| l.xy), Some(8));
    }

    #[test]
    fn domain_id_defaults_to_zero_and_refuses_garbage() {
        assert_eq!(domain_id(None).unwrap(), 0);
        assert_eq!(domain_id(Some("")).unwrap(), 0);
        assert_eq!(domain_id(Some(" 42 ")).unwrap(), 42);
        assert_eq!(domain_id(Some("232")).unwrap(), 232);
        assert!(domain_id(Some("233")).is_err());
        assert!(domain_id(Some("-1")).is_err());
        assert!(domain_id(Some("seven")).is_err());
    }

    #[test]
    fn discovery_range_wins_over_localhost_only() {
        assert!(localhost_only(Some("LOCALHOST"), None));
        assert!(localhost_only(Some("localhost"), Some("0")));
        assert!(localhost_only(Some("OFF"), None));
        assert!(!localhost_only(Some("SUBNET"), Some("1")));
        assert!(localhost_only(None, Some("1")));
        assert!(localhost_only(Some(""), Some("1")));
        assert!(!localhost_only(None, Some("0")));
        assert!(!localhost_only(None, None));
    }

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
