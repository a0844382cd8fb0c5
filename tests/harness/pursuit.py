"""Pure pursuit of a planned path: how the simulated vehicle follows `plan` (nav_msgs/Path).

The vehicle is a multicopter at a constant speed v (`vehicle_speed`, 8 m/s): each step of h
seconds it flies straight toward the *lookahead point* for v * h metres, or less when the point
is nearer and is where the path stops (then it stops on it), its heading along its motion; it
turns at once, as on the fixed route's turnarounds. This is pure pursuit as the UAV
path-following literature names it: the vehicle pursues a virtual target point that runs
ahead of it along the path (for a vehicle without a turn-rate limit).

The lookahead point is the point of the path `lookahead` metres of arc length (default
`LOOKAHEAD`, 2 m: a quarter second of flight at 8 m/s, two cells of the paper's grid) beyond the
point of the path nearest the vehicle. The nearest point is searched forward of the progress
made so far, no farther than lookahead + v * h beyond it, so a path that passes near itself is
followed in order. Where the path stops (its end, or a wait) nearer than that, the lookahead
point is the stop. A longer lookahead smooths more and cuts corners more: at a right-angle
corner the vehicle passes within lookahead / 2 of the corner (tests/test_pursuit.py).

Timing: the stamps of the poses (planned times) are not tracked, the vehicle flies at its speed,
except for waits: consecutive poses at the same position (within `WAIT_EPS`) are a wait, and the
vehicle, once there, hovers until the stamp of the wait's last pose. At the last pose the vehicle
hovers until a newer plan replaces this one. A new plan restarts the progress from its start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

LOOKAHEAD = 2.0
"""Default lookahead distance (m, arc length along the path)."""

WAIT_EPS = 1e-3
"""Consecutive poses closer than this (m) are at the same position: a wait."""


@dataclass
class Plan:
    """A path without its repeated positions: `points` (n, 2) in the map frame (m), `cum` (n,)
    their arc length from the first (m), `hold_until` (n,) the time (s) to hover at each point
    until (-inf where the path does not wait), and `stamp` the plan's header stamp (s)."""

    points: np.ndarray
    cum: np.ndarray
    hold_until: np.ndarray
    stamp: float

    @classmethod
    def from_poses(cls, xy, times, stamp: float) -> Plan:
        """From the (n, 2) positions and (n,) planned times of a path's poses."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        times = np.asarray(times, dtype=float).reshape(-1)
        points, hold = [], []
        for p, t in zip(xy, times):
            if points and math.dist(points[-1], p) < WAIT_EPS:
                hold[-1] = t  # the same position again: wait there until this pose's time
            else:
                points.append(p)
                hold.append(-math.inf)
        pts = np.array(points, dtype=float).reshape(-1, 2)
        steps = np.hypot(*np.diff(pts, axis=0).T) if len(pts) > 1 else np.zeros(0)
        return cls(pts, np.concatenate(([0.0], np.cumsum(steps))), np.array(hold, dtype=float), float(stamp))

    @property
    def length(self) -> float:
        """Arc length of the whole path (m)."""
        return float(self.cum[-1]) if len(self.cum) else 0.0

    def point_at(self, s: float) -> np.ndarray:
        """The point at arc length `s` (clamped to the path)."""
        if len(self.points) == 1:
            return self.points[0].copy()
        s = min(max(s, 0.0), self.length)
        return np.array([np.interp(s, self.cum, self.points[:, k]) for k in (0, 1)])

    def nearest(self, xy, s_from: float, s_to: float) -> float:
        """Arc length of the point of the path nearest `xy` with arc length in [s_from, s_to]."""
        if len(self.points) == 1:
            return 0.0
        xy = np.asarray(xy, dtype=float)
        best_d, best_s = math.inf, s_from
        for j in range(len(self.points) - 1):
            a, b = self.cum[j], self.cum[j + 1]
            if b < s_from or a > s_to or b == a:
                continue
            p, q = self.points[j], self.points[j + 1]
            u = float(np.dot(xy - p, q - p)) / (b - a) ** 2
            s = min(max(a + u * (b - a), s_from, a), s_to, b)
            d = float(np.hypot(*(self.point_at(s) - xy)))
            if d < best_d:
                best_d, best_s = d, s
        return best_s


class PurePursuit:
    """Follows the newest plan given (module doc); `step` moves the vehicle."""

    def __init__(self, speed: float, lookahead: float = LOOKAHEAD):
        if lookahead <= 0 or speed < 0:
            raise ValueError("The lookahead must be positive and the speed not negative")
        self.speed = speed
        self.lookahead = lookahead
        self.plan: Plan | None = None
        self._s = 0.0
        self._waited: set[int] = set()

    def follow(self, plan: Plan | None) -> None:
        """Replaces the plan followed (None or an empty plan: hover where it is)."""
        self.plan = plan if plan is not None and len(plan.points) else None
        self._s = 0.0
        self._waited = set()

    def _stop(self) -> tuple[float, int | None]:
        """Arc length where the path stops now, and the index of the wait there (None: the end)."""
        plan = self.plan
        for k in np.flatnonzero(np.isfinite(plan.hold_until)):
            if k not in self._waited and plan.cum[k] >= self._s - WAIT_EPS:
                return float(plan.cum[k]), int(k)
        return plan.length, None

    def step(self, pose, now: float, h: float) -> tuple[float, float, float]:
        """The pose (x, y, yaw) after `h` s from `pose` at time `now` (s)."""
        x, y, yaw = (float(v) for v in pose)
        if self.plan is None or h <= 0:
            return (x, y, yaw)
        plan, reach = self.plan, self.speed * h
        here = np.array((x, y))
        # Never past where the path stops: a wait is not skipped.
        s_to = min(self._s + self.lookahead + reach, self._stop()[0])
        self._s = max(self._s, plan.nearest(here, self._s, s_to))
        while True:
            s_stop, wait = self._stop()
            stop = plan.point_at(s_stop)
            at_stop = float(np.hypot(*(stop - here))) < 1e-9
            if at_stop and wait is not None and now >= plan.hold_until[wait]:
                self._waited.add(wait)  # waited long enough: on along the path
                continue
            break
        if at_stop:
            return (x, y, yaw)  # hovering: at a wait, or at the end of the path
        aim = plan.point_at(min(self._s + self.lookahead, s_stop))
        delta = aim - here
        dist = float(np.hypot(*delta))
        if dist <= reach and s_stop <= self._s + self.lookahead:
            new = aim  # the stop is within this step: stop on it
        elif dist > 0:
            new = here + delta * (reach / dist)
        else:
            new = here
        moved = new - here
        if np.hypot(*moved) > 0:
            yaw = math.atan2(moved[1], moved[0]) % (2.0 * math.pi)
        return (float(new[0]), float(new[1]), yaw)
