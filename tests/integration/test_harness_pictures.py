"""Pictures and scorecard from a bag recorded over DDS, with the Python stand-in as the node.

Test idea: the stand-in node (harness.standin_node, a toy estimator, not the paper's filter)
answers the simulator over real DDS while the recorder writes the bag; with the simulator
waiting for each answer, the run is deterministic, so its scorecard must equal, number for
number, the scorecard of the same seed written offline by `write_toy_run` (nothing lost or
altered between the node's publishers and the bag). Every picture must then render from the
recorded bag: real PNGs of the expected size, showing the situations asked for (and no plan:
the bag holds none).
"""

import matplotlib.image
import pytest

DURATION = 30.0


@pytest.fixture(scope="module")
def standin_bag(tmp_path_factory, rclpy_context):
    from harness.demo import NodeProcess, node_command, node_parameters, ros_arguments
    from harness.sim_node import SimOptions
    from harness.testing import record_mission

    out = tmp_path_factory.mktemp("standin")
    options = SimOptions(duration=DURATION, rate=0.0, sync=True, sync_timeout=5.0)
    node = NodeProcess(
        node_command("standin") + ["--ros-args", *ros_arguments(node_parameters(options.world))],
        out / "standin.log",
    )
    try:
        sim = record_mission(out / "bag", options)
    finally:
        node.stop()
    assert sim.sync_timeouts == 0
    return out / "bag"


def test_recorded_run_scores_as_the_offline_one(standin_bag, tmp_path):
    from harness.roboflag import WorldConfig
    from harness.scorecard import write_scorecard
    from harness.testing import write_toy_run

    write_toy_run(tmp_path / "offline", WorldConfig(), DURATION)
    online = write_scorecard(standin_bag)
    offline = write_scorecard(tmp_path / "offline")
    online.pop("bag"), offline.pop("bag")
    assert online["counts"]["scans"] == int(DURATION / 0.5) + 1
    assert online["counts"]["decisions"]
    assert online == offline


def test_pictures_render_from_the_recorded_bag(standin_bag, tmp_path):
    from harness.bag import load_run
    from harness.pictures import figure3_cases, render_all

    run = load_run(standin_bag)
    made = render_all(run, tmp_path)
    assert set(made) == {"figure1", "figure3_new_1", "figure3_new_2", "figure3_matched", "mission_strip"}
    for name, path in made.items():
        image = matplotlib.image.imread(path)
        assert image.shape[0] > 300 and image.shape[1] > 800, name
        assert image.std() > 0.05, f"{name} is not blank"
    from integration.test_harness_demo_planner import magenta_pixels

    assert magenta_pixels(made["mission_strip"]) == 0, "no plan in the bag, none drawn"
    cases = figure3_cases(run)
    assert cases["new_1"].decision == "new" and cases["new_1"].detected_before == 1
    assert cases["new_2"].decision == "new" and cases["new_2"].detected_before == 2
    assert cases["matched"].decision == "matched"


def test_pictures_cli_on_a_sqlite3_bag(tmp_path):
    import subprocess
    import sys

    from harness.roboflag import WorldConfig
    from harness.testing import write_toy_run

    write_toy_run(tmp_path / "bag", WorldConfig(seed=4), 10.0, storage="sqlite3")
    done = subprocess.run(
        [sys.executable, "-m", "harness.pictures", str(tmp_path / "bag"), str(tmp_path / "png")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "png" / "mission_strip.png").stat().st_size > 10_000
