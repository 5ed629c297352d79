"""Plain-array records of one trial: what the bag writer takes and what the bag reader returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tmaze_controller.genome import N_NEURONS
from tmaze_sim.robot import CAMERA_HEIGHT, CAMERA_WIDTH, CONTROL_PERIOD, N_IR


@dataclass
class TrialRecord:
    """One trial as per-step arrays (T control steps), ready to be written to a bag.

    Step k happened at simulation time ``t0_ns + k * dt``. ``events`` are the task events, each a
    JSON-serialisable dict with an integer ``"step"``; the first is normally ``episode_start``
    and the last ``episode_end``. ``metadata`` goes to the bag's ``custom_data``.
    """

    seed: int
    pose: np.ndarray  # (T, 3) x, y [m], yaw [rad]
    twist: np.ndarray  # (T, 2) forward speed v [m/s], yaw rate w [rad/s]
    ranges: np.ndarray  # (T, N_IR) proximity distance [m], inf when nothing within range
    accel: np.ndarray  # (T, 3) linear acceleration [m/s^2], gravity included
    images: np.ndarray  # (T, CAMERA_HEIGHT, CAMERA_WIDTH) uint8 grey camera, rows top to bottom
    wheel: np.ndarray  # (T, 2) left, right wheel velocity [rad/s]
    activity: np.ndarray  # (T, N_NEURONS) neuron activities
    events: list[dict[str, Any]]
    dt: float = CONTROL_PERIOD  # s
    t0_ns: int = 0
    metadata: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        """Check every array's shape against the number of steps."""
        n = len(self.pose)
        shapes = {
            "pose": (n, 3),
            "twist": (n, 2),
            "ranges": (n, N_IR),
            "accel": (n, 3),
            "images": (n, CAMERA_HEIGHT, CAMERA_WIDTH),
            "wheel": (n, 2),
            "activity": (n, N_NEURONS),
        }
        for name, shape in shapes.items():
            actual = np.shape(getattr(self, name))
            if actual != shape:
                raise ValueError(f"TrialRecord.{name} has shape {actual}, expected {shape}")
        if self.dt <= 0 or self.t0_ns < 0:
            raise ValueError(
                f"TrialRecord needs dt > 0 and t0_ns >= 0, got {self.dt}, {self.t0_ns}"
            )
        for event in self.events:
            if not isinstance(event.get("step"), int | np.integer) or event["step"] < 0:
                raise ValueError(f"TrialRecord event without a non-negative 'step': {event!r}")

    @property
    def n_steps(self) -> int:
        """Number of control steps T."""
        return len(self.pose)


@dataclass
class TrialArrays:
    """One episode read back from a bag, aligned on the control steps of its ``/odom`` stamps.

    ``activity``, ``wheel`` and sensor rows whose step has no message with the same header stamp
    are NaN (a NaN range reading reads the same).
    The summary fields (``fitness`` ...) come from the ``episode_end`` event and are None when the
    episode has none (``complete`` False), e.g. a recording cut short.
    """

    seed: int | None
    time: np.ndarray  # (T,) s since the episode's first step
    stamp_ns: np.ndarray  # (T,) int64 header stamps
    pose: np.ndarray  # (T, 3) x, y, yaw
    twist: np.ndarray  # (T, 2) v, w
    bin: np.ndarray  # (T,) int analysis bin, -1 outside the maze's bins
    activity: np.ndarray  # (T, N_NEURONS)
    wheel: np.ndarray  # (T, 2)
    ranges: np.ndarray  # (T, N_IR) proximity distances [m] as published, inf when nothing in range
    accel: np.ndarray  # (T, 3) linear acceleration [m/s^2]
    grey: np.ndarray  # (T, CAMERA_HEIGHT, CAMERA_WIDTH) grey 0..255, as the controller reduces it
    events: list[dict[str, Any]]
    reward_sequence: list[int]
    fitness: float | None = None
    rewards: int | None = None
    repeats: int | None = None
    reward_visits: int | None = None
    routes_completed: int | None = None
    complete: bool = False  # an episode_end event was read
    truncated: bool = False  # the file ended early (crash) and was read to its last whole chunk
    source: str = ""  # the .mcap file the episode started in
    metadata: dict[str, Any] = field(default_factory=dict)  # the bag's custom_data

    @property
    def n_steps(self) -> int:
        """Number of control steps T."""
        return len(self.time)
