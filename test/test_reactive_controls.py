"""Reactive controls and the paired memory test: the statistics are calibrated where the answer is
known (perfect memory passes; a blind robot, a memoryless chooser and a state-reset twin fail in
at least 95 % of demo-sized seed sets), and the controls run the robot as the agents run it."""

from __future__ import annotations

import numpy as np
import pytest

from tmaze_analysis.intervals import bootstrap_ci, holm, sign_flip_p
from tmaze_analysis.memory import (
    markov_null_statistic,
    memory_statistic,
    paired_memory_test,
    revisit_rate,
    transition_frequencies,
)
from tmaze_analysis.reactive import (
    LapTimes,
    Run,
    agent_twins,
    constant_drive,
    home_dwell,
    lap_times,
    memoryless_chooser,
    own_pace_trial,
    paired_test_power,
    perfect_chooser,
)
from tmaze_controller.controller import Controller
from tmaze_controller.policy import RNNPolicy
from tmaze_evolver.ga import GAConfig, GeneticAlgorithm
from tmaze_sim.batch import BatchSimulator
from tmaze_sim.outcome import TrialOutcome
from tmaze_sim.rollout import run_trials
from tmaze_sim.task_config import TIMEOUT_STEPS

DEMO_TRIALS = 20  # the demo's seed-set size
UNIFORM = np.full(4, 0.25)
# a lap at about an agent's pace: reward entered 350 steps after leaving home, home at 1000,
# the next lap 1050 steps after this one began (so at most 5 laps in the 5000-step timeout)
PACE = LapTimes(start=0, reward=350, home=1000, length=1050)


def paced_laps(first: int = 20) -> list[LapTimes]:
    """An agent that drives laps at PACE until the timeout (its last lap cut short)."""
    laps, t = [], first
    while t + PACE.length < TIMEOUT_STEPS:
        laps.append(LapTimes(t, PACE.reward, PACE.home, PACE.length))
        t += PACE.length
    laps.append(LapTimes(t, PACE.reward, None, None))
    return laps


def chooser_trials(choose, n: int, rng: np.random.Generator) -> list[TrialOutcome]:
    laps = paced_laps()
    pool = laps[:-1]
    return [
        own_pace_trial(laps, pool, choose, rng, TIMEOUT_STEPS, PACE.length - PACE.home, False)
        for _ in range(n)
    ]


def paired_p(agent: list[TrialOutcome], twin: list[TrialOutcome], n_flips: int = 999) -> float:
    """`paired_memory_test`'s p_paired, with fewer flips for the many sets of a calibration."""
    d = [
        revisit_rate(t.reward_sequence) - revisit_rate(a.reward_sequence)
        for a, t in zip(agent, twin, strict=True)
    ]
    return sign_flip_p(d, n_flips=n_flips)


# --- intervals and corrections ------------------------------------------------------------


def test_bootstrap_interval_covers_the_mean_and_shrinks_with_n():
    rng = np.random.default_rng(1)
    small, large = rng.normal(3.0, 1.0, 20), rng.normal(3.0, 1.0, 2000)
    lo, hi = bootstrap_ci(small)
    assert lo < small.mean() < hi and 0.5 < hi - lo < 1.4  # about 2 x 1.96 / sqrt(20)
    lo2, hi2 = bootstrap_ci(large)
    assert hi2 - lo2 < (hi - lo) / 5
    # a ratio of sums: hits over predictions, trials resampled
    lo, hi = bootstrap_ci([3, 0, 5], [5, 5, 5])
    assert 0.0 <= lo < 8 / 15 < hi <= 1.0
    assert bootstrap_ci([]) == [pytest.approx(np.nan, nan_ok=True)] * 2


def test_holm_by_hand():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, float("nan")])[0] == 0.5
    assert holm([0.02, 0.5]) == pytest.approx([0.04, 0.5])


def test_sign_flip_is_exact_on_ties_and_finds_a_shift():
    assert sign_flip_p(np.zeros(20)) == 1.0
    assert sign_flip_p(np.full(10, 0.3)) < 0.01
    assert sign_flip_p(np.full(10, -0.3)) == 1.0
    # uniform under the null: about 5 % of null sets below 0.05
    rng = np.random.default_rng(2)
    ps = [sign_flip_p(rng.normal(0, 1, 20), n_flips=499, seed=i) for i in range(300)]
    assert 0.02 < np.mean(np.array(ps) < 0.05) < 0.09


# --- the agent's own pace --------------------------------------------------------------------


def test_trial_laps_from_events():
    events = [
        {"event": "episode_start", "step": 0},
        {"event": "lap_start", "step": 20},
        {"event": "reward", "step": 370, "arm": 2, "repeat": False},
        {"event": "route_completed", "step": 1020},
        {"event": "lap_start", "step": 1070},
        {"event": "reward", "step": 1400, "arm": 3, "repeat": False},
    ]
    assert lap_times(events) == [LapTimes(20, 350, 1000, 1050), LapTimes(1070, 330, None, None)]
    assert home_dwell([lap_times(events)]) == 50


def test_own_pace_choosers_by_hand():
    rng = np.random.default_rng(0)
    laps = paced_laps()
    perfect = own_pace_trial(laps, laps[:-1], perfect_chooser, rng, TIMEOUT_STEPS, 50, False)
    assert sorted(perfect.reward_sequence) == [1, 2, 3, 4] and perfect.fitness == 5.0
    assert perfect.steps == 20 + 3 * PACE.length + PACE.home  # home after its fourth arm
    always_one = own_pace_trial(
        laps, laps[:-1], memoryless_chooser(np.array([1.0, 0, 0, 0])), rng, TIMEOUT_STEPS, 50, False
    )
    assert always_one.reward_sequence == [1] * len(laps) and always_one.steps == TIMEOUT_STEPS
    # 1 arm + 4 of 5 visits completed - 0.2 x 4 repeats
    assert always_one.fitness == pytest.approx(1 + 4 / 5 - 0.8)


def test_own_pace_goes_on_after_an_agent_that_finished():
    laps = [LapTimes(20 + k * 1050, 350, 1000, 1050) for k in range(3)]
    laps.append(LapTimes(3170, 350, 1000, None))
    rng = np.random.default_rng(3)
    out = own_pace_trial(laps, laps[:-1], memoryless_chooser(UNIFORM), rng, 5000, 50, True)
    assert len(out.reward_sequence) >= 4  # not cut off where the agent stopped
    never = own_pace_trial(laps, laps[:-1], memoryless_chooser(UNIFORM), rng, 5000, 50, False)
    assert len(never.reward_sequence) == 4  # the agent's timeline ends there


# --- calibration: perfect memory passes, memoryless and stateless twins fail ----------------


def test_paired_test_calibration_on_demo_sized_seed_sets():
    """Perfect memory against its reset twin (a memoryless chooser at the same pace) passes in
    at least 95 % of 20-trial sets; a memoryless agent against a memoryless twin (independent
    choices, as a reset twin of a network without memory behaves), and a stateless robot
    against itself, fail in at least 95 %."""
    rng = np.random.default_rng(2024)
    n_sets = 100
    passed_perfect = passed_memoryless = passed_stateless = 0
    for _ in range(n_sets):
        perfect = chooser_trials(perfect_chooser, DEMO_TRIALS, rng)
        twin = chooser_trials(memoryless_chooser(UNIFORM), DEMO_TRIALS, rng)
        other = chooser_trials(memoryless_chooser(UNIFORM), DEMO_TRIALS, rng)
        passed_perfect += paired_p(perfect, twin) < 0.05
        passed_memoryless += paired_p(other, twin) < 0.05
        passed_stateless += paired_p(twin, twin) < 0.05
    assert passed_perfect >= 0.95 * n_sets
    assert passed_memoryless <= 0.05 * n_sets + 3  # 5 % level, with Monte Carlo slack
    assert passed_stateless == 0


def side_alternating_sequences(rng: np.random.Generator, within_side: bool) -> list[list[int]]:
    """A demo-sized set of memoryless bodies that mostly cross to the other side each lap (as
    the blind robot does); with `within_side`, also to the other arm of that side than last
    time there, a dependence two laps back ([1, 3, 2, 4], [3, 1, 4, 2])."""
    sequences = []
    for _ in range(DEMO_TRIALS):
        side, last = int(rng.integers(2)), [int(rng.integers(2)), int(rng.integers(2))]
        s = []
        for _ in range(int(rng.integers(3, 6))):
            side = 1 - side if rng.random() < 0.92 else side
            arm = 1 - last[side] if within_side else int(rng.integers(2))
            last[side] = arm
            s.append(1 + 2 * side + arm)
        sequences.append(s)
    return sequences


def test_side_alternation_fools_the_independent_arms_null_and_not_the_markov_null():
    rng = np.random.default_rng(5)
    n_sets, independent, markov = 50, 0, 0
    for _ in range(n_sets):
        sequences = side_alternating_sequences(rng, within_side=False)
        independent += memory_statistic(sequences, 200)["p_permutation"] < 0.05
        markov += markov_null_statistic(sequences)["p_markov"] < 0.05
    assert independent >= 0.4 * n_sets  # the failure the other nulls exist for
    assert markov <= 0.1 * n_sets


def test_a_body_that_alternates_within_sides_fools_both_nulls():
    """Why the verdict is the paired test: a dependence two laps back, which a body can carry
    without any network, looks like memory to both the independent-arms and the previous-arm
    null; only a twin with the same body and no network state can tell."""
    rng = np.random.default_rng(6)
    n_sets = 30
    markov = sum(
        markov_null_statistic(side_alternating_sequences(rng, within_side=True))["p_markov"] < 0.05
        for _ in range(n_sets)
    )
    assert markov >= 0.8 * n_sets


def test_markov_null_by_hand():
    p = transition_frequencies([[1, 3, 1, 3]])
    assert p[0].tolist() == [0, 0, 1, 0] and p[2].tolist() == [1, 0, 0, 0]
    assert p[1].tolist() == [0.5, 0, 0.5, 0]  # never left arm 2: the pooled frequencies
    m = markov_null_statistic([[1, 3, 1, 3]])
    assert m["observed"] == pytest.approx(2 / 3) and m["n_laps"] == 3
    assert markov_null_statistic([[2]])["n_laps"] == 0


def test_paired_p_is_the_sign_flip_of_the_revisit_differences():
    rng = np.random.default_rng(9)
    agent = chooser_trials(perfect_chooser, 8, rng)
    twin = chooser_trials(memoryless_chooser(UNIFORM), 8, rng)
    t = paired_memory_test(
        [o.reward_sequence for o in agent], [o.reward_sequence for o in twin],
        [o.fitness for o in agent], [o.fitness for o in twin],
    )  # fmt: skip
    assert t["p_paired"] == paired_p(agent, twin, 10_000)
    assert t["revisit_rate_agent"] == 0.0 and t["revisit_difference_mean"] > 0
    assert t["fitness_difference_mean"] > 0 and t["fitness_difference_ci95"][0] > 0


def test_paired_test_of_identical_twins_is_no_memory():
    seqs, fit = [[1, 2, 1], [3, 4, 1, 2]], [2.0, 5.0]
    t = paired_memory_test(seqs, seqs, fit, fit)
    assert t["p_paired"] == 1.0 and t["revisit_difference_mean"] == 0.0
    assert t["identical_pairs"] == 2
    with pytest.raises(ValueError, match="same trials"):
        paired_memory_test(seqs, seqs[:1], fit, fit)


def test_power_rises_with_trials():
    laps = paced_laps()
    outcome = TrialOutcome(
        seed=0, fitness=3.0, rewards=3, repeats=2, reward_visits=5, routes_completed=4,
        steps=TIMEOUT_STEPS, reward_sequence=[1, 2, 1, 3, 2],
    )  # fmt: skip
    events = [{"event": "lap_start", "step": lap.start} for lap in laps]
    events += [{"event": "reward", "step": lap.start + 350} for lap in laps]
    events += [{"event": "route_completed", "step": lap.start + 1000} for lap in laps[:-1]]
    run = Run([outcome], [sorted(events, key=lambda e: e["step"])])
    power = paired_test_power(run, UNIFORM, TIMEOUT_STEPS, n_trials=(2, 10), n_sets=40)
    assert power["power"]["2"] < power["power"]["10"] and power["power"]["10"] >= 0.8
    assert power["n_for_80_percent"] == 10


# --- the controls on the robot ------------------------------------------------------------------


def test_zero_state_touches_only_its_rows():
    genomes = GeneticAlgorithm(GAConfig(population=2), 0).ask()
    a, b = Controller(genomes), Controller(genomes)
    x = np.random.default_rng(0).random((2, 91))
    for _ in range(5):
        a.step_inputs(x), b.step_inputs(x)
    b.zero_state(np.array([1]))
    wa, ra = a.step_inputs(x)
    wb, rb = b.step_inputs(x)
    assert np.array_equal(ra[0], rb[0]) and np.array_equal(wa[0], wb[0])
    assert not np.array_equal(ra[1], rb[1])
    fresh = Controller(genomes[1])
    assert np.array_equal(fresh.step_inputs(x[1:])[1][0], rb[1])  # as from R(0) = 0


def test_twins_run_the_agent_as_its_demo_does_and_reset_only_the_twin():
    genomes = GeneticAlgorithm(GAConfig(population=2), 3).ask()
    seeds, steps = np.array([4, 5]), 120
    twins = agent_twins({"a": genomes[0], "b": genomes[1]}, seeds, steps)
    for k, name in enumerate("ab"):
        sim = BatchSimulator(len(seeds), max_steps=steps)
        alone = run_trials(sim, RNNPolicy(genomes[k], rows_per_genome=len(seeds)), seeds)
        assert twins[name]["intact"].outcomes == alone  # bit for bit, the demo's trials
        assert [o.seed for o in twins[name]["state_reset"].outcomes] == [4, 5]


def test_blind_drive_has_no_state_to_reset():
    seeds = np.array([0, 1])
    a = constant_drive(np.full(2, 4.0), seeds, 200)
    b = constant_drive(np.full(2, 4.0), seeds, 200)
    assert a.outcomes == b.outcomes
    assert paired_memory_test(
        [o.reward_sequence for o in a.outcomes], [o.reward_sequence for o in b.outcomes],
        [o.fitness for o in a.outcomes], [o.fitness for o in b.outcomes],
    )["p_paired"] == 1.0  # fmt: skip


@pytest.mark.slow
def test_paired_test_calibration_on_the_robot_at_full_size():
    """On the simulated robot with the demo's 5000-step timeout: the oracle with perfect memory
    against its reset twin (the oracle choosing uniformly without memory) passes in every one
    of 10 seed sets of 20; the blind robot's own twin is itself and fails in all."""
    from tmaze_analysis.baselines import UNIFORM as U
    from tmaze_analysis.baselines import memoryless_arms, perfect_memory_arms, run_oracle
    from tmaze_sim.oracle import max_laps

    n_sets = 10
    seeds = np.arange(n_sets * DEMO_TRIALS, dtype=np.int64) + 5000
    laps = max_laps(TIMEOUT_STEPS)
    out = run_oracle(
        {
            "perfect": [perfect_memory_arms(int(s)) for s in seeds],
            "reset": [memoryless_arms(int(s), U, laps) for s in seeds],
        },
        seeds,
        TIMEOUT_STEPS,
    )
    blind = constant_drive(np.full(DEMO_TRIALS, 4.0), seeds[:DEMO_TRIALS], TIMEOUT_STEPS)
    for k in range(n_sets):
        part = slice(k * DEMO_TRIALS, (k + 1) * DEMO_TRIALS)
        assert paired_p(out["perfect"][part], out["reset"][part], 10_000) < 0.05
    assert paired_p(blind.outcomes, blind.outcomes, 10_000) == 1.0


def test_decoding_on_the_oracles_paths():
    from tmaze_analysis.controls import oracle_path_decoding, oracle_path_trials

    trials = oracle_path_trials([0, 1], 300)
    assert [t.activity.shape for t in trials] == [(300, 91), (300, 91)]
    assert (trials[0].bin >= 0).mean() > 0.9  # on the centre lines, in the bins
    genome = GeneticAlgorithm(GAConfig(population=2), 0).ask()[1]
    out = oracle_path_decoding({"a": genome}, [0, 1, 2], 300, n_train=2)
    assert set(out) == {"inputs", "unevolved", "agents", "n_trials", "max_steps"}
    assert out["inputs"]["percent_exact"] > 50  # the same path three times: the inputs place it
    assert out["agents"]["a"]["n_test_trials"] == 1
