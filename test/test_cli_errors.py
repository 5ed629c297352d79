"""A user's mistake ends `tmaze` in one line naming cause and fix, exit status 2; a bug in one
line, exit status 1; tracebacks only with --debug. Genome files that are not real numbers get a
clear error, never numpy's words about pickles."""

from __future__ import annotations

import json

import numpy as np
import pytest

import tmaze_cli.cmd_maze
from tmaze_cli.main import EXIT_INTERNAL, EXIT_USER, main
from tmaze_controller.genome import GenomeError, load_genome
from tmaze_sim.errors import UserError

EVOLVE = ["evolve", "--preset", "smoke", "--generations", "1"]


def one_line_error(capsys, *fragments: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    last = err[-1]
    assert "Traceback" not in "\n".join(err)
    assert last.startswith("tmaze ") and ": error: " in last, last
    for fragment in fragments:
        assert fragment in last, last
    return last


def test_evolve_into_a_file(tmp_path, capsys):
    out = tmp_path / "a_file"
    out.write_text("")
    assert main([*EVOLVE, "--out", str(out)]) == EXIT_USER
    one_line_error(capsys, "not a directory")


def test_a_stage_into_a_directory_that_cannot_be_created(tmp_path, capsys):
    (tmp_path / "a_file").write_text("")
    genome = tmp_path / "g.npy"
    np.save(genome, np.zeros(7150))
    argv = ["demo", "--genome", str(genome), "--trials", "1", "--steps", "5", "--quiet"]
    assert main([*argv, "--out", str(tmp_path / "a_file" / "demo")]) == EXIT_USER
    one_line_error(capsys, "a_file", "choose another path")


def test_resume_with_a_different_configuration_and_a_corrupt_checkpoint(tmp_path, capsys):
    out = str(tmp_path / "evo")
    assert main([*EVOLVE, "--out", out]) == 0
    capsys.readouterr()
    assert main([*EVOLVE, "--out", out, "--resume", "--seed", "5"]) == EXIT_USER
    one_line_error(capsys, "different configuration", "seed: 0 -> 5")
    run_dir = tmp_path / "evo" / "run_0"
    for name in ("checkpoint.json", "checkpoint.prev.json"):
        if (run_dir / name).exists():
            (run_dir / name).write_text("{broken")
    assert main([*EVOLVE, "--out", out, "--resume"]) == EXIT_USER
    one_line_error(capsys, "corrupt checkpoint", "start this run afresh")


def test_a_bug_is_one_line_with_exit_1_and_a_traceback_only_with_debug(monkeypatch, capsys):
    def broken(args):
        raise TypeError("unsupported operand")

    monkeypatch.setattr(tmaze_cli.cmd_maze, "run", broken)
    assert main(["maze"]) == EXIT_INTERNAL
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error: TypeError" in err and "--debug" in err
    with pytest.raises(TypeError):
        main(["--debug", "maze"])


@pytest.mark.parametrize(
    ("error", "status", "words"),
    [
        (
            ValueError("shapes differ"),
            EXIT_INTERNAL,
            "internal error: ValueError",
        ),
        (UserError("--steps must be at least 1, got 0"), EXIT_USER, "error: --steps must be"),
    ],
    ids=["value-error-is-a-bug", "user-error"],
)
def test_a_bare_value_error_is_a_bug_and_a_user_error_is_the_users(
    monkeypatch, capsys, error, status, words
):
    def failing(args):
        raise error

    monkeypatch.setattr(tmaze_cli.cmd_maze, "run", failing)
    assert main(["maze"]) == status
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"tmaze maze: {words}" in err
    assert ("--debug" in err) == (status == EXIT_INTERNAL)


def test_the_exit_statuses_are_documented(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for fragment in ("exit status:", "0 done", "1 internal error", "2 user error", "130"):
        assert fragment in text


@pytest.mark.parametrize(
    "write, message",
    [
        (lambda p: np.save(p, np.ones(7150, complex)), "not a real-valued genome"),
        (lambda p: np.save(p, np.array(["0.1"] * 7150)), "not a real-valued genome"),
        (lambda p: p.write_text("0.1 " * 7150), "not a .npy file"),
        (lambda p: p.write_bytes(json.dumps([0.1] * 7150).encode()), "not a .npy file"),
    ],
)
def test_genome_files_that_are_not_real_numbers(tmp_path, capsys, write, message):
    path = tmp_path / "genome.npy"
    write(path)
    with pytest.raises(GenomeError, match=message) as info:
        load_genome(path)
    assert "pickle" not in str(info.value)
    assert main(["trial", "--genome", str(path), "--steps", "5"]) == EXIT_USER
    assert "pickle" not in one_line_error(capsys, message)


def test_a_complex_genome_given_as_values_is_refused():
    from tmaze_controller.genome import validate_genome

    with pytest.raises(GenomeError, match="complex"):
        validate_genome(np.ones(7150, complex))
