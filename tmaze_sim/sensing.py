"""What the e-puck's sensors read, computed once per control step for a whole batch.

Rays: 8 IR rays at sensor height and 10 horizontal camera column rays, cast together (with
MuJoCo's ray-box arithmetic, in `kernels.py`). The maze is made of vertical boxes on a flat
floor, so one horizontal ray per camera column fixes every pixel of that column: a pixel sees
the floor if its ray reaches the floor first, the wall (or the panel or door on it) the column
ray hit if its ray meets that surface within its height, and the dark background above the
walls. That is 18 rays instead of 88 for the same image.

Noise is counter-based (a hash of trial seed, step and channel), so a trial's readings do not
depend on which other trials share the batch, nor on the order they are computed in.

The functions here state the sensor models; `kernels.readings` computes the same numbers, bit
for bit (tested), for a whole batch in one compiled pass.
"""

from __future__ import annotations

import numpy as np

from . import libm, robot
from .kernels import (
    ACCEL_NOISE_COL,
    PIXEL_NOISE_COL,
    box_muller,
    counter_bits,
    counter_uniforms_of_rows,
)
from .task_config import TaskConfig

BACKGROUND_GREY = 0.0  # above the walls: a dark room
SHADING_LENGTH = 1.0  # m; grey falls to half at this distance (simple distance shading)
# the noise levels are task knobs; these are the default task's (tmaze_sim.task_config)
ACCEL_NOISE = TaskConfig().accel_noise  # m/s^2
PIXEL_NOISE = TaskConfig().pixel_noise  # grey levels

# noise channels: separate streams of the counter-based generator
CH_SENSORS, CH_START, CH_HOME = 1, 2, 3
# one step's sensor noise is one (N, 91) block of standard normals, in input order
# (the compiled sensor models read the same columns: kernels.ACCEL_NOISE_COL, PIXEL_NOISE_COL)
N_NOISE = PIXEL_NOISE_COL + robot.CAMERA_WIDTH * robot.CAMERA_HEIGHT
IR_NOISE = slice(0, ACCEL_NOISE_COL)
ACCEL_NOISE_COLS = slice(ACCEL_NOISE_COL, PIXEL_NOISE_COL)
PIXEL_NOISE_COLS = slice(PIXEL_NOISE_COL, N_NOISE)


def sensor_noise(seed: np.ndarray, step: np.ndarray) -> np.ndarray:
    """(N, 91) standard normals for one control step's readings of N trials."""
    return counter_normal(seed, step, CH_SENSORS, N_NOISE)


def sensor_noise_of_rows(rows: np.ndarray, seed: np.ndarray, step: np.ndarray) -> np.ndarray:
    """sensor_noise(seed[rows], step[rows]) of int64 rows, seeds and steps (N,), in fewer calls:
    the hashes and their uniforms in one compiled pass, the C library's log (libm), then
    kernels.box_muller."""
    m = (N_NOISE + 1) // 2
    bits, u1 = np.empty((len(rows), m), np.uint64), np.empty((len(rows), m))
    counter_uniforms_of_rows(rows, seed, step, np.uint64(CH_SENSORS << 32), bits, u1)
    normals = np.empty((len(rows), N_NOISE))
    box_muller(bits, libm.log(u1, out=u1), normals)
    return normals


def counter_uniform(seed: np.ndarray, step: np.ndarray, channel: int, n: int) -> np.ndarray:
    """(N, n) uniforms in (0, 1), a pure function of (seed, step, channel, index)."""
    bits = counter_bits(seed, step, channel, n)
    return ((bits >> np.uint64(11)).astype(np.float64) + 0.5) / float(1 << 53)


def counter_normal(seed: np.ndarray, step: np.ndarray, channel: int, n: int) -> np.ndarray:
    """(N, n) standard normals, a pure function of (seed, step, channel, index): Box-Muller on
    the two 32-bit halves of one hash per pair of normals (kernels.box_muller)."""
    bits = counter_bits(seed, step, channel, (n + 1) // 2)
    u1 = ((bits >> np.uint64(32)).astype(np.float64) + 0.5) * (1.0 / 4294967296.0)
    normals = np.empty((len(bits), n))
    box_muller(bits, libm.log(u1), normals)
    return normals


def _camera_columns() -> tuple[np.ndarray, np.ndarray]:
    """Per column its horizontal unit direction (10, 2); per pixel tan(elevation) (8, 10)."""
    f = (robot.CAMERA_WIDTH / 2) / libm.tan(robot.CAMERA_HFOV / 2)
    u = np.arange(robot.CAMERA_WIDTH) + 0.5 - robot.CAMERA_WIDTH / 2
    v = np.arange(robot.CAMERA_HEIGHT) + 0.5 - robot.CAMERA_HEIGHT / 2
    h = libm.hypot(f, u)  # horizontal extent of each column's pixel rays
    directions = np.stack([f / h, -u / h], axis=1)
    tan_elevation = -v[:, None] / h[None, :]
    return directions, tan_elevation


class RayLayout:
    """Body-frame origins and directions of the 18 rays, and the tables to shade pixels."""

    def __init__(self) -> None:
        col_dir, _ = _camera_columns()
        self.n_ir = robot.N_IR
        self.origins = np.vstack(
            [robot.ir_ray_origins(), np.tile(robot.CAMERA_POSITION, (robot.CAMERA_WIDTH, 1))]
        )
        self.directions = np.vstack(
            [robot.ir_ray_directions(), np.column_stack([col_dir, np.zeros(robot.CAMERA_WIDTH)])]
        )


def ir_raw_noise_sd(distance: np.ndarray) -> np.ndarray:
    """Relative standard deviation of a raw IR reading at a true distance: the noise column of
    the Webots e-puck's lookup table (0.2 % at contact to 4.9 % at 7 cm), linear in distance."""
    return np.interp(distance, robot.IR_TABLE_DISTANCE, robot.IR_TABLE_NOISE)


def ir_distances(ray_dist: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """(N, 8) noisy IR distances in metres as float32 (what a Range message carries).

    As in Webots, the noise is Gaussian on the raw value, relative to it: raw(d) (1 + sd(d) n)
    with the table's sd(d); the noisy raw value is published as the distance the table gives it,
    so a controller that maps it back through the table reads exactly the noisy raw value.
    +inf when nothing is within the sensor's range, as REP 117 asks. noise: (N, 8) normals.
    """
    d = np.where(ray_dist < 0, np.inf, ray_dist)
    raw = np.interp(d, robot.IR_TABLE_DISTANCE, robot.IR_TABLE_RAW)
    noisy_raw = raw * (1.0 + ir_raw_noise_sd(d) * noise)
    noisy = np.interp(noisy_raw, robot.IR_TABLE_RAW[::-1], robot.IR_TABLE_DISTANCE[::-1])
    return np.where(d > robot.IR_MAX_RANGE, np.inf, noisy).astype(np.float32)


class CameraModel:
    """Shades the (8, 10) image from the column rays; see module docstring.

    geom_grey (ngeom,) and geom_zrange (ngeom, 2) describe the surfaces rays can hit; a pixel
    whose height on the hit surface lies outside that surface's z range (a landmark panel is
    shorter than the wall it hangs on) sees `backing_grey`, the wall behind it.
    """

    def __init__(
        self,
        geom_grey: np.ndarray,
        geom_zrange: np.ndarray,
        backing_grey: float,
        floor_grey: float,
        wall_height: float,
    ) -> None:
        _, tan_e = _camera_columns()
        self.tan_elevation = tan_e[None]  # (1, 8, 10)
        self.cos_elevation = 1.0 / np.sqrt(1.0 + tan_e**2)
        with np.errstate(divide="ignore"):
            # horizontal distance at which each pixel's ray meets the floor
            self.floor_reach = np.where(tan_e < 0, robot.CAMERA_POSITION[2] / -tan_e, np.inf)[None]
        self.geom_grey = np.asarray(geom_grey, float)
        self.geom_zrange = np.asarray(geom_zrange, float)
        self.backing_grey = backing_grey
        self.floor_grey = floor_grey
        self.wall_height = wall_height

    def image(self, col_dist: np.ndarray, col_geom: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """(N, 8, 10) uint8 image from column-ray distances and geoms (N, 10), with (N, 80)
        standard-normal pixel noise."""
        hit = (col_dist >= 0)[:, None, :]
        s = np.where(hit, col_dist[:, None, :], np.inf)  # (N, 1, 10)
        z = robot.CAMERA_POSITION[2] + s * self.tan_elevation  # height where the pixel meets it
        g = np.where(col_geom >= 0, col_geom, 0)
        zr = self.geom_zrange[g][:, None, :, :]
        on_surface = (z >= zr[..., 0]) & (z <= zr[..., 1])
        surface = np.where(on_surface, self.geom_grey[g][:, None, :], self.backing_grey)
        sees_floor = self.floor_reach < s
        visible = hit & (z <= self.wall_height)
        grey = np.where(sees_floor, self.floor_grey, np.where(visible, surface, BACKGROUND_GREY))
        reach = np.where(sees_floor, self.floor_reach, np.where(visible, s, 0.0))
        shaded = grey / (1.0 + reach / self.cos_elevation / SHADING_LENGTH)
        noisy = shaded + PIXEL_NOISE * noise.reshape(-1, robot.CAMERA_HEIGHT, robot.CAMERA_WIDTH)
        return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def accelerometer(
    velocity: np.ndarray,
    previous_velocity: np.ndarray,
    yaw: np.ndarray,
    noise: np.ndarray,
) -> np.ndarray:
    """(N, 3) body-frame specific force in m/s^2: the control step's mean acceleration rotated
    into the body frame, plus the reaction to gravity (+9.81 on z at rest), plus noise."""
    a_world = (velocity - previous_velocity) / robot.CONTROL_PERIOD
    c, s = libm.cos(yaw), libm.sin(yaw)
    ax = c * a_world[:, 0] + s * a_world[:, 1]
    ay = -s * a_world[:, 0] + c * a_world[:, 1]
    acc = np.column_stack([ax, ay, np.full_like(ax, robot.GRAVITY)])
    return acc + ACCEL_NOISE * noise
