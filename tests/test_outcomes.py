"""Closed-loop outcomes and their aggregation (harness.outcomes), on hand-made tracks, without DDS.

Test idea: a vehicle flown by hand along the mission's line, (-25, 0) -> (25, 0) -> (-25, 0) at
8 m/s in steps of 0.05 s, through the simulator's own record (`Mission` at every pose,
`CollisionLog` over the track, as sim_node does). Worked by hand: the leg switches at the first
pose within 1 m of the target (x = 24.2 at t = 6.15 s) and the mission is done at the first pose
within 1 m of home on the way back (x = 25 - 8 (t - 6.25) <= -24 from t = 12.375 s: the pose at
12.4 s), so its time is 12.4 s. An obstacle standing 0.5 m off the line at x = 0 is passed twice:
two collisions (the distance is within 1 m while |x| <= sqrt(1 - 0.25)), closest approach
0.5 m; one standing 1.2 m off the line is never within 1 m; one that reaches home after the
mission is done collides with the vehicle hovering there, which is the run's, not the mission's.
A vehicle that never gets home is "not done" with the time flown.

Then the aggregation over hand-made outcomes: per configuration the mean and its 95 %
Student-t interval (t quantiles for 2 degrees of freedom from the table, 4.303), the paired
differences on the seeds shared with the blind route only, and the issue's three goals.
"""

import json
import math

import numpy as np
import pytest

from harness.mission import CollisionLog, Mission
from harness.outcomes import Outcome, format_summary, summarise, verdict

HOME, TARGET, H, V = (-25.0, 0.0), (25.0, 0.0), 0.05, 8.0


def there_and_back(t_end: float) -> np.ndarray:
    """Rows (t, x, y): out along y = 0 to the target, back home, then hovering to `t_end`."""
    t = np.round(np.arange(0.0, t_end + 1e-9, H), 10)
    x = np.where(t <= 6.25, -25.0 + V * t, np.maximum(25.0 - V * (t - 6.25), -25.0))
    return np.column_stack((t, x, np.zeros(len(t))))


def fly(track: np.ndarray, paths: list[np.ndarray], config="blind", seed=1) -> Outcome:
    """The simulator's record of `track` among obstacles moving along `paths`."""
    mission, log = Mission(HOME, TARGET, float(track[0, 0])), CollisionLog("", 1.0)
    for t, x, y in track:
        if mission.update((x, y), float(t)) == "done":
            log.mission_end = float(t)
    log.observe(track, paths)
    return Outcome.from_record(config, seed, mission, log, float(track[-1, 0]))


def still(x, y, t1=20.0):
    return np.array([[0.0, x, y], [t1, x, y]])


def test_two_passes_are_two_collisions_and_the_mission_time_is_the_arrival_home():
    late = np.array([[0.0, -25.0, 10.0], [13.0, -25.0, 10.0], [14.0, -25.0, 0.5], [20.0, -25.0, 0.5]])
    o = fly(there_and_back(20.0), [still(0.0, 0.5), still(10.0, 1.2), late])
    assert o.done and o.mission_time == pytest.approx(12.4, abs=1e-9)
    assert o.collisions == 2 and o.closest_approach == pytest.approx(0.5, abs=1e-9)
    half = math.sqrt(1.0 - 0.25)
    out, back = o.encounters
    assert (out["obstacle"], back["obstacle"]) == (1, 1)
    assert out["start"] == pytest.approx((25.0 - half) / V, abs=1e-9)
    assert out["end"] == pytest.approx((25.0 + half) / V, abs=1e-9)
    assert back["start"] == pytest.approx(6.25 + (25.0 - half) / V, abs=1e-9)
    assert back["closest"] == pytest.approx(0.5, abs=1e-9)


def test_an_encounter_after_the_mission_is_not_counted():
    late = np.array([[0.0, -25.0, 10.0], [13.0, -25.0, 10.0], [14.0, -25.0, 0.5], [20.0, -25.0, 0.5]])
    o = fly(there_and_back(20.0), [late])
    assert o.done and o.collisions == 0 and o.encounters == []
    # Its closest approach during the mission: 10 m, the obstacle waiting at (-25, 10).
    assert o.closest_approach == pytest.approx(10.0, abs=1e-9)


def test_a_mission_not_done_has_the_time_flown():
    track = there_and_back(3.0)  # stops at x = -1 (t = 3 s), never reaches the target
    o = fly(track, [still(20.0, 5.0)])
    assert not o.done and o.mission_time == pytest.approx(3.0)
    assert o.collisions == 0 and o.closest_approach == pytest.approx(math.hypot(21.0, 5.0))


def outcome(config, seed, collisions, time=12.4, closest=0.5, done=True):
    return Outcome(config, seed, done, time, collisions, closest)


def hand_made():
    return (
        [outcome("blind", s, c) for s, c in ((1, 2), (2, 0), (3, 4))]
        + [outcome("predicted", s, c, t) for s, c, t in ((1, 1, 14.0), (2, 0, 15.0), (3, 1, 16.0))]
        + [outcome("predicted", 4, 5, 30.0, done=False)]  # no blind run of seed 4: not paired
        + [outcome("decay", s, c) for s, c in ((1, 2), (2, 1), (3, 1))]
    )


def test_the_summary_has_means_intervals_and_paired_differences():
    summary = summarise(hand_made())
    assert list(summary) == ["blind", "predicted", "decay"]
    blind = summary["blind"]
    assert (blind["missions"], blind["done"], blind["collision_free"]) == (3, 3, 1)
    # [2, 0, 4]: mean 2, sample sd 2, half width t(2) * 2 / sqrt(3).
    half = 4.303 * 2.0 / math.sqrt(3.0)
    assert blind["collisions"] == pytest.approx({"n": 3, "mean": 2.0, "lo": 2.0 - half, "hi": 2.0 + half})
    pred = summary["predicted"]
    assert (pred["missions"], pred["done"], pred["collision_free"], pred["paired_seeds"]) == (4, 3, 1, 3)
    assert pred["mission_time"]["mean"] == pytest.approx((14.0 + 15.0 + 16.0 + 30.0) / 4)
    # Paired on seeds 1-3: [1 - 2, 0 - 0, 1 - 4] = [-1, 0, -3]: mean -4/3, sample variance 7/3.
    d = pred["collisions_minus_blind"]
    half = 4.303 * math.sqrt(7.0 / 3.0) / math.sqrt(3.0)
    assert (d["n"], d["mean"]) == (3, pytest.approx(-4.0 / 3.0))
    assert (d["lo"], d["hi"]) == (pytest.approx(-4.0 / 3.0 - half), pytest.approx(-4.0 / 3.0 + half))
    t = pred["mission_time_minus_blind"]
    assert (t["mean"], t["lo"], t["hi"]) == (
        pytest.approx(2.6),
        pytest.approx(2.6 - 4.303 / math.sqrt(3.0)),
        pytest.approx(2.6 + 4.303 / math.sqrt(3.0)),
    )
    assert summary["blind"]["collisions_minus_blind"]["mean"] == 0.0
    table = format_summary(summary, verdict(hand_made()))
    assert "| planner, predicted maps | 4 | 3 | 1 |" in table


def test_the_goals_are_judged_on_the_shared_seeds():
    goals = verdict(hand_made())
    # Seeds 1-3: predicted 2/3 collisions vs blind 2 (<= 1: met), time 15 vs 12.4 (<= 16.12:
    # met), decay 4/3 (2/3 < 4/3: met); seed 4 (no blind run) left out of the first two.
    half = goals["collisions_at_most_half_blind"]
    assert (half["met"], half["seeds"], half["predicted"], half["blind"]) == (True, 3, pytest.approx(2 / 3), 2.0)
    time = goals["time_at_most_1.3_blind"]
    assert (time["met"], time["predicted"]) == (True, pytest.approx(15.0))
    decay = goals["fewer_collisions_than_decay"]
    assert (decay["met"], decay["seeds"], decay["decay"]) == (True, 3, pytest.approx(4 / 3))
    slow = hand_made() + [outcome("predicted", 5, 0, 17.0), outcome("blind", 5, 0)]
    # Seeds 1-3 and 5: time (14 + 15 + 16 + 17) / 4 = 15.5 <= 16.12 still; collisions 2/4 vs 6/4.
    assert verdict(slow)["time_at_most_1.3_blind"]["met"] is True
    slower = hand_made() + [outcome("predicted", 5, 0, 40.0), outcome("blind", 5, 0)]
    assert verdict(slower)["time_at_most_1.3_blind"]["met"] is False
    none_blind = [outcome("blind", 1, 0), outcome("predicted", 1, 0), outcome("decay", 1, 0)]
    g = verdict(none_blind)
    assert g["collisions_at_most_half_blind"]["met"] is None, "no blind collisions: a ratio says nothing"
    assert g["fewer_collisions_than_decay"]["met"] is False, "0 is not fewer than 0"
    assert verdict([outcome("blind", 1, 1)])["fewer_collisions_than_decay"] == {"met": None, "seeds": 0}


def test_an_outcome_with_numpy_numbers_in_the_log_goes_to_json_and_back():
    # The simulator's stamps are numpy floats: an encounter's in_mission is then a numpy bool and
    # the collision count a numpy integer, which JSON refuses unless the outcome converts them.
    mission, log = Mission(HOME, TARGET, 0.0), CollisionLog("", 1.0)
    log.mission_end = np.float64(20.0)
    log.observe(there_and_back(20.0), [still(0.0, 0.5)])
    o = Outcome.from_record("present", np.int64(3), mission, log, np.float64(20.0))
    assert o.collisions == 2
    back = Outcome.from_dict(json.loads(json.dumps(o.as_dict())))
    assert back == o and type(back.collisions) is int and type(back.encounters[0]["start"]) is float
