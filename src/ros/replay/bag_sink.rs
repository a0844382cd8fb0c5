//! The replay's [`Sink`]: every message the node publishes, as the CDR bytes the node sends,
//! into a rosbag2 bag on the node's topic names with the node's QoS, at the ROS time it was
//! published.

use crate::ros::bag::{BagError, BagWriter, Qos, TopicId, TopicSpec};
use crate::ros::msg::{
    to_cdr, DiagnosticArray, Float32MultiArray, MarkerArray, OccupancyGrid, RosMessage, Time,
};
use crate::ros::node::{latched_qos, reliable_qos, Message, PublishError, Sink, Topic};
use crate::ros::params::{predicted_map_topic, NodeParams};

/// A bag writer with one topic per output of the node that `settings` enable
/// (docs/INTERFACE.md), added in the order the node creates its publishers. `/diagnostics` is
/// not written: it reports wall-clock step times and the node's health, not the estimator's
/// outputs, and would make two replays differ.
pub(super) struct BagSink {
    writer: BagWriter,
    map: TopicId,
    map_raw: Option<TopicId>,
    /// By id - 1.
    beliefs: Vec<TopicId>,
    beliefs_raw: Option<TopicId>,
    /// `predicted/map_<ms>ms` by horizon, and their `_raw` twins (empty without `publish.raw`).
    predicted: Vec<TopicId>,
    predicted_raw: Vec<TopicId>,
    association: TopicId,
    markers: TopicId,
    /// The first write that failed: the replay stops on it.
    failed: Option<BagError>,
}

impl BagSink {
    /// Adds the output topics to `writer`.
    pub(super) fn new(mut writer: BagWriter, settings: &NodeParams) -> Result<Self, BagError> {
        let s = settings;
        let latched = || vec![Qos::from(&latched_qos())];
        let mut add = |name: &str, spec: fn(String, Vec<Qos>) -> TopicSpec, qos: Vec<Qos>| {
            writer.add_topic(spec(s.resolve_name(name), qos))
        };
        let map = add("probability_map", spec::<OccupancyGrid>, latched())?;
        let map_raw = if s.publish_raw {
            Some(add(
                "probability_map_raw",
                spec::<Float32MultiArray>,
                latched(),
            )?)
        } else {
            None
        };
        let mut beliefs = Vec::new();
        if s.publish_belief_grids {
            for i in 1..=s.estimator.obstacle_count {
                let name = format!("beliefs/obstacle_{i}");
                beliefs.push(add(&name, spec::<OccupancyGrid>, latched())?);
            }
        }
        let beliefs_raw = if s.publish_raw {
            Some(add("beliefs_raw", spec::<Float32MultiArray>, latched())?)
        } else {
            None
        };
        let mut predicted = Vec::new();
        for &h in &s.prediction_horizons {
            predicted.push(add(
                &predicted_map_topic(h),
                spec::<OccupancyGrid>,
                latched(),
            )?);
        }
        let mut predicted_raw = Vec::new();
        for &h in s.prediction_horizons.iter().filter(|_| s.publish_raw) {
            let name = format!("{}_raw", predicted_map_topic(h));
            predicted_raw.push(add(&name, spec::<Float32MultiArray>, latched())?);
        }
        let reliable = |depth| vec![Qos::from(&reliable_qos(depth))];
        let association = add("association", spec::<DiagnosticArray>, reliable(50))?;
        let markers = add("obstacles", spec::<MarkerArray>, reliable(10))?;
        Ok(BagSink {
            writer,
            map,
            map_raw,
            beliefs,
            beliefs_raw,
            predicted,
            predicted_raw,
            association,
            markers,
            failed: None,
        })
    }

    /// The first write that failed, taken.
    pub(super) fn take_error(&mut self) -> Option<BagError> {
        self.failed.take()
    }

    /// The bag, to finish.
    pub(super) fn into_writer(self) -> BagWriter {
        self.writer
    }

    /// The bag topic of `topic`; `None` for `/diagnostics`, which is not written.
    fn topic_id(&self, topic: Topic) -> Result<Option<TopicId>, PublishError> {
        let missing = || PublishError(format!("No bag topic for {topic:?}"));
        Ok(Some(match topic {
            Topic::Map => self.map,
            Topic::MapRaw => self.map_raw.ok_or_else(missing)?,
            Topic::Belief(id) => *self.beliefs.get(id.wrapping_sub(1)).ok_or_else(missing)?,
            Topic::BeliefsRaw => self.beliefs_raw.ok_or_else(missing)?,
            Topic::Predicted(i) => *self.predicted.get(i).ok_or_else(missing)?,
            Topic::PredictedRaw(i) => *self.predicted_raw.get(i).ok_or_else(missing)?,
            Topic::Association => self.association,
            Topic::Markers => self.markers,
            Topic::Diagnostics => return Ok(None),
        }))
    }
}

/// A [`TopicSpec`] of type `M`, as a plain function for [`BagSink::new`]'s table.
fn spec<M: RosMessage>(name: String, qos: Vec<Qos>) -> TopicSpec {
    TopicSpec::of::<M>(name, qos)
}

impl Sink for BagSink {
    fn publish(&mut self, topic: Topic, msg: Message<'_>, now: Time) -> Result<(), PublishError> {
        let Some(id) = self.topic_id(topic)? else {
            return Ok(());
        };
        let encoded = match msg {
            Message::Grid(m) => to_cdr(&**m),
            Message::Array(m) => to_cdr(&**m),
            Message::Statuses(m) => to_cdr(&**m),
            Message::Markers(m) => to_cdr(&**m),
        };
        let mut data = encoded.map_err(|e| PublishError(format!("Encoding {topic:?}: {e}")))?;
        // The node's DDS writer (RustDDS) sends the CDR padded with zeros to a multiple of 4
        // bytes; a recorder stores those bytes, and so does the replay.
        data.resize(data.len().next_multiple_of(4), 0);
        let t = now.to_nanos().max(0) as u64;
        self.writer.write(id, t, t, &data).map_err(|e| {
            let text = e.to_string();
            self.failed.get_or_insert(e);
            PublishError(text)
        })
    }
}
