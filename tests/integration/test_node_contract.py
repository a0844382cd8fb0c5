"""The node's ROS interface (docs/INTERFACE.md) as an rclpy peer sees it over real DDS.

Test idea: start the real `probmap_node` and check, from an rclpy node, what a user relies on.
The graph shows every topic with its type and QoS; a subscriber that joins after the map was
published still receives it (transient local), with the OccupancyGrid geometry of the field and,
before any detection, Map_T = 1 - (1 - cell_area/|R|)^l in every cell (eq. 3 with every
obstacle uniform); on simulated time, scripted scans yield one association status per detection
whose `p_error` equals eq. 10 (matched) or eq. 11 (new) recomputed from the status's own `p_i`
values, with `threshold` = 1/(2*pi*|R|) = 1/(4800*pi); markers show each detected obstacle; and
SIGTERM or SIGINT stops the node with exit code 0, its participant leaving the graph.
"""

import os
import signal
import subprocess

import numpy as np
import pytest
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import Float32MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from conftest import wait_for
from integration.probe import FIELD_AREA, OBSTACLES, THRESHOLD, CELL_AREA, MESSAGE_TIMEOUT

FLOAT_KEYS_ALWAYS = ["x", "y", "yaw", "threshold", "p_best", "p_error"]
KEYS_IN_ORDER_HEAD = [
    "scan_stamp",
    "detection_index",
    "x",
    "y",
    "yaw",
    "decision",
    "obstacle",
    "threshold",
    "best",
    "p_best",
]


def test_every_topic_appears_with_its_type_and_qos(probmap, graph, ros_node):
    node = probmap(namespace="/", node_name="probmap")
    expected = {
        "/pose": "geometry_msgs/msg/PoseStamped",
        "/detections": "geometry_msgs/msg/PoseArray",
        "/probability_map": "nav_msgs/msg/OccupancyGrid",
        "/probability_map_raw": "std_msgs/msg/Float32MultiArray",
        "/beliefs_raw": "std_msgs/msg/Float32MultiArray",
        "/association": "diagnostic_msgs/msg/DiagnosticArray",
        "/obstacles": "visualization_msgs/msg/MarkerArray",
        "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    }
    expected.update(
        {f"/beliefs/obstacle_{i}": "nav_msgs/msg/OccupancyGrid" for i in range(1, OBSTACLES + 1)}
    )
    graph.wait_topics(expected)
    assert "/beliefs/obstacle_9" not in graph.topics()
    # No second, wrong type on /clock (ros2-client's spinner would add builtin_interfaces/Time).
    assert "/clock" not in graph.topics() or graph.topics()["/clock"] == ["rosgraph_msgs/msg/Clock"]
    assert "/probmap" in graph.nodes()

    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    def offered(topic):
        infos = [i for i in ros_node.get_publishers_info_by_topic(topic) if i.node_name == "probmap"]
        assert len(infos) == 1, f"{topic}: {infos}"
        return infos[0].qos_profile

    for topic in ["/probability_map", "/probability_map_raw", "/beliefs_raw", "/beliefs/obstacle_1"]:
        q = offered(topic)
        assert q.reliability == ReliabilityPolicy.RELIABLE, topic
        assert q.durability == DurabilityPolicy.TRANSIENT_LOCAL, topic
    for topic in ["/association", "/obstacles", "/diagnostics"]:
        q = offered(topic)
        assert q.reliability == ReliabilityPolicy.RELIABLE, topic
        assert q.durability == DurabilityPolicy.VOLATILE, topic
    for topic in ["/pose", "/detections"]:
        subs = [i for i in ros_node.get_subscriptions_info_by_topic(topic) if i.node_name == "probmap"]
        assert len(subs) == 1
        assert subs[0].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT, topic
    assert node.alive()


def test_a_late_subscriber_gets_the_uniform_prior_map(probmap):
    node = probmap()
    # The node has reported its health, so its first maps were published before these exist.
    node.wait_health(lambda h: True)
    grid_sub = node.latched(OccupancyGrid, "probability_map")
    raw_sub = node.latched(Float32MultiArray, "probability_map_raw")
    belief_sub = node.latched(OccupancyGrid, "beliefs/obstacle_3")
    beliefs_raw_sub = node.latched(Float32MultiArray, "beliefs_raw")

    grid = grid_sub.wait(lambda m: True, what="the latched probability_map")
    assert grid.header.frame_id == "map"
    assert (grid.info.width, grid.info.height) == (60, 40)
    assert grid.info.resolution == pytest.approx(1.0)
    assert (grid.info.origin.position.x, grid.info.origin.position.y) == (-30.0, -20.0)
    assert grid.info.origin.orientation.w == 1.0
    data = np.array(grid.data, dtype=np.int16)
    assert data.size == 2400
    assert data.min() >= 0 and data.max() <= 100

    # Eq. 3 with all l obstacles undetected (uniform over R): every cell holds the same value.
    uniform = 1.0 - (1.0 - CELL_AREA / FIELD_AREA) ** OBSTACLES
    raw = raw_sub.wait(lambda m: True, what="the latched probability_map_raw")
    dims = [(d.label, d.size, d.stride) for d in raw.layout.dim]
    assert dims == [("row", 40, 2400), ("col", 60, 60)]
    values = np.array(raw.data, dtype=np.float64)
    assert values.size == 2400
    np.testing.assert_allclose(values, uniform, rtol=1e-6)
    assert np.all(data == round(100 * uniform))

    # P_i(c) of an undetected obstacle is cell_area/|R| everywhere.
    belief = belief_sub.wait(lambda m: True, what="the latched beliefs/obstacle_3")
    assert np.all(np.array(belief.data) == round(100 * CELL_AREA / FIELD_AREA))
    beliefs = beliefs_raw_sub.wait(lambda m: True, what="the latched beliefs_raw")
    dims = [(d.label, d.size, d.stride) for d in beliefs.layout.dim]
    assert dims == [("obstacle", 8, 8 * 2400), ("row", 40, 2400), ("col", 60, 60)]
    np.testing.assert_allclose(np.array(beliefs.data), CELL_AREA / FIELD_AREA, rtol=1e-6)


def eq_10(p, p_k, l, m):
    a = 1.0 / THRESHOLD
    return 1.0 - a * p_k / (a * sum(p) + (l - m))


def eq_11(p, l, m):
    a = 1.0 / THRESHOLD
    return a * sum(p) / (a * sum(p) + (l - m))


def check_status(s, index):
    """Every key of docs/INTERFACE.md, floats in %.9e, p_error recomputed from the status itself."""
    v = s["values"]
    assert s["name"] == "probmap/association"
    assert s["keys"][: len(KEYS_IN_ORDER_HEAD)] == KEYS_IN_ORDER_HEAD
    assert int(v["detection_index"]) == index
    for key in FLOAT_KEYS_ALWAYS + [k for k in v if k.startswith("p_")]:
        assert v[key] == "%.9e" % float(v[key]), f"{key} = {v[key]!r} is not %.9e"
    assert v["threshold"] == "%.9e" % THRESHOLD
    m = int(v["detected_before"])
    p = {int(k[2:]): float(x) for k, x in v.items() if k[2:].isdigit() and k.startswith("p_")}
    assert len(p) == m, "one p_i per obstacle in D"
    decision = v["decision"]
    if decision in ("matched", "forced"):
        k = int(v["best"])
        assert int(v["obstacle"]) == k
        assert float(v["p_best"]) == p[k] == max(p.values())
        want = eq_10(list(p.values()), p[k], OBSTACLES, m)
        assert float(v["p_error"]) == pytest.approx(want, rel=1e-6, abs=1e-12)
        # Eq. 9's bounds as printed. The upper one holds for any match (a * p_k > 1 and p_k the
        # largest p_i); the lower one only while the other p_i are not far below threshold.
        lower, upper = float(v["p_error_lower"]), float(v["p_error_upper"])
        assert lower == pytest.approx((OBSTACLES - 1) / (p[k] / THRESHOLD + OBSTACLES - 1), rel=1e-6)
        assert upper == pytest.approx((OBSTACLES - 1) / OBSTACLES, rel=1e-6)
        if decision == "matched":
            assert float(v["p_error"]) <= upper + 1e-9
    elif decision in ("new", "tentative"):
        want = eq_11(list(p.values()), OBSTACLES, m)
        assert float(v["p_error"]) == pytest.approx(want, rel=1e-6, abs=1e-12)
    else:
        pytest.fail(f"unexpected decision {decision}: {s['message']}")
    assert s["level"] == (1 if decision == "forced" else 0)
    return decision, v


def test_scans_yield_statuses_whose_p_error_is_eq_10_or_11(probmap):
    node = probmap(sim=True)
    t0 = 1000.0
    node.set_clock(t0)
    node.send_pose(t0, -20.0, 0.0, 0.0)
    node.wait_counter("poses_received", 1)

    # Nothing detected yet: a detection 5 m ahead of the vehicle is a new obstacle, P(error) 0.
    node.send_scan(t0, [(-15.0, 0.0, 0.0)])
    (first,) = node.wait_association(t0)
    decision, v = check_status(first, 0)
    assert decision == "new" and v["obstacle"] == "1" and v["best"] == "none"
    assert first["message"] == "new obstacle 1"
    assert float(v["p_error"]) == 0.0
    assert v["scan_stamp"] == "1000.000000000"

    # Half a second later: one detection where obstacle 1 is predicted (5 m/s along +x) and one
    # 4 m to the side of it, beyond its reach in 0.5 s.
    t1 = t0 + 0.5
    node.set_clock(t1)
    node.send_pose(t1, -20.0, 0.0, 0.0)
    node.wait_counter("poses_received", 2)
    node.send_scan(t1, [(-12.5, 0.0, 0.0), (-12.0, -4.0, 0.0)])
    statuses = node.wait_association(t1)
    assert len(statuses) == 2
    (d0, v0), (d1, v1) = [check_status(s, i) for i, s in enumerate(statuses)]
    assert d0 == "matched" and v0["obstacle"] == "1"
    assert float(v0["p_1"]) > THRESHOLD
    assert d1 == "new" and v1["obstacle"] == "2"
    assert int(v0["detected_before"]) == int(v1["detected_before"]) == 1

    # The markers show both obstacles: DELETEALL first, then four shapes each.
    def two_obstacles(msg):
        ids = {m.id for m in msg.markers if m.action == Marker.ADD}
        return ids == {1, 2}

    markers = node.markers.wait(two_obstacles, what="markers of obstacles 1 and 2")
    assert markers.markers[0].action == Marker.DELETEALL
    spheres = {m.id: m for m in markers.markers if m.ns == "probmap/mean"}
    assert spheres[1].pose.position.x == pytest.approx(-12.5, abs=1.0)
    assert {m.ns for m in markers.markers[1:]} == {
        "probmap/mean",
        "probmap/covariance",
        "probmap/heading",
        "probmap/label",
    }
    assert node.alive()


def test_the_map_follows_the_detections_after_each_scan(probmap):
    node = probmap(sim=True)
    t0 = 50.0
    node.set_clock(t0)
    node.send_pose(t0, 0.0, 0.0, 0.0)
    node.wait_counter("poses_received", 1)
    raw_sub = node.latched(Float32MultiArray, "probability_map_raw")
    # At the centre of cell (35, 20), so that eq. 1 peaks in that one cell.
    node.send_scan(t0, [(5.5, 0.5, 0.0)])
    node.wait_association(t0)
    # Eq. 1 with sigma_xy 0.5 m puts about half the mass in the detection's cell.
    raw = raw_sub.wait(lambda m: max(m.data) > 0.1, what="a map with the detected obstacle")
    values = np.array(raw.data).reshape(40, 60)
    iy, ix = np.unravel_index(np.argmax(values), values.shape)
    # Cell (ix, iy) covers [-30 + ix, -29 + ix) x [-20 + iy, -19 + iy): row-major, x fastest.
    assert (ix, iy) == (35, 20)
    assert np.all((values >= 0.0) & (values <= 1.0))


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_the_node_with_exit_code_0_and_it_leaves_the_graph(probmap, graph, sig):
    node = probmap()
    wait_for(lambda: node.fqn in graph.nodes(), MESSAGE_TIMEOUT, f"{node.fqn} in the graph")
    assert node.proc.stop(sig, timeout=10.0) == 0
    # stop() closed the log; read the file.
    assert "shutting down" in node.proc.log_path.read_text()
    wait_for(lambda: node.fqn not in graph.nodes(), MESSAGE_TIMEOUT, f"{node.fqn} to leave the graph")


def test_diagnostics_report_health_at_about_one_hertz(probmap):
    node = probmap()
    first = node.wait_health(lambda h: True)
    assert first["level"] == 0 and first["message"] == "running"
    for key in [
        "step_time_last_s",
        "scans_applied",
        "scans_dropped_stale",
        "scans_rejected",
        "last_pose_age_s",
        "last_scan_age_s",
        "detections_rejected",
        "poses_rejected",
    ]:
        assert key in first["values"], key
    count = len(node.healths())
    wait_for(lambda: len(node.healths()) >= count + 2, 5.0, "two more health reports")


# Runs the node alone in a nested network namespace holding loopback and a veth pair (linked to
# nothing), and prints the interfaces whose multicast groups include DDS discovery's 239.255.0.1
# and the UDP ports the node bound, then stops it with SIGINT and prints its exit code.
NETWORK_PROBE = r"""
ip link set lo up && ip link set lo multicast on
ip link add v0 type veth peer name v1 && ip addr add 10.213.0.1/24 dev v0
ip link set v1 up && ip link set v0 up && ip link set v0 multicast on
"$1" --ros-args >/dev/null 2>&1 &
pid=$!
for i in $(seq 100); do ip maddr show dev lo | grep -q 239.255.0.1 && break; sleep 0.1; done
for dev in lo v0; do ip maddr show dev $dev | grep -q 239.255.0.1 && echo "joined $dev"; done
ss -uanp | grep "pid=$pid," | sed -E 's/.*:([0-9]+) +[0-9.*]+:.*/port \1/'
kill -INT $pid; wait $pid; echo "exit $?"
"""


@pytest.mark.parametrize(
    "env, joins_veth",
    [
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}, False),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, True),
        ({"ROS_LOCALHOST_ONLY": "1"}, False),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_LOCALHOST_ONLY": "1"}, True),
    ],
)
def test_domain_id_is_honoured_and_localhost_keeps_dds_on_loopback(node_binary, env, joins_veth):
    base = {k: v for k, v in os.environ.items() if not k.startswith("ROS_")}
    run = subprocess.run(
        ["unshare", "--net", "--", "bash", "-c", NETWORK_PROBE, "_", str(node_binary)],
        env={**base, "ROS_DOMAIN_ID": "42", **env},
        capture_output=True,
        text=True,
        timeout=60,
    )
    lines = run.stdout.split("\n")
    assert "joined lo" in lines, run.stdout + run.stderr
    assert ("joined v0" in lines) == joins_veth, run.stdout
    # RTPS well-known ports: 7400 + 250 * domain (+ 1 multicast user, + 10/11 unicast).
    ports = {int(line.split()[1]) for line in lines if line.startswith("port ")}
    assert {7400 + 250 * 42, 7400 + 250 * 42 + 1} <= ports, run.stdout
    assert "exit 0" in lines
