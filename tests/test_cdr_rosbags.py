"""Our message structs against rosbags' CDR implementation, both directions.

Test idea: probmap's wire structs (`src/ros/msg/`) are right only if an independent CDR
implementation generated from the ROS 2 Kilted definitions agrees with them. rosbags is that
implementation. The samples are written out twice from literal values, in `tests/cdr_roundtrip.rs`
and below, with awkward values (empty strings and sequences, odd lengths that force padding,
NaN, infinities, -0.0, a subnormal, extreme integers, non-ASCII text).

1. Rust writes each sample as DDS sends it; rosbags' `deserialize_cdr` decodes it and every
   field is compared with the sample here, walking rosbags' own field definitions (so a field we
   forgot or misplaced shows up by name), floats bit for bit at their declared width.
2. rosbags' `serialize_cdr` writes the samples here; the Rust side decodes them and compares
   with its samples. Both encoders also produce the same bytes.
3. The REP-2016 type hashes our structs carry equal the installed Kilted definitions' (for a
   package the wheels do not install, tf2_msgs, rosbags' hash of its Kilted definition, once
   rosbags' hasher has matched every installed one).
"""

import json
import math
import os
import struct
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Nodetype

from rust_side import run_rust_test

TS = get_typestore(Stores.ROS2_KILTED)
T = TS.types


def time(sec, nanosec):
    return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def header(sec, nanosec, frame):
    return T["std_msgs/msg/Header"](stamp=time(sec, nanosec), frame_id=frame)


def pose(x, y, z, q):
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z),
        orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
    )


def color(r, g, b, a):
    return T["std_msgs/msg/ColorRGBA"](r=r, g=g, b=b, a=a)


def point(x, y, z):
    return T["geometry_msgs/msg/Point"](x=x, y=y, z=z)


def vector3(x, y, z):
    return T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)


INF = math.inf
NAN = math.nan
F64_MAX = 1.7976931348623157e308
F64_MIN_POSITIVE = 2.2250738585072014e-308
F32_MAX = float(np.finfo(np.float32).max)
F32_SMALLEST_SUBNORMAL = float(np.frombuffer(struct.pack("<I", 1), "<f4")[0])
I32_MAX = 2**31 - 1

MARKER = T["visualization_msgs/msg/Marker"]


def transform_stamped(hdr, child, t, q):
    return T["geometry_msgs/msg/TransformStamped"](
        header=hdr, child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=vector3(*t),
            rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))


def pose_covariance():
    """36 distinct entries with NaN, -0.0, an infinity, the smallest subnormal and F64_MAX."""
    c = [i * 0.125 - 2.0 for i in range(36)]
    c[0], c[7], c[14], c[21], c[35] = NAN, -0.0, INF, 5e-324, F64_MAX
    return np.array(c, np.float64)


def odometry():
    return T["nav_msgs/msg/Odometry"](
        header=header(42, 7, "odom"), child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](
            pose=pose(3.0, -4.5, 0.25, [0.0, 0.0, -0.6, 0.8]), covariance=pose_covariance()),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=vector3(0.5, -0.0, NAN),
                                               angular=vector3(0.0, 0.0, -1.25)),
            covariance=np.array([float(i * i) for i in range(36)], np.float64)))


def path():
    stamped = T["geometry_msgs/msg/PoseStamped"]
    return T["nav_msgs/msg/Path"](header=header(3, 4, "map"), poses=[
        stamped(header=header(3, 4, "map"), pose=pose(0.0, 0.0, 0.0, [0.0, 0.0, 0.0, 1.0])),
        stamped(header=header(3, 5, "a"), pose=pose(1.5, 2.5, -0.0, [0.0, 0.0, 1.0, 0.0])),
        stamped(header=header(-1, 999_999_999, "base_link"),
                pose=pose(-30.0, 20.0, 1e-300, [0.5, 0.5, 0.5, 0.5])),
    ])


def marker(**fields):
    """A Marker with rclpy's defaults for every field not given."""
    empty_image = T["sensor_msgs/msg/CompressedImage"](
        header=header(0, 0, ""), format="", data=np.array([], np.uint8))
    base = dict(
        header=header(0, 0, ""), ns="", id=0, type=0, action=0,
        pose=pose(0.0, 0.0, 0.0, [0.0, 0.0, 0.0, 1.0]), scale=vector3(0.0, 0.0, 0.0),
        color=color(0.0, 0.0, 0.0, 0.0), lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
        frame_locked=False, points=[], colors=[], texture_resource="", texture=empty_image,
        uv_coordinates=[], text="", mesh_resource="",
        mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.array([], np.uint8)),
        mesh_use_embedded_materials=False,
    )
    base.update(fields)
    return MARKER(**base)


def samples():
    """The same samples as tests/cdr_roundtrip.rs, stem -> (ROS type, message)."""
    dim = T["std_msgs/msg/MultiArrayDimension"]
    kv = T["diagnostic_msgs/msg/KeyValue"]
    status = T["diagnostic_msgs/msg/DiagnosticStatus"]
    return {
        "pose_stamped": ("geometry_msgs/msg/PoseStamped", T["geometry_msgs/msg/PoseStamped"](
            header=header(1_700_000_000, 999_999_999, "map"),
            pose=pose(1.5, -2.25, 1e-300, [0.0, 0.0, 0.479425538604203, 0.8775825618903728]))),
        "pose_array": ("geometry_msgs/msg/PoseArray", T["geometry_msgs/msg/PoseArray"](
            header=header(-5, 1, "base_link"),
            poses=[
                pose(NAN, INF, -0.0, [0.0, 0.0, 0.0, 1.0]),
                pose(F64_MAX, F64_MIN_POSITIVE, -INF, [0.5, -0.5, 0.5, -0.5]),
                pose(29.5, 19.5, 0.0, [0.0, 0.0, 1.0, 0.0]),
            ])),
        "pose_array_empty": ("geometry_msgs/msg/PoseArray", T["geometry_msgs/msg/PoseArray"](
            header=header(0, 0, ""), poses=[])),
        "occupancy_grid": ("nav_msgs/msg/OccupancyGrid", T["nav_msgs/msg/OccupancyGrid"](
            header=header(42, 500_000_000, "карта"),
            info=T["nav_msgs/msg/MapMetaData"](
                map_load_time=time(I32_MAX, 0), resolution=0.1, width=5, height=3,
                origin=pose(-30.0, -20.0, 0.0, [0.0, 0.0, 0.0, 1.0])),
            data=np.array([-1, 0, 1, 50, 99, 100, 127, -128, 0, 0, 3, 4, 5, 6, 7], np.int8))),
        "float32_multi_array": ("std_msgs/msg/Float32MultiArray", T["std_msgs/msg/Float32MultiArray"](
            layout=T["std_msgs/msg/MultiArrayLayout"](
                dim=[dim(label="obstacle", size=2, stride=6), dim(label="row", size=1, stride=3),
                     dim(label="", size=3, stride=1)],
                data_offset=0),
            data=np.array([0.0, -0.0, NAN, INF, F32_SMALLEST_SUBNORMAL, F32_MAX], np.float32))),
        "float32_multi_array_blocks": ("std_msgs/msg/Float32MultiArray", T["std_msgs/msg/Float32MultiArray"](
            layout=T["std_msgs/msg/MultiArrayLayout"](
                dim=[dim(label="ab", size=23, stride=1)], data_offset=0),
            data=np.array([i * 0.375 - 4.0 for i in range(23)], np.float32))),
        "diagnostic_array": ("diagnostic_msgs/msg/DiagnosticArray", T["diagnostic_msgs/msg/DiagnosticArray"](
            header=header(3, 7, "map"),
            status=[
                status(level=1, name="probmap/association", message="forced onto obstacle 3",
                       hardware_id="", values=[
                           kv(key="p_error", value="1.234567890e-01"),
                           kv(key="σ_xy", value="0.5 m ± 0.1 — ok"),
                           kv(key="", value=""),
                       ]),
                status(level=3, name="x", message="", hardware_id="hw", values=[]),
            ])),
        "marker_array": ("visualization_msgs/msg/MarkerArray", T["visualization_msgs/msg/MarkerArray"](
            markers=[
                marker(header=header(1, 0, "map"), action=MARKER.DELETEALL),
                marker(
                    header=header(1, 2, "map"), ns="ellipse", id=-7, type=MARKER.LINE_STRIP,
                    action=MARKER.ADD, scale=vector3(0.05, 0.0, 0.0), color=color(1.0, 0.5, 0.25, 0.75),
                    lifetime=T["builtin_interfaces/msg/Duration"](sec=1, nanosec=500),
                    frame_locked=True,
                    points=[point(1.0, 2.0, 3.0), point(-1.0, NAN, 0.0), point(0.0, 0.0, 1e9)],
                    colors=[color(0.0, 0.0, 0.0, 1.0), color(NAN, 0.1, 0.2, 0.3), color(1.0, 1.0, 1.0, 0.0)],
                    texture_resource="package://probmap/t.png",
                    texture=T["sensor_msgs/msg/CompressedImage"](
                        header=header(9, 9, "cam"), format="png",
                        data=np.array([0x89, ord("P"), ord("N")], np.uint8)),
                    uv_coordinates=[T["visualization_msgs/msg/UVCoordinate"](u=0.5, v=-0.25)],
                    text="id 5 — ид", mesh_resource="",
                    mesh_file=T["visualization_msgs/msg/MeshFile"](
                        filename="a.stl", data=np.array([1, 2, 3, 4, 5], np.uint8)),
                    mesh_use_embedded_materials=True),
                marker(header=header(1, 2, "map"), ns="label", id=I32_MAX,
                       type=MARKER.TEXT_VIEW_FACING, scale=vector3(0.0, 0.0, 1.0), text="1"),
            ])),
        "marker_array_empty": ("visualization_msgs/msg/MarkerArray",
                               T["visualization_msgs/msg/MarkerArray"](markers=[])),
        "clock": ("rosgraph_msgs/msg/Clock", T["rosgraph_msgs/msg/Clock"](clock=time(12, 345_678_901))),
        "tf_message": ("tf2_msgs/msg/TFMessage", T["tf2_msgs/msg/TFMessage"](transforms=[
            transform_stamped(header(1_700_000_000, 1, "map"), "odom", [1.5, -2.25, 0.0],
                              [0.0, 0.0, 0.479425538604203, 0.8775825618903728]),
            transform_stamped(header(1_700_000_000, 999_999_999, "odom"), "base_link",
                              [NAN, INF, -0.0], [0.0, 0.0, 0.0, 1.0]),
            transform_stamped(header(-5, 0, "base_link"), "камера_optical",
                              [F64_MAX, F64_MIN_POSITIVE, -INF], [0.5, -0.5, 0.5, -0.5]),
            transform_stamped(header(0, 0, ""), "", [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]),
        ])),
        "tf_message_empty": ("tf2_msgs/msg/TFMessage", T["tf2_msgs/msg/TFMessage"](transforms=[])),
        "odometry": ("nav_msgs/msg/Odometry", odometry()),
        "path": ("nav_msgs/msg/Path", path()),
        "path_empty": ("nav_msgs/msg/Path", T["nav_msgs/msg/Path"](header=header(0, 0, ""), poses=[])),
    }


FLOAT_FORMATS = {"float32": "<f", "float64": "<d"}


def assert_scalar(kind, got, want, path):
    if kind in FLOAT_FORMATS:
        # Bit for bit at the declared width (the expected value rounded as the wire rounds it),
        # with any NaN equal to any NaN.
        fmt = FLOAT_FORMATS[kind]
        g = struct.unpack(fmt, struct.pack(fmt, float(got)))[0]
        w = struct.unpack(fmt, struct.pack(fmt, float(want)))[0]
        if math.isnan(w):
            assert math.isnan(g), f"{path}: {g} is not NaN"
        else:
            assert struct.pack(fmt, g) == struct.pack(fmt, w), f"{path}: {g!r} != {w!r}"
    else:
        assert got == want, f"{path}: {got!r} != {want!r}"
        assert type(got) is type(want) or isinstance(got, (int, np.integer)), f"{path}: type {type(got)}"


def assert_same(msgtype, got, want, path):
    """Compares two rosbags messages field by field along the type's own definition."""
    _, fields = TS.fielddefs[msgtype]
    for name, (nodetype, spec) in fields:
        g, w, here = getattr(got, name), getattr(want, name), f"{path}.{name}"
        if nodetype == Nodetype.BASE:
            assert_scalar(spec[0], g, w, here)
        elif nodetype == Nodetype.NAME:
            assert_same(spec, g, w, here)
        else:
            (elem_nodetype, elem_spec), _bound = spec
            assert len(g) == len(w), f"{here}: {len(g)} elements, want {len(w)}"
            for i, (ge, we) in enumerate(zip(g, w)):
                if elem_nodetype == Nodetype.BASE:
                    assert_scalar(elem_spec[0], ge, we, f"{here}[{i}]")
                else:
                    assert_same(elem_spec, ge, we, f"{here}[{i}]")


@pytest.fixture(scope="module")
def rust_written(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rust_cdr")
    run_rust_test(["--test", "cdr_roundtrip"], "write_samples_for_rosbags", {"PROBMAP_CDR_OUT": str(out)})
    return out


@pytest.mark.parametrize("stem", list(samples()))
def test_rosbags_decodes_what_rust_writes(rust_written, stem):
    msgtype, want = samples()[stem]
    raw = (rust_written / f"{stem}.cdr").read_bytes()
    got = TS.deserialize_cdr(raw, msgtype)
    assert_same(msgtype, got, want, stem)
    # Two independent encoders of one value agree on every byte, padding included.
    assert raw == bytes(TS.serialize_cdr(want, msgtype)), f"{stem}: encodings differ"


def test_rust_decodes_what_rosbags_writes(tmp_path):
    for stem, (msgtype, msg) in samples().items():
        (tmp_path / f"{stem}.cdr").write_bytes(bytes(TS.serialize_cdr(msg, msgtype)))
    run_rust_test(["--test", "cdr_roundtrip"], "read_rosbags_samples", {"PROBMAP_CDR_IN": str(tmp_path)})


def test_type_hashes_match_the_installed_definitions(rust_written, monkeypatch):
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    # The wheels install an ament prefix into the venv; a sourced ROS install sets this itself.
    if not os.environ.get("AMENT_PREFIX_PATH"):
        monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)

    lines = (rust_written / "type_hashes.txt").read_text().split("\n")
    pairs = [line.split() for line in lines if line]
    assert len(pairs) >= 20
    uninstalled = []
    for ros_type, ours in pairs:
        package, _, name = ros_type.split("/")
        try:
            share = Path(get_package_share_directory(package))
        except PackageNotFoundError:
            uninstalled.append((ros_type, ours))
            continue
        hashes = json.loads((share / "msg" / f"{name}.json").read_text())["type_hashes"]
        installed = next(h["hash_string"] for h in hashes if h["type_name"] == ros_type)
        assert ours == installed, f"{ros_type}: ours {ours}, installed {installed}"
        # rosbags' REP-2016 hasher agrees with every installed definition, ...
        assert TS.hash_rihs01(ros_type) == installed, f"{ros_type}: rosbags' hash differs"
    # ... so it stands in for the packages the wheels do not ship (tf2_msgs): hashed from
    # rosbags' Kilted definition of the type.
    assert [t for t, _ in uninstalled] == ["tf2_msgs/msg/TFMessage"], uninstalled
    for ros_type, ours in uninstalled:
        assert ours == TS.hash_rihs01(ros_type), f"{ros_type}: ours {ours}, rosbags {TS.hash_rihs01(ros_type)}"
