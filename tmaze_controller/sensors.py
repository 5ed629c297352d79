"""Sensor preprocessing into the network's 91 inputs (docs/design.md §6.1), vectorised over leading
axes.

The same functions serve the fast evaluator, the controller node (ROS messages -> inputs) and the
analysis's rebuilt inputs, so every path produces identical numbers. The simulator does not use
them: it publishes distances, as the e-puck driver does (tmaze_sim.sensing, with the table of
tmaze_sim.robot).
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from tmaze_controller import kernels
from tmaze_sim.robot import (
    CAMERA_HEIGHT,
    CAMERA_WIDTH,
    GRAVITY,
    IR_RAW_MAX,
    IR_TABLE_DISTANCE,
    IR_TABLE_RAW,
    N_ACCEL,
    N_IR,
)

if TYPE_CHECKING:
    from array import array

    # an image's bytes: a sensor_msgs/Image's data (array('B') or bytes), or an ndarray
    ImageData = bytes | bytearray | memoryview | array[int] | np.ndarray

N_CAMERA = CAMERA_WIDTH * CAMERA_HEIGHT

ACCEL_LIMIT_G = 4.0  # the e-puck's accelerometer range is +-2 g..+-16 g; +-4 g covers driving
# A missing accelerometer reading reads as the robot at rest on flat ground.
ACCEL_REST_G = np.array([0.0, 0.0, 1.0])

GREY_MAX = 255.0
# ITU-R BT.601 luma in thousandths, so that integer channel means give exact integer greys.
LUMA_WEIGHTS = np.array([299.0, 587.0, 114.0])
LUMA_SCALE = 1000.0
# encoding -> (channels per pixel, index of R, G, B within a pixel); mono8 has one grey channel.
ENCODINGS = {
    "mono8": (1, None),
    "rgb8": (3, (0, 1, 2)),
    "bgr8": (3, (2, 1, 0)),
    "rgba8": (4, (0, 1, 2)),
    "bgra8": (4, (2, 1, 0)),
}


def distance_to_raw(distance: object) -> np.ndarray:
    """Raw IR value for a distance in metres: the e-puck's table (tmaze_sim.robot), linear between
    its points.

    Readings that are not plain distances are mapped so that a real driver works unchanged:
    NaN means "no valid reading" and reads as far (67.19, the table's last value); +inf (REP 117:
    nothing detected) and anything beyond 0.07 m read as far; negative values and -inf (REP 117:
    too close to measure) read as touching (0 m, 4095).
    """
    d = np.asarray(distance, dtype=np.float64)
    d = np.where(np.isnan(d), np.inf, d)
    # np.interp clamps outside the table: below 0 -> 4095, beyond 0.07 (and +inf) -> 67.19.
    return np.interp(d, IR_TABLE_DISTANCE, IR_TABLE_RAW)


def raw_to_distance(raw: object) -> np.ndarray:
    """Inverse of the table: distance (m) for a raw value; 0 from 4095 up, 0.07 from 67.19 down.

    NaN reads as far. The table is strictly decreasing, so the inverse is well defined.
    """
    r = np.asarray(raw, dtype=np.float64)
    r = np.where(np.isnan(r), -np.inf, r)
    return np.interp(r, IR_TABLE_RAW[::-1], IR_TABLE_DISTANCE[::-1])


def proximity_input(distances: object) -> np.ndarray:
    """Network input of IR sensors: raw / 4095 for distances in metres (shape kept)."""
    return distance_to_raw(distances) / IR_RAW_MAX


def accelerometer_input(acceleration: object) -> np.ndarray:
    """Network input of the accelerometer (..., 3) in m/s^2: acceleration / 9.81, in g.

    A NaN component is replaced by its value at rest (0 g for x and y, 1 g for z); every value,
    +-inf included, is clipped to +-4 g so that a glitch cannot saturate the network.
    """
    a = np.asarray(acceleration, dtype=np.float64)
    if a.shape[-1:] != (N_ACCEL,):
        raise ValueError(f"acceleration must have shape (..., 3), got {a.shape}")
    g = np.where(np.isnan(a), ACCEL_REST_G, a / GRAVITY)
    return np.clip(g, -ACCEL_LIMIT_G, ACCEL_LIMIT_G)


@lru_cache(maxsize=16)
def _area_weights(source: int, target: int) -> np.ndarray:
    """(target, source) overlap of each target cell with each source pixel, in source pixels.

    Target cell c covers [c * source / target, (c + 1) * source / target) of the source axis; a
    source pixel j covers [j, j + 1). Rows sum to source / target, so dividing by the cell area
    gives the mean; when target divides source the weights are exactly 0 or 1.
    """
    edges = np.arange(target + 1) * source / target
    pixel = np.arange(source)
    low = np.maximum(edges[:-1, None], pixel[None, :])
    high = np.minimum(edges[1:, None], pixel[None, :] + 1.0)
    weights = np.clip(high - low, 0.0, None)
    weights.setflags(write=False)
    return weights


def _pixels(
    data: ImageData, width: int, height: int, channels: int, step: int | None
) -> np.ndarray:
    """(height, width, channels) uint8 view of an image buffer whose rows are `step` bytes apart."""
    if isinstance(data, np.ndarray) and data.ndim > 1:
        if data.dtype != np.uint8:
            raise ValueError(f"image array must be uint8, got {data.dtype}")
        expected = (height, width) if data.ndim == 2 else (height, width, channels)
        if data.shape != expected:
            raise ValueError(f"image array must have shape {expected}, got {data.shape}")
        return data.reshape(height, width, channels)
    view = memoryview(data.data if isinstance(data, np.ndarray) else data)  # .data: its buffer
    buffer = np.frombuffer(view.cast("B"), dtype=np.uint8)
    row_bytes = width * channels
    step = row_bytes if step is None else int(step)
    if step < row_bytes:
        raise ValueError(f"image step {step} is shorter than a row ({width} x {channels} bytes)")
    if buffer.size != step * height:
        raise ValueError(
            f"image buffer must hold step x height = {step} x {height} = {step * height} bytes, "
            f"got {buffer.size}"
        )
    rows = buffer.reshape(height, step)[:, :row_bytes]
    return rows.reshape(height, width, channels)


def luma(rgb: np.ndarray) -> np.ndarray:
    """Grey (...) from RGB (..., 3): 0.299 R + 0.587 G + 0.114 B (ITU-R BT.601)."""
    return rgb @ LUMA_WEIGHTS / LUMA_SCALE


def cell_means(pixels: np.ndarray) -> np.ndarray:
    """(8, 10, channels) mean of every channel over each output cell's share of a (height, width,
    channels) uint8 image, pixels cut by a cell border counting by the fraction inside it.

    Channels are averaged first (cheap on 80 cells); luma is linear, so the order is immaterial.
    """
    height, width, channels = pixels.shape
    area = (height / CAMERA_HEIGHT) * (width / CAMERA_WIDTH)
    if height % CAMERA_HEIGHT == 0 and width % CAMERA_WIDTH == 0:
        # Whole pixels per cell (640 x 480, the e-puck's 160 x 120, ...): exact integer block
        # sums, the same numbers as the weighted sums below (whose weights are then 0 or 1) at
        # a twentieth of the cost, with no float copy of the frame.
        sums = pixels.reshape(CAMERA_HEIGHT, height // CAMERA_HEIGHT, width * channels).sum(
            axis=1, dtype=np.uint32
        )
        cells = sums.reshape(CAMERA_HEIGHT, CAMERA_WIDTH, width // CAMERA_WIDTH, channels)
        return cells.sum(axis=2) / area
    rows = _area_weights(height, CAMERA_HEIGHT)
    columns = _area_weights(width, CAMERA_WIDTH)
    by_rows = (rows @ pixels.reshape(height, width * channels).astype(np.float64)).reshape(
        CAMERA_HEIGHT, width, channels
    )
    return np.matmul(columns, by_rows) / area


def image_to_grey(
    data: ImageData, width: int, height: int, encoding: str, step: int | None = None
) -> np.ndarray:
    """Any mono8/rgb8/bgr8/rgba8/bgra8 image -> (8, 10) float grey 0..255 by area averaging.

    `data` is the raw buffer (bytes, bytearray, array.array or 1-D uint8 array, rows `step` bytes
    apart, `step` defaulting to width x channels) or a (height, width[, channels]) uint8 array.
    Each output pixel is the exact mean over its share of the image, pixels cut by a cell border
    counting by the fraction inside it, so any size works (10 x 8 passes through unchanged).
    Colour becomes luma 0.299 R + 0.587 G + 0.114 B; alpha is ignored.
    """
    if encoding not in ENCODINGS:
        raise ValueError(
            f"unsupported image encoding {encoding!r}; expected one of {list(ENCODINGS)}"
        )
    if width < 1 or height < 1:
        raise ValueError(f"image must be at least 1 x 1, got {width} x {height}")
    channels, rgb = ENCODINGS[encoding]
    means = cell_means(_pixels(data, width, height, channels, step))
    if rgb is None:
        return means[:, :, 0]
    return luma(means[:, :, list(rgb)])


def camera_input(grey: object) -> np.ndarray:
    """Network input of the camera: (..., 8, 10) grey 0..255 -> (..., 80) / 255, row-major."""
    g = np.asarray(grey, dtype=np.float64)
    if g.shape[-2:] != (CAMERA_HEIGHT, CAMERA_WIDTH):
        raise ValueError(f"grey image must have shape (..., 8, 10), got {g.shape}")
    return g.reshape(*g.shape[:-2], N_CAMERA) / GREY_MAX


def network_inputs(ranges: np.ndarray, accel: np.ndarray, image: np.ndarray) -> np.ndarray:
    """x (N, 91) from raw readings, IR distances (N, 8), accelerations (N, 3) m/s^2 and grey
    images (N, 8, 10): controller_inputs(proximity_input, accelerometer_input, camera_input) of
    them, computed in one compiled pass (kernels.network_inputs, the same numbers)."""
    n = len(ranges)
    expected = ((n, N_IR), (n, N_ACCEL), (n, CAMERA_HEIGHT, CAMERA_WIDTH))
    if (np.shape(ranges), np.shape(accel), np.shape(image)) != expected:
        raise ValueError(f"readings must have shapes {expected}")
    x = np.empty((n, N_IR + N_ACCEL + N_CAMERA))
    kernels.network_inputs(ranges, accel, image, _INPUT_TABLES, x)
    return x


def controller_inputs(proximity: object, accelerometer: object, camera: object) -> np.ndarray:
    """Join preprocessed inputs (..., 8), (..., 3), (..., 80) into x (..., 91) in the order of
    docs/design.md §6.1."""
    parts = [np.asarray(p, dtype=np.float64) for p in (proximity, accelerometer, camera)]
    widths = (N_IR, N_ACCEL, N_CAMERA)
    for name, part, width in zip(
        ("proximity", "accelerometer", "camera"), parts, widths, strict=True
    ):
        if part.shape[-1:] != (width,):
            raise ValueError(f"{name} input must have shape (..., {width}), got {part.shape}")
    return np.concatenate(parts, axis=-1)


_INPUT_TABLES = kernels.InputTables(
    np.ascontiguousarray(IR_TABLE_DISTANCE),
    np.ascontiguousarray(IR_TABLE_RAW),
    IR_RAW_MAX,
    GRAVITY,
    ACCEL_REST_G,
    ACCEL_LIMIT_G,
    GREY_MAX,
)
