"""Layers import downward only (docs/design.md §2.1).

tmaze_sim (0) < tmaze_controller (1) < tmaze_ros (2) < the core's nodes (3) < tmaze_evolver (4) <
tmaze_analysis (5) < tmaze_study (6) < tmaze_cli (7): a module may import its own layer and the
layers below it. The ROS floor, tmaze_ros, holds what every node shares (entry point and
environment defaults, the callback guard, parameter descriptors, the ROS types, the topic contract
and the scene messages' CDR); it sits on the ROS-free core, whose robot and network own the sizes
in the contract, and below every node, so the two nodes of the core packages (tmaze_sim.node,
tmaze_controller.node) count in a layer above it. The test reads every import statement of the
project with `ast`, those inside functions included, and fails on one that runs upward.
"""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# A module's layer is that of the longest of these names that it is, or lies under.
LAYERS = {
    "tmaze_sim": 0,
    "tmaze_controller": 1,
    "tmaze_ros": 2,
    "tmaze_sim.node": 3,
    "tmaze_controller.node": 3,
    "tmaze_evolver": 4,
    "tmaze_analysis": 5,
    "tmaze_study": 6,
    "tmaze_cli": 7,
}
PACKAGES = sorted({name.split(".")[0] for name in LAYERS})


def layer(module: str) -> int:
    """The layer of a project module (see LAYERS)."""
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in LAYERS:
            return LAYERS[".".join(parts[:n])]
    raise KeyError(module)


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
    return {name for name in found if name.split(".")[0] in PACKAGES}


def upward_imports() -> set[tuple[str, str]]:
    """(importer, imported) for every import into a higher layer."""
    pairs = set()
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            importer = module_name(path)
            for target in imported_modules(path):
                if layer(target) > layer(importer):
                    pairs.add((importer, target))
    return pairs


def test_no_upward_import():
    found = sorted(upward_imports())
    assert not found, (
        "imports that run upward between the layers (docs/design.md §2.1): "
        + ", ".join(f"{a} -> {b}" for a, b in found)
        + "; move what both need to the lower layer"
    )


def test_every_package_has_a_layer():
    packages = {p.name for p in REPO.glob("tmaze_*") if (p / "__init__.py").is_file()}
    assert packages == set(PACKAGES)


def test_the_core_nodes_sit_above_the_floor_and_the_core_below_it():
    assert layer("tmaze_sim.node") > layer("tmaze_ros.topics") > layer("tmaze_controller.genome")
    assert layer("tmaze_sim.robot") == layer("tmaze_sim") < layer("tmaze_ros")


def test_the_walk_sees_relative_lazy_and_from_imports(tmp_path, monkeypatch):
    """The import reader itself: a relative import, one inside a function and `from a import b`
    of a module all resolve to the module imported; a core node may import the floor, the rest
    of its package may not import the node."""
    monkeypatch.setattr(f"{__name__}.REPO", tmp_path)
    for package in ("tmaze_sim", "tmaze_ros", "tmaze_cli"):
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / "tmaze_cli" / "guard.py").write_text("")
    (tmp_path / "tmaze_ros" / "topics.py").write_text("")
    (tmp_path / "tmaze_sim" / "robot.py").write_text("")
    (tmp_path / "tmaze_sim" / "batch.py").write_text("from . import node\n")
    node = tmp_path / "tmaze_sim" / "node.py"
    node.write_text(
        "from . import robot\n"
        "from .robot import BODY_RADIUS\n"
        "from tmaze_ros import topics\n"
        "def main():\n"
        "    from tmaze_cli import guard\n"
        "    import tmaze_cli\n"
    )
    assert imported_modules(node) == {
        "tmaze_sim.robot",
        "tmaze_ros.topics",
        "tmaze_cli.guard",
        "tmaze_cli",
    }
    assert upward_imports() == {
        ("tmaze_sim.node", "tmaze_cli.guard"),
        ("tmaze_sim.node", "tmaze_cli"),
        ("tmaze_sim.batch", "tmaze_sim.node"),
    }
