"""Plays a recorded rosbag2 bag back on ROS topics with /clock: `ros2 bag play --clock` for us.

`python -m harness.play BAG` publishes the run's inputs (the bag's `pose` and `detections`
topics; `--topics` names others, `--all` every topic but a recorded /clock) at their recorded
times scaled by `--rate`, and `/clock` (rosgraph_msgs/Clock) stepping by 1/F recorded seconds
(`--clock-hz F`).
A node started with `use_sim_time` then sees the run as it was recorded. It reads rosbag2
directories, MCAP or sqlite3, with rosbags.

What is published: each message's recorded CDR bytes, unchanged (rclpy's `publish(bytes)`), on
the topic name the bag holds (`--ros-args -r FROM:=TO` remaps it).

Order rule. The clock ticks at the multiples of 1/F seconds of recorded time, t_k = k / F
(rounded to the nanosecond): from the last multiple at or before the first instant played to
the first one at or after the last message played (with `--duration`, at or after the end of
the window). At tick t_k the player publishes /clock = t_k first, then every message whose log
(receive) time t satisfies t_{k-1} < t <= t_k, in log-time order (the bag's order on a tie).
So a message is never published before /clock has reached its log time, and is late by less
than 1/F recorded seconds. Tick t_k is published at wall time w_0 + (t_k - t_first) / rate;
when publishing falls behind, it goes on at once (nothing is skipped). With 1/F dividing the
node's dt, the node's timer instants (start + n dt) are clock ticks themselves.

QoS per topic: the reliability and durability of the publisher the bag recorded (what decides
matching); history keep last, with the recorded depth on a transient-local topic (what a late
joiner receives) and at least `--depth` (1000) on a volatile one (there depth only bounds the
writer's buffer, and a player must not drop its own messages when a reader lags). A topic whose
bag holds no QoS is reliable, volatile (rclpy's default, what the harness's simulator offers; the
node's best-effort inputs match it). /clock is reliable, volatile, keep last `--depth`: it
matches rclpy's and rclcpp's best-effort clock subscriptions and reliable ones alike.

`--by-stamp` plays each message at its header stamp instead of its log time (messages without
a header keep their log time): a recorder that fell behind logs its inputs late and out of their
publication order (the harness's recorder logged a scan 0.2 s and its pose 0.75 s after their
stamp, the scan first), and the node then gets them late, after ticks it should have followed.
By stamp they come as they were published, the order `probmap_replay` replays them in: sorted
by stamp, at one stamp in the order of the topics played (`--topics` as given; by default pose,
then detections), ties in log order; and a message of a later topic at the stamp of one just
published waits `HEAD_START_S` (2 ms, the simulator's own head start of a pose on its scan) so
that the node takes a scan's pose before the scan, the two coming on different readers. Without
`--start`, /clock then starts at the last tick at or before the earliest of the bag's first log
time and the first stamp played.

`--start S` skips the first S s of the bag (from its first message), `--duration D` plays D s;
`--loop` starts over when done (the clock jumps back: the node resets, docs/INTERFACE.md "Time");
`--wait W` waits up to W wall s for a subscriber on every topic played before starting. Progress
is one line on stderr (rewritten on a terminal). Exit codes: 0 done, 2 a bad command line, bag
or topic, 130 interrupted.

Run `python -m harness.play --help` for the command line.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Iterable, Iterator

from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability

from .recorder import TYPESTORE

DEFAULT_TOPICS = ("pose", "detections")
"""Topics played by default: the bag's topics with these last names (the node's inputs)."""
VOLATILE_DEPTH = 1000
"""Least history depth of a volatile topic's publisher and of /clock (module doc)."""
SETTLE_S = 0.5
"""Wall s given to discovery after the subscribers matched (the subscriber's side completes)."""
HEAD_START_S = 0.002
"""With `--by-stamp`: wall s between messages of two topics at one stamp (module doc)."""


class PlayError(Exception):
    """A bag or topic that cannot be played (the message says which and why)."""


@dataclass(frozen=True)
class Tick:
    """One step of the schedule: /clock = `clock_ns`, then `messages` (topic, log ns, bytes)."""

    clock_ns: int
    messages: list[tuple[str, int, bytes]] = field(default_factory=list)


def tick_ns(k: int, hz: Fraction) -> int:
    """t_k = k / F in ns, rounded to the nearest nanosecond (halves up)."""
    return math.floor(Fraction(k * 10**9) / hz + Fraction(1, 2))


def first_tick(t_ns: int, hz: Fraction) -> int:
    """The index k of the last tick at or before `t_ns`."""
    k = math.floor(Fraction(t_ns) * hz / 10**9)
    while tick_ns(k + 1, hz) <= t_ns:
        k += 1
    while tick_ns(k, hz) > t_ns:
        k -= 1
    return k


def schedule(
    messages: Iterable[tuple[str, int, bytes]], begin_ns: int, hz: Fraction, end_ns: int | None = None
) -> Iterator[Tick]:
    """The ticks of the order rule (module doc) over `messages` (topic, log ns, bytes), given in
    log-time order and all at or after `begin_ns`: from the last tick at or before `begin_ns`
    until every message is out and, with `end_ns`, until the first tick at or after `end_ns`.
    Messages after `end_ns` are not played."""
    k = first_tick(begin_ns, hz)
    pending = iter(messages)
    nxt = next(pending, None)
    while True:
        t = tick_ns(k, hz)
        out = []
        while nxt is not None and nxt[1] <= t and (end_ns is None or nxt[1] <= end_ns):
            out.append(nxt)
            nxt = next(pending, None)
        if nxt is not None and end_ns is not None and nxt[1] > end_ns:
            nxt = None
        yield Tick(t, out)
        if nxt is None and (end_ns is None or t >= end_ns):
            return
        k += 1


@dataclass(frozen=True)
class BagTopic:
    """A topic to play: its name, type (rosbags form) and recorded publisher QoS."""

    name: str
    msgtype: str
    reliable: bool
    transient_local: bool
    depth: int
    count: int


def _recorded_qos(conn) -> tuple[bool, bool, int]:
    profiles = getattr(getattr(conn, "ext", None), "offered_qos_profiles", None) or []
    if not profiles:
        return True, False, 0
    q = profiles[0]
    reliable = q.reliability != QosReliability.BEST_EFFORT
    transient = q.durability == QosDurability.TRANSIENT_LOCAL
    return reliable, transient, int(q.depth)


class Bag:
    """A rosbag2 bag opened for playing: its topics, its span, its messages."""

    def __init__(self, path: Path | str):
        self.path = Path(path)
        if not self.path.exists():
            raise PlayError(f"No bag at {self.path}")
        try:
            self.reader = AnyReader([self.path], default_typestore=TYPESTORE)
            self.reader.open()
        except Exception as err:  # rosbags' errors are many; the user needs the path and why
            raise PlayError(f"Cannot read the bag {self.path}: {err}") from err
        self.topics: dict[str, BagTopic] = {}
        for conn in self.reader.connections:
            reliable, transient, depth = _recorded_qos(conn)
            prev = self.topics.get(conn.topic)
            count = conn.msgcount + (prev.count if prev else 0)
            self.topics[conn.topic] = BagTopic(conn.topic, conn.msgtype, reliable, transient, depth, count)

    @property
    def start_ns(self) -> int:
        """Log time of the bag's first message (ns)."""
        return int(self.reader.start_time)

    @property
    def end_ns(self) -> int:
        """Log time of the bag's last message (ns)."""
        return int(self.reader.end_time) - 1  # rosbags' end_time is one past the last

    def select(self, names: list[str] | None, every: bool = False) -> list[BagTopic]:
        """The topics to play: `names` as the bag spells them (a leading / may be left out),
        every topic but a recorded /clock with `every`, else the default inputs (module doc)."""
        if every:
            return [t for n, t in self.topics.items() if n != "/clock"]
        if names is None:
            chosen = [t for n, t in self.topics.items() if n.rsplit("/", 1)[-1] in DEFAULT_TOPICS]
            chosen.sort(key=lambda t: DEFAULT_TOPICS.index(t.name.rsplit("/", 1)[-1]))
            if not chosen:
                raise PlayError(
                    f"The bag {self.path} has no pose or detections topic (it has: "
                    f"{', '.join(sorted(self.topics))}); name the topics with --topics"
                )
            return chosen
        chosen = []
        for name in names:
            key = name if name in self.topics else "/" + name.lstrip("/")
            if key not in self.topics:
                raise PlayError(
                    f"Topic {name} is not in the bag {self.path} (it has: {', '.join(sorted(self.topics))})"
                )
            if key == "/clock":
                raise PlayError("The player publishes /clock itself; the bag's /clock is not played")
            chosen.append(self.topics[key])
        return chosen

    def messages(self, topics: list[BagTopic], begin_ns: int, end_ns: int | None):
        """(topic, log ns, CDR bytes) of `topics` in [begin_ns, end_ns], in log-time order."""
        names = {t.name for t in topics}
        conns = [c for c in self.reader.connections if c.topic in names]
        if not conns:  # rosbags reads an empty selection as "every connection"
            return
        stop = None if end_ns is None else end_ns + 1
        for conn, t, raw in self.reader.messages(connections=conns, start=begin_ns, stop=stop):
            yield conn.topic, int(t), bytes(raw)

    def by_stamp(self, topics: list[BagTopic], begin_ns: int, end_ns: int | None) -> list[tuple[str, int, bytes]]:
        """`messages`, each timed by its header stamp where it has one, in the order of
        `--by-stamp` (module doc): by time, then by the topic's place in `topics`, then log order."""
        rank = {t.name: i for i, t in enumerate(topics)}
        types = {t.name: t.msgtype for t in topics}
        timed = []
        for i, (topic, log_ns, data) in enumerate(self.messages(topics, begin_ns, end_ns)):
            header = getattr(self.reader.deserialize(data, types[topic]), "header", None)
            t = log_ns if header is None else header.stamp.sec * 10**9 + header.stamp.nanosec
            timed.append((t, rank[topic], i, topic, data))
        timed.sort(key=lambda m: m[:3])
        return [(topic, t, data) for t, _, _, topic, data in timed]

    def close(self) -> None:
        """Closes the bag's files."""
        self.reader.close()


@dataclass
class PlayOptions:
    """How the bag is played (the command line's options)."""

    rate: float = 1.0
    """Recorded seconds per wall second; 0 = as fast as possible."""
    clock_hz: float = 100.0
    """F: /clock ticks per recorded second."""
    topics: list[str] | None = None
    """Topics to play as the bag names them; None = the node's inputs."""
    every: bool = False
    """Play every topic of the bag."""
    start: float = 0.0
    """Recorded seconds skipped from the bag's first message."""
    duration: float | None = None
    """Recorded seconds played; None = to the last message."""
    loop: bool = False
    """Start over when done."""
    wait: float = 0.0
    """Longest wall wait for subscribers before playing (s)."""
    depth: int = VOLATILE_DEPTH
    """Least history depth of the volatile publishers and /clock."""
    by_stamp: bool = False
    """Time each message by its header stamp (module doc)."""


def window(bag: Bag, options: PlayOptions) -> tuple[int, int | None]:
    """(begin ns, end ns or None) of the recorded span to play."""
    if options.start < 0 or (options.duration is not None and options.duration < 0):
        raise PlayError("--start and --duration must not be negative")
    begin = bag.start_ns + int(round(options.start * 1e9))
    end = None if options.duration is None else begin + int(round(options.duration * 1e9))
    return begin, end


def _rclpy_type(msgtype: str):
    pkg, _, name = msgtype.split("/")
    try:
        module = __import__(f"{pkg}.msg", fromlist=[name])
        return getattr(module, name)
    except (ImportError, AttributeError) as err:
        raise PlayError(f"The message type {msgtype} is not installed for rclpy") from err


class Player:
    """Publishers of the chosen topics and /clock on `node`, fed by `schedule` (module doc)."""

    def __init__(self, node, bag: Bag, options: PlayOptions):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        self.node, self.bag, self.options = node, bag, options
        self.topics = bag.select(options.topics, options.every)
        self.begin_ns, self.end_ns = window(bag, options)
        self.hz = Fraction(options.clock_hz).limit_denominator(10**6)
        if self.hz <= 0:
            raise PlayError("--clock-hz must be positive")
        self.counts = {t.name: 0 for t in self.topics}
        self.clock_count = 0
        self.publishers = {}
        for t in self.topics:
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=max(t.depth, 1) if t.transient_local else max(t.depth, options.depth),
                reliability=ReliabilityPolicy.RELIABLE if t.reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=(
                    DurabilityPolicy.TRANSIENT_LOCAL if t.transient_local else DurabilityPolicy.VOLATILE
                ),
            )
            self.publishers[t.name] = node.create_publisher(_rclpy_type(t.msgtype), t.name, qos)
        clock_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=options.depth,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        self._clock_type = Clock
        self.clock_pub = node.create_publisher(Clock, "/clock", clock_qos)

    def wait_for_subscribers(self, timeout: float, stop: threading.Event) -> list[str]:
        """Waits up to `timeout` wall s for a subscriber on every topic; returns the unmatched."""
        pubs = [*self.publishers.values(), self.clock_pub]
        deadline = time.monotonic() + timeout
        missing = [p.topic_name for p in pubs if p.get_subscription_count() == 0]
        while missing and time.monotonic() < deadline and not stop.is_set():
            time.sleep(0.05)
            missing = [p.topic_name for p in pubs if p.get_subscription_count() == 0]
        if not missing and timeout > 0:
            stop.wait(SETTLE_S)
        return missing

    def _clock(self, t_ns: int) -> None:
        from builtin_interfaces.msg import Time

        self.clock_pub.publish(self._clock_type(clock=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)))
        self.clock_count += 1

    def play_once(self, stop: threading.Event, progress=None) -> bool:
        """One pass over the window; False when `stop` ended it early."""
        rate = self.options.rate
        wall0, first = time.monotonic(), None
        begin = self.begin_ns
        if self.options.by_stamp:
            messages = self.bag.by_stamp(self.topics, self.begin_ns, self.end_ns)
            if messages and self.options.start == 0:
                begin = min(begin, messages[0][1])
        else:
            messages = self.bag.messages(self.topics, self.begin_ns, self.end_ns)
        for tick in schedule(messages, begin, self.hz, self.end_ns):
            if stop.is_set():
                return False
            first = tick.clock_ns if first is None else first
            if rate > 0:
                delay = wall0 + (tick.clock_ns - first) * 1e-9 / rate - time.monotonic()
                if delay > 0 and stop.wait(delay):
                    return False
            self._clock(tick.clock_ns)
            last = None
            for topic, t, data in tick.messages:
                if self.options.by_stamp and last is not None and last[0] != topic and last[1] == t:
                    time.sleep(HEAD_START_S)
                self.publishers[topic].publish(data)
                self.counts[topic] += 1
                last = (topic, t)
            if progress is not None:
                progress(self, tick.clock_ns)
        return True

    def run(self, stop: threading.Event, progress=None) -> bool:
        """Plays the window (again and again with `loop`) until done or `stop`."""
        while True:
            if not self.play_once(stop, progress):
                return False
            if not self.options.loop:
                return True


class Progress:
    """One line on stderr: rewritten on a terminal at most 10 times a wall second, else a line
    every 10 recorded s."""

    def __init__(self, player: Player, stream=sys.stderr):
        self.stream, self.tty = stream, stream.isatty()
        self.total = sum(player.bag.topics[t.name].count for t in player.topics)
        self.span = ((player.end_ns or player.bag.end_ns) - player.begin_ns) * 1e-9
        self.begin = player.begin_ns
        self._wall = -math.inf
        self._rec = -math.inf
        self.wall0 = time.monotonic()

    def __call__(self, player: Player, clock_ns: int) -> None:
        t = (clock_ns - self.begin) * 1e-9
        now = time.monotonic()
        if self.tty and now - self._wall < 0.1:
            return
        if not self.tty and t - self._rec < 10.0:
            return
        self._wall, self._rec = now, t
        line = (
            f"recorded t {t:7.2f}/{self.span:.2f} s | messages {sum(player.counts.values())}/{self.total} "
            f"| clock {player.clock_count} | {now - self.wall0:6.1f} s wall"
        )
        self.stream.write(("\r" + line + "\033[K") if self.tty else line + "\n")
        self.stream.flush()

    def done(self, player: Player) -> None:
        self._wall = self._rec = -math.inf
        self(player, player.bag.end_ns if player.end_ns is None else player.end_ns)
        if self.tty:
            self.stream.write("\n")


def parse_arguments(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    """(the options, the ROS arguments from --ros-args on)."""
    ros_args: list[str] = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    parser = argparse.ArgumentParser(
        prog="python -m harness.play",
        description="Play a rosbag2 bag (MCAP or sqlite3) on ROS topics with /clock, at the "
        "recorded times scaled by --rate; each message's recorded bytes unchanged.",
        epilog="Order: at each clock tick t_k = k/F, /clock = t_k first, then every message with "
        "log time in (t_{k-1}, t_k], in log-time order. ROS arguments (remaps) go after --ros-args.",
    )
    parser.add_argument("bag", type=Path, help="rosbag2 directory")
    parser.add_argument(
        "--rate", type=float, default=1.0, help="recorded s per wall s; 0 = no pacing (%(default)s)"
    )
    parser.add_argument(
        "--clock-hz", type=float, default=100.0, help="/clock ticks per recorded s (%(default)s)"
    )
    parser.add_argument(
        "--topics",
        nargs="+",
        metavar="TOPIC",
        help="topics to play as the bag names them (default: its pose and detections)",
    )
    parser.add_argument("--all", dest="every", action="store_true", help="play every topic of the bag")
    parser.add_argument(
        "--start", type=float, default=0.0, help="recorded s skipped from the start (%(default)s)"
    )
    parser.add_argument("--duration", type=float, help="recorded s to play (default: to the end)")
    parser.add_argument("--loop", action="store_true", help="start over when done (the clock jumps back)")
    parser.add_argument(
        "--wait", type=float, default=0.0, help="wall s to wait for a subscriber on every topic (%(default)s)"
    )
    parser.add_argument(
        "--depth", type=int, default=VOLATILE_DEPTH, help="least depth of volatile publishers (%(default)s)"
    )
    parser.add_argument(
        "--by-stamp",
        action="store_true",
        help="time each message by its header stamp, not its log time (a recorder behind logs late), "
        "at one stamp in the order of the topics: as published, as probmap_replay replays them",
    )
    args = parser.parse_args(argv)
    if args.rate < 0 or args.clock_hz <= 0 or args.depth < 1:
        parser.error("--rate must be >= 0, --clock-hz > 0 and --depth >= 1")
    return args, ros_args


def main(argv=None) -> int:
    """`python -m harness.play BAG [options] [--ros-args ...]` (module doc)."""
    args, ros_args = parse_arguments(sys.argv[1:] if argv is None else argv)
    options = PlayOptions(
        rate=args.rate,
        clock_hz=args.clock_hz,
        topics=args.topics,
        every=args.every,
        start=args.start,
        duration=args.duration,
        loop=args.loop,
        wait=args.wait,
        depth=args.depth,
        by_stamp=args.by_stamp,
    )
    try:
        bag = Bag(args.bag)
        bag.select(options.topics, options.every)  # a bad topic fails before ROS starts
    except PlayError as err:
        print(f"[play] {err}", file=sys.stderr)
        return 2

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from .rosutil import spinning

    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    rclpy.init(args=["play", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("probmap_player")
    try:
        player = Player(node, bag, options)
        with spinning(node):
            missing = player.wait_for_subscribers(options.wait, stop) if options.wait > 0 else []
            if missing:
                print(
                    f"[play] no subscriber after {options.wait} s on {', '.join(missing)}; playing anyway",
                    file=sys.stderr,
                )
            progress = Progress(player)
            finished = player.run(stop, progress)
            progress.done(player)
    except PlayError as err:
        print(f"[play] {err}", file=sys.stderr)
        return 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        bag.close()
    counts = ", ".join(f"{t} {n}" for t, n in player.counts.items())
    state = "done" if finished else "interrupted"
    print(f"[play] {state}: /clock {player.clock_count}, {counts}", file=sys.stderr)
    return 0 if finished else 130


if __name__ == "__main__":
    sys.exit(main())
