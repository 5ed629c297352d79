"""Every file the command line reads, fuzzed through the command line.

A seeded generator (``TMAZE_FUZZ_SEED``, printed) makes a few hundred hostile or careless
inputs: genome files (.npy of every dtype, object and pickled arrays, huge shapes in the header,
NaN and infinity, truncated; JSON nested deep, huge numbers, wrong lengths), checkpoints
(truncated, edited, forged, missing arrays: ``tmaze evolve --resume``), agent and run
directories (``tmaze reproduce --agents``, ``tmaze analyze --runs``/``--ablation``), bags (random
bytes, truncated or flipped chunks, wrong schemas, lying metadata.yaml, zstd and lz4
decompression bombs: ``tmaze analyze``, ``replay``, ``layout --bag``, ``bag recover``) and the
sweep's and study's own configurations (``sweep.json``, cells, ``study.json``, a bag's task).

Each case runs `tmaze_cli.main.main` in a child forked from a server that imported the command
line once (test/fuzz_worker.py), under a time limit; a few run the real ``tmaze`` entry point as
a subprocess. A case that is refused must end in exactly one ``tmaze CMD: error:`` line and exit
status 2: never a traceback, a hang, exit 1 or a signal; a case whose input may still be
readable (a random mutation of a good file) may also end 0. Memory stays bounded: every case's
peak resident memory is below MAX_RSS_MB (a forked child's counts the pages it touches, the
server's it shares included; a subprocess's, forked by test/peak_rss.py, is all of it); a
loader must refuse what would take more (an .npy header declaring 2**40 values is refused
before anything is allocated).
"""

from __future__ import annotations

import functools
import json
import os
import random
import shutil
import signal
import struct
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from timeouts import scaled

SEED = int(os.environ.get("TMAZE_FUZZ_SEED", "25"))
LIMIT_S = scaled(30.0)  # per case: a case past it hangs
SETUP_LIMIT_S = scaled(600.0)  # the valid inputs the cases mutate, made by real runs: not cases
MAX_RSS_MB = 500
GENOME_LENGTH = 7150
WORKER = Path(__file__).with_name("fuzz_worker.py")
PEAK_RSS = Path(__file__).with_name("peak_rss.py")
REPO = Path(__file__).resolve().parents[1]


@dataclass
class Case:
    category: str
    name: str
    argv: list[str]
    maybe_ok: bool = False  # a mutation that may leave the input readable: exit 0 allowed too
    subprocess: bool = False
    result: dict[str, Any] = field(default_factory=dict)

    def problem(self) -> str | None:
        r = self.result
        err = r.get("stderr", "")
        lines = [line for line in err.splitlines() if line.strip()]
        errors = [line for line in lines if ": error: " in line and line.startswith("tmaze ")]
        if r.get("signal"):
            return f"killed by {r['signal']} after {r['seconds']:.1f} s (a hang)"
        if "Traceback" in err:
            return f"a traceback: {lines[-1] if lines else ''}"
        if r["rc"] == 0 and self.maybe_ok:
            pass
        elif r["rc"] != 2:
            return f"exit {r['rc']}: {lines[-1] if lines else '(no stderr)'}"
        elif len(errors) != 1:
            return f"{len(errors)} error lines: {lines[-3:]}"
        if r["seconds"] > LIMIT_S:
            return f"took {r['seconds']:.1f} s"
        if r["max_rss_mb"] > MAX_RSS_MB:
            return f"{r['max_rss_mb']:.0f} MB resident"
        return None


class Worker:
    def __init__(self) -> None:
        env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
        self.process = subprocess.Popen(
            [sys.executable, str(WORKER)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
            cwd=REPO,
        )
        self.ready = self._read()

    def _read(self) -> dict[str, Any]:
        assert self.process.stdout is not None
        line = self.process.stdout.readline()
        if not line:
            raise RuntimeError("the fuzz worker died")
        return json.loads(line)

    def run(self, argv: list[str], cwd: Path, limit_s: float = LIMIT_S) -> dict[str, Any]:
        assert self.process.stdin is not None
        cwd.mkdir(parents=True, exist_ok=True)
        request = {"argv": argv, "cwd": str(cwd), "limit_s": limit_s}
        self.process.stdin.write(json.dumps(request) + "\n")
        self.process.stdin.flush()
        return self._read()

    def close(self) -> None:
        assert self.process.stdin is not None
        self.process.stdin.close()
        self.process.wait(timeout=scaled(30))


def run_subprocess(argv: list[str], cwd: Path) -> dict[str, Any]:
    """The real entry point, its own peak memory measured by test/peak_rss.py.

    Not this process's RUSAGE_CHILDREN, nor wait4 on a child of it: a child's peak starts at
    this process's own (see peak_rss.py), and RUSAGE_CHILDREN's is the largest of any child so
    far.
    """
    tmaze = shutil.which("tmaze", path=str(Path(sys.executable).parent)) or "tmaze"
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    report = cwd.parent / f"{cwd.name}.peak_rss"  # beside the case, not in what it reads
    started = time.monotonic()
    child = subprocess.Popen(
        [sys.executable, str(PEAK_RSS), str(report), tmaze, *argv],
        cwd=cwd,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # a timeout ends the command with its launcher
    )
    try:
        # the start-up, which a forked case does not pay
        _, stderr = child.communicate(timeout=LIMIT_S + scaled(20))
        rc, sig = child.returncode, None
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)
        _, stderr = child.communicate()
        rc, sig = -9, "timeout"
    return {
        "rc": rc,
        "signal": sig,
        "stderr": stderr,
        "seconds": time.monotonic() - started,
        # no report (the launcher did not finish): unmeasured, so over any bound
        "max_rss_mb": float(report.read_text()) if report.is_file() else float("inf"),
        "base_rss_mb": 0.0,
    }


# ------------------------------------------------------------------------------ inputs


def npy_bytes(array: np.ndarray, allow_pickle: bool = False) -> bytes:
    import io

    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=allow_pickle)
    return buffer.getvalue()


def npy_with_header(header: str, payload: bytes = b"", version: tuple[int, int] = (1, 0)) -> bytes:
    """A .npy file whose header dict is ``header``, verbatim."""
    text = header.encode("latin1")
    prefix = 10 if version == (1, 0) else 12
    pad = (-(prefix + len(text) + 1)) % 64
    text += b" " * pad + b"\n"
    size = struct.pack("<H", len(text)) if version == (1, 0) else struct.pack("<I", len(text))
    return b"\x93NUMPY" + bytes(version) + size + text + payload


DTYPES = ["?", "i1", "i2", "i4", "i8", "u1", "u2", "u4", "u8", "f2", "f4", "f8", ">f8",
          "g", "c8", "c16", "U4", "S4", "M8[s]", "m8[s]", "V8", "i4,f8"]  # fmt: skip


def genome_npy_cases(
    rng: random.Random, base: Path
) -> Iterator[tuple[str, Callable[[Path], bytes], bool]]:
    good = npy_bytes(np.random.default_rng(1).normal(0, 0.1, GENOME_LENGTH))
    for dt in DTYPES:  # every dtype, each of a shape no genome has
        shape = rng.choice([(GENOME_LENGTH - 1,), (2, GENOME_LENGTH), (0,), (), (GENOME_LENGTH, 1)])
        yield (
            f"dtype {dt} shape {shape}",
            lambda p, dt=dt, shape=shape: npy_bytes(np.zeros(shape, dt)),
            False,
        )
    for dt in [
        "c16",
        "U4",
        "S4",
        "M8[s]",
        "m8[s]",
        "V8",
        "?",
        "i4,f8",
    ]:  # the right length, no numbers
        yield (
            f"dtype {dt} of {GENOME_LENGTH}",
            lambda p, dt=dt: npy_bytes(np.zeros(GENOME_LENGTH, dt)),
            False,
        )
    yield (
        "longdouble beyond float64",
        lambda p: npy_bytes(np.full(GENOME_LENGTH, np.longdouble("1e400"))),
        False,
    )
    yield (
        "object array (pickled)",
        lambda p: npy_bytes(np.array([0.1] * GENOME_LENGTH, dtype=object), True),
        False,
    )
    yield (
        "object array of a dict",
        lambda p: npy_bytes(np.array([{"a": 1}], dtype=object), True),
        False,
    )
    yield ("a pickle, no .npy", lambda p: __import__("pickle").dumps([0.1] * GENOME_LENGTH), False)
    for _ in range(2):
        k = rng.randrange(GENOME_LENGTH)
        value = rng.choice([np.nan, np.inf, -np.inf])

        def with_bad(p: Path, k: int = k, value: float = value) -> bytes:
            a = np.zeros(GENOME_LENGTH)
            a[k] = value
            return npy_bytes(a)

        yield (f"{value} at {k}", with_bad, False)
    for shape in [(2**40,), (GENOME_LENGTH, 2**30), (2**31, 2**31)]:
        for dt in ("<f8", "|u1"):
            header = f"{{'descr': '{dt}', 'fortran_order': False, 'shape': {shape}, }}"
            yield (
                f"header shape {shape} {dt}",
                lambda p, h=header: npy_with_header(h, bytes(64)),
                False,
            )
    for header in [
        "{'descr': '<f8', 'fortran_order': False, 'shape': (-1,), }",
        "{'descr': '<f8', 'fortran_order': False, 'shape': 'x', }",
        "{'descr': '<f8', 'fortran_order': 'yes', 'shape': (7150,), }",
        "{'descr': 'O', 'fortran_order': False, 'shape': (7150,), }",
        "{'descr': [('a', '<f8', (2**40,))], 'fortran_order': False, 'shape': (1,), }",
        "{'descr': '<f8', 'fortran_order': False, 'shape': (7150,), 'extra': 1}",
        "{'descr': '<f8', 'fortran_order': False}",
        "[1, 2, 3]",
        "{'descr': '<f8', 'fortran_order': False, 'shape': (7150,), }" + " " * 60000,
        "__import__('os').system('true')",
        "{'descr': '<f8', 'fortran_order': False, 'shape': (" + "(" * 500 + ")" * 500 + ",), }",
    ]:
        yield (
            f"header {header[:50]!r}",
            lambda p, h=header: npy_with_header(h, bytes(GENOME_LENGTH * 8)),
            False,
        )
    header = "{'descr': '<f8', 'fortran_order': False, 'shape': (7150,), }"
    yield (
        "version 3.0 header (a good one)",
        lambda p: npy_with_header(header, bytes(GENOME_LENGTH * 8), (3, 0)),
        True,
    )
    yield (
        "version 9.9 header",
        lambda p: npy_with_header(header, bytes(GENOME_LENGTH * 8), (9, 9)),
        False,
    )
    yield ("header length past the end", lambda p: b"\x93NUMPY\x01\x00\xff\xff{'descr'", False)
    yield ("magic only", lambda p: b"\x93NUMPY", False)
    yield ("empty", lambda p: b"", False)
    for _ in range(5):
        cut = rng.randrange(1, len(good) - 1)
        yield (f"truncated at {cut}", lambda p, cut=cut: good[:cut], False)
    for _ in range(3):
        n, seed = rng.randrange(1, 5000), rng.random()
        yield (
            f"{n} random bytes",
            lambda p, n=n, s=seed: random.Random(s).randbytes(n),
            False,
        )
    for _ in range(4):  # flipped bytes: header or data, may still be a genome
        positions = [rng.randrange(len(good)) for _ in range(rng.randrange(1, 4))]

        def flipped(p: Path, positions: list[int] = positions) -> bytes:
            b = bytearray(good)
            for i in positions:
                b[i] ^= 0xFF
            return bytes(b)

        yield (f"bytes flipped at {positions}", flipped, True)


def genome_json_cases(
    rng: random.Random, base: Path
) -> Iterator[tuple[str, Callable[[Path], bytes], bool]]:
    def doc(genome: Any, **extra: Any) -> bytes:
        return json.dumps(
            {"format": "tmaze-genome", "version": 1, "genome": genome, **extra}
        ).encode()

    values = [0.01] * GENOME_LENGTH
    for depth in (100, 2000, 100000):
        yield (
            f"nested {depth} deep",
            lambda p, d=depth: (
                b'{"format": "tmaze-genome", "version": 1, "genome": ' + b"[" * d + b"]" * d + b"}"
            ),
            False,
        )
        yield (f"a list {depth} deep", lambda p, d=depth: b"[" * d + b"]" * d, False)
        yield (f"an object {depth} deep", lambda p, d=depth: b'{"a":' * d + b"1" + b"}" * d, False)
    yield ("genome of lists", lambda p: doc([[0.1]] * GENOME_LENGTH), False)
    yield (
        "1e999 (infinity)",
        lambda p: doc([1e308] * (GENOME_LENGTH - 1)).replace(b"1e+308", b"1e999", 1) + b"",
        False,
    )
    yield ("1e999 in place", lambda p: doc(values).replace(b"0.01", b"1e999", 1), False)
    yield ("an int of 400 digits", lambda p: doc(values).replace(b"0.01", b"1" * 400, 1), False)
    yield ("an int of 5000 digits", lambda p: doc(values).replace(b"0.01", b"7" * 5000, 1), False)
    yield (
        "a float of 5000 digits",
        lambda p: doc(values).replace(b"0.01", b"0." + b"3" * 5000, 1),
        True,
    )
    yield ("NaN", lambda p: doc(values).replace(b"0.01", b"NaN", 1), False)
    yield ("-Infinity", lambda p: doc(values).replace(b"0.01", b"-Infinity", 1), False)
    for n in (0, 1, GENOME_LENGTH - 1, GENOME_LENGTH + 1, 100000):
        yield (f"{n} values", lambda p, n=n: doc([0.01] * n), False)
    yield ("strings", lambda p: doc(["0.1"] * GENOME_LENGTH), False)
    yield ("null values", lambda p: doc([None] * GENOME_LENGTH), False)
    yield ("objects", lambda p: doc([{}] * GENOME_LENGTH), False)
    yield ("complex-looking", lambda p: doc([[1, 2]] * GENOME_LENGTH), False)
    yield ("genome a string", lambda p: doc("0.1 " * GENOME_LENGTH), False)
    yield ("genome a number", lambda p: doc(1e308), False)
    yield ("genome an object", lambda p: doc({"0": 0.1}), False)
    yield (
        "no genome",
        lambda p: json.dumps({"format": "tmaze-genome", "version": 1}).encode(),
        False,
    )
    yield ("wrong format", lambda p: doc(values).replace(b"tmaze-genome", b"tmaze-genomf"), False)
    yield (
        "version huge",
        lambda p: (
            doc(values, version=10**4000)
            if False
            else doc(values).replace(b'"version": 1', b'"version": ' + b"9" * 4000)
        ),
        False,
    )
    yield ("layout a list", lambda p: doc(values, layout=[1, 2]), False)
    yield ("a bare list", lambda p: json.dumps(values).encode(), False)
    yield ("not UTF-8", lambda p: b"\xff\xfe" + doc(values), False)
    yield ("UTF-16", lambda p: doc(values).decode().encode("utf-16"), False)
    yield ("a BOM", lambda p: b"\xef\xbb\xbf" + doc(values), False)
    yield ("empty", lambda p: b"", False)
    yield ("duplicate keys", lambda p: doc(values)[:-1] + b', "genome": 5}', False)
    for _ in range(3):
        cut = rng.randrange(1, 50000)
        yield (f"truncated at {cut}", lambda p, cut=cut: doc(values)[:cut], False)
    for _ in range(2):
        n, seed = rng.randrange(1, 3000), rng.random()
        yield (
            f"{n} random bytes",
            lambda p, n=n, s=seed: random.Random(s).randbytes(n),
            False,
        )


def write(path: Path, data: bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


# bags -----------------------------------------------------------------------------------


@functools.cache
def zstd_bomb(size: int) -> bytes:
    import zstandard

    compressor = zstandard.ZstdCompressor().compressobj()
    zeros = bytes(16 * 1024 * 1024)
    return (
        b"".join(compressor.compress(zeros) for _ in range(size // len(zeros))) + compressor.flush()
    )


@functools.cache
def lz4_bomb(size: int) -> bytes:
    import lz4.frame

    compressor = lz4.frame.LZ4FrameCompressor()
    zeros = bytes(16 * 1024 * 1024)
    parts = [compressor.begin(), *(compressor.compress(zeros) for _ in range(size // len(zeros)))]
    return b"".join([*parts, compressor.flush()])


def mcap_file(path: Path, messages: list[tuple[str, str, bytes]], compression: str = "zstd",
              schema_text: bytes = b"string data", chunk: bytes | None = None,
              finish: bool = True) -> Path:  # fmt: skip
    """An MCAP file of ``messages`` (topic, ROS type, CDR); ``chunk``: every chunk's compressed
    bytes replaced by it (a bomb)."""
    import types

    import mcap.writer

    path.parent.mkdir(parents=True, exist_ok=True)
    saved = (mcap.writer.zstandard, mcap.writer.lz4)
    if chunk is not None:
        fake = types.SimpleNamespace(compress=lambda data: chunk)
        mcap.writer.zstandard = fake
        mcap.writer.lz4 = types.SimpleNamespace(frame=fake)
    try:
        with path.open("wb") as stream:
            kinds = mcap.writer.CompressionType
            kind = {"zstd": kinds.ZSTD, "lz4": kinds.LZ4, "": kinds.NONE}[compression]
            writer = mcap.writer.Writer(stream, compression=kind)
            writer.start(profile="ros2", library="fuzz")
            channels: dict[str, int] = {}
            for k, (topic, msgtype, data) in enumerate(messages):
                if topic not in channels:
                    schema = writer.register_schema(msgtype, "ros2msg", schema_text)
                    channels[topic] = writer.register_channel(topic, "cdr", schema)
                writer.add_message(channels[topic], k + 1, data, k + 1)
            if finish:
                writer.finish()
            else:
                writer._chunk_builder and writer._finalize_chunk()
    finally:
        mcap.writer.zstandard, mcap.writer.lz4 = saved
    return path


def string_cdr(text: str) -> bytes:
    from tmaze_contract.cdr import typestore

    ts = typestore()
    String = ts.types["std_msgs/msg/String"]
    return bytes(ts.serialize_cdr(String(data=text), "std_msgs/msg/String"))


def bag_cases(
    rng: random.Random, base_bag: Path
) -> Iterator[tuple[str, Callable[[Path], Path], bool]]:
    """(name, make(dir) -> the bag path, maybe_ok)."""
    mcap = base_bag / f"{base_bag.name}_0.mcap"
    good = mcap.read_bytes()
    meta = (base_bag / "metadata.yaml").read_text()

    def copy(d: Path) -> Path:
        shutil.copytree(base_bag, d / "bag")
        return d / "bag"

    def file_bag(data: bytes, name: str = "bag.mcap") -> Callable[[Path], Path]:
        return lambda d: write(d / name, data)

    for _ in range(3):
        n = rng.randrange(0, 20000)
        yield (f"{n} random bytes", file_bag(random.Random(rng.random()).randbytes(n)), False)
    yield (
        "magic then random bytes",
        file_bag(b"\x89MCAP0\r\n" + random.Random(rng.random()).randbytes(5000)),
        False,
    )
    yield ("magic only", file_bag(b"\x89MCAP0\r\n"), False)
    yield (
        "a record of 2**63 bytes",
        file_bag(b"\x89MCAP0\r\n\x06" + struct.pack("<Q", 2**63) + bytes(64)),
        False,
    )
    for _ in range(6):
        cut = rng.randrange(8, len(good))
        yield (f"truncated at {cut}", file_bag(good[:cut]), True)
    for _ in range(6):
        positions = sorted(rng.randrange(8, len(good)) for _ in range(rng.randrange(1, 6)))

        def flipped(d: Path, positions: list[int] = positions) -> Path:
            b = bytearray(good)
            for i in positions:
                b[i] ^= 1 << random.Random(i).randrange(8)
            return write(d / "bag.mcap", bytes(b))

        yield (f"bits flipped at {positions}", flipped, True)
    # wrong schemas: a tmaze topic recorded with another type, a schema that does not parse
    odom, events = "/odom", "/task/events"
    yield (
        "/odom as std_msgs/String",
        lambda d: mcap_file(d / "bag.mcap", [(odom, "std_msgs/msg/String", string_cdr("x"))]),
        False,
    )
    yield (
        "events as nav_msgs/Odometry",
        lambda d: mcap_file(d / "bag.mcap", [(events, "nav_msgs/msg/Odometry", string_cdr("x"))]),
        False,
    )
    yield (
        "events of garbage CDR",
        lambda d: mcap_file(
            d / "bag.mcap", [(events, "std_msgs/msg/String", b"\x00\x01\xff\xff\xff\x7f")]
        ),
        False,
    )
    yield (
        "events not JSON",
        lambda d: mcap_file(
            d / "bag.mcap", [(events, "std_msgs/msg/String", string_cdr("{" * 100000))]
        ),
        True,
    )
    yield (
        "a type no one knows",
        lambda d: mcap_file(d / "bag.mcap", [(odom, "evil/msg/Thing", b"\x00" * 16)]),
        False,
    )
    yield (
        "a schema that does not parse",
        lambda d: mcap_file(
            d / "bag.mcap",
            [(events, "std_msgs/msg/String", string_cdr("x"))],
            schema_text=b"\xff\xfe{{{ int32[99999999999] x",
        ),
        True,
    )
    yield (
        "a schema nested deep",
        lambda d: mcap_file(
            d / "bag.mcap",
            [(events, "a/msg/A", b"\0" * 8)],
            schema_text=b"\n".join(b"=" * 80 + b"\nMSG: a/msg/A\na/A x" for _ in range(200)),
        ),
        False,
    )

    # lying metadata.yaml
    def with_meta(text: str) -> Callable[[Path], Path]:
        def make(d: Path) -> Path:
            bag = copy(d)
            (bag / "metadata.yaml").write_text(text)
            return bag

        return make

    yield (
        "metadata lists a missing file",
        with_meta(meta.replace(f"{base_bag.name}_0.mcap", "gone.mcap")),
        False,
    )
    yield (
        "metadata lists ../../etc/passwd",
        with_meta(meta.replace(f"- {base_bag.name}_0.mcap", "- ../../../../etc/passwd")),
        True,
    )
    yield ("metadata a list", with_meta("[1, 2, 3]\n"), True)
    yield ("metadata not YAML", with_meta("{{{: ::\n\t- ]"), True)
    yield (
        "metadata a python object",
        with_meta("rosbag2_bagfile_information: !!python/object/apply:os.system ['true']\n"),
        True,
    )
    yield (
        "metadata billion laughs",
        with_meta(
            "rosbag2_bagfile_information:\n  relative_file_paths: &a ["
            + ",".join(["x"] * 10)
            + "]\n  custom_data: {"
            + ", ".join(f"k{i}: *a" for i in range(10))
            + "}\n"
        ),
        True,
    )
    yield (
        "metadata lies about counts",
        with_meta(meta.replace("message_count:", "message_count: 99999999999999 #")),
        True,
    )
    yield (
        "metadata custom_data not JSON",
        with_meta(
            meta.replace("custom_data:", "custom_data:\n    task: '{\"door_set\": [[[[' \n    x:")
        ),
        True,
    )
    yield (
        "metadata a directory",
        lambda d: (
            lambda b: (
                shutil.rmtree(b / "metadata.yaml", True),
                (b / "metadata.yaml").unlink(),
                (b / "metadata.yaml").mkdir(),
                b,
            )[-1]
        )(copy(d)),
        False,
    )
    yield (
        "a stray .mcap beside",
        lambda d: (lambda b: (write(b / "stray.mcap", b"not an mcap"), b)[-1])(copy(d)),
        True,
    )
    yield ("a directory of nothing", lambda d: (d / "empty").mkdir() or (d / "empty"), False)
    # a bag's task, edited: the analysis runs its baselines in it
    for task in (
        '{\\"door_set\\": \\"none\\"}',
        '{\\"reflex_drive_gain\\": \\"fast\\"}',
        '{\\"home_jitter\\": [1, 2]}',
        "[1]",
        '{\\"nope\\": 1}',
        '{\\"ir_noise_scale\\": -1e999}',
    ):
        yield (f"task {task}", with_meta(_with_task(meta, task)), False)
    # decompression bombs: zstd and lz4, above the bound and (for memory) just under it
    message = [(events, "std_msgs/msg/String", string_cdr('{"event": "lap_start"}'))]
    yield (
        "zstd bomb 200 MB",
        lambda d: mcap_file(d / "bag.mcap", message, chunk=zstd_bomb(200 * 2**20)),
        False,
    )
    yield (
        "lz4 bomb 200 MB",
        lambda d: mcap_file(d / "bag.mcap", message, "lz4", chunk=lz4_bomb(200 * 2**20)),
        False,
    )
    yield (
        "zstd bomb unfinished",
        lambda d: _cut_summary(mcap_file(d / "bag.mcap", message, chunk=zstd_bomb(200 * 2**20))),
        False,
    )
    yield (
        "zstd 120 MB, under the bound",
        lambda d: mcap_file(d / "bag.mcap", message, chunk=zstd_bomb(120 * 2**20)),
        False,
    )
    yield (
        "chunk declares 2**60 bytes",
        lambda d: _declare(mcap_file(d / "bag.mcap", message), 2**60),
        False,
    )


def _with_task(meta: str, task: str) -> str:
    import re

    return (
        re.sub(r"task: '[^']*'", "task: '" + task.replace('\\"', '"') + "'", meta)
        if "task: '" in meta
        else re.sub(r'task: "(?:[^"\\]|\\.)*"', f'task: "{task}"', meta)
    )


def _cut_summary(file: Path) -> Path:
    """The file up to the end of its last chunk (what a killed writer leaves)."""
    from mcap.reader import make_reader

    with file.open("rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    end = max(c.chunk_start_offset + c.chunk_length for c in chunks)
    file.write_bytes(file.read_bytes()[:end])
    old = time.time() - 120
    os.utime(file, (old, old))
    return file


def _declare(file: Path, size: int) -> Path:
    from mcap.reader import make_reader

    with file.open("rb") as stream:
        chunk = make_reader(stream).get_summary().chunk_indexes[0]
    with file.open("r+b") as stream:
        stream.seek(chunk.chunk_start_offset + 9 + 16)
        stream.write(size.to_bytes(8, "little"))
    return file


# run directories, checkpoints, agents, ablations, sweeps, studies ----------------------------


def json_mutations(rng: random.Random, text: str) -> list[tuple[str, str, bool]]:
    """(name, new text, maybe_ok) of a JSON file's text."""
    out = [
        ("empty", "", False),
        ("nested 100000 deep", "[" * 100000 + "]" * 100000, False),
        ("an object 100000 deep", '{"a":' * 100000 + "1" + "}" * 100000, False),
        ("a list", "[1, 2]", False),
        ("null", "null", False),
        ("an int of 5000 digits", "7" * 5000, False),
        ("not UTF-8", "\udcff" + text, False),
    ]
    for _ in range(1):
        cut = rng.randrange(1, max(2, len(text)))
        out.append((f"truncated at {cut}", text[:cut], False))
    return out


def csv_mutations(rng: random.Random, text: str) -> list[tuple[str, str, bool]]:
    lines = text.splitlines()
    header = lines[0] if lines else ""
    out = [
        ("empty", "", False),
        ("header only", header + "\n", True),
        (
            "a cell not a number",
            "\n".join([header, ",".join(["x"] * len(header.split(",")))]) + "\n",
            False,
        ),
        ("a row too short", "\n".join([header, "1"]) + "\n", False),
        (
            "NaN everywhere",
            "\n".join([header, ",".join(["nan"] * len(header.split(",")))]) + "\n",
            True,
        ),
        (
            "an int of 5000 digits",
            "\n".join([header, ",".join(["9" * 5000] * len(header.split(",")))]) + "\n",
            True,
        ),
        (
            "1e999 everywhere",
            "\n".join([header, ",".join(["1e999"] * len(header.split(",")))]) + "\n",
            True,
        ),
        ("a NUL byte", text.replace(",", "\0,", 1), True),
        ("not UTF-8", "\udcff" + text, False),
    ]
    cut = rng.randrange(1, max(2, len(text)))
    out.append((f"truncated at {cut}", text[:cut], True))
    return out


def write_text(path: Path, text: str) -> None:
    path.write_bytes(text.encode("utf-8", "surrogateescape"))


def _npz(**arrays: np.ndarray) -> bytes:
    import io

    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _zip(members: dict[str, bytes]) -> bytes:
    import io
    import zipfile

    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return buffer.getvalue()


def _forge_arrays(run: Path, npz: Path, data: bytes) -> None:
    """Replace a checkpoint's arrays file and make both records name its hash (a forger)."""
    import hashlib

    npz.write_bytes(data)
    sha = hashlib.sha256(data).hexdigest()

    def edit(meta: dict[str, Any]) -> None:
        if meta["arrays_file"] == npz.name:
            meta["arrays_sha256"] = sha

    for name in ("checkpoint.json", "checkpoint.prev.json"):
        forge(run / name, edit)


def forge(meta_path: Path, edit: Callable[[dict[str, Any]], None]) -> None:
    """Edit a checkpoint record and recompute its own hash (a forger's edit)."""
    from tmaze_evolver.checkpoint import _record_sha256

    meta = json.loads(meta_path.read_text())
    edit(meta)
    meta["record_sha256"] = _record_sha256(meta)
    meta_path.write_text(json.dumps(meta))


def base_bag(path: Path, n: int = 60) -> Path:
    """A finished bag of one trial, as `tmaze demo` records one (its task in the metadata)."""
    from tmaze_analysis.bag import write_trial_bag
    from tmaze_analysis.records import TrialRecord
    from tmaze_sim.task_config import TaskConfig

    rng = np.random.default_rng(3)
    events = [
        {"event": "episode_start", "step": 0, "seed": 3},
        {"event": "reward", "step": n // 2, "arm": 1, "repeat": False},
        {"event": "episode_end", "step": n - 1, "fitness": 1.0, "rewards": 1, "repeats": 0,
         "reward_visits": 1, "routes_completed": 0, "reward_sequence": [1]},
    ]  # fmt: skip
    trial = TrialRecord(
        seed=3,
        pose=np.column_stack([rng.uniform(0.2, 1.4, n), rng.uniform(0.2, 1.0, n), np.zeros(n)]),
        twist=rng.normal(size=(n, 2)),
        ranges=rng.uniform(0.0, 0.05, (n, 8)),
        accel=rng.normal(size=(n, 3)),
        images=rng.integers(0, 256, (n, 8, 10), dtype=np.uint8),
        wheel=rng.normal(size=(n, 2)),
        activity=rng.uniform(0, 1, (n, 50)),
        events=events,
        t0_ns=10**9,
        metadata={"agent": "a", "max_steps": n, "trial_seed": 3, "task": TaskConfig().to_dict()},
    )
    return write_trial_bag(path, trial)


@dataclass
class Bases:
    root: Path
    genome: Path
    bag: Path
    evo: Path
    ablation: Path
    sweep: Path
    agents: Path
    sweep_argv: list[str]


def build_bases(worker: Worker, root: Path) -> Bases:
    from tmaze_controller.genome import save_genome

    root.mkdir(parents=True)
    genome = save_genome(root / "genome.npy", np.random.default_rng(0).normal(0, 0.1, 7150))
    bag = base_bag(root / "bag")
    evo, ablation, sweep = root / "evo", root / "ablation", root / "sweep"
    sweep_argv = ["sweep", "--trials", "2", "--preset", "smoke", "--quiet"]
    for argv in (
        ["evolve", "--preset", "smoke", "--generations", "2", "--out", str(evo)],
        ["ablate", "--genome", str(genome), "--trials", "1", "--steps", "5", "--quiet",
         "--out", str(ablation)],
        [*sweep_argv, "--out", str(sweep)],
    ):  # fmt: skip
        result = worker.run(argv, root / "setup", limit_s=SETUP_LIMIT_S)
        assert result["rc"] == 0, result["stderr"][-2000:]
    agents = root / "agents"
    shutil.copytree(REPO / "config" / "agents" / "paper", agents)
    return Bases(root, genome, bag, evo, ablation, sweep, agents, sweep_argv)


def blocked_out(d: Path) -> str:
    """An --out that cannot be created: an input read without error ends at it, cheaply."""
    write(d / "blocker", b"")
    return str(d / "blocker" / "out")


def generate(
    rng: random.Random, bases: Bases
) -> Iterator[tuple[str, str, Callable[[Path], list[str]], bool]]:
    """(category, name, make(case dir) -> argv, maybe_ok) for every case."""
    short = ["--steps", "2", "--quiet", "--out"]
    genome_commands = [
        lambda f, d: ["trial", "--genome", str(f), "--steps", "1"],
        lambda f, d: ["demo", "--genome", str(f), "--trials", "1", *short, blocked_out(d)],
        lambda f, d: ["ablate", "--genome", str(bases.genome), str(f), "--trials", "1", *short,
                      blocked_out(d)],
    ]  # fmt: skip
    for category, cases, suffix in (
        ("genome .npy", genome_npy_cases(rng, bases.root), ".npy"),
        ("genome .json", genome_json_cases(rng, bases.root), ".json"),
    ):
        for k, (name, data, maybe_ok) in enumerate(cases):
            command = genome_commands[0 if k % 4 else (k // 4) % 3]

            def make(
                d: Path,
                data: Callable[[Path], bytes] = data,
                command: Any = command,
                suffix: str = suffix,
            ) -> list[str]:
                f = write(d / f"genome{suffix}", data(d))
                return command(f, d)

            yield category, name, make, maybe_ok

    # bags, through every command that reads one
    bag_commands = [
        lambda b, d: ["analyze", str(b), "--quiet", "--train", "1", "--out", blocked_out(d)],
        lambda b, d: ["bag", "recover", str(b)],
        lambda b, d: ["replay", str(b), "--wait", "0", "--no-reset", "--rate", "1000"],
        lambda b, d: ["layout", "--bag", str(b)],
    ]
    for k, (name, make_bag, maybe_ok) in enumerate(bag_cases(rng, bases.bag)):
        heavy = "bomb" in name or "declares" in name or "under the bound" in name
        # what only the analysis reads: the messages' types and content, the recorded task
        content = name.startswith(("task", "/odom", "events", "a type", "a schema"))
        for j, command in enumerate(bag_commands):
            if content and j != 0:
                continue
            if not heavy and not content and j != k % len(bag_commands):
                continue  # one command each; the bombs through every one that inflates
            if heavy and j == 3:
                continue  # the layout reads the channels only
            # recover keeps a finished file as it is, unread: a bomb in one harms no one
            kept = j == 1 and heavy and "unfinished" not in name
            name_j = f"{name} ({('analyze', 'bag', 'replay', 'layout')[j]})"

            def make(d: Path, make_bag: Any = make_bag, command: Any = command) -> list[str]:
                return command(make_bag(d), d)

            # a bag every reader may find readable: a recover may finish it, a replay play it
            yield "bag", name_j, make, maybe_ok or kept

    # checkpoints: tmaze evolve --resume
    evolve = ["evolve", "--preset", "smoke", "--generations", "2", "--resume"]
    latest, previous = "checkpoint.json", "checkpoint.prev.json"

    def on_run(edit: Callable[[Path], None]) -> Callable[[Path], list[str]]:
        def make(d: Path) -> list[str]:
            shutil.copytree(bases.evo, d / "evo")
            edit(d / "evo" / "run_0")
            return [*evolve, "--out", str(d / "evo")]

        return make

    meta_text = (bases.evo / "run_0" / latest).read_text()
    for which in ((latest,), (latest, previous)):
        for name, text, _ in json_mutations(rng, meta_text):
            yield (
                "checkpoint",
                f"{'+'.join(which)} {name}",
                on_run(lambda r, t=text, w=which: [write_text(r / f, t) for f in w] and None),
                len(which) == 1,
            )
        for field_name, value in (("generation", 999), ("best_fitness", 99.0), ("generation", -1)):

            def edited(
                r: Path, f: str = field_name, v: Any = value, w: tuple[str, ...] = which
            ) -> None:
                for name in w:
                    meta = json.loads((r / name).read_text())
                    meta["state"]["strategy"][f] = v
                    (r / name).write_text(json.dumps(meta))

            yield (
                "checkpoint",
                f"{'+'.join(which)} {field_name} edited to {value}",
                on_run(edited),
                len(which) == 1,
            )
    forged_states: list[tuple[str, Callable[[dict[str, Any]], None]]] = [
        ("generation 999", lambda m: m["state"]["strategy"].update(generation=999)),
        ("generation -5", lambda m: m["state"]["strategy"].update(generation=-5)),
        ("generation a string", lambda m: m["state"]["strategy"].update(generation="7")),
        ("generation 1e308", lambda m: m["state"]["strategy"].update(generation=1e308)),
        ("best_fitness a list", lambda m: m["state"]["strategy"].update(best_fitness=[1])),
        ("best_fitness a string", lambda m: m["state"]["strategy"].update(best_fitness="x")),
        ("best_generation 999", lambda m: m["state"]["strategy"].update(best_generation=999)),
        ("rng_state a list", lambda m: m["state"]["strategy"].update(rng_state=[1])),
        ("elapsed_s null", lambda m: m["state"].update(elapsed_s=None)),
        ("no state keys", lambda m: m.update(state={})),
        ("state of nulls", lambda m: m.update(state=dict.fromkeys(m["state"]))),
        ("config of another run", lambda m: m["config"].update(seed=12345)),
        ("arrays file ../../x", lambda m: m.update(arrays_file="../../../etc/passwd")),
        ("arrays hash null", lambda m: m.update(arrays_sha256=None)),
    ]
    for name, edit in forged_states:

        def forged(r: Path, edit: Any = edit) -> None:
            for f in (latest, previous):
                forge(r / f, edit)

        yield "checkpoint", f"forged: {name}", on_run(forged), False

    def arrays_edit(kind: str) -> Callable[[Path], None]:
        def edit(r: Path) -> None:
            for npz in r.glob("checkpoint-*.npz"):
                if kind == "removed":
                    npz.unlink()
                elif kind == "truncated":
                    npz.write_bytes(npz.read_bytes()[: len(npz.read_bytes()) // 2])
                elif kind == "random":
                    npz.write_bytes(random.Random(1).randbytes(4096))
                elif kind == "forged missing arrays":  # the hashes made to match
                    _forge_arrays(r, npz, _npz(nothing=np.zeros(1)))
                elif kind == "forged huge shape":
                    header = "{'descr': '<f8', 'fortran_order': False, 'shape': (2**40,), }"
                    _forge_arrays(r, npz, _zip({"population.npy": npy_with_header(header)}))

        return edit

    for kind in ("removed", "truncated", "random", "forged missing arrays", "forged huge shape"):
        yield "checkpoint", f"arrays {kind}", on_run(arrays_edit(kind)), False
    csv_text = (bases.evo / "run_0" / "generations.csv").read_text()
    for name, text, _ in csv_mutations(rng, csv_text):
        yield (
            "checkpoint",
            f"generations.csv {name}",
            on_run(lambda r, t=text: write_text(r / "generations.csv", t)),
            True,
        )
    for name, text, _ in json_mutations(rng, (bases.evo / "run_0" / "config.json").read_text()):
        yield (
            "checkpoint",
            f"config.json {name}",
            on_run(lambda r, t=text: write_text(r / "config.json", t)),
            True,
        )

    # agent directories (reproduce --agents) and run directories (analyze --runs)
    def on_agents(edit: Callable[[Path], None], command: str) -> Callable[[Path], list[str]]:
        def make(d: Path) -> list[str]:
            shutil.copytree(bases.agents, d / "agents")
            edit(d / "agents" / "run_0")
            if command == "reproduce":
                return [
                    "reproduce",
                    "--preset",
                    "smoke",
                    "--quiet",
                    "--agents",
                    str(d / "agents"),
                    "--out",
                    blocked_out(d),
                ]
            return [
                "analyze",
                str(bases.bag),
                "--quiet",
                "--runs",
                str(d / "agents" / "run_0"),
                "--out",
                blocked_out(d),
            ]

        return make

    run0 = bases.agents / "run_0"
    edits: list[tuple[str, Callable[[Path], None], bool]] = []
    for f in ("config.json", "validation.json", "provenance.json", "agent_genome.json"):
        for name, text, _ in json_mutations(rng, (run0 / f).read_text())[:4]:
            edits.append(
                (f"{f} {name}", lambda r, f=f, t=text: write_text(r / f, t), f == "provenance.json")
            )
        edits.append((f"{f} removed", lambda r, f=f: (r / f).unlink(), f != "agent_genome.json"))
    for name, text, ok in csv_mutations(rng, (run0 / "generations.csv").read_text()):
        edits.append(
            (f"generations.csv {name}", lambda r, t=text: write_text(r / "generations.csv", t), ok)
        )
    config = json.loads((run0 / "config.json").read_text())
    for key, value in (
        ("task", {"door_set": "none"}),
        ("task", [1]),
        ("task", {"home_jitter": "x"}),
        ("ga", None),
        ("max_steps", -1),
        ("max_steps", "many"),
        ("task", {"nope": 1}),
    ):
        edited = json.dumps({**config, key: value})
        edits.append(
            (
                f"config.json {key}={value}",
                lambda r, t=edited: write_text(r / "config.json", t),
                False,
            )
        )
    edits.append(("run_0 a file", lambda r: (shutil.rmtree(r), r.write_text("")), False))
    for k, (name, edit, ok) in enumerate(edits):
        command = "reproduce" if k % 2 == 0 else "analyze"
        yield "agent/run directory", f"{name} ({command})", on_agents(edit, command), ok

    # an ablation directory (analyze --ablation)
    trials_csv = (bases.ablation / "ablation_trials.csv").read_text()
    for name, text, ok in csv_mutations(rng, trials_csv):

        def ablated(d: Path, t: str = text) -> list[str]:
            shutil.copytree(bases.ablation, d / "abl")
            write_text(d / "abl" / "ablation_trials.csv", t)
            return [
                "analyze",
                str(bases.bag),
                "--quiet",
                "--ablation",
                str(d / "abl"),
                "--out",
                blocked_out(d),
            ]

        yield "agent/run directory", f"ablation_trials.csv {name}", ablated, ok

    # the sweep's and the study's configurations
    def on_sweep(rel: str, text: str) -> Callable[[Path], list[str]]:
        def make(d: Path) -> list[str]:
            shutil.copytree(bases.sweep, d / "sweep")
            for f in (d / "sweep").glob(rel):
                write_text(f, text)
            return [*bases.sweep_argv, "--out", str(d / "sweep")]

        return make

    cell = next((bases.sweep / "cells").glob("*.json")).read_text()
    for name, text, _ in json_mutations(rng, (bases.sweep / "sweep.json").read_text()):
        yield "configuration", f"sweep.json {name}", on_sweep("sweep.json", text), False
    for name, text, _ in json_mutations(rng, cell):
        yield "configuration", f"sweep cell {name}", on_sweep("cells/*.json", text), False
    parsed = json.loads(cell)
    for key in list(parsed)[:4]:
        needed = key in ("perfect", "memoryless", "blind", "memory_worth")  # what the table reads
        yield (
            "configuration",
            f"sweep cell without {key}",
            on_sweep("cells/*.json", json.dumps({k: v for k, v in parsed.items() if k != key})),
            not needed,
        )
    yield "configuration", "sweep cell a list", on_sweep("cells/*.json", "[]"), False
    yield (
        "configuration",
        "sweep cell fitness a string",
        on_sweep("cells/*.json", json.dumps({**parsed, "memory_worth": "x"})),
        False,
    )

    from tmaze_study.study import study_for

    study_text = json.dumps(json.loads(json.dumps(study_for("smoke").to_dict())))
    for name, text, _ in [
        *json_mutations(rng, study_text),
        ("evolution a list", study_text.replace('"evolution": {', '"evolution": [{', 1), False),
    ]:

        def study(d: Path, t: str = text) -> list[str]:
            write_text(write(d / "study" / "study.json", b""), t)
            return ["reproduce", "--preset", "smoke", "--quiet", "--out", str(d / "study")]

        yield "configuration", f"study.json {name}", study, False


# Through the real `tmaze` entry point too: its start-up, its one line, its memory.
SUBPROCESS_CASES = (
    "header shape (2**40,) <f8",
    "nested 100000 deep",
    "zstd bomb 200 MB (analyze)",
    "checkpoint.json+checkpoint.prev.json generation edited to 999",
)


@pytest.fixture(scope="module")
def worker() -> Iterator[Worker]:
    w = Worker()
    yield w
    w.close()


def test_every_file_the_cli_reads_fuzzed(worker: Worker, tmp_path: Path) -> None:
    print(f"file fuzz: TMAZE_FUZZ_SEED={SEED}")
    started = time.monotonic()
    rng = random.Random(SEED)
    bases = build_bases(worker, tmp_path / "bases")
    cases: list[Case] = []
    for k, (category, name, make, maybe_ok) in enumerate(generate(rng, bases)):
        d = tmp_path / "cases" / str(k)
        d.mkdir(parents=True)
        argv = make(d)
        case = Case(category, name, argv, maybe_ok, subprocess=name in SUBPROCESS_CASES)
        if case.subprocess:
            case.result = run_subprocess(argv, d)
        else:
            case.result = worker.run(argv, d)
        cases.append(case)
    failed = [(c, p) for c in cases if (p := c.problem()) is not None]
    counts = Counter(c.category for c in cases)
    bad = Counter(c.category for c, _ in failed)
    print(f"{len(cases)} cases in {time.monotonic() - started:.1f} s "
          f"({sum(c.subprocess for c in cases)} through the `tmaze` subprocess)")  # fmt: skip
    for category, n in counts.items():
        print(f"  {category:22s} {n:4d} cases, {bad[category]} failed")
    slowest = max(cases, key=lambda c: c.result["seconds"])
    largest = max(cases, key=lambda c: c.result["max_rss_mb"])
    print(f"  slowest: {slowest.name} {slowest.result['seconds']:.1f} s; largest: "
          f"{largest.name} {largest.result['max_rss_mb']:.0f} MB")  # fmt: skip
    if report := os.environ.get("TMAZE_FUZZ_REPORT"):
        Path(report).write_text(json.dumps(
            [{"category": c.category, "name": c.name, "argv0": c.argv[0], "problem": c.problem(),
              "rc": c.result["rc"], "seconds": c.result["seconds"],
              "max_rss_mb": c.result["max_rss_mb"],
              "stderr_tail": c.result["stderr"][-400:]} for c in cases], indent=1))  # fmt: skip
    assert not failed, f"seed {SEED}: {len(failed)} of {len(cases)} cases failed:\n" + "\n".join(
        f"  [{c.category}] {c.name}: tmaze {' '.join(c.argv[:2])} ...: {p}" for c, p in failed[:60]
    )
