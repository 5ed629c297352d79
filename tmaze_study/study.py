"""The whole study end to end, in resumable stages (`tmaze reproduce` runs it).

    OUT/study.json                the study's configuration (a rerun must match it)
    OUT/evolution/run_<k>/        evolution runs (checkpointed every generation)
    OUT/agents/agent_<k>.npy      the best genome of each run
    OUT/demo/agent_<k>/trial_<i>/ 20 demo trials per agent, as bags
    OUT/ablation/                 the seven ablation conditions per agent
    OUT/report/                   results.json, figures, report.html, report.md

Each stage writes OUT/stages/<stage>.done when it finishes; a rerun skips finished stages and
continues the unfinished one (evolution from its checkpoint, demos from the first missing bag).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from tmaze_controller.ablation import Ablation
from tmaze_evolver.checkpoint import atomic_write_bytes, config_differences, read_json
from tmaze_evolver.config import PRESETS, EvolutionConfig, evolution_config, migrate_config
from tmaze_evolver.run import agent_genome_file, estimate_duration, format_duration
from tmaze_sim.errors import UserError
from tmaze_sim.task_config import (
    TASK_PRESETS,
    TIMEOUT_STEPS,
    TaskConfig,
    task_config_from_dict,
    task_with_settings,
)

STAGES = ("evolution", "agents", "demo", "ablation", "report")
DEMO_TRIALS = 20  # docs/design.md §10: the first 15 build the references, the last 5 are tested
DEMO_STEPS_PER_S = 4_000  # recorded control steps per second (simulation + bag writing)
ABLATION_STEPS_PER_S = 8_000  # weight ablations reshuffle a matrix at every step
CONTROL_STEPS_PER_S = 30_000  # the baselines' and reactive controls' batches, at most this many
POWER_SECONDS_PER_AGENT = 20.0  # the paired test's power, 200 sets at four sizes


def reactive_control_steps(agents: int, trials: int) -> int:
    """Trials the report's baselines and controls run (each at most the demo's steps): the blind
    robot's speed grid on 20 tuning seeds and its trials, the oracle's baselines and paths, each
    agent's own-frequency baseline, rerun and state-reset twin."""
    from tmaze_analysis.reactive import BLIND_SPEEDS

    return len(BLIND_SPEEDS) * 20 + trials + 3 * trials + agents * 3 * trials


@dataclass(frozen=True)
class StudyConfig:
    """One study: an evolution preset, then demos and ablations of each run's best agent."""

    evolution: EvolutionConfig
    demo_trials: int = DEMO_TRIALS
    demo_steps: int = TIMEOUT_STEPS
    ablation_trials: int = 20
    ablation_steps: int = TIMEOUT_STEPS
    seed: int = 0
    agents: str | None = None  # a directory of bundled runs: evolution is skipped

    def to_dict(self) -> dict:
        """The study as study.json holds it; the evolution's trial timeout is repeated at the
        top level beside the demo's and the ablation's, so the three read side by side."""
        return {**asdict(self), "max_steps": self.evolution.max_steps}


# The overrides of the evolution preset that `tmaze reproduce` offers (of
# tmaze_evolver.config.OVERRIDES); with its preset, they make the study's evolution.
STUDY_OVERRIDES = ("runs", "generations")


STUDY_PRESETS: dict[str, StudyConfig] = {
    # plumbing, for CI and a first look: well under a minute
    "smoke": StudyConfig(PRESETS["smoke"], demo_steps=60, ablation_trials=2, ablation_steps=60),
    # a first look on a 2-core machine in about 15 minutes; trials as long as the paper's
    "quick": StudyConfig(PRESETS["quick"], ablation_trials=10),
    # the paper's protocol: 5 runs x 200 generations, 20 demo trials and 20 ablation trials each
    "paper": StudyConfig(PRESETS["paper"]),
}


def bundled_runs(agents_dir: str | Path) -> list[Path]:
    """The run_<k>/ directories of a directory of bundled agents, each checked: its agent
    genome loads and its generations.csv reads (a constructed network has none,
    tmaze_study.construct). A ValueError names the first that does not."""
    from tmaze_analysis.curves import read_generations
    from tmaze_controller.genome import load_genome
    from tmaze_study.construct import is_constructed

    root = Path(agents_dir)
    if not root.is_dir():
        raise UserError(f"--agents {root}: not a directory")
    runs = sorted(
        (d for d in root.iterdir() if d.is_dir() and d.name.startswith("run_")),
        key=lambda d: d.name,
    )
    if not runs:
        raise UserError(f"--agents {root}: no run_<k>/ directories")
    for run in runs:
        try:
            load_genome(agent_genome_file(run))
            if not is_constructed(run):
                read_generations(run)
        except (OSError, ValueError, KeyError, IndexError) as exc:
            raise UserError(f"--agents: {run} is not a bundled run: {exc}") from None
    return runs


def estimate(study: StudyConfig) -> dict[str, float]:
    """Seconds each stage should take on this machine class (upper bounds: trials may end early)."""
    agents = study.evolution.runs
    return {
        "evolution": 0.0 if study.agents else estimate_duration(study.evolution),
        "demo": agents * study.demo_trials * study.demo_steps / DEMO_STEPS_PER_S,
        "ablation": len(Ablation)
        * agents
        * study.ablation_trials
        * study.ablation_steps
        / ABLATION_STEPS_PER_S,
        "report": 10.0
        + 2.0 * agents * study.demo_trials * study.demo_steps / 100_000
        + reactive_control_steps(agents, study.demo_trials) * study.demo_steps / CONTROL_STEPS_PER_S
        + POWER_SECONDS_PER_AGENT * agents,
    }


class Study:
    """The stages of one study in one output directory."""

    def __init__(self, study: StudyConfig, out: Path, progress: bool = True) -> None:
        self.study, self.out, self.progress = study, Path(out), progress
        self._check_config()

    def _check_config(self) -> None:
        path = self.out / "study.json"
        mine = json.loads(json.dumps(self.study.to_dict()))
        if path.exists():
            theirs = read_json(path)
            if not isinstance(theirs, dict):
                raise UserError(f"{path}: not a study's record (a JSON {type(theirs).__name__})")
            if isinstance(theirs.get("evolution"), dict):  # written by an earlier version?
                theirs["evolution"] = migrate_config(theirs["evolution"])
            diff = config_differences(theirs, mine)
            if diff:
                raise UserError(
                    f"{self.out} holds a different study ({', '.join(diff)} differ); "
                    "choose another --out or the same preset and options"
                )
        else:
            self.out.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(path, json.dumps(mine, indent=2).encode())

    def done(self, stage: str) -> bool:
        return (self.out / "stages" / f"{stage}.done").exists()

    def _mark(self, stage: str, seconds: float) -> None:
        d = self.out / "stages"
        d.mkdir(exist_ok=True)
        atomic_write_bytes(d / f"{stage}.done", json.dumps({"seconds": round(seconds, 1)}).encode())

    @property
    def run_dirs(self) -> list[Path]:
        """Where each run's generations.csv and agent are: the study's own, or bundled ones."""
        if self.study.agents:
            return bundled_runs(self.study.agents)
        return [self.out / "evolution" / f"run_{k}" for k in range(self.study.evolution.runs)]

    @property
    def agent_files(self) -> list[Path]:
        return [self.out / "agents" / f"agent_{k}.npy" for k in range(self.study.evolution.runs)]

    def run(self) -> int:
        """Run what is not done yet; 0 when the report is written, 130 when interrupted."""
        est = estimate(self.study)
        left = sum(v for s, v in est.items() if not self.done(s))
        print(
            f"tmaze reproduce: {self.out} — estimated {format_duration(left)} still to run ("
            + ", ".join(f"{s} {format_duration(v)}" for s, v in est.items() if not self.done(s))
            + ")",
            flush=True,
        )
        # in STAGES' order; a stage returns False when it was interrupted
        stages: dict[str, Callable[[], bool | None]] = dict(
            zip(
                STAGES,
                (
                    self._stage_evolution,
                    self._stage_agents,
                    self._stage_demo,
                    self._stage_ablation,
                    self._stage_report,
                ),
                strict=True,
            )
        )
        for stage, run_stage in stages.items():
            if self.done(stage):
                print(f"[{stage}] done already, skipped", flush=True)
                continue
            print(f"[{stage}] starting (about {format_duration(est.get(stage, 0.0))})", flush=True)
            t0 = time.perf_counter()
            if run_stage() is False:
                print(f"[{stage}] interrupted; rerun the same command to continue", file=sys.stderr)
                return 130
            self._mark(stage, time.perf_counter() - t0)
            print(f"[{stage}] finished in {format_duration(time.perf_counter() - t0)}", flush=True)
        print(f"report: {self.out / 'report' / 'report.html'}")
        return 0

    # --- stages --------------------------------------------------------------------------
    def _stage_evolution(self) -> bool:
        if self.study.agents:
            print(
                f"[evolution] skipped: {len(self.run_dirs)} bundled run(s) in {self.study.agents}",
                flush=True,
            )
            return True
        from tmaze_evolver.fast import FastEvaluator
        from tmaze_evolver.run import run_evolution

        summaries = run_evolution(
            self.study.evolution,
            self.out / "evolution",
            FastEvaluator(task=self.study.evolution.task),
            resume=True,
            progress=self.progress,
        )
        return len(summaries) == self.study.evolution.runs and all(s.completed for s in summaries)

    def _stage_agents(self) -> None:
        """Each run's agent is its validated choice (tmaze_evolver.validation)."""
        from tmaze_controller.genome import load_genome, save_genome

        (self.out / "agents").mkdir(exist_ok=True)
        for run, dest in zip(self.run_dirs, self.agent_files, strict=True):
            save_genome(dest, load_genome(agent_genome_file(run)))

    def _stage_demo(self) -> None:
        from tmaze_study.demo import record_demo

        for path in self.agent_files:
            out = self.out / "demo" / path.stem
            if (out / "demo.done").exists():
                continue
            record_demo(
                path,
                self.study.demo_trials,
                out,
                max_steps=self.study.demo_steps,
                seed=self.study.seed,
                agent=path.stem,
                overwrite=True,
                progress=self.progress,
                task=self.study.evolution.task,
            )
            (out / "demo.done").write_text("")

    def _stage_ablation(self) -> None:
        import numpy as np

        from tmaze_controller.genome import load_genome
        from tmaze_study.ablation_run import run_ablations, write_ablation_results

        genomes = np.stack([load_genome(p) for p in self.agent_files])
        result = run_ablations(
            genomes,
            [p.stem for p in self.agent_files],
            self.study.ablation_trials,
            self.study.ablation_steps,
            self.study.seed,
            progress=self.progress,
            task=self.study.evolution.task,
        )
        write_ablation_results(result, self.out / "ablation", self.agent_files)

    def _stage_report(self) -> None:
        from tmaze_analysis.agents import load_agents
        from tmaze_analysis.reactive import tuning_seeds
        from tmaze_analysis.report import analyze, print_summary
        from tmaze_controller.genome import load_genome
        from tmaze_evolver.run import derive_run_seed
        from tmaze_study.ablation_run import read_ablation_trials, values_by_condition
        from tmaze_study.demo import demo_trial_seeds

        agents = load_agents(
            [self.out / "demo" / p.stem for p in self.agent_files],
            n_train=15,
            progress=self.progress,
        )
        from tmaze_study.construct import is_constructed

        runs = [r for r in self.run_dirs if not is_constructed(r)]  # evolved: they have curves
        ablation_trials = read_ablation_trials(self.out / "ablation")
        demo_seeds = demo_trial_seeds(self.study.seed, self.study.demo_trials)
        genomes = {p.stem: load_genome(p) for p in self.agent_files}
        evo = self.study.evolution
        results = analyze(
            agents,
            self.out / "report",
            run_dirs=runs or None,
            ablation=values_by_condition(ablation_trials),
            baseline_seeds=demo_seeds,
            baseline_steps=self.study.demo_steps,
            genomes={a: genomes[a] for a in agents},
            task=self.study.evolution.task,
            provenance={
                "study": self.study.to_dict(),
                "seeds": {
                    "evolution_runs": [derive_run_seed(evo.seed, k) for k in range(evo.runs)]
                    if not self.study.agents
                    else "bundled runs: each run's config.json",
                    "demo": [int(x) for x in demo_seeds],
                    "baselines": [int(x) for x in demo_seeds],
                    "blind_drive_tuning": [int(x) for x in tuning_seeds(20)],
                    "ablation": sorted({int(r["seed"]) for r in ablation_trials}),
                },
                "ablation_trials": ablation_trials,
            },
        )
        print_summary(results, self.out / "report")


def study_for(
    preset: str,
    agents: str | None = None,
    task: str | None = None,
    settings: Sequence[str] = (),
    **overrides: int | None,
) -> StudyConfig:
    """A study preset with evolution overrides (runs, generations, ...) applied, in the task
    preset named (default paper) with `settings` (``KNOB=VALUE``, `--set`) on top; with
    `agents`, a directory of bundled runs, the study starts from their agents (one per run), in
    the task they were evolved in, which a task or settings that make another are refused
    against."""
    study = STUDY_PRESETS[preset]
    evo = {k: v for k, v in overrides.items() if v is not None}
    asked = task is not None or bool(settings)
    chosen = task_with_settings(TASK_PRESETS[task or "paper"], settings) if asked else None
    if agents is not None:
        root = str(Path(agents).resolve())
        runs = bundled_runs(root)
        evo["runs"] = len(runs)
        study = replace(study, agents=root)
        evolved_in = bundled_task(runs)
        # --set alone applies to the agents' own task
        chosen = task_with_settings(evolved_in if task is None else TASK_PRESETS[task], settings)
        if chosen != evolved_in:
            raise UserError(
                f"--task/--set: the agents in {agents} were evolved in the task "
                f"{evolved_in.changed() or 'paper'}, not {chosen.changed() or 'paper'}"
            )
    if evo:
        study = replace(study, evolution=evolution_config(study.evolution, evo))
    if chosen is not None:
        study = replace(study, evolution=replace(study.evolution, task=chosen))
    return study


def bundled_task(runs: list[Path]) -> TaskConfig:
    """The task bundled runs were evolved in (their config.json; one from before the task was
    recorded: the default); a ValueError where the runs disagree."""
    tasks = []
    for run in runs:
        path = run / "config.json"
        try:
            stored = read_json(path) if path.is_file() else {}
            if not isinstance(stored, dict):
                raise UserError("not a JSON object")
            tasks.append(task_config_from_dict(migrate_config(stored).get("task")))
        except ValueError as exc:  # json.JSONDecodeError is one
            raise UserError(f"--agents: {path}: {exc}") from None
    if any(t != tasks[0] for t in tasks):
        raise UserError("--agents: the runs were evolved in different tasks")
    return tasks[0]
