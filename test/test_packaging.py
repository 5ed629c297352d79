"""Packaging: `colcon build` gives `ros2 run`-resolvable node executables, and the installed
`tmaze doctor` passes here and fails loudly, with a fix, when a check fails."""

from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from timeouts import scaled

from tmaze_ros import doctor

REPO = Path(__file__).resolve().parents[1]
PYTHON_DIR = f"python{sys.version_info.major}.{sys.version_info.minor}"
LOOKUP = "from ament_index_python.packages import get_package_prefix as g; print(g('tmaze'))"


pytestmark = pytest.mark.slow  # colcon build, ros2 run, tmaze doctor


def console_scripts() -> list[str]:
    """The names of setup.py's console_scripts entry points."""
    for node in ast.walk(ast.parse((REPO / "setup.py").read_text())):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values, strict=True):
                if isinstance(key, ast.Constant) and key.value == "console_scripts":
                    return [ast.literal_eval(e).split("=")[0].strip() for e in value.elts]
    raise AssertionError("setup.py declares no console_scripts")


NODE_EXECUTABLES = [name for name in console_scripts() if name != "tmaze"]


def installed(name: str) -> Path:
    """A console script of this environment: beside the interpreter (a venv), else on PATH."""
    beside = Path(sys.executable).with_name(name)
    found = beside if beside.exists() else shutil.which(name)
    if found is None:
        pytest.fail(f"{name} is not installed: pip install '.[test]' (not -e)")
    return Path(found)


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The repository built by colcon into a temporary install prefix (merged layout)."""
    base = tmp_path_factory.mktemp("colcon")
    before = set(os.listdir(REPO))
    env = {
        **os.environ,
        "COLCON_LOG_PATH": str(base / "log"),
        "COLCON_HOME": str(base / "home"),  # no user defaults (e.g. symlink-install)
    }
    env.pop("AMENT_PREFIX_PATH", None)
    result = subprocess.run(
        [
            str(installed("colcon")),
            "build",
            "--base-paths",
            str(REPO),
            "--build-base",
            str(base / "build"),
            "--install-base",
            str(base / "install"),
            "--merge-install",
        ],
        cwd=base,
        env=env,
        capture_output=True,
        text=True,
        timeout=scaled(120),
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "1 package finished" in result.stdout, result.stdout
    new = set(os.listdir(REPO)) - before
    written = {n for n in new if n in {"build", "install", "log"} or n.endswith(".egg-info")}
    assert not written, f"colcon wrote {sorted(written)} into the source tree"
    return base / "install"


def test_colcon_installs_every_python_package(colcon_install: Path) -> None:
    site = colcon_install / "lib" / PYTHON_DIR / "site-packages"
    packages = {p.name for p in REPO.glob("tmaze_*") if (p / "__init__.py").exists()}
    assert packages
    assert packages <= {p.name for p in site.iterdir()}
    assert (colcon_install / "share" / "tmaze" / "package.xml").is_file()


@pytest.mark.parametrize("executable", NODE_EXECUTABLES)
def test_ros2_run_resolves_node(colcon_install: Path, executable: str, tmp_path: Path) -> None:
    """As `ros2 run tmaze <exe>` does: the package prefix from the ament index, then
    <prefix>/lib/tmaze/<exe>, run in the environment install/setup.bash gives."""
    env = {
        **os.environ,
        "AMENT_PREFIX_PATH": str(colcon_install),
        "PYTHONPATH": str(colcon_install / "lib" / PYTHON_DIR / "site-packages"),
    }
    lookup = subprocess.run(
        [sys.executable, "-c", LOOKUP], env=env, capture_output=True, text=True, timeout=scaled(60)
    )
    assert lookup.returncode == 0, lookup.stderr
    prefix = Path(lookup.stdout.strip())
    assert prefix == colcon_install
    exe = prefix / "lib" / "tmaze" / executable
    assert exe.is_file() and os.access(exe, os.X_OK), f"{exe} is not an executable file"
    result = subprocess.run(
        [str(exe), "--help"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=scaled(60),
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "usage:" in result.stdout


def test_doctor_passes(tmp_path: Path) -> None:
    """The installed `tmaze doctor` finds everything it checks, with no help from the shell."""
    env = {k: v for k, v in os.environ.items() if k != "AMENT_PREFIX_PATH"}
    result = subprocess.run(
        [str(installed("tmaze")), "doctor"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=scaled(120),
    )
    assert result.returncode == 0, result.stdout + result.stderr
    report = [line for line in result.stdout.splitlines() if line.startswith("[")]
    assert len(report) == len(doctor.CHECKS), result.stdout
    assert all(line.startswith("[ OK ]") for line in report), result.stdout
    assert result.stdout.rstrip().endswith("doctor: all checks passed")


def raising_check() -> doctor.Check:
    raise RuntimeError("boom")


@pytest.mark.parametrize(
    ("check", "name", "fix"),
    [
        (doctor.check_disk, "disk", "free at least"),
        (raising_check, "raising", "an unexpected error"),
    ],
)
def test_doctor_failure_exits_nonzero_with_fix(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    check: Callable[[], doctor.Check],
    name: str,
    fix: str,
) -> None:
    monkeypatch.setattr(doctor, "MIN_FREE_DISK", 1 << 62)
    monkeypatch.setattr(doctor, "CHECKS", (doctor.check_python, check))
    assert doctor.run_doctor() == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("[ OK ] python")
    assert lines[1].startswith(f"[FAIL] {name}")
    assert lines[2].strip().startswith(f"fix: {fix}")
    assert lines[-1] == "doctor: 1 check(s) failed"


def test_ci_runs_the_readme_test_command() -> None:
    """.ci/run's two halves, joined by &&, are the README's test command, word for word."""
    ci = REPO / ".ci" / "run"
    assert os.access(ci, os.X_OK)
    halves = dict(re.findall(r'^(SETUP|TESTS)="(.+)"$', ci.read_text(), re.MULTILINE))
    assert set(halves) == {"SETUP", "TESTS"}
    command = f"{halves['SETUP']} && {halves['TESTS']}"
    assert f"\n{command}\n" in (REPO / "README.md").read_text()
