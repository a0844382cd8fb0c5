"""Runs one of probmap's ignored Rust tests that exchange files with a pytest.

Some checks need both sides: Rust writes or reads bytes, Python (rosbags, rclpy) reads or writes
them. The Rust half is an `#[ignore]`d cargo test that takes its directory from an environment
variable; this runs it in the release profile `./run.sh test` has just built, so it only links.
"""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def run_rust_test(target: list[str], name: str, env: dict[str, str], timeout: float = 900) -> str:
    """Runs `cargo test --release <target> -- --ignored --exact <name>`; fails the test on error.

    `target` selects the test binary, e.g. ["--test", "cdr_roundtrip"] or ["--lib"].
    """
    cmd = ["cargo", "test", "--release", "--locked", "--offline", "--quiet", *target,
           "--", "--ignored", "--exact", name]
    proc = subprocess.run(cmd, cwd=ROOT, env={**os.environ, **env}, capture_output=True,
                          text=True, timeout=timeout)
    if proc.returncode != 0:
        pytest.fail(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    if "1 passed" not in proc.stdout:
        pytest.fail(f"{name} did not run:\n{proc.stdout}\n{proc.stderr}")
    return proc.stdout
