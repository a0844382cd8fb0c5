//! Round trips through the writer and the reader, determinism, and cut and damaged files.
//!
//! Test idea: what [`BagWriter`] writes, [`BagReader`] must give back unchanged (topics, types,
//! counts, QoS, times, bytes), in log-time order; the same writes give the same bytes; and a
//! file cut at any byte is refused with [`BagError::Truncated`] or, when asked, read up to
//! its last complete record, never with a panic. `tests/test_bag_rosbags.py` checks the same
//! bags against an independent reader (rosbags).

use std::path::{Path, PathBuf};
use std::time::Duration;

use super::qos::{Durability, History, Liveliness, Reliability};
use super::*;
use crate::ros::msg::{
    to_cdr, Clock, Float32MultiArray, Header, MapMetaData, OccupancyGrid, Point, Pose, PoseStamped,
    Quaternion, RosMessage, Time,
};

/// A scratch directory of its own per test, emptied first.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("probmap-bag-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn latched() -> Qos {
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

/// One message to write: topic index, log time, CDR bytes.
type Sample = (usize, u64, Vec<u8>);

/// `n` messages on three topics; every other map is big (160 kB) so that chunks fill and close.
fn samples(n: u64) -> Vec<Sample> {
    let mut out = Vec::new();
    for k in 0..n {
        let t = 1_000_000_000 + k * 50_000_000;
        let stamp = Time::from_nanos(t as i64);
        let header = Header {
            stamp,
            frame_id: "map".into(),
        };
        let position = Point {
            x: k as f64 * 0.5,
            y: 0.0,
            z: 0.0,
        };
        let pose = PoseStamped {
            header: header.clone(),
            pose: Pose {
                position,
                orientation: Quaternion::IDENTITY,
            },
        };
        out.push((0, t, to_cdr(&pose).unwrap()));
        out.push((1, t + 1, to_cdr(&Clock { clock: stamp }).unwrap()));
        if k % 3 == 0 {
            let cells = if k % 2 == 0 { 400 * 400 } else { 16 };
            let grid = OccupancyGrid {
                header,
                info: MapMetaData::default(),
                data: (0..cells).map(|i| ((i + k as usize) % 101) as i8).collect(),
            };
            out.push((2, t + 2, to_cdr(&grid).unwrap()));
        }
    }
    out
}

fn specs() -> Vec<TopicSpec> {
    vec![
        TopicSpec::of::<PoseStamped>("/pose", vec![]),
        TopicSpec::of::<Clock>("/clock", vec![]),
        TopicSpec::of::<OccupancyGrid>("/probability_map", vec![latched()]),
    ]
}

fn write_bag(path: &Path, samples: &[Sample]) -> PathBuf {
    let mut w = BagWriter::create(path).unwrap();
    w.set_custom_data("harness.start_time", "1.0");
    let ids: Vec<TopicId> = specs()
        .into_iter()
        .map(|s| w.add_topic(s).unwrap())
        .collect();
    for (topic, t, data) in samples {
        w.write(ids[*topic], *t, *t, data).unwrap();
    }
    w.finish().unwrap()
}

fn read_all(reader: &BagReader) -> Vec<BagMessage> {
    reader.messages().unwrap().map(Result::unwrap).collect()
}

fn check_same(read: &[BagMessage], written: &[Sample]) {
    let names = ["/pose", "/clock", "/probability_map"];
    assert_eq!(read.len(), written.len());
    let mut seq = [0u32; 3];
    for (m, (topic, t, data)) in read.iter().zip(written) {
        seq[*topic] += 1;
        assert_eq!(m.topic.name, names[*topic]);
        assert_eq!(
            (m.log_time, m.publish_time, m.sequence),
            (*t, *t, seq[*topic])
        );
        assert_eq!(&m.data, data, "message at {t}");
    }
}

#[test]
fn a_directory_bag_reads_back_as_written() {
    let dir = scratch("dir");
    let written = samples(40);
    let path = write_bag(&dir.join("out"), &written);
    assert!(path.join("metadata.yaml").is_file());
    assert!(path.join("out_0.mcap").is_file());
    let reader = BagReader::open(&path).unwrap();
    let topics: Vec<(&str, &str, u64)> = reader
        .topics()
        .iter()
        .map(|t| (t.name.as_str(), t.type_name.as_str(), t.message_count))
        .collect();
    assert_eq!(
        topics,
        [
            ("/pose", "geometry_msgs/msg/PoseStamped", 40),
            ("/clock", "rosgraph_msgs/msg/Clock", 40),
            ("/probability_map", "nav_msgs/msg/OccupancyGrid", 14),
        ]
    );
    let map = reader.topic("/probability_map").unwrap();
    assert_eq!(map.type_hash, OccupancyGrid::TYPE_HASH);
    assert_eq!(map.serialization_format, "cdr");
    assert!(map
        .offered_qos_profiles
        .contains("durability: transient_local"));
    assert_eq!(reader.custom_data()["harness.start_time"], "1.0");
    assert_eq!(
        reader.metadata().unwrap().relative_file_paths,
        ["out_0.mcap"]
    );
    check_same(&read_all(&reader), &written);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_lone_file_carries_its_custom_data_and_reads_back() {
    let dir = scratch("file");
    let written = samples(10);
    let path = write_bag(&dir.join("out.mcap"), &written);
    assert!(path.is_file());
    let reader = BagReader::open(&path).unwrap();
    assert!(reader.metadata().is_none());
    assert_eq!(reader.custom_data()["harness.start_time"], "1.0");
    check_same(&read_all(&reader), &written);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn messages_come_in_log_time_order_whatever_the_write_order() {
    let dir = scratch("order");
    let mut written = samples(30);
    written.reverse();
    let reader = BagReader::open(write_bag(&dir.join("out"), &written)).unwrap();
    let times: Vec<u64> = read_all(&reader).iter().map(|m| m.log_time).collect();
    assert_eq!(times.len(), written.len());
    assert!(times.windows(2).all(|w| w[0] <= w[1]));
    let only_clock: Vec<BagMessage> = reader
        .messages_on(&["/clock"])
        .unwrap()
        .map(Result::unwrap)
        .collect();
    assert_eq!(only_clock.len(), 30);
    assert!(only_clock.iter().all(|m| m.topic.name == "/clock"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_same_writes_give_the_same_bytes() {
    let dir = scratch("same");
    let written = samples(25);
    std::fs::create_dir_all(dir.join("a")).unwrap();
    std::fs::create_dir_all(dir.join("b")).unwrap();
    let a = write_bag(&dir.join("a/out"), &written);
    let b = write_bag(&dir.join("b/out"), &written);
    for file in ["out_0.mcap", "metadata.yaml"] {
        let (x, y) = (
            std::fs::read(a.join(file)).unwrap(),
            std::fs::read(b.join(file)).unwrap(),
        );
        assert!(x == y, "{file} differs between two identical writes");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn topics_and_types_are_checked_by_name() {
    let dir = scratch("require");
    let reader = BagReader::open(write_bag(&dir.join("out"), &samples(3))).unwrap();
    assert_eq!(
        reader
            .require_type::<Clock>("/clock")
            .unwrap()
            .message_count,
        3
    );
    let err = reader.require_type::<Clock>("/pose").unwrap_err();
    assert!(matches!(err, BagError::TypeMismatch { .. }), "{err}");
    assert!(err.to_string().contains("geometry_msgs/msg/PoseStamped"));
    let err = reader.require_type::<Clock>("/missing").unwrap_err();
    assert!(matches!(err, BagError::UnknownTopic { .. }), "{err}");
    assert!(err.to_string().contains("/pose, /clock, /probability_map"));
    assert!(matches!(
        reader.messages_on(&["/missing"]),
        Err(BagError::UnknownTopic { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_existing_output_is_refused_and_a_dropped_writer_leaves_nothing() {
    let dir = scratch("exists");
    let out = dir.join("out");
    std::fs::create_dir(&out).unwrap();
    assert!(matches!(
        BagWriter::create(&out),
        Err(BagError::Exists { .. })
    ));
    let other = dir.join("other.mcap");
    let mut w = BagWriter::create(&other).unwrap();
    let id = w
        .add_topic(TopicSpec::of::<Clock>("/clock", vec![]))
        .unwrap();
    assert!(matches!(
        w.add_topic(TopicSpec::of::<Clock>("/clock", vec![])),
        Err(BagError::DuplicateTopic { .. })
    ));
    w.write(id, 1, 1, &to_cdr(&Clock::default()).unwrap())
        .unwrap();
    drop(w);
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, ["out"], "a dropped writer left {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn paths_that_are_not_bags_give_typed_errors() {
    let dir = scratch("notabag");
    assert!(matches!(
        BagReader::open(dir.join("missing")),
        Err(BagError::Io { .. })
    ));
    assert!(matches!(
        BagReader::open(&dir),
        Err(BagError::NotABag { .. })
    ));
    std::fs::write(dir.join("x.mcap"), b"not an mcap file at all").unwrap();
    assert!(matches!(
        BagReader::open(dir.join("x.mcap")),
        Err(BagError::NotABag { .. })
    ));
    let sqlite = dir.join("sq");
    std::fs::create_dir(&sqlite).unwrap();
    std::fs::write(
        sqlite.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: sqlite3\n  \
         relative_file_paths: [sq_0.db3]\n",
    )
    .unwrap();
    let err = BagReader::open(&sqlite).err().unwrap();
    assert!(matches!(err, BagError::Unsupported { .. }), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Offsets to cut a file of `len` bytes at: the first bytes, every `step`, the last bytes.
fn cuts(len: u64, step: u64) -> Vec<u64> {
    let mut at: Vec<u64> = (0..12).chain((12..len).step_by(step as usize)).collect();
    at.extend((len.saturating_sub(45)..len).filter(|&c| c > 12));
    at.sort_unstable();
    at.dedup();
    at
}

#[test]
fn a_cut_file_is_refused_or_read_up_to_its_last_complete_record() {
    let dir = scratch("cut");
    let written = samples(80);
    let full = std::fs::read(write_bag(&dir.join("out.mcap"), &written)).unwrap();
    let len = full.len() as u64;
    assert!(len > 2 << 20, "the bag should span several chunks");
    let cut_path = dir.join("cut.mcap");
    let mut kept_most = 0;
    for cut in cuts(len, len / 40) {
        std::fs::write(&cut_path, &full[..cut as usize]).unwrap();
        match BagReader::open(&cut_path) {
            Err(BagError::Truncated { offset, len, .. }) => {
                assert!(offset <= cut && len == cut, "cut at {cut}: offset {offset}")
            }
            Err(e) => panic!("cut at {cut}: {e}"),
            Ok(_) => panic!("cut at {cut} of {len} was read as complete"),
        }
        let options = ReadOptions {
            keep_truncated_prefix: true,
        };
        let reader = match BagReader::open_with(&cut_path, options) {
            Ok(r) => r,
            Err(BagError::Truncated { offset: 0, .. }) if cut < 8 => continue,
            Err(e) => panic!("cut at {cut} with the prefix kept: {e}"),
        };
        let t = reader.truncation().expect("a cut file reports its cut");
        assert!(t.offset <= cut, "cut at {cut}: reported at {}", t.offset);
        let read = read_all(&reader);
        // The prefix kept is the first messages written, unchanged.
        let names = ["/pose", "/clock", "/probability_map"];
        for (m, (topic, time, data)) in read.iter().zip(&written) {
            assert_eq!((m.topic.name.as_str(), m.log_time), (names[*topic], *time));
            assert_eq!(&m.data, data);
        }
        kept_most = kept_most.max(read.len());
    }
    assert_eq!(
        kept_most,
        written.len(),
        "a file cut in its summary keeps every message"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_damaged_chunk_or_summary_is_corrupt_not_truncated() {
    let dir = scratch("damaged");
    let full = std::fs::read(write_bag(&dir.join("out.mcap"), &samples(20))).unwrap();
    let path = dir.join("bad.mcap");
    // A byte of the first chunk's records, in a file without its footer: the walk checks the
    // chunk's CRC.
    let mut bad = full[..full.len() - 40].to_vec();
    let mut pos = 8;
    while bad[pos] != 0x06 {
        pos += 9 + u64::from_le_bytes(bad[pos + 1..pos + 9].try_into().unwrap()) as usize;
    }
    // Record header (9), chunk header (40 with no compression name), then the records.
    bad[pos + 9 + 40 + 50] ^= 0xff;
    std::fs::write(&path, &bad).unwrap();
    let options = ReadOptions {
        keep_truncated_prefix: true,
    };
    let err = BagReader::open_with(&path, options).err().unwrap();
    assert!(matches!(err, BagError::Corrupt { .. }), "{err}");
    // The summary section overwritten, footer intact.
    let mut bad = full.clone();
    let summary_start =
        u64::from_le_bytes(full[full.len() - 28..full.len() - 20].try_into().unwrap());
    for b in &mut bad[summary_start as usize..full.len() - 37] {
        *b = 0xee;
    }
    std::fs::write(&path, &bad).unwrap();
    let err = BagReader::open(&path).err().unwrap();
    assert!(matches!(err, BagError::Corrupt { .. }), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_large_float_array_survives_the_round_trip() {
    let dir = scratch("floats");
    let mut w = BagWriter::create(dir.join("f")).unwrap();
    let id = w
        .add_topic(TopicSpec::of::<Float32MultiArray>(
            "/beliefs_raw",
            vec![latched()],
        ))
        .unwrap();
    let a = Float32MultiArray {
        layout: Default::default(),
        data: (0..600_000).map(|i| i as f32 * 0.25).collect(),
    };
    let bytes = to_cdr(&a).unwrap();
    w.write(id, 7, 7, &bytes).unwrap();
    let reader = BagReader::open(w.finish().unwrap()).unwrap();
    let read = read_all(&reader);
    assert_eq!(read.len(), 1);
    assert!(read[0].data == bytes);
    let _ = std::fs::remove_dir_all(&dir);
}
