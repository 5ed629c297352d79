"""The evolution run driver: ask -> evaluate -> tell per generation, logged, checkpointed; a
run's files are its `RunDirectory`'s (tmaze_evolver.run_directory).

Layout of an output directory, one folder per independent run k::

    out_dir/run_<k>/config.json        the full configuration of this run (incl. its seed)
                    generations.csv    one row per generation (see RUN_COLUMNS)
                    checkpoint-*.npz   the strategy's arrays after the last finished generation
                    checkpoint.json    config, generation, the strategy's state (the GA's rng
                                       included), best so far
                    checkpoint.prev.json  the one before (a corrupt latest falls back to it)
                    best_genome.npy    best-so-far genome (tmaze_controller.genome.save_genome)
                    best_genome.json   the same as a tmaze-genome v1 document, plus "fitness"
                                       and "generation"; both load with load_genome
                    candidates.npz     the best genome of each of the last generations
                    validation.json    those candidates re-evaluated on fresh seeds
                    agent_genome.json  the run's agent: the candidate of best validation
                                       fitness (tmaze_evolver.validation)

A run is a pure function of its configuration: its search strategy (tmaze_evolver.strategy) is
seeded from the run seed and the trial seeds from (run seed, generation), so a resumed run writes
the same generations.csv (timing columns aside) as an uninterrupted one.
"""

from __future__ import annotations

import math
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from tmaze_controller.genome import (
    GENOME_LENGTH,
    file_sha256,
    load_genome,
)
from tmaze_evolver.checkpoint import Checkpoint
from tmaze_evolver.config import SHARED_GA_FIELDS, EvolutionConfig
from tmaze_evolver.evaluation import (
    EvaluationResult,
    Evaluator,
    reevaluation_seeds,
    trial_seeds_for_generation,
    two_stage_fitness,
)
from tmaze_evolver.run_directory import (
    BEST_JSON_NAME,
    CSV_COLUMNS,
    RUN_COLUMNS,
    TIMING_COLUMNS,
    RunDirectory,
)
from tmaze_evolver.strategy import (
    DEFAULT_STRATEGY,
    SearchSetup,
    Strategy,
    make_strategy,
    restore_strategy,
)
from tmaze_evolver.validation import (
    AGENT_NAME,
    Candidates,
    choose_agent,
    read_validation,
    validation_seeds,
    write_agent,
)
from tmaze_sim.errors import UserError
from tmaze_sim.task_config import TaskConfig

# The fast evaluator's throughput while evolving on the 2-core machine, as an upper bound of
# steps over wall time: the fresh-clone quick study's 13.5 M steps took 499 s (27,000 steps/s;
# the bundled paper run, whose late trials end early, reached 47,800 on a quieter machine).
DEFAULT_STEPS_PER_S = 27_000.0


# Keeps run seeds apart from any other SeedSequence built from the same base seed.
_RUN_SPAWN_KEY = 0x72756E  # "run"

_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@dataclass(frozen=True)
class GenerationRecord:
    """One row of generations.csv (run_index aside), also passed to the on_generation hook.

    best/mean/median: over the population's genome fitness (mean over trials; a leader's over
    both stages with two-stage evaluation) this generation.
    best_so_far: highest genome fitness ever evaluated in the run (elites are re-evaluated, so a
    generation's best can drop below it). mean_steps_best: the generation's best genome's steps,
    mean over its first-stage trials. elapsed_s: run time so far, across resumes. time_s: this
    generation.
    rho_best, lyapunov_best, saturated_best: the best genome's dynamics on the generation's first
    trial (tmaze_controller.dynamics; None in a run begun before they were recorded).
    """

    run_index: int
    generation: int
    best: float
    mean: float
    median: float
    best_so_far: float
    mean_steps_best: float
    elapsed_s: float
    time_s: float
    rho_best: float | None = None
    lyapunov_best: float | None = None
    saturated_best: float | None = None

    def csv_row(self, columns: Sequence[str]) -> list[str]:
        """Values for `columns` (CSV_COLUMNS, then DYNAMICS_COLUMNS in a run that records them);
        repr() floats round-trip exactly, so reruns compare as text; the dynamics, computed
        with LAPACK's eigenvalues, to 6 digits."""
        timing = [f"{getattr(self, name):.3f}" for name in TIMING_COLUMNS]
        values = [self.best, self.mean, self.median, self.best_so_far, self.mean_steps_best]
        row = [str(self.generation), *map(repr, values), *timing]
        for name in columns[len(CSV_COLUMNS) :]:
            row.append(f"{getattr(self, name):.6g}")
        return row


@dataclass(frozen=True)
class RunSummary:
    """How one run ended: completed, or stopped at a checkpoint (generations_done of the total)."""

    run_index: int
    run_seed: int
    run_dir: Path
    generations_done: int
    best_fitness: float | None
    best_generation: int | None
    completed: bool


def derive_run_seed(seed: int, run_index: int) -> int:
    """Seed of run k: a hash of (seed, k), so runs are independent and each reproducible alone.

    Below 2**32, so that SeedSequence([run_seed, generation]) is two unambiguous words.
    """
    sequence = np.random.SeedSequence([seed, run_index], spawn_key=(_RUN_SPAWN_KEY,))
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


def run_config(config: EvolutionConfig, run_index: int) -> dict[str, Any]:
    """The full configuration of one run, as written to config.json and checked on resume."""
    return {
        **config.to_dict(),
        "run_index": run_index,
        "run_seed": derive_run_seed(config.seed, run_index),
    }


def estimate_duration(config: EvolutionConfig, steps_per_s: float = DEFAULT_STEPS_PER_S) -> float:
    """Upper bound in seconds on the evolution's evaluation time at steps_per_s control steps/s."""
    if steps_per_s <= 0:
        raise ValueError(f"steps_per_s must be > 0, got {steps_per_s}")
    return config.max_control_steps / steps_per_s


def format_duration(seconds: float) -> str:
    """Human duration: '45 s', '12.5 min', '13.9 h'."""
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def prepare_run_dirs(
    config: EvolutionConfig, out_dir: Path | str, resume: bool, progress: bool
) -> list[Path]:
    """The run directories out_dir/run_<k>/; without resume, existing ones are refused. With
    progress, the duration estimate is printed first."""
    out_dir = Path(out_dir)
    run_dirs = [out_dir / f"run_{k}" for k in range(config.runs)]
    if not resume:
        taken = [str(d) for d in run_dirs if d.is_dir() and any(d.iterdir())]
        if taken:
            raise FileExistsError(
                f"run directories already exist: {', '.join(taken)}; pass resume=True "
                "(tmaze evolve --resume) to continue them, or choose another output directory"
            )
    if progress:
        _print_estimate(config)
    return run_dirs


def run_evolution(
    config: EvolutionConfig,
    out_dir: Path | str,
    evaluator: Evaluator,
    resume: bool = False,
    progress: bool = True,
    *,
    parallel_runs: int = 1,
    stop: threading.Event | None = None,
    on_generation: Callable[[GenerationRecord], None] | None = None,
) -> list[RunSummary]:
    """Run config.runs independent evolutions into out_dir/run_<k>/, up to parallel_runs at once.

    With parallel_runs 1 (the default) the runs go one after another in the calling thread; with
    more, each of that many driver threads takes the next run not yet started, all sharing the
    evaluator, which must then be thread-safe (RayEvaluator is; FastEvaluator is not), so one
    run's chunks fill the workers another leaves idle. A run's results do not depend on which
    runs share the evaluator with it.
    resume=True continues every run from its last checkpoint (finished runs are skipped, runs
    not yet started begin afresh); without it, existing run directories are refused.
    SIGINT/SIGTERM (main thread only), setting stop, or an error in any run ends the evolution
    after each run's current generation is checkpointed; a second signal abandons the
    generations in flight (the previous checkpoints stand). Either way the summaries say how far
    each run got, and how to resume is printed; an error is raised once every run has stopped.
    on_generation is called after each checkpointed generation (e.g. to publish progress), from
    the thread that drives the run.
    Returns one summary per run started, in run order.
    """
    if parallel_runs < 1:
        raise UserError(f"parallel_runs must be >= 1, got {parallel_runs}")
    runs_task = getattr(evaluator, "task", TaskConfig())
    if runs_task != config.task:
        raise ValueError(
            f"the evaluator runs the task {runs_task.changed() or 'paper'}, the configuration "
            f"asks for {config.task.changed() or 'paper'}"
        )
    run_dirs = prepare_run_dirs(config, out_dir, resume, progress)
    pending: queue.SimpleQueue[int] = queue.SimpleQueue()
    for k in range(config.runs):
        pending.put(k)
    summaries: list[RunSummary | None] = [None] * config.runs
    errors: list[BaseException] = []
    failed = threading.Event()

    with stop_on_signals() as signalled:

        def should_stop() -> bool:
            return signalled.is_set() or failed.is_set() or (stop is not None and stop.is_set())

        def drive() -> None:
            """Evolve the next run not yet started until none is left or a stop is asked."""
            try:
                while not should_stop():
                    try:
                        k = pending.get_nowait()
                    except queue.Empty:
                        return
                    summaries[k] = run_one(
                        config,
                        k,
                        run_dirs[k],
                        evaluator,
                        resume,
                        progress,
                        should_stop,
                        on_generation,
                    )
            except BaseException as exc:
                errors.append(exc)
                failed.set()

        n_drivers = min(parallel_runs, config.runs)
        if n_drivers == 1:
            # In this thread: a second signal's KeyboardInterrupt then reaches run_one, which
            # abandons the generation in flight.
            drive()
        else:
            # Daemon threads: after a second signal the main thread leaves without waiting for
            # the generations in flight (each run's previous checkpoint stands).
            threads = [
                threading.Thread(target=drive, name=f"tmaze-run-driver-{i}", daemon=True)
                for i in range(n_drivers)
            ]
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
    if errors:
        raise errors[0]
    started = [s for s in summaries if s is not None]
    for summary in started:
        if not summary.completed:
            print(
                f"Stopped run {summary.run_index} after generation {summary.generations_done} of "
                f"{config.generations}; its checkpoint is in {summary.run_dir}. To resume, rerun "
                f"the same configuration into {out_dir} with resume=True (tmaze evolve --resume).",
                file=sys.stderr,
            )
    return started


def run_one(
    config: EvolutionConfig,
    run_index: int,
    run_dir: Path,
    evaluator: Evaluator,
    resume: bool,
    progress: bool,
    should_stop: Callable[[], bool],
    on_generation: Callable[[GenerationRecord], None] | None,
) -> RunSummary:
    """One run from its start or last checkpoint until done or asked to stop."""
    from tqdm import tqdm  # not on `tmaze --help`'s import path

    this_run = run_config(config, run_index)
    run_seed = this_run["run_seed"]
    folder = RunDirectory(run_dir, this_run)
    if resume and folder.has_checkpoint():
        checkpoint = folder.load_checkpoint(check=partial(_resumed, config, run_seed))
        ga, elapsed = _resumed(config, run_seed, checkpoint)
        columns = folder.resume_rows(ga.generation)
        candidates = Candidates.load(run_dir, config.validation_candidates, GENOME_LENGTH).before(
            ga.generation
        )
    else:
        columns = RUN_COLUMNS
        folder.begin(columns, resume)
        ga = make_strategy(*_strategy_arguments(config, run_seed))
        elapsed = 0.0
        # A checkpoint before the first generation: a kill between a generation's CSV row and
        # its checkpoint then always leaves one to resume from (rows without one mean deletion).
        arrays, ga_state = ga.state_dict()
        folder.save_checkpoint({STATE_KEY: ga_state, "elapsed_s": elapsed}, arrays)
        candidates = Candidates.empty(config.validation_candidates, GENOME_LENGTH)

    bar = tqdm(
        total=config.generations,
        initial=ga.generation,
        desc=f"run {run_index}",
        unit="gen",
        disable=not progress,
        dynamic_ncols=True,
    )
    # What the last checkpoint holds, for the summary if a generation is abandoned midway.
    done = (ga.generation, ga.best_fitness, ga.best_generation)
    try:
        while ga.generation < config.generations and not should_stop():
            started = time.perf_counter()
            generation = ga.generation
            population = ga.ask()
            result, fitness = _evaluate(evaluator, population, config, run_seed, generation)
            ga.tell(fitness)
            best = int(np.argmax(fitness))
            candidates.add(generation, population[best], float(fitness[best]))
            candidates.save(run_dir)
            time_s = time.perf_counter() - started
            elapsed += time_s
            record = _generation_record(run_index, generation, fitness, result, ga, elapsed, time_s)
            if columns == RUN_COLUMNS:
                seed = int(trial_seeds_for_generation(run_seed, generation, config.trials)[0])
                rho, lyapunov, saturated = best_dynamics(population[best], seed, config)
                record = replace(
                    record, rho_best=rho, lyapunov_best=lyapunov, saturated_best=saturated
                )
            folder.append_row(record.csv_row(columns))
            if ga.best_generation == generation:
                assert ga.best_genome is not None and ga.best_fitness is not None
                folder.save_best(ga.best_genome, ga.best_fitness, generation)
            arrays, ga_state = ga.state_dict()
            folder.save_checkpoint({STATE_KEY: ga_state, "elapsed_s": elapsed}, arrays)
            done = (ga.generation, ga.best_fitness, ga.best_generation)
            bar.set_postfix_str(_postfix(record), refresh=False)  # update() redraws once
            bar.update(1)
            if on_generation is not None:
                on_generation(record)
        if ga.generation >= config.generations and read_validation(run_dir) is None:
            _validate(evaluator, candidates, config, run_seed, run_dir, progress)
    except KeyboardInterrupt:
        # Reached through the second stop signal: the generation is abandoned and the previous
        # checkpoint stands, so the run is resumable as it is.
        pass
    finally:
        bar.close()
    generations_done, best_fitness, best_generation = done
    return RunSummary(
        run_index=run_index,
        run_seed=run_seed,
        run_dir=run_dir,
        generations_done=generations_done,
        best_fitness=best_fitness,
        best_generation=best_generation,
        completed=generations_done >= config.generations,
    )


# Where a checkpoint keeps the strategy's state; "ga" in those written before the seam.
STATE_KEY = "strategy"


def _strategy_arguments(
    config: EvolutionConfig, run_seed: int, resuming: bool = False
) -> tuple[str, dict[str, Any], SearchSetup]:
    """(name, settings, setup) of a run's strategy; the GA resumes from its checkpoint's
    population alone, so a resumed GA run needs no start file."""
    if config.strategy == DEFAULT_STRATEGY:
        settings = {k: v for k, v in config.ga.to_dict().items() if k not in SHARED_GA_FIELDS}
    else:
        settings = dict(config.strategy_settings)
    start = None if resuming and config.strategy == DEFAULT_STRATEGY else start_genome(config)
    return config.strategy, settings, SearchSetup(config.ga.population, run_seed, start)


def _resumed(
    config: EvolutionConfig, run_seed: int, checkpoint: Checkpoint
) -> tuple[Strategy, float]:
    """The strategy and elapsed time a checkpoint holds; KeyError, TypeError or ValueError
    where its state is malformed (load_checkpoint then takes it for corrupt)."""
    state = checkpoint.state.get(STATE_KEY, checkpoint.state.get("ga"))
    if not isinstance(state, dict):
        raise KeyError(f"no {STATE_KEY} in the checkpoint's state")
    ga = restore_strategy(
        *_strategy_arguments(config, run_seed, resuming=True), checkpoint.arrays, state
    )
    elapsed = float(checkpoint.state["elapsed_s"])
    if not 0 <= ga.generation <= config.generations or not math.isfinite(elapsed):
        raise ValueError(
            f"generation {ga.generation} of a run of {config.generations}, elapsed {elapsed} s"
        )
    if ga.best_fitness is not None and not (
        math.isfinite(ga.best_fitness) and 0 <= (ga.best_generation or 0) < ga.generation
    ):
        raise ValueError(
            f"best fitness {ga.best_fitness} of generation {ga.best_generation}, "
            f"{ga.generation} done"
        )
    return ga, elapsed


def _evaluate(
    evaluator: Evaluator,
    population: np.ndarray,
    config: EvolutionConfig,
    run_seed: int,
    generation: int,
) -> tuple[EvaluationResult, np.ndarray]:
    """Evaluate one generation on its trial seeds, then, with two-stage evaluation, its leaders
    on more (`reevaluation_seeds`); (the first stage's result, every genome's fitness)."""
    seeds = trial_seeds_for_generation(run_seed, generation, config.trials)
    result = _checked(evaluator, population, seeds, config.max_steps)
    if not config.reevaluate_top:
        return result, result.genome_fitness
    # Stable: of equal first-stage fitness the earlier genome leads, so the stage is repeatable.
    leaders = np.argsort(-result.genome_fitness, kind="stable")[: config.reevaluate_top]
    extra = reevaluation_seeds(run_seed, generation, config.reevaluate_trials)
    second = _checked(evaluator, population[leaders], extra, config.max_steps)
    fitness = two_stage_fitness(
        result.genome_fitness, config.trials, leaders, second.genome_fitness, len(extra)
    )
    return result, fitness


def _checked(
    evaluator: Evaluator, genomes: np.ndarray, seeds: np.ndarray, max_steps: int
) -> EvaluationResult:
    """evaluator.evaluate, its result's shape checked."""
    result = evaluator.evaluate(genomes, seeds, max_steps)
    expected = (len(genomes), len(seeds))
    if (result.n_genomes, result.n_trials) != expected:
        raise ValueError(
            f"{type(evaluator).__name__}.evaluate returned {result.n_genomes} x "
            f"{result.n_trials} results for {expected[0]} genomes x {expected[1]} trials"
        )
    return result


def _validate(
    evaluator: Evaluator,
    candidates: Candidates,
    config: EvolutionConfig,
    run_seed: int,
    run_dir: Path,
    progress: bool,
) -> None:
    """Choose the run's agent among its candidates on fresh validation seeds."""
    from tqdm import tqdm

    if progress:
        tqdm.write(
            f"validating {len(candidates.generations)} candidates on "
            f"{config.validation_trials} fresh seeds",
            file=sys.stderr,
        )
    seeds = validation_seeds(run_seed, config.validation_trials)
    record = choose_agent(candidates, evaluator, seeds, config.max_steps)
    write_agent(run_dir, candidates, record)
    if progress:
        chosen = record["candidates"][record["chosen"]]
        tqdm.write(
            f"agent: generation {chosen['generation']}, training fitness "
            f"{chosen['training_fitness']:.3f}, validation "
            f"{chosen['validation_fitness_mean']:.3f} +- {chosen['validation_fitness_sd']:.3f}",
            file=sys.stderr,
        )


def _generation_record(
    run_index: int,
    generation: int,
    fitness: np.ndarray,
    result: EvaluationResult,
    ga: Strategy,
    elapsed: float,
    time_s: float,
) -> GenerationRecord:
    best = int(np.argmax(fitness))
    assert ga.best_fitness is not None  # set by the tell() that preceded this call
    return GenerationRecord(
        run_index=run_index,
        generation=generation,
        best=float(fitness[best]),
        mean=float(np.mean(fitness)),
        median=float(np.median(fitness)),
        best_so_far=ga.best_fitness,
        mean_steps_best=float(result.genome_steps[best]),
        elapsed_s=elapsed,
        time_s=time_s,
    )


def _postfix(record: GenerationRecord) -> str:
    return (
        f"gen {record.generation} best {record.best:.3f} mean {record.mean:.3f} "
        f"best-so-far {record.best_so_far:.3f} steps {record.mean_steps_best:.0f} "
        f"{record.time_s:.1f} s/gen"
    )


AGENT_GENOMES = (AGENT_NAME, BEST_JSON_NAME)  # the validated agent first


def agent_genome_file(run_dir: Path) -> Path:
    """A run's agent: its validated choice, else its best-so-far genome."""
    for name in AGENT_GENOMES:
        if (run_dir / name).is_file():
            return run_dir / name
    raise UserError(f"{run_dir} holds no agent ({' or '.join(AGENT_GENOMES)})")


def init_source(given: str, option: str = "--init-from") -> tuple[str, str]:
    """The path and SHA-256 of the genome a run starts from: a genome file, or a run
    directory's agent; a UserError, naming `option`, where there is no loadable genome."""
    path = Path(given)
    if not path.exists():
        raise UserError(f"{option} {given}: no such genome file or run directory")
    genome_file = agent_genome_file(path) if path.is_dir() else path
    load_genome(genome_file)  # a clear one-line error now, not at the first generation
    return str(genome_file), file_sha256(genome_file)


def start_genome(config: EvolutionConfig) -> np.ndarray | None:
    """The genome a run's first population is bred from (--init-from), checked against the
    hash its configuration recorded; None for the GA's random start."""
    if config.init_from is None:
        return None
    path = Path(config.init_from)
    if file_sha256(path) != config.init_sha256:
        raise UserError(
            f"--init-from {path}: the file changed since the run was configured "
            f"(SHA-256 {file_sha256(path)[:12]}..., recorded {str(config.init_sha256)[:12]}...)"
        )
    return load_genome(path)


def best_dynamics(
    genome: np.ndarray, seed: int, config: EvolutionConfig
) -> tuple[float, float, float]:
    """DYNAMICS_COLUMNS of a genome on one trial of the run's task (in process, whatever the
    back-end: one trial beside the generation's)."""
    from tmaze_controller.dynamics import (
        lyapunov_exponent,
        saturated_share,
        spectral_radius,
        trial_record,
    )

    inputs, activity = trial_record(genome, seed, config.max_steps, config.task)
    return (
        spectral_radius(genome),
        lyapunov_exponent(genome, inputs),
        saturated_share(activity),
    )


def _print_estimate(config: EvolutionConfig) -> None:
    print(
        f"Evolution: {config.runs} run(s) x {config.generations} generations x "
        f"{config.ga.population} genomes x {config.trials} trials{_second_stage(config)} x <= "
        f"{config.max_steps} steps = "
        f"{config.max_control_steps:,} control steps at most; about "
        f"{format_duration(estimate_duration(config))} at {DEFAULT_STEPS_PER_S:,.0f} steps/s.",
        file=sys.stderr,
    )


def _second_stage(config: EvolutionConfig) -> str:
    if not config.reevaluate_top:
        return ""
    return f" (and the best {config.reevaluate_top} {config.reevaluate_trials} more)"


@contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """Turn SIGINT/SIGTERM into a stop request for the duration; a second one interrupts.

    Signal handlers can only be installed from the main thread; elsewhere (e.g. a ROS executor
    thread) the event simply never fires and the caller's stop event is the way to stop.
    """
    from tqdm import tqdm

    requested = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield requested
        return

    def handler(signum: int, frame: object) -> None:
        if requested.is_set():
            raise KeyboardInterrupt
        requested.set()
        tqdm.write(
            f"{signal.Signals(signum).name}: stopping after the current generation "
            "(send it again to abandon the generation)",
            file=sys.stderr,
        )

    # getsignal is None for handlers installed outside Python; SIG_DFL is the best restore then.
    previous = {sig: signal.getsignal(sig) or signal.SIG_DFL for sig in _STOP_SIGNALS}
    for sig in _STOP_SIGNALS:
        signal.signal(sig, handler)
    try:
        yield requested
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
