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

Run `python -m harness.scorecard BAG [--json FILE]`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from .bag import Run, load_run

GATE_M = 3.0
"""CLEAR-MOT gating distance (m)."""
GOSPA_P = 2
"""GOSPA order p."""
GOSPA_C = 5.0
"""GOSPA cut-off c (m)."""
GOSPA_ALPHA = 2
"""GOSPA alpha (2: the cut-off penalises misses and false tracks, c^p / 2 each)."""


def assign(cost: np.ndarray) -> list[tuple[int, int]]:
    """Minimum-cost assignment of a rectangular cost matrix (Hungarian, O(n^2 m)): pairs
    (row, col), min(rows, cols) of them."""
    cost = np.asarray(cost, dtype=float)
    if cost.size == 0:
        return []
    transposed = cost.shape[0] > cost.shape[1]
    a = cost.T if transposed else cost
    n, m = a.shape
    u, v = np.zeros(n + 1), np.zeros(m + 1)
    p, way = np.zeros(m + 1, dtype=int), np.zeros(m + 1, dtype=int)
    for i in range(1, n + 1):
        p[0], j0 = i, 0
        minv = np.full(m + 1, np.inf)
        used = np.zeros(m + 1, dtype=bool)
        while True:
            used[j0] = True
            i0, delta, j1 = p[j0], np.inf, 0
            for j in range(1, m + 1):
                if not used[j]:
                    cur = a[i0 - 1, j - 1] - u[i0] - v[j]
                    if cur < minv[j]:
                        minv[j], way[j] = cur, j0
                    if minv[j] < delta:
                        delta, j1 = minv[j], j
            for j in range(m + 1):
                if used[j]:
                    u[p[j]] += delta
                    v[j] -= delta
                else:
                    minv[j] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while True:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
            if j0 == 0:
                break
    pairs = [(p[j] - 1, j - 1) for j in range(1, m + 1) if p[j] != 0]
    return sorted((c, r) if transposed else (r, c) for r, c in pairs)


def gospa(truth: np.ndarray, est: np.ndarray, p: int = GOSPA_P, c: float = GOSPA_C) -> dict:
    """GOSPA (alpha = 2) between (n, 2) truths and (m, 2) estimates, with its parts (^p)."""
    truth, est = np.asarray(truth).reshape(-1, 2), np.asarray(est).reshape(-1, 2)
    n, m = len(truth), len(est)
    loc, assigned = 0.0, 0
    if n and m:
        d = np.hypot(*(truth[:, None, :] - est[None, :, :]).transpose(2, 0, 1))
        for i, j in assign(np.minimum(d, c) ** p):
            if d[i, j] < c:
                loc += d[i, j] ** p
                assigned += 1
    missed = c**p / 2.0 * (n - assigned)
    false = c**p / 2.0 * (m - assigned)
    return {
        "gospa": (loc + missed + false) ** (1.0 / p),
        "localisation": loc,
        "missed": missed,
        "false": false,
    }


class ClearMot:
    """CLEAR-MOT counts accumulated frame by frame (module doc for the rules)."""

    def __init__(self, gate: float = GATE_M):
        self.gate = gate
        self.truths = self.misses = self.false_positives = self.switches = self.matches = 0
        self.distance = 0.0
        self._prev: dict[int, int] = {}
        self._last: dict[int, int] = {}

    def frame(self, truth: dict[int, np.ndarray], est: dict[int, np.ndarray]) -> None:
        """One frame: true positions and estimates, each by id."""
        dist = lambda g, h: float(np.hypot(*(truth[g] - est[h])))  # noqa: E731
        matches = {g: h for g, h in self._prev.items() if g in truth and h in est and dist(g, h) <= self.gate}
        free_g = [g for g in truth if g not in matches]
        free_h = [h for h in est if h not in matches.values()]
        if free_g and free_h:
            d = np.array([[dist(g, h) for h in free_h] for g in free_g])
            for i, j in assign(np.where(d <= self.gate, d, 1e6)):
                if d[i, j] <= self.gate:
                    matches[free_g[i]] = free_h[j]
        for g, h in matches.items():
            if g in self._last and self._last[g] != h:
                self.switches += 1
            self.distance += dist(g, h)
        self._last.update(matches)
        self._prev = matches
        self.truths += len(truth)
        self.matches += len(matches)
        self.misses += len(truth) - len(matches)
        self.false_positives += len(est) - len(matches)

    def result(self) -> dict:
        """The counts, MOTA and MOTP."""
        mota = (
            1.0 - (self.misses + self.false_positives + self.switches) / self.truths if self.truths else None
        )
        return {
            "truths": self.truths,
            "matches": self.matches,
            "misses": self.misses,
            "false_positives": self.false_positives,
            "identity_switches": self.switches,
            "mota": mota,
            "motp_m": self.distance / self.matches if self.matches else None,
        }


def _kind(decision: str) -> str:
    return {"matched": "matched", "forced": "matched", "new": "new", "tentative": "new"}.get(
        decision, decision
    )


def score(run: Run) -> dict:
    """The scorecard of a loaded run (module doc)."""
    decisions = sorted(run.decisions, key=lambda d: (d.stamp, d.index))
    out: dict = {"bag": str(run.path)}
    out["counts"] = {
        "scans": len(run.scans),
        "detections": int(sum(len(s.detections) for s in run.scans)),
        "false_alarms": int(sum(int((s.truth == 0).sum()) for s in run.scans if s.truth is not None)),
        "decisions": dict(Counter(d.decision for d in decisions)),
    }

    # Association against the truth's category, and the owners of tracks.
    seen: set[int] = set()
    last: dict[int, int] = {}  # track -> true obstacle of its last detection (0 = false alarm)
    confusion = {"new": Counter(), "matched": Counter()}
    fa = Counter()
    outcomes = []  # (kind, wrong, p_error)
    for d in decisions:
        if d.truth is None:
            continue
        kind = _kind(d.decision)
        if d.truth == 0:
            fa[d.decision] += 1
        else:
            confusion["matched" if d.truth in seen else "new"][kind] += 1
            if kind in ("new", "matched"):  # a rejected detection did not reach the estimator
                seen.add(d.truth)
        if kind == "matched":
            outcomes.append(("matched", last.get(d.obstacle) != d.truth, d.p_error))
            last[d.obstacle] = d.truth
        elif kind == "new":
            wrong = d.truth != 0 and d.truth in last.values()
            outcomes.append(("new", wrong, d.p_error))
            last[d.obstacle] = d.truth
    labelled = sum(sum(c.values()) for c in confusion.values())
    agree = confusion["new"]["new"] + confusion["matched"]["matched"]
    out["association"] = {
        "labelled": labelled,
        "agreement": agree / labelled if labelled else None,
        "confusion": {truth: dict(c) for truth, c in confusion.items()},
        "false_alarms": dict(fa),
    }

    def rate(items):
        pe = [x[2] for x in items if not math.isnan(x[2])]
        return {
            "decisions": len(items),
            "errors": int(sum(x[1] for x in items)),
            "empirical_error_rate": sum(x[1] for x in items) / len(items) if items else None,
            "mean_p_error": float(np.mean(pe)) if pe else None,
        }

    out["p_error"] = {
        "all": rate(outcomes),
        "matched": rate([o for o in outcomes if o[0] == "matched"]),
        "new": rate([o for o in outcomes if o[0] == "new"]),
    }

    # Tracking: estimates = means of the beliefs after each scan.
    mot_all, mot_seen = ClearMot(), ClearMot()
    gos = []
    brier, brier_u, frames_b = 0.0, 0.0, 0
    grid = run.grid
    first_seen: dict[int, float] = {}
    for s in run.scans:
        if s.truth is not None:
            for oid in s.truth:
                if oid > 0:
                    first_seen.setdefault(int(oid), s.stamp)
    l_count = run.obstacle_count
    uniform = None
    if grid is not None:
        uniform = 1.0 - (1.0 - grid.resolution**2 / grid.area) ** l_count
    frames = 0
    for s in run.scans:
        truth = run.truth_at(s.stamp)
        if truth is None or grid is None:
            continue
        occupied = np.zeros((grid.ny, grid.nx))
        row, col, inside = grid.cell_of(truth[:, :2])
        occupied[row[inside], col[inside]] = 1.0
        fmap = run.map_after(s.stamp)
        if fmap is not None and fmap.value.shape == occupied.shape:
            brier += float(np.mean((fmap.value - occupied) ** 2))
            brier_u += float(np.mean((uniform - occupied) ** 2))
            frames_b += 1
        beliefs = run.beliefs_after(s.stamp)
        if beliefs is None:
            continue
        frames += 1
        tracked = sorted(
            {
                d.obstacle
                for d in decisions
                if d.stamp <= s.stamp + 1e-6 and _kind(d.decision) in ("new", "matched") and d.obstacle > 0
            }
        )
        xs, ys = grid.centres()
        est = {}
        for i in tracked:
            if i - 1 < beliefs.value.shape[0]:
                b = beliefs.value[i - 1]
                total = b.sum()
                if total > 0:
                    est[i] = np.array(
                        [(b.sum(axis=0) * xs).sum() / total, (b.sum(axis=1) * ys).sum() / total]
                    )
        true_by_id = {k + 1: truth[k, :2] for k in range(len(truth))}
        mot_all.frame(true_by_id, est)
        mot_seen.frame(
            {k: v for k, v in true_by_id.items() if first_seen.get(k, math.inf) <= s.stamp + 1e-6}, est
        )
        gos.append(gospa(truth[:, :2], np.array(list(est.values()))))
    out["frames"] = frames
    out["clear_mot"] = {"gate_m": GATE_M, "all": mot_all.result(), "seen": mot_seen.result()}
    out["gospa"] = {
        "p": GOSPA_P,
        "c_m": GOSPA_C,
        "alpha": GOSPA_ALPHA,
        "frames": len(gos),
        "mean": float(np.mean([g["gospa"] for g in gos])) if gos else None,
        **{
            k: float(np.mean([g[k] for g in gos])) if gos else None
            for k in ("localisation", "missed", "false")
        },
    }
    out["brier"] = {
        "frames": frames_b,
        "map": brier / frames_b if frames_b else None,
        "uniform_prior": brier_u / frames_b if frames_b else None,
        "uniform_value": uniform,
        "skill": 1.0 - brier / brier_u if frames_b and brier_u > 0 else None,
    }
    return out


def _fmt(v) -> str:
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
        f"  association vs truth: agreement {_fmt(a['agreement'])} over {a['labelled']} labelled "
        f"(truly new -> {a['confusion']['new']}, truly seen before -> {a['confusion']['matched']})",
        f"  association error: empirical {_fmt(pe['all']['empirical_error_rate'])} "
        f"({pe['all']['errors']}/{pe['all']['decisions']}) "
        f"vs mean published P(error) {_fmt(pe['all']['mean_p_error'])}; "
        f"matched {_fmt(pe['matched']['empirical_error_rate'])} vs {_fmt(pe['matched']['mean_p_error'])}, "
        f"new {_fmt(pe['new']['empirical_error_rate'])} vs {_fmt(pe['new']['mean_p_error'])}",
        f"  CLEAR-MOT (gate {card['clear_mot']['gate_m']} m, {card['frames']} frames): "
        f"all obstacles MOTA {_fmt(ma['mota'])} (miss {ma['misses']}, fp {ma['false_positives']}, "
        f"idsw {ma['identity_switches']} of {ma['truths']}), MOTP {_fmt(ma['motp_m'])} m; "
        f"seen-so-far MOTA {_fmt(ms['mota'])} (idsw {ms['identity_switches']})",
        f"  GOSPA (p {g['p']}, c {g['c_m']} m, alpha {g['alpha']}): mean {_fmt(g['mean'])} m "
        f"(parts^p: localisation {_fmt(g['localisation'])}, missed {_fmt(g['missed'])}, "
        f"false {_fmt(g['false'])})",
        f"  Brier of Map_T {_fmt(b['map'])} vs uniform prior {_fmt(b['uniform_prior'])} "
        f"(skill {_fmt(b['skill'])}, {b['frames']} maps)",
    ]
    return "\n".join(lines)


def write_scorecard(bag: Path | str, json_path: Path | str | None = None) -> dict:
    """Scores the bag; writes JSON to `json_path` if given; returns the scorecard."""
    card = score(load_run(bag))
    if json_path is not None:
        Path(json_path).write_text(json.dumps(card, indent=2) + "\n")
    return card


def main(argv=None) -> int:
    """`python -m harness.scorecard BAG [--json FILE]`."""
    parser = argparse.ArgumentParser(prog="python -m harness.scorecard", description=__doc__.split("\n")[0])
    parser.add_argument("bag", type=Path)
    parser.add_argument("--json", type=Path, help="also write the scorecard here")
    args = parser.parse_args(argv)
    print(format_scorecard(write_scorecard(args.bag, args.json)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
