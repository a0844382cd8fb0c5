"""Seeded missions through the live node, scored next to the baselines, with mean and 95 % interval.

`python -m harness.evaluate OUT --seeds 1-10 [--duration 120] [--run | --offline] [--vehicles N]`
scores the bags OUT/seed<N>/bag; with `--run` it first records every missing one with
`harness.demo --seed N --duration D [--vehicles N]` (node + simulator + recorder, so run it
inside `./run.sh netns`: it speaks DDS; with N vehicles the node is fed them all and the scores
are the team's map), one after another, a couple of minutes each on a loaded two-core machine.
With `--offline` the missing missions are made without DDS, deterministically, on every core
(`--jobs`): each seed's simulator inputs written once into OUT/seed<N>/inputs
(`harness.sim_bag`), probmap and each variant replayed over them by `probmap_replay` with the
demo's command line (`harness.param_sweep`'s replays) into OUT/seed<N>/bag and
OUT/seed<N>/<variant>/bag; a mission with inputs is scored on its inputs and its replay read as
one run. With `--vehicles N` the inputs are the live simulator's v1..vN (the same seeded draws),
all fed to the replayed node; existing inputs are reused as they are, so keep one OUT per team
size.

With `--variants nearest bilinear`, each seed is also flown with probmap's own baselines (the
node's `association.method: nearest`, `motion.shift: bilinear`; [`VARIANTS`], params files
written to OUT/<variant>.yaml), bags OUT/seed<N>/<variant>/bag: the same seeded world, route and
scans, so each variant's maps are scored on the mission's frames beside the others, and its
association columns from its own decisions.

Per mission, the scorecard (`harness.scorecard.score`) gives probmap's Map_T, the uniform prior
and the decay map at a fixed setting (`--decay-hit`, `--decay-tau`), all on the same frames
against the same truth; the decay map is also swept (`harness.sweep.decay_sweep`, `--tau`,
`--hit`) and scored at the setting of least Brier on the *other* missions (leave one out, so the
tuned baseline is scored out of sample); with the association's P(error) ECE and error rate
(issue 12's error, `harness.metrics`), identity switches, MOTA and GOSPA.

The missions are loaded and scored on `--jobs` processes (default: every core), each apart
(its decay sweep, its scorecard, its variants'), then combined in the seeds' order: the same
result as one process.

Over the missions, each column's mean and its 95 % Student-t interval (mean +- t s / sqrt(n),
the missions taken as independent draws), and the same of the paired difference probmap minus
each baseline, mission by mission (a difference's interval excluding 0 says which map wins).
Writes OUT/missions.csv (a row per mission), OUT/evaluation.json, OUT/reliability.png (cells
pooled over every mission and frame) and OUT/p_error_calibration.png (decisions pooled), and
prints the tables as markdown (the decay sweep's means over all missions among them).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

from .bag import Run, load_run
from .decay_map import DEFAULT_HIT, DEFAULT_TAU_S
from .demo import ROOT
from .metrics import association_outcomes, p_error_calibration, write_calibration_png, write_reliability_png
from .scorecard import Baselines, fmt, score
from .sweep import HITS, TAUS, combine_sweeps, sweep_run

MAP_KEYS = ("brier", "brier_near", "log", "log_near")
VARIANTS = {
    "nearest": {"association.method": "nearest"},
    "bilinear": {"motion.shift": "bilinear"},
}
"""probmap's own baselines: the node's parameters that make each (docs/EVALUATION.md)."""
VARIANT_LABELS = {"nearest": "probmap, nearest-neighbour association", "bilinear": "probmap, bilinear shift"}
DEFAULT_PARAMS = ROOT / "config" / "roboflag.yaml"
SERIES = ("probmap", "uniform", "decay", "decay_loo")
"""Map series of the table: `decay` at the fixed setting, `decay_loo` tuned on the other missions."""
OTHER_KEYS = ("decisions", "error_rate", "mean_p_error", "ece", "identity_switches", "mota", "gospa")
T_975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160)
T_975 += (2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056)
T_975 += (2.052, 2.048, 2.045, 2.042)
"""Student-t 97.5 % quantiles for 1 to 30 degrees of freedom (1.96 beyond)."""


def interval(values) -> dict:
    """Mean and 95 % Student-t interval of `values` (None ignored); no interval below two."""
    v = np.array([x for x in values if x is not None], dtype=float)
    if len(v) == 0:
        return {"n": 0, "mean": None, "lo": None, "hi": None}
    mean = float(v.mean())
    if len(v) < 2:
        return {"n": 1, "mean": mean, "lo": None, "hi": None}
    t = T_975[len(v) - 2] if len(v) - 1 <= len(T_975) else 1.96
    half = t * float(v.std(ddof=1)) / math.sqrt(len(v))
    return {"n": int(len(v)), "mean": mean, "lo": mean - half, "hi": mean + half}


def parse_seeds(text: str) -> list[int]:
    """`1-10` or `1,4,7` or `1-3,9` as a list of seeds."""
    seeds: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.partition("-")
        seeds.extend(range(int(lo), int(hi) + 1) if sep else [int(lo)])
    return seeds


def variant_params_file(out: Path, name: str, base: Path = DEFAULT_PARAMS) -> Path:
    """OUT/<name>.yaml: the node's params file `base` with the variant's overrides
    ([`VARIANTS`]), the rest unchanged."""
    doc = yaml.safe_load(base.read_text())
    params = next(iter(doc.values()))["ros__parameters"]
    for dotted, value in VARIANTS[name].items():
        *path, key = dotted.split(".")
        node = params
        for part in path:
            node = node.setdefault(part, {})
        node[key] = value
    path = out / f"{name}.yaml"
    path.write_text(f"# {base.name} with the {name} baseline's overrides (harness.evaluate)\n" + yaml.safe_dump(doc))
    return path


def mission_dir(out: Path, seed: int, variant: str | None = None) -> Path:
    """Where a mission's bag is: OUT/seed<N>/bag, a variant's OUT/seed<N>/<variant>/bag."""
    return out / f"seed{seed}" / (variant or "") / "bag"


def record_missions(out: Path, seeds: list[int], duration: float, variants=(), vehicles: int = 1) -> None:
    """Runs `harness.demo` for every seed (and every variant of it, the same seeded world and
    route with the variant's node parameters) whose bag is missing (inside ./run.sh netns); with
    `vehicles` > 1, that many vehicles fly each mission, all fed to the node."""
    params_files = {variant: variant_params_file(out, variant) for variant in variants}
    for seed in seeds:
        for variant in (None, *variants):
            bag = mission_dir(out, seed, variant)
            if bag.exists():
                continue
            cmd = [sys.executable, "-m", "harness.demo", "--out", str(bag.parent), "--seed", str(seed)]
            cmd += ["--duration", str(duration)]
            if vehicles > 1:
                cmd += ["--vehicles", str(vehicles)]
            if variant:
                cmd += ["--params-file", str(params_files[variant])]
            label = f"seed{seed}" + (f"_{variant}" if variant else "")
            print(f"[evaluate] recording {label}: {' '.join(cmd)}", file=sys.stderr)
            with open(out / f"{label}.log", "w") as log:
                if subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT) != 0:
                    raise RuntimeError(f"The mission {label} failed: see {out / f'{label}.log'}")


def replay_missions(out: Path, seeds: list[int], duration: float, variants=(), jobs: int = 1,
                    vehicles: int = 1) -> None:
    """`--offline` (module doc): every missing mission's inputs, flown by `vehicles` vehicles
    (v1..vN when more than one, all fed to the node), then its replays, on `jobs` processes."""
    from concurrent.futures import ProcessPoolExecutor

    from .param_sweep import REPLAY, Job, replay_job, write_seed
    from .sim_node import parse_vehicle_names

    names = parse_vehicle_names(vehicles, None)
    todo = [
        Job(seed, 0, tuple(VARIANTS[v].items()) if v else (), inputs_dir(out, seed), mission_dir(out, seed, v),
            DEFAULT_PARAMS, REPLAY, keep=True, vehicles=names)
        for seed in seeds
        for v in (None, *variants)
        if not mission_dir(out, seed, v).exists()
    ]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        n = len(seeds)
        list(pool.map(write_seed, [inputs_dir(out, s) for s in seeds], seeds, [duration] * n, [names] * n))
        for done, _ in enumerate(pool.map(replay_job, todo), start=1):
            print(f"[evaluate] replayed {done}/{len(todo)}", file=sys.stderr)


def inputs_dir(out: Path, seed: int) -> Path:
    """Where `--offline` writes a seed's simulator inputs: OUT/seed<N>/inputs."""
    return out / f"seed{seed}" / "inputs"


def load_mission(out: Path, seed: int, variant: str | None = None) -> Run:
    """A mission's run: its bag, with the seed's inputs when it was replayed offline."""
    bag, inputs = mission_dir(out, seed, variant), inputs_dir(out, seed)
    return load_run(inputs, bag) if inputs.exists() else load_run(bag)


def leave_one_out(sweep: dict, n: int) -> list[dict]:
    """Per run i, the sweep's setting of least mean Brier over the other runs, and run i's scores
    there (`hit`, `tau_s` and MAP_KEYS)."""
    out = []
    for i in range(n):

        def others(row):
            v = [x for j, x in enumerate(row["per_run"]["brier"]) if j != i and x is not None]
            return float(np.mean(v)) if v else math.inf

        best = min(sweep["rows"], key=others)
        out.append({"hit": best["hit"], "tau_s": best["tau_s"], **{k: best["per_run"][k][i] for k in MAP_KEYS}})
    return out


def association_columns(card: dict) -> dict:
    """One run's association and tracking columns (OTHER_KEYS) from its scorecard."""
    cal = card["p_error_calibration"]
    bins = [b for b in cal["bins"] if b["count"]]
    errors = sum(b["errors"] for b in bins)
    n = cal["decisions"]
    return {
        "decisions": n,
        "error_rate": errors / n if n else None,
        "mean_p_error": sum(b["mean_p_error"] * b["count"] for b in bins) / n if n else None,
        "ece": cal["ece"],
        "identity_switches": card["clear_mot"]["all"]["identity_switches"],
        "mota": card["clear_mot"]["all"]["mota"],
        "gospa": card["gospa"]["mean"],
    }


def mission_row(seed: int, card: dict, loo: dict, variant_cards: dict | None = None) -> dict:
    """One mission's flat row of the table (module doc); each variant's map scores (on the
    mission's frames, in `card`) and its own association columns (from its own run's card)."""
    variant_cards = variant_cards or {}
    series = card["maps"]["series"]
    row: dict = {"seed": seed, "frames": card["maps"]["frames"], "scans": card["counts"]["scans"]}
    for name in ("probmap", "uniform", "decay", *variant_cards):
        for k in MAP_KEYS:
            row[f"{name}_{k}"] = series[name][k]
    for k in MAP_KEYS:
        row[f"decay_loo_{k}"] = loo[k]
    row["decay_loo_hit"], row["decay_loo_tau_s"] = loo["hit"], loo["tau_s"]
    row.update(association_columns(card))
    for name, vcard in variant_cards.items():
        row.update({f"{name}_{k}": v for k, v in association_columns(vcard).items()})
    return row


def pooled_reliability(cards: list[dict], name: str) -> dict:
    """The reliability bins of series `name` summed over the cards (cells pooled)."""
    bins = None
    for card in cards:
        rel = card["maps"]["series"][name]["reliability"]["bins"]
        if bins is None:
            bins = [{"lo": b["lo"], "hi": b["hi"], "count": 0, "sum": 0.0, "occupied": 0} for b in rel]
        for acc, b in zip(bins, rel):
            acc["count"] += b["count"]
            acc["occupied"] += b["occupied"]
            acc["sum"] += (b["mean_predicted"] or 0.0) * b["count"]
    out = []
    for b in bins or []:
        n = b["count"]
        out.append(
            {
                "lo": b["lo"],
                "hi": b["hi"],
                "count": n,
                "mean_predicted": b["sum"] / n if n else None,
                "occupied": b["occupied"],
                "observed": b["occupied"] / n if n else None,
            }
        )
    return {"bins": out}


def evaluate(
    runs: list[tuple[int, Run]], hit: float, tau: float, taus=TAUS, hits=HITS, variants=None
) -> dict:
    """Rows, summaries, the sweep's in-sample best and the pooled diagrams (module doc).
    `variants`: per mission (in `runs` order) name -> the run of that probmap variant on the
    same seed, scored on the mission's frames beside the baselines."""
    variants = variants or [{} for _ in runs]
    scored = [score_mission(seed, run, others, hit, tau, taus, hits) for (seed, run), others in zip(runs, variants)]
    return summarize(scored)


def score_mission(seed: int, run: Run, variants: dict, hit: float, tau: float, taus=TAUS, hits=HITS) -> dict:
    """Everything of one mission that does not depend on the others (run apart, in parallel, by
    `evaluate_missions`): its decay sweep, its scorecard (the variants' maps scored on its
    frames), each variant's own scorecard, and its decisions' (P(error), error) pairs."""
    decisions = sorted(run.decisions, key=lambda d: (d.stamp, d.index))
    return {
        "seed": seed,
        "sweep": sweep_run(run, taus, hits),
        "card": score(run, Baselines(decay_tau=tau, decay_hit=hit, variants=variants)),
        "variant_cards": {n: score(v, Baselines()) for n, v in variants.items()},
        "pairs": association_outcomes(decisions).calibration,
        "decay_fixed": {"hit": hit, "tau_s": tau},
    }


def load_and_score(out: Path, seed: int, variants: tuple, hit: float, tau: float, taus, hits) -> dict:
    """`score_mission` of OUT's mission `seed` and its variants, loaded here (in a worker)."""
    others = {v: load_mission(out, seed, v) for v in variants}
    return score_mission(seed, load_mission(out, seed), others, hit, tau, taus, hits)


def evaluate_missions(out: Path, seeds: list[int], variants: tuple, hit: float, tau: float, taus=TAUS, hits=HITS,
                      jobs: int = 1) -> dict:
    """`evaluate` of OUT's missions, each loaded and scored on one of `jobs` processes: the same
    result as one process gives (the missions are combined in `seeds` order)."""
    from concurrent.futures import ProcessPoolExecutor

    n = len(seeds)
    with ProcessPoolExecutor(max_workers=max(1, min(jobs, n))) as pool:
        scored = []
        args = ([out] * n, seeds, [tuple(variants)] * n, [hit] * n, [tau] * n, [taus] * n, [hits] * n)
        for done, mission in enumerate(pool.map(load_and_score, *args), start=1):
            scored.append(mission)
            print(f"[evaluate] scored {done}/{n}", file=sys.stderr)
    return summarize(scored)


def summarize(scored: list[dict]) -> dict:
    """The evaluation (module doc) from its missions' `score_mission`s, in their order: the
    decay map tuned on the other missions, the rows, their means and intervals, the pooled
    diagrams."""
    names = list(scored[0]["variant_cards"]) if scored else []
    series_names = (*SERIES, *names)
    sweep = combine_sweeps([m["sweep"] for m in scored])
    loo = leave_one_out(sweep, len(scored))
    rows = [mission_row(m["seed"], m["card"], tuned, m["variant_cards"]) for m, tuned in zip(scored, loo)]
    pairs = [p for m in scored for p in m["pairs"]]
    cards = [m["card"] for m in scored]
    summary = {}
    for name in series_names:
        for k in MAP_KEYS:
            summary[f"{name}_{k}"] = interval(r[f"{name}_{k}"] for r in rows)
            if name != "probmap":
                diffs = [
                    None if r[f"probmap_{k}"] is None or r[f"{name}_{k}"] is None else r[f"probmap_{k}"] - r[f"{name}_{k}"]
                    for r in rows
                ]
                summary[f"probmap_minus_{name}_{k}"] = interval(diffs)
    for prefix in ("", *(f"{n}_" for n in names)):
        for k in OTHER_KEYS:
            summary[prefix + k] = interval(r[prefix + k] for r in rows)
    return {
        "missions": len(rows),
        "seeds": [m["seed"] for m in scored],
        "variants": names,
        "decay_fixed": scored[0]["decay_fixed"] if scored else None,
        "decay_in_sample_best": sweep["best"],
        "decay_sweep": [{k: r[k] for k in ("hit", "tau_s", *MAP_KEYS)} for r in sweep["rows"]],
        "rows": rows,
        "summary": summary,
        "reliability": {name: pooled_reliability(cards, name) for name in ("probmap", "uniform", "decay", *names)},
        "p_error_calibration": p_error_calibration(pairs),
    }


def _cell(s: dict, digits: int = 4) -> str:
    if s["mean"] is None:
        return "-"
    if s["lo"] is None:
        return fmt(s["mean"])
    return f"{s['mean']:.{digits}g} [{s['lo']:.{digits}g}, {s['hi']:.{digits}g}]"


def format_evaluation(ev: dict) -> str:
    """The summary as markdown tables: maps, differences, association and tracking."""
    s = ev["summary"]
    fixed = ev["decay_fixed"]
    labels = {
        "probmap": "probmap Map_T",
        "uniform": "uniform prior",
        "decay": f"decay, hit {fixed['hit']:g}, tau {fixed['tau_s']:g} s",
        "decay_loo": "decay, tuned on the other missions",
        **{name: VARIANT_LABELS.get(name, f"probmap, {name}") for name in ev.get("variants", [])},
    }
    series_names = (*SERIES, *ev.get("variants", []))
    lines = [
        f"{ev['missions']} missions (seeds {', '.join(map(str, ev['seeds']))}); mean [95 % interval]",
        "",
        "| map | Brier | Brier within 15 m | log | log within 15 m |",
        "|---|---|---|---|---|",
    ]
    for name in series_names:
        lines.append(f"| {labels[name]} | " + " | ".join(_cell(s[f"{name}_{k}"]) for k in MAP_KEYS) + " |")
    lines += ["", "| probmap minus | Brier | Brier within 15 m | log | log within 15 m |", "|---|---|---|---|---|"]
    for name in series_names[1:]:
        lines.append(
            f"| {labels[name]} | " + " | ".join(_cell(s[f"probmap_minus_{name}_{k}"], 3) for k in MAP_KEYS) + " |"
        )
    lines += ["", "| association | " + " | ".join(OTHER_KEYS) + " |", "|---|" + "---|" * len(OTHER_KEYS)]
    for name in ("probmap", *ev.get("variants", [])):
        prefix = "" if name == "probmap" else f"{name}_"
        lines.append(f"| {labels[name]} | " + " | ".join(_cell(s[prefix + k]) for k in OTHER_KEYS) + " |")
    best = ev["decay_in_sample_best"]
    tuned = sorted({(r["decay_loo_hit"], r["decay_loo_tau_s"]) for r in ev["rows"]})
    lines += [
        "",
        f"decay in-sample best over all missions: hit {best['hit']:g}, tau {best['tau_s']:g} s; "
        f"leave-one-out settings (hit, tau): {', '.join(f'({h:g}, {t:g})' for h, t in tuned)}",
    ]
    lines += ["", "| decay hit | tau (s) | Brier | Brier within 15 m | log | log within 15 m |", "|---|---|---|---|---|---|"]
    for r in ev["decay_sweep"]:
        lines.append(f"| {r['hit']:g} | {r['tau_s']:g} | " + " | ".join(fmt(r[k]) for k in MAP_KEYS) + " |")
    cal = ev["p_error_calibration"]
    cells = [
        f"[{b['lo']:g}, {b['hi']:g}): {b['errors']}/{b['count']} seen vs {b['mean_p_error']:.3f} published"
        for b in cal["bins"]
        if b["count"]
    ]
    lines.append(f"P(error) pooled over {cal['decisions']} decisions, ECE {fmt(cal['ece'])}: " + "; ".join(cells))
    return "\n".join(lines)


def write_outputs(ev: dict, out: Path, pictures: bool = True) -> list[Path]:
    """missions.csv, evaluation.json and, with `pictures`, reliability.png and
    p_error_calibration.png into `out`."""
    paths = [out / "missions.csv", out / "evaluation.json"]
    with open(paths[0], "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(ev["rows"][0]))
        writer.writeheader()
        writer.writerows(ev["rows"])
    paths[1].write_text(json.dumps(ev, indent=2, allow_nan=False) + "\n")
    if not pictures:
        return paths
    title = f"reliability, {ev['missions']} missions pooled"
    paths.append(write_reliability_png(ev["reliability"], out / "reliability.png", title))
    paths.append(write_calibration_png(ev["p_error_calibration"], out / "p_error_calibration.png"))
    return paths


def main(argv=None) -> int:
    """`python -m harness.evaluate OUT --seeds 1-10 [--run] [options]` (module doc)."""
    parser = argparse.ArgumentParser(prog="python -m harness.evaluate", description=__doc__.split("\n")[0])
    parser.add_argument("out", type=Path, help="directory of the missions (OUT/seed<N>/bag)")
    parser.add_argument("--seeds", default="1-10", help="seeds, e.g. 1-10 or 1,3,5 (%(default)s)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--run", action="store_true", help="record missing missions first (inside netns)")
    mode.add_argument(
        "--offline", action="store_true", help="make missing missions offline with probmap_replay (no DDS)"
    )
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="processes: --offline's replays, and the scoring of the missions (%(default)s)")
    parser.add_argument("--duration", type=float, default=120.0, help="mission length, sim s (%(default)s)")
    parser.add_argument(
        "--vehicles", type=int, default=1, help="vehicles per mission, all fed to the node, with --run or --offline (%(default)s)"
    )
    parser.add_argument("--decay-hit", type=float, default=DEFAULT_HIT, help="fixed decay hit (%(default)s)")
    parser.add_argument("--decay-tau", type=float, default=DEFAULT_TAU_S, help="fixed decay tau, s (%(default)s)")
    parser.add_argument("--tau", type=float, nargs="+", default=list(TAUS), help="taus swept (%(default)s)")
    parser.add_argument("--hit", type=float, nargs="+", default=list(HITS), help="hits swept (%(default)s)")
    parser.add_argument(
        "--variants",
        nargs="*",
        choices=sorted(VARIANTS),
        default=[],
        help="probmap baselines run on the same seeds (OUT/seed<N>/<variant>/bag): " + ", ".join(sorted(VARIANTS)),
    )
    args = parser.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError:
        parser.error(f"--seeds wants e.g. 1-10 or 1,3,5, got {args.seeds!r}")
    if any(t <= 0 for t in args.tau + [args.decay_tau]):
        parser.error("every tau must be positive")
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        if args.run:
            record_missions(args.out, seeds, args.duration, args.variants, args.vehicles)
        elif args.offline:
            replay_missions(args.out, seeds, args.duration, args.variants, args.jobs, args.vehicles)
    except RuntimeError as err:
        print(f"[evaluate] {err}", file=sys.stderr)
        return 1
    missing = [
        f"seed{s}" + (f"/{v}" if v else "")
        for s in seeds
        for v in (None, *args.variants)
        if not mission_dir(args.out, s, v).exists()
    ]
    if missing:
        print(
            f"[evaluate] No bag for {', '.join(missing)} under {args.out} (make them with --run or --offline)",
            file=sys.stderr,
        )
        return 2
    ev = evaluate_missions(
        args.out, seeds, tuple(args.variants), args.decay_hit, args.decay_tau, args.tau, args.hit, args.jobs
    )
    print(format_evaluation(ev))
    for path in write_outputs(ev, args.out):
        print(f"written {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
