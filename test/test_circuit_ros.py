"""The hand-wired memory network through the ROS nodes: a whole four-lap episode of sim_node and
controller_node in lockstep, with the genome as the controller's parameter, is the fast
evaluator's trial bit for bit, arms 1, 2, 3, 4 in order."""

import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from lockstep_nodes import lockstep_nodes  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from timeouts import scaled  # noqa: E402

from tmaze_controller.genome import load_genome  # noqa: E402
from tmaze_evolver.fast import FastEvaluator  # noqa: E402
from tmaze_sim.task_config import TIMEOUT_STEPS  # noqa: E402

GENOME = Path(__file__).resolve().parents[1] / "config/agents/trained/run_0/agent_genome.json"


def test_a_four_lap_episode_through_the_nodes_equals_the_fast_evaluator(ros_context):
    genome, seed = load_genome(GENOME), 3
    fast = FastEvaluator(nthread=1)
    (outcome,), _ = fast.run(genome[None], np.array([seed]), TIMEOUT_STEPS)
    assert outcome.reward_sequence == [1, 2, 3, 4]  # the order it counts
    sim, ctl = lockstep_nodes(ros_context, genome, seed, TIMEOUT_STEPS)
    ex = SingleThreadedExecutor(context=ros_context)
    for node in (sim.node, ctl.node):
        ex.add_node(node)
    deadline = time.monotonic() + scaled(10)
    while sim.node.count_subscribers("ps0") == 0 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.02)
    sim.start_episode(seed)
    deadline = time.monotonic() + scaled(300)
    while sim.running and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.02)
    assert not sim.running, "the episode did not end in time"
    # the reflex runs in the controller node: the sim cannot report how often it acted
    assert sim.last_outcome == replace(outcome, reflex_active_fraction=None)
    ex.shutdown()
    sim.node.destroy_node()
    ctl.destroy()
