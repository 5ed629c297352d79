"""A network of the paper's exact shape wired by hand to remember: the positive control for the
memory and decoding analyses (docs/design.md §15).

    spec = CircuitSpec()                     # the bundled network's settings
    circuit = build_circuit(spec)
    genome = circuit.genome                  # (7150,) in the standard layout, diagonal zero
    circuit.names                            # what each neuron is: "bias", "C1", "steer", ...

Every weight sits in the paper's 91-50-2 network under eq. 1 (p = 0.01, no self-connections,
no biases): a unit's constant drive comes from the accelerometer's z input, which reads gravity
(1 g) at every step, or from the `bias` unit that it drives. The units, by group:

- **detectors** (read the inputs): `left_open` and `right_open` (the side IR sensors see no wall
  within SIDE_OPEN), `bright_ahead` and `dark_ahead` (the centre of the camera image is brighter
  or darker than the panels at the junctions, docs/design.md §3), `steer` (a near-linear unit,
  positive when the right walls are nearer: it keeps the robot on the corridor's centre line);
- **junctions** (logic over the detectors): `bright_junction` (both sides open, a bright panel
  ahead: T1, whose panel is the brightest, and T2R), `dark_junction` (T2L), `corridor` (both
  sides closed);
- **memory**: a lap counter of latches counting bright junctions, each stage a master (`M<k>`,
  set at a bright junction once stage k - 1 is set) and a slave (`C<k>`, set from its master
  in the next corridor), so one junction advances it by one however long it is seen; and two
  set-reset latches that hold which kind of junction the robot is turning in until it is in a
  corridor again;
- **turns**: one unit per counter value and junction kind, whose direction comes from the arm
  order (`junction_plan`); the outputs add `turn` rad/s of differential drive while one is on.

A latch is two units that excite each other (W_rr has no diagonal, so a unit cannot hold itself)
and receive the same drive, so they stay equal and act as one bistable unit. The counter needs
nothing the paper's network lacks; what it needs is a state that survives 1000 steps, which
evolution has not found (docs/results/).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from tmaze_controller.genome import N_INPUTS, N_NEURONS, N_OUTPUTS, validate_genome
from tmaze_sim.robot import CAMERA_HEIGHT, CAMERA_WIDTH, IR_YAW_DEG, N_ACCEL, N_IR

LEFT, RIGHT = 1, -1
# Each arm's turn at T1 and at T2, arms 1..4 west to east (docs/design.md §3).
ARM_TURNS = {1: (LEFT, LEFT), 2: (LEFT, RIGHT), 3: (RIGHT, LEFT), 4: (RIGHT, RIGHT)}
# The T2 junction an arm is reached through shows a bright panel (T2R) or a dark one (T2L);
# T1's panel is always bright.
BRIGHT_T2_ARMS = (3, 4)


def sensor_index(yaw_deg: float) -> int:
    """Index into the network's inputs of the IR sensor pointing at `yaw_deg` (0 ahead)."""
    return int(np.argmin(np.abs(IR_YAW_DEG - yaw_deg)))


ACCEL_Z = N_IR + 2  # the accelerometer's z input: gravity, 1 g, at every step
CAMERA_START = N_IR + N_ACCEL
# The image's centre, where a junction's panel fills the view: rows 1..H-2, columns 2..W-3.
CENTRE_PIXELS = tuple(
    CAMERA_START + row * CAMERA_WIDTH + col
    for row in range(1, CAMERA_HEIGHT - 1)
    for col in range(2, CAMERA_WIDTH - 2)
)


@dataclass(frozen=True)
class JunctionPlan:
    """The turn at each junction the counter can tell apart: `bright[c]`, at a bright junction
    with c bright junctions passed before it (the last entry for every c beyond); `dark[c]`, at
    a dark junction after c bright ones (LEFT or RIGHT)."""

    bright: tuple[int, ...]
    dark: dict[int, int]

    @property
    def stages(self) -> int:
        """Counter stages needed: the counts 0..stages, the last standing for all beyond."""
        return len(self.bright) - 1


def junction_plan(order: tuple[int, ...]) -> JunctionPlan:
    """The turns that visit the arms in `order`: each lap passes T1 (bright), then T2L (dark)
    or T2R (bright); the plan is indexed by the bright junctions counted before each."""
    if sorted(order) != sorted(ARM_TURNS):
        raise ValueError(f"the order must visit each arm 1..4 once, got {order}")
    bright: list[int] = []
    dark: dict[int, int] = {}
    for arm in order:
        at_t1, at_t2 = ARM_TURNS[arm]
        bright.append(at_t1)
        if arm in BRIGHT_T2_ARMS:
            bright.append(at_t2)
        else:
            dark[len(bright)] = at_t2
    last_dark = max(dark, default=0)
    bright += bright[-1:] * (last_dark + 1 - len(bright))  # the counter must reach every dark turn
    while len(bright) - 1 > last_dark and bright[-1] == bright[-2]:
        bright.pop()  # counts past the last change share one stage
    return JunctionPlan(tuple(bright), dark)


@dataclass(frozen=True)
class CircuitSpec:
    """The circuit's settings. speed: both wheels' drive (rad/s); turn: the differential drive
    at a junction (rad/s, each wheel +-turn); steer: the centring gain (rad/s of differential
    drive per unit of IR input difference); diagonal: the weight of the +-45 degree sensors in
    it; side_open: the IR input (raw / 4095) below which a side reads open; bright and dark: the
    camera centre's mean (grey / 255) above which a panel is bright, below which dark; order:
    the arms in visiting order. The gains make the logic units saturate (tanh of +-4 or more)."""

    speed: float = 5.0
    turn: float = 3.5
    steer: float = 70.0
    diagonal: float = 0.5
    side_open: float = 0.027
    bright: float = 0.7
    dark: float = 0.48
    order: tuple[int, ...] = (1, 2, 3, 4)
    logic_gain: float = 4.0
    ir_gain: float = 400.0
    camera_gain: float = 40.0
    latch_gain: float = 6.0
    latch_bias: float = 1.0

    def to_dict(self) -> dict[str, object]:
        return {**asdict(self), "order": list(self.order)}


def circuit_spec_from_dict(data: dict[str, object]) -> CircuitSpec:
    """A CircuitSpec from its stored form (to_dict); a ValueError names an unknown field."""
    known = set(CircuitSpec.__dataclass_fields__)
    if unknown := sorted(set(data) - known):
        raise ValueError(f"circuit: unknown fields {unknown}")
    values = dict(data)
    if "order" in values:
        values["order"] = tuple(int(a) for a in values["order"])  # type: ignore[attr-defined]
    return CircuitSpec(**values)  # type: ignore[arg-type]


# A unit's input weight that makes it saturate within its linear range's scale: the steer unit
# stays near-linear (tanh(z) ~ z) for input differences up to about 0.1.
STEER_INPUT_GAIN = 5.0
BIAS_GAIN = 5.0  # tanh(5 x 1 g) = 0.9999
LATCH_MARGIN = 3.0  # a latch's drive past the switching point: tanh(3) = 0.995


def and_threshold(n_terms: int, gain: float) -> float:
    """Constant drive of an AND of n +-1 terms: gain x (sum - (n - 1)) is +gain when all hold
    and -gain or less when one does not."""
    return -gain * (n_terms - 1)


def latch_set_gain(latch_gain: float, latch_bias: float) -> float:
    """Drive that sets a latch: it must beat the partner's -latch_gain and the bias with a
    margin of LATCH_MARGIN."""
    return latch_gain + latch_bias + LATCH_MARGIN


@dataclass
class Circuit:
    """The weights being wired, with each unit's name; `genome` packs them (docs/design.md
    §6.3), by the gains of `spec`."""

    w_xr: np.ndarray = field(default_factory=lambda: np.zeros((N_INPUTS, N_NEURONS)))
    w_rr: np.ndarray = field(default_factory=lambda: np.zeros((N_NEURONS, N_NEURONS)))
    w_ry: np.ndarray = field(default_factory=lambda: np.zeros((N_NEURONS, N_OUTPUTS)))
    names: list[str] = field(default_factory=list)
    spec: CircuitSpec = field(default_factory=CircuitSpec)

    def unit(self, name: str) -> int:
        if len(self.names) == N_NEURONS:
            raise ValueError(f"the circuit needs more than {N_NEURONS} neurons")
        self.names.append(name)
        return len(self.names) - 1

    def constant(self, unit: int, drive: float) -> None:
        """A constant drive from gravity's input, there from the first step."""
        self.w_xr[ACCEL_Z, unit] += drive

    def logic(self, name: str, pos: tuple[int, ...] = (), neg: tuple[int, ...] = ()) -> int:
        """An AND of units (+-1) that must be on (`pos`) or off (`neg`)."""
        unit = self.unit(name)
        gain = self.spec.logic_gain
        for src in pos:
            self.w_rr[src, unit] += gain
        for src in neg:
            self.w_rr[src, unit] -= gain
        self.constant(unit, and_threshold(len(pos) + len(neg), gain))
        return unit

    def latch(self, name: str, bias: int, set_by: int, reset_by: int | None = None) -> int:
        """A bistable pair, off at the start, set while `set_by` is on, reset while `reset_by`
        is; returns the unit that others read. The set drive's constant half comes from the
        bias unit, which is still 0 on the first step, so no latch sets before its input
        has been computed."""
        first, second = self.unit(name), self.unit(name + "'")
        latch_gain, latch_bias = self.spec.latch_gain, self.spec.latch_bias
        self.w_rr[first, second] = self.w_rr[second, first] = latch_gain
        set_gain = latch_set_gain(latch_gain, latch_bias)
        # a reset must beat the partner's +latch_gain by the same margin
        reset_gain = 0.0 if reset_by is None else latch_gain + LATCH_MARGIN
        for unit in (first, second):
            self.constant(unit, -latch_bias)
            # (set + 1) / 2 x set_gain - (reset + 1) / 2 x reset_gain, with 1 from the bias unit
            self.w_rr[bias, unit] += (set_gain - reset_gain) / 2
            self.w_rr[set_by, unit] += set_gain / 2
            if reset_by is not None:
                self.w_rr[reset_by, unit] -= reset_gain / 2
        return first

    @property
    def genome(self) -> np.ndarray:
        """The weights in the standard layout; W_rr's diagonal, unused by eq. 1, is zero since
        no unit is wired to itself."""
        blocks = (self.w_xr.ravel(), self.w_rr.ravel(), self.w_ry.ravel())
        return validate_genome(np.concatenate(blocks))


def build_circuit(spec: CircuitSpec = CircuitSpec()) -> Circuit:
    """Wire the network of the module docstring."""
    plan = junction_plan(spec.order)
    c = Circuit(spec=spec)
    bias = c.unit("bias")
    c.constant(bias, BIAS_GAIN)

    right, left = sensor_index(-90.0), sensor_index(90.0)
    left_open, right_open = c.unit("left_open"), c.unit("right_open")
    for unit, sensor in ((left_open, left), (right_open, right)):
        c.w_xr[sensor, unit] = -spec.ir_gain
        c.constant(unit, spec.ir_gain * spec.side_open)
    bright_ahead, dark_ahead = c.unit("bright_ahead"), c.unit("dark_ahead")
    for pixel in CENTRE_PIXELS:  # the centre's mean against a threshold
        c.w_xr[pixel, bright_ahead] = spec.camera_gain / len(CENTRE_PIXELS)
        c.w_xr[pixel, dark_ahead] = -spec.camera_gain / len(CENTRE_PIXELS)
    c.constant(bright_ahead, -spec.camera_gain * spec.bright)
    c.constant(dark_ahead, spec.camera_gain * spec.dark)

    bright_junction = c.logic("bright_junction", pos=(left_open, right_open, bright_ahead))
    dark_junction = c.logic("dark_junction", pos=(left_open, right_open, dark_ahead))
    corridor = c.logic("corridor", neg=(left_open, right_open))

    counted = [bias]  # counted[k]: at least k bright junctions passed (counted[0] always on)
    for k in range(1, plan.stages + 1):
        master = c.latch(f"M{k}", bias, c.logic(f"set_M{k}", pos=(bright_junction, counted[-1])))
        counted.append(c.latch(f"C{k}", bias, c.logic(f"set_C{k}", pos=(corridor, master))))
    in_bright = c.latch("in_bright_junction", bias, bright_junction, reset_by=corridor)
    in_dark = c.latch("in_dark_junction", bias, dark_junction, reset_by=corridor)

    c.w_ry[bias] = [spec.speed, spec.speed]
    turns: list[tuple[int, int]] = []
    for count in range(plan.stages + 1):
        # the counter reads exactly `count`: stage count set, the next (if any) not
        not_next = (counted[count + 1],) if count < plan.stages else ()
        pos = (in_bright, counted[count])
        turns.append((c.logic(f"turn_bright_{count}", pos=pos, neg=not_next), plan.bright[count]))
        if count in plan.dark:
            pos = (in_dark, counted[count])
            turns.append((c.logic(f"turn_dark_{count}", pos=pos, neg=not_next), plan.dark[count]))
    for unit, direction in turns:  # (unit + 1) / 2 x turn, the 1 from the bias unit
        wheels = np.array([-spec.turn, spec.turn]) * direction / 2
        c.w_ry[unit] += wheels
        c.w_ry[bias] += wheels

    steer = c.unit("steer")
    for yaw, weight in ((-90.0, 1.0), (-45.0, spec.diagonal), (90.0, -1.0), (45.0, -spec.diagonal)):
        c.w_xr[sensor_index(yaw), steer] = STEER_INPUT_GAIN * weight
    c.w_ry[steer] = np.array([-spec.steer, spec.steer]) / STEER_INPUT_GAIN
    return c
