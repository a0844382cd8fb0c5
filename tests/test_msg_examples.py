"""The ready messages of msg_examples/ load into the real rclpy types, and we decode rclpy's bytes.

Test idea: a user pastes these files into `ros2 topic pub`, which fills the rclpy message with
`rosidl_runtime_py.set_message_fields` (not among the PyPI wheels, so a small setter below does
the same: convert each value to the field's type, recurse into messages, `now` for a stamp).
Each file must load without error into its declared type, with the values the file says (the
comments promise a pose in the default cone, a vehicle-frame scan, an empty scan). Then rclpy's
own serialiser writes the message and the Rust side decodes the bytes with our structs and
checks every field against the YAML file (`decode_rclpy_msg_examples` in tests/cdr_roundtrip.rs).
"""

import importlib
import math
from pathlib import Path

import pytest
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.serialization import serialize_message

from rust_side import ROOT, run_rust_test

EXAMPLES = ROOT / "msg_examples"
TYPES = {
    "pose": PoseStamped,
    "scan_one": PoseArray,
    "scan_empty": PoseArray,
    "scan_vehicle_frame": PoseArray,
}
# The stand-in for `now`: a fixed stamp, so that the Rust side knows what to expect.
NOW = Time(sec=1_700_000_123, nanosec=456_000_789)


def element_class(msg, field: str):
    """The message class of the elements of sequence field `field` of `msg`."""
    slot = msg.SLOT_TYPES[list(msg.get_fields_and_field_types()).index(field)]
    elem = slot.value_type
    module = importlib.import_module(".".join(elem.namespaces))
    return getattr(module, elem.name)


def set_fields(msg, values: dict):
    """Fills `msg` from a YAML mapping as ros2 topic pub does; unknown fields raise."""
    fields = msg.get_fields_and_field_types()
    for name, value in values.items():
        if name not in fields:
            raise AttributeError(f"{type(msg).__name__} has no field {name}")
        current = getattr(msg, name)
        if isinstance(current, Time) and value == "now":
            setattr(msg, name, Time(sec=NOW.sec, nanosec=NOW.nanosec))
        elif isinstance(value, dict):
            set_fields(current, value)
        elif isinstance(value, list):
            cls = element_class(msg, name)
            items = []
            for item in value:
                elem = cls()
                set_fields(elem, item)
                items.append(elem)
            setattr(msg, name, items)
        else:
            setattr(msg, name, type(current)(value))


def load(stem: str):
    msg = TYPES[stem]()
    set_fields(msg, yaml.safe_load((EXAMPLES / f"{stem}.yaml").read_text()))
    return msg


def yaw(q) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def test_every_example_is_listed_in_the_readme():
    readme = (EXAMPLES / "README.md").read_text()
    files = sorted(p.stem for p in EXAMPLES.glob("*.yaml"))
    assert files == sorted(TYPES)
    for stem in files:
        assert f"`{stem}.yaml`" in readme and TYPES[stem].__name__ in readme


def test_pose_is_the_vehicle_at_minus2_1_heading_0_3():
    msg = load("pose")
    assert msg.header.frame_id == "map" and msg.header.stamp == NOW
    assert (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z) == (-2.0, 1.0, 0.0)
    q = msg.pose.orientation
    assert math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0, abs_tol=1e-15)
    assert math.isclose(yaw(q), 0.3, abs_tol=1e-15)


def test_scan_one_is_inside_the_default_cone_of_the_pose():
    scan, vehicle = load("scan_one"), load("pose")
    assert scan.header.frame_id == "map" and len(scan.poses) == 1
    det = scan.poses[0]
    assert (det.position.x, det.position.y) == (5.0, 3.0)
    assert math.isclose(yaw(det.orientation), 0.5, abs_tol=1e-15)
    dx, dy = det.position.x - vehicle.pose.position.x, det.position.y - vehicle.pose.position.y
    bearing = math.atan2(dy, dx) - yaw(vehicle.pose.orientation)
    # Default cone: range 10 m, full aperture pi/3 (ros::params).
    assert math.hypot(dx, dy) < 10.0 and abs(bearing) < math.pi / 6


def test_scan_empty_has_no_poses():
    scan = load("scan_empty")
    assert scan.header.frame_id == "map" and scan.poses == []


def test_scan_vehicle_frame_is_ahead_of_the_vehicle():
    scan = load("scan_vehicle_frame")
    assert scan.header.frame_id == "base_link" and len(scan.poses) == 1
    det = scan.poses[0]
    assert (det.position.x, det.position.y) == (4.0, 1.0)
    assert math.isclose(yaw(det.orientation), -0.3, abs_tol=1e-15)
    assert math.hypot(4.0, 1.0) < 10.0 and abs(math.atan2(1.0, 4.0)) < math.pi / 6


def test_setter_refuses_a_misspelt_field():
    with pytest.raises(AttributeError, match="posse"):
        set_fields(PoseArray(), {"posse": []})


def test_rust_decodes_rclpy_bytes_of_every_example(tmp_path):
    for stem in TYPES:
        (tmp_path / f"{stem}.cdr").write_bytes(serialize_message(load(stem)))
        (tmp_path / f"{stem}.stamp").write_text(f"{NOW.sec} {NOW.nanosec}\n")
    run_rust_test(["--test", "cdr_roundtrip"], "decode_rclpy_msg_examples",
                  {"PROBMAP_MSG_DIR": str(tmp_path)})
