"""Parameter sweeps of a baseline over recorded runs: the decay map's tau and hit, scored as the
scorecard scores every map (`scorecard.score_maps`: same frames, same truth, same metrics).

A row per (hit, tau): Brier and log score over all cells and near the vehicle, each averaged
over the runs (each run's mean over its frames, then the mean over runs), and each run's own
(`per_run`, in the runs' order). The best setting is
the one of least Brier (over all cells; and, apart, near the vehicle). Tuned and scored on the
same runs, the best row is in-sample: it favours the baseline.

Run `python -m harness.sweep BAG [BAG ...] [--tau 0.1 0.5 2] [--hit 1 0.35] [--json FILE]`.
`harness.evaluate` runs seeded missions and tunes the decay map on the other missions than the
one scored; sweeps over probmap's own parameters come with `probmap_replay` (docs/EVALUATION.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .bag import Run, load_run
from .decay_map import decay_series
from .scorecard import Baselines, fmt, map_series, score_maps

TAUS = (0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0)
"""Default taus (s)."""
HITS = (1.0, 0.5, 0.35, 0.25)
"""Default hit values: the costmap's lethal 1, and lower ones."""
KEYS = ("brier", "brier_near", "log", "log_near")


def decay_sweep(runs: list[Run], taus=TAUS, hits=HITS, free: float = 0.0) -> dict:
    """The decay map's scores at every (hit, tau) over `runs` (module doc), with the uniform
    prior's and probmap's on the same frames for reference."""
    return combine_sweeps([sweep_run(run, taus, hits, free) for run in runs], free)


def sweep_run(run: Run, taus=TAUS, hits=HITS, free: float = 0.0) -> dict:
    """One run's part of `decay_sweep`: its path, the references' scores and the decay map's at
    every (hit, tau) in the sweep's order; runs are swept apart (in parallel, by
    `harness.evaluate`) and combined by `combine_sweeps`."""
    series = map_series(run, Baselines(decay_tau=None))
    ref = score_maps(run, series)["series"]
    settings = []
    for hit in hits:
        for tau in taus:
            one = {"probmap": series["probmap"], "decay": dict(decay_series(run, tau, hit, free))}
            res = score_maps(run, one, scored=("decay",))["series"]["decay"]
            settings.append((float(hit), float(tau), {k: res[k] for k in KEYS}))
    return {
        "path": str(run.path),
        "reference": {name: {k: ref[name][k] for k in KEYS} for name in ("probmap", "uniform")},
        "settings": settings,
    }


def combine_sweeps(parts: list[dict], free: float = 0.0) -> dict:
    """`decay_sweep`'s result from its runs' `sweep_run` parts, in the runs' order."""
    rows = []
    for i, (hit, tau, _) in enumerate(parts[0]["settings"] if parts else []):
        got = {k: [p["settings"][i][2][k] for p in parts] for k in KEYS}
        rows.append({"hit": hit, "tau_s": tau, **{k: _mean(v) for k, v in got.items()}, "per_run": got})

    def best(key):
        scored = [r for r in rows if r[key] is not None]
        r = min(scored, key=lambda r: r[key]) if scored else None
        return None if r is None else {"hit": r["hit"], "tau_s": r["tau_s"], key: r[key]}

    reference = {
        name: {k: _mean([p["reference"][name][k] for p in parts]) for k in KEYS} for name in ("probmap", "uniform")
    }
    return {
        "runs": [p["path"] for p in parts],
        "free": free,
        "rows": rows,
        "reference": reference,
        "best": best("brier"),
        "best_near": best("brier_near"),
    }


def _mean(values):
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def format_sweep(sweep: dict) -> str:
    """The sweep as a table, the references and the best rows under it."""
    head = f"  {'hit':>5s} {'tau (s)':>8s} {'Brier':>10s} {'Brier near':>11s} {'log':>8s} {'log near':>9s}"
    lines = [head]

    def row(a, b, r):
        return (
            f"  {a:>5s} {b:>8s} {fmt(r['brier']):>10s} {fmt(r['brier_near']):>11s} "
            f"{fmt(r['log']):>8s} {fmt(r['log_near']):>9s}"
        )

    for r in sweep["rows"]:
        lines.append(row(f"{r['hit']:g}", f"{r['tau_s']:g}", r))
    for name, r in sweep["reference"].items():
        lines.append(row("", name, r))
    b, n = sweep["best"], sweep["best_near"]
    if b and n:
        lines.append(
            f"  best: hit {b['hit']:g}, tau {b['tau_s']:g} s (Brier over all cells); "
            f"hit {n['hit']:g}, tau {n['tau_s']:g} s (near the vehicle)"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    """`python -m harness.sweep BAG [BAG ...] [--tau ...] [--hit ...] [--json FILE]`."""
    parser = argparse.ArgumentParser(prog="python -m harness.sweep", description=__doc__.split("\n")[0])
    parser.add_argument("bags", type=Path, nargs="+", metavar="BAG")
    parser.add_argument("--tau", type=float, nargs="+", default=list(TAUS), help="taus (s) (%(default)s)")
    parser.add_argument("--hit", type=float, nargs="+", default=list(HITS), help="hit values (%(default)s)")
    parser.add_argument("--free", type=float, default=0.0, help="the value of a cell seen empty (%(default)s)")
    parser.add_argument("--json", type=Path, help="also write the sweep here")
    args = parser.parse_args(argv)
    missing = [str(b) for b in args.bags if not b.exists()]
    if missing:
        print(f"[sweep] No bag at {', '.join(missing)}", file=sys.stderr)
        return 2
    if any(t <= 0 for t in args.tau):
        print("[sweep] Every tau must be positive", file=sys.stderr)
        return 2
    sweep = decay_sweep([load_run(b) for b in args.bags], args.tau, args.hit, args.free)
    if args.json is not None:
        args.json.write_text(json.dumps(sweep, indent=2) + "\n")
    print(f"decay map sweep over {len(args.bags)} run(s):")
    print(format_sweep(sweep))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
