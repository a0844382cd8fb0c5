"""Fixtures of the node's integration tests (helpers in probe.py).

`probmap(...)` starts the real binary (through `start_probmap` of tests/conftest.py) in a
namespace of its own, so that tests never see each other's topics, and returns a ready `Probe`.
"""

import uuid

import pytest

from integration.probe import READY_TIMEOUT, Probe
from conftest import wait_for


@pytest.fixture
def probmap(start_probmap, ros_node):
    """probmap(*ros_args, sim=False, namespace=None, node_name='probmap', ready=True) -> Probe.

    Starts the node in a fresh namespace (unless one is given) and, with `ready`, waits until it
    is discovered and matched. With `sim`, `use_sim_time` is set: the test must publish /clock.
    """

    def start(*ros_args, sim=False, namespace=None, node_name="probmap", ready=True):
        ns = namespace or f"/t{uuid.uuid4().hex[:10]}"
        args = list(ros_args)
        if namespace is None:
            args += ["-r", f"__ns:={ns}"]
        if sim:
            args += ["-p", "use_sim_time:=true"]
        proc = start_probmap(*args)
        probe = Probe(ros_node, proc, ns, node_name)
        if ready:
            probe.wait_ready(sim=sim)
        return probe

    return start


@pytest.fixture
def graph(ros_node):
    """Waits on the ROS graph as rclpy sees it."""

    class Graph:
        def topics(self) -> dict:
            return {name: types for name, types in ros_node.get_topic_names_and_types()}

        def wait_topics(self, expected: dict, timeout: float = READY_TIMEOUT):
            def check():
                t = self.topics()
                return all(name in t and t[name] == [ty] for name, ty in expected.items())

            wait_for(check, timeout, f"topics {sorted(expected)} with their types")

        def nodes(self) -> list:
            return [
                f"{ns.rstrip('/')}/{name}" for name, ns in ros_node.get_node_names_and_namespaces()
            ]

    return Graph()
