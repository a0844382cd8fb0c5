"""Two "machines" joined by a private link: two network namespaces and a veth pair between them.

Run as `unshare -n -- python -m integration.veth_link SPEC.json` (the caller's own new network
namespace, the outer one, holding only loopback): it starts two processes, each in an inner
network namespace of its own (`unshare -n`), makes a veth pair in the outer namespace and moves
one end into each, addresses them 10.231.0.1/30 (the node's machine) and 10.231.0.2/30 (the
vehicles' machine) with a multicast route on the link (DDS discovery), then lets both run. No
interface of the host is touched, and no address but those two is used: each inner namespace
has its loopback and its end of the pair, nothing else.

SPEC.json: {"node": [argv...], "vehicles": [argv...], "timeout": s, "out": path}. The node runs
until the vehicles' command ends (or the timeout), then gets SIGINT. OUT (JSON): both exit codes,
both outputs' tails, and the bytes each end of the link sent and received.
"""

import json
import signal
import subprocess
import sys
import time

NODE_END, VEHICLES_END = "veth_node", "veth_robots"
ADDRESSES = {NODE_END: "10.231.0.1/30", VEHICLES_END: "10.231.0.2/30"}

# Waits for the go line on stdin (its end of the link is in place), brings the link up, execs.
_INNER = (
    'read go && ip link set lo up && ip addr add "$ADDR" dev "$END" && ip link set "$END" up '
    '&& ip route add 224.0.0.0/4 dev "$END" && exec "$@"'
)


def start_inner(end: str, argv: list, log) -> subprocess.Popen:
    """`argv` in a new network namespace, held until its end of the link is moved in."""
    env_prefix = ["env", f"ADDR={ADDRESSES[end]}", f"END={end}"]
    return subprocess.Popen(
        ["unshare", "-n", "--", *env_prefix, "sh", "-c", _INNER, "sh", *argv],
        stdin=subprocess.PIPE, stdout=log, stderr=subprocess.STDOUT, text=True,
    )


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True)


def link_bytes(pid: int, end: str) -> dict:
    """The bytes end `end` (in the network namespace of `pid`) received and sent."""
    shown = subprocess.run(["nsenter", "-t", str(pid), "-n", "ip", "-j", "-s", "link", "show", end],
                           capture_output=True, text=True)
    if shown.returncode != 0:
        return {"error": shown.stderr.strip()}
    stats = json.loads(shown.stdout)[0]["stats64"]
    return {"rx": stats["rx"]["bytes"], "tx": stats["tx"]["bytes"]}


def tail(path: str, lines: int = 40) -> str:
    with open(path, encoding="utf-8", errors="replace") as f:
        return "".join(f.readlines()[-lines:])


def stop(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 10.0) -> int:
    """Stops `proc` (`sig`, then SIGKILL after `timeout` s) and returns its exit code."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def run_linked(spec: dict, node_log, vehicles_log) -> dict:
    """Both sides started, linked and run (module doc); both always stopped, whatever fails."""
    node = start_inner(NODE_END, spec["node"], node_log)
    vehicles = start_inner(VEHICLES_END, spec["vehicles"], vehicles_log)
    try:
        ip("link", "add", NODE_END, "type", "veth", "peer", "name", VEHICLES_END)
        ip("link", "set", NODE_END, "netns", str(node.pid))
        ip("link", "set", VEHICLES_END, "netns", str(vehicles.pid))
        for p in (node, vehicles):
            p.stdin.write("go\n")
            p.stdin.close()
        stats = {}
        # Read while the vehicles run: the pair goes with their namespace when they end.
        deadline = time.monotonic() + spec["timeout"]
        while vehicles.poll() is None and time.monotonic() < deadline:
            counted = link_bytes(node.pid, NODE_END)
            if "error" not in counted:
                stats = {NODE_END: counted}
            time.sleep(0.5)
    finally:
        vehicles_code = stop(vehicles, signal.SIGKILL, 5.0)
        node_code = stop(node)
    return {"vehicles_code": vehicles_code, "node_code": node_code, "link_bytes": stats}


def main(spec_path: str) -> int:
    with open(spec_path, encoding="utf-8") as f:
        spec = json.load(f)
    out = spec["out"]
    ip("link", "set", "lo", "up")
    with open(out + ".node.log", "w") as node_log, open(out + ".vehicles.log", "w") as veh_log:
        result = run_linked(spec, node_log, veh_log)
    result["node_log"] = tail(out + ".node.log")
    result["vehicles_log"] = tail(out + ".vehicles.log")
    with open(out, "w", encoding="utf-8") as f:
        json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
