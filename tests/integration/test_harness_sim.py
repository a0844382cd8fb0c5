"""The RoboFlag simulator against the paper's section 5.1, and on ROS topics.

Test idea: the world is seeded, so its statistics can be checked against the values of section
5.1/5.2 with tolerances derived from the sample sizes (4 standard errors, or the 1% critical
value of a Kolmogorov-Smirnov test): obstacles move at exactly v_m along their heading unless
they switch or arrive, switches are a Poisson process of rate lambda (exponential intervals of
mean 1/lambda), targets and starts are uniform over R; the sensor sees only its cone, with
detection probability P_d and the stated noise. Then the node version is run over DDS and what
it published (recorded into a bag) is compared with an independent replay of the same seed.
"""

import math

import numpy as np
import pytest

from harness.roboflag import World, WorldConfig, to_map_frame, to_vehicle_frame, wrap_pi

SECONDS = 500.0


def ks_uniform(samples: np.ndarray, lo: float, hi: float) -> float:
    """Kolmogorov-Smirnov distance of samples from the uniform law on [lo, hi]."""
    u = np.sort((np.asarray(samples) - lo) / (hi - lo))
    n = len(u)
    return float(max(np.max(np.arange(1, n + 1) / n - u), np.max(u - np.arange(n) / n)))


def ks_critical(n: int) -> float:
    """1% critical value of the one-sample KS statistic."""
    return 1.63 / math.sqrt(n)


@pytest.fixture(scope="module")
def long_run():
    world = World(WorldConfig(seed=11))
    steps = []
    for _ in range(int(SECONDS / world.config.dt)):
        before = world.positions.copy(), world.targets.copy(), world.headings.copy(), len(world.switch_log)
        world.advance()
        steps.append((before, world.positions.copy(), world.switch_log[before[3] :]))
    return world, steps


def test_obstacles_move_at_v_m_along_their_heading_until_they_switch_or_arrive(long_run):
    world, steps = long_run
    c = world.config
    full = c.speed * c.dt
    straight = 0
    for (p0, targets, headings, _), p1, switches in steps:
        moved = np.hypot(*(p1 - p0).T)
        assert np.all(moved <= full + 1e-9), "no obstacle is faster than v_m"
        switched = {i - 1 for _, i in switches}
        for i in range(c.obstacle_count):
            if i in switched:
                continue
            to_target = np.hypot(*(targets[i] - p0[i]))
            if to_target <= full:
                assert np.allclose(p1[i], targets[i]), "an obstacle reaching its target stops there"
            else:
                straight += 1
                assert moved[i] == pytest.approx(full, abs=1e-9)
                step = (p1[i] - p0[i]) / full
                assert step == pytest.approx([math.cos(headings[i]), math.sin(headings[i])], abs=1e-9)
    # P(no switch in a step) = exp(-lambda dt) = 0.449: most no-switch steps are straight moves.
    assert straight > 0.3 * len(steps) * c.obstacle_count


def test_switches_are_poisson_with_rate_lambda(long_run):
    world, _ = long_run
    lam = world.config.switch_rate
    intervals = []
    for i in range(1, world.config.obstacle_count + 1):
        times = np.array([t for t, j in world.switch_log if j == i])
        intervals.extend(np.diff(times))
    intervals = np.array(intervals)
    n = len(intervals)
    assert n > 5000
    # Mean 1/lambda = 0.625 s, standard error (1/lambda)/sqrt(n).
    assert abs(intervals.mean() - 1 / lam) < 4 * (1 / lam) / math.sqrt(n)
    # Exponential: P(interval > 1 s) = exp(-1.6) = 0.202, binomial standard error.
    p = math.exp(-lam * 1.0)
    assert abs(np.mean(intervals > 1.0) - p) < 4 * math.sqrt(p * (1 - p) / n)
    # Memoryless: the KS distance of the intervals from Exp(lambda).
    u = np.sort(1.0 - np.exp(-lam * intervals))
    assert ks_uniform(u, 0.0, 1.0) < ks_critical(n)


def test_targets_and_starts_are_uniform_over_the_field(long_run):
    world, _ = long_run
    c = world.config
    targets = np.array(world.target_log)
    assert ks_uniform(targets[:, 0], c.origin_x, c.origin_x + c.length) < ks_critical(len(targets))
    assert ks_uniform(targets[:, 1], c.origin_y, c.origin_y + c.width) < ks_critical(len(targets))
    starts = np.concatenate([World(WorldConfig(seed=s)).positions for s in range(300)])
    assert ks_uniform(starts[:, 0], -30.0, 30.0) < ks_critical(len(starts))
    assert ks_uniform(starts[:, 1], -20.0, 20.0) < ks_critical(len(starts))


def test_the_vehicle_flies_there_and_back_at_its_speed():
    world = World(WorldConfig())
    leg = 50.0 / 8.0
    assert world.vehicle(0.0) == pytest.approx((-25.0, 0.0, 0.0))
    assert world.vehicle(leg / 2) == pytest.approx((0.0, 0.0, 0.0))
    x, y, yaw = world.vehicle(leg + 1.0)
    assert (x, y) == pytest.approx((25.0 - 8.0, 0.0)) and yaw == pytest.approx(math.pi)
    assert world.vehicle(2 * leg + 0.5)[:2] == pytest.approx((-25.0 + 4.0, 0.0))


def test_the_sensor_sees_only_its_cone_with_p_d_and_the_stated_noise():
    c = WorldConfig(seed=5, false_alarm_rate=0.5)
    world = World(c)
    errors, headings, inside, seen, false_alarms, scans = [], [], 0, 0, 0, 0
    for _ in range(4000):
        scan = world.scan()
        scans += 1
        truth = world.truth()
        inside += len(scan.in_cone)
        real = scan.truth > 0
        seen += int(real.sum())
        false_alarms += int((~real).sum())
        assert set(scan.truth[real]) <= set(scan.in_cone), "only obstacles in the cone are detected"
        for det, oid in zip(scan.detections[real], scan.truth[real]):
            errors.append(det[:2] - truth[oid - 1, :2])
            headings.append(wrap_pi(det[2] - truth[oid - 1, 2]))
        if (~real).any():
            assert world.in_cone(scan.detections[~real, :2], scan.vehicle).all(), (
                "false alarms lie in the cone"
            )
        world.advance()
    errors, headings = np.array(errors), np.array(headings)
    n = len(errors)
    assert n > 1000
    p_d = c.detection_probability
    assert abs(seen / inside - p_d) < 4 * math.sqrt(p_d * (1 - p_d) / inside)
    # Sample standard deviations: standard error sigma / sqrt(2n).
    for axis in (0, 1):
        assert abs(errors[:, axis].std() - c.sigma_xy) < 4 * c.sigma_xy / math.sqrt(2 * n)
    assert abs(headings.std() - c.sigma_theta) < 4 * c.sigma_theta / math.sqrt(2 * n)
    assert abs(errors.mean()) < 4 * c.sigma_xy / math.sqrt(n)
    # False alarms: Poisson, mean 0.5 per scan.
    assert abs(false_alarms / scans - 0.5) < 4 * math.sqrt(0.5 / scans)


def test_sensor_settings_do_not_change_the_truth():
    a = World(WorldConfig(seed=3))
    b = World(WorldConfig(seed=3, false_alarm_rate=2.0, sigma_xy=2.0))
    for _ in range(50):
        a.scan(), b.scan()
        a.advance(), b.advance()
    assert np.array_equal(a.truth(), b.truth())


def test_vehicle_frame_round_trip():
    rng = np.random.default_rng(0)
    d = np.column_stack((rng.uniform(-30, 30, 20), rng.uniform(-20, 20, 20), rng.uniform(0, 2 * math.pi, 20)))
    vehicle = (3.0, -4.0, 2.5)
    back = to_map_frame(to_vehicle_frame(d, vehicle), vehicle)
    assert back[:, :2] == pytest.approx(d[:, :2], abs=1e-9)
    assert wrap_pi(back[:, 2] - d[:, 2]) == pytest.approx(np.zeros(20), abs=1e-9)
    # A point straight ahead of the vehicle is on its +x axis.
    ahead = to_vehicle_frame([[3.0 + 2 * math.cos(2.5), -4.0 + 2 * math.sin(2.5), 2.5]], vehicle)
    assert ahead[0] == pytest.approx([2.0, 0.0, 0.0], abs=1e-9)


def test_sim_node_publishes_what_the_seeded_world_says(ros_node, tmp_path):
    """Over DDS: the sim node's topics, recorded, against an independent replay of the seed.

    The bag is closed only once it holds every message the simulator published (`published`):
    the executor that takes them can be seconds behind on a loaded machine, and closing at the
    21st scan lost the poses still queued (the flake of tests/integration/
    test_harness_recorder_backlog.py)."""
    import threading

    import rclpy
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from conftest import wait_for
    from harness.bag import load_run
    from harness.recorder import Recorder, default_topics
    from harness.rosutil import spinning
    from harness.sim_node import SimNode, SimOptions

    clocks = []
    ros_node.create_subscription(
        Clock, "/clock", lambda m: clocks.append(m.clock.sec + m.clock.nanosec * 1e-9), 1000
    )
    world = WorldConfig(seed=7, false_alarm_rate=0.3)
    options = SimOptions(world=world, duration=10.0, rate=20.0, frame="base_link")
    sim = SimNode(options)
    rec_node = rclpy.create_node("rec_sim_test", parameter_overrides=[Parameter("use_sim_time", value=True)])
    sim_topics = ["/pose", "/detections", "/detections_truth", "/ground_truth", "/mission", "/clock", "/goal"]
    with (
        Recorder(rec_node, tmp_path / "bag", default_topics(world.obstacle_count)) as rec,
        spinning(sim, rec_node),
    ):
        wait_for(
            lambda: all(rec.publisher_counts()[t] > 0 for t in sim_topics), 10, "the recorder to match the simulator"
        )
        wait_for(lambda: sim.clock_pub.get_subscription_count() > 1, 10, "the /clock subscribers")
        sim.run(threading.Event())
        assert rec.wait_for_counts(dict(sim.published), 60), (rec.counts, sim.published)
        wait_for(lambda: len(clocks) >= sim.published["/clock"], 30, "every /clock to the test's subscriber")
    sim.destroy_node()
    rec_node.destroy_node()

    run = load_run(tmp_path / "bag")
    replay = World(world)
    assert len(run.scans) == 21 and len(run.truth_t) == 21
    for n, scan in enumerate(run.scans):
        stamp = 1.0 + 0.5 * n
        expected = replay.scan()
        assert scan.stamp == pytest.approx(stamp, abs=1e-9)
        assert scan.frame == "base_link"
        assert run.truth_t[n] == pytest.approx(stamp, abs=1e-9)
        truth = replay.truth()
        assert run.truth[n][:, :2] == pytest.approx(truth[:, :2], abs=1e-9)
        assert wrap_pi(run.truth[n][:, 2] - truth[:, 2]) == pytest.approx(np.zeros(len(truth)), abs=1e-9)
        pose = run.pose_at(stamp)
        assert pose[:2] == pytest.approx(expected.vehicle[:2], abs=1e-9)
        assert wrap_pi(pose[2] - expected.vehicle[2]) == pytest.approx(0.0, abs=1e-9)
        # Back in the map frame through the recorded pose (bag.py does it as the node does).
        assert scan.detections[:, :2] == pytest.approx(expected.detections[:, :2], abs=1e-9)
        assert list(scan.truth) == list(expected.truth)
        replay.advance()
    assert len(run.pose_t) == 20 * 10 + 1, "a pose at every /clock step (0.05 s) of the mission"
    # The fixed route, by hand: (-25, 0) -> (25, 0) at 8 m/s (6.25 s), then back, at every pose.
    for t, (x, y, yaw) in zip(run.pose_t - 1.0, run.poses):
        out = t < 6.25
        assert (x, y) == pytest.approx((-25.0 + 8.0 * t if out else 25.0 - 8.0 * (t - 6.25), 0.0), abs=1e-9)
        if abs(t - 6.25) > 1e-6:  # at the turn itself either heading is the route's
            assert wrap_pi(yaw - (0.0 if out else math.pi)) == pytest.approx(0.0, abs=1e-9), t
    assert clocks and np.all(np.diff(clocks) > 0), "/clock only moves forward"
    assert min(clocks) == pytest.approx(1.0) and max(clocks) >= 11.0
    assert list(run.clock) == pytest.approx(clocks, abs=1e-9), "the bag holds the run's /clock"
    (summary,) = run.mission_summary().values()
    # 10 s of the 12.5 s there and back: on the way home, past the target's 1 m tolerance.
    assert (summary.mode, summary.phase, summary.done) == ("fixed_route", "return", False)
    assert summary.mission_time == pytest.approx(10.0)
    assert [g[1:] for g in run.goals[""]] == [(25.0, 0.0), (-25.0, 0.0)], "the target, then home"


def test_two_vehicles_fly_their_own_routes_cones_and_topics(ros_node, tmp_path):
    """Over DDS: two vehicles, each on its own lane, topics and base frame, recorded, against a
    replay of the seed; the obstacles are those of the same seed with one vehicle."""
    import threading

    import rclpy
    from rclpy.parameter import Parameter

    from conftest import wait_for
    from harness.bag import load_run
    from harness.recorder import Recorder, default_topics
    from harness.rosutil import spinning
    from harness.sim_node import SimNode, SimOptions

    world = WorldConfig(seed=11, false_alarm_rate=0.5, vehicle_names=("v1", "v2"))
    options = SimOptions(world=world, duration=5.0, rate=20.0, frame="base_link")
    sim = SimNode(options, name="sim_two")
    rec_node = rclpy.create_node("rec_two", parameter_overrides=[Parameter("use_sim_time", value=True)])
    topics = default_topics(world.obstacle_count, world.vehicle_names)
    custom = {"harness.world": world.as_dict()}
    with Recorder(rec_node, tmp_path / "bag", topics, custom_data=custom) as rec, spinning(sim, rec_node):
        inputs = [f"/{v}/{t}" for v in ("v1", "v2") for t in ("pose", "detections", "detections_truth", "goal")]
        wait_for(lambda: all(rec.publisher_counts()[t] > 0 for t in inputs), 10, "the recorder to match")
        sim.run(threading.Event())
        assert rec.wait_for_counts(dict(sim.published), 60), (rec.counts, sim.published)
    sim.destroy_node()
    rec_node.destroy_node()
    assert "/pose" not in sim.published and sim.published["/v2/pose"] == 5 * 20 + 1

    run = load_run(tmp_path / "bag")
    assert run.vehicles == ["v1", "v2"]
    replay, alone = World(world), World(WorldConfig(seed=11))
    scans = {(s.vehicle, round(s.stamp, 6)): s for s in run.scans}
    assert len(scans) == len(run.scans) == 2 * 11
    seen = 0
    for n in range(11):
        stamp = 1.0 + 0.5 * n
        for k, name in enumerate(("v1", "v2")):
            expected = replay.scan(index=k)
            scan = scans[(name, round(stamp, 6))]
            assert scan.frame == f"{name}/base_link"
            assert scan.detections[:, :2] == pytest.approx(expected.detections[:, :2], abs=1e-9)
            assert list(scan.truth) == list(expected.truth)
            seen += len(scan.truth)
        assert run.truth[n][:, :2] == pytest.approx(alone.truth()[:, :2], abs=1e-9), "the same obstacles"
        replay.advance(), alone.advance()
    # The lanes by hand: v1 (-25, -10) -> east, v2 (25, 10) -> west, 8 m/s, at every /clock step.
    for name, x0, y, sign in (("v1", -25.0, -10.0, 1.0), ("v2", 25.0, 10.0, -1.0)):
        t, poses = run.vehicle_poses[name]
        assert len(t) == 101
        assert poses[:, 0] == pytest.approx(x0 + sign * 8.0 * (t - 1.0), abs=1e-9)
        assert poses[:, 1] == pytest.approx(np.full(len(t), y), abs=1e-9)
        assert wrap_pi(poses[:, 2] - (0.0 if sign > 0 else math.pi)) == pytest.approx(np.zeros(len(t)), abs=1e-9)
    summary = run.mission_summary()
    assert sorted(summary) == ["v1", "v2"] and all(m.mode == "fixed_route" for m in summary.values())
    assert [g[1:] for g in run.goals["v2"]] == [(-25.0, 10.0)], "v2's target, its lane's west end"
    assert seen > 0, "the vehicles saw something"


def test_vehicle_names_from_the_command_line():
    from harness.sim_node import parse_vehicle_names

    assert parse_vehicle_names(1, None) == (), "one vehicle: no name, topics without a prefix"
    assert parse_vehicle_names(3, None) == ("v1", "v2", "v3")
    assert parse_vehicle_names(1, "a, b") == ("a", "b") == parse_vehicle_names(2, "a,b")
    for count, names in ((2, "a,a"), (2, "a/b,c"), (2, "a,"), (3, "a,b"), (0, None)):
        with pytest.raises(ValueError):
            parse_vehicle_names(count, names)
