"""Control activity sources for the decoders: the network's inputs and an unevolved network.

A decoder that finds place or route in the evolved network's activity shows a code of the network
only if it finds less in what the network was given. Two controls are decoded by the same rules
(`decoding`, `trajectory`) in place of the recorded activity:

- ``inputs``: the 91 inputs the network received at each step, rebuilt from the recorded sensor
  messages with the controller's own preprocessing (`tmaze_controller.sensors`), so they equal
  what the network saw (its ablation, if any, aside).
- ``unevolved``: the activity of a network never selected, a genome of the GA's initial
  population (`GeneticAlgorithm(GAConfig(), UNEVOLVED_SEED)`, agent k taking genome k, so each
  agent has its own draw as it has its own evolved network), run offline on those same inputs
  with the controller's network code from R(0) = 0 at the start of each trial.

A step with a missing sensor reading has no input row (NaN); the offline network skips it, as
the controller node answers only complete sensor sets: its state carries over and its activity
at that step is NaN, which the decoders ignore like an unrecorded activity.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from tmaze_analysis.baselines import perfect_memory_arms
from tmaze_analysis.decoding import Trial, spatial_decoding
from tmaze_analysis.trajectory import trial_laps
from tmaze_controller.genome import N_INPUTS, N_NEURONS
from tmaze_controller.network import rnn_step, unpack_genomes
from tmaze_controller.policy import WithReflex
from tmaze_controller.sensors import (
    accelerometer_input,
    camera_input,
    controller_inputs,
    network_inputs,
    proximity_input,
)
from tmaze_evolver.ga import GAConfig, GeneticAlgorithm
from tmaze_sim.batch import DEFAULT_TASK, BatchSimulator, Readings
from tmaze_sim.events import RowEvents
from tmaze_sim.maze import DEFAULT_MAZE
from tmaze_sim.oracle import OraclePolicy
from tmaze_sim.rollout import run_trials
from tmaze_sim.task import N_ARMS
from tmaze_sim.task_config import TaskConfig

# The GA seed whose initial population supplies the unevolved networks (documented, fixed).
UNEVOLVED_SEED = 0
CONTROL_SOURCES = ("inputs", "unevolved", "lap_clock")
# the controls of route decoding: the lap clock holds the lap's route itself
ROUTE_CONTROL_SOURCES = ("inputs", "unevolved")
# lap-clock features: the route's one-hot weighs as this many steps of the clock, so that bins
# are told apart by route first and by time within it
LAP_CLOCK_ROUTE_WEIGHT = 1000.0


class SensedTrial(Trial, Protocol):
    """A trial with its recorded sensor readings (a `records.TrialArrays`, duck-typed)."""

    ranges: np.ndarray  # (T, 8) m, inf when nothing in range, NaN where not recorded
    accel: np.ndarray  # (T, 3) m/s^2
    grey: np.ndarray  # (T, 8, 10) grey 0..255


def recorded_inputs(trial: SensedTrial) -> np.ndarray:
    """(T, 91) network inputs of a trial's recorded readings; NaN rows where one is missing."""
    x = controller_inputs(
        proximity_input(trial.ranges),
        accelerometer_input(trial.accel),
        camera_input(trial.grey),
    )
    missing = (
        np.isnan(trial.ranges).any(axis=1)
        | np.isnan(trial.accel).any(axis=1)
        | np.isnan(trial.grey).any(axis=(1, 2))
    )
    x[missing] = np.nan
    return x


def unevolved_genomes(n: int, seed: int = UNEVOLVED_SEED) -> np.ndarray:
    """(n, 7150) genomes drawn as the GA draws its initial population (the first n of it)."""
    config = GAConfig()
    if n > config.population:  # the GA fills its population row by row: the first rows stay
        config = GAConfig(population=n)
    return GeneticAlgorithm(config, seed).ask()[:n]


def offline_activity(genome: np.ndarray, inputs: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Activity (T_i, 50) of one genome run on each trial's inputs (T_i, 91), trials side by side.

    Rows with NaN inputs (and the padding after a shorter trial) are skipped: the state carries
    over and the activity there is NaN.
    """
    if not inputs:
        return []
    n, length = len(inputs), max(len(x) for x in inputs)
    x = np.full((n, length, N_INPUTS), np.nan)
    for i, xi in enumerate(inputs):
        x[i, : len(xi)] = xi
    valid = np.isfinite(x).all(axis=2)
    x[~valid] = 0.0
    weights = unpack_genomes(np.asarray(genome)[None], rows_per_genome=n)
    r = np.zeros((n, N_NEURONS))
    activity = np.full((n, length, N_NEURONS), np.nan)
    for t in range(length):
        r_new, _ = rnn_step(weights, x[:, t], r)
        ok = valid[:, t]
        r[ok] = r_new[ok]
        activity[ok, t] = r_new[ok]
    return [activity[i, : len(xi)] for i, xi in enumerate(inputs)]


def lap_clock_activity(trial: Trial) -> np.ndarray:
    """(T, 5) features with no sensing at all: the route of the lap under way (one-hot, x
    `LAP_CLOCK_ROUTE_WEIGHT`; zero before the first lap and in a lap without a reward) and the
    steps since that lap began (since the trial began, before the first lap). A decoder that
    places the robot from these alone reads how repeatable the paths are, not a code."""
    n = len(trial.bin)
    out = np.zeros((n, 1 + N_ARMS))
    out[:, N_ARMS] = np.arange(n)
    for lap in trial_laps(trial):
        out[lap.start : lap.stop, N_ARMS] = np.arange(lap.stop - lap.start)
        if lap.route is not None:
            out[lap.start : lap.stop, lap.route - 1] = LAP_CLOCK_ROUTE_WEIGHT
    return out


def with_activity(trial: Trial, activity: np.ndarray) -> Trial:
    """A shallow copy of a trial whose activity is replaced (the decoders read only that)."""
    view = copy.copy(trial)
    view.activity = activity
    return view


def control_sources(
    trials_by_agent: Mapping[str, Sequence[SensedTrial]], seed: int = UNEVOLVED_SEED
) -> dict[str, dict[str, list[Trial]]]:
    """{control: {agent: trials}}, the trials' activity replaced by each control's."""
    genomes = unevolved_genomes(len(trials_by_agent), seed)
    sources: dict[str, dict[str, list[Trial]]] = {name: {} for name in CONTROL_SOURCES}
    for genome, (agent, trials) in zip(genomes, trials_by_agent.items(), strict=True):
        inputs = [recorded_inputs(t) for t in trials]
        unevolved = offline_activity(genome, inputs)
        sources["inputs"][agent] = [
            with_activity(t, x) for t, x in zip(trials, inputs, strict=True)
        ]
        sources["unevolved"][agent] = [
            with_activity(t, a) for t, a in zip(trials, unevolved, strict=True)
        ]
        sources["lap_clock"][agent] = [with_activity(t, lap_clock_activity(t)) for t in trials]
    return sources


def control_description(seed: int = UNEVOLVED_SEED) -> dict[str, Any]:
    """What each control is, for results.json."""
    return {
        "inputs": "the 91 network inputs rebuilt from the recorded sensor messages",
        "unevolved": (
            f"activity of genome k of the initial population of GeneticAlgorithm(GAConfig(), "
            f"seed={seed}) for agent k, run offline on the recorded inputs"
        ),
        "lap_clock": (
            "no sensing: the route of the lap under way (one-hot) and the steps since the lap "
            "began; place decoding only (it holds the route)"
        ),
    }


# --- decoding on the oracle's paths -------------------------------------------------------------


@dataclass
class PathTrial:
    """A trial driven in process, with what the decoders read (`decoding.Trial`)."""

    seed: int | None
    bin: np.ndarray
    pose: np.ndarray
    activity: np.ndarray  # here: the network inputs at each step
    events: list[dict[str, Any]]
    reward_sequence: list[int]
    fitness: float | None


def oracle_path_trials(
    seeds: Sequence[int] | np.ndarray, max_steps: int, task: TaskConfig = DEFAULT_TASK
) -> list[PathTrial]:
    """The oracle with perfect memory (`baselines.perfect_memory_arms`) on these seeds, its
    network inputs at every step as the activity: centre-line paths, as repeatable as paths get."""
    seeds = np.asarray(seeds, np.int64)
    n = len(seeds)
    sim = BatchSimulator(n, max_steps=max_steps, task=task)
    inputs: list[list[np.ndarray]] = [[] for _ in range(n)]
    poses: list[list[np.ndarray]] = [[] for _ in range(n)]
    events: list[list[dict[str, Any]]] = [[] for _ in range(n)]

    def on_step(step: int, ids: np.ndarray, r: Readings, wheels: np.ndarray, ev: RowEvents) -> None:
        x = network_inputs(r.ranges, r.accel, r.image)
        for k, i in enumerate(ids):
            inputs[i].append(x[k])
            poses[i].append(r.pose[k])
        for i, e in ev:
            events[i].append(e)

    policy = WithReflex(OraclePolicy([perfect_memory_arms(int(s)) for s in seeds]), n, task)
    outcomes = run_trials(sim, policy, seeds, on_step)
    out = []
    for i, o in enumerate(outcomes):
        pose = np.array(poses[i])
        out.append(
            PathTrial(
                o.seed,
                DEFAULT_MAZE.bin_index(pose[:, :2]),
                pose,
                np.array(inputs[i]),
                events[i],
                list(o.reward_sequence),
                o.fitness,
            )
        )
    return out


def oracle_path_decoding(
    genomes: Mapping[str, np.ndarray],
    seeds: Sequence[int] | np.ndarray,
    max_steps: int,
    n_train: int,
    task: TaskConfig = DEFAULT_TASK,
) -> dict[str, Any]:
    """Place decoded on the oracle's centre-line paths (the demo's seeds and timeout, the same
    train/test split): from the network inputs, from each agent's network run open loop on
    those inputs, and from an unevolved network, by the rules of `decoding.spatial_decoding`.
    Where the paths repeat this well, whatever decodes from the inputs is the sensors' and the
    paths', so an agent's network adds a code only if it decodes beyond them here too."""
    trials = oracle_path_trials(seeds, max_steps, task)
    x = [t.activity for t in trials]
    out: dict[str, Any] = {"inputs": spatial_decoding(trials, n_train), "agents": {}}
    unevolved = unevolved_genomes(1)[0]
    out["unevolved"] = spatial_decoding(
        [with_activity(t, a) for t, a in zip(trials, offline_activity(unevolved, x), strict=True)],
        n_train,
    )
    for agent, genome in genomes.items():
        activity = offline_activity(np.asarray(genome, float), x)
        out["agents"][agent] = spatial_decoding(
            [with_activity(t, a) for t, a in zip(trials, activity, strict=True)], n_train
        )
    out["n_trials"], out["max_steps"] = len(trials), int(max_steps)
    return out
