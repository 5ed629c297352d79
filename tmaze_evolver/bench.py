"""`tmaze bench`: performance figures, measured in one run on this machine.

- evaluator_steps_per_s: robot control steps per second of the fast evaluator (sensors,
  network, reflex and task included) on a population of 50 genomes x 5 trials;
- physics_steps_per_s: bare MuJoCo stepping (mjcf.PHYSICS) of the same model on every core, on
  a batch holding the evaluator's final states, so that contacts load both alike;
- evaluator_over_physics: the cost ratio of the two;
- step_cost_core_us: where a robot step's time goes, in microseconds of one core: each part
  timed alone on the evaluator's final batch (physics on one core; rays; camera: the one
  compiled pass that shades the camera and computes the IR and accelerometer models; noise;
  network; task: rules and doors), `total` the evaluator's CPU time per robot step, `rest`
  what the parts leave of it (input and reflex kernels, Python glue), and `idle` the cores'
  time the evaluation did not use (waiting, or taken by other processes);
- paper_run_hours_estimate: one paper-preset run (every trial timing out) at the measured
  evaluator throughput;
- physics_substeps, reference_error_mm / _deg: the physics settings and their oracle laps'
  largest deviation from the 1 ms reference (tmaze_sim.accuracy);
- camera_conversion_ms: a real e-puck camera frame (640 x 480 rgb8) -> the 10 x 8 input;
- ros_lockstep_rtf: real-time factor of the ROS closed loop in lockstep, the simulator and
  controller nodes in separate processes, and ros_step_ms with its parts (tmaze_ros.ros_bench).
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from mujoco.batch import Batch

from tmaze_controller.genome import GENOME_LENGTH, N_INPUTS, N_NEURONS
from tmaze_controller.network import rnn_step_joined, unpack_genomes
from tmaze_controller.sensors import image_to_grey
from tmaze_sim.accuracy import route_errors
from tmaze_sim.batch import BatchSimulator
from tmaze_sim.kernels import readings
from tmaze_sim.mjcf import PHYSICS
from tmaze_sim.sensing import sensor_noise

from .config import PRESETS
from .fast import FastEvaluator
from .ga import initial_population
from .provenance import cpu_model
from .run import estimate_duration

POPULATION, TRIALS, STEPS = 50, 5, 400
TARGETS = {
    "evaluator_over_physics": "<= 1.5",
    "ros_lockstep_rtf": ">= 30",
    "camera_conversion_ms": "<= 2",
}


def machine() -> dict:
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def _best_time(
    f: Callable[[], object], repeats: int = 5, number: int = 20, clock=time.perf_counter
) -> float:
    """Least mean time of `number` calls of f over `repeats` tries (others' load on a shared
    machine only ever adds time); clock=time.thread_time counts this thread's CPU only."""
    f()
    best = np.inf
    for _ in range(repeats):
        t0 = clock()
        for _ in range(number):
            f()
        best = min(best, (clock() - t0) / number)
    return best


def _cpu_s() -> float:
    """CPU time of this process, every thread, in seconds."""
    t = os.times()
    return t.user + t.system


def _final_batch(ev: FastEvaluator) -> BatchSimulator:
    """One simulator holding the final states (and doors) of the evaluator's lanes."""
    lanes = next(iter(ev._lane_sims.values()))
    sim = BatchSimulator(sum(s.n for s in lanes), max_steps=10**9, nthread=1)
    sim.reset(np.zeros(sim.n, np.int64))
    rows = np.cumsum([0] + [s.n for s in lanes])
    for lane, a, b in zip(lanes, rows[:-1], rows[1:], strict=True):
        sim.batch.state[a:b] = lane.batch.state
        sim.seeds[a:b] = lane.seeds
        sim.task.steps[a:b] = lane.task.steps
        sim.task.door_closed[a:b] = lane.task.door_closed
        sim._prev_velocity[a:b] = lane._prev_velocity
    sim._place_doors(np.arange(sim.n))
    return sim


def bench_evaluator() -> dict:
    """Fast evaluator on random genomes (their trials time out), then bare physics and each
    part of a step on a batch holding its final states."""
    genomes = initial_population(POPULATION, GENOME_LENGTH, np.random.default_rng(0), scale=0.3)
    ev = FastEvaluator()
    ev.evaluate(genomes, np.arange(TRIALS), 5)  # warm up: models, threads, compiled kernels
    cpu0, t0 = _cpu_s(), time.perf_counter()
    result = ev.evaluate(genomes, np.arange(TRIALS), STEPS)
    wall, cpu = time.perf_counter() - t0, _cpu_s() - cpu0
    steps = int(result.steps.sum())
    evaluator_sps = steps / wall

    sim = _final_batch(ev)
    n, ids = sim.n, np.arange(sim.n)
    substeps = sim.physics.substeps

    def physics(nthread: int) -> float:
        bare = Batch(sim.model, nsim=n, nthread=nthread)
        bare.state[:] = sim.batch.state
        bare.expand("geom_conaffinity")[:] = sim.batch.expanded("geom_conaffinity")
        return _best_time(lambda: bare.step(nstep=substeps)) / n

    physics_s = physics(0)
    pose = sim._qpos.copy()
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    lay = sim.rays
    rays = (pose, c, s, ids, lay.origins, lay.directions, sim._ray_cutoffs, sim.task.door_closed)
    dist, geom = sim.ray_grid.cast(*rays)
    noise = sensor_noise(sim.seeds, sim.task.steps)
    weights = unpack_genomes(genomes, TRIALS)
    x = np.random.default_rng(1).uniform(0, 1, (n, N_INPUTS))
    r = np.random.default_rng(2).uniform(-1, 1, (n, N_NEURONS))
    # the network as the evaluator runs it: input and activities joined in one buffer
    u, r_out = np.concatenate((x, r), axis=1), np.empty_like(r)
    task = sim.task
    task.max_steps = 10**9
    xy = pose[:, :2].copy()

    def task_step() -> None:
        task.update(ids, xy)
        sim._place_doors(ids)

    r_ = sim.readings
    out = (r_.ranges, r_.accel, r_.image, r_.pose, r_.twist)
    state = (sim._qpos, sim._qvel, sim._prev_velocity, c, s)
    models = sim._sensor_models
    parts = {  # each on this thread (the batch has one), in CPU time
        "physics": lambda: sim.batch.step(ids, nstep=substeps),
        "rays": lambda: sim.ray_grid.cast(*rays),
        "camera": lambda: readings(ids, dist, geom, noise, *state, *models, out),
        "noise": lambda: sensor_noise(sim.seeds, sim.task.steps),
        "network": lambda: rnn_step_joined(weights, u, r_out),
        "task": task_step,
    }
    times = {k: _best_time(f, clock=time.thread_time) for k, f in parts.items()}
    cost = {k: round(v / n * 1e6, 2) for k, v in times.items()}
    total = cpu / steps * 1e6
    cost["rest"] = round(total - sum(cost.values()), 2)
    cost["total"] = round(total, 2)
    # what the cores did not spend on us while the evaluation ran: waits, others' load
    cost["idle"] = round(wall * (os.cpu_count() or 1) / steps * 1e6 - total, 2)
    return {
        "evaluator_steps_per_s": round(evaluator_sps),
        "physics_steps_per_s": round(1.0 / physics_s),
        "evaluator_over_physics": round(1.0 / physics_s / evaluator_sps, 3),
        "evaluator_workload": f"{POPULATION} genomes x {TRIALS} trials x {STEPS} steps",
        "evaluator_lanes": ev.lanes,
        "step_cost_core_us": cost,
        "paper_run_hours_estimate": round(paper_run_hours(evaluator_sps), 2),
    }


def paper_run_hours(steps_per_s: float) -> float:
    """Hours of one paper-preset run whose every trial times out, at steps_per_s."""
    return estimate_duration(replace(PRESETS["paper"], runs=1), steps_per_s) / 3600


def bench_physics_accuracy() -> dict:
    position, heading = route_errors(PHYSICS)
    return {
        "physics_substeps": PHYSICS.substeps,
        "physics_integrator": PHYSICS.integrator,
        "physics_midphase": PHYSICS.midphase,
        "reference_error_mm": round(position * 1000, 3),
        "reference_error_deg": round(float(np.degrees(heading)), 3),
    }


def bench_camera_conversion() -> float:
    """Milliseconds to turn a 640 x 480 rgb8 frame (its bytes, as rclpy delivers them) into the
    10 x 8 grey input."""
    frame = np.random.default_rng(0).integers(0, 256, 640 * 480 * 3, dtype=np.uint8).tobytes()
    return _best_time(lambda: image_to_grey(frame, 640, 480, "rgb8", 1920)) * 1e3


def run_bench(ros_figures: Callable[[], dict[str, Any]] | None = None) -> dict:
    """Every figure of the core; ``ros_figures`` adds the ROS closed loop's (tmaze_ros.ros_bench,
    a layer above this one; None skips it)."""
    out = {"machine": machine(), **bench_evaluator(), **bench_physics_accuracy()}
    out["camera_conversion_ms"] = round(bench_camera_conversion(), 3)
    if ros_figures is not None:
        out.update(ros_figures())
    out["targets"] = TARGETS
    return out
