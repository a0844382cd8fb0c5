"""Our params-file parser and rclpy's read config/*.yaml to the same parameters.

Test idea: a params file is only portable if ROS's own loader reads it as we do. rclpy's
`parameter_dict_from_yaml_file` (PyYAML underneath, flattening nested keys with dots) gives the
reference; the Rust side (`ros::params` tests, `dump_config_files`) writes what our parser read
from the same files, name, type and value per line. Both must list the same names with the same
types and values, and the Rust side must accept every value (its own unit tests check that).
"""

import json
import math
from pathlib import Path

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import parameter_dict_from_yaml_file, parameter_value_to_python

from rust_side import ROOT, run_rust_test

FILES = ["roboflag.yaml", "indoor.yaml"]
TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: "bool",
    ParameterType.PARAMETER_INTEGER: "integer",
    ParameterType.PARAMETER_DOUBLE: "double",
    ParameterType.PARAMETER_STRING: "string",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "double array",
    ParameterType.PARAMETER_STRING_ARRAY: "string array",
}
# YAML gives an empty list no element type: rclpy types it a bool array, our parser takes the
# declared one (`Spec::empty_array` in src/ros/params/declare.rs).
ARRAY_TYPES = {
    ParameterType.PARAMETER_BOOL_ARRAY,
    ParameterType.PARAMETER_INTEGER_ARRAY,
    ParameterType.PARAMETER_DOUBLE_ARRAY,
    ParameterType.PARAMETER_STRING_ARRAY,
}


@pytest.fixture(scope="module")
def ours(tmp_path_factory) -> dict[str, dict[str, tuple[str, str]]]:
    out = tmp_path_factory.mktemp("params")
    run_rust_test(["--lib"], "ros::params::tests::dump_config_files", {"PROBMAP_PARAMS_OUT": str(out)})
    result = {}
    for file in FILES:
        lines = (out / f"{file}.params").read_text().splitlines()
        result[file] = {name: (kind, value) for name, kind, value in (l.split("\t", 2) for l in lines)}
    return result


@pytest.mark.parametrize("file", FILES)
def test_rclpy_and_our_parser_agree(ours, file):
    theirs = parameter_dict_from_yaml_file(str(ROOT / "config" / file), use_wildcard=True,
                                           target_nodes=["/probmap"])
    mine = ours[file]
    assert sorted(theirs) == sorted(mine)
    for name, param in theirs.items():
        kind, text = mine[name]
        value = parameter_value_to_python(param.value)
        if param.value.type in ARRAY_TYPES and len(value) == 0:
            assert kind.endswith("array") and text == "[]", f"{file} {name}: [] vs {kind} {text}"
            continue
        assert TYPE_NAMES[param.value.type] == kind, f"{file} {name}: rclpy {param.value.type}, ours {kind}"
        if kind == "double":
            assert float(text) == value and not math.isnan(value), f"{file} {name}: {text} vs {value}"
        elif kind == "bool":
            assert text == str(value).lower(), f"{file} {name}"
        elif kind == "double array":
            assert json.loads(text) == list(value), f"{file} {name}: {text} vs {value}"
        elif kind == "integer":
            assert int(text) == value, f"{file} {name}"
        else:
            assert text == value, f"{file} {name}"


def test_roboflag_config_holds_every_parameter():
    # The Rust unit test checks the names against the declaration table; here, that the file
    # is not trivially small for rclpy either.
    theirs = parameter_dict_from_yaml_file(str(ROOT / "config/roboflag.yaml"), use_wildcard=True)
    assert len(theirs) >= 29
    assert theirs["field.length"].value.double_value == 60.0
    assert theirs["heading_bins"].value.integer_value == 36
