"""SIGINT and SIGTERM while a node starts: the node ends within a second, whatever it is doing.

A node's start-up is long and mostly not its own code: numpy, numba, MuJoCo and rclpy imports (2
to 5 s), rclpy's init, and on the first start after an install numba's compile (15 to 60 s).
The handlers are installed first, before any of it (`nodes/start.py`, what the console scripts
run, installs them before it imports the node's module; `entry.node_main` installs them where a
node's ``main`` is called directly; `nodes/__init__` installs them first in a process started
as ``python -c "from tmaze_ros.nodes.sim_node import main; ..."``), with only the standard
library imported:

- a signal during the imports ends the process at once, from the handler (an import that
  catches every exception would otherwise swallow it, and the node run on); one during
  `node_main`'s construction of the node raises `StartupInterrupted` in the main thread at its
  next Python instruction, and `node_main` catches it, takes down what was built and ends the
  process with status 0 (`stopped`: at once, without the interpreter's teardown of numba,
  MuJoCo and rclpy, which takes a second on a loaded machine), as a signal once the node spins
  ends it with 0;
- the interpreter runs Python handlers only between instructions, and a C call (an LLVM compile
  of one kernel, a DDS call) can hold it for seconds on a loaded machine; so the C-level handler
  also wakes a watchdog thread (`signal.set_wakeup_fd`), which ends the process with
  ``os._exit(0)`` if it is still alive `GRACE_S` after the signal;
- once the node spins, `StartupGuard.running` hands the signals to the node's own stop flag, and
  the watchdog stands down; the recorder hands them over before its construction (it opens its
  bag there), so that a signal at any moment after rclpy's init leaves its bag whole.

Before these handlers, in the first tens of milliseconds, the interpreter's defaults hold
(SIGTERM ends the process at once, SIGINT raises KeyboardInterrupt), through the ROS wheels'
bootstrap too, which re-executes the interpreter once (same process, same id).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import NoReturn

SIGNALS = (signal.SIGINT, signal.SIGTERM)
GRACE_S = 0.5  # after a start-up signal, how long the node has to end by itself


class StartupInterrupted(BaseException):
    """A SIGINT or SIGTERM came while the node was starting. A BaseException, so that no
    ``except Exception`` on the way (numba's compiler has several) swallows it."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


class StartupGuard:
    """The process's start-up handlers (one per process: `guard()`)."""

    def __init__(self, prog: str) -> None:
        self.prog = prog
        # True while node_main builds the node: a signal raises, so that it takes down what it
        # built; before (the imports) the handler ends the process itself, as an import may
        # swallow the exception (a bare except, a ctypes callback) and the signal be lost
        self.raising = False
        self.received: int | None = None
        self._on_signal: Callable[[], None] | None = None  # set once running
        self._lock = threading.Lock()
        read_fd, write_fd = os.pipe()
        os.set_blocking(write_fd, False)
        self._read_fd, self._write_fd = read_fd, write_fd
        self._previous = {sig: signal.getsignal(sig) for sig in SIGNALS}
        for sig in SIGNALS:
            signal.signal(sig, self._handle)
        self._previous_fd = signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
        threading.Thread(target=self._watch, name="startup-watchdog", daemon=True).start()

    def close(self) -> None:
        """Put back the handlers and the wakeup fd found, end the watchdog (for a process that
        goes on after `node_main`: a test calling it in its own process)."""
        global _GUARD
        with self._lock:
            self._on_signal = lambda: None  # not starting: the watchdog stands down
        for sig, old in self._previous.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)
        signal.set_wakeup_fd(self._previous_fd)
        os.close(self._write_fd)  # the watchdog reads the end of the pipe and returns
        if _GUARD is self:
            _GUARD = None

    @property
    def starting(self) -> bool:
        return self._on_signal is None

    def _handle(self, signum: int, frame: object) -> None:
        if self._on_signal is not None:
            self._on_signal()
            return
        if self.received is None:  # the first only: cleaning up is not interrupted again
            self.received = signum
            if not self.raising:  # importing: nothing built yet, nothing to take down
                stopped(self.prog, StartupInterrupted(signum))
            raise StartupInterrupted(signum)

    def _watch(self) -> None:
        while True:
            try:
                data = os.read(self._read_fd, 64)
            except OSError:
                return
            if not data:
                os.close(self._read_fd)
                return
            with self._lock:
                if not self.starting:
                    continue
            deadline = time.monotonic() + GRACE_S
            while time.monotonic() < deadline:
                time.sleep(0.02)
                with self._lock:
                    if not self.starting:
                        break
            else:
                name = signal.Signals(data[-1]).name if data[-1] in SIGNALS else "a signal"
                print(
                    f"{self.prog}: {name} during start-up; stopped (forced after {GRACE_S} s)",
                    file=sys.stderr,
                    flush=True,
                )
                os._exit(0)

    def running(self, on_signal: Callable[[], None]) -> bool:
        """From now on a signal calls ``on_signal`` (the node's stop flag), or False if one came
        already (the caller stops at once)."""
        with self._lock:
            self._on_signal = on_signal
        return self.received is None


def stopped(prog: str, why: StartupInterrupted) -> NoReturn:
    """End the process after a start-up signal: say so, exit 0 without the interpreter's teardown
    (nothing is running yet that has anything to save)."""
    print(f"{prog}: {why} during start-up; stopped", file=sys.stderr)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


_GUARD: StartupGuard | None = None


def guard(prog: str) -> StartupGuard:
    """The process's start-up guard, installed on the first call (main thread only)."""
    global _GUARD
    if _GUARD is None:
        _GUARD = StartupGuard(prog)
    return _GUARD
