"""`tmaze bench`: performance figures of SPEC 11, measured in one run on this machine.

- evaluator_steps_per_s: robot control steps per second of the fast evaluator (network, task
  and sensors included) on a population of 50 genomes x 5 trials;
- physics_steps_per_s: bare MuJoCo stepping (4 substeps a control step) of the same model, on
  a batch holding the evaluator's final states and commands, so contacts load both alike;
- simulator_steps_per_s: the batch simulator alone (physics, rays, task), fixed commands;
- evaluator_over_physics: the cost ratio of the first two (target at most 2);
- ros_lockstep_rtf: real-time factor of the ROS closed loop in lockstep, the simulator and
  controller nodes in separate processes (target at least 20).
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np
from mujoco.batch import Batch

from tmaze_sim import robot as epuck
from tmaze_sim.batch import BatchSimulator

from .fast import FastEvaluator
from .ga import initial_population


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> dict:
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def bench_evaluator(population: int = 50, trials: int = 5, steps: int = 400) -> dict:
    """Fast evaluator on random genomes, then bare physics on a copy of its final batch."""
    genomes = initial_population(population, 7150, np.random.default_rng(0), scale=0.3)
    ev = FastEvaluator()
    ev.evaluate(genomes[:2], np.arange(trials), 5)  # warm up: builds the model and threads
    t0 = time.perf_counter()
    result = ev.evaluate(genomes, np.arange(trials), steps)
    wall = time.perf_counter() - t0
    evaluator_sps = float(result.steps.sum() / wall)

    sim = ev.simulator(population * trials, steps)
    bare = Batch(sim.model, nsim=sim.n, nthread=sim.batch.nthread)
    bare.state[:] = sim.batch.state
    n_bare = 100
    bare.step(nstep=epuck.SUBSTEPS)
    t0 = time.perf_counter()
    for _ in range(n_bare):
        bare.step(nstep=epuck.SUBSTEPS)
    physics_sps = sim.n * n_bare / (time.perf_counter() - t0)
    return {
        "evaluator_steps_per_s": round(evaluator_sps),
        "physics_steps_per_s": round(physics_sps),
        "evaluator_over_physics": round(physics_sps / evaluator_sps, 3),
        "evaluator_workload": f"{population} genomes x {trials} trials x {steps} steps",
    }


def bench_simulator(n: int = 250, steps: int = 200) -> float:
    """Batch simulator steps per second under fixed, different wheel commands."""
    sim = BatchSimulator(n, max_steps=10**9)
    sim.reset(np.arange(n))
    wheels = np.random.default_rng(0).uniform(1.0, 6.0, (n, 2))
    sim.step(wheels)
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(wheels)
    return n * steps / (time.perf_counter() - t0)


def run_bench(ros: bool = True) -> dict:
    """Every figure; `ros=False` skips the ROS closed loop."""
    out = {"machine": machine(), **bench_evaluator()}
    out["simulator_steps_per_s"] = round(bench_simulator())
    if ros:
        from .ros_bench import measure_ros_lockstep_rtf

        r = measure_ros_lockstep_rtf()
        out["ros_lockstep_rtf"] = round(r["rtf"], 2)
        out["ros_lockstep_steps"] = r["steps"]
    out["targets"] = {
        "evaluator_steps_per_s": ">= 25000",
        "evaluator_over_physics": "<= 2",
        "ros_lockstep_rtf": ">= 20",
    }
    return out
