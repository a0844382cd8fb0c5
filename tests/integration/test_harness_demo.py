"""The demo's own mechanics, with the harness's Python stand-in as the node.

Test idea: what `./run.sh demo` promises does not depend on the estimator: it writes the bag,
the pictures and the scorecard to OUT, shows progress, and on Ctrl-C finishes a readable bag and
leaves no child behind. The stand-in node (harness.standin_node) answers on docs/INTERFACE.md's
topics, so all of it runs here over real DDS, in seconds; test_harness_node.py runs the demo
with the real binary.
"""

import json
import os
import re
import signal
import subprocess
import sys
import time


def _demo(out, *extra):
    return subprocess.Popen(
        [sys.executable, "-m", "harness.demo", "--out", str(out), "--node", "standin", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_demo_with_the_standin_writes_everything(tmp_path):
    proc = _demo(tmp_path / "out", "--duration", "10", "--storage", "sqlite3")
    stdout, stderr = proc.communicate(timeout=180)
    assert proc.returncode == 0, stdout + stderr
    out = tmp_path / "out"
    card = json.loads((out / "scorecard.json").read_text())
    assert card["counts"]["scans"] == 21
    assert "storage_identifier: sqlite3" in (out / "bag" / "metadata.yaml").read_text()
    assert {p.name for p in out.glob("*.png")} >= {"figure1.png", "mission_strip.png"}
    assert re.search(r"sim t +10\.0/10 s \| scans +21", stderr), stderr
    for name in ("scorecard.json", "mission_strip.png", "bag"):
        assert str(out / name) in stdout, f"where {name} is, is printed"


def test_demo_flies_two_vehicles_and_maps_both(tmp_path):
    """`--vehicles 2`: both vehicles flown, recorded and fed to the node (`vehicles: [v1, v2]`),
    and every detection of either decided, named with its vehicle and matched to its truth."""
    from harness.bag import load_run

    # Map-frame detections: the stand-in drops a vehicle-frame scan whose pose it has not taken
    # yet (its executor may take the two in either order under load).
    proc = _demo(tmp_path / "out", "--duration", "5", "--seed", "2", "--vehicles", "2")
    stdout, stderr = proc.communicate(timeout=180)
    assert proc.returncode == 0, stdout + stderr
    run = load_run(tmp_path / "out" / "bag")
    assert run.vehicles == ["v1", "v2"]
    assert run.counts["/v1/pose"] == run.counts["/v2/pose"] == 101
    detections = {v: sum(len(s.detections) for s in run.scans if s.vehicle == v) for v in run.vehicles}
    assert detections["v1"] > 0 and detections["v2"] > 0, detections
    assert len(run.decisions) == sum(detections.values()), "every detection decided"
    for v in run.vehicles:
        assert sum(d.vehicle == v for d in run.decisions) == detections[v], v
    assert all(d.truth is not None for d in run.decisions)
    card = json.loads((tmp_path / "out" / "scorecard.json").read_text())
    assert card["association"]["labelled"] == sum(detections.values())


def test_ctrl_c_finishes_the_bag_and_stops_the_node(tmp_path):
    out = tmp_path / "out"
    proc = _demo(out, "--duration", "600", "--rate", "2")
    deadline = time.monotonic() + 60
    pid = None
    stderr = ""
    while time.monotonic() < deadline and proc.poll() is None:
        line = proc.stderr.readline()
        stderr += line
        if m := re.search(r"node pid (\d+)", line):
            pid = int(m.group(1))
        if "scans" in line and pid:
            break
    assert pid and proc.poll() is None, stderr
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    stdout, rest = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr + rest
    assert "interrupted" in rest
    assert (out / "bag" / "metadata.yaml").exists(), "the bag was finished"
    from harness.bag import load_run

    assert len(load_run(out / "bag").scans) > 0
    assert not os.path.exists(f"/proc/{pid}"), "the node was stopped and reaped"
