"""One control step for N robots: inputs -> ablation -> network -> avoidance -> wheel command.

The fast evaluator (N = hundreds of trials) and the controller node (N = 1) both run this class,
so a trial gives the same commands and activities bit for bit on either path.
"""

from collections.abc import Sequence

import numpy as np

from tmaze_controller import kernels
from tmaze_controller.ablation import (
    Ablation,
    ablation_rngs,
    apply_input_ablation,
    apply_weight_ablation,
    parse_ablation,
)
from tmaze_controller.avoidance import avoidance_wheel_speeds, task_reflex_tables, wheel_command
from tmaze_controller.genome import N_INPUTS, N_NEURONS
from tmaze_controller.network import rnn_step_joined, unpack_genomes
from tmaze_controller.sensors import controller_inputs
from tmaze_sim.robot import DRIVER_WHEEL_DISTANCE as WHEEL_DISTANCE
from tmaze_sim.robot import DRIVER_WHEEL_RADIUS as WHEEL_RADIUS
from tmaze_sim.robot import N_IR
from tmaze_sim.robot import twist_from_wheel_speeds as epuck_twist
from tmaze_sim.task_config import TaskConfig

DEFAULT_TASK = TaskConfig()


def twist_from_wheel_speeds(
    wheel_speeds: np.ndarray,
    wheel_radius: float = WHEEL_RADIUS,
    wheel_distance: float = WHEEL_DISTANCE,
) -> tuple[np.ndarray, np.ndarray]:
    """The e-puck's differential drive (tmaze_sim.robot), with the real driver's axle."""
    return epuck_twist(wheel_speeds, wheel_radius, wheel_distance)


class Controller:
    """The RNN controllers of N batch rows, with their state R(t-1) and ablation generators.

    genomes: one genome (7150,) or G genomes (G, 7150); with rows_per_genome = T the batch has
    N = G * T rows, genome-major. trial_seeds (one per row, default 0..N-1) seed the ablation
    shuffles together with ablation_seed, so a row's run depends only on its genome and seeds.
    """

    def __init__(
        self,
        genomes: object,
        rows_per_genome: int = 1,
        ablation: str | Ablation = Ablation.NONE,
        ablation_seed: int = 0,
        trial_seeds: Sequence[int] | None = None,
        task: TaskConfig = DEFAULT_TASK,
    ) -> None:
        """Unpack the genomes and start every row at R(0) = 0; `task` sets the reflex."""
        array = np.asarray(genomes, dtype=np.float64)
        self.weights = unpack_genomes(array[None] if array.ndim == 1 else array, rows_per_genome)
        self.ablation = parse_ablation(ablation)
        self.ablation_seed = int(ablation_seed)
        self.reflex_tables = task_reflex_tables(task)
        self._trial_seeds = list(range(self.n_rows))
        self.reset(trial_seeds)
        # load (on a fresh install, compile: seconds) the reflex and command kernels now, rather
        # than inside the first control step
        wheel_command(np.zeros((1, 2)), avoidance_wheel_speeds(np.zeros((1, N_IR))))

    @property
    def n_rows(self) -> int:
        """N, the number of rows each step takes and returns."""
        return self.weights.n_rows

    @property
    def activities(self) -> np.ndarray:
        """Copy of the current activities R(t) (N, 50)."""
        return self._r.copy()

    def reset(self, trial_seeds: Sequence[int] | None = None) -> None:
        """Zero R and restart the ablation generators (new trial seeds, else the previous ones)."""
        if trial_seeds is not None:
            seeds = [int(s) for s in trial_seeds]
            if len(seeds) != self.n_rows:
                raise ValueError(f"need one trial seed per row ({self.n_rows}), got {len(seeds)}")
            self._trial_seeds = seeds
        self._r = np.zeros((self.n_rows, N_NEURONS))
        # the network's joined input [x, R(t-1)], refilled in place every step
        self._u = np.zeros((self.n_rows, N_INPUTS + N_NEURONS))
        self.reflex_active = np.zeros(self.n_rows, bool)
        self._rngs = (
            []
            if self.ablation is Ablation.NONE
            else ablation_rngs(self.ablation_seed, self._trial_seeds)
        )

    def reset_rows(self, rows: np.ndarray, trial_seeds: Sequence[int] | None = None) -> None:
        """`reset` for these rows only, as when new trials start in them: R = 0 and their
        ablation generators restarted (from their new trial seeds, one per row given, else their
        previous ones); the other rows run on."""
        rows = np.asarray(rows, np.int64).reshape(-1)
        if trial_seeds is not None:
            seeds = [int(s) for s in trial_seeds]
            if len(seeds) != len(rows):
                raise ValueError(f"need one trial seed per row reset ({len(rows)}), got {seeds}")
            for row, seed in zip(rows.tolist(), seeds, strict=True):
                self._trial_seeds[row] = seed
        self._r[rows] = 0.0
        self._u[rows] = 0.0
        self.reflex_active[rows] = False
        if self.ablation is not Ablation.NONE:
            fresh = ablation_rngs(self.ablation_seed, [self._trial_seeds[r] for r in rows.tolist()])
            for row, rng in zip(rows.tolist(), fresh, strict=True):
                self._rngs[row] = rng

    def zero_state(self, rows: np.ndarray) -> None:
        """R = 0 in these rows only, as at a trial's start; the others and every ablation
        generator run on (the state-reset control, tmaze_analysis.reactive)."""
        self._r[rows] = 0.0
        self._u[rows, N_INPUTS:] = 0.0

    def step(
        self, proximity: np.ndarray, accelerometer: np.ndarray, camera: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Preprocessed inputs (N, 8), (N, 3), (N, 80) -> wheel speeds (N, 2), activities (N, 50).

        The avoidance reflex reads the true proximity values: the paper's ablations study what
        the network takes from its sensors, not the hard-wired reflex that keeps the robot off
        the walls. `proximity_reflex` feeds it the shuffled values, `reflex_off` removes it.
        `reflex_active` (N,) says whether the reflex changed each row's command this step.
        """
        return self.step_inputs(controller_inputs(proximity, accelerometer, camera))

    def step_inputs(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The same step from the joined network input x (N, 91) (sensors.controller_inputs, or
        sensors.network_inputs of raw readings)."""
        if self.ablation is Ablation.NONE:  # what the two ablation calls return for it
            x_net, weights = x, self.weights
        else:
            x_net = apply_input_ablation(x, self.ablation, self._rngs)
            # A weight ablation reshuffles its matrix at every step, like the sensor groups.
            weights = apply_weight_ablation(self.weights, self.ablation, self._rngs)
        if np.shape(x_net) != (self.n_rows, N_INPUTS):
            raise ValueError(
                f"x must have shape ({self.n_rows}, {N_INPUTS}), got {np.shape(x_net)}"
            )
        self._u[:, :N_INPUTS] = x_net
        self._r = np.empty((self.n_rows, N_NEURONS))
        y = rnn_step_joined(weights, self._u, self._r)
        reflex_input = x_net if self.ablation is Ablation.PROXIMITY_REFLEX else x
        if self.ablation is Ablation.REFLEX_OFF:
            avoidance = np.zeros((self.n_rows, 2))
        else:
            # avoidance_wheel_speeds(reflex_input[:, SENSOR_GROUPS[Ablation.PROXIMITY]]): the
            # kernel reads the proximity columns, the first 8, of the whole input in place
            avoidance = np.empty((self.n_rows, 2))
            kernels.avoidance(
                np.ascontiguousarray(reflex_input, np.float64), self.reflex_tables, avoidance
            )
        wheels, self.reflex_active = wheel_command(y, avoidance)
        return wheels, self._r.copy()
