"""`harness.evaluate --offline`: the seeded missions made without DDS through probmap_replay.

Test idea: two seeds of 8 s with the bilinear variant. Each seed's simulator inputs are written
once (OUT/seed<N>/inputs), probmap and the variant replayed over them (OUT/seed<N>/bag,
OUT/seed<N>/bilinear/bag) and scored on two processes; every row's probmap and variant Brier score equals the one computed
from rosbags' decoding of that replay against the inputs' truth (test_param_sweep's
`hand_brier`, apart from the harness's reader and scorecard), and the variant's differs from
probmap's (its parameter took effect). A second evaluation on one worker (replays and
scoring in one process) into another directory writes the same missions.csv, byte for byte, and
the same evaluation.json. No DDS.

With `--vehicles 2` (seed 2, whose 8 s have detections of both vehicles): the inputs are v1's
and v2's own topics, as the live simulator names them, and nothing on the unnamed ones; the
replay's association statuses name both vehicles, each decision's scan its vehicle's; the
row's Brier equals rosbags' decoding's.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rust_side import ROOT
from test_param_sweep import decoded, hand_brier, stamp

REPLAY = Path(os.environ.get("PROBMAP_REPLAY", ROOT / "target/release/probmap_replay"))


def evaluate(out: Path, jobs: int, options=("--seeds", "1,2", "--variants", "bilinear")) -> list[dict]:
    cmd = [sys.executable, "-m", "harness.evaluate", str(out), "--duration", "8", "--offline", *options]
    cmd += ["--tau", "0.5", "--hit", "1", "--jobs", str(jobs)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT / "tests",
                          env={**os.environ, "PROBMAP_REPLAY": str(REPLAY)})
    assert proc.returncode == 0, proc.stderr
    with open(out / "missions.csv") as f:
        return list(csv.DictReader(f))


def test_offline_missions_are_replays_scored_against_their_inputs(tmp_path):
    if not REPLAY.exists():
        pytest.skip(f"no probmap_replay at {REPLAY} (cargo build --release)")
    out = tmp_path / "eval"
    rows = evaluate(out, jobs=2)
    assert [int(r["seed"]) for r in rows] == [1, 2]
    for r in rows:
        seed = out / f"seed{r['seed']}"
        assert sorted(p.name for p in seed.iterdir()) == ["bag", "bilinear", "inputs"]
        assert int(r["frames"]) == int(r["scans"]) == 17
        assert float(r["probmap_brier"]) == pytest.approx(hand_brier(seed / "inputs", seed / "bag"), rel=1e-9)
        variant = seed / "bilinear" / "bag"
        assert float(r["bilinear_brier"]) == pytest.approx(hand_brier(seed / "inputs", variant), rel=1e-9)
        assert r["bilinear_brier"] != r["probmap_brier"], "the variant's parameter changes the map"
    again = evaluate(tmp_path / "again", jobs=1)
    assert (tmp_path / "again" / "missions.csv").read_bytes() == (out / "missions.csv").read_bytes()
    assert again == rows
    evaluation = [json.loads((d / "evaluation.json").read_text()) for d in (out, tmp_path / "again")]
    assert evaluation[0] == evaluation[1]


def test_offline_missions_of_two_vehicles_feed_both_to_the_node(tmp_path):
    if not REPLAY.exists():
        pytest.skip(f"no probmap_replay at {REPLAY} (cargo build --release)")
    out = tmp_path / "eval"
    [row] = evaluate(out, jobs=1, options=("--seeds", "2", "--vehicles", "2"))
    seed = out / "seed2"
    inputs = decoded(seed / "inputs")
    topics = {t for t, _ in inputs}
    assert {"/v1/pose", "/v1/detections", "/v1/detections_truth", "/v2/pose", "/v2/detections"} <= topics
    assert not topics & {"/pose", "/detections", "/detections_truth"}
    scans = {v: {stamp(m): m for t, m in inputs if t == f"/{v}/detections"} for v in ("v1", "v2")}
    assert len(scans["v1"]) == len(scans["v2"]) == 17
    assert int(row["scans"]) == 2 * 17
    # Each status's scan is its vehicle's: one of as many detections at that stamp.
    by_vehicle: dict[str, int] = {}
    for topic, msg in decoded(seed / "bag"):
        if topic != "/association":
            continue
        for s in msg.status:
            v = {kv.key: kv.value for kv in s.values}
            scan = scans[v["vehicle"]][round(float(v["scan_stamp"]) * 1e9)]
            assert int(v["detection_index"]) < len(scan.poses)
            by_vehicle[v["vehicle"]] = by_vehicle.get(v["vehicle"], 0) + 1
    assert sorted(by_vehicle) == ["v1", "v2"], by_vehicle
    assert int(row["decisions"]) == sum(by_vehicle.values())
    assert float(row["probmap_brier"]) == pytest.approx(hand_brier(seed / "inputs", seed / "bag"), rel=1e-9)
