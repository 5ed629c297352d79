"""SIGINT and SIGTERM at random moments of a node's start-up end it at once, cleanly.

`sim_node`, `controller_node` and `recorder_node` are started as `ros2 run` starts them (the
console script) or as `tmaze up --processes` and the tests do (``python -c "from
tmaze_ros.nodes.sim_node import main; ..."``), and sent one signal at a moment drawn from their
start-up (interpreter, imports, rclpy, the node's construction, a little past "up"), and the
first two once during numba's first compile (a fresh cache). Each must end within `END_S`
(scaled, test/timeouts.py) with a clean status, and the recorder leave no bag or a whole one:

- 0: the node's own handler stopped it (`tmaze_ros.startup` during start-up, the spin after);
- minus the signal: the interpreter's default, before any Python code of this project ran;
- for SIGINT only, 1 with the interpreter's own KeyboardInterrupt out of its start (site, the
  ROS wheels' bootstrap .pth), before any tmaze module was imported: outside the project's
  reach.

The seed is printed; TMAZE_STARTUP_SEED=N repeats a run.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from timeouts import scaled, wait_until

pytest.importorskip("rclpy")
pytestmark = pytest.mark.slow

END_S = 1.0  # signal to exit, idle machine (scaled)
UP_S = 120.0  # start to "up", deadline (scaled); a cold compile takes 15 to 60 s
CASES_PER_NODE = 8
UP_LINES = {  # the controller is started without a genome
    "sim_node": "simulator up",
    "controller_node": "no genome",
    "recorder_node": "recording",
}
MCAP_MAGIC = b"\x89MCAP0\r\n"
BIN = Path(sys.executable).parent


def command(node: str, console_script: bool) -> list[str]:
    if console_script:
        return [str(BIN / node)]
    module = f"tmaze_ros.nodes.{node}"
    return [sys.executable, "-c", f"import sys; from {module} import main; sys.exit(main())"]


def start(node: str, console_script: bool, log: Path, env: dict[str, str]) -> subprocess.Popen:
    args = ["--ros-args", "-p", "autostart:=false"] if node == "sim_node" else ["--ros-args"]
    if node == "recorder_node":
        args = ["--output", str(log.with_suffix(".bag")), "--ros-args"]
    with log.open("wb") as out:
        return subprocess.Popen(
            [*command(node, console_script), *args],
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
            preexec_fn=as_from_a_terminal,
        )


def as_from_a_terminal() -> None:
    """SIGINT as a shell's foreground command has it: a suite started as a script's background
    job inherits it ignored, and before the node's first line runs only the default can act."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def bag_problem(bag: Path) -> str | None:
    """What is wrong with a recorder's bag after a signal: none at all is fine (stopped before it
    was opened), else it must be whole (metadata, every file closed) and readable."""
    if not bag.exists():
        return None
    cut = [f.name for f in sorted(bag.glob("*.mcap")) if not f.read_bytes().endswith(MCAP_MAGIC)]
    if cut or not (bag / "metadata.yaml").exists():
        return f"bag left unfinished: {cut or 'no metadata.yaml'}"
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        sum(1 for _ in reader.messages())
    return None


def seconds_to_up(node: str, tmp_path: Path) -> float:
    """How long this node takes to come up here and now (numba's cache warm)."""
    log = tmp_path / f"{node}-up.log"
    began = time.monotonic()
    proc = start(node, True, log, dict(os.environ))
    try:
        up = wait_until(lambda: UP_LINES[node] in log.read_text() or proc.poll() is not None, UP_S)
        assert up and proc.poll() is None, log.read_text()
        return time.monotonic() - began
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=scaled(30))


def interrupt(proc: subprocess.Popen, sig: signal.Signals) -> float:
    """Send ``sig``; seconds until the process ended (killed after the deadline)."""
    sent = time.monotonic()
    proc.send_signal(sig)
    try:
        proc.wait(timeout=scaled(END_S) + 5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    return time.monotonic() - sent


def verdict(sig: signal.Signals, status: int, output: str) -> str | None:
    """What is wrong with this exit, None if it is clean (see the module's docstring)."""
    if status in (0, -sig):
        return None
    interpreter_own = "KeyboardInterrupt" in output and "tmaze" not in output
    if sig == signal.SIGINT and status == 1 and interpreter_own:
        return None
    return f"exit status {status}"


def category(status: int, output: str) -> str:
    if status == 0:
        return "0, during start-up" if "during start-up" in output else "0, after up"
    return f"{status}, interpreter's default"


@pytest.mark.parametrize("node", ["sim_node", "controller_node", "recorder_node"])
def test_a_signal_at_any_moment_of_start_up_ends_the_node(node, tmp_path):
    seed = int(os.environ.get("TMAZE_STARTUP_SEED", random.SystemRandom().randrange(10**6)))
    print(f"seed {seed} (TMAZE_STARTUP_SEED={seed} repeats it)")
    rng = random.Random(seed)
    up_s = seconds_to_up(node, tmp_path)
    failures, seen, slowest = [], Counter(), 0.0
    for k in range(CASES_PER_NODE):
        sig = rng.choice([signal.SIGINT, signal.SIGTERM])
        console_script = rng.random() < 0.5
        at = rng.uniform(0.0, 1.1 * up_s)
        log = tmp_path / f"{node}-{k}.log"
        proc = start(node, console_script, log, dict(os.environ))
        time.sleep(max(0.0, at - 0.005))  # the moment itself is what is drawn: nothing to wait for
        took = interrupt(proc, sig)
        output = log.read_text(errors="replace")
        slowest = max(slowest, took)
        seen[category(proc.returncode, output)] += 1
        why = verdict(sig, proc.returncode, output)
        if node == "recorder_node":
            why = why or bag_problem(log.with_suffix(".bag"))
        if took > scaled(END_S):
            why = f"ended {took:.2f} s after the signal" + (f", {why}" if why else "")
        if why:
            how = "console script" if console_script else "python -c"
            failures.append(f"{sig.name} at {at:.2f} s ({how}): {why}\n{output[-1500:]}")
    print(f"{node}: up in {up_s:.1f} s; exits {dict(seen)}; slowest {slowest:.2f} s")
    assert not failures, f"seed {seed}:\n" + "\n".join(failures)


@pytest.mark.parametrize("node", ["sim_node", "controller_node"])
def test_a_signal_during_the_first_compile_ends_the_node(node, tmp_path):
    """A fresh numba cache, as after an install: the node announces the compile and how long it
    takes, and a signal during it ends the node at once."""
    seed = int(os.environ.get("TMAZE_STARTUP_SEED", random.SystemRandom().randrange(10**6)))
    print(f"seed {seed} (TMAZE_STARTUP_SEED={seed} repeats it)")
    rng = random.Random(seed)
    sig = rng.choice([signal.SIGINT, signal.SIGTERM])
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    log = tmp_path / "compile.log"
    proc = start(node, True, log, env)
    try:
        notice = wait_until(lambda: "numba compiles" in log.read_text() or proc.poll(), UP_S)
        text = log.read_text()
        assert notice and proc.poll() is None, text
        assert "s; later starts load them" in text, text  # the expected duration, announced
        # into the compile: the controller's few kernels compile in about a second
        time.sleep(rng.uniform(0.0, 0.2))
        took = interrupt(proc, sig)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    output = log.read_text(errors="replace")
    print(f"{node}: {sig.name} during the compile: exit {proc.returncode} after {took:.2f} s")
    assert "compiled in" not in output, "the compile ended before the signal: no case"
    assert verdict(sig, proc.returncode, output) is None, output
    assert took <= scaled(END_S), f"ended {took:.2f} s after {sig.name}\n{output}"
