"""The scorecard's map scores and baselines on the hand-checked bag, and the decay sweep.

Test idea: `harness.testing.write_hand_bag` (10 x 10 cells of 1 m, l = 2, three scans; its
docstring and tests/integration/test_harness_scorecard.py give the Brier numbers) is small
enough for the log score too. After scans 1 and 2 Map_T is 1 on the detected obstacle's cell and
0.01 on the other 99, the missed obstacle among them; after scan 3 it is 1 on both obstacles and
0 elsewhere. With p clipped to [1e-6, 1 - 1e-6]: frames 1, 2 cost (-ln(1 - 1e-6) - ln 0.01 - 98
ln 0.99) / 100 each, frame 3 -ln(1 - 1e-6). Every cell lies within 15 m of the vehicle, so the
near scores equal the others. The `maps` block must reproduce the scorecard's Brier exactly (the
same frames, the same truth), a variant bag of the same maps must score the same, and the JSON
must hold no NaN. No ROS, no DDS.
"""

import json
import math

import pytest

from harness.bag import load_run
from harness.decay_map import DEFAULT_HIT, DEFAULT_TAU_S
from harness.scorecard import Baselines, main, score
from harness.sweep import decay_sweep
from harness.sweep import main as sweep_main
from harness.testing import write_hand_bag


@pytest.fixture(scope="module")
def hand_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("hand") / "bag"
    write_hand_bag(path)
    return load_run(path)


def test_map_scores_by_hand(hand_run):
    card = score(hand_run)
    maps = card["maps"]
    assert maps["frames"] == 3 and maps["near_m"] == 15.0 and maps["log_clip"] == 1e-6
    pm, un = maps["series"]["probmap"], maps["series"]["uniform"]
    assert pm["brier"] == card["brier"]["map"], "the scorecard's Brier, exactly"
    assert un["brier"] == card["brier"]["uniform_prior"]
    assert pm["brier_skill"] == pytest.approx(card["brier"]["skill"], rel=1e-12)
    right = -math.log(1 - 1e-6)
    frame12 = (right - math.log(0.01) - 98 * math.log(0.99)) / 100
    assert pm["log"] == pytest.approx((2 * frame12 + right) / 3, rel=1e-6)
    assert (pm["brier_near"], pm["log_near"], pm["near_frames"]) == (pm["brier"], pm["log"], 3)
    u = 1 - 0.99**2
    assert un["log"] == pytest.approx(-(2 * math.log(u) + 98 * math.log(1 - u)) / 100, rel=1e-12)
    bins = pm["reliability"]["bins"]
    assert sum(b["count"] for b in bins) == 300 and sum(b["occupied"] for b in bins) == 6
    top = bins[-1]
    assert (top["count"], top["occupied"]) == (4, 4), "the four cells at 1, all occupied"
    assert maps["decay_tau_s"] == DEFAULT_TAU_S and maps["series"]["decay"]["frames"] == 3
    json.dumps(card, allow_nan=False)


def test_p_error_calibration_by_issue_12s_rule(hand_run):
    # Decision 1 (new, obstacle 1, P(error) 0.1) is right; decision 2 (matched to track 1, which
    # stood for obstacle 1, of obstacle 2; 0.3) is wrong; decision 3 (new, obstacle 1 again; 0.2)
    # is wrong by issue 12's rule (obstacle 1 was detected before), though the `p_error` block's
    # lenient rule calls it right (no track stands for obstacle 1 any more).
    card = score(hand_run, Baselines(decay_tau=None))
    cal = card["p_error_calibration"]
    assert cal["rule"] == "issue 12" and cal["decisions"] == 3
    full = {(b["lo"], b["hi"]): (b["count"], b["errors"]) for b in cal["bins"] if b["count"]}
    assert full == {(0.1, 0.2): (1, 0), (0.2, 0.3): (1, 1), (0.3, 0.4): (1, 1)}
    assert cal["ece"] == pytest.approx((0.1 + 0.8 + 0.7) / 3)
    assert card["p_error"]["all"]["errors"] == 1, "the p_error block keeps its rule"


def test_a_variant_bag_and_no_decay(hand_run):
    card = score(hand_run, Baselines(decay_tau=None, variants={"same": hand_run}))
    series = card["maps"]["series"]
    assert set(series) == {"probmap", "uniform", "same"}
    assert series["same"] == series["probmap"]


def test_decay_sweep_over_the_hand_run(hand_run):
    sweep = decay_sweep([hand_run, hand_run], taus=[0.5, 2.0], hits=[1.0, 0.5])
    assert [(r["hit"], r["tau_s"]) for r in sweep["rows"]] == [(1.0, 0.5), (1.0, 2.0), (0.5, 0.5), (0.5, 2.0)]
    card = score(hand_run, Baselines(decay_tau=2.0, decay_hit=0.5))
    row = sweep["rows"][3]
    assert row["brier"] == pytest.approx(card["maps"]["series"]["decay"]["brier"], rel=1e-15)
    assert sweep["reference"]["uniform"]["brier"] == pytest.approx(card["brier"]["uniform_prior"], rel=1e-15)
    best = min(sweep["rows"], key=lambda r: r["brier"])
    assert sweep["best"] == {"hit": best["hit"], "tau_s": best["tau_s"], "brier": best["brier"]}


def test_command_lines(hand_run, tmp_path, capsys):
    bag = str(hand_run.path)
    assert main([bag, "--json", str(tmp_path / "card.json"), "--png", str(tmp_path / "png")]) == 0
    out = capsys.readouterr().out
    assert "maps on 3 frames" in out and f"decay {DEFAULT_TAU_S:g}s hit {DEFAULT_HIT:g}" in out
    assert {p.name for p in (tmp_path / "png").iterdir()} == {"reliability.png", "p_error_calibration.png"}
    assert "maps" in json.loads((tmp_path / "card.json").read_text())
    assert main([str(tmp_path / "nothing")]) == 2
    assert "No bag at" in capsys.readouterr().err
    assert main([bag, "--variant", "x"]) == 2
    assert sweep_main([bag, "--tau", "1", "--hit", "1", "--json", str(tmp_path / "sweep.json")]) == 0
    assert "best: hit 1, tau 1 s" in capsys.readouterr().out
    assert len(json.loads((tmp_path / "sweep.json").read_text())["rows"]) == 1
    assert sweep_main([bag, "--tau", "0"]) == 2
