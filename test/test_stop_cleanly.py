"""Stopping and refusing cleanly: `tmaze replay` bounds decompression as `tmaze analyze` does;
SIGTERM stops analyze, demo, ablate and reproduce as SIGINT does (exit 130, one line), leaving
no file cut short; a full disk under `tmaze analyze` is one line, exit 2, and the earlier report
is kept.

The signals are real: the test process sends SIGTERM to itself at a chosen moment of the command
(a write in progress: a temporary file written, not yet moved into place; a bag half-written),
so the command's own handler meets it where a `kill` from outside could."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tmaze_cli.main import EXIT_INTERRUPTED, EXIT_USER, main

sys.path.insert(0, str(Path(__file__).parent))
from test_file_fuzz import base_bag, mcap_file, string_cdr, zstd_bomb
from timeouts import scaled

REPO = Path(__file__).resolve().parents[1]
PNG_END = b"IEND\xaeB`\x82"


def last_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err)
    return err[-1]


def term_at(monkeypatch: pytest.MonkeyPatch, target: object, name: str, nth: int) -> None:
    """Send SIGTERM to this process on the ``nth`` call of ``target.name`` (after the call has
    done its work: the handler then raises where the command is)."""
    original = getattr(target, name)
    calls = [0]

    def wrapped(*args: object, **kwargs: object) -> object:
        result = original(*args, **kwargs)
        calls[0] += 1
        if calls[0] == nth:
            os.kill(os.getpid(), signal.SIGTERM)
        return result

    monkeypatch.setattr(target, name, wrapped)


def leftovers(out: Path) -> list[str]:
    return sorted(p.name for p in out.rglob("*.tmp"))


def test_replay_refuses_a_bomb_before_anything_inflates_it(tmp_path, capsys):
    events = [("/task/events", "std_msgs/msg/String", string_cdr('{"event": "lap_start"}'))]
    bomb = mcap_file(tmp_path / "bomb.mcap", events, chunk=zstd_bomb(200 * 2**20))
    assert bomb.stat().st_size < 64 * 1024
    started = time.monotonic()
    assert main(["replay", str(bomb), "--wait", "0", "--no-reset"]) == EXIT_USER
    assert time.monotonic() - started < 20
    line = last_line(capsys)
    assert line.startswith("tmaze replay: error: ") and "inflates to more than" in line, line


def test_replay_refuses_what_rosbags_cannot_open_in_one_line(tmp_path, capsys):
    bag = base_bag(tmp_path / "bag")
    (bag / "metadata.yaml").write_text("[1, 2, 3]\n")
    assert main(["replay", str(bag), "--wait", "0", "--no-reset"]) == EXIT_USER
    assert "not a bag rosbags can play" in last_line(capsys)


def test_sigterm_stops_analyze_mid_write_and_leaves_no_file_cut_short(
    tmp_path, capsys, monkeypatch
):
    bag = base_bag(tmp_path / "bag")
    out = tmp_path / "report"
    term_at(monkeypatch, os, "fsync", 1)  # the first figure written to its temporary file
    assert main(["analyze", str(bag), "--quiet", "--out", str(out)]) == EXIT_INTERRUPTED
    assert last_line(capsys) == "tmaze analyze: interrupted by SIGTERM"
    assert leftovers(out) == []
    assert not (out / "results.json").exists()
    for png in out.rglob("*.png"):
        assert png.read_bytes().endswith(PNG_END), png


def test_sigterm_stops_demo_mid_bag_and_removes_the_half_written_one(tmp_path, capsys, monkeypatch):
    from tmaze_analysis.bag import read_bag
    from tmaze_analysis.bag.writer import BagWriter
    from tmaze_controller.genome import save_genome

    genome = save_genome(tmp_path / "g.npy", np.random.default_rng(0).normal(0, 0.1, 7150))
    out = tmp_path / "demo"
    steps = 40
    # trial 0's bag whole, then a signal a few messages into trial 1's
    writers: dict[int, int] = {}
    original = BagWriter.write_many

    def write_many(self: BagWriter, *args: object, **kwargs: object) -> None:
        original(self, *args, **kwargs)
        writers[id(self)] = writers.get(id(self), 0) + 1
        if len(writers) == 2 and writers[id(self)] == 10:
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(BagWriter, "write_many", write_many)
    argv = ["demo", "--genome", str(genome), "--trials", "2", "--steps", str(steps), "--quiet"]
    assert main([*argv, "--out", str(out)]) == EXIT_INTERRUPTED
    assert last_line(capsys) == "tmaze demo: interrupted by SIGTERM"
    bags = sorted(p.name for p in out.iterdir())
    assert bags == ["trial_000"], bags
    for name in bags:
        assert read_bag(out / name)  # whole: readable, with its episode


def test_sigterm_stops_ablate_and_reproduce_with_exit_130(tmp_path, capsys, monkeypatch):
    from tmaze_controller.genome import save_genome

    genome = save_genome(tmp_path / "g.npy", np.random.default_rng(0).normal(0, 0.1, 7150))
    out = tmp_path / "ablation"
    term_at(monkeypatch, os, "fsync", 2)  # the second result file, in its temporary file
    argv = ["ablate", "--genome", str(genome), "--trials", "1", "--steps", "5", "--quiet"]
    assert main([*argv, "--out", str(out)]) == EXIT_INTERRUPTED
    assert last_line(capsys) == "tmaze ablate: interrupted by SIGTERM"
    assert leftovers(out) == []
    assert len(list(out.rglob("*.*"))) == 1  # the first file, whole
    monkeypatch.undo()

    study = tmp_path / "study"
    term_at(monkeypatch, os, "fsync", 1)  # study.json
    argv = [
        "reproduce",
        "--preset",
        "smoke",
        "--quiet",
        "--agents",
        str(REPO / "config/agents/paper"),
    ]
    assert main([*argv, "--out", str(study)]) == EXIT_INTERRUPTED
    assert last_line(capsys) == "tmaze reproduce: interrupted by SIGTERM"
    assert leftovers(study) == [] and not (study / "study.json").exists()


def test_sigterm_from_outside_stops_tmaze_analyze_with_130(tmp_path):
    """The real entry point: a `kill -TERM` while it reads its bags."""
    bags = tmp_path / "bags"
    for k in range(6):
        base_bag(bags / f"trial_{k:03d}", n=2000)
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    tmaze = shutil.which("tmaze", path=str(Path(sys.executable).parent)) or "tmaze"
    out = tmp_path / "report"
    process = subprocess.Popen(
        [tmaze, "analyze", str(bags), "--train", "2", "--out", str(out)],
        env=env,
        stderr=subprocess.PIPE,
    )
    assert process.stderr is not None
    seen = b""
    deadline = time.monotonic() + scaled(120)
    while b"reading bags" not in seen and time.monotonic() < deadline:  # its progress bar
        chunk = os.read(process.stderr.fileno(), 4096)
        if not chunk:
            break
        seen += chunk
    process.send_signal(signal.SIGTERM)
    try:
        rest = seen + process.communicate(timeout=scaled(30))[1]
    finally:
        process.kill()
    text = rest.decode(errors="replace")
    assert process.returncode == EXIT_INTERRUPTED, text[-2000:]
    assert text.strip().splitlines()[-1] == "tmaze analyze: interrupted by SIGTERM"
    assert leftovers(tmp_path) == []


@pytest.fixture
def small_disk(tmp_path):
    """A file system of 3 MiB (tmpfs; needs root, as mount does)."""
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("mounting a small file system needs root")
    disk = tmp_path / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(disk)]).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        yield disk
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def test_a_full_disk_under_analyze_is_one_line_and_loses_nothing(tmp_path, capsys, small_disk):
    bag = base_bag(tmp_path / "bag")
    out = small_disk / "report"
    assert main(["analyze", str(bag), "--quiet", "--out", str(out)]) == 0
    capsys.readouterr()
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert out / "results.json" in before
    filler = small_disk / "filler"
    with filler.open("wb") as f:  # the rest of the disk
        try:
            while True:
                f.write(bytes(64 * 1024))
                f.flush()
        except OSError:
            pass
    assert main(["analyze", str(bag), "--quiet", "--out", str(out)]) == EXIT_USER
    line = last_line(capsys)
    assert line.startswith("tmaze analyze: error: ") and "the disk is full" in line, line
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    json.loads((out / "results.json").read_text())
