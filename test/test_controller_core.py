"""ROS-free controller core: network equation, genomes, sensors, avoidance, ablation."""

import json
import math

import numpy as np
import pytest

from tmaze_controller.ablation import (
    SENSOR_GROUPS,
    Ablation,
    ablation_rngs,
    apply_input_ablation,
    apply_weight_ablation,
    parse_ablation,
)
from tmaze_controller.avoidance import (
    AVOID_ONSET_CLEARANCE,
    CONTACT_DISTANCE,
    WHEEL_SPEED_MAX,
    WHEEL_SPEED_MIN,
    avoidance_wheel_speeds,
    motor_command,
    reflex_changed_command,
)
from tmaze_controller.controller import Controller, twist_from_wheel_speeds
from tmaze_controller.genome import (
    GENOME_LENGTH,
    GenomeError,
    load_genome,
    save_genome,
    validate_genome,
    validate_genomes,
)
from tmaze_controller.network import LEAK, rnn_step, unpack_genomes
from tmaze_controller.policy import RNNPolicy
from tmaze_controller.sensors import (
    IR_TABLE_DISTANCE,
    IR_TABLE_RAW,
    accelerometer_input,
    camera_input,
    controller_inputs,
    distance_to_raw,
    image_to_grey,
    proximity_input,
    raw_to_distance,
)


def random_genomes(rng: np.random.Generator, n: int) -> np.ndarray:
    """Genomes with weights large enough to drive tanh into its nonlinear range."""
    return rng.normal(0.0, 0.5, size=(n, GENOME_LENGTH))


def random_inputs(rng: np.random.Generator, n: int) -> np.ndarray:
    """Plausible inputs: proximity, accelerometer around 1 g on z, camera greys."""
    return np.concatenate(
        [rng.uniform(0, 1, (n, 8)), rng.normal([0, 0, 1], 0.2, (n, 3)), rng.uniform(0, 1, (n, 80))],
        axis=1,
    )


def naive_step(genome, x, r_prev):
    """Paper eq. 1 (docs/design.md §6.2) written out per neuron, reading the genome by its row-major
    layout."""
    w_xr = lambda k, i: genome[k * 50 + i]  # noqa: E731
    w_rr = lambda j, i: genome[91 * 50 + j * 50 + i]  # noqa: E731
    w_ry = lambda i, o: genome[91 * 50 + 50 * 50 + i * 2 + o]  # noqa: E731
    r = []
    for i in range(50):
        syn_in = sum(w_xr(k, i) * x[k] for k in range(91))
        syn_in += sum(w_rr(j, i) * r_prev[j] for j in range(50) if j != i)
        r.append((1 - LEAK) * math.tanh(syn_in) + LEAK * r_prev[i])
    y = [sum(w_ry(i, o) * r[i] for i in range(50)) for o in range(2)]
    return np.array(r), np.array(y)


# --- network -------------------------------------------------------------------------------


def test_batched_step_matches_the_paper_equation():
    rng = np.random.default_rng(0)
    genomes, n = random_genomes(rng, 4), 4
    weights = unpack_genomes(genomes)
    r = np.zeros((n, 50))
    for _ in range(3):  # several steps, so the recurrent term matters
        x = random_inputs(rng, n)
        r_next, y = rnn_step(weights, x, r)
        for row in range(n):
            r_ref, y_ref = naive_step(genomes[row], x[row], r[row])
            np.testing.assert_allclose(r_next[row], r_ref, rtol=0, atol=1e-12)
            np.testing.assert_allclose(y[row], y_ref, rtol=0, atol=1e-12)
        r = r_next
    assert np.abs(r).max() > 0.1


def test_recurrent_diagonal_has_no_effect():
    rng = np.random.default_rng(1)
    genome = random_genomes(rng, 1)
    other = genome.copy()
    diagonal = 91 * 50 + np.arange(50) * 51
    other[0, diagonal] = rng.normal(0, 10, 50)
    a, b = unpack_genomes(genome), unpack_genomes(other)
    assert np.all(np.diagonal(b.w_rr, axis1=1, axis2=2) == 0)
    r_a = r_b = rng.uniform(-1, 1, (1, 50))
    for _ in range(5):
        x = random_inputs(rng, 1)
        (r_a, y_a), (r_b, y_b) = rnn_step(a, x, r_a), rnn_step(b, x, r_b)
        assert np.array_equal(r_a, r_b) and np.array_equal(y_a, y_b)


@pytest.mark.parametrize("n", [1, 7, 250])
def test_a_row_is_bit_identical_whatever_the_batch(n):
    rng = np.random.default_rng(n)
    genomes, x, r = random_genomes(rng, n), random_inputs(rng, n), rng.uniform(-1, 1, (n, 50))
    r_batch, y_batch = rnn_step(unpack_genomes(genomes), x, r)
    for row in {0, n // 2, n - 1}:
        # Fresh copies: a single row lives at another address, with other neighbours (none).
        r_one, y_one = rnn_step(unpack_genomes(genomes[row].copy()[None]), x[[row]], r[[row]])
        assert np.array_equal(r_one[0], r_batch[row]) and np.array_equal(y_one[0], y_batch[row])
    # Changing every other row changes nothing in this one.
    others = random_genomes(rng, n)
    others[0] = genomes[0]
    x2, r2 = random_inputs(rng, n), rng.uniform(-1, 1, (n, 50))
    x2[0], r2[0] = x[0], r[0]
    r_mixed, y_mixed = rnn_step(unpack_genomes(others), x2, r2)
    assert np.array_equal(r_mixed[0], r_batch[0]) and np.array_equal(y_mixed[0], y_batch[0])


def test_rows_sharing_a_genome_match_single_rows():
    rng = np.random.default_rng(3)
    genomes = random_genomes(rng, 50)
    x, r = random_inputs(rng, 250), rng.uniform(-1, 1, (250, 50))
    r_shared, y_shared = rnn_step(unpack_genomes(genomes, rows_per_genome=5), x, r)
    for row in (0, 4, 5, 137, 249):
        genome = genomes[row // 5].copy()[None]
        r_one, y_one = rnn_step(unpack_genomes(genome), x[[row]], r[[row]])
        assert np.array_equal(r_one[0], r_shared[row]) and np.array_equal(y_one[0], y_shared[row])


def test_rnn_step_refuses_wrong_shapes():
    weights = unpack_genomes(np.zeros((2, GENOME_LENGTH)))
    with pytest.raises(ValueError, match=r"x must have shape \(2, 91\)"):
        rnn_step(weights, np.zeros((2, 90)), np.zeros((2, 50)))
    with pytest.raises(ValueError, match=r"r_prev must have shape \(2, 50\)"):
        rnn_step(weights, np.zeros((2, 91)), np.zeros((1, 50)))


# --- genome --------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".npy", ".json"])
def test_genome_round_trip_is_exact(tmp_path, suffix):
    genome = np.random.default_rng(4).normal(size=GENOME_LENGTH)
    path = save_genome(tmp_path / f"best{suffix}", genome)
    loaded = load_genome(path)
    assert loaded.dtype == np.float64 and np.array_equal(loaded, genome)


def test_json_genome_document_shape(tmp_path):
    path = save_genome(tmp_path / "g.json", np.zeros(GENOME_LENGTH))
    document = json.loads(path.read_text())
    assert document["format"] == "tmaze-genome" and document["version"] == 1
    assert len(document["genome"]) == GENOME_LENGTH and "layout" in document


def test_bad_genomes_are_refused_with_reasons():
    with pytest.raises(GenomeError, match=r"must have 7150 values.*got 7149"):
        validate_genome(np.zeros(7149))
    bad = np.zeros(GENOME_LENGTH)
    bad[123] = np.nan
    with pytest.raises(GenomeError, match=r"finite.*index 123"):
        validate_genome(bad)
    with pytest.raises(GenomeError, match=r"7150"):
        validate_genome(np.zeros((2, GENOME_LENGTH)))
    with pytest.raises(GenomeError, match=r"numbers"):
        validate_genome(["a"] * GENOME_LENGTH)
    with pytest.raises(GenomeError, match=r"\(N, 7150\).*got shape \(3, 7149\)"):
        validate_genomes(np.zeros((3, 7149)))
    assert validate_genomes(np.zeros((3, GENOME_LENGTH))).shape == (3, GENOME_LENGTH)


def test_bad_genome_files_are_refused_naming_the_file(tmp_path):
    with pytest.raises(GenomeError, match=r"missing\.npy does not exist"):
        load_genome(tmp_path / "missing.npy")
    with pytest.raises(GenomeError, match=r"\.txt"):
        load_genome(tmp_path / "genome.txt")
    corrupt = tmp_path / "corrupt.npy"
    corrupt.write_bytes(b"not numpy")
    with pytest.raises(GenomeError, match=r"corrupt\.npy"):
        load_genome(corrupt)
    short = tmp_path / "short.json"
    short.write_text(json.dumps({"format": "tmaze-genome", "version": 1, "genome": [0.0] * 7149}))
    with pytest.raises(GenomeError, match=r"short\.json.*7150.*got 7149"):
        load_genome(short)
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    with pytest.raises(GenomeError, match=r"broken\.json is not valid JSON"):
        load_genome(broken)
    pickled = tmp_path / "object.npy"
    np.save(pickled, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(GenomeError, match=r"object\.npy"):
        load_genome(pickled)


# --- sensors -------------------------------------------------------------------------------


def test_ir_table_points_and_midpoints():
    np.testing.assert_array_equal(distance_to_raw(IR_TABLE_DISTANCE), IR_TABLE_RAW)
    midpoints = (IR_TABLE_DISTANCE[:-1] + IR_TABLE_DISTANCE[1:]) / 2
    np.testing.assert_allclose(
        distance_to_raw(midpoints), (IR_TABLE_RAW[:-1] + IR_TABLE_RAW[1:]) / 2
    )
    assert distance_to_raw(0.0025) == pytest.approx((4095 + 2133.33) / 2)
    assert proximity_input(0.0) == 1.0
    assert proximity_input(0.07) == pytest.approx(67.19 / 4095)
    np.testing.assert_allclose(raw_to_distance(IR_TABLE_RAW), IR_TABLE_DISTANCE, atol=1e-15)


def test_ir_non_distances():
    far, near = 67.19, 4095.0
    raw = distance_to_raw([np.nan, np.inf, 0.2, -0.01, -np.inf])
    np.testing.assert_array_equal(raw, [far, far, far, near, near])
    assert proximity_input(np.zeros((4, 8))).shape == (4, 8)


def test_accelerometer_input():
    acc = np.array(
        [[0.0, 0.0, 9.81], [9.81, -19.62, 0.0], [np.nan, np.nan, np.nan], [np.inf, -np.inf, 1e9]]
    )
    np.testing.assert_allclose(
        accelerometer_input(acc), [[0, 0, 1], [1, -2, 0], [0, 0, 1], [4, -4, 4]], atol=1e-15
    )
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        accelerometer_input(np.zeros(4))


ENCODING_CHANNELS = {"mono8": 1, "rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}


def encode(rgb: np.ndarray, encoding: str) -> np.ndarray:
    """(h, w, 3) uint8 RGB image in the given encoding (mono8 takes the red channel)."""
    if encoding == "mono8":
        return rgb[:, :, 0]
    order = {"rgb8": [0, 1, 2], "bgr8": [2, 1, 0], "rgba8": [0, 1, 2], "bgra8": [2, 1, 0]}
    out = rgb[:, :, order[encoding]]
    if encoding.endswith("a8"):
        out = np.concatenate([out, np.full((*rgb.shape[:2], 1), 17, np.uint8)], axis=2)
    return np.ascontiguousarray(out)


@pytest.mark.parametrize("encoding", list(ENCODING_CHANNELS))
@pytest.mark.parametrize(("width", "height"), [(640, 480), (10, 8)])
def test_image_conversion(encoding, width, height):
    colour = np.array([200, 100, 50], np.uint8)
    uniform = np.broadcast_to(colour, (height, width, 3)).copy()
    expected = 200.0 if encoding == "mono8" else (0.299 * 200 + 0.587 * 100 + 0.114 * 50)
    grey = image_to_grey(encode(uniform, encoding).tobytes(), width, height, encoding)
    assert grey.shape == (8, 10)
    np.testing.assert_allclose(grey, expected, rtol=0, atol=1e-12)

    left_white = np.zeros((height, width, 3), np.uint8)
    left_white[:, : width // 2] = 255
    grey = image_to_grey(encode(left_white, encoding).tobytes(), width, height, encoding)
    assert np.array_equal(grey[:, :5], np.full((8, 5), 255.0))
    assert np.array_equal(grey[:, 5:], np.zeros((8, 5)))
    x = camera_input(grey)
    assert x.shape == (80,) and x[0] == 1.0 and x[5] == 0.0 and x[79] == 0.0


def test_image_rows_padding_arrays_and_odd_sizes():
    image = np.arange(80, dtype=np.uint8).reshape(8, 10)
    assert np.array_equal(image_to_grey(image, 10, 8, "mono8"), image)  # passes unchanged
    padded = np.zeros((8, 16), np.uint8)
    padded[:, :10] = image
    padded[:, 10:] = 255  # padding bytes must be ignored
    assert np.array_equal(image_to_grey(padded.tobytes(), 10, 8, "mono8", step=16), image)
    # 15 x 7 does not divide into 10 x 8: area averaging with fractional overlaps.
    np.testing.assert_allclose(image_to_grey(np.full((7, 15), 90, np.uint8), 15, 7, "mono8"), 90)
    ramp = np.tile(np.arange(15, dtype=np.uint8) * 10, (7, 1))
    grey = image_to_grey(ramp, 15, 7, "mono8")
    assert np.all(np.diff(grey, axis=1) > 0) and np.allclose(grey.mean(), ramp.mean())
    assert np.array_equal(camera_input(image), image.reshape(80) / 255.0)  # row-major, top-left


def test_image_errors():
    with pytest.raises(ValueError, match=r"unsupported image encoding 'yuv422'"):
        image_to_grey(bytes(160), 10, 8, "yuv422")
    with pytest.raises(ValueError, match=r"must hold step x height = 30 x 8 = 240 bytes, got 239"):
        image_to_grey(bytes(239), 10, 8, "rgb8")
    with pytest.raises(ValueError, match=r"step 20 is shorter"):
        image_to_grey(bytes(160), 10, 8, "rgb8", step=20)
    with pytest.raises(ValueError, match=r"shape"):
        camera_input(np.zeros((8, 9)))


def test_controller_inputs_order():
    x = controller_inputs(np.full((2, 8), 0.1), np.full((2, 3), 0.2), np.full((2, 80), 0.3))
    assert x.shape == (2, 91)
    assert np.all(x[:, :8] == 0.1) and np.all(x[:, 8:11] == 0.2) and np.all(x[:, 11:] == 0.3)
    with pytest.raises(ValueError, match=r"accelerometer"):
        controller_inputs(np.zeros(8), np.zeros(2), np.zeros(80))


# --- avoidance -----------------------------------------------------------------------------


def proximity_with(sensor: int, distance: float) -> np.ndarray:
    """(1, 8) proximity inputs: one sensor at `distance`, the others seeing nothing."""
    distances = np.full(8, np.inf)
    distances[sensor] = distance
    return proximity_input(distances)[None]


def touching(sensor: int, clearance: float = 0.0) -> float:
    """The reading of `sensor` with `clearance` metres between the body and a wall."""
    return float(CONTACT_DISTANCE[sensor]) + clearance


@pytest.mark.parametrize("sensor", [0, 1, 2])
def test_wall_on_the_right_turns_left(sensor):
    left, right = avoidance_wheel_speeds(proximity_with(sensor, touching(sensor, 0.002)))[0]
    assert right > left  # counter-clockwise: away from the right-hand wall


@pytest.mark.parametrize("sensor", [5, 6, 7])
def test_wall_on_the_left_turns_right(sensor):
    left, right = avoidance_wheel_speeds(proximity_with(sensor, touching(sensor, 0.002)))[0]
    assert left > right


@pytest.mark.parametrize("sensor", [3, 4])
def test_contact_behind_pulls_forward(sensor):
    assert avoidance_wheel_speeds(proximity_with(sensor, touching(sensor, 0.001)))[0].sum() > 0


def test_only_the_closest_contact_acts():
    """Walls on both front sensors: the nearer one decides, so the pushes never cancel."""
    distances = np.full(8, np.inf)
    distances[0], distances[7] = touching(0, 0.0010), touching(7, 0.0012)
    left, right = avoidance_wheel_speeds(proximity_input(distances)[None])[0]
    assert right - left == pytest.approx(12.0 * (1 - 0.001 / AVOID_ONSET_CLEARANCE), rel=1e-6)
    distances[0], distances[7] = touching(0, 0.0012), touching(7, 0.0010)
    left, right = avoidance_wheel_speeds(proximity_input(distances)[None])[0]
    assert left > right


def test_a_wall_met_head_on_beats_a_full_speed_network_before_contact():
    """The front sensors read a square wall touching the shell at 7.3 mm (they look 17 degrees
    off it): there the command of a network driving flat out is already backwards."""
    head_on = (0.037 - 0.030) / np.cos(np.deg2rad(17.2))
    distances = np.full(8, np.inf)
    distances[0] = distances[7] = head_on
    y = np.full((1, 2), WHEEL_SPEED_MAX)
    command = motor_command(y, avoidance_wheel_speeds(proximity_input(distances)[None]))
    assert command.sum() < 0


def test_closer_is_stronger():
    near = avoidance_wheel_speeds(proximity_with(7, touching(7, 0.003)))[0]
    nearer = avoidance_wheel_speeds(proximity_with(7, touching(7, 0.0)))[0]
    assert abs(nearer[0] - nearer[1]) > abs(near[0] - near[1]) > 0


def test_avoidance_is_exactly_zero_beyond_the_onset():
    readings = np.stack(
        [
            proximity_with(s, d)[0]
            for s in range(8)
            for d in (touching(s, AVOID_ONSET_CLEARANCE + 1e-9), 0.024, 0.05, np.inf)
        ]
    )
    assert np.array_equal(avoidance_wheel_speeds(readings), np.zeros((len(readings), 2)))


def test_reflex_is_silent_on_the_corridor_centre_line():
    """Noisy readings of a robot on the stem's centre line, facing along it: no command change."""
    from tmaze_sim.batch import BatchSimulator

    sim = BatchSimulator(40, max_steps=10, nthread=1)
    sim.reset(np.arange(40))
    x, _ = sim.maze.corridor("seg1").start
    sim._qpos[:] = np.column_stack(
        [np.full(40, x), np.linspace(0.15, 0.45, 40), np.full(40, np.pi / 2)]
    )
    sim._sense(np.arange(40))
    avoidance = avoidance_wheel_speeds(proximity_input(sim.readings.ranges))
    assert np.array_equal(avoidance, np.zeros((40, 2)))


def test_reflex_changed_command_sees_clipping():
    avoidance = np.array([[1.0, -1.0], [0.0, 0.0], [1.0, 1.0]])
    y = np.array([[0.0, 0.0], [3.0, 3.0], [WHEEL_SPEED_MAX, WHEEL_SPEED_MAX]])
    assert reflex_changed_command(y, avoidance).tolist() == [True, False, False]


def test_motor_command_clips_and_drops_non_finite():
    y = np.array([[100.0, -100.0], [np.nan, np.inf], [1.0, 2.0]])
    command = motor_command(y, np.array([[0.0, 0.0], [0.5, -0.5], [0.25, 0.0]]))
    np.testing.assert_array_equal(
        command, [[WHEEL_SPEED_MAX, WHEEL_SPEED_MIN], [0.5, -0.5], [1.25, 2.0]]
    )


def test_twist_from_wheel_speeds():
    linear, angular = twist_from_wheel_speeds(np.array([1.0, 3.0]), 0.02, 0.05)
    assert linear == pytest.approx(0.04) and angular == pytest.approx(0.02 * 2.0 / 0.05)


# --- ablation ------------------------------------------------------------------------------


def test_each_input_ablation_changes_exactly_its_group():
    rng = np.random.default_rng(5)
    x = random_inputs(rng, 6)
    for ablation, group in SENSOR_GROUPS.items():
        out = apply_input_ablation(x, ablation, ablation_rngs(1, range(6)))
        changed = np.any(out != x, axis=0)
        assert changed[group].any() and not np.delete(changed, np.arange(91)[group]).any()
        np.testing.assert_array_equal(np.sort(out[:, group]), np.sort(x[:, group]))
    for ablation in (Ablation.NONE, Ablation.INPUT_WEIGHTS):
        assert apply_input_ablation(x, ablation, []) is x


def test_each_weight_ablation_changes_exactly_its_matrix():
    rng = np.random.default_rng(6)
    weights = unpack_genomes(random_genomes(rng, 2), rows_per_genome=2)
    names = {
        Ablation.INPUT_WEIGHTS: "w_xr",
        Ablation.RECURRENT_WEIGHTS: "w_rr",
        Ablation.OUTPUT_WEIGHTS: "w_ry",
    }
    for ablation, name in names.items():
        out = apply_weight_ablation(weights, ablation, ablation_rngs(2, range(4)))
        assert out.n_rows == 4 and out.rows_per_genome == 1
        for other in names.values():
            before = np.repeat(getattr(weights, other), 2, axis=0)
            after = getattr(out, other)
            if other == name:
                assert not np.array_equal(after, before)
                np.testing.assert_array_equal(
                    np.sort(after.reshape(4, -1)), np.sort(before.reshape(4, -1))
                )
            else:
                assert np.array_equal(after, before)
        assert np.all(np.diagonal(out.w_rr, axis1=1, axis2=2) == 0)
        assert not np.array_equal(getattr(out, name)[0], getattr(out, name)[1])  # own shuffles
    assert apply_weight_ablation(weights, Ablation.VISION, []) is weights


def test_parse_ablation():
    assert parse_ablation("vision") is Ablation.VISION
    with pytest.raises(ValueError, match=r"unknown ablation 'sight'.*output_weights"):
        parse_ablation("sight")


# --- controller ----------------------------------------------------------------------------


def sensor_stream(rng: np.random.Generator, n: int, steps: int):
    """Random preprocessed sensor inputs for n rows, some of them close to walls."""
    for _ in range(steps):
        distances = rng.uniform(0.0, 0.08, (n, 8))
        yield (
            proximity_input(distances),
            accelerometer_input(rng.normal([0, 0, 9.81], 1.0, (n, 3))),
            rng.uniform(0, 1, (n, 80)),
        )


@pytest.mark.parametrize("ablation", list(Ablation))
def test_controller_rows_are_independent_of_the_batch(ablation):
    rng = np.random.default_rng(7)
    genomes = random_genomes(rng, 3)
    batch = Controller(
        genomes,
        rows_per_genome=2,
        ablation=ablation,
        ablation_seed=9,
        trial_seeds=[10, 11, 12, 13, 14, 15],
    )
    single = Controller(genomes[1], ablation=ablation, ablation_seed=9, trial_seeds=[13])
    for proximity, accel, camera in sensor_stream(rng, 6, 5):
        wheels, activity = batch.step(proximity, accel, camera)
        wheels_1, activity_1 = single.step(proximity[[3]], accel[[3]], camera[[3]])
        assert np.array_equal(wheels_1[0], wheels[3]) and np.array_equal(activity_1[0], activity[3])
        assert np.all(wheels >= WHEEL_SPEED_MIN) and np.all(wheels <= WHEEL_SPEED_MAX)


@pytest.mark.parametrize("ablation", ["none", "vision", "recurrent_weights"])
def test_resetting_some_rows_restarts_only_their_trials(ablation):
    """reset_rows([1]) with a new trial seed: row 1 runs as a controller started afresh with
    that seed would, rows 0 and 2 as if nothing had happened."""
    rng = np.random.default_rng(12)
    genomes = random_genomes(rng, 3)
    inputs = list(sensor_stream(rng, 3, 6))
    batch = Controller(genomes, ablation=ablation, ablation_seed=2, trial_seeds=[4, 5, 6])
    untouched = Controller(genomes, ablation=ablation, ablation_seed=2, trial_seeds=[4, 5, 6])
    fresh = Controller(genomes, ablation=ablation, ablation_seed=2, trial_seeds=[4, 9, 6])
    for step in inputs[:3]:
        batch.step(*step)
        untouched.step(*step)
    batch.reset_rows(np.array([1]), trial_seeds=[9])
    assert np.array_equal(batch.activities[1], np.zeros(50))
    for step in inputs[3:]:
        wheels, activity = batch.step(*step)
        wheels_u, activity_u = untouched.step(*step)
        wheels_f, activity_f = fresh.step(*step)
        assert np.array_equal(wheels[[0, 2]], wheels_u[[0, 2]])
        assert np.array_equal(activity[[0, 2]], activity_u[[0, 2]])
        assert np.array_equal(wheels[1], wheels_f[1]) and np.array_equal(activity[1], activity_f[1])


def test_the_policy_resets_only_the_rows_it_is_given():
    rng = np.random.default_rng(13)
    policy = RNNPolicy(random_genomes(rng, 2))
    for step in sensor_stream(rng, 2, 3):
        policy.controller.step(*step)
    policy.reflex_steps[:] = 7
    before = policy.controller.activities
    policy.reset(np.array([1]))
    after = policy.controller.activities
    assert np.array_equal(after[0], before[0]) and np.abs(before[0]).max() > 0
    assert np.array_equal(after[1], np.zeros(50))
    assert policy.reflex_steps.tolist() == [7, 0]


def test_controller_reset_repeats_a_trial():
    rng = np.random.default_rng(8)
    controller = Controller(random_genomes(rng, 1)[0], ablation="vision", trial_seeds=[4])
    inputs = list(sensor_stream(rng, 1, 4))
    first = [controller.step(*step) for step in inputs]
    assert np.abs(controller.activities).max() > 0
    controller.reset()
    assert np.array_equal(controller.activities, np.zeros((1, 50)))
    again = [controller.step(*step) for step in inputs]
    for (w1, a1), (w2, a2) in zip(first, again, strict=True):
        assert np.array_equal(w1, w2) and np.array_equal(a1, a2)
