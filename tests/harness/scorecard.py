"""Scores a recorded run against its truth; printed and written as JSON.

Frames: the stamps of the scans for which the bag holds the truth (`ground_truth`) and the
node's beliefs after the scan (`beliefs_raw`, the last one stamped with the scan). At a frame,
D = the obstacles the node has assigned a detection to so far (decisions new / matched /
forced), and the estimate of obstacle i in D is the mean of its published P_i(c) over the cell
centres.

What is scored:
- `association`: each decision on a labelled detection (`detections_truth`) against the truth's
  category: a detection of obstacle j is truly `new` the first time j is detected, `matched`
  after that. `matched`/`forced` count as matched, `new`/`tentative` as new. False alarms are
  tallied apart.
- `p_error`: the empirical association error against the mean published P(error) (eq. 10, 11).
  A track stands for the true obstacle of its last detection (0 = a false alarm): that is what
  its belief describes when the next decision is taken, and what eq. 10 and 11 speak of. A
  `matched`/`forced` decision is wrong when the track's last detection was of another obstacle;
  a `new` one is wrong when the detection's obstacle is what some track stands for.
- `clear_mot`: CLEAR-MOT (Bernardin & Stiefelhagen 2008) on the estimates vs the true
  positions, gating distance `GATE_M` (3 m, a bit more than one step of an obstacle, 2.5 m):
  matches of the previous frame are kept while within the gate, the rest are assigned optimally
  (Hungarian) on distance; an identity switch is a true obstacle matched to a different estimate
  than at its last match. MOTA = 1 - (misses + false positives + switches) / truths; MOTP = mean
  distance of matches. `all` counts every true obstacle at every frame (the map claims to know
  about all of them); `seen` only those detected at least once by then (what it could know).
- `gospa`: GOSPA (Rahmathullah, Garcia-Fernandez & Svensson 2017) with p = 2, c = 5 m, alpha = 2
  between the estimates and all true obstacles, per frame, averaged; with its localisation,
  missed and false parts (squared units, averaged).
- `brier`: the Brier score of Map_T (the raw map after each scan) against true occupancy (1 in
  the cells holding a true obstacle centre, else 0), averaged over cells and frames, next to the
  same score of the uniform-prior map (1 - (1 - cell_area / |R|)^l everywhere); skill = 1 -
  Brier / Brier_uniform.
- `p_error_calibration`: the decisions judged in `p_error`, binned by published P(error)
  (`metrics.P_ERROR_EDGES`), each bin's error rate seen with its 95 % Wilson interval; ECE. An
  error here is issue 12's (the event of eq. 10 and 11): a `matched`/`forced` one as in
  `p_error`, a `new` one wrong when its obstacle was detected before (`metrics` module doc).
- `maps`: map series scored on the same frames (the scans with truth at which every series has
  a map) against the same true occupancy: Brier and log score (p clipped to [1e-6, 1 - 1e-6])
  over all cells and over the cells within 15 m of the vehicle, Brier skill against the uniform
  prior, and a reliability diagram (`metrics` gives the definitions and the bins). The series:
  `probmap` (Map_T after each scan, as recorded), `uniform` (the uniform prior), `decay` (the
  costmap-style decay map of `harness.decay_map` run over the bag's poses and scans, with
  `decay_tau_s` and `decay_hit`), and any variant given (`Baselines.variants`, `--variant
  NAME=BAG`: the maps of another bag of the same inputs, e.g. probmap with other parameters,
  at this run's scan stamps).

The metrics themselves (and assign, gospa, ClearMot) live in `harness.metrics`.

Run `python -m harness.scorecard BAG [--json FILE] [--decay-tau T] [--decay-hit H]
[--variant NAME=BAG] [--png DIR]`; `harness.sweep` sweeps the decay map's tau and hit.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .bag import Run, load_run
from .decay_map import DEFAULT_HIT, DEFAULT_TAU_S, decay_series, run_grid
from .metrics import (  # noqa: F401  (assign, gospa and ClearMot are the scorecard's API too)
    GATE_M,
    GOSPA_ALPHA,
    GOSPA_C,
    GOSPA_P,
    LOG_CLIP,
    NEAR_M,
    ClearMot,
    MapScores,
    assign,
    association_outcomes,
    brier,
    decision_kind,
    gospa,
    near_vehicle,
    occupancy,
    p_error_calibration,
    uniform_prior,
)


@dataclass
class Baselines:
    """The map series scored next to probmap's: the uniform prior always, the decay map at
    `decay_tau` (None: none), and other variants' recorded outputs (name -> bag of probmap
    run with other parameters on the same inputs; its maps are scored at this run's scans)."""

    decay_tau: float | None = DEFAULT_TAU_S
    """tau (s) of the decay baseline (harness.decay_map)."""
    decay_hit: float = DEFAULT_HIT
    """The decay map's value of a detection's cell."""
    decay_free: float = 0.0
    """The decay map's value of a cell seen empty."""
    variants: dict[str, Run] = field(default_factory=dict)


def _counts(run: Run, decisions) -> dict:
    return {
        "scans": len(run.scans),
        "detections": int(sum(len(s.detections) for s in run.scans)),
        "false_alarms": int(sum(int((s.truth == 0).sum()) for s in run.scans if s.truth is not None)),
        "decisions": dict(Counter(d.decision for d in decisions)),
    }


def _association(tally) -> dict:
    confusion = tally.confusion
    labelled = sum(sum(c.values()) for c in confusion.values())
    agree = confusion["new"]["new"] + confusion["matched"]["matched"]
    return {
        "labelled": labelled,
        "agreement": agree / labelled if labelled else None,
        "confusion": {truth: dict(c) for truth, c in confusion.items()},
        "false_alarms": dict(tally.false_alarms),
    }


def _p_error(outcomes) -> dict:
    def rate(items):
        pe = [x[2] for x in items if not math.isnan(x[2])]
        return {
            "decisions": len(items),
            "errors": int(sum(x[1] for x in items)),
            "empirical_error_rate": sum(x[1] for x in items) / len(items) if items else None,
            "mean_p_error": float(np.mean(pe)) if pe else None,
        }

    return {
        "all": rate(outcomes),
        "matched": rate([o for o in outcomes if o[0] == "matched"]),
        "new": rate([o for o in outcomes if o[0] == "new"]),
    }


def _estimates(run: Run, decisions, stamp: float, beliefs) -> dict[int, np.ndarray]:
    """Mean positions of the beliefs of the obstacles in D at `stamp`."""
    tracked = sorted(
        {
            d.obstacle
            for d in decisions
            if d.stamp <= stamp + 1e-6 and decision_kind(d.decision) in ("new", "matched") and d.obstacle > 0
        }
    )
    xs, ys = run.grid.centres()
    est = {}
    for i in tracked:
        if i - 1 < beliefs.value.shape[0]:
            b = beliefs.value[i - 1]
            total = b.sum()
            if total > 0:
                est[i] = np.array([(b.sum(axis=0) * xs).sum() / total, (b.sum(axis=1) * ys).sum() / total])
    return est


def _tracking(run: Run, decisions) -> dict:
    """`frames`, `clear_mot` and `gospa` (module doc): estimates = means of the beliefs after
    each scan."""
    mot_all, mot_seen = ClearMot(), ClearMot()
    gos = []
    first_seen: dict[int, float] = {}
    for s in run.scans:
        if s.truth is not None:
            for oid in s.truth:
                if oid > 0:
                    first_seen.setdefault(int(oid), s.stamp)
    frames = 0
    for s in run.scans:
        truth = run.truth_at(s.stamp)
        beliefs = run.beliefs_after(s.stamp)
        if truth is None or run.grid is None or beliefs is None:
            continue
        frames += 1
        est = _estimates(run, decisions, s.stamp, beliefs)
        true_by_id = {k + 1: truth[k, :2] for k in range(len(truth))}
        mot_all.frame(true_by_id, est)
        mot_seen.frame(
            {k: v for k, v in true_by_id.items() if first_seen.get(k, math.inf) <= s.stamp + 1e-6}, est
        )
        gos.append(gospa(truth[:, :2], np.array(list(est.values()))))
    return {
        "frames": frames,
        "clear_mot": {"gate_m": GATE_M, "all": mot_all.result(), "seen": mot_seen.result()},
        "gospa": {
            "p": GOSPA_P,
            "c_m": GOSPA_C,
            "alpha": GOSPA_ALPHA,
            "frames": len(gos),
            "mean": float(np.mean([g["gospa"] for g in gos])) if gos else None,
            **{
                k: float(np.mean([g[k] for g in gos])) if gos else None
                for k in ("localisation", "missed", "false")
            },
        },
    }


def _brier(run: Run) -> dict:
    """`brier`: Map_T after each scan and the uniform prior, on the frames with both."""
    grid = run.grid
    uniform = None if grid is None else uniform_prior(grid.resolution**2, grid.area, run.obstacle_count)
    total, total_u, frames = 0.0, 0.0, 0
    for s in run.scans:
        truth = run.truth_at(s.stamp)
        if truth is None or grid is None:
            continue
        occupied = occupancy(grid, truth[:, :2])
        fmap = run.map_after(s.stamp)
        if fmap is not None and fmap.value.shape == occupied.shape:
            total += brier(fmap.value, occupied)
            total_u += brier(uniform, occupied)
            frames += 1
    return {
        "frames": frames,
        "map": total / frames if frames else None,
        "uniform_prior": total_u / frames if frames else None,
        "uniform_value": uniform,
        "skill": 1.0 - total / total_u if frames and total_u > 0 else None,
    }


def map_series(run: Run, baselines: Baselines | None = None) -> dict[str, dict[float, np.ndarray]]:
    """stamp -> map after the scan at that stamp, per series: `probmap` (Map_T as recorded),
    `uniform`, `decay` (at `baselines.decay_tau`) and each variant (its map after the same
    scan stamp)."""
    baselines = baselines or Baselines()
    grid = run_grid(run)
    shape = (grid.ny, grid.nx)

    def recorded(r: Run) -> dict[float, np.ndarray]:
        out = {}
        for s in run.scans:
            m = r.map_after(s.stamp)
            if m is not None and m.value.shape == shape:
                out[s.stamp] = m.value
        return out

    series = {"probmap": recorded(run)}
    u = uniform_prior(grid.resolution**2, grid.area, run.obstacle_count)
    series["uniform"] = {s.stamp: np.full(shape, u) for s in run.scans}
    if baselines.decay_tau is not None:
        decay = decay_series(run, baselines.decay_tau, baselines.decay_hit, baselines.decay_free)
        series["decay"] = dict(decay)
    for name, other in baselines.variants.items():
        series[name] = recorded(other)
    return series


def score_maps(run: Run, series: dict[str, dict[float, np.ndarray]], scored=None) -> dict:
    """`maps` (module doc): every series on the same frames, the scan stamps with the truth
    where every series that has any map has one; Brier skill against the uniform prior. With
    `scored` (names), only those series are scored, still on the frames where every series has a
    map."""
    grid = run_grid(run)
    present = [m for m in series.values() if m]
    frames = [s.stamp for s in run.scans if run.truth_at(s.stamp) is not None]
    frames = [t for t in frames if all(t in m for m in present)]
    scores = {name: MapScores() for name in series if scored is None or name in scored}
    for t in frames:
        truth = run.truth_at(t)
        occupied = occupancy(grid, truth[:, :2])
        pose = run.pose_at(t)
        near = None if pose is None else near_vehicle(grid, pose[:2], NEAR_M)
        for name in scores:
            if series[name]:
                scores[name].add(series[name][t], occupied, near)
    out = {name: sc.result() for name, sc in scores.items()}
    ref = out.get("uniform", {})
    for res in out.values():
        for key in ("brier", "brier_near"):
            base = ref.get(key)
            res[f"{key}_skill"] = 1.0 - res[key] / base if res[key] is not None and base else None
    return {"frames": len(frames), "near_m": NEAR_M, "log_clip": LOG_CLIP, "series": out}


def score(run: Run, baselines: Baselines | None = None) -> dict:
    """The scorecard of a loaded run (module doc), with `baselines` (default: the uniform prior
    and the decay map at DEFAULT_TAU_S)."""
    baselines = baselines or Baselines()
    decisions = sorted(run.decisions, key=lambda d: (d.stamp, d.index))
    tally = association_outcomes(decisions)
    out: dict = {"bag": str(run.path), "counts": _counts(run, decisions)}
    out["association"] = _association(tally)
    out["p_error"] = _p_error(tally.outcomes)
    out["p_error_calibration"] = {"rule": "issue 12", **p_error_calibration(tally.calibration)}
    out.update(_tracking(run, decisions))
    out["brier"] = _brier(run)
    out["maps"] = score_maps(run, map_series(run, baselines))
    out["maps"]["decay_tau_s"] = baselines.decay_tau
    out["maps"]["decay_hit"] = baselines.decay_hit
    return out


def fmt(v) -> str:
    """A value for the printed tables: 4 significant digits, "-" for none."""
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def format_scorecard(card: dict) -> str:
    """The scorecard as a few readable lines."""
    c, a, pe = card["counts"], card["association"], card["p_error"]
    ma, ms, g, b = card["clear_mot"]["all"], card["clear_mot"]["seen"], card["gospa"], card["brier"]
    lines = [
        f"scorecard of {card['bag']}",
        f"  scans {c['scans']}, detections {c['detections']} ({c['false_alarms']} false alarms), "
        f"decisions {dict(sorted(c['decisions'].items()))}",
        f"  association vs truth: agreement {fmt(a['agreement'])} over {a['labelled']} labelled "
        f"(truly new -> {a['confusion']['new']}, truly seen before -> {a['confusion']['matched']})",
        f"  association error: empirical {fmt(pe['all']['empirical_error_rate'])} "
        f"({pe['all']['errors']}/{pe['all']['decisions']}) "
        f"vs mean published P(error) {fmt(pe['all']['mean_p_error'])}; "
        f"matched {fmt(pe['matched']['empirical_error_rate'])} vs {fmt(pe['matched']['mean_p_error'])}, "
        f"new {fmt(pe['new']['empirical_error_rate'])} vs {fmt(pe['new']['mean_p_error'])}",
        f"  CLEAR-MOT (gate {card['clear_mot']['gate_m']} m, {card['frames']} frames): "
        f"all obstacles MOTA {fmt(ma['mota'])} (miss {ma['misses']}, fp {ma['false_positives']}, "
        f"idsw {ma['identity_switches']} of {ma['truths']}), MOTP {fmt(ma['motp_m'])} m; "
        f"seen-so-far MOTA {fmt(ms['mota'])} (idsw {ms['identity_switches']})",
        f"  GOSPA (p {g['p']}, c {g['c_m']} m, alpha {g['alpha']}): mean {fmt(g['mean'])} m "
        f"(parts^p: localisation {fmt(g['localisation'])}, missed {fmt(g['missed'])}, "
        f"false {fmt(g['false'])})",
        f"  Brier of Map_T {fmt(b['map'])} vs uniform prior {fmt(b['uniform_prior'])} "
        f"(skill {fmt(b['skill'])}, {b['frames']} maps)",
    ]
    cal = card.get("p_error_calibration")
    if cal and cal["decisions"]:
        cells = [
            f"[{x['lo']:g}, {x['hi']:g}) {fmt(x['observed'])} vs {fmt(x['mean_p_error'])} (n {x['count']})"
            for x in cal["bins"]
            if x["count"]
        ]
        lines.append(
            f"  P(error) calibration (seen vs published, by bin; ECE {fmt(cal['ece'])}): " + "; ".join(cells)
        )
    maps = card.get("maps")
    if maps and maps["frames"]:
        lines.append(
            f"  maps on {maps['frames']} frames (near = within {maps['near_m']:g} m of the vehicle; "
            f"log score clipped at {maps['log_clip']:g}):"
        )
        lines.append(
            f"    {'series':<20s} {'Brier':>10s} {'skill':>7s} {'Brier near':>11s} {'skill':>7s} "
            f"{'log':>8s} {'log near':>9s}"
        )
        for name, r in maps["series"].items():
            label = name
            if name == "decay":
                label = f"decay {maps['decay_tau_s']:g}s hit {maps['decay_hit']:g}"
            lines.append(
                f"    {label:<20s} {fmt(r['brier']):>10s} {fmt(r['brier_skill']):>7s} "
                f"{fmt(r['brier_near']):>11s} {fmt(r['brier_near_skill']):>7s} "
                f"{fmt(r['log']):>8s} {fmt(r['log_near']):>9s}"
            )
    return "\n".join(lines)


def write_scorecard(
    bag: Path | str, json_path: Path | str | None = None, baselines: Baselines | None = None
) -> dict:
    """Scores the bag; writes JSON to `json_path` if given; returns the scorecard."""
    card = score(load_run(bag), baselines)
    if json_path is not None:
        Path(json_path).write_text(json.dumps(card, indent=2) + "\n")
    return card


def write_pictures(card: dict, out: Path | str) -> list[Path]:
    """reliability.png (every map series) and p_error_calibration.png into `out`."""
    from .metrics import write_calibration_png, write_reliability_png

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rel = {name: r["reliability"] for name, r in card["maps"]["series"].items() if r["frames"]}
    return [
        write_reliability_png(rel, out / "reliability.png"),
        write_calibration_png(card["p_error_calibration"], out / "p_error_calibration.png"),
    ]


def main(argv=None) -> int:
    """`python -m harness.scorecard BAG [options]` (--help)."""
    parser = argparse.ArgumentParser(prog="python -m harness.scorecard", description=__doc__.split("\n")[0])
    parser.add_argument("bag", type=Path)
    parser.add_argument("--json", type=Path, help="also write the scorecard here")
    parser.add_argument(
        "--decay-tau", type=float, default=DEFAULT_TAU_S, help="tau (s) of the decay baseline (%(default)s)"
    )
    parser.add_argument(
        "--decay-hit", type=float, default=DEFAULT_HIT, help="the decay map's detection value (%(default)s)"
    )
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME=BAG",
        help="also score the maps of BAG (probmap with other parameters on the same inputs) as NAME",
    )
    parser.add_argument(
        "--png", type=Path, metavar="DIR", help="write reliability.png and p_error_calibration.png there"
    )
    args = parser.parse_args(argv)
    if not args.bag.exists():
        print(f"[scorecard] No bag at {args.bag}", file=sys.stderr)
        return 2
    variants = {}
    for item in args.variant:
        name, sep, path = item.partition("=")
        if not sep or not name or not Path(path).exists():
            print(f"[scorecard] --variant wants NAME=BAG with an existing bag, got {item!r}", file=sys.stderr)
            return 2
        variants[name] = load_run(path)
    baselines = Baselines(decay_tau=args.decay_tau, decay_hit=args.decay_hit, variants=variants)
    card = write_scorecard(args.bag, args.json, baselines)
    print(format_scorecard(card))
    if args.png is not None:
        for path in write_pictures(card, args.png):
            print(f"written {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
