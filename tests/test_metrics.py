"""The metrics of harness.metrics on cases worked by hand, and the P(error) calibration on
synthetic decisions whose answer is known.

Test idea: each score is a short formula; a 2 x 2 map, a six-cell reliability diagram and a
seven-decision calibration list are small enough to work out on paper, so the tests hold the
functions to those numbers. The calibration is also run on 20 000 seeded synthetic decisions:
drawn with P(error) = q and wrong with probability q, every bin's error rate must fall within
its binomial (Wilson, 99.9 %) interval about the mean published q; wrong with probability
min(1, 2 q) instead, the bins above the smallest must be flagged. No ROS, no DDS.
"""

import math

import numpy as np
import pytest

from harness import metrics
from harness.bag import GridInfo
from harness.metrics import (
    LOG_CLIP,
    MAP_BIN_EDGES,
    MapScores,
    Reliability,
    brier,
    log_score,
    near_vehicle,
    occupancy,
    p_error_calibration,
    uniform_prior,
    wilson_interval,
)

P = np.array([[0.5, 0.1], [0.0, 1.0]])
O = np.array([[1.0, 0.0], [0.0, 1.0]])


def test_brier_and_log_score_by_hand():
    assert brier(P, O) == pytest.approx((0.25 + 0.01 + 0.0 + 0.0) / 4, abs=1e-15)
    # p = 0 and p = 1 are clipped to 1e-6 and 1 - 1e-6: each right answer still costs -ln(1 - 1e-6).
    expected = (math.log(2.0) - math.log(0.9) - 2.0 * math.log(1.0 - LOG_CLIP)) / 4
    assert log_score(P, O) == pytest.approx(expected, rel=1e-12)
    # A confident miss costs -ln(1e-6) = 13.8 nats.
    assert log_score(np.array([0.0]), np.array([1.0])) == pytest.approx(-math.log(1e-6), rel=1e-12)
    mask = np.array([[True, False], [False, False]])
    assert brier(P, O, mask) == 0.25 and log_score(P, O, mask) == pytest.approx(math.log(2.0))


def test_true_occupancy_and_near_vehicle_cells():
    grid = GridInfo(origin_x=0.0, origin_y=0.0, resolution=1.0, nx=10, ny=10)
    occ = occupancy(grid, np.array([[2.5, 3.5], [2.9, 3.1], [9.99, 0.0], [-0.1, 5.0]]))
    assert occ.sum() == 2 and occ[3, 2] == 1.0 and occ[0, 9] == 1.0, "two in a cell count once; outside none"
    # Centres within 2 m of (0, 0): (0.5, 0.5) 0.71 m, (1.5, 0.5) and (0.5, 1.5) 1.58 m; (1.5, 1.5) is 2.12 m.
    near = near_vehicle(grid, (0.0, 0.0), 2.0)
    assert near.sum() == 3 and near[0, 0] and near[0, 1] and near[1, 0] and not near[1, 1]


def test_uniform_prior_is_eq3_with_nothing_seen():
    assert uniform_prior(1.0, 100.0, 2) == pytest.approx(1 - 0.99**2, rel=1e-15)
    assert uniform_prior(1.0, 2400.0, 8) == pytest.approx(1 - (1 - 1 / 2400) ** 8, rel=1e-15)


def test_map_scores_average_frames_then_cells():
    grid = GridInfo(origin_x=0.0, origin_y=0.0, resolution=1.0, nx=2, ny=2)
    scores = MapScores()
    near = np.array([[True, False], [False, False]])
    scores.add(P, O, near)
    scores.add(np.full((2, 2), 0.5), O, None)  # no pose: not a near frame
    r = scores.result()
    assert r["frames"] == 2 and r["near_frames"] == 1
    assert r["brier"] == pytest.approx((0.065 + 0.25) / 2, abs=1e-15)
    assert r["brier_near"] == 0.25
    assert r["log"] == pytest.approx((log_score(P, O) + math.log(2.0)) / 2, rel=1e-12)
    assert sum(b["count"] for b in r["reliability"]["bins"]) == 8 and grid.area == 4


def test_reliability_bins_by_hand():
    edges = np.asarray(MAP_BIN_EDGES)
    assert edges[0] == 0.0 and edges[1] == pytest.approx(1e-6) and edges[-1] == 1.0
    assert np.allclose(np.diff(np.log10(edges[1:])), 0.5), "two bins a decade"
    rel = Reliability()
    rel.add(np.array([0.0, 5e-7, 2e-3, 2e-3, 0.5, 1.0]), np.array([0, 0, 1, 0, 1, 1]))
    bins = {(b["lo"], b["hi"]): b for b in rel.result()["bins"]}
    first = bins[(0.0, edges[1])]
    assert (first["count"], first["occupied"], first["observed"]) == (2, 0, 0.0)
    assert first["mean_predicted"] == pytest.approx(2.5e-7)
    mid = bins[(edges[7], edges[8])]  # [1e-3, 10^-2.5)
    assert (mid["count"], mid["occupied"], mid["observed"], mid["mean_predicted"]) == (2, 1, 0.5, 2e-3)
    top = bins[(edges[-2], 1.0)]  # 1.0 falls in the last, closed bin
    assert (top["count"], top["observed"], top["mean_predicted"]) == (2, 1.0, 0.75)
    assert sum(b["count"] for b in bins.values()) == 6
    assert all(b["observed"] is None for b in bins.values() if b["count"] == 0)


def test_wilson_interval():
    lo, hi = wilson_interval(1, 4, 0.95)  # the textbook value: 0.046 to 0.699
    assert lo == pytest.approx(0.0456, abs=1e-4) and hi == pytest.approx(0.6994, abs=1e-4)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0
    assert wilson_interval(0, 0) == (0.0, 1.0)
    wide, narrow = wilson_interval(5, 10, 0.999), wilson_interval(5, 10, 0.95)
    assert wide[0] < narrow[0] < 0.5 < narrow[1] < wide[1]


def test_p_error_calibration_hand_list():
    pairs = [(0.05, False)] * 3 + [(0.05, True), (0.2, True), (0.4, False), (1.0, True), (float("nan"), True)]
    cal = p_error_calibration(pairs, edges=(0.0, 0.1, 0.5, 1.0))
    assert cal["decisions"] == 7, "the NaN is left out"
    b0, b1, b2 = cal["bins"]
    assert (b0["count"], b0["errors"], b0["observed"]) == (4, 1, 0.25)
    assert b0["mean_p_error"] == pytest.approx(0.05)
    assert b0["interval"] == pytest.approx(list(wilson_interval(1, 4)))
    assert b0["consistent"] is True
    assert (b1["count"], b1["errors"], b1["observed"]) == (2, 1, 0.5)
    assert b1["mean_p_error"] == pytest.approx(0.3)
    assert (b2["count"], b2["errors"], b2["observed"], b2["mean_p_error"]) == (1, 1, 1.0, 1.0), "1.0 is in"
    assert cal["ece"] == pytest.approx((4 * 0.2 + 2 * 0.2 + 0.0) / 7)


def test_p_error_calibration_of_calibrated_and_overconfident_decisions():
    rng = np.random.default_rng(20240512)
    q = rng.random(20_000) ** 2  # most decisions confident, as in a run
    u = rng.random(q.size)
    calibrated = p_error_calibration(zip(q, u < q), confidence=0.999)
    full = [b for b in calibrated["bins"] if b["count"]]
    assert len(full) == len(metrics.P_ERROR_EDGES) - 1 and sum(b["count"] for b in full) == q.size
    for b in full:
        lo, hi = b["interval"]
        assert lo <= b["mean_p_error"] <= hi, b
        assert b["consistent"]
    assert calibrated["ece"] < 0.01
    overconfident = p_error_calibration(zip(q, u < np.minimum(1.0, 2 * q)), confidence=0.999)
    flagged = [b for b in overconfident["bins"] if b["count"] and not b["consistent"]]
    assert len(flagged) >= len(full) - 2, "twice the published rate is seen in the well-filled bins"
    assert overconfident["ece"] > 0.1


def test_tracking_metrics_are_the_scorecards():
    from harness import scorecard

    assert scorecard.gospa is metrics.gospa and scorecard.ClearMot is metrics.ClearMot
    assert scorecard.assign is metrics.assign


def test_pictures_are_written(tmp_path):
    import matplotlib.image

    scores = MapScores()
    rng = np.random.default_rng(3)
    for _ in range(3):
        p = rng.random((20, 20)) ** 6
        scores.add(p, (rng.random((20, 20)) < p).astype(float))
    rel = metrics.write_reliability_png({"map": scores.result()["reliability"]}, tmp_path / "rel.png")
    q = rng.random(500)
    calibration = p_error_calibration(zip(q, rng.random(500) < q))
    cal = metrics.write_calibration_png(calibration, tmp_path / "cal.png")
    for path in (rel, cal):
        image = matplotlib.image.imread(path)
        assert image.shape[0] > 300 and image.std() > 0.05
