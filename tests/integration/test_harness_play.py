"""The bag player over real DDS: every message arrives as recorded, in order, with /clock.

Test idea: a small bag of a RoboFlag-like run (poses, scans, truth, 0.5 s apart over 3 s) is
written with `harness.testing.BagBuilder`, in MCAP and in sqlite3, and `python -m harness.play`
plays three of its topics at 20 times the recorded rate with /clock at 20 Hz to an rclpy
subscriber taking raw CDR bytes (reliable, deep enough for the whole run). Every message must
arrive once, byte for byte what the bag holds, in the bag's order per topic; /clock must arrive
as the schedule of the order rule gives it (harness.play.schedule, tested on its own in
tests/test_play.py): strictly increasing in steps of exactly 50 ms, from the last tick at or
before the first message to the first at or after the last one. A best-effort subscriber (the
node's input QoS) must be matched and served too. Waits are bounded; nothing is timed.
"""

import subprocess
import sys
from fractions import Fraction

import numpy as np
import pytest

from conftest import wait_for

TOPICS = ["/pose", "/detections", "/ground_truth"]


def _write_bag(path, storage):
    from harness.roboflag import World, WorldConfig
    from harness.testing import BagBuilder, hand_grid

    world = World(WorldConfig(seed=5))
    b = BagBuilder(path, hand_grid(), storage)
    for k in range(7):
        stamp = 1.0 + 0.5 * k
        scan = world.scan()
        b.truth(stamp, world.truth())
        b.pose(stamp, scan.vehicle)
        b.detections(stamp, scan.detections, scan.truth)
        world.advance()
    b.close()


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_played_messages_arrive_as_recorded(ros_node, tmp_path, storage):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock

    from harness.play import Bag, schedule
    from harness.recorder import _rclpy_type

    bag_path = tmp_path / "bag"
    _write_bag(bag_path, storage)
    bag = Bag(bag_path)
    chosen = bag.select(TOPICS)
    recorded = {t: [] for t in TOPICS}
    for topic, _, data in bag.messages(chosen, bag.start_ns, None):
        recorded[topic].append(data)
    ticks = schedule(bag.messages(chosen, bag.start_ns, None), bag.start_ns, Fraction(20))
    expected_clock = [t.clock_ns for t in ticks]
    types = {t.name: t.msgtype for t in chosen}
    bag.close()

    deep = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1000,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
    best_effort = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT
    )
    got = {t: [] for t in TOPICS}
    clock = []
    lossy = []
    subs = [
        ros_node.create_subscription(
            _rclpy_type(types[t]), t, lambda m, t=t: got[t].append(m), deep, raw=True
        )
        for t in TOPICS
    ]
    subs.append(ros_node.create_subscription(Clock, "/clock", lambda m: clock.append(m), deep, raw=True))
    subs.append(ros_node.create_subscription(_rclpy_type(types["/pose"]), "/pose", lossy.append, best_effort))
    player = subprocess.Popen(
        [sys.executable, "-m", "harness.play", str(bag_path), "--rate", "20", "--clock-hz", "20"]
        + ["--wait", "30", "--topics", *TOPICS],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        out, err = player.communicate(timeout=120)
    finally:
        if player.poll() is None:
            player.kill()
    assert player.returncode == 0, err
    assert "no subscriber" not in err, err
    wait_for(
        lambda: all(len(got[t]) == len(recorded[t]) for t in TOPICS) and len(clock) == len(expected_clock),
        30,
        "every played message",
    )
    for t in TOPICS:
        assert got[t] == recorded[t], f"{t}: the recorded bytes, in order"
    stamps = [(c.clock.sec * 10**9 + c.clock.nanosec) for c in (deserialize_message(m, Clock) for m in clock)]
    assert stamps == expected_clock
    assert np.all(np.diff(stamps) == 50_000_000)
    assert stamps[0] == 1_000_000_000, "the first message's log time is a tick"
    assert stamps[-1] == 4_050_000_000, "the last message is logged at 4 s + 2 ns: the tick after"
    assert f"/clock {len(expected_clock)}" in err and "/pose 7" in err
    wait_for(lambda: len(lossy) > 0, 10, "a best-effort subscriber to be served")
    for s in subs:
        ros_node.destroy_subscription(s)
