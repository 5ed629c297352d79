"""The first start after an install: sim_node says that numba compiles its kernels, and how long
that takes, instead of sitting silent; the next start loads them from numba's cache and says
nothing of the kind. Start times are printed, not asserted (speed belongs to `tmaze bench`)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from timeouts import scaled

pytest.importorskip("rclpy")
pytestmark = pytest.mark.slow
DEADLINE_S = 300.0


def start_sim_node(env: dict, log: Path) -> float:
    """Seconds from starting sim_node to its "simulator up"; the node is then interrupted."""
    with log.open("w") as out:
        began = time.monotonic()
        node = subprocess.Popen(
            [
                sys.executable,
                "-c",
                "import sys; from tmaze_ros.nodes.sim_node import main; sys.exit(main())",
                "--ros-args",
                "-p",
                "autostart:=false",
            ],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
        try:
            deadline = began + scaled(DEADLINE_S)
            while "simulator up" not in log.read_text() and time.monotonic() < deadline:
                assert node.poll() is None, log.read_text()
                time.sleep(0.05)
            took = time.monotonic() - began
            assert "simulator up" in log.read_text()
        finally:
            node.send_signal(signal.SIGINT)
            try:
                node.wait(timeout=scaled(30))
            except subprocess.TimeoutExpired:
                node.kill()
                node.wait()
    return took


def test_a_first_start_says_it_compiles_and_a_second_loads_the_cache(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}  # as after an install
    first = start_sim_node(env, tmp_path / "first.log")
    text = (tmp_path / "first.log").read_text()
    assert "numba compiles 8 kernels into its cache" in text and "compiled in" in text, text
    second = start_sim_node(env, tmp_path / "second.log")
    text = (tmp_path / "second.log").read_text()
    assert "numba" not in text and "simulator up" in text, text
    print(f"sim_node up after {first:.1f} s (compiling), then {second:.1f} s (numba's cache)")
