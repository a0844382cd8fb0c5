#!/usr/bin/env bash
# probmap's one entry point. A newcomer needs only:
#   ./run.sh demo    the node on the paper's RoboFlag scenario with synthetic detections: out/
#   ./run.sh test    every test (cargo and pytest); .ci/run calls exactly this
#   ./run.sh sweep OUT --seeds 1-10 --param NAME=V1,V2 ...   seeded missions x parameter sets
#                    through probmap_replay on every core: OUT/sweep.csv, OUT/sweep.png (no DDS)
# and, for a ROS 2 install:
#   ./run.sh install PREFIX   lay out the ament prefix `ros2 run probmap probmap_node` (and
#                             probmap_planner, probmap_replay) needs
# Each installs what it needs (a venv from tests/requirements.txt, a cargo build) by itself.
# DDS traffic of `demo` and `test` stays inside a fresh network namespace holding only loopback.
set -euo pipefail
cd "$(dirname "$0")"
ROOT=$PWD
VENV=${PROBMAP_VENV:-$ROOT/.venv}

log() { printf '\033[1m[probmap]\033[0m %s\n' "$*" >&2; }

setup_python() {
    if [ ! -x "$VENV/bin/python" ]; then
        log "creating the Python venv in $VENV"
        python3 -m venv "$VENV"
    fi
    local stamp="$VENV/.requirements.sha"
    local want
    want=$(sha256sum tests/requirements.txt | cut -d' ' -f1)
    if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
        log "installing pinned Python packages (rclpy, rosbags, matplotlib, pytest)"
        "$VENV/bin/pip" install --quiet --disable-pip-version-check -r tests/requirements.txt
        echo "$want" >"$stamp"
    fi
}

build() {
    log "building probmap_node, probmap_planner, probmap_replay and the tests' tf_publisher (cargo build --release)"
    cargo build --release --locked --quiet --bins --example tf_publisher
}

# Runs "$@" in a new network namespace with only loopback up, so DDS discovery never leaves the
# machine, with a ROS_DOMAIN_ID of its own unless one is given.
in_netns() {
    if [ "${PROBMAP_NETNS:-}" = 1 ]; then
        "$@"
        return
    fi
    unshare --net -- env PROBMAP_NETNS=1 bash -c 'ip link set lo up && ip link set lo multicast on && exec "$@"' _ "$@"
}

ros_env() {
    export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$((RANDOM % 100 + 1))}
    export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
    export FASTDDS_DEFAULT_PROFILES_FILE=$ROOT/config/fastdds_large_messages.xml
    export PROBMAP_NODE=${PROBMAP_NODE:-$ROOT/target/release/probmap_node}
    export PROBMAP_PLANNER=${PROBMAP_PLANNER:-$ROOT/target/release/probmap_planner}
    export PROBMAP_REPLAY=${PROBMAP_REPLAY:-$ROOT/target/release/probmap_replay}
    export PYTHONPATH=$ROOT/tests${PYTHONPATH:+:$PYTHONPATH}
}

cmd_test() {
    setup_python
    log "cargo fmt --check, clippy"
    cargo fmt --check
    cargo clippy --locked --quiet --all-targets -- -D warnings
    log "cargo test (estimator alone, without ROS)"
    cargo test --locked --release --no-default-features
    log "cargo test (everything)"
    cargo test --locked --release
    build
    ros_env
    log "pytest over real DDS (ROS_DOMAIN_ID=$ROS_DOMAIN_ID, loopback-only namespace)"
    in_netns "$VENV/bin/python" -m pytest tests -q -p no:cacheprovider
}

cmd_demo() {
    setup_python
    build
    ros_env
    log "RoboFlag demo: node + simulator + recorder, writing out/ (ROS_DOMAIN_ID=$ROS_DOMAIN_ID)"
    in_netns "$VENV/bin/python" -m harness.demo --out "$ROOT/out" "$@"
}

cmd_sweep() {
    setup_python
    build
    ros_env
    log "parameter sweep through probmap_replay (python -m harness.param_sweep; --help for options)"
    "$VENV/bin/python" -m harness.param_sweep "$@"
}

cmd_install() {
    local prefix=${1:?usage: ./run.sh install PREFIX}
    build
    mkdir -p "$prefix/lib/probmap" "$prefix/share/probmap/config" \
        "$prefix/share/ament_index/resource_index/packages"
    install -m 755 target/release/probmap_node "$prefix/lib/probmap/probmap_node"
    install -m 755 target/release/probmap_planner "$prefix/lib/probmap/probmap_planner"
    install -m 755 target/release/probmap_replay "$prefix/lib/probmap/probmap_replay"
    install -m 644 package.xml "$prefix/share/probmap/package.xml"
    install -m 644 config/* "$prefix/share/probmap/config/"
    : >"$prefix/share/ament_index/resource_index/packages/probmap"
    log "installed into $prefix; source it with AMENT_PREFIX_PATH=$prefix:\$AMENT_PREFIX_PATH"
}

case "${1:-}" in
    demo) shift; cmd_demo "$@" ;;
    test) shift; cmd_test "$@" ;;
    sweep) shift; cmd_sweep "$@" ;;
    install) shift; cmd_install "$@" ;;
    netns) shift; ros_env; in_netns "$@" ;;
    *) sed -n '2,11p' "$0" | sed 's/^# \{0,1\}//'; exit 2 ;;
esac
