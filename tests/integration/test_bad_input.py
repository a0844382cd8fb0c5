"""Bad input never stops the node or corrupts a belief; each kind is refused as documented.

Test idea: run the real node on simulated time (the test publishes /clock, so every stamp and
tick is scripted) and send it, from rclpy, each bad input of the node's contract: poses with NaN
or infinite numbers, a zero or badly scaled quaternion, a wrong frame, a stamp out of order;
scans before ROS time started, before any pose, in a wrong frame, stamped in the future, older
than max_scan_age (ScanError::TooOld) or than the pose history, detections outside the field or
with NaN numbers, an empty scan, a scan of thousands of detections, and /clock jumping back.
After each, the node is alive, the input is counted in /diagnostics (which turns WARN) or has a
`rejected` association status (level WARN, message saying why), the good part of a scan is
still applied, and the number of detected obstacles moves only with accepted detections.
"""

import math

import pytest

from rcl_interfaces.msg import Log

from integration.probe import MESSAGE_TIMEOUT, Collector, make_pose, reliable_qos

OK = 0
WARN = 1


def rejected(status, why: str):
    v = status["values"]
    assert v["decision"] == "rejected", status
    assert status["level"] == WARN
    assert status["message"].startswith("rejected: ")
    assert why in status["message"], f"{why!r} not in {status['message']!r}"
    assert v["obstacle"] == "none" and v["p_error"] == "nan"
    for key in ["scan_stamp", "detection_index", "x", "y", "yaw", "threshold", "best", "p_best"]:
        assert key in v


def health_after(node, key, value):
    """The first health report with counter `key` at `value`: the refusal was counted."""
    return node.wait_health(lambda h: int(h["values"][key]) >= value, MESSAGE_TIMEOUT, f"{key} = {value}")


def test_bad_poses_are_refused_and_counted(probmap, ros_node):
    node = probmap(sim=True)
    rosout = Collector(ros_node, Log, "/rosout", reliable_qos(100))
    t = 100.0
    node.set_clock(t)
    node.wait_health(lambda h: h["message"] == "running", what="the node to start on /clock")
    node.send_pose(t, -20.0, 0.0)
    h = health_after(node, "poses_received", 1)
    assert h["values"]["poses_rejected"] == "0"

    bad = [
        dict(x=math.nan, y=0.0),
        dict(x=math.inf, y=0.0),
        dict(x=0.0, y=0.0, q=(0.0, 0.0, 0.0, 0.0)),  # zero quaternion
        dict(x=0.0, y=0.0, q=(0.0, 0.0, 0.0, 2.0)),  # norm 2: not a rotation anyone meant
        dict(x=0.0, y=0.0, q=(0.0, 0.0, math.nan, 1.0)),
    ]
    for i, kwargs in enumerate(bad):
        node.send_pose(t + 0.1 * (i + 1), **kwargs)
        h = health_after(node, "poses_rejected", i + 1)
        assert h["level"] == WARN and "Pose refused" in h["message"], h["message"]
        assert node.alive()

    # Each kind of refusal is logged on /rosout too (WARN, stamped with ROS time).
    logger = node.fqn.lstrip("/").replace("/", ".")
    log = rosout.wait(
        lambda m: m.name == logger and m.level == Log.WARN and "Pose refused" in m.msg,
        what="a WARN about the refused pose on /rosout",
    )
    assert log.stamp.sec == 100

    # A quaternion 0.5% off unit norm is normalised and used.
    received = int(h["values"]["poses_received"])
    node.send_pose(t + 1.0, -19.0, 0.0, q=(0.0, 0.0, 0.0, 1.005))
    h = health_after(node, "poses_received", received + 1)
    assert h["values"]["poses_rejected"] == str(len(bad))

    # A pose in another frame, and one older than the newest: refused.
    node.send_pose(t + 1.1, -19.0, 0.0, frame="odom")
    h = health_after(node, "poses_rejected", len(bad) + 1)
    assert "odom" in h["values"]["last_refusal"]
    node.send_pose(t + 0.5, -19.0, 0.0)
    h = health_after(node, "poses_rejected", len(bad) + 2)
    assert "older than the newest pose" in h["values"]["last_refusal"]
    assert node.alive()

    # The node still works: the last good pose (t + 1.0) places a scan.
    node.set_clock(t + 1.0)
    node.send_scan(t + 1.0, [(-14.0, 0.0, 0.0)])
    (s,) = node.wait_association(t + 1.0)
    assert s["values"]["decision"] == "new"


def test_bad_scans_are_rejected_with_a_reason(probmap):
    node = probmap("-p", "max_scan_age:=0.2", sim=True)
    t = 200.0

    # Before the first /clock there is no ROS time: refused.
    node.send_scan(t, [(-15.0, 0.0, 0.0)])
    (s,) = node.wait_association(t)
    rejected(s, "ROS time has not started")
    h = node.wait_health(lambda h: True)
    assert h["level"] == WARN

    node.set_clock(t)
    node.wait_health(lambda h: h["values"]["clock_messages"] == "1")
    # A vehicle-frame scan before any pose: nothing to transform it by.
    node.send_scan(t, [(5.0, 0.0, 0.0)], frame="base_link")
    (s,) = node.wait_association(t)
    rejected(s, "No vehicle pose received yet")

    node.send_pose(t - 0.5, -20.0, 0.0)
    node.send_pose(t, -20.0, 0.0)
    health_after(node, "poses_received", 2)

    # A frame that is neither the map nor the vehicle frame.
    t1 = t + 0.01
    node.send_scan(t1, [(-15.0, 0.0, 0.0), (-14.0, 1.0, 0.0)], frame="camera")
    statuses = node.wait_association(t1)
    assert len(statuses) == 2
    for s in statuses:
        rejected(s, '"camera"')

    # Stamped 5 s ahead of ROS time.
    t2 = t + 5.0
    node.send_scan(t2, [(-15.0, 0.0, 0.0)])
    (s,) = node.wait_association(t2)
    rejected(s, "ahead of ROS time")
    assert node.counter("obstacles_detected") == 0

    # One good detection among bad ones: the good one is applied, each bad one rejected alone.
    t3 = t + 0.02
    scan = [
        (-15.0, 0.0, 0.0),
        (99.0, 0.0, 0.0),  # outside the 60 x 40 field
        (math.nan, 0.0, 0.0),
        make_pose(-14.0, 2.0, q=(0.0, 0.0, 0.0, 0.0)),
    ]
    node.send_scan(t3, scan)
    statuses = node.wait_association(t3)
    assert [s["values"]["detection_index"] for s in statuses] == ["0", "1", "2", "3"]
    assert statuses[0]["values"]["decision"] == "new"
    rejected(statuses[1], "outside the field")
    rejected(statuses[2], "not finite")
    rejected(statuses[3], "quaternion")
    h = node.wait_health(lambda h: h["values"]["obstacles_detected"] == "1")
    assert h["level"] == WARN

    # An empty scan is negative information only: applied, no status.
    applied = int(h["values"]["scans_applied"])
    t4 = t + 0.3
    node.set_clock(t4)
    node.send_pose(t4, -20.0, 0.0)
    health_after(node, "poses_received", 3)
    node.send_scan(t4, [])
    h = health_after(node, "scans_applied", applied + 1)
    assert h["values"]["obstacles_detected"] == "1"

    # Older than the beliefs (at t4) by 0.25 s > max_scan_age 0.2: ScanError::TooOld, dropped.
    stale = int(h["values"]["scans_dropped_stale"])
    t5 = t4 - 0.25
    node.send_scan(t5, [(-15.0, 0.0, 0.0)])
    (s,) = node.wait_association(t5)
    rejected(s, "older than the beliefs")
    health_after(node, "scans_dropped_stale", stale + 1)

    # Older than every pose kept: dropped as stale too.
    t6 = t - 10.0
    node.send_scan(t6, [(-15.0, 0.0, 0.0)])
    (s,) = node.wait_association(t6)
    rejected(s, "older than the pose history")
    health_after(node, "scans_dropped_stale", stale + 2)

    # Late but within max_scan_age: applied.
    t7 = t4 - 0.1
    node.send_scan(t7, [(-15.0, 0.5, 0.0)])
    (s,) = node.wait_association(t7)
    assert s["values"]["decision"] in ("matched", "new"), s

    # A flood: 5000 detections in one scan is a broken sensor. Refused whole, counted.
    h = node.wait_health(lambda h: True)
    rejected_scans = int(h["values"]["scans_rejected"])
    rejected_detections = int(h["values"]["detections_rejected"])
    detected = h["values"]["obstacles_detected"]
    node.send_scan(t4 + 0.01, [(-15.0 + 1e-3 * i, 0.0, 0.0) for i in range(5000)])
    h = health_after(node, "scans_rejected", rejected_scans + 1)
    assert int(h["values"]["detections_rejected"]) == rejected_detections + 5000
    assert "5000 detections" in h["values"]["last_refusal"]
    assert h["values"]["obstacles_detected"] == detected
    assert node.alive()

    # Still working.
    t8 = t4 + 0.5
    node.set_clock(t8)
    node.send_pose(t8, -20.0, 0.0)
    health_after(node, "poses_received", 4)
    node.send_scan(t8, [(5.0, 2.0, 1.0)], frame="base_link")
    (s,) = node.wait_association(t8)
    assert s["values"]["decision"] in ("new", "matched")
    # base_link (5, 2) from the vehicle at (-20, 0) heading 0 is (-15, 2) in the map frame.
    assert float(s["values"]["x"]) == -15.0 and float(s["values"]["y"]) == 2.0


def test_clock_jumping_back_resets_the_beliefs(probmap, ros_node):
    node = probmap(sim=True)
    rosout = Collector(ros_node, Log, "/rosout", reliable_qos(100))
    t = 300.0
    node.set_clock(t)
    # The first /clock is no cause for a warning.
    h = node.wait_health(lambda h: h["message"] == "running", what="the node to start on /clock")
    assert h["level"] == OK
    node.send_pose(t, -20.0, 0.0)
    health_after(node, "poses_received", 1)
    node.send_scan(t, [(-15.0, 0.0, 0.0)])
    node.wait_association(t)
    node.wait_health(lambda h: h["values"]["obstacles_detected"] == "1")

    # A bag replayed from its start: ROS time goes back, the node starts over.
    node.set_clock(10.0)
    h = health_after(node, "clock_jumps_back", 1)
    assert h["values"]["obstacles_detected"] == "0"
    # Regression: the reset was logged at INFO and /diagnostics stayed OK. It is a WARN in both.
    assert h["level"] == WARN and "ROS time jumped back" in h["message"], h
    logger = node.fqn.lstrip("/").replace("/", ".")
    log = rosout.wait(
        lambda m: m.name == logger and "jumped back" in m.msg,
        what="the jump back on /rosout",
    )
    assert log.level == Log.WARN, log
    assert h["values"]["belief_time"] == "10.000000000"
    assert node.alive()
    # The pose history was cleared with it.
    node.send_scan(10.0, [(-15.0, 0.0, 0.0)])
    (s,) = node.wait_association(10.0)
    rejected(s, "No vehicle pose received yet")



@pytest.mark.parametrize("timeout, later", [(None, 2.0), ("3.0", 2.0), ("0", 60.0)])
def test_pose_timeout_bounds_the_hold_of_the_newest_pose(probmap, timeout, later):
    """A pose published once and a scan `later` s after it, as a newcomer with `ros2 topic pub
    --once` would: refused by default (0.5 s), the status naming the parameter to raise; taken
    with `pose_timeout: 3`, and with `pose_timeout: 0` (held forever) even a minute later."""
    t = 300.0
    node = probmap(*(["-p", f"pose_timeout:={timeout}"] if timeout else []), sim=True)
    node.set_clock(t)
    node.send_pose(t, -20.0, 0.0)
    health_after(node, "poses_received", 1)
    node.set_clock(t + later)
    node.wait_health(lambda h: h["values"]["clock_messages"] == "2")
    node.send_scan(t + later, [(5.0, 0.0, 0.0)], frame="base_link")
    (s,) = node.wait_association(t + later)
    if timeout is None:
        rejected(s, "beyond pose_timeout (0.500 s): raise pose_timeout")
        return
    assert s["values"]["decision"] == "new", s
    # base_link (5, 0) from the one pose (-20, 0) heading 0 is (-15, 0) in the map frame.
    assert float(s["values"]["x"]) == -15.0 and float(s["values"]["y"]) == 0.0
