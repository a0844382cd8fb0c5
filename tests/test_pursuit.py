"""Pure pursuit of a plan (harness.pursuit), without DDS.

Test idea: fly the follower step by step (0.05 s, 8 m/s, the simulator's) along paths whose
answer is known by geometry: on a straight path it converges onto the line and stops on the
end; at a right-angle corner it cuts inside by less than lookahead / 2, as the module doc
states, for several lookaheads; it never flies faster than its speed; it hovers at a wait
until the wait's stamp, with no plan, and at the end of its path; on a hairpin whose two
branches pass 1 m apart it follows the branches in order rather than jumping across.
"""

import math

import numpy as np
import pytest

from harness.pursuit import LOOKAHEAD, Plan, PurePursuit
from harness.roboflag import wrap_pi

V, H = 8.0, 0.05


def fly(points, start, lookahead=LOOKAHEAD, times=None, steps=600):
    """The poses flown (steps + 1, 3) from `start` along the path through `points`."""
    pts = np.asarray(points, dtype=float)
    times = np.arange(len(pts), dtype=float) if times is None else times
    follower = PurePursuit(V, lookahead)
    follower.follow(Plan.from_poses(pts, times, 0.0))
    poses = [tuple(start)]
    for k in range(steps):
        poses.append(follower.step(poses[-1], k * H, H))
    return np.array(poses)


def _distance_to_point(poses, p) -> float:
    """Least distance from the polyline through `poses` to the point `p`."""
    best = math.inf
    for a, b in zip(poses[:-1, :2], poses[1:, :2]):
        d = b - a
        u = 0.0 if not d.any() else min(max(float(np.dot(p - a, d) / np.dot(d, d)), 0.0), 1.0)
        best = min(best, float(np.hypot(*(a + u * d - p))))
    return best


def test_a_straight_path_is_joined_and_followed_to_its_end():
    poses = fly([(-25.0, 0.0), (25.0, 0.0)], (-25.0, 0.7, 0.0))
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert np.all(steps <= V * H + 1e-9), "never faster than its speed"
    assert poses[-1, :2] == pytest.approx((25.0, 0.0), abs=1e-12), "stops on the end"
    # The offset shrinks by about (1 - V H / lookahead) a step: 0.7 m to under 1 cm in five
    # lookaheads of flight.
    settled = poses[int(5 * LOOKAHEAD / (V * H)) :]
    assert np.max(np.abs(settled[:, 1])) < 0.01, "on the line within five lookaheads"
    assert wrap_pi(settled[5, 2]) == pytest.approx(0.0, abs=0.01), "heading along the path"
    # Time to the end: the length over the speed, within one step.
    arrived = int(np.argmax(np.hypot(poses[:, 0] - 25.0, poses[:, 1]) < 1e-9))
    assert arrived * H == pytest.approx(50.0 / V, abs=2 * H)


@pytest.mark.parametrize("lookahead", [1.0, 2.0, 4.0])
def test_a_right_angle_corner_is_cut_by_less_than_half_the_lookahead(lookahead):
    corner = np.array((0.0, 0.0))
    poses = fly([(-20.0, 0.0), (0.0, 0.0), (0.0, 15.0)], (-20.0, 0.0, 0.0), lookahead)
    assert poses[-1, :2] == pytest.approx((0.0, 15.0), abs=1e-12)
    cut = _distance_to_point(poses, corner)
    assert cut < lookahead / 2
    assert cut > lookahead / 10, "it does turn before the corner (pure pursuit, not a corner stop)"


def test_a_wait_is_hovered_until_its_stamp():
    times = np.array([0.0, 0.625, 3.0, 3.625])
    poses = fly([(0.0, 0.0), (5.0, 0.0), (5.0, 0.0), (10.0, 0.0)], (0.0, 0.0, 0.0), times=times, steps=100)
    at_wait = [k * H for k, p in enumerate(poses) if np.allclose(p[:2], (5.0, 0.0))]
    assert at_wait[0] == pytest.approx(5.0 / V, abs=H), "flies to the wait at its speed"
    assert at_wait[-1] == pytest.approx(3.0, abs=H + 1e-9), "leaves it at the wait's last stamp"
    assert poses[-1, :2] == pytest.approx((10.0, 0.0))


def test_no_plan_and_the_end_of_a_plan_hold_the_pose():
    follower = PurePursuit(V)
    assert follower.step((1.0, 2.0, 0.5), 0.0, H) == (1.0, 2.0, 0.5)
    follower.follow(Plan.from_poses([(1.0, 2.0)], [0.0], 0.0))
    assert follower.step((1.0, 2.0, 0.5), 0.0, H) == (1.0, 2.0, 0.5)
    follower.follow(Plan.from_poses(np.zeros((0, 2)), [], 0.0))
    assert follower.plan is None, "an empty plan is no plan"


def test_a_hairpin_is_followed_in_order():
    out_and_back = [(0.0, 0.0), (20.0, 0.0), (20.0, 1.0), (0.0, 1.0)]
    poses = fly(out_and_back, (0.0, 0.0, 0.0))
    assert np.max(poses[:, 0]) > 19.0, "went to the far end before coming back"
    assert poses[-1, :2] == pytest.approx((0.0, 1.0), abs=1e-12)


def test_a_plan_drops_repeated_positions_into_waits():
    plan = Plan.from_poses([(0, 0), (0, 0), (3, 4), (3, 4), (3, 4), (6, 8)], [0, 1, 2, 3, 4, 5], 7.0)
    assert plan.points.tolist() == [[0, 0], [3, 4], [6, 8]]
    assert plan.cum.tolist() == [0.0, 5.0, 10.0]
    assert plan.hold_until.tolist() == [1.0, 4.0, -math.inf]
    assert plan.point_at(7.5).tolist() == pytest.approx([4.5, 6.0])
    assert plan.nearest((0.0, 10.0), 0.0, 10.0) == pytest.approx(8.0)
    assert plan.nearest((0.0, 10.0), 0.0, 6.0) == pytest.approx(6.0), "no farther than asked"
