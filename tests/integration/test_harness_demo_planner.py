"""`./run.sh demo --planner` over real DDS: probmap_node, probmap_planner and the simulator in
the loop, the vehicle flying the plan, the pictures drawing it.

Test idea: run the demo as a user does (`python -m harness.demo --planner`, the real node and
planner binaries) on seed 0, whose obstacles make the planner leave the straight line home ->
target. From the bag it records:
- the mission (the simulator's own record) was flown by the plan and is done: home -> target ->
  home, a mission time no shorter than the straight legs at 8 m/s, plans followed;
- the vehicle followed the plans: it held at home until the first plan came, and every pose it
  flew lies within the pursuit's lookahead (2 m) of the plan it was following (the newest
  stamped before the pose: pure pursuit flies at a point on the path `lookahead` ahead, so it
  never strays farther), while its track leaves the straight line by more than that (so a
  vehicle on the fixed route could not pass);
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
    assert [g[1:] for g in run.goals[""]] == [TARGET, HOME]
    assert summary.mission_time >= 2 * (50.0 - 1.0) / 8.0 - 0.05, "no faster than 8 m/s"
    assert summary.collisions == sum(e.in_mission for e in run.encounters)

    order = np.argsort(run.pose_t, kind="stable")
    times, flown = run.pose_t[order], run.poses[order, :2]
    first_plan = min(p.stamp for p in run.plans[""])
    before = flown[times <= first_plan + 1e-6]
    assert len(before) and np.allclose(before, HOME), "held at home until the first plan"
    end = run.start_time + summary.mission_time
    strays = []
    for t, p in zip(times, flown):
        if t <= first_plan + 1e-6 or t > end + 1e-6:
            continue
        plan = run.plan_before("", t - 1e-3)
        strays.append(_distance_to_polyline(plan.points, p))
    assert len(strays) > 100 and max(strays) <= LOOKAHEAD, max(strays)
    assert np.max(np.abs(flown[:, 1])) > LOOKAHEAD, "the plan left the straight route (seed 0)"


def test_the_pictures_draw_the_plan_over_the_map(planner_demo):
    out, stdout = planner_demo
    strip = out / "mission_strip.png"
    assert str(strip) in stdout
    assert magenta_pixels(strip) > 500, "the plan is drawn"
