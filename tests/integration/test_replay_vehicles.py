"""probmap_replay with `vehicles`: a two-vehicle demo run replayed gives the live node's messages.

Test idea (issue 12's replay == live, with issue 14's vehicles): the demo flies two vehicles
(20 s, seed 1) into the real node (`vehicles: [v1, v2]`) over DDS and records them; the replay
reads each vehicle's `v1/pose`, `v1/detections`, `v2/...` from the bag and runs the node's
state machine, the scans of both ordered as the node orders them (stamp order,
`scan_reorder_window`). The association statuses (naming their vehicle), Map_T in both
encodings, the beliefs and the markers must be the live node's, CDR byte for byte and in order.
"""

import json
import os
import subprocess
import sys

from harness.bag import custom_data, load_run
from integration.test_replay_live import COMPARED, REPLAY, cdr_by_topic, first_difference


def test_a_two_vehicle_demo_run_replays_to_what_the_live_node_published(node_binary, tmp_path):
    out = tmp_path / "demo"
    demo = subprocess.run(
        [sys.executable, "-m", "harness.demo", "--out", str(out), "--duration", "20", "--seed", "1",
         "--vehicles", "2"],
        capture_output=True, text=True, timeout=240, env={**os.environ, "PROBMAP_NODE": str(node_binary)},
    )
    assert demo.returncode == 0, demo.stdout + demo.stderr
    command = json.loads(custom_data(out / "bag")["harness.node_command"])
    ros_args = command[command.index("--ros-args"):]
    assert "vehicles:=[v1, v2]" in ros_args, ros_args
    replayed = tmp_path / "replayed"
    proc = subprocess.run([str(REPLAY), str(out / "bag"), str(replayed), *ros_args],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr

    run = load_run(out / "bag")
    assert {d.vehicle for d in run.decisions} == {"v1", "v2"}, "both vehicles' detections decided"
    live, offline = cdr_by_topic(out / "bag", COMPARED), cdr_by_topic(replayed, COMPARED)
    assert len(live["/association"]) > 3 and len(live["/probability_map"]) > 40
    for topic in COMPARED:
        assert len(offline[topic]) == len(live[topic]), topic
        first = first_difference(live[topic], offline[topic])
        assert first is None, f"{topic}: message {first} differs"
