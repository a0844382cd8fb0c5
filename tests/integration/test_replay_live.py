"""probmap_replay on a recorded demo run writes what the live node published, byte for byte.

Test idea (issue 12: replay == live): the demo runs the real node over DDS on simulated time
(25 s, seed 1) and records its inputs and outputs; probmap_replay then runs the node's state
machine offline over that bag's inputs, with the node's own command line (from the bag's
`harness.node_command`). On simulated time the ticks are k dt of ROS time whatever /clock's
granularity, so the association statuses, Map_T (both encodings), the per-obstacle beliefs and
the markers must be the same messages, CDR byte for byte and in the same order, as the ones the
recorder took off the wire.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader

from harness.bag import custom_data
from rust_side import ROOT

REPLAY = Path(os.environ.get("PROBMAP_REPLAY", ROOT / "target/release/probmap_replay"))
COMPARED = ["/association", "/probability_map", "/probability_map_raw", "/beliefs_raw", "/obstacles"]


def cdr_by_topic(bag: Path, topics) -> dict[str, list[bytes]]:
    got = {t: [] for t in topics}
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, _, raw in reader.messages(connections=conns):
            got[conn.topic].append(bytes(raw))
    return got


def test_replay_of_a_demo_run_is_what_the_live_node_published(node_binary, tmp_path):
    out = tmp_path / "demo"
    demo = subprocess.run(
        [sys.executable, "-m", "harness.demo", "--out", str(out), "--duration", "25", "--seed", "1"],
        capture_output=True, text=True, timeout=240, env={**os.environ, "PROBMAP_NODE": str(node_binary)},
    )
    assert demo.returncode == 0, demo.stdout + demo.stderr
    command = json.loads(custom_data(out / "bag")["harness.node_command"])
    ros_args = command[command.index("--ros-args"):]

    replayed = tmp_path / "replayed"
    proc = subprocess.run([str(REPLAY), str(out / "bag"), str(replayed), *ros_args],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr

    live, offline = cdr_by_topic(out / "bag", COMPARED), cdr_by_topic(replayed, COMPARED)
    assert len(live["/association"]) > 5 and len(live["/probability_map"]) > 50
    for topic in COMPARED:
        assert len(offline[topic]) == len(live[topic]), topic
        first = next((i for i, (a, b) in enumerate(zip(live[topic], offline[topic])) if a != b), None)
        assert first is None, f"{topic}: message {first} differs"
