"""A vehicle's mission (home -> target -> home), its collisions with the true obstacles, and
how both are recorded on the simulator's `mission` topic. No ROS here: the simulator fills the
messages, `harness.bag` reads them back through `MissionStatus.parse` and `Encounter.parse`.

Mission: it starts at the first scan, heading for the target (phase `outbound`); within
`goal_tolerance` (default 1 m) of the target the goal becomes home (phase `return`); within it
of home the mission is done (phase `done`) and its time is the sim time since the start. The
simulator checks at every pose it flies through (each /clock step).

Collisions: a true obstacle within `collision_distance` = `vehicle_radius` + `obstacle_radius`
(defaults 1.0 m, the planner's `vehicle_radius`, and 0.0 m, the node's `obstacle_radius`: obstacle
centres) of the vehicle's centre. Counted once per encounter: an encounter begins when the
distance falls to the collision distance or below and ends when it exceeds it again. Checked
exactly between the poses given: both the vehicle (between its poses, one per /clock step) and
each obstacle (between its switches and arrivals, `World.paths`) move straight at constant
speed there, so the distance is that of two straight motions, whose least value and crossings
of the collision distance have closed forms; no encounter falls between two samples.

The record, diagnostic_msgs/DiagnosticArray on `mission` (reliable, volatile), header.stamp the
sim time; after every scan and once more at the end of the run:
- one status per vehicle, name `harness/mission`, hardware_id the vehicle's name, level OK
  (WARN once the mission had a collision), message e.g. "return, 1 collision", values:
  `vehicle`, `mode` (`fixed_route` | `follow_plan`), `phase` (`outbound` | `return` | `done`),
  `done` (`true` | `false`), `goal_x`, `goal_y` (m), `mission_time` (s, to now or to the
  arrival home), `collisions` (encounters begun during the mission), `closest_approach` (m, least
  distance to any true obstacle during the mission), `closest_obstacle` (its id), `in_contact`
  (ids within the collision distance now, comma-separated), `collision_distance` (m), `plans`
  (plans followed so far), `run_collisions`, `run_closest_approach` (the same over the whole run,
  which on the fixed route goes on after the mission);
- one status per encounter that ended since the last message (or is still going at the end of
  the run), name `harness/collision`, values `vehicle`, `obstacle`, `start`, `end` (sim time s;
  `end` empty if still going), `closest` (m), `in_mission` (`true` if it began before the
  mission was done).
Floats are written %.9e.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

VEHICLE_RADIUS = 1.0
"""Default vehicle radius (m), the planner's `vehicle_radius` default (docs/INTERFACE.md)."""

OBSTACLE_RADIUS = 0.0
"""Default obstacle radius (m), the node's `obstacle_radius` default: obstacle centres."""

GOAL_TOLERANCE = 1.0
"""Default distance (m) from a goal at which its leg is done."""

MISSION = "harness/mission"
"""Name of a mission status."""

COLLISION = "harness/collision"
"""Name of an encounter status."""


class Mission:
    """The legs home -> target -> home of one vehicle (module doc)."""

    def __init__(self, home, target, start_time: float, tolerance: float = GOAL_TOLERANCE):
        self.home = (float(home[0]), float(home[1]))
        self.target = (float(target[0]), float(target[1]))
        self.start_time = start_time
        self.tolerance = tolerance
        self.phase = "outbound"
        self.end_time: float | None = None
        """Sim time of the arrival home (None until then)."""

    @property
    def goal(self) -> tuple[float, float]:
        """Where the vehicle is heading: the target, then home."""
        return self.target if self.phase == "outbound" else self.home

    @property
    def done(self) -> bool:
        """Whether the vehicle is back home."""
        return self.phase == "done"

    def update(self, xy, now: float) -> str | None:
        """The vehicle is at `xy` at `now`: returns the new phase if a leg ended, else None."""
        if self.done or math.dist(xy, self.goal) > self.tolerance:
            return None
        if self.phase == "outbound":
            self.phase = "return"
        else:
            self.phase, self.end_time = "done", now
        return self.phase

    def mission_time(self, now: float) -> float:
        """Sim time since the start, to `now` or to the arrival home (s)."""
        return (self.end_time if self.end_time is not None else now) - self.start_time


@dataclass
class Encounter:
    """One obstacle within the collision distance of the vehicle, from `start` to `end` (s)."""

    vehicle: str
    obstacle: int
    start: float
    closest: float
    """Least distance during the encounter (m)."""
    in_mission: bool
    """Whether it began before the mission was done."""
    end: float | None = None
    """None while it goes on."""

    def values(self) -> dict[str, str]:
        """The `harness/collision` status values (module doc)."""
        return {
            "vehicle": self.vehicle,
            "obstacle": str(self.obstacle),
            "start": f"{self.start:.9e}",
            "end": "" if self.end is None else f"{self.end:.9e}",
            "closest": f"{self.closest:.9e}",
            "in_mission": _bool(self.in_mission),
        }

    @classmethod
    def parse(cls, values: dict[str, str]) -> Encounter:
        """From the values of a `harness/collision` status."""
        return cls(
            vehicle=values.get("vehicle", ""),
            obstacle=int(values["obstacle"]),
            start=float(values["start"]),
            closest=float(values["closest"]),
            in_mission=values.get("in_mission") == "true",
            end=float(values["end"]) if values.get("end") else None,
        )


def _bool(b: bool) -> str:
    return "true" if b else "false"


def _crossings(ra: np.ndarray, d: np.ndarray, r: float) -> tuple[float, float] | None:
    """The u in [0, 1] (first, last) where |ra + u d| = r, if the distance reaches r or less."""
    a, b, c = float(d @ d), 2.0 * float(ra @ d), float(ra @ ra) - r * r
    if a == 0.0:
        return (0.0, 1.0) if c <= 0.0 else None
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return None
    root = math.sqrt(disc)
    lo, hi = (-b - root) / (2.0 * a), (-b + root) / (2.0 * a)
    if hi < 0.0 or lo > 1.0:
        return None
    return (max(lo, 0.0), min(hi, 1.0))


@dataclass
class CollisionLog:
    """Encounters of one vehicle with the true obstacles (module doc)."""

    vehicle: str
    distance: float
    """The collision distance, vehicle_radius + obstacle_radius (m)."""
    mission_end: float | None = None
    """Set by the caller when the mission is done: later encounters are not the mission's."""
    encounters: list[Encounter] = field(default_factory=list)
    closest: float = math.inf
    """Least distance to any obstacle over the run (m)."""
    mission_closest: float = math.inf
    """Least distance to any obstacle during the mission (m)."""
    mission_closest_obstacle: int = 0
    _open: dict[int, Encounter] = field(default_factory=dict)
    _ended: list[Encounter] = field(default_factory=list)

    @property
    def in_contact(self) -> list[int]:
        """Ids of the obstacles within the collision distance now."""
        return sorted(self._open)

    @property
    def mission_collisions(self) -> int:
        """Encounters begun during the mission."""
        return sum(e.in_mission for e in self.encounters)

    def _in_mission(self, t: float) -> bool:
        return self.mission_end is None or t <= self.mission_end

    def observe(self, vehicle: np.ndarray, paths: list[np.ndarray]) -> None:
        """The vehicle flew through the rows (t s, x, y) of `vehicle`, straight between two, while
        obstacle i (row i-1 of `paths`, rows (t, x, y) likewise) moved: updates the encounters
        over the span of `vehicle`. Successive calls share their end and start times."""
        vehicle = np.asarray(vehicle, dtype=float).reshape(-1, 3)
        t0, t1 = vehicle[0, 0], vehicle[-1, 0]
        for i, path in enumerate(paths, start=1):
            path = np.asarray(path, dtype=float).reshape(-1, 3)
            times = np.union1d(vehicle[:, 0], path[:, 0])
            if self.mission_end is not None:
                times = np.union1d(times, [self.mission_end])
            times = times[(times >= t0) & (times <= t1)]
            rel = np.column_stack(
                [
                    np.interp(times, path[:, 0], path[:, k]) - np.interp(times, vehicle[:, 0], vehicle[:, k])
                    for k in (1, 2)
                ]
            )
            if len(times) == 1:
                self._interval(i, times[0], times[0], rel[0], rel[0])
            for k in range(len(times) - 1):
                self._interval(i, times[k], times[k + 1], rel[k], rel[k + 1])

    def _interval(self, obstacle: int, ta: float, tb: float, ra: np.ndarray, rb: np.ndarray) -> None:
        """The obstacle's position relative to the vehicle goes straight from `ra` at `ta` to `rb`
        at `tb`: the least distance and the crossings of the collision distance."""
        d = rb - ra
        dd = float(d @ d)
        u = 0.0 if dd == 0.0 else min(max(-float(ra @ d) / dd, 0.0), 1.0)
        least = float(np.hypot(*(ra + u * d)))
        self.closest = min(self.closest, least)
        if self._in_mission(tb) and least < self.mission_closest:
            self.mission_closest, self.mission_closest_obstacle = least, obstacle
        cross = _crossings(ra, d, self.distance)
        enc = self._open.get(obstacle)
        if enc is None:
            if cross is None:
                return
            start = ta + cross[0] * (tb - ta)
            enc = Encounter(self.vehicle, obstacle, start, least, self._in_mission(start))
            self.encounters.append(enc)
            self._open[obstacle] = enc
        enc.closest = min(enc.closest, least)
        if float(np.hypot(*rb)) > self.distance:
            # Within the distance at the interval's start or from cross[0], out by its end.
            enc.end = ta + (cross[1] if cross is not None else 0.0) * (tb - ta)
            del self._open[obstacle]
            self._ended.append(enc)

    def take_finished(self, final: bool = False) -> list[Encounter]:
        """The encounters ended since the last call, in the order they ended (with `final`, then
        those still going too, in the order they began)."""
        done, self._ended = self._ended, []
        if final:
            done += sorted(self._open.values(), key=lambda e: e.start)
        return done


def mission_values(
    vehicle: str, mode: str, mission: Mission, log: CollisionLog, now: float, plans: int
) -> dict[str, str]:
    """The `harness/mission` status values of one vehicle at `now` (module doc)."""
    contact = log.in_contact
    return {
        "vehicle": vehicle,
        "mode": mode,
        "phase": mission.phase,
        "done": _bool(mission.done),
        "goal_x": f"{mission.goal[0]:.9e}",
        "goal_y": f"{mission.goal[1]:.9e}",
        "mission_time": f"{mission.mission_time(now):.9e}",
        "collisions": str(log.mission_collisions),
        "closest_approach": f"{log.mission_closest:.9e}",
        "closest_obstacle": str(log.mission_closest_obstacle),
        "in_contact": ",".join(str(i) for i in contact),
        "collision_distance": f"{log.distance:.9e}",
        "plans": str(plans),
        "run_collisions": str(len(log.encounters)),
        "run_closest_approach": f"{log.closest:.9e}",
    }


def mission_message(values: dict[str, str]) -> str:
    """The status's one-line message, e.g. "return, 1 collision"."""
    n = int(values["collisions"])
    return f"{values['phase']}, {n} collision{'' if n == 1 else 's'}"


@dataclass
class MissionStatus:
    """One `harness/mission` status read back (module doc)."""

    stamp: float
    vehicle: str
    mode: str
    phase: str
    done: bool
    goal: tuple[float, float]
    mission_time: float
    collisions: int
    closest_approach: float
    closest_obstacle: int
    in_contact: list[int]
    collision_distance: float
    plans: int
    run_collisions: int
    run_closest_approach: float

    @classmethod
    def parse(cls, stamp: float, values: dict[str, str]) -> MissionStatus:
        """From the values of a `harness/mission` status stamped `stamp` (s)."""
        return cls(
            stamp=stamp,
            vehicle=values.get("vehicle", ""),
            mode=values["mode"],
            phase=values["phase"],
            done=values["done"] == "true",
            goal=(float(values["goal_x"]), float(values["goal_y"])),
            mission_time=float(values["mission_time"]),
            collisions=int(values["collisions"]),
            closest_approach=float(values["closest_approach"]),
            closest_obstacle=int(values["closest_obstacle"]),
            in_contact=[int(i) for i in values["in_contact"].split(",") if i],
            collision_distance=float(values["collision_distance"]),
            plans=int(values["plans"]),
            run_collisions=int(values["run_collisions"]),
            run_closest_approach=float(values["run_closest_approach"]),
        )
