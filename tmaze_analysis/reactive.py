"""Reactive controls: what the body, the reflex and the doors score without memory in a network.

Three controls sit beside every agent (docs/design.md §10.5):

- ``blind_drive``: no network at all, both wheels at one constant speed through the reflex
  (`tmaze_controller.policy.ConstantDrive` under `WithReflex`); the speed is the best of
  `BLIND_SPEEDS` by mean fitness on `tuning_seeds`, which no demo uses, so it is not chosen
  on the seeds it is then scored on;
- ``state_reset``: the agent itself with its network state zeroed at every ``lap_start`` (the
  robot leaving home), trial for trial on the same seeds as the agent, so that each of its
  outcomes pairs with the agent's (`memory.paired_memory_test`). Whatever memory of earlier
  laps the network carries, this twin has none; what its body carries, it keeps;
- ``memoryless_own_pace``: the agent's own laps, at its own lap times, with each lap's arm
  drawn anew from the agent's arm frequencies (`own_pace_trial`): speed and memory are not mixed
  as they are in the oracle's baselines, which drive at the oracle's pace.

The intact agent runs in the same batch as its twin: its outcomes are those of its demo (one
batch row is one trial whatever runs beside it).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tmaze_analysis.intervals import sign_flip_p
from tmaze_analysis.memory import revisit_rate
from tmaze_controller.policy import ConstantDrive, RNNPolicy, WithReflex
from tmaze_sim.batch import DEFAULT_TASK, BatchSimulator
from tmaze_sim.events import RowEvents, TaskEvent
from tmaze_sim.outcome import TrialOutcome
from tmaze_sim.rollout import Policy, run_trials
from tmaze_sim.task import N_ARMS, task_fitness
from tmaze_sim.task_config import TaskConfig

# rad/s, up to the e-puck's 6.28: the blind robot's best lies inside the grid in every task of
# docs/task-calibration.md
BLIND_SPEEDS = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 6.0)
TUNING_SEED_START = 1_000_000  # above every demo seed of a --seed below 1000 (seed * 1000 + i)
OWN_PACE_STREAM = 2  # beside baselines.PERFECT_STREAM and MEMORYLESS_STREAM


def tuning_seeds(n: int) -> np.ndarray:
    """(n,) trial seeds on which the blind robot's speed is chosen."""
    return TUNING_SEED_START + np.arange(n, dtype=np.int64)


@dataclass
class Run:
    """Outcomes of trials run in process, with each trial's task events in order."""

    outcomes: list[TrialOutcome]
    events: list[list[TaskEvent]]


def run_with_events(
    sim: BatchSimulator,
    policy: Policy,
    seeds: np.ndarray,
    on_lap_start: Callable[[np.ndarray], None] | None = None,
) -> Run:
    """Run every row of `sim` to its end, keeping each trial's events; `on_lap_start(rows)` is
    called after a step whose events start a lap in those rows, before the policy reads that
    step's readings."""
    events: list[list[TaskEvent]] = [[] for _ in range(sim.n)]

    def on_events(step_events: RowEvents) -> None:
        lap_rows = []
        for row, event in step_events:
            events[row].append(event)
            if event["event"] == "lap_start":
                lap_rows.append(row)
        if lap_rows and on_lap_start is not None:
            on_lap_start(np.asarray(lap_rows, np.int64))

    outcomes = run_trials(sim, policy, np.asarray(seeds, np.int64), on_events=on_events)
    return Run(outcomes, events)


def blind_drive(
    seeds: Sequence[int] | np.ndarray,
    max_steps: int,
    speeds: Sequence[float] = BLIND_SPEEDS,
    n_tuning: int = 20,
    nthread: int = 0,
    task: TaskConfig = DEFAULT_TASK,
) -> tuple[float, dict[str, float], Run]:
    """The blind robot: its speed (the best mean fitness on `tuning_seeds(n_tuning)`, every
    speed in one batch), every speed's tuning fitness, and its run on `seeds`."""
    tune = tuning_seeds(n_tuning)
    grid = np.repeat(np.asarray(speeds, float), n_tuning)
    run = constant_drive(grid, np.tile(tune, len(speeds)), max_steps, nthread, task)
    fitness = np.array([o.fitness for o in run.outcomes]).reshape(len(speeds), n_tuning)
    tuning = {str(float(s)): float(f) for s, f in zip(speeds, fitness.mean(axis=1), strict=True)}
    best = float(speeds[int(np.argmax(fitness.mean(axis=1)))])
    seeds = np.asarray(seeds, np.int64)
    return best, tuning, constant_drive(np.full(len(seeds), best), seeds, max_steps, nthread, task)


def constant_drive(
    speeds: np.ndarray,
    seeds: np.ndarray,
    max_steps: int,
    nthread: int = 0,
    task: TaskConfig = DEFAULT_TASK,
) -> Run:
    """The blind robot at speeds[i] on seeds[i], through the reflex, in one batch."""
    sim = BatchSimulator(len(seeds), max_steps=max_steps, nthread=nthread, task=task)
    return run_with_events(sim, WithReflex(ConstantDrive(speeds), len(seeds), task), seeds)


def agent_twins(
    genomes: Mapping[str, np.ndarray],
    seeds: Sequence[int] | np.ndarray,
    max_steps: int,
    nthread: int = 0,
    task: TaskConfig = DEFAULT_TASK,
) -> dict[str, dict[str, Run]]:
    """{agent: {"intact": run, "state_reset": run}}, every agent and twin on `seeds`, one batch:
    the intact rows first, then the twins, whose network state is zeroed at each lap start."""
    seeds = np.asarray(seeds, np.int64)
    names = list(genomes)
    stacked = np.stack([np.asarray(genomes[a], float) for a in names])
    k, g = len(seeds), len(names)
    policy = RNNPolicy(np.concatenate([stacked, stacked]), rows_per_genome=k, task=task)
    sim = BatchSimulator(2 * g * k, max_steps=max_steps, nthread=nthread, task=task)

    def reset_twins(rows: np.ndarray) -> None:
        policy.controller.zero_state(rows[rows >= g * k])

    run = run_with_events(sim, policy, np.tile(seeds, 2 * g), reset_twins)

    def part(block: int) -> Run:
        return Run(
            run.outcomes[block * k : (block + 1) * k], run.events[block * k : (block + 1) * k]
        )

    return {a: {"intact": part(i), "state_reset": part(g + i)} for i, a in enumerate(names)}


# --- the agent's own pace ----------------------------------------------------------------


@dataclass(frozen=True)
class LapTimes:
    """One lap of a trial, in steps: its start; the reward entry and the return home, each
    counted from the start (None: not reached); its length to the next lap's start (None for a
    trial's last lap)."""

    start: int
    reward: int | None
    home: int | None
    length: int | None


def lap_times(events: Sequence[TaskEvent]) -> list[LapTimes]:
    """A trial's laps from its task events (the first reward entry of a lap counts)."""
    starts = [int(e["step"]) for e in events if e["event"] == "lap_start"]
    laps = []
    for i, start in enumerate(starts):
        end = starts[i + 1] if i + 1 < len(starts) else None
        inside = [
            e for e in events if start < int(e["step"]) and (end is None or int(e["step"]) <= end)
        ]

        def first(name: str, inside: list[TaskEvent] = inside, start: int = start) -> int | None:
            return next((int(e["step"]) - start for e in inside if e["event"] == name), None)

        laps.append(
            LapTimes(
                start,
                first("reward"),
                first("route_completed"),
                None if end is None else end - start,
            )
        )
    return laps


Chooser = Callable[[set[int], np.random.Generator], int]


def memoryless_chooser(p: np.ndarray) -> Chooser:
    """Each lap's arm (1..4) drawn from frequencies p, whatever was visited."""
    p = np.asarray(p, float)
    return lambda visited, rng: int(rng.choice(N_ARMS, p=p)) + 1


def perfect_chooser(visited: set[int], rng: np.random.Generator) -> int:
    """An arm not visited yet, uniformly (the trial ends once all four are)."""
    left = [a for a in range(1, N_ARMS + 1) if a not in visited]
    return int(left[rng.integers(len(left))])


def home_dwell(laps_by_trial: Sequence[Sequence[LapTimes]]) -> int:
    """Median steps from coming home to leaving again, over the laps that did both (a finished
    trial's last lap gets it to end; 0 without such a lap)."""
    dwell = [
        lap.length - lap.home
        for laps in laps_by_trial
        for lap in laps[:-1]
        if lap.home is not None and lap.length is not None
    ]
    return int(np.median(dwell)) if dwell else 0


def own_pace_trial(
    laps: Sequence[LapTimes],
    pool: Sequence[LapTimes],
    choose: Chooser,
    rng: np.random.Generator,
    max_steps: int,
    dwell: int,
    ended_home: bool,
    seed: int | None = None,
    task: TaskConfig = DEFAULT_TASK,
) -> TrialOutcome:
    """A chooser's trial at an agent's pace: the agent's own laps in order, each lap with a
    reward entry entering the chooser's arm instead; once they are used up (the agent finished
    sooner), laps drawn from `pool` (whole laps of the agent's trials). Ends as the task ends a
    trial: home with all four arms, or at `max_steps`. `ended_home`: the agent's trial ended at
    home (all four arms), so its last lap gets the median dwell there and the chooser goes on.
    Scored as `task` scores a trial (its repeat penalty and time term)."""
    sequence: list[int] = []
    routes = 0
    t = laps[0].start if laps else max_steps
    own = list(laps)
    if ended_home and own and own[-1].length is None and own[-1].home is not None:
        own[-1] = LapTimes(own[-1].start, own[-1].reward, own[-1].home, own[-1].home + dwell)
    i = 0
    while t < max_steps:
        if i < len(own):
            lap = own[i]
        elif pool:
            lap = pool[int(rng.integers(len(pool)))]
        else:
            break
        i += 1
        visited = set(sequence)
        if lap.reward is not None and t + lap.reward <= max_steps:
            sequence.append(choose(visited, rng))
            if lap.home is not None and t + lap.home <= max_steps:
                routes += 1
                if len(set(sequence)) == N_ARMS:
                    t += lap.home
                    break
        if lap.length is None:
            t = max_steps
            break
        t += lap.length
    rewards = len(set(sequence))
    repeats = len(sequence) - rewards
    steps = int(min(t, max_steps))
    fitness = task_fitness(
        np.array([rewards]),
        np.array([routes]),
        np.array([len(sequence)]),
        np.array([repeats]),
        np.array([steps]),
        max_steps,
        task,
    )
    return TrialOutcome(
        seed=seed,
        fitness=float(fitness[0]),
        rewards=rewards,
        repeats=repeats,
        reward_visits=len(sequence),
        routes_completed=routes,
        steps=steps,
        reward_sequence=sequence,
    )


@dataclass(frozen=True)
class AgentPace:
    """An agent's run as `own_pace_trial` reads it: each trial's laps, the pool of whole laps,
    the median dwell at home and whether each trial ended at home with all four arms."""

    laps: list[list[LapTimes]]
    pool: list[LapTimes]
    dwell: int
    ended_home: list[bool]

    @classmethod
    def of(cls, run: Run, max_steps: int) -> AgentPace:
        laps = [lap_times(e) for e in run.events]
        return cls(
            laps,
            [lap for trial in laps for lap in trial if lap.length is not None],
            home_dwell(laps),
            [o.rewards == N_ARMS and o.steps < max_steps for o in run.outcomes],
        )


def own_pace_trials(
    run: Run,
    choose: Chooser,
    max_steps: int,
    stream: int = OWN_PACE_STREAM,
    task: TaskConfig = DEFAULT_TASK,
) -> list[TrialOutcome]:
    """`own_pace_trial` for every trial of an agent's run, each with a generator seeded by
    (stream, the trial seed)."""
    pace = AgentPace.of(run, max_steps)
    out = []
    for trial, ended, outcome in zip(pace.laps, pace.ended_home, run.outcomes, strict=True):
        rng = np.random.default_rng([stream, int(outcome.seed or 0)])
        out.append(
            own_pace_trial(
                trial,
                pace.pool,
                choose,
                rng,
                max_steps,
                pace.dwell,
                ended,
                outcome.seed,
                task,
            )
        )
    return out


def outcome_rows(outcomes: Sequence[TrialOutcome]) -> list[dict[str, Any]]:
    """Per-trial outcomes as results.json keeps them: seed, fitness, steps, arm sequence."""
    return [
        {
            "seed": o.seed,
            "fitness": o.fitness,
            "steps": o.steps,
            "reward_sequence": list(o.reward_sequence),
        }
        for o in outcomes
    ]


def paired_test_power(
    run: Run,
    p: np.ndarray,
    max_steps: int,
    n_trials: Sequence[int] = (5, 10, 20, 40),
    n_sets: int = 200,
    alpha: float = 0.05,
    seed: int = 0,
) -> dict[str, Any]:
    """How often the paired revisit test (`memory.paired_memory_test`'s ``p_paired``) detects
    perfect memory against a memoryless chooser with frequencies p, both at the agent's pace:
    per size n, `n_sets` sets of n trials drawn from the agent's (their laps kept), each trial
    run by both choosers, the share of sets with p < alpha; ``n_for_80_percent`` is the least
    size tried that reaches 0.8 (None if none does)."""
    pace = AgentPace.of(run, max_steps)
    memoryless = memoryless_chooser(p)
    rng = np.random.default_rng([OWN_PACE_STREAM, seed])
    power = {}
    for n in n_trials:
        hits = 0
        for _ in range(n_sets):
            d = []
            for i in rng.integers(len(pace.laps), size=n):
                good, bad = (
                    own_pace_trial(
                        pace.laps[i],
                        pace.pool,
                        choose,
                        rng,
                        max_steps,
                        pace.dwell,
                        pace.ended_home[i],
                    )
                    for choose in (perfect_chooser, memoryless)
                )
                d.append(revisit_rate(bad.reward_sequence) - revisit_rate(good.reward_sequence))
            hits += sign_flip_p(d, n_flips=999, seed=int(rng.integers(2**31))) < alpha
        power[str(n)] = hits / n_sets
    reached = [n for n in n_trials if power[str(n)] >= 0.8]
    return {
        "power": power,
        "n_sets": n_sets,
        "alpha": alpha,
        "n_for_80_percent": min(reached, default=None),
    }
