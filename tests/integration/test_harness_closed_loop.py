"""The simulator's closed loop over real DDS: goals out, plans in, pure pursuit, the mission record.

Test idea: a hand-made planner (an rclpy node, not probmap_planner) answers each `goal` with a
`plan` from where the leg starts (home, then the target: the vehicle holds within the goal
tolerance of it): straight to the target on the way out, L-shaped (one right-angled corner at
(20, 15)) on the way home. The simulator, with `--follow-plan`, must fly them by the pursuit
law worked by hand: it holds where it is until each leg's plan comes, then, while the lookahead
point is on its own straight segment, flies 0.4 m (8 m/s x 0.05 s) a step exactly along it; it
stops exactly on each plan's end. Its recorded poses pass within 0.25 m of points every 5 m along
both paths and within lookahead / 2 of the corner (pure pursuit cuts corners by less,
tests/test_pursuit.py), and it reaches both goals, so the mission record says `done`
with a mission time no shorter than its track flown at 8 m/s. The obstacles must be those of
the same seed flown blind (the streams are the vehicle's own), and the record's collision
count must be the encounters it reports. Waits are bounded; nothing is timed in wall seconds.
"""

import math
import threading

import numpy as np
import pytest

CORNER = (20.0, 15.0)


class HandPlanner:
    """Answers `goal` with a `plan` from the leg's start (module doc), stamped with the goal's
    stamp, its poses with the times of flight at `speed`."""

    def __init__(self, node, speed: float = 8.0, home=(-25.0, 0.0)):
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Path

        from harness.rosutil import MAP_QOS_SUB

        self.node, self.speed, self.start = node, speed, home
        self.paths: list[np.ndarray] = []
        self.pub = node.create_publisher(Path, "plan", 10)  # rclpy's default: reliable, volatile
        node.create_subscription(PoseStamped, "goal", self._on_goal, MAP_QOS_SUB)

    def _on_goal(self, msg) -> None:
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Path

        from harness.rosutil import stamp_seconds, time_msg

        goal = (msg.pose.position.x, msg.pose.position.y)
        corners = [self.start, goal] if goal[0] > 0 else [self.start, CORNER, goal]
        self.start = goal
        points = _densify(corners, 1.0)
        t0 = stamp_seconds(msg.header.stamp)
        path = Path()
        path.header.stamp, path.header.frame_id = msg.header.stamp, "map"
        s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))))
        for (x, y), si in zip(points, s):
            p = PoseStamped()
            p.header.stamp, p.header.frame_id = time_msg(t0 + si / self.speed), "map"
            p.pose.position.x, p.pose.position.y = float(x), float(y)
            p.pose.orientation.w = 1.0
            path.poses.append(p)
        self.pub.publish(path)
        self.paths.append(np.asarray(corners, dtype=float))


def _densify(corners, spacing: float) -> np.ndarray:
    """Points every `spacing` m (about) along the polyline through `corners`, corners included."""
    out = [np.asarray(corners[0], dtype=float)]
    for a, b in zip(corners[:-1], corners[1:]):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        n = max(1, int(math.ceil(np.hypot(*(b - a)) / spacing)))
        out += [a + (b - a) * k / n for k in range(1, n + 1)]
    return np.array(out)


def _distance_to_track(poses: np.ndarray, p) -> float:
    """Least distance from the polyline through the (n, 2) `poses` to the point `p`."""
    p = np.asarray(p, dtype=float)
    a, b = poses[:-1], poses[1:]
    d = b - a
    dd = np.maximum((d * d).sum(axis=1), 1e-300)
    u = np.clip(((p - a) * d).sum(axis=1) / dd, 0.0, 1.0)
    return float(np.min(np.hypot(*(a + u[:, None] * d - p).T)))


def _check_the_pursuit_law(flown: np.ndarray, out: np.ndarray, back: np.ndarray) -> None:
    """The poses flown against pure pursuit worked by hand (harness.pursuit's module doc) on the
    two plans: with the lookahead point on the vehicle's own straight segment, each 0.05 s step
    is 0.4 m exactly along the segment; before a leg's plan comes, steps are 0 (holding)."""
    from harness.pursuit import LOOKAHEAD

    reach = 8.0 * 0.05
    steps = np.hypot(*np.diff(flown, axis=0).T)
    at_target = np.flatnonzero(np.hypot(*(flown - out[-1]).T) < 1e-9)
    assert at_target.size, "the vehicle reached the target exactly (it stops on a plan's end)"
    turn = at_target[0]
    # Outbound, straight along y = 0: hold at home, then 0.4 m a step in +x, the last step onto
    # the target (the arrival is within tolerance 0.05 m: the goal switches there).
    first_move = int(np.argmax(steps > 0))
    assert flown[: first_move + 1] == pytest.approx(np.tile(out[0], (first_move + 1, 1)), abs=1e-12), "held at home"
    assert np.all(np.abs(flown[: turn + 1, 1]) < 1e-9), "on the straight line"
    assert steps[first_move : turn - 1] == pytest.approx(reach, abs=1e-9)
    assert 0 < steps[turn - 1] <= reach + 1e-9 and np.all(np.diff(flown[: turn + 1, 0]) >= 0)
    # Return, first segment (25, 0) -> CORNER: held at the target until its plan, then on the
    # segment at 0.4 m a step while the lookahead point is still on it.
    seg = out[-1], np.asarray(CORNER)
    unit = (seg[1] - seg[0]) / np.hypot(*(seg[1] - seg[0]))
    leave = turn + int(np.argmax(steps[turn:] > 0))
    k = leave
    while np.dot(flown[k] - seg[0], unit) + LOOKAHEAD <= np.hypot(*(seg[1] - seg[0])):
        off = flown[k + 1] - seg[0]
        assert abs(off[0] * unit[1] - off[1] * unit[0]) < 1e-9, ("off the segment", k)
        assert steps[k] == pytest.approx(reach, abs=1e-9), k
        k += 1
    assert k - leave >= int((np.hypot(*(seg[1] - seg[0])) - LOOKAHEAD) / reach), "the segment was checked"
    held = flown[turn : leave + 1]
    assert held == pytest.approx(np.tile(out[-1], (len(held), 1)), abs=1e-9), "held at the target until its plan"
    assert flown[-1] == pytest.approx(back[-1], abs=1e-9), "stopped on the plan's end: home"


def test_the_vehicle_flies_the_plans_home_and_back(ros_node, tmp_path):
    import rclpy
    from rclpy.parameter import Parameter

    from conftest import wait_for
    from harness.bag import load_run
    from harness.pursuit import LOOKAHEAD
    from harness.recorder import Recorder, default_topics
    from harness.roboflag import World, WorldConfig
    from harness.rosutil import spinning
    from harness.sim_node import SimNode, SimOptions

    world = WorldConfig(seed=9)
    options = SimOptions(
        world=world, duration=60.0, rate=10.0, follow_plan=True, until_done=True, goal_tolerance=0.05
    )
    planner = HandPlanner(ros_node)
    sim = SimNode(options, name="sim_closed_loop")
    rec_node = rclpy.create_node("rec_closed_loop", parameter_overrides=[Parameter("use_sim_time", value=True)])
    with (
        Recorder(rec_node, tmp_path / "bag", default_topics(world.obstacle_count)) as rec,
        spinning(sim, rec_node),
    ):
        wait_for(lambda: sim.vehicles[0].plan_sub.get_publisher_count() > 0, 20, "the planner's plan")
        wait_for(lambda: sim.vehicles[0].goal_pub.get_subscription_count() > 1, 20, "the planner's goal")
        topics = ["/pose", "/detections", "/ground_truth", "/mission", "/clock", "/goal", "/plan"]
        wait_for(lambda: all(rec.publisher_counts()[t] > 0 for t in topics), 20, "the recorder to match")
        sim.run(threading.Event())
        assert rec.wait_for_counts({**sim.published, "/plan": 2}, 60), (rec.counts, sim.published)
    sim.destroy_node()
    rec_node.destroy_node()

    run = load_run(tmp_path / "bag")
    summary = run.mission_summary()[""]
    assert (summary.mode, summary.phase, summary.done, summary.plans) == ("follow_plan", "done", True, 2)
    out, back = planner.paths
    assert out[0] == pytest.approx((-25.0, 0.0)) and out[-1] == pytest.approx((25.0, 0.0))
    assert back[0] == pytest.approx((25.0, 0.0)) and back[-1] == pytest.approx((-25.0, 0.0))
    assert [g[1:] for g in run.goals[""]] == [(25.0, 0.0), (-25.0, 0.0)]

    order = np.argsort(run.pose_t, kind="stable")
    flown = run.poses[order, :2]
    assert np.all(np.diff(run.pose_t[order]) > 0), "one pose per /clock step"
    _check_the_pursuit_law(flown, out, back)
    for corners in (out, back):
        for p in _densify(corners, 5.0):
            if any(np.allclose(p, c) for c in corners[1:-1]):
                assert _distance_to_track(flown, p) < LOOKAHEAD / 2, ("the corner", p)
            else:
                assert _distance_to_track(flown, p) < 0.25, p
    steps = np.hypot(*np.diff(flown, axis=0).T)
    assert np.all(steps <= 8.0 * 0.05 + 1e-9), "never faster than 8 m/s"
    # No faster than the track it flew at 8 m/s (the planned paths' length would not do: pure
    # pursuit cuts the corner, so the track is shorter than the plan by a timing-dependent bit).
    assert summary.mission_time >= steps.sum() / 8.0 - 0.05
    assert summary.mission_time <= options.duration

    # The obstacles are the seed's, whatever the vehicle did.
    replay = World(world)
    for stamp, truth in zip(run.truth_t, run.truth):
        assert stamp == pytest.approx(1.0 + replay.time)
        assert truth[:, :2] == pytest.approx(replay.truth()[:, :2], abs=1e-9)
        replay.advance()
    assert summary.collisions == sum(e.in_mission for e in run.encounters)
    assert summary.run_collisions == len(run.encounters)
    assert summary.closest_approach >= 0.0 and summary.collision_distance == 1.0
