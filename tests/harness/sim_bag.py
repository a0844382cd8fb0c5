"""The simulator's inputs of a seeded mission written straight into a bag, without DDS.

`write_inputs(path, options)` writes what `harness.sim_node` publishes on its fixed route, in
the order it publishes it, as rosbags' CDR (`harness.testing.BagBuilder`, log time = the
message's sim time, +1 ns per message so that the order survives):
- at each scan instant `start_time + n dt`: `/clock`, `ground_truth`, each vehicle's `pose` on its
  route, then each one's `detections` (frame `map`) and `detections_truth`;
- between scans, every `clock_step`: `/clock` and each vehicle's `pose` there (the simulator's
  odometry);
- after the last scan, one `/clock` dt later (the node's timer step after it).
The world's draws are `harness.roboflag`'s, so a seed gives the same obstacles, route and
detections as a live `harness.demo --seed N [--vehicles N]` (the live run's are the same draws,
drawn in the same order: every vehicle's scan in `vehicles` order at each instant; only the DDS
path is missing). With `WorldConfig.vehicle_names` (v1..vN as `--vehicles N` names them) each
vehicle's topics are under its name (`v1/pose`, `v1/detections`, `v1/detections_truth`), as
`harness.sim_node` publishes them. The bag's custom data (`harness.world`, `harness.start_time`,
`harness.duration`) is the demo's, so `harness.bag.load_run` reads it as a demo's bag.

Not written: the `mission`/`goal` topics (the fixed route needs no plan; the map scores do not
read them). `SimOptions.frame` must be `map`. `probmap_replay` replays such a bag as the node would
have run on the live simulator (with `vehicles` naming the vehicles when they have names).
"""

from __future__ import annotations

import math
from pathlib import Path

from .bag import GridInfo
from .roboflag import World
from .sim_node import SimOptions, vehicle_names
from .testing import BagBuilder, T, _time


def write_inputs(path: Path, options: SimOptions) -> int:
    """Writes the mission `options` describes into a new bag at `path` (module doc); returns the
    number of scans."""
    world_config = options.world
    if options.frame != "map":
        raise ValueError("sim_bag writes scans in the map frame only")
    custom = {
        "harness.world": world_config.as_dict(),
        "harness.start_time": str(options.start_time),
        "harness.duration": str(options.duration),
    }
    grid = GridInfo(world_config.origin_x, world_config.origin_y, 1.0, 1, 1)  # no maps written
    bag = BagBuilder(path, grid, custom=custom)
    world = World(world_config)
    vehicles = list(zip(vehicle_names(world_config), world.routes))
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
            # The live simulator's order: every scan drawn, the truth, the poses, the detections.
            scans = [world.scan(route.pose(world.time), i) for i, (_, route) in enumerate(vehicles)]
            bag.truth(stamp, world.truth())
            for (name, _), scan in zip(vehicles, scans):
                bag.pose(stamp, scan.vehicle, name)
            for (name, _), scan in zip(vehicles, scans):
                bag.detections(stamp, scan.detections, scan.truth, name)
            if n == steps:
                break
            for k in range(1, substeps):
                clock(stamp + k * h)
                for name, route in vehicles:
                    bag.pose(stamp + k * h, route.pose(world.time + k * h), name)
            world.advance(dt)
        clock(options.start_time + world.time + dt)
    finally:
        bag.close()
    return steps + 1
