"""`tmaze reproduce --preset smoke` end to end, and its resumability."""

import json
from pathlib import Path

import pytest

from tmaze_cli.main import main


@pytest.mark.slow
def test_smoke_study_end_to_end_then_resumed(tmp_path: Path, capsys):
    out = tmp_path / "study"
    assert main(["reproduce", "--preset", "smoke", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "estimated" in printed  # the time estimate comes before any work
    results = json.loads((out / "report" / "results.json").read_text())
    for section in (
        "spatial_decoding",
        "trajectory_coding",
        "order_effects",
        "evolution",
        "ablation",
    ):
        assert section in results, section
    html = (out / "report" / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 5
    assert len(list((out / "report").rglob("*.png"))) >= 5
    assert len(list((out / "demo" / "agent_0").glob("trial_*/metadata.yaml"))) == 20
    # a rerun finds every stage done and does no work
    assert main(["reproduce", "--preset", "smoke", "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr().out.count("done already") == 5


def test_a_different_study_in_the_same_directory_is_refused(tmp_path: Path, capsys):
    out = tmp_path / "study"
    out.mkdir()
    (out / "study.json").write_text(json.dumps({"seed": 99}))
    assert main(["reproduce", "--preset", "smoke", "--out", str(out), "--quiet"]) == 2
    assert "different study" in capsys.readouterr().err


@pytest.mark.parametrize("preset", ["smoke", "quick", "paper"])
def test_every_preset_has_an_estimate(preset):
    from tmaze_study.study import STUDY_PRESETS, estimate

    est = estimate(STUDY_PRESETS[preset])
    assert set(est) >= {"evolution", "demo", "ablation", "report"}
    assert all(v >= 0 for v in est.values())


@pytest.mark.slow
def test_a_study_from_bundled_agents_skips_evolution(tmp_path: Path, capsys):
    evolved = tmp_path / "evolved"
    assert main(["evolve", "--preset", "smoke", "--out", str(evolved)]) == 0
    bundled = tmp_path / "agents"
    bundled.mkdir()
    for k in (0, 1):  # two bundled runs (the same run twice): two agents, a band over runs
        run = bundled / f"run_{k}"
        run.mkdir()
        for name in ("agent_genome.json", "generations.csv", "config.json"):
            (run / name).write_bytes((evolved / "run_0" / name).read_bytes())
    capsys.readouterr()
    out = tmp_path / "study"
    argv = ["reproduce", "--preset", "smoke", "--agents", str(bundled), "--out", str(out)]
    assert main([*argv, "--quiet"]) == 0
    assert "skipped: 2 bundled run(s)" in capsys.readouterr().out
    assert not (out / "evolution").exists()
    results = json.loads((out / "report" / "results.json").read_text())
    assert results["evolution"]["n_runs"] == 2 and results["meta"]["agents"] == [
        "agent_0",
        "agent_1",
    ]
    assert "baselines" in results and "memory" in results
    base = results["baselines"]
    assert {"fitness_mean", "fitness_ci95", "steps_mean", "n_trials", "memory"} <= set(
        base["blind_drive"]
    )
    for agent in ("agent_0", "agent_1"):
        for control in ("state_reset", "memoryless_own_pace"):
            assert len(base[control][agent]["fitness_ci95"]) == 2
        memory = results["memory"][agent]
        assert {"p_paired", "p_paired_holm", "markov"} <= set(memory)
        assert 0 < memory["p_paired"] <= 1 and "p_markov" in memory["markov"]
    provenance = results["provenance"]
    assert {"commit", "libraries", "cpu", "seeds", "demo_trials", "ablation_trials"} <= set(
        provenance
    )
    assert len(provenance["demo_trials"]["agent_0"]) == 20
    assert len(base["blind_drive"]["trials"]) == 20


@pytest.mark.parametrize("layout", ["missing", "empty", "no genome", "bad genome"])
def test_a_missing_or_malformed_agent_directory_is_one_line_error(tmp_path: Path, capsys, layout):
    bundled = tmp_path / "agents"
    if layout != "missing":
        bundled.mkdir()
    if layout in ("no genome", "bad genome"):
        (bundled / "run_0").mkdir()
        (bundled / "run_0" / "generations.csv").write_text("generation,best\n")
    if layout == "bad genome":
        (bundled / "run_0" / "agent_genome.json").write_text('{"genome": [1, 2]}')
    argv = ["reproduce", "--preset", "smoke", "--agents", str(bundled), "--out", str(tmp_path)]
    assert main([*argv, "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tmaze reproduce: error: --agents") and "\n" not in err
