"""Shared pytest fixtures: the probmap binary, an rclpy node spinning in the background.

Every test here talks real DDS. `./run.sh test` runs pytest inside a fresh network namespace
with only loopback and its own ROS_DOMAIN_ID; the first fixture refuses to run anywhere else so
that no test traffic can leave the machine.
"""

import os
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _only_loopback() -> bool:
    # Asks this process's network namespace (/sys/class/net would show the host's links).
    return sorted(name for _, name in socket.if_nameindex()) == ["lo"]


@pytest.fixture(scope="session", autouse=True)
def isolated_network():
    if not _only_loopback():
        pytest.exit("DDS tests must run in a loopback-only network namespace: use ./run.sh test", 2)
    assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
    assert os.environ.get("ROS_DOMAIN_ID")


@pytest.fixture(scope="session")
def node_binary() -> Path:
    path = Path(os.environ.get("PROBMAP_NODE", ROOT / "target/release/probmap_node"))
    if not path.exists():
        pytest.fail(f"{path} not built: run ./run.sh test (it builds it)")
    return path


class ProbmapProcess:
    """The node binary as a child process, its output captured, stopped with SIGINT."""

    def __init__(self, binary: Path, ros_args: list[str], log_path: Path):
        self.log_path = log_path
        self._log = open(log_path, "w")
        self.proc = subprocess.Popen(
            [str(binary), "--ros-args", *ros_args],
            stdout=self._log,
            stderr=subprocess.STDOUT,
        )

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, sig=signal.SIGINT, timeout=10.0) -> int:
        if self.alive():
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout=timeout)
        finally:
            if self.alive():
                self.proc.kill()
            self._log.close()

    def output(self) -> str:
        self._log.flush()
        return self.log_path.read_text()


@pytest.fixture
def start_probmap(node_binary, tmp_path):
    """start_probmap("-p", "dt:=0.5", ...) starts the node; all are stopped at teardown."""
    started: list[ProbmapProcess] = []

    def start(*ros_args: str) -> ProbmapProcess:
        proc = ProbmapProcess(node_binary, list(ros_args), tmp_path / f"probmap_{len(started)}.log")
        started.append(proc)
        return proc

    yield start
    for proc in started:
        proc.stop()


@pytest.fixture(scope="session")
def rclpy_context():
    import rclpy

    rclpy.init()
    yield
    rclpy.shutdown()


@pytest.fixture
def ros_node(rclpy_context):
    """An rclpy node spun by a background executor for the length of one test."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    node = rclpy.create_node(f"probmap_test_{os.getpid()}_{time.monotonic_ns() % 100000}")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    yield node
    stop.set()
    thread.join(timeout=2)
    executor.remove_node(node)
    node.destroy_node()


def wait_for(predicate, timeout: float, what: str, period: float = 0.05):
    """Polls predicate until true; fails the test naming `what` after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(period)
    pytest.fail(f"timed out after {timeout} s waiting for {what}")
