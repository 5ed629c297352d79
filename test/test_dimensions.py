"""One source for every dimension (issue 16): a module that needs the trial timeout, a sensor
count, the camera size, the control period or the network's size imports it from the module that
owns it (tmaze_sim.task, tmaze_sim.robot, tmaze_controller.genome) instead of writing the number.

The checks read the code's literals with `ast`, so comments and docstrings may still say 5000.
"""

import ast
from pathlib import Path

import pytest

from tmaze_controller import genome
from tmaze_sim import robot, task

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("tmaze_sim", "tmaze_controller", "tmaze_evolver", "tmaze_analysis", "tmaze_cli")

TIMEOUT_OWNER = "tmaze_sim/task.py"
# Modules that still write the timeout themselves (under edit by others while issue 16 was worked
# on); each is to import tmaze_sim.task.TIMEOUT_STEPS and then leave this list.
TIMEOUT_PENDING = {
    "tmaze_sim/batch.py",
    "tmaze_sim/node.py",
    "tmaze_cli/cmd_ablate.py",
    "tmaze_cli/cmd_demo.py",
    "tmaze_cli/cmd_trial.py",
    "tmaze_cli/cmd_up.py",
}

# Modules whose dimensions all come from their owners: none of these literals in their code.
# (topics.py's 10 is also its QoS depth, so its camera size is checked by name below.)
CONVERTED = {
    "tmaze_ros/topics.py": {robot.N_IR, genome.N_NEURONS, robot.IR_MAX_RANGE},
    "tmaze_analysis/records.py": {
        robot.N_IR,
        robot.CAMERA_WIDTH,
        robot.CAMERA_HEIGHT,
        genome.N_NEURONS,
        robot.CONTROL_PERIOD,
    },
}


def numeric_literals(path: Path) -> list[tuple[int, float]]:
    """(line, value) of every int or float literal in a module's code (bools are not numbers)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    return [
        (node.lineno, node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant) and type(node.value) in (int, float)
    ]


def modules() -> list[str]:
    return sorted(
        p.relative_to(REPO).as_posix()
        for package in PACKAGES
        for p in (REPO / package).rglob("*.py")
    )


def test_the_trial_timeout_is_written_once():
    writers = {
        m
        for m in modules()
        if any(value == task.TIMEOUT_STEPS for _, value in numeric_literals(REPO / m))
    }
    assert writers - TIMEOUT_PENDING == {TIMEOUT_OWNER}, (
        "import tmaze_sim.task.TIMEOUT_STEPS instead of writing the timeout"
    )
    converted = TIMEOUT_PENDING - writers
    assert not converted, f"no longer write the timeout: remove {sorted(converted)} from PENDING"


@pytest.mark.parametrize("module", sorted(CONVERTED))
def test_converted_modules_write_no_dimension(module):
    found = [
        (line, value)
        for line, value in numeric_literals(REPO / module)
        if value in CONVERTED[module]
    ]
    assert not found, f"{module} writes dimensions (line, value) {found}; import them"


def test_the_topic_contract_names_its_sizes_by_their_owners():
    tree = ast.parse((REPO / "tmaze_ros/topics.py").read_text(encoding="utf-8"))
    assigned = {
        n.targets[0].id: n.value
        for n in tree.body
        if isinstance(n, ast.Assign) and isinstance(n.targets[0], ast.Name)
    }
    for name in ("IMAGE_WIDTH", "IMAGE_HEIGHT", "RANGE_MAX"):
        assert not isinstance(assigned[name], ast.Constant), f"topics.{name} is written as a number"
