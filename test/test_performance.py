"""The shortcuts taken for speed give the numbers of the plain computations they replace."""

import numpy as np

from tmaze_controller.sensors import image_to_grey, luma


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
