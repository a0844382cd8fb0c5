"""Across machines: two vehicles' publishers and the node in separate network namespaces,
joined by a veth pair on addresses of our own (docs/INTERFACE.md "Across machines").

Test idea: the node (RustDDS) runs in one network namespace, the two vehicles (rclpy, Fast DDS)
in another; the only path between them is a veth pair, 10.231.0.1/30 to 10.231.0.2/30, made by
`integration.veth_link` inside an outer namespace of its own (nothing on the host's interfaces).
Both sides run with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET and the same ROS_DOMAIN_ID, as two
machines on one subnet would. The vehicles' side (`integration.veth_vehicles`) sees the node
subscribe `a/pose`, `a/detections`, `b/pose`, `b/detections` and `/clock`, sends b's scan and a's
older one within the window, and receives the node's association statuses in stamp order (a's,
then b's, each naming its vehicle) and its /diagnostics with each vehicle's counts. The bytes
counted on the node's end of the link show the traffic crossed it.
"""

import json
import os
import subprocess
import sys

from conftest import ROOT


def test_two_vehicles_reach_the_node_on_another_machine_over_a_veth_pair(node_binary, tmp_path):
    namespace = "/veth"
    spec = {
        "node": [str(node_binary), "--ros-args", "-r", f"__ns:={namespace}",
                 "-p", "vehicles:=[a, b]", "-p", "use_sim_time:=true"],
        "vehicles": [sys.executable, "-m", "integration.veth_vehicles", namespace,
                     str(tmp_path / "vehicles.json")],
        "timeout": 90,
        "out": str(tmp_path / "link.json"),
    }
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
    subprocess.run(["unshare", "-n", "--", sys.executable, "-m", "integration.veth_link",
                    str(tmp_path / "spec.json")], env=env, cwd=ROOT / "tests", check=True,
                   timeout=150)
    link = json.loads((tmp_path / "link.json").read_text())
    vehicles = json.loads((tmp_path / "vehicles.json").read_text())
    logs = f"node:\n{link['node_log']}\nvehicles:\n{link['vehicles_log']}"
    assert link["vehicles_code"] == 0 and vehicles["matched"], logs
    got = [(v, s) for v, s, _ in vehicles["statuses"]]
    assert got == [("a", "100.150000000"), ("b", "100.200000000")], (vehicles, logs)
    assert all(m.startswith("new obstacle") for _, _, m in vehicles["statuses"]), vehicles
    h = vehicles["health"]
    assert (h["vehicles.a.scans_applied"], h["vehicles.b.scans_applied"]) == ("1", "1"), h
    assert h["scans_applied_late"] == "0", h
    assert link["node_code"] == 0, logs
    # DDS went over the link: the node's end both received and sent.
    end = link["link_bytes"]["veth_node"]
    assert end["rx"] > 0 and end["tx"] > 0, end
