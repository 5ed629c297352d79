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
REPO = Path(__file__).resolve().parents[1]


def start_node(env: dict, log: Path, module: str, *args: str, ready: str) -> float:
    """Seconds from starting a node (as `ros2 run` does) until its log says ``ready``; the node
    is then interrupted."""
    with log.open("w") as out:
        began = time.monotonic()
        node = subprocess.Popen(
            [
                sys.executable,
                "-c",
                f"import sys; from tmaze_ros.nodes.{module} import main; sys.exit(main())",
                *args,
            ],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
        try:
            deadline = began + scaled(DEADLINE_S)
            while ready not in log.read_text() and time.monotonic() < deadline:
                assert node.poll() is None, log.read_text()
                time.sleep(0.05)
            took = time.monotonic() - began
            assert ready in log.read_text()
        finally:
            node.send_signal(signal.SIGINT)
            try:
                node.wait(timeout=scaled(30))
            except subprocess.TimeoutExpired:
                node.kill()
                node.wait()
    return took


def start_sim_node(env: dict, log: Path) -> float:
    """Seconds from starting sim_node to its "simulator up"."""
    return start_node(
        env, log, "sim_node", "--ros-args", "-p", "autostart:=false", ready="simulator up"
    )


def test_a_first_start_says_it_compiles_and_a_second_loads_the_cache(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}  # as after an install
    first = start_sim_node(env, tmp_path / "first.log")
    text = (tmp_path / "first.log").read_text()
    assert "numba compiles 8 kernels into its cache" in text and "compiled in" in text, text
    second = start_sim_node(env, tmp_path / "second.log")
    text = (tmp_path / "second.log").read_text()
    assert "numba" not in text and "simulator up" in text, text
    print(f"sim_node up after {first:.1f} s (compiling), then {second:.1f} s (numba's cache)")


def test_the_controllers_first_start_says_so_before_it_compiles_anything(tmp_path):
    """Loading the genome builds the network, which calls kernels too: the notice must be the
    controller's first line, before "controller ready", and name every kernel it compiles."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    args = ("--genome-file", str(REPO / "config/example_genome.json"))
    first = start_node(env, tmp_path / "first.log", "controller_node", *args, ready="compiled in")
    lines = (tmp_path / "first.log").read_text().splitlines()
    assert "numba compiles 4 kernels into its cache" in lines[0], lines
    assert any("controller ready" in line for line in lines[1:]), lines
    second = start_node(
        env, tmp_path / "second.log", "controller_node", *args, ready="controller ready"
    )
    text = (tmp_path / "second.log").read_text()
    assert "numba" not in text, text
    print(f"controller_node ready after {first:.1f} s (compiling), then {second:.1f} s (cache)")
