"""A careless or hostile user's inputs, ROS-free: each refused in one line with exit status 2 and
nothing lost, or read the one way the docs define.

`tmaze bag recover` on a bag still being recorded or on a file that is no bag; stray files in a
trial directory; a bag whose chunk inflates far beyond its size; checkpoints edited by hand or
malformed."""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
import threading
import time
import types
from pathlib import Path

import lz4.frame
import numpy as np
import pytest
import zstandard
from timeouts import scaled

from tmaze_analysis.bag import BagError, BagWriter, read_bag, recover_bag, typestore
from tmaze_cli.main import EXIT_USER, main
from tmaze_contract import topics as tp


def one_line_error(capsys: pytest.CaptureFixture[str], *fragments: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert err, "no error printed"
    assert "Traceback" not in "\n".join(err)
    last = err[-1]
    assert last.startswith("tmaze ") and ": error: " in last, last
    for fragment in fragments:
        assert fragment in last, last
    return last


def snapshot(directory: Path) -> dict[str, bytes]:
    """Every file under ``directory`` (names and bytes), to show nothing was changed."""
    return {
        str(p.relative_to(directory)): p.read_bytes() for p in directory.rglob("*") if p.is_file()
    }


def _event_cdr(text: str) -> bytes:
    return bytes(
        typestore().serialize_cdr(
            typestore().types["std_msgs/msg/String"](data=text), "std_msgs/msg/String"
        )
    )


def _write_events(writer: BagWriter, n: int, start: int = 0) -> None:
    for k in range(start, start + n):
        writer.write(tp.EVENTS_TOPIC, _event_cdr(f'{{"event": "lap_start", "step": {k}}}'), k)


# ------------------------------------------------------------------------------- bag recover


def test_recover_refuses_a_bag_that_is_still_being_recorded(tmp_path, capsys):
    """The writer holds its open file locked: recovering it then would swap the file under it."""
    bag = tmp_path / "live"
    writer = BagWriter(bag, [tp.EVENTS_TOPIC], chunk_size=1024)
    try:
        _write_events(writer, 200)
        writer.flush()  # whole chunks on disk, no summary: what a killed recorder leaves
        before = snapshot(bag)
        with pytest.raises(BagError, match="being recorded"):
            recover_bag(bag)
        assert main(["bag", "recover", str(bag)]) == EXIT_USER
        one_line_error(capsys, "being recorded", "stop the recorder")
        assert snapshot(bag) == before
        _write_events(writer, 50, start=200)  # the recording goes on, unharmed
    finally:
        writer.close()
    (report,) = recover_bag(bag)  # finished now: kept
    assert not report.recovered and report.messages == 250


def test_recover_refuses_an_unfinished_file_that_is_still_growing(tmp_path):
    """A writer that takes no lock (another tool): the file changing while it is watched."""
    bag = tmp_path / "live"
    writer = BagWriter(bag, [tp.EVENTS_TOPIC], chunk_size=1024)
    _write_events(writer, 200)
    writer.flush()
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    file = foreign / "foreign_0.mcap"
    file.write_bytes((bag / "live_0.mcap").read_bytes())  # unfinished, and no one holds it
    writer.close()
    stop = threading.Event()

    def keep_writing() -> None:
        while not stop.wait(scaled(0.05)):
            with file.open("ab") as f:
                f.write(b"\x06")  # a record begun
            os.utime(file)

    grower = threading.Thread(target=keep_writing)
    grower.start()
    try:
        with pytest.raises(BagError, match="still growing"):
            recover_bag(foreign)
    finally:
        stop.set()
        grower.join()
    assert not list(foreign.glob(".*.recovering"))


@pytest.mark.parametrize(
    ("name", "content"),
    [
        ("empty.mcap", b""),
        ("two_bytes.mcap", b"\x89M"),
        ("notes.txt", b"my notes on run 3\n"),
        ("demo.done", b""),
        ("demo.done.json", b'{"seconds": 12.5}'),
    ],
)
def test_recover_never_touches_a_file_that_is_not_a_bag(tmp_path, capsys, name, content):
    file = tmp_path / name
    file.write_bytes(content)
    assert main(["bag", "recover", str(file)]) == EXIT_USER
    one_line_error(capsys, "not an MCAP file", "nothing")
    assert file.read_bytes() == content


def test_recover_changes_nothing_when_one_file_of_the_bag_is_no_mcap(tmp_path, capsys):
    """Checked before anything is written: no file of the bag rewritten, no copy left beside."""
    bag = tmp_path / "bag"
    writer = BagWriter(bag, [tp.EVENTS_TOPIC], chunk_size=1024)
    _write_events(writer, 100)
    writer.flush()
    killed = tmp_path / "killed"
    killed.mkdir()
    (killed / "killed_0.mcap").write_bytes((bag / "bag_0.mcap").read_bytes())
    writer.close()
    (killed / "killed_1.mcap").write_bytes(b"not a bag at all\n")
    before = snapshot(killed)
    assert main(["bag", "recover", str(killed)]) == EXIT_USER
    one_line_error(capsys, "killed_1.mcap", "not an MCAP file")
    assert snapshot(killed) == before


def test_a_file_of_a_bag_cut_before_its_header_is_kept_and_left_out(tmp_path, capsys):
    """The last file of a split bag, begun just before a kill, holds nothing: it is neither
    deleted nor listed, and the bag reads."""
    bag = tmp_path / "bag"
    with BagWriter(bag, [tp.EVENTS_TOPIC]) as writer:
        _write_events(writer, 10)
    (bag / "bag_1.mcap").write_bytes(b"\x89MC")
    assert main(["bag", "recover", str(bag)]) == 0
    assert "holds nothing" in capsys.readouterr().out
    assert (bag / "bag_1.mcap").read_bytes() == b"\x89MC"
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        assert reader.message_count == 10


def test_recover_waits_out_a_file_changed_just_now_and_then_recovers_it(tmp_path):
    """A recorder killed a moment ago: its file stops changing, and is recovered."""
    bag = tmp_path / "bag"
    writer = BagWriter(bag, [tp.EVENTS_TOPIC], chunk_size=1024)
    _write_events(writer, 100)
    writer.flush()
    killed = tmp_path / "killed"
    killed.mkdir()
    (killed / "killed_0.mcap").write_bytes((bag / "bag_0.mcap").read_bytes())
    writer.close()
    started = time.monotonic()
    (report,) = recover_bag(killed)
    assert report.recovered and report.messages > 0
    assert time.monotonic() - started < 30


# ----------------------------------------------------------------------- stray files, trials


def _demo_dir(tmp_path: Path, n: int = 4) -> Path:
    """What `tmaze demo` writes: DIR/trial_000/ ... one bag per trial, trial i of seed i."""
    from test_bag import make_trial

    from tmaze_analysis.bag import write_trial_bag

    demo = tmp_path / "demo"
    for i in range(n):
        write_trial_bag(demo / f"trial_{i:03d}", make_trial(n=40, seed=i))
    return demo


def _seeds(path: Path) -> list[int | None]:
    from tmaze_analysis.agents import load_agents

    (trials,) = load_agents([path], 1, progress=False).values()
    return [t.seed for t in trials]


def test_a_stray_mcap_in_a_trial_bag_is_not_read_as_one_of_its_trials(tmp_path, caplog):
    """A copy of trial 2's file in trial 1's bag: trial 1 lost and trial 2 counted twice,
    before; a bag's files are those its metadata.yaml lists (and their split continuation)."""
    demo = _demo_dir(tmp_path)
    shutil.copy(demo / "trial_002" / "trial_002_0.mcap", demo / "trial_001")
    with caplog.at_level(logging.WARNING):
        assert _seeds(demo) == [0, 1, 2, 3]
    (warning,) = [
        r.getMessage() for r in caplog.records if "not part of this bag" in r.getMessage()
    ]
    assert "trial_002_0.mcap" in warning and "\n" not in warning


def test_a_stray_mcap_beside_the_trial_bags_is_not_taken_for_the_agent(tmp_path, caplog):
    """Before, a loose .mcap made the whole directory one bag: one trial instead of four."""
    demo = _demo_dir(tmp_path)
    shutil.copy(demo / "trial_002" / "trial_002_0.mcap", demo / "stray.mcap")
    with caplog.at_level(logging.WARNING):
        assert _seeds(demo) == [0, 1, 2, 3]
    assert any("stray.mcap" in r.getMessage() for r in caplog.records)


def test_the_split_files_of_a_bag_are_read_in_split_order_even_unlisted(tmp_path):
    """A split rosbag2 names <bag>_<N>.mcap: unlisted ones past the last listed continue it,
    and _10 comes after _9, not after _1."""
    from tmaze_analysis.bag.reader import bag_files

    bag = tmp_path / "rec"
    with BagWriter(bag, [tp.EVENTS_TOPIC], max_duration_s=1e-9) as writer:
        for k in range(12):
            writer.write(tp.EVENTS_TOPIC, _event_cdr('{"event": "lap_start"}'), k + 1)
    files, _ = bag_files(bag)
    assert [f.name for f in files] == [f"rec_{k}.mcap" for k in range(12)]
    (bag / "metadata.yaml").unlink()
    assert [f.name for f in bag_files(bag)[0]] == [f"rec_{k}.mcap" for k in range(12)]


# ------------------------------------------------------------------- decompression bounded

BOMB_BYTES = 1536 * 1024 * 1024  # what 48 KB of zstd inflates to


def _zstd_bomb() -> bytes:
    compressor = zstandard.ZstdCompressor().compressobj()
    zeros = bytes(16 * 1024 * 1024)
    return b"".join(compressor.compress(zeros) for _ in range(BOMB_BYTES // len(zeros))) + (
        compressor.flush()
    )


def _lz4_bomb() -> bytes:
    compressor = lz4.frame.LZ4FrameCompressor()
    zeros = bytes(16 * 1024 * 1024)
    parts = [compressor.begin()]
    parts += [compressor.compress(zeros) for _ in range(BOMB_BYTES // len(zeros))]
    return b"".join([*parts, compressor.flush()])


def bomb_bag(path: Path, compression: str = "zstd") -> Path:
    """A finished bag (summary, footer, metadata.yaml) whose one chunk, of one small message,
    holds ``bomb`` instead of that message compressed: it declares the message's few hundred
    bytes and inflates to 1.5 GB."""
    import mcap.writer

    bomb = _zstd_bomb() if compression == "zstd" else _lz4_bomb()
    fake = types.SimpleNamespace(compress=lambda data: bomb)
    with pytest.MonkeyPatch.context() as patch:
        if compression == "zstd":
            patch.setattr(mcap.writer, "zstandard", fake)
            with BagWriter(path, [tp.EVENTS_TOPIC]) as writer:
                writer.write(tp.EVENTS_TOPIC, _event_cdr('{"event": "lap_start"}'), 1)
            return path
        patch.setattr(mcap.writer, "lz4", types.SimpleNamespace(frame=fake))
        path.mkdir()
        file = path / "lz4.mcap"
        with file.open("wb") as stream:
            writer = mcap.writer.Writer(stream, compression=mcap.writer.CompressionType.LZ4)
            writer.start(profile="ros2", library="test")
            schema = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
            channel = writer.register_channel(tp.EVENTS_TOPIC, "cdr", schema)
            writer.add_message(channel, 1, _event_cdr('{"event": "lap_start"}'), 1)
            writer.finish()
        return file


@pytest.fixture(scope="module")
def zstd_bomb(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return bomb_bag(tmp_path_factory.mktemp("bomb") / "bag")


def test_a_chunk_that_inflates_to_1_5_gb_is_refused_in_one_line(zstd_bomb, tmp_path, capsys):
    assert zstd_bomb.joinpath("bag_0.mcap").stat().st_size < 64 * 1024
    started = time.monotonic()
    assert main(["analyze", str(zstd_bomb), "--out", str(tmp_path / "report")]) == EXIT_USER
    assert time.monotonic() - started < 60
    one_line_error(capsys, "bag_0.mcap", "inflates to more than", "refused")
    assert not (tmp_path / "report").exists()


def test_a_chunk_that_declares_1_5_gb_is_refused_unread(zstd_bomb, tmp_path):
    from mcap.reader import make_reader

    bag = tmp_path / "declared"
    shutil.copytree(zstd_bomb, bag)
    file = bag / "bag_0.mcap"
    with file.open("rb") as stream:
        (chunk,) = make_reader(stream).get_summary().chunk_indexes
    with file.open("r+b") as stream:  # the chunk record's uncompressed_size field
        stream.seek(chunk.chunk_start_offset + 9 + 16)
        stream.write(BOMB_BYTES.to_bytes(8, "little"))
    with pytest.raises(BagError, match=f"declares {BOMB_BYTES} bytes"):
        read_bag(bag)


def test_an_lz4_chunk_that_inflates_to_1_5_gb_is_refused(tmp_path):
    file = bomb_bag(tmp_path / "lz4", "lz4")
    with pytest.raises(BagError, match="bytes of lz4\\) inflates to more than"):
        read_bag(file)


def test_recover_refuses_a_bomb_too(zstd_bomb, tmp_path):
    """recover streams an unfinished file through mcap, which inflates each chunk whole."""
    from mcap.reader import make_reader

    bag = tmp_path / "killed"
    shutil.copytree(zstd_bomb, bag)
    file = bag / "bag_0.mcap"
    with file.open("rb") as stream:
        (chunk,) = make_reader(stream).get_summary().chunk_indexes
    # what a kill leaves: the file up to the end of its chunk, no summary or footer
    file.write_bytes(file.read_bytes()[: chunk.chunk_start_offset + chunk.chunk_length])
    os.utime(file, (time.time() - 60, time.time() - 60))
    before = snapshot(bag)
    with pytest.raises(BagError, match="inflates to more than"):
        recover_bag(bag)
    assert snapshot(bag) == before


@pytest.mark.slow
def test_reading_a_bomb_stays_under_500_mb(zstd_bomb):
    """The process's peak memory while it reads the bomb, imports included: before, it inflated
    the chunk whole (3.3 GB here). The bag is read twice and the peak of the second read is
    measured (Linux's peak resident size, reset in between through /proc/self/clear_refs), so a
    first use's one-off costs, such as compiling a kernel whose cache is cold, do not count."""
    code = (
        "import re, sys\n"
        "from tmaze_analysis.bag import BagError, read_bag\n"
        "def read():\n"
        "    try:\n"
        f"        read_bag({str(zstd_bomb)!r})\n"
        "    except BagError as exc:\n"
        "        return f'refused: {exc}'\n"
        "    return 'read'\n"
        "read()\n"
        "open('/proc/self/clear_refs', 'w').write('5')\n"
        "print(read())\n"
        "status = open('/proc/self/status').read()\n"
        "print(re.search(r'VmHWM:\\s+(\\d+) kB', status).group(1))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=scaled(300)
    )
    assert done.returncode == 0, done.stderr
    refused, peak_kib = done.stdout.strip().splitlines()
    assert refused.startswith("refused:") and "inflates to more than" in refused
    assert int(peak_kib) < 500 * 1024, f"{int(peak_kib) / 1024:.0f} MiB"


# ---------------------------------------------------------------------------- checkpoints


def _stopped_run(tmp_path: Path, after: int = 2) -> Path:
    """A toy run stopped at a checkpoint after generation ``after``."""
    from test_evolution_run import TOY, ToyEvaluator

    from tmaze_evolver.run import run_evolution

    stop = threading.Event()
    run_evolution(
        TOY,
        tmp_path,
        ToyEvaluator(),
        progress=False,
        stop=stop,
        on_generation=lambda r: r.generation == after and stop.set(),
    )
    return tmp_path / "run_0"


def _edit(path: Path, edit) -> None:
    record = json.loads(path.read_text())
    edit(record)
    path.write_text(json.dumps(record, indent=2))


@pytest.mark.parametrize(
    "field",
    ["generation", "best_fitness", "elapsed_s"],
)
def test_an_edited_checkpoint_field_is_detected_and_the_previous_one_used(tmp_path, capsys, field):
    """Only the arrays were hashed: generation 999 was trusted ("done after 999 generations"),
    and a best_fitness of 99 went into generations.csv."""
    from test_evolution_run import TOY, ToyEvaluator, read_rows

    from tmaze_evolver.run import run_evolution

    run_dir = _stopped_run(tmp_path)

    def edit(record: dict) -> None:
        if field == "elapsed_s":
            record["state"]["elapsed_s"] = 1e6
        else:
            record["state"]["strategy"][field] = {"generation": 999, "best_fitness": 99.0}[field]

    _edit(run_dir / "checkpoint.json", edit)
    (summary,) = run_evolution(TOY, tmp_path, ToyEvaluator(), resume=True, progress=False)
    err = capsys.readouterr().err
    assert "checkpoint.json was edited" in err and "resuming from the previous checkpoint" in err
    assert summary.completed and summary.generations_done == TOY.generations
    run_evolution(TOY, tmp_path / "full", ToyEvaluator(), progress=False)
    assert read_rows(run_dir) == read_rows(tmp_path / "full" / "run_0")
    assert float(read_rows(run_dir, timing=True)[-1]["elapsed_s"]) < 1e5


SMOKE = ["evolve", "--preset", "smoke", "--generations", "2"]


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("smoke") / "evo"
    assert main([*SMOKE, "--out", str(out)]) == 0
    return out


def _resume_with(tmp_path: Path, smoke_run: Path, edit, names: tuple[str, ...]) -> int:
    out = tmp_path / "evo"
    shutil.copytree(smoke_run, out)
    for name in names:
        _edit(out / "run_0" / name, edit)
    return main([*SMOKE, "--out", str(out), "--resume"])


def _forged(edit):
    """``edit``, with the record's hash recomputed (what a forger, or a bug, would write)."""
    from tmaze_evolver.checkpoint import _record_sha256

    def forge(record: dict) -> None:
        edit(record)
        record["record_sha256"] = _record_sha256(record)

    return forge


BOTH = ("checkpoint.json", "checkpoint.prev.json")


def test_edited_checkpoints_with_no_good_one_left_are_one_line_exit_2(tmp_path, smoke_run, capsys):
    capsys.readouterr()
    edit = lambda r: r["state"]["strategy"].update(generation=999)  # noqa: E731
    assert _resume_with(tmp_path, smoke_run, edit, BOTH) == EXIT_USER
    one_line_error(capsys, "was edited", "previous checkpoint cannot be used", "afresh")


@pytest.mark.parametrize(
    "edit",
    [
        lambda r: r["state"]["strategy"].update(rng_state="PCG64"),
        lambda r: r["state"]["strategy"].pop("best_generation"),
        lambda r: r["state"].update(elapsed_s="soon"),
        lambda r: r["state"].update(strategy=[1, 2]),
        lambda r: r.update(state=None),
        lambda r: r.update(config="quick"),
    ],
    ids=["rng-a-string", "field-missing", "elapsed-a-string", "state-a-list", "no-state", "config"],
)
def test_malformed_checkpoint_fields_are_user_errors_not_bugs(tmp_path, smoke_run, capsys, edit):
    """Hash intact, content malformed: exit 2 in one line (it was 1, "internal error")."""
    capsys.readouterr()
    assert _resume_with(tmp_path, smoke_run, _forged(edit), BOTH) == EXIT_USER
    one_line_error(capsys, "checkpoint")


def test_a_malformed_latest_checkpoint_falls_back_to_the_previous(tmp_path, smoke_run, capsys):
    capsys.readouterr()
    edit = _forged(lambda r: r["state"]["strategy"].update(rng_state="PCG64"))
    assert _resume_with(tmp_path, smoke_run, edit, ("checkpoint.json",)) == 0
    assert "resuming from the previous checkpoint" in capsys.readouterr().err


def test_a_checkpoint_loads_without_running_code(tmp_path):
    """Arrays are read with allow_pickle=False: an object array (a pickle) is corrupt, never
    unpickled."""
    import hashlib
    import io

    import numpy as np
    from test_evolution_run import TOY

    from tmaze_evolver.checkpoint import CheckpointError, load_checkpoint
    from tmaze_evolver.run import run_config

    run_dir = _stopped_run(tmp_path)
    buffer = io.BytesIO()
    np.savez(buffer, population=np.array([Exploding()], dtype=object), allow_pickle=True)
    record = json.loads((run_dir / "checkpoint.json").read_text())
    (run_dir / record["arrays_file"]).write_bytes(buffer.getvalue())

    def forge(r: dict) -> None:  # a forger recomputes both hashes
        from tmaze_evolver.checkpoint import _record_sha256

        r["arrays_sha256"] = hashlib.sha256(buffer.getvalue()).hexdigest()
        r["record_sha256"] = _record_sha256(r)

    _edit(run_dir / "checkpoint.json", forge)
    (run_dir / "checkpoint.prev.json").unlink()
    with pytest.raises(CheckpointError, match="corrupt checkpoint arrays"):
        load_checkpoint(run_dir, run_config(TOY, 0))
    assert not Exploding.ran


class Exploding:
    ran = False

    def __reduce__(self):
        return (Exploding._run, ())

    @staticmethod
    def _run() -> None:
        Exploding.ran = True


# ------------------------------------------------------------------ run directories up front

PAPER_AGENTS = Path(__file__).resolve().parents[1] / "config" / "agents" / "paper"


@pytest.mark.parametrize(
    ("name", "content"),
    [
        ("validation.json", '{"chosen": 0}'),
        ("validation.json", "[1, 2]"),
        ("validation.json", "{not json"),
        ("config.json", '"quick"'),
    ],
    ids=["validation-no-candidates", "validation-a-list", "validation-no-json", "config"],
)
def test_a_bad_bundled_run_is_refused_before_any_stage_runs(tmp_path, capsys, name, content):
    """Found only at the report stage before (after the demo and ablation), as exit 1."""
    agents = tmp_path / "agents"
    shutil.copytree(PAPER_AGENTS, agents)
    (agents / "run_0" / name).write_text(content)
    out = tmp_path / "study"
    argv = ["reproduce", "--preset", "smoke", "--agents", str(agents), "--out", str(out)]
    assert main([*argv, "--quiet"]) == EXIT_USER
    one_line_error(capsys, "run_0")
    assert not (out / "stages").exists()


def test_a_bad_run_directory_for_analyze_is_refused_before_reading_bags(tmp_path, capsys):
    run = tmp_path / "run_0"
    shutil.copytree(
        Path(__file__).resolve().parents[1] / "config" / "agents" / "paper" / "run_0", run
    )
    (run / "validation.json").write_text('{"chosen": 3, "candidates": []}')
    argv = ["analyze", str(tmp_path / "no-such-bags"), "--runs", str(run), "--out", str(tmp_path)]
    assert main(argv) == EXIT_USER
    one_line_error(capsys, "--runs", "run_0", "validation.json")


# ----------------------------------------------------------------------- DDS profile file


@pytest.mark.parametrize("kind", ["missing", "directory", "not-xml", "not-profiles", "good"])
def test_a_profile_file_that_fast_dds_cannot_use_is_a_problem(tmp_path, kind):
    from tmaze_contract.env import LOOPBACK_PROFILE, PROFILES, profile_problem

    path = {
        "missing": tmp_path / "missing.xml",
        "directory": tmp_path,
        "not-xml": tmp_path / "broken.xml",
        "not-profiles": tmp_path / "other.xml",
        "good": LOOPBACK_PROFILE,
    }[kind]
    (tmp_path / "broken.xml").write_text("<profiles><participant>")
    (tmp_path / "other.xml").write_text("<html></html>")
    problem = profile_problem({PROFILES: str(path)})
    if kind == "good":
        assert problem is None
    else:
        assert problem is not None and str(path) in problem and "\n" not in problem
    assert profile_problem({}) is None


def test_up_refuses_a_missing_profile_file_in_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("FASTRTPS_DEFAULT_PROFILES_FILE", str(tmp_path / "missing.xml"))
    assert main(["up", "--episodes", "1"]) == EXIT_USER
    one_line_error(capsys, "missing.xml", "cannot be read", "unset it")


# ------------------------------------------------------------- NaN and missing topics in bags


def test_nan_values_and_a_missing_topic_are_warned_in_one_line(tmp_path, caplog):
    """They changed the analyses' results without a word before."""
    from rosbags.rosbag2 import Reader
    from test_bag import make_trial

    from tmaze_analysis.bag import write_trial_bag
    from tmaze_contract import scene

    trial = make_trial(n=60, seed=4)
    trial.pose[[5, 9, 11]] = np.nan
    whole = write_trial_bag(tmp_path / "whole", trial)
    cut = BagWriter(tmp_path / "cut", scene.DEMO_BAG_TOPICS)
    with Reader(whole) as reader:
        for connection, t, data in reader.messages():
            if connection.topic != tp.ACTIVITY_TOPIC:
                cut.write(connection.topic, data, t)
    cut.close()
    with caplog.at_level(logging.WARNING):
        (read,) = read_bag(tmp_path / "cut")
    assert read.n_steps == 60
    (line,) = [r.getMessage() for r in caplog.records if "the analyses see NaN" in r.getMessage()]
    assert "/rnn/activity missing in 1 of 1 episode(s)" in line
    assert "/odom NaN in 3 of 60 steps" in line
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        read_bag(write_trial_bag(tmp_path / "clean", make_trial(n=60, seed=4)))
    assert not [r for r in caplog.records if "the analyses see NaN" in r.getMessage()]


# ------------------------------------------------------------------- a full disk, recorder

FULL_DISK_RECORDER = """
import errno, sys
import tmaze_analysis.bag.writer as writer

written = [0]
real_append = writer.BagWriter._append


def full(*message):
    # the disk fills after a few messages, and stays full: finishing the file fails too
    written[0] += 1
    if written[0] > 3:
        raise OSError(errno.ENOSPC, "No space left on device")
    return real_append(*message)


def finish(self):
    raise OSError(errno.ENOSPC, "No space left on device")


writer.BagWriter._append = full
writer.BagWriter._finish_file = finish
from tmaze_ros.nodes.recorder_node import main
sys.exit(main())
"""


def test_a_full_disk_stops_the_recorder_in_one_line_not_a_traceback(ros_context, tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    bag = tmp_path / "bag"
    recorder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            FULL_DISK_RECORDER,
            "--output",
            str(bag),
            "--topics",
            "/task/events",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    node = rclpy.create_node("full_disk_stream", context=ros_context)
    events = node.create_publisher(String, "task/events", 10)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + scaled(120)
        step = 0
        while recorder.poll() is None:
            assert time.monotonic() < deadline, "the recorder did not stop"
            events.publish(String(data=f'{{"event": "lap_start", "step": {step}}}'))
            step += 1
            executor.spin_once(timeout_sec=0.02)
        status = recorder.wait()
    finally:
        recorder.kill()
        recorder.wait()
        executor.shutdown()
        node.destroy_node()
    stderr = recorder.stderr.read()
    assert "Traceback" not in stderr, stderr
    assert status == 2, stderr
    failures = [line for line in stderr.splitlines() if line.startswith("recorder_node: ")]
    assert failures and all("No space left on device" in line for line in failures), stderr
    assert f"tmaze bag recover {bag}" in failures[0]


# ------------------------------------------------------------------------- foreign /clock


def test_a_foreign_clock_far_from_the_readings_is_not_recorded():
    """A /clock publisher of the graph's own stamps is recorded; one 2^31 s away is refused
    (the recorder drops it with a warning): it stretched a bag to 2^31 s."""
    from tmaze_ros.nodes.recorder_node import LogTime, SimClock

    types_ = typestore().types

    def stamped(msgtype: str, sec: int) -> bytes:
        stamp = types_["builtin_interfaces/msg/Time"](sec=sec, nanosec=0)
        if msgtype == "rosgraph_msgs/msg/Clock":
            msg = types_[msgtype](clock=stamp)
        else:
            header = types_["std_msgs/msg/Header"](stamp=stamp, frame_id="")
            empty = np.zeros(0)
            msg = types_[msgtype](
                header=header, name=[], position=empty, velocity=empty, effort=empty
            )
        return bytes(typestore().serialize_cdr(msg, msgtype))

    clock = SimClock()
    clock_msg = "rosgraph_msgs/msg/Clock"
    assert clock.log_time(LogTime.STAMP, stamped(clock_msg, 2), clock=True) == 2 * 10**9
    readings = stamped("sensor_msgs/msg/JointState", 3)
    assert clock.log_time(LogTime.STAMP, readings) == 3 * 10**9
    assert clock.log_time(LogTime.STAMP, stamped(clock_msg, 4), clock=True) == 4 * 10**9
    with pytest.raises(ValueError, match="another /clock publisher"):
        clock.log_time(LogTime.STAMP, stamped(clock_msg, 2**31 - 1), clock=True)
    assert clock.latest_ns == 4 * 10**9  # the refused one moved nothing
