"""The shortcuts taken for speed give the numbers of the plain computations they replace."""

from dataclasses import replace

import numpy as np
from mujoco.batch import Batch

from tmaze_controller.avoidance import (
    avoidance_wheel_speeds,
    motor_command,
    reflex_changed_command,
    reflex_reference,
    wheel_command,
)
from tmaze_controller.genome import GENOME_LENGTH
from tmaze_controller.sensors import (
    accelerometer_input,
    camera_input,
    controller_inputs,
    image_to_grey,
    luma,
    network_inputs,
    proximity_input,
)
from tmaze_evolver.fast import FastEvaluator, result_from_outcomes
from tmaze_evolver.ga import initial_population
from tmaze_sim import reference, robot
from tmaze_sim.accuracy import (
    MAX_LAP_ERROR_M,
    MAX_LAP_ERROR_RAD,
    MAX_PENETRATION_M,
    MAX_SPEED_AFTER_STOP,
    route_errors,
    wall_contact,
)
from tmaze_sim.batch import BatchSimulator
from tmaze_sim.kernels import (
    ENTERING_REWARD,
    HOME_REACHED,
    LAP_STARTED,
    PASSED_TURN,
    TOP_REACHED,
    task_flags,
)
from tmaze_sim.maze import DEFAULT_MAZE as MAZE
from tmaze_sim.mjcf import OPEN_DOOR_GROUP, PHYSICS, SENSED_GROUP
from tmaze_sim.sensing import (
    ACCEL_NOISE_COLS,
    IR_NOISE,
    PIXEL_NOISE_COLS,
    accelerometer,
    counter_normal,
    ir_distances,
    sensor_noise,
)
from tmaze_sim.task import DOOR_CLEARANCE, DoorLogic, TaskState
from tmaze_sim.task_config import TaskConfig


def test_camera_frame_block_means_equal_the_plain_mean():
    """A 640 x 480 rgb8 frame (whole pixels per cell) reduces to exactly the per-cell mean."""
    rng = np.random.default_rng(3)
    frame = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    grey = image_to_grey(frame.tobytes(), 640, 480, "rgb8")
    means = frame.reshape(8, 60, 10, 64, 3).astype(np.float64).sum(axis=(1, 3)) / 3840.0
    assert np.array_equal(grey, luma(means[:, :, [0, 1, 2]]))
    # rows padded to a step
    padded = np.zeros((480, 1936), np.uint8)
    padded[:, :1920] = frame.reshape(480, 1920)
    assert np.array_equal(image_to_grey(padded.tobytes(), 640, 480, "rgb8", step=1936), grey)


def _world_rays(origins, directions, pose):
    """The body-frame rays (R, 3) of robots at pose (N, 3) in the world frame, (N, R, 3) each."""
    c, s = np.cos(pose[:, 2])[:, None], np.sin(pose[:, 2])[:, None]
    pnt = np.empty((len(pose), len(origins), 3))
    pnt[..., 0] = pose[:, None, 0] + c * origins[:, 0] - s * origins[:, 1]
    pnt[..., 1] = pose[:, None, 1] + s * origins[:, 0] + c * origins[:, 1]
    pnt[..., 2] = origins[:, 2]
    vec = np.zeros_like(pnt)
    vec[..., 0] = c * directions[:, 0] - s * directions[:, 1]
    vec[..., 1] = s * directions[:, 0] + c * directions[:, 1]
    return pnt, vec


def test_ray_kernel_equals_mj_ray():
    """The grid-walking ray kernel returns mj_ray's distances and geoms bit for bit, for robots
    anywhere (in corridors, against and inside walls, outside the maze) and any doors."""
    n = 1500
    sim = BatchSimulator(n, nthread=1)
    sim.reset(np.arange(n))
    rng = np.random.default_rng(7)
    pose = rng.uniform((-0.2, -0.2, -4), (1.8, 1.5, 4), (n, 3))
    bins = sim.maze.bin_centers[rng.integers(0, len(sim.maze.bin_centers), n // 2)]
    pose[: n // 2, :2] = bins + rng.normal(0, 0.02, bins.shape)
    pose[: n // 10, 2] = rng.integers(-4, 4, n // 10) * np.pi / 2  # rays along the axes
    sim.task.door_closed[:] = rng.random(sim.task.door_closed.shape) < 0.5
    # mj_ray on the whole scene, open doors moved out of the sensed group as the simulator did
    scene = Batch(sim.scene, nsim=n, nthread=1)
    scene.bind("qpos")[:] = pose
    doors = [sim.scene.geom(name).id for name in sim.maze.door_names]
    scene.expand("geom_group")[:, doors] = np.where(
        sim.task.door_closed, SENSED_GROUP, OPEN_DOOR_GROUP
    )
    layout = sim.rays
    groups = np.zeros(6, np.uint8)
    groups[SENSED_GROUP] = 1
    pnt, vec = _world_rays(layout.origins, layout.directions, pose)
    body = sim.scene.body("epuck").id
    want_d, want_g = scene.ray(pnt, vec, geomgroup=groups, bodyexclude=body)
    rows = np.arange(n)
    cutoff = np.full(len(layout.origins), np.inf)
    rays = (np.cos(pose[:, 2]), np.sin(pose[:, 2]), rows, layout.origins, layout.directions)
    got_d, got_g = sim.ray_grid.cast(pose, *rays, cutoff, sim.task.door_closed)
    assert np.array_equal(got_d, want_d) and np.array_equal(got_g, want_g)
    assert (want_g >= 0).mean() > 0.8 and len(np.unique(want_g)) > 30
    # with the IR cut-off, every hit within the sensors' range is still found exactly
    cutoff[: layout.n_ir] = robot.IR_MAX_RANGE
    cut_d, _ = sim.ray_grid.cast(pose, *rays, cutoff, sim.task.door_closed)
    in_range = (want_d[:, : layout.n_ir] >= 0) & (want_d[:, : layout.n_ir] <= robot.IR_MAX_RANGE)
    assert in_range.sum() > 500
    assert np.array_equal(cut_d[:, : layout.n_ir][in_range], want_d[:, : layout.n_ir][in_range])
    beyond = (cut_d[:, : layout.n_ir] < 0) | (cut_d[:, : layout.n_ir] > robot.IR_MAX_RANGE)
    assert np.array_equal(beyond, ~in_range)


def test_readings_kernel_equals_the_sensor_models():
    """kernels.readings gives what sensing's numpy sensor models give, bit for bit."""
    n = 400
    sim = BatchSimulator(n, nthread=1)
    sim.reset(np.arange(n) + 11)
    rng = np.random.default_rng(5)
    bins = sim.maze.bin_centers[rng.integers(0, len(sim.maze.bin_centers), n)]
    pose = np.column_stack([bins + rng.normal(0, 0.015, bins.shape), rng.uniform(-4, 4, n)])
    sim._qpos[:] = pose
    sim._qvel[:] = rng.normal(0, 0.1, (n, 3))
    sim._prev_velocity[:] = rng.normal(0, 0.1, (n, 2))
    sim.task.steps[:] = rng.integers(0, 5000, n)
    ids = np.flatnonzero(rng.random(n) < 0.7)
    others = np.setdiff1d(np.arange(n), ids)
    before = sim.readings.pose[others].copy()
    sim._sense(ids)
    c, s = np.cos(pose[ids, 2]), np.sin(pose[ids, 2])
    lay = sim.rays
    cut = sim._ray_cutoffs
    dist, geom = sim.ray_grid.cast(
        pose[ids], c, s, ids, lay.origins, lay.directions, cut, sim.task.door_closed
    )
    noise = sensor_noise(sim.seeds[ids], sim.task.steps[ids])
    r = sim.readings
    assert np.array_equal(r.ranges[ids], ir_distances(dist[:, :8], noise[:, IR_NOISE]))
    assert np.isfinite(r.ranges[ids]).mean() > 0.2
    image = sim.camera.image(dist[:, 8:], geom[:, 8:], noise[:, PIXEL_NOISE_COLS])
    assert np.array_equal(r.image[ids], image)
    vel, prev = sim._qvel[ids], sim._prev_velocity[ids]
    accel = accelerometer(vel[:, :2], prev, pose[ids, 2], noise[:, ACCEL_NOISE_COLS])
    assert np.array_equal(r.accel[ids], accel)
    assert np.array_equal(r.pose[ids], pose[ids])
    twist = np.column_stack([c * vel[:, 0] + s * vel[:, 1], vel[:, 2]])
    assert np.array_equal(r.twist[ids], twist)
    assert np.array_equal(r.pose[others], before)  # rows not asked for are left alone


def _with_glitches(rng, a, fraction=0.05):
    """a copy of a with some entries NaN, +inf or -inf."""
    a = a.copy()
    mask = rng.random(a.shape) < fraction
    a[mask] = rng.choice([np.nan, np.inf, -np.inf], mask.sum())
    return a


def test_controller_kernels_equal_the_numpy_functions():
    rng = np.random.default_rng(11)
    n = 3000
    ranges = _with_glitches(rng, rng.uniform(-0.01, 0.09, (n, 8))).astype(np.float32)
    accel = _with_glitches(rng, rng.normal(0, 30, (n, 3)))
    image = rng.integers(0, 256, (n, 8, 10), dtype=np.uint8)
    x = network_inputs(ranges, accel, image)
    parts = proximity_input(ranges), accelerometer_input(accel), camera_input(image)
    assert np.array_equal(x, controller_inputs(*parts))
    p = _with_glitches(rng, rng.uniform(0, 1.05, (n, 8)))
    p[: n // 2] = proximity_input(rng.uniform(0.0, 0.03, (n // 2, 8)))  # the reflex's range
    avoid = avoidance_wheel_speeds(p)
    with np.errstate(over="ignore"):  # the numpy reference overflows on +-inf, as intended
        reference = reflex_reference(p)
    assert np.array_equal(avoid, reference) and (avoid != 0).mean() > 0.3
    y = _with_glitches(rng, rng.normal(0, 5, (n, 2)))
    wheels, changed = wheel_command(y, avoid)
    assert np.array_equal(wheels, motor_command(y, avoid))
    assert np.array_equal(changed, reflex_changed_command(y, avoid)) and 0 < changed.mean() < 1


def test_lanes_give_the_outcomes_of_one_batch():
    """evaluate's lanes (one batch per core, in threads) give what one batch gives."""
    genomes = initial_population(5, GENOME_LENGTH, np.random.default_rng(2), scale=0.3)
    seeds = np.array([4, 9])
    lanes = FastEvaluator(nthread=2)
    assert lanes.lanes == 2
    outcomes, _ = FastEvaluator(nthread=1).run(genomes, seeds, 120)
    assert lanes._run_lanes(genomes, seeds, 120, 2) == outcomes
    got, want = lanes.evaluate(genomes, seeds, 120), result_from_outcomes(outcomes, 5, 2)
    assert np.array_equal(got.fitness, want.fitness) and np.array_equal(got.steps, want.steps)


def test_physics_settings_are_the_cheapest_accurate_ones():
    """The substeps in use keep every oracle lap within 2 mm and 1 degree of the 1 ms
    reference, wall contacts stay physical, and one substep fewer misses the laps."""
    position, heading = route_errors(PHYSICS)
    assert position <= MAX_LAP_ERROR_M and heading <= MAX_LAP_ERROR_RAD, (position, heading)
    for yaw in (np.pi, 0.75 * np.pi):  # head-on, and scraping along the door at 45 degrees
        contact = wall_contact(PHYSICS, yaw)
        assert contact["penetration_m"] < MAX_PENETRATION_M, contact
        assert contact["speed_after_stop"] < MAX_SPEED_AFTER_STOP, contact
    fewer = replace(PHYSICS, substeps=PHYSICS.substeps - 1)
    assert route_errors(fewer)[0] > MAX_LAP_ERROR_M


def test_noise_kernels_equal_their_numpy_reference():
    """counter_normal: splitmix64 keys per (seed, step, channel), one mix per pair, Box-Muller
    on the two 32-bit halves; the kernels give exactly what reference.counter_normal gives."""
    rng = np.random.default_rng(13)
    seed, step = rng.integers(-(2**40), 2**40, 3000), rng.integers(-1, 6000, 3000)
    want = reference.counter_normal(seed, step, 1 << 32, 91)
    assert np.array_equal(counter_normal(seed, step, 1, 91), want)


def test_task_flags_kernel_equals_its_numpy_reference():
    """kernels.task_flags: the rule tests of TaskState.update, as reference.task_flags states
    them."""
    rng = np.random.default_rng(17)
    n = 4000
    logic = DoorLogic(MAZE)
    xy = rng.uniform((0, 0), MAZE.spec.size, (n, 2))
    phase = rng.integers(0, 3, n)
    visited_lap = rng.random((n, 4)) < 0.3
    ids = np.arange(n)
    flags, arm = np.empty((n, 3), bool), np.empty(n, np.int64)
    passed, entering = np.empty((n, len(logic.behind_door)), bool), np.empty((n, 4), bool)
    found = task_flags(ids, xy, phase, visited_lap, logic.rules, flags, passed, entering, arm)
    want_flags, want_passed, want_entering, want_arm = reference.task_flags(
        logic, xy, phase, visited_lap
    )
    assert np.array_equal(flags, want_flags) and np.array_equal(arm, want_arm)
    assert np.array_equal(passed, want_passed) and np.array_equal(entering, want_entering)
    lap, top, home = want_flags.T
    assert min(lap.sum(), top.sum(), want_passed.sum(), want_entering.sum(), home.sum()) > 0
    held = [lap.any(), want_passed.any(), want_entering.any(), top.any(), home.any()]
    bits = (LAP_STARTED, PASSED_TURN, ENTERING_REWARD, TOP_REACHED, HOME_REACHED)
    assert found == sum(bit for bit, h in zip(bits, held, strict=True) if h)


def test_collisions_without_the_midphase_are_the_same():
    """Robots pressed into walls for 200 steps: the same states, bit for bit, with the midphase
    BVH on (MuJoCo's default) and off (PHYSICS)."""
    states = []
    for physics in (PHYSICS, replace(PHYSICS, midphase=True)):
        sim = BatchSimulator(40, nthread=1, physics=physics)
        sim.reset(np.arange(40))
        wheels = np.random.default_rng(3).uniform(-3, 6.28, (40, 2))
        closest = np.inf
        for _ in range(200):
            readings, _ = sim.step(wheels)
            closest = min(closest, float(readings.ranges.min()))
        assert closest < 0.008  # in contact: a sensor then reads 3.5 to 6 mm
        states.append(sim.batch.state.copy())
    assert np.array_equal(states[0], states[1])


def test_glue_kernels_equal_their_numpy_statements():
    """kernels.apply_command, move_doors, changed_rows, counter_uniforms_of_rows and the
    controller's recurrent_update give exactly what the numpy statements give."""
    from tmaze_controller.network import rnn_step, rnn_step_joined, unpack_genomes
    from tmaze_sim.kernels import apply_command, changed_rows, move_doors
    from tmaze_sim.sensing import sensor_noise_of_rows

    rng = np.random.default_rng(19)
    n = 3000
    rows = np.sort(rng.choice(n, n // 2, replace=False)).astype(np.int64)
    # command: clip, twist, the three controls, the velocity before the step
    wheels = rng.uniform(-8.0, 8.0, (n, 2))
    ctrl, qvel, prev = rng.random((n, 3)), rng.random((n, 3)), rng.random((n, 2))
    want_ctrl, want_prev = ctrl.copy(), prev.copy()
    w = np.clip(wheels[rows], robot.WHEEL_SPEED_MIN, robot.WHEEL_SPEED_MAX)
    linear, angular = robot.twist_from_wheel_speeds(w)
    want_ctrl[rows, 0], want_ctrl[rows, 1], want_ctrl[rows, 2] = linear, 0.0, angular
    want_prev[rows] = qvel[rows, :2]
    low, high = robot.WHEEL_SPEED_MIN, robot.WHEEL_SPEED_MAX
    args = (low, high, robot.WHEEL_RADIUS, robot.AXLE_LENGTH, ctrl, qvel, prev)
    assert apply_command(rows, wheels, *args)
    assert np.array_equal(ctrl, want_ctrl) and np.array_equal(prev, want_prev)
    wheels[rows[3], 1] = np.nan
    assert not apply_command(rows, wheels, *args)
    # doors and the step limit
    logic = DoorLogic(MAZE)
    task = TaskState(n, logic, 50, TaskConfig())
    d = len(logic.names)
    task.door_wanted[:] = rng.random((n, d)) < 0.5
    task.door_closed[:] = rng.random((n, d)) < 0.5
    task.steps[:] = rng.integers(40, 60, n)
    task.done[:] = rng.random(n) < 0.1
    # positions near the doors, so that some are clear of them and some not
    centers = np.array([b.center[:2] for b in logic.boxes])
    xy = centers[rng.integers(0, d, len(rows))] + rng.normal(0, 0.03, (len(rows), 2))
    want = TaskState(n, logic, 50, TaskConfig())
    for a in ("door_wanted", "door_closed", "steps", "done"):
        getattr(want, a)[:] = getattr(task, a)
    reference.move_doors(want, rows, xy[:, 0], xy[:, 1])
    move_doors(
        rows, xy, logic.door_boxes, DOOR_CLEARANCE * DOOR_CLEARANCE,
        task.door_wanted, task.door_closed, task.steps, task.max_steps, task.done,
    )  # fmt: skip
    assert np.array_equal(task.door_closed, want.door_closed)
    assert np.array_equal(task.done, want.done)
    assert (want.door_closed != task.door_wanted).any()  # some doors wait for a clear robot
    # which rows' placed doors changed
    placed = rng.random((n, d)) < 0.5
    placed[rows[::2]] = task.door_closed[rows[::2]]
    out = np.empty(len(rows), np.int64)
    count = changed_rows(rows, task.door_closed, placed, out)
    expect = rows[(task.door_closed[rows] != placed[rows]).any(axis=1)]
    assert np.array_equal(out[:count], expect)
    # noise of rows
    seeds, steps = rng.integers(-(2**40), 2**40, n), rng.integers(-1, 6000, n)
    got = sensor_noise_of_rows(rows, seeds, steps)
    assert np.array_equal(got, sensor_noise(seeds[rows], steps[rows]))
    # the network with its input joined in place, over several steps
    genomes = initial_population(4, GENOME_LENGTH, np.random.default_rng(5))
    weights = unpack_genomes(genomes, 25)
    x = rng.normal(0, 1, (6, 100, 91))
    r_prev = np.zeros((100, 50))
    u = np.zeros((100, 141))
    for k in range(6):
        r_want, y_want = rnn_step(weights, x[k], r_prev)
        u[:, :91] = x[k]
        r = np.empty((100, 50))
        y = rnn_step_joined(weights, u, r)
        assert np.array_equal(r, r_want) and np.array_equal(y, y_want)
        assert np.array_equal(u[:, 91:], r_want)
        r_prev = r_want


def test_output_kernel_sums_as_numpy_does():
    """kernels.network_output: network.network_output's products and add reduction, bit for bit
    (signed zeros included), over genome counts, trial counts and weight scales."""
    from tmaze_controller import kernels
    from tmaze_controller.network import PAIRWISE_LANES, network_output, unpack_genomes

    rng = np.random.default_rng(23)
    for trial in range(60):
        g, t = int(rng.integers(1, 12)), int(rng.integers(1, 6))
        genomes = rng.normal(0, rng.choice([0.01, 0.3, 3.0, 1e3]), (g, GENOME_LENGTH))
        weights = unpack_genomes(genomes, t)
        r = np.tanh(rng.normal(0, rng.choice([0.1, 1.0, 10.0]), (g * t, 50)))
        if trial % 3 == 0:
            r[rng.random(r.shape) < 0.5] = 0.0 if trial % 2 else -0.0
        y = np.empty((g * t, 2))
        kernels.network_output(r, weights.w_out, t, np.empty(50), np.empty(PAIRWISE_LANES), y)
        assert np.array_equal(y.view(np.uint64), network_output(weights, r).view(np.uint64))
