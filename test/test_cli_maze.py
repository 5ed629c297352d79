"""`tmaze maze`: the geometry summary, and `--png` writes a labelled picture of the maze."""

from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from tmaze_cli.main import main
from tmaze_sim.maze import DEFAULT_MAZE


@pytest.fixture(autouse=True)
def _restore_ament_prefix_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """main() adds this environment's prefix to AMENT_PREFIX_PATH; undo it after each test."""
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)


def test_maze_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "figs" / "maze.png"
    assert main(["maze", "--png", str(png)]) == 0
    out = capsys.readouterr().out
    assert f"{len(DEFAULT_MAZE.bin_centers)} analysis bins" in out
    assert f"wrote {png}" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rgba = (matplotlib.image.imread(png) * 255).astype(np.uint8)
    assert rgba.shape[0] > 800 and rgba.shape[1] > 800 and rgba.shape[2] == 4
    colours = np.unique(rgba.reshape(-1, 4).view(np.uint32))
    assert len(colours) > 100  # walls, doors, panels, bins, labels: not a blank canvas


def test_maze_without_png_only_describes(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["maze"]) == 0
    out = capsys.readouterr().out
    for j in DEFAULT_MAZE.spec.junctions:
        assert j.name in out
    assert "wrote" not in out
