"""Analyses on synthetic trials with known answers: decoding, route coding, order, stats, report."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import stats

from tmaze_analysis.ablation_stats import ablation_markdown, ablation_table, bonferroni_threshold
from tmaze_analysis.controls import (
    control_sources,
    offline_activity,
    recorded_inputs,
    unevolved_genomes,
)
from tmaze_analysis.curves import best_so_far_steps, evolution_curves
from tmaze_analysis.decoding import (
    bin_activity_matrix,
    decode_bins,
    majority_bin,
    reference_matrix,
    spatial_decoding,
    spatial_decoding_by_agent,
)
from tmaze_analysis.order import order_effects, transition_matrix
from tmaze_analysis.permutation import paired_swap_p
from tmaze_analysis.report import analyze, jsonable
from tmaze_analysis.trajectory import (
    balanced_accuracy,
    permutation_p_value,
    permuted_within,
    trajectory_coding,
    trial_laps,
)
from tmaze_controller.network import rnn_step, unpack_genomes
from tmaze_sim.maze import DEFAULT_MAZE as MAZE

N_BINS = len(MAZE.bin_centers)
N_NEURONS = 50
STEP = 0.025  # m per control step of the synthetic robot
# The synthetic camera's image in each bin (the last row, index -1, off the corridors).
PLACE_VIEW = np.random.default_rng(99).integers(0, 256, (N_BINS + 1, 8, 10)).astype(float)


# --- synthetic trials ----------------------------------------------------------------------
def route_waypoints(arm: int) -> np.ndarray:
    """Corridor centre-line polyline of one lap to reward `arm` and back home (the flow of
    docs/design.md §5)."""
    t2 = MAZE.junction("T2L" if arm <= 2 else "T2R").center
    t3 = MAZE.junction(f"T3_{arm}").center
    ret_x = MAZE.corridor("seg8-1" if arm <= 2 else "seg8-2").start[0]
    home, t1 = MAZE.spec.home, MAZE.junction("T1").center
    pts = [home, t1, (t2[0], t1[1]), t2, (t3[0], t2[1]), t3, (ret_x, t3[1]), (ret_x, home[1]), home]
    return np.asarray(pts, float)


def walk(points: np.ndarray, step: float) -> np.ndarray:
    """Points every `step` metres along a polyline."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)]
    at = np.arange(0.0, s[-1], step)
    return np.column_stack([np.interp(at, s, points[:, 0]), np.interp(at, s, points[:, 1])])


def make_trial(seed: int, arms: list[int], code, rng: np.random.Generator, jitter: float = 0.005):
    """A trial of laps to `arms`; activity = code(bins, routes per step, rng)."""
    wait = 5  # steps at home before the first lap
    xy, routes = [np.repeat([MAZE.spec.home], wait, axis=0)], [np.zeros(wait, int)]
    events = [{"event": "episode_start", "step": 0}]
    visited: set[int] = set()
    reward_sequence = []
    t = wait
    for arm in arms:
        lap = walk(route_waypoints(arm), STEP)
        events.append({"event": "lap_start", "step": t})
        k = int(np.argmin(np.linalg.norm(lap - MAZE.reward_sites[arm - 1], axis=1)))
        events.append({"event": "reward", "step": t + k, "arm": arm, "repeat": arm in visited})
        events.append({"event": "route_completed", "step": t + len(lap) - 1})
        visited.add(arm)
        reward_sequence.append(arm)
        xy.append(lap)
        routes.append(np.full(len(lap), arm))
        t += len(lap)
    xy_all = np.concatenate(xy) + rng.normal(0, jitter, (t, 2))
    route = np.concatenate(routes)
    bins = MAZE.bin_index(xy_all)
    repeats = len(arms) - len(visited)
    fitness = len(visited) + 1.0 - 0.2 * repeats
    events.append({"event": "episode_end", "step": t - 1, "fitness": fitness, "steps": t})
    yaw = np.zeros((t, 1))
    return SimpleNamespace(
        ranges=np.full((t, 8), np.inf),  # nothing within range: the IR inputs read far
        accel=np.tile([0.0, 0.0, 9.81], (t, 1)),
        grey=PLACE_VIEW[bins],  # the camera sees the place (and nothing of the route)
        seed=seed,
        time=np.arange(t) * 0.064,
        pose=np.hstack([xy_all, yaw]),
        bin=bins,
        activity=code(bins, route, rng),
        wheel=np.zeros((t, 2)),
        events=events,
        reward_sequence=reward_sequence,
        fitness=fitness,
        steps=t,
    )


def place_code(agent_seed: int, noise: float = 0.01):
    """Activity = a fixed random vector per bin (plus a little noise): place coded perfectly."""
    table = np.random.default_rng(agent_seed).normal(0, 0.5, (N_BINS, N_NEURONS))
    return lambda bins, route, rng: table[bins] + rng.normal(0, noise, (len(bins), N_NEURONS))


def random_code(bins, route, rng):
    """Activity independent of place."""
    return rng.normal(0, 0.5, (len(bins), N_NEURONS))


def seg1_route_code(agent_seed: int):
    """Place code plus, on seg1 only, a vector per upcoming route: prospective, not retro."""
    g = np.random.default_rng(agent_seed)
    table = g.normal(0, 0.5, (N_BINS, N_NEURONS))
    route_vec = g.normal(0, 1.0, (5, N_NEURONS))
    on_seg1 = np.isin(np.arange(N_BINS), MAZE.segment_bins["seg1"])

    def code(bins, route, rng):
        a = table[bins] + rng.normal(0, 0.3, (len(bins), N_NEURONS))
        here = on_seg1[bins]
        a[here] += route_vec[route[here]]
        return a

    return code


def agent_trials(agent_seed: int, code, n: int = 20, arms_of=None) -> list[SimpleNamespace]:
    rng = np.random.default_rng(1000 + agent_seed)
    arms_of = arms_of or (lambda i: rng.permutation([1, 2, 3, 4]).tolist())
    return [make_trial(i, [int(a) for a in arms_of(i)], code, rng) for i in range(n)]


@pytest.fixture(scope="module")
def route_coded() -> dict[str, list]:
    return {f"agent{a}": agent_trials(a, seg1_route_code(a)) for a in range(2)}


# --- spatial decoding ----------------------------------------------------------------------
def test_bin_activity_matrix_means_and_nan():
    bins = np.array([0, 0, 2, -1, 2])
    act = np.array([[1.0], [3.0], [5.0], [100.0], [np.nan]])
    m = bin_activity_matrix(bins, act, 3)
    assert m[0, 0] == 2.0 and m[2, 0] == 5.0  # off-corridor and NaN rows ignored
    assert np.isnan(m[1, 0])


def test_decode_ignores_unvisited_reference_bins():
    ref = np.array([[0.0, 0.0], [np.nan, np.nan], [10.0, 10.0]])
    test = np.array([[9.0, 9.0], [np.nan, np.nan], [0.5, 0.0]])
    assert decode_bins(test, ref).tolist() == [2, -1, 0]
    assert np.isnan(reference_matrix([ref, ref])[1]).all()


def test_place_code_decodes_perfectly():
    res = spatial_decoding(agent_trials(0, place_code(0)))
    assert res["percent_exact"] == 100.0
    assert res["mean_error_bins"] == 0.0
    assert res["chance_percent_exact"] < 5
    assert res["n_predictions"] > 100


def test_place_independent_activity_decodes_near_chance():
    res = spatial_decoding(agent_trials(1, random_code))
    assert res["percent_exact"] < 10
    assert (
        abs(res["mean_error_bins"] - res["chance_mean_error_bins"])
        < 0.2 * res["chance_mean_error_bins"]
    )


def test_bins_unvisited_in_training_do_not_leak_nan():
    code = place_code(3)
    # training trials never take route 4; test trials do
    trials = agent_trials(3, code, arms_of=lambda i: [1, 2, 3] if i < 15 else [4, 1, 2, 3])
    trials[-1].fitness = None  # an episode read without its episode_end event
    trials[-1].activity[:40] = np.nan  # steps whose activity message was lost
    res = spatial_decoding_by_agent({"a": trials})
    pooled = res["pooled"]
    assert pooled["n_unreferenced"] > 0
    assert math.isfinite(pooled["mean_error_bins"]) and pooled["percent_exact"] < 100
    traj = trajectory_coding({"a": trials})
    order = order_effects({"a": trials})
    assert order["agents"]["a"]["n_trials"] == 20
    json.dumps(jsonable({"s": res, "t": traj, "o": order}), allow_nan=False)  # raises on NaN/inf
    # route-4 laps can only be given the one route with a reference
    assert traj["seg3-2"]["confusion"] == [[5, 0], [5, 0]]


# --- trajectory coding ---------------------------------------------------------------------
def test_laps_and_routes(route_coded):
    trial = route_coded["agent0"][0]
    laps = trial_laps(trial)
    assert [lap.route for lap in laps] == trial.reward_sequence
    assert laps[-1].stop == len(trial.bin)


def test_route_code_is_prospective_on_seg1_only(route_coded):
    res = trajectory_coding(route_coded)
    seg1 = res["seg1"]
    assert seg1["kind"] == "prospective" and seg1["chance_percent"] == 25.0
    assert seg1["correct_percent"] == 100.0 and seg1["p"] < 1e-6
    assert seg1["n_laps"] == 2 * 5 * 4
    assert seg1["bins_off"] < 0.5  # the place code still locates bins within the reference
    for seg in ("seg8-1", "seg8-2"):
        r = res[seg]
        assert r["kind"] == "retrospective" and r["chance_percent"] == 50.0
        assert 15 <= r["correct_percent"] <= 85
        assert r["n_laps"] == 20


def test_ttest_matches_scipy(route_coded):
    res = trajectory_coding(route_coded)["seg8-1"]
    correct = np.repeat(
        [1.0, 0.0], [np.trace(res["confusion"]), res["n_laps"] - np.trace(res["confusion"])]
    )
    expected = stats.ttest_1samp(correct, 0.5, alternative="greater")
    assert res["p"] == pytest.approx(expected.pvalue)


def test_balanced_accuracy_of_a_known_confusion():
    # route 1: 3 of 4 right, route 2: 1 of 2 right, route 3: no laps (left out of the mean)
    true = np.array([1, 1, 1, 1, 2, 2])
    predicted = np.array([1, 1, 1, 2, 2, 1])
    assert balanced_accuracy(true, predicted, (1, 2, 3)) == pytest.approx((3 / 4 + 1 / 2) / 2)
    # always answering the frequent route: 4 of 6 right, but balanced accuracy 1 / 2
    assert balanced_accuracy(true, np.ones(6, int), (1, 2)) == pytest.approx(0.5)


def test_permutations_stay_within_agents():
    labels = np.array([1, 1, 2, 3, 3, 4])
    groups = np.array(["a", "a", "a", "b", "b", "b"])
    shuffled = permuted_within(labels, groups, 50, np.random.default_rng(0))
    for row in shuffled:
        assert sorted(row[:3]) == [1, 1, 2] and sorted(row[3:]) == [3, 3, 4]
    assert len({tuple(r) for r in shuffled}) > 1


def test_permutation_p_is_uniform_for_labels_unrelated_to_predictions():
    ps = []
    for seed in range(200):
        g = np.random.default_rng(seed)
        true = g.choice([1, 2, 3, 4], 60, p=[0.4, 0.3, 0.2, 0.1])  # unequal route frequencies
        predicted = g.choice([1, 2, 3, 4], 60, p=[0.5, 0.2, 0.2, 0.1])
        groups = np.repeat(["a", "b"], 30)
        ps.append(permutation_p_value(true, predicted, groups, (1, 2, 3, 4), 500, seed))
    assert abs(np.mean(ps) - 0.5) < 0.05
    assert stats.kstest(ps, "uniform").pvalue > 0.01
    # a perfect decoder reaches the smallest p a permutation test can give
    perfect = permutation_p_value(true, true, groups, (1, 2, 3, 4), 500, 0)
    assert perfect == pytest.approx(1 / 501)


def test_permutation_p_is_deterministic(route_coded):
    assert trajectory_coding(route_coded) == trajectory_coding(route_coded)


def test_too_few_laps_gives_no_verdict():
    code = seg1_route_code(4)
    # five test trials: route 2 in 4 of them (seg3-1 has 4 route-2 laps), route 1 in all five
    arms = lambda i: [1, 2, 3, 4] if i < 19 else [1, 3, 4]  # noqa: E731
    res = trajectory_coding({"a": agent_trials(4, code, arms_of=arms)})
    assert res["seg3-1"]["n_laps_per_route"] == {"1": 5, "2": 4}
    assert not res["seg3-1"]["enough_laps"] and res["seg3-1"]["coded"] is None
    assert res["seg1"]["n_laps_per_route"] == {"1": 5, "2": 4, "3": 5, "4": 5}
    assert res["seg3-2"]["n_laps_per_route"] == {"3": 5, "4": 5}
    assert res["seg3-2"]["enough_laps"] and res["seg3-2"]["coded"] is not None


# --- controls ------------------------------------------------------------------------------
def decoder_counts(rng: np.random.Generator, rate: float, trials: int = 25, k: int = 2):
    """(trials, k) hits and n of a decoder right with probability `rate` on 3 laps per class."""
    n = np.full((trials, k), 3)
    return rng.binomial(n, rate), n


def test_paired_swap_p_is_uniform_for_exchangeable_decoders():
    ps = []
    for seed in range(200):
        g = np.random.default_rng(seed)
        ps.append(paired_swap_p(*decoder_counts(g, 0.6), *decoder_counts(g, 0.6), 500, seed))
    assert abs(np.mean(ps) - 0.5) < 0.05
    assert stats.kstest(ps, "uniform").pvalue > 0.01


def test_paired_swap_p_finds_the_better_decoder_only():
    g = np.random.default_rng(0)
    good, poor = decoder_counts(g, 0.9), decoder_counts(g, 0.5)
    assert paired_swap_p(*good, *poor) < 0.001
    assert paired_swap_p(*poor, *good) > 0.99  # one-sided: a worse decoder is not "beyond"
    assert paired_swap_p(*good, *good) == 1.0  # identical decoders: every swap ties


def test_majority_bin_counts_trials_then_steps():
    one = SimpleNamespace(bin=np.array([3, 3, 3, 5, -1]))
    two = SimpleNamespace(bin=np.array([5, 7, 7, 7, 7]))
    # bins 3 and 7 are each in one trial, 5 in both
    assert majority_bin([one, two], 10) == 5
    # a tie in trials goes to the bin with more steps (7: 4 steps against 3's 3)
    assert majority_bin([one, SimpleNamespace(bin=np.array([7, 7, 7, 7]))], 10) == 7


def test_offline_network_skips_rows_without_inputs():
    genome = unevolved_genomes(1)[0]
    x = np.random.default_rng(1).uniform(0, 1, (6, 91))
    gap = x.copy()
    gap[2] = np.nan
    full, skipped = offline_activity(genome, [np.delete(x, 2, axis=0), gap])
    assert np.isnan(skipped[2]).all()
    assert np.array_equal(np.delete(skipped, 2, axis=0), full)
    # a trial alone equals the network code stepped by hand
    weights, r = unpack_genomes(genome[None]), np.zeros((1, 50))
    for t in range(len(x)):
        r, _ = rnn_step(weights, x[t : t + 1], r)
    assert np.array_equal(offline_activity(genome, [x])[0][-1], r[0])


def test_unevolved_genomes_are_the_gas_first_draws():
    genomes = unevolved_genomes(3)
    assert genomes.shape == (3, 7150) and abs(genomes.std() - 0.3) < 0.01  # GAConfig init_scale
    assert np.array_equal(unevolved_genomes(60)[:3], genomes)  # more agents, same first draws
    assert not np.array_equal(unevolved_genomes(3, seed=1), genomes)


def test_controls_know_place_from_the_camera_and_route_from_the_network(route_coded):
    sources = control_sources(route_coded)
    trial = route_coded["agent0"][0]
    inputs = recorded_inputs(trial)
    assert inputs.shape == (len(trial.bin), 91)
    assert np.array_equal(inputs[:, 11:], trial.grey.reshape(-1, 80) / 255)
    assert np.array_equal(sources["inputs"]["agent0"][0].activity, inputs)
    spatial = spatial_decoding_by_agent(route_coded, controls=sources)
    controls = spatial["controls"]
    # the synthetic camera sees a fixed image per bin: place decodes perfectly from the inputs
    assert controls["inputs"]["percent_exact"] == 100.0
    assert controls["inputs"]["mean_error_bins"] == 0.0
    assert controls["unevolved"]["percent_exact"] > controls["chance"]["percent_exact"]
    assert controls["majority"]["percent_exact"] < 10
    assert controls["chance"]["percent_exact"] == spatial["pooled"]["chance_percent_exact"]
    assert controls["inputs"]["p_rnn_beyond"] == 1.0  # both perfect: nothing beyond the inputs
    assert controls["majority"]["p_rnn_beyond"] < 0.01  # 10 test trials: 2 ** -10 at best
    traj = trajectory_coding(route_coded, controls=sources)
    seg1 = traj["seg1"]
    # the network adds a route vector on seg1; the sensors see only the place
    assert seg1["balanced_accuracy"] == 100.0 and seg1["coded"]
    assert seg1["p_permutation"] < 0.001
    for name in ("inputs", "unevolved"):
        control = seg1["controls"][name]
        assert control["n_laps_per_route"] == seg1["n_laps_per_route"]
        assert control["p_permutation"] > 0.001 and control["balanced_accuracy"] < 60
        assert control["p_rnn_beyond"] < 0.01


# --- order effects -------------------------------------------------------------------------
def test_transition_matrix_known_sequences():
    m = transition_matrix([[1, 4, 3, 2], [1, 4, 3, 2]])
    expected = np.zeros((4, 4))
    expected[0, 3] = expected[3, 2] = expected[2, 1] = 1.0
    np.testing.assert_array_equal(m, expected)  # arm 2 is never followed: a zero row
    m = transition_matrix([[1, 2, 1, 3], [2, 2]])
    np.testing.assert_allclose(m[0], [0, 0.5, 0.5, 0])
    np.testing.assert_allclose(m[1], [0.5, 0.5, 0, 0])  # 2->1 once, 2->2 (repeat) once
    assert not transition_matrix([[], [3]]).any()


# --- ablation ------------------------------------------------------------------------------
ABLATION = {
    "none": {
        "fitness": [3.8, 3.6, 4.0, 3.9, 3.7, 4.1, 3.5, 3.9],
        "steps": [4500, 4600, 4400, 4700, 4550, 4650, 4480, 4520],
    },
    "vision": {
        "fitness": [3.7, 3.5, 3.9, 3.8, 3.6, 4.0, 3.4, 3.8],
        "steps": [4550, 4620, 4450, 4690, 4580, 4600, 4500, 4530],
    },
    "output_weights": {"fitness": [1.0, 1.2, 0.8, 1.1, 0.9, 1.3, 1.0, 0.7], "steps": [5000] * 8},
}


def test_ablation_table_matches_scipy():
    table = ablation_table(ABLATION)
    assert table["threshold"] == bonferroni_threshold(0.01, 2) == 0.005
    rows = {(r["condition"], r["metric"]): r for r in table["rows"]}
    for cond in ("vision", "output_weights"):
        for metric in ("fitness", "steps"):
            res = stats.ranksums(ABLATION[cond][metric], ABLATION["none"][metric])
            row = rows[cond, metric]
            assert row["statistic"] == pytest.approx(res.statistic)
            assert row["p"] == pytest.approx(res.pvalue)
            assert row["significant"] == (res.pvalue < 0.005)
    v = np.array(ABLATION["none"]["fitness"])
    assert rows["none", "fitness"]["ci"] == pytest.approx(
        stats.t.ppf(0.975, 7) * v.std(ddof=1) / np.sqrt(8)
    )
    assert rows["none", "fitness"]["p"] is None
    assert (
        rows["output_weights", "fitness"]["significant"]
        and not rows["vision", "fitness"]["significant"]
    )
    md = ablation_markdown(table)
    assert "| Output Weights | **" in md and "No Ablation" in md


# --- evolution curves ----------------------------------------------------------------------
def write_run(path: Path, best: list[float], steps: list[float]) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    with (path / "generations.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "generation",
                "best",
                "mean",
                "median",
                "best_so_far",
                "mean_steps_best",
                "elapsed_s",
                "time_s",
            ]
        )
        so_far = np.maximum.accumulate(best)
        for g, (b, s, bsf) in enumerate(zip(best, steps, so_far, strict=True)):
            w.writerow([g, b, b / 2, b / 2, bsf, s, g, g])
    return path


def test_best_so_far_steps_follow_the_best_so_far_agent():
    bsf = np.array([1.0, 2.0, 2.0, 3.0, 3.0])
    steps = np.array([5000.0, 4000, 4500, 3000, 4900])
    np.testing.assert_array_equal(best_so_far_steps(bsf, steps), [5000, 4000, 4000, 3000, 3000])


def test_evolution_curves_mean_and_70_band(tmp_path):
    runs = [
        write_run(tmp_path / "r0", [1, 2, 2.5], [5000, 4000, 3500]),
        write_run(tmp_path / "r1", [2, 3, 3.5], [4800, 4200, 3000]),
        write_run(tmp_path / "r2", [1.5, 2.5, 2.0], [4900, 4100, 4000]),
    ]
    c = evolution_curves(runs)
    final = np.array([2.5, 3.5, 2.5])
    half = stats.t.ppf(0.85, 2) * stats.sem(final)
    assert c["fitness"]["mean"][-1] == pytest.approx(final.mean())
    assert c["fitness"]["hi"][-1] - c["fitness"]["mean"][-1] == pytest.approx(half)
    assert c["steps"]["mean"][-1] == pytest.approx(np.mean([3500, 3000, 4100]))
    assert c["fitness"]["n"] == [3, 3, 3]


# --- the whole pipeline --------------------------------------------------------------------
def reject_constant(name: str):
    raise AssertionError(f"results.json holds {name}")


@pytest.mark.slow
def test_analyze_writes_every_section_figure_and_report(tmp_path, route_coded):
    runs = [
        write_run(tmp_path / f"run{i}", [1 + i, 3, 4.5], [5000, 4000, 3200 + 100 * i])
        for i in range(2)
    ]
    out = tmp_path / "report"
    results = analyze(route_coded, out, run_dirs=runs, ablation=ABLATION)
    on_disk = json.loads((out / "results.json").read_text(), parse_constant=reject_constant)
    assert on_disk == results
    for section in (
        "spatial_decoding",
        "trajectory_coding",
        "order_effects",
        "evolution",
        "ablation",
    ):
        assert section in on_disk
    names = {
        "bin_error_map",
        "activity_heatmaps",
        "transitions",
        "trajectory",
        "evolution",
        "ablation",
    }
    assert set(results["figures"]) == names
    for rel in results["figures"].values():
        assert (out / rel).stat().st_size > 1000
    page = (out / "report.html").read_text()
    assert page.count('src="data:image/png;base64,') == len(names)
    md = (out / "report.md").read_text()
    assert "58.0" in md and "| verdict |" in md
    for name in ("ablation.csv", "ablation.json", "ablation.md", "summary.md"):
        assert (out / name).exists()


# --- intervals, both readings of "% of the bins", the lap clock, Holm -----------------------
def test_decoding_intervals_and_both_readings_of_percent_exact(route_coded):
    res = spatial_decoding_by_agent(route_coded, controls=control_sources(route_coded))
    pooled = res["pooled"]
    low, high = pooled["percent_exact_ci95"]
    assert low <= pooled["percent_exact"] <= high
    for key in ("mean_error_bins", "mean_error_m"):
        low, high = pooled[f"{key}_ci95"]
        assert low <= pooled[key] <= high, key
    assert 0 <= pooled["percent_exact_bin_average"] <= 100
    for name in ("inputs", "unevolved", "lap_clock", "majority"):
        c = res["controls"][name]
        assert c["p_rnn_beyond"] <= c["p_rnn_beyond_holm"] <= 1
        assert len(c["percent_exact_ci95"]) == 2


def test_the_bin_average_weighs_bins_not_visits():
    from tmaze_analysis.decoding import DecodingOutcome, summarise_decoding

    def summary(true: list[int], predicted: list[int], trial: list[int]) -> dict:
        n = len(true)
        return summarise_decoding(
            DecodingOutcome(
                np.array(true),
                np.array(predicted),
                np.zeros(n),
                np.zeros(n),
                np.ones(n, bool),
                np.array(trial),
            )
        )

    # trial 0 decodes bins 0, 1 and 2 right; trial 1 visits bin 3 only and gets it wrong
    s = summary([0, 1, 2, 3], [0, 1, 2, 0], [0, 0, 0, 1])
    assert s["percent_exact"] == 75.0 and s["percent_exact_bin_average"] == 75.0
    # bin 0 right in three trials, bin 3 wrong in one: by visits 75 %, by bins 50 %
    s = summary([0, 0, 0, 3], [0, 0, 0, 0], [0, 1, 2, 3])
    assert s["percent_exact"] == 75.0 and s["percent_exact_bin_average"] == 50.0


def test_lap_clock_knows_route_and_time_and_nothing_sensed(route_coded):
    from tmaze_analysis.controls import LAP_CLOCK_ROUTE_WEIGHT, lap_clock_activity

    trial = route_coded["agent0"][0]
    clock = lap_clock_activity(trial)
    laps = trial_laps(trial)
    first = laps[0]
    assert clock[first.start, 4] == 0 and clock[first.start + 7, 4] == 7
    assert clock[first.start, first.route - 1] == LAP_CLOCK_ROUTE_WEIGHT
    assert clock[: first.start, :4].sum() == 0  # no route before the first lap


def test_route_p_values_are_holm_adjusted_across_segments_and_sources(route_coded):
    sources = control_sources(route_coded)
    res = trajectory_coding(route_coded, controls={k: sources[k] for k in ("inputs", "unevolved")})
    family = [res[s] for s in res] + [c for s in res for c in res[s]["controls"].values()]
    assert len(family) == 15
    for r in family:
        assert r["p_permutation"] <= r["p_permutation_holm"] <= 1
    smallest = min(family, key=lambda r: r["p_permutation"])
    assert smallest["p_permutation_holm"] == pytest.approx(min(1.0, 15 * smallest["p_permutation"]))
    for key in ("balanced_accuracy", "correct_percent", "bins_off"):
        low, high = res["seg1"][f"{key}_ci95"]
        assert low <= res["seg1"][key] <= high, key
