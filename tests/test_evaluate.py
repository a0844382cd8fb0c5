"""The mission evaluation's statistics (harness.evaluate), by hand and on the hand-checked bag.

Test idea: the 95 % interval of 1, 2, 3 is 2 +- 4.303 * 1 / sqrt(3) (Student t, 2 degrees of
freedom); the leave-one-out choice of a two-row sweep over three runs is worked by hand (the
row best on the other two runs differs from the row best on all three); and the whole
evaluation over two copies of `harness.testing.write_hand_bag` must reproduce the scorecard's
numbers with intervals of zero width (two identical missions), count the decisions and cells
of both, and write its table and files. A probmap variant whose run is the mission itself
must score exactly as probmap, with differences of zero; a variant's params file must be the
node's with only the variant's values changed. No ROS, no DDS.
"""

import json
import math

import pytest

from harness.bag import load_run
import yaml

from harness.evaluate import (
    DEFAULT_PARAMS,
    evaluate,
    format_evaluation,
    interval,
    leave_one_out,
    parse_seeds,
    variant_params_file,
    write_outputs,
)
from harness.scorecard import Baselines, score
from harness.testing import write_hand_bag


def test_interval_by_hand():
    got = interval([1.0, 2.0, None, 3.0])
    half = 4.303 / math.sqrt(3)
    assert got["n"] == 3 and got["mean"] == 2.0
    assert got["lo"] == pytest.approx(2.0 - half, rel=1e-12) and got["hi"] == pytest.approx(2.0 + half, rel=1e-12)
    assert interval([5.0]) == {"n": 1, "mean": 5.0, "lo": None, "hi": None}
    assert interval([None])["mean"] is None
    many = interval([0.0, 1.0] * 50)  # beyond 30 degrees of freedom: 1.96
    assert many["hi"] - many["mean"] == pytest.approx(1.96 * math.sqrt(100 / 99 * 0.25) / 10, rel=1e-12)


def test_seeds():
    assert parse_seeds("1-3,9") == [1, 2, 3, 9] and parse_seeds("4") == [4]


def test_leave_one_out_by_hand():
    # Row A: Brier 1, 1, 9 over three runs; row B: 2, 2, 2. Best on all: B (mean 2 < 3.67).
    # Leaving run 3 out, A wins (1 < 2); leaving run 1 or 2 out, B wins (2 < 5).
    keys = ("brier", "brier_near", "log", "log_near")
    a = {"hit": 1.0, "tau_s": 1.0, "per_run": {k: [1.0, 1.0, 9.0] for k in keys}}
    b = {"hit": 0.5, "tau_s": 2.0, "per_run": {k: [2.0, 2.0, 2.0] for k in keys}}
    loo = leave_one_out({"rows": [a, b]}, 3)
    assert [(r["hit"], r["brier"]) for r in loo] == [(0.5, 2.0), (0.5, 2.0), (1.0, 9.0)]


def test_evaluation_of_two_identical_missions(tmp_path):
    for seed in (1, 2):
        write_hand_bag(tmp_path / f"seed{seed}" / "bag")
    runs = [(s, load_run(tmp_path / f"seed{s}" / "bag")) for s in (1, 2)]
    ev = evaluate(runs, hit=1.0, tau=1.0, taus=[0.5, 1.0], hits=[1.0])
    card = score(runs[0][1], Baselines(decay_tau=1.0, decay_hit=1.0))
    s = ev["summary"]
    assert ev["missions"] == 2 and s["probmap_brier"]["mean"] == card["maps"]["series"]["probmap"]["brier"]
    assert s["probmap_brier"]["lo"] == s["probmap_brier"]["hi"] == s["probmap_brier"]["mean"]
    assert s["decay_log"]["mean"] == card["maps"]["series"]["decay"]["log"]
    assert s["identity_switches"]["mean"] == 1 and s["decisions"]["mean"] == 3
    assert s["error_rate"]["mean"] == pytest.approx(2 / 3), "issue 12's rule: decision 3 is wrong"
    pooled = ev["p_error_calibration"]
    assert pooled["decisions"] == 6 and pooled["ece"] == pytest.approx(card["p_error_calibration"]["ece"])
    rel = ev["reliability"]["probmap"]["bins"]
    assert sum(b["count"] for b in rel) == 600 and rel[-1]["occupied"] == 8
    assert [(r["hit"], r["tau_s"]) for r in ev["decay_sweep"]] == [(1.0, 0.5), (1.0, 1.0)]
    assert "| probmap Map_T |" in format_evaluation(ev) and "| 1 | 0.5 |" in format_evaluation(ev)
    names = {p.name for p in write_outputs(ev, tmp_path, pictures=False)}  # the PNGs: test_metrics
    assert names == {"missions.csv", "evaluation.json"}
    assert json.loads((tmp_path / "evaluation.json").read_text())["missions"] == 2
    assert len((tmp_path / "missions.csv").read_text().splitlines()) == 3


def test_a_variant_that_is_the_mission_itself_scores_as_probmap(tmp_path):
    write_hand_bag(tmp_path / "bag")
    run = load_run(tmp_path / "bag")
    ev = evaluate([(1, run), (2, run)], hit=1.0, tau=1.0, taus=[1.0], hits=[1.0], variants=[{"nearest": run}] * 2)
    s = ev["summary"]
    for k in ("brier", "brier_near", "log", "log_near"):
        assert s[f"nearest_{k}"]["mean"] == s[f"probmap_{k}"]["mean"], k
        assert s[f"probmap_minus_nearest_{k}"]["mean"] == 0.0, k
    for k in ("decisions", "error_rate", "identity_switches", "gospa"):
        assert s[f"nearest_{k}"]["mean"] == s[k]["mean"], k
    table = format_evaluation(ev)
    assert "| probmap, nearest-neighbour association |" in table
    assert ev["reliability"]["nearest"] == ev["reliability"]["probmap"]


def test_a_variants_params_file_changes_only_its_values(tmp_path):
    base = yaml.safe_load(DEFAULT_PARAMS.read_text())
    for name, group, key, value in [("nearest", "association", "method", "nearest"), ("bilinear", "motion", "shift", "bilinear")]:
        doc = yaml.safe_load(variant_params_file(tmp_path, name).read_text())
        params, ref = doc["/**"]["ros__parameters"], base["/**"]["ros__parameters"]
        assert params[group][key] == value and ref[group][key] != value
        params[group][key] = ref[group][key]
        assert doc == base, name
