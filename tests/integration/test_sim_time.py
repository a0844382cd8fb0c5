"""Deterministic simulated time over DDS: the maps do not depend on how finely /clock arrives.

Test idea (issue 12 item 1): run the real node twice on simulated time with dt = 0.1 s and the
same poses and scans, once with /clock every 0.01 s and once in 0.35 s jumps (three or four
ticks each). On ROS time's grid t_k = k dt every tick runs in turn, each predicting to its own
t_k, so both runs must publish the same association statuses, the same maps for every stamp
both received (int8 `probability_map`), the same final `probability_map_raw` bit for bit, and
every map stamped either k dt, to the nanosecond, or with a scan's stamp. Before, a tick
predicted to the /clock at which it fired (10.35, 10.7, ...), so the coarse run's maps were
stamped off the grid and differed.

Each scan is sent once the node has run the ticks up to its stamp (its map has arrived), at a
stamp both /clock sequences hold, and the test waits for its statuses before moving on: the
scan meets the same beliefs in both runs. The vehicle stands still, so that the pose history
gives the same pose whatever other poses it holds.
"""

import math
import time

from builtin_interfaces.msg import Time
from nav_msgs.msg import OccupancyGrid
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float32MultiArray

from conftest import wait_for
from integration.probe import Collector, latched_qos

DT_NS = 100_000_000
START_NS = 10_000_000_000
END_NS = 13_000_000_000
# Multiples of 0.35 s after the start, off the 0.1 s grid: (stamp ns, detection x, y).
SCANS = [
    (10_350_000_000, -15.0, 0.0),
    (11_050_000_000, -14.6, 0.3),
    (11_750_000_000, -14.1, 0.5),
    (12_450_000_000, -13.7, 0.8),
]
VEHICLE = (-20.0, 0.0)


def ns(t) -> int:
    return t.sec * 1_000_000_000 + t.nanosec


def run(probmap, ros_node, clock_step_ns: int):
    """One node fed /clock in steps of `clock_step_ns`: its statuses, maps by stamp, final raw."""
    node = probmap("-p", "dt:=0.1", "-p", "max_scan_age:=5.0", sim=True)
    grids = Collector(ros_node, OccupancyGrid, node.topic("probability_map"), latched_qos(100))
    raws = Collector(ros_node, Float32MultiArray, node.topic("probability_map_raw"), latched_qos(100))
    grids.wait_matched()
    raws.wait_matched()
    for t, _, _ in SCANS:
        node.send_pose(t * 1e-9, *VEHICLE)
    node.wait_counter("poses_received", len(SCANS))

    clocks = list(range(START_NS, END_NS, clock_step_ns)) + [END_NS]
    assert all(t in clocks for t, _, _ in SCANS)
    scans = dict((t, (x, y)) for t, x, y in SCANS)
    statuses = []
    for c in clocks:
        node.clock_pub.publish(clock_msg(c))
        if c in scans:
            last_tick = c // DT_NS * DT_NS
            grids.wait(lambda m: ns(m.header.stamp) == last_tick, what=f"the map of tick {last_tick}")
            node.send_scan(c * 1e-9, [(*scans[c], 0.0)])
            statuses.append([(s["message"], s["values"]) for s in node.wait_association(c * 1e-9)])
        else:
            time.sleep(0.002)  # the node's /clock reader keeps 10
    grids.wait(lambda m: ns(m.header.stamp) == END_NS, what="the map of the last tick")
    # The raw map of the last tick follows its grid; reliable and in order, it comes last.
    counts = []
    wait_for(lambda: counts.append(len(raws.messages())) or counts[-3:] == [counts[-1]] * 3, 5.0,
             "probability_map_raw to settle", period=0.1)
    maps = {ns(m.header.stamp): bytes(m.data) for m in grids.messages()}
    assert node.alive()
    return statuses, maps, [list(m.data) for m in raws.messages()]


def clock_msg(t_ns: int) -> Clock:
    return Clock(clock=Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000))


def test_maps_and_statuses_do_not_depend_on_the_clock_granularity(probmap, ros_node):
    fine = run(probmap, ros_node, 10_000_000)
    coarse = run(probmap, ros_node, 350_000_000)
    (fine_statuses, fine_maps, fine_raw), (coarse_statuses, coarse_maps, coarse_raw) = fine, coarse

    assert [s[0][0] for s in fine_statuses][0] == "new obstacle 1"
    assert fine_statuses == coarse_statuses
    scan_stamps = {t for t, _, _ in SCANS}
    for maps in (fine_maps, coarse_maps):
        off_grid = [t for t in maps if t % DT_NS != 0 and t not in scan_stamps]
        assert not off_grid, f"maps stamped neither k dt nor a scan's stamp: {off_grid}"
        assert END_NS in maps
    both = set(fine_maps) & set(coarse_maps)
    assert len(both) >= 2 and END_NS in both
    for t in sorted(both):
        assert fine_maps[t] == coarse_maps[t], f"the maps stamped {t} ns differ"
    # Map_T at the last tick, f32 bit for bit; and all of them when both runs got every one.
    assert fine_raw[-1] == coarse_raw[-1]
    assert max(fine_raw[-1]) > 0.05 and all(math.isfinite(v) for v in fine_raw[-1])
    expected = (END_NS - START_NS) // DT_NS + 1 + len(SCANS)
    if len(fine_raw) == len(coarse_raw) == expected:
        assert fine_raw == coarse_raw
