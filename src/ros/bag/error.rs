//! What can go wrong reading or writing a bag, one variant per cause, each naming the file.

use std::io;
use std::path::PathBuf;

use thiserror::Error;

/// A bag that cannot be read or written.
#[derive(Debug, Error)]
pub enum BagError {
    /// The operating system refused a file operation.
    #[error("Cannot {action} {path}: {source}")]
    Io {
        /// What was being done, e.g. `read`, `create`, `rename`.
        action: &'static str,
        /// The file or directory.
        path: PathBuf,
        /// The operating system's reason.
        #[source]
        source: io::Error,
    },
    /// The path holds something other than a rosbag2 bag.
    #[error("Not a rosbag2 bag: {path} ({reason})")]
    NotABag {
        /// The path given.
        path: PathBuf,
        /// What was expected and not found.
        reason: String,
    },
    /// An MCAP file ends before its footer: the recorder was stopped, or the copy cut short.
    /// Every record before `offset` is complete (module doc, "Truncated files").
    #[error("Bag file {path} is truncated: {what} at byte {offset} of {len} is incomplete")]
    Truncated {
        /// The MCAP file.
        path: PathBuf,
        /// Where the first incomplete record starts (bytes from the start of the file).
        offset: u64,
        /// The file's length (bytes).
        len: u64,
        /// What is incomplete, e.g. `a chunk record`, `the summary section`.
        what: &'static str,
    },
    /// A record that is complete but cannot be decoded: a bad CRC, bad compressed data, an
    /// inconsistent index.
    #[error("Bag file {path} is corrupt at byte {offset}: {reason}")]
    Corrupt {
        /// The MCAP or sqlite3 file.
        path: PathBuf,
        /// Where the bad record starts (bytes from the start of the file; 0 when unknown).
        offset: u64,
        /// What is wrong.
        reason: String,
    },
    /// A feature of the bag this reader does not implement (a storage plugin, a compression).
    #[error("Bag {path} uses {what}, which probmap does not read")]
    Unsupported {
        /// The bag or file.
        path: PathBuf,
        /// The feature, e.g. `compression_mode: file`.
        what: String,
    },
    /// A topic the caller needs is not in the bag.
    #[error("Topic {topic} is not in bag {path}; it has {}", list(.available))]
    UnknownTopic {
        /// The bag.
        path: PathBuf,
        /// The topic asked for.
        topic: String,
        /// The topics the bag has, in the bag's order.
        available: Vec<String>,
    },
    /// A topic has another type than the caller needs.
    #[error("Topic {topic} in bag {path} has type {found}, expected {expected}")]
    TypeMismatch {
        /// The bag.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The type the caller needs, `pkg/msg/Name`.
        expected: String,
        /// The type in the bag.
        found: String,
    },
    /// The output path exists: a bag is never overwritten.
    #[error("Output {path} exists already; probmap does not overwrite a bag")]
    Exists {
        /// The output path.
        path: PathBuf,
    },
    /// A topic was added to a writer twice.
    #[error("Topic {topic} was added to bag {path} twice")]
    DuplicateTopic {
        /// The output bag.
        path: PathBuf,
        /// The topic.
        topic: String,
    },
    /// The MCAP writer refused a record.
    #[error("Writing bag file {path} failed: {reason}")]
    Write {
        /// The MCAP file being written.
        path: PathBuf,
        /// The writer's reason.
        reason: String,
    },
}

fn list(names: &[String]) -> String {
    if names.is_empty() {
        "no topics".to_owned()
    } else {
        names.join(", ")
    }
}

impl BagError {
    /// An [`BagError::Io`] for `action` on `path`.
    pub(crate) fn io(action: &'static str, path: impl Into<PathBuf>, source: io::Error) -> Self {
        BagError::Io {
            action,
            path: path.into(),
            source,
        }
    }

    /// A [`BagError::Corrupt`] at `offset` of `path`.
    pub(crate) fn corrupt(path: impl Into<PathBuf>, offset: u64, reason: impl ToString) -> Self {
        BagError::Corrupt {
            path: path.into(),
            offset,
            reason: reason.to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_capitalised_and_name_the_file() {
        let errors = [
            BagError::io("read", "/b/x.mcap", io::Error::other("gone")),
            BagError::NotABag {
                path: "/b".into(),
                reason: "no metadata.yaml".into(),
            },
            BagError::Truncated {
                path: "/b/x.mcap".into(),
                offset: 10,
                len: 20,
                what: "a chunk record",
            },
            BagError::corrupt("/b/x.mcap", 8, "bad CRC"),
            BagError::UnknownTopic {
                path: "/b".into(),
                topic: "/pose".into(),
                available: vec!["/a".into(), "/b".into()],
            },
            BagError::TypeMismatch {
                path: "/b".into(),
                topic: "/pose".into(),
                expected: "geometry_msgs/msg/PoseStamped".into(),
                found: "std_msgs/msg/String".into(),
            },
            BagError::Exists { path: "/o".into() },
        ];
        for e in errors {
            let text = e.to_string();
            assert!(text.starts_with(char::is_uppercase), "{text}");
            assert!(!text.ends_with('.'), "{text}");
            assert!(text.contains("/b") || text.contains("/o"), "{text}");
        }
        let unknown = BagError::UnknownTopic {
            path: "/b".into(),
            topic: "/pose".into(),
            available: vec![],
        };
        assert!(unknown.to_string().ends_with("it has no topics"));
    }
}
