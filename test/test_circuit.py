"""The hand-wired memory network (tmaze_controller.circuit) on synthetic inputs, no simulator:
its shape is the paper's, it turns at each junction as its arm order says however long the
corridors between are, and a twin whose state is zeroed every lap forgets."""

import numpy as np
import pytest

from tmaze_controller.circuit import (
    ARM_TURNS,
    BRIGHT_T2_ARMS,
    CENTRE_PIXELS,
    LEFT,
    RIGHT,
    CircuitSpec,
    build_circuit,
    circuit_spec_from_dict,
    junction_plan,
    sensor_index,
)
from tmaze_controller.genome import GENOME_LENGTH, N_INPUTS, N_NEURONS
from tmaze_controller.network import rnn_step, unpack_genomes
from tmaze_controller.sensors import proximity_input
from tmaze_sim.maze import DEFAULT_MAZE
from tmaze_sim.robot import N_IR

WALL, OPEN = float(proximity_input(0.022)), float(proximity_input(np.inf))  # a side, centred


def frame(sides: float, centre: float) -> np.ndarray:
    """One step's inputs: both side sensors at `sides`, the others far, the image's centre at
    `centre` (grey / 255) and its border at 0.3, gravity on z."""
    x = np.full(N_INPUTS, 0.3)
    x[:N_IR] = OPEN
    x[[sensor_index(-90.0), sensor_index(90.0)]] = sides
    x[N_IR : N_IR + 3] = (0.0, 0.0, 1.0)
    x[list(CENTRE_PIXELS)] = centre
    return x


CORRIDOR, BRIGHT, DARK = frame(WALL, 0.5), frame(OPEN, 0.95), frame(OPEN, 0.35)


def lap(arm: int, corridor: int) -> list[tuple[str, np.ndarray]]:
    """A lap's junctions as the robot meets them, `corridor` steps apart: T1 (bright), then T2R
    (bright) or T2L (dark)."""
    t2 = BRIGHT if arm in BRIGHT_T2_ARMS else DARK
    return (
        [("corridor", CORRIDOR)] * corridor
        + [("T1", BRIGHT)] * 10
        + [("corridor", CORRIDOR)] * corridor
        + [("T2", t2)] * 10
    )


def junction_turns(
    spec: CircuitSpec, arms: list[int], corridor: int = 20, reset_each_lap: bool = False
) -> list[tuple[int, int]]:
    """(T1 turn, T2 turn) of each lap: the sign of the outputs' difference (right - left
    wheel) over each junction's steps."""
    weights = unpack_genomes(build_circuit(spec).genome[None])
    r = np.zeros((1, N_NEURONS))
    turns = []
    for arm in arms:
        if reset_each_lap:
            r = np.zeros((1, N_NEURONS))
        seen: dict[str, float] = {"T1": 0.0, "T2": 0.0}
        for where, x in lap(arm, corridor):
            r, y = rnn_step(weights, x[None], r)
            if where != "corridor":
                seen[where] += float(y[0, 1] - y[0, 0])
        turns.append((LEFT if seen["T1"] > 0 else RIGHT, LEFT if seen["T2"] > 0 else RIGHT))
    return turns


def test_the_circuit_has_the_papers_shape():
    circuit = build_circuit()
    genome = circuit.genome
    assert genome.shape == (GENOME_LENGTH,)
    weights = unpack_genomes(genome[None])
    assert np.all(np.diag(weights.w_rr[0]) == 0)  # no self-connections (eq. 1)
    assert len(circuit.names) <= N_NEURONS
    assert len(set(circuit.names)) == len(circuit.names)


@pytest.mark.parametrize("order", [(1, 2, 3, 4), (2, 1, 3, 4), (1, 3, 2, 4)])
def test_it_turns_at_each_junction_as_its_order_says(order):
    expected = [ARM_TURNS[a] for a in order]
    assert junction_turns(CircuitSpec(order=order), list(order)) == expected


def test_the_count_survives_long_corridors():
    order = (1, 2, 3, 4)
    turns = junction_turns(CircuitSpec(order=order), list(order), corridor=1200)
    assert turns == [ARM_TURNS[a] for a in order]


def test_a_twin_zeroed_every_lap_forgets_and_takes_the_first_arm_again():
    order = (1, 2, 3, 4)
    turns = junction_turns(CircuitSpec(order=order), list(order), reset_each_lap=True)
    assert turns == [ARM_TURNS[1]] * 4


def test_corridors_drive_straight_ahead():
    weights = unpack_genomes(build_circuit().genome[None])
    r = np.zeros((1, N_NEURONS))
    for _ in range(50):
        r, y = rnn_step(weights, CORRIDOR[None], r)
    assert y[0, 0] == pytest.approx(CircuitSpec().speed, abs=0.01)
    assert abs(y[0, 1] - y[0, 0]) < 0.02  # the turn units off: tanh(-4) leaves 0.1 % each


def test_the_plan_counts_bright_junctions():
    plan = junction_plan((1, 2, 3, 4))
    # T1 (L), T1 (L), T1 (R), T2R (L), T1 (R), T2R (R): the last two share the last stage
    assert plan.bright == (LEFT, LEFT, RIGHT, LEFT, RIGHT)
    assert plan.dark == {1: LEFT, 2: RIGHT}  # T2L after one and after two bright junctions
    assert plan.stages == 4


def test_an_order_needing_more_neurons_than_the_network_has_is_refused():
    with pytest.raises(ValueError, match="more than"):
        build_circuit(CircuitSpec(order=(4, 3, 2, 1)))
    with pytest.raises(ValueError, match="each arm"):
        junction_plan((1, 1, 2, 3))


def test_the_junction_panels_are_on_the_thresholds_right_sides():
    """The detectors rely on the maze's greys: T1's and T2R's panels bright, T2L's dark, seen
    from the junction (distance shading of docs/design.md §4.4 at about 5 cm)."""
    spec = CircuitSpec()
    grey = {lm.name: lm.grey / 255 / (1 + 0.05) for lm in DEFAULT_MAZE.spec.landmarks}
    assert grey["lm_t1"] > spec.bright and grey["lm_t2r"] > spec.bright
    assert grey["lm_t2l"] < spec.dark


def test_a_stored_spec_reads_back():
    spec = CircuitSpec(steer=60.0, order=(2, 1, 3, 4))
    assert circuit_spec_from_dict(spec.to_dict()) == spec
    with pytest.raises(ValueError, match="unknown"):
        circuit_spec_from_dict({"speed": 5.0, "gain": 2.0})


def test_tmaze_construct_writes_a_run_resumes_and_refuses_other_settings(tmp_path, capsys):
    """At a small size through the command: the run's files, the same choice when run again
    from its saved cells, and a search of other settings refused in one line."""
    import json

    from tmaze_cli.main import main
    from tmaze_study.study import bundled_runs

    out = tmp_path / "agents" / "run_0"
    args = ["construct", "--out", str(out), "--steer", "60,70", "--turn", "3.5", "--quiet"]
    args += ["--trials", "2", "--validation-trials", "1", "--steps", "300"]
    assert main(args) == 0
    files = {p.name for p in out.iterdir()}
    assert {"agent_genome.json", "config.json", "construction.csv", "validation.json"} <= files
    assert bundled_runs(tmp_path / "agents") == [out]
    first = (out / "config.json").read_bytes()
    cells = sorted(p.name for p in (out / "cells").iterdir())
    assert cells == ["search.json", "steer60_turn3.5.json", "steer70_turn3.5.json"]
    assert main(args) == 0  # every cell saved: nothing rescored, the same choice
    assert (out / "config.json").read_bytes() == first
    assert json.loads(first)["method"] == "construction"
    capsys.readouterr()
    assert main([*args[:-6], "--trials", "3", "--validation-trials", "1", "--steps", "300"]) == 2
    assert "other settings" in capsys.readouterr().err
