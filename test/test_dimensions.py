"""One source for every dimension: a module that needs the trial timeout, a sensor count, the
camera size, the control period or the network's size imports it from the module that owns it
(tmaze_sim.task_config, tmaze_sim.robot, tmaze_controller.genome) instead of writing the number.

The checks read the code's literals with `ast`, so comments and docstrings may still say 5000.
"""

import ast
from pathlib import Path

import pytest

from tmaze_controller import genome
from tmaze_sim import robot, task_config

REPO = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.name for p in REPO.glob("tmaze_*") if (p / "__init__.py").is_file())

TIMEOUT_OWNER = "tmaze_sim/task_config.py"

# The sizes: sensor counts, camera size, network size, control period, gravity, IR range.
SIZES = {
    robot.N_IR,
    robot.N_ACCEL,
    robot.CAMERA_WIDTH,
    robot.CAMERA_HEIGHT,
    robot.CAMERA_WIDTH * robot.CAMERA_HEIGHT,
    genome.N_NEURONS,
    genome.N_INPUTS,
    genome.GENOME_LENGTH,
    robot.CONTROL_PERIOD,
    robot.GRAVITY,
    robot.IR_MAX_RANGE,
} - {3}  # 3 is also every pose's (x, y, yaw) and every vector's length: not checked
QUEUE_LENGTH = 8  # tmaze_ros.nodes.controller_node.MAX_PENDING_SETS, not a sensor count
PAPER_POPULATION = 50  # the GA's and the bench's population, not the neuron count
FIELD_COUNT = 8  # kernel argument tuples unpacked by position, and a flag bit
CHILD_EXIT_S = 10  # how long `tmaze up` waits for a node process to end

# Modules whose dimensions all come from their owners: none of these literals in their code.
# (topics.py's 10 is also its QoS depth, so its camera size is checked by name below.)
CONVERTED = {
    "tmaze_contract/topics.py": {robot.N_IR, genome.N_NEURONS, robot.IR_MAX_RANGE},
    "tmaze_analysis/records.py": SIZES,
    "tmaze_sim/batch.py": SIZES,
    "tmaze_sim/sensing.py": SIZES,
    "tmaze_sim/kernels.py": SIZES - {FIELD_COUNT},
    "tmaze_ros/nodes/sim_node.py": SIZES,
    "tmaze_controller/sensors.py": SIZES,
    "tmaze_controller/kernels.py": SIZES,
    "tmaze_controller/ablation.py": SIZES,
    "tmaze_controller/controller.py": SIZES,
    "tmaze_ros/nodes/controller_node.py": SIZES - {QUEUE_LENGTH},
    "tmaze_evolver/fast.py": SIZES,
    "tmaze_evolver/bench.py": SIZES - {PAPER_POPULATION},
    "tmaze_evolver/ga.py": SIZES - {PAPER_POPULATION},
    "tmaze_cli/cmd_ablate.py": SIZES,
    "tmaze_cli/cmd_demo.py": SIZES,
    "tmaze_cli/cmd_trial.py": SIZES,
    "tmaze_cli/cmd_up.py": SIZES,
    "tmaze_ros/graph.py": SIZES - {CHILD_EXIT_S},
}


def numeric_literals(path: Path) -> list[tuple[int, float]]:
    """(line, value) of every int or float literal in a module's code (bools are not numbers;
    the 10 of a unit such as 10**9 is not a size)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    bases = {
        id(node.left)
        for node in ast.walk(tree)
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow)
    }
    return [
        (node.lineno, node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant)
        and type(node.value) in (int, float)
        and id(node) not in bases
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
        if any(value == task_config.TIMEOUT_STEPS for _, value in numeric_literals(REPO / m))
    }
    assert writers == {TIMEOUT_OWNER}, (
        "import tmaze_sim.task_config.TIMEOUT_STEPS instead of writing the timeout"
    )


@pytest.mark.parametrize("module", sorted(CONVERTED))
def test_converted_modules_write_no_dimension(module):
    found = [
        (line, value)
        for line, value in numeric_literals(REPO / module)
        if value in CONVERTED[module]
    ]
    assert not found, f"{module} writes dimensions (line, value) {found}; import them"


def test_the_topic_contract_names_its_sizes_by_their_owners():
    tree = ast.parse((REPO / "tmaze_contract/topics.py").read_text(encoding="utf-8"))
    assigned = {
        n.targets[0].id: n.value
        for n in tree.body
        if isinstance(n, ast.Assign) and isinstance(n.targets[0], ast.Name)
    }
    for name in ("IMAGE_WIDTH", "IMAGE_HEIGHT", "RANGE_MAX"):
        assert not isinstance(assigned[name], ast.Constant), f"topics.{name} is written as a number"
