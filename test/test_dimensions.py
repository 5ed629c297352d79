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
FIELD_COUNT = 8  # a flag bit and a 3 x 3 matrix index in the kernels
CHILD_EXIT_S = 10  # how long `tmaze up` waits for a node process to end

# Every module writes its dimensions by name, imported from their owners; these modules write
# some of the same numbers meaning something else (module: the values, what they are there).
# Any other module, a new one too, may write none of SIZES.
OTHER_MEANINGS: dict[str, tuple[set[float], str]] = {
    "tmaze_sim/robot.py": (SIZES, "the owner of the robot's dimensions"),
    "tmaze_controller/genome.py": (SIZES, "the owner of the network's size"),
    "tmaze_sim/kernels.py": ({FIELD_COUNT}, "a flag bit, a rotation matrix's last index"),
    "tmaze_sim/maze.py": ({80}, "a landmark's grey level"),
    "tmaze_sim/mjcf.py": ({PAPER_POPULATION}, "MuJoCo's line-search iterations"),
    "tmaze_sim/accuracy.py": ({10}, "the samples a speed is measured over"),
    "tmaze_controller/network.py": ({8}, "lanes of the pairwise sum"),
    "tmaze_ros/nodes/controller_node.py": ({QUEUE_LENGTH}, "reading sets queued"),
    "tmaze_contract/sockets.py": ({8}, "an offset into a /proc link's text"),
    "tmaze_evolver/bench.py": ({PAPER_POPULATION}, "the bench's population"),
    "tmaze_evolver/ga.py": ({PAPER_POPULATION}, "the population, the halving generation"),
    "tmaze_evolver/config.py": ({10}, "validation candidates"),
    "tmaze_evolver/provenance.py": ({10}, "a timeout in seconds"),
    "tmaze_ros/ros_backend.py": ({10}, "a service timeout in seconds"),
    "tmaze_ros/ros_bench.py": ({10}, "warm-up steps"),
    "tmaze_analysis/bag/chunks.py": ({8}, "the byte length of an MCAP length field"),
    "tmaze_analysis/figures.py": ({8, 10, 0.07}, "font sizes, widths, z-orders, label offsets"),
    "tmaze_analysis/foxglove.py": ({8, PAPER_POPULATION}, "a layout's angles and splits, plots"),
    "tmaze_analysis/reactive.py": ({10}, "trial counts of a power estimate"),
    "tmaze_study/study.py": ({10}, "ablation trials, a stage's share of the time"),
    "tmaze_study/sweep.py": ({8}, "a font size"),
    "tmaze_study/construct.py": ({50, 80}, "steering gains of the construction's grid"),
    "tmaze_ros/graph.py": ({CHILD_EXIT_S}, "seconds a node process is given to end"),
    "tmaze_ros/doctor.py": ({10}, "a QoS depth and a timeout in seconds"),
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


@pytest.mark.parametrize("module", modules())
def test_no_module_writes_a_dimension(module):
    allowed = OTHER_MEANINGS.get(module, (set(), ""))[0]
    found = [
        (line, value)
        for line, value in numeric_literals(REPO / module)
        if value in SIZES and value not in allowed
    ]
    assert not found, f"{module} writes dimensions (line, value) {found}; import them"


def test_every_other_meaning_is_still_there():
    """An entry of OTHER_MEANINGS names a module that exists and writes one of its values."""
    for module, (values, _) in OTHER_MEANINGS.items():
        assert (REPO / module).is_file(), f"{module} is gone: move or drop its entry"
        written = {value for _, value in numeric_literals(REPO / module)}
        assert written & values, f"{module} no longer writes {values}: drop its entry"


def test_the_topic_contract_names_its_sizes_by_their_owners():
    tree = ast.parse((REPO / "tmaze_contract/topics.py").read_text(encoding="utf-8"))
    assigned = {
        n.targets[0].id: n.value
        for n in tree.body
        if isinstance(n, ast.Assign) and isinstance(n.targets[0], ast.Name)
    }
    assert not isinstance(assigned["RANGE_MAX"], ast.Constant), "topics.RANGE_MAX is a number"
    # the camera's size has one name, the owner's: the contract gives it no second one
    assert not {"CAMERA_WIDTH", "CAMERA_HEIGHT"} & set(assigned)
