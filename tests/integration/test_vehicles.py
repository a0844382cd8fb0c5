"""`vehicles`: several vehicles feeding one map over DDS, each on its own topics.

Test idea: run the real node on simulated time with `vehicles: [a, b]` and publish, from rclpy,
each vehicle's pose and scans on `a/pose`, `a/detections`, `b/pose`, `b/detections`. The node
subscribes those and not `pose` or `detections`. b's scan comes first and a's older one after it
while ROS time stands still (within `scan_reorder_window`): the statuses come out in stamp
order, a's then b's, each naming its vehicle right after `scan_stamp`. Then b's scan's window
passes before a's older one comes: b's is applied first and a's late, counted in
`scans_applied_late`. A scan of a in b's frame is refused whole with a status naming both
frames and vehicle a; nothing else moves. `/diagnostics` carries each vehicle's counts.
"""

from geometry_msgs.msg import PoseArray, PoseStamped

from conftest import wait_for
from integration.probe import READY_TIMEOUT, make_pose, stamp

WARN = 1


class Vehicle:
    """One vehicle's publishers, on `<name>/pose` and `<name>/detections` of the node's namespace."""

    def __init__(self, node, name):
        self.name = name
        self.node = node
        n = node.ros_node
        self.pose_pub = n.create_publisher(PoseStamped, node.topic(f"{name}/pose"), 10)
        self.scan_pub = n.create_publisher(PoseArray, node.topic(f"{name}/detections"), 10)

    def send_pose(self, t, x, y):
        msg = PoseStamped()
        msg.header.stamp = stamp(t)
        msg.header.frame_id = "map"
        msg.pose = make_pose(x, y, 0.0)
        self.pose_pub.publish(msg)

    def send_scan(self, t, detections, frame="map"):
        msg = PoseArray()
        msg.header.stamp = stamp(t)
        msg.header.frame_id = frame
        msg.poses = [make_pose(*d) for d in detections]
        self.scan_pub.publish(msg)


def two_vehicles(probmap):
    node = probmap("-p", "vehicles:=[a, b]", sim=True, ready=False)
    vehicles = [Vehicle(node, "a"), Vehicle(node, "b")]
    node.wait_health(lambda h: True, READY_TIMEOUT, "the node's first /diagnostics")
    for pub in [p for v in vehicles for p in (v.pose_pub, v.scan_pub)] + [node.clock_pub]:
        wait_for(lambda pub=pub: pub.get_subscription_count() >= 1, READY_TIMEOUT,
                 f"the node to subscribe {pub.topic_name}")
    node.association.wait_matched(READY_TIMEOUT)
    return node, vehicles


def statuses(node):
    """(vehicle, scan_stamp, message) of the first status of every association message so far."""
    out = []
    for arr in node.association.messages():
        s = {kv.key: kv.value for kv in arr.status[0].values}
        keys = [kv.key for kv in arr.status[0].values]
        assert keys[:3] == ["scan_stamp", "vehicle", "detection_index"], keys
        out.append((s["vehicle"], s["scan_stamp"], arr.status[0].message))
    return out


def wait_statuses(node, n, what):
    wait_for(lambda: len(node.association.messages()) >= n, 10.0, what)
    return statuses(node)


def test_two_vehicles_scans_are_applied_in_stamp_order_with_their_names(probmap):
    node, (a, b) = two_vehicles(probmap)
    # Only the vehicles' own topics are subscribed.
    assert node.pose_pub.get_subscription_count() == 0
    assert node.scan_pub.get_subscription_count() == 0
    t = 100.0
    node.set_clock(t)
    node.wait_health(lambda h: h["message"] == "running", what="the node to start on /clock")
    a.send_pose(t, -10.0, 0.0)
    b.send_pose(t, 10.0, 0.0)
    node.wait_counter("poses_received", 2)

    # Within the window: b's scan at t + 0.2, then a's older one at t + 0.15, time standing
    # at t + 0.2 (the node has it before the scans) until both are in; then the window ends.
    node.set_clock(t + 0.2)
    node.wait_counter("clock_messages", 2)
    b.send_scan(t + 0.2, [(13.0, 0.0, 0.0)])
    a.send_scan(t + 0.15, [(-7.0, 0.0, 0.0)])
    h = node.wait_counter("scans_received", 2)
    assert h["values"]["vehicles.a.scans_received"] == "1", h
    node.set_clock(t + 0.35)
    got = wait_statuses(node, 2, "both scans' statuses")
    assert [(v, s) for v, s, _ in got] == [("a", "100.150000000"), ("b", "100.200000000")], got
    assert all(m.startswith("new obstacle") for _, _, m in got), got

    # Beyond the window: b's scan at t + 0.4 leaves when its window ends; a's at t + 0.38
    # comes after that and is applied late.
    a.send_pose(t + 0.3, -10.0, 0.0)
    b.send_pose(t + 0.3, 10.0, 0.0)
    node.set_clock(t + 0.4)
    node.wait_counter("clock_messages", 4)
    b.send_scan(t + 0.4, [(13.0, 0.0, 0.0)])
    node.wait_counter("scans_received", 3)
    node.set_clock(t + 0.55)
    wait_statuses(node, 3, "b's third scan")
    a.send_scan(t + 0.38, [(-7.0, 0.0, 0.0)])
    got = wait_statuses(node, 4, "a's late scan")
    assert [(v, s) for v, s, _ in got[2:]] == [("b", "100.400000000"), ("a", "100.380000000")]
    h = node.wait_counter("scans_applied_late", 1)
    v = h["values"]
    assert (v["scans_applied"], v["vehicles.a.scans_applied"], v["vehicles.b.scans_applied"]) == (
        "4", "2", "2")
    assert v["scans_waiting"] == "0"

    # a's scan in b's frame: refused whole (once its wait is over), naming both frames and
    # vehicle a; nothing else.
    a.send_scan(t + 0.5, [(3.0, 0.0, 0.0)], frame="b/base_link")
    node.wait_counter("scans_received", 5)
    node.set_clock(t + 0.7)
    got = wait_statuses(node, 5, "the refused scan's status")
    vehicle, _, message = got[4]
    assert vehicle == "a" and message.startswith("rejected:"), got[4]
    assert '"b/base_link"' in message and "a/base_link" in message, message
    h = node.wait_counter("vehicles.a.scans_rejected", 1)
    v = h["values"]
    assert h["level"] == WARN and v["last_refusal"].startswith("Vehicle a: Scan refused"), h
    assert (v["obstacles_detected"], v["vehicles.b.scans_rejected"]) == ("2", "0"), v
    assert node.alive()


def test_a_per_vehicle_parameter_of_no_vehicle_stops_the_node_naming_it(node_binary):
    """`vehicles.b.sensor.range` without b in `vehicles` (a typo in a name, a vehicle left out):
    exit code 2 and one line naming the parameter and the vehicles there are."""
    import subprocess

    r = subprocess.run([str(node_binary), "--ros-args", "-p", "vehicles:=[a]", "-p",
                        "vehicles.b.sensor.range:=3.0"], capture_output=True, text=True, timeout=20)
    lines = [line for line in (r.stdout + r.stderr).splitlines() if line.strip()]
    assert r.returncode == 2 and len(lines) == 1, (r.returncode, lines)
    assert 'vehicles.b.sensor.range: "b" is not one of vehicles [a]' in lines[0], lines[0]
