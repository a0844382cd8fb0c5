"""The simulator's inputs of a seeded mission written straight into a bag, without DDS.

`write_inputs(path, options)` writes what `harness.sim_node` publishes on its fixed route, in
the order it publishes it, as rosbags' CDR (`harness.testing.BagBuilder`, log time = the
message's sim time, +1 ns per message so that the order survives):
- at each scan instant `start_time + n dt`: `/clock`, `ground_truth`, the vehicle's `pose` on its
  route, its `detections` (frame `map`) and `detections_truth`;
- between scans, every `clock_step`: `/clock` and the `pose` there (the simulator's odometry);
- after the last scan, one `/clock` dt later (the node's timer step after it).
The world's draws are `harness.roboflag`'s, so a seed gives the same obstacles, route and
detections as a live `harness.demo --seed N` (the live run's are the same draws; only the DDS
path is missing). The bag's custom data (`harness.world`, `harness.start_time`,
`harness.duration`) is the demo's, so `harness.bag.load_run` reads it as a demo's bag.

Not written: the `mission`/`goal` topics (the fixed route needs no plan; the map scores do not
read them). One vehicle without a name only (the sweep's); `SimOptions.frame` must be `map`.
`probmap_replay` replays such a bag as the node would have run on the live simulator.
"""

from __future__ import annotations

import math
from pathlib import Path

from .bag import GridInfo
from .roboflag import World
from .sim_node import SimOptions
from .testing import BagBuilder, T, _time


def write_inputs(path: Path, options: SimOptions) -> int:
    """Writes the mission `options` describes into a new bag at `path` (module doc); returns the
    number of scans."""
    world_config = options.world
    if world_config.vehicle_names or options.frame != "map":
        raise ValueError("sim_bag writes one unnamed vehicle's scans in the map frame only")
    custom = {
        "harness.world": world_config.as_dict(),
        "harness.start_time": str(options.start_time),
        "harness.duration": str(options.duration),
    }
    grid = GridInfo(world_config.origin_x, world_config.origin_y, 1.0, 1, 1)  # no maps written
    bag = BagBuilder(path, grid, custom=custom)
    world = World(world_config)
    route = world.routes[0]
    dt = world_config.dt
    steps = int(math.floor(options.duration / dt + 1e-9))
    substeps = max(1, int(round(dt / options.clock_step)))
    h = dt / substeps

    def clock(t: float) -> None:
        bag.write("/clock", T["rosgraph_msgs/msg/Clock"](clock=_time(t)), t)

    try:
        for n in range(steps + 1):
            stamp = options.start_time + world.time
            clock(stamp)
            scan = world.scan(route.pose(world.time), 0)
            bag.truth(stamp, world.truth())
            bag.pose(stamp, scan.vehicle)
            bag.detections(stamp, scan.detections, scan.truth)
            if n == steps:
                break
            for k in range(1, substeps):
                clock(stamp + k * h)
                bag.pose(stamp + k * h, route.pose(world.time + k * h))
            world.advance(dt)
        clock(options.start_time + world.time + dt)
    finally:
        bag.close()
    return steps + 1
