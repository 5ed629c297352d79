"""The simulated world and the task's rules (no ROS)."""

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tmaze_controller.genome import load_genome
from tmaze_evolver.fast import FastEvaluator
from tmaze_sim import robot
from tmaze_sim.batch import BatchSimulator
from tmaze_sim.maze import DEFAULT_MAZE as MAZE
from tmaze_sim.oracle import OraclePolicy
from tmaze_sim.robot import IR_TABLE_DISTANCE, IR_TABLE_RAW
from tmaze_sim.rollout import run_trials
from tmaze_sim.sensing import ir_distances
from tmaze_sim.task import trial_fitness
from tmaze_sim.task_config import TASK_PRESETS, TaskConfig

REPO = Path(__file__).resolve().parents[1]


# --- geometry ------------------------------------------------------------------------------
def test_corridors_leave_room_for_the_robot():
    assert MAZE.spec.corridor_width > 2 * robot.BODY_RADIUS + 0.02
    # every corridor centre line is free with the robot's radius to spare
    for c in MAZE.spec.corridors:
        t = np.linspace(0, 1, 50)[:, None]
        pts = np.asarray(c.start) * (1 - t) + np.asarray(c.end) * t
        assert MAZE.in_free_space(pts[:, 0], pts[:, 1], clearance=robot.BODY_RADIUS).all(), c.name


def test_walls_do_not_intrude_into_corridors():
    for c in MAZE.spec.corridors:
        t = np.linspace(0, 1, 50)[:, None]
        pts = np.asarray(c.start) * (1 - t) + np.asarray(c.end) * t
        for w in MAZE.walls:
            assert not w.contains_disk(pts[:, 0], pts[:, 1], 0.05).any(), (c.name, w.name)


def test_seven_junctions_four_rewards_about_a_hundred_bins():
    assert len(MAZE.spec.junctions) == 7
    assert {j.name for j in MAZE.spec.junctions} == {
        "T1",
        "T2L",
        "T2R",
        "T3_1",
        "T3_2",
        "T3_3",
        "T3_4",
    }
    assert MAZE.reward_sites.shape == (4, 2)
    assert np.all(np.diff(MAZE.reward_sites[:, 0]) > 0)  # west to east
    assert 100 <= len(MAZE.bin_centers) <= 115
    assert MAZE.in_free_space(MAZE.bin_centers[:, 0], MAZE.bin_centers[:, 1]).all()


@pytest.mark.parametrize(
    ("name", "x", "ylo", "yhi"),
    [
        ("seg1", 0.80, 0.06, 0.57),
        ("seg3-1", 0.44, 0.57, 0.88),
        ("seg3-2", 1.16, 0.57, 0.88),
        ("seg8-1", 0.06, 0.06, 1.19),
        ("seg8-2", 1.54, 0.06, 1.19),
    ],
)
def test_named_segments_lie_where_the_design_puts_them(name, x, ylo, yhi):
    bins = MAZE.segment_bins[name]
    assert len(bins) > 0
    c = MAZE.bin_centers[bins]
    assert np.all(np.abs(c[:, 0] - x) < MAZE.half_width)
    assert np.all((c[:, 1] > ylo) & (c[:, 1] < yhi))


def test_bin_index_maps_points_to_their_bins():
    assert (MAZE.bin_index(MAZE.bin_centers) == np.arange(len(MAZE.bin_centers))).all()
    assert MAZE.bin_index(np.array([[0.3, 0.3]]))[0] == -1  # inside a wall block


def test_a_point_that_is_not_finite_is_in_no_bin():
    # a bag's missing pose reads NaN; it must not fall into the bin the cast would give
    centre = MAZE.bin_centers[7]
    points = np.array([[np.nan, centre[1]], [centre[0], np.inf], centre, [-np.inf, np.nan]])
    with np.errstate(invalid="raise"):
        assert MAZE.bin_index(points).tolist() == [-1, -1, 7, -1]


# --- sensors -------------------------------------------------------------------------------
def _sim_at(pose, steps=0, seed=0):
    sim = BatchSimulator(1, max_steps=5000, nthread=1)
    sim.reset([seed])
    sim._qpos[0] = pose
    sim._sense(np.array([0]))
    r = sim.readings
    for _ in range(steps):
        r, _ = sim.step(np.zeros((1, 2)))
    return sim, r


def test_accelerometer_at_rest_reads_gravity():
    _, r = _sim_at((0.80, 0.06, np.pi / 2), steps=10)
    assert np.allclose(r.accel[0], (0, 0, 9.81), atol=0.25)


def test_ir_reads_a_wall_at_its_distance(monkeypatch):
    # facing north in the stem, 0.05 m short of the T1 north wall face (y = 0.625)
    y = 0.625 - 0.03 - 0.05  # ps0/ps7 sit 0.03 m ahead of the centre
    _, r = _sim_at((0.80, y, np.pi / 2))
    noisy = r.ranges[0, [0, 7]].copy()
    monkeypatch.setattr(
        "tmaze_sim.batch.sensor_noise_of_rows", lambda rows, seed, step: np.zeros((1, 91))
    )
    _, r = _sim_at((0.80, y, np.pi / 2))
    front = r.ranges[0, [0, 7]]
    assert np.allclose(front, 0.05 / np.cos(np.deg2rad(17.15)), rtol=0.12), front
    # the noise is on the raw value (4.2 % at 5 cm, where the table is flat): within 3 sd
    raw, raw_true = (np.interp(d, IR_TABLE_DISTANCE, IR_TABLE_RAW) for d in (noisy, front))
    assert np.allclose(raw, raw_true, rtol=0.13), (noisy, front)
    assert r.ranges.dtype == np.float32
    assert np.isinf(r.ranges[0, 3:5]).all()  # rear sensors see nothing within 7 cm


def test_ir_noise_is_relative_to_the_raw_value_as_in_webots():
    """sd of the raw reading / raw value follows the table's noise column (0.3 % at 5 mm)."""
    n = 20000
    noise = np.random.default_rng(0).standard_normal((n, 8))
    for distance, sd in ((0.005, 0.003), (0.03, 0.0241)):
        d = ir_distances(np.full((n, 8), distance), noise)
        raw = np.interp(d.astype(float), IR_TABLE_DISTANCE, IR_TABLE_RAW)
        relative = raw / np.interp(distance, IR_TABLE_DISTANCE, IR_TABLE_RAW) - 1
        assert np.std(relative) == pytest.approx(sd, rel=0.05)
    assert np.isinf(ir_distances(np.array([[0.08, -1.0]]), np.zeros((1, 2)))).all()


def test_camera_sees_a_landmark_grey_level_when_facing_it():
    lm = next(m for m in MAZE.spec.landmarks if m.name == "lm_t1")  # grey 250 on T1's north wall
    _, r = _sim_at((0.80, 0.50, np.pi / 2))
    centre = r.image[0, 3:5, 4:6].astype(float)
    wall = MAZE.spec.wall_grey
    assert abs(centre.mean() - lm.grey) < abs(centre.mean() - wall)
    assert centre.mean() > 200
    assert r.image[0, 7].mean() < 100  # bottom row: the dark floor


# --- doors and rules -----------------------------------------------------------------------
class Drive:
    """Constant wheel speeds, then (optionally) other speeds after `switch` steps."""

    def __init__(self, first, then=None, switch=10**9):
        self.first, self.then, self.switch, self.k = first, then, switch, 0

    def reset(self, ids):
        self.k = 0

    def __call__(self, readings, ids):
        self.k += 1
        return np.tile(self.first if self.k <= self.switch else self.then, (len(ids), 1))


def test_a_closed_door_stops_the_robot():
    sim, _ = _sim_at((0.80, 0.06, np.pi))  # facing west at home: H_W is closed
    for _ in range(150):
        r, _ = sim.step(np.array([[6.0, 6.0]]))
    door = MAZE.door("H_W")
    assert r.pose[0, 0] > door.center[0] + door.half[0] + robot.BODY_RADIUS - 0.003


def test_turning_back_after_t1_cannot_reach_the_other_arm():
    sim = BatchSimulator(1, max_steps=600, nthread=1)
    oracle = OraclePolicy([[1]])
    r = sim.reset([0])
    oracle.reset(np.array([0]))
    while r.pose[0, 0] > 0.60:  # up the stem and into T1's west arm
        r, _ = sim.step(oracle(r, np.array([0])))
    assert sim.task.door_closed[0, MAZE.door_names.index("T1_W")]
    # turn around and drive east as hard as possible
    while abs(np.angle(np.exp(1j * r.pose[0, 2]))) > 0.1:
        r, _ = sim.step(np.array([[3.0, -3.0]]))
    for _ in range(200):
        r, _ = sim.step(np.array([[6.28, 6.28]]))
    assert r.pose[0, 0] < 0.80 - MAZE.half_width
    assert sim.task.rewards[0] == 0


def test_fitness_arithmetic():
    counts = (
        np.array([4, 2, 0, 3]),
        np.array([4, 1, 0, 2]),
        np.array([4, 3, 0, 5]),
        np.array([0, 1, 0, 2]),
    )
    f = trial_fitness(*counts, TaskConfig().repeat_penalty)
    assert np.allclose(f, [5.0, 2 + 1 / 3 - 0.2, 0.0, 3 + 2 / 5 - 0.4])
    # another penalty takes that much off per repeat, and nothing else
    harsh = trial_fitness(*counts, 1.0)
    assert np.allclose(harsh, f - 0.8 * counts[3])


def test_unfinished_return_scores_no_route():
    sim = BatchSimulator(1, max_steps=400, nthread=1)
    out = run_trials(sim, OraclePolicy([[2]]), np.array([3]))[0]
    assert out.rewards == 1 and out.reward_visits == 1 and out.routes_completed == 0
    assert out.fitness == pytest.approx(1.0)
    assert out.steps == 400


# --- whole trials --------------------------------------------------------------------------
def _tmaze(*args):
    cmd = [sys.executable, "-m", "tmaze_cli.main", *args]
    return subprocess.run(cmd, capture_output=True, text=True, check=True).stdout


@pytest.mark.slow
def test_trial_command_perfect_route_is_reproducible():
    a = json.loads(_tmaze("trial", "--policy", "route:1,4,3,2", "--seed", "1", "--json"))
    b = json.loads(_tmaze("trial", "--policy", "route:1,4,3,2", "--seed", "1", "--json"))
    assert a == b
    assert a["rewards"] == 4 and a["repeats"] == 0 and a["fitness"] == 5.0
    assert a["steps"] < 5000 and a["reward_sequence"] == [1, 4, 3, 2]


@pytest.mark.slow
def test_trial_command_counts_a_repeat():
    out = json.loads(_tmaze("trial", "--policy", "route:1,1,2,3,4", "--seed", "1", "--json"))
    assert out["repeats"] == 1 and out["reward_visits"] == 5 and out["rewards"] == 4
    assert out["fitness"] == trial_fitness(4, out["routes_completed"], 5, 1, 0.2)
    assert out["routes_completed"] == 5


@pytest.mark.slow
def test_trial_command_runs_a_genome_in_the_task_it_is_given():
    """A bundled memory-task agent through `tmaze trial --task memory --set ...`: the fast
    evaluator's outcome in that task, not the paper task's."""
    genome = REPO / "config" / "agents" / "memory" / "run_0" / "agent_genome.json"
    seed, steps = 2, 600
    argv = ["trial", "--genome", str(genome), "--seed", str(seed), "--steps", str(steps)]
    out = json.loads(_tmaze(*argv, "--task", "memory", "--set", "ir_noise_scale=0.5", "--json"))
    task = replace(TASK_PRESETS["memory"], ir_noise_scale=0.5)
    for evaluated_in, same in ((task, True), (TaskConfig(), False)):
        fast = FastEvaluator(nthread=1, task=evaluated_in)
        (want,), _ = fast.run(load_genome(genome)[None], np.array([seed]), steps)
        assert (out == {"policy": f"genome:{genome}", **want.to_dict()}) is same


class Wanderer:
    """A sensor-driven policy (so that noise matters): steer away from the nearer side."""

    def reset(self, ids):
        pass

    def __call__(self, readings, ids):
        d = np.minimum(readings.ranges[ids].astype(float), 0.07)
        turn = 40.0 * (d[:, 1] + d[:, 2] - d[:, 5] - d[:, 6])
        base = 2.0 + 40.0 * (d[:, 0] + d[:, 7])
        return np.column_stack([base + turn, base - turn])


def test_a_batch_equals_single_trials_bit_for_bit():
    seeds = np.array([5, 6, 7])
    trajectories = {}

    def recorder(key):
        def hook(step, ids, readings, wheels, events):
            for row, i in enumerate(ids):
                rec = trajectories.setdefault((key, i), [])
                rec.append(
                    (
                        readings.pose[row].tobytes(),
                        readings.ranges[row].tobytes(),
                        readings.image[row].tobytes(),
                        readings.accel[row].tobytes(),
                    )
                )

        return hook

    batch = run_trials(
        BatchSimulator(3, max_steps=150, nthread=2), Wanderer(), seeds, on_step=recorder("batch")
    )
    for i, s in enumerate(seeds):
        single = run_trials(
            BatchSimulator(1, max_steps=150, nthread=1),
            Wanderer(),
            np.array([s]),
            on_step=recorder(("single", i)),
        )
        assert single[0] == batch[i]
        assert trajectories[(("single", i), 0)] == trajectories[("batch", i)]
    assert trajectories[("batch", 0)] != trajectories[("batch", 1)]  # seeds do differ


def test_leaving_a_reward_arm_the_far_side_is_closed_at_once():
    """A robot that turns toward the far return as it leaves reward arm 2 is stopped by the
    door on that side: it must take the nearer (west) return."""
    sim = BatchSimulator(1, max_steps=1500, nthread=1)
    oracle = OraclePolicy([[2]])
    r = sim.reset([0])
    oracle.reset(np.array([0]))
    top_y = MAZE.junction("T3_2").center[1]
    while r.pose[0, 1] < top_y - MAZE.half_width + 0.005:
        r, _ = sim.step(oracle(r, np.array([0])))
    while abs(np.angle(np.exp(1j * r.pose[0, 2]))) > 0.1:  # face east
        r, _ = sim.step(np.array([[3.0, -3.0]]))
    for _ in range(200):
        r, _ = sim.step(np.array([[6.28, 6.28]]))
    door = MAZE.door("T3_2_E")
    assert sim.task.door_closed[0, MAZE.door_names.index("T3_2_E")]
    assert r.pose[0, 0] < door.center[0] - door.half[0] - robot.BODY_RADIUS + 0.003


def test_a_robot_cannot_go_back_up_the_return():
    """Past the bottom of a return the door behind the robot closes: driving back toward the
    return corridor it stays in the bottom corridor."""
    sim = BatchSimulator(1, max_steps=2000, nthread=1)
    oracle = OraclePolicy([[1]])
    r = sim.reset([0])
    oracle.reset(np.array([0]))
    x_return = MAZE.corridor("seg8-1").start[0]
    while not (sim.task.reward_visits[0] and r.pose[0, 1] < 0.1 and r.pose[0, 0] > x_return + 0.15):
        r, _ = sim.step(oracle(r, np.array([0])))
    while abs(np.angle(np.exp(1j * (r.pose[0, 2] - np.pi)))) > 0.1:  # face west
        r, _ = sim.step(np.array([[-3.0, 3.0]]))
    for _ in range(200):
        r, _ = sim.step(np.array([[6.28, 6.28]]))
    assert sim.task.door_closed[0, MAZE.door_names.index("C8_1_bottom_E")]
    assert r.pose[0, 0] > x_return + MAZE.half_width


def test_sensors_see_a_closed_door_and_not_an_open_one():
    door = MAZE.door("H_W")
    x = door.center[0] + door.half[0] + 0.03 + 0.04  # front sensors 4 cm from the door
    sim, r = _sim_at((x, MAZE.spec.home[1], np.pi))
    closed = r.ranges[0, [0, 7]].copy()
    assert np.all(closed < 0.06)
    sim.task.door_closed[0, MAZE.door_names.index("H_W")] = False
    sim._place_doors(np.array([0]))
    sim._sense(np.array([0]))
    assert np.isinf(sim.readings.ranges[0, [0, 7]]).all()  # the corridor runs on westward
