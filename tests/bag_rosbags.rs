//! Test idea: our bag writer and reader (`probmap::ros::bag`) are right only if an independent
//! rosbag2 implementation agrees with them in both directions. rosbags (Python, the library the
//! harness records and reads with) is that implementation.
//!
//! - `write_bags_for_rosbags` (ignored; run by `tests/test_bag_rosbags.py` with
//!   `PROBMAP_BAG_OUT=<dir>`): writes the same messages as a bag directory `<dir>/rust_dir` and
//!   a lone file `<dir>/rust_file.mcap`; the pytest reads both with rosbags and checks topics,
//!   types, counts, QoS, custom data and every decoded field against its own copy of
//!   [`sample`]'s formulas.
//! - `read_bags_from_rosbags` (ignored; run with `PROBMAP_BAG_IN=<dir>`): for each
//!   `<dir>/<name>.expected` that rosbags wrote beside the bag `<dir>/<name>` (a directory or
//!   an `.mcap` file), opens the bag with our reader and checks its topics (name, type, count,
//!   hash) and every message (topic, log time, bytes) in order against the file, or, for a
//!   file that says `unsupported`, that the reader refuses the bag with a typed error.
#![cfg(feature = "replay")]

use std::path::{Path, PathBuf};

use probmap::ros::bag::{BagError, BagReader, BagWriter, Qos, TopicSpec};
use probmap::ros::msg::*;
use probmap::ros::node::{clock_qos, input_qos, latched_qos, reliable_qos};

/// Messages per topic.
const N: u32 = 5;

fn stamp(k: u32) -> Time {
    Time {
        sec: 10 + k as i32,
        nanosec: 250_000_000,
    }
}

fn header(k: u32) -> Header {
    Header {
        stamp: stamp(k),
        frame_id: "map".into(),
    }
}

/// The `k`-th message of topic `i` of [`topics`], CDR-encoded. The pytest computes the same
/// values from the same formulas.
fn sample(i: usize, k: u32) -> Vec<u8> {
    let kf = k as f64;
    match i {
        0 => to_cdr(&PoseStamped {
            header: header(k),
            pose: Pose {
                position: Point {
                    x: kf * 0.5,
                    y: -kf,
                    z: 0.25,
                },
                orientation: Quaternion::from_yaw(0.1 * kf),
            },
        }),
        1 => to_cdr(&OccupancyGrid {
            header: header(k),
            info: MapMetaData {
                map_load_time: stamp(k),
                resolution: 0.5,
                width: 3,
                height: 2,
                origin: Pose {
                    position: Point {
                        x: -1.5,
                        y: 2.0,
                        z: 0.0,
                    },
                    orientation: Quaternion::IDENTITY,
                },
            },
            data: vec![k as i8, -1, 100, 0, 50, k as i8],
        }),
        2 => to_cdr(&Float32MultiArray {
            layout: MultiArrayLayout {
                dim: vec![dim("row", 2, 6), dim("col", 3, 3)],
                data_offset: 0,
            },
            data: (0..6).map(|j| k as f32 * 0.1 + j as f32 * 0.25).collect(),
        }),
        3 => to_cdr(&DiagnosticArray {
            header: header(k),
            status: vec![DiagnosticStatus {
                level: DiagnosticStatus::OK,
                name: "probmap/association".into(),
                message: format!("matched obstacle {k}"),
                hardware_id: String::new(),
                values: vec![kv("decision", "matched"), kv("obstacle", &k.to_string())],
            }],
        }),
        4 => to_cdr(&MarkerArray {
            markers: vec![Marker {
                header: header(k),
                ns: "probmap".into(),
                id: k as i32,
                type_: Marker::SPHERE,
                scale: Vector3 {
                    x: 1.0,
                    y: 1.0,
                    z: 0.1,
                },
                color: ColorRGBA {
                    r: 1.0,
                    g: 0.0,
                    b: 0.0,
                    a: 0.5,
                },
                ..Marker::default()
            }],
        }),
        _ => to_cdr(&Clock { clock: stamp(k) }),
    }
    .expect("the samples encode")
}

fn dim(label: &str, size: u32, stride: u32) -> MultiArrayDimension {
    MultiArrayDimension {
        label: label.into(),
        size,
        stride,
    }
}

fn kv(key: &str, value: &str) -> KeyValue {
    KeyValue {
        key: key.into(),
        value: value.into(),
    }
}

/// The topics, with the QoS the node offers on them.
fn topics() -> Vec<TopicSpec> {
    let latched = vec![Qos::from(&latched_qos())];
    vec![
        TopicSpec::of::<PoseStamped>("/pose", vec![Qos::from(&input_qos(true))]),
        TopicSpec::of::<OccupancyGrid>("/probability_map", latched.clone()),
        TopicSpec::of::<Float32MultiArray>("/probability_map_raw", latched),
        TopicSpec::of::<DiagnosticArray>("/association", vec![Qos::from(&reliable_qos(50))]),
        TopicSpec::of::<MarkerArray>("/obstacles", vec![Qos::from(&reliable_qos(10))]),
        TopicSpec::of::<Clock>("/clock", vec![Qos::from(&clock_qos())]),
    ]
}

fn write_sample_bag(path: &Path) {
    let mut w = BagWriter::create(path).unwrap();
    w.set_custom_data("harness.start_time", "10.25");
    w.set_custom_data("probmap.json", "{\"a\": [1, 2], \"b\": 'x'}");
    let ids: Vec<_> = topics()
        .into_iter()
        .map(|t| w.add_topic(t).unwrap())
        .collect();
    for k in 0..N {
        for (i, id) in ids.iter().enumerate() {
            let t = (10 + k as u64) * 1_000_000_000 + 250_000_000 + i as u64 * 1000;
            w.write(*id, t, t, &sample(i, k)).unwrap();
        }
    }
    w.finish().unwrap();
}

fn dir_from(var: &str) -> PathBuf {
    PathBuf::from(std::env::var(var).unwrap_or_else(|_| panic!("{var} is not set")))
}

#[test]
#[ignore = "run by tests/test_bag_rosbags.py with PROBMAP_BAG_OUT"]
fn write_bags_for_rosbags() {
    let dir = dir_from("PROBMAP_BAG_OUT");
    write_sample_bag(&dir.join("rust_dir"));
    write_sample_bag(&dir.join("rust_file.mcap"));
}

/// What rosbags saw in one bag: `topic <name> <type> <count> <hash>` and
/// `message <topic> <log time> <hex bytes>` lines, or the one line `unsupported`.
enum Expected {
    Unsupported,
    Bag {
        topics: Vec<(String, String, u64, String)>,
        messages: Vec<(String, u64, Vec<u8>)>,
    },
}

fn parse_expected(text: &str) -> Expected {
    if text.trim() == "unsupported" {
        return Expected::Unsupported;
    }
    let (mut topics, mut messages) = (Vec::new(), Vec::new());
    for line in text.lines() {
        let f: Vec<&str> = line.split(' ').collect();
        match f[0] {
            "topic" => {
                let hash = f.get(4).copied().unwrap_or_default();
                topics.push((f[1].into(), f[2].into(), f[3].parse().unwrap(), hash.into()))
            }
            "message" => messages.push((f[1].into(), f[2].parse().unwrap(), unhex(f[3]))),
            other => panic!("unexpected line kind {other:?}"),
        }
    }
    Expected::Bag { topics, messages }
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn check_bag(bag: &Path, expected: Expected) {
    let (want_topics, want_messages) = match expected {
        Expected::Unsupported => {
            let err = BagReader::open(bag)
                .err()
                .expect("the bag should be refused");
            assert!(matches!(err, BagError::Unsupported { .. }), "{err}");
            return;
        }
        Expected::Bag { topics, messages } => (topics, messages),
    };
    let reader = BagReader::open(bag).unwrap_or_else(|e| panic!("{e}"));
    let mut topics: Vec<_> = reader
        .topics()
        .iter()
        .map(|t| {
            (
                t.name.clone(),
                t.type_name.clone(),
                t.message_count,
                t.type_hash.clone(),
            )
        })
        .collect();
    let mut want = want_topics;
    topics.sort();
    want.sort();
    assert_eq!(topics, want, "{}", bag.display());
    let mut n = 0;
    for (got, (topic, time, data)) in reader.messages().unwrap().zip(&want_messages) {
        let got = got.unwrap();
        assert_eq!(
            (&got.topic.name, got.log_time),
            (topic, *time),
            "{}",
            bag.display()
        );
        assert!(
            got.data == *data,
            "{}: bytes of {topic} at {time}",
            bag.display()
        );
        if got.topic.type_name == PoseStamped::full_name() {
            from_cdr::<PoseStamped>(&got.data).expect("a recorded pose decodes");
        }
        n += 1;
    }
    assert_eq!(n, want_messages.len(), "{}", bag.display());
    assert_eq!(reader.message_count(), n as u64);
}

#[test]
#[ignore = "run by tests/test_bag_rosbags.py with PROBMAP_BAG_IN"]
fn read_bags_from_rosbags() {
    let dir = dir_from("PROBMAP_BAG_IN");
    let mut checked = 0;
    let mut entries: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "expected"))
        .collect();
    entries.sort();
    for path in entries {
        let expected = parse_expected(&std::fs::read_to_string(&path).unwrap());
        check_bag(&path.with_extension(""), expected);
        checked += 1;
    }
    assert!(checked > 0, "no .expected files in {}", dir.display());
}
