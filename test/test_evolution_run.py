"""Evolution driver on a toy problem: files, determinism, stop/resume, config checks, learning."""

import csv
import json
import os
import signal
import threading
from dataclasses import replace

import numpy as np
import pytest

from tmaze_controller.genome import GENOME_LENGTH, load_genome
from tmaze_evolver.checkpoint import (
    META_FILE,
    PREVIOUS_META_FILE,
    CheckpointError,
    ConfigMismatchError,
    load_checkpoint,
)
from tmaze_evolver.config import PRESETS, EvolutionConfig, evolution_config
from tmaze_evolver.evaluation import EvaluationResult, trial_seeds_for_generation
from tmaze_evolver.ga import GAConfig
from tmaze_evolver.run import (
    CSV_COLUMNS,
    RUN_COLUMNS,
    TIMING_COLUMNS,
    derive_run_seed,
    estimate_duration,
    run_config,
    run_evolution,
)
from tmaze_sim.errors import UserError

TOY = EvolutionConfig(
    runs=1, generations=5, trials=3, max_steps=100, seed=3, ga=GAConfig(population=12)
)


class ToyEvaluator:
    """fitness = -||genome[:20] - target||^2 plus noise fixed by the trial seed; deterministic.

    Only 20 genes count, so that the GA's 0.3-sized mutations of 6 % of 7150 genes can make
    measurable progress within a few dozen generations.
    """

    n_scored = 20

    def __init__(self, on_call=None):
        self.target = np.linspace(-1.0, 1.0, self.n_scored)
        self.on_call = on_call
        self.calls = 0

    def evaluate(self, genomes, trial_seeds, max_steps):
        if self.on_call is not None:
            self.on_call(self.calls)
        self.calls += 1
        P, T = len(genomes), len(trial_seeds)
        assert genomes.shape[1] == GENOME_LENGTH
        error = np.sum((genomes[:, : self.n_scored] - self.target) ** 2, axis=1)
        noise = np.array([np.random.default_rng(int(s)).normal(0.0, 0.05) for s in trial_seeds])
        fitness = -error[:, None] + noise[None, :]
        steps = np.minimum(max_steps, (10 * error).astype(np.int64))[:, None] + np.arange(T)
        zeros = np.zeros((P, T), dtype=np.int64)
        sequences = [[[] for _ in range(T)] for _ in range(P)]
        return EvaluationResult(fitness, steps, zeros, zeros, zeros, zeros, sequences)


def stop_after_one_generation(config, out):
    """Run `config` into `out` and stop it at the checkpoint after its first generation."""
    stop = threading.Event()
    run_evolution(
        config,
        out,
        ToyEvaluator(),
        progress=False,
        stop=stop,
        on_generation=lambda record: stop.set(),
    )


def read_rows(run_dir, timing=False):
    with open(run_dir / "generations.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if not timing:
        for row in rows:
            for col in TIMING_COLUMNS:
                del row[col]
    return rows


def test_run_writes_all_files(tmp_path):
    summaries = run_evolution(TOY, tmp_path, ToyEvaluator(), progress=False)
    run_dir = tmp_path / "run_0"
    [summary] = summaries
    assert summary.completed and summary.generations_done == 5 and summary.run_dir == run_dir
    assert json.loads((run_dir / "config.json").read_text()) == run_config(TOY, 0)
    with open(run_dir / "generations.csv", newline="") as f:
        assert next(csv.reader(f)) == list(RUN_COLUMNS)
    rows = read_rows(run_dir, timing=True)
    assert [int(r["generation"]) for r in rows] == [0, 1, 2, 3, 4]
    for r in rows:
        assert float(r["best"]) >= float(r["median"]) and float(r["best"]) >= float(r["mean"])
        assert float(r["best_so_far"]) >= float(r["best"])
        assert float(r["time_s"]) >= 0 and float(r["elapsed_s"]) >= float(r["time_s"])
    best = json.loads((run_dir / "best_genome.json").read_text())
    assert best["format"] == "tmaze-genome" and best["version"] == 1
    assert best["fitness"] == summary.best_fitness == max(float(r["best"]) for r in rows)
    assert best["generation"] == summary.best_generation
    np.testing.assert_array_equal(load_genome(run_dir / "best_genome.npy"), best["genome"])
    np.testing.assert_array_equal(load_genome(run_dir / "best_genome.json"), best["genome"])
    checkpoint = load_checkpoint(run_dir, run_config(TOY, 0))
    assert checkpoint.state["strategy"]["generation"] == 5
    assert not list(run_dir.glob("*.tmp")) and not list(run_dir.glob(".*"))


def test_same_seed_gives_identical_csv_and_other_seed_differs(tmp_path):
    for name, config in (("a", TOY), ("b", TOY), ("c", replace(TOY, seed=4))):
        run_evolution(config, tmp_path / name, ToyEvaluator(), progress=False)
    rows_a = read_rows(tmp_path / "a" / "run_0")
    assert rows_a == read_rows(tmp_path / "b" / "run_0")
    assert rows_a != read_rows(tmp_path / "c" / "run_0")


def test_stopped_after_generation_1_and_resumed_equals_uninterrupted(tmp_path):
    run_evolution(TOY, tmp_path / "full", ToyEvaluator(), progress=False)

    stop = threading.Event()

    def stop_after_generation_1(record):
        if record.generation == 1:
            stop.set()

    [stopped] = run_evolution(
        TOY,
        tmp_path / "split",
        ToyEvaluator(),
        progress=False,
        stop=stop,
        on_generation=stop_after_generation_1,
    )
    assert not stopped.completed and stopped.generations_done == 2
    assert len(read_rows(tmp_path / "split" / "run_0")) == 2
    [resumed] = run_evolution(TOY, tmp_path / "split", ToyEvaluator(), resume=True, progress=False)
    assert resumed.completed
    assert read_rows(tmp_path / "split" / "run_0") == read_rows(tmp_path / "full" / "run_0")
    for name in ("best_genome.json", "best_genome.npy"):
        assert (tmp_path / "split" / "run_0" / name).read_bytes() == (
            tmp_path / "full" / "run_0" / name
        ).read_bytes()


def test_sigint_stops_after_the_current_generation_and_handlers_are_restored(tmp_path, capsys):
    def interrupt_during_generation_1(call):
        if call == 1:
            os.kill(os.getpid(), signal.SIGINT)

    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    evaluator = ToyEvaluator(on_call=interrupt_during_generation_1)
    [stopped] = run_evolution(TOY, tmp_path, evaluator, progress=False)
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
    assert stopped.generations_done == 2 and evaluator.calls == 2
    assert "resume" in capsys.readouterr().err
    run_evolution(TOY, tmp_path, ToyEvaluator(), resume=True, progress=False)
    run_evolution(TOY, tmp_path / "full", ToyEvaluator(), progress=False)
    assert read_rows(tmp_path / "run_0") == read_rows(tmp_path / "full" / "run_0")


def test_second_signal_abandons_the_generation_at_the_previous_checkpoint(tmp_path):
    def interrupt_twice_during_generation_2(call):
        if call == 2:
            os.kill(os.getpid(), signal.SIGTERM)
            os.kill(os.getpid(), signal.SIGTERM)  # raises KeyboardInterrupt here

    evaluator = ToyEvaluator(on_call=interrupt_twice_during_generation_2)
    [stopped] = run_evolution(TOY, tmp_path, evaluator, progress=False)
    assert stopped.generations_done == 2 and not stopped.completed
    assert (
        load_checkpoint(tmp_path / "run_0", run_config(TOY, 0)).state["strategy"]["generation"] == 2
    )
    run_evolution(TOY, tmp_path, ToyEvaluator(), resume=True, progress=False)
    run_evolution(TOY, tmp_path / "full", ToyEvaluator(), progress=False)
    assert read_rows(tmp_path / "run_0") == read_rows(tmp_path / "full" / "run_0")


def test_resume_drops_csv_rows_beyond_the_checkpoint(tmp_path):
    # A kill between appending a row and writing its checkpoint leaves one row too many.
    stop_after_one_generation(TOY, tmp_path)
    with open(tmp_path / "run_0" / "generations.csv", "a") as f:
        f.write("1,0.5,0.1,0.1,0.5,3.0,0.0,0.0\n2,0.")
    run_evolution(TOY, tmp_path, ToyEvaluator(), resume=True, progress=False)
    run_evolution(TOY, tmp_path / "full", ToyEvaluator(), progress=False)
    assert read_rows(tmp_path / "run_0") == read_rows(tmp_path / "full" / "run_0")


def test_existing_run_dir_is_refused_without_resume(tmp_path):
    run_evolution(PRESETS["smoke"], tmp_path, ToyEvaluator(), progress=False)
    with pytest.raises(FileExistsError, match="resume"):
        run_evolution(PRESETS["smoke"], tmp_path, ToyEvaluator(), progress=False)


def test_checkpoint_from_a_different_configuration_is_refused(tmp_path):
    stop_after_one_generation(TOY, tmp_path)
    changed = replace(TOY, trials=4, ga=replace(TOY.ga, mutation_rate=0.1))
    with pytest.raises(ConfigMismatchError, match=r"ga\.mutation_rate: 0\.06 -> 0\.1") as info:
        run_evolution(changed, tmp_path, ToyEvaluator(), resume=True, progress=False)
    assert "trials" in str(info.value) and "population" not in str(info.value)


def test_config_json_of_an_unstarted_run_is_checked_on_resume(tmp_path):
    run_dir = tmp_path / "run_0"
    run_dir.mkdir()
    (run_dir / "config.json").write_text(json.dumps(run_config(replace(TOY, seed=99), 0)))
    with pytest.raises(ConfigMismatchError, match="seed"):
        run_evolution(TOY, tmp_path, ToyEvaluator(), resume=True, progress=False)


def _latest_arrays(run_dir):
    return run_dir / json.loads((run_dir / META_FILE).read_text())["arrays_file"]


def test_a_corrupt_latest_checkpoint_falls_back_to_the_previous_one(tmp_path, capsys):
    run_evolution(TOY, tmp_path, ToyEvaluator(), progress=False)
    run_dir = tmp_path / "run_0"
    expected = run_config(TOY, 0)
    previous_arrays = json.loads((run_dir / PREVIOUS_META_FILE).read_text())["arrays_file"]
    names = [META_FILE, PREVIOUS_META_FILE, _latest_arrays(run_dir).name, previous_arrays]
    assert sorted(p.name for p in run_dir.glob("checkpoint*")) == sorted(names)
    arrays = _latest_arrays(run_dir)
    good = arrays.read_bytes()
    arrays.write_bytes(good[:-10])
    assert load_checkpoint(run_dir, expected).state["strategy"]["generation"] == 4
    assert arrays.name in capsys.readouterr().err
    arrays.write_bytes(good)
    meta = (run_dir / META_FILE).read_text()
    (run_dir / META_FILE).write_text("{not json")
    assert load_checkpoint(run_dir, expected).state["strategy"]["generation"] == 4
    assert "previous checkpoint" in capsys.readouterr().err
    (run_dir / PREVIOUS_META_FILE).write_text("[]")
    with pytest.raises(CheckpointError, match=f"{META_FILE}.*{PREVIOUS_META_FILE}"):
        load_checkpoint(run_dir, expected)
    (run_dir / META_FILE).write_text(meta)
    arrays.unlink()
    with pytest.raises(CheckpointError, match="cannot read checkpoint arrays"):
        load_checkpoint(run_dir, expected)
    for name in (META_FILE, PREVIOUS_META_FILE):
        (run_dir / name).unlink()
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(run_dir, expected)


def test_resume_from_a_corrupt_latest_checkpoint_equals_the_uninterrupted_run(tmp_path):
    stop = threading.Event()
    run_evolution(
        TOY,
        tmp_path,
        ToyEvaluator(),
        progress=False,
        stop=stop,
        on_generation=lambda r: r.generation == 2 and stop.set(),
    )
    run_dir = tmp_path / "run_0"
    (run_dir / META_FILE).write_bytes(b"\x00" * 20)  # generation 3's record, destroyed
    (run_dir / ".checkpoint.json.k1ll3d.tmp").write_bytes(b"half a file")
    run_evolution(TOY, tmp_path, ToyEvaluator(), resume=True, progress=False)
    run_evolution(TOY, tmp_path / "full", ToyEvaluator(), progress=False)
    assert read_rows(run_dir) == read_rows(tmp_path / "full" / "run_0")
    assert not list(run_dir.glob("*.tmp")) and not list(run_dir.glob(".*.tmp"))


def test_resume_refuses_generations_without_a_checkpoint(tmp_path):
    run_evolution(TOY, tmp_path, ToyEvaluator(), progress=False)
    run_dir = tmp_path / "run_0"
    rows = (run_dir / "generations.csv").read_text()
    for path in run_dir.glob("checkpoint*"):
        path.unlink()
    with pytest.raises(CheckpointError, match=r"5 generation.*no checkpoint"):
        run_evolution(TOY, tmp_path, ToyEvaluator(), resume=True, progress=False)
    assert (run_dir / "generations.csv").read_text() == rows  # not overwritten


def test_several_runs_have_their_own_seeds_and_finished_runs_are_skipped(tmp_path):
    config = replace(TOY, runs=2, generations=3)
    summaries = run_evolution(config, tmp_path, ToyEvaluator(), progress=False)
    assert [s.run_index for s in summaries] == [0, 1]
    assert summaries[0].run_seed != summaries[1].run_seed
    assert read_rows(tmp_path / "run_0") != read_rows(tmp_path / "run_1")
    evaluator = ToyEvaluator()
    again = run_evolution(config, tmp_path, evaluator, resume=True, progress=False)
    assert evaluator.calls == 0 and all(s.completed for s in again)
    assert [s.best_fitness for s in again] == [s.best_fitness for s in summaries]


def test_runs_in_parallel_equal_runs_one_after_another(tmp_path):
    """One driver for one or many runs at once: parallel_runs changes when, not what."""
    config = replace(TOY, runs=3, generations=3)
    one = run_evolution(config, tmp_path / "one", ToyEvaluator(), progress=False)
    many = run_evolution(config, tmp_path / "many", ToyEvaluator(), progress=False, parallel_runs=2)
    assert [s.run_index for s in many] == [0, 1, 2] and all(s.completed for s in many)
    assert [s.best_fitness for s in many] == [s.best_fitness for s in one]
    for k in range(3):
        assert read_rows(tmp_path / "many" / f"run_{k}") == read_rows(tmp_path / "one" / f"run_{k}")
    with pytest.raises(ValueError, match="parallel_runs"):
        run_evolution(config, tmp_path / "none", ToyEvaluator(), progress=False, parallel_runs=0)


def test_toy_problem_improves(tmp_path):
    config = evolution_config(TOY, {"generations": 40, "population": 20})
    run_evolution(config, tmp_path, ToyEvaluator(), progress=False)
    best_so_far = [float(r["best_so_far"]) for r in read_rows(tmp_path / "run_0")]
    assert np.all(np.diff(best_so_far) >= 0)
    # Initial error ~ 20 * (0.3^2 + 0.37) ~ 9 (best of 20 ~ 6); selection must cut it well down.
    assert best_so_far[-1] > best_so_far[0] + 2.5
    assert best_so_far[-1] > best_so_far[20] > best_so_far[0]
    means = [float(r["mean"]) for r in read_rows(tmp_path / "run_0")]
    assert np.mean(means[-5:]) > np.mean(means[:5]) + 2.0


def test_progress_output_and_estimate(tmp_path, capsys):
    run_evolution(PRESETS["smoke"], tmp_path, ToyEvaluator(), progress=True)
    err = capsys.readouterr().err
    assert "2,400 control steps" in err and "run 0" in err and "best-so-far" in err


def test_wrong_result_shape_is_reported(tmp_path):
    class Short(ToyEvaluator):
        def evaluate(self, genomes, trial_seeds, max_steps):
            return super().evaluate(genomes[:-1], trial_seeds, max_steps)

    with pytest.raises(ValueError, match=r"Short\.evaluate returned 11 x 3"):
        run_evolution(TOY, tmp_path, Short(), progress=False)


def test_presets_and_estimate_arithmetic():
    paper = PRESETS["paper"]
    assert (paper.runs, paper.generations, paper.ga.population, paper.trials, paper.max_steps) == (
        5,
        200,
        50,
        5,
        5000,
    )
    assert paper.max_control_steps == 1_250_000_000
    assert estimate_duration(paper, 25_000) == pytest.approx(50_000)
    # "about ten minutes" on the 2-core machine: at most 15 at the measured evolving throughput
    assert 5 * 60 <= estimate_duration(PRESETS["quick"]) <= 15 * 60
    assert estimate_duration(PRESETS["smoke"]) < 1
    assert paper.ga.n_elites == 5 and paper.ga.genome_length == 7150


def test_trial_seeds_are_shared_deterministic_and_fresh_per_generation():
    seeds = trial_seeds_for_generation(123, 4, 5)
    assert seeds.dtype == np.int64 and seeds.shape == (5,)
    assert np.all(seeds >= 0) and len(set(seeds.tolist())) == 5
    np.testing.assert_array_equal(seeds, trial_seeds_for_generation(123, 4, 5))
    assert not np.array_equal(seeds, trial_seeds_for_generation(123, 5, 5))
    assert not np.array_equal(seeds, trial_seeds_for_generation(124, 4, 5))
    assert derive_run_seed(0, 0) != derive_run_seed(0, 1) != derive_run_seed(1, 0)


def test_evaluation_result_validates_shapes():
    z = np.zeros((2, 3))
    seqs = [[[], [], []], [[], [], []]]
    result = EvaluationResult(z + 1.0, z, z, z, z, z, seqs)
    np.testing.assert_array_equal(result.genome_fitness, [1.0, 1.0])
    with pytest.raises(ValueError, match="steps"):
        EvaluationResult(z, np.zeros((2, 2)), z, z, z, z, seqs)
    with pytest.raises(ValueError, match="reward_sequences"):
        EvaluationResult(z, z, z, z, z, z, seqs[:1])


def test_a_run_begun_before_the_dynamics_columns_resumes_without_them(tmp_path):
    stop_after_one_generation(TOY, tmp_path)
    path = tmp_path / "run_0" / "generations.csv"
    with open(path, newline="") as f:
        old = [row[: len(CSV_COLUMNS)] for row in csv.reader(f)]
    assert old[0] == list(CSV_COLUMNS)
    path.write_text("".join(",".join(row) + "\n" for row in old))
    run_evolution(TOY, tmp_path, ToyEvaluator(), resume=True, progress=False)
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == list(CSV_COLUMNS) and all(len(r) == len(CSV_COLUMNS) for r in rows)
    run_evolution(TOY, tmp_path / "full", ToyEvaluator(), progress=False)
    full = read_rows(tmp_path / "full" / "run_0")
    for row in full:
        assert np.isfinite(float(row.pop("lyapunov_best")))
        del row["rho_best"], row["saturated_best"]
    assert read_rows(tmp_path / "run_0") == full


def test_a_run_started_from_a_genome_resumes_bit_for_bit_and_refuses_a_changed_file(tmp_path):
    from dataclasses import replace

    from tmaze_controller.genome import file_sha256, load_genome, save_genome

    start = save_genome(tmp_path / "start.json", np.full(GENOME_LENGTH, 0.25))
    config = replace(TOY, init_from=str(start), init_sha256=file_sha256(start))
    run_evolution(config, tmp_path / "full", ToyEvaluator(), progress=False)
    stop_after_one_generation(config, tmp_path / "split")
    run_evolution(config, tmp_path / "split", ToyEvaluator(), resume=True, progress=False)
    assert read_rows(tmp_path / "split" / "run_0") == read_rows(tmp_path / "full" / "run_0")
    stored = json.loads((tmp_path / "full" / "run_0" / "config.json").read_text())
    assert stored["init_from"] == str(start) and stored["init_sha256"] == file_sha256(start)
    save_genome(start, load_genome(start) + 1.0)
    with pytest.raises(UserError, match="changed"):
        run_evolution(config, tmp_path / "again", ToyEvaluator(), progress=False)


TWO_STAGE = replace(TOY, reevaluate_top=3, reevaluate_trials=4)


def test_two_stage_evaluation_ranks_the_leaders_on_all_their_trials(tmp_path):
    """The best 3 of each generation play 4 more trials on seeds of their own; the strategy is
    told their mean over all 7, and a stopped run resumes to the uninterrupted one."""
    calls = []

    class Recording(ToyEvaluator):
        def evaluate(self, genomes, trial_seeds, max_steps):
            result = super().evaluate(genomes, trial_seeds, max_steps)
            calls.append((genomes.copy(), np.array(trial_seeds), result.genome_fitness))
            return result

    run_evolution(TWO_STAGE, tmp_path / "whole", Recording(), progress=False)
    assert [(len(g), len(s)) for g, s, _ in calls[:4]] == [(12, 3), (3, 4), (12, 3), (3, 4)]
    (population, seeds, first), (leaders, extra, second) = calls[0], calls[1]
    assert not set(seeds.tolist()) & set(extra.tolist())
    order = np.argsort(-first, kind="stable")[:3]
    np.testing.assert_array_equal(leaders, population[order])
    combined = (first[order] * 3 + second * 4) / 7
    [row] = read_rows(tmp_path / "whole" / "run_0")[:1]
    told = np.array(first, float)
    told[order] = combined
    assert float(row["best"]) == float(told.max()) and float(row["mean"]) == float(told.mean())

    stop = threading.Event()
    run_evolution(
        TWO_STAGE,
        tmp_path / "split",
        ToyEvaluator(),
        progress=False,
        stop=stop,
        on_generation=lambda record: stop.set(),
    )
    run_evolution(TWO_STAGE, tmp_path / "split", ToyEvaluator(), resume=True, progress=False)
    assert read_rows(tmp_path / "split" / "run_0") == read_rows(tmp_path / "whole" / "run_0")
    stored = json.loads((tmp_path / "whole" / "run_0" / "config.json").read_text())
    assert (stored["reevaluate_top"], stored["reevaluate_trials"]) == (3, 4)
    assert TWO_STAGE.trials_per_generation == 12 * 3 + 3 * 4


def test_two_stage_settings_are_checked():
    for top, trials, message in ((2, 0, "go together"), (0, 3, "go together"), (13, 2, "exceeds")):
        with pytest.raises(UserError, match=message):
            replace(TOY, reevaluate_top=top, reevaluate_trials=trials)
    assert (
        evolution_config("smoke", {"reevaluate_top": 2, "reevaluate_trials": 5}).reevaluate_top == 2
    )
