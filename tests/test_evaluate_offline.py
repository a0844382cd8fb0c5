"""`harness.evaluate --offline`: the seeded missions made without DDS through probmap_replay.

Test idea: two seeds of 8 s with the bilinear variant. Each seed's simulator inputs are written
once (OUT/seed<N>/inputs), probmap and the variant replayed over them (OUT/seed<N>/bag,
OUT/seed<N>/bilinear/bag); every row's probmap and variant Brier score equals the one computed
from rosbags' decoding of that replay against the inputs' truth (test_param_sweep's
`hand_brier`, apart from the harness's reader and scorecard), and the variant's differs from
probmap's (its parameter took effect). A second evaluation on one worker into
another directory writes the same missions.csv, byte for byte. No DDS.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rust_side import ROOT
from test_param_sweep import hand_brier

REPLAY = Path(os.environ.get("PROBMAP_REPLAY", ROOT / "target/release/probmap_replay"))


def evaluate(out: Path, jobs: int) -> list[dict]:
    cmd = [sys.executable, "-m", "harness.evaluate", str(out), "--seeds", "1,2", "--duration", "8", "--offline"]
    cmd += ["--variants", "bilinear", "--tau", "0.5", "--hit", "1", "--jobs", str(jobs)]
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
