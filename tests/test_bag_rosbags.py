"""Our rosbag2 bag writer and reader (`src/ros/bag/`) against rosbags, both directions.

Test idea: a bag probmap writes is right only if an independent rosbag2 implementation reads
it as a recorded run, and probmap's reader is right only if it reads what that implementation
writes. rosbags is that implementation (the harness records and reads with it). No DDS: the
bags are files.

1. The schema texts probmap stores (`src/ros/bag/definitions/`) are the ones rosbags generates
   from its Kilted typestore.
2. Rust writes the same messages as a bag directory and as a lone `.mcap` file
   (`tests/bag_rosbags.rs`, `write_bags_for_rosbags`); rosbags' AnyReader, with no typestore
   but the bag's own definitions (and, for the directory, their type hashes checked), reads
   topics, types, counts, QoS, custom data, log times, and every message decodes to the values
   the Rust side computed from the same formulas (`sample` there, `expected_fields` here).
3. rosbags writes bags as the harness does (`harness.testing`: the hand bag, a short toy run),
   one with zstd chunks, one lone `.mcap` file, one sqlite3 bag; the Rust side
   (`read_bags_from_rosbags`) reads each and compares topics and every message's topic, log
   time and bytes with what rosbags read, and refuses the sqlite3 bag with a typed error.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from harness import bag as harness_bag
from harness.testing import write_hand_bag, write_toy_run
from rust_side import ROOT, run_rust_test

TS = get_typestore(Stores.ROS2_KILTED)
DEFINITIONS = ROOT / "src/ros/bag/definitions"
N = 5
TOPICS = {
    "/pose": "geometry_msgs/msg/PoseStamped",
    "/probability_map": "nav_msgs/msg/OccupancyGrid",
    "/probability_map_raw": "std_msgs/msg/Float32MultiArray",
    "/association": "diagnostic_msgs/msg/DiagnosticArray",
    "/obstacles": "visualization_msgs/msg/MarkerArray",
    "/clock": "rosgraph_msgs/msg/Clock",
}


def test_stored_definitions_are_rosbags_own():
    files = sorted(DEFINITIONS.glob("*/*.msg"))
    assert len(files) == 7
    for f in files:
        msgtype = f"{f.parent.name}/msg/{f.stem}"
        assert f.read_text() == TS.generate_msgdef(msgtype, ros_version=2)[0], msgtype


@pytest.fixture(scope="module")
def rust_bags(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rust_bags")
    run_rust_test(["--test", "bag_rosbags"], "write_bags_for_rosbags", {"PROBMAP_BAG_OUT": str(out)})
    return out


def stamp_of(k: int) -> tuple[int, int]:
    return 10 + k, 250_000_000


def check_header(header, k: int) -> None:
    assert (header.stamp.sec, header.stamp.nanosec) == stamp_of(k)
    assert header.frame_id == "map"


def check_message(topic: str, msg, k: int) -> None:
    """The k-th message of `topic`, against the formulas of `sample` in tests/bag_rosbags.rs."""
    if topic == "/pose":
        check_header(msg.header, k)
        p, q = msg.pose.position, msg.pose.orientation
        assert (p.x, p.y, p.z) == (k * 0.5, -float(k), 0.25)
        yaw = 0.1 * k
        assert math.isclose(q.z, math.sin(yaw / 2), abs_tol=1e-15)
        assert math.isclose(q.w, math.cos(yaw / 2), abs_tol=1e-15)
        assert (q.x, q.y) == (0.0, 0.0)
    elif topic == "/probability_map":
        check_header(msg.header, k)
        info = msg.info
        assert (info.map_load_time.sec, info.map_load_time.nanosec) == stamp_of(k)
        assert (info.resolution, info.width, info.height) == (0.5, 3, 2)
        assert (info.origin.position.x, info.origin.position.y) == (-1.5, 2.0)
        assert info.origin.orientation.w == 1.0
        assert msg.data.tolist() == [k, -1, 100, 0, 50, k]
    elif topic == "/probability_map_raw":
        dims = [(d.label, d.size, d.stride) for d in msg.layout.dim]
        assert dims == [("row", 2, 6), ("col", 3, 3)]
        assert msg.layout.data_offset == 0
        want = np.float32(k) * np.float32(0.1) + np.arange(6, dtype=np.float32) * np.float32(0.25)
        np.testing.assert_array_equal(msg.data, want)
    elif topic == "/association":
        check_header(msg.header, k)
        (status,) = msg.status
        assert (status.level, status.name) == (0, "probmap/association")
        assert status.message == f"matched obstacle {k}"
        assert [(v.key, v.value) for v in status.values] == [("decision", "matched"), ("obstacle", str(k))]
    elif topic == "/obstacles":
        (m,) = msg.markers
        check_header(m.header, k)
        assert (m.ns, m.id, m.type, m.action) == ("probmap", k, 2, 0)
        assert (m.scale.x, m.scale.y, m.scale.z) == (1.0, 1.0, 0.1)
        assert (m.color.r, m.color.g, m.color.b, m.color.a) == (1.0, 0.0, 0.0, 0.5)
    else:
        assert (msg.clock.sec, msg.clock.nanosec) == stamp_of(k)


@pytest.mark.parametrize("name", ["rust_dir", "rust_file.mcap"])
def test_rosbags_reads_what_probmap_writes(rust_bags, name):
    path = rust_bags / name
    # No default typestore: the bag's own definitions must describe every type.
    with AnyReader([path]) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype for t, c in conns.items()} == TOPICS
        assert {t: c.msgcount for t, c in conns.items()} == dict.fromkeys(TOPICS, N)
        latched = conns["/probability_map"].ext.offered_qos_profiles[0]
        assert latched.durability == QosDurability.TRANSIENT_LOCAL
        assert latched.reliability == QosReliability.RELIABLE
        assert latched.depth == 1
        clock = conns["/clock"].ext.offered_qos_profiles[0]
        assert (clock.reliability, clock.depth) == (QosReliability.BEST_EFFORT, 10)
        assert conns["/association"].ext.offered_qos_profiles[0].depth == 50
        times = []
        order = list(TOPICS)
        for conn, t, raw in reader.messages():
            k = (t - 10_250_000_000) // 1_000_000_000
            assert t == 10_250_000_000 + k * 1_000_000_000 + order.index(conn.topic) * 1000
            check_message(conn.topic, reader.deserialize(raw, conn.msgtype), k)
            times.append(t)
        assert len(times) == N * len(TOPICS)
        assert times == sorted(times)
    if path.is_dir():
        for conn in conns.values():
            assert conn.digest == TS.hash_rihs01(conn.msgtype)
        custom = harness_bag.custom_data(path)
        assert custom == {"harness.start_time": "10.25", "probmap.json": "{\"a\": [1, 2], \"b\": 'x'}"}
        counts: dict[str, int] = {}
        for topic, _, _ in harness_bag.messages(path):
            counts[topic] = counts.get(topic, 0) + 1
        assert counts == dict.fromkeys(TOPICS, N)


def write_expected(bag: Path, expected: Path) -> None:
    """What rosbags reads in `bag`, in the line format `read_bags_from_rosbags` parses."""
    lines = []
    with AnyReader([bag], default_typestore=TS) as reader:
        for c in reader.connections:
            lines.append(f"topic {c.topic} {c.msgtype} {c.msgcount} {c.digest or ''}".rstrip())
        for conn, t, raw in reader.messages():
            lines.append(f"message {conn.topic} {t} {bytes(raw).hex()}")
    expected.write_text("\n".join(lines) + "\n")


def write_zstd_copy(src: Path, dst: Path) -> None:
    """`src` rewritten by rosbags with zstd-compressed chunks (CompressionMode.STORAGE)."""
    writer = Writer(dst, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    with AnyReader([src], default_typestore=TS) as reader:
        conns = {
            c.id: writer.add_connection(c.topic, c.msgtype, typestore=TS, offered_qos_profiles=c.ext.offered_qos_profiles)
            for c in reader.connections
        }
        for conn, t, raw in reader.messages():
            writer.write(conns[conn.id], t, raw)
    writer.close()


def test_probmap_reads_what_rosbags_writes(tmp_path):
    write_hand_bag(tmp_path / "hand", "mcap")
    write_toy_run(tmp_path / "toy", duration=3.0)
    write_zstd_copy(tmp_path / "toy", tmp_path / "toy_zstd")
    assert b"zstd" in (tmp_path / "toy_zstd" / "toy_zstd.mcap").read_bytes()
    shutil.copy(tmp_path / "hand" / "hand.mcap", tmp_path / "lone.mcap")
    for name in ["hand", "toy", "toy_zstd", "lone.mcap"]:
        write_expected(tmp_path / name, tmp_path / f"{name}.expected")
    write_hand_bag(tmp_path / "sqlite", "sqlite3")
    (tmp_path / "sqlite.expected").write_text("unsupported\n")
    run_rust_test(["--test", "bag_rosbags"], "read_bags_from_rosbags", {"PROBMAP_BAG_IN": str(tmp_path)})
