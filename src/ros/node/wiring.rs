//! The DDS side of the node: the participant, topics, publishers, subscriptions, the select
//! loop and shutdown.

use std::net::Ipv4Addr;
use std::sync::Arc;

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::log::LogLevel;
use ros2_client::qos::QosProfile;
use ros2_client::{Context, Name, Node, NodeName, NodeOptions, Publisher, Subscription};
use serde::{Serialize, Serializer};
use tokio::signal::unix::{signal, SignalKind};

use super::inputs::ReadyInputs;
use super::log::Logger;
use super::qos::{clock_qos, input_qos, latched_qos, reliable_qos};
use super::state::{new_estimator, Probmap};
use super::{dds, NodeError, DIAGNOSTICS_PERIOD, SHUTDOWN_GRACE};
use crate::ros::msg::{
    Clock, DiagnosticArray, Float32MultiArray, MarkerArray, OccupancyGrid, PoseArray, PoseStamped,
    RosMessage,
};
use crate::ros::params::services::{ParameterServices, ParameterTable};
use crate::ros::params::{InputQos, NodeParams};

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

// Publishing from kept buffers

/// A message published from a buffer the node keeps: serialising reads it in place, and the
/// writer drops its handle once the bytes are made, so the next fill reuses the buffer.
pub(super) struct Shared<T>(Arc<T>);

impl<T: Serialize> Serialize for Shared<T> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(serializer)
    }
}

/// A publisher with its message buffer.
pub(super) struct Output<T: Serialize> {
    /// `None` in the unit tests, which run without DDS: the buffer is filled, nothing is sent.
    pub(super) publisher: Option<Publisher<Shared<T>>>,
    pub(super) msg: Arc<T>,
}

impl<T: RosMessage + Clone + Default> Output<T> {
    pub(super) fn new(node: &mut Node, topic: &Name, qos: &QosProfile) -> Result<Self, NodeError> {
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
    pub(super) fn msg_mut(&mut self) -> &mut T {
        Arc::make_mut(&mut self.msg)
    }

    pub(super) fn publish(&self) -> Result<(), String> {
        match &self.publisher {
            Some(publisher) => publisher
                .publish(Shared(Arc::clone(&self.msg)))
                .map_err(|e| e.to_string()),
            None => Ok(()),
        }
    }
}

/// Every output topic.
pub(super) struct Outputs {
    pub(super) map: Output<OccupancyGrid>,
    pub(super) map_raw: Option<Output<Float32MultiArray>>,
    pub(super) beliefs: Vec<Output<OccupancyGrid>>,
    pub(super) beliefs_raw: Option<Output<Float32MultiArray>>,
    pub(super) association: Output<DiagnosticArray>,
    pub(super) markers: Output<MarkerArray>,
    pub(super) diagnostics: Output<DiagnosticArray>,
}

/// The node's input subscriptions, read without waiting.
pub(super) struct Subscriptions<'a> {
    pub(super) pose: &'a Subscription<PoseStamped>,
    pub(super) scan: &'a Subscription<PoseArray>,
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
pub(super) fn ready<M, I, E: std::fmt::Display>(
    taken: Result<Option<(M, I)>, E>,
) -> Option<Result<M, String>> {
    match taken {
        Ok(Some((msg, _))) => Some(Ok(msg)),
        Ok(None) => None,
        Err(e) => Some(Err(e.to_string())),
    }
}

pub(super) fn topic_name(settings: &NodeParams, name: &str) -> Result<Name, NodeError> {
    let resolved = settings.resolve_name(name);
    Name::parse(&resolved).map_err(|e| NodeError::Name {
        name: resolved.clone(),
        reason: e.to_string(),
    })
}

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
