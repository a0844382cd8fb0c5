"""The bag player's schedule and bag handling (harness.play), without DDS.

Test idea: the order rule is a pure function of the log times, so it is checked on its own:
ticks at the multiples of 1/F (to the nanosecond, also for an F whose period is no whole number
of ns), /clock first at each tick, each message at the first tick at or after its log time and
after the tick before it, the bag's order kept, the end where the rule puts it; seeded random
log times for the general case, a hand list for the exact one. Then the bag side: the default
topics, the recorded QoS, the raw bytes as written, and the clear errors (exit code 2) for a
missing bag and a missing topic. `--by-stamp` on a bag logged late and out of order: the
messages as published (by stamp, pose before scan at one stamp), their bytes unchanged.
tests/integration/test_harness_play.py plays over DDS.
"""

from fractions import Fraction

import numpy as np
import pytest

from harness.play import Bag, PlayError, first_tick, main, schedule, tick_ns

S = 10**9


def test_ticks_are_multiples_of_the_period_to_the_nanosecond():
    hz = Fraction(100)
    assert [tick_ns(k, hz) for k in (0, 1, 100)] == [0, 10_000_000, S]
    three = Fraction(3)
    assert [tick_ns(k, three) for k in (1, 2, 3)] == [333_333_333, 666_666_667, S]
    assert first_tick(S, hz) == 100 and first_tick(S + 9_999_999, hz) == 100 and first_tick(S - 1, hz) == 99
    assert first_tick(666_666_666, three) == 1 and first_tick(666_666_667, three) == 2


def test_schedule_by_hand():
    msgs = [("/a", 1_000_000_000, b"0"), ("/b", 1_005_000_000, b"1"), ("/a", 1_010_000_000, b"2")]
    msgs += [("/a", 1_010_000_001, b"3"), ("/b", 1_030_000_000, b"4")]
    ticks = list(schedule(msgs, 1_000_000_000, Fraction(100)))
    assert [t.clock_ns for t in ticks] == [1_000_000_000 + k * 10_000_000 for k in range(4)]
    assert [[m[2] for m in t.messages] for t in ticks] == [[b"0"], [b"1", b"2"], [b"3"], [b"4"]]


def test_schedule_window_begins_on_the_grid_and_runs_to_its_end():
    msgs = [("/a", 1_234_000_000, b"x")]
    ticks = list(schedule(msgs, 1_234_000_000, Fraction(10), end_ns=1_500_000_000))
    assert ticks[0].clock_ns == 1_200_000_000 and ticks[0].messages == []
    assert ticks[1].clock_ns == 1_300_000_000 and len(ticks[1].messages) == 1
    assert ticks[-1].clock_ns == 1_500_000_000 and len(ticks) == 4
    late = list(schedule([("/a", 2 * S, b"y")], S, Fraction(10), end_ns=S + 1))
    assert [t.clock_ns for t in late] == [S, S + 100_000_000] and not any(t.messages for t in late)


def test_schedule_rule_on_random_log_times():
    rng = np.random.default_rng(7)
    logs = np.sort(rng.integers(S, 3 * S, 500))
    msgs = [("/t", int(t), i.to_bytes(2, "little")) for i, t in enumerate(logs)]
    hz = Fraction(40)
    ticks = list(schedule(msgs, int(logs[0]), hz))
    clocks = [t.clock_ns for t in ticks]
    assert all(b - a == 25_000_000 for a, b in zip(clocks, clocks[1:])), "steps of exactly 1/F"
    assert clocks[0] <= logs[0] < clocks[0] + 25_000_000 and clocks[-1] >= logs[-1]
    out = [(t.clock_ns, prev, m) for t, prev in zip(ticks, [None] + clocks) for m in t.messages]
    assert [m[2] for _, _, m in out] == [m[2] for m in msgs], "every message once, in the bag's order"
    for clock, prev, m in out:
        assert clock >= m[1] and (prev is None or prev < m[1]), "published at the first tick reaching it"


def _bag(tmp_path, storage="mcap"):
    from harness.testing import BagBuilder, hand_grid

    b = BagBuilder(tmp_path / "bag", hand_grid(), storage)
    for k in range(3):
        b.pose(1.0 + k, (k, 0.0, 0.0))
        b.detections(1.0 + k, [[k + 1.0, 1.0, 0.0]], [1])
    b.close()
    return tmp_path / "bag"


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_topics_and_bytes(tmp_path, storage):
    from rosbags.highlevel import AnyReader

    bag = Bag(_bag(tmp_path, storage))
    try:
        assert {t.name for t in bag.select(None)} == {"/pose", "/detections"}
        assert bag.select(["detections_truth"])[0].name == "/detections_truth"
        pose = bag.topics["/pose"]
        assert (pose.msgtype, pose.count, pose.reliable, pose.transient_local) == (
            "geometry_msgs/msg/PoseStamped",
            3,
            True,
            False,
        ), "no QoS in the bag: reliable, volatile"
        assert bag.start_ns == S and bag.end_ns == 3 * S + 2
        got = list(bag.messages(bag.select(None), S, None))
        with AnyReader([tmp_path / "bag"]) as reader:
            conns = [c for c in reader.connections if c.topic in ("/pose", "/detections")]
            want = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages(connections=conns)]
        assert got == want
        assert [m[1] for m in bag.messages(bag.select(None), 2 * S, 2 * S + 1)] == [2 * S, 2 * S + 1]
    finally:
        bag.close()


def test_recorded_qos_is_read(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from harness.recorder import TYPESTORE, _bag_qos
    from harness.rosutil import INPUT_QOS, MAP_QOS_PUB

    with Writer(tmp_path / "bag", version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP) as w:
        for topic, qos in (("/probability_map", MAP_QOS_PUB), ("/pose", INPUT_QOS)):
            msgtype = "nav_msgs/msg/OccupancyGrid" if "map" in topic else "geometry_msgs/msg/PoseStamped"
            w.add_connection(topic, msgtype, typestore=TYPESTORE, offered_qos_profiles=[_bag_qos(qos)])
    bag = Bag(tmp_path / "bag")
    m, p = bag.topics["/probability_map"], bag.topics["/pose"]
    assert (m.reliable, m.transient_local, m.depth) == (True, True, 1)
    assert (p.reliable, p.transient_local, p.depth) == (True, False, INPUT_QOS.depth)
    bag.close()


def test_clear_errors(tmp_path, capsys):
    from harness.testing import T, BagBuilder, hand_grid

    assert main([str(tmp_path / "nothing")]) == 2
    assert f"No bag at {tmp_path / 'nothing'}" in capsys.readouterr().err
    bag = _bag(tmp_path)
    assert main([str(bag), "--topics", "/pose", "/odom"]) == 2
    err = capsys.readouterr().err
    assert "Topic /odom is not in the bag" in err and "/detections" in err, "it says which topics there are"
    b = BagBuilder(tmp_path / "truth_only", hand_grid())
    b.truth(1.0, [[1.0, 1.0, 0.0]])
    b.close()
    truth_only = Bag(tmp_path / "truth_only")
    with pytest.raises(PlayError, match="has no pose or detections topic"):
        truth_only.select(None)
    truth_only.close()
    b = BagBuilder(tmp_path / "with_clock", hand_grid())
    b.pose(1.0, (0.0, 0.0, 0.0))
    clock = T["rosgraph_msgs/msg/Clock"](clock=T["builtin_interfaces/msg/Time"](sec=1, nanosec=0))
    b.write("/clock", clock, 1.0)
    b.close()
    with_clock = Bag(tmp_path / "with_clock")
    assert [t.name for t in with_clock.select(None, every=True)] == ["/pose"], "the player's own /clock only"
    with pytest.raises(PlayError, match="publishes /clock itself"):
        with_clock.select(["/clock"])
    with_clock.close()
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "log time in (t_{k-1}, t_k]" in " ".join(capsys.readouterr().out.split())


def test_by_stamp_plays_as_published_not_as_logged(tmp_path):
    # A recorder behind: the scan stamped 1 s logged at 1.2 s, before its pose (logged 1.75 s),
    # and the pose stamped 1.5 s logged at 1.3 s. By stamp: the pose of 1 s, its scan, then 1.5 s.
    from harness.testing import T, BagBuilder, _header, _pose, hand_grid

    b = BagBuilder(tmp_path / "bag", hand_grid())
    for topic, stamp, logged in (("/detections", 1.0, 1.2), ("/pose", 1.5, 1.3), ("/pose", 1.0, 1.75)):
        if topic == "/pose":
            msg = T["geometry_msgs/msg/PoseStamped"](header=_header(stamp), pose=_pose(stamp, 0.0))
        else:
            msg = T["geometry_msgs/msg/PoseArray"](header=_header(stamp), poses=[_pose(stamp, 1.0)])
        b.write(topic, msg, logged)
    b.close()
    bag = Bag(tmp_path / "bag")
    try:
        topics = bag.select(None)
        assert [t.name for t in topics] == ["/pose", "/detections"], "the default order: pose, then the scan"
        logged = [(m[0], m[1]) for m in bag.messages(topics, bag.start_ns, None)]
        assert logged == [("/detections", 1_200_000_000), ("/pose", 1_300_000_000), ("/pose", 1_750_000_000)]
        by_stamp = bag.by_stamp(topics, bag.start_ns, None)
        assert [(m[0], m[1]) for m in by_stamp] == [("/pose", S), ("/detections", S), ("/pose", 1_500_000_000)]
        raw = {m[1]: m[2] for m in bag.messages(topics, bag.start_ns, None)}
        assert [m[2] for m in by_stamp] == [raw[1_750_000_000], raw[1_200_000_000], raw[1_300_000_000]]
        ticks = list(schedule(by_stamp, by_stamp[0][1], Fraction(20)))
        assert [t.clock_ns for t in ticks][:1] == [S] and [m[0] for m in ticks[0].messages] == ["/pose", "/detections"]
    finally:
        bag.close()
