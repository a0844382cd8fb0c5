"""`pose_source: tf` over DDS: TF published from Rust (examples/tf_publisher.rs, ros2-client; no
tf2_msgs wheel exists for rclpy), scans from rclpy, the real node between.

Test idea: a three-frame chain map -> odom -> base_link, both edges on /tf (map -> odom fixed,
as a localizer republishes it; odom -> base_link moving and turning between two samples 0.2 s
apart), and a camera on /tf_static (base_link -> camera, 0.3 m ahead, looking left), published
before the node starts, so only transient-local durability (tf2's) can bring it. A scan stamped
between the samples, in base_link, and one in the camera frame must land where the chain
interpolated at their stamps puts them (translation linearly, yaw by slerp, here linear in
the angle): detections computed by hand from chosen map-frame points, so each association
status must give those points back (x, y, yaw to 1e-9), and the first obstacle's mean marker
sits on its point to 1 mm (a cell centre: the posterior's mean over the cells, up to a prior not
quite uniform; 2.4e-5 m seen). The bytes the
publisher sends are rosbags' TFMessage: decoded field for field and re-encoded byte for byte.
Bad input over the same wire: a transform that would close a loop (base_link -> map) is refused
alone, counted and named in /diagnostics; a scan in a frame TF does not know is rejected whole,
its status naming the frame; and nothing else moves: the chain still places the next scan
exactly.
"""

from __future__ import annotations

import math
import os
import select
import subprocess
import time
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_typestore

from conftest import ROOT, wait_for
from harness.roboflag import to_map_frame, to_vehicle_frame
from integration.probe import stamp

TF_PUBLISHER = Path(os.environ.get("PROBMAP_TF_PUBLISHER", ROOT / "target/release/examples/tf_publisher"))
TS = get_typestore(Stores.ROS2_KILTED)
T0, T1 = 100.0, 100.2
"""The stamps of the two /tf samples."""
T_BASE, T_CAM = 100.1, 100.15
"""The stamps of the base_link scan and the camera scan, between the samples."""
MAP_ODOM = (2.0, -1.0, 0.1)
ODOM_BASE = {T0: (-10.0, 0.0, 0.0), T1: (-9.0, 0.5, 0.2)}
BASE_CAMERA = (0.3, 0.0, math.pi / 2)
P_BASE, P_CAMERA = (-0.5, 0.5, 1.0), (-1.5, -0.5, 2.0)
"""The map-frame points (x, y, yaw) the two scans saw: cell centres, inside the cone."""


def ns_of(t: float) -> int:
    s = stamp(t)
    return s.sec * 10**9 + s.nanosec


def map_base(t: float):
    """map -> base_link at t: odom -> base_link interpolated between the samples, then map -> odom."""
    f = (t - T0) / (T1 - T0)
    a, b = ODOM_BASE[T0], ODOM_BASE[T1]
    return to_map_frame([a[k] + f * (b[k] - a[k]) for k in range(3)], MAP_ODOM)[0]


class TfPublisher:
    """examples/tf_publisher as a child: one command a line, the CDR it published back."""

    def __init__(self):
        self.proc = subprocess.Popen(
            [str(TF_PUBLISHER)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )

    def send(self, line: str) -> bytes:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        ready, _, _ = select.select([self.proc.stdout], [], [], 20)
        assert ready, f"no answer to {line!r}"
        reply = self.proc.stdout.readline().split()
        assert reply[:1] == ["sent"], reply
        return bytes.fromhex(reply[2])

    def close(self):
        if self.proc.poll() is None:
            self.proc.stdin.write("quit\n")
            self.proc.stdin.close()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()


@pytest.fixture
def tf_publisher():
    if not TF_PUBLISHER.exists():
        pytest.fail(f"{TF_PUBLISHER} not built: cargo build --release --example tf_publisher")
    pub = TfPublisher()
    yield pub
    pub.close()


def group(parent, child, pose):
    return f"{parent} {child} {pose[0]!r} {pose[1]!r} {pose[2]!r}"


def check_cdr(cdr: bytes, expected: list[tuple[int, str, str, tuple]]):
    """rosbags decodes `cdr` as TFMessage with these (stamp ns, parent, child, pose)s and
    encodes the same message to the same bytes (up to the writer's padding to 4 bytes)."""
    msg = TS.deserialize_cdr(cdr, "tf2_msgs/msg/TFMessage")
    assert len(msg.transforms) == len(expected)
    for t, (ns, parent, child, (x, y, yaw)) in zip(msg.transforms, expected):
        assert t.header.stamp.sec * 10**9 + t.header.stamp.nanosec == ns
        assert (t.header.frame_id, t.child_frame_id) == (parent, child)
        assert (t.transform.translation.x, t.transform.translation.y, t.transform.translation.z) == (x, y, 0.0)
        q = t.transform.rotation
        assert (q.x, q.y) == (0.0, 0.0)
        assert math.isclose(q.z, math.sin(yaw / 2), abs_tol=1e-15)
        assert math.isclose(q.w, math.cos(yaw / 2), abs_tol=1e-15)
    again = TS.serialize_cdr(msg, "tf2_msgs/msg/TFMessage")
    assert cdr == again


def chain_node(probmap, ros_node, tf_publisher):
    """The node on pose_source tf with the chain of the module doc published (the static camera
    before the node starts), /clock at T1."""
    static = tf_publisher.send(f"static {ns_of(T0)} {group('base_link', 'camera', BASE_CAMERA)}")
    check_cdr(static, [(ns_of(T0), "base_link", "camera", BASE_CAMERA)])

    node = probmap("-p", "pose_source:=tf", sim=True, ready=False)
    node.wait_ready(sim=True, pose_pub=node.scan_pub)
    assert node.pose_pub.get_subscription_count() == 0, "with pose_source tf nothing subscribes pose"
    wait_for(lambda: ros_node.count_subscribers("/tf") >= 1 and ros_node.count_publishers("/tf") >= 1,
             20, "the node and the publisher on /tf")
    node.set_clock(T0)
    node.wait_health(lambda h: h["message"] == "running", what="the node to start on /clock")
    # The static transform came before the node: only transient local brings it.
    node.wait_counter("poses_received", 1)
    warm_up_tf(node, tf_publisher)
    received = node.counter("poses_received")

    for t in (T0, T1):
        line = f"tf {ns_of(t)} {group('map', 'odom', MAP_ODOM)} {group('odom', 'base_link', ODOM_BASE[t])}"
        cdr = tf_publisher.send(line)
        check_cdr(cdr, [(ns_of(t), "map", "odom", MAP_ODOM), (ns_of(t), "odom", "base_link", ODOM_BASE[t])])
    node.wait_counter("poses_received", received + 4)
    assert node.counter("poses_rejected") == 0
    node.set_clock(T1)
    return node


def test_a_tf_chain_places_base_link_and_camera_scans_at_their_stamps(probmap, ros_node, tf_publisher):
    node = chain_node(probmap, ros_node, tf_publisher)

    # The base_link scan between the samples: the point back in the map frame.
    node.send_scan(T_BASE, [to_vehicle_frame(P_BASE, map_base(T_BASE))[0]], frame="base_link")
    (s,) = node.wait_association(T_BASE)
    assert s["values"]["decision"] == "new", s
    assert_at(s, P_BASE)
    marker = node.markers.wait(
        lambda a: any(m.ns == "probmap/mean" and m.id == 1 and stamped(m, T_BASE) for m in a.markers),
        what="the first obstacle's mean marker after the scan",
    )
    (mean,) = [m for m in marker.markers if m.ns == "probmap/mean" and m.id == 1]
    assert math.hypot(mean.pose.position.x - P_BASE[0], mean.pose.position.y - P_BASE[1]) < 1e-3, mean.pose

    # The camera scan: camera -> base_link (static) -> odom (interpolated at 3/4) -> map.
    camera = to_map_frame(BASE_CAMERA, map_base(T_CAM))[0]
    node.send_scan(T_CAM, [to_vehicle_frame(P_CAMERA, camera)[0]], frame="camera")
    (s,) = node.wait_association(T_CAM)
    assert s["values"]["decision"] != "rejected", s
    assert_at(s, P_CAMERA)
    assert node.counter("poses_rejected") == 0 and node.alive()


def test_a_tf_loop_and_an_unknown_frame_are_refused_clearly_and_nothing_else_moves(
    probmap, ros_node, tf_publisher
):
    node = chain_node(probmap, ros_node, tf_publisher)
    received = node.counter("poses_received")

    # base_link -> map would close the loop map -> odom -> base_link -> map: refused alone.
    tf_publisher.send(f"tf {ns_of(T1)} {group('base_link', 'map', (1.0, 2.0, 0.5))}")
    h = node.wait_health(lambda h: int(h["values"]["poses_rejected"]) >= 1, what="the loop refused")
    assert int(h["values"]["poses_received"]) == received + 1
    assert "would close a loop" in h["values"]["last_refusal"], h
    assert '"base_link"' in h["values"]["last_refusal"] and '"map"' in h["values"]["last_refusal"], h

    # A scan in a frame TF does not know: refused whole, its status naming the frame.
    node.send_scan(T_BASE, [(1.0, 0.0, 0.0)], frame="lidar")
    (s,) = node.wait_association(T_BASE)
    assert s["values"]["decision"] == "rejected" and s["values"]["obstacle"] == "none", s
    assert "lidar" in s["message"], s
    node.wait_counter("scans_rejected", 1)

    # Nothing else moved: the chain still places a base_link scan exactly, a new obstacle.
    node.send_scan(T_CAM, [to_vehicle_frame(P_BASE, map_base(T_CAM))[0]], frame="base_link")
    (s,) = node.wait_association(T_CAM)
    assert s["values"]["decision"] == "new", s
    assert_at(s, P_BASE)
    assert node.counter("poses_rejected") == 1 and node.alive()


def warm_up_tf(node, tf_publisher):
    """/tf is volatile: samples sent before the node's reader matched the publisher are lost.
    Sends a transform of two frames of its own until the node has counted one (then the pair
    is matched, and reliable: nothing later is lost)."""
    before = node.counter("poses_received")
    deadline = time.monotonic() + 20
    k = 0
    while node.counter("poses_received") <= before:
        assert time.monotonic() < deadline, "the node never received /tf"
        tf_publisher.send(f"tf {ns_of(T0 - 1.0) + k} warm_up_parent warm_up_child 0.0 0.0 0.0")
        k += 1
        time.sleep(0.3)


def stamped(marker, t: float) -> bool:
    want = stamp(t)
    return (marker.header.stamp.sec, marker.header.stamp.nanosec) == (want.sec, want.nanosec)


def assert_at(status, point):
    v = status["values"]
    x, y, yaw = float(v["x"]), float(v["y"]), float(v["yaw"])
    assert math.isclose(x, point[0], abs_tol=1e-9) and math.isclose(y, point[1], abs_tol=1e-9), status
    assert math.isclose(math.remainder(yaw - point[2], 2 * math.pi), 0.0, abs_tol=1e-9), status
