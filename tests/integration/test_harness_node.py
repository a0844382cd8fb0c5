"""The harness end to end with probmap_node ($PROBMAP_NODE) over real DDS.

Test idea: drive the real binary the way a user does. (1) A short demo run produces every
output, and the bag it records holds every topic of docs/INTERFACE.md with the two encodings of each
map agreeing cell for cell. (2) The paper's Figure 3 situations, scripted with exact detections
at exact sim times whose outcome follows from the dynamics alone: an obstacle cannot travel
farther than v_m * t, so a detection beyond that reach of every tracked obstacle must be `new`
with p_i below the threshold 1/(2*pi*|R|); a detection where a tracked obstacle must be is
`matched`, and its P(error) is eq. 10 of the published p_i, within the eq. 9 bounds. (3) A node
killed with SIGKILL mid-run and started again: the simulator and the recorder carry on, and the
new node starts from nothing (its first decision is `new` with no obstacle detected before).
(4) A 400 x 400 grid whose map and raw beliefs reach an rclpy subscriber intact: before any
detection every cell holds the uniform prior exactly (P_i = cell_area/|R|, Map_T = 1 - (1 -
cell_area/|R|)^l).
"""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.demo import node_parameters, ros_arguments
from harness.roboflag import WorldConfig

PAPER = WorldConfig()
THRESHOLD = 1.0 / (2 * math.pi * PAPER.area)
"""p_i of an undetected obstacle in the (x, y, theta) reading (docs/MODEL.md): 1/(4800 pi)."""


def paper_node(start_probmap, **extra):
    params = {**node_parameters(PAPER), **extra}
    return start_probmap(*ros_arguments(params))


@pytest.fixture
def scripted(ros_node, start_probmap):
    from harness.testing import ScriptedScans

    node = paper_node(start_probmap)
    s = ScriptedScans(ros_node)
    try:
        s.wait_ready()
    except TimeoutError:
        pytest.fail(f"node did not come up; its output:\n{node.output()}")
    s.idle(0.5, 0.9)
    yield s
    assert node.alive(), f"the node died:\n{node.output()}"


def test_demo_writes_bag_pictures_and_scorecard(node_binary, tmp_path):
    out = tmp_path / "out"
    done = subprocess.run(
        [sys.executable, "-m", "harness.demo", "--out", str(out), "--duration", "25", "--seed", "1"],
        capture_output=True,
        text=True,
        timeout=240,
        env={**os.environ, "PROBMAP_NODE": str(node_binary)},
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "scorecard of" in done.stdout and "written:" in done.stdout
    assert "sim t" in done.stderr, "progress is shown"
    for name in (
        "figure1.png",
        "mission_strip.png",
        "scorecard.json",
        "probmap_node.log",
        "bag/metadata.yaml",
    ):
        assert (out / name).exists(), name
    assert list(out.glob("figure3_*.png")), "at least one Figure 3 situation"
    card = json.loads((out / "scorecard.json").read_text())
    assert card["counts"]["scans"] == 51
    assert sum(card["counts"]["decisions"].values()) == card["counts"]["detections"] > 0, (
        "a status per detection"
    )
    assert 0.0 <= card["brier"]["map"] < card["brier"]["uniform_prior"], "the map beats the uniform prior"

    from harness.bag import load_run

    run = load_run(out / "bag")
    for topic in (
        "/probability_map",
        "/probability_map_raw",
        "/beliefs_raw",
        "/association",
        "/obstacles",
        "/diagnostics",
        *(f"/beliefs/obstacle_{i}" for i in range(1, 9)),
    ):
        assert run.counts.get(topic, 0) > 0, topic
    assert all(m.paired and m.mismatch == 0.0 for m in run.maps), (
        "raw map == OccupancyGrid / 100 in every cell"
    )
    assert all(b.paired and b.mismatch == 0.0 for b in run.beliefs), "Map_T of the raw beliefs == the map"
    for m in run.maps:
        assert m.value.shape == (40, 60) and np.all((m.value >= 0) & (m.value <= 1))
    for b in run.beliefs:
        assert b.value.shape == (8, 40, 60)
        assert b.value.sum(axis=(1, 2)) == pytest.approx(np.ones(8), abs=1e-4), "each P_i sums to 1"
    assert all(d.decision in ("matched", "new", "forced", "tentative", "rejected") for d in run.decisions)
    assert all(not math.isnan(d.p_error) and 0.0 <= d.p_error <= 1.0 for d in run.decisions)

    from harness.bag import messages
    from harness.rosutil import status_values

    keys = {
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
        "detected_before",
        "p_error",
    }
    for _, _, msg in messages(out / "bag", ["/association"]):
        for status in msg.status:
            v = status_values(status)
            assert status.name == "probmap/association"
            assert keys - {"best", "p_best"} <= set(v), set(v)
            if v["decision"] == "matched":
                assert {"best", "p_best", "p_error_lower", "p_error_upper"} <= set(v)


def test_figure3_left_one_tracked_far_detection_is_new(scripted):
    (first,) = scripted.scan(1.0, (-25.0, 0.0, 0.0), [(-20.0, 0.0, 0.0)])
    assert (first.decision, first.detected_before) == ("new", 0)
    scripted.idle(1.1, 2.9)
    # 40 m from where obstacle 1 was 2 s ago: beyond v_m * 2 s = 10 m.
    (d,) = scripted.scan(3.0, (15.0, 0.0, 0.0), [(20.0, 0.0, 0.0)])
    assert d.decision == "new" and d.detected_before == 1 and d.obstacle != first.obstacle
    assert d.threshold == pytest.approx(THRESHOLD, rel=1e-6)
    assert d.p[first.obstacle] < d.threshold
    assert d.p_error <= 1e-3, "eq. 11 with p_1 ~ 0: almost surely a new obstacle"


def test_figure3_right_two_tracked_detection_elsewhere_is_new_with_p1_below_p2(scripted):
    (a,) = scripted.scan(1.0, (-29.0, -15.0, 0.0), [(-25.0, -15.0, 0.0)])
    (b,) = scripted.scan(2.0, (-5.0, 0.0, 0.0), [(0.0, 0.0, 0.0)])
    assert (a.decision, b.decision) == ("new", "new") and b.p[a.obstacle] < b.threshold
    scripted.idle(2.1, 9.9)
    # 21 m from obstacle 2 after 8 s (within reach, in the tail), 50 m from obstacle 1 after
    # 9 s (out of reach: 45 m).
    (d,) = scripted.scan(10.0, (10.0, 10.0, math.pi / 4), [(15.0, 15.0, math.pi / 4)])
    assert d.decision == "new" and d.detected_before == 2
    p1, p2 = d.p[a.obstacle], d.p[b.obstacle]
    assert p1 < p2 < d.threshold, (p1, p2, d.threshold)
    a_r = 2 * math.pi * PAPER.area
    assert d.p_error == pytest.approx(
        a_r * (p1 + p2) / (a_r * (p1 + p2) + PAPER.obstacle_count - 2), rel=1e-6, abs=1e-12
    )


def test_detection_on_a_tracked_obstacle_is_matched_with_p_error_in_eq9_bounds(scripted):
    l, a_r = PAPER.obstacle_count, 2 * math.pi * PAPER.area
    (first,) = scripted.scan(1.0, (-25.0, 0.0, 0.0), [(-20.0, 0.0, 0.0)])
    # Where it is after 0.5 s at v_m on its heading.
    (d,) = scripted.scan(1.5, (-25.0, 0.0, 0.0), [(-17.5, 0.0, 0.0)])
    assert d.decision == "matched" and d.obstacle == first.obstacle and d.detected_before == 1
    pk = d.p[d.obstacle]
    assert pk > d.threshold and d.p_best == pytest.approx(pk)
    # m = 1: eq. 10 is the eq. 9 lower bound exactly.
    assert d.p_error == pytest.approx(1 - a_r * pk / (a_r * pk + l - 1), rel=1e-6)
    assert d.p_error_lower == pytest.approx((l - 1) / (a_r * pk + l - 1), rel=1e-6)
    assert d.p_error_upper == pytest.approx((l - 1) / l, rel=1e-9)
    assert d.p_error_lower * (1 - 1e-6) <= d.p_error <= d.p_error_upper


def test_matched_among_two_tracked_is_eq10_within_eq9_bounds(scripted):
    l, a_r = PAPER.obstacle_count, 2 * math.pi * PAPER.area
    first = scripted.scan(1.0, (-25.0, 0.0, 0.0), [(-20.0, 1.0, 0.0), (-20.0, -1.0, 0.0)])
    assert [f.decision for f in first] == ["new", "new"] and first[0].obstacle != first[1].obstacle
    (d,) = scripted.scan(1.5, (-25.0, 0.0, 0.0), [(-17.5, 1.0, 0.0)])
    assert d.decision == "matched" and d.obstacle == first[0].obstacle and d.detected_before == 2
    total = sum(d.p.values())
    assert d.p_error == pytest.approx(1 - a_r * d.p[d.obstacle] / (a_r * total + l - 2), rel=1e-6)
    assert d.p_error_lower * (1 - 1e-6) <= d.p_error <= d.p_error_upper * (1 + 1e-9)


def test_node_killed_and_restarted_mid_run(start_probmap, rclpy_context, tmp_path):
    import signal

    from harness.bag import load_run
    from harness.scorecard import score
    from harness.sim_node import SimOptions
    from harness.testing import record_mission

    args = ros_arguments(node_parameters(PAPER))
    nodes = [start_probmap(*args)]
    events = {}

    def on_scan(sim):
        t = sim.sim_time - sim.options.start_time
        if "killed" not in events and t >= 6.0:
            nodes[0].proc.send_signal(signal.SIGKILL)
            nodes[0].proc.wait(timeout=10)
            events["killed"] = sim.sim_time
        elif "killed" in events and "restarted" not in events and t >= 8.0:
            nodes.append(start_probmap(*args))
            events["restarted"] = sim.sim_time

    options = SimOptions(world=WorldConfig(seed=2), duration=20.0, rate=4.0, sync=True, sync_timeout=0.5)
    sim = record_mission(tmp_path / "bag", options, on_scan=on_scan)
    assert nodes[0].proc.returncode == -signal.SIGKILL
    assert nodes[1].alive(), nodes[1].output()
    assert sim.scans == 41, "the simulator carried on"
    run = load_run(tmp_path / "bag")
    after = sorted(
        (d for d in run.decisions if d.stamp > events["restarted"]), key=lambda d: (d.stamp, d.index)
    )
    assert after, "the restarted node answered"
    assert after[0].decision == "new" and after[0].detected_before == 0, "the new node starts from nothing"
    assert any(g.stamp > events["restarted"] for g in run.grids), "maps of the restarted node recorded"
    assert any(g.stamp < events["killed"] for g in run.grids)
    assert score(run)["counts"]["scans"] == 41


def test_large_grid_reaches_rclpy_intact(ros_node, start_probmap):
    from nav_msgs.msg import OccupancyGrid
    from std_msgs.msg import Float32MultiArray

    from conftest import wait_for
    from harness.rosutil import MAP_QOS_SUB

    profile = os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE")
    assert profile and Path(profile).exists(), "the Fast DDS large-message profile (set by ./run.sh netns)"
    l, res = 2, 0.1
    node = start_probmap(
        *ros_arguments(
            {
                "field.length": 40.0,
                "field.width": 40.0,
                "field.origin_x": -20.0,
                "field.origin_y": -20.0,
                "resolution": res,
                "obstacle_count": l,
                "heading_bins": 8,
            }
        )
    )
    got = {}
    for topic, kind in (
        ("probability_map", OccupancyGrid),
        ("probability_map_raw", Float32MultiArray),
        ("beliefs_raw", Float32MultiArray),
    ):
        ros_node.create_subscription(kind, topic, lambda m, t=topic: got.setdefault(t, m), MAP_QOS_SUB)
    wait_for(lambda: len(got) == 3 or not node.alive(), 90, "the three map topics of a 400 x 400 grid")
    assert node.alive(), node.output()
    p_cell = res * res / 1600.0
    grid = got["probability_map"]
    assert (grid.info.width, grid.info.height, len(grid.data)) == (400, 400, 160_000)
    assert grid.info.resolution == pytest.approx(res)
    assert (grid.info.origin.position.x, grid.info.origin.position.y) == (-20.0, -20.0)
    assert set(grid.data) == {round(100 * (1 - (1 - p_cell) ** l))}
    raw = got["probability_map_raw"]
    assert [(d.label, d.size) for d in raw.layout.dim] == [("row", 400), ("col", 400)]
    values = np.asarray(raw.data, dtype=np.float64)
    assert values.size == 160_000
    assert values == pytest.approx(np.full(160_000, 1 - (1 - p_cell) ** l), rel=1e-5)
    beliefs = got["beliefs_raw"]
    assert [(d.label, d.size) for d in beliefs.layout.dim] == [("obstacle", l), ("row", 400), ("col", 400)]
    b = np.asarray(beliefs.data, dtype=np.float64)
    assert b.size == l * 160_000
    assert b == pytest.approx(np.full(b.size, p_cell), rel=1e-5)
