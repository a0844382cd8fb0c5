//! rosbag2's `metadata.yaml`: the file list and topics of a directory bag.
//!
//! The format is rosbag2's (`rosbag2_storage/metadata_io.cpp`, version 9), which `rosbags` also
//! writes. Reading takes what probmap needs: the storage plugin, the files in order, the
//! compression mode (only none is read), the type hashes and the custom data. Writing emits
//! every key rosbag2 writes, in its order, with strings quoted only where YAML needs it, so
//! the text is the same for the same bag.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use yaml_rust2::{Yaml, YamlLoader};

use super::error::BagError;
use super::qos::{self, Qos};

/// The rosbag2 metadata version written (Kilted's; `rosbags` writes it too).
pub const VERSION: i64 = 9;

/// What probmap reads from a `metadata.yaml`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BagMetadata {
    /// rosbag2's metadata version.
    pub version: i64,
    /// The storage plugin: `mcap` or `sqlite3`.
    pub storage_identifier: String,
    /// The storage files, in recording order, relative to the bag directory.
    pub relative_file_paths: Vec<String>,
    /// `""`/`none`, `file` or `message`.
    pub compression_mode: String,
    /// Type hash (`RIHS01_...`) by topic name, where the metadata has one.
    pub type_hashes: BTreeMap<String, String>,
    /// The recorder's free-form key/value pairs (the harness stores its settings here).
    pub custom_data: BTreeMap<String, String>,
    /// The ROS distribution that recorded the bag.
    pub ros_distro: String,
}

/// Parses the text of `path` (a `metadata.yaml`).
pub fn parse(text: &str, path: &Path) -> Result<BagMetadata, BagError> {
    let docs = load(text, path)?;
    let info = docs
        .first()
        .map(|d| &d["rosbag2_bagfile_information"])
        .filter(|i| i.as_hash().is_some())
        .ok_or_else(|| not_a_bag(path, "metadata.yaml has no rosbag2_bagfile_information"))?;
    Ok(from_info(info))
}

/// Parses the keys of `rosbag2_bagfile_information` alone, as rosbag2 stores them in the
/// `serialized_metadata` of an MCAP file's `rosbag2` metadata record.
pub fn parse_info(text: &str, path: &Path) -> Result<BagMetadata, BagError> {
    let docs = load(text, path)?;
    let info = docs
        .first()
        .filter(|i| i.as_hash().is_some())
        .ok_or_else(|| not_a_bag(path, "serialized_metadata is not a mapping"))?;
    Ok(from_info(info))
}

fn not_a_bag(path: &Path, reason: impl Into<String>) -> BagError {
    BagError::NotABag {
        path: path.to_owned(),
        reason: reason.into(),
    }
}

fn load(text: &str, path: &Path) -> Result<Vec<Yaml>, BagError> {
    YamlLoader::load_from_str(text)
        .map_err(|e| not_a_bag(path, format!("metadata.yaml is not YAML: {e}")))
}

fn from_info(info: &Yaml) -> BagMetadata {
    let text_of = |y: &Yaml| y.as_str().unwrap_or_default().to_owned();
    let mut meta = BagMetadata {
        version: info["version"].as_i64().unwrap_or(0),
        storage_identifier: text_of(&info["storage_identifier"]),
        compression_mode: text_of(&info["compression_mode"]),
        ros_distro: text_of(&info["ros_distro"]),
        ..BagMetadata::default()
    };
    for file in info["relative_file_paths"].as_vec().into_iter().flatten() {
        // Old rosbag2 versions stored "<bag dir>/<file>"; the file is always beside the yaml.
        let name = file.as_str().unwrap_or_default();
        let base = Path::new(name).file_name().and_then(|n| n.to_str());
        meta.relative_file_paths
            .push(base.unwrap_or(name).to_owned());
    }
    for topic in info["topics_with_message_count"]
        .as_vec()
        .into_iter()
        .flatten()
    {
        let t = &topic["topic_metadata"];
        if let (Some(name), Some(hash)) = (t["name"].as_str(), t["type_description_hash"].as_str())
        {
            meta.type_hashes.insert(name.to_owned(), hash.to_owned());
        }
    }
    if let Some(custom) = info["custom_data"].as_hash() {
        for (k, v) in custom {
            meta.custom_data.insert(scalar_text(k), scalar_text(v));
        }
    }
    meta
}

/// A YAML scalar as the text it was written as (custom data are strings, but a hand-written
/// file may leave `1` unquoted).
fn scalar_text(y: &Yaml) -> String {
    match y {
        Yaml::String(s) | Yaml::Real(s) => s.clone(),
        Yaml::Integer(i) => i.to_string(),
        Yaml::Boolean(b) => b.to_string(),
        _ => String::new(),
    }
}

/// One topic of a written bag, for its metadata.
#[derive(Clone, Debug)]
pub struct TopicSummary<'a> {
    /// The topic name.
    pub name: &'a str,
    /// The type, `pkg/msg/Name`.
    pub type_name: &'a str,
    /// The REP-2016 type hash.
    pub type_hash: &'a str,
    /// The offered QoS.
    pub offered_qos: &'a [Qos],
    /// Messages written.
    pub message_count: u64,
}

/// What a writer knows at the end, for `metadata.yaml` and the MCAP `rosbag2` metadata record.
#[derive(Clone, Debug)]
pub struct BagSummary<'a> {
    /// The MCAP file's name.
    pub file_name: &'a str,
    /// The topics, in the order they were added.
    pub topics: Vec<TopicSummary<'a>>,
    /// The first log time (ns), 0 when there are no messages.
    pub start_ns: u64,
    /// Last minus first log time (ns).
    pub duration_ns: u64,
    /// Messages written, on all topics.
    pub message_count: u64,
    /// Key/value pairs for `custom_data`.
    pub custom_data: &'a BTreeMap<String, String>,
    /// `ros_distro`.
    pub ros_distro: &'a str,
}

/// The whole `metadata.yaml` text: `rosbag2_bagfile_information:` over [`info_yaml`].
pub fn to_yaml(summary: &BagSummary) -> String {
    let mut out = String::from("rosbag2_bagfile_information:\n");
    for line in info_yaml(summary).lines() {
        let _ = writeln!(out, "  {line}");
    }
    out
}

/// The keys of `rosbag2_bagfile_information`, unindented, in rosbag2's order (this is also the
/// `serialized_metadata` rosbag2 stores inside the MCAP file).
pub fn info_yaml(s: &BagSummary) -> String {
    let mut out = String::new();
    let w = &mut out;
    let _ = writeln!(w, "version: {VERSION}");
    let _ = writeln!(w, "storage_identifier: mcap");
    let _ = writeln!(w, "duration:\n  nanoseconds: {}", s.duration_ns);
    let _ = writeln!(
        w,
        "starting_time:\n  nanoseconds_since_epoch: {}",
        s.start_ns
    );
    let _ = writeln!(w, "message_count: {}", s.message_count);
    if s.topics.is_empty() {
        let _ = writeln!(w, "topics_with_message_count: []");
    } else {
        let _ = writeln!(w, "topics_with_message_count:");
    }
    for t in &s.topics {
        let _ = writeln!(w, "  - topic_metadata:");
        let _ = writeln!(w, "      name: {}", scalar(t.name));
        let _ = writeln!(w, "      type: {}", scalar(t.type_name));
        let _ = writeln!(w, "      serialization_format: cdr");
        let qos = qos::to_yaml(t.offered_qos, 8);
        let _ = writeln!(w, "      offered_qos_profiles:{}", block(&qos, 8));
        let _ = writeln!(w, "      type_description_hash: {}", scalar(t.type_hash));
        let _ = writeln!(w, "    message_count: {}", t.message_count);
    }
    let _ = writeln!(w, "compression_format: \"\"");
    let _ = writeln!(w, "compression_mode: \"\"");
    let _ = writeln!(w, "relative_file_paths:\n  - {}", scalar(s.file_name));
    let _ = writeln!(w, "files:\n  - path: {}", scalar(s.file_name));
    let _ = writeln!(
        w,
        "    starting_time:\n      nanoseconds_since_epoch: {}",
        s.start_ns
    );
    let _ = writeln!(w, "    duration:\n      nanoseconds: {}", s.duration_ns);
    let _ = writeln!(w, "    message_count: {}", s.message_count);
    if s.custom_data.is_empty() {
        let _ = writeln!(w, "custom_data: {{}}");
    } else {
        let _ = writeln!(w, "custom_data:");
    }
    for (k, v) in s.custom_data {
        let _ = writeln!(w, "  {}: {}", scalar(k), scalar(v));
    }
    let _ = writeln!(w, "ros_distro: {}", scalar(s.ros_distro));
    out
}

/// A YAML value after `key:`: ` []` inline, else a block starting on the next line, indented
/// (the first line of `yaml` carries no indent of its own).
fn block(yaml: &str, indent: usize) -> String {
    if yaml == "[]" {
        " []".to_owned()
    } else {
        format!("\n{}{yaml}", " ".repeat(indent))
    }
}

/// `s` as a YAML scalar that reads back as the string `s`: plain where that is unambiguous
/// (topic and type names, hashes), single-quoted otherwise, double-quoted with escapes when it
/// holds a character single quotes cannot (a control character or a line break).
pub fn scalar(s: &str) -> String {
    let plain_char = |c: char| c.is_ascii_alphanumeric() || "_/.-".contains(c);
    let reserved = [
        "true", "false", "yes", "no", "on", "off", "null", "y", "n", "~",
    ];
    let looks_numeric =
        s.parse::<f64>().is_ok() || s.starts_with(|c: char| c.is_ascii_digit() || ".-".contains(c));
    if !s.is_empty()
        && s.chars().all(plain_char)
        && !looks_numeric
        && !reserved.contains(&s.to_ascii_lowercase().as_str())
    {
        return s.to_owned();
    }
    if !s.chars().any(char::is_control) {
        return format!("'{}'", s.replace('\'', "''"));
    }
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            '\r' => out.push_str("\\r"),
            c if c.is_control() => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::bag::qos::{Durability, History, Liveliness, Reliability};
    use std::time::Duration;

    fn qos() -> Qos {
        Qos {
            history: History::KeepLast,
            depth: 1,
            reliability: Reliability::Reliable,
            durability: Durability::TransientLocal,
            deadline: Duration::ZERO,
            lifespan: Duration::ZERO,
            liveliness: Liveliness::Automatic,
            liveliness_lease_duration: Duration::ZERO,
            avoid_ros_namespace_conventions: false,
        }
    }

    #[test]
    fn scalars_read_back_as_the_same_string() {
        for s in [
            "/probability_map",
            "nav_msgs/msg/OccupancyGrid",
            "RIHS01_8d34",
            "",
            "1",
            "-3",
            ".5",
            "true",
            "Yes",
            "~",
            "null",
            "it's",
            "{\"a\": [1, 2]}",
            "a: b",
            "# not a comment",
            "line\nbreak\ttab \u{7}bell",
            "naïve",
            "- dash",
            "0x1f",
            "1e3",
            "inf",
        ] {
            let text = format!("k: {}", scalar(s));
            let doc = &YamlLoader::load_from_str(&text).unwrap()[0];
            assert_eq!(doc["k"].as_str(), Some(s), "{text}");
        }
        assert_eq!(scalar("/pose"), "/pose");
    }

    #[test]
    fn written_metadata_parses_back() {
        let custom = BTreeMap::from([
            ("harness.world".to_owned(), "{\"obstacles\": 8}".to_owned()),
            ("n".to_owned(), "1".to_owned()),
        ]);
        let q = [qos()];
        let summary = BagSummary {
            file_name: "out_0.mcap",
            topics: vec![
                TopicSummary {
                    name: "/probability_map",
                    type_name: "nav_msgs/msg/OccupancyGrid",
                    type_hash: "RIHS01_ab",
                    offered_qos: &q,
                    message_count: 3,
                },
                TopicSummary {
                    name: "/association",
                    type_name: "diagnostic_msgs/msg/DiagnosticArray",
                    type_hash: "RIHS01_cd",
                    offered_qos: &[],
                    message_count: 0,
                },
            ],
            start_ns: 5,
            duration_ns: 7,
            message_count: 3,
            custom_data: &custom,
            ros_distro: "kilted",
        };
        let text = to_yaml(&summary);
        let meta = parse(&text, Path::new("metadata.yaml")).unwrap();
        assert_eq!(meta.version, VERSION);
        assert_eq!(meta.storage_identifier, "mcap");
        assert_eq!(meta.relative_file_paths, ["out_0.mcap"]);
        assert_eq!(meta.custom_data, custom);
        assert_eq!(meta.type_hashes["/association"], "RIHS01_cd");
        assert_eq!(meta.ros_distro, "kilted");
        let doc = &YamlLoader::load_from_str(&text).unwrap()[0]["rosbag2_bagfile_information"];
        let topic = &doc["topics_with_message_count"][0];
        assert_eq!(topic["message_count"].as_i64(), Some(3));
        let offered = &topic["topic_metadata"]["offered_qos_profiles"][0];
        assert_eq!(offered["durability"].as_str(), Some("transient_local"));
        assert_eq!(doc["files"][0]["duration"]["nanoseconds"].as_i64(), Some(7));
    }

    #[test]
    fn foreign_metadata_is_read_leniently_and_non_bags_are_refused() {
        let text = "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n  \
                    relative_file_paths: [old/run_0.db3]\n  custom_data: {n: 1}\n";
        let meta = parse(text, Path::new("m")).unwrap();
        assert_eq!(meta.relative_file_paths, ["run_0.db3"]);
        assert_eq!(meta.custom_data["n"], "1");
        for bad in ["a: [", "other: 1", ""] {
            let err = parse(bad, Path::new("m")).unwrap_err();
            assert!(matches!(err, BagError::NotABag { .. }), "{err}");
        }
    }
}
