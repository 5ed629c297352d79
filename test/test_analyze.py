"""`tmaze analyze` end to end: demo bags of one genome (and an ablation run and an evolution run)
in, every section, figure and a self-contained report out; clear errors for bad input."""

from __future__ import annotations

import base64
import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest

from tmaze_analysis.curves import COLUMNS
from tmaze_cli.main import main
from tmaze_controller.genome import save_genome
from tmaze_evolver.ga import initial_population

PNG = b"\x89PNG\r\n\x1a\n"
FIGURES = (
    "bin_error_map",
    "activity_heatmaps",
    "transitions",
    "trajectory",
    "evolution",
    "ablation",
)


pytestmark = pytest.mark.slow  # tmaze analyze end to end on recorded demos


def no_nan(text: str) -> dict:
    """json.loads that refuses NaN and infinities, which plain JSON has no words for."""

    def refuse(word: str) -> None:
        raise ValueError(f"results.json holds {word}")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """20 demo bags of a random genome that drives (it rarely if ever reaches a reward), a
    small ablation run of it and a fake evolution run."""
    root = tmp_path_factory.mktemp("analyze")
    genome = save_genome(
        root / "walker.npy", initial_population(3, 7150, np.random.default_rng(0))[2]
    )
    demo = root / "demo"
    argv = ["demo", "--genome", str(genome), "--trials", "20", "--steps", "300"]
    assert main([*argv, "--out", str(demo), "--quiet"]) == 0
    ablation = root / "ablation"
    argv = ["ablate", "--genome", str(genome), "--trials", "3", "--steps", "50"]
    assert main([*argv, "--out", str(ablation), "--quiet"]) == 0
    run = root / "run_0"
    run.mkdir()
    with (run / "generations.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        for g in range(5):
            best = 0.5 * g
            writer.writerow(
                {
                    "generation": g,
                    "best": best,
                    "mean": best / 2,
                    "median": best / 3,
                    "best_so_far": best,
                    "mean_steps_best": 5000 - 100 * g,
                    "elapsed_s": 10.0 * g,
                    "time_s": 10.0,
                }
            )
    return {"genome": genome, "demo": demo, "ablation": ablation, "run": run}


@pytest.fixture(scope="module")
def report_dir(inputs: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report")
    argv = ["analyze", str(inputs["demo"]), "--runs", str(inputs["run"])]
    assert main([*argv, "--ablation", str(inputs["ablation"]), "--out", str(out), "--quiet"]) == 0
    return out


def test_every_section_and_no_nan(report_dir: Path) -> None:
    results = no_nan((report_dir / "results.json").read_text())
    for section in (
        "spatial_decoding",
        "trajectory_coding",
        "order_effects",
        "evolution",
        "ablation",
    ):
        assert section in results, section
    # the agent is named by the bags' metadata (tmaze demo records the genome's name)
    assert results["meta"]["trials_per_agent"] == {"walker": 20}
    spatial = results["spatial_decoding"]["pooled"]
    assert spatial["n_test_trials"] == 5 and spatial["n_predictions"] > 0
    assert 0 <= spatial["percent_exact"] <= 100
    assert set(results["trajectory_coding"]) == {"seg1", "seg3-1", "seg3-2", "seg8-1", "seg8-2"}
    assert set(results["order_effects"]["agents"]) == {"walker"}
    assert {r["condition"] for r in results["ablation"]["rows"]} >= {"none", "vision"}


def test_baselines_and_memory_at_the_demo_settings(report_dir: Path) -> None:
    results = no_nan((report_dir / "results.json").read_text())
    base = results["baselines"]
    # the demo's 20 trial seeds and its 300-step limit, read from the bags
    assert base["seeds"] == list(range(20)) and base["max_steps"] == 300
    for name in ("perfect_memory", "memoryless_uniform", "memoryless_agent"):
        assert base[name]["n_trials"] == 20 and base[name]["steps_mean"] == 300
    assert set(base["memoryless_agent"]["agents"]) == {"walker"}
    assert set(results["memory"]) == {"walker"}
    assert {"observed", "null_mean", "p_permutation", "n_laps"} <= set(results["memory"]["walker"])
    # the genome the bags name is found, so the agent has its state-reset twin and paired test
    assert base["state_reset"]["walker"]["n_trials"] == 20
    assert 0 < results["memory"]["walker"]["p_paired"] <= 1
    assert base["blind_drive"]["n_trials"] == 20
    markdown = (report_dir / "report.md").read_text()
    assert "## Behaviour and memory" in markdown and "| perfect memory (oracle) |" in markdown
    assert "## Does the network carry memory? The paired test" in markdown


def test_every_figure_is_a_png(report_dir: Path) -> None:
    results = no_nan((report_dir / "results.json").read_text())
    assert set(results["figures"]) == set(FIGURES)
    for name in FIGURES:
        path = report_dir / results["figures"][name]
        assert path.read_bytes()[:8] == PNG, name


def test_report_is_self_contained(report_dir: Path) -> None:
    page = (report_dir / "report.html").read_text()
    images = re.findall(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    assert len(images) == len(FIGURES)
    assert all(base64.b64decode(b)[:8] == PNG for b in images)
    assert 'src="figures/' not in page  # nothing outside the file
    for heading in (
        "Comparison with the paper",
        "Spatial decoding",
        "Trajectory coding",
        "Order effects",
        "Evolution",
        "Ablation",
    ):
        assert f">{heading}</h2>" in page
    markdown = (report_dir / "report.md").read_text()
    for link in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", markdown):
        assert (report_dir / link).is_file()


def test_two_directories_are_two_agents(inputs: dict[str, Path], tmp_path: Path) -> None:
    other = tmp_path / "other"
    argv = ["demo", "--genome", str(inputs["genome"]), "--trials", "17", "--steps", "300"]
    assert main([*argv, "--seed", "1", "--agent", "again", "--out", str(other), "--quiet"]) == 0
    out = tmp_path / "report"
    assert main(["analyze", str(inputs["demo"]), str(other), "--out", str(out), "--quiet"]) == 0
    results = no_nan((out / "results.json").read_text())
    assert results["meta"]["trials_per_agent"] == {"walker": 20, "again": 17}
    assert set(results["spatial_decoding"]["agents"]) == {"walker", "again"}


def test_an_agent_that_never_leaves_home(tmp_path: Path) -> None:
    genome = save_genome(tmp_path / "still.npy", np.zeros(7150))
    demo, out = tmp_path / "demo", tmp_path / "report"
    argv = ["demo", "--genome", str(genome), "--trials", "16", "--steps", "20", "--out", str(demo)]
    assert main([*argv, "--quiet"]) == 0
    assert main(["analyze", str(demo), "--out", str(out), "--quiet"]) == 0
    results = no_nan((out / "results.json").read_text())
    assert results["trajectory_coding"]["seg1"]["n_laps"] == 0


def run_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    return capsys.readouterr().err


def test_missing_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = run_error(["analyze", str(tmp_path / "nowhere"), "--out", str(tmp_path)], capsys)
    assert "nowhere" in err and "no such" in err
    err = run_error(["analyze", str(tmp_path), "--out", str(tmp_path / "o")], capsys)
    assert "neither a bag nor a directory of bags" in err


def test_corrupt_bag_is_named(
    inputs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bags = tmp_path / "bags"
    for src in sorted(inputs["demo"].iterdir()):
        (bags / src.name).mkdir(parents=True)
        for f in src.iterdir():
            (bags / src.name / f.name).write_bytes(f.read_bytes())
    broken = bags / "trial_007" / "trial_007_0.mcap"
    data = bytearray(broken.read_bytes())
    data[len(data) // 3 : len(data) // 3 + 4096] = b"\x00" * 4096
    broken.write_bytes(bytes(data))
    err = run_error(["analyze", str(bags), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert "trial_007_0.mcap" in err


def test_too_few_trials_get_the_per_trial_figures(
    inputs: dict[str, Path], tmp_path: Path, capsys
) -> None:
    """One trial (a real robot's recording) is no train/test split, but still has its path and
    its neurons on the maze: those figures, its outcome, and why the rest were left out."""
    out = tmp_path / "one"
    argv = ["analyze", str(inputs["demo"] / "trial_000"), "--out", str(out), "--quiet"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "need more than --train 15" in captured.err and "per-trial figures only" in captured.err
    assert "trial 0:" in captured.out
    results = json.loads((out / "results.json").read_text())
    assert "per-trial figures only" in results["meta"]["per_trial_only"]
    ((name, (trial,)),) = results["trials"].items()
    assert trial["steps"] > 0 and trial["complete"]
    assert sorted(p.name for p in (out / "figures").iterdir()) == [
        f"{name}_trial0_activity_heatmaps.png",
        f"{name}_trial0_trajectory.png",
    ]


def test_missing_ablation_and_run_dirs(inputs: dict[str, Path], tmp_path: Path, capsys) -> None:
    demo = str(inputs["demo"])
    err = run_error(["analyze", demo, "--ablation", str(tmp_path), "--out", str(tmp_path)], capsys)
    assert "ablation_trials.csv" in err
    err = run_error(["analyze", demo, "--runs", str(tmp_path), "--out", str(tmp_path)], capsys)
    assert "generations.csv" in err
