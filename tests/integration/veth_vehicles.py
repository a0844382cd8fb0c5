"""The vehicles' machine of the veth test (test_vehicles_netns.py): two vehicles, a and b, and
the simulated clock, published from rclpy to the probmap node on the other end of the link;
what the node answers (association statuses, /diagnostics) is collected here, across the link
too.

`python -m integration.veth_vehicles NAMESPACE OUT.json`: waits (at most 60 s) until the node
subscribes every input, then plays b's scan and a's older one within `scan_reorder_window`,
lets the window pass, and writes OUT.json: each association message's first status (vehicle,
scan_stamp, message) in arrival order and the last health status's values.
"""

import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped
from rosgraph_msgs.msg import Clock

from integration.probe import make_pose, reliable_qos, stamp

T0 = 100.0


def main(namespace: str, out: str) -> int:
    rclpy.init()
    node = rclpy.create_node("veth_vehicles")
    topic = lambda name: f"{namespace}/{name}"  # noqa: E731
    pubs = {
        (v, kind): node.create_publisher(ty, topic(f"{v}/{kind}"), 10)
        for v in ("a", "b")
        for kind, ty in (("pose", PoseStamped), ("detections", PoseArray))
    }
    clock = node.create_publisher(Clock, "/clock", 10)
    statuses, healths = [], []

    def on_association(msg):
        kv = {k.key: k.value for k in msg.status[0].values}
        statuses.append([kv.get("vehicle"), kv["scan_stamp"], msg.status[0].message])

    def on_diagnostics(msg):
        healths.extend({k.key: k.value for k in s.values} for s in msg.status
                       if s.name.endswith(": health"))

    node.create_subscription(DiagnosticArray, topic("association"), on_association, reliable_qos(50))
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, reliable_qos(50))

    def spin_until(predicate, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
            if predicate():
                return True
        return False

    def publish(v, kind, t, detections=()):
        if kind == "pose":
            msg = PoseStamped()
            msg.pose = make_pose(-10.0 if v == "a" else 10.0, 0.0, 0.0)
        else:
            msg = PoseArray()
            msg.poses = [make_pose(*d) for d in detections]
        msg.header.stamp = stamp(t)
        msg.header.frame_id = "map"
        pubs[(v, kind)].publish(msg)

    every = list(pubs.values()) + [clock]
    matched = spin_until(lambda: all(p.get_subscription_count() >= 1 for p in every)
                         and healths, 60.0)
    result = {"matched": matched, "statuses": statuses, "health": {}}
    if matched:
        clock.publish(Clock(clock=stamp(T0)))
        spin_until(lambda: healths and healths[-1].get("clock_messages") == "1", 10.0)
        publish("a", "pose", T0)
        publish("b", "pose", T0)
        clock.publish(Clock(clock=stamp(T0 + 0.2)))
        spin_until(lambda: healths[-1].get("clock_messages") == "2"
                   and healths[-1].get("poses_received") == "2", 10.0)
        # b's scan, then a's older one, ROS time standing within the window; then it passes.
        publish("b", "detections", T0 + 0.2, [(13.0, 0.0, 0.0)])
        publish("a", "detections", T0 + 0.15, [(-7.0, 0.0, 0.0)])
        spin_until(lambda: healths[-1].get("scans_received") == "2", 10.0)
        clock.publish(Clock(clock=stamp(T0 + 0.35)))
        spin_until(lambda: len(statuses) >= 2, 10.0)
        spin_until(lambda: healths[-1].get("scans_applied") == "2", 5.0)
        result["health"] = healths[-1]
    with open(out, "w", encoding="utf-8") as f:
        json.dump(result, f, indent=1)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
