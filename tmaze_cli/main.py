"""The `tmaze` command line: one subcommand per job (docs/design.md §11).

Each subcommand lives in its own module `tmaze_cli/cmd_<name>.py` with
`register(subparsers)`, which adds its parser and sets `func`; `COMMANDS` lists them in the
order `tmaze --help` shows. Heavy imports happen inside the commands, so `--help` is instant.

Errors: a user's mistake (a bad option or value; a file or directory that is missing, exists,
or cannot be created, read or written; a corrupt or mismatching checkpoint, bag or genome; a ROS
graph that is not up) ends in one line, ``tmaze COMMAND: error: ...``, that names the cause and
the fix. Tracebacks only with ``tmaze --debug``. Exit statuses (EXIT_STATUSES): 0 done, 1 an
internal error (a bug), 2 a user error, 130 interrupted (or stopped at a checkpoint).

SIGTERM stops a command as SIGINT (Ctrl-C) does, with exit status 130: `tmaze evolve` and
`tmaze up` catch both themselves (a checkpoint; the graph closed), every other command is
interrupted where it is. Their output files are written whole or not at all (a temporary file
moved into place, or a half-written trial bag removed), so an interrupted command leaves the files
it had finished and none that is cut short.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import signal
import sys
import threading
from collections.abc import Callable
from typing import Any, TextIO

from tmaze_contract.env import apply_defaults
from tmaze_sim.errors import UserError

EXIT_OK, EXIT_INTERNAL, EXIT_USER, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_STATUSES = {
    EXIT_OK: "done",
    EXIT_INTERNAL: "internal error (a bug: rerun with --debug and report the traceback)",
    EXIT_USER: "user error: a bad option or value, file, directory, checkpoint, bag or genome, "
    "or a ROS graph that is not up (the message says which, and how to fix it)",
    EXIT_INTERRUPTED: "interrupted (evolution stops at a checkpoint; rerun with --resume)",
}
# A user error: UserError (GenomeError and the task's and configuration's checks among them), an
# OSError, and the error types of modules a command may have imported, looked up only if it did.
# Any other exception, a bare ValueError too, is a bug.
_USER_ERRORS = (
    ("tmaze_evolver.checkpoint", "CheckpointError"),
    ("tmaze_analysis.bag", "BagError"),
    ("tmaze_ros.ros_backend", "RosBackendError"),
)
# What to do about an OSError, by errno.
_OS_FIXES = {
    errno.ENOTDIR: "a part of this path is a file, not a directory; choose another path",
    errno.EISDIR: "it is a directory where a file was expected; name a file",
    errno.EACCES: "permission denied; choose a path you may write to, or change its permissions",
    errno.EPERM: "not permitted; choose a path you may write to, or change its permissions",
    errno.EROFS: "the file system is read-only; choose a path on a writable one",
    errno.ENOSPC: "the disk is full; free some space or choose another disk",
    errno.ENOENT: "no such file or directory; check the path",
    errno.EEXIST: "it exists already; remove it or choose another path",
}

COMMANDS = (
    "reproduce",
    "evolve",
    "construct",
    "dynamics",
    "sweep",
    "demo",
    "ablate",
    "analyze",
    "trial",
    "up",
    "replay",
    "layout",
    "bench",
    "bag",
    "maze",
    "doctor",
)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tmaze",
        description="Evolve recurrent-network e-puck controllers in a triple T-maze and "
        "analyse how they remember.",
        epilog="exit status: "
        + "; ".join(f"{code} {meaning}" for code, meaning in EXIT_STATUSES.items()),
    )
    p.add_argument(
        "--debug", action="store_true", help="show the traceback of an error, not one line"
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"tmaze_cli.cmd_{name}").register(sub)
    return p


def _is_user_error(exc: BaseException) -> bool:
    types: list[type] = [UserError, OSError]
    for module, name in _USER_ERRORS:
        if module in sys.modules:
            types.append(getattr(sys.modules[module], name))
    return isinstance(exc, tuple(types))


def error_line(exc: BaseException) -> str:
    """One line naming the cause of an error and, for a file system error, the fix."""
    if isinstance(exc, OSError) and exc.strerror and exc.errno in _OS_FIXES:
        where = exc.filename if exc.filename is not None else ""
        text = f"{where}: {_OS_FIXES[exc.errno]}" if where else _OS_FIXES[exc.errno]
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def _sigterm_interrupts(received: list[str]) -> Callable[[], None]:
    """Make SIGTERM raise KeyboardInterrupt in the main thread, as SIGINT does, the first one only
    (what follows is the interrupted command's bounded cleanup); returns what restores the
    handler before. A command that catches the signals itself (evolve, up) installs its own
    handler over this one for as long as it runs."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def handle(signum: int, frame: object) -> None:
        if not received:
            received.append(signal.Signals(signum).name)
            raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handle)

    def restore() -> None:
        signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)

    return restore


class _LineEnds:
    """sys.stderr, noting whether its last write ended a line, so that the command's last line
    (its error or interruption) never lands on the end of a progress bar, whichever way the bar
    was left (a signal can arrive while a bar is drawn or closed)."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.at_line_start = True

    def write(self, text: str) -> int:
        if text:
            self.at_line_start = text.endswith("\n")
        return self.stream.write(text)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)


def _last_line(stderr: _LineEnds, text: str) -> None:
    """Print `text` on a line of its own."""
    print(("" if stderr.at_line_start else "\n") + text, file=stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    apply_defaults()
    args = build_parser().parse_args(argv)
    received: list[str] = []
    restore = _sigterm_interrupts(received)
    stderr = _LineEnds(sys.stderr)
    sys.stderr = stderr
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        by = f" by {received[0]}" if received else ""
        _last_line(stderr, f"tmaze {args.command}: interrupted{by}")
        return EXIT_INTERRUPTED
    except Exception as exc:
        if args.debug:
            raise
        if _is_user_error(exc):
            _last_line(stderr, f"tmaze {args.command}: error: {error_line(exc)}")
            return EXIT_USER
        _last_line(
            stderr,
            f"tmaze {args.command}: internal error: {type(exc).__name__}: {error_line(exc)} "
            "(a bug: rerun with --debug for the traceback and report it)",
        )
        return EXIT_INTERNAL
    finally:
        sys.stderr = stderr.stream
        restore()


if __name__ == "__main__":
    sys.exit(main())
