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
    from tmaze_cli.reproduce import STUDY_PRESETS, estimate

    est = estimate(STUDY_PRESETS[preset])
    assert set(est) >= {"evolution", "demo", "ablation", "report"}
    assert all(v >= 0 for v in est.values())
