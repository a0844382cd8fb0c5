"""`./run.sh demo --planner` over real DDS: probmap_node, probmap_planner and the simulator in
the loop, the vehicle flying the plan, the pictures drawing it.

Test idea: run the demo as a user does (`python -m harness.demo --planner`, the real node and
planner binaries) on seed 0, whose obstacles make the planner leave the straight line home ->
target. From the bag it records:
- the mission (the simulator's own record) was flown by the plan and is done: home -> target ->
  home, a mission time no shorter than the straight legs at 8 m/s, plans followed;
- the vehicle followed the plans: it held at home until the first scan's plan came, and every pose it
  flew lies within the pursuit's lookahead (2 m) of the plan it was following (the last received
  of those stamped before the pose that end at the leg's goal: pure pursuit flies at a point on
  the path `lookahead` ahead, and a new plan starts at the centre of the vehicle's cell, so it
  strays little; under 0.7 m on this seed), while its track leaves the straight line by more
  than that (so a vehicle on the fixed route could not pass);
- `mission_strip.png` shows the plan: magenta (pictures.PLAN_COLOUR) pixels, which a picture
  without a plan has none of (test_harness_pictures.py).
Nothing is timed in wall seconds; the demo takes about ten.
"""

import subprocess
import sys

import numpy as np
import pytest

HOME, TARGET = (-25.0, 0.0), (25.0, 0.0)


def _distance_to_polyline(points: np.ndarray, p) -> float:
    if len(points) == 1:
        return float(np.hypot(*(points[0] - p)))
    a, b = points[:-1], points[1:]
    d = b - a
    dd = np.maximum((d * d).sum(axis=1), 1e-300)
    u = np.clip(((p - a) * d).sum(axis=1) / dd, 0.0, 1.0)
    return float(np.min(np.hypot(*(a + u[:, None] * d - p).T)))


def plan_followed(run, t: float, goal):
    """The plan the vehicle flew by into the pose at `t`: the last received of those stamped
    before `t` that end at the leg's goal (a plan for the return leg is stamped with the maps it
    was made on, which can be older than the outbound plan still flown)."""
    plans = [
        p for p in run.plans[""] if p.stamp <= t - 1e-3 and np.hypot(*(p.points[-1] - goal)) <= 1.0
    ]
    return plans[-1]


def magenta_pixels(path) -> int:
    import matplotlib.image

    rgb = matplotlib.image.imread(path)[:, :, :3]
    return int(np.sum((rgb[:, :, 0] > 0.9) & (rgb[:, :, 1] < 0.1) & (rgb[:, :, 2] > 0.9)))


@pytest.fixture(scope="module")
def planner_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("planner_demo") / "out"
    done = subprocess.run(
        [sys.executable, "-m", "harness.demo", "--out", str(out), "--planner", "--duration", "40", "--seed", "0"],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    return out, done.stdout


def test_the_demo_flies_the_plan_home_and_back(planner_demo):
    from harness.bag import load_run
    from harness.pursuit import LOOKAHEAD

    out, stdout = planner_demo
    assert "mission: done" in stdout and str(out / "probmap_planner.log") in stdout
    run = load_run(out / "bag")
    summary = run.mission_summary()[""]
    assert (summary.mode, summary.phase, summary.done) == ("follow_plan", "done", True)
    assert summary.plans >= 2 and len(run.plans[""]) >= summary.plans
    # The first goal is sent until the planner answers it (demo.wait_for_planner), then home.
    goals = [g[1:] for g in run.goals[""]]
    assert [g for k, g in enumerate(goals) if k == 0 or g != goals[k - 1]] == [TARGET, HOME]
    assert summary.mission_time >= 2 * (50.0 - 1.0) / 8.0 - 0.05, "no faster than 8 m/s"
    assert summary.collisions == sum(e.in_mission for e in run.encounters)

    order = np.argsort(run.pose_t, kind="stable")
    times, flown = run.pose_t[order], run.poses[order, :2]
    first_plan = min(p.stamp for p in run.plans[""] if p.stamp >= run.start_time - 1e-6)
    before = flown[times <= first_plan + 1e-6]
    assert len(before) and np.allclose(before, HOME), "held at home until the first plan"
    end = run.start_time + summary.mission_time
    switch = min(g[0] for g in run.goals[""] if g[1:] == HOME)
    strays = []
    for t, p in zip(times, flown):
        if t <= first_plan + 1e-6 or t > end + 1e-6:
            continue
        strays.append(_distance_to_polyline(plan_followed(run, t, TARGET if t <= switch else HOME).points, p))
    assert len(strays) > 100 and max(strays) <= LOOKAHEAD, max(strays)
    assert np.max(np.abs(flown[:, 1])) > LOOKAHEAD, "the plan left the straight route (seed 0)"


def test_the_pictures_draw_the_plan_over_the_map(planner_demo):
    out, stdout = planner_demo
    strip = out / "mission_strip.png"
    assert str(strip) in stdout
    assert magenta_pixels(strip) > 500, "the plan is drawn"
