"""The scorecard on a bag whose every number can be worked by hand, and its building blocks.

Test idea: `harness.testing.write_hand_bag` holds three scans of two still obstacles with
point-mass beliefs and three decisions, one right and two wrong (see its docstring). Worked by
hand, with l = 2, 10 x 10 cells of 1 m:
- association: truly new, new, seen before; decided new, matched, new: agreement 1/3;
- P(error): a track stands for the obstacle of its last detection. Decision 2 is wrong (track
  1 stood for obstacle 1, it saw obstacle 2); decision 3 is right (no track stands for obstacle
  1 any more: track 1 now follows obstacle 2). 1/3 against the published mean
  (0.1 + 0.3 + 0.2) / 3 = 0.2;
- CLEAR-MOT (gate 3 m): frame 1 matches 1 of 2 (a miss); frame 2 the estimate sits on obstacle
  2 (obstacle 1 missed, no switch: obstacle 2's first match); frame 3 obstacle 1 is matched to
  track 2 after track 1: a switch. MOTA = 1 - (2 + 0 + 1) / 6 = 0.5; counting only obstacles
  seen so far (obstacle 2 from frame 2): 1 - (1 + 0 + 1) / 5 = 0.6;
- GOSPA (p 2, c 5, alpha 2): frames 1, 2: one miss, sqrt(25 / 2); frame 3: 0; mean 2 sqrt(12.5) / 3;
- Brier: frames 1 and 2 have one right cell (error 0), one missed obstacle cell (Map 0.01:
  0.99^2) and 98 cells at 0.01 (0.01^2): 0.9899 / 100; frame 3: 0. Mean 0.006599. Uniform map
  1 - 0.99^2 = 0.0199: (2 * 0.9801^2 + 98 * 0.0199^2) / 100 = 0.0196.
Then the assignment against brute force and GOSPA's corner cases.
"""

import itertools
import json
import math

import numpy as np
import pytest

from harness.bag import load_run
from harness.scorecard import assign, gospa, score, write_scorecard
from harness.testing import write_hand_bag


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_hand_checked_scorecard(tmp_path, storage):
    write_hand_bag(tmp_path / "bag", storage)
    card = write_scorecard(tmp_path / "bag", tmp_path / "card.json")
    assert json.loads((tmp_path / "card.json").read_text()) == json.loads(json.dumps(card))
    assert card["counts"]["scans"] == 3 and card["counts"]["decisions"] == {"new": 2, "matched": 1}
    a = card["association"]
    assert a["labelled"] == 3 and a["agreement"] == pytest.approx(1 / 3)
    assert a["confusion"] == {"new": {"new": 1, "matched": 1}, "matched": {"new": 1}}
    pe = card["p_error"]
    assert pe["all"]["errors"] == 1 and pe["all"]["empirical_error_rate"] == pytest.approx(1 / 3)
    assert pe["all"]["mean_p_error"] == pytest.approx(0.2)
    assert pe["matched"]["empirical_error_rate"] == 1.0 and pe["new"]["empirical_error_rate"] == 0.0
    mot = card["clear_mot"]
    assert mot["gate_m"] == 3.0
    assert {k: mot["all"][k] for k in ("truths", "misses", "false_positives", "identity_switches")} == {
        "truths": 6,
        "misses": 2,
        "false_positives": 0,
        "identity_switches": 1,
    }
    assert mot["all"]["mota"] == pytest.approx(0.5) and mot["all"]["motp_m"] == pytest.approx(0.0)
    assert mot["seen"]["truths"] == 5 and mot["seen"]["mota"] == pytest.approx(0.6)
    assert card["gospa"]["mean"] == pytest.approx(2 * math.sqrt(12.5) / 3)
    assert card["gospa"]["missed"] == pytest.approx(25.0 / 3)
    b = card["brier"]
    assert b["frames"] == 3
    assert b["map"] == pytest.approx(2 * (0.99**2 + 98 * 0.01**2) / 100 / 3, rel=1e-5)
    assert b["uniform_value"] == pytest.approx(0.0199)
    assert b["uniform_prior"] == pytest.approx((2 * 0.9801**2 + 98 * 0.0199**2) / 100)


def test_assignment_is_optimal():
    rng = np.random.default_rng(1)
    for n, m in [(1, 1), (3, 3), (4, 2), (2, 5), (6, 6)]:
        for _ in range(20):
            cost = rng.random((n, m))
            pairs = assign(cost)
            assert len(pairs) == min(n, m)
            assert len({i for i, _ in pairs}) == len({j for _, j in pairs}) == len(pairs)
            got = sum(cost[i, j] for i, j in pairs)
            brute = min(
                sum(cost[i, j] for i, j in (zip(perm, range(m)) if n >= m else zip(range(n), perm)))
                for perm in itertools.permutations(range(max(n, m)), min(n, m))
            )
            assert got == pytest.approx(brute)


def test_gospa_corner_cases():
    x = np.array([[0.0, 0.0], [10.0, 0.0]])
    assert gospa(x, x)["gospa"] == 0.0
    assert gospa(x, x[:1])["gospa"] == pytest.approx(math.sqrt(25 / 2))
    assert gospa(np.zeros((0, 2)), np.zeros((0, 2)))["gospa"] == 0.0
    # A pair farther apart than c costs a miss and a false track: c^p / 2 each.
    far = gospa(x[:1], np.array([[7.0, 0.0]]))
    assert far["gospa"] == pytest.approx(5.0) and far["localisation"] == 0.0
    near = gospa(x[:1], np.array([[3.0, 4.0]]) * 0.5)
    assert near["gospa"] == pytest.approx(2.5)


def test_scorecard_of_a_run_without_node_outputs_is_empty_not_wrong(tmp_path):
    """A bag of only inputs and truth gives no tracking numbers instead of made-up ones."""
    from harness.testing import BagBuilder, hand_grid

    b = BagBuilder(tmp_path / "bag", hand_grid())
    b.truth(1.0, [[1.0, 1.0, 0.0]])
    b.pose(1.0, (0.0, 0.0, 0.0))
    b.detections(1.0, [[1.0, 1.0, 0.0]], [1])
    b.close()
    card = score(load_run(tmp_path / "bag"))
    assert card["frames"] == 0 and card["clear_mot"]["all"]["mota"] is None
    assert card["brier"]["map"] is None and card["association"]["labelled"] == 0
