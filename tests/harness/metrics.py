"""The metrics of a map and of an association against the truth, one function each, shared by the
scorecard, the baselines and the sweeps (no ROS, numpy only; matplotlib for the PNG writers).

Maps (any series of (ny, nx) arrays of probabilities: probmap's Map_T, a baseline's map):
- true occupancy `occupancy`: 1 in the cells holding a true obstacle centre, else 0;
- `brier`: mean over cells of (p - o)^2 (lower is better; 0 = perfect);
- `log_score`: mean over cells of -ln(p) where o = 1 and -ln(1 - p) where o = 0, with p clipped
  to [LOG_CLIP, 1 - LOG_CLIP] (nats per cell, lower is better; one confident miss costs
  -ln(1e-6) = 13.8, so a map of hard 0/1 values is told apart from a calibrated one);
- `near_vehicle`: the cells whose centres lie within NEAR_M (15 m) of the vehicle, the cells a
  planner acts on next; both scores are also given over them;
- `MapScores`: those four averaged over frames (each frame's mean over its cells, then the mean
  over frames: the scorecard's Brier definition), and a reliability diagram;
- reliability diagram: predicted p in the bins MAP_BIN_EDGES against the observed frequency of
  occupancy in each bin, with counts. The bins are fixed and log-spaced, two a decade from 1e-6
  to 1, plus [0, 1e-6): a map of l = 8 obstacles on 2400 cells is mostly values near the prior
  (3e-3) or below, with the cells that matter spread over decades above. Equal-width bins would
  put nearly every cell in the first; equal-count bins would move with the run and the method,
  so two maps or two runs could not be compared bin by bin, and they split ties (a whole field
  at the prior value) arbitrarily.

Association (from the decisions the scorecard judges right or wrong, `AssociationTally`):
- an error (issue 12): a `matched`/`forced` detection applied to a track whose last applied
  detection came from another true obstacle (or a false alarm), or a `new` detection of an
  obstacle detected before, i.e. already in D: the event whose probability eq. 10 and eq. 11
  give. The scorecard's older `p_error` block keeps its own, lenient, rule for `new` (wrong only
  while some track stands for the obstacle); the calibration uses this one;
- P(error) calibration: the published P(error) (eq. 10, 11) of each judged decision binned by
  P_ERROR_EDGES, against the fraction of those decisions that were wrong, each bin with its
  Wilson score interval at `confidence`; `ece` = the count-weighted mean of |observed - mean
  P(error)| over the bins. The bins are tenths, the first split at 0.01: published values
  spread over the whole range (on the demo run the matched decisions' bulk lies at 0.7 to 0.9,
  a tenth wide there is the resolution eq. 10 earns with a hundred decisions), while a third of
  them cluster below 0.1, where an error rate of a few percent against under one percent is the
  difference a planner cares about. Fixed edges again, so that runs and variants compare.
- identity switches and MOTA (CLEAR-MOT, `ClearMot`) and GOSPA (`gospa`) of the tracks'
  estimated positions (the scorecard's module doc says how estimates are made).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from statistics import NormalDist

import numpy as np

NEAR_M = 15.0
"""Radius (m) about the vehicle of the 'near' cells."""
LOG_CLIP = 1e-6
"""p is clipped to [LOG_CLIP, 1 - LOG_CLIP] in the log score."""
MAP_BIN_EDGES = (0.0,) + tuple(10.0 ** (k / 2.0) for k in range(-12, 1))
"""Reliability bins of map values: [0, 1e-6), then two a decade up to 1 (module doc)."""
P_ERROR_EDGES = (0.0, 0.01, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
"""P(error) bins: tenths, the first split at 0.01 (module doc)."""

GATE_M = 3.0
"""CLEAR-MOT gating distance (m)."""
GOSPA_P = 2
"""GOSPA order p."""
GOSPA_C = 5.0
"""GOSPA cut-off c (m)."""
GOSPA_ALPHA = 2
"""GOSPA alpha (2: the cut-off penalises misses and false tracks, c^p / 2 each)."""


# --- maps ---------------------------------------------------------------------------------


def uniform_prior(cell_area: float, area: float, obstacle_count: int) -> float:
    """The map of nothing seen: 1 - (1 - cell_area / |R|)^l in every cell (eq. 3, D empty)."""
    return 1.0 - (1.0 - cell_area / area) ** obstacle_count


def occupancy(grid, truth_xy) -> np.ndarray:
    """(ny, nx) true occupancy of `grid` (a bag.GridInfo): 1 in the cells of the (n, 2) centres."""
    occupied = np.zeros((grid.ny, grid.nx))
    row, col, inside = grid.cell_of(truth_xy)
    occupied[row[inside], col[inside]] = 1.0
    return occupied


def near_vehicle(grid, vehicle_xy, radius: float = NEAR_M) -> np.ndarray:
    """(ny, nx) mask of the cells whose centres lie within `radius` (m) of the vehicle."""
    xs, ys = grid.centres()
    return np.hypot(xs[None, :] - vehicle_xy[0], ys[:, None] - vehicle_xy[1]) <= radius


def brier(p: np.ndarray, occupied: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Mean (p - o)^2 over the cells (of `mask`)."""
    if mask is not None:
        p, occupied = p[mask], occupied[mask]
    return float(np.mean((p - occupied) ** 2))


def log_score(
    p: np.ndarray, occupied: np.ndarray, mask: np.ndarray | None = None, clip: float = LOG_CLIP
) -> float:
    """Mean negative log-likelihood (nats) of the occupancy under p clipped to [clip, 1 - clip]."""
    if mask is not None:
        p, occupied = p[mask], occupied[mask]
    q = np.clip(np.asarray(p, dtype=float), clip, 1.0 - clip)
    return float(np.mean(np.where(occupied > 0.5, -np.log(q), -np.log1p(-q))))


class Reliability:
    """A reliability diagram accumulated over frames: per bin of predicted p, the count, the
    sum of p and the number of occupied cells."""

    def __init__(self, edges=MAP_BIN_EDGES):
        self.edges = np.asarray(edges, dtype=float)
        n = len(self.edges) - 1
        self.count = np.zeros(n, dtype=np.int64)
        self.sum_p = np.zeros(n)
        self.hits = np.zeros(n, dtype=np.int64)

    def add(self, p: np.ndarray, occupied: np.ndarray) -> None:
        """Counts every cell of one frame (p = 1 falls in the last bin)."""
        p = np.asarray(p, dtype=float).ravel()
        k = np.clip(np.searchsorted(self.edges, p, side="right") - 1, 0, len(self.count) - 1)
        self.count += np.bincount(k, minlength=len(self.count))
        self.sum_p += np.bincount(k, weights=p, minlength=len(self.count))
        hit = (np.asarray(occupied).ravel() > 0.5).astype(float)
        self.hits += np.rint(np.bincount(k, weights=hit, minlength=len(self.count))).astype(np.int64)

    def result(self) -> dict:
        """Bins (lo, hi, count, mean predicted, occupied, observed frequency; None when empty)."""
        bins = []
        for i, n in enumerate(self.count):
            n = int(n)
            bins.append(
                {
                    "lo": float(self.edges[i]),
                    "hi": float(self.edges[i + 1]),
                    "count": n,
                    "mean_predicted": float(self.sum_p[i] / n) if n else None,
                    "occupied": int(self.hits[i]),
                    "observed": float(self.hits[i] / n) if n else None,
                }
            )
        return {"bins": bins}


class MapScores:
    """Brier and log scores, over all cells and near the vehicle, and the reliability diagram of
    one map series, accumulated frame by frame (module doc)."""

    def __init__(self, near_m: float = NEAR_M, clip: float = LOG_CLIP, edges=MAP_BIN_EDGES):
        self.near_m, self.clip = near_m, clip
        self.reliability = Reliability(edges)
        self._all: list[tuple[float, float]] = []
        self._near: list[tuple[float, float]] = []

    def add(self, p: np.ndarray, occupied: np.ndarray, near: np.ndarray | None = None) -> None:
        """One frame: the map, the true occupancy and the near-vehicle mask (None: no pose)."""
        p = np.asarray(p, dtype=np.float64)
        self._all.append((brier(p, occupied), log_score(p, occupied, clip=self.clip)))
        if near is not None and near.any():
            self._near.append((brier(p, occupied, near), log_score(p, occupied, near, self.clip)))
        self.reliability.add(p, occupied)

    def result(self) -> dict:
        """The means over frames (None without frames) and the diagram."""

        def mean(rows, k):
            return float(np.mean([r[k] for r in rows])) if rows else None

        return {
            "frames": len(self._all),
            "brier": mean(self._all, 0),
            "log": mean(self._all, 1),
            "near_frames": len(self._near),
            "brier_near": mean(self._near, 0),
            "log_near": mean(self._near, 1),
            "reliability": self.reliability.result(),
        }


# --- association --------------------------------------------------------------------------


def decision_kind(decision: str) -> str:
    """`matched`/`forced` count as matched, `new`/`tentative` as new; others as they are."""
    kinds = {"matched": "matched", "forced": "matched", "new": "new", "tentative": "new"}
    return kinds.get(decision, decision)


@dataclass
class AssociationTally:
    """The scorecard's judgement of each labelled decision (its module doc gives the rules)."""

    confusion: dict = field(default_factory=lambda: {"new": Counter(), "matched": Counter()})
    """Truth's category -> decided kind -> count."""
    false_alarms: Counter = field(default_factory=Counter)
    """Decisions on false alarms, by decision."""
    outcomes: list[tuple[str, bool, float]] = field(default_factory=list)
    """(kind, wrong, published P(error)) of every decision that reached the estimator, a `new`
    one wrong when some track stands for its obstacle (the scorecard's `p_error` rule)."""
    calibration: list[tuple[float, bool]] = field(default_factory=list)
    """(published P(error), wrong) of the same decisions by issue 12's rule (module doc): a
    `new` one wrong when its obstacle was detected before."""


def association_outcomes(decisions) -> AssociationTally:
    """Judges `decisions` (bag.Decision, in (stamp, index) order) against their truth labels."""
    tally = AssociationTally()
    seen: set[int] = set()  # true obstacles with an applied detection so far: D's truth
    last: dict[int, int] = {}  # track -> true obstacle of its last detection (0 = false alarm)
    for d in decisions:
        if d.truth is None:
            continue
        kind = decision_kind(d.decision)
        detected_before = d.truth in seen
        if d.truth == 0:
            tally.false_alarms[d.decision] += 1
        else:
            tally.confusion["matched" if detected_before else "new"][kind] += 1
            if kind in ("new", "matched"):  # a rejected detection did not reach the estimator
                seen.add(d.truth)
        if kind == "matched":
            wrong = last.get(d.obstacle) != d.truth
            tally.outcomes.append(("matched", wrong, d.p_error))
            tally.calibration.append((d.p_error, wrong))
            last[d.obstacle] = d.truth
        elif kind == "new":
            wrong = d.truth != 0 and d.truth in last.values()
            tally.outcomes.append(("new", wrong, d.p_error))
            tally.calibration.append((d.p_error, d.truth != 0 and detected_before))
            last[d.obstacle] = d.truth
    return tally


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n at `confidence` ((0, 1) for n = 0)."""
    if n == 0:
        return (0.0, 1.0)
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    z2 = z * z
    centre = (k + z2 / 2.0) / (n + z2)
    half = z / (n + z2) * math.sqrt(k * (n - k) / n + z2 / 4.0)
    # At k = 0 and k = n the bound is exactly 0 (1); the formula leaves a rounding residue there.
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


def p_error_calibration(pairs, edges=P_ERROR_EDGES, confidence: float = 0.95) -> dict:
    """Published P(error) vs the error seen, binned (module doc), from (p_error, wrong) pairs;
    a NaN P(error) is left out. Bins are [lo, hi), the last one closed."""
    pairs = [(float(p), bool(w)) for p, w in pairs if not math.isnan(p)]
    edges = [float(e) for e in edges]
    bins, total, gap = [], 0, 0.0
    for i in range(len(edges) - 1):
        lo, hi = edges[i], edges[i + 1]
        last = i == len(edges) - 2
        inside = [(p, w) for p, w in pairs if lo <= p < hi or (last and p == hi)]
        n, k = len(inside), sum(w for _, w in inside)
        mean = float(np.mean([p for p, _ in inside])) if n else None
        interval = wilson_interval(k, n, confidence) if n else None
        bins.append(
            {
                "lo": lo,
                "hi": hi,
                "count": n,
                "errors": int(k),
                "mean_p_error": mean,
                "observed": k / n if n else None,
                "interval": list(interval) if interval else None,
                "consistent": bool(interval[0] <= mean <= interval[1]) if n else None,
            }
        )
        if n:
            total += n
            gap += n * abs(k / n - mean)
    return {"confidence": confidence, "decisions": total, "ece": gap / total if total else None, "bins": bins}


# --- tracking -----------------------------------------------------------------------------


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
    """CLEAR-MOT counts accumulated frame by frame (the scorecard's module doc for the rules):
    identity switches, misses, false positives, MOTA, MOTP."""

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


# --- pictures -----------------------------------------------------------------------------


def write_reliability_png(series: dict[str, dict], path: Path | str, title: str = "") -> Path:
    """The reliability diagrams (MapScores.result()["reliability"]) of several map series on
    log-log axes, observed against mean predicted, with the counts per bin below. A bin whose
    observed frequency is 0 is drawn on the lower edge as an open triangle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from matplotlib.ticker import NullLocator

    fig, (ax, axc) = plt.subplots(2, 1, figsize=(7, 8), height_ratios=(3, 1), sharex=True)
    floor = 1e-7
    ax.plot([floor, 1.0], [floor, 1.0], color="0.6", linestyle="--", linewidth=1, label="calibrated")
    for k, (name, rel) in enumerate(series.items()):
        bins = [b for b in rel["bins"] if b["count"]]
        colour = f"C{k}"
        x = [max(b["mean_predicted"], floor) for b in bins]
        y = [b["observed"] for b in bins]
        pos = [(xi, yi) for xi, yi in zip(x, y) if yi > 0]
        zero = [xi for xi, yi in zip(x, y) if yi == 0]
        if pos:
            ax.plot(*zip(*pos), marker="o", color=colour, label=name)
        if zero:
            ax.plot(zero, [floor] * len(zero), marker="v", linestyle="none", mfc="none", color=colour)
        every = rel["bins"]
        edges = [max(b["lo"], floor) for b in every] + [every[-1]["hi"]]
        axc.stairs([max(b["count"], 0.5) for b in every], edges, color=colour, baseline=0.5)
    ax.set(xscale="log", yscale="log", xlim=(floor, 1.0), ylim=(floor / 2, 1.0), ylabel="observed frequency")
    ax.set_title(title or "reliability of the map (cells pooled over frames)")
    ax.legend(loc="upper left")
    ax.grid(True, which="major", alpha=0.3)
    axc.set(yscale="log", xlabel="predicted occupancy p", ylabel="cells per bin")
    axc.grid(True, alpha=0.3)
    for a in (ax, axc):  # minor ticks over seven decades cost more than the rest of the figure
        a.xaxis.set_minor_locator(NullLocator())
        a.yaxis.set_minor_locator(NullLocator())
    fig.subplots_adjust(left=0.13, right=0.97, top=0.95, bottom=0.07, hspace=0.08)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_calibration_png(calibration: dict, path: Path | str, title: str = "") -> Path:
    """The P(error) calibration (p_error_calibration()) as observed error rate against mean
    published P(error) per bin, with the Wilson intervals and the counts written by each point."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot([0, 1], [0, 1], color="0.6", linestyle="--", linewidth=1, label="calibrated")
    bins = [b for b in calibration["bins"] if b["count"]]
    if bins:
        x = [b["mean_p_error"] for b in bins]
        y = [b["observed"] for b in bins]
        err = [
            [max(0.0, yi - b["interval"][0]) for yi, b in zip(y, bins)],
            [max(0.0, b["interval"][1] - yi) for yi, b in zip(y, bins)],
        ]
        ax.errorbar(x, y, yerr=err, marker="o", linestyle="none", capsize=3, label="bins")
        for xi, yi, b in zip(x, y, bins):
            ax.annotate(str(b["count"]), (xi, yi), textcoords="offset points", xytext=(5, 5), fontsize=8)
    ax.set(xlim=(0, 1), ylim=(0, 1), xlabel="published P(error)", ylabel="error rate seen")
    ax.set_title(title or f"P(error) calibration ({calibration['confidence']:.0%} Wilson intervals)")
    ax.legend(loc="upper left")
    ax.grid(True, alpha=0.3)
    fig.subplots_adjust(left=0.12, right=0.96, top=0.93, bottom=0.1)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
