"""What determines an evolution, composed: the run's budget around one `GAConfig`
(docs/design.md §7).

- `EvolutionConfig` holds the run's own numbers (runs, generations, trials, steps, seed, the
  agent's validation) and a `GAConfig`, the genetic algorithm's: each field is written once.
- `PRESETS`: smoke, quick and paper.
- `OVERRIDES`: the one table of numbers a user may set on top of a preset. `tmaze evolve` makes
  its flags from it, `evolver_node` its integer parameters, `tmaze reproduce` its flags for the
  study; `evolution_config` applies them, so each name means the same everywhere.
- `BACKENDS`: one name per evaluation back-end, whichever entry point is given it.
- `migrate_config`: the stored form of a configuration (config.json, a checkpoint's "config",
  study.json's "evolution") read from the form of any earlier version.

Stored form (`EvolutionConfig.to_dict`): the run's fields at the top level and the GA's under
"ga". Files written in the older flat form hold the GA's fields,
less genome_length, at the top level beside the run's; `migrate_config` moves them under "ga".
"""

from __future__ import annotations

import argparse
from collections.abc import Collection, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from tmaze_controller.genome import GENOME_LENGTH
from tmaze_evolver.ga import GAConfig
from tmaze_evolver.strategy import (
    DEFAULT_STRATEGY,
    settings_class,
    strategy_entry,
    strategy_settings,
)
from tmaze_sim.errors import UserError
from tmaze_sim.task_config import TIMEOUT_STEPS, TaskConfig, parse_settings


@dataclass(frozen=True)
class EvolutionConfig:
    """Everything that determines an evolution; the defaults are the paper's (docs/design.md §7).

    The agent of a run is the best of validation_trials fresh seeds among each of the last
    validation_candidates generations' best genomes (tmaze_evolver.validation).
    """

    runs: int = 5
    generations: int = 200
    trials: int = 5
    max_steps: int = TIMEOUT_STEPS
    seed: int = 0
    validation_candidates: int = 10
    validation_trials: int = 20
    ga: GAConfig = field(default_factory=GAConfig)  # for controller genomes (§6.3)
    task: TaskConfig = field(default_factory=TaskConfig)  # the task's free choices (§5.2)
    # A genome the first population is bred from (--init-from), as given, and its file's
    # SHA-256, so a resumed run cannot start from another; None: the GA's random start.
    init_from: str | None = None
    init_sha256: str | None = None
    # The search strategy (tmaze_evolver.strategy.STRATEGIES) and, for any but the GA, whose
    # settings are `ga`'s, its settings, every one recorded (defaults filled in).
    strategy: str = DEFAULT_STRATEGY
    strategy_settings: Mapping[str, Any] = field(default_factory=dict)
    # Two-stage evaluation: after the generation's trials, its reevaluate_top best genomes play
    # reevaluate_trials more (fresh seeds) before the strategy ranks them; 0, 0: one stage.
    reevaluate_top: int = 0
    reevaluate_trials: int = 0

    def __post_init__(self) -> None:
        for name in (
            "runs",
            "generations",
            "trials",
            "max_steps",
            "validation_candidates",
            "validation_trials",
        ):
            if getattr(self, name) < 1:
                raise UserError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.seed < 0:
            raise UserError(f"seed must be >= 0, got {self.seed}")
        if (self.reevaluate_top == 0) != (self.reevaluate_trials == 0) or min(
            self.reevaluate_top, self.reevaluate_trials
        ) < 0:
            raise UserError(
                "reevaluate_top and reevaluate_trials go together: both 0 (one stage) or both "
                f">= 1, got {self.reevaluate_top} and {self.reevaluate_trials}"
            )
        if self.reevaluate_top > self.ga.population:
            raise UserError(
                f"reevaluate_top {self.reevaluate_top} exceeds the population {self.ga.population}"
            )
        if not isinstance(self.ga, GAConfig):
            raise TypeError(f"ga must be a GAConfig, got {type(self.ga).__name__}")
        if not isinstance(self.task, TaskConfig):
            raise TypeError(f"task must be a TaskConfig, got {type(self.task).__name__}")
        if (self.init_from is None) != (self.init_sha256 is None):
            raise UserError("init_from and init_sha256 go together (tmaze_evolver.config)")
        strategy_entry(self.strategy)  # a UserError naming the strategies for an unknown one
        if self.strategy == DEFAULT_STRATEGY:
            if self.strategy_settings:
                raise UserError("the GA's settings are the ga section's fields, not settings")
        else:
            filled = strategy_settings(self.strategy, self.strategy_settings)
            object.__setattr__(self, "strategy_settings", filled)  # frozen: set once, here
        if self.ga.genome_length != GENOME_LENGTH:
            raise UserError(
                f"ga.genome_length must be the controller genome's {GENOME_LENGTH}, "
                f"got {self.ga.genome_length}"
            )

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form: the run's fields, then the GA's under "ga"."""
        return asdict(self)

    @property
    def trials_per_generation(self) -> int:
        """Trial evaluations of one generation: every genome's, then the second stage's."""
        return self.ga.population * self.trials + self.reevaluate_top * self.reevaluate_trials

    @property
    def max_control_steps(self) -> int:
        """Upper bound on robot control steps: runs x generations x trials x steps."""
        return self.runs * self.generations * self.trials_per_generation * self.max_steps


# A generation costs population x trials x max_steps control steps at most (trials that finish
# all four rewards end early, which early in evolution is rare, so the bound is close).
PRESETS: dict[str, EvolutionConfig] = {
    # 1 x 2 x 6 x 2 x 100 = 2,400 steps: plumbing check, well under a second of simulation.
    "smoke": EvolutionConfig(
        runs=1,
        generations=2,
        trials=2,
        max_steps=100,
        validation_candidates=2,
        validation_trials=2,
        ga=GAConfig(population=6),
    ),
    # 1 x 30 x 30 x 3 x 5000 = 13.5 M steps at most. The paper's 5000-step trials (a perfect
    # four-lap trial takes about 2350 steps, so memory can pay), at 30 % of its generations and
    # 60 % of its population: a first look at learning in about 10 minutes on 2 cores, not the
    # paper's result (docs/usage.md).
    "quick": EvolutionConfig(
        runs=1, generations=30, trials=3, max_steps=TIMEOUT_STEPS, ga=GAConfig(population=30)
    ),
    # 5 x 200 x 50 x 5 x 5000 = 1.25 G steps at most: under 13 h at 27,000 steps/s (one run of
    # config/agents/paper took 93 min).
    "paper": EvolutionConfig(),
}


# --- overrides ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Override:
    """A number a user may set on top of a preset, under one name in every entry point.

    name: the ROS parameter of evolver_node and the key evolution_config takes; flag: the option
    of the command line; path: where the value lives in EvolutionConfig (and its stored form);
    minimum, maximum: the values a ROS parameter accepts (EvolutionConfig checks the rest)."""

    name: str
    flag: str
    path: tuple[str, ...]
    help: str
    minimum: int = 1
    maximum: int = 2**31 - 1


OVERRIDES: tuple[Override, ...] = (
    Override("runs", "--runs", ("runs",), "independent runs"),
    Override("generations", "--generations", ("generations",), "generations per run"),
    Override("population", "--population", ("ga", "population"), "genomes per generation"),
    Override("trials", "--trials", ("trials",), "trials per genome"),
    Override("max_steps", "--steps", ("max_steps",), "control steps per trial at most"),
    Override(
        "seed",
        "--seed",
        ("seed",),
        "base seed (each run's seed derives from it)",
        minimum=0,
        maximum=2**63 - 1,
    ),
    Override(
        "reevaluate_top",
        "--reevaluate-top",
        ("reevaluate_top",),
        "two-stage evaluation: the best N genomes of each generation play more trials "
        "(with --reevaluate-trials; 0: one stage)",
        minimum=0,
    ),
    Override(
        "reevaluate_trials",
        "--reevaluate-trials",
        ("reevaluate_trials",),
        "the second stage's trials per leader (fresh seeds; 0: one stage)",
        minimum=0,
    ),
)
_BY_NAME = {o.name: o for o in OVERRIDES}


def override(name: str) -> Override:
    """The table's entry called name; ValueError naming the valid ones."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise UserError(f"no override {name!r}; the overrides are {', '.join(_BY_NAME)}") from None


def evolution_config(
    preset: str | EvolutionConfig, overrides: Mapping[str, int | None] | None = None
) -> EvolutionConfig:
    """A preset (by name, or a configuration) with every override that is not None applied;
    ValueError for an unknown preset, an unknown override or a bad value."""
    if isinstance(preset, str):
        if preset not in PRESETS:
            raise UserError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
        preset = PRESETS[preset]
    run: dict[str, Any] = {}
    ga: dict[str, int] = {}
    for name, value in (overrides or {}).items():
        if value is None:
            continue
        path = override(name).path
        (ga if path[0] == "ga" else run)[path[-1]] = int(value)
    return replace(preset, ga=replace(preset.ga, **ga) if ga else preset.ga, **run)


def override_value(config: EvolutionConfig | Mapping[str, Any], name: str) -> Any:
    """The value the override called name sets, read from a configuration or its stored form
    (current form: see migrate_config); None where a stored form lacks it."""
    value: Any = config
    for key in override(name).path:
        value = value.get(key) if isinstance(value, Mapping) else getattr(value, key)
        if value is None:
            return None
    return value


def add_override_arguments(
    parser: argparse.ArgumentParser, names: Collection[str] | None = None
) -> None:
    """The table's command-line options (all, or those named), each stored under its name."""
    for o in OVERRIDES:
        if names is None or o.name in names:
            metavar = o.flag.lstrip("-").upper().replace("-", "_")
            parser.add_argument(o.flag, dest=o.name, metavar=metavar, type=int, help=o.help)


def overrides_given(args: argparse.Namespace) -> dict[str, int | None]:
    """The values of the table's options that args holds (None where not given)."""
    return {o.name: getattr(args, o.name) for o in OVERRIDES if hasattr(args, o.name)}


# --- strategies --------------------------------------------------------------------------------

# The GA section's fields every strategy uses; --strategy-set sets the GA's others.
SHARED_GA_FIELDS = ("population", "genome_length")


def strategy_knobs(name: str) -> dict[str, str]:
    """The settings `--strategy-set` takes for a strategy, with their types' names."""
    if name == DEFAULT_STRATEGY:
        return {f.name: str(f.type) for f in fields(GAConfig) if f.name not in SHARED_GA_FIELDS}
    return {f.name: str(f.type) for f in fields(settings_class(name))}


def with_strategy(
    config: EvolutionConfig,
    name: str | None,
    items: Sequence[str] = (),
    option: str = "--strategy-set",
) -> EvolutionConfig:
    """config run by the strategy `name` (None: the one it names) with the `KEY=VALUE` items
    applied to its settings (the GA's: the ga section's own fields); a UserError, beginning with
    `option`, for an unknown strategy, setting or value."""
    name = config.strategy if name is None else name
    strategy_entry(name)  # a UserError naming the strategies for an unknown one
    given: dict[str, Any] = parse_settings(  # each value of its setting's type
        items, option, strategy_knobs(name), kind=f"setting of {name}"
    )
    try:
        if name == DEFAULT_STRATEGY:
            return replace(
                config, strategy=name, strategy_settings={}, ga=replace(config.ga, **given)
            )
        kept = config.strategy_settings if name == config.strategy else {}
        return replace(config, strategy=name, strategy_settings={**kept, **given})
    except UserError as exc:
        raise UserError(f"{option}: {exc}") from None


# --- back-ends ---------------------------------------------------------------------------------

# One name per evaluation back-end (docs/design.md §2.3); each entry point accepts some of them.
BACKENDS: dict[str, str] = {
    "fast": "the fast evaluator in this process (tmaze_evolver.fast), all cores",
    "ray": "chunks of each generation on Ray workers (tmaze_evolver.ray_backend)",
    "ros": "each trial an episode of the running tmaze_sim and tmaze_controller nodes "
    "(tmaze_ros.ros_backend)",
}


def backend_name(name: str, accepted: Collection[str]) -> str:
    """The back-end's name; a UserError if it is none of accepted."""
    if name not in accepted:
        raise UserError(f"backend must be one of {', '.join(accepted)}, got {name!r}")
    return name


# --- stored forms ------------------------------------------------------------------------------

# The GA fields the flat form (before composed configuration) held at its top level.
_FLAT_GA_KEYS = tuple(f.name for f in fields(GAConfig) if f.name != "genome_length")


def migrate_config(document: Mapping[str, Any]) -> dict[str, Any]:
    """A stored configuration in the current form (a copy; other keys, such as a run's run_index
    and run_seed, kept). A flat one, from before composed configuration, has its GA fields moved
    under "ga" with the controller's genome length, which it did not record; one from before the
    task's choices were recorded gets the default task, the only one there was, and a task
    from before a choice was added gets that choice's default, the value it had then."""
    migrated = dict(document)
    task = migrated.get("task", {})  # none, from before the task's choices were recorded
    if isinstance(task, dict):  # anything else is refused where the task is read
        migrated["task"] = {**TaskConfig().to_dict(), **task}
    for name in ("init_from", "init_sha256"):  # from before --init-from: the random start
        migrated.setdefault(name, None)
    migrated.setdefault("strategy", DEFAULT_STRATEGY)  # from before the seam: the paper's GA
    migrated.setdefault("strategy_settings", {})
    for name in ("reevaluate_top", "reevaluate_trials"):  # from before two-stage evaluation
        migrated.setdefault(name, 0)
    if "ga" in migrated or not any(k in migrated for k in _FLAT_GA_KEYS):
        return migrated
    moved = {k: migrated.pop(k) for k in _FLAT_GA_KEYS if k in migrated}
    migrated["ga"] = {
        f.name: GENOME_LENGTH if f.name == "genome_length" else moved[f.name]
        for f in fields(GAConfig)
        if f.name == "genome_length" or f.name in moved
    }
    return migrated
