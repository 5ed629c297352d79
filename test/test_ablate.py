"""`tmaze ablate`: seven conditions per agent on the fast evaluator, tables that match scipy."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from tmaze_analysis.ablation_stats import ablation_table
from tmaze_cli.main import main
from tmaze_controller.genome import save_genome
from tmaze_evolver.fast import FastEvaluator
from tmaze_evolver.ga import initial_population
from tmaze_study.ablation_run import (
    CONDITIONS,
    read_ablation_trials,
    values_by_condition,
)

TRIALS, STEPS, SEED = 3, 100, 2
AGENTS = ("a-walker", "b-walker")


@pytest.fixture(scope="module")
def genomes() -> np.ndarray:
    return initial_population(3, 7150, np.random.default_rng(0), scale=0.3)[1:]


@pytest.fixture(scope="module")
def ablate_dir(tmp_path_factory: pytest.TempPathFactory, genomes: np.ndarray) -> Path:
    root = tmp_path_factory.mktemp("ablate")
    # the same file name in two directories: the agents are told apart by their directory
    files = []
    for d, g in zip("ab", genomes, strict=True):
        (root / d).mkdir()
        files.append(save_genome(root / d / "walker.npy", g))
    out = root / "out"
    argv = ["ablate", "--genome", *map(str, files), "--trials", str(TRIALS)]
    argv += ["--steps", str(STEPS), "--seed", str(SEED), "--out", str(out), "--quiet"]
    assert main(argv) == 0
    return out


def check_table(table: dict, values: dict) -> None:
    """Every ablation's statistic and p are scipy's rank-sum test of its values against none."""
    assert table["threshold"] == pytest.approx(0.01 / (len(CONDITIONS) - 1))
    rows = {(r["condition"], r["metric"]): r for r in table["rows"]}
    assert set(rows) == {(c.value, m) for c in CONDITIONS for m in ("fitness", "steps")}
    for (condition, metric), row in rows.items():
        v = values[condition][metric]
        assert row["n"] == len(v)
        assert row["mean"] == pytest.approx(np.mean(v))
        if condition == "none":
            assert row["p"] is None
            continue
        expected = stats.ranksums(v, values["none"][metric])
        assert row["statistic"] == pytest.approx(expected.statistic)
        assert row["p"] == pytest.approx(expected.pvalue)
        assert row["significant"] == (expected.pvalue < 0.01 / (len(CONDITIONS) - 1))


def test_files(ablate_dir: Path) -> None:
    names = {p.relative_to(ablate_dir).as_posix() for p in ablate_dir.rglob("*") if p.is_file()}
    tables = {
        f"{stem}.{ext}"
        for stem in ("ablation", *(f"per_agent/{a}" for a in AGENTS))
        for ext in ("csv", "json", "md")
    }
    assert names == {"ablation_trials.csv", "config.json", *tables}
    markdown = (ablate_dir / "ablation.md").read_text()
    for label in ("No Ablation", "Grayscale Vision", "Recurrent Weights", "Bonferroni"):
        assert label in markdown
    config = json.loads((ablate_dir / "config.json").read_text())
    assert config["agents"] == list(AGENTS) and config["trial_seeds"] == [2000, 2001, 2002]
    assert [g["path"].endswith("walker.npy") for g in config["genomes"]] == [True, True]


def test_every_condition_runs_the_same_trials(ablate_dir: Path) -> None:
    trials = read_ablation_trials(ablate_dir)
    assert len(trials) == len(AGENTS) * len(CONDITIONS) * TRIALS
    for condition in CONDITIONS:
        rows = [t for t in trials if t["condition"] == condition]
        assert [(t["agent"], t["trial"], t["seed"]) for t in rows] == [
            (a, i, SEED * 1000 + i) for a in AGENTS for i in range(TRIALS)
        ]


def test_none_is_the_plain_fast_evaluator(ablate_dir: Path, genomes: np.ndarray) -> None:
    outcomes, _ = FastEvaluator().run(genomes, SEED * 1000 + np.arange(TRIALS), STEPS)
    rows = [t for t in read_ablation_trials(ablate_dir) if t["condition"] == "none"]
    assert [(t["fitness"], t["steps"]) for t in rows] == [(o.fitness, o.steps) for o in outcomes]


def test_json_tables_match_scipy(ablate_dir: Path) -> None:
    with (ablate_dir / "ablation_trials.csv").open(newline="") as f:
        raw = list(csv.DictReader(f))
    for agent in (None, *AGENTS):
        values: dict = {}
        for r in raw:
            if agent in (None, r["agent"]):
                by_metric = values.setdefault(r["condition"], {"fitness": [], "steps": []})
                by_metric["fitness"].append(float(r["fitness"]))
                by_metric["steps"].append(float(r["steps"]))
        name = "ablation.json" if agent is None else f"per_agent/{agent}.json"
        table = json.loads((ablate_dir / name).read_text())
        assert table["rows"][0]["n"] == TRIALS * (2 if agent is None else 1)
        check_table(table, values)


def test_table_of_varied_trials_matches_scipy() -> None:
    """The same path on trials whose values differ (short random-genome runs all score 0)."""
    rng = np.random.default_rng(5)
    trials = [
        {
            "agent": a,
            "condition": c.value,
            "trial": i,
            "fitness": rng.uniform(0, 5) - k * 0.3,
            "steps": int(rng.integers(1000, 5000)) + 100 * k,
        }
        for k, c in enumerate(CONDITIONS)
        for a in AGENTS
        for i in range(20)
    ]
    values = values_by_condition(trials)
    assert list(values) == [c.value for c in CONDITIONS]
    check_table(ablation_table(values), values)


def test_reader_errors(tmp_path: Path, ablate_dir: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"ablation_trials\.csv"):
        read_ablation_trials(tmp_path)
    text = (ablate_dir / "ablation_trials.csv").read_text().replace(",none,", ",blindness,")
    (tmp_path / "ablation_trials.csv").write_text(text)
    with pytest.raises(ValueError, match="blindness"):
        read_ablation_trials(tmp_path)


def test_refuses_to_overwrite(ablate_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["ablate", "--genome", "x.npy", "--trials", "1", "--out", str(ablate_dir)]
    assert main(argv) == 2
    assert "--overwrite" in capsys.readouterr().err
