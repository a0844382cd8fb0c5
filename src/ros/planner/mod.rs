//! `probmap_planner`: an example of consuming probmap's maps, the risk-aware planner of
//! [`crate::planner`] as a ROS 2 node (issue 13; docs/INTERFACE.md).
//!
//! Topics, resolved as the node's are (namespace, `-r` remaps):
//! - in: `probability_map` and `predicted/map_<ms>ms` for each of `horizons`
//!   (nav_msgs/OccupancyGrid, reliable transient local, as the node publishes them), `pose`
//!   (geometry_msgs/PoseStamped, best-effort, the vehicle), `goal` (PoseStamped, reliable);
//! - out: `plan` (nav_msgs/Path, reliable depth 10), in `frame_id`, each pose stamped with the
//!   time the vehicle is planned to be there.
//!
//! The state and every decision are in [`planning`]; this module is the DDS wiring and one loop
//! on a current-thread runtime. Each map subscription is drained by a task of its own into one
//! channel, so the loop selects over a fixed set of events whatever the number of horizons.
//!
//! | module | job |
//! |---|---|
//! | [`maps`] | an OccupancyGrid to probabilities; maps grouped by base time into a series |
//! | [`planning`] | the maps, pose and goal held, and the plan each set gives, as a Path |
//! | this module | topics, QoS, logging, the loop |

pub mod maps;
pub mod planning;

use std::sync::Arc;
use std::time::Duration;

use ros2_client::log::LogLevel;
use ros2_client::rosout::{NodeLoggingHandle, RosoutRaw};
use ros2_client::{Name, Publisher, Subscription};
use tokio::signal::unix::{signal, SignalKind};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

use crate::ros::clock::{system_now, Nanos};
use crate::ros::msg::{OccupancyGrid, Path, PoseStamped, RosMessage, Time};
use crate::ros::node::{
    context_from_env, create_node, dds, input_qos, latched_qos, reliable_qos, NodeError,
};
use crate::ros::params::planner::{horizon_ms, PROBMAP_PLANNER};
use crate::ros::params::services::{ParameterServices, ParameterTable};
use crate::ros::params::{LogLevel as ParamsLogLevel, LogSettings, PlannerParams};
use planning::{Outcome, PlannerState};

/// How long the DDS event loop gets to tell the peers the node left.
const SHUTDOWN_GRACE: Duration = Duration::from_millis(200);

/// Runs the planner until SIGINT or SIGTERM.
pub fn run(settings: PlannerParams) -> Result<(), NodeError> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(run_planner(settings))
}

fn topic_name(settings: &PlannerParams, name: &str) -> Result<Name, NodeError> {
    let resolved = settings.resolve_name(name);
    Name::parse(&resolved).map_err(|e| NodeError::Name {
        name: resolved.clone(),
        reason: e.to_string(),
    })
}

/// Log lines on stderr in rclcpp's console format and on `/rosout`, stamped with system time;
/// `--log-level`, `--disable-rosout-logs` and `--disable-stdout-logs` apply.
struct Logger {
    handle: NodeLoggingHandle,
    name: String,
    settings: LogSettings,
}

impl Logger {
    fn log(&self, level: LogLevel, msg: &str) {
        let (min, tag) = match level {
            LogLevel::Debug => (ParamsLogLevel::Debug, "DEBUG"),
            LogLevel::Info => (ParamsLogLevel::Info, "INFO"),
            LogLevel::Warn => (ParamsLogLevel::Warn, "WARN"),
            LogLevel::Error => (ParamsLogLevel::Error, "ERROR"),
            LogLevel::Fatal => (ParamsLogLevel::Fatal, "FATAL"),
        };
        if min < self.settings.level {
            return;
        }
        let stamp = Time::from_nanos(system_now());
        if self.settings.stdout {
            eprintln!(
                "[{tag}] [{}.{:09}] [{}]: {msg}",
                stamp.sec, stamp.nanosec, self.name
            );
        }
        if self.settings.rosout {
            let handle = &self.handle;
            handle.rosout_raw(stamp.into(), level, &self.name, msg, file!(), "", line!());
        }
    }
}

/// One map received, or why it could not be read, with its slot (0 `probability_map`, i the
/// map of horizon i - 1).
type MapEvent = (usize, Result<OccupancyGrid, String>);

/// The node's inputs and output, created in this order after the map subscriptions.
struct Endpoints {
    pose: Subscription<PoseStamped>,
    goal: Subscription<PoseStamped>,
    plan: Publisher<Path>,
}

async fn run_planner(settings: PlannerParams) -> Result<(), NodeError> {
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

    let (mut map_rx, map_tasks) = subscribe_maps(&mut node, s)?;
    let io = open_endpoints(&mut node, s)?;
    let log = Logger {
        handle: node.logging_handle(),
        name: fqn.trim_start_matches('/').replace('/', "."),
        settings: s.log.clone(),
    };
    let services = ParameterServices::new(&mut node).map_err(dds)?;
    let table = ParameterTable::of(&PROBMAP_PLANNER, s.ros_parameters());
    let service_task = tokio::task::spawn(services.serve(Arc::new(table)));
    announce(&log, &fqn, s);

    let mut state = PlannerState::new(settings.clone());
    let stop = loop {
        let deadline = state.deadline().map(wall_instant);
        let outcome = tokio::select! {
            biased;
            _ = sigint.recv() => break "SIGINT",
            _ = sigterm.recv() => break "SIGTERM",
            Some((slot, taken)) = map_rx.recv() => match taken {
                Ok(grid) => state.on_map(slot, &grid, system_now()),
                Err(e) => Outcome::Refused(format!("Malformed map: {e}")),
            },
            r = io.pose.async_take() => match r {
                Ok((msg, _)) => state.on_pose(&msg),
                Err(e) => Outcome::Refused(format!("Malformed pose: {e}")),
            },
            r = io.goal.async_take() => match r {
                Ok((msg, _)) => state.on_goal(&msg),
                Err(e) => Outcome::Refused(format!("Malformed goal: {e}")),
            },
            _ = async { tokio::time::sleep_until(deadline.expect("guarded")).await },
                if deadline.is_some() => state.on_deadline(),
        };
        deliver(outcome, &io.plan, &log);
    };
    shut_down(stop, log, service_task, map_tasks, io).await;
    drop(node);
    tokio::time::sleep(SHUTDOWN_GRACE).await;
    drop(context);
    Ok(())
}

/// One subscription per map (`probability_map`, then `predicted/map_<ms>ms` for each horizon,
/// slot 0, 1, ...), each drained by a task of its own into the one channel returned.
fn subscribe_maps(
    node: &mut ros2_client::Node,
    s: &PlannerParams,
) -> Result<(mpsc::Receiver<MapEvent>, Vec<JoinHandle<()>>), NodeError> {
    let map_names = std::iter::once("probability_map".to_string()).chain(
        s.horizons
            .iter()
            .map(|&h| format!("predicted/map_{}ms", horizon_ms(h))),
    );
    let (map_tx, map_rx) = mpsc::channel::<MapEvent>(16);
    let mut map_tasks = Vec::new();
    for (slot, name) in map_names.enumerate() {
        let qos = latched_qos();
        let topic = node
            .create_topic(&topic_name(s, &name)?, OccupancyGrid::type_name(), &qos)
            .map_err(dds)?;
        let sub: Subscription<OccupancyGrid> =
            node.create_subscription(&topic, Some(qos)).map_err(dds)?;
        let tx = map_tx.clone();
        map_tasks.push(tokio::task::spawn(async move {
            loop {
                let taken = sub.async_take().await;
                let event = (slot, taken.map(|(m, _)| m).map_err(|e| e.to_string()));
                if tx.send(event).await.is_err() {
                    break;
                }
            }
        }));
    }
    Ok((map_rx, map_tasks))
}

/// `pose` (best-effort), `goal` (reliable) and `plan` (reliable, depth 10).
fn open_endpoints(node: &mut ros2_client::Node, s: &PlannerParams) -> Result<Endpoints, NodeError> {
    let subscribe = |node: &mut ros2_client::Node, name: &str, reliable: bool| {
        let qos = input_qos(reliable);
        let topic = node
            .create_topic(&topic_name(s, name)?, PoseStamped::type_name(), &qos)
            .map_err(dds)?;
        node.create_subscription::<PoseStamped>(&topic, Some(qos))
            .map_err(dds)
    };
    let pose = subscribe(node, "pose", false)?;
    let goal = subscribe(node, "goal", true)?;
    let plan_qos = reliable_qos(10);
    let plan_topic = node
        .create_topic(&topic_name(s, "plan")?, Path::type_name(), &plan_qos)
        .map_err(dds)?;
    let plan = node
        .create_publisher(&plan_topic, Some(plan_qos))
        .map_err(dds)?;
    Ok(Endpoints { pose, goal, plan })
}

/// The startup line, then each warning the parameters gave.
fn announce(log: &Logger, fqn: &str, s: &PlannerParams) {
    log.log(
        LogLevel::Info,
        &format!(
            "{fqn} started: horizons {:?} s, {} m/s, radius {} m, risk_weight {} s",
            s.horizons, s.planner.vehicle_speed, s.planner.vehicle_radius, s.planner.risk_weight
        ),
    );
    for warning in &s.warnings {
        log.log(LogLevel::Warn, warning);
    }
}

/// A plan is published (DEBUG its length, WARN if it could not be), a refusal logged at WARN.
fn deliver(outcome: Outcome, plan_pub: &Publisher<Path>, log: &Logger) {
    match outcome {
        Outcome::Waiting => {}
        Outcome::Plan(path) => {
            let poses = path.poses.len();
            match plan_pub.publish(path) {
                Ok(()) => log.log(LogLevel::Debug, &format!("Plan of {poses} poses")),
                Err(e) => log.log(LogLevel::Warn, &format!("Plan not published: {e:?}")),
            }
        }
        Outcome::Refused(why) => log.log(LogLevel::Warn, &why),
    }
}

/// Logs why the loop stopped, ends the service and map tasks, and drops the endpoints and the
/// logger before the node.
async fn shut_down(
    stop: &str,
    log: Logger,
    service_task: JoinHandle<()>,
    map_tasks: Vec<JoinHandle<()>>,
    io: Endpoints,
) {
    log.log(LogLevel::Info, &format!("{stop}: shutting down"));
    service_task.abort();
    let _ = service_task.await;
    for task in map_tasks {
        task.abort();
        let _ = task.await;
    }
    drop((io, log));
}

/// The tokio instant of wall time `t` (ns of the system clock).
fn wall_instant(t: Nanos) -> tokio::time::Instant {
    let wait = (t - system_now()).max(0) as u64;
    tokio::time::Instant::now() + Duration::from_nanos(wait)
}
