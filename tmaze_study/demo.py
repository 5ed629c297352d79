"""Demo trials of one genome on the fast evaluator, one bag per trial (docs/design.md §9).

    summary = record_demo("best_genome.npy", n_trials=20, out_dir="demo")  # demo/trial_000/ ...

The N trials run together in one batch; an ``on_step`` hook copies every step's rows into
arrays preallocated per trial (no per-step Python objects), and each trial is then written by
``write_trial_bag`` with the topics, types and QoS of the live ROS graph, on its simulation clock.

Trial seeds: trial i of ``--seed s`` has trial seed ``s * 1000 + i`` (i < 1000), so
``tmaze trial --genome G --seed <that>`` replays one trial alone, and ``tmaze ablate`` with the
same ``--seed`` runs the same trials (its ``none`` condition is this demo). Ablation shuffles are
seeded from (``--seed``, trial seed).

Each trial's bag follows the recording convention of ``tmaze_analysis.bag.trial`` (its docstring),
which a bag recorded from the live graph follows too.

The agent is recorded in each bag's metadata (``custom_data``): ``agent`` (``--agent``, default
the genome file's name, see ``agent_names``), the genome file and its SHA-256, trial index and
seed, ablation and its seed, and the step limit. ``tmaze analyze`` names agents from it.
"""

from __future__ import annotations

import logging
import os
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from tmaze_analysis.bag import BagError, write_trial_bag
from tmaze_analysis.records import TrialRecord
from tmaze_controller.ablation import Ablation, parse_ablation
from tmaze_controller.genome import N_NEURONS, file_sha256, load_genome
from tmaze_controller.policy import RNNPolicy
from tmaze_sim import robot
from tmaze_sim.batch import DEFAULT_TASK, BatchSimulator, Readings
from tmaze_sim.errors import UserError
from tmaze_sim.events import RowEvents, TaskEvent
from tmaze_sim.outcome import TrialOutcome
from tmaze_sim.robot import CAMERA_HEIGHT, CAMERA_WIDTH
from tmaze_sim.rollout import run_trials
from tmaze_sim.task_config import TIMEOUT_STEPS, TaskConfig

_log = logging.getLogger(__name__)

SEED_STRIDE = 1000  # trial seeds of one --seed: seed * SEED_STRIDE + i, i < SEED_STRIDE
BAG_PREFIX = "trial_"


def demo_trial_seeds(seed: int, n_trials: int) -> np.ndarray:
    """(n_trials,) int64 trial seeds ``seed * 1000 + i`` (see the module docstring)."""
    if seed < 0:
        raise UserError(f"--seed must be >= 0, got {seed}")
    if not 1 <= n_trials <= SEED_STRIDE:
        raise UserError(f"--trials must be between 1 and {SEED_STRIDE}, got {n_trials}")
    return seed * SEED_STRIDE + np.arange(n_trials, dtype=np.int64)


def agent_names(paths: Sequence[str | os.PathLike[str]]) -> list[str]:
    """Short distinct names for genome files: the file name without suffix, with as many parent
    directories in front (joined by ``-``) as it takes to tell the files apart, so that
    ``run_0/best_genome.npy`` and ``run_1/best_genome.npy`` become ``run_0-best_genome`` and
    ``run_1-best_genome``. Names are safe as file names."""
    parts = [Path(p).resolve().with_suffix("").parts for p in paths]
    if len(set(parts)) != len(parts):
        raise UserError(f"the same genome file is given twice: {[str(p) for p in paths]}")
    depth = 1
    while len({q[-depth:] for q in parts}) < len(parts):
        depth += 1
    return ["-".join(q[-depth:]) for q in parts]


def bag_names(n_trials: int) -> list[str]:
    """``trial_000`` ...: zero-padded, so that name order (how bags are read) is trial order."""
    width = max(3, len(str(n_trials - 1)))
    return [f"{BAG_PREFIX}{i:0{width}d}" for i in range(n_trials)]


@dataclass
class DemoRecording:
    """Per-step arrays of N trials as (N, max_steps, ...); trial i's first ``outcomes[i].steps``
    rows are its recorded steps. ``events[i]`` are trial i's task events in order."""

    pose: np.ndarray
    twist: np.ndarray
    ranges: np.ndarray
    accel: np.ndarray
    image: np.ndarray
    wheel: np.ndarray
    activity: np.ndarray
    events: list[list[TaskEvent]]
    outcomes: list[TrialOutcome] = field(default_factory=list)

    @classmethod
    def empty(cls, n: int, max_steps: int) -> DemoRecording:
        """Arrays for n trials of up to max_steps steps; np.zeros maps pages lazily, so the
        steps a trial that ends early never reaches cost no memory."""
        shape = (n, max_steps)
        return cls(
            pose=np.zeros((*shape, 3)),
            twist=np.zeros((*shape, 2)),
            ranges=np.zeros((*shape, robot.N_IR), np.float32),
            accel=np.zeros((*shape, 3)),
            image=np.zeros((*shape, CAMERA_HEIGHT, CAMERA_WIDTH), np.uint8),
            wheel=np.zeros((*shape, 2)),
            activity=np.zeros((*shape, N_NEURONS)),
            events=[[] for _ in range(n)],
        )

    @property
    def steps(self) -> np.ndarray:
        """(N,) recorded steps per trial."""
        return np.array([o.steps for o in self.outcomes], np.int64)

    def trial(self, i: int, metadata: dict[str, Any] | None = None) -> TrialRecord:
        """Trial i as a TrialRecord (views of the arrays), events framed by episode_start/end."""
        o = self.outcomes[i]
        s, seed = o.steps, o.seed
        assert seed is not None, "run_trials' outcomes carry their trial seeds"
        events = [
            {"event": "episode_start", "step": 0, "seed": seed, "stamp_ns": 0},
            *self.events[i],
            o.end_event(),
        ]
        return TrialRecord(
            seed=seed,
            pose=self.pose[i, :s],
            twist=self.twist[i, :s],
            ranges=self.ranges[i, :s],
            accel=self.accel[i, :s],
            images=self.image[i, :s],
            wheel=self.wheel[i, :s],
            activity=self.activity[i, :s],
            events=events,
            dt=robot.CONTROL_PERIOD,
            metadata=metadata,
        )


class _StepRecorder:
    """The rollout's on_step hook: copies step k's rows into the recording."""

    def __init__(self, recording: DemoRecording, policy: RNNPolicy, progress: tqdm) -> None:
        self.recording = recording
        self.policy = policy
        self.progress = progress

    def __call__(
        self,
        step: int,
        ids: np.ndarray,
        readings: Readings,
        wheels: np.ndarray,
        events: RowEvents,
    ) -> None:
        r = self.recording
        r.pose[ids, step] = readings.pose
        r.twist[ids, step] = readings.twist
        r.ranges[ids, step] = readings.ranges
        r.accel[ids, step] = readings.accel
        r.image[ids, step] = readings.image
        r.wheel[ids, step] = wheels
        # The policy has just answered step k's readings: its activities are step k's.
        r.activity[ids, step] = self.policy.activities[ids]
        for row, event in events:
            r.events[row].append(event)
        self.progress.update(1)
        self.progress.set_postfix(running=len(ids), refresh=False)


def run_demo_trials(
    genome: np.ndarray,
    seeds: np.ndarray,
    max_steps: int,
    ablation: str | Ablation = Ablation.NONE,
    ablation_seed: int = 0,
    *,
    nthread: int = 0,
    progress: bool = True,
    task: TaskConfig = DEFAULT_TASK,
) -> DemoRecording:
    """Run one genome on every trial seed together and record every step in memory.

    The fast evaluator's batch simulator and RNN policy, composed here rather than through
    ``FastEvaluator.run`` because the hook must read the policy's activities at every step, and
    ``run`` creates its policy where a hook cannot reach it.
    """
    if max_steps < 1:
        raise UserError(f"--steps must be at least 1, got {max_steps}")
    seeds = np.asarray(seeds, np.int64).reshape(-1)
    n = len(seeds)
    sim = BatchSimulator(n, max_steps=max_steps, nthread=nthread, task=task)
    policy = RNNPolicy(
        np.asarray(genome)[None],
        rows_per_genome=n,
        ablation=ablation,
        ablation_seed=ablation_seed,
        task=task,
    )
    policy.trial_seeds = seeds
    recording = DemoRecording.empty(n, max_steps)
    desc = f"demo: {n} trials"
    with tqdm(total=max_steps, desc=desc, unit="step", disable=not progress) as bar:
        recording.outcomes = run_trials(sim, policy, seeds, _StepRecorder(recording, policy, bar))
    return recording


@dataclass
class DemoSummary:
    """What ``record_demo`` wrote and how fast."""

    out_dir: Path
    bags: list[Path]
    outcomes: list[TrialOutcome]
    steps_recorded: int
    simulate_s: float
    write_s: float

    @property
    def steps_per_s(self) -> float:
        """Control steps recorded per second of wall time, simulation and writing together."""
        return self.steps_recorded / max(self.simulate_s + self.write_s, 1e-9)


def _check_out_dir(out_dir: Path, names: Sequence[str], overwrite: bool) -> None:
    """Fail before simulating when bags would be overwritten; warn about foreign trial bags."""
    if not out_dir.exists():
        return
    if not out_dir.is_dir():
        raise BagError(f"{out_dir} exists and is not a directory")
    existing = sorted(p.name for p in out_dir.iterdir() if p.name.startswith(BAG_PREFIX))
    if existing and not overwrite:
        raise BagError(
            f"{out_dir} already holds trial bags ({', '.join(existing[:3])}"
            f"{' ...' if len(existing) > 3 else ''}); choose another --out or pass --overwrite"
        )
    if stale := sorted(set(existing) - set(names)):
        _log.warning(
            "%s keeps %d trial bags of an earlier demo (%s ...), which tmaze analyze %s would "
            "read as well",
            out_dir,
            len(stale),
            stale[0],
            out_dir,
        )


def record_demo(
    genome_path: str | os.PathLike[str],
    n_trials: int,
    out_dir: str | os.PathLike[str],
    *,
    max_steps: int = TIMEOUT_STEPS,
    seed: int = 0,
    ablation: str | Ablation = Ablation.NONE,
    agent: str | None = None,
    overwrite: bool = False,
    nthread: int = 0,
    progress: bool = True,
    task: TaskConfig = DEFAULT_TASK,
) -> DemoSummary:
    """Run and record ``n_trials`` demo trials of the genome in ``genome_path`` to
    ``out_dir/trial_<i>/`` (see the module docstring); returns what was written."""
    genome_path = Path(genome_path)
    genome = load_genome(genome_path)
    ablation = parse_ablation(ablation)
    seeds = demo_trial_seeds(seed, n_trials)
    out_dir = Path(out_dir)
    names = bag_names(n_trials)
    _check_out_dir(out_dir, names, overwrite)

    start = time.perf_counter()
    recording = run_demo_trials(
        genome,
        seeds,
        max_steps,
        ablation,
        ablation_seed=seed,
        nthread=nthread,
        progress=progress,
        task=task,
    )
    simulated = time.perf_counter()

    common = {
        "agent": agent or agent_names([genome_path])[0],
        "genome": str(genome_path.resolve()),
        "genome_sha256": file_sha256(genome_path),
        "ablation": ablation.value,
        "ablation_seed": seed,
        "demo_seed": seed,
        "max_steps": max_steps,
        "task": task.to_dict(),
        "recorded_by": "tmaze demo",
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    bags = []
    for i, name in enumerate(tqdm(names, desc="writing bags", unit="bag", disable=not progress)):
        ours = overwrite or not (out_dir / name).exists()
        try:
            bags.append(
                write_trial_bag(
                    out_dir / name,
                    recording.trial(i, {**common, "trial": i, "trial_seed": int(seeds[i])}),
                    overwrite=overwrite,
                )
            )
        except BaseException:
            # a signal or a full disk mid-bag: no half-written trial for tmaze analyze to read
            if ours:
                shutil.rmtree(out_dir / name, ignore_errors=True)
            raise
    written = time.perf_counter()
    return DemoSummary(
        out_dir=out_dir,
        bags=bags,
        outcomes=recording.outcomes,
        steps_recorded=int(recording.steps.sum()),
        simulate_s=simulated - start,
        write_s=written - simulated,
    )
