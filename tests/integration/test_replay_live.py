"""probmap_replay on a recorded demo run writes what the live node published, byte for byte.

Test idea (issue 12: replay == live): the demo runs the real node over DDS on simulated time
(25 s, seed 1) and records its inputs and outputs; probmap_replay then runs the node's state
machine offline over that bag's inputs, with the node's own command line (from the bag's
`harness.node_command`). On simulated time the ticks are k dt of ROS time whatever /clock's
granularity, so the association statuses, Map_T (both encodings), the per-obstacle beliefs and
the markers must be the same messages, CDR byte for byte and in the same order, as the ones the
recorder took off the wire.

And played back (issue 12 item 3: harness.play == probmap_replay): the same demo bag played by
`python -m harness.play --by-stamp` with its own /clock (20 Hz, the simulator's step, five
times real time, to the bag's last log time) into a fresh live node on `use_sim_time`, with
the demo's command line, must give the messages probmap_replay writes from that bag, CDR byte
for byte and in the same order. By stamp, every input reaches the node as the simulator
published it: /clock at its stamp first, then the pose, then the scan; the ticks fall at k dt
of the played /clock, which reaches every tick instant. (In log order it cannot: the recorder,
behind, logged scans up to 1 s after their stamp, so the live node got them after later ticks
and dropped some as stale, and poses after their scans.)
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from conftest import wait_for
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


@pytest.fixture(scope="module")
def demo_run(node_binary, tmp_path_factory):
    """A 25 s demo (seed 1): its bag, the node's --ros-args, and probmap_replay's OUT of it."""
    tmp = tmp_path_factory.mktemp("demo")
    out = tmp / "demo"
    demo = subprocess.run(
        [sys.executable, "-m", "harness.demo", "--out", str(out), "--duration", "25", "--seed", "1"],
        capture_output=True, text=True, timeout=240, env={**os.environ, "PROBMAP_NODE": str(node_binary)},
    )
    assert demo.returncode == 0, demo.stdout + demo.stderr
    command = json.loads(custom_data(out / "bag")["harness.node_command"])
    ros_args = command[command.index("--ros-args"):]

    replayed = tmp / "replayed"
    proc = subprocess.run([str(REPLAY), str(out / "bag"), str(replayed), *ros_args],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return out / "bag", ros_args, replayed


def first_difference(a: list[bytes], b: list[bytes]):
    return next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), None)


def test_replay_of_a_demo_run_is_what_the_live_node_published(demo_run):
    bag, _, replayed = demo_run
    live, offline = cdr_by_topic(bag, COMPARED), cdr_by_topic(replayed, COMPARED)
    assert len(live["/association"]) > 5 and len(live["/probability_map"]) > 50
    for topic in COMPARED:
        assert len(offline[topic]) == len(live[topic]), topic
        first = first_difference(live[topic], offline[topic])
        assert first is None, f"{topic}: message {first} differs"


def test_the_demo_bag_played_to_a_live_node_gives_what_probmap_replay_writes(demo_run, start_probmap, ros_node):
    from harness.play import Bag, _rclpy_type
    from harness.rosutil import EVENTS_QOS

    bag, ros_args, replayed = demo_run
    expected = cdr_by_topic(replayed, COMPARED)
    with AnyReader([replayed]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
    recorded = Bag(bag)
    span_s = (recorded.end_ns - recorded.start_ns) / 1e9
    recorded.close()

    got = {t: [] for t in COMPARED}
    subs = [
        ros_node.create_subscription(
            _rclpy_type(types[t]), t, lambda m, t=t: got[t].append(bytes(m)), EVENTS_QOS, raw=True
        )
        for t in COMPARED
    ]
    node = start_probmap(*ros_args[1:])
    wait_for(lambda: all(s.get_publisher_count() > 0 for s in subs), 30, "the live node's outputs")
    player = subprocess.run(
        [sys.executable, "-m", "harness.play", str(bag), "--rate", "5", "--clock-hz", "20", "--wait", "30",
         "--duration", f"{span_s:.9f}", "--by-stamp"],
        capture_output=True, text=True, timeout=240,
    )
    assert player.returncode == 0, player.stderr
    assert "no subscriber" not in player.stderr, player.stderr
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(len(got[t]) < len(expected[t]) for t in COMPARED):
        time.sleep(0.1)
    time.sleep(1.0)  # anything more the node would publish
    assert node.alive(), node.output()
    assert len(expected["/association"]) > 5 and len(expected["/probability_map"]) > 50
    counts = {t: (len(got[t]), len(expected[t])) for t in COMPARED}
    spans = [map_stamps(m) for m in (got["/probability_map"], expected["/probability_map"])]
    assert all(a == b for a, b in counts.values()), f"(live, replay) per topic: {counts}; map stamps {spans}"
    for topic in COMPARED:
        first = first_difference(got[topic], expected[topic])
        assert first is None, f"{topic}: message {first} differs: {described(topic, types[topic], got[topic][first], expected[topic][first])}"
    for s in subs:
        ros_node.destroy_subscription(s)


def described(topic: str, msgtype: str, live: bytes, offline: bytes) -> str:
    """What differs between two messages of `topic` (for a failure's message)."""
    from rclpy.serialization import deserialize_message

    from harness.play import _rclpy_type

    a, b = (deserialize_message(m, _rclpy_type(msgtype)) for m in (live, offline))
    if topic == "/association":
        values = [[{kv.key: kv.value for kv in s.values} for s in m.status] for m in (a, b)]
        return f"live {values[0]} vs replay {values[1]}"
    return f"live stamp {getattr(a, 'header', None)} vs replay {getattr(b, 'header', None)}"


def map_stamps(grids: list[bytes]) -> list[float]:
    """The header stamps (s) of OccupancyGrid messages."""
    from nav_msgs.msg import OccupancyGrid
    from rclpy.serialization import deserialize_message

    stamps = [deserialize_message(m, OccupancyGrid).header.stamp for m in grids]
    return [s.sec + s.nanosec * 1e-9 for s in stamps]
