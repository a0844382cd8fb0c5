"""What `benches/latency.py` makes of its runs: the scans it sent and the messages that came
back, matched into latencies (p50 / p90 / p99 / max, the scans that met a timer tick apart),
and the report's table. No DDS here: the records are plain data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LATENCY_KINDS = ("callback", "received", "node_write")

TIMER_WINDOW_MS = 10.0
"""A scan published this soon after a timer tick's instant counts as meeting the tick (ms)."""


def stamp_text(ns: int) -> str:
    """The node's `scan_stamp` text of a stamp (convert::write_stamp: sec.nanosec, 9 digits)."""
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def summary(values_ns) -> dict:
    """n, p50, p90, p99, max, mean of latencies, in ms."""
    a = np.asarray(values_ns, dtype=float) / 1e6
    if a.size == 0:
        return {"n": 0}
    p50, p90, p99 = np.percentile(a, [50, 90, 99])
    return {
        "n": int(a.size),
        "p50_ms": float(p50),
        "p90_ms": float(p90),
        "p99_ms": float(p99),
        "max_ms": float(a.max()),
        "mean_ms": float(a.mean()),
    }


@dataclass
class Arrival:
    """One message of the node as it reached us (ns, system clock)."""

    callback: int
    received: int
    node_write: int
    key: object
    """scan_stamp text (association) or header stamp in ns (map)."""
    decisions: tuple = ()


@dataclass
class Sent:
    """One scan as published."""

    stamp: int
    publish: int
    detections: int
    counted: bool


def latencies(bench, sent: list[Sent]) -> dict:
    """Matches each counted scan to its statuses and map (`bench.associations`, `bench.maps`:
    the `Arrival`s a run received); the figures and the oddities."""
    by_key: dict[str, Arrival] = {}
    for a in list(bench.associations):
        by_key.setdefault(a.key, a)
    maps = sorted(list(bench.maps), key=lambda m: m.callback)
    lat = {f"association_{k}": [] for k in LATENCY_KINDS}
    lat.update({f"map_{k}": [] for k in LATENCY_KINDS})
    decisions: dict[str, int] = {}
    lost_association = lost_map = map_before_association = 0
    j = 0
    # Each scan's stamp, publish() and its statuses' arrival (callback, node_write, received),
    # ns of the system clock: to lay the scans beside a timeline of the node's.
    per_scan = []
    for s in sent:
        a = by_key.get(stamp_text(s.stamp))
        arrival = [None] * 3 if a is None else [a.callback, a.node_write, a.received]
        per_scan.append([s.stamp, s.publish, *arrival])
        if a is None:
            if s.detections:
                lost_association += 1
        else:
            for k in LATENCY_KINDS:
                lat[f"association_{k}"].append(getattr(a, k) - s.publish)
            for d, _ in a.decisions:
                decisions[d] = decisions.get(d, 0) + 1
        while j < len(maps) and (maps[j].key < s.stamp or maps[j].callback < s.publish):
            j += 1
        if j == len(maps):
            lost_map += 1
            continue
        m = maps[j]
        for k in LATENCY_KINDS:
            lat[f"map_{k}"].append(getattr(m, k) - s.publish)
        # A timer map stamped after the scan can overtake the scan's own map.
        if a is not None and m.callback < a.callback:
            map_before_association += 1
    out = {name: summary(v) for name, v in lat.items()}
    out["series_ms"] = {name: [x / 1e6 for x in v] for name, v in lat.items()}
    out["per_scan_ns"] = per_scan
    out["scans"] = len(sent)
    out["detections"] = sum(s.detections for s in sent)
    out["empty_scans"] = sum(1 for s in sent if not s.detections)
    out["decisions"] = decisions
    out["lost_association"] = lost_association
    out["lost_map"] = lost_map
    out["map_before_association"] = map_before_association
    out["after_timer"] = after_timer(sent, maps, by_key)
    if len(sent) > 1:
        gaps = np.diff([s.publish for s in sent]) / 1e6
        out["publish_period_ms"] = {"mean": float(gaps.mean()), "max": float(gaps.max())}
    return out


def after_timer(sent: list[Sent], maps: list[Arrival], by_key: dict) -> dict:
    """The association callback latency of the scans published within `TIMER_WINDOW_MS` after
    a timer tick's instant (the stamp of a map that is no scan's) and of the others: a scan
    that comes while the node predicts for its timer waits for that prediction. The timer and
    the scans keep their phase through a run (at 20 Hz a tick every tenth scan period), so how
    many scans meet a tick goes from none to one a tick between runs."""
    scan_stamps = {s.stamp for s in sent}
    ticks = np.sort([m.key for m in maps if m.key not in scan_stamps])
    near, far = [], []
    for s in sent:
        a = by_key.get(stamp_text(s.stamp))
        if a is None:
            continue
        i = np.searchsorted(ticks, s.publish, side="right") - 1
        close = i >= 0 and s.publish - ticks[i] <= TIMER_WINDOW_MS * 1e6
        (near if close else far).append(a.callback - s.publish)
    return {"window_ms": TIMER_WINDOW_MS, "near": summary(near), "others": summary(far)}


def table(report: dict) -> str:
    m = report["machine"]
    lines = [
        f"probmap_node end to end, {m['date']}, {m['nproc']} cores {m['model_name']}, "
        f"load average {m['loadavg_at_start'][0]:.2f} at start",
    ]
    for phase in ("latency", "crossing", "paper"):
        r = report.get(phase)
        if not r:
            continue
        lines.append(
            f"\n[{phase}] {r['scans']} scans at "
            f"{report['params']['paper_rate' if phase == 'paper' else 'rate']} Hz, "
            f"{r['detections']} detections, decisions {r['decisions']}, "
            f"lost association {r['lost_association']}, lost map {r['lost_map']}, "
            f"timer map first {r['map_before_association']}"
            + (
                f", obstacles in D {r['node_timing']['obstacles_detected']} (first, last report)"
                if r["node_timing"]
                else ""
            )
        )
        lines.append(f"  {'ms':<24}{'p50':>8}{'p90':>8}{'p99':>8}{'max':>8}")
        for what in ("association", "map"):
            for k in LATENCY_KINDS:
                s = r[f"{what}_{k}"]
                if s["n"]:
                    lines.append(
                        f"  {what + ' ' + k:<24}{s['p50_ms']:8.2f}{s['p90_ms']:8.2f}"
                        f"{s['p99_ms']:8.2f}{s['max_ms']:8.2f}"
                    )
        t = r.get("after_timer")
        if t and t["near"]["n"] and t["others"]["n"]:
            lines.append(
                f"  association callback of the {t['near']['n']} scans within "
                f"{t['window_ms']:.0f} ms after a timer tick: p50 {t['near']['p50_ms']:.2f}, "
                f"p99 {t['near']['p99_ms']:.2f}; of the {t['others']['n']} others: "
                f"p50 {t['others']['p50_ms']:.2f}, p99 {t['others']['p99_ms']:.2f}"
            )
        nt = r["node_timing"].get("scan_update_last", {})
        lines.append(
            f"  node CPU while fed: {r['cpu_percent_of_core']:.1f} % of a core "
            f"over {r['wall_s']:.1f} s, "
            f"runnable but waiting for a CPU {r['run_delay_percent']:.1f} %; "
            f"this script {r['bench_cpu_percent']:.1f} %"
            + (
                f"; node's own scan update (1 Hz samples): p50 {nt['p50_ms']:.2f} ms, "
                f"max {nt['max_ms']:.2f} ms"
                if nt.get("n")
                else ""
            )
        )
    r = report.get("idle")
    if r:
        lines.append(
            f"\n[idle] node CPU {r['cpu_percent_of_core']:.2f} % of a core "
            f"({r['cpu_s']:.2f} s over {r['wall_s']:.1f} s; waiting for a CPU "
            f"{r['run_delay_percent']:.2f} %), {r['maps_received']} maps "
            f"({r['map_rate_hz']:.2f} Hz)"
        )
    t = report["targets"]
    lines.append(
        f"\ntargets: association and map callback p99 <= {t['p99_ms']} ms -> {t['p99_met']}; "
        f"crossing association / map callback p99 <= {t['crossing_association_p99_ms']} / "
        f"{t['crossing_map_p99_ms']} ms -> {t['crossing_met']}; "
        f"idle CPU <= {t['idle_cpu_percent']} % -> {t['idle_cpu_met']}"
    )
    return "\n".join(lines)
