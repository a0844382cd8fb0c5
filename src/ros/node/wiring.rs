//! The DDS side of the node: the participant, topics, publishers, subscriptions, the select
//! loop and shutdown.

use std::future::Future;
use std::net::Ipv4Addr;
use std::sync::Arc;
use std::task::Poll;
use std::time::Duration;

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::log::LogLevel;
use ros2_client::qos::QosProfile;
use ros2_client::rosout::{NodeLoggingHandle, RosoutRaw};
use ros2_client::{
    Context, MessageInfo, Name, Node, NodeName, NodeOptions, Publisher, ReadResult, Subscription,
};
use serde::{Serialize, Serializer};
use tokio::signal::unix::{signal, Signal, SignalKind};

use super::inputs::ReadyInputs;
use super::log::Logger;
use super::qos::{clock_qos, input_qos, latched_qos, reliable_qos, tf_qos};
use super::sink::{Message, PublishError, Sink, Topic};
use super::state::{new_estimator, Probmap};
use super::{dds, NodeError, DIAGNOSTICS_PERIOD, SHUTDOWN_GRACE};
use crate::ros::msg::{
    Clock, DiagnosticArray, Float32MultiArray, MarkerArray, OccupancyGrid, Odometry, PoseArray,
    PoseStamped, RosMessage, TFMessage, Time,
};
use crate::ros::params::services::{ParameterServices, ParameterTable};
use crate::ros::params::{
    predicted_map_topic, InputQos, LogLevel as ParamsLogLevel, NodeParams, PoseSource,
};
use crate::ros::tf::Kind;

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

// Publishing from kept buffers

/// A message published from a buffer the node keeps: serialising reads it in place, and the
/// writer drops its handle once the bytes are made, so the next fill reuses the buffer.
pub(super) struct Shared<T>(Arc<T>);

impl<T: Serialize> Serialize for Shared<T> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(serializer)
    }
}

/// A publisher of messages the node keeps in its buffers.
type SharedPublisher<T> = Publisher<Shared<T>>;

/// Writes `msg` from the node's buffer.
fn send<T: Serialize>(publisher: &SharedPublisher<T>, msg: &Arc<T>) -> Result<(), PublishError> {
    publisher
        .publish(Shared(Arc::clone(msg)))
        .map_err(|e| PublishError(e.to_string()))
}

/// The [`Sink`] of the live node: a DDS publisher per output topic, and rosout.
struct DdsSink {
    map: SharedPublisher<OccupancyGrid>,
    map_raw: Option<SharedPublisher<Float32MultiArray>>,
    /// By id - 1.
    beliefs: Vec<SharedPublisher<OccupancyGrid>>,
    beliefs_raw: Option<SharedPublisher<Float32MultiArray>>,
    /// By horizon, ascending.
    predicted: Vec<SharedPublisher<OccupancyGrid>>,
    /// By horizon, ascending; empty without `publish.raw`.
    predicted_raw: Vec<SharedPublisher<Float32MultiArray>>,
    association: SharedPublisher<DiagnosticArray>,
    markers: SharedPublisher<MarkerArray>,
    diagnostics: SharedPublisher<DiagnosticArray>,
    rosout: NodeLoggingHandle,
}

impl DdsSink {
    /// The output topics docs/INTERFACE.md lists, those `settings` enable, with their QoS.
    fn new(node: &mut Node, settings: &NodeParams) -> Result<Self, NodeError> {
        let s = settings;
        let l = s.estimator.obstacle_count;
        Ok(DdsSink {
            map: publisher(node, s, "probability_map", &latched_qos())?,
            map_raw: s
                .publish_raw
                .then(|| publisher(node, s, "probability_map_raw", &latched_qos()))
                .transpose()?,
            beliefs: if s.publish_belief_grids {
                (1..=l)
                    .map(|i| publisher(node, s, &format!("beliefs/obstacle_{i}"), &latched_qos()))
                    .collect::<Result<_, _>>()?
            } else {
                Vec::new()
            },
            beliefs_raw: s
                .publish_raw
                .then(|| publisher(node, s, "beliefs_raw", &latched_qos()))
                .transpose()?,
            predicted: s
                .prediction_horizons
                .iter()
                .map(|&h| publisher(node, s, &predicted_map_topic(h), &latched_qos()))
                .collect::<Result<_, _>>()?,
            predicted_raw: s
                .prediction_horizons
                .iter()
                .filter(|_| s.publish_raw)
                .map(|&h| {
                    let name = format!("{}_raw", predicted_map_topic(h));
                    publisher(node, s, &name, &latched_qos())
                })
                .collect::<Result<_, _>>()?,
            association: publisher(node, s, "association", &reliable_qos(50))?,
            markers: publisher(node, s, "obstacles", &reliable_qos(10))?,
            diagnostics: publisher(node, s, "/diagnostics", &reliable_qos(10))?,
            rosout: node.logging_handle(),
        })
    }
}

/// A publisher on topic `name` (resolved by `settings`) of `T`, with `qos`.
fn publisher<T: RosMessage>(
    node: &mut Node,
    settings: &NodeParams,
    name: &str,
    qos: &QosProfile,
) -> Result<SharedPublisher<T>, NodeError> {
    let topic = node
        .create_topic(&topic_name(settings, name)?, T::type_name(), qos)
        .map_err(dds)?;
    node.create_publisher(&topic, Some(qos.clone()))
        .map_err(dds)
}

impl Sink for DdsSink {
    fn publish(&mut self, topic: Topic, msg: Message<'_>, _now: Time) -> Result<(), PublishError> {
        let missing = || PublishError(format!("No publisher for {topic:?} with that message"));
        match (topic, msg) {
            (Topic::Map, Message::Grid(m)) => send(&self.map, m),
            (Topic::MapRaw, Message::Array(m)) => {
                send(self.map_raw.as_ref().ok_or_else(missing)?, m)
            }
            (Topic::Belief(id), Message::Grid(m)) => {
                send(self.beliefs.get(id.wrapping_sub(1)).ok_or_else(missing)?, m)
            }
            (Topic::BeliefsRaw, Message::Array(m)) => {
                send(self.beliefs_raw.as_ref().ok_or_else(missing)?, m)
            }
            (Topic::Predicted(i), Message::Grid(m)) => {
                send(self.predicted.get(i).ok_or_else(missing)?, m)
            }
            (Topic::PredictedRaw(i), Message::Array(m)) => {
                send(self.predicted_raw.get(i).ok_or_else(missing)?, m)
            }
            (Topic::Association, Message::Statuses(m)) => send(&self.association, m),
            (Topic::Markers, Message::Markers(m)) => send(&self.markers, m),
            (Topic::Diagnostics, Message::Statuses(m)) => send(&self.diagnostics, m),
            _ => Err(missing()),
        }
    }

    fn rosout(&mut self, level: ParamsLogLevel, stamp: Time, name: &str, text: &str) {
        let level = match level {
            ParamsLogLevel::Debug => LogLevel::Debug,
            ParamsLogLevel::Info => LogLevel::Info,
            ParamsLogLevel::Warn => LogLevel::Warn,
            ParamsLogLevel::Error => LogLevel::Error,
            ParamsLogLevel::Fatal => LogLevel::Fatal,
        };
        self.rosout
            .rosout_raw(stamp.into(), level, name, text, file!(), "", line!());
    }
}

/// The node's input subscriptions; the per-vehicle ones by vehicle, in `vehicles` order (one,
/// on the unprefixed topics, without `vehicles`).
struct Inputs {
    /// With `pose_source: pose` only.
    pose: Vec<Subscription<PoseStamped>>,
    /// With `pose_source: odometry` only.
    odom: Vec<Subscription<Odometry>>,
    /// `/tf_static` and `/tf`, with `pose_source: tf` only.
    tf: Option<[(Subscription<TFMessage>, Kind); 2]>,
    scan: Vec<Subscription<PoseArray>>,
    /// With `use_sim_time` only.
    clock: Option<Subscription<Clock>>,
}

/// The name of input topic `name` of each vehicle: `name` for the one default vehicle,
/// `<vehicle>/name` for each of `vehicles`.
fn vehicle_topics(settings: &NodeParams, name: &str) -> Vec<String> {
    if settings.vehicles.is_empty() {
        return vec![name.to_string()];
    }
    settings.vehicles.iter().map(|v| v.prefixed(name)).collect()
}

/// A subscription to input topic `name` of each vehicle, when `wanted`.
fn vehicle_subscriptions<T: RosMessage + 'static>(
    node: &mut Node,
    settings: &NodeParams,
    name: &str,
    wanted: bool,
) -> Result<Vec<Subscription<T>>, NodeError> {
    let qos = input_qos(settings.input_qos == InputQos::Reliable);
    let topics = if wanted {
        vehicle_topics(settings, name)
    } else {
        Vec::new()
    };
    topics
        .iter()
        .map(|topic| subscription(node, settings, topic, &qos))
        .collect()
}

impl Inputs {
    fn new(node: &mut Node, settings: &NodeParams) -> Result<Self, NodeError> {
        let s = settings;
        let source = s.pose_source;
        Ok(Inputs {
            pose: vehicle_subscriptions(node, s, "pose", source == PoseSource::Pose)?,
            odom: vehicle_subscriptions(node, s, "odom", source == PoseSource::Odometry)?,
            tf: if source == PoseSource::Tf {
                let tf = |node: &mut Node, kind: Kind| {
                    subscription(node, s, kind.topic(), &tf_qos(kind)).map(|sub| (sub, kind))
                };
                Some([tf(node, Kind::Static)?, tf(node, Kind::Dynamic)?])
            } else {
                None
            },
            scan: vehicle_subscriptions(node, s, "detections", true)?,
            clock: s
                .use_sim_time
                .then(|| subscription(node, s, "/clock", &clock_qos()))
                .transpose()?,
        })
    }

    /// The pose and detection readers, read without waiting.
    fn ready(&self) -> Subscriptions<'_> {
        Subscriptions {
            pose: &self.pose,
            odom: &self.odom,
            tf: self.tf.as_ref(),
            scan: &self.scan,
        }
    }
}

/// The first message taken from any of `subs` (by vehicle), with its vehicle's index; pending
/// for ever when there are none. One subscription is awaited directly; several are polled in
/// turn, vehicle 0 first.
async fn take_any<M: serde::de::DeserializeOwned + 'static>(
    subs: &[Subscription<M>],
) -> (usize, ReadResult<(M, MessageInfo)>) {
    if let [one] = subs {
        return (0, one.async_take().await);
    }
    let mut takes: Vec<_> = subs.iter().map(|s| Box::pin(s.async_take())).collect();
    std::future::poll_fn(|cx| {
        for (i, take) in takes.iter_mut().enumerate() {
            if let Poll::Ready(r) = take.as_mut().poll(cx) {
                return Poll::Ready((i, r));
            }
        }
        Poll::Pending
    })
    .await
}

/// A subscription to topic `name` (resolved by `settings`) of `T`, with `qos`.
fn subscription<T: RosMessage + 'static>(
    node: &mut Node,
    settings: &NodeParams,
    name: &str,
    qos: &QosProfile,
) -> Result<Subscription<T>, NodeError> {
    let topic = node
        .create_topic(&topic_name(settings, name)?, T::type_name(), qos)
        .map_err(dds)?;
    node.create_subscription(&topic, Some(qos.clone()))
        .map_err(dds)
}

/// The node's input subscriptions, read without waiting.
struct Subscriptions<'a> {
    pose: &'a [Subscription<PoseStamped>],
    odom: &'a [Subscription<Odometry>],
    tf: Option<&'a [(Subscription<TFMessage>, Kind); 2]>,
    scan: &'a [Subscription<PoseArray>],
}

impl ReadyInputs for Subscriptions<'_> {
    fn ready_pose(&mut self) -> Option<Result<PoseStamped, String>> {
        self.ready_pose_of(0)
    }

    fn ready_odometry(&mut self) -> Option<Result<Odometry, String>> {
        self.ready_odometry_of(0)
    }

    fn ready_pose_of(&mut self, vehicle: usize) -> Option<Result<PoseStamped, String>> {
        ready(self.pose.get(vehicle)?.take())
    }

    fn ready_odometry_of(&mut self, vehicle: usize) -> Option<Result<Odometry, String>> {
        ready(self.odom.get(vehicle)?.take())
    }

    fn ready_scan_of(&mut self, vehicle: usize) -> Option<Result<PoseArray, String>> {
        ready(self.scan.get(vehicle)?.take())
    }

    fn ready_tf(&mut self) -> Option<(Result<TFMessage, String>, Kind)> {
        self.tf?
            .iter()
            .find_map(|(sub, kind)| ready(sub.take()).map(|taken| (taken, *kind)))
    }

    fn ready_scan(&mut self) -> Option<Result<PoseArray, String>> {
        self.ready_scan_of(0)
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

fn topic_name(settings: &NodeParams, name: &str) -> Result<Name, NodeError> {
    let resolved = settings.resolve_name(name);
    Name::parse(&resolved).map_err(|e| NodeError::Name {
        name: resolved.clone(),
        reason: e.to_string(),
    })
}

/// The ROS node `namespace`/`name` on `context`, for the probmap node and the example planner.
///
/// ros2-client's own parameter services are replaced by ours (`params::services`), and its
/// Spinner is not run: it would also subscribe `/clock` as builtin_interfaces/Time, which puts a
/// second, wrong type on `/clock` in the ROS graph.
pub fn create_node(
    context: &Context,
    namespace: &str,
    name: &str,
    rosout: bool,
) -> Result<Node, NodeError> {
    let node_name = NodeName::new(namespace, name).map_err(|e| NodeError::Name {
        name: format!("{namespace}/{name}"),
        reason: e.to_string(),
    })?;
    let options = NodeOptions::new()
        .enable_rosout(rosout)
        .start_parameter_services(false);
    context.new_node(node_name, options).map_err(dds)
}

/// The startup line: the field, the obstacles, dt and the time source.
fn startup_line(fqn: &str, settings: &NodeParams) -> String {
    let time = if settings.use_sim_time {
        "simulated (/clock)"
    } else {
        "system"
    };
    format!("{fqn} started: {}, {time} time", describe(settings))
}

/// The estimator `settings` describe, for a startup line: "60 x 40 cells of 1 m, 36 heading
/// bins, 8 obstacles, dt 0.5 s".
pub fn describe(settings: &NodeParams) -> String {
    let (e, grid) = (&settings.estimator, &settings.estimator.grid);
    format!(
        "{} x {} cells of {} m, {} heading bins, {} obstacles, dt {} s",
        grid.nx, grid.ny, grid.resolution, grid.heading_bins, e.obstacle_count, e.dt,
    )
}

/// When the system-clock timer is due, as a tokio instant.
fn next_tick_instant(probmap: &Probmap<DdsSink>) -> Option<tokio::time::Instant> {
    system_instant(probmap.next_system_tick()?)
}

/// On the system clock, when the next waiting scan of several vehicles must be applied; on
/// simulated time `/clock` releases them.
fn next_release_instant(probmap: &Probmap<DdsSink>) -> Option<tokio::time::Instant> {
    probmap.next_system_tick()?;
    system_instant(probmap.next_scan_release()?)
}

/// System time `at` (ns) as a tokio instant.
fn system_instant(at: crate::ros::clock::Nanos) -> Option<tokio::time::Instant> {
    let wait = (at - crate::ros::clock::system_now()).max(0) as u64;
    Some(tokio::time::Instant::now() + Duration::from_nanos(wait))
}

/// Feeds `probmap` from the subscriptions, the timer and the diagnostics period until SIGINT or
/// SIGTERM; returns the signal's name.
async fn select_loop(
    probmap: &mut Probmap<DdsSink>,
    inputs: &Inputs,
    (sigint, sigterm): (&mut Signal, &mut Signal),
) -> &'static str {
    let mut diagnostics = tokio::time::interval(DIAGNOSTICS_PERIOD);
    diagnostics.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        let next_tick = next_tick_instant(probmap);
        let next_release = next_release_instant(probmap);
        tokio::select! {
            biased;
            _ = sigint.recv() => break "SIGINT",
            _ = sigterm.recv() => break "SIGTERM",
            r = async { inputs.clock.as_ref().expect("guarded").async_take().await },
                if inputs.clock.is_some() => match r {
                Ok((msg, _)) => probmap.on_clock(msg, &mut inputs.ready()),
                Err(e) => probmap.on_malformed("/clock", e),
            },
            (v, r) = take_any(&inputs.pose), if !inputs.pose.is_empty() => {
                probmap.on_vehicle_pose_taken(v, r.map(|(msg, _)| msg))
            }
            (v, r) = take_any(&inputs.odom), if !inputs.odom.is_empty() => {
                probmap.on_vehicle_odometry_taken(v, r.map(|(msg, _)| msg))
            }
            r = async { inputs.tf.as_ref().expect("guarded")[0].0.async_take().await },
                if inputs.tf.is_some() => probmap.on_tf_taken(r.map(|(msg, _)| msg), Kind::Static),
            r = async { inputs.tf.as_ref().expect("guarded")[1].0.async_take().await },
                if inputs.tf.is_some() => probmap.on_tf_taken(r.map(|(msg, _)| msg), Kind::Dynamic),
            (v, r) = take_any(&inputs.scan) => {
                probmap.on_vehicle_scan_taken(v, r.map(|(msg, _)| msg))
            }
            _ = async { tokio::time::sleep_until(next_tick.expect("guarded")).await },
                if next_tick.is_some() => probmap.maybe_tick(&mut inputs.ready()),
            _ = async { tokio::time::sleep_until(next_release.expect("guarded")).await },
                if next_release.is_some() => probmap.release_scans_now(),
            _ = diagnostics.tick() => probmap.publish_diagnostics(),
            // Last: a stop of the forecast only when nothing above is ready.
            _ = std::future::ready(()), if probmap.forecast_pending() => {
                probmap.advance_forecast()
            }
        }
    }
}

/// Runs the node: its configuration checked, the DDS entities made, the loop run until a
/// signal, then every DDS entity dropped before the participant, so that peers see it leave.
pub(super) async fn run_node(settings: NodeParams) -> Result<(), NodeError> {
    // Refuse a bad configuration before touching the network.
    let estimator = new_estimator(&settings)?;
    let mut sigint = signal(SignalKind::interrupt())?;
    let mut sigterm = signal(SignalKind::terminate())?;
    let context = context_from_env()?;
    let mut node = create_node(
        &context,
        &settings.namespace,
        &settings.node_name,
        settings.log.rosout,
    )?;
    let fqn = node.fully_qualified_name();
    let sink = DdsSink::new(&mut node, &settings)?;
    let inputs = Inputs::new(&mut node, &settings)?;
    let services = ParameterServices::new(&mut node).map_err(dds)?;
    let service_task = tokio::task::spawn(services.serve(Arc::new(ParameterTable::new(&settings))));

    let startup = startup_line(&fqn, &settings);
    let log = Logger::new(
        fqn.trim_start_matches('/').replace('/', "."),
        settings.log.clone(),
    );
    let health_name = format!("{}: health", fqn.trim_start_matches('/'));
    let mut probmap = Probmap::new(settings, estimator, sink, log, health_name);
    probmap
        .leave_a_core_after_statuses()
        .map_err(|e| NodeError::Runtime(std::io::Error::other(e)))?;
    probmap.start(&startup)?;
    probmap.maybe_tick(&mut inputs.ready());
    let stop = select_loop(&mut probmap, &inputs, (&mut sigint, &mut sigterm)).await;
    probmap.log_info(&format!("{stop}: shutting down"));

    // Drop every DDS entity, then the node, then the context: the participant's drop tells the
    // peers it left.
    service_task.abort();
    let _ = service_task.await;
    drop(probmap);
    drop(inputs);
    drop(node);
    // Dropping the node writes "no nodes here" on ros_discovery_info; give the DDS event loop a
    // moment to send it (and the endpoint disposals) before the participant stops.
    tokio::time::sleep(SHUTDOWN_GRACE).await;
    drop(context);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
