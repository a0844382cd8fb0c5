//! Test idea: the wire structs of `probmap::ros::msg` are only right if another, independent
//! CDR implementation reads what they write and writes what they read. rosbags (Python) is that
//! implementation: its type store is generated from the ROS 2 Kilted message definitions.
//!
//! Both sides build the same populated samples from literal values, each in its own code (here
//! and in `tests/test_cdr_rosbags.py`), with awkward values on purpose: empty strings and
//! sequences, odd lengths that force alignment padding before the next 4- or 8-byte field, NaN,
//! infinities, -0.0, subnormals, extreme integers and non-ASCII text.
//!
//! - `samples_round_trip` (always): every sample survives our own encode/decode bit for bit.
//! - `write_samples_for_rosbags` (ignored; run by the pytest with `PROBMAP_CDR_OUT=<dir>`):
//!   writes `<dir>/<sample>.cdr` as DDS sends it, plus `type_hashes.txt`; the pytest decodes each
//!   with rosbags and checks every field against its own copy of the sample.
//! - `read_rosbags_samples` (ignored; run by the pytest with `PROBMAP_CDR_IN=<dir>`): decodes
//!   the files rosbags' `serialize_cdr` wrote and checks them against the samples here.
#![cfg(feature = "node")]

use std::path::PathBuf;

use probmap::ros::msg::*;
use serde::{de::DeserializeOwned, Serialize};

fn header(sec: i32, nanosec: u32, frame: &str) -> Header {
    Header {
        stamp: Time { sec, nanosec },
        frame_id: frame.into(),
    }
}

fn pose(x: f64, y: f64, z: f64, q: [f64; 4]) -> Pose {
    Pose {
        position: Point { x, y, z },
        orientation: Quaternion {
            x: q[0],
            y: q[1],
            z: q[2],
            w: q[3],
        },
    }
}

fn pose_stamped() -> PoseStamped {
    PoseStamped {
        header: header(1_700_000_000, 999_999_999, "map"),
        pose: pose(
            1.5,
            -2.25,
            1e-300,
            [0.0, 0.0, 0.479425538604203, 0.8775825618903728],
        ),
    }
}

fn pose_array() -> PoseArray {
    PoseArray {
        // A 9-byte frame (10 with NUL) leaves the sequence length unaligned: padding follows.
        header: header(-5, 1, "base_link"),
        poses: vec![
            pose(f64::NAN, f64::INFINITY, -0.0, [0.0, 0.0, 0.0, 1.0]),
            pose(
                f64::MAX,
                f64::MIN_POSITIVE,
                -f64::INFINITY,
                [0.5, -0.5, 0.5, -0.5],
            ),
            pose(29.5, 19.5, 0.0, [0.0, 0.0, 1.0, 0.0]),
        ],
    }
}

fn pose_array_empty() -> PoseArray {
    PoseArray {
        header: header(0, 0, ""),
        poses: vec![],
    }
}

fn occupancy_grid() -> OccupancyGrid {
    OccupancyGrid {
        header: header(42, 500_000_000, "карта"),
        info: MapMetaData {
            map_load_time: Time {
                sec: i32::MAX,
                nanosec: 0,
            },
            resolution: 0.1,
            width: 5,
            height: 3,
            origin: pose(-30.0, -20.0, 0.0, [0.0, 0.0, 0.0, 1.0]),
        },
        // 15 cells: an odd length.
        data: vec![-1, 0, 1, 50, 99, 100, 127, -128, 0, 0, 3, 4, 5, 6, 7],
    }
}

fn float32_multi_array() -> Float32MultiArray {
    Float32MultiArray {
        layout: MultiArrayLayout {
            dim: vec![
                MultiArrayDimension {
                    label: "obstacle".into(),
                    size: 2,
                    stride: 6,
                },
                MultiArrayDimension {
                    label: "row".into(),
                    size: 1,
                    stride: 3,
                },
                MultiArrayDimension {
                    label: "".into(),
                    size: 3,
                    stride: 1,
                },
            ],
            data_offset: 0,
        },
        data: vec![
            0.0,
            -0.0,
            f32::NAN,
            f32::INFINITY,
            f32::from_bits(1), // the smallest subnormal
            f32::MAX,
        ],
    }
}

/// Long enough for the block writer of `data`: a head of single floats up to the first 16-byte
/// boundary, five blocks of four, and a tail (the count sits at body offset 4 + 4 + 3 + 1 + 4 +
/// 4 + 4 = 24, so the floats start at 28: one single, then blocks).
fn float32_multi_array_blocks() -> Float32MultiArray {
    Float32MultiArray {
        layout: MultiArrayLayout {
            dim: vec![MultiArrayDimension {
                label: "ab".into(),
                size: 23,
                stride: 1,
            }],
            data_offset: 0,
        },
        data: (0..23).map(|i| i as f32 * 0.375 - 4.0).collect(),
    }
}

fn diagnostic_array() -> DiagnosticArray {
    DiagnosticArray {
        header: header(3, 7, "map"),
        status: vec![
            DiagnosticStatus {
                level: DiagnosticStatus::WARN,
                name: "probmap/association".into(),
                message: "forced onto obstacle 3".into(),
                hardware_id: "".into(),
                values: vec![
                    KeyValue {
                        key: "p_error".into(),
                        value: "1.234567890e-01".into(),
                    },
                    KeyValue {
                        key: "σ_xy".into(),
                        value: "0.5 m ± 0.1 — ok".into(),
                    },
                    KeyValue {
                        key: "".into(),
                        value: "".into(),
                    },
                ],
            },
            DiagnosticStatus {
                level: DiagnosticStatus::STALE,
                name: "x".into(),
                message: "".into(),
                hardware_id: "hw".into(),
                values: vec![],
            },
        ],
    }
}

fn marker_array() -> MarkerArray {
    let deleteall = Marker {
        header: header(1, 0, "map"),
        action: Marker::DELETEALL,
        ..Marker::default()
    };
    let color = |r, g, b, a| ColorRGBA { r, g, b, a };
    let strip = Marker {
        header: header(1, 2, "map"),
        ns: "ellipse".into(),
        id: -7,
        type_: Marker::LINE_STRIP,
        action: Marker::ADD,
        pose: pose(0.0, 0.0, 0.0, [0.0, 0.0, 0.0, 1.0]),
        scale: Vector3 {
            x: 0.05,
            y: 0.0,
            z: 0.0,
        },
        color: color(1.0, 0.5, 0.25, 0.75),
        lifetime: Duration {
            sec: 1,
            nanosec: 500,
        },
        frame_locked: true,
        points: vec![
            Point {
                x: 1.0,
                y: 2.0,
                z: 3.0,
            },
            Point {
                x: -1.0,
                y: f64::NAN,
                z: 0.0,
            },
            Point {
                x: 0.0,
                y: 0.0,
                z: 1e9,
            },
        ],
        colors: vec![
            color(0.0, 0.0, 0.0, 1.0),
            color(f32::NAN, 0.1, 0.2, 0.3),
            color(1.0, 1.0, 1.0, 0.0),
        ],
        texture_resource: "package://probmap/t.png".into(),
        texture: CompressedImage {
            header: header(9, 9, "cam"),
            format: "png".into(),
            data: vec![0x89, b'P', b'N'], // 3 bytes: the next string length needs padding
        },
        uv_coordinates: vec![UVCoordinate { u: 0.5, v: -0.25 }],
        text: "id 5 — ид".into(),
        mesh_resource: "".into(),
        mesh_file: MeshFile {
            filename: "a.stl".into(),
            data: vec![1, 2, 3, 4, 5],
        },
        mesh_use_embedded_materials: true,
    };
    let label = Marker {
        header: header(1, 2, "map"),
        ns: "label".into(),
        id: i32::MAX,
        type_: Marker::TEXT_VIEW_FACING,
        scale: Vector3 {
            x: 0.0,
            y: 0.0,
            z: 1.0,
        },
        text: "1".into(),
        ..Marker::default()
    };
    MarkerArray {
        markers: vec![deleteall, strip, label],
    }
}

fn marker_array_empty() -> MarkerArray {
    MarkerArray { markers: vec![] }
}

fn clock() -> Clock {
    Clock {
        clock: Time {
            sec: 12,
            nanosec: 345_678_901,
        },
    }
}

fn transform_stamped(header: Header, child: &str, t: [f64; 3], q: [f64; 4]) -> TransformStamped {
    TransformStamped {
        header,
        child_frame_id: child.into(),
        transform: Transform {
            translation: Vector3 {
                x: t[0],
                y: t[1],
                z: t[2],
            },
            rotation: Quaternion {
                x: q[0],
                y: q[1],
                z: q[2],
                w: q[3],
            },
        },
    }
}

fn tf_message() -> TFMessage {
    TFMessage {
        transforms: vec![
            // "map" then "odom" (4 and 5 bytes with their NULs): the doubles after need padding.
            transform_stamped(
                header(1_700_000_000, 1, "map"),
                "odom",
                [1.5, -2.25, 0.0],
                [0.0, 0.0, 0.479425538604203, 0.8775825618903728],
            ),
            transform_stamped(
                header(1_700_000_000, 999_999_999, "odom"),
                "base_link",
                [f64::NAN, f64::INFINITY, -0.0],
                [0.0, 0.0, 0.0, 1.0],
            ),
            transform_stamped(
                header(-5, 0, "base_link"),
                "камера_optical",
                [f64::MAX, f64::MIN_POSITIVE, -f64::INFINITY],
                [0.5, -0.5, 0.5, -0.5],
            ),
            // Empty frames and a zero quaternion: the wire carries what the TF buffer refuses.
            transform_stamped(header(0, 0, ""), "", [0.0; 3], [0.0; 4]),
        ],
    }
}

fn tf_message_empty() -> TFMessage {
    TFMessage { transforms: vec![] }
}

/// 36 distinct covariance entries with NaN, -0.0, an infinity, the smallest subnormal and the
/// largest double among them.
fn pose_covariance() -> [f64; 36] {
    let mut c: [f64; 36] = std::array::from_fn(|i| i as f64 * 0.125 - 2.0);
    c[0] = f64::NAN;
    c[7] = -0.0;
    c[14] = f64::INFINITY;
    c[21] = f64::from_bits(1);
    c[35] = f64::MAX;
    c
}

fn odometry() -> Odometry {
    Odometry {
        // A 5-byte frame, then a 10-byte child: the pose's doubles need padding.
        header: header(42, 7, "odom"),
        child_frame_id: "base_link".into(),
        pose: PoseWithCovariance {
            pose: pose(3.0, -4.5, 0.25, [0.0, 0.0, -0.6, 0.8]),
            covariance: pose_covariance(),
        },
        twist: TwistWithCovariance {
            twist: Twist {
                linear: Vector3 {
                    x: 0.5,
                    y: -0.0,
                    z: f64::NAN,
                },
                angular: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: -1.25,
                },
            },
            covariance: std::array::from_fn(|i| (i * i) as f64),
        },
    }
}

fn path() -> Path {
    let stamped = |sec, nanosec, frame: &str, p: Pose| PoseStamped {
        header: header(sec, nanosec, frame),
        pose: p,
    };
    Path {
        header: header(3, 4, "map"),
        poses: vec![
            stamped(3, 4, "map", pose(0.0, 0.0, 0.0, [0.0, 0.0, 0.0, 1.0])),
            stamped(3, 5, "a", pose(1.5, 2.5, -0.0, [0.0, 0.0, 1.0, 0.0])),
            stamped(
                -1,
                999_999_999,
                "base_link",
                pose(-30.0, 20.0, 1e-300, [0.5, 0.5, 0.5, 0.5]),
            ),
        ],
    }
}

fn path_empty() -> Path {
    Path {
        header: header(0, 0, ""),
        poses: vec![],
    }
}

/// One sample: its file stem, ROS type, its bytes, and a decoder that re-encodes what it read.
struct Sample {
    stem: &'static str,
    ros_type: String,
    bytes: Vec<u8>,
    /// Decodes bytes as this sample's type and encodes the result again.
    reencode: fn(&[u8]) -> Vec<u8>,
}

fn reencode<M: Serialize + DeserializeOwned>(bytes: &[u8]) -> Vec<u8> {
    let msg: M = from_cdr(bytes).expect("decodes");
    to_cdr(&msg).expect("encodes")
}

fn sample<M: RosMessage + Serialize + DeserializeOwned>(stem: &'static str, msg: M) -> Sample {
    Sample {
        stem,
        ros_type: M::full_name(),
        bytes: to_cdr(&msg).expect("encodes"),
        reencode: reencode::<M>,
    }
}

fn samples() -> Vec<Sample> {
    vec![
        sample("pose_stamped", pose_stamped()),
        sample("pose_array", pose_array()),
        sample("pose_array_empty", pose_array_empty()),
        sample("occupancy_grid", occupancy_grid()),
        sample("float32_multi_array", float32_multi_array()),
        sample("float32_multi_array_blocks", float32_multi_array_blocks()),
        sample("diagnostic_array", diagnostic_array()),
        sample("marker_array", marker_array()),
        sample("marker_array_empty", marker_array_empty()),
        sample("clock", clock()),
        sample("tf_message", tf_message()),
        sample("tf_message_empty", tf_message_empty()),
        sample("odometry", odometry()),
        sample("path", path()),
        sample("path_empty", path_empty()),
    ]
}

/// Equality field for field, NaN included: CDR encoding is injective for these types (no
/// unions, no optional fields), so two messages are equal bit for bit in every field exactly
/// when their encodings are; `from_cdr` then `to_cdr` re-creates them from the decoded fields.
#[test]
fn samples_round_trip() {
    for s in samples() {
        assert_eq!(
            s.bytes[..4],
            [0, 1, 0, 0],
            "{}: CDR little-endian header",
            s.stem
        );
        assert_eq!(
            (s.reencode)(&s.bytes),
            s.bytes,
            "{} changed on a round trip",
            s.stem
        );
    }
    // A few fields checked by value too, so that the round trip is not its own truth.
    let grid: OccupancyGrid = from_cdr(&to_cdr(&occupancy_grid()).unwrap()).unwrap();
    assert_eq!(grid, occupancy_grid());
    let arr: Float32MultiArray = from_cdr(&to_cdr(&float32_multi_array()).unwrap()).unwrap();
    assert!(arr.data[2].is_nan() && arr.data[1].is_sign_negative());
    assert_eq!(arr.layout, float32_multi_array().layout);
    let diag: DiagnosticArray = from_cdr(&to_cdr(&diagnostic_array()).unwrap()).unwrap();
    assert_eq!(diag, diagnostic_array());
    // A float64[36] is 36 doubles without a length: stamp 8, frame 4 + 5 ("odom" + NUL),
    // padding to 20, child 4 + 10 ("base_link" + NUL), padding to 40, then pose 7 * 8,
    // covariance 36 * 8, twist 6 * 8, covariance 36 * 8.
    let odom = to_cdr(&odometry()).unwrap();
    assert_eq!(odom.len(), 4 + 40 + 7 * 8 + 36 * 8 + 6 * 8 + 36 * 8);
    let odom: Odometry = from_cdr(&odom).unwrap();
    assert_eq!(odom.pose.covariance[1..], pose_covariance()[1..]);
    assert!(odom.pose.covariance[0].is_nan() && odom.pose.covariance[7].is_sign_negative());
}

/// The two big messages as serde's derive writes them, one element per call: the reference
/// the block writers of `src/ros/msg/blocks.rs` must match byte for byte.
#[derive(Serialize)]
struct PlainOccupancyGrid<'a> {
    header: &'a Header,
    info: &'a MapMetaData,
    data: &'a [i8],
}

#[derive(Serialize)]
struct PlainFloat32MultiArray<'a> {
    layout: &'a MultiArrayLayout,
    data: &'a [f32],
}

/// Bit patterns of every kind (NaNs with payloads, subnormals, -0.0, infinities among them), so
/// that a float written from the wrong lane or byte order cannot go unseen.
fn f32_patterns(n: usize) -> Vec<f32> {
    (0..n as u32)
        .map(|i| f32::from_bits(i.wrapping_mul(0x9E37_79B9) ^ (i << 28)))
        .collect()
}

/// The block writers give exactly the element-by-element bytes, for every alignment the data
/// can start at: frames of 0 to 8 bytes before int8 data of 0 to 17 cells, and layouts whose
/// labels put the float32 count at each offset modulo 16, with 0 to 21 floats (empty, head only,
/// head + blocks, blocks + tail). The publisher's serializer (RustDDS's CDR adapter, which
/// ros2-client publishes with) writes the same body as `to_cdr`.
#[test]
fn block_writers_match_the_element_by_element_encoding() {
    use ros2_client::dds::rustdds::no_key::SerializerAdapter;
    use ros2_client::dds::rustdds::serialization::CDRSerializerAdapter;

    for frame_len in 0..=8 {
        for cells in [0, 1, 2, 3, 4, 5, 7, 8, 9, 16, 17] {
            let grid = OccupancyGrid {
                header: header(1, 2, &"f".repeat(frame_len)),
                info: MapMetaData {
                    width: cells as u32,
                    height: 1,
                    ..Default::default()
                },
                data: (0..cells).map(|i| (i as i8).wrapping_mul(37) - 1).collect(),
            };
            let plain = PlainOccupancyGrid {
                header: &grid.header,
                info: &grid.info,
                data: &grid.data,
            };
            let fast = to_cdr(&grid).unwrap();
            assert_eq!(
                fast,
                to_cdr(&plain).unwrap(),
                "frame {frame_len}, {cells} cells"
            );
            let published = CDRSerializerAdapter::<OccupancyGrid>::to_bytes(&grid).unwrap();
            assert_eq!(published[..], fast[4..], "frame {frame_len}, {cells} cells");
        }
    }

    let mut first_float_at = std::collections::BTreeSet::new();
    for dims in 0..=2 {
        for label_len in 0..=7 {
            for n in 0..=21 {
                let msg = Float32MultiArray {
                    layout: MultiArrayLayout {
                        dim: (0..dims)
                            .map(|d| MultiArrayDimension {
                                label: "l".repeat(label_len + d),
                                size: n as u32,
                                stride: 1,
                            })
                            .collect(),
                        data_offset: 7,
                    },
                    data: f32_patterns(n),
                };
                let plain = PlainFloat32MultiArray {
                    layout: &msg.layout,
                    data: &msg.data,
                };
                let want = to_cdr(&plain).unwrap();
                let fast = to_cdr(&msg).unwrap();
                let what = format!("{dims} dims, labels from {label_len} bytes, {n} floats");
                assert_eq!(fast, want, "{what}");
                let published = CDRSerializerAdapter::<Float32MultiArray>::to_bytes(&msg).unwrap();
                assert_eq!(published[..], fast[4..], "{what}");
                // Body offset of the first float: the data end the body, after the header.
                first_float_at.insert((want.len() - 4 - 4 * n) % 16);
            }
        }
    }
    assert_eq!(
        first_float_at.into_iter().collect::<Vec<_>>(),
        [0, 4, 8, 12],
        "every alignment of the floats was tried"
    );
}

fn env_dir(var: &str) -> PathBuf {
    PathBuf::from(std::env::var_os(var).unwrap_or_else(|| {
        panic!("{var} is not set: this test is run by tests/test_cdr_rosbags.py")
    }))
}

#[test]
#[ignore = "run by tests/test_cdr_rosbags.py with PROBMAP_CDR_OUT"]
fn write_samples_for_rosbags() {
    let dir = env_dir("PROBMAP_CDR_OUT");
    std::fs::create_dir_all(&dir).unwrap();
    for s in samples() {
        std::fs::write(dir.join(format!("{}.cdr", s.stem)), &s.bytes).unwrap();
    }
    let hashes: Vec<String> = [
        hash_line::<Time>(),
        hash_line::<Duration>(),
        hash_line::<Header>(),
        hash_line::<ColorRGBA>(),
        hash_line::<MultiArrayDimension>(),
        hash_line::<MultiArrayLayout>(),
        hash_line::<Float32MultiArray>(),
        hash_line::<Point>(),
        hash_line::<Quaternion>(),
        hash_line::<Pose>(),
        hash_line::<PoseStamped>(),
        hash_line::<PoseArray>(),
        hash_line::<Vector3>(),
        hash_line::<MapMetaData>(),
        hash_line::<OccupancyGrid>(),
        hash_line::<KeyValue>(),
        hash_line::<DiagnosticStatus>(),
        hash_line::<DiagnosticArray>(),
        hash_line::<CompressedImage>(),
        hash_line::<UVCoordinate>(),
        hash_line::<MeshFile>(),
        hash_line::<Marker>(),
        hash_line::<MarkerArray>(),
        hash_line::<Clock>(),
        hash_line::<Transform>(),
        hash_line::<TransformStamped>(),
        hash_line::<Twist>(),
        hash_line::<PoseWithCovariance>(),
        hash_line::<TwistWithCovariance>(),
        hash_line::<TFMessage>(),
        hash_line::<Odometry>(),
        hash_line::<Path>(),
    ]
    .into();
    std::fs::write(dir.join("type_hashes.txt"), hashes.join("\n") + "\n").unwrap();
}

fn hash_line<M: RosMessage>() -> String {
    format!("{} {}", M::full_name(), M::TYPE_HASH)
}

#[test]
#[ignore = "run by tests/test_cdr_rosbags.py with PROBMAP_CDR_IN"]
fn read_rosbags_samples() {
    let dir = env_dir("PROBMAP_CDR_IN");
    for s in samples() {
        let path = dir.join(format!("{}.cdr", s.stem));
        let theirs = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        // Decoded fields, re-encoded, equal our sample's encoding: every field matches.
        assert_eq!(
            (s.reencode)(&theirs),
            s.bytes,
            "{} ({}) written by rosbags decodes to other values",
            s.stem,
            s.ros_type
        );
    }
    // And by value where no NaN stands in the way of `==`.
    let read = |stem: &str| std::fs::read(dir.join(format!("{stem}.cdr"))).unwrap();
    assert_eq!(
        from_cdr::<PoseStamped>(&read("pose_stamped")).unwrap(),
        pose_stamped()
    );
    assert_eq!(
        from_cdr::<OccupancyGrid>(&read("occupancy_grid")).unwrap(),
        occupancy_grid()
    );
    assert_eq!(
        from_cdr::<DiagnosticArray>(&read("diagnostic_array")).unwrap(),
        diagnostic_array()
    );
    assert_eq!(from_cdr::<Clock>(&read("clock")).unwrap(), clock());
    assert_eq!(from_cdr::<Path>(&read("path")).unwrap(), path());
    let tf: TFMessage = from_cdr(&read("tf_message")).unwrap();
    assert_eq!(tf.transforms[0], tf_message().transforms[0]);
    assert_eq!(tf.transforms[2].child_frame_id, "камера_optical");
    let odom: Odometry = from_cdr(&read("odometry")).unwrap();
    assert_eq!(odom.pose.pose, odometry().pose.pose);
    assert_eq!(odom.twist.covariance, odometry().twist.covariance);
    assert_eq!(odom.pose.covariance[35], f64::MAX);
}

/// The `header`, `pose` and `poses` of a msg_examples file, checked against a decoded message.
mod examples {
    use super::*;
    use yaml_rust2::{Yaml, YamlLoader};

    pub fn load(stem: &str) -> Yaml {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("msg_examples")
            .join(format!("{stem}.yaml"));
        let text = std::fs::read_to_string(&path).unwrap();
        YamlLoader::load_from_str(&text).unwrap().remove(0)
    }

    fn f64_of(y: &Yaml, what: &str) -> f64 {
        y.as_f64()
            .or_else(|| y.as_i64().map(|i| i as f64))
            .unwrap_or_else(|| panic!("{what} is not a number: {y:?}"))
    }

    pub fn check_header(yaml: &Yaml, got: &Header, now: Time, stem: &str) {
        let h = &yaml["header"];
        assert_eq!(
            got.frame_id,
            h["frame_id"].as_str().unwrap(),
            "{stem}: frame_id"
        );
        let want = match h["stamp"].as_str() {
            Some("now") => now,
            _ => Time {
                sec: h["stamp"]["sec"].as_i64().unwrap() as i32,
                nanosec: h["stamp"]["nanosec"].as_i64().unwrap() as u32,
            },
        };
        assert_eq!(got.stamp, want, "{stem}: stamp");
    }

    pub fn check_pose(yaml: &Yaml, got: &Pose, what: &str) {
        let p = &yaml["position"];
        let q = &yaml["orientation"];
        let want = [
            f64_of(&p["x"], what),
            f64_of(&p["y"], what),
            f64_of(&p["z"], what),
            f64_of(&q["x"], what),
            f64_of(&q["y"], what),
            f64_of(&q["z"], what),
            f64_of(&q["w"], what),
        ];
        let o = got.orientation;
        let have = [
            got.position.x,
            got.position.y,
            got.position.z,
            o.x,
            o.y,
            o.z,
            o.w,
        ];
        assert_eq!(have, want, "{what}");
    }
}

/// Decodes the bytes rclpy's `serialize_message` made of each msg_examples file
/// (`$PROBMAP_MSG_DIR/<stem>.cdr`, with `<stem>.stamp` = "sec nanosec" standing for `now`) and
/// checks every field against the YAML file itself.
#[test]
#[ignore = "run by tests/test_msg_examples.py with PROBMAP_MSG_DIR"]
fn decode_rclpy_msg_examples() {
    let dir = env_dir("PROBMAP_MSG_DIR");
    let read = |stem: &str| {
        let bytes = std::fs::read(dir.join(format!("{stem}.cdr"))).unwrap();
        let stamp = std::fs::read_to_string(dir.join(format!("{stem}.stamp"))).unwrap();
        let mut parts = stamp.split_whitespace().map(|s| s.parse::<i64>().unwrap());
        let now = Time {
            sec: parts.next().unwrap() as i32,
            nanosec: parts.next().unwrap() as u32,
        };
        (bytes, now, examples::load(stem))
    };

    let (bytes, now, yaml) = read("pose");
    let msg: PoseStamped = from_cdr(&bytes).unwrap();
    examples::check_header(&yaml, &msg.header, now, "pose");
    examples::check_pose(&yaml["pose"], &msg.pose, "pose.pose");

    for stem in ["scan_one", "scan_empty", "scan_vehicle_frame"] {
        let (bytes, now, yaml) = read(stem);
        let msg: PoseArray = from_cdr(&bytes).unwrap();
        examples::check_header(&yaml, &msg.header, now, stem);
        let poses = yaml["poses"].as_vec().unwrap();
        assert_eq!(msg.poses.len(), poses.len(), "{stem}: number of poses");
        for (i, (got, want)) in msg.poses.iter().zip(poses).enumerate() {
            examples::check_pose(want, got, &format!("{stem}.poses[{i}]"));
        }
    }
}
