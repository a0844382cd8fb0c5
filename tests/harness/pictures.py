"""Pictures of a recorded run (matplotlib, Agg, PNG): the paper's Figures 1 and 3, a Map_T strip.

- `figure1.png`: one obstacle's belief P_i(c) when it is detected and after 0.5, 1.0 and 1.5 s
  without a detection of it (the paper's Figure 1 a-d), zoomed on where it was seen, with the
  detection and the true position marked.
- `figure3_new_1.png`, `figure3_new_2.png`, `figure3_matched.png`: the paper's Figure 3
  situations, each the map Map_T just before the scan (the prior the decision was taken on) with
  the detection pointed at, and the scores p_i of the tracked obstacles against the threshold
  (log scale): a `new` decision with one and with two obstacles tracked, and a `matched` one.
- `mission_strip.png`: Map_T after the scans at evenly spaced times of the mission, with the vehicle,
  its sensor cone, the detections and the true obstacles; in a closed-loop run (a planner's
  `plan` in the bag) also the plan the vehicle follows at that time (the newest stamped at or
  before it, in PLAN_COLOUR, its planned positions every second marked), the track flown so far
  and the current goal.

Run `python -m harness.pictures BAG OUT_DIR`.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402
from matplotlib.patches import Wedge  # noqa: E402

from .bag import Decision, Run, load_run  # noqa: E402
from .roboflag import in_cone  # noqa: E402

CMAP = "viridis"
DPI = 110
PLAN_COLOUR = "#ff00ff"
"""The plan's colour: magenta, in no colour map used here nor any other mark."""


def _mission_time(run: Run, stamp: float) -> float:
    return stamp - run.start_time


def _draw_vehicle(ax, run: Run, stamp: float, cone: bool = True) -> None:
    pose = run.pose_at(stamp)
    if pose is None:
        return
    x, y, yaw = pose
    c = run.config
    if cone:
        half = math.degrees(c.sensor_angle / 2.0)
        ax.add_patch(
            Wedge(
                (x, y),
                c.sensor_range,
                math.degrees(yaw) - half,
                math.degrees(yaw) + half,
                fill=False,
                edgecolor="white",
                linewidth=1.0,
                linestyle="--",
                alpha=0.9,
            )
        )
    ax.plot(
        [x],
        [y],
        marker=(3, 0, math.degrees(yaw) - 90),
        markersize=10,
        color="orange",
        markeredgecolor="black",
        linestyle="none",
        label="vehicle",
    )


def _draw_truth(ax, run: Run, stamp: float, ids=None, **kw) -> None:
    truth = run.truth_at(stamp)
    if truth is None:
        return
    rows = range(len(truth)) if ids is None else [i - 1 for i in ids if 0 < i <= len(truth)]
    style = dict(
        marker="o",
        markersize=7,
        markerfacecolor="none",
        markeredgecolor="red",
        markeredgewidth=1.4,
        linestyle="none",
        label="true obstacle",
    )
    style.update(kw)
    ax.plot([truth[k, 0] for k in rows], [truth[k, 1] for k in rows], **style)


def _map_norm(run: Run, maps: list[np.ndarray]) -> LogNorm:
    """Log colour scale from a quarter of the uniform-prior value to the largest value shown:
    Map_T spans 1e-3 (prior) to ~1 (a fresh detection), and the spread beliefs in between are
    what the picture is about."""
    g = run.grid
    uniform = 1.0 - (1.0 - g.resolution**2 / g.area) ** run.obstacle_count
    hi = max(max(float(m.max()) for m in maps), uniform * 2.0)
    return LogNorm(vmin=uniform / 4.0, vmax=hi, clip=True)


def _clamp_window(run: Run, x: float, y: float, half_x: float, half_y: float):
    """A window of the given half sizes around (x, y), shifted to lie inside the field."""
    x0, x1, y0, y1 = run.grid.extent
    half_x, half_y = min(half_x, (x1 - x0) / 2), min(half_y, (y1 - y0) / 2)
    cx = min(max(x, x0 + half_x), x1 - half_x)
    cy = min(max(y, y0 + half_y), y1 - half_y)
    return (cx - half_x, cx + half_x, cy - half_y, cy + half_y)


def _axes(ax, run: Run, title: str, window=None) -> None:
    g = run.grid
    x0, x1, y0, y1 = g.extent if window is None else window
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=10)


def _image(ax, run: Run, values: np.ndarray, norm=None, vmin=None, vmax=None):
    return ax.imshow(
        values,
        origin="lower",
        extent=run.grid.extent,
        cmap=CMAP,
        norm=norm,
        vmin=None if norm else vmin,
        vmax=None if norm else vmax,
        interpolation="nearest",
    )


def _draw_plan(ax, run: Run, stamp: float) -> None:
    """The first vehicle's plan followed at `stamp`, its track flown to then and its goal (a
    closed-loop run; nothing without plans)."""
    vehicle = run.vehicles[0]
    plan = run.plan_before(vehicle, stamp)
    if plan is None:
        return
    flown = run.poses[run.pose_t <= stamp + 1e-6]
    if len(flown) > 1:
        ax.plot(flown[:, 0], flown[:, 1], color="orange", linewidth=1.0, linestyle=":", label="flown")
    ax.plot(plan.points[:, 0], plan.points[:, 1], color=PLAN_COLOUR, linewidth=1.8, label="plan")
    if len(plan.times):
        # Where the plan puts the vehicle every whole second after the plan's stamp.
        marks = np.arange(plan.stamp + 1.0, plan.times[-1], 1.0)
        if len(marks):
            xs = np.interp(marks, plan.times, plan.points[:, 0])
            ys = np.interp(marks, plan.times, plan.points[:, 1])
            ax.plot(xs, ys, marker=".", color=PLAN_COLOUR, markersize=5, linestyle="none")
    goals = [g for g in run.goals.get(vehicle, []) if g[0] <= stamp + 1e-6]
    if goals:
        ax.plot([goals[-1][1]], [goals[-1][2]], marker="*", markersize=12, color=PLAN_COLOUR,
                markeredgecolor="black", linestyle="none", label="goal")


# --- Figure 1 --------------------------------------------------------------------------------


def _out_of_view(run: Run, obstacle: int, stamp: float) -> bool:
    """Whether true obstacle `obstacle` is outside the sensor cone at `stamp` (False if unknown)."""
    truth, pose, c = run.truth_at(stamp), run.pose_at(stamp), run.config
    if truth is None or pose is None or obstacle > len(truth):
        return False
    return not in_cone(truth[obstacle - 1, :2], pose, c.sensor_range, c.sensor_angle)[0]


def _figure1_choice(run: Run) -> tuple[Decision, list] | None:
    """A detection of an obstacle followed by 1.5 s without one, preferably (when the truth is
    recorded) with the obstacle out of the cone all that time: the paper's "loses tracking"."""
    dt = run.config.dt
    decided = [d for d in run.decisions if d.decision in ("new", "matched", "forced")]
    fallback = None
    for d in sorted(decided, key=lambda d: d.stamp):
        later = [
            e for e in decided if e.obstacle == d.obstacle and d.stamp < e.stamp <= d.stamp + 3 * dt + 1e-6
        ]
        if later:
            continue
        frames = [run.beliefs_after(d.stamp + k * dt) for k in range(4)]
        if not all(f is not None and f.value.shape[0] >= d.obstacle for f in frames):
            continue
        lost = bool(d.truth) and all(_out_of_view(run, d.truth, f.stamp) for f in frames[1:])
        if lost:
            return d, frames
        fallback = fallback or (d, frames)
    return fallback


def figure1(run: Run, out: Path) -> Path | None:
    """Figure 1: an obstacle's belief at its detection and 0.5, 1.0, 1.5 s later."""
    choice = _figure1_choice(run)
    if choice is None:
        return None
    d, frames = choice
    i = d.obstacle
    window = _clamp_window(run, d.x, d.y, 12.0, 9.0)
    # Fixed margins: matplotlib's constrained layout costs seconds per figure here.
    fig, axes = plt.subplots(1, 4, figsize=(17, 3.9))
    fig.subplots_adjust(left=0.04, right=0.95, bottom=0.13, top=0.86, wspace=0.5)
    labels = ["(a) measurement update", "(b) +0.5 s", "(c) +1.0 s", "(d) +1.5 s"]
    for ax, frame, label in zip(axes, frames, labels):
        values = frame.value[i - 1]
        im = _image(ax, run, values, vmin=0.0, vmax=max(float(values.max()), 1e-12))
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03, label=f"P_{i}(c)")
        ax.plot(
            [d.x],
            [d.y],
            marker="x",
            color="white",
            markersize=9,
            markeredgewidth=2,
            linestyle="none",
            label="detection",
        )
        _draw_truth(ax, run, frame.stamp, ids=[d.truth] if d.truth else None)
        _draw_vehicle(ax, run, frame.stamp)
        _axes(ax, run, f"{label}, t = {_mission_time(run, frame.stamp):.1f} s", window)
    axes[0].legend(loc="lower left", fontsize=7, framealpha=0.7)
    fig.suptitle(f"Figure 1: belief of obstacle {i} after its detection ({d.decision}) and without one since")
    path = out / "figure1.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


# --- Figure 3 --------------------------------------------------------------------------------


def figure3_cases(run: Run) -> dict[str, Decision]:
    """The decisions shown: a `new` one with 1 and with 2 obstacles tracked, a `matched` one."""
    cases: dict[str, Decision] = {}
    for d in sorted(run.decisions, key=lambda d: (d.stamp, d.index)):
        if run.map_before(d.stamp) is None:
            continue
        if d.decision == "new" and d.detected_before == 1 and d.p:
            cases.setdefault("new_1", d)
        elif d.decision == "new" and d.detected_before == 2 and len(d.p) >= 2:
            cases.setdefault("new_2", d)
        elif d.decision == "matched" and d.p:
            # The clearest match: the highest score against the threshold.
            if (
                "matched" not in cases
                or d.p_best / d.threshold > cases["matched"].p_best / cases["matched"].threshold
            ):
                cases["matched"] = d
    return cases


def figure3(run: Run, d: Decision, name: str, out: Path) -> Path:
    """One Figure 3 situation: the prior Map_T with the detection, and p_i vs the threshold."""
    prior = run.map_before(d.stamp)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [2.2, 1]})
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.11, top=0.82, wspace=0.25)
    values = prior.value
    im = _image(ax, run, values, norm=_map_norm(run, [values]))
    when = (
        "prior of the scan"
        if abs(prior.stamp - d.stamp) < 1e-3
        else f"at t = {_mission_time(run, prior.stamp):.1f} s"
    )
    fig.colorbar(im, ax=ax, shrink=0.85, label=f"Map_T(c) ({when})")
    ax.annotate(
        "",
        xy=(d.x, d.y),
        xytext=(d.x + 5.0, d.y + 5.0),
        arrowprops=dict(arrowstyle="->", color="white", linewidth=2),
    )
    ax.plot(
        [d.x],
        [d.y],
        marker="x",
        color="white",
        markersize=9,
        markeredgewidth=2,
        linestyle="none",
        label="detection",
    )
    _draw_vehicle(ax, run, d.stamp)
    _draw_truth(ax, run, d.stamp)
    ax.legend(loc="lower left", fontsize=7, framealpha=0.7)
    _axes(
        ax, run, f"t = {_mission_time(run, d.stamp):.1f} s: detection -> {d.decision} obstacle {d.obstacle}"
    )

    ids = sorted(d.p)
    # Log scale from 1e-6 of the threshold: p_i far below it (often exactly 0: out of reach)
    # sit on the floor, labelled with their value.
    floor = d.threshold * 1e-6
    scores = [d.p[i] for i in ids]
    colours = ["tab:green" if (d.decision == "matched" and i == d.obstacle) else "tab:blue" for i in ids]
    bars = bx.bar([str(i) for i in ids], [max(v, floor) for v in scores], color=colours)
    for bar, v in zip(bars, scores):
        bx.annotate(
            "0" if v == 0 else f"{v:.2g}",
            (bar.get_x() + bar.get_width() / 2, max(v, floor)),
            xytext=(0, 3),
            textcoords="offset points",
            ha="center",
            fontsize=8 if len(ids) <= 5 else 6.5,
        )
    bx.axhline(d.threshold, color="red", linestyle="--", label=f"threshold {d.threshold:.3g}")
    bx.set_yscale("log")
    bx.set_ylim(floor, max(max(scores), d.threshold) * 30)
    bx.set_xlabel("tracked obstacle i")
    bx.set_ylabel("p_i")
    bounds = ""
    if d.p_error_lower is not None and d.p_error_upper is not None:
        bounds = f"\neq. 9 bounds [{d.p_error_lower:.3g}, {d.p_error_upper:.3g}]"
    bx.set_title(
        "p_i of the tracked obstacles vs the threshold\n"
        f"P(error) = {d.p_error:.3g} (eq. {10 if d.decision != 'new' else 11}){bounds}",
        fontsize=9,
    )
    bx.legend(fontsize=8)
    titles = {
        "new_1": "new obstacle, one tracked",
        "new_2": "new obstacle, two tracked",
        "matched": "matched",
    }
    fig.suptitle(f"Figure 3 situation: {titles.get(name, name)}")
    path = out / f"figure3_{name}.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


# --- Map_T strip -----------------------------------------------------------------------------


def mission_strip(run: Run, out: Path, panels: int = 6) -> Path | None:
    """Map_T after scans at `panels` evenly spaced mission times."""
    stamps = [s.stamp for s in run.scans if run.map_after(s.stamp) is not None]
    if not stamps:
        return None
    picks = sorted({stamps[int(round(k))] for k in np.linspace(0, len(stamps) - 1, min(panels, len(stamps)))})
    maps = [run.map_after(t) for t in picks]
    norm = _map_norm(run, [m.value for m in maps])
    cols = min(3, len(picks))
    rows = math.ceil(len(picks) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.9 * rows), squeeze=False)
    fig.subplots_adjust(left=0.05, right=0.90, bottom=0.08, top=0.90, wspace=0.25, hspace=0.35)
    for ax in axes.ravel()[len(picks) :]:
        ax.set_visible(False)
    scans = {round(s.stamp, 3): s for s in run.scans}
    im = None
    for ax, t, m in zip(axes.ravel(), picks, maps):
        im = _image(ax, run, m.value, norm=norm)
        _draw_plan(ax, run, t)
        _draw_vehicle(ax, run, t)
        _draw_truth(ax, run, t)
        s = scans.get(round(t, 3))
        if s is not None and len(s.detections):
            ax.plot(
                s.detections[:, 0],
                s.detections[:, 1],
                marker="x",
                color="white",
                markersize=7,
                markeredgewidth=1.8,
                linestyle="none",
                label="detection",
            )
        _axes(ax, run, f"t = {_mission_time(run, t):.1f} s")
    axes[0, 0].legend(loc="lower left", fontsize=7, framealpha=0.7)
    fig.colorbar(im, cax=fig.add_axes((0.925, 0.15, 0.015, 0.7)), label="Map_T(c)")
    planned = " and the plan followed (magenta)" if run.plans.get(run.vehicles[0]) else ""
    fig.suptitle(f"Map_T over the mission (vehicle, sensor cone, true obstacles as red circles{planned})")
    path = out / "mission_strip.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def render_all(run: Run | Path | str, out: Path | str) -> dict[str, Path]:
    """Every picture this run allows, by name; the situations it lacks are left out."""
    run = run if isinstance(run, Run) else load_run(run)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    made: dict[str, Path] = {}
    if run.grid is None:
        return made
    if (p := figure1(run, out)) is not None:
        made["figure1"] = p
    for name, d in figure3_cases(run).items():
        made[f"figure3_{name}"] = figure3(run, d, name, out)
    if (p := mission_strip(run, out)) is not None:
        made["mission_strip"] = p
    return made


def main(argv=None) -> int:
    """`python -m harness.pictures BAG OUT_DIR`."""
    parser = argparse.ArgumentParser(prog="python -m harness.pictures", description=__doc__.split("\n")[0])
    parser.add_argument("bag", type=Path)
    parser.add_argument("out", type=Path)
    args = parser.parse_args(argv)
    for name, path in render_all(args.bag, args.out).items():
        print(f"{name}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
