//! visualization_msgs: markers for RViz / Foxglove.

use ros2_client::Message;
use serde::{Deserialize, Serialize};

use super::{ColorRGBA, CompressedImage, Duration, Header, Point, Pose, RosMessage, Vector3};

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
