"""`./run.sh demo`: probmap_node on the paper's RoboFlag scenario, recorded, pictured and scored.

Starts the node binary ($PROBMAP_NODE) with config/roboflag.yaml (if present) plus `-p` values
that make it agree with the simulator, on sim time; the simulator and the recorder run in this
process. The mission (default 120 s of sim time) runs faster than real time on /clock, each scan
waiting for the node's answer, with one line of progress. Then it writes

    OUT/bag/               the rosbag2 bag (MCAP; --storage sqlite3 for the other)
    OUT/*.png              Figure 1, the Figure 3 situations, the Map_T strip (harness.pictures)
    OUT/scorecard.json     the scorecard (harness.scorecard), also printed
    OUT/probmap_node.log   the node's output

With `--planner` the example planner ($PROBMAP_PLANNER, probmap_planner) runs beside the node,
fed the node's `probability_map` (and its `predicted/map_<ms>ms` for `--horizons`, by default
PREDICTION_HORIZONS when the node declares `prediction.horizons`, none otherwise), the pose and
the simulator's `goal`; the simulator flies its `plan` by pure pursuit on one mission home ->
target -> home (`--follow-plan --sync-plan --until-done --scan-before-clock`: each scan is
answered before /clock reaches it, so the maps of its time hold it, each scan waits for the
plan made on them, and the run ends once the vehicle is home), and the pictures draw the plan
followed over the map. Its output goes to OUT/probmap_planner.log.

With `--vehicles N` (N > 1) the simulator flies v1..vN and the node is fed them all (its
`vehicles: [v1, ..., vN]`: each vehicle's `v<k>/pose`, `v<k>/detections` and frame
`v<k>/base_link`); the bag holds them all, and the map and the scorecard's association are the
team's (each decision matched to its vehicle's scan by the status's `vehicle`).

Ctrl-C or an error stops the simulator, finishes the bag and stops the node (SIGINT, then SIGKILL
after 5 s). Run `python -m harness.demo --help` for the options.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from .roboflag import WorldConfig
from .sim_node import SimOptions, add_world_arguments, options_from_arguments

ROOT = Path(__file__).resolve().parents[2]

PREDICTION_HORIZONS = (0.5, 1.0, 1.5, 2.0, 3.0)
"""The horizons (s) `--planner` asks of a node that declares `prediction.horizons` (issue 13's)."""


def node_parameters(world: WorldConfig, use_sim_time: bool = True) -> dict[str, object]:
    """The node's parameters (docs/INTERFACE.md names) that must agree with the simulator's world."""
    return {
        "use_sim_time": use_sim_time,
        "dt": world.dt,
        "field.length": world.length,
        "field.width": world.width,
        "field.origin_x": world.origin_x,
        "field.origin_y": world.origin_y,
        "obstacle_count": world.obstacle_count,
        "motion.speed": world.speed,
        "motion.switch_rate": world.switch_rate,
        "sensor.range": world.sensor_range,
        "sensor.angle": world.sensor_angle,
        "sensor.sigma_xy": world.sigma_xy,
        "sensor.sigma_theta": world.sigma_theta,
        "sensor.detection_probability": world.detection_probability,
    }


def ros_arguments(params: dict[str, object], params_file: Path | None = None) -> list[str]:
    """`--params-file FILE -p name:=value ...` (the -p values override the file's)."""
    args: list[str] = []
    if params_file is not None:
        args += ["--params-file", str(params_file)]
    for name, value in params.items():
        args += ["-p", f"{name}:={_parameter_text(value)}"]
    return args


def _parameter_text(value: object) -> str:
    """A parameter value as `-p` takes it (YAML): true/false, repr of floats, [a, b] lists."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_parameter_text(v) for v in value) + "]"
    return str(value)


def feed_vehicles(options: SimOptions, params: dict[str, object]):
    """With named vehicles, the node is fed them all: returns the options (every vehicle fed)
    and the node's parameters with `vehicles` naming them, so that it subscribes each one's
    `<name>/pose` and `<name>/detections` and takes `<name>/base_link` as its frame (the
    simulator's); unchanged otherwise."""
    names = options.world.vehicle_names
    if not names:
        return options, params
    return dataclasses.replace(options, node_vehicles=0), {**params, "vehicles": list(names)}


def _die_with_parent() -> None:
    """In the child: get SIGTERM when the demo dies, even by SIGKILL (Linux prctl)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class NodeProcess:
    """The node binary (or any command) as a child, its output in a log file."""

    def __init__(self, command: list[str], log_path: Path):
        self.command = command
        self.log_path = log_path
        self._log = open(log_path, "w")
        self.proc = subprocess.Popen(
            command, stdout=self._log, stderr=subprocess.STDOUT, preexec_fn=_die_with_parent
        )

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 5.0) -> int | None:
        """SIGINT, then SIGKILL after `timeout` s; returns the exit code."""
        if self.alive():
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=timeout)
        self._log.close()
        return self.proc.returncode

    def tail(self, lines: int = 15) -> str:
        self._log.flush()
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])


def node_command(node: str | None) -> list[str]:
    """The command that runs the node: `standin` for harness.standin_node, else a binary path."""
    if node == "standin":
        return [sys.executable, "-m", "harness.standin_node"]
    path = Path(node or os.environ.get("PROBMAP_NODE") or ROOT / "target/release/probmap_node")
    if not path.exists():
        raise SystemExit(
            f"The node binary {path} is not there: build it (cargo build --release) or set PROBMAP_NODE"
        )
    return [str(path)]


def planner_command(planner: str | None) -> list[str]:
    """The command that runs probmap_planner: a binary path (default $PROBMAP_PLANNER)."""
    path = Path(planner or os.environ.get("PROBMAP_PLANNER") or ROOT / "target/release/probmap_planner")
    if not path.exists():
        raise SystemExit(
            f"The planner binary {path} is not there: build it (cargo build --release) or set PROBMAP_PLANNER"
        )
    return [str(path)]


def declares_parameter(command: list[str], name: str) -> bool:
    """Whether `command --help` lists the parameter `name` (False if it cannot say)."""
    try:
        done = subprocess.run([*command, "--help"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0 and name in done.stdout


def planner_parameters(options: SimOptions, horizons) -> dict[str, object]:
    """probmap_planner's parameters (docs/INTERFACE.md) agreeing with the simulated vehicle."""
    return {
        "horizons": [float(h) for h in horizons],
        "vehicle_speed": float(options.world.vehicle_speed),
        "vehicle_radius": float(options.vehicle_radius),
    }


class Progress:
    """One line of progress, rewritten in place on a terminal, a line every 10 sim s otherwise."""

    def __init__(self, duration: float, stream=sys.stderr):
        self.duration, self.stream = duration, stream
        self.tty = stream.isatty()
        self._last_line = -math.inf
        self.wall0 = time.monotonic()

    def __call__(self, sim) -> None:
        t = sim.sim_time - sim.options.start_time
        dec = sim.decisions
        kinds = " ".join(
            f"{k} {dec[k]}" for k in ("new", "matched", "forced", "tentative", "rejected") if dec[k]
        )
        line = (
            f"sim t {t:6.1f}/{self.duration:.0f} s | scans {sim.scans:4d} | detections {sim.detections:4d} | "
            f"decisions {sum(dec.values()):4d} ({kinds or '-'}) | {time.monotonic() - self.wall0:5.1f} s wall"
        )
        v = sim.vehicles[0]
        if v.follow:
            line += f" | {v.mission.phase}, plans {v.plans}"
        if self.tty:
            self.stream.write("\r" + line + "\033[K")
            self.stream.flush()
        elif t - self._last_line >= 10.0 or t >= self.duration:
            self.stream.write(line + "\n")
            self._last_line = t

    def done(self) -> None:
        if self.tty:
            self.stream.write("\n")


# The demo's one sequence (start, hand-shake, run, stop in order, write) reads best in one piece:
# its teardown must see every resource the setup made.
def run_demo(args: argparse.Namespace) -> int:
    """The whole demo (module doc)."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from .pictures import render_all
    from .recorder import Recorder, default_topics
    from .rosutil import spinning
    from .scorecard import format_scorecard, write_scorecard
    from .sim_node import SimNode

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    bag_path = out / "bag"
    if bag_path.exists():
        shutil.rmtree(bag_path)
    try:
        options: SimOptions = options_from_arguments(args)
    except ValueError as err:
        raise RuntimeError(str(err)) from None
    params_file = args.params_file or (ROOT / "config/roboflag.yaml")
    params_file = params_file if params_file.exists() else None
    world = options.world
    options, params = feed_vehicles(options, node_parameters(world))
    node_cmd = node_command(args.node)
    planner_cmd = None
    if args.planner:
        options, params, planner_cmd = closed_loop_setup(args, options, params, node_cmd)
    command = node_cmd + ["--ros-args", *ros_arguments(params, params_file)]
    print(f"[demo] node: {' '.join(command)}", file=sys.stderr)
    if planner_cmd:
        print(f"[demo] planner: {' '.join(planner_cmd)}", file=sys.stderr)
    print(
        f"[demo] world: seed {world.seed}, {world.obstacle_count} obstacles, {options.duration:.0f} s, "
        f"rate x{options.rate:g}, detections in '{options.frame}', "
        f"false alarms {world.false_alarm_rate:g}/scan",
        file=sys.stderr,
    )
    if world.vehicle_names:
        print(
            f"[demo] vehicles: {', '.join(world.vehicle_names)}, all fed to the node (vehicles)",
            file=sys.stderr,
        )

    stop = threading.Event()
    node = NodeProcess(command, out / "probmap_node.log")
    print(f"[demo] node pid {node.proc.pid}, log {out / 'probmap_node.log'}", file=sys.stderr)
    # The planner starts once the node has answered. Started together, the node sometimes never
    # answered the hand-shake: 6 of 100 closed-loop missions on the present map, none of 100 on
    # the decay map (a Python map maker beside the RustDDS planner); suspected: two RustDDS
    # participants coming up at the same instant.
    planner = None
    children = [("probmap_node", node)]
    rclpy.init(args=["demo"], signal_handler_options=SignalHandlerOptions.NO)
    sim = SimNode(options)
    rec_node = rclpy.create_node(
        "probmap_recorder", parameter_overrides=[Parameter("use_sim_time", value=True)]
    )
    custom = {
        "harness.world": world.as_dict(),
        "harness.start_time": str(options.start_time),
        "harness.duration": str(options.duration),
        "harness.node_command": json.dumps(command),
    }
    if planner_cmd:
        custom["harness.planner_command"] = json.dumps(planner_cmd)
    recorder = Recorder(
        rec_node,
        bag_path,
        default_topics(world.obstacle_count, world.vehicle_names),
        storage=args.storage,
        custom_data=custom,
    )
    progress = Progress(options.duration)
    interrupted = False

    def on_progress(s):
        progress(s)
        for name, child in children:
            if not child.alive():
                time.sleep(0.5)  # a Ctrl-C that stopped it too arrives here as KeyboardInterrupt
                raise RuntimeError(f"{name} exited with code {child.proc.returncode}:\n{child.tail()}")

    try:
        with spinning(sim, rec_node):
            recorder.open()
            if not sim.handshake(args.wait):
                if not node.alive():
                    raise RuntimeError(
                        f"probmap_node exited with code {node.proc.returncode}:\n{node.tail()}"
                    )
                raise RuntimeError(
                    f"probmap_node did not answer on its topics within {args.wait} s:\n{node.tail()}"
                )
            if planner_cmd is not None:
                planner = NodeProcess(planner_cmd, out / "probmap_planner.log")
                children.append(("probmap_planner", planner))
                if not wait_for_planner(sim, args.wait):
                    raise RuntimeError(f"probmap_planner did not come up within {args.wait} s:\n{planner.tail()}")
            sim.run(stop, on_progress)
            progress.done()
            # The node's answer to the last scan and the timer step after it.
            deadline = time.monotonic() + 2.0
            while not sim.answered(sim.sim_time, 0) and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(0.3)
            # The bag is closed once it holds all the simulator published (the recorder's
            # executor may be seconds behind on a loaded machine), or after 30 s.
            if not recorder.wait_for_counts(dict(sim.published), 30.0):
                print("[demo] warning: the bag misses messages the simulator published", file=sys.stderr)
    except KeyboardInterrupt:
        interrupted = True
        progress.done()
        print("[demo] interrupted: finishing the bag and stopping the node", file=sys.stderr)
    finally:
        stop.set()
        recorder.close()
        if planner is not None:
            planner.stop()
        code = node.stop()
        sim.destroy_node()
        rec_node.destroy_node()
        rclpy.try_shutdown()
    if interrupted:
        print(f"[demo] partial bag: {bag_path}", file=sys.stderr)
        return 130
    if sim.sync_timeouts:
        print(
            f"[demo] warning: the node did not answer {sim.sync_timeouts} scans "
            f"within {options.sync_timeout} s",
            file=sys.stderr,
        )
    print(
        f"[demo] node stopped (exit code {code}); recorded {sum(recorder.counts.values())} messages",
        file=sys.stderr,
    )

    pictures = render_all(bag_path, out)
    card = write_scorecard(bag_path, out / "scorecard.json")
    print(format_scorecard(card))
    print("\nwritten:")
    print(f"  {'bag':<16s} {bag_path} ({args.storage})")
    for name, path in pictures.items():
        print(f"  {name:<16s} {path}")
    print(f"  {'scorecard':<16s} {out / 'scorecard.json'}")
    print(f"  {'node log':<16s} {out / 'probmap_node.log'}")
    if planner is not None:
        print(f"  {'planner log':<16s} {out / 'probmap_planner.log'}")
        print(format_mission(sim))
    return 0


def closed_loop_setup(args: argparse.Namespace, options: SimOptions, params: dict, node_cmd: list[str]):
    """`--planner`: the simulator's options for one mission flown by the plan, the node's
    parameters with `prediction.horizons` when predicted maps are asked for, and the planner's
    command (module doc)."""
    if options.world.vehicle_names:
        raise RuntimeError("--planner flies one vehicle: drop --vehicles and --vehicle-names")
    offers = declares_parameter(node_cmd, "prediction.horizons")
    horizons = tuple(args.horizons) if args.horizons is not None else PREDICTION_HORIZONS if offers else ()
    if horizons and not offers:
        raise RuntimeError(f"--horizons {list(horizons)}: the node does not declare prediction.horizons")
    if horizons:
        params = {**params, "prediction.horizons": [float(h) for h in horizons]}
    options = dataclasses.replace(
        options, follow_plan=True, sync_plan=True, until_done=True, scan_before_clock=True
    )
    planner = planner_command(args.planner_binary)
    return options, params, planner + ["--ros-args", *ros_arguments(planner_parameters(options, horizons))]


def wait_for_planner(sim, timeout: float) -> bool:
    """Waits (wall s) until the planner has made a plan for the first vehicle's first goal from
    its pose at home: publishes that goal (run() publishes it again at the start) and the pose,
    stamped with the hand-shake's last /clock, over and over until a plan comes, so that the
    planner's readers of both have matched (best-effort poses sent before they match are lost)
    and the first scan's map finds it ready."""
    v = sim.vehicles[0]
    t0 = max(sim.options.start_time - sim.options.world.dt, sim.options.clock_step)
    deadline = time.monotonic() + timeout
    k = 0
    while time.monotonic() < deadline:
        if v.plan_sub.get_publisher_count() > 0 and v.goal_pub.get_subscription_count() > 0:
            sim.publish_pose(t0, v.pose, v.index)
            if k % 10 == 0:
                v.publish_goal(sim.options.start_time)
            k += 1
        time.sleep(0.05)
        if v.newest_plan_stamp() > -math.inf:
            return True
    return False


def format_mission(sim) -> str:
    """The mission's outcome in one line: phase, time, collisions, closest approach, plans."""
    v = sim.vehicles[0]
    m, log = v.mission, v.log
    return (
        f"mission: {m.phase}, {m.mission_time(sim.sim_time):.2f} s, {log.mission_collisions} "
        f"collision(s) within {log.distance:g} m, closest approach {log.mission_closest:.2f} m, "
        f"{v.plans} plan(s) followed, {sim.plan_timeouts} scan(s) without a plan in time"
    )


def main(argv=None) -> int:
    """`python -m harness.demo --out OUT [options]`."""
    parser = argparse.ArgumentParser(
        prog="python -m harness.demo",
        description="probmap_node + RoboFlag simulator + rosbags recorder; writes the bag, the "
        "pictures and the scorecard to OUT.",
    )
    parser.add_argument("--out", type=Path, default=Path("out"), help="output directory (%(default)s)")
    parser.add_argument(
        "--storage", choices=("mcap", "sqlite3"), default="mcap", help="bag storage (%(default)s)"
    )
    parser.add_argument(
        "--node", help="node binary (default $PROBMAP_NODE), or 'standin' for the harness's Python stand-in"
    )
    parser.add_argument(
        "--params-file", type=Path, help="node params file (default config/roboflag.yaml if present)"
    )
    parser.add_argument(
        "--wait", type=float, default=30.0, help="wall s to wait for the node to come up (%(default)s)"
    )
    parser.add_argument(
        "--planner",
        action="store_true",
        help="run probmap_planner beside the node and fly its plan on one mission home -> target -> home",
    )
    parser.add_argument(
        "--planner-binary", help="with --planner: the planner binary (default $PROBMAP_PLANNER)"
    )
    parser.add_argument(
        "--horizons",
        type=float,
        nargs="*",
        help="with --planner: prediction horizons (s) for the node and the planner (default "
        f"{' '.join(f'{h:g}' for h in PREDICTION_HORIZONS)} if the node declares prediction.horizons, "
        "else none: the present map only)",
    )
    add_world_arguments(parser)
    parser.set_defaults(rate=20.0, sync=True)
    parser.add_argument(
        "--no-sync", dest="sync", action="store_false", help="don't wait for the node's answers"
    )
    args = parser.parse_args(argv)

    def on_term(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    # Ctrl-C is KeyboardInterrupt even when started with SIGINT ignored (a background job).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return run_demo(args)
    except RuntimeError as err:
        print(f"[demo] error: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
