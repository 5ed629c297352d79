"""`ros_lockstep_rtf` for `tmaze bench`: the ROS closed loop's speed, nodes in separate processes.

`sim_node` and `controller_node` are started as child processes of this Python (in lockstep, the
controller's genome from a file), a `RosEvaluator` in this process times one episode, and the
children are always stopped again. They inherit the caller's environment (ROS_DOMAIN_ID
included), so the measurement runs wherever the caller's ROS graph is.
"""

from __future__ import annotations

import os
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from tmaze_contract.env import apply_defaults
from tmaze_controller.genome import GENOME_LENGTH, save_genome
from tmaze_evolver.ga import initial_population
from tmaze_ros.nodes.start import node_command
from tmaze_ros.ros_backend import NODE_START_TIMEOUT_S, RosBackendError, RosEvaluator
from tmaze_sim.robot import CONTROL_PERIOD

BENCH_STEPS = 2000  # `tmaze bench`'s lockstep episode, timed whole
WARMUP_STEPS = 10  # first steps pay for discovery and first-call costs; not what is measured
STOP_GRACE_S = 5.0  # after SIGINT, before a child is killed
LOG_TAIL_CHARS = 2000


def measure_ros_lockstep_rtf(
    steps: int = 1000,
    genome: np.ndarray | None = None,
    *,
    seed: int = 0,
    domain_id: int | None = None,
    startup_timeout_s: float = NODE_START_TIMEOUT_S,
) -> dict[str, Any]:
    """Time one lockstep episode of `steps` control steps through separate node processes.

    genome: the controller's genome (default: a fixed random one, initial_population seed 0).
    domain_id: ROS_DOMAIN_ID for the children and the client (default: the caller's).
    Returns {"rtf": simulated / wall time, "steps": steps run, "wall_s": wall time of the
    stepping (reset_episode answered to episode_end), "setup_s": the episode's parameter and
    reset service calls before it}. Raises RuntimeError (with the children's log tails) if the
    graph cannot run the episode.
    """
    if steps < 1:
        raise ValueError(f"steps must be at least 1, got {steps}")
    env = dict(os.environ)
    apply_defaults(env)
    apply_defaults()  # this process's client joins the same graph as the children
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    # The children import the same tmaze as this process, installed or from a checkout.
    root = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    if genome is None:
        genome = initial_population(1, GENOME_LENGTH, np.random.default_rng(0))[0]

    with tempfile.TemporaryDirectory(prefix="tmaze_ros_bench_") as tmp:
        genome_file = save_genome(Path(tmp) / "genome.npy", genome)
        commands: dict[str, dict[str, object]] = {
            "sim_node": {"autostart": False, "lockstep": True},
            "controller_node": {"genome_file": genome_file},
        }
        logs = {name: Path(tmp) / f"{name}.log" for name in commands}
        children: dict[str, subprocess.Popen] = {}
        try:
            for name, parameters in commands.items():
                with open(logs[name], "wb") as log:
                    children[name] = subprocess.Popen(
                        node_command(name, parameters),
                        env=env,
                        stdout=log,
                        stderr=subprocess.STDOUT,
                    )
            try:
                return _time_episode(steps, seed, domain_id, startup_timeout_s)
            except RosBackendError as error:
                raise RuntimeError(f"{error}\n{_log_tails(children, logs)}") from error
        finally:
            _stop(children.values())


def _time_episode(
    steps: int, seed: int, domain_id: int | None, startup_timeout_s: float
) -> dict[str, Any]:
    """Warm up, then time one episode: its set-up calls and its stepping apart."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        with RosEvaluator(context, service_timeout_s=startup_timeout_s) as evaluator:
            evaluator.run_episode(seed, WARMUP_STEPS)
            started = time.perf_counter()
            outcome = evaluator.run_episode(seed, steps)
            total_s = time.perf_counter() - started
            wall_s = evaluator.last_episode_s
            assert wall_s is not None, "run_episode times every episode"
    finally:
        context.try_shutdown()
    ran = outcome.steps
    return {
        "rtf": ran * CONTROL_PERIOD / wall_s,
        "steps": ran,
        "wall_s": wall_s,
        "setup_s": total_s - wall_s,
    }


def _stop(children: Any) -> None:
    """SIGINT (a clean rclpy shutdown) to every child, then kill whichever lingers."""
    children = list(children)
    for child in children:
        if child.poll() is None:
            child.send_signal(signal.SIGINT)
    deadline = time.monotonic() + STOP_GRACE_S
    for child in children:
        try:
            child.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def _log_tails(children: dict[str, subprocess.Popen], logs: dict[str, Path]) -> str:
    """What each child said (and whether it died), for an error message."""
    parts = []
    for name, child in children.items():
        status = "running" if child.poll() is None else f"exited with {child.returncode}"
        text = logs[name].read_text(errors="replace")[-LOG_TAIL_CHARS:]
        parts.append(f"--- {name} ({status}) ---\n{text}")
    return "\n".join(parts)


def lockstep_figures() -> dict[str, Any]:
    """`tmaze bench`'s ROS figures: the lockstep real-time factor of one episode, its steps and
    the wall time per step."""
    r = measure_ros_lockstep_rtf(steps=BENCH_STEPS)
    return {
        "ros_lockstep_rtf": round(r["rtf"], 2),
        "ros_lockstep_steps": r["steps"],
        "ros_step_ms": round(r["wall_s"] / r["steps"] * 1e3, 3),
    }
