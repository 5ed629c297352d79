"""Layers import downward only (docs/design.md §2.1).

tmaze_sim (0) < tmaze_controller (1) < tmaze_contract (2) < tmaze_evolver (3) < tmaze_analysis (4)
< tmaze_study (5) < tmaze_ros (6) < tmaze_cli (7): a module may import its own package and the
packages below it. The ROS-free core and the message contract come first; every rclpy line lives
in tmaze_ros, above all of them; the command line is on top. The test reads every import
statement of the project with `ast`, those inside functions included, and fails on one that runs
upward, or on an rclpy import outside tmaze_ros.
"""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# The packages, lowest first: a package's layer is its place here.
ORDER = (
    "tmaze_sim",
    "tmaze_controller",
    "tmaze_contract",
    "tmaze_evolver",
    "tmaze_analysis",
    "tmaze_study",
    "tmaze_ros",
    "tmaze_cli",
)
ROS_LAYER = "tmaze_ros"
PACKAGES = sorted(ORDER)


def layer(module: str) -> int:
    """The layer of a project module: its package's place in ORDER."""
    return ORDER.index(module.split(".")[0])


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


def ros_imports(path: Path) -> set[str]:
    """The ROS client modules `path` imports: rclpy and the interface packages whose Python
    code rosidl generates for it (std_msgs, sensor_msgs, std_srvs, rcl_interfaces, ...)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level:
            names = [node.module or ""]
        else:
            continue
        for name in names:
            root = name.split(".")[0]
            if root == "rclpy" or root.endswith(("_msgs", "_srvs", "_interfaces")):
                found.add(name)
    return found


def ros_outside_its_layer() -> dict[str, set[str]]:
    """Modules outside tmaze_ros that import a ROS client module, with what they import."""
    return {
        module_name(path): found
        for package in PACKAGES
        if package != ROS_LAYER
        for path in sorted((REPO / package).rglob("*.py"))
        if (found := ros_imports(path))
    }


def test_every_rclpy_line_is_in_the_ros_layer():
    found = ros_outside_its_layer()
    assert not found, f"ROS client imports outside {ROS_LAYER} (docs/design.md §2.1): " + ", ".join(
        f"{m}: {', '.join(sorted(n))}" for m, n in sorted(found.items())
    )


def test_the_ros_layer_sits_above_the_core_and_the_contract_between():
    assert layer("tmaze_ros.nodes.sim_node") > layer("tmaze_study.demo")
    assert layer("tmaze_analysis.bag.reader") > layer("tmaze_contract.topics")
    assert layer("tmaze_contract.topics") > layer("tmaze_controller.genome")
    assert layer("tmaze_cli.main") > layer("tmaze_ros")


def test_the_walk_sees_relative_lazy_and_from_imports(tmp_path, monkeypatch):
    """The import reader itself: a relative import, one inside a function and `from a import b`
    of a module all resolve to the module imported; an upward one is found wherever it is, and
    so is an rclpy import outside the ROS layer."""
    monkeypatch.setattr(f"{__name__}.REPO", tmp_path)
    for package in ("tmaze_sim", "tmaze_contract", "tmaze_ros", "tmaze_ros/nodes", "tmaze_cli"):
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / "tmaze_cli" / "app.py").write_text("")
    (tmp_path / "tmaze_contract" / "topics.py").write_text("")
    (tmp_path / "tmaze_ros" / "guard.py").write_text("import rclpy\n")
    (tmp_path / "tmaze_sim" / "robot.py").write_text("from std_msgs.msg import String\n")
    (tmp_path / "tmaze_sim" / "batch.py").write_text("from tmaze_ros.nodes import sim_node\n")
    node = tmp_path / "tmaze_ros" / "nodes" / "sim_node.py"
    node.write_text(
        "from tmaze_sim import robot\n"
        "from tmaze_sim.robot import BODY_RADIUS\n"
        "from .. import guard\n"
        "from tmaze_contract import topics\n"
        "def main():\n"
        "    from tmaze_cli import app\n"
        "    import tmaze_cli\n"
    )
    assert imported_modules(node) == {
        "tmaze_sim.robot",
        "tmaze_ros.guard",
        "tmaze_contract.topics",
        "tmaze_cli.app",
        "tmaze_cli",
    }
    assert upward_imports() == {
        ("tmaze_ros.nodes.sim_node", "tmaze_cli.app"),
        ("tmaze_ros.nodes.sim_node", "tmaze_cli"),
        ("tmaze_sim.batch", "tmaze_ros.nodes.sim_node"),
    }
    assert ros_outside_its_layer() == {"tmaze_sim.robot": {"std_msgs.msg"}}
