//! Opening a bag (directory or lone file), its topics, and its messages merged across files.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::error::BagError;
use super::mcap_file::{FileMessages, McapFile, RawMessage};
use super::metadata::{self, BagMetadata};
use super::{BagMessage, Topic, Truncation};
use crate::ros::msg::RosMessage;

/// How to open a bag.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// Read the complete records of a truncated file instead of refusing it (module doc,
    /// "Truncated files"); [`BagReader::truncation`] then says where it was cut.
    pub keep_truncated_prefix: bool,
}

/// An opened rosbag2 bag.
pub struct BagReader {
    path: PathBuf,
    files: Vec<McapFile>,
    topics: Vec<Arc<Topic>>,
    /// Per file, channel id -> index into `topics`.
    channel_topics: Vec<BTreeMap<u16, usize>>,
    metadata: Option<BagMetadata>,
    custom_data: BTreeMap<String, String>,
}

impl BagReader {
    /// Opens the bag at `path`: a directory with `metadata.yaml`, or a `.mcap` file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, BagError> {
        Self::open_with(path, ReadOptions::default())
    }

    /// Opens the bag at `path` with `options`.
    ///
    /// A directory without `metadata.yaml` (a recorder that was killed before writing it) is
    /// read from its `.mcap` files in name order.
    pub fn open_with(path: impl AsRef<Path>, options: ReadOptions) -> Result<Self, BagError> {
        let path = path.as_ref();
        let stat = std::fs::metadata(path).map_err(|e| BagError::io("open", path, e))?;
        let (metadata, files) = if stat.is_dir() {
            directory_files(path)?
        } else if path.extension().is_some_and(|e| e == "mcap") {
            (None, vec![path.to_owned()])
        } else {
            return Err(BagError::NotABag {
                path: path.to_owned(),
                reason: "neither a bag directory nor an .mcap file".into(),
            });
        };
        let files = files
            .iter()
            .map(|f| McapFile::open(f, options.keep_truncated_prefix))
            .collect::<Result<Vec<_>, _>>()?;
        let custom_data = match (&metadata, files.first()) {
            (Some(m), _) => m.custom_data.clone(),
            (None, Some(f)) => f.custom_data.clone(),
            (None, None) => BTreeMap::new(),
        };
        let (topics, channel_topics) = merge_topics(&files, metadata.as_ref())?;
        Ok(BagReader {
            path: path.to_owned(),
            files,
            topics,
            channel_topics,
            metadata,
            custom_data,
        })
    }

    /// The path the bag was opened from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The topics, in the order of the files' channels (the recorder's order).
    pub fn topics(&self) -> &[Arc<Topic>] {
        &self.topics
    }

    /// The topic named `name`, if the bag has it.
    pub fn topic(&self, name: &str) -> Option<&Arc<Topic>> {
        self.topics.iter().find(|t| t.name == name)
    }

    /// The topic named `name`, which must have type `type_name` (`pkg/msg/Name`).
    pub fn require(&self, name: &str, type_name: &str) -> Result<Arc<Topic>, BagError> {
        let topic = self.topic(name).ok_or_else(|| BagError::UnknownTopic {
            path: self.path.clone(),
            topic: name.to_owned(),
            available: self.topics.iter().map(|t| t.name.clone()).collect(),
        })?;
        if topic.type_name != type_name {
            return Err(BagError::TypeMismatch {
                path: self.path.clone(),
                topic: name.to_owned(),
                expected: type_name.to_owned(),
                found: topic.type_name.clone(),
            });
        }
        Ok(topic.clone())
    }

    /// The topic named `name`, which must carry messages of type `M`.
    pub fn require_type<M: RosMessage>(&self, name: &str) -> Result<Arc<Topic>, BagError> {
        self.require(name, &M::full_name())
    }

    /// Messages in the bag, on all topics.
    pub fn message_count(&self) -> u64 {
        self.topics.iter().map(|t| t.message_count).sum()
    }

    /// The bag's `metadata.yaml`, for a directory bag that has one.
    pub fn metadata(&self) -> Option<&BagMetadata> {
        self.metadata.as_ref()
    }

    /// The recorder's custom data (`metadata.yaml`, or a lone file's rosbag2 metadata record).
    pub fn custom_data(&self) -> &BTreeMap<String, String> {
        &self.custom_data
    }

    /// Where a truncated file was cut, when opened with
    /// [`ReadOptions::keep_truncated_prefix`] (the first such file).
    pub fn truncation(&self) -> Option<&Truncation> {
        self.files.iter().find_map(|f| f.truncation.as_ref())
    }

    /// Every message of every topic, in log-time order.
    pub fn messages(&self) -> Result<Messages, BagError> {
        let all: Vec<&str> = self.topics.iter().map(|t| t.name.as_str()).collect();
        self.messages_on(&all)
    }

    /// The messages of the topics named in `topics`, in log-time order (ties: the earlier
    /// file, then file order). Every name must be a topic of the bag.
    pub fn messages_on(&self, topics: &[&str]) -> Result<Messages, BagError> {
        let mut wanted = BTreeSet::new();
        for name in topics {
            let topic = self.topic(name).ok_or_else(|| BagError::UnknownTopic {
                path: self.path.clone(),
                topic: (*name).to_owned(),
                available: self.topics.iter().map(|t| t.name.clone()).collect(),
            })?;
            wanted.insert(topic.name.clone());
        }
        let mut sources = Vec::with_capacity(self.files.len());
        for (file, channels) in self.files.iter().zip(&self.channel_topics) {
            let ids: BTreeSet<u16> = channels
                .iter()
                .filter(|(_, &t)| wanted.contains(&self.topics[t].name))
                .map(|(&id, _)| id)
                .collect();
            let topics = channels
                .iter()
                .map(|(&id, &t)| (id, self.topics[t].clone()))
                .collect();
            sources.push(Source {
                path: file.path.clone(),
                messages: file.messages(&ids)?,
                topics,
                head: None,
            });
        }
        Ok(Messages {
            sources,
            failed: false,
        })
    }
}

/// The metadata and storage files of a bag directory.
fn directory_files(dir: &Path) -> Result<(Option<BagMetadata>, Vec<PathBuf>), BagError> {
    let yaml = dir.join("metadata.yaml");
    if yaml.exists() {
        let text = std::fs::read_to_string(&yaml).map_err(|e| BagError::io("read", &yaml, e))?;
        let meta = metadata::parse(&text, &yaml)?;
        if meta.storage_identifier != "mcap" {
            return Err(BagError::Unsupported {
                path: dir.to_owned(),
                what: format!("storage {:?}", meta.storage_identifier),
            });
        }
        if !matches!(meta.compression_mode.as_str(), "" | "none" | "NONE") {
            return Err(BagError::Unsupported {
                path: dir.to_owned(),
                what: format!("compression_mode {:?}", meta.compression_mode),
            });
        }
        let files = meta
            .relative_file_paths
            .iter()
            .map(|f| dir.join(f))
            .collect();
        return Ok((Some(meta), files));
    }
    let entries = std::fs::read_dir(dir).map_err(|e| BagError::io("list", dir, e))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(BagError::NotABag {
            path: dir.to_owned(),
            reason: "no metadata.yaml and no .mcap file".into(),
        });
    }
    Ok((None, files))
}

type TopicTables = (Vec<Arc<Topic>>, Vec<BTreeMap<u16, usize>>);

/// One topic per name across files (counts summed), and per file its channels' topics. A type
/// hash missing from the files is taken from `metadata.yaml`.
fn merge_topics(files: &[McapFile], meta: Option<&BagMetadata>) -> Result<TopicTables, BagError> {
    let mut topics: Vec<Topic> = Vec::new();
    let mut channel_topics = Vec::with_capacity(files.len());
    for file in files {
        let mut map = BTreeMap::new();
        for (&id, channel) in &file.channels {
            let index = match topics.iter().position(|t| t.name == channel.name) {
                Some(i) => {
                    let known = &mut topics[i];
                    if known.type_name != channel.type_name {
                        return Err(BagError::corrupt(
                            &file.path,
                            0,
                            format!(
                                "topic {} has type {} here and {} in an earlier file",
                                channel.name, channel.type_name, known.type_name
                            ),
                        ));
                    }
                    known.message_count += channel.message_count;
                    i
                }
                None => {
                    topics.push(channel.clone());
                    topics.len() - 1
                }
            };
            map.insert(id, index);
        }
        channel_topics.push(map);
    }
    for topic in topics.iter_mut().filter(|t| t.type_hash.is_empty()) {
        if let Some(hash) = meta.and_then(|m| m.type_hashes.get(&topic.name)) {
            topic.type_hash = hash.clone();
        }
    }
    Ok((topics.into_iter().map(Arc::new).collect(), channel_topics))
}

/// One file's messages and the next one not yet yielded.
struct Source {
    path: PathBuf,
    messages: FileMessages,
    topics: BTreeMap<u16, Arc<Topic>>,
    head: Option<RawMessage>,
}

/// The messages of a bag in log-time order, merged across its files. After an error the
/// iterator ends.
pub struct Messages {
    sources: Vec<Source>,
    failed: bool,
}

impl Iterator for Messages {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        for source in &mut self.sources {
            if source.head.is_none() {
                match source.messages.next() {
                    Some(Ok(m)) => source.head = Some(m),
                    Some(Err(e)) => {
                        self.failed = true;
                        return Some(Err(e));
                    }
                    None => {}
                }
            }
        }
        // The earliest head; on equal log times the earlier file.
        let source = self
            .sources
            .iter_mut()
            .filter(|s| s.head.is_some())
            .min_by_key(|s| s.head.as_ref().map(|m| m.header.log_time))?;
        let raw = source.head.take()?;
        let Some(topic) = source.topics.get(&raw.header.channel_id).cloned() else {
            let channel = raw.header.channel_id;
            let reason = format!("a message on channel {channel}, which has no channel record");
            let err = BagError::corrupt(&source.path, 0, reason);
            self.failed = true;
            return Some(Err(err));
        };
        Some(Ok(BagMessage {
            topic,
            log_time: raw.header.log_time,
            publish_time: raw.header.publish_time,
            sequence: raw.header.sequence,
            data: raw.data,
        }))
    }
}
