"""`python -m harness.param_sweep`: seeded missions x parameter sets through probmap_replay.

Test idea: a small sweep (2 seeds x 4 sets of 8 s missions, the sets the product of
`motion.shift` parabolic / bilinear and `publish.belief_grids` true / false) is checked against
truth computed apart from the harness's bag reader and scorecard:
- each seed's inputs are written once: two input bags, each with a scan every dt;
- every row's Brier score equals the one computed here from rosbags' decoding of that run's
  replay bag (the last `probability_map_raw` published with each scan's stamp, against the
  cells holding the input bag's `ground_truth` centres);
- `publish.belief_grids` takes effect (its replays have or lack `beliefs/obstacle_<i>`) and
  changes nothing scored: those rows are identical; `motion.shift` changes the maps;
- a second sweep of the same grid on one worker writes the same CSV, byte for byte (the pool's
  order and the machine do not enter a row);
- `--vehicles a,b` flies the mission with both named vehicles (each one's detections in the
  inputs bag, under its own name) and feeds both to the node: every scan stamp has one map per
  vehicle's scan plus the tick's, and the row counts both vehicles' scans.
No DDS.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from rust_side import ROOT

REPLAY = Path(os.environ.get("PROBMAP_REPLAY", ROOT / "target/release/probmap_replay"))
DURATION, DT = 8.0, 0.5
SETS = [("parabolic", True), ("parabolic", False), ("bilinear", True), ("bilinear", False)]
NX, NY, X0, Y0 = 60, 40, -30.0, -20.0  # config/roboflag.yaml's field, 1 m cells
METRICS = ("frames", "scans", "brier", "brier_near", "log", "log_near", "decisions", "error_rate", "gospa")


def run_sweep(out: Path, jobs: int, keep: bool = True, seeds: str = "1,2", extra: tuple = ()) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "harness.param_sweep", str(out), "--seeds", seeds, "--duration", str(DURATION)]
    cmd += list(extra) or ["--param", "motion.shift=parabolic,bilinear", "--param", "publish.belief_grids=true,false"]
    cmd += ["--jobs", str(jobs), "--replay", str(REPLAY)] + (["--keep"] if keep else [])
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT / "tests")


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    if not REPLAY.exists():
        pytest.skip(f"no probmap_replay at {REPLAY} (cargo build --release)")
    out = tmp_path_factory.mktemp("sweep")
    proc = run_sweep(out, jobs=2)
    assert proc.returncode == 0, proc.stderr
    with open(out / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    return out, rows, proc


def decoded(bag: Path) -> list[tuple[str, object]]:
    with AnyReader([bag]) as reader:
        return [(c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages()]


def stamp(msg) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def hand_brier(inputs: Path, replayed: Path) -> float:
    """Mean over the scans of mean over cells of (Map_T - occupied)^2, Map_T the last raw map
    published after the grid stamped with the scan's time."""
    truth = {stamp(m): m for t, m in decoded(inputs) if t == "/ground_truth"}
    maps, grid_stamp = {}, None
    for topic, msg in decoded(replayed):
        if topic == "/probability_map":
            grid_stamp = stamp(msg)
        elif topic == "/probability_map_raw":
            maps[grid_stamp] = np.asarray(msg.data, dtype=float).reshape(NY, NX)
    scores = []
    for t, gt in sorted(truth.items()):
        occupied = np.zeros((NY, NX))
        for p in gt.poses:
            occupied[int(np.floor(p.position.y - Y0)), int(np.floor(p.position.x - X0))] = 1.0
        scores.append(np.mean((maps[t] - occupied) ** 2))
    return float(np.mean(scores))


def test_each_seed_is_simulated_once_and_every_set_replays_it(swept):
    out, rows, proc = swept
    assert sorted(p.name for p in (out / "inputs").iterdir()) == ["seed1", "seed2"]
    for seed in (1, 2):
        scans = [m for t, m in decoded(out / "inputs" / f"seed{seed}") if t == "/detections"]
        assert [stamp(m) for m in scans] == [10**9 + k * 500_000_000 for k in range(int(DURATION / DT) + 1)]
    assert [(int(r["seed"]), int(r["set"])) for r in rows] == [(s, k) for k in range(4) for s in (1, 2)]
    for r in rows:
        shift, grids = SETS[int(r["set"])]
        assert (r["motion.shift"], r["publish.belief_grids"]) == (shift, str(grids))
        assert int(r["scans"]) == int(r["frames"]) == int(DURATION / DT) + 1
    sets = json.loads((out / "sets.json").read_text())
    assert [tuple(s["values"].values()) for s in sets] == SETS
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "runs 8/8" in proc.stderr


def test_each_rows_brier_is_its_replays_map_against_the_truth(swept):
    out, rows, _ = swept
    for r in rows:
        replayed = out / "runs" / f"seed{r['seed']}_set{r['set']}"
        expected = hand_brier(out / "inputs" / f"seed{r['seed']}", replayed)
        assert float(r["brier"]) == pytest.approx(expected, rel=1e-9, abs=0), (r["seed"], r["set"])


def test_a_set_that_changes_nothing_scored_gives_identical_rows(swept):
    out, rows, _ = swept
    by = {(int(r["seed"]), int(r["set"])): r for r in rows}
    for seed in (1, 2):
        for with_grids, without in ((0, 1), (2, 3)):
            assert [by[seed, with_grids][k] for k in METRICS] == [by[seed, without][k] for k in METRICS]
            topics = {t for t, _ in decoded(out / "runs" / f"seed{seed}_set{with_grids}")}
            assert "/beliefs/obstacle_1" in topics
            topics = {t for t, _ in decoded(out / "runs" / f"seed{seed}_set{without}")}
            assert "/beliefs/obstacle_1" not in topics
        assert by[seed, 0]["brier"] != by[seed, 2]["brier"], "the bilinear shift moves the map"


def test_a_second_sweep_on_one_worker_writes_the_same_csv(swept, tmp_path):
    out, _, _ = swept
    proc = run_sweep(tmp_path / "again", jobs=1, keep=False)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "again" / "sweep.csv").read_bytes() == (out / "sweep.csv").read_bytes()
    assert not any((tmp_path / "again" / "runs").iterdir()), "replays deleted without --keep"


def test_named_vehicles_fly_the_mission_and_are_all_fed(tmp_path):
    if not REPLAY.exists():
        pytest.skip(f"no probmap_replay at {REPLAY} (cargo build --release)")
    proc = run_sweep(tmp_path, jobs=1, seeds="1", extra=("--vehicles", "a,b"))
    assert proc.returncode == 0, proc.stderr
    inputs = tmp_path / "inputs" / "seed1_a+b"
    scans: dict[int, int] = {}
    for topic, msg in decoded(inputs):
        if topic in ("/a/detections", "/b/detections"):
            scans[stamp(msg)] = scans.get(stamp(msg), 0) + 1
        assert topic != "/detections", "no unnamed vehicle"
    assert scans == {10**9 + k * 500_000_000: 2 for k in range(int(DURATION / DT) + 1)}
    maps: dict[int, int] = {}
    for topic, msg in decoded(tmp_path / "runs" / "seed1_set0"):
        if topic == "/probability_map":
            maps[stamp(msg)] = maps.get(stamp(msg), 0) + 1
    assert all(maps[t] == n + 1 for t, n in scans.items()), (maps, scans)
    with open(tmp_path / "sweep.csv") as f:
        (row,) = list(csv.DictReader(f))
    assert int(row["scans"]) == sum(scans.values())


def test_bad_vehicle_names_are_refused(tmp_path):
    proc = run_sweep(tmp_path, jobs=1, seeds="1", extra=("--vehicles", "a,,a"))
    assert proc.returncode == 2 and "--vehicles" in proc.stderr
