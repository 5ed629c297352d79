"""The campaign page (tmaze_study.campaign): scored from run directories, re-scored from the
bundle, and fresh."""

import json
from pathlib import Path

import numpy as np
import pytest

from tmaze_cli.main import main as tmaze
from tmaze_controller.genome import load_genome
from tmaze_evolver.fast import FastEvaluator
from tmaze_evolver.run import agent_genome_file
from tmaze_sim.task_config import TASK_PRESETS
from tmaze_study import campaign

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / campaign.RESULTS / "results.json"


def test_a_campaign_of_two_small_runs_is_scored_and_written(tmp_path):
    for name, strategy in (("ga-small", "ga"), ("cma-small", "sep-cma")):
        out = tmp_path / campaign.CAMPAIGN / name
        args = ["evolve", "--preset", "smoke", "--task", "memory", "--out", str(out)]
        assert tmaze([*args, "--strategy", strategy]) == 0
        (out / "run_0" / "run_0").mkdir(exist_ok=True)  # a stray folder is no row
    (tmp_path / campaign.BASELINE).mkdir(parents=True)
    assert campaign.main([str(tmp_path)]) == 0
    results = json.loads((tmp_path / campaign.RESULTS / "results.json").read_text())
    assert [r["row"] for r in results["rows"]] == ["cma-small", "ga-small"]
    for row in results["rows"]:
        assert row["task"] == "memory" and row["trial_evaluations"] == 2 * 6 * 2
        assert len(row["fitness"]) == len(campaign.SEEDS) == row["paired"]["n_pairs"]
        assert row["p_holm"] >= row["paired"]["p_paired"]
    assert results["rows"][0]["options"] == "sigma0 0.3; random start"
    text = (tmp_path / campaign.PAGE).read_text()
    assert "No agent of the campaign carries memory" in text and "| cma-small | sep-cma |" in text
    assert (tmp_path / campaign.RESULTS / "forest.png").stat().st_size > 0


def test_a_row_that_trained_on_a_test_seed_is_refused(tmp_path):
    run_dir = tmp_path / "run_0"
    assert tmaze(["evolve", "--preset", "smoke", "--out", str(tmp_path)]) == 0
    validation = json.loads((run_dir / "validation.json").read_text())
    validation["seeds"][0] = campaign.SEEDS[23]
    (run_dir / "validation.json").write_text(json.dumps(validation))
    with pytest.raises(ValueError, match="7003"):
        campaign.unseen_seeds([run_dir])


def test_verdicts_follow_the_numbers():
    row = {"row": "a", "options": "x; from trained-memory/run_0", "excluded_memory": 0.2}
    other = {"row": "b", "options": "y; random start", "excluded_memory": 0.1, "p_holm": 0.9}
    none = {"seeds": list(campaign.SEEDS), "alpha": 0.01, "rows": [{**row, "p_holm": 0.5}]}
    assert campaign.verdict(none).startswith("No agent of the campaign carries memory")
    assert "0.20 revisits per lap" in campaign.verdict(none)
    one = {**none, "rows": [{**row, "p_holm": 0.001}, other]}
    assert campaign.verdict(one).startswith("1 of 2 agents carry memory")
    assert "It was evolved from the hand-wired network" in campaign.verdict(one)
    assert "The other rows exclude memory saving more than 0.10 to 0.10" in campaign.verdict(one)


BUNDLED = json.loads(RESULTS.read_text())["rows"] if RESULTS.is_file() else []


def test_the_campaign_is_bundled_with_six_rows_or_more():
    assert len(BUNDLED) >= 6
    assert {r["row"] for r in BUNDLED} == {n for n, _ in campaign.rows(REPO)}


@pytest.mark.slow
@pytest.mark.parametrize("row", BUNDLED, ids=[r["row"] for r in BUNDLED])
def test_a_campaign_row_scores_its_agent_again(row):
    """The agent of each row, from its bundled run directory, on the first 8 of the seeds."""
    run_dir = REPO / row["run_dir"]
    config = json.loads((run_dir / "config.json").read_text())
    seeds = np.array(campaign.SEEDS[:8])
    result = FastEvaluator(task=TASK_PRESETS[row["task"]]).evaluate(
        load_genome(agent_genome_file(run_dir))[None], seeds, config["max_steps"]
    )
    assert result.fitness[0].tolist() == row["fitness"][:8]


def test_the_page_is_what_the_results_make():
    results = json.loads(RESULTS.read_text())
    assert (REPO / campaign.PAGE).read_text() == campaign.page(results)
