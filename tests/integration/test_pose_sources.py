"""`pose_source`: the vehicle pose from nav_msgs/Odometry on `odom` instead of PoseStamped.

Test idea: run the real node on simulated time with `pose_source: odometry` and publish, from
rclpy, Odometry messages and scans in the vehicle frame. The node subscribes `odom` and not
`pose`; a scan in base_frame is transformed by the odometry's pose (the map-frame x, y in its
association status worked by hand); an Odometry whose header.frame_id is not `frame_id`, or
whose child_frame_id is neither `base_frame` nor empty, is refused and counted as a pose
refusal, and nothing else moves: the next scan is still placed by the last good odometry.
"""

import math

from nav_msgs.msg import Odometry

from integration.probe import make_pose, stamp

WARN = 1


def odometry_probe(probmap, *ros_args):
    node = probmap("-p", "pose_source:=odometry", *ros_args, sim=True, ready=False)
    node.odom_pub = node.ros_node.create_publisher(Odometry, node.topic("odom"), 10)
    node.wait_ready(sim=True, pose_pub=node.odom_pub)
    return node


def send_odometry(node, t, x, y, yaw, frame="map", child="base_link"):
    msg = Odometry()
    msg.header.stamp = stamp(t)
    msg.header.frame_id = frame
    msg.child_frame_id = child
    msg.pose.pose = make_pose(x, y, yaw)
    node.odom_pub.publish(msg)


def health_after(node, key, value):
    return node.wait_health(lambda h: int(h["values"][key]) >= value, what=f"{key} = {value}")


def xy(status):
    return float(status["values"]["x"]), float(status["values"]["y"])


def test_odometry_places_vehicle_frame_scans_and_bad_frames_are_refused(probmap):
    node = odometry_probe(probmap)
    # With pose_source odometry nothing subscribes `pose`.
    assert node.pose_pub.get_subscription_count() == 0
    t = 100.0
    node.set_clock(t)
    node.wait_health(lambda h: h["message"] == "running", what="the node to start on /clock")

    # The vehicle at (-10, 5) heading +y (yaw pi/2).
    send_odometry(node, t, -10.0, 5.0, math.pi / 2)
    h = health_after(node, "poses_received", 1)
    assert h["values"]["poses_rejected"] == "0"
    # base_link (5, 2) turned by pi/2 is (-2, 5); plus (-10, 5): (-12, 10) in the map frame.
    node.send_scan(t, [(5.0, 2.0, 0.0)], frame="base_link")
    (s,) = node.wait_association(t)
    assert s["values"]["decision"] == "new", s
    x, y = xy(s)
    assert math.isclose(x, -12.0, abs_tol=1e-9) and math.isclose(y, 10.0, abs_tol=1e-9), s

    # Odometry in the odom frame, or of another child frame: refused as pose refusals.
    send_odometry(node, t + 0.1, 20.0, -15.0, 0.0, frame="odom")
    h = health_after(node, "poses_rejected", 1)
    assert h["level"] == WARN
    assert 'Odometry frame "odom" is not the map frame "map"' in h["values"]["last_refusal"], h
    send_odometry(node, t + 0.2, 20.0, -15.0, 0.0, child="base_footprint")
    h = health_after(node, "poses_rejected", 2)
    assert 'child frame "base_footprint" is not the vehicle frame "base_link"' in h["values"][
        "last_refusal"
    ], h
    assert h["values"]["poses_received"] == "3"
    assert node.alive()

    # Nothing else moved: a scan at t + 0.3 takes the good pose at t (held), not a refused one.
    node.set_clock(t + 0.3)
    node.send_scan(t + 0.3, [(5.0, 2.0, 0.0)], frame="base_link")
    (s,) = node.wait_association(t + 0.3)
    assert s["values"]["decision"] != "rejected", s
    x, y = xy(s)
    assert math.isclose(x, -12.0, abs_tol=1e-9) and math.isclose(y, 10.0, abs_tol=1e-9), s

    # An empty child_frame_id is taken: the vehicle moved to (-10, 0) heading +x.
    send_odometry(node, t + 0.4, -10.0, 0.0, 0.0, child="")
    h = health_after(node, "poses_received", 4)
    assert h["values"]["poses_rejected"] == "2"
    node.send_scan(t + 0.4, [(5.0, 2.0, 0.0)], frame="base_link")
    (s,) = node.wait_association(t + 0.4)
    assert xy(s) == (-5.0, 2.0), s
