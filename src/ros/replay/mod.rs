//! `probmap_replay IN OUT [--ros-args ...]`: the node's run over a recorded bag, offline.
//!
//! The bag's inputs (`pose`, or `odom` with `pose_source: odometry`, or `/tf` and
//! `/tf_static` with `pose_source: tf`; `detections` and `/clock`, resolved as the node resolves
//! them: namespace, `-r` remaps; with `vehicles`, each vehicle's `<name>/pose` (or `odom`) and
//! `<name>/detections`) are handed in log-time order to the node's own state machine
//! ([`OfflineNode`]), on simulated time, and every message it publishes is written into OUT, a
//! rosbag2 bag (MCAP), on the node's topic names and types, in the node's CDR, with the node's
//! stamps, logged at the ROS time of publication. So the ticks are those of a live node on
//! `use_sim_time` (docs/INTERFACE.md "Time"): t_k = k dt of the recorded `/clock`. The inputs
//! are taken in the order they were published in, not the recorder's (see [`read_inputs`]). A
//! bag without `/clock` is timed by its inputs: before each pose or scan, ROS time moves to the
//! message's stamp (never back). Nothing depends on the wall clock or the machine: two replays of one bag
//! with one set of parameters write the same bytes.
//!
//! The predicted maps (`prediction.horizons`) are written too: after each input the node's
//! forecast runs to its end, as the live node's loop runs it stop by stop while no input
//! waits, so the replay is a node whose forecast always finishes before the next input (a live
//! node slower than that skips the forecasts of the ticks that find one under way).
//!
//! Not written: `/diagnostics` (wall-clock step times and health; see [`BagSink`]) and
//! `/rosout` (the log goes to stderr as the node's does). An unreadable message is counted and
//! skipped, as the node does. A missing input topic, an input of the wrong type, an unreadable
//! or truncated bag, or an OUT that exists is an error before anything is written; OUT is
//! written under a temporary name and appears only when complete.

mod bag_sink;

use std::path::PathBuf;

use thiserror::Error;

use self::bag_sink::BagSink;
use crate::ros::bag::{BagError, BagMessage, BagReader, BagWriter};
use crate::ros::clock::Nanos;
use crate::ros::msg::{
    from_cdr, CdrError, Clock, Odometry, PoseArray, PoseStamped, TFMessage, Time,
};
use crate::ros::node::{describe, Counters, NodeError, OfflineNode};
use crate::ros::params::{Invocation, NodeParams, ParamError, PoseSource};
use crate::ros::tf::Kind;

/// What `probmap_replay` was asked to do.
#[derive(Debug, Clone)]
pub struct ReplayArgs {
    /// The recorded bag: a rosbag2 directory or an `.mcap` file.
    pub input: PathBuf,
    /// The bag to write (a directory, or a lone file if it ends in `.mcap`); must not exist.
    pub output: PathBuf,
    /// The node's parameters, names and remaps, from `--ros-args`.
    pub settings: NodeParams,
}

/// Why a replay could not run or stopped.
#[derive(Debug, Error)]
pub enum ReplayError {
    /// IN or OUT missing, or an argument before `--ros-args` that is neither.
    #[error("usage: probmap_replay IN OUT [--ros-args ...] ({0})")]
    Usage(String),
    /// A bad parameter.
    #[error(transparent)]
    Params(#[from] ParamError),
    /// Reading IN or writing OUT.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// The estimator refused the configuration.
    #[error(transparent)]
    Node(#[from] NodeError),
}

/// The command line `probmap_replay IN OUT [--ros-args ...]` (without the program name).
pub fn parse_args<I, S>(args: I) -> Result<Invocation<ReplayArgs>, ReplayError>
where
    I: IntoIterator<Item = S>,
    S: AsRef<str>,
{
    let args: Vec<String> = args.into_iter().map(|a| a.as_ref().to_owned()).collect();
    if args.iter().any(|a| a == "-h" || a == "--help") {
        return Ok(Invocation::Help);
    }
    let ros = args
        .iter()
        .position(|a| a == "--ros-args")
        .unwrap_or(args.len());
    let [input, output] = &args[..ros] else {
        let why = format!("{} arguments before --ros-args, 2 expected", ros);
        return Err(ReplayError::Usage(why));
    };
    let settings = match NodeParams::from_args(&args[ros..])? {
        Invocation::Run(settings) => *settings,
        Invocation::Help => return Ok(Invocation::Help),
    };
    Ok(Invocation::Run(Box::new(ReplayArgs {
        input: input.into(),
        output: output.into(),
        settings,
    })))
}

/// How far a replay has come.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Input messages handled.
    pub done: u64,
    /// Input messages in the bag.
    pub total: u64,
    /// ROS time now (ns), `None` before it starts.
    pub now: Option<i64>,
}

/// What a finished replay did.
#[derive(Debug, Clone)]
pub struct Summary {
    /// The bag written.
    pub output: PathBuf,
    /// Input messages handled.
    pub inputs: u64,
    /// Messages written.
    pub outputs: u64,
    /// The node's counters at the end (scans applied, refused, ...).
    pub counters: Counters,
}

/// The input topics of the bag, as the node resolves them; the per-vehicle ones by vehicle
/// (`vehicles`: `<name>/pose`, ...; one, unprefixed, without).
struct InputTopics {
    /// `pose`, or `odom` with `pose_source: odometry`; none with `pose_source: tf`.
    pose: Vec<String>,
    odometry: bool,
    /// With `pose_source: tf`: `/tf` and `/tf_static` (resolved), those the bag has.
    tf: Vec<(String, Kind)>,
    scan: Vec<String>,
    /// `None` when the bag has no `/clock`: ROS time follows the inputs' stamps.
    clock: Option<String>,
}

impl InputTopics {
    /// Checks that `bag` has the node's inputs with their types: with `pose_source: tf`, `/tf`
    /// or `/tf_static` (at least one), each a TFMessage.
    fn of(bag: &BagReader, settings: &NodeParams) -> Result<Self, BagError> {
        let odometry = settings.pose_source == PoseSource::Odometry;
        let scan = vehicle_topics(settings, "detections");
        let clock = settings.resolve_name("/clock");
        let (pose, tf) = if settings.pose_source == PoseSource::Tf {
            (Vec::new(), Self::tf_topics(bag, settings)?)
        } else if odometry {
            let names = vehicle_topics(settings, "odom");
            for name in &names {
                bag.require_type::<Odometry>(name)?;
            }
            (names, Vec::new())
        } else {
            let names = vehicle_topics(settings, "pose");
            for name in &names {
                bag.require_type::<PoseStamped>(name)?;
            }
            (names, Vec::new())
        };
        for name in &scan {
            bag.require_type::<PoseArray>(name)?;
        }
        let clock = match bag.topic(&clock) {
            Some(_) => Some(bag.require_type::<Clock>(&clock)?.name.clone()),
            None => None,
        };
        Ok(InputTopics {
            pose,
            odometry,
            tf,
            scan,
            clock,
        })
    }

    /// `/tf` and `/tf_static` as the bag has them; `/tf` is required when neither is there.
    fn tf_topics(bag: &BagReader, settings: &NodeParams) -> Result<Vec<(String, Kind)>, BagError> {
        let mut tf = Vec::new();
        for kind in [Kind::Dynamic, Kind::Static] {
            let name = settings.resolve_name(kind.topic());
            if bag.topic(&name).is_some() {
                bag.require_type::<TFMessage>(&name)?;
                tf.push((name, kind));
            }
        }
        if tf.is_empty() {
            bag.require_type::<TFMessage>(&settings.resolve_name(Kind::Dynamic.topic()))?;
        }
        Ok(tf)
    }

    fn names(&self) -> Vec<&str> {
        let mut names: Vec<&str> = self.scan.iter().map(String::as_str).collect();
        names.extend(self.pose.iter().map(String::as_str));
        names.extend(self.tf.iter().map(|(name, _)| name.as_str()));
        names.extend(self.clock.as_deref());
        names
    }

    /// The TF kind of topic `name`, if it is one of the TF inputs.
    fn tf_kind(&self, name: &str) -> Option<Kind> {
        self.tf
            .iter()
            .find(|(n, _)| n == name)
            .map(|&(_, kind)| kind)
    }
}

/// Input topic `name` of each vehicle, resolved: `name` for the one default vehicle,
/// `<vehicle>/name` for each of `vehicles`.
fn vehicle_topics(settings: &NodeParams, name: &str) -> Vec<String> {
    if settings.vehicles.is_empty() {
        return vec![settings.resolve_name(name)];
    }
    let prefixed = settings.vehicles.iter().map(|v| v.prefixed(name));
    prefixed.map(|n| settings.resolve_name(&n)).collect()
}

/// Replays `args.input` into `args.output`, calling `progress` now and then.
pub fn replay(
    args: &ReplayArgs,
    progress: &mut dyn FnMut(Progress),
) -> Result<Summary, ReplayError> {
    let bag = BagReader::open(&args.input)?;
    let topics = InputTopics::of(&bag, &args.settings)?;
    let inputs = read_inputs(&bag, &topics)?;
    let writer = BagWriter::create(&args.output)?;
    let sink = BagSink::new(writer, &args.settings)?;
    let startup = startup_line(&args.settings, &args.input, &topics);
    let mut node = OfflineNode::new(args.settings.clone(), sink, &startup)?;
    let total = inputs.len() as u64;
    for (done, input) in (1..).zip(inputs) {
        handle(&mut node, topics.clock.is_some(), input);
        node.finish_forecast();
        if let Some(e) = node.sink().take_error() {
            return Err(e.into());
        }
        if done % PROGRESS_EVERY == 0 || done == total {
            let now = node.now();
            progress(Progress { done, total, now });
        }
    }
    let counters = node.counters().clone();
    let writer = node.into_sink().into_writer();
    let outputs = writer.message_count();
    let output = writer.finish()?;
    Ok(Summary {
        output,
        inputs: total,
        outputs,
        counters,
    })
}

/// Input messages between two progress reports.
const PROGRESS_EVERY: u64 = 256;

/// One recorded input, decoded.
enum Input {
    Clock(Time),
    /// Of the vehicle of that index (0 without `vehicles`).
    Pose(usize, PoseStamped),
    /// Boxed: an Odometry is six times a pose's size.
    Odometry(usize, Box<Odometry>),
    Scan(usize, PoseArray),
    /// On `/tf` or `/tf_static`.
    Tf(TFMessage, Kind),
    /// Not decodable, on the input named.
    Malformed(&'static str, String),
}

impl Input {
    /// Decodes `msg` of `topics`.
    fn of(msg: &BagMessage, topics: &InputTopics) -> Self {
        let name = msg.topic.name.as_str();
        let bad = |what: &'static str, e: CdrError| Input::Malformed(what, e.to_string());
        if topics.clock.as_deref() == Some(name) {
            from_cdr::<Clock>(&msg.data)
                .map_or_else(|e| bad("/clock", e), |c| Input::Clock(c.clock))
        } else if let Some(kind) = topics.tf_kind(name) {
            from_cdr(&msg.data).map_or_else(|e| bad(kind.topic(), e), |m| Input::Tf(m, kind))
        } else if let Some(v) = topics.pose.iter().position(|p| p == name) {
            if topics.odometry {
                let odometry = |o| Input::Odometry(v, Box::new(o));
                from_cdr(&msg.data).map_or_else(|e| bad("odom", e), odometry)
            } else {
                from_cdr(&msg.data).map_or_else(|e| bad("pose", e), |p| Input::Pose(v, p))
            }
        } else {
            let v = topics.scan.iter().position(|p| p == name).unwrap_or(0);
            from_cdr(&msg.data).map_or_else(|e| bad("detections", e), |s| Input::Scan(v, s))
        }
    }

    /// Its own time (a `/clock`'s value, a pose's or scan's stamp, a `/tf` message's newest
    /// transform's), and its rank among inputs of one time as a simulator publishes them:
    /// `/clock`, then the pose, then the scan. A `/tf_static` comes before everything: static
    /// transforms are valid at every stamp, and their latched messages are recorded whenever
    /// the recorder joined.
    fn time(&self) -> Option<(Nanos, u8)> {
        match self {
            Input::Tf(_, Kind::Static) => Some((Nanos::MIN, 0)),
            Input::Tf(m, Kind::Dynamic) => {
                let newest = m.transforms.iter().map(|t| t.header.stamp.to_nanos()).max();
                newest.map(|t| (t, 1))
            }
            Input::Clock(t) => Some((t.to_nanos(), 0)),
            Input::Pose(_, p) => Some((p.header.stamp.to_nanos(), 1)),
            Input::Odometry(_, o) => Some((o.header.stamp.to_nanos(), 1)),
            Input::Scan(_, s) => Some((s.header.stamp.to_nanos(), 2)),
            Input::Malformed(..) => None,
        }
    }
}

/// The inputs of `bag`, decoded, in the order a live node would have received them.
///
/// A recorder logs what it takes in its own order: the harness's recorder, behind on a fast
/// `/clock`, logs a scan before the `/clock` that preceded it, and a replay in log order would
/// then find the scan ahead of ROS time. So the inputs are taken in the order of their own
/// times ([`Input::time`]; ties in log order), the order they were published in. A bag whose
/// `/clock` jumps back (a looped simulator) has no such order and is replayed in log order, as
/// is every input when the bag has no `/clock`. An unreadable message keeps its log-order place
/// after the readable message logged before it. `/tf_static` messages come first either way.
fn read_inputs(bag: &BagReader, topics: &InputTopics) -> Result<Vec<Input>, BagError> {
    let mut inputs = Vec::new();
    for msg in bag.messages_on(&topics.names())? {
        inputs.push(Input::of(&msg?, topics));
    }
    let clocks = inputs.iter().filter_map(|i| match i {
        Input::Clock(t) => Some(t.to_nanos()),
        _ => None,
    });
    let monotonic = clocks.clone().zip(clocks.skip(1)).all(|(a, b)| a <= b);
    if topics.clock.is_some() && monotonic {
        let mut last = (Nanos::MIN, 0);
        let mut keyed: Vec<((Nanos, u8), usize, Input)> = inputs
            .into_iter()
            .enumerate()
            .map(|(i, input)| {
                last = input.time().unwrap_or(last);
                (last, i, input)
            })
            .collect();
        keyed.sort_by_key(|(time, i, _)| (*time, *i));
        inputs = keyed.into_iter().map(|(_, _, input)| input).collect();
    }
    // Static transforms first in either order (see [`Input::time`]).
    inputs.sort_by_key(|input| !matches!(input, Input::Tf(_, Kind::Static)));
    Ok(inputs)
}

/// One input handed to the node as the live node handles it on arrival.
fn handle(node: &mut OfflineNode<BagSink>, has_clock: bool, input: Input) {
    // Without a recorded `/clock`, ROS time moves to an input's stamp before the node takes it
    // (a static transform has none: it holds at every stamp).
    let timed = !matches!(input, Input::Tf(_, Kind::Static));
    if let (false, true, Some((t, _))) = (has_clock, timed, input.time()) {
        if node.now().is_none_or(|now| t > now) {
            node.on_clock(Time::from_nanos(t));
        }
    }
    match input {
        Input::Clock(t) => node.on_clock(t),
        Input::Pose(v, pose) => node.on_vehicle_pose(v, pose),
        Input::Odometry(v, odometry) => node.on_vehicle_odometry(v, *odometry),
        Input::Scan(v, scan) => node.on_vehicle_scan(v, scan),
        Input::Tf(msg, kind) => node.on_tf(&msg, kind),
        Input::Malformed(topic, e) => node.on_malformed(topic, e),
    }
}

/// The startup line: what is replayed, with which estimator, timed by what.
fn startup_line(settings: &NodeParams, input: &std::path::Path, inputs: &InputTopics) -> String {
    format!(
        "{} replaying {}: {}, time from {}",
        settings.fully_qualified_name(),
        input.display(),
        describe(settings),
        inputs.clock.as_deref().unwrap_or("the inputs' stamps"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_line_is_in_out_then_the_nodes_ros_args() {
        let Ok(Invocation::Run(args)) = parse_args([
            "in_bag",
            "out.mcap",
            "--ros-args",
            "-p",
            "dt:=0.25",
            "-r",
            "__ns:=/a",
        ]) else {
            panic!("a valid command line");
        };
        assert_eq!(args.input, PathBuf::from("in_bag"));
        assert_eq!(args.output, PathBuf::from("out.mcap"));
        assert_eq!(args.settings.estimator.dt, 0.25);
        assert_eq!(args.settings.resolve_name("detections"), "/a/detections");
        let Ok(Invocation::Run(args)) = parse_args(["in", "out"]) else {
            panic!("no --ros-args is valid");
        };
        assert_eq!(
            args.settings.estimator.dt,
            NodeParams::defaults().estimator.dt
        );
    }

    #[test]
    fn a_missing_or_extra_path_and_a_bad_parameter_are_refused() {
        for bad in [&["in"][..], &[], &["a", "b", "c"], &["in", "--ros-args"]] {
            let e = parse_args(bad.iter().copied()).unwrap_err();
            assert!(matches!(e, ReplayError::Usage(_)), "{bad:?}: {e}");
        }
        let e = parse_args(["in", "out", "--ros-args", "-p", "dt:=-1.0"]).unwrap_err();
        assert!(matches!(e, ReplayError::Params(_)), "{e}");
        assert!(matches!(parse_args(["--help"]), Ok(Invocation::Help)));
    }
}
