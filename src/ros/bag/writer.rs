//! Writing an MCAP rosbag2 bag that appears whole or not at all (layout: module doc).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;

use super::definitions;
use super::error::BagError;
use super::metadata::{self, BagSummary, TopicSummary};
use super::qos::{self, Qos};
use crate::ros::msg::RosMessage;

/// The MCAP header's `library`: the writer and its version (no build date, no host).
const LIBRARY: &str = concat!("probmap ", env!("CARGO_PKG_VERSION"));
/// The ROS distribution whose message definitions probmap speaks.
const ROS_DISTRO: &str = "kilted";

/// A topic to write: name, type and what rosbag2 records about it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicSpec {
    /// The topic name, resolved (e.g. `/probability_map`).
    pub name: String,
    /// The message type, `pkg/msg/Name`.
    pub type_name: String,
    /// The REP-2016 type hash.
    pub type_hash: String,
    /// The `ros2msg` definition text stored as the schema (empty: no schema).
    pub definition: String,
    /// The publisher's QoS.
    pub offered_qos: Vec<Qos>,
}

impl TopicSpec {
    /// A topic of type `M`, its definition from [`definitions`], offered with `qos`.
    pub fn of<M: RosMessage>(name: impl Into<String>, qos: Vec<Qos>) -> Self {
        let type_name = M::full_name();
        TopicSpec {
            name: name.into(),
            definition: definitions::ros2msg(&type_name)
                .unwrap_or_default()
                .to_owned(),
            type_name,
            type_hash: M::TYPE_HASH.to_owned(),
            offered_qos: qos,
        }
    }
}

/// A topic added to a [`BagWriter`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TopicId(usize);

struct WrittenTopic {
    spec: TopicSpec,
    channel_id: u16,
    count: u64,
}

/// Whether the output is a bag directory or a lone MCAP file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Layout {
    Directory,
    File,
}

/// A bag being written. Nothing exists at its path until [`BagWriter::finish`].
pub struct BagWriter {
    path: PathBuf,
    layout: Layout,
    /// The temporary directory (or file) renamed to `path` at the end.
    partial: PathBuf,
    /// The MCAP file being written (inside `partial`, or `partial` itself).
    mcap_path: PathBuf,
    file_name: String,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    topics: Vec<WrittenTopic>,
    custom_data: BTreeMap<String, String>,
    bounds: Option<(u64, u64)>,
    message_count: u64,
}

impl BagWriter {
    /// Starts a bag at `path`: a lone MCAP file if it ends in `.mcap`, else a bag directory
    /// holding `<name>_0.mcap` and `metadata.yaml` (rosbag2's names). `path` must not exist;
    /// its parent must. The bag is written under `.<name>.partial` beside it (a stale one
    /// from a killed run is replaced).
    pub fn create(path: impl AsRef<Path>) -> Result<Self, BagError> {
        let path = path.as_ref().to_owned();
        if path.symlink_metadata().is_ok() {
            return Err(BagError::Exists { path });
        }
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| BagError::NotABag {
                path: path.clone(),
                reason: "the output needs a file name".into(),
            })?
            .to_owned();
        let layout = match path.extension() {
            Some(e) if e == "mcap" => Layout::File,
            _ => Layout::Directory,
        };
        let partial = path.with_file_name(format!(".{name}.partial"));
        remove(&partial);
        let (mcap_path, file_name) = match layout {
            Layout::File => (partial.clone(), name.clone()),
            Layout::Directory => {
                std::fs::create_dir(&partial).map_err(|e| BagError::io("create", &partial, e))?;
                let file_name = format!("{name}_0.mcap");
                (partial.join(&file_name), file_name)
            }
        };
        let mut writer = BagWriter {
            path,
            layout,
            partial,
            mcap_path,
            file_name,
            mcap: None,
            topics: Vec::new(),
            custom_data: BTreeMap::new(),
            bounds: None,
            message_count: 0,
        };
        let file = File::create_new(&writer.mcap_path)
            .map_err(|e| BagError::io("create", &writer.mcap_path, e))?;
        let options = mcap::WriteOptions::new()
            .profile("ros2")
            .library(LIBRARY)
            .compression(None);
        let mcap = options
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|e| writer.write_error(e))?;
        writer.mcap = Some(mcap);
        Ok(writer)
    }

    /// Sets one `custom_data` pair of the bag's metadata.
    pub fn set_custom_data(&mut self, key: impl Into<String>, value: impl Into<String>) {
        self.custom_data.insert(key.into(), value.into());
    }

    /// Adds a topic; its channel comes after those added before.
    pub fn add_topic(&mut self, spec: TopicSpec) -> Result<TopicId, BagError> {
        if self.topics.iter().any(|t| t.spec.name == spec.name) {
            return Err(BagError::DuplicateTopic {
                path: self.path.clone(),
                topic: spec.name,
            });
        }
        let encoding = if spec.definition.is_empty() {
            ""
        } else {
            definitions::ENCODING
        };
        let channel_metadata = BTreeMap::from([
            (
                "offered_qos_profiles".to_owned(),
                qos::to_yaml(&spec.offered_qos, 0),
            ),
            ("topic_type_hash".to_owned(), spec.type_hash.clone()),
        ]);
        let mcap = self.mcap.as_mut().expect("open until finish");
        let added = mcap
            .add_schema(&spec.type_name, encoding, spec.definition.as_bytes())
            .and_then(|schema| mcap.add_channel(schema, &spec.name, "cdr", &channel_metadata));
        let channel_id = added.map_err(|e| self.write_error(e))?;
        self.topics.push(WrittenTopic {
            spec,
            channel_id,
            count: 0,
        });
        Ok(TopicId(self.topics.len() - 1))
    }

    /// Writes one message on `topic`: `data` is its CDR bytes (encapsulation header first),
    /// times in ns. The sequence number is the topic's count so far plus one.
    pub fn write(
        &mut self,
        topic: TopicId,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), BagError> {
        let t = &mut self.topics[topic.0];
        t.count += 1;
        let header = MessageHeader {
            channel_id: t.channel_id,
            sequence: t.count as u32,
            log_time,
            publish_time,
        };
        let mcap = self.mcap.as_mut().expect("open until finish");
        if let Err(e) = mcap.write_to_known_channel(&header, data) {
            return Err(self.write_error(e));
        }
        self.message_count += 1;
        self.bounds = Some(match self.bounds {
            None => (log_time, log_time),
            Some((lo, hi)) => (lo.min(log_time), hi.max(log_time)),
        });
        Ok(())
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.message_count
    }

    /// Finishes the MCAP file (summary, footer), writes `metadata.yaml` for a directory, and
    /// renames the bag into place. Returns its path.
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        let info = metadata::info_yaml(&self.summary());
        let record = mcap::records::Metadata {
            name: "rosbag2".to_owned(),
            metadata: BTreeMap::from([
                ("ROS_DISTRO".to_owned(), ROS_DISTRO.to_owned()),
                ("serialized_metadata".to_owned(), info),
            ]),
        };
        let mut mcap = self.mcap.take().expect("open until finish");
        let finished = mcap.write_metadata(&record).and_then(|_| mcap.finish());
        finished.map_err(|e| self.write_error(e))?;
        let file = mcap
            .into_inner()
            .into_inner()
            .map_err(|e| BagError::io("write", &self.mcap_path, e.into_error()))?;
        file.sync_all()
            .map_err(|e| BagError::io("write", &self.mcap_path, e))?;
        if self.layout == Layout::Directory {
            let yaml = self.partial.join("metadata.yaml");
            let text = metadata::to_yaml(&self.summary());
            write_synced(&yaml, text.as_bytes())?;
        }
        if self.path.symlink_metadata().is_ok() {
            return Err(BagError::Exists {
                path: self.path.clone(),
            });
        }
        std::fs::rename(&self.partial, &self.path)
            .map_err(|e| BagError::io("rename", &self.partial, e))?;
        Ok(self.path.clone())
    }

    fn summary(&self) -> BagSummary<'_> {
        let (start_ns, end_ns) = self.bounds.unwrap_or((0, 0));
        BagSummary {
            file_name: &self.file_name,
            topics: self
                .topics
                .iter()
                .map(|t| TopicSummary {
                    name: &t.spec.name,
                    type_name: &t.spec.type_name,
                    type_hash: &t.spec.type_hash,
                    offered_qos: &t.spec.offered_qos,
                    message_count: t.count,
                })
                .collect(),
            start_ns,
            duration_ns: end_ns - start_ns,
            message_count: self.message_count,
            custom_data: &self.custom_data,
            ros_distro: ROS_DISTRO,
        }
    }

    fn write_error(&self, e: mcap::McapError) -> BagError {
        match e {
            mcap::McapError::Io(e) => BagError::io("write", &self.mcap_path, e),
            e => BagError::Write {
                path: self.mcap_path.clone(),
                reason: e.to_string(),
            },
        }
    }
}

impl Drop for BagWriter {
    /// An unfinished bag leaves nothing behind.
    fn drop(&mut self) {
        if let Some(mcap) = self.mcap.take() {
            // into_inner, not drop: dropping the mcap writer would write a footer first.
            drop(mcap.into_inner());
        }
        if self.partial.symlink_metadata().is_ok() {
            remove(&self.partial);
        }
    }
}

fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), BagError> {
    let mut file = File::create_new(path).map_err(|e| BagError::io("create", path, e))?;
    file.write_all(bytes)
        .and_then(|_| file.sync_all())
        .map_err(|e| BagError::io("write", path, e))
}

/// Removes a file or directory tree, if there is one (best effort: the caller goes on).
fn remove(path: &Path) {
    let Ok(meta) = path.symlink_metadata() else {
        return;
    };
    let _ = if meta.is_dir() {
        std::fs::remove_dir_all(path)
    } else {
        std::fs::remove_file(path)
    };
}
