//! Wire structs of the standard ROS 2 messages the node speaks, as plain serde structs.
//!
//! Each struct has the fields of its ROS 2 Kilted `.msg` definition in `.msg` order, with the
//! `.msg` scalar types mapped to their CDR equivalents (`float64` = `f64`, `byte` = `u8`,
//! `int8[]` = `Vec<i8>`, `string` = `String`, `T[]` = `Vec<T>`): CDR is not self-describing, so
//! the field order and types *are* the wire format. Nothing here computes: conversions from and to
//! the estimator's types live in `convert.rs`. Only the two big sequences, `OccupancyGrid.data`
//! and `Float32MultiArray.data`, have their own `Serialize`, which writes the same bytes in
//! blocks (see "Large sequences in blocks" below).
//!
//! Every struct implements [`RosMessage`], which carries the ROS type name (for
//! [`MessageTypeName`]) and its REP-2016 type hash (`RIHS01_...`), copied from the `type_hashes`
//! of the installed Kilted `share/<package>/msg/<Type>.json`. The DDS backend of ros2-client does
//! not advertise type hashes (rmw_fastrtps matches topics by DDS type name alone, and an absent
//! `typehash=` in USER_DATA reads as "unknown" on the rclpy side), so the hashes are informative:
//! `tests/test_cdr_rosbags.py` checks them against the installed definitions, which also catches
//! a changed `.msg` in a future distribution.
//!
//! [`to_cdr`] and [`from_cdr`] are the byte-level encoding DDS uses for these messages: the
//! 4-byte encapsulation header followed by plain CDR.

use ros2_client::dds::rustdds::serialization::{
    deserialize_from_cdr_with_rep_id, to_writer_with_rep_id,
};
use ros2_client::dds::rustdds::RepresentationIdentifier;
use ros2_client::{Message, MessageTypeName};
use serde::ser::{SerializeStruct, SerializeTuple};
use serde::{de::DeserializeOwned, Deserialize, Serialize, Serializer};

/// A ROS 2 message type: its package, name and REP-2016 type hash.
pub trait RosMessage: Message {
    /// The ROS package, e.g. `geometry_msgs`.
    const PACKAGE: &'static str;
    /// The type name within the package's `msg` namespace, e.g. `PoseStamped`.
    const NAME: &'static str;
    /// The REP-2016 type hash `RIHS01_<64 hex digits>` of the Kilted definition.
    const TYPE_HASH: &'static str;

    /// The type name ros2-client needs to create a topic of this type.
    fn type_name() -> MessageTypeName {
        MessageTypeName::new(Self::PACKAGE, Self::NAME)
    }

    /// The full ROS name, e.g. `geometry_msgs/msg/PoseStamped`.
    fn full_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }
}

/// Implements [`Message`] and [`RosMessage`] for a wire struct.
macro_rules! ros_message {
    ($ty:ty, $package:literal, $name:literal, $hash:literal) => {
        impl Message for $ty {}
        impl RosMessage for $ty {
            const PACKAGE: &'static str = $package;
            const NAME: &'static str = $name;
            const TYPE_HASH: &'static str = $hash;
        }
    };
}

// ---------------------------------------------------------------------------------------------
// builtin_interfaces

/// A point in time: seconds and nanoseconds since the epoch of its clock (system or simulation).
///
/// [builtin_interfaces/msg/Time](https://github.com/ros2/rcl_interfaces/blob/kilted/builtin_interfaces/msg/Time.msg)
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Time {
    /// Whole seconds (s); negative before the epoch.
    pub sec: i32,
    /// The non-negative sub-second part (ns), in `[0, 10^9)`.
    pub nanosec: u32,
}

impl Time {
    /// Time zero of the clock (also "no stamp" in many ROS tools).
    pub const ZERO: Time = Time { sec: 0, nanosec: 0 };

    /// The time `nanos` nanoseconds after the epoch, split as rclcpp does (`nanosec` always
    /// non-negative; seconds saturate at the `i32` range).
    pub fn from_nanos(nanos: i64) -> Self {
        let sec = nanos.div_euclid(1_000_000_000);
        let nanosec = nanos.rem_euclid(1_000_000_000) as u32;
        Time {
            sec: sec.clamp(i32::MIN as i64, i32::MAX as i64) as i32,
            nanosec,
        }
    }

    /// Nanoseconds since the epoch.
    pub fn to_nanos(self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }

    /// The time `secs` seconds after the epoch, rounded to the nanosecond.
    pub fn from_secs_f64(secs: f64) -> Self {
        Self::from_nanos((secs * 1e9).round() as i64)
    }

    /// Seconds since the epoch (s).
    pub fn as_secs_f64(self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

impl From<ros2_client::builtin_interfaces::Time> for Time {
    fn from(t: ros2_client::builtin_interfaces::Time) -> Self {
        Time::from_nanos(t.to_nanos())
    }
}

impl From<Time> for ros2_client::builtin_interfaces::Time {
    fn from(t: Time) -> Self {
        ros2_client::builtin_interfaces::Time::from_nanos(t.to_nanos())
    }
}

ros_message!(
    Time,
    "builtin_interfaces",
    "Time",
    "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197"
);

/// A signed span of time: seconds plus a non-negative nanosecond part.
///
/// [builtin_interfaces/msg/Duration](https://github.com/ros2/rcl_interfaces/blob/kilted/builtin_interfaces/msg/Duration.msg)
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Duration {
    /// Whole seconds (s).
    pub sec: i32,
    /// The non-negative sub-second part (ns), in `[0, 10^9)`.
    pub nanosec: u32,
}

impl Duration {
    /// The zero span; as a Marker `lifetime` it means "forever".
    pub const ZERO: Duration = Duration { sec: 0, nanosec: 0 };

    /// The span of `secs` seconds, rounded to the nanosecond.
    pub fn from_secs_f64(secs: f64) -> Self {
        let t = Time::from_secs_f64(secs);
        Duration {
            sec: t.sec,
            nanosec: t.nanosec,
        }
    }

    /// The span in seconds (s).
    pub fn as_secs_f64(self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

ros_message!(
    Duration,
    "builtin_interfaces",
    "Duration",
    "RIHS01_e8d009f659816f758b75334ee1a9ca5b5c0b859843261f14c7f937349599d93b"
);

// ---------------------------------------------------------------------------------------------
// std_msgs

/// Stamp and coordinate frame of stamped data.
///
/// [std_msgs/msg/Header](https://github.com/ros2/common_interfaces/blob/kilted/std_msgs/msg/Header.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// When the data was acquired (or computed, for outputs).
    pub stamp: Time,
    /// The frame the data is expressed in, e.g. `map`.
    pub frame_id: String,
}

ros_message!(
    Header,
    "std_msgs",
    "Header",
    "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01"
);

/// A colour with opacity, each channel in `[0, 1]`.
///
/// [std_msgs/msg/ColorRGBA](https://github.com/ros2/common_interfaces/blob/kilted/std_msgs/msg/ColorRGBA.msg)
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRGBA {
    /// Red.
    pub r: f32,
    /// Green.
    pub g: f32,
    /// Blue.
    pub b: f32,
    /// Opacity (alpha): 0 is invisible in RViz.
    pub a: f32,
}

ros_message!(
    ColorRGBA,
    "std_msgs",
    "ColorRGBA",
    "RIHS01_77a7a5b9ae477306097665106e0413ba74440245b1f3d0c6d6405fe5c7813fe8"
);

/// One dimension of a multi-array layout.
///
/// [std_msgs/msg/MultiArrayDimension](https://github.com/ros2/common_interfaces/blob/kilted/std_msgs/msg/MultiArrayDimension.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    /// Name of the dimension, e.g. `row`.
    pub label: String,
    /// Number of entries along this dimension.
    pub size: u32,
    /// Number of data entries spanned by one step of this dimension and all inner ones.
    pub stride: u32,
}

ros_message!(
    MultiArrayDimension,
    "std_msgs",
    "MultiArrayDimension",
    "RIHS01_5e773a60a4c7fc8a54985f307c7837aa2994252a126c301957a24e31282c9cbe"
);

/// The layout of a multi-array: dimensions outermost first.
///
/// [std_msgs/msg/MultiArrayLayout](https://github.com/ros2/common_interfaces/blob/kilted/std_msgs/msg/MultiArrayLayout.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    /// The dimensions, outermost first.
    pub dim: Vec<MultiArrayDimension>,
    /// Number of unused entries at the front of `data`.
    pub data_offset: u32,
}

ros_message!(
    MultiArrayLayout,
    "std_msgs",
    "MultiArrayLayout",
    "RIHS01_4c66e6f78e740ac103a94cf63259f968e48c617e7699e829b63c21a5cb50dac6"
);

/// A multi-dimensional array of `f32`, flattened as its layout says.
///
/// Its `Serialize` writes `data` in blocks (see `Float32Sequence`); it is only ever a whole
/// message (no ROS message embeds it), which that relies on.
///
/// [std_msgs/msg/Float32MultiArray](https://github.com/ros2/common_interfaces/blob/kilted/std_msgs/msg/Float32MultiArray.msg)
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct Float32MultiArray {
    /// How `data` is laid out.
    pub layout: MultiArrayLayout,
    /// The entries, flattened.
    pub data: Vec<f32>,
}

ros_message!(
    Float32MultiArray,
    "std_msgs",
    "Float32MultiArray",
    "RIHS01_0599f6f85b4bfca379873a0b4375a0aca022156bd2d7021275d116ed1fa8bfe0"
);

// ---------------------------------------------------------------------------------------------
// geometry_msgs

/// A position in 3-D space (m).
///
/// [geometry_msgs/msg/Point](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/Point.msg)
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// z (m).
    pub z: f64,
}

ros_message!(
    Point,
    "geometry_msgs",
    "Point",
    "RIHS01_6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881"
);

/// An orientation as a unit quaternion; the `.msg` default (and ours) is the identity.
///
/// [geometry_msgs/msg/Quaternion](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/Quaternion.msg)
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
    /// w (scalar) component.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion::IDENTITY
    }
}

impl Quaternion {
    /// No rotation (the `.msg` default `w = 1`).
    pub const IDENTITY: Quaternion = Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// The rotation by `yaw` (rad) about +z.
    pub fn from_yaw(yaw: f64) -> Self {
        let (s, c) = (0.5 * yaw).sin_cos();
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// The yaw (rad, in `(-pi, pi]`) of this rotation: the heading of its x axis projected on the
    /// xy plane. Works for non-normalised quaternions (the ratio cancels the norm).
    pub fn yaw(&self) -> f64 {
        let siny = 2.0 * (self.w * self.z + self.x * self.y);
        let cosy = 1.0 - 2.0 * (self.y * self.y + self.z * self.z);
        siny.atan2(cosy)
    }
}

ros_message!(
    Quaternion,
    "geometry_msgs",
    "Quaternion",
    "RIHS01_8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684"
);

/// A position and orientation.
///
/// [geometry_msgs/msg/Pose](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/Pose.msg)
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position (m).
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

ros_message!(
    Pose,
    "geometry_msgs",
    "Pose",
    "RIHS01_d501954e9476cea2996984e812054b68026ae0bfae789d9a10b23daf35cc90fa"
);

/// A pose with stamp and frame.
///
/// [geometry_msgs/msg/PoseStamped](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/PoseStamped.msg)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Stamp and frame of `pose`.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

ros_message!(
    PoseStamped,
    "geometry_msgs",
    "PoseStamped",
    "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"
);

/// Poses sharing one stamp and frame.
///
/// [geometry_msgs/msg/PoseArray](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/PoseArray.msg)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseArray {
    /// Stamp and frame of every pose.
    pub header: Header,
    /// The poses.
    pub poses: Vec<Pose>,
}

ros_message!(
    PoseArray,
    "geometry_msgs",
    "PoseArray",
    "RIHS01_af0cc36d190e104d546d168d6b39df04fa4b4ccecf59cb4c9ed328d3d5004aa0"
);

/// A 3-D vector (a scale, in Marker).
///
/// [geometry_msgs/msg/Vector3](https://github.com/ros2/common_interfaces/blob/kilted/geometry_msgs/msg/Vector3.msg)
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

ros_message!(
    Vector3,
    "geometry_msgs",
    "Vector3",
    "RIHS01_cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d"
);

// ---------------------------------------------------------------------------------------------
// nav_msgs

/// The geometry of an occupancy grid.
///
/// [nav_msgs/msg/MapMetaData](https://github.com/ros2/common_interfaces/blob/kilted/nav_msgs/msg/MapMetaData.msg)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MapMetaData {
    /// When the map was loaded (we put the map's stamp here).
    pub map_load_time: Time,
    /// Cell edge length (m/cell).
    pub resolution: f32,
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
    /// Pose of cell (0, 0)'s outer corner in the header frame (m, rad).
    pub origin: Pose,
}

ros_message!(
    MapMetaData,
    "nav_msgs",
    "MapMetaData",
    "RIHS01_2772d4b2000ef2b35dbaeb80fd3946c1369f817fb4f75677d916d27c17d763c8"
);

/// A 2-D grid of occupancy values: row-major, x fastest, `0..=100` or `-1` for unknown.
///
/// [nav_msgs/msg/OccupancyGrid](https://github.com/ros2/common_interfaces/blob/kilted/nav_msgs/msg/OccupancyGrid.msg)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    /// Stamp and frame of the map.
    pub header: Header,
    /// Geometry of the grid.
    pub info: MapMetaData,
    /// `width * height` cells, row-major starting at `info.origin`.
    #[serde(serialize_with = "serialize_int8_sequence")]
    pub data: Vec<i8>,
}

ros_message!(
    OccupancyGrid,
    "nav_msgs",
    "OccupancyGrid",
    "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7"
);

// ---------------------------------------------------------------------------------------------
// diagnostic_msgs

/// A key and its value, both text.
///
/// [diagnostic_msgs/msg/KeyValue](https://github.com/ros2/common_interfaces/blob/kilted/diagnostic_msgs/msg/KeyValue.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyValue {
    /// The key.
    pub key: String,
    /// The value, as text.
    pub value: String,
}

ros_message!(
    KeyValue,
    "diagnostic_msgs",
    "KeyValue",
    "RIHS01_d68081eaa540288c5440753baecef0c4e16e81a5f78ad68902ded5100413bb42"
);

/// The state of one component.
///
/// [diagnostic_msgs/msg/DiagnosticStatus](https://github.com/ros2/common_interfaces/blob/kilted/diagnostic_msgs/msg/DiagnosticStatus.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// One of [`Self::OK`], [`Self::WARN`], [`Self::ERROR`], [`Self::STALE`] (a `byte`).
    pub level: u8,
    /// The component's name, e.g. `probmap/association`.
    pub name: String,
    /// A short human-readable description of the state.
    pub message: String,
    /// The hardware the component runs on, if any.
    pub hardware_id: String,
    /// Named values, as text.
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    /// Level: all is well.
    pub const OK: u8 = 0;
    /// Level: something may be wrong.
    pub const WARN: u8 = 1;
    /// Level: something is wrong.
    pub const ERROR: u8 = 2;
    /// Level: no recent data.
    pub const STALE: u8 = 3;
}

ros_message!(
    DiagnosticStatus,
    "diagnostic_msgs",
    "DiagnosticStatus",
    "RIHS01_b0e3e692ea2d54a8af2f4ef1930e81556a2db55216b771f8a7d2724ed47bf0e4"
);

/// Stamped statuses of several components.
///
/// [diagnostic_msgs/msg/DiagnosticArray](https://github.com/ros2/common_interfaces/blob/kilted/diagnostic_msgs/msg/DiagnosticArray.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    /// Stamp of the report.
    pub header: Header,
    /// One status per component.
    pub status: Vec<DiagnosticStatus>,
}

ros_message!(
    DiagnosticArray,
    "diagnostic_msgs",
    "DiagnosticArray",
    "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e"
);

// ---------------------------------------------------------------------------------------------
// sensor_msgs (only what Marker embeds)

/// A compressed image; embedded in [`Marker`] as its texture (empty when unused).
///
/// [sensor_msgs/msg/CompressedImage](https://github.com/ros2/common_interfaces/blob/kilted/sensor_msgs/msg/CompressedImage.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Stamp and frame of the image.
    pub header: Header,
    /// Encoding, e.g. `png`.
    pub format: String,
    /// The compressed bytes.
    pub data: Vec<u8>,
}

ros_message!(
    CompressedImage,
    "sensor_msgs",
    "CompressedImage",
    "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a"
);

// ---------------------------------------------------------------------------------------------
// visualization_msgs

/// A texture coordinate of a Marker vertex.
///
/// [visualization_msgs/msg/UVCoordinate](https://github.com/ros2/common_interfaces/blob/kilted/visualization_msgs/msg/UVCoordinate.msg)
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UVCoordinate {
    /// u in `[0, 1]`.
    pub u: f32,
    /// v in `[0, 1]`.
    pub v: f32,
}

ros_message!(
    UVCoordinate,
    "visualization_msgs",
    "UVCoordinate",
    "RIHS01_f27f7ed21fe360c6066944f856b801a0c0d1e94e815b6886444b42d90b196a26"
);

/// A mesh file sent inline with a Marker (empty when unused).
///
/// [visualization_msgs/msg/MeshFile](https://github.com/ros2/common_interfaces/blob/kilted/visualization_msgs/msg/MeshFile.msg)
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MeshFile {
    /// The file's name; its extension tells the format.
    pub filename: String,
    /// The file's bytes.
    pub data: Vec<u8>,
}

ros_message!(
    MeshFile,
    "visualization_msgs",
    "MeshFile",
    "RIHS01_7710ece15a148fb7c9b546364cfb215bb06098087bd6394fe5b73a493508f8c4"
);

/// A shape for RViz / Foxglove: arrow, sphere, line strip, text, ...
///
/// [visualization_msgs/msg/Marker](https://github.com/ros2/common_interfaces/blob/kilted/visualization_msgs/msg/Marker.msg)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// Stamp and frame of the pose.
    pub header: Header,
    /// Namespace: (`ns`, `id`) identifies a marker for MODIFY / DELETE.
    pub ns: String,
    /// Identifier within `ns`.
    pub id: i32,
    /// Shape: one of the type constants ([`Self::ARROW`], ...).
    #[serde(rename = "type")]
    pub type_: i32,
    /// One of [`Self::ADD`] (= MODIFY), [`Self::DELETE`], [`Self::DELETEALL`].
    pub action: i32,
    /// Pose of the shape in the header frame.
    pub pose: Pose,
    /// Size (m) along the shape's axes; the meaning depends on `type_`.
    pub scale: Vector3,
    /// Colour, unless `colors` is given per point.
    pub color: ColorRGBA,
    /// How long the marker lives; zero is forever.
    pub lifetime: Duration,
    /// Whether the marker moves with its frame over time.
    pub frame_locked: bool,
    /// Vertices of lists and strips (m).
    pub points: Vec<Point>,
    /// Per-point colours, same length as `points` or empty.
    pub colors: Vec<ColorRGBA>,
    /// URI of a texture (`TRIANGLE_LIST`), empty if none.
    pub texture_resource: String,
    /// Inline texture image, empty if none.
    pub texture: CompressedImage,
    /// Texture coordinates per point, empty if none.
    pub uv_coordinates: Vec<UVCoordinate>,
    /// Text of `TEXT_VIEW_FACING`.
    pub text: String,
    /// URI of the mesh of `MESH_RESOURCE`.
    pub mesh_resource: String,
    /// Inline mesh, empty if none.
    pub mesh_file: MeshFile,
    /// Whether a mesh uses its own materials instead of `color`.
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    /// Type: arrow along +x of `pose`, `scale` = (length, width, height).
    pub const ARROW: i32 = 0;
    /// Type: box.
    pub const CUBE: i32 = 1;
    /// Type: ellipsoid, `scale` = diameters.
    pub const SPHERE: i32 = 2;
    /// Type: cylinder along z.
    pub const CYLINDER: i32 = 3;
    /// Type: connected line through `points`, `scale.x` = width.
    pub const LINE_STRIP: i32 = 4;
    /// Type: a line per pair of `points`.
    pub const LINE_LIST: i32 = 5;
    /// Type: a box at each point.
    pub const CUBE_LIST: i32 = 6;
    /// Type: a sphere at each point.
    pub const SPHERE_LIST: i32 = 7;
    /// Type: a square point at each point.
    pub const POINTS: i32 = 8;
    /// Type: `text` facing the camera, `scale.z` = letter height.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// Type: the mesh at `mesh_resource`.
    pub const MESH_RESOURCE: i32 = 10;
    /// Type: triangles, three `points` each.
    pub const TRIANGLE_LIST: i32 = 11;
    /// Type: arrows through `points`.
    pub const ARROW_STRIP: i32 = 12;
    /// Action: add or replace the marker (ns, id).
    pub const ADD: i32 = 0;
    /// Action: same as ADD.
    pub const MODIFY: i32 = 0;
    /// Action: remove the marker (ns, id).
    pub const DELETE: i32 = 2;
    /// Action: remove every marker of this display (of `ns`, if given).
    pub const DELETEALL: i32 = 3;
}

ros_message!(
    Marker,
    "visualization_msgs",
    "Marker",
    "RIHS01_45b13ccf791f225962bf74e746f9644518855d783a6f42ba0cc14fde2b4f3ce0"
);

/// Markers shown together.
///
/// [visualization_msgs/msg/MarkerArray](https://github.com/ros2/common_interfaces/blob/kilted/visualization_msgs/msg/MarkerArray.msg)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    /// The markers, applied in order.
    pub markers: Vec<Marker>,
}

ros_message!(
    MarkerArray,
    "visualization_msgs",
    "MarkerArray",
    "RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf"
);

// ---------------------------------------------------------------------------------------------
// rosgraph_msgs

/// The simulation time, published on `/clock` when `use_sim_time` is true.
///
/// [rosgraph_msgs/msg/Clock](https://github.com/ros2/rcl_interfaces/blob/kilted/rosgraph_msgs/msg/Clock.msg)
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Clock {
    /// The current simulation time.
    pub clock: Time,
}

ros_message!(
    Clock,
    "rosgraph_msgs",
    "Clock",
    "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564"
);

// ---------------------------------------------------------------------------------------------
// Large sequences in blocks
//
// The CDR serializer (cdr-encoding, which RustDDS and so every publisher of ros2-client uses)
// writes a sequence one element at a time: an alignment check and a write call per cell, which
// for the 32 beliefs of a 400 x 400 field costs more than filling them. The two writers below
// give it the same bytes in a few large writes. `tests/cdr_roundtrip.rs` checks them against
// the element-by-element encoding for every alignment.

/// Writes an `int8[]` as one block.
///
/// CDR encodes an octet sequence and serde's byte string alike: a `u32` element count aligned
/// to 4, then one byte per element with no padding; `serialize_bytes` writes the bytes with one
/// copy. (Deserialising reads it back as the plain sequence it is.)
fn serialize_int8_sequence<S: Serializer>(data: &[i8], serializer: S) -> Result<S::Ok, S::Error> {
    // SAFETY: i8 and u8 have the same size and alignment, and every bit pattern is valid for both.
    let bytes = unsafe { std::slice::from_raw_parts(data.as_ptr().cast::<u8>(), data.len()) };
    serializer.serialize_bytes(bytes)
}

/// A `float32[]` whose element count starts at body offset `count_at`, written four floats per
/// `u128` where that is aligned.
///
/// serde has no block write without a length prefix, and `serialize_bytes` would write the byte
/// count, not the element count. So the sequence is a tuple (CDR writes no prefix for those) of
/// its `u32` count, single floats up to the first 16-byte boundary, then `u128`s of four floats
/// (CDR aligns a `u128` to 16, so none of them gets padding), then the last floats singly. A
/// `u128` holds its floats' bits little-endian first, so it is their bytes only in CDR little
/// endian, which is what DDS publishers and [`to_cdr`] write. `count_at` must be exact: an
/// aligned `u128` would get padding anywhere else.
struct Float32Sequence<'a> {
    data: &'a [f32],
    count_at: usize,
}

impl Serialize for Float32Sequence<'_> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        // The count is aligned to 4 and so is every float after it.
        let first = self.count_at.next_multiple_of(4) + 4;
        let singles = ((first.next_multiple_of(16) - first) / 4).min(self.data.len());
        let (head, rest) = self.data.split_at(singles);
        let (blocks, tail) = rest.split_at(rest.len() / 4 * 4);
        let count = u32::try_from(self.data.len()).map_err(serde::ser::Error::custom)?;
        let mut seq = serializer.serialize_tuple(1 + head.len() + blocks.len() / 4 + tail.len())?;
        seq.serialize_element(&count)?;
        for x in head {
            seq.serialize_element(x)?;
        }
        for block in blocks.chunks_exact(4) {
            let bits = block
                .iter()
                .rev()
                .fold(0u128, |acc, x| (acc << 32) | u128::from(x.to_bits()));
            seq.serialize_element(&bits)?;
        }
        for x in tail {
            seq.serialize_element(x)?;
        }
        seq.end()
    }
}

impl Serialize for Float32MultiArray {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        // The message starts at body offset 0, so `data` starts where the layout's own CDR
        // encoding ends; measured by encoding it, not by re-deriving CDR's rules.
        let mut layout_len = ByteCount(0);
        to_writer_with_rep_id(
            &mut layout_len,
            &self.layout,
            RepresentationIdentifier::CDR_LE,
        )
        .map_err(serde::ser::Error::custom)?;
        let mut msg = serializer.serialize_struct("Float32MultiArray", 2)?;
        msg.serialize_field("layout", &self.layout)?;
        msg.serialize_field(
            "data",
            &Float32Sequence {
                data: &self.data,
                count_at: layout_len.0,
            },
        )?;
        msg.end()
    }
}

/// An `io::Write` that only counts the bytes written to it.
struct ByteCount(usize);

impl std::io::Write for ByteCount {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0 += buf.len();
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// CDR bytes

/// A message that could not be encoded or decoded as CDR.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    /// Fewer than the 4 bytes of the encapsulation header.
    #[error("CDR payload of {len} bytes is shorter than its 4-byte encapsulation header")]
    Truncated {
        /// Length of the payload (bytes).
        len: usize,
    },
    /// An encapsulation other than plain CDR (little or big endian).
    #[error("Unsupported CDR encapsulation {0:02x?}")]
    Encapsulation([u8; 2]),
    /// The serde (de)serializer failed: wrong type, truncated data, bad UTF-8, ...
    #[error("CDR {what} failed: {message}")]
    Serde {
        /// `encoding` or `decoding`.
        what: &'static str,
        /// The underlying message.
        message: String,
    },
}

/// Encodes `msg` as DDS sends it: encapsulation header `00 01 00 00` (CDR, little endian), then
/// the CDR body with alignment counted from the body's start.
pub fn to_cdr<M: Serialize>(msg: &M) -> Result<Vec<u8>, CdrError> {
    let rep = RepresentationIdentifier::CDR_LE;
    let mut bytes = Vec::with_capacity(64);
    bytes.extend_from_slice(&rep.to_bytes());
    bytes.extend_from_slice(&[0, 0]); // options: unused
    to_writer_with_rep_id(&mut bytes, msg, rep).map_err(|e| CdrError::Serde {
        what: "encoding",
        message: e.to_string(),
    })?;
    Ok(bytes)
}

/// Decodes a DDS payload (encapsulation header, then CDR little or big endian) into `M`.
///
/// Trailing bytes after the message (the up-to-3 padding bytes DDS writers append) are ignored.
pub fn from_cdr<M: DeserializeOwned>(bytes: &[u8]) -> Result<M, CdrError> {
    if bytes.len() < 4 {
        return Err(CdrError::Truncated { len: bytes.len() });
    }
    let id = [bytes[0], bytes[1]];
    let rep = RepresentationIdentifier::from_bytes(&id).map_err(|_| CdrError::Encapsulation(id))?;
    if rep != RepresentationIdentifier::CDR_LE && rep != RepresentationIdentifier::CDR_BE {
        return Err(CdrError::Encapsulation(id));
    }
    deserialize_from_cdr_with_rep_id::<M>(&bytes[4..], rep)
        .map(|(m, _)| m)
        .map_err(|e| CdrError::Serde {
            what: "decoding",
            message: e.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A Header with stamp 1.5 s and frame "map" encodes byte for byte as the CDR spec says:
    /// i32 sec, u32 nanosec, u32 length 4 ("map" + NUL), the bytes.
    #[test]
    fn header_encodes_as_cdr_by_hand() {
        let h = Header {
            stamp: Time {
                sec: 1,
                nanosec: 500_000_000,
            },
            frame_id: "map".into(),
        };
        let bytes = to_cdr(&h).unwrap();
        let mut want = vec![0, 1, 0, 0];
        want.extend_from_slice(&1i32.to_le_bytes());
        want.extend_from_slice(&500_000_000u32.to_le_bytes());
        want.extend_from_slice(&4u32.to_le_bytes());
        want.extend_from_slice(b"map\0");
        assert_eq!(bytes, want);
        assert_eq!(from_cdr::<Header>(&bytes).unwrap(), h);
    }

    /// After a 1-byte string ("" = length 1, NUL) a float64 is padded to offset 8 of the body.
    #[test]
    fn float64_after_short_string_is_aligned_to_8() {
        let p = PoseStamped::default();
        let bytes = to_cdr(&p).unwrap();
        // body: sec(4) nanosec(4) len(4) NUL(1) pad(3) -> position.x at body offset 16.
        assert_eq!(&bytes[4 + 12..4 + 13], &[0]);
        assert_eq!(bytes.len(), 4 + 16 + 7 * 8);
        // The identity quaternion's w is the last float64.
        assert_eq!(&bytes[bytes.len() - 8..], &1.0f64.to_le_bytes());
    }

    #[test]
    fn time_splits_negative_nanos_with_nonnegative_nanosec() {
        let t = Time::from_nanos(-1);
        assert_eq!((t.sec, t.nanosec), (-1, 999_999_999));
        assert_eq!(t.to_nanos(), -1);
        assert_eq!(
            Time::from_secs_f64(2.25),
            Time {
                sec: 2,
                nanosec: 250_000_000
            }
        );
    }

    #[test]
    fn yaw_round_trips_through_quaternion_including_pi() {
        for yaw in [
            0.0,
            0.3,
            -2.0,
            std::f64::consts::PI,
            -std::f64::consts::FRAC_PI_2,
        ] {
            let q = Quaternion::from_yaw(yaw);
            let back = q.yaw();
            let d = (back - yaw + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
                - std::f64::consts::PI;
            assert!(d.abs() < 1e-12, "yaw {yaw} came back as {back}");
        }
    }

    #[test]
    fn bad_encapsulation_and_short_payload_are_typed_errors() {
        assert!(matches!(
            from_cdr::<Time>(&[0, 1]),
            Err(CdrError::Truncated { len: 2 })
        ));
        assert!(matches!(
            from_cdr::<Time>(&[0, 0x0a, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]),
            Err(CdrError::Encapsulation(_))
        ));
    }
}
