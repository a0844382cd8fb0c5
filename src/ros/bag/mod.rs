//! rosbag2 bags: the recorded inputs `probmap_replay` reads and the outputs it writes.
//!
//! **Reading** ([`BagReader`]): a bag directory (`metadata.yaml` beside its `.mcap` files, as
//! `ros2 bag record` and `rosbags` write it) or a lone `.mcap` file. [`BagReader::topics`] lists
//! topics with types and counts; [`BagReader::messages`] yields every message of the topics
//! asked for in log-time order (ties in file order, files in `metadata.yaml` order) with its
//! CDR bytes as recorded. MCAP chunks may be uncompressed (rosbag2's and `rosbags`' default),
//! zstd or lz4 (rosbag2's `zstd_fast`/`zstd_small` presets, or a storage config). An indexed
//! file (summary with chunk indexes) is read chunk by chunk through its index; a file without
//! one is scanned in file order and the messages asked for are sorted in memory.
//!
//! **Truncated files.** A file that ends before its footer (a recorder that was killed, a copy
//! cut short) is an error by default, [`BagError::Truncated`], naming the file and the byte
//! where its first incomplete record starts: a replay of part of a run would silently differ
//! from the node's run on all of it. With [`ReadOptions::keep_truncated_prefix`] the reader
//! instead keeps every complete record before that byte (a chunk cut in the middle is dropped
//! whole) and reports the cut in [`BagReader::truncation`]. A record that is complete but
//! unreadable (bad CRC, bad compressed data, an index pointing past the end) is always
//! [`BagError::Corrupt`]. Chunk CRCs are checked where a file is walked; chunks read through an
//! index are not (rosbag2 writes no chunk CRC by default).
//!
//! **Writing** ([`BagWriter`]): one MCAP file laid out as rosbag2's MCAP storage plugin writes
//! it: profile `ros2`; one schema per type, encoding `ros2msg` with the full definition text
//! (the bag is self-describing, and `rosbags` checks the text against the type hash); channels
//! with message encoding `cdr` and the metadata `offered_qos_profiles` (YAML, version 9) and
//! `topic_type_hash`; a `rosbag2` metadata record with `ROS_DISTRO` and `serialized_metadata`.
//! Chunks are uncompressed, as rosbag2's default; chunk CRCs are written. A directory bag
//! also gets its `metadata.yaml`. The bytes depend only on what is written: no clock, no
//! random ids, channels in the order added, sequence numbers counting 1, 2, ... per channel.
//! The bag appears at its path only when [`BagWriter::finish`] succeeds (it is written under a
//! temporary name beside it and renamed); on error or drop the temporary is removed.

mod definitions;
pub mod error;
mod mcap_file;
pub mod metadata;
pub mod qos;
mod reader;
mod writer;

#[cfg(test)]
mod tests;

use std::path::PathBuf;
use std::sync::Arc;

pub use definitions::ros2msg;
pub use error::BagError;
pub use metadata::BagMetadata;
pub use qos::Qos;
pub use reader::{BagReader, Messages, ReadOptions};
pub use writer::{BagWriter, TopicId, TopicSpec};

/// One topic of a bag, as the bag describes it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Topic {
    /// The topic name as recorded (resolved, e.g. `/probability_map`).
    pub name: String,
    /// The message type, `pkg/msg/Name`.
    pub type_name: String,
    /// The message encoding (`cdr` for every ROS 2 bag).
    pub serialization_format: String,
    /// The REP-2016 type hash (`RIHS01_...`), empty where the bag has none.
    pub type_hash: String,
    /// The publishers' QoS as the bag stores it (YAML text; empty where the bag has none).
    pub offered_qos_profiles: String,
    /// Messages on the topic, in all files.
    pub message_count: u64,
}

/// One message as recorded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BagMessage {
    /// Its topic.
    pub topic: Arc<Topic>,
    /// When the recorder received it (ns; the recorder's clock, sim time if it used it).
    pub log_time: u64,
    /// When it was published (ns; rosbag2 and `rosbags` write the log time here).
    pub publish_time: u64,
    /// The per-channel counter the writer stored (0 where the writer stores none).
    pub sequence: u32,
    /// The serialised message: the 4-byte CDR encapsulation header, then the CDR body.
    pub data: Vec<u8>,
}

/// Where a file was cut, when its complete prefix was kept
/// ([`ReadOptions::keep_truncated_prefix`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Truncation {
    /// The file.
    pub path: PathBuf,
    /// Where the first incomplete record starts: everything before it was read.
    pub offset: u64,
    /// The file's length.
    pub len: u64,
    /// What is incomplete.
    pub what: &'static str,
}

impl From<Truncation> for BagError {
    fn from(t: Truncation) -> Self {
        BagError::Truncated {
            path: t.path,
            offset: t.offset,
            len: t.len,
            what: t.what,
        }
    }
}
