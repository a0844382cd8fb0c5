"""`probmap_replay IN OUT`: the node's run over a recorded bag, offline, checked with rosbags.

Test idea: rosbags (independent of probmap's bag code) writes the node's inputs as a recorder
would (`/clock` every 0.05 s, the vehicle's pose at each, a scan of one moving obstacle every
0.5 s, at the model's speed); the replay runs the node's state machine on them and writes what it publishes. rosbags
must read OUT with nothing but the bag's own definitions: every output topic of
docs/INTERFACE.md with its type, one association status per detection ("new" then "matched"),
and a map per tick stamped k dt to the nanosecond plus one after each scan stamped with it. Two
replays write the same bytes; so do inputs logged in another order (a recorder behind on a fast
`/clock`) and, message for message, a `/clock` five times coarser. Each bad input (missing
topic, wrong type, truncated file, OUT existing, bad command line) is refused with its reason
and leaves nothing behind. With `prediction.horizons`, the predicted maps are written, one per
tick and horizon stamped T + h, and with no scan between they are the maps of the ticks at
T + h (issue 13's rule), every other topic unchanged. With `pose_source: tf`, the same run
published as a robot with TF does (no `/clock`; odom -> base_link on /tf between the pose
stamps, map -> odom and base_link -> camera on a late-logged /tf_static, scans in the camera
frame) puts each detection back where it was drawn in the map frame (hand-composed) and gives
the pose's decisions and maps. No DDS.
"""

from __future__ import annotations

import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from harness.roboflag import to_map_frame, to_vehicle_frame
from rust_side import ROOT

TS = get_typestore(Stores.ROS2_KILTED)
T = TS.types
REPLAY = Path(os.environ.get("PROBMAP_REPLAY", ROOT / "target/release/probmap_replay"))
PARAMS = ["--ros-args", "--params-file", str(ROOT / "config/roboflag.yaml")]
DT_NS = 500_000_000  # config/roboflag.yaml's dt
START_NS, END_NS = 1_000_000_000, 5_000_000_000
SCAN_NS = list(range(1_500_000_000, END_NS + 1, DT_NS))
OBSTACLES = 8


def time_msg(t_ns: int):
    return T["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def header(t_ns: int):
    return T["std_msgs/msg/Header"](stamp=time_msg(t_ns), frame_id="map")


def pose_msg(x: float, y: float, yaw: float = 0.0):
    P = T["geometry_msgs/msg/Pose"]
    q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    return P(position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=q)


def inputs(clock_step_ns: int = 50_000_000):
    """(log time, topic, message) in publication order: /clock, the pose, the scan."""
    out = []
    for t in range(START_NS, END_NS + 1, clock_step_ns):
        out.append((t, "/clock", T["rosgraph_msgs/msg/Clock"](clock=time_msg(t))))
        vehicle = T["geometry_msgs/msg/PoseStamped"](header=header(t), pose=pose_msg(-20.0, 0.0))
        out.append((t, "/pose", vehicle))
        if t in SCAN_NS:
            # At 5 m/s (the model's speed) on a circle of 2 m around (-13, 0), inside the cone,
            # heading along it.
            a = 2.5 * (t - SCAN_NS[0]) / 1e9
            seen = pose_msg(-13.0 + 2.0 * math.cos(a), 2.0 * math.sin(a), a + math.pi / 2)
            out.append((t, "/detections", T["geometry_msgs/msg/PoseArray"](header=header(t), poses=[seen])))
    return out


def write_bag(path: Path, messages, types: dict | None = None) -> Path:
    """Writes `messages` with rosbags; log times made strictly increasing in list order."""
    writer = Writer(path, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns, last = {}, 0
    for t, topic, msg in messages:
        msgtype = (types or {}).get(topic, msg.__msgtype__)
        if topic not in conns:
            conns[topic] = writer.add_connection(topic, msgtype, typestore=TS)
        last = max(t, last + 1)
        writer.write(conns[topic], last, TS.serialize_cdr(msg, msgtype))
    writer.close()
    return path


def replay(bag: Path, out: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(REPLAY), str(bag), str(out), *(args or PARAMS)], capture_output=True,
                          text=True, timeout=120)
    if check and proc.returncode != 0:
        pytest.fail(f"probmap_replay failed ({proc.returncode}):\n{proc.stderr}")
    return proc


def read_out(out: Path) -> dict[str, list]:
    """Topic -> [(log time, message)], rosbags decoding with the bag's own definitions."""
    got: dict[str, list] = {}
    with AnyReader([out]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, t, raw in reader.messages():
            got.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    got["types"] = types
    return got


def ns_of(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def raw_bytes(out: Path) -> dict[str, list[bytes]]:
    """Topic -> every message's CDR bytes, in order."""
    got: dict[str, list[bytes]] = {}
    with AnyReader([out]) as reader:
        for conn, _, raw in reader.messages():
            got.setdefault(conn.topic, []).append(bytes(raw))
    return got


@pytest.fixture(scope="module")
def input_bag(tmp_path_factory) -> Path:
    return write_bag(tmp_path_factory.mktemp("in") / "run", inputs())


def test_replay_writes_every_output_rosbags_reads(input_bag, tmp_path):
    proc = replay(input_bag, tmp_path / "out")
    assert f"{len(SCAN_NS)} scans applied" in proc.stderr, proc.stderr
    got = read_out(tmp_path / "out")
    expected = {
        "/probability_map": "nav_msgs/msg/OccupancyGrid",
        "/probability_map_raw": "std_msgs/msg/Float32MultiArray",
        "/beliefs_raw": "std_msgs/msg/Float32MultiArray",
        "/association": "diagnostic_msgs/msg/DiagnosticArray",
        "/obstacles": "visualization_msgs/msg/MarkerArray",
        **{f"/beliefs/obstacle_{i}": "nav_msgs/msg/OccupancyGrid" for i in range(1, OBSTACLES + 1)},
    }
    assert got["types"] == expected

    # One status per scan, its stamp the scan's: a new obstacle, then the same one each time.
    statuses = got["/association"]
    assert [ns_of(m.header.stamp) for _, m in statuses] == SCAN_NS
    decisions = [dict((kv.key, kv.value) for kv in m.status[0].values) for _, m in statuses]
    assert [d["decision"] for d in decisions] == ["new"] + ["matched"] * (len(SCAN_NS) - 1)
    assert {d["obstacle"] for d in decisions} == {"1"}

    # A map per tick k dt, from the first /clock on, and one after each scan (scans fall on
    # ticks here, so each tick instant has two maps from the second scan on, or one).
    maps = got["/probability_map"]
    ticks = list(range(START_NS, END_NS + 1, DT_NS))
    assert sorted(ns_of(m.header.stamp) for _, m in maps) == sorted(ticks + SCAN_NS)
    # Logged at the ROS time of publication, which is the /clock that ran the tick.
    assert all(t == ns_of(m.header.stamp) for t, m in maps)
    raw = got["/probability_map_raw"]
    assert len(raw) == len(maps)
    last = np.array(raw[-1][1].data)
    assert last.shape == (60 * 40,) and np.all((last >= 0) & (last <= 1)) and last.max() > 0.05
    beliefs = got["/beliefs_raw"][-1][1]
    assert [d.size for d in beliefs.layout.dim] == [OBSTACLES, 40, 60]


def test_two_replays_write_the_same_bytes(input_bag, tmp_path):
    for run in ("a", "b"):
        (tmp_path / run).mkdir()
        replay(input_bag, tmp_path / run / "out")
    for name in ("out_0.mcap", "metadata.yaml"):
        assert (tmp_path / "a/out" / name).read_bytes() == (tmp_path / "b/out" / name).read_bytes(), name


def test_the_order_a_recorder_logged_in_does_not_change_the_output(input_bag, tmp_path):
    # A recorder behind on /clock: each scan logged before the three /clock and poses before it.
    late = inputs()
    for i, (t, topic, msg) in enumerate(late):
        if topic == "/detections":
            late.insert(i - 6, late.pop(i))
    lagging = write_bag(tmp_path / "lagging", late)
    (tmp_path / "a").mkdir()
    replay(input_bag, tmp_path / "a/out")
    replay(lagging, tmp_path / "out")
    assert (tmp_path / "a/out/out_0.mcap").read_bytes() == (tmp_path / "out/out_0.mcap").read_bytes()


def test_a_coarser_clock_gives_the_same_messages(input_bag, tmp_path):
    coarse = write_bag(tmp_path / "coarse", inputs(clock_step_ns=250_000_000))
    replay(input_bag, tmp_path / "fine_out")
    replay(coarse, tmp_path / "coarse_out")
    fine, coarse = raw_bytes(tmp_path / "fine_out"), raw_bytes(tmp_path / "coarse_out")
    assert fine.keys() == coarse.keys()
    for topic in fine:
        assert fine[topic] == coarse[topic], topic


def test_namespace_and_remaps_apply_to_inputs_and_outputs(tmp_path):
    renamed = {"/clock": "/clock", "/pose": "/robot/pose", "/detections": "/r1/detections"}
    bag = write_bag(tmp_path / "in", [(t, renamed[topic], m) for t, topic, m in inputs()])
    replay(bag, tmp_path / "out.mcap", *PARAMS, "-r", "__ns:=/r1", "-r", "pose:=/robot/pose")
    got = read_out(tmp_path / "out.mcap")
    assert "/r1/probability_map" in got["types"] and "/r1/association" in got["types"]
    assert len(got["/r1/association"]) == len(SCAN_NS)


def refused(proc, code: int, why: str, out: Path):
    assert proc.returncode == code, proc.stderr
    assert why in proc.stderr, proc.stderr
    assert not out.exists()
    assert not list(out.parent.glob(f".{out.name}*")), "a temporary file stayed"


def test_a_missing_input_topic_is_refused_naming_it(tmp_path):
    bag = write_bag(tmp_path / "in", [m for m in inputs() if m[1] != "/detections"])
    out = tmp_path / "out"
    refused(replay(bag, out, check=False), 1, "Topic /detections is not in bag", out)


def test_an_input_of_the_wrong_type_is_refused(tmp_path):
    wrong = [(t, topic, m) for t, topic, m in inputs() if topic != "/pose"]
    wrong += [(t, "/pose", T["geometry_msgs/msg/PoseArray"](header=header(t), poses=[])) for t, *_ in wrong[:1]]
    bag = write_bag(tmp_path / "in", sorted(wrong, key=lambda m: m[0]))
    out = tmp_path / "out"
    proc = replay(bag, out, check=False)
    refused(proc, 1, "has type geometry_msgs/msg/PoseArray, expected geometry_msgs/msg/PoseStamped", out)


def test_a_truncated_bag_is_refused_and_nothing_written(input_bag, tmp_path):
    mcap = next(input_bag.glob("*.mcap"))
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    out = tmp_path / "out"
    refused(replay(cut, out, check=False), 1, "is truncated", out)


def test_an_existing_output_is_not_overwritten(input_bag, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    proc = replay(input_bag, out, check=False)
    assert proc.returncode == 1 and "exists already" in proc.stderr, proc.stderr
    assert list(out.iterdir()) == []


def test_a_bad_command_line_exits_2(input_bag, tmp_path):
    proc = subprocess.run([str(REPLAY), str(input_bag)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "usage: probmap_replay IN OUT" in proc.stderr
    out = tmp_path / "out"
    refused(replay(input_bag, out, "--ros-args", "-p", "dt:=-1.0", check=False), 2, "dt", out)
    help_ = subprocess.run([str(REPLAY), "--help"], capture_output=True, text=True, timeout=60)
    assert help_.returncode == 0 and "usage: probmap_replay" in help_.stdout


def test_a_bag_without_clock_is_timed_by_its_stamps(tmp_path):
    bag = write_bag(tmp_path / "in", [m for m in inputs() if m[1] != "/clock"])
    proc = replay(bag, tmp_path / "out")
    assert f"{len(SCAN_NS)} scans applied" in proc.stderr, proc.stderr
    got = read_out(tmp_path / "out")
    ticks = list(range(START_NS, END_NS + 1, DT_NS))
    assert sorted(ns_of(m.header.stamp) for _, m in got["/probability_map"]) == sorted(ticks + SCAN_NS)


def test_odometry_is_the_pose_with_pose_source_odometry(tmp_path):
    def as_odometry(t, msg):
        cov = np.zeros(36)
        pose = T["geometry_msgs/msg/PoseWithCovariance"](pose=msg.pose, covariance=cov)
        zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        twist = T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=cov
        )
        odom = T["nav_msgs/msg/Odometry"](header=msg.header, child_frame_id="base_link", pose=pose, twist=twist)
        return (t, "/odom", odom)

    bag = write_bag(tmp_path / "in", [as_odometry(t, m) if topic == "/pose" else (t, topic, m)
                                      for t, topic, m in inputs()])
    refused(replay(bag, tmp_path / "out", check=False), 1, "Topic /pose is not in bag", tmp_path / "out")
    proc = replay(bag, tmp_path / "out", *PARAMS, "-p", "pose_source:=odometry")
    assert f"{len(SCAN_NS)} scans applied" in proc.stderr, proc.stderr
    with_pose = tmp_path / "with_pose"
    replay(write_bag(tmp_path / "in_pose", inputs()), with_pose)
    assert raw_bytes(tmp_path / "out") == raw_bytes(with_pose)


def test_predicted_maps_are_written_and_are_the_maps_of_the_later_ticks(tmp_path):
    # Scans until 3 s only: from the tick at 3.5 s on nothing but prediction changes the beliefs,
    # so the map predicted at T for h is the map the tick at T + h publishes (issue 13's rule).
    last_scan = 3_000_000_000
    bag = write_bag(tmp_path / "in", [m for m in inputs() if m[1] != "/detections" or m[0] <= last_scan])
    replay(bag, tmp_path / "plain")
    replay(bag, tmp_path / "out", *PARAMS, "-p", "prediction.horizons:=[0.5, 1.0]")
    got = read_out(tmp_path / "out")
    for name in ("/predicted/map_500ms", "/predicted/map_1000ms"):
        assert got["types"][name] == "nav_msgs/msg/OccupancyGrid"
        assert got["types"][name + "_raw"] == "std_msgs/msg/Float32MultiArray"
    # Every other topic as without the horizons, byte for byte.
    with_horizons, plain = raw_bytes(tmp_path / "out"), raw_bytes(tmp_path / "plain")
    assert {t: m for t, m in with_horizons.items() if not t.startswith("/predicted/")} == plain

    ticks = list(range(START_NS, END_NS + 1, DT_NS))
    tick_map = {}  # the first map stamped t: the tick's (a scan's map comes after it)
    for (_, grid), (_, raw) in zip(got["/probability_map"], got["/probability_map_raw"]):
        tick_map.setdefault(ns_of(grid.header.stamp), (grid, np.array(raw.data)))
    for h_ns, name in ((DT_NS, "/predicted/map_500ms"), (2 * DT_NS, "/predicted/map_1000ms")):
        grids, raws = got[name], got[name + "_raw"]
        # One per tick, stamped T + h, logged at T (published right after the tick's maps).
        assert [ns_of(g.header.stamp) for _, g in grids] == [t + h_ns for t in ticks]
        assert [t for t, _ in grids] == ticks
        assert len(raws) == len(grids)
        for (t, grid), (_, raw) in zip(grids, raws):
            if t < last_scan + DT_NS or t + h_ns > END_NS:
                continue
            later_grid, later_raw = tick_map[t + h_ns]
            assert np.array_equal(np.array(raw.data), later_raw), (name, t)
            assert np.array_equal(grid.data, later_grid.data) and grid.info == later_grid.info
    # With an obstacle tracked the horizons differ from the present map and from each other.
    t = ticks.index(last_scan + DT_NS)
    present = tick_map[ticks[t]][1]
    half, one = (np.array(got[n + "_raw"][t][1].data) for n in ("/predicted/map_500ms", "/predicted/map_1000ms"))
    assert not np.array_equal(half, present) and not np.array_equal(one, half)


def moving_inputs():
    """inputs() with the vehicle moving: x = -20 + 0.2 (t - 1), yaw = 0.02 (t - 1), both linear
    in t (so that TF's interpolation between two samples is exact up to rounding)."""
    out = []
    for t, topic, msg in inputs():
        if topic == "/pose":
            msg = T["geometry_msgs/msg/PoseStamped"](header=header(t), pose=pose_msg(*vehicle_at(t)))
        out.append((t, topic, msg))
    return out


def vehicle_at(t_ns: int) -> tuple[float, float, float]:
    s = (t_ns - START_NS) / 1e9
    return -20.0 + 0.2 * s, 0.0, 0.02 * s


MAP_FROM_ODOM = (10.0, -5.0, 0.3)
"""/tf_static map -> odom: x, y, yaw."""
BASE_FROM_CAMERA = (0.5, 0.25, math.pi / 2)
"""/tf_static base_link -> camera: the camera 0.5 m ahead, 0.25 m left, looking left."""


def transform_msg(t_ns: int, parent: str, child: str, pose):
    x, y, yaw = pose
    tf = T["geometry_msgs/msg/Transform"](
        translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0),
        rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
    )
    h = T["std_msgs/msg/Header"](stamp=time_msg(t_ns), frame_id=parent)
    return T["geometry_msgs/msg/TransformStamped"](header=h, child_frame_id=child, transform=tf)


def tf_inputs():
    """moving_inputs() as a robot with TF publishes them, without /clock: odom -> base_link on
    /tf every 50 ms half-way between the pose stamps (so each scan's pose is interpolated
    between two), map -> odom and base_link -> camera on /tf_static (logged last, as by a
    recorder that joined late), the scans in the camera frame, each logged after the /tf
    sample following its stamp (a detector's latency)."""
    out = []
    for t in range(START_NS + 25_000_000, END_NS + 50_000_000, 50_000_000):
        odom = to_vehicle_frame(vehicle_at(t), MAP_FROM_ODOM)[0]
        msg = T["tf2_msgs/msg/TFMessage"](transforms=[transform_msg(t, "odom", "base_link", odom)])
        out.append((t, "/tf", msg))
    for t, topic, msg in inputs():
        if topic != "/detections":
            continue
        p = msg.poses[0]
        point = (p.position.x, p.position.y, 0.0)
        camera = to_vehicle_frame(point, to_map_frame(BASE_FROM_CAMERA, vehicle_at(t))[0])[0]
        seen = pose_msg(camera[0], camera[1], 2 * math.atan2(p.orientation.z, p.orientation.w) + camera[2])
        h = T["std_msgs/msg/Header"](stamp=time_msg(t), frame_id="camera")
        out.append((t + 30_000_000, "/detections", T["geometry_msgs/msg/PoseArray"](header=h, poses=[seen])))
    static = T["tf2_msgs/msg/TFMessage"](transforms=[
        transform_msg(0, "map", "odom", MAP_FROM_ODOM),
        transform_msg(0, "base_link", "camera", BASE_FROM_CAMERA),
    ])
    out.sort(key=lambda m: m[0])
    out.append((END_NS + 100_000_000, "/tf_static", static))
    return out


def test_pose_source_tf_reads_tf_and_tf_static_and_maps_as_the_pose_would(tmp_path):
    bag = write_bag(tmp_path / "tf_in", tf_inputs())
    refused(replay(bag, tmp_path / "out", check=False), 1, "Topic /pose is not in bag", tmp_path / "out")
    proc = replay(bag, tmp_path / "out", *PARAMS, "-p", "pose_source:=tf")
    assert f"{len(SCAN_NS)} scans applied, 0 rejected" in proc.stderr, proc.stderr
    by_pose = tmp_path / "by_pose"
    replay(write_bag(tmp_path / "pose_in", [m for m in moving_inputs() if m[1] != "/clock"]), by_pose)
    tf_run, pose_run = read_out(tmp_path / "out"), read_out(by_pose)

    # Each detection back in the map frame where inputs() put it: camera -> base_link (static)
    # -> odom (interpolated at the scan stamp) -> map (static), by hand in inputs().
    statuses = [dict((kv.key, kv.value) for kv in m.status[0].values) for _, m in tf_run["/association"]]
    truth = [m.poses[0].position for t, topic, m in inputs() if topic == "/detections"]
    assert len(statuses) == len(truth)
    for s, p in zip(statuses, truth):
        assert float(s["x"]) == pytest.approx(p.x, abs=1e-8) and float(s["y"]) == pytest.approx(p.y, abs=1e-8)
    # The same decisions and maps as from the pose at the scan stamps (the vehicle's cone too),
    # up to the rounding of the transforms' products.
    pose_statuses = [dict((kv.key, kv.value) for kv in m.status[0].values) for _, m in pose_run["/association"]]
    assert [s["decision"] for s in statuses] == [s["decision"] for s in pose_statuses]
    for s, q in zip(statuses, pose_statuses):
        assert float(s["p_error"]) == pytest.approx(float(q["p_error"]), rel=1e-6, abs=1e-12)
    assert [ns_of(m.header.stamp) for _, m in tf_run["/probability_map"]] == [
        ns_of(m.header.stamp) for _, m in pose_run["/probability_map"]
    ]
    for (_, a), (_, b) in zip(tf_run["/probability_map_raw"], pose_run["/probability_map_raw"]):
        assert np.allclose(np.array(a.data), np.array(b.data), rtol=1e-5, atol=1e-9)
