"""Behavioural baselines: the oracle navigator (`tmaze_sim.oracle`, which follows the corridors'
centre lines from the true pose) driven by arm choices whose memory is known.

- ``perfect_memory``: the four arms in a random order per trial (the task ends a trial back home
  after its fourth reward);
- ``memoryless_uniform``: an independent uniform arm every lap;
- ``memoryless_agent``: independent arms drawn with an agent's own arm frequencies (from its
  trials' reward sequences), one baseline per agent.

Driven at the oracle's speed on the demo's trial seeds and timeout, they show what the choice of
arms alone is worth there: an agent below its ``memoryless_agent`` baseline loses fitness to
driving, an agent above ``memoryless_uniform`` may gain it by choosing.

A trial's arms are drawn ahead, as many as the oracle can drive before the timeout, by a
generator seeded with (the choice's stream, the trial seed), so every baseline trial is a
function of its seed; all baselines run together in one batch.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats

from tmaze_analysis.decoding import Trial
from tmaze_analysis.intervals import bootstrap_ci
from tmaze_analysis.memory import (
    N_PERMUTATIONS,
    arm_frequencies,
    markov_null_statistic,
    memory_statistic,
    paired_memory_test,
)
from tmaze_analysis.reactive import (
    agent_twins,
    blind_drive,
    memoryless_chooser,
    outcome_rows,
    own_pace_trials,
    paired_test_power,
)
from tmaze_controller.policy import WithReflex
from tmaze_sim.batch import DEFAULT_TASK, BatchSimulator
from tmaze_sim.oracle import OraclePolicy, max_laps
from tmaze_sim.outcome import TrialOutcome
from tmaze_sim.rollout import run_trials
from tmaze_sim.task import N_ARMS
from tmaze_sim.task_config import TaskConfig

PERFECT_STREAM, MEMORYLESS_STREAM = 0, 1
UNIFORM = np.full(N_ARMS, 1 / N_ARMS)


def perfect_memory_arms(seed: int) -> list[int]:
    """The four arms in a random order, seeded by the trial seed."""
    rng = np.random.default_rng([PERFECT_STREAM, seed])
    return [int(a) + 1 for a in rng.permutation(N_ARMS)]


def memoryless_arms(seed: int, p: np.ndarray, n_laps: int) -> list[int]:
    """n_laps independent arms 1..4 with probabilities p, seeded by the trial seed (the same
    stream for every p, so baselines differing only in p share their random numbers)."""
    rng = np.random.default_rng([MEMORYLESS_STREAM, seed])
    return [int(a) + 1 for a in rng.choice(N_ARMS, size=n_laps, p=p)]


def run_oracle(
    orders: Mapping[str, Sequence[list[int]]],
    seeds: np.ndarray,
    max_steps: int,
    nthread: int = 0,
    task: TaskConfig = DEFAULT_TASK,
) -> dict[str, list[TrialOutcome]]:
    """Every named baseline's arm lists (one per seed) on the oracle, all in one batch;
    {name: outcomes in seed order}."""
    seeds = np.asarray(seeds, np.int64)
    names = list(orders)
    rows = [list(o) for name in names for o in orders[name]]
    if len(rows) != len(names) * len(seeds):
        raise ValueError("every baseline needs one arm list per seed")
    sim = BatchSimulator(len(rows), max_steps=max_steps, nthread=nthread, task=task)
    # the oracle drives the same robot as the agents, reflex included
    policy = WithReflex(OraclePolicy(rows), len(rows), task)
    outcomes = run_trials(sim, policy, np.tile(seeds, len(names)))
    k = len(seeds)
    return {name: outcomes[i * k : (i + 1) * k] for i, name in enumerate(names)}


def behaviour_summary(
    fitness: Sequence[float],
    steps: Sequence[int],
    sequences: Sequence[Sequence[int]],
    reflex: Sequence[float | None] = (),
) -> dict[str, Any]:
    """Mean, sd and bootstrap 95 % interval of the mean (trials resampled) of fitness and steps,
    mean distinct rewards and repeats (from the reward sequences), how many trials collected all
    four rewards, and the mean fraction of steps on which the reflex changed the command (over
    the trials that report it)."""
    f, s = np.asarray(fitness, float), np.asarray(steps, float)
    r = np.array([x for x in reflex if x is not None], float)
    rewards = np.array([len(set(q)) for q in sequences], float)
    repeats = np.array([len(q) for q in sequences], float) - rewards

    def sd(x: np.ndarray) -> float:
        return float(np.std(x, ddof=1)) if len(x) > 1 else float("nan")

    def mean(x: np.ndarray) -> float:
        return float(np.mean(x)) if len(x) else float("nan")

    return {
        "fitness_mean": mean(f),
        "fitness_sd": sd(f),
        "fitness_ci95": bootstrap_ci(f),
        "steps_mean": mean(s),
        "steps_sd": sd(s),
        "steps_ci95": bootstrap_ci(s),
        "rewards_mean": mean(rewards),
        "repeats_mean": mean(repeats),
        "n_all_rewards": int((rewards == N_ARMS).sum()),
        "n_trials": len(f),
        "reflex_active_fraction_mean": mean(r),
    }


def agent_behaviour(trials: Sequence[Trial]) -> dict[str, Any]:
    """An agent's own demo trials summarised as the baselines are (trials without an outcome
    left out); steps are each trial's recorded control steps."""
    done = [(t, t.fitness) for t in trials if t.fitness is not None]
    return behaviour_summary(
        [fitness for _, fitness in done],
        [len(t.pose) for t, _ in done],
        [t.reward_sequence for t, _ in done],
        [episode_end(t).get("reflex_active_fraction") for t, _ in done],
    )


def episode_end(trial: Trial) -> dict[str, Any]:
    """A trial's episode_end event (its outcome as the simulator reported it), or {}."""
    return next((e for e in reversed(trial.events) if e.get("event") == "episode_end"), {})


def outcomes_behaviour(outcomes: Sequence[TrialOutcome]) -> dict[str, Any]:
    """`behaviour_summary` of simulated trial outcomes."""
    return behaviour_summary(
        [o.fitness for o in outcomes],
        [o.steps for o in outcomes],
        [o.reward_sequence for o in outcomes],
        [o.reflex_active_fraction for o in outcomes],
    )


def baselines(
    trials_by_agent: Mapping[str, Sequence[Trial]],
    seeds: Sequence[int] | np.ndarray,
    max_steps: int,
    *,
    genomes: Mapping[str, np.ndarray] | None = None,
    n_permutations: int = N_PERMUTATIONS,
    seed: int = 0,
    nthread: int = 0,
    task: TaskConfig = DEFAULT_TASK,
) -> dict[str, Any]:
    """The oracle's three baselines and the blind robot on these trial seeds and timeout, and,
    with each agent's genome, its reactive controls (`tmaze_analysis.reactive`): ``state_reset``
    and ``memoryless_own_pace`` per agent, and ``paired`` per agent, the paired memory test of
    the agent against its state-reset twin with the test's power. ``memoryless_agent`` pools the
    agents' own-frequency baselines and keeps each under ``agents``; an agent without a reward
    entry has no frequencies, and its baseline draws uniformly (``frequencies_from``). Every
    baseline keeps its per-trial outcomes (``trials``)."""
    trial_seeds = np.asarray(seeds, np.int64)
    n_laps = max_laps(max_steps)
    freqs: dict[str, np.ndarray] = {}
    source: dict[str, str] = {}
    for agent, trials in trials_by_agent.items():
        try:
            freqs[agent] = arm_frequencies([t.reward_sequence for t in trials])
            source[agent] = "the agent's reward sequences"
        except ValueError:
            freqs[agent], source[agent] = UNIFORM, "uniform: the agent entered no reward arm"
    orders: dict[str, list[list[int]]] = {
        "perfect_memory": [perfect_memory_arms(s) for s in trial_seeds],
        "memoryless_uniform": [memoryless_arms(s, UNIFORM, n_laps) for s in trial_seeds],
    }
    for agent, p in freqs.items():
        orders[f"agent:{agent}"] = [memoryless_arms(s, p, n_laps) for s in trial_seeds]
    outcomes = run_oracle(orders, trial_seeds, max_steps, nthread, task)
    speed, tuning, blind = blind_drive(trial_seeds, max_steps, nthread=nthread, task=task)
    outcomes["blind_drive"] = blind.outcomes
    twins = agent_twins(genomes, trial_seeds, max_steps, nthread, task) if genomes else {}
    for agent, pair in twins.items():
        outcomes[f"reset:{agent}"] = pair["state_reset"].outcomes
        p = freqs.get(agent, UNIFORM)
        own = own_pace_trials(pair["intact"], memoryless_chooser(p), max_steps, task=task)
        outcomes[f"own_pace:{agent}"] = own

    def summary(name: str) -> dict[str, Any]:
        sequences = [o.reward_sequence for o in outcomes[name]]
        return {
            **summary_of(outcomes[name]),
            "memory": memory_statistic(sequences, n_permutations, seed),
            "markov": markov_null_statistic(sequences),
        }

    per_agent = {
        agent: {
            **summary(f"agent:{agent}"),
            "agent_arm_frequencies": [float(v) for v in freqs[agent]],
            "frequencies_from": source[agent],
        }
        for agent in freqs
    }
    pooled = [o for agent in freqs for o in outcomes[f"agent:{agent}"]]
    result: dict[str, Any] = {
        "task": task.to_dict(),
        "seeds": [int(s) for s in trial_seeds],
        "max_steps": int(max_steps),
        "arms_drawn_per_trial": n_laps,
        "perfect_memory": summary("perfect_memory"),
        "memoryless_uniform": summary("memoryless_uniform"),
        "memoryless_agent": {**outcomes_behaviour(pooled), "agents": per_agent},
        "blind_drive": {
            **summary("blind_drive"),
            "speed": speed,
            "tuning_fitness": tuning,
            "tuning_seeds": "tmaze_analysis.reactive.tuning_seeds(20)",
        },
    }
    if twins:
        result["state_reset"] = {a: summary(f"reset:{a}") for a in twins}
        result["memoryless_own_pace"] = {
            a: {**summary(f"own_pace:{a}"), "agent_arm_frequencies": [float(v) for v in freqs[a]]}
            for a in twins
        }
        result["agent_rerun"] = {
            a: summary_of(pair["intact"].outcomes) for a, pair in twins.items()
        }
        result["paired"] = {
            a: {
                **paired_memory_test(
                    [o.reward_sequence for o in pair["intact"].outcomes],
                    [o.reward_sequence for o in pair["state_reset"].outcomes],
                    [o.fitness for o in pair["intact"].outcomes],
                    [o.fitness for o in pair["state_reset"].outcomes],
                    seed,
                ),
                "power": paired_test_power(pair["intact"], freqs[a], max_steps, seed=seed),
            }
            for a, pair in twins.items()
        }
    return result


def summary_of(outcomes: Sequence[TrialOutcome]) -> dict[str, Any]:
    """`outcomes_behaviour` with the per-trial outcomes kept."""
    return {**outcomes_behaviour(outcomes), "trials": outcome_rows(outcomes)}


def fitness_comparison(
    ours: Mapping[str, Any], baseline: Mapping[str, Any], alpha: float = 0.05
) -> str:
    """'above', 'below' or 'not distinguishable from' a baseline's mean fitness (Welch's t-test,
    two-sided); 'n/a' without two trials on each side."""
    a, b = ours, baseline
    sds = (a["fitness_sd"], b["fitness_sd"])
    if min(a["n_trials"], b["n_trials"]) < 2 or not all(v is not None and v == v for v in sds):
        return "n/a"  # an sd is None in JSON and NaN before
    if a["fitness_sd"] == b["fitness_sd"] == 0:
        p = 1.0 if a["fitness_mean"] == b["fitness_mean"] else 0.0
    else:
        p = stats.ttest_ind_from_stats(
            a["fitness_mean"],
            a["fitness_sd"],
            a["n_trials"],
            b["fitness_mean"],
            b["fitness_sd"],
            b["n_trials"],
            equal_var=False,
        ).pvalue
    if p >= alpha:
        return "not distinguishable from"
    return "above" if a["fitness_mean"] > b["fitness_mean"] else "below"


def demo_settings(trials_by_agent: Mapping[str, Sequence[Any]]) -> tuple[list[int], int] | None:
    """The trial seeds of the first agent's trials and the step limit their bags record
    (``max_steps`` in the metadata `tmaze demo` writes), or None when either is unknown or the
    trials disagree on the limit."""
    trials = next(iter(trials_by_agent.values()), [])
    seeds = [t.seed for t in trials]
    limits = {t.metadata.get("max_steps") for ts in trials_by_agent.values() for t in ts}
    if not trials or None in seeds or len(limits) != 1 or None in limits:
        return None
    return [int(s) for s in seeds], int(limits.pop())
