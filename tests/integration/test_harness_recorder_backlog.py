"""Regression: test_sim_node_publishes_what_the_seeded_world_says failed on a loaded machine.

Cause: the simulator and the recorder share one single-threaded rclpy executor, which takes one
message per ready subscription per round; `pose` (and /clock) come ten times as often as
`detections`, so under load the poses pile up in the recorder's subscription while the scans
keep up. The test closed the bag as soon as the 21st scan was recorded: the recorder had written
67 of the 201 poses, the rest were still queued (and a history of 200 cannot hold a longer
backlog at all), so `pose_at` found no pose at a scan's stamp. Fix: deep histories on both
sides (harness.rosutil: the recorder's volatile subscriptions keep `EVENTS_QOS.depth` messages,
the simulator's publishers `INPUT_QOS.depth`), the simulator counts what it published
(`SimNode.published`), and a test waits for the recorder to hold that much
(`Recorder.wait_for_counts`) before it closes the bag.

Test idea: the worst case of a loaded machine, an executor that takes nothing at all while a
whole mission is published. The recorder's node is not spun during a 40 s run at full speed
(801 poses and as many /clock, more than the old depth of 200 could hold); once the run is over
it is spun, and the bag must end up with every message the simulator published, the poses at
every /clock step.
"""

import threading

import pytest


def test_a_stalled_recorder_loses_nothing_of_a_mission(rclpy_context, tmp_path):
    import rclpy

    from conftest import wait_for
    from harness.bag import load_run
    from harness.recorder import Recorder, default_topics
    from harness.rosutil import EVENTS_QOS, INPUT_QOS, spinning
    from harness.roboflag import WorldConfig
    from harness.sim_node import SimNode, SimOptions

    options = SimOptions(world=WorldConfig(seed=3), duration=40.0, rate=0.0)
    sim = SimNode(options, name="sim_backlog")
    rec_node = rclpy.create_node("rec_backlog")
    rec = Recorder(rec_node, tmp_path / "bag", default_topics(options.world.obstacle_count)).open()
    try:
        topics = ["/pose", "/detections", "/ground_truth", "/clock", "/mission"]
        wait_for(lambda: all(rec.publisher_counts()[t] > 0 for t in topics), 20, "the recorder to match")
        wait_for(lambda: sim.pose_pub.get_subscription_count() > 0, 20, "the simulator to match")
        sim.run(threading.Event())  # nobody spins the recorder meanwhile
        assert sim.published["/pose"] == 801 and sim.published["/clock"] == 802
        assert max(sim.published.values()) <= min(EVENTS_QOS.depth, INPUT_QOS.depth)
        with spinning(rec_node):
            assert rec.wait_for_counts(dict(sim.published), 60), (rec.counts, sim.published)
    finally:
        rec.close()
        sim.destroy_node()
        rec_node.destroy_node()
    run = load_run(tmp_path / "bag")
    assert len(run.pose_t) == 801 and len(run.scans) == 81
    for scan in run.scans:
        assert run.pose_at(scan.stamp) is not None, scan.stamp
    assert run.clock[0] == pytest.approx(1.0) and len(run.clock) == 802
