"""The costmap way, as the baseline probmap is measured against: an exponential-decay occupancy map.

Per cell c a value v(c) in [0, 1], starting at the prior p0 (by default the uniform-prior map
value, 1 - (1 - cell_area/|R|)^l, what probmap's Map_T is with nothing seen). At a scan at
time t (its stamp), after decaying to t:
- mark: the cell holding each detection's (x, y) (inside the field) is set to `hit` (a
  costmap's lethal obstacle is 1; the default DEFAULT_HIT is the sweep's best, since the true
  centre lies in the detection's cell only part of the time);
- clear: every other cell whose centre lies inside the sensor cone at the vehicle pose (the
  closed sector of radius `sensor.range`, full aperture `sensor.angle`, as `roboflag.in_cone`)
  is set to `free` (0, a costmap's free space): seen empty;
- decay between updates, toward the prior with time constant tau:
  v <- p0 + (v - p0) exp(-dt / tau) over the dt elapsed, so that marks and clearings both fade.
Why the detection's own cell and no Gaussian footprint: a costmap's obstacle layer marks the
cell of each return and leaves inflation to a separate layer; a footprint is the planner's, and
the scores compare every map against the same cells of the true centres.
Time never goes back: a scan older than the map is applied at the map's time (nothing rewinds).

`DecayMap` steps on (pose, scan) inputs at their stamps and gives the map at any later time;
`decay_series` runs it over a recorded bag (`bag.Run`), the scorecard's baseline. The same class
runs live: `python -m harness.decay_map [--ros-args ...]` subscribes `pose` and `detections`
(best effort, volatile, keep last 10, as probmap_node) and publishes `probability_map`
(nav_msgs/OccupancyGrid, round(100 v) with halves away from zero, clamped to [0, 100]; reliable,
transient local, keep last 1) and, with `publish.raw`, `probability_map_raw` (f32, dims [row,
col]), after every scan and every `dt` of ROS time, stamped with the time the values hold for:
docs/INTERFACE.md's encodings, so a planner can take it instead of probmap's map. Parameters
(`--ros-args -p NAME:=VALUE`): probmap's `frame_id`, `base_frame`, `dt`, `field.*`, `resolution`,
`obstacle_count`, `sensor.range`, `sensor.angle` (same defaults), and `decay.tau` (s),
`decay.hit`, `decay.free`, `decay.prior` (negative = the uniform prior), `publish.raw`,
`publish.after_scans_only` (true: no timer maps once a scan has come).
"""

from __future__ import annotations

import bisect
import math
import sys

import numpy as np

from .bag import GridInfo, Run
from .metrics import uniform_prior
from .roboflag import in_cone, wrap_pi

DEFAULT_TAU_S = 0.25
"""decay.tau's default (s): the setting of least mean Brier in docs/EVALUATION.md's sweep."""
DEFAULT_HIT = 0.4
"""decay.hit's default: the same sweep's best; 1 is a costmap's lethal mark."""
POSE_HOLD_S = 0.5
"""How long past its stamp the newest pose stands for the vehicle (probmap_node's hold)."""


class DecayMap:
    """The decay map of the module doc on `grid` (a bag.GridInfo)."""

    def __init__(
        self,
        grid: GridInfo,
        tau: float,
        prior: float,
        sensor_range: float,
        sensor_angle: float,
        hit: float = DEFAULT_HIT,
        free: float = 0.0,
    ):
        if not tau > 0:
            raise ValueError(f"Decay time constant tau must be positive, got {tau}")
        self.grid, self.tau, self.prior = grid, float(tau), float(prior)
        self.sensor_range, self.sensor_angle = float(sensor_range), float(sensor_angle)
        self.hit, self.free = float(hit), float(free)
        self.value = np.full((grid.ny, grid.nx), self.prior)
        """v (ny, nx) at `time`."""
        self.time: float | None = None
        """The time `value` holds for (s); None before the first scan."""
        xs, ys = grid.centres()
        self._centres = np.column_stack([np.tile(xs, grid.ny), np.repeat(ys, grid.nx)])

    def _decayed(self, t: float) -> np.ndarray:
        if self.time is None or t <= self.time:
            return self.value
        return self.prior + (self.value - self.prior) * math.exp(-(t - self.time) / self.tau)

    def map_at(self, t: float) -> np.ndarray:
        """The map at time t (s), decayed from the last update; the state is unchanged."""
        return self._decayed(t).copy()

    def update(self, t: float, vehicle, detections) -> None:
        """One scan stamped t (s): decay to t, mark the detections' cells, clear the rest of the
        cone at `vehicle` (x, y, yaw); detections (n, >= 2) are in the map frame."""
        t = t if self.time is None else max(t, self.time)
        value = self._decayed(t).copy()
        cone = in_cone(self._centres, vehicle, self.sensor_range, self.sensor_angle).reshape(value.shape)
        value[cone] = self.free
        dets = np.asarray(detections, dtype=float)
        if dets.size:
            row, col, inside = self.grid.cell_of(dets.reshape(len(dets), -1)[:, :2])
            value[row[inside], col[inside]] = self.hit
        self.value, self.time = value, t


def run_grid(run: Run) -> GridInfo:
    """The run's map grid, or the world's field at 1 m cells when the bag holds no map."""
    if run.grid is not None:
        return run.grid
    c = run.config
    return GridInfo(c.origin_x, c.origin_y, 1.0, int(round(c.length)), int(round(c.width)))


def decay_series(
    run: Run, tau: float, hit: float = DEFAULT_HIT, free: float = 0.0, prior: float | None = None
):
    """(stamp, map) after each scan of `run` that has a vehicle pose, the sensor as the run's
    world has it (`run.config`), the prior the uniform-prior map unless given."""
    grid = run_grid(run)
    if prior is None:
        prior = uniform_prior(grid.resolution**2, grid.area, run.obstacle_count)
    c = run.config
    dmap = DecayMap(grid, tau, prior, c.sensor_range, c.sensor_angle, hit, free)
    out = []
    for s in run.scans:
        pose = run.pose_at(s.stamp)
        if pose is None:
            continue
        dmap.update(s.stamp, pose, s.detections)
        out.append((s.stamp, dmap.map_at(s.stamp)))
    return out


class PoseHistory:
    """Poses by stamp: interpolated between neighbours (yaw along the shorter arc), the newest
    held for POSE_HOLD_S past its stamp, kept for `keep_s` behind the newest."""

    def __init__(self, keep_s: float = 10.0):
        self.keep_s = keep_s
        self.t: list[float] = []
        self.poses: list[tuple[float, float, float]] = []

    def add(self, t: float, pose) -> None:
        """A pose (x, y, yaw) at t (s); an older one than the newest is dropped."""
        if self.t and t < self.t[-1]:
            return
        if self.t and t == self.t[-1]:
            self.poses[-1] = tuple(pose)
        else:
            self.t.append(t)
            self.poses.append(tuple(pose))
        while self.t and self.t[0] < t - self.keep_s:
            self.t.pop(0)
            self.poses.pop(0)

    def at(self, t: float):
        """The pose at t, or None (nothing before t, or the newest too old)."""
        if not self.t or t < self.t[0]:
            return None
        if t >= self.t[-1]:
            return self.poses[-1] if t - self.t[-1] <= POSE_HOLD_S else None
        k = bisect.bisect_right(self.t, t)
        t0, t1 = self.t[k - 1], self.t[k]
        (x0, y0, a0), (x1, y1, a1) = self.poses[k - 1], self.poses[k]
        w = (t - t0) / (t1 - t0)
        return (x0 + w * (x1 - x0), y0 + w * (y1 - y0), a0 + w * float(wrap_pi(a1 - a0)))


def encode_percent(values: np.ndarray) -> np.ndarray:
    """round(100 p) with halves away from zero, clamped to [0, 100], as int8 (docs/INTERFACE.md)."""
    x = 100.0 * np.asarray(values, dtype=np.float64)
    f = np.floor(x)
    return np.clip(f + (x - f >= 0.5), 0, 100).astype(np.int8)


def main(argv=None) -> int:
    """`python -m harness.decay_map [--ros-args ...]`: the live decay map node (module doc)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from .decay_node import DecayNode

    argv = sys.argv if argv is None else argv
    if "-h" in argv[1:] or "--help" in argv[1:]:
        print(__doc__)
        return 0
    rclpy.init(args=argv)
    node = DecayNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
