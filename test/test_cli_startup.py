"""`tmaze --help` and every subcommand's `--help` build the whole parser without the heavy
libraries: the dimensions, presets and contracts that the options name import only numpy, so
the help comes at once (its time is `tmaze bench`'s business, not a test's). Run in a fresh
interpreter, since this one has imported everything."""

import json
import subprocess
import sys

import pytest
from timeouts import scaled

from tmaze_cli.main import COMMANDS

HEAVY = ("numba", "mujoco", "scipy", "matplotlib", "rclpy", "rosbags", "ray", "tqdm")

PROBE = """
import contextlib, io, json, sys
from tmaze_cli.main import main
with contextlib.redirect_stdout(io.StringIO()):
    try:
        main(sys.argv[1:])
    except SystemExit:
        pass
print(json.dumps(sorted({m.split(".")[0] for m in sys.modules})))
"""


def modules_after(*argv: str) -> set[str]:
    """The top-level modules loaded once `tmaze ARGV` has run, in a fresh interpreter."""
    out = subprocess.run(
        [sys.executable, "-c", PROBE, *argv],
        capture_output=True,
        text=True,
        timeout=scaled(120),
        check=True,
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("command", [(), *((c,) for c in COMMANDS)], ids=lambda c: " ".join(c))
def test_help_imports_nothing_heavy(command):
    loaded = modules_after(*command, "--help")
    assert "tmaze_cli" in loaded  # the probe ran the parser
    assert not loaded & set(HEAVY), (
        f"tmaze {' '.join(command)} --help imports {loaded & set(HEAVY)}"
    )


def test_the_probe_sees_a_heavy_import():
    """The check itself: a command that runs imports what it needs, and the probe sees it."""
    assert "numba" in modules_after("trial", "--policy", "route:1,2,3,4", "--steps", "1")
