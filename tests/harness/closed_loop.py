"""The closed-loop evaluation: seeded missions home -> target -> home flown four ways, their
collisions, closest approach and mission time compared on the same seeds.

`python -m harness.closed_loop --missions N [--first-seed 1] --out DIR [--jobs J]` (inside
`./run.sh netns`: it speaks DDS) flies, for each seed, the mission of the RoboFlag world of that
seed (`roboflag.WorldConfig(seed=...)`, its defaults otherwise: 8 obstacles at 5 m/s, the
vehicle at 8 m/s from (-25, 0) to (25, 0) and back) in each configuration:

- `blind`: the fixed route, straight there and back, seeing nothing (no node, no planner);
- `present`: probmap_node and probmap_planner with `horizons` [] (the present map only);
- `predicted`: probmap_node with `prediction.horizons` and probmap_planner with the same
  `horizons` (`--horizons`, default demo.PREDICTION_HORIZONS); only when the node's `--help`
  declares `prediction.horizons`, otherwise left out with a note;
- `decay`: the exponential-decay costmap (`harness.decay_map` as a node, `--decay-tau`,
  `--decay-hit`, by default the setting of least Brier in docs/EVALUATION.md) and
  probmap_planner with `horizons` [] on its `probability_map`.

Obstacle motion and detection noise are drawn from streams of their own (`harness.roboflag`),
so one seed gives the same obstacles whatever the vehicle does: the configurations meet the
same obstacles. Each mission runs in a process of its own (`--one`), with a ROS_DOMAIN_ID of its
own, `--jobs` of them at a time (default: the machine's cores), as fast as the processes answer
under sim time: the simulator publishes each scan, waits for the map made of it (the
association statuses too with probmap_node), then for the plan made on that map, then moves on
(`sim_node`: `--scan-before-clock --sync --sync-plan`), so the run's content does not depend on
the machine's speed unless a wait times out (`--sync-timeout`, counted per mission). A mission
whose processes never answer the hand-shake before it begins is run again (ATTEMPTS). The run
ends when the vehicle is home, or at `--max-time` sim s (then the mission is "not done" and its
time is the time flown, a lower bound).

Per mission the simulator's own record (`harness.mission`, through `harness.outcomes`):
collisions (encounters with a true obstacle within vehicle_radius + obstacle_radius, 1 m + 0 m,
each counted once), closest approach, mission time. Written: DIR/<config>/seed<N>.json per
mission (a mission already written is not run again, so an interrupted run resumes),
DIR/missions.csv (a row per mission), DIR/closed_loop.json (the summary, `outcomes.summarise`,
and the goals, `outcomes.verdict`), and the tables printed as markdown.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

from .demo import (
    PREDICTION_HORIZONS,
    ROOT,
    NodeProcess,
    declares_parameter,
    node_command,
    node_parameters,
    planner_command,
    planner_parameters,
    ros_arguments,
)
from .decay_map import DEFAULT_HIT, DEFAULT_TAU_S
from .evaluate import parse_seeds
from .outcomes import CONFIGS, Outcome, format_summary, summarise, verdict
from .roboflag import WorldConfig
from .sim_node import SimOptions

HANDSHAKE_FAILED = "no answer to the hand-shake"
"""What a mission's error says when its processes never answered before the mission began."""

DOMAIN_BASE = 101
"""Job k's missions run on ROS_DOMAIN_ID DOMAIN_BASE + k (inside the loopback-only namespace)."""


def mission_options(config: str, seed: int, max_time: float, sync_timeout: float) -> SimOptions:
    """The simulator's options for one mission of `config` (module doc)."""
    blind = config == "blind"
    return SimOptions(
        world=WorldConfig(seed=seed),
        duration=max_time,
        rate=0.0,
        follow_plan=not blind,
        until_done=True,
        sync=not blind,
        sync_association=config in ("present", "predicted"),
        sync_plan=not blind,
        scan_before_clock=not blind,
        sync_timeout=sync_timeout,
    )


DECAY_WORLD_PARAMETERS = (
    "use_sim_time",
    "dt",
    "field.length",
    "field.width",
    "field.origin_x",
    "field.origin_y",
    "obstacle_count",
    "sensor.range",
    "sensor.angle",
)
"""The names of `demo.node_parameters` that `harness.decay_map` takes too."""


def mission_commands(config: str, options: SimOptions, args: argparse.Namespace) -> dict[str, list[str]]:
    """The processes one mission of `config` needs, by name: the map maker and the planner."""
    world = options.world
    if config == "blind":
        return {}
    horizons = tuple(args.horizons) if config == "predicted" else ()
    planner = planner_command(None) + ["--ros-args", *ros_arguments(planner_parameters(options, horizons))]
    if config == "decay":
        # The world's parameters the decay map shares with the node (it has no motion model
        # and no sensor noise).
        world_params = node_parameters(world)
        params = {name: world_params[name] for name in DECAY_WORLD_PARAMETERS}
        params |= {
            "decay.tau": float(args.decay_tau),
            "decay.hit": float(args.decay_hit),
            "publish.raw": False,
            "publish.after_scans_only": True,
        }
        maker = [sys.executable, "-m", "harness.decay_map", "--ros-args", *ros_arguments(params)]
        return {"decay_map": maker, "probmap_planner": planner}
    params = node_parameters(world)
    if horizons:
        params["prediction.horizons"] = [float(h) for h in horizons]
    params_file = ROOT / "config/roboflag.yaml"
    node = node_command(None) + [
        "--ros-args",
        *ros_arguments(params, params_file if params_file.exists() else None),
    ]
    return {"probmap_node": node, "probmap_planner": planner}


# One mission's sequence (start the processes, hand-shake, fly, stop, read the record) in one
# piece: its teardown must see everything the setup started.
def run_mission(config: str, seed: int, args: argparse.Namespace, logs: Path) -> Outcome:
    """Flies one mission of `config` on `seed` in this process (rclpy on this process's
    ROS_DOMAIN_ID) and returns its outcome; RuntimeError if a process fails or never answers."""
    import rclpy

    from .demo import wait_for_planner
    from .rosutil import spinning
    from .sim_node import SimNode

    options = mission_options(config, seed, args.max_time, args.sync_timeout)
    logs.mkdir(parents=True, exist_ok=True)
    commands = mission_commands(config, options, args)

    def start(name: str) -> None:
        children[name] = NodeProcess(commands.pop(name), logs / f"{config}_seed{seed}_{name}.log")

    # The map maker first, the planner once it has answered (as demo.run_demo, which says why).
    children: dict[str, NodeProcess] = {}
    for name in [n for n in commands if n != "probmap_planner"]:
        start(name)
    wall0 = time.monotonic()
    rclpy.init(args=["closed_loop"])
    sim = SimNode(options, name="closed_loop_sim")
    try:
        with spinning(sim):
            if children:
                if not sim.handshake(args.wait, association=options.sync_association):
                    raise RuntimeError(f"{HANDSHAKE_FAILED}: the map maker, {args.wait} s: {_tails(children)}")
                start("probmap_planner")
                if not wait_for_planner(sim, args.wait):
                    raise RuntimeError(f"{HANDSHAKE_FAILED}: probmap_planner, {args.wait} s: {_tails(children)}")
            sim.run(threading.Event())
        dead = [n for n, c in children.items() if not c.alive()]
        if dead:
            raise RuntimeError(f"{', '.join(dead)} exited during the mission: {_tails(children)}")
    finally:
        for child in children.values():
            child.stop()
        sim.destroy_node()
        rclpy.try_shutdown()
    v = sim.vehicles[0]
    return Outcome.from_record(
        config,
        seed,
        v.mission,
        v.log,
        sim.sim_time,
        plans=v.plans,
        scans=sim.scans,
        sync_timeouts=sim.sync_timeouts,
        plan_timeouts=sim.plan_timeouts,
        wall_s=time.monotonic() - wall0,
    )


def _tails(children: dict[str, NodeProcess]) -> str:
    return "".join(f"\n--- {n}:\n{c.tail()}" for n, c in children.items())


def mission_path(out: Path, config: str, seed: int) -> Path:
    return out / config / f"seed{seed}.json"


def run_all(jobs: list[tuple[str, int]], args: argparse.Namespace) -> list[str]:
    """Runs every (config, seed) mission not yet written, `args.jobs` at a time, each in a
    process of its own (`--one`) on the domain of its slot; returns the failures' messages."""
    pending = [(c, s) for c, s in jobs if not mission_path(args.out, c, s).exists()]
    failures: list[str] = []
    retried: list[str] = []
    lock = threading.Lock()
    done = [0]

    def worker(slot: int) -> None:
        env = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_BASE + slot)}
        while True:
            with lock:
                if not pending:
                    return
                config, seed = pending.pop(0)
            ok, err, attempts = _attempts(config, seed, env, args)
            with lock:
                done[0] += 1
                line = f"[closed_loop] {done[0]}/{len(jobs)} {config} seed {seed}: "
                line += _result_line(args.out, config, seed) if ok else "FAILED"
                if attempts > 1:
                    line += f" (attempt {attempts})"
                    retried.append(f"{config} seed {seed}: {attempts} attempts")
                print(line, file=sys.stderr, flush=True)
                if not ok:
                    failures.append(f"{config} seed {seed}: {err}")

    done[0] = len(jobs) - len(pending)
    threads = [threading.Thread(target=worker, args=(k,)) for k in range(max(1, args.jobs))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return failures, retried


ATTEMPTS = 3
"""A mission whose processes never answered the hand-shake (a DDS discovery that did not
complete, seen in about 6 % of the missions on the loaded machine) is run again, this many times
at most: nothing of the mission has happened before the hand-shake, so a new attempt is the same
mission."""


def _attempts(config: str, seed: int, env: dict, args: argparse.Namespace) -> tuple[bool, str, int]:
    """Runs one mission's `--one` process until it succeeds, a failure other than the
    hand-shake's, or ATTEMPTS: (succeeded, the last error, attempts made)."""
    cmd = [sys.executable, "-m", "harness.closed_loop", "--one", config, "--seed", str(seed), *_passed_on(args)]
    for attempt in range(1, ATTEMPTS + 1):
        try:
            run = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=args.mission_timeout)
        except subprocess.TimeoutExpired:
            return False, f"no result within {args.mission_timeout} s", attempt
        if run.returncode == 0:
            return True, "", attempt
        if HANDSHAKE_FAILED not in run.stderr:
            return False, run.stderr[-2000:], attempt
    return False, run.stderr[-2000:], ATTEMPTS


def _passed_on(args: argparse.Namespace) -> list[str]:
    """The options a `--one` child needs from its parent's command line."""
    return [
        "--out", str(args.out),
        "--max-time", repr(args.max_time),
        "--sync-timeout", repr(args.sync_timeout),
        "--wait", repr(args.wait),
        "--decay-tau", repr(args.decay_tau),
        "--decay-hit", repr(args.decay_hit),
        "--horizons", *[repr(h) for h in args.horizons],
    ]  # fmt: skip


def _result_line(out: Path, config: str, seed: int) -> str:
    o = Outcome.from_dict(json.loads(mission_path(out, config, seed).read_text()))
    return (
        f"{'done' if o.done else 'NOT done'} in {o.mission_time:.2f} s, {o.collisions} collision(s), "
        f"closest {o.closest_approach:.2f} m, {o.plans} plans, timeouts {o.sync_timeouts}/{o.plan_timeouts}, "
        f"{o.wall_s:.1f} s wall"
    )


def load_outcomes(out: Path, configs, seeds) -> list[Outcome]:
    """Every mission written under `out` for these configurations and seeds."""
    found = []
    for config in configs:
        for seed in seeds:
            path = mission_path(out, config, seed)
            if path.exists():
                found.append(Outcome.from_dict(json.loads(path.read_text())))
    return found


CSV_FIELDS = (
    "config", "seed", "done", "mission_time", "collisions", "closest_approach", "plans", "scans",
    "sync_timeouts", "plan_timeouts", "wall_s",
)  # fmt: skip


def write_outputs(out: Path, outcomes: list[Outcome], summary: dict, goals: dict, notes: list[str]) -> None:
    with open(out / "missions.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        w.writeheader()
        for o in outcomes:
            w.writerow({k: getattr(o, k) for k in CSV_FIELDS})
    (out / "closed_loop.json").write_text(
        json.dumps({"summary": summary, "goals": goals, "notes": notes}, indent=2) + "\n"
    )


def available_configs(wanted: list[str], horizons) -> tuple[list[str], list[str]]:
    """The configurations that can run here, and notes on those left out."""
    notes = []
    configs = list(wanted)
    if "predicted" in configs and not declares_parameter(node_command(None), "prediction.horizons"):
        configs.remove("predicted")
        notes.append("predicted: left out, the node does not declare prediction.horizons")
    if "predicted" in configs and not horizons:
        configs.remove("predicted")
        notes.append("predicted: left out, --horizons is empty")
    return configs, notes


def _one(args: argparse.Namespace) -> int:
    """`--one CONFIG --seed N`: one mission, written to OUT/CONFIG/seed<N>.json."""
    try:
        outcome = run_mission(args.one, args.seed, args, args.out / "logs")
    except RuntimeError as err:
        print(f"[closed_loop] {args.one} seed {args.seed}: {err}", file=sys.stderr)
        return 1
    path = mission_path(args.out, args.one, args.seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(outcome.as_dict(), indent=1) + "\n")
    tmp.replace(path)
    return 0


def main(argv=None) -> int:
    """`python -m harness.closed_loop --missions N --out DIR [options]` (module doc)."""
    parser = argparse.ArgumentParser(prog="python -m harness.closed_loop", description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--missions", type=int, default=30, help="seeded missions per configuration (%(default)s)")
    parser.add_argument("--first-seed", type=int, default=1, help="seeds first..first+N-1 (%(default)s)")
    parser.add_argument("--seeds", help="the seeds instead, e.g. 1-30 or 1,4,7")
    parser.add_argument(
        "--configs", nargs="+", choices=CONFIGS, default=list(CONFIGS), help="configurations (all)"
    )
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="missions at a time (%(default)s)")
    parser.add_argument(
        "--horizons", type=float, nargs="*", default=list(PREDICTION_HORIZONS), help="predicted: horizons, s"
    )
    parser.add_argument("--decay-tau", type=float, default=DEFAULT_TAU_S, help="decay: tau, s (%(default)s)")
    parser.add_argument("--decay-hit", type=float, default=DEFAULT_HIT, help="decay: hit (%(default)s)")
    parser.add_argument("--max-time", type=float, default=60.0, help="longest mission, sim s (%(default)s)")
    parser.add_argument(
        "--sync-timeout", type=float, default=10.0, help="longest wait for an answer, wall s (%(default)s)"
    )
    parser.add_argument("--wait", type=float, default=30.0, help="wall s for the processes to come up (%(default)s)")
    parser.add_argument(
        "--mission-timeout", type=float, default=600.0, help="wall s before a mission is killed (%(default)s)"
    )
    parser.add_argument("--one", choices=CONFIGS, help=argparse.SUPPRESS)
    parser.add_argument("--seed", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one:
        return _one(args)
    try:
        seeds = parse_seeds(args.seeds) if args.seeds else list(range(args.first_seed, args.first_seed + args.missions))
    except ValueError:
        parser.error(f"--seeds wants e.g. 1-30 or 1,3,5, got {args.seeds!r}")
    args.out.mkdir(parents=True, exist_ok=True)
    configs, notes = available_configs(args.configs, args.horizons)
    for note in notes:
        print(f"[closed_loop] {note}", file=sys.stderr)
    jobs = [(c, s) for s in seeds for c in configs]
    failures, retried = run_all(jobs, args)
    for f in failures:
        print(f"[closed_loop] failed: {f}", file=sys.stderr)
    outcomes = load_outcomes(args.out, configs, seeds)
    summary = summarise(outcomes)
    goals = verdict(outcomes)
    notes += [f"failed: {f}" for f in failures] + [f"hand-shake retried: {r}" for r in retried]
    write_outputs(args.out, outcomes, summary, goals, notes)
    print(format_summary(summary, goals))
    print(f"\nwritten {args.out / 'missions.csv'}, {args.out / 'closed_loop.json'}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
