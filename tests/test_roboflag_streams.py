"""The simulator's seeded streams and vehicles (harness.roboflag), without DDS.

Test idea: every part of the world that draws has a stream of its own (the table of
harness.roboflag's doc), so what one part does can never shift another's draws. Checked by
running the same seed twice with one thing changed and comparing, exactly, what must not
change: the truth whatever the vehicles do (how many, their routes, poses scanned from, sensor
settings), an obstacle's trajectory whatever l is and however `advance` is stepped, a vehicle's
detections whatever the other vehicles do, the true detections whatever the false-alarm rate.
The documented spawn keys are checked against draws made directly from them, the default routes
against the module doc's lanes, and `World.paths` (what collisions are computed on) against the
motion: straight at v_m between two of its rows.
"""

import math

import numpy as np
import pytest

from harness.roboflag import LANE_MARGIN, Route, World, WorldConfig, default_routes, stream

STEPS = 120


def _truths(world: World, scan) -> list[np.ndarray]:
    """The truth after each of STEPS steps, `scan(world, n)` called before each advance."""
    out = []
    for n in range(STEPS):
        scan(world, n)
        world.advance()
        out.append(world.truth().copy())
    return out


def test_the_same_seed_gives_the_same_obstacles_whatever_the_vehicles_do():
    blind = _truths(World(WorldConfig(seed=21)), lambda w, n: w.scan())
    other = WorldConfig(
        seed=21,
        vehicle_names=("a", "b", "c"),
        routes=(((0.0, -15.0), (0.0, 15.0)), ((-29.0, 19.0), (29.0, -19.0)), ((10.0, 10.0), (10.0, 10.0))),
        vehicle_speed=3.0,
        false_alarm_rate=2.0,
        sigma_xy=3.0,
        detection_probability=0.5,
    )
    rng = np.random.default_rng(99)

    def wander(world, n):
        # Some vehicles scan from poses no route has (a closed loop's), some not at all.
        for k in range(3):
            if (n + k) % 2:
                world.scan(tuple(rng.uniform(-20, 20, 2)) + (rng.uniform(0, 2 * math.pi),), index=k)

    flown = _truths(World(other), wander)
    unseen = _truths(World(WorldConfig(seed=21)), lambda w, n: None)
    for a, b, c in zip(blind, flown, unseen):
        assert np.array_equal(a, b) and np.array_equal(a, c)


def test_an_obstacles_trajectory_depends_neither_on_l_nor_on_the_step():
    few = _truths(World(WorldConfig(seed=4, obstacle_count=3)), lambda w, n: None)
    many = _truths(World(WorldConfig(seed=4, obstacle_count=8)), lambda w, n: None)
    for a, b in zip(few, many):
        assert np.array_equal(a, b[:3])
    fine = World(WorldConfig(seed=4, obstacle_count=8))
    for n, b in enumerate(many):
        for _ in range(10):
            fine.advance(0.05)
        # Same draws, same events; only the rounding of the summed steps differs.
        assert fine.truth()[:, :2] == pytest.approx(b[:, :2], abs=1e-9), n


def test_a_vehicles_detections_do_not_depend_on_the_other_vehicles():
    route = ((-25.0, -10.0), (25.0, -10.0))
    alone = World(WorldConfig(seed=8, routes=(route,), false_alarm_rate=0.5))
    pair = World(
        WorldConfig(seed=8, vehicle_names=("v1", "v2"), routes=(route, ((25.0, 10.0), (-25.0, 10.0))), false_alarm_rate=0.5)
    )
    seen = 0
    for _ in range(STEPS):
        mine = alone.scan()
        pair.scan(index=1)
        theirs = pair.scan(index=0)
        assert np.array_equal(mine.detections, theirs.detections)
        assert np.array_equal(mine.truth, theirs.truth)
        seen += len(mine.truth)
        alone.advance(), pair.advance()
    assert seen > 20, "the test saw detections"


def test_false_alarms_do_not_change_the_true_detections():
    quiet = World(WorldConfig(seed=12))
    noisy = World(WorldConfig(seed=12, false_alarm_rate=3.0))
    real = 0
    for _ in range(STEPS):
        a, b = quiet.scan(), noisy.scan()
        ka, kb = np.argsort(a.truth), np.argsort(b.truth)
        ta, tb = a.truth[ka], b.truth[kb]
        da, db = a.detections[ka], b.detections[kb][tb > 0]
        assert np.array_equal(ta, tb[tb > 0]) and np.array_equal(da, db)
        real += len(ta)
        quiet.advance(), noisy.advance()
    assert real > 20


def test_the_spawn_keys_are_the_documented_ones():
    c = WorldConfig(seed=5, obstacle_count=3)
    world = World(c)
    for i in range(1, 4):
        start = stream(5, 0, i, 0).random(2)
        target = stream(5, 0, i, 1).random(2)
        first = stream(5, 0, i, 2).exponential(1.0 / c.switch_rate)
        assert world.positions[i - 1] == pytest.approx((-30.0 + 60.0 * start[0], -20.0 + 40.0 * start[1]))
        assert world.targets[i - 1] == pytest.approx((-30.0 + 60.0 * target[0], -20.0 + 40.0 * target[1]))
        assert world._next_switch[i - 1] == first
    # Vehicle 1's detection stream: the first draw decides which obstacles in the cone are seen.
    world = World(WorldConfig(seed=5, obstacle_count=1, routes=(((-30.0, -20.0), (30.0, 20.0)),)))
    world.positions[0] = world.routes[0].home
    world.positions[0] += (2.0, 1.5)
    scan = world.scan()
    seen = stream(5, 1, 1, 0).random(1)[0] < world.config.detection_probability
    assert list(scan.truth) == ([1] if seen else [])


def test_default_routes_are_the_lanes_of_the_module_doc():
    (one,) = default_routes(WorldConfig())
    assert (one.home, one.target, one.speed) == ((-25.0, 0.0), (25.0, 0.0), 8.0)
    west, east = -30.0 + LANE_MARGIN, 30.0 - LANE_MARGIN
    assert (west, east) == (-25.0, 25.0), "the single route is the rule's one lane"
    two = default_routes(WorldConfig(vehicle_names=("v1", "v2")))
    assert [(r.home, r.target) for r in two] == [((-25.0, -10.0), (25.0, -10.0)), ((25.0, 10.0), (-25.0, 10.0))]
    four = default_routes(WorldConfig(vehicle_names=("a", "b", "c", "d")))
    assert [r.home for r in four] == [(-25.0, -15.0), (25.0, -5.0), (-25.0, 5.0), (25.0, 15.0)]
    assert len({(r.home, r.target) for r in four}) == 4
    given = default_routes(WorldConfig(routes=(((1.0, 2.0), (3.0, 4.0)),)))
    assert given == [Route((1.0, 2.0), (3.0, 4.0), 8.0)]
    with pytest.raises(ValueError, match="2 routes for 1 vehicles"):
        default_routes(WorldConfig(routes=(((0, 0), (1, 1)), ((0, 0), (1, 1)))))


def test_each_vehicle_flies_its_own_route_there_and_back():
    world = World(WorldConfig(vehicle_names=("v1", "v2")))
    leg = 50.0 / 8.0
    assert world.vehicle(0.0, index=0) == pytest.approx((-25.0, -10.0, 0.0))
    assert world.vehicle(0.0, index=1) == pytest.approx((25.0, 10.0, math.pi))
    assert world.vehicle(leg + 1.0, index=1)[:2] == pytest.approx((-25.0 + 8.0, 10.0))
    assert world.vehicle(leg + 1.0, index=1)[2] == pytest.approx(0.0)


def test_the_config_round_trips_through_the_bags_json():
    c = WorldConfig(seed=3, vehicle_names=("a", "b"), routes=(((0.0, 1.0), (2.0, 3.0)), ((4.0, 5.0), (6.0, 7.0))))
    import json

    assert WorldConfig.from_dict(json.loads(json.dumps(c.as_dict()))) == c
    assert WorldConfig.from_dict({"seed": 1, "unknown": 2}) == WorldConfig(seed=1)


def test_paths_hold_the_motion_exactly():
    world = World(WorldConfig(seed=6))
    c = world.config
    rows = 0
    for _ in range(STEPS):
        before = world.positions.copy()
        t0 = world.time
        world.advance()
        for i, path in enumerate(world.paths):
            assert path[0, 0] == t0 and path[-1, 0] == pytest.approx(world.time)
            assert path[0, 1:] == pytest.approx(before[i]) and path[-1, 1:] == pytest.approx(world.positions[i])
            dt = np.diff(path[:, 0])
            moved = np.hypot(*np.diff(path[:, 1:], axis=0).T)
            assert np.all(dt >= 0) and np.all(moved <= c.speed * dt + 1e-9), "never faster than v_m"
            rows += len(path)
    assert rows > STEPS * c.obstacle_count * 2, "switches and arrivals are rows"
