"""Decoding controls on real demo bags: the rebuilt inputs are what the network saw, and
results.json and the report carry the controls, the route statistics and their verdicts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tmaze_analysis.bag import read_bags
from tmaze_analysis.controls import offline_activity, recorded_inputs
from tmaze_cli.main import main
from tmaze_controller.genome import load_genome, save_genome
from tmaze_evolver.ga import initial_population

SEGMENTS = ("seg1", "seg3-1", "seg3-2", "seg8-1", "seg8-2")


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """16 short demo bags of a random genome that drives, and their analysis."""
    root = tmp_path_factory.mktemp("controls")
    genome = save_genome(
        root / "walker.npy", initial_population(3, 7150, np.random.default_rng(0))[2]
    )
    bags, report = root / "demo", root / "report"
    argv = ["demo", "--genome", str(genome), "--trials", "16", "--steps", "200", "--quiet"]
    assert main([*argv, "--out", str(bags)]) == 0
    assert main(["analyze", str(bags), "--out", str(report), "--quiet"]) == 0
    return {"genome": genome, "bags": bags, "report": report}


def test_rebuilt_inputs_are_what_the_network_saw(demo: dict[str, Path]) -> None:
    # the genome run offline on the inputs rebuilt from the bags gives its recorded activity
    trials = read_bags(demo["bags"])[:4]
    inputs = [recorded_inputs(t) for t in trials]
    activity = offline_activity(load_genome(demo["genome"]), inputs)
    for trial, a in zip(trials, activity, strict=True):
        assert np.array_equal(a, trial.activity)


def test_results_carry_the_controls(demo: dict[str, Path]) -> None:
    results = json.loads((demo["report"] / "results.json").read_text())
    controls = results["spatial_decoding"]["controls"]
    for name in ("inputs", "unevolved", "majority"):
        for key in ("percent_exact", "mean_error_bins", "p_rnn_beyond", "agents"):
            assert key in controls[name], (name, key)
    assert set(controls["chance"]) == {"percent_exact", "mean_error_bins"}
    # the paper's setting is 20 trials of 5000 steps: these 200-step trials are not it
    assert results["meta"]["decoding_setting"]["comparable"] is False
    for seg in SEGMENTS:
        row = results["trajectory_coding"][seg]
        for key in ("balanced_accuracy", "majority_percent", "p_permutation", "n_laps_per_route"):
            assert key in row, (seg, key)
        assert set(row["controls"]) == {"inputs", "unevolved"}
        assert (
            row["controls"]["inputs"]["n_laps_per_route"].keys() == row["n_laps_per_route"].keys()
        )


def test_report_states_the_control_verdicts(demo: dict[str, Path]) -> None:
    md = (demo["report"] / "report.md").read_text()
    assert "RNN " in md and "% vs inputs " in md  # the spatial verdict names both
    assert "control: the network's 91 inputs" in md and "control: unevolved network" in md
    # 4 test trials of 200 steps hold fewer than 5 laps per route: no route verdict
    assert md.count("too few laps") >= len(SEGMENTS)
    assert "not comparable: 16 trials of 200 steps" in md
