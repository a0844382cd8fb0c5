"""Closed-loop mission outcomes and their aggregation over seeded missions; no ROS here.

A mission's outcome (`Outcome`) is read off the simulator's own record of it (`harness.mission`:
`Mission` for the legs, `CollisionLog` for the encounters): whether the vehicle got home, the
mission time (sim s from the first scan to the arrival home; for a mission not done, the time
flown until the run stopped, a lower bound), the collisions (encounters begun during the
mission: a true obstacle within vehicle_radius + obstacle_radius of the vehicle's centre,
counted once per encounter however long it lasts) and the closest approach (m, least distance to
any true obstacle during the mission).

Over the missions of each configuration (`summarise`): the mean of each quantity with its 95 %
Student-t interval (missions as independent draws, `harness.evaluate.interval`), and, on the
seeds two configurations share, the paired difference (configuration minus the reference, the
blind fixed route) with its interval. The issue's goal for the predicted maps (`verdict`): at
most half the blind route's collisions per mission, at no more than 1.3 x its mission time, and
fewer collisions than the decay costmap; each compared on the means over the shared seeds.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from .evaluate import interval
from .mission import CollisionLog, Mission

CONFIGS = ("blind", "present", "predicted", "decay")
"""The configurations compared, in the table's order (harness.closed_loop's module doc)."""

REFERENCE = "blind"
COLLISION_RATIO = 0.5
"""Goal: the predicted maps' collisions per mission at most this times the blind route's."""
TIME_RATIO = 1.3
"""Goal: their mission time at most this times the blind route's."""


@dataclass
class Outcome:
    """One mission of one configuration (module doc)."""

    config: str
    seed: int
    done: bool
    mission_time: float
    collisions: int
    closest_approach: float
    plans: int = 0
    """Plans the vehicle followed (0 on the fixed route)."""
    scans: int = 0
    sync_timeouts: int = 0
    """Scans whose map answer did not come within the simulator's sync timeout."""
    plan_timeouts: int = 0
    """Scans whose plan did not come within it (the vehicle flew the older plan meanwhile)."""
    wall_s: float = 0.0
    encounters: list[dict] = field(default_factory=list)
    """Each encounter of the mission: obstacle, start, end (s, None if still going), closest (m)."""

    @classmethod
    def from_record(
        cls, config: str, seed: int, mission: Mission, log: CollisionLog, now: float, **extra
    ) -> Outcome:
        """From a vehicle's mission and collision log at sim time `now` (the run's end)."""
        # Plain Python numbers: the log's arithmetic leaves numpy scalars, which JSON refuses.
        encounters = [
            {
                "obstacle": int(e.obstacle),
                "start": float(e.start),
                "end": None if e.end is None else float(e.end),
                "closest": float(e.closest),
            }
            for e in log.encounters
            if e.in_mission
        ]
        return cls(
            config=config,
            seed=int(seed),
            done=bool(mission.done),
            mission_time=float(mission.mission_time(now)),
            collisions=int(log.mission_collisions),
            closest_approach=float(log.mission_closest),
            encounters=encounters,
            **extra,
        )

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Outcome:
        return cls(**d)


QUANTITIES = ("collisions", "closest_approach", "mission_time")


def summarise(outcomes: list[Outcome]) -> dict:
    """Per configuration: missions, missions done, collision-free missions, each quantity's mean
    and interval, and its paired difference from the reference on the shared seeds."""
    by_config: dict[str, dict[int, Outcome]] = {}
    for o in outcomes:
        by_config.setdefault(o.config, {})[o.seed] = o
    reference = by_config.get(REFERENCE, {})
    out = {}
    for config in [c for c in CONFIGS if c in by_config] + sorted(set(by_config) - set(CONFIGS)):
        runs = by_config[config]
        row = {
            "missions": len(runs),
            "done": sum(o.done for o in runs.values()),
            "collision_free": sum(o.collisions == 0 for o in runs.values()),
            "seeds": sorted(runs),
        }
        for q in QUANTITIES:
            row[q] = interval([getattr(o, q) for o in runs.values()])
        shared = sorted(set(runs) & set(reference))
        row["paired_seeds"] = len(shared)
        for q in QUANTITIES:
            row[f"{q}_minus_{REFERENCE}"] = interval(
                [getattr(runs[s], q) - getattr(reference[s], q) for s in shared]
            )
        out[config] = row
    return out


def _shared_means(outcomes: list[Outcome], a: str, b: str, q: str) -> tuple[float, float, int] | None:
    """The means of `q` over the seeds configurations `a` and `b` share, and how many."""
    one = {o.seed: getattr(o, q) for o in outcomes if o.config == a}
    two = {o.seed: getattr(o, q) for o in outcomes if o.config == b}
    shared = sorted(set(one) & set(two))
    if not shared:
        return None
    return (sum(one[s] for s in shared) / len(shared), sum(two[s] for s in shared) / len(shared), len(shared))


def verdict(outcomes: list[Outcome], config: str = "predicted") -> dict:
    """The issue's three goals for `config` (module doc): each with the two means compared, the
    seeds they share, and whether it is met (None when a side is missing or the blind route's
    mean is 0, where a ratio says nothing)."""
    goals = {}
    for name, other, q, ratio in (
        ("collisions_at_most_half_blind", REFERENCE, "collisions", COLLISION_RATIO),
        ("time_at_most_1.3_blind", REFERENCE, "mission_time", TIME_RATIO),
        ("fewer_collisions_than_decay", "decay", "collisions", None),
    ):
        means = _shared_means(outcomes, config, other, q)
        if means is None:
            goals[name] = {"met": None, "seeds": 0}
            continue
        mine, theirs, n = means
        if ratio is None:
            met = mine < theirs
        elif theirs == 0:
            met = None
        else:
            met = mine <= ratio * theirs
        goals[name] = {"met": met, "seeds": n, config: mine, other: theirs}
    return goals


def _cell(s: dict, digits: int = 3) -> str:
    if s["mean"] is None:
        return "-"
    if s["lo"] is None:
        return f"{s['mean']:.{digits}g}"
    return f"{s['mean']:.{digits}g} [{s['lo']:.{digits}g}, {s['hi']:.{digits}g}]"


LABELS = {
    "blind": "blind fixed route",
    "present": "planner, present map",
    "predicted": "planner, predicted maps",
    "decay": "planner, decay costmap",
}


def format_summary(summary: dict, goals: dict | None = None) -> str:
    """The summary as markdown tables: the outcomes, then the paired differences from the
    blind route, then the goals."""
    lines = [
        "| configuration | missions | done | collision-free | collisions / mission | closest approach (m) | mission time (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for config, r in summary.items():
        lines.append(
            f"| {LABELS.get(config, config)} | {r['missions']} | {r['done']} | {r['collision_free']} | "
            f"{_cell(r['collisions'])} | {_cell(r['closest_approach'])} | {_cell(r['mission_time'])} |"
        )
    lines += [
        "",
        f"| minus the {LABELS[REFERENCE]}, same seeds | seeds | collisions | closest approach (m) | mission time (s) |",
        "|---|---|---|---|---|",
    ]
    for config, r in summary.items():
        if config == REFERENCE:
            continue
        cells = " | ".join(_cell(r[f"{q}_minus_{REFERENCE}"]) for q in QUANTITIES)
        lines.append(f"| {LABELS.get(config, config)} | {r['paired_seeds']} | {cells} |")
    if goals:
        lines.append("")
        for name, g in goals.items():
            state = {True: "met", False: "NOT met", None: "undecided"}[g["met"]]
            means = ", ".join(f"{k} {v:.3g}" for k, v in g.items() if k not in ("met", "seeds"))
            lines.append(f"- {name}: {state} ({g['seeds']} shared seeds{': ' + means if means else ''})")
    return "\n".join(lines)

