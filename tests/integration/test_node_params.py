"""The node's parameters from the command line, params files and remaps, and over the services.

Test idea: start the real binary the ways users do. A bad parameter (unknown name, wrong type,
out of range, a field the cells do not tile) stops it at once with a non-zero exit code and one
line naming the parameter; `--help` lists every parameter of docs/INTERFACE.md with its default.
A params file (`/**:` and node-name keys) with `-r __node:=other -r __ns:=/ns` and a topic
remap puts every topic under /ns with the file's values (as many belief topics as
`obstacle_count`, the map in the file's frame). The parameter services answer rclpy's
`AsyncParameterClient`: list shows every parameter, get returns the values the node runs with,
describe says read-only with the declared type, and a set is refused with a reason. The
`coarse.*` parameters (beyond docs/INTERFACE.md) are listed, got and described the same way, with the
values the command line gave.
`input_qos`, `publish.raw` and `publish.belief_grids` change what the graph shows.
"""

import subprocess

import pytest
from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import ReliabilityPolicy

from conftest import wait_for
from integration.probe import MESSAGE_TIMEOUT, READY_TIMEOUT

# Every parameter of docs/INTERFACE.md with its default.
INTERFACE_DEFAULTS = {
    "frame_id": "map",
    "base_frame": "base_link",
    "dt": 0.5,
    "field.length": 60.0,
    "field.width": 40.0,
    "field.origin_x": -30.0,
    "field.origin_y": -20.0,
    "resolution": 1.0,
    "heading_bins": 36,
    "obstacle_count": 8,
    "motion.model": "roboflag",
    "motion.speed": 5.0,
    "motion.switch_rate": 1.6,
    "motion.position_noise": 0.0,
    "motion.heading_noise": 0.0,
    "sensor.range": None,
    "sensor.angle": None,
    "sensor.sigma_xy": None,
    "sensor.sigma_theta": None,
    "sensor.detection_probability": None,
    "association.space": "xyt",
    "association.confirm_new_after": 1,
    "negative_information": True,
    "obstacle_radius": 0.0,
    "max_scan_age": 1.0,
    "input_qos": "best_effort",
    "use_sim_time": False,
    "publish.raw": True,
    "publish.belief_grids": True,
}

# The parameters beyond docs/INTERFACE.md (the estimator's coarse level) with their defaults.
COARSE_DEFAULTS = {
    "coarse.cell": 1.0,
    "coarse.heading_bins": 36,
    "coarse.spread": 2.0,
}


def run_binary(node_binary, *args, timeout=20.0):
    return subprocess.run(
        [str(node_binary), *args], capture_output=True, text=True, timeout=timeout
    )


def test_help_lists_every_parameter_with_its_default(node_binary):
    r = run_binary(node_binary, "--help")
    assert r.returncode == 0
    for name in {**INTERFACE_DEFAULTS, **COARSE_DEFAULTS}:
        assert name in r.stdout, name
    assert "probability map" in r.stdout


@pytest.mark.parametrize(
    "args, name",
    [
        (["-p", "obstacel_count:=3"], "obstacel_count"),  # unknown (a typo)
        (["-p", "dt:=fast"], "dt"),  # wrong type
        (["-p", "heading_bins:=36.5"], "heading_bins"),  # a double for an integer
        (["-p", "obstacle_count:=0"], "obstacle_count"),  # out of range
        (["-p", "sensor.detection_probability:=1.5"], "sensor.detection_probability"),
        (["-p", "dt:=.nan"], "dt"),  # not finite
        (["-p", "association.space:=xyz"], "association.space"),
        (["-p", "field.length:=60.5"], "field.length"),  # not tiled by 1 m cells
        (["-p", "coarse.cell:=-1.0"], "coarse.cell"),
        (["-p", "coarse.heading_bins:=3"], "coarse.heading_bins"),
        (["-p", "coarse.spread:=0.25"], "coarse.spread"),
    ],
)
def test_a_bad_parameter_exits_non_zero_with_one_line_naming_it(node_binary, args, name):
    r = run_binary(node_binary, "--ros-args", *args)
    assert r.returncode != 0
    lines = [line for line in (r.stdout + r.stderr).splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert name in lines[0], lines[0]


def test_a_bad_parameter_in_a_params_file_is_named(node_binary, tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("/**:\n  ros__parameters:\n    sensor:\n      rang: 10.0\n")
    r = run_binary(node_binary, "--ros-args", "--params-file", str(f))
    assert r.returncode != 0
    lines = [line for line in (r.stdout + r.stderr).splitlines() if line.strip()]
    assert len(lines) == 1 and "sensor.rang" in lines[0], lines


def wait_future(future, what):
    wait_for(future.done, MESSAGE_TIMEOUT, what)
    return future.result()


def test_params_file_and_renames_put_the_node_under_its_namespace(
    probmap, graph, ros_node, tmp_path
):
    common = tmp_path / "common.yaml"
    common.write_text(
        "/**:\n  ros__parameters:\n    obstacle_count: 3\n    frame_id: world\n    dt: 1\n"
    )
    own = tmp_path / "own.yaml"
    own.write_text("/ns/other:\n  ros__parameters:\n    dt: 0.25\n")
    node = probmap(
        "--params-file", str(common),
        "--params-file", str(own),
        "-r", "__node:=other",
        "-r", "__ns:=/ns",
        "-r", "detections:=/sensors/scan",
        namespace="/ns",
        node_name="other",
        ready=False,
    )
    graph.wait_topics(
        {
            "/ns/probability_map": "nav_msgs/msg/OccupancyGrid",
            "/ns/beliefs/obstacle_3": "nav_msgs/msg/OccupancyGrid",
            "/ns/pose": "geometry_msgs/msg/PoseStamped",
            "/sensors/scan": "geometry_msgs/msg/PoseArray",
        }
    )
    wait_for(lambda: "/ns/other" in graph.nodes(), READY_TIMEOUT, "node /ns/other in the graph")
    assert "/ns/beliefs/obstacle_4" not in graph.topics()

    def endpoints(infos):
        return [(i.node_namespace, i.node_name) for i in infos]

    me = ("/ns", "other")
    assert me in endpoints(ros_node.get_subscriptions_info_by_topic("/sensors/scan"))
    assert me not in endpoints(ros_node.get_subscriptions_info_by_topic("/ns/detections"))
    assert me not in endpoints(ros_node.get_publishers_info_by_topic("/probability_map"))

    grid = node.latched(OccupancyGrid, "probability_map").wait(lambda m: True)
    assert grid.header.frame_id == "world"

    client = AsyncParameterClient(ros_node, "/ns/other")
    assert client.wait_for_services(timeout_sec=READY_TIMEOUT)
    got = wait_future(client.get_parameters(["obstacle_count", "frame_id", "dt"]), "get_parameters")
    assert [v.integer_value for v in got.values[:1]] == [3]
    assert got.values[1].string_value == "world"
    # The later file wins; an integer given for a double is the double.
    assert got.values[2].type == ParameterType.PARAMETER_DOUBLE
    assert got.values[2].double_value == 0.25
    assert node.alive()


def test_the_parameter_services_answer_rclpy(probmap, ros_node):
    node = probmap()
    client = AsyncParameterClient(ros_node, node.fqn)
    assert client.wait_for_services(timeout_sec=READY_TIMEOUT)

    listed = wait_future(client.list_parameters(), "list_parameters").result
    assert set(INTERFACE_DEFAULTS) <= set(listed.names)
    assert {"field", "motion", "sensor", "association", "publish"} <= set(listed.prefixes)

    names = list(INTERFACE_DEFAULTS)
    values = wait_future(client.get_parameters(names), "get_parameters").values
    for name, value in zip(names, values):
        want = INTERFACE_DEFAULTS[name]
        got = {
            ParameterType.PARAMETER_BOOL: lambda: value.bool_value,
            ParameterType.PARAMETER_INTEGER: lambda: value.integer_value,
            ParameterType.PARAMETER_DOUBLE: lambda: value.double_value,
            ParameterType.PARAMETER_STRING: lambda: value.string_value,
        }[value.type]()
        if want is not None:
            assert got == want, name
            assert type(got) is type(want), name
    unknown = wait_future(client.get_parameters(["no_such_parameter"]), "get unknown").values
    assert unknown[0].type == ParameterType.PARAMETER_NOT_SET

    described = wait_future(client.describe_parameters(["dt", "obstacle_count"]), "describe")
    dt, count = described.descriptors
    assert dt.name == "dt" and dt.type == ParameterType.PARAMETER_DOUBLE and dt.read_only
    assert count.type == ParameterType.PARAMETER_INTEGER and count.integer_range

    result = wait_future(
        client.set_parameters([Parameter("dt", Parameter.Type.DOUBLE, 0.25)]), "set_parameters"
    ).results[0]
    assert not result.successful and "read-only" in result.reason
    again = wait_future(client.get_parameters(["dt"]), "get after set").values[0]
    assert again.double_value == 0.5
    assert node.alive()


def test_the_coarse_parameters_are_listed_got_and_described(probmap, ros_node):
    node = probmap("-p", "coarse.cell:=2", "-p", "coarse.heading_bins:=12")
    client = AsyncParameterClient(ros_node, node.fqn)
    assert client.wait_for_services(timeout_sec=READY_TIMEOUT)

    listed = wait_future(client.list_parameters(), "list_parameters").result
    assert set(COARSE_DEFAULTS) <= set(listed.names)
    assert "coarse" in listed.prefixes

    names = list(COARSE_DEFAULTS)
    cell, bins, spread = wait_future(client.get_parameters(names), "get_parameters").values
    # An integer given for a double is the double.
    assert cell.type == ParameterType.PARAMETER_DOUBLE and cell.double_value == 2.0
    assert bins.type == ParameterType.PARAMETER_INTEGER and bins.integer_value == 12
    assert spread.type == ParameterType.PARAMETER_DOUBLE
    assert spread.double_value == COARSE_DEFAULTS["coarse.spread"]

    described = wait_future(client.describe_parameters(names), "describe").descriptors
    assert [d.name for d in described] == names
    assert all(d.read_only and d.description for d in described)
    cell, bins, spread = described
    assert cell.type == ParameterType.PARAMETER_DOUBLE
    assert cell.floating_point_range[0].from_value == 0.0 and "(m)" in cell.description
    assert bins.type == ParameterType.PARAMETER_INTEGER
    assert bins.integer_range[0].from_value == 4
    assert spread.floating_point_range[0].from_value == 0.5
    assert "coarse cells" in spread.description

    result = wait_future(
        client.set_parameters([Parameter("coarse.cell", Parameter.Type.DOUBLE, 0.0)]),
        "set_parameters",
    ).results[0]
    assert not result.successful and "read-only" in result.reason
    assert node.alive()


def test_input_qos_reliable_subscribes_reliably(probmap, ros_node):
    node = probmap("-p", "input_qos:=reliable")
    for topic in ["pose", "detections"]:
        infos = ros_node.get_subscriptions_info_by_topic(node.topic(topic))
        assert [i.qos_profile.reliability for i in infos] == [ReliabilityPolicy.RELIABLE], topic


def test_publish_switches_turn_the_raw_and_belief_topics_off(probmap, graph):
    node = probmap("-p", "publish.raw:=false", "-p", "publish.belief_grids:=false")
    graph.wait_topics(
        {
            node.topic("probability_map"): "nav_msgs/msg/OccupancyGrid",
            node.topic("association"): "diagnostic_msgs/msg/DiagnosticArray",
            node.topic("obstacles"): "visualization_msgs/msg/MarkerArray",
        }
    )
    topics = graph.topics()
    for name in ["probability_map_raw", "beliefs_raw", "beliefs/obstacle_1"]:
        assert node.topic(name) not in topics, name
