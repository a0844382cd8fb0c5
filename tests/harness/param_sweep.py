"""Sweeps of probmap's own parameters: N seeded missions x a grid of parameter sets, through
`probmap_replay`, on every core; one CSV row of the scorecard per run, and a plot.

`python -m harness.param_sweep OUT --seeds 1-10 --param motion.switch_rate=0.8,1.6,3.2
--param motion.shift=parabolic,bilinear [--duration 60] [--vehicles v1,v2] [--jobs N] [--keep]`
(or `./run.sh sweep OUT ...`):
1. Each seed's mission is simulated once, offline (`harness.sim_bag`: the simulator's inputs of
   a `harness.demo --seed N --duration D` written straight into OUT/inputs/seed<N>, no DDS; an
   existing one is reused). With `--vehicles`, the mission is flown by those named vehicles
   (`harness.demo --vehicle-names`), every one fed to the node (its `vehicles` parameter), into
   OUT/inputs/seed<N>_<v1>+<v2>...: a mission of other vehicles is never reused for it.
2. The parameter sets are the product of the `--param NAME=V1,V2,...` lists (values typed as
   YAML, as `-p` types them); with no `--param`, the one set of the params file unchanged. Each
   (seed, set) is a run: `probmap_replay` replays the seed's bag with the demo's command line
   (`--params-file`, default config/roboflag.yaml, and `harness.demo.node_parameters` of the
   world), the set's values overriding both, into OUT/runs/seed<N>_set<K>; the run is scored
   (`harness.scorecard.score` on the inputs' and the replay's bags read as one) and its replay
   deleted unless `--keep`.
3. The runs go to a process pool of `--jobs` workers (default: every core), each a replay (one
   core) then its scoring; a progress line on stderr.

Written: OUT/sweep.csv, one row per run in (set, seed) order: `seed`, `set` (K), one column per
swept parameter, then the scorecard's numbers (`MAP_KEYS`: Brier and log score of Map_T over all
cells and within 15 m of the vehicle, and the Brier skill against the uniform prior; and
`harness.evaluate.association_columns`: decisions, error rate, mean P(error), ECE, identity
switches, MOTA, GOSPA); OUT/sweep.png, per metric the runs of each set and their mean with its
95 % interval (`harness.evaluate.interval`); OUT/sets.json, the sets by K. Nothing in a row
depends on the machine or the order the pool ran the runs in: two sweeps write the same CSV.

The belief grids (`beliefs/obstacle_<i>`) are not published in the replays
(`publish.belief_grids: false` unless swept): nothing scored reads them, and they are most of
a replay's bytes.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import os
import shutil
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from .bag import load_run
from .demo import ROOT, feed_vehicles, node_parameters, ros_arguments
from .evaluate import OTHER_KEYS, association_columns, interval, parse_seeds
from .roboflag import WorldConfig
from .scorecard import Baselines, score
from .sim_bag import write_inputs
from .sim_node import SimOptions

MAP_KEYS = ("brier", "brier_near", "log", "log_near", "brier_skill", "brier_near_skill")
"""Map_T's columns, from the scorecard's `maps.series.probmap`."""
PLOTTED = ("brier", "brier_near", "log_near", "error_rate", "identity_switches", "gospa")
"""The panels of sweep.png."""
FIXED = {"publish.belief_grids": False}
"""Set in every replay unless swept (module doc)."""
REPLAY = Path(os.environ.get("PROBMAP_REPLAY", ROOT / "target" / "release" / "probmap_replay"))


@dataclass(frozen=True)
class Job:
    """One run: seed x parameter set."""

    seed: int
    set_index: int
    values: tuple[tuple[str, object], ...]
    """The set's (name, value)s."""
    inputs: Path
    output: Path
    params_file: Path
    replay: Path
    keep: bool
    vehicles: tuple[str, ...] = ()
    """The mission's vehicles' names (`WorldConfig.vehicle_names`), all fed to the node."""


def parse_param(text: str) -> tuple[str, list]:
    """`NAME=V1,V2,...` as (NAME, values typed as YAML)."""
    name, sep, values = text.partition("=")
    if not sep or not name or not values:
        raise ValueError(f"--param wants NAME=V1,V2,..., got {text!r}")
    return name, [yaml.safe_load(v) for v in values.split(",")]


def parameter_sets(params: list[tuple[str, list]]) -> list[tuple[tuple[str, object], ...]]:
    """The product of the lists, the first parameter varying slowest."""
    names = [n for n, _ in params]
    return [tuple(zip(names, combo)) for combo in itertools.product(*(v for _, v in params))]


def replay_command(job: Job) -> list[str]:
    """`probmap_replay IN OUT --ros-args ...`: the demo's command line, the set's values last."""
    world = WorldConfig(seed=job.seed, vehicle_names=job.vehicles)
    _, fed = feed_vehicles(SimOptions(world=world), node_parameters(world))
    params = {**fed, **FIXED, **dict(job.values)}
    return [str(job.replay), str(job.inputs), str(job.output), "--ros-args", *ros_arguments(params, job.params_file)]


def score_row(job: Job, card: dict) -> dict:
    """The run's CSV row (module doc)."""
    probmap = card["maps"]["series"]["probmap"]
    row: dict = {"seed": job.seed, "set": job.set_index, **{name: value for name, value in job.values}}
    row.update({"frames": card["maps"]["frames"], "scans": card["counts"]["scans"]})
    row.update({k: probmap[k] for k in MAP_KEYS})
    row.update(association_columns(card))
    return row


def replay_job(job: Job) -> Path:
    """Replays one run into `job.output` (replaced if there); the output."""
    if job.output.exists():
        shutil.rmtree(job.output)
    job.output.parent.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(replay_command(job), capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"probmap_replay failed on seed {job.seed}, set {job.set_index}: {proc.stderr.strip()}")
    return job.output


def run_job(job: Job) -> dict:
    """Replays and scores one run (in a pool worker); its row."""
    replay_job(job)
    card = score(load_run(job.inputs, job.output), Baselines(decay_tau=None))
    if not job.keep:
        shutil.rmtree(job.output)
    return score_row(job, card)


def write_seed(path: Path, seed: int, duration: float, vehicles: tuple[str, ...] = ()) -> Path:
    """The seed's inputs bag (module doc, step 1) flown by `vehicles` (their names; () the one
    unnamed vehicle), written unless it exists."""
    if not path.exists():
        tmp = path.with_name(path.name + ".part")
        if tmp.exists():
            shutil.rmtree(tmp)
        world = WorldConfig(seed=seed, vehicle_names=tuple(vehicles))
        write_inputs(tmp, SimOptions(world=world, duration=duration))
        tmp.rename(path)
    return path


class Progress:
    """`[sweep] runs 37/100, 1m12s, about 2m left` on stderr, rewritten on a terminal."""

    def __init__(self, total: int, stream=sys.stderr):
        self.total, self.stream, self.t0 = total, stream, time.monotonic()
        self.tty = stream.isatty()

    def __call__(self, done: int) -> None:
        elapsed = time.monotonic() - self.t0
        left = elapsed / done * (self.total - done) if done else 0.0
        line = f"[sweep] runs {done}/{self.total}, {_duration(elapsed)}, about {_duration(left)} left"
        if self.tty:
            self.stream.write("\r" + line + "\033[K")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def done(self) -> float:
        """Ends the line; the wall time so far (s)."""
        if self.tty:
            self.stream.write("\n")
        return time.monotonic() - self.t0


def _duration(s: float) -> str:
    return f"{int(s // 60)}m{int(s % 60):02d}s" if s >= 60 else f"{s:.0f}s"


def sweep(
    jobs: list[Job], workers: int, seeds: dict[int, tuple[Path, float]], progress=None, vehicles: tuple[str, ...] = ()
) -> list[dict]:
    """Writes the seeds' inputs (flown by `vehicles`), then runs every job, on `workers`
    processes; the rows in (set, seed) order."""
    rows = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for f in as_completed([pool.submit(write_seed, p, s, d, vehicles) for s, (p, d) in seeds.items()]):
            f.result()
        futures = [pool.submit(run_job, job) for job in jobs]
        for done, f in enumerate(as_completed(futures), start=1):
            rows.append(f.result())
            if progress:
                progress(done)
    return sorted(rows, key=lambda r: (r["set"], r["seed"]))


def write_csv(rows: list[dict], path: Path) -> Path:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def set_label(values) -> str:
    return ", ".join(f"{n}={v}" for n, v in values) or "params file"


def write_plot(rows: list[dict], sets: list, path: Path) -> Path:
    """sweep.png (module doc)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(PLOTTED), 1, figsize=(max(6.0, 0.9 * len(sets) + 3.0), 2.2 * len(PLOTTED)))
    x = np.arange(len(sets))
    for ax, key in zip(np.atleast_1d(axes), PLOTTED):
        for k in range(len(sets)):
            v = [r[key] for r in rows if r["set"] == k and r[key] is not None]
            ax.plot(np.full(len(v), k) + 0.15, v, ".", color="0.6", ms=4)
            s = interval(v)
            if s["mean"] is not None:
                err = None if s["lo"] is None else [[s["mean"] - s["lo"]], [s["hi"] - s["mean"]]]
                ax.errorbar([k], [s["mean"]], yerr=err, fmt="o", color="C0", capsize=3)
        ax.set_ylabel(key)
        ax.set_xticks(x)
        ax.set_xticklabels([] if ax is not np.atleast_1d(axes)[-1] else [str(k) for k in x])
    np.atleast_1d(axes)[-1].set_xlabel("parameter set (sets.json): mean, 95 % interval, runs in grey")
    seeds = sorted({r["seed"] for r in rows})
    fig.suptitle(f"probmap_replay sweep: {len(sets)} sets x {len(seeds)} seeds")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def format_summary(rows: list[dict], sets: list) -> str:
    """Per set, the mean [95 % interval] of Brier, Brier near, error rate and GOSPA (markdown)."""
    keys = ("brier", "brier_near", "log_near", "error_rate", "identity_switches", "gospa")
    lines = ["| set | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
    for k, values in enumerate(sets):
        cells = []
        for key in keys:
            s = interval(r[key] for r in rows if r["set"] == k)
            if s["mean"] is None:
                cells.append("-")
            elif s["lo"] is None:
                cells.append(f"{s['mean']:.4g}")
            else:
                cells.append(f"{s['mean']:.4g} [{s['lo']:.4g}, {s['hi']:.4g}]")
        lines.append(f"| {k}: {set_label(values)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    """`python -m harness.param_sweep OUT --seeds ... --param NAME=V1,V2 ...` (module doc)."""
    parser = argparse.ArgumentParser(
        prog="python -m harness.param_sweep",
        description=" ".join(__doc__.split("\n\n")[0].split()),
        epilog="Example: --seeds 1-10 --param motion.switch_rate=0.8,1.6,3.2 --param motion.shift=parabolic,bilinear "
        "(3 x 2 sets x 10 seeds = 60 runs). Writes OUT/sweep.csv (a row per run), OUT/sweep.png, OUT/sets.json.",
    )
    parser.add_argument("out", type=Path, help="directory of the sweep (inputs/, runs/, sweep.csv, sweep.png)")
    parser.add_argument("--seeds", default="1-10", help="seeds, e.g. 1-10 or 1,3,5 (%(default)s)")
    parser.add_argument("--duration", type=float, default=60.0, help="mission length, sim s (%(default)s)")
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=V1,V2",
        help="a node parameter and its values (YAML); repeated, the sets are the product",
    )
    parser.add_argument(
        "--params-file", type=Path, default=ROOT / "config" / "roboflag.yaml", help="base parameters (%(default)s)"
    )
    parser.add_argument(
        "--vehicles", default="", metavar="V1,V2", help="the mission's named vehicles, all fed to the node (one unnamed)"
    )
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes (%(default)s)")
    parser.add_argument("--keep", action="store_true", help="keep each replay's bag (OUT/runs/)")
    parser.add_argument("--replay", type=Path, default=REPLAY, help="probmap_replay (%(default)s)")
    args = parser.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
        params = [parse_param(p) for p in args.param]
    except ValueError as err:
        parser.error(str(err))
    if not args.replay.exists():
        parser.error(f"no probmap_replay at {args.replay} (cargo build --release, or --replay)")
    if args.duration <= 0 or args.jobs < 1:
        parser.error("--duration and --jobs must be positive")
    vehicles = tuple(v.strip() for v in args.vehicles.split(",")) if args.vehicles else ()
    if any(not v for v in vehicles) or len(set(vehicles)) != len(vehicles):
        parser.error(f"--vehicles: names must be non-empty and distinct, got {args.vehicles!r}")
    sets = parameter_sets(params)
    (args.out / "inputs").mkdir(parents=True, exist_ok=True)
    (args.out / "runs").mkdir(exist_ok=True)
    flown = "_" + "+".join(vehicles) if vehicles else ""
    inputs = {s: (args.out / "inputs" / f"seed{s}{flown}", args.duration) for s in seeds}
    jobs = [
        Job(s, k, values, inputs[s][0], args.out / "runs" / f"seed{s}_set{k}", args.params_file.resolve(),
            args.replay, args.keep, vehicles)
        for k, values in enumerate(sets)
        for s in seeds
    ]
    print(f"[sweep] {len(sets)} parameter sets x {len(seeds)} seeds = {len(jobs)} runs of {args.duration:g} s, "
          f"{len(vehicles) or 1} vehicle(s), {args.jobs} workers", file=sys.stderr)
    progress = Progress(len(jobs))
    try:
        rows = sweep(jobs, args.jobs, inputs, progress, vehicles)
    except RuntimeError as err:
        print(f"\n[sweep] {err}", file=sys.stderr)
        return 1
    wall = progress.done()
    (args.out / "sets.json").write_text(
        json.dumps([{"set": k, "values": dict(v)} for k, v in enumerate(sets)], indent=2) + "\n"
    )
    print(format_summary(rows, sets))
    for path in (write_csv(rows, args.out / "sweep.csv"), write_plot(rows, sets, args.out / "sweep.png")):
        print(f"written {path}")
    print(f"[sweep] {len(jobs)} runs in {wall:.1f} s wall", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
