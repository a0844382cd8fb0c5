"""harness.closed_loop's wiring of one mission, without DDS: which processes each configuration
starts with which parameters, and how the simulator runs it.

Test idea: the comparison is only fair if the configurations differ in the map the planner
reads and nothing else. So: the blind route starts nothing and follows no plan; the three
planned configurations run the same planner (same speed and radius as the simulated vehicle)
and the same loop (scan before /clock, wait for the map, wait for the plan, until home); the
node of `predicted` gets `prediction.horizons` and its planner the same list, that of `present`
neither; the decay map gets the world's field and sensor and publishes after scans only. The
commands are read back from their `-p name:=value` arguments.
"""

import argparse
from pathlib import Path

import pytest

from harness.closed_loop import mission_commands, mission_options

HORIZONS = [0.5, 1.0, 1.5, 2.0, 3.0]


@pytest.fixture
def args(tmp_path, monkeypatch):
    # Stand-in executables: mission_commands only checks that they exist.
    for name in ("PROBMAP_NODE", "PROBMAP_PLANNER"):
        exe = tmp_path / name.lower()
        exe.write_text("")
        monkeypatch.setenv(name, str(exe))
    return argparse.Namespace(horizons=HORIZONS, decay_tau=0.25, decay_hit=0.4)


def params(cmd: list[str]) -> dict[str, str]:
    """The `-p name:=value` pairs of a command."""
    return dict(cmd[k + 1].split(":=", 1) for k in range(len(cmd) - 1) if cmd[k] == "-p")


def test_the_blind_route_starts_nothing_and_follows_no_plan(args):
    o = mission_options("blind", 7, 60.0, 10.0)
    assert mission_commands("blind", o, args) == {}
    assert (o.follow_plan, o.sync, o.sync_plan, o.until_done, o.rate) == (False, False, False, True, 0.0)
    assert o.world.seed == 7 and o.duration == 60.0


@pytest.mark.parametrize("config", ["present", "predicted", "decay"])
def test_the_planned_configurations_share_the_loop_and_the_planner(args, config):
    o = mission_options(config, 7, 60.0, 10.0)
    assert (o.follow_plan, o.sync, o.sync_plan, o.scan_before_clock, o.until_done) == (True,) * 5
    assert o.sync_association == (config != "decay"), "the decay map publishes no association"
    cmds = mission_commands(config, o, args)
    planner = params(cmds["probmap_planner"])
    assert planner["vehicle_speed"] == "8.0" and planner["vehicle_radius"] == "1.0"
    assert planner["horizons"] == ("[0.5, 1.0, 1.5, 2.0, 3.0]" if config == "predicted" else "[]")


def test_only_the_predicted_node_predicts(args):
    o = mission_options("predicted", 7, 60.0, 10.0)
    node = params(mission_commands("predicted", o, args)["probmap_node"])
    assert node["prediction.horizons"] == "[0.5, 1.0, 1.5, 2.0, 3.0]"
    assert node["use_sim_time"] == "true" and node["obstacle_count"] == "8"
    present = params(mission_commands("present", mission_options("present", 7, 60.0, 10.0), args)["probmap_node"])
    assert "prediction.horizons" not in present
    assert {k: v for k, v in node.items() if k != "prediction.horizons"} == present


def test_the_decay_map_sees_the_worlds_field_and_publishes_after_scans_only(args):
    o = mission_options("decay", 7, 60.0, 10.0)
    cmds = mission_commands("decay", o, args)
    assert set(cmds) == {"decay_map", "probmap_planner"}
    assert cmds["decay_map"][1:3] == ["-m", "harness.decay_map"]
    decay = params(cmds["decay_map"])
    w = o.world
    assert decay["publish.after_scans_only"] == "true" and decay["use_sim_time"] == "true"
    assert (decay["decay.tau"], decay["decay.hit"]) == ("0.25", "0.4")
    assert float(decay["field.origin_x"]) == w.origin_x and float(decay["field.length"]) == w.length
    assert float(decay["sensor.range"]) == w.sensor_range and float(decay["sensor.angle"]) == w.sensor_angle
    assert Path(cmds["probmap_planner"][0]).name == "probmap_planner"
