"""The predicted maps (`prediction.horizons`, docs/INTERFACE.md "Predicted maps") over real DDS.

Test idea: start the real `probmap_node` on simulated time with `prediction.horizons` [0.5, 1.5]
(dt 0.5) and check what a planner relies on:
- the parameter services give `prediction.horizons` as a double array, as given;
- the graph shows `predicted/map_500ms` and `predicted/map_1500ms` (nav_msgs/OccupancyGrid) and
  their `_raw` twins (std_msgs/Float32MultiArray), offered reliable and transient local as
  `probability_map` is; without `publish.raw` no `_raw` topic;
- after the tick at T (an obstacle detected before it, so the beliefs move), the maps predicted
  for h are stamped T + h to the nanosecond, in the map frame, with the present map's geometry;
- with no scan between, the map predicted at T for h equals the map the node publishes at T + h:
  the raw arrays float for float, the grids cell for cell. The node publishes one
  `probability_map_raw` per tick and per scan and one predicted raw array per tick, each writer
  in order, so the arrays are matched by their rank.
"""

import numpy as np
from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import ParameterType
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from std_msgs.msg import Float32MultiArray

from conftest import wait_for
from integration.probe import MESSAGE_TIMEOUT, READY_TIMEOUT, Collector, reliable_qos, seconds, stamp

HORIZONS = {0.5: "predicted/map_500ms", 1.5: "predicted/map_1500ms"}
T0 = 100.0


def stamped(t: float):
    want = stamp(t)
    return lambda m: (m.header.stamp.sec, m.header.stamp.nanosec) == (want.sec, want.nanosec)


def wait_future(future, what):
    wait_for(future.done, MESSAGE_TIMEOUT, what)
    return future.result()


def wait_count(collector: Collector, n: int):
    wait_for(lambda: len(collector.messages()) >= n, MESSAGE_TIMEOUT, f"{n} messages on {collector.topic}")
    return collector.messages()


def test_predicted_topics_appear_with_their_types_and_qos(probmap, graph, ros_node):
    node = probmap("-p", "prediction.horizons:=[1.5, 0.5]", "-p", "publish.belief_grids:=false")
    expected = {}
    for name in HORIZONS.values():
        expected[node.topic(name)] = "nav_msgs/msg/OccupancyGrid"
        expected[node.topic(name + "_raw")] = "std_msgs/msg/Float32MultiArray"
    graph.wait_topics(expected)
    for topic in [*expected, node.topic("probability_map")]:
        infos = ros_node.get_publishers_info_by_topic(topic)
        assert len(infos) == 1, topic
        qos = infos[0].qos_profile
        assert qos.reliability == ReliabilityPolicy.RELIABLE, topic
        assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL, topic
    client = AsyncParameterClient(ros_node, node.fqn)
    assert client.wait_for_services(timeout_sec=READY_TIMEOUT)
    value = wait_future(client.get_parameters(["prediction.horizons"]), "get_parameters").values[0]
    assert value.type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert list(value.double_array_value) == [1.5, 0.5]
    # A late joiner gets the last predicted map (transient local), in the map frame.
    late = node.latched(OccupancyGrid, HORIZONS[0.5])
    grid = late.wait(lambda m: True, what="the latched predicted/map_500ms")
    assert grid.header.frame_id == "map"
    assert (grid.info.width, grid.info.height) == (60, 40)

    bare = probmap("-p", "prediction.horizons:=[0.5]", "-p", "publish.raw:=false")
    graph.wait_topics({bare.topic(HORIZONS[0.5]): "nav_msgs/msg/OccupancyGrid"})
    assert bare.topic(HORIZONS[0.5] + "_raw") not in graph.topics()


def test_the_map_predicted_at_t_for_h_is_the_map_published_at_t_plus_h(probmap, ros_node):
    node = probmap(
        "-p", "prediction.horizons:=[0.5, 1.5]", "-p", "publish.belief_grids:=false", sim=True
    )
    qos = reliable_qos(50)
    grids = {h: Collector(ros_node, OccupancyGrid, node.topic(n), qos) for h, n in HORIZONS.items()}
    raws = {h: Collector(ros_node, Float32MultiArray, node.topic(n + "_raw"), qos) for h, n in HORIZONS.items()}
    present = Collector(ros_node, OccupancyGrid, node.topic("probability_map"), qos)
    present_raw = Collector(ros_node, Float32MultiArray, node.topic("probability_map_raw"), qos)
    for c in [*grids.values(), *raws.values(), present, present_raw]:
        c.wait_matched()

    # T0: time starts (tick 1), an obstacle is detected (the scan's maps).
    node.send_pose(T0 - 0.1, 0.0, 0.0, 0.0)
    node.wait_counter("poses_received", 1)
    node.set_clock(T0)
    present.wait(stamped(T0), what="the first tick's map")
    node.send_scan(T0, [(5.5, 0.5, 0.0)])
    node.wait_association(T0)
    # The forecast of the first tick ends before the next tick starts one.
    grids[1.5].wait(stamped(T0 + 1.5), what="the first tick's map_1500ms")

    # The tick at T: its predicted maps.
    t = T0 + 0.5
    node.set_clock(t)
    predicted = {}
    for h in HORIZONS:
        grid = grids[h].wait(stamped(t + h), what=f"the map predicted at {t} for {h} s")
        raw = wait_count(raws[h], 2)[1]
        predicted[h] = (grid, np.array(raw.data, dtype=np.float32))
    # Ticks at T + 0.5, T + 1, T + 1.5, no scan: probability_map_raw ranks 3, 4, 5 (0 the first
    # tick, 1 the scan, 2 the tick at T).
    ticked = {}
    for k, at in enumerate([t + 0.5, t + 1.0, t + 1.5], start=3):
        node.set_clock(at)
        grid = present.wait(stamped(at), what=f"the map of the tick at {at}")
        raw = wait_count(present_raw, k + 1)[k]
        ticked[round(at - t, 3)] = (grid, np.array(raw.data, dtype=np.float32))

    at_t = np.array(wait_count(present_raw, 3)[2].data, dtype=np.float32)
    for h, (grid, raw) in predicted.items():
        map_grid, map_raw = ticked[h]
        assert seconds(grid.header.stamp) == seconds(map_grid.header.stamp)
        assert grid.header.frame_id == map_grid.header.frame_id == "map"
        assert grid.info == map_grid.info
        assert raw.shape == (2400,)
        np.testing.assert_array_equal(raw, map_raw, err_msg=f"h = {h}")
        assert list(grid.data) == list(map_grid.data), f"h = {h}"
        # The obstacle moves: the prediction is not the present map.
        assert not np.array_equal(raw, at_t), f"h = {h}"
    assert not np.array_equal(predicted[0.5][1], predicted[1.5][1])
    assert [(d.label, d.size) for d in wait_count(raws[0.5], 2)[1].layout.dim] == [("row", 40), ("col", 60)]
    assert node.alive()
