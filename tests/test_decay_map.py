"""The decay-map baseline (harness.decay_map) on a case worked by hand.

Test idea: on a 10 x 10 m field of 1 m cells with prior p0 = 0.1 and tau = 2 s, a vehicle at
(0.5, 5.5) looking along +x with a 6 m, 60 degree cone sees one detection at (4.5, 5.5) at
t = 0: that cell becomes 1, the other cells whose centres lie in the cone 0, the rest stay p0.
Then every value decays toward p0 by exp(-dt / tau): after 1 s the mark is p0 + 0.9 e^-0.5 and
a cleared cell p0 (1 - e^-0.5). Three empty scans over the cell at 1, 2 and 3 s clear it to 0
each time, and 2 s after the last it holds p0 (1 - e^-1); a cell never in the cone holds p0
throughout. Exact values, computed independently with math.exp. Then the OccupancyGrid
encoding (halves away from zero, as probmap_node), the pose history, and the baseline over a
bag. No ROS.
"""

import math

import numpy as np
import pytest

from harness.bag import GridInfo, load_run
from harness.decay_map import DecayMap, PoseHistory, decay_series, encode_percent
from harness.roboflag import in_cone

GRID = GridInfo(origin_x=0.0, origin_y=0.0, resolution=1.0, nx=10, ny=10)
P0, TAU = 0.1, 2.0
VEHICLE = (0.5, 5.5, 0.0)
RANGE, ANGLE = 6.0, math.radians(60.0)
DET, CLEARED, OUTSIDE = (5, 4), (5, 2), (0, 9)  # (row, col): the detection, a cone cell, far off


def _map():
    return DecayMap(GRID, TAU, P0, RANGE, ANGLE, hit=1.0, free=0.0)  # a costmap's values


def test_the_cells_of_the_hand_case():
    xs, ys = GRID.centres()
    centre = lambda rc: (xs[rc[1]], ys[rc[0]])  # noqa: E731
    assert in_cone(np.array([centre(DET), centre(CLEARED)]), VEHICLE, RANGE, ANGLE).all()
    assert not in_cone(np.array([centre(OUTSIDE)]), VEHICLE, RANGE, ANGLE).any()


def test_one_detection_then_empty_scans_then_time():
    m = _map()
    assert m.time is None and (m.map_at(5.0) == P0).all(), "nothing seen: the prior"
    m.update(0.0, VEHICLE, [(4.5, 5.5, 0.0)])
    v = m.map_at(0.0)
    assert v[DET] == 1.0 and v[CLEARED] == 0.0 and v[OUTSIDE] == P0
    xs, ys = GRID.centres()
    cone = in_cone(np.column_stack([np.tile(xs, 10), np.repeat(ys, 10)]), VEHICLE, RANGE, ANGLE)
    assert (v.ravel()[cone] == 0.0).sum() == cone.sum() - 1, "the whole cone cleared but the mark"
    assert ((v.ravel()[~cone]) == P0).all()

    v = m.map_at(1.0)
    assert v[DET] == pytest.approx(P0 + (1.0 - P0) * math.exp(-0.5), rel=1e-14)
    assert v[CLEARED] == pytest.approx(P0 * (1.0 - math.exp(-0.5)), rel=1e-14)
    assert v[OUTSIDE] == pytest.approx(P0, rel=1e-15)
    assert m.map_at(0.0)[DET] == 1.0, "map_at leaves the state alone"

    for t in (1.0, 2.0, 3.0):
        m.update(t, VEHICLE, [])
        assert m.map_at(t)[DET] == 0.0 and m.time == t
    v = m.map_at(5.0)
    assert v[DET] == pytest.approx(P0 * (1.0 - math.exp(-1.0)), rel=1e-14)
    assert v[CLEARED] == v[DET]
    assert v[OUTSIDE] == pytest.approx(P0, rel=1e-15)
    assert m.map_at(1e6)[DET] == pytest.approx(P0, rel=1e-12), "everything returns to the prior"


def test_a_late_scan_is_applied_at_the_maps_time():
    m = _map()
    m.update(2.0, VEHICLE, [])
    m.update(1.0, VEHICLE, [(4.5, 5.5, 0.0)])
    assert m.time == 2.0 and m.map_at(2.0)[DET] == 1.0
    assert m.map_at(4.0)[DET] == pytest.approx(P0 + (1.0 - P0) * math.exp(-1.0), rel=1e-14)


def test_detections_outside_the_field_mark_nothing_and_hit_free_are_settable():
    m = DecayMap(GRID, TAU, P0, RANGE, ANGLE, hit=0.7, free=0.02)
    m.update(0.0, VEHICLE, [(4.5, 5.5, 0.0), (11.0, 5.5, 0.0), (4.5, -0.5, 1.0)])
    v = m.map_at(0.0)
    assert v[DET] == 0.7 and v[CLEARED] == 0.02 and (v == 0.7).sum() == 1
    with pytest.raises(ValueError, match="tau must be positive"):
        DecayMap(GRID, 0.0, P0, RANGE, ANGLE, hit=1.0)


def test_occupancy_grid_encoding_rounds_halves_away_from_zero():
    values = np.array([0.0, 0.004, 0.005, 0.015, 0.025, 0.125, 0.994, 0.996, 1.0, 1.2, -0.1])
    assert encode_percent(values).tolist() == [0, 0, 1, 2, 3, 13, 99, 100, 100, 100, 0]
    assert encode_percent(values).dtype == np.int8


def test_pose_history_interpolates_holds_and_forgets():
    h = PoseHistory(keep_s=10.0)
    h.add(1.0, (0.0, 0.0, 3.0))
    h.add(2.0, (2.0, -4.0, -3.0))
    assert h.at(0.5) is None, "nothing before the first pose"
    x, y, yaw = h.at(1.5)
    assert (x, y) == (1.0, -2.0)
    assert abs(math.remainder(yaw - math.pi, 2 * math.pi)) < 1e-12, "yaw along the shorter arc, through pi"
    assert h.at(2.5) == (2.0, -4.0, -3.0) and h.at(2.6) is None, "the newest held 0.5 s"
    h.add(1.5, (9.0, 9.0, 0.0))
    assert h.at(1.5)[0] == 1.0, "an older pose than the newest is dropped"
    h.add(20.0, (5.0, 5.0, 0.0))
    assert h.t == [20.0]


def test_decay_series_over_the_hand_bag(tmp_path):
    from harness.metrics import uniform_prior
    from harness.testing import write_hand_bag

    write_hand_bag(tmp_path / "bag")
    run = load_run(tmp_path / "bag")
    series = decay_series(run, tau=1.0, hit=1.0)
    assert [t for t, _ in series] == [1.0, 1.5, 2.0]
    p0 = uniform_prior(1.0, 100.0, 2)
    t, v = series[0]
    assert v[2, 2] == 1.0, "the detection of obstacle 1 at (2.5, 2.5)"
    assert v[7, 7] == pytest.approx(p0), "obstacle 2's cell, far from the cone"
    t, v = series[1]  # the vehicle at (4.5, 7.5) looks along +x, 10 m: (2.5, 2.5) is behind it
    assert v[7, 7] == 1.0
    assert v[2, 2] == pytest.approx(p0 + (1.0 - p0) * math.exp(-0.5), rel=1e-14)
