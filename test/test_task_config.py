"""The task's free choices (tmaze_sim.task_config) and `tmaze sweep` over them."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest
from timeouts import scaled

from tmaze_analysis.baselines import perfect_memory_arms, run_oracle
from tmaze_analysis.reactive import constant_drive
from tmaze_cli.main import EXIT_USER, main
from tmaze_controller.avoidance import avoidance_wheel_speeds, task_reflex_tables
from tmaze_evolver.config import PRESETS, migrate_config
from tmaze_sim.batch import BatchSimulator
from tmaze_sim.errors import UserError
from tmaze_sim.task import Phase, paper_doors, time_bonus
from tmaze_sim.task_config import (
    KNOBS,
    TASK_PRESETS,
    TaskConfig,
    parse_settings,
    task_config_from_dict,
    task_with_settings,
)
from tmaze_study.study import study_for
from tmaze_study.sweep import Sweep, parse_grid, run_sweep

PAPER_TASK = TaskConfig()


@pytest.mark.parametrize(
    "bad",
    [
        {"door_set": "some"},
        {"home_rule": "teleport"},
        {"reflex_onset_clearance": 0.0},
        {"reflex_drive_gain": -1.0},
        {"pixel_noise": float("nan")},
        {"home_heading_deg": 120.0},
        {"home_jitter": 0.5},
        {"repeat_penalty": -0.1},
        {"repeat_penalty": float("inf")},
    ],
)
def test_bad_knobs_are_refused_with_their_name(bad):
    name = next(iter(bad))
    with pytest.raises(ValueError, match=name):
        TaskConfig(**bad)


def test_stored_tasks_read_back_and_old_files_read_as_the_default():
    task = TaskConfig(door_set="paper", home_rule="redraw")
    assert task_config_from_dict(json.loads(json.dumps(task.to_dict()))) == task
    assert task_config_from_dict(None) == PAPER_TASK
    with pytest.raises(ValueError, match="unknown fields"):
        task_config_from_dict({"doors": "paper"})
    old = PRESETS["paper"].to_dict()
    del old["task"]
    assert migrate_config(old)["task"] == PAPER_TASK.to_dict()
    # a task stored before a knob was added reads that knob's default, the value it had then
    older = PRESETS["paper"].to_dict()
    del older["task"]["repeat_penalty"]
    assert migrate_config(older)["task"] == PAPER_TASK.to_dict()
    assert task_config_from_dict(older["task"]) == PAPER_TASK
    assert PRESETS["paper"].task == PAPER_TASK
    assert task.changed() == {"door_set": "paper", "home_rule": "redraw"}


def test_the_default_noise_is_the_sensor_models():
    from tmaze_sim.sensing import ACCEL_NOISE, PIXEL_NOISE

    assert (PAPER_TASK.accel_noise, PAPER_TASK.pixel_noise) == (ACCEL_NOISE, PIXEL_NOISE)


def test_the_paper_door_set_keeps_only_the_doors_the_paper_names():
    doors = paper_doors(BatchSimulator(1).maze)
    assert "T1_W" in doors and "T3_1_E" in doors
    assert not any(d.startswith(("H_", "C8_")) or d.endswith("_S") for d in doors)
    sim = BatchSimulator(2, max_steps=400, task=TaskConfig(door_set="paper"))
    sim.reset(np.array([0, 1]))
    closed = np.array(sim.logic.names)[sim.task.door_closed[0]]
    assert closed.size == 0  # the home doors are not the paper's: open at the start
    for _ in range(50):
        sim.step(np.full((2, 2), 4.0))
    never = sim.logic.never_closed
    assert not sim.task.door_closed[:, never].any()


def test_a_robot_redrawn_at_home_arrives_at_rest_facing_north():
    seeds = np.array([3])
    task = TaskConfig(home_rule="redraw", home_heading_deg=20.0, home_jitter=0.004)
    sim = BatchSimulator(1, max_steps=2600, task=task)
    out = run_oracle({"p": [perfect_memory_arms(3)]}, seeds, 2600, task=task)["p"][0]
    assert out.rewards == 4 and out.fitness == 5.0  # the oracle still solves it
    pose = sim.home_pose(seeds, np.array([700]))[0]
    home = np.array(sim.maze.spec.home)
    assert np.abs(pose[:2] - home).max() <= 0.004 and abs(pose[2] - np.pi / 2) <= np.deg2rad(20)
    assert not np.array_equal(pose, sim.home_pose(seeds, np.array([701]))[0])
    assert Phase.HOME == 0  # the rule keys on the task's home phase


def test_reflex_knobs_change_the_reflex_and_the_default_is_the_reflex():
    p = np.full((1, 8), 0.0)
    p[0, 0] = 0.4  # a wall a few millimetres ahead of ps0
    default = avoidance_wheel_speeds(p)
    assert np.array_equal(default, avoidance_wheel_speeds(p, task_reflex_tables(PAPER_TASK)))
    late = avoidance_wheel_speeds(p, task_reflex_tables(TaskConfig(reflex_onset_clearance=0.001)))
    assert np.abs(late).sum() < np.abs(default).sum()


def test_the_time_term():
    assert time_bonus(np.array([0, 2500, 5000]), 5000, 0.5).tolist() == [0.5, 0.25, 0.0]
    seeds = np.array([1])
    task = TaskConfig(fitness_time_weight=0.5)
    plain = run_oracle({"p": [perfect_memory_arms(1)]}, seeds, 5000)["p"][0]
    timed = run_oracle({"p": [perfect_memory_arms(1)]}, seeds, 5000, task=task)["p"][0]
    assert timed.fitness == pytest.approx(plain.fitness + 0.5 * (1 - plain.steps / 5000))


def test_the_repeat_penalty():
    """The default is paper eq. 3's 0.2, and another penalty changes a trial's fitness by the
    difference per repeat and nothing else (a route that enters arm 1 twice)."""
    assert PAPER_TASK.repeat_penalty == 0.2
    seeds, route = np.array([1]), [[1, 1, 2]]
    plain = run_oracle({"p": route}, seeds, 5000)["p"][0]
    harsh = run_oracle({"p": route}, seeds, 5000, task=TaskConfig(repeat_penalty=1.0))["p"][0]
    assert plain.repeats == 1 and plain.reward_visits == 3
    eq3 = plain.rewards + plain.routes_completed / plain.reward_visits - 0.2 * plain.repeats
    assert plain.fitness == eq3
    assert harsh.fitness == pytest.approx(plain.fitness - 0.8 * plain.repeats)
    assert replace(harsh, fitness=plain.fitness) == plain


def test_the_default_task_is_bit_for_bit_the_task_without_knobs():
    seeds = np.array([0, 1])
    a = constant_drive(np.full(2, 4.0), seeds, 300)
    b = constant_drive(np.full(2, 4.0), seeds, 300, task=replace(PAPER_TASK))
    assert a.outcomes == b.outcomes and a.events == b.events


# --- --set KNOB=VALUE ----------------------------------------------------------------------------


def test_settings_parse_by_the_knobs_type():
    assert parse_settings(["repeat_penalty=1", "door_set=paper"]) == {
        "repeat_penalty": 1.0,
        "door_set": "paper",
    }
    assert isinstance(parse_settings(["repeat_penalty=1"])["repeat_penalty"], float)
    assert set(KNOBS) == {f.name for f in fields(TaskConfig)}
    memory = task_with_settings(TASK_PRESETS["memory"], ["repeat_penalty=1.0"])
    assert memory == replace(TASK_PRESETS["memory"], repeat_penalty=1.0)
    assert task_with_settings(PAPER_TASK, []) == PAPER_TASK


@pytest.mark.parametrize(
    ("items", "message"),
    [
        (["repeat_penalt=1.0"], "--set repeat_penalt: no such task knob; the knobs are "),
        (["repeat_penalty=much"], "--set repeat_penalty=much: 'much' is not a number"),
        (["repeat_penalty"], "--set 'repeat_penalty': expected KNOB=VALUE"),
        (["repeat_penalty="], "--set 'repeat_penalty=': expected KNOB=VALUE"),
        (["repeat_penalty=1", "repeat_penalty=2"], "--set repeat_penalty given twice"),
        (["repeat_penalty=-1"], "--set: task.repeat_penalty must be >= 0, got -1.0"),
        (["door_set=some"], "--set: task.door_set must be one of full, paper"),
    ],
)
def test_bad_settings_are_refused_in_one_line(items, message):
    with pytest.raises(UserError, match="^" + re.escape(message)) as info:
        task_with_settings(PAPER_TASK, items)
    assert "\n" not in str(info.value)
    if "no such task knob" in message:
        assert str(info.value).endswith(", ".join(KNOBS))


def test_evolve_records_the_set_task_and_refuses_a_bad_knob(tmp_path: Path, capsys):
    argv = ["evolve", "--preset", "smoke", "--generations", "1", "--task", "memory"]
    out = tmp_path / "evo"
    sets = ["--set", "repeat_penalty=1.0", "--set", "door_set=paper"]
    assert main([*argv, *sets, "--out", str(out)]) == 0
    task = json.loads((out / "run_0" / "config.json").read_text())["task"]
    want = replace(TASK_PRESETS["memory"], repeat_penalty=1.0, door_set="paper")
    assert task == want.to_dict()
    capsys.readouterr()
    for bad, fragment in (("nope=1", "repeat_penalty"), ("repeat_penalty=x", "not a number")):
        assert main([*argv, "--set", bad, "--out", str(tmp_path / "bad")]) == EXIT_USER
        err = capsys.readouterr().err.strip().splitlines()
        assert (
            len(err) == 1
            and err[0].startswith("tmaze evolve: error: --set ")
            and fragment in err[0]
        )
    assert not (tmp_path / "bad").exists()


def test_a_study_takes_the_set_task_and_bundled_agents_refuse_another():
    study = study_for("smoke", task="memory", settings=["repeat_penalty=1.0"])
    assert study.evolution.task == replace(TASK_PRESETS["memory"], repeat_penalty=1.0)
    assert study.to_dict()["evolution"]["task"]["repeat_penalty"] == 1.0  # study.json's
    agents = str(Path(__file__).resolve().parents[1] / "config" / "agents" / "memory")
    assert study_for("smoke", agents=agents).evolution.task == TASK_PRESETS["memory"]
    with pytest.raises(UserError, match="evolved in the task"):
        study_for("smoke", agents=agents, settings=["repeat_penalty=1.0"])


# --- tmaze sweep ----------------------------------------------------------------------------------


def test_grid_options_parse_to_typed_values():
    assert parse_grid(["door_set=full,paper", "reflex_onset_clearance=0.006,0.003"]) == {
        "door_set": ["full", "paper"],
        "reflex_onset_clearance": [0.006, 0.003],
    }
    for bad in (["doors=paper"], ["door_set"], ["reflex_onset_clearance=a"]):
        with pytest.raises(ValueError, match="--grid"):
            parse_grid(bad)
    with pytest.raises(ValueError, match="door_set"):
        Sweep({"door_set": ["nowhere"]})
    with pytest.raises(ValueError, match="--grid door_set: set by --set too"):
        Sweep({"door_set": ["full"]}, task=TaskConfig(door_set="paper"))


def test_one_trial_a_cell_is_refused_in_one_line(tmp_path: Path):
    """A control's 95 % interval needs two trials: one gave NaN, and the table's strict JSON then
    ended the command with an internal error."""
    tmaze = [sys.executable, "-m", "tmaze_cli.main", "sweep", "--trials", "1", "--quiet"]
    done = subprocess.run(
        [*tmaze, "--preset", "smoke", "--out", str(tmp_path / "s")], capture_output=True, text=True
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == "tmaze sweep: error: --trials must be between 2 and 1000, got 1"
    assert not (tmp_path / "s").exists()


def tiny_sweep() -> Sweep:
    return Sweep({"door_set": ["full", "paper"]}, seeds=(0,), trials=2, preset="smoke")


def test_a_sweep_resumes_to_the_same_table(tmp_path: Path):
    whole = run_sweep(tiny_sweep(), tmp_path / "whole", progress=False)
    assert [r["knobs"] for r in whole] == [{"door_set": "full"}, {"door_set": "paper"}]
    assert {"table.csv", "table.json", "memory_worth.png"} <= {
        p.name for p in (tmp_path / "whole").iterdir()
    }
    part = tmp_path / "part"
    run_sweep(tiny_sweep(), part, progress=False)
    (part / "cells" / "door_set=paper_seed=0.json").unlink()  # as if killed before that cell
    assert run_sweep(tiny_sweep(), part, progress=False) == whole
    with pytest.raises(ValueError, match="different sweep"):
        run_sweep(replace(tiny_sweep(), trials=3), part, progress=False)
    harsh = replace(tiny_sweep(), task=TaskConfig(repeat_penalty=1.0))
    with pytest.raises(ValueError, match="different sweep"):
        run_sweep(harsh, part, progress=False)
    # a sweep.json from before the base task was recorded is the default task's
    definition = json.loads((part / "sweep.json").read_text())
    del definition["task"]
    (part / "sweep.json").write_text(json.dumps(definition))
    assert run_sweep(tiny_sweep(), part, progress=False) == whole


def test_an_evolving_sweep_cell_has_its_agent_twin_and_paired_test(tmp_path: Path):
    base = TaskConfig(repeat_penalty=1.0)  # --set: every cell's, the grid's knobs on top
    sweep = Sweep({"door_set": ["paper"]}, (0,), 2, "smoke", evolve=True, task=base)
    (row,) = run_sweep(sweep, tmp_path, progress=False)
    assert row["agent"] is not None and row["state_reset"] is not None
    assert 0 < row["p_paired"] <= 1
    cell = json.loads((tmp_path / "cells" / "door_set=paper_seed=0.json").read_text())
    assert cell["evolved"]["paired"]["n_pairs"] == 2
    config = json.loads(
        (
            tmp_path / "cells" / "door_set=paper_seed=0" / "evolution" / "run_0" / "config.json"
        ).read_text()
    )
    assert config["task"]["door_set"] == "paper"  # evolved in the cell's task
    assert config["task"]["repeat_penalty"] == 1.0 == cell["task"]["repeat_penalty"]
    assert "agent" in (tmp_path / "table.md").read_text()


@pytest.mark.slow
def test_tmaze_sweep_killed_then_rerun_gives_the_same_table(tmp_path: Path):
    argv = ["--grid", "door_set=full,paper", "--trials", "2", "--preset", "smoke", "--quiet"]
    whole, part = tmp_path / "whole", tmp_path / "part"
    tmaze = [sys.executable, "-m", "tmaze_cli.main", "sweep", *argv]
    subprocess.run([*tmaze, "--out", str(whole)], check=True, timeout=scaled(600))
    proc = subprocess.Popen([*tmaze, "--out", str(part)])
    deadline = time.monotonic() + scaled(600)
    while not list((part / "cells").glob("*.json")) and proc.poll() is None:
        assert time.monotonic() < deadline, "no cell written"
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=scaled(60))
    assert not (part / "table.json").exists() or proc.returncode == 0
    subprocess.run([*tmaze, "--out", str(part)], check=True, timeout=scaled(600))
    assert json.loads((part / "table.json").read_text()) == json.loads(
        (whole / "table.json").read_text()
    )


@pytest.mark.slow
def test_the_memory_task_is_one_a_robot_without_memory_cannot_do_well():
    """docs/task-calibration.md's variant, at full size on the demo seeds 0-19: perfect memory
    scores 5.00, a memoryless chooser at the oracle's pace at most 4.0, the blind robot at its
    best constant speed at most 2.0."""
    from tmaze_analysis.baselines import UNIFORM, memoryless_arms
    from tmaze_analysis.reactive import blind_drive
    from tmaze_sim.oracle import max_laps
    from tmaze_sim.task_config import TIMEOUT_STEPS

    task, seeds = TASK_PRESETS["memory"], np.arange(20)
    out = run_oracle(
        {
            "perfect": [perfect_memory_arms(int(s)) for s in seeds],
            "memoryless": [
                memoryless_arms(int(s), UNIFORM, max_laps(TIMEOUT_STEPS)) for s in seeds
            ],
        },
        seeds,
        TIMEOUT_STEPS,
        task=task,
    )
    assert np.mean([o.fitness for o in out["perfect"]]) == 5.0
    assert np.mean([o.fitness for o in out["memoryless"]]) <= 4.0
    _, _, blind = blind_drive(seeds, TIMEOUT_STEPS, task=task)
    assert np.mean([o.fitness for o in blind.outcomes]) <= 2.0
