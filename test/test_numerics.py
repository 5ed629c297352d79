"""A trial's numbers do not depend on the CPU: no BLAS and no numpy transcendental function on
the trial path (their kernels are chosen for the instruction set), the C library's functions
instead (tmaze_sim/libm.py), checked by running a trial with other kernels forced."""

from __future__ import annotations

import ast
import ctypes
import ctypes.util
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from timeouts import scaled

from tmaze_sim import libm

REPO = Path(__file__).resolve().parents[1]
# The modules a trial runs, in the fast evaluator and in the ROS nodes: everything the fast
# evaluator and the simulator's and controller's node executables (setup.py's console scripts)
# import from the project, found by following the imports. Left out: sensors.py, whose matmuls
# weigh pixel means that are integers for the simulator's image (exact in any order; fractions
# only for real cameras' images of sizes not a multiple of 10 x 8), and maze.py, whose norms
# place analysis bins, not the robot.
TRIAL_ROOTS = ("tmaze_evolver.fast",)
TRIAL_NODES = ("sim_node", "controller_node")
NOT_ON_THE_TRIAL_PATH = {"tmaze_controller/sensors.py", "tmaze_sim/maze.py"}


def console_scripts() -> dict[str, str]:
    """setup.py's console scripts, name -> module."""
    for node in ast.walk(ast.parse((REPO / "setup.py").read_text())):
        if isinstance(node, ast.Dict) and any(
            isinstance(k, ast.Constant) and k.value == "console_scripts" for k in node.keys
        ):
            scripts = ast.literal_eval(node.values[0])
            return dict(
                (name.strip(), target.split(":")[0].strip())
                for name, target in (s.split("=") for s in scripts)
            )
    raise AssertionError("setup.py has no console_scripts")


def module_file(name: str) -> Path | None:
    path = REPO / Path(*name.split("."))
    for candidate in (path.with_suffix(".py"), path / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def project_imports(path: Path) -> set[str]:
    """The project modules (and names that may be modules) a file imports, absolute."""
    package = path.relative_to(REPO).with_suffix("").parts
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join([*package[: len(package) - node.level], *[base] * bool(base)])
            found |= {base, *(f"{base}.{a.name}" for a in node.names)}
    return {m for m in found if m.startswith("tmaze_")}


def trial_path() -> list[str]:
    scripts = console_scripts()
    todo = [module_file(m) for m in (*TRIAL_ROOTS, *(scripts[n] for n in TRIAL_NODES))]
    assert all(todo), todo
    seen: set[Path] = set()
    while todo:
        path = todo.pop()
        if path is None or path in seen:
            continue
        seen.add(path)
        todo += [module_file(m) for m in project_imports(path)]
    return sorted({p.relative_to(REPO).as_posix() for p in seen} - NOT_ON_THE_TRIAL_PATH)


TRIAL_PATH = trial_path()
CPU_DEPENDENT = re.compile(
    r"\bnp\.(tanh|log|log1p|log2|log10|exp|exp2|expm1|sin|cos|tan|arcsin|arccos|arctan|arctan2"
    r"|sinh|cosh|arcsinh|arccosh|arctanh|hypot|cbrt|power|matmul|dot|vdot|inner|tensordot|einsum"
    r"|linalg)\b|\.dot\(|[\w\])]\s*@\s*[\w(\[]|from numpy import"
)


def test_the_trial_path_calls_no_cpu_dependent_numpy_kernel():
    found = [
        f"{path}:{n}: {line.strip()}"
        for path in TRIAL_PATH
        for n, line in enumerate((REPO / path).read_text().splitlines(), 1)
        if CPU_DEPENDENT.search(line.split("#")[0]) and not line.lstrip().startswith(('"', "#"))
    ]
    assert not found, "\n".join(found)


def test_numba_uses_no_svml():
    import numba

    import tmaze_sim  # noqa: F401  (sets NUMBA_DISABLE_INTEL_SVML before numba loads)

    assert not numba.config.USING_SVML


def test_libm_hypot_is_the_c_librarys():
    c_library = ctypes.CDLL(ctypes.util.find_library("m"))
    c_library.hypot.restype = ctypes.c_double
    c_library.hypot.argtypes = [ctypes.c_double, ctypes.c_double]
    rng = np.random.default_rng(4)
    x, y = rng.normal(0, 10, (2, 20000))
    want = np.array([c_library.hypot(a, b) for a, b in zip(x, y, strict=True)])
    assert np.array_equal(libm.hypot(x, y).view(np.uint64), want.view(np.uint64))


@pytest.mark.parametrize("name", ["tanh", "log", "cos", "sin", "tan"])
def test_libm_is_the_c_librarys(name):
    rng = np.random.default_rng(3)
    values = np.concatenate(
        [rng.normal(0, s, 20000) for s in (1e-3, 1.0, 30.0)] + [[0.0, -0.0, 1e-310, 1e300]]
    )
    if name == "log":
        values = np.abs(values)
    got = getattr(libm, name)(values)
    want = np.array([getattr(math, name)(v) if v or name != "log" else -math.inf for v in values])
    assert np.array_equal(got.view(np.uint64), want.view(np.uint64))


TRIAL = """
import hashlib, json, sys
import numpy as np
from tmaze_controller.genome import load_genome
from tmaze_study.demo import run_demo_trials
genome = load_genome(sys.argv[1])
rec = run_demo_trials(genome, np.array([3, 4]), 300, nthread=1, progress=False)
digest = hashlib.sha256()
for array in (rec.pose, rec.activity):
    digest.update(np.ascontiguousarray(array).tobytes())
print(json.dumps(digest.hexdigest()))
"""


def _trial_digest(**env: str) -> str:
    genome = REPO / "config" / "example_genome.json"
    done = subprocess.run(
        [sys.executable, "-c", TRIAL, str(genome)],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO), **env},
        capture_output=True,
        text=True,
        timeout=scaled(600),
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_a_trial_is_the_same_with_other_cpu_kernels(tmp_path):
    """Poses and activities of two 300-step trials, bit for bit, with OpenBLAS's kernels of
    another CPU, numpy's SIMD code above its baseline turned off, and numba compiling for a
    generic x86-64 CPU (its own cache, so that nothing compiled for this CPU is reused). The C
    library's FMA variants are not varied: glibc without them gives other numbers (§2.2)."""
    baseline = _trial_digest()
    variants = {
        "OpenBLAS Prescott kernels": {"OPENBLAS_CORETYPE": "Prescott"},
        "numpy's baseline code only": {"NPY_ENABLE_CPU_FEATURES": "X86_V2"},
        "numba for a generic CPU": {
            "NUMBA_CPU_NAME": "generic",
            "NUMBA_CACHE_DIR": str(tmp_path / "numba-generic"),
        },
    }
    differ = [name for name, env in variants.items() if _trial_digest(**env) != baseline]
    assert not differ, f"trials changed with {differ}"


def test_the_trial_path_is_found_from_its_roots():
    for module in ("tmaze_sim/batch.py", "tmaze_controller/network.py", "tmaze_sim/kernels.py"):
        assert module in TRIAL_PATH, module
