"""Missions and collisions (harness.mission), on hand-built encounters, without DDS.

Test idea: encounters built so that their answer is worked by hand. A vehicle flying along the
x axis at 8 m/s past a still obstacle 0.5 m off its line is within 1 m of it while
|x| <= sqrt(1 - 0.25): one encounter, begun and ended at the times that gives, closest 0.5 m.
The same pass cut into many short observations, or spread over two steps of the simulator, is
still one encounter; an obstacle that leaves and comes back makes two; one that crosses the
vehicle's line between two samples (never within 1 m at a sample) is caught all the same; one
only ever 1.2 m away makes none. Encounters after the mission is done are the run's, not the
mission's. The mission's legs switch within the goal tolerance, and the record's values read
back as they were written.
"""

import math

import numpy as np
import pytest

from harness.mission import CollisionLog, Encounter, Mission, MissionStatus, mission_message, mission_values

H = 0.05


def straight(x0: float, x1: float, t0: float, t1: float, y: float = 0.0, step: float = H) -> np.ndarray:
    """Rows (t, x, y) of a vehicle flying straight along y from x0 at t0 to x1 at t1."""
    t = np.arange(t0, t1 + 1e-9, step)
    return np.column_stack((t, x0 + (x1 - x0) * (t - t0) / (t1 - t0), np.full(len(t), y)))


def still(x: float, y: float, t0: float, t1: float) -> np.ndarray:
    return np.array([[t0, x, y], [t1, x, y]])


def test_one_pass_is_one_encounter_with_its_times_and_closest_approach():
    log = CollisionLog("a", 1.0)
    log.observe(straight(-10.0, 10.0, 0.0, 2.5), [still(0.0, 0.5, 0.0, 2.5), still(0.0, 5.0, 0.0, 2.5)])
    (enc,) = log.encounters
    half = math.sqrt(1.0 - 0.25)
    assert (enc.vehicle, enc.obstacle, enc.in_mission) == ("a", 1, True)
    assert enc.start == pytest.approx((10.0 - half) / 8.0, abs=1e-9)
    assert enc.end == pytest.approx((10.0 + half) / 8.0, abs=1e-9)
    assert enc.closest == pytest.approx(0.5, abs=1e-9)
    assert (log.closest, log.mission_closest, log.mission_closest_obstacle) == (pytest.approx(0.5), pytest.approx(0.5), 1)
    assert log.mission_collisions == 1 and log.in_contact == []


def test_a_pass_cut_into_observations_is_still_one_encounter():
    log = CollisionLog("", 1.0)
    rows = straight(-10.0, 10.0, 0.0, 2.5)
    for k in range(0, len(rows) - 1, 5):  # the simulator's steps share their ends
        chunk = rows[k : k + 6]
        log.observe(chunk, [still(0.0, 0.5, chunk[0, 0], chunk[-1, 0])])
    assert len(log.encounters) == 1 and log.encounters[0].closest == pytest.approx(0.5)
    assert log.take_finished() == log.encounters and log.take_finished() == []


def test_leaving_and_coming_back_is_two_encounters():
    log = CollisionLog("", 1.0)
    # The obstacle flies along the vehicle's line and back: 0.5 m off, out to 3 m, back to 0.5 m.
    vehicle = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    obstacle = np.array([[0.0, 0.0, 0.5], [1.0, 0.0, 3.0], [2.0, 0.0, 3.0], [3.0, 0.0, 0.5]])
    log.observe(vehicle, [obstacle])
    first, second = log.encounters
    assert first.start == 0.0 and first.end == pytest.approx(0.2) and second.start == pytest.approx(2.8)
    assert second.end is None and log.in_contact == [1], "still in contact at the end"
    finished = log.take_finished(final=True)
    assert finished == [first, second]


def test_a_crossing_between_two_samples_is_caught():
    log = CollisionLog("", 1.0)
    # Vehicle still at the origin; the obstacle crosses from (-3, 2) to (3, -2) in one 0.05 s
    # step: at both samples 3.6 m away, through 0 m in between.
    log.observe(np.array([[0.0, 0.0, 0.0], [H, 0.0, 0.0]]), [np.array([[0.0, -3.0, 2.0], [H, 3.0, -2.0]])])
    (enc,) = log.encounters
    assert enc.closest == pytest.approx(0.0, abs=1e-12) and 0.0 < enc.start < enc.end < H


def test_a_near_miss_is_no_collision_but_is_the_closest_approach():
    log = CollisionLog("", 1.0)
    log.observe(straight(-10.0, 10.0, 0.0, 2.5), [still(2.0, 1.2, 0.0, 2.5)])
    assert log.encounters == [] and log.closest == pytest.approx(1.2)


def test_encounters_after_the_mission_are_the_runs_only():
    log = CollisionLog("", 1.0)
    log.mission_end = 1.0
    log.observe(straight(-10.0, 10.0, 0.0, 2.5), [still(5.0, 0.2, 0.0, 2.5), still(-9.0, 3.0, 0.0, 2.5)])
    (enc,) = log.encounters
    assert not enc.in_mission and log.mission_collisions == 0
    assert log.closest == pytest.approx(0.2)
    # During the mission (t <= 1 s, x <= -2) the nearest was obstacle 2, passed at 3 m.
    assert (log.mission_closest, log.mission_closest_obstacle) == (pytest.approx(3.0), 2)


def test_the_legs_switch_within_the_goal_tolerance():
    m = Mission((-25.0, 0.0), (25.0, 0.0), start_time=1.0, tolerance=1.0)
    assert (m.phase, m.goal) == ("outbound", (25.0, 0.0))
    assert m.update((23.9, 0.0), 7.0) is None
    assert m.update((24.1, 0.0), 7.1) == "return" and m.goal == (-25.0, 0.0)
    assert m.update((24.1, 0.0), 7.2) is None, "the target again is no new leg"
    assert m.update((-24.5, 0.5), 13.5) == "done" and m.done
    assert m.mission_time(20.0) == pytest.approx(12.5), "the time stops at the arrival"


def test_the_record_reads_back():
    m = Mission((-25.0, 0.0), (25.0, 0.0), 1.0)
    log = CollisionLog("v1", 1.0)
    log.observe(straight(-10.0, 10.0, 1.0, 3.5), [still(0.0, 0.5, 1.0, 3.5), still(9.5, 0.1, 1.0, 3.5)])
    values = mission_values("v1", "follow_plan", m, log, 3.5, plans=4)
    status = MissionStatus.parse(3.5, values)
    assert (status.vehicle, status.mode, status.phase, status.done) == ("v1", "follow_plan", "outbound", False)
    assert (status.collisions, status.run_collisions, status.plans) == (2, 2, 4)
    assert status.in_contact == [2] and status.closest_obstacle == 2
    assert status.closest_approach == pytest.approx(0.1) and status.mission_time == pytest.approx(2.5)
    assert status.goal == (25.0, 0.0) and status.collision_distance == 1.0
    assert mission_message(values) == "outbound, 2 collisions"
    for enc in log.encounters:
        assert Encounter.parse(enc.values()) == Encounter(
            enc.vehicle, enc.obstacle, pytest.approx(enc.start), pytest.approx(enc.closest), enc.in_mission,
            None if enc.end is None else pytest.approx(enc.end),
        )
