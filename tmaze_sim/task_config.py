"""The task's free choices: every choice the paper leaves open that can change what memory is
worth, as one validated, recorded configuration (docs/design.md §5.2).

`TaskConfig()` is the task every bundled agent was evolved in (the `paper` task preset); other
values make variants (`TASK_PRESETS`). It is stored under "task" in every run's config.json,
study.json and results.json; a file written before it existed holds none and reads as the
default (`task_config_from_dict`).

This module imports nothing heavy: the command line's parser reads it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from tmaze_sim.errors import UserError

# The paper's trial timeout, the same in every task: what no knob changes (every preset's and
# command's max_steps default).
TIMEOUT_STEPS = 5000  # control steps (320 s)
DOOR_SETS = ("full", "paper")
HOME_RULES = ("drive_on", "redraw")


@dataclass(frozen=True)
class TaskConfig:
    """The task's free choices, today's values the defaults.

    reflex_onset_clearance, reflex_drive_gain, reflex_turn_gain: the avoidance reflex
    (docs/design.md §6.4): silent beyond this clearance (m), full strength at contact, its drive
    and turn gains (rad/s).
    door_set: "full", every door of docs/design.md §5, or "paper", only the doors the paper
    names: one closing behind the robot at each T-intersection and, past the third, the far side
    of the top corridor.
    home_rule: "drive_on", the robot drives on from where it got home, or "redraw", its pose is
    drawn anew at home each time it gets back (position within home_jitter m of home, heading
    north within home_heading_deg), so that the body cannot carry one lap into the next.
    ir_noise_scale: times the IR noise table; accel_noise (m/s^2), pixel_noise (grey levels).
    repeat_penalty: what paper eq. 3 takes off per repeat (a visit to an arm already visited;
    the paper's 0.2).
    fitness_time_weight: w x (1 - steps / max_steps) added to paper eq. 3 (the paper tried a
    time term and dropped it; 0 leaves eq. 3 as it is).
    """

    reflex_onset_clearance: float = 0.006
    reflex_drive_gain: float = 12.0
    reflex_turn_gain: float = 6.0
    door_set: str = "full"
    home_rule: str = "drive_on"
    home_jitter: float = 0.005
    home_heading_deg: float = 30.0
    ir_noise_scale: float = 1.0
    accel_noise: float = 0.05
    pixel_noise: float = 2.0
    repeat_penalty: float = 0.2
    fitness_time_weight: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "float" and not (
                isinstance(value, int | float)
                and not isinstance(value, bool)
                and math.isfinite(value)
            ):
                raise UserError(f"task.{f.name} must be a finite number, got {value!r}")
        if self.door_set not in DOOR_SETS:
            raise UserError(
                f"task.door_set must be one of {', '.join(DOOR_SETS)}, got {self.door_set!r}"
            )
        if self.home_rule not in HOME_RULES:
            raise UserError(
                f"task.home_rule must be one of {', '.join(HOME_RULES)}, got {self.home_rule!r}"
            )
        if not 0 < self.reflex_onset_clearance <= 0.05:
            raise UserError(
                "task.reflex_onset_clearance must be in (0, 0.05] m, got "
                f"{self.reflex_onset_clearance}"
            )
        for name in ("reflex_drive_gain", "reflex_turn_gain", "ir_noise_scale", "accel_noise",
                     "pixel_noise", "repeat_penalty", "fitness_time_weight",
                     "home_jitter"):  # fmt: skip
            if getattr(self, name) < 0:
                raise UserError(f"task.{name} must be >= 0, got {getattr(self, name)}")
        if self.home_jitter > 0.02:
            raise UserError(f"task.home_jitter must be at most 0.02 m, got {self.home_jitter}")
        if not 0 <= self.home_heading_deg <= 90:
            raise UserError(
                f"task.home_heading_deg must be in [0, 90], got {self.home_heading_deg}"
            )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def changed(self) -> dict[str, Any]:
        """The fields that differ from the default task."""
        default = TaskConfig()
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if getattr(self, f.name) != getattr(default, f.name)
        }


def task_config_from_dict(data: Any) -> TaskConfig:
    """A TaskConfig from its stored form (None: a file from before it existed, the default);
    a ValueError names an unknown or bad field."""
    if data is None:
        return TaskConfig()
    if not isinstance(data, dict):
        raise UserError(f"task must be a JSON object, got {type(data).__name__}")
    known = {f.name for f in fields(TaskConfig)}
    if unknown := sorted(set(data) - known):
        raise UserError(f"task: unknown fields {unknown}")
    return replace(TaskConfig(), **data)


# The named tasks: `paper`, the closest reading of the paper's text that every bundled agent was
# evolved in, and `memory`, the variant in which a robot without memory cannot do well
# (docs/task-calibration.md says how it was chosen).
TASK_PRESETS: dict[str, TaskConfig] = {
    "paper": TaskConfig(),
    # one choice changed: the reflex starts at 2.5 mm instead of 6 mm, the largest onset of the
    # calibration at which the blind robot scores at most 2.0 (0.10; at 3 mm it scores 2.14)
    "memory": TaskConfig(reflex_onset_clearance=0.0025),
}


# Every knob and the type of its values ("float" or "str", as the field is annotated).
KNOBS: dict[str, str] = {f.name: str(f.type) for f in fields(TaskConfig)}


def knob_value(
    option: str, name: str, text: str, knobs: Mapping[str, str] = KNOBS, kind: str = "task knob"
) -> float | int | bool | str:
    """A knob's value from its text, by the knob's type in `knobs` (name -> "float", "int",
    "bool" or "str"); a UserError, beginning with `option`, for an unknown knob (naming the
    knobs) or a value that is not of its type."""
    if name not in knobs:
        plural = "knobs" if kind == "task knob" else "settings"
        raise UserError(f"{option} {name}: no such {kind}; the {plural} are {', '.join(knobs)}")
    try:
        if knobs[name] == "float":
            return float(text)
        if knobs[name] == "int":
            return int(text)
    except ValueError:
        wanted = "an integer" if knobs[name] == "int" else "a number"
        raise UserError(f"{option} {name}={text}: {text!r} is not {wanted}") from None
    if knobs[name] == "bool":
        if text.lower() not in ("true", "false"):
            raise UserError(f"{option} {name}={text}: expected true or false")
        return text.lower() == "true"
    return text


def parse_settings(
    items: Sequence[str],
    option: str = "--set",
    knobs: Mapping[str, str] = KNOBS,
    kind: str = "task knob",
) -> dict[str, float | int | bool | str]:
    """``KNOB=VALUE`` items (the command line's `--set`, the ROS nodes' `task_set`; the same
    form for a strategy's settings, with their `knobs`) -> {knob: value}; a UserError for a
    malformed item, an unknown knob, a bad value or a knob set twice."""
    settings: dict[str, float | int | bool | str] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name or not text:
            raise UserError(f"{option} {item!r}: expected KNOB=VALUE, e.g. repeat_penalty=1.0")
        if name in settings:
            raise UserError(f"{option} {name} given twice")
        settings[name] = knob_value(option, name, text, knobs, kind)
    return settings


def task_preset(name: str, option: str) -> TaskConfig:
    """The task preset named; a UserError beginning with `option` naming the presets."""
    if name not in TASK_PRESETS:
        raise UserError(f"{option} {name!r}: no such task; the tasks are {', '.join(TASK_PRESETS)}")
    return TASK_PRESETS[name]


def task_with_settings(task: TaskConfig, items: Sequence[str], option: str = "--set") -> TaskConfig:
    """`task` with `KNOB=VALUE` items applied on top, checked as every task is; a UserError
    beginning with `option` says what is wrong."""
    settings: dict[str, Any] = parse_settings(items, option)  # each of its knob's type
    try:
        return replace(task, **settings)
    except UserError as exc:
        raise UserError(f"{option}: {exc}") from None
