"""Where a result came from: the code, the libraries, the machine (for results.json).

Bit for bit, a trial depends on the CPU's instruction set and the C library as well as on the
code and the wheels (docs/design.md §2.2), so all of them are written down beside the seeds.
"""

from __future__ import annotations

import os
import platform
import subprocess
from importlib import metadata
from typing import Any

LIBRARIES = ("tmaze", "numpy", "numba", "llvmlite", "mujoco", "scipy")


def git_commit(cwd: str | None = None) -> str | None:
    """The commit checked out where the command ran (None outside a git checkout)."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def library_versions() -> dict[str, str | None]:
    """The installed version of each library the trial path runs on (None where missing)."""
    out: dict[str, str | None] = {}
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def provenance(**extra: Any) -> dict[str, Any]:
    """Commit, libraries, Python, C library, CPU and cores, with `extra` (seeds, ...) after."""
    libc = " ".join(platform.libc_ver()).strip() or None
    return {
        "commit": git_commit(),
        "libraries": library_versions(),
        "python": platform.python_version(),
        "c_library": libc,
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        **extra,
    }
