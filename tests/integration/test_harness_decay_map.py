"""The live decay-map node (`python -m harness.decay_map`) over real DDS.

Test idea: the node runs on sim time in a namespace of its own on a 10 x 10 m field of 1 m
cells with l = 20 (prior p0 = 1 - 0.99^20 = 0.182, visible in the grid as 18), tau 2 s. An
rclpy node publishes /clock = 1 s, a pose at (0.5, 5.5) looking along +x and a scan at 1 s
with one detection at (5.5, 5.5), exactly as probmap_node takes them (best effort inputs match
our reliable publishers). The map stamped 1 s must then hold 100 in the detection's cell, 0 in
the rest of the cone and 18 outside it, and its raw f32 array exactly what the offline
`DecayMap` computes. Moving /clock on to 3 s, a map published by the timer at ROS time t must
equal the offline map at t, the mark decayed by exp(-(t - 1) / tau). The pose and the scan
travel on two topics, so the scan may overtake its pose: then both are sent again (a repeated
scan with the same stamp changes nothing). Waits are bounded.
"""

import math
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest

from conftest import wait_for

TAU = 2.0
L = 20


def test_decay_node_publishes_the_offline_map(ros_node, tmp_path):
    from geometry_msgs.msg import PoseArray, PoseStamped
    from nav_msgs.msg import OccupancyGrid
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float32MultiArray

    from harness.bag import GridInfo
    from harness.decay_map import DecayMap, encode_percent
    from harness.rosutil import INPUT_QOS, MAP_QOS_SUB, stamp_seconds, time_msg
    from harness.sim_node import _pose

    ns = f"/t{uuid.uuid4().hex[:10]}"
    params = {
        "use_sim_time": "true",
        "field.length": "10.0",
        "field.width": "10.0",
        "field.origin_x": "0.0",
        "field.origin_y": "0.0",
        "obstacle_count": str(L),
        "decay.tau": str(TAU),
        "decay.hit": "1.0",
        "sensor.range": "10.0",
    }
    args = ["--ros-args", "-r", f"__ns:={ns}"] + [a for k, v in params.items() for a in ("-p", f"{k}:={v}")]
    log = open(tmp_path / "decay.log", "w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "harness.decay_map", *args], stdout=log, stderr=subprocess.STDOUT
    )
    grids, raws = [], []
    try:
        clock_pub = ros_node.create_publisher(Clock, "/clock", INPUT_QOS)
        pose_pub = ros_node.create_publisher(PoseStamped, f"{ns}/pose", INPUT_QOS)
        det_pub = ros_node.create_publisher(PoseArray, f"{ns}/detections", INPUT_QOS)
        ros_node.create_subscription(OccupancyGrid, f"{ns}/probability_map", grids.append, MAP_QOS_SUB)
        ros_node.create_subscription(Float32MultiArray, f"{ns}/probability_map_raw", raws.append, MAP_QOS_SUB)
        wait_for(
            lambda: pose_pub.get_subscription_count()
            and det_pub.get_subscription_count()
            and clock_pub.get_subscription_count(),
            30,
            "the decay node to subscribe",
        )
        time.sleep(0.5)  # discovery completes on the node's side too

        def clock(t):
            clock_pub.publish(Clock(clock=time_msg(t)))

        def scan():
            pose = PoseStamped()
            pose.header.stamp, pose.header.frame_id = time_msg(1.0), "map"
            pose.pose = _pose(0.5, 5.5, 0.0)
            pose_pub.publish(pose)
            time.sleep(0.05)
            msg = PoseArray()
            msg.header.stamp, msg.header.frame_id = time_msg(1.0), "map"
            msg.poses = [_pose(5.5, 5.5, 0.0)]
            det_pub.publish(msg)

        def marked():
            return any(stamp_seconds(g.header.stamp) == 1.0 and g.data[5 * 10 + 5] == 100 for g in grids)

        clock(1.0)
        for _ in range(10):
            scan()
            deadline = time.monotonic() + 3.0
            while not marked() and time.monotonic() < deadline:
                time.sleep(0.02)
            if marked():
                break
        assert marked(), (tmp_path / "decay.log").read_text()

        grid = GridInfo(0.0, 0.0, 1.0, 10, 10)
        p0 = 1.0 - 0.99**L
        offline = DecayMap(grid, TAU, p0, 10.0, math.pi / 3.0, hit=1.0, free=0.0)
        offline.update(1.0, (0.5, 5.5, 0.0), [(5.5, 5.5, 0.0)])
        g = next(g for g in grids if stamp_seconds(g.header.stamp) == 1.0 and g.data[55] == 100)
        assert (g.info.width, g.info.height, g.info.resolution, g.header.frame_id) == (10, 10, 1.0, "map")
        data = np.asarray(g.data).reshape(10, 10)
        assert data[5, 5] == 100 and data[5, 2] == 0 and data[0, 9] == round(100 * p0) == 18
        assert np.array_equal(data, encode_percent(offline.map_at(1.0)))
        want = offline.map_at(1.0).astype(np.float32).ravel()
        wait_for(
            lambda: any(np.array_equal(np.asarray(r.data, dtype=np.float32), want) for r in raws),
            10,
            "the raw map after the scan, exactly the offline one",
        )

        n = len(grids)
        for step in range(1, 21):
            clock(1.0 + 0.1 * step)
            time.sleep(0.02)
        wait_for(
            lambda: any(stamp_seconds(x.header.stamp) >= 2.0 for x in grids[n:]), 20, "a timer map after 2 s"
        )
        x = next(x for x in grids[n:] if stamp_seconds(x.header.stamp) >= 2.0)
        t = stamp_seconds(x.header.stamp)
        want = offline.map_at(t)  # t is the stamp to the nanosecond: equal up to that rounding
        assert want[5, 5] == pytest.approx(p0 + (1.0 - p0) * math.exp(-(t - 1.0) / TAU), rel=1e-12)
        assert np.array_equal(np.asarray(x.data).reshape(10, 10), encode_percent(want))
        wait_for(
            lambda: any(np.allclose(r.data, want.ravel(), rtol=1e-6, atol=0) for r in raws[n:]),
            10,
            "its raw map",
        )
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()
