#!/usr/bin/env python3
"""End-to-end latency and CPU share of probmap_node over real DDS (issue 5, item 4).

A benchmark script, not a test: it asserts nothing, it measures and reports. It starts the node
binary itself ($PROBMAP_NODE, else target/release/probmap_node), one fresh process per phase,
each in a namespace of its own, and drives it from rclpy:

- `idle`: no inputs, the timer at 2 Hz (dt 0.5). The node's CPU time (utime + stime of
  /proc/<pid>/stat, all threads) over `--idle-seconds` of wall time, as a share of one core.
- `latency`: a vehicle pose and a detection scan (PoseArray, map frame, `--detections` seeded
  noisy detections well inside the sensor cone, see `RingScene`) published together at `--rate`
  Hz, each stamped with the system time at which it is built. For each of `--scans` scans (after
  `--warmup` answered ones that are not counted) it records the time from `publish()` of the scan to
  the arrival of the scan's `association` statuses (found by their `scan_stamp`) and to the
  arrival of the first `probability_map` whose header stamp is >= the scan's stamp.
  The obstacles move as the estimator's model expects (at v_m, nearly straight), so D stays
  the obstacles seen; the report gives the size of D at the window's first and last health
  report. (An earlier scene of still obstacles contradicted the model, which has every
  obstacle moving at v_m: the estimator found a still one less and less likely, declared it
  new now and then, and each such false track spread over the field and cost ~4 ms a scan.)
- `crossing` (issue 15): the paper scale at its most costly, all 8 obstacles tracked and spread:
  one detection a scan at a random place ahead of a vehicle crossing the field
  (`CrossingScene`), `--scans` scans at `--rate` Hz counted once the node tracks all 8, timed
  as in `latency`.
- `paper`: the paper's RoboFlag scenario (harness.roboflag: 8 moving obstacles, the vehicle's
  there-and-back mission, the default cone sensor) run in real time and scanned at
  `--paper-rate` Hz (default `--rate`) until the node tracks all 8 obstacles, then the same
  latency and CPU figures over `--paper-seconds`, for context.

Each latency is reported three ways, all against the same system clock (time.time_ns(), which
is also what RustDDS and Fast DDS stamp with):
- `callback`: arrival in the rclpy callback, the end-to-end figure a Python consumer sees;
- `received`: Fast DDS's reception timestamp of the sample (MessageInfo.received_timestamp),
  without rclpy's executor in the way;
- `node_write`: the node's own write timestamp (MessageInfo.source_timestamp from RustDDS's
  INFO_TS): transport in, the estimator's work and serialisation, no transport out.

Beside its CPU share, each phase reports how long the node's threads were runnable but waiting
for a CPU (/proc/<pid>/task/*/schedstat), this script's own CPU share (it runs on the same
cores), and the node's own scan-update and step times from its 1 Hz `/diagnostics`: on a
shared machine these tell the node's work from the machine's queueing.

Percentiles are numpy's (linear interpolation). Run it only inside the loopback-only network
namespace (it refuses otherwise):

    ./run.sh netns .venv/bin/python benches/latency.py --out f.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import resource
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

# The matching of scans to answers and the table, beside this script.
from latency_report import Arrival, Sent, latencies, stamp_text, summary, table

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # `./run.sh netns` sets PYTHONPATH too; this is for -h

import rclpy  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseArray, PoseStamped  # noqa: E402
from nav_msgs.msg import OccupancyGrid  # noqa: E402

from conftest import ProbmapProcess, _only_loopback  # noqa: E402
from harness.rosutil import EVENTS_QOS, INPUT_QOS, MAP_QOS_SUB, spinning  # noqa: E402
from integration.probe import make_pose  # noqa: E402
from latency_scenes import CrossingScene, PaperScene, RingScene  # noqa: E402

OBSTACLES = 8
"""l of the paper's scenario (the node's default `obstacle_count`)."""
READY_TIMEOUT = 30.0
"""Longest wait for the node to start and match every topic (s)."""
ANSWER_TIMEOUT = 5.0
"""How long after the last scan its answers may still arrive (s); later counts as lost."""
SETTLE = 2.0
"""Wall time between readiness and the first measurement (s): discovery traffic dies down."""
TARGET_P99_MS = 10.0
TARGET_CROSSING_P99_MS = (10.0, 15.0)
"""Issue 15's targets in `crossing`: scan -> association status, scan -> updated map (ms)."""
TARGET_IDLE_CPU_PERCENT = 2.0
# --- small helpers ----------------------------------------------------------------------------


def time_of_ns(ns: int) -> Time:
    """builtin_interfaces/Time of an integer ns stamp (exact, unlike a float of seconds)."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def ns_of(t) -> int:
    return t.sec * 1_000_000_000 + t.nanosec


def wait_until(predicate, timeout: float, what: str, period: float = 0.02) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"Timed out after {timeout} s waiting for {what}")
        time.sleep(period)


def cpu_seconds(pid: int) -> float:
    """utime + stime of process `pid` (all its threads) from /proc/<pid>/stat (s)."""
    with open(f"/proc/{pid}/stat") as f:
        stat = f.read()
    # Fields after the command name, which is in parentheses and may hold spaces; utime and
    # stime are fields 14 and 15 of proc(5), i.e. 12 and 13 after the ')'.
    rest = stat[stat.rindex(")") + 2 :].split()
    return (int(rest[11]) + int(rest[12])) / os.sysconf("SC_CLK_TCK")


def own_cpu_seconds() -> float:
    """This benchmark process's CPU time so far (s): it shares the 2 cores with the node."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def run_delay_seconds(pid: int) -> float:
    """Time the threads of `pid` spent runnable but waiting for a CPU (s): the sum over
    /proc/<pid>/task/*/schedstat of its second field (threads that ended are not counted)."""
    total = 0
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            total += int((task / "schedstat").read_text().split()[1])
        except (FileNotFoundError, IndexError, ValueError):
            pass
    return total / 1e9


def machine_facts() -> dict:
    model = ""
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "nproc": os.cpu_count(),
        "model_name": model,
        "loadavg_at_start": os.getloadavg(),
        "kernel": os.uname().release,
        "clk_tck": os.sysconf("SC_CLK_TCK"),
    }


# --- the node and its rclpy ends ---------------------------------------------------------------


class Bench:
    """One probmap_node process and the publishers and subscriptions that time it."""

    def __init__(self, ros_node, binary: Path, ros_args: list[str], log_path: Path):
        self.ns = f"/bench_{uuid.uuid4().hex[:8]}"
        self.log_path = log_path
        self.proc = ProbmapProcess(binary, ["-r", f"__ns:={self.ns}", *ros_args], log_path)
        self.pid = self.proc.proc.pid
        n = ros_node
        self.pose_pub = n.create_publisher(PoseStamped, f"{self.ns}/pose", INPUT_QOS)
        self.scan_pub = n.create_publisher(PoseArray, f"{self.ns}/detections", INPUT_QOS)
        self.associations: list[Arrival] = []
        self.maps: list[Arrival] = []
        self.subs = [
            n.create_subscription(
                DiagnosticArray, f"{self.ns}/association", self._on_association, EVENTS_QOS
            ),
            n.create_subscription(
                OccupancyGrid, f"{self.ns}/probability_map", self._on_map, MAP_QOS_SUB
            ),
        ]
        self.health: list[tuple[int, dict]] = []
        self._health_name = f"{self.ns.lstrip('/')}/probmap: health"
        self.diagnostics = n.create_subscription(
            DiagnosticArray, "/diagnostics", self._on_diagnostics, EVENTS_QOS
        )
        self._ros_node = ros_node

    # The callbacks run on the spinning thread; they only note the time and the key.
    def _on_association(self, msg, info) -> None:
        now = time.time_ns()
        statuses = [{kv.key: kv.value for kv in s.values} for s in msg.status]
        self.associations.append(
            Arrival(
                now,
                info["received_timestamp"],
                info["source_timestamp"],
                statuses[0].get("scan_stamp") if statuses else None,
                tuple((v.get("decision"), v.get("obstacle")) for v in statuses),
            )
        )

    def _on_map(self, msg, info) -> None:
        now = time.time_ns()
        self.maps.append(
            Arrival(
                now, info["received_timestamp"], info["source_timestamp"], ns_of(msg.header.stamp)
            )
        )

    def _on_diagnostics(self, msg) -> None:
        now = time.time_ns()
        for status in msg.status:
            if status.name == self._health_name:
                self.health.append((now, {kv.key: kv.value for kv in status.values}))

    def node_timing(self, start_ns: int, end_ns: int) -> dict:
        """The node's own step and scan-update times (its 1 Hz /diagnostics) in a window."""
        hs = [v for t, v in list(self.health) if start_ns <= t <= end_ns]
        if not hs:
            return {}
        scan = [1e9 * float(v["scan_update_time_last_s"]) for v in hs]
        step_max = [1e3 * float(v["step_time_max_s"]) for v in hs]
        last = hs[-1]
        return {
            "reports": len(hs),
            "scan_update_last": summary(scan),
            "scan_update_series_ms": [x / 1e6 for x in scan],
            "step_time_max_ms": max(step_max),
            # Obstacles in D at the first and the last report: a false new track is a belief
            # that spreads over the field and slows every later scan.
            "obstacles_detected": [
                int(hs[0]["obstacles_detected"]),
                int(last["obstacles_detected"]),
            ],
            "counters": {
                k: int(last[k])
                for k in (
                    "scans_applied",
                    "scans_dropped_stale",
                    "scans_rejected",
                    "detections_rejected",
                    "publish_failures",
                )
            },
        }

    def wait_ready(self) -> None:
        """Until the node runs, has matched our publishers and subscriptions, and sent a map."""

        def ready():
            if not self.proc.alive():
                raise RuntimeError(f"probmap_node exited:\n{self.proc.output()}")
            return (
                self.pose_pub.get_subscription_count() >= 1
                and self.scan_pub.get_subscription_count() >= 1
                and all(s.get_publisher_count() >= 1 for s in self.subs)
                and len(self.maps) >= 1
            )

        wait_until(ready, READY_TIMEOUT, "the node to start and match its topics")
        time.sleep(SETTLE)

    def cpu(self) -> tuple[float, float, float]:
        """(CPU time, run-queue wait) of the node and our own CPU time so far (s)."""
        return cpu_seconds(self.pid), run_delay_seconds(self.pid), own_cpu_seconds()

    def send(self, stamp_ns: int, vehicle, detections) -> int:
        """Publishes the vehicle pose and one scan stamped `stamp_ns`; the scan's publish time."""
        t = time_of_ns(stamp_ns)
        pose = PoseStamped()
        pose.header.stamp = t
        pose.header.frame_id = "map"
        pose.pose = make_pose(*vehicle)
        scan = PoseArray()
        scan.header.stamp = t
        scan.header.frame_id = "map"
        scan.poses = [make_pose(x, y, yaw) for x, y, yaw in detections]
        self.pose_pub.publish(pose)
        published = time.time_ns()
        self.scan_pub.publish(scan)
        return published

    def stop(self) -> int:
        for s in [*self.subs, self.diagnostics]:
            self._ros_node.destroy_subscription(s)
        self._ros_node.destroy_publisher(self.pose_pub)
        self._ros_node.destroy_publisher(self.scan_pub)
        return self.proc.stop()


# --- the phases --------------------------------------------------------------------------------


def feed(
    bench: Bench,
    scene,
    rate: float,
    warmup,
    counted: int | None,
    seconds: float | None,
    tick_offset_ms: float | None = None,
):
    """Publishes scans at `rate` Hz: first while `warmup(bench)` is true (not counted), then
    `counted` scans or `seconds` of them. With `tick_offset_ms`, the counted scans are
    published that long after a multiple of the scan period from the node's last timer tick
    seen in the warm-up, so that every tick that falls in a scan period meets a scan then.
    Returns the counted scans and the node's CPU time over them: {"sent", "cpu_s", "wall_s",
    "start_ns", "end_ns"}.
    """
    period = 1.0 / rate
    sent: list[Sent] = []
    next_at = time.monotonic()
    last_stamp = None
    counting = False
    n = 0
    cpu0 = wall0 = start_ns = None
    cpu_series = []  # (wall s since start, node CPU s, run-queue wait s), about once a second
    while True:
        if not counting and not warmup(bench):
            counting = True
            cpu0, wall0, start_ns = bench.cpu(), time.monotonic(), time.time_ns()
            cpu_series.append((0.0, 0.0, 0.0))
            if tick_offset_ms is not None:
                next_at = at_tick_offset(bench, sent, period, tick_offset_ms)
        if counting:
            now = time.monotonic() - wall0
            if now - cpu_series[-1][0] >= 1.0:
                c = bench.cpu()
                cpu_series.append((now, c[0] - cpu0[0], c[1] - cpu0[1]))
            if (counted is not None and n >= counted) or (
                seconds is not None and time.monotonic() - wall0 >= seconds
            ):
                break
        pause = next_at - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        next_at += period
        stamp = time.time_ns()
        elapsed = period if last_stamp is None else (stamp - last_stamp) / 1e9
        last_stamp = stamp
        vehicle, dets = scene.next(elapsed)
        published = bench.send(stamp, vehicle, dets)
        sent.append(Sent(stamp, published, len(dets), counting))
        n += counting
        if not bench.proc.alive():
            raise RuntimeError(f"probmap_node exited:\n{bench.proc.output()}")
    cpu1, wall1 = bench.cpu(), time.monotonic()
    # The last answers may still be on their way; they are not part of the CPU window. (An
    # empty scan has no statuses, only a map.)
    want = {stamp_text(s.stamp) for s in sent if s.counted and s.detections}
    try:
        wait_until(
            lambda: want <= {a.key for a in list(bench.associations)},
            ANSWER_TIMEOUT,
            "the last association statuses",
        )
    except TimeoutError:
        pass  # counted as lost below
    time.sleep(0.2)
    return {
        "sent": [s for s in sent if s.counted],
        "warmup_sent": sum(1 for s in sent if not s.counted),
        "cpu_series": cpu_series,
        "cpu_s": cpu1[0] - cpu0[0],
        "run_delay_s": cpu1[1] - cpu0[1],
        "bench_cpu_s": cpu1[2] - cpu0[2],
        "wall_s": wall1 - wall0,
        "start_ns": start_ns,
        # The health report after the last scan covers it.
        "end_ns": time.time_ns(),
    }


def at_tick_offset(bench: Bench, sent: list, period: float, offset_ms: float) -> float:
    """The next monotonic instant `offset_ms` after a whole number of scan periods from the
    node's last timer tick (the stamp of a map that is no scan's), its stamps being system time;
    now if the warm-up saw no tick."""
    scan_stamps = {s.stamp for s in sent}
    ticks = [m.key for m in list(bench.maps) if m.key not in scan_stamps]
    if not ticks:
        return time.monotonic()
    period_ns = int(period * 1e9)
    target = max(ticks) + int(offset_ms * 1e6)
    now_ns = time.time_ns()
    target += max(0, (now_ns - target) // period_ns + 1) * period_ns
    return time.monotonic() + (target - now_ns) / 1e9


def fed_result(bench: Bench, fed: dict) -> dict:
    """Latencies, CPU share and the node's own timing of one `feed`."""
    out = latencies(bench, fed["sent"])
    out.update(
        wall_s=fed["wall_s"],
        cpu_s=fed["cpu_s"],
        cpu_percent_of_core=100.0 * fed["cpu_s"] / fed["wall_s"],
        run_delay_percent=100.0 * fed["run_delay_s"] / fed["wall_s"],
        bench_cpu_percent=100.0 * fed["bench_cpu_s"] / fed["wall_s"],
        node_timing=bench.node_timing(fed["start_ns"], fed["end_ns"]),
        warmup_scans_sent=fed["warmup_sent"],
    )
    # Per second of the window: the node's CPU share and run-queue wait (% of a core).
    t, c, w = np.asarray(fed["cpu_series"]).T
    out["series_ms"]["node_cpu_percent_per_s"] = list(100.0 * np.diff(c) / np.diff(t))
    out["series_ms"]["node_wait_percent_per_s"] = list(100.0 * np.diff(w) / np.diff(t))
    return out


def tracked(bench: Bench) -> int:
    """Distinct obstacle ids the node has assigned so far (from the statuses received)."""
    ids = set()
    for a in list(bench.associations):
        ids.update(o for d, o in a.decisions if d in ("matched", "new", "forced") and o != "none")
    return len(ids)


def run_phase(name, args, ros_node, log_dir, body) -> dict:
    bench = Bench(ros_node, args.node, ["-p", "dt:=0.5", *args.node_arg], log_dir / f"{name}.log")
    try:
        bench.wait_ready()
        result = body(bench)
        result["node_log"] = str(bench.log_path)
        return result
    finally:
        code = bench.stop()
        if code not in (0, None):
            print(f"[{name}] node exited with {code}; see {bench.log_path}", file=sys.stderr)


def phase_idle(args, bench: Bench) -> dict:
    maps0, cpu0, wall0 = len(bench.maps), bench.cpu(), time.monotonic()
    time.sleep(args.idle_seconds)
    cpu1, wall1, maps1 = bench.cpu(), time.monotonic(), len(bench.maps)
    wall = wall1 - wall0
    ticks = sorted(m.key for m in bench.maps[maps0:maps1])
    return {
        "wall_s": wall,
        "cpu_s": cpu1[0] - cpu0[0],
        "cpu_percent_of_core": 100.0 * (cpu1[0] - cpu0[0]) / wall,
        "run_delay_percent": 100.0 * (cpu1[1] - cpu0[1]) / wall,
        "bench_cpu_percent": 100.0 * (cpu1[2] - cpu0[2]) / wall,
        "maps_received": maps1 - maps0,
        "map_rate_hz": (maps1 - maps0) / wall,
        "tick_period_ms": (
            {"mean": float(np.diff(ticks).mean() / 1e6), "max": float(np.diff(ticks).max() / 1e6)}
            if len(ticks) > 2
            else None
        ),
    }


def phase_latency(args, bench: Bench) -> dict:
    scene = RingScene(args.detections, args.seed)
    started = time.monotonic()

    def warming(b):
        # Until the node has answered `warmup` scans: discovery may match our writer to the
        # node's reader after the node's reader was matched to it.
        if time.monotonic() - started > READY_TIMEOUT:
            raise TimeoutError("The node answered no scan: is it receiving `detections`?")
        return len(b.associations) < args.warmup

    out = fed_result(bench, feed(bench, scene, args.rate, warming, args.scans, None))
    out["warmup_answers"] = args.warmup
    out["detections_per_scan"] = args.detections
    return out


def phase_paper(args, bench: Bench) -> dict:
    scene = PaperScene(args.seed)
    started, started_ns = time.monotonic(), time.time_ns()

    def warming(b):
        return tracked(b) < OBSTACLES and time.monotonic() - started < args.paper_warmup_timeout

    fed = feed(bench, scene, args.paper_rate or args.rate, warming, None, args.paper_seconds)
    out = fed_result(bench, fed)
    out["obstacles_tracked"] = tracked(bench)
    out["warmup_s"] = (fed["start_ns"] - started_ns) / 1e9
    return out


def phase_crossing(args, bench: Bench) -> dict:
    """Issue 15's measurement: `--scans` scans of `CrossingScene` at `--rate` Hz, counted from
    the first scan after all 8 obstacles are tracked."""
    scene = CrossingScene(args.seed)
    started, started_ns = time.monotonic(), time.time_ns()

    def warming(b):
        if time.monotonic() - started > READY_TIMEOUT:
            raise TimeoutError("The node did not track all 8 obstacles: is it receiving scans?")
        return tracked(b) < OBSTACLES

    fed = feed(bench, scene, args.rate, warming, args.scans, None, args.tick_offset_ms)
    out = fed_result(bench, fed)
    out["tick_offset_ms"] = args.tick_offset_ms
    out["obstacles_tracked"] = tracked(bench)
    out["warmup_s"] = (fed["start_ns"] - started_ns) / 1e9
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="Run inside the loopback network namespace: ./run.sh netns .venv/bin/python "
        "benches/latency.py [--out FILE]",
    )
    p.add_argument(
        "--node",
        type=Path,
        default=Path(os.environ.get("PROBMAP_NODE", ROOT / "target/release/probmap_node")),
        help="the probmap_node binary (default $PROBMAP_NODE, else target/release/probmap_node)",
    )
    p.add_argument(
        "--node-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="an extra ROS argument for every node, repeatable: "
        "--node-arg=-p --node-arg=publish.raw:=false",
    )
    p.add_argument(
        "--phases",
        default="idle,latency,crossing,paper",
        help="comma-separated phases to run, of idle, latency, crossing, paper (default all)",
    )
    p.add_argument(
        "--scans", type=int, default=500, help="scans timed in `latency` and `crossing` (500)"
    )
    p.add_argument(
        "--warmup", type=int, default=20, help="scans the node must answer before timing (20)"
    )
    p.add_argument("--rate", type=float, default=20.0, help="scan and pose rate (Hz, 20)")
    p.add_argument(
        "--tick-offset-ms",
        type=float,
        default=None,
        help="`crossing`: publish the counted scans this long after the node's timer ticks "
        "(every tick meets a scan: the tick's effect on the scans it meets; default free phase)",
    )
    p.add_argument("--detections", type=int, default=3, help="detections per `latency` scan (3)")
    p.add_argument("--idle-seconds", type=float, default=20.0, help="idle CPU window (s, 20)")
    p.add_argument("--paper-seconds", type=float, default=20.0, help="`paper` window (s, 20)")
    p.add_argument(
        "--paper-rate",
        type=float,
        help="scan rate of `paper` (Hz; default --rate; the paper scans once per dt, 2 Hz)",
    )
    p.add_argument(
        "--paper-warmup-timeout",
        type=float,
        default=90.0,
        help="longest wait for the node to track all 8 obstacles before `paper` counts (s, 90)",
    )
    p.add_argument(
        "--seed", type=int, default=4, help="seed of the detections' noise and of the world (4)"
    )
    p.add_argument("--out", type=Path, help="write the report as JSON here")
    p.add_argument(
        "--series",
        action="store_true",
        help="also write every scan's latencies (ms), and its stamp, publish() and the arrival "
        "of its statuses (callback, node_write, received; ns), to the JSON",
    )
    p.add_argument("--log-dir", type=Path, help="where the node logs go (default a temp dir)")
    args = p.parse_args(argv)

    phases = [s.strip() for s in args.phases.split(",") if s.strip()]
    unknown = set(phases) - {"idle", "latency", "crossing", "paper"}
    if unknown:
        p.error(f"unknown phase(s): {', '.join(sorted(unknown))}")
    if not _only_loopback():
        p.error("DDS traffic must stay in a loopback-only network namespace: use ./run.sh netns")
    if not args.node.exists():
        p.error(f"{args.node} not found: cargo build --release")
    if args.idle_seconds < 20.0 and "idle" in phases:
        print("note: the idle target is defined over >= 20 s", file=sys.stderr)
    log_dir = args.log_dir or Path(tempfile.mkdtemp(prefix="probmap_latency_"))
    log_dir.mkdir(parents=True, exist_ok=True)

    report = {
        "machine": machine_facts(),
        "params": {
            "node": str(args.node),
            "node_args": ["-p", "dt:=0.5", *args.node_arg],
            "rate": args.rate,
            "scans": args.scans,
            "warmup": args.warmup,
            "detections": args.detections,
            "idle_seconds": args.idle_seconds,
            "paper_seconds": args.paper_seconds,
            "paper_rate": args.paper_rate or args.rate,
            "seed": args.seed,
            "rmw": os.environ.get("RMW_IMPLEMENTATION"),
            "percentiles": "numpy linear interpolation",
        },
    }
    bodies = {
        "idle": phase_idle,
        "latency": phase_latency,
        "crossing": phase_crossing,
        "paper": phase_paper,
    }
    rclpy.init()
    try:
        ros_node = rclpy.create_node(f"probmap_latency_{os.getpid()}")
        with spinning(ros_node):
            for name in phases:
                print(f"[{name}] running", file=sys.stderr, flush=True)
                report[name] = run_phase(
                    name, args, ros_node, log_dir, lambda b, f=bodies[name]: f(args, b)
                )
        ros_node.destroy_node()
    finally:
        rclpy.try_shutdown()

    lat = report.get("latency")
    crossing = report.get("crossing")
    idle = report.get("idle")
    report["targets"] = {
        "p99_ms": TARGET_P99_MS,
        "p99_met": (
            None
            if not lat
            else lat["association_callback"].get("p99_ms", math.inf) <= TARGET_P99_MS
            and lat["map_callback"].get("p99_ms", math.inf) <= TARGET_P99_MS
        ),
        "crossing_association_p99_ms": TARGET_CROSSING_P99_MS[0],
        "crossing_map_p99_ms": TARGET_CROSSING_P99_MS[1],
        "crossing_met": (
            None
            if not crossing
            else crossing["association_callback"].get("p99_ms", math.inf)
            <= TARGET_CROSSING_P99_MS[0]
            and crossing["map_callback"].get("p99_ms", math.inf) <= TARGET_CROSSING_P99_MS[1]
        ),
        "idle_cpu_percent": TARGET_IDLE_CPU_PERCENT,
        "idle_cpu_met": (
            None if not idle else idle["cpu_percent_of_core"] <= TARGET_IDLE_CPU_PERCENT
        ),
    }
    print(table(report))
    if not args.series:
        for phase in ("latency", "crossing", "paper"):
            report.get(phase, {}).pop("series_ms", None)
            report.get(phase, {}).pop("per_scan_ns", None)
    if args.out:
        args.out.write_text(json.dumps(report, indent=2) + "\n")
        print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
