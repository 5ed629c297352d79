"""mypy on every tmaze package with the project's configuration ([tool.mypy] in pyproject.toml):
no error, no unused `# type: ignore`."""

import subprocess
import sys
from pathlib import Path

import pytest
from timeouts import scaled

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_mypy_is_clean_on_the_whole_package():
    done = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=scaled(900),
    )
    print(done.stdout, done.stderr)
    assert done.returncode == 0, f"mypy reports errors:\n{done.stdout}{done.stderr}"
