"""The recorder: what rclpy publishers send, rosbags reads back, in both storages.

Test idea: publish one message of known, distinctive values on every recorded topic (every
output type of docs/INTERFACE.md with its QoS, the inputs and the truth, /clock and the
simulator's `goal`, `plan` and `mission`) from an rclpy node, record with `harness.recorder` into
MCAP and into sqlite3, then read the bag with rosbags' AnyReader
and compare every field with what was sent. The bag must also describe itself: the Kilted type
hashes of the installed message packages, the publishers' QoS (transient local on the maps).
"""

import json
import math

import numpy as np
import pytest


def _kilted_hash(msgtype: str) -> str:
    """The RIHS01 hash the installed Kilted package declares (its share/PKG/msg/NAME.json)."""
    import sys

    pkg, _, name = msgtype.split("/")
    with open(f"{sys.prefix}/share/{pkg}/msg/{name}.json") as f:
        return json.load(f)["type_hashes"][0]["hash_string"]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_every_recorded_message_reads_back_with_rosbags(ros_node, tmp_path, storage):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Pose, PoseArray, PoseStamped
    from nav_msgs.msg import OccupancyGrid, Path
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float32MultiArray, MultiArrayDimension
    from visualization_msgs.msg import Marker, MarkerArray

    from conftest import wait_for
    from harness.bag import messages
    from harness.recorder import Recorder, default_topics
    from harness.rosutil import EVENTS_QOS, INPUT_QOS, MAP_QOS_PUB, spinning, time_msg

    l = 2
    grid = OccupancyGrid()
    grid.header.stamp, grid.header.frame_id = time_msg(12.25), "map"
    grid.info.resolution, grid.info.width, grid.info.height = 0.5, 3, 2
    grid.info.origin.position.x, grid.info.origin.position.y = -0.75, -0.5
    grid.data = [-1, 0, 5, 50, 100, 7]
    raw_map = Float32MultiArray()
    raw_map.layout.dim = [
        MultiArrayDimension(label="row", size=2, stride=6),
        MultiArrayDimension(label="col", size=3, stride=3),
    ]
    raw_map.data = [0.0, 1e-6, 0.25, 0.5, 1.0, 0.125]
    raw_beliefs = Float32MultiArray()
    raw_beliefs.layout.dim = [
        MultiArrayDimension(label="obstacle", size=2, stride=12),
        MultiArrayDimension(label="row", size=2, stride=6),
        MultiArrayDimension(label="col", size=3, stride=3),
    ]
    raw_beliefs.data = [float(i) / 16 for i in range(12)]
    assoc = DiagnosticArray()
    assoc.header.stamp = time_msg(12.25)
    assoc.status = [
        DiagnosticStatus(
            level=DiagnosticStatus.WARN,
            name="probmap/association",
            message="forced obstacle 2",
            values=[KeyValue(key="decision", value="forced"), KeyValue(key="p_2", value="1.250000000e-04")],
        )
    ]
    markers = MarkerArray()
    marker = Marker(ns="obstacles", id=3, type=Marker.SPHERE, action=Marker.ADD)
    marker.pose.position.x, marker.scale.x, marker.color.a, marker.text = 4.5, 0.7, 0.9, "3"
    markers.markers = [marker]
    health = DiagnosticArray()
    health.status = [
        DiagnosticStatus(
            level=DiagnosticStatus.OK,
            name="probmap",
            message="ok",
            values=[KeyValue(key="scans_applied", value="17")],
        )
    ]
    pose = PoseStamped()
    pose.header.stamp, pose.header.frame_id = time_msg(12.0), "map"
    pose.pose.position.x, pose.pose.orientation.z, pose.pose.orientation.w = (
        -25.0,
        math.sin(0.5),
        math.cos(0.5),
    )
    dets = PoseArray()
    dets.header.stamp, dets.header.frame_id = time_msg(12.0), "base_link"
    dets.poses = [Pose(), Pose()]
    dets.poses[1].position.x, dets.poses[1].position.y = 3.5, -1.25
    truth = PoseArray()
    truth.header.stamp, truth.header.frame_id = time_msg(12.0), "map"
    truth.poses = [Pose(), Pose()]
    truth.poses[0].position.y = 7.0
    labels = DiagnosticArray()
    labels.header.stamp = time_msg(12.0)
    labels.status = [
        DiagnosticStatus(name="harness/detection_truth", values=[KeyValue(key="obstacle", value="2")])
    ]
    clock = Clock(clock=time_msg(12.5))
    goal = PoseStamped()
    goal.header.stamp, goal.header.frame_id = time_msg(1.0), "map"
    goal.pose.position.x, goal.pose.position.y = 25.0, -10.0
    plan = Path()
    plan.header.stamp, plan.header.frame_id = time_msg(12.0), "map"
    plan.poses = [PoseStamped(), PoseStamped()]
    plan.poses[1].header.stamp = time_msg(12.75)
    plan.poses[1].pose.position.x = 6.0
    mission = DiagnosticArray()
    mission.header.stamp = time_msg(12.0)
    mission.status = [DiagnosticStatus(name="harness/mission", values=[KeyValue(key="phase", value="return")])]

    sent = {
        "/probability_map": (OccupancyGrid, grid, MAP_QOS_PUB),
        "/probability_map_raw": (Float32MultiArray, raw_map, MAP_QOS_PUB),
        "/beliefs_raw": (Float32MultiArray, raw_beliefs, MAP_QOS_PUB),
        "/beliefs/obstacle_1": (OccupancyGrid, grid, MAP_QOS_PUB),
        "/beliefs/obstacle_2": (OccupancyGrid, grid, MAP_QOS_PUB),
        "/association": (DiagnosticArray, assoc, EVENTS_QOS),
        "/obstacles": (MarkerArray, markers, EVENTS_QOS),
        "/diagnostics": (DiagnosticArray, health, EVENTS_QOS),
        "/pose": (PoseStamped, pose, INPUT_QOS),
        "/detections": (PoseArray, dets, INPUT_QOS),
        "/ground_truth": (PoseArray, truth, INPUT_QOS),
        "/detections_truth": (DiagnosticArray, labels, INPUT_QOS),
        "/clock": (Clock, clock, INPUT_QOS),
        "/goal": (PoseStamped, goal, MAP_QOS_PUB),
        "/plan": (Path, plan, EVENTS_QOS),
        "/mission": (DiagnosticArray, mission, INPUT_QOS),
    }
    publishers = {topic: ros_node.create_publisher(t, topic, qos) for topic, (t, _, qos) in sent.items()}
    rec_node = rclpy.create_node(f"rec_test_{storage}")
    bag = tmp_path / "bag"
    with Recorder(rec_node, bag, default_topics(l), storage=storage) as rec, spinning(rec_node):
        wait_for(
            lambda: all(n > 0 for n in rec.publisher_counts().values()),
            10,
            "the recorder to match every publisher",
        )
        assert set(rec.counts) == set(sent)
        for topic, (_, msg, _) in sent.items():
            publishers[topic].publish(msg)
        wait_for(lambda: all(n == 1 for n in rec.counts.values()), 10, "one message recorded per topic")
    rec_node.destroy_node()

    got = {topic: msg for topic, _, msg in messages(bag)}
    assert set(got) == set(sent)
    g = got["/probability_map"]
    assert (g.header.stamp.sec, g.header.stamp.nanosec, g.header.frame_id) == (12, 250_000_000, "map")
    assert (g.info.resolution, g.info.width, g.info.height) == (0.5, 3, 2)
    assert (g.info.origin.position.x, g.info.origin.position.y) == (-0.75, -0.5)
    assert list(g.data) == [-1, 0, 5, 50, 100, 7]
    assert list(got["/beliefs/obstacle_2"].data) == [-1, 0, 5, 50, 100, 7]
    r = got["/probability_map_raw"]
    assert [(d.label, d.size, d.stride) for d in r.layout.dim] == [("row", 2, 6), ("col", 3, 3)]
    assert np.array_equal(r.data, np.array(raw_map.data, dtype=np.float32))
    b = got["/beliefs_raw"]
    assert [d.label for d in b.layout.dim] == ["obstacle", "row", "col"]
    assert np.array_equal(b.data, np.arange(12, dtype=np.float32) / 16)
    a = got["/association"].status[0]
    assert (a.level, a.name, a.message) == (
        DiagnosticStatus.WARN[0],
        "probmap/association",
        "forced obstacle 2",
    )
    assert [(kv.key, kv.value) for kv in a.values] == [("decision", "forced"), ("p_2", "1.250000000e-04")]
    m = got["/obstacles"].markers[0]
    assert (m.ns, m.id, m.type, m.pose.position.x, m.text) == ("obstacles", 3, Marker.SPHERE, 4.5, "3")
    assert m.scale.x == pytest.approx(0.7) and m.color.a == pytest.approx(0.9)
    assert got["/diagnostics"].status[0].values[0].value == "17"
    p = got["/pose"]
    assert (p.pose.position.x, p.pose.orientation.z, p.pose.orientation.w) == (
        -25.0,
        math.sin(0.5),
        math.cos(0.5),
    )
    d = got["/detections"]
    assert d.header.frame_id == "base_link" and len(d.poses) == 2
    assert (d.poses[1].position.x, d.poses[1].position.y, d.poses[0].orientation.w) == (3.5, -1.25, 1.0)
    assert got["/ground_truth"].poses[0].position.y == 7.0
    assert got["/detections_truth"].status[0].values[0].value == "2"
    assert (got["/clock"].clock.sec, got["/clock"].clock.nanosec) == (12, 500_000_000)
    assert (got["/goal"].pose.position.x, got["/goal"].pose.position.y) == (25.0, -10.0)
    pl = got["/plan"]
    assert len(pl.poses) == 2 and pl.poses[1].pose.position.x == 6.0
    assert (pl.poses[1].header.stamp.sec, pl.poses[1].header.stamp.nanosec) == (12, 750_000_000)
    assert got["/mission"].status[0].values[0].value == "return"

    # The bag describes itself: Kilted type hashes, the publishers' QoS, the storage asked for.
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability

    with AnyReader([bag]) as reader:
        for conn in reader.connections:
            assert conn.digest == _kilted_hash(conn.msgtype), conn.topic
            durability = conn.ext.offered_qos_profiles[0].durability
            latched = conn.topic in (
                "/probability_map",
                "/probability_map_raw",
                "/beliefs_raw",
                "/goal",
            ) or conn.topic.startswith("/beliefs/")
            assert durability == (QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE), (
                conn.topic
            )
    meta = (bag / "metadata.yaml").read_text()
    assert f"storage_identifier: {storage}" in meta
