"""probmap_planner over real DDS: it plans around what a map makes certain, and survives bad input.

Test idea: run the real `probmap_planner` binary (horizons [], so it plans on the present map
alone, as it must while the node publishes no predicted maps) and feed it from rclpy a
hand-built OccupancyGrid on `probability_map` (reliable, transient local, as the node offers
it), the vehicle's `pose` and a `goal`, then read `plan` (nav_msgs/Path):
- an empty map: the plan runs from the vehicle to the goal, in the map frame, stamped with the
  map's time, each pose stamped no earlier than the one before;
- a map with a wall of certainly occupied cells (100) across most of the field: the plan
  reaches the goal and the vehicle's disc never covers a wall cell;
- bad input (a goal before any map, outside the field, NaN, in another frame, a map whose
  data do not fit its size): a clear WARN, no plan, the planner still running and planning
  the next good input.
"""

import math
import os
import time
import uuid
from pathlib import Path as FsPath

import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Path

from conftest import ROOT, ProbmapProcess, wait_for
from integration.probe import READY_TIMEOUT, Collector, latched_qos, make_pose, reliable_qos, stamp

WIDTH, HEIGHT = 20, 10  # cells of 1 m, origin (0, 0)
RADIUS = 1.0  # the planner's default vehicle_radius (m)
QUIET = 1.5  # s without a plan that shows none was made


@pytest.fixture
def planner(tmp_path):
    binary = FsPath(os.environ.get("PROBMAP_PLANNER", ROOT / "target/release/probmap_planner"))
    if not binary.exists():
        pytest.fail(f"{binary} not built: run ./run.sh test (it builds it)")
    started = []

    def start(*ros_args):
        proc = ProbmapProcess(binary, list(ros_args), tmp_path / f"planner_{len(started)}.log")
        started.append(proc)
        return proc

    yield start
    for proc in started:
        assert proc.stop() == 0, proc.output()


def grid(t: float, occupied=()) -> OccupancyGrid:
    g = OccupancyGrid()
    g.header.stamp = stamp(t)
    g.header.frame_id = "map"
    g.info.resolution = 1.0
    g.info.width, g.info.height = WIDTH, HEIGHT
    g.info.origin = make_pose(0.0, 0.0)
    data = [0] * (WIDTH * HEIGHT)
    for ix, iy in occupied:
        data[iy * WIDTH + ix] = 100
    g.data = data
    return g


def pose_msg(x: float, y: float, frame: str = "map") -> PoseStamped:
    p = PoseStamped()
    p.header.frame_id = frame
    p.pose = make_pose(x, y)
    return p


class Rig:
    """rclpy's side: publishers of the planner's inputs, a collector of its plans."""

    def __init__(self, ros_node, proc, ns: str):
        self.proc = proc
        self.map_pub = ros_node.create_publisher(OccupancyGrid, f"{ns}/probability_map", latched_qos())
        self.pose_pub = ros_node.create_publisher(PoseStamped, f"{ns}/pose", reliable_qos(10))
        self.goal_pub = ros_node.create_publisher(PoseStamped, f"{ns}/goal", reliable_qos(10))
        self.plans = Collector(ros_node, Path, f"{ns}/plan", reliable_qos(10))
        self.plans.wait_matched(READY_TIMEOUT)
        for pub in (self.map_pub, self.pose_pub, self.goal_pub):
            wait_for(lambda: pub.get_subscription_count() >= 1, READY_TIMEOUT,
                     f"the planner to subscribe {pub.topic_name}")

    def plan_after(self, count: int, what: str) -> Path:
        """The first plan after the first `count`."""
        wait_for(lambda: len(self.plans.messages()) > count, 10.0, what)
        return self.plans.messages()[count]

    def no_plan_after(self, count: int, why: str):
        time.sleep(QUIET)
        assert len(self.plans.messages()) == count, f"a plan came for {why}"
        assert self.proc.alive(), self.proc.output()

    def logged(self, text: str):
        wait_for(lambda: text in self.proc.output(), 5.0, f"{text!r} in the planner's log")


def check_reaches(path: Path, start, goal, t0: float):
    assert path.header.frame_id == "map"
    assert path.header.stamp.sec + path.header.stamp.nanosec * 1e-9 == pytest.approx(t0)
    first, last = path.poses[0], path.poses[-1]
    assert (first.pose.position.x, first.pose.position.y) == pytest.approx(start)
    assert (last.pose.position.x, last.pose.position.y) == pytest.approx(goal)
    stamps = [p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in path.poses]
    assert stamps[0] == pytest.approx(t0)
    assert all(b >= a for a, b in zip(stamps, stamps[1:])), stamps
    assert all(p.header.frame_id == "map" for p in path.poses)


def test_the_plan_goes_around_a_certain_wall_and_bad_input_is_survived(planner, ros_node):
    ns = f"/t{uuid.uuid4().hex[:10]}"
    proc = planner("-r", f"__ns:={ns}")
    rig = Rig(ros_node, proc, ns)

    # No map yet: a goal gets a WARN and no plan.
    rig.pose_pub.publish(pose_msg(1.5, 1.5))
    time.sleep(0.3)
    rig.goal_pub.publish(pose_msg(18.5, 1.5))
    rig.logged("no map has arrived")
    rig.no_plan_after(0, "a goal before any map")
    # The first pose can go before the planner's reader has matched the publisher (discovery
    # is one-sided for a moment); the goal has demonstrably arrived by now, so send it again.
    rig.pose_pub.publish(pose_msg(1.5, 1.5))
    time.sleep(0.3)

    # An empty map: straight to the goal.
    rig.map_pub.publish(grid(100.0))
    path = rig.plan_after(0, "a plan on the empty map")
    check_reaches(path, (1.5, 1.5), (18.5, 1.5), 100.0)
    assert max(abs(p.pose.position.y - 1.5) for p in path.poses) < 1e-9, "the empty map's plan is straight"

    # Bad goals and a bad map: a WARN each, no plan, still running.
    for goal, text in [(pose_msg(50.0, 1.5), "outside"), (pose_msg(math.nan, 1.5), "not finite"),
                       (pose_msg(5.5, 5.5, frame="odom"), "frame \"odom\"")]:
        rig.goal_pub.publish(goal)
        rig.logged(text)
    bad = grid(100.5)
    bad.info.width = WIDTH + 1
    rig.map_pub.publish(bad)
    rig.logged("probability_map refused")
    rig.no_plan_after(1, "bad goals and a bad map")

    # A wall across x = 10 from y = 0 to 7: the way to the goal lies above it.
    wall = [(10, iy) for iy in range(8)]
    rig.map_pub.publish(grid(101.0, wall))
    path = rig.plan_after(1, "a plan on the walled map")
    check_reaches(path, (1.5, 1.5), (18.5, 1.5), 101.0)
    for p in path.poses:
        x, y = p.pose.position.x, p.pose.position.y
        for ix, iy in wall:
            assert math.hypot(x - (ix + 0.5), y - (iy + 0.5)) > RADIUS, f"({x}, {y}) touches the wall"
    assert max(p.pose.position.y for p in path.poses) >= 8.0, "the plan went over the wall"
    assert proc.alive(), proc.output()
