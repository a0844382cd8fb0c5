"""Small rclpy helpers shared by the simulator, the recorder, the demo and the tests.

The QoS profiles here are docs/INTERFACE.md's, seen from the subscriber side where that matters (a
subscriber keeps more than the publisher's depth 1 so that no map is dropped while a callback
runs).
"""

from __future__ import annotations

import math
import threading
from contextlib import contextmanager

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

MAP_QOS_PUB = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""What the node offers on the map and belief topics (reliable, transient local, depth 1)."""

MAP_QOS_SUB = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=20,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""A subscriber that matches MAP_QOS_PUB and gets the latched last map on joining."""

EVENTS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Subscriber for `association`, `obstacles`, `/diagnostics` and the harness's own topics. The
history is deep because the executor that takes the messages may fall seconds behind on a loaded
machine (poses and /clock come 20 a sim second each) and what it cannot hold until then is lost."""

INPUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""The simulator's publishers: reliable and volatile as rclpy's default profile (the node's
best-effort inputs match), with a history of 1000 so that a reliable reader that falls behind on a
loaded machine gets every message resent rather than overwritten in the writer's history."""


def time_msg(seconds: float):
    """builtin_interfaces/Time of `seconds` (s, >= 0)."""
    from builtin_interfaces.msg import Time

    ns = int(round(seconds * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_seconds(stamp) -> float:
    """Seconds of a builtin_interfaces/Time (rclpy's or rosbags')."""
    return stamp.sec + stamp.nanosec * 1e-9


def yaw_quaternion(yaw: float):
    """(x, y, z, w) of a rotation by `yaw` (rad) about +z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def quaternion_yaw(q) -> float:
    """Yaw (rad, [-pi, pi]) of a quaternion with fields x, y, z, w."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def status_values(status) -> dict[str, str]:
    """The key -> value pairs of a diagnostic_msgs/DiagnosticStatus."""
    return {kv.key: kv.value for kv in status.values}


@contextmanager
def spinning(*nodes):
    """Spins `nodes` in a background thread for the length of the block."""
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    executor = SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            try:
                executor.spin_once(timeout_sec=0.05)
            except ExternalShutdownException:  # rclpy shut down under us (a signal): stop quietly
                return

    thread = threading.Thread(target=spin, name="harness-spin", daemon=True)
    thread.start()
    try:
        yield executor
    finally:
        stop.set()
        thread.join(timeout=5)
        for node in nodes:
            executor.remove_node(node)
        executor.shutdown(timeout_sec=1)
