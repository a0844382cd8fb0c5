"""`./run.sh install PREFIX` lays out the ament prefix `ros2 run probmap probmap_node` needs.

Test idea: ros2 run finds a package through the ament index on AMENT_PREFIX_PATH and runs the
executable file of that name in `<prefix>/lib/<package>/`. ament_index_python is the library
ros2cli uses for that lookup, so with the temporary prefix on AMENT_PREFIX_PATH it must find
probmap there, the executable must be where ros2 run looks and run (`--help` exits 0 listing the
parameters), and the installed package.xml must be a format-3 manifest named probmap. The
install step builds with cargo; after `./run.sh test`'s own release build that is a no-op.
"""

import os
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from rust_side import ROOT


@pytest.fixture(scope="module")
def prefix(tmp_path_factory) -> Path:
    prefix = tmp_path_factory.mktemp("ament_prefix")
    proc = subprocess.run([str(ROOT / "run.sh"), "install", str(prefix)], cwd=ROOT,
                          capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, f"./run.sh install failed:\n{proc.stdout}\n{proc.stderr}"
    return prefix


@pytest.fixture
def on_ament_path(prefix, monkeypatch):
    rest = os.environ.get("AMENT_PREFIX_PATH")
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{prefix}:{rest}" if rest else str(prefix))
    return prefix


def test_ament_index_finds_probmap_in_the_prefix(on_ament_path):
    from ament_index_python.packages import (get_package_prefix, get_package_share_directory,
                                             get_packages_with_prefixes)

    assert Path(get_package_prefix("probmap")) == on_ament_path
    assert Path(get_package_share_directory("probmap")) == on_ament_path / "share/probmap"
    assert get_packages_with_prefixes()["probmap"] == str(on_ament_path)


def test_executable_is_where_ros2_run_looks_and_runs(on_ament_path):
    exe = on_ament_path / "lib/probmap/probmap_node"
    assert exe.is_file() and os.access(exe, os.X_OK)
    proc = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    for name in ("--params-file", "dt", "field.length", "sensor.detection_probability"):
        assert name in proc.stdout


def test_the_planner_is_installed_beside_the_node(on_ament_path):
    exe = on_ament_path / "lib/probmap/probmap_planner"
    assert exe.is_file() and os.access(exe, os.X_OK)
    proc = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    for name in ("--params-file", "horizons", "vehicle_speed", "risk_weight"):
        assert name in proc.stdout


def test_the_replay_is_installed_beside_the_node(on_ament_path):
    exe = on_ament_path / "lib/probmap/probmap_replay"
    assert exe.is_file() and os.access(exe, os.X_OK)
    proc = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    for name in ("usage: probmap_replay IN OUT", "--params-file", "dt", "field.length"):
        assert name in proc.stdout


def test_installed_manifest_and_config(on_ament_path):
    share = on_ament_path / "share/probmap"
    root = ET.parse(share / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "probmap"
    assert root.findtext("license") == "Apache-2.0"
    assert root.find("maintainer").get("email")
    assert root.findtext("export/build_type") == "ament_cargo"
    assert (share / "config/roboflag.yaml").is_file()
    assert (share / "config/indoor.yaml").is_file()
    assert (share / "config/fastdds_large_messages.xml").is_file()
