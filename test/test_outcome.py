"""TrialOutcome, the typed per-trial contract, and its wire form (docs/design.md §5)."""

import json
import pickle
from dataclasses import FrozenInstanceError, replace

import numpy as np
import pytest

from tmaze_sim.batch import BatchSimulator
from tmaze_sim.oracle import OraclePolicy
from tmaze_sim.outcome import FIELDS, TrialOutcome
from tmaze_sim.rollout import run_trials

OUTCOME = TrialOutcome(
    seed=3,
    fitness=2.0 + 1 / 3 - 0.2,
    rewards=2,
    repeats=1,
    reward_visits=3,
    routes_completed=1,
    steps=1200,
    reward_sequence=[1, 4, 1],
    reflex_active_fraction=0.25,
)


def test_to_dict_has_the_wire_keys_in_order():
    assert list(OUTCOME.to_dict()) == [
        "seed",
        "fitness",
        "rewards",
        "repeats",
        "reward_visits",
        "routes_completed",
        "steps",
        "reward_sequence",
        "reflex_active_fraction",
    ]
    assert tuple(OUTCOME.to_dict()) == FIELDS


def test_unknown_optional_fields_are_left_out_and_read_back_as_none():
    ros = replace(OUTCOME, reflex_active_fraction=None)
    assert "reflex_active_fraction" not in ros.to_dict()
    assert "seed" not in replace(OUTCOME, seed=None).to_dict()
    for o in (OUTCOME, ros, replace(OUTCOME, seed=None)):
        assert TrialOutcome.from_dict(json.loads(json.dumps(o.to_dict()))) == o


def test_end_event_is_the_episode_end_message():
    text = json.dumps(OUTCOME.end_event())
    assert text.startswith('{"event": "episode_end", "step": 1200, "seed": 3, "fitness": ')
    event = json.loads(text)
    assert TrialOutcome.from_dict(event) == OUTCOME  # the event's own keys are ignored


def test_outcomes_are_frozen_and_travel_by_pickle():
    with pytest.raises(FrozenInstanceError):
        OUTCOME.steps = 1  # type: ignore[misc]  # the point: assignment must fail
    assert pickle.loads(pickle.dumps(OUTCOME)) == OUTCOME  # Ray ships outcomes so


def test_rollout_outcomes_are_plain_python_values():
    sim = BatchSimulator(1, max_steps=300, nthread=1)
    (out,) = run_trials(sim, OraclePolicy([[2]]), np.array([3]))
    assert isinstance(out, TrialOutcome) and out.seed == 3 and out.steps == 300
    d = out.to_dict()
    assert {type(d[k]) for k in ("seed", "rewards", "repeats", "steps")} == {int}
    assert type(d["fitness"]) is float and d["reward_sequence"] == [2]
    assert "reflex_active_fraction" not in d  # the bare oracle counts no reflex steps
