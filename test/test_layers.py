"""Layers import downward only (docs/design.md §2.1).

tmaze_sim (0) < tmaze_controller (1) < tmaze_evolver (2) < tmaze_analysis (3) < tmaze_cli (4): a
module may import its own package and the packages below it. The test reads every import
statement of the project with `ast`, those inside functions included, and fails on one that runs
upward and is not a known exception.
"""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LAYERS = {
    "tmaze_sim": 0,
    "tmaze_controller": 1,
    "tmaze_evolver": 2,
    "tmaze_analysis": 3,
    "tmaze_cli": 4,
}

# The upward imports that exist today, (importing module, imported module). They go with issue
# 16's layer move, a ROS floor below every node for what the nodes share (entry point and
# environment defaults, the callback guard, parameter descriptors, the topic contract); until
# then no new one may join.
KNOWN_UPWARD = {
    ("tmaze_sim.node", "tmaze_analysis.topics"),
    # added after this test (78d86a9): the scene messages' CDR, a part of the same contract
    ("tmaze_sim.node", "tmaze_analysis.scene"),
    ("tmaze_sim.node", "tmaze_cli.guard"),
    ("tmaze_sim.node", "tmaze_cli.rosenv"),
    ("tmaze_sim.node", "tmaze_cli.rosparams"),
    ("tmaze_controller.node", "tmaze_cli.guard"),
    ("tmaze_controller.node", "tmaze_cli.rosenv"),
    ("tmaze_controller.node", "tmaze_cli.rosparams"),
    ("tmaze_evolver.node", "tmaze_cli.rosenv"),
    ("tmaze_evolver.node", "tmaze_cli.rosparams"),
    ("tmaze_evolver.ros_backend", "tmaze_cli.guard"),
    ("tmaze_evolver.ros_bench", "tmaze_cli.rosenv"),
    ("tmaze_analysis.recorder_node", "tmaze_cli.guard"),
    ("tmaze_analysis.recorder_node", "tmaze_cli.rosenv"),
    ("tmaze_analysis.recorder_node", "tmaze_cli.rosparams"),
}


def module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_module(name: str) -> bool:
    base = REPO.joinpath(*name.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def imported_modules(path: Path) -> set[str]:
    """Every project module `path` imports: `import a.b`, `from a import b` (b a module or a
    name of a), relative imports resolved against the importing module's package."""
    importer = module_name(path)
    package = importer if path.name == "__init__.py" else importer.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                source = ".".join([*base, *([node.module] if node.module else [])])
            else:
                source = node.module or ""
            for alias in node.names:
                child = f"{source}.{alias.name}"
                found.add(child if is_module(child) else source)
    return {name for name in found if name.split(".")[0] in LAYERS}


def upward_imports() -> set[tuple[str, str]]:
    """(importer, imported) for every import into a higher layer."""
    pairs = set()
    for package in LAYERS:
        for path in sorted((REPO / package).rglob("*.py")):
            importer = module_name(path)
            for target in imported_modules(path):
                if LAYERS[target.split(".")[0]] > LAYERS[package]:
                    pairs.add((importer, target))
    return pairs


def test_no_new_upward_import():
    new = sorted(upward_imports() - KNOWN_UPWARD)
    assert not new, (
        "imports that run upward between the layers (docs/design.md §2.1): "
        + ", ".join(f"{a} -> {b}" for a, b in new)
        + "; move what both need to the lower layer"
    )


def test_the_known_exceptions_still_exist():
    gone = sorted(KNOWN_UPWARD - upward_imports())
    assert not gone, f"no longer imported upward, remove from KNOWN_UPWARD: {gone}"


def test_the_walk_sees_relative_lazy_and_from_imports(tmp_path, monkeypatch):
    """The import reader itself: a relative import, one inside a function and `from a import b`
    of a module all resolve to the module imported."""
    monkeypatch.setattr(f"{__name__}.REPO", tmp_path)
    for package in ("tmaze_sim", "tmaze_cli"):
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / "tmaze_cli" / "guard.py").write_text("")
    (tmp_path / "tmaze_sim" / "robot.py").write_text("")
    node = tmp_path / "tmaze_sim" / "node.py"
    node.write_text(
        "from . import robot\n"
        "from .robot import BODY_RADIUS\n"
        "def main():\n"
        "    from tmaze_cli import guard\n"
        "    import tmaze_cli\n"
    )
    assert imported_modules(node) == {"tmaze_sim.robot", "tmaze_cli.guard", "tmaze_cli"}
    assert upward_imports() == {
        ("tmaze_sim.node", "tmaze_cli.guard"),
        ("tmaze_sim.node", "tmaze_cli"),
    }
