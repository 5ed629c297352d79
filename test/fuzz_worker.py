"""A fork server for test_file_fuzz: imports the command line once, then runs each case's
`tmaze_cli.main.main(argv)` in a forked child, as the `tmaze` entry point would run it, under a
time limit and an address-space limit, and reports its exit status, stderr, time and memory.

Protocol: one JSON object per line on stdin, {"argv": [...], "cwd": DIR, "limit_s": S}; one
JSON object per line on stdout, {"rc", "signal", "stderr", "seconds", "max_rss_mb",
"base_rss_mb"}. A child still running at its limit is killed (SIGALRM, whose default action
ends it, C code included): "signal" names it.
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import signal
import sys
import time

HEADROOM_BYTES = 2 * 1024**3  # the address space a case may add to the worker's


def _vm_size() -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def _rss_mb() -> float:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return 0.0


def _child(argv: list[str], cwd: str, limit_s: float) -> None:
    os.chdir(cwd)
    err = os.open("stderr.txt", os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    out = os.open("stdout.txt", os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.dup2(out, 1)
    os.dup2(err, 2)
    limit = _vm_size() + HEADROOM_BYTES
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    signal.alarm(max(1, int(limit_s + 0.999)))
    from tmaze_cli.main import main

    code = 1
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # what main lets through: a traceback, as the entry point prints it
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def serve() -> None:
    # What a command imports before it reads its files, loaded once for every case.
    import importlib

    import tmaze_analysis.agents
    import tmaze_analysis.bag
    import tmaze_analysis.curves  # noqa: F401
    import tmaze_cli.main
    import tmaze_evolver.run  # noqa: F401
    import tmaze_study.ablation_run
    import tmaze_study.demo
    import tmaze_study.study
    import tmaze_study.sweep  # noqa: F401

    for heavy in (
        "tmaze_analysis.report",  # scipy, matplotlib: what tmaze analyze imports before reading
        "tmaze_analysis.figures",
        "tmaze_analysis.baselines",
        "matplotlib.pyplot",
        "rclpy",
        "rclpy.executors",
        "tmaze_ros.replay",  # tmaze replay's player
    ):
        with contextlib.suppress(ImportError):
            importlib.import_module(heavy)
    tmaze_cli.main.build_parser()
    print(json.dumps({"ready": True, "base_rss_mb": _rss_mb()}), flush=True)
    for line in sys.stdin:
        case = json.loads(line)
        base = _rss_mb()
        started = time.monotonic()
        pid = os.fork()
        if pid == 0:
            _child(case["argv"], case["cwd"], case["limit_s"])
        _, status, usage = os.wait4(pid, 0)
        seconds = time.monotonic() - started
        with open(os.path.join(case["cwd"], "stderr.txt"), errors="replace") as f:
            stderr = f.read()
        print(
            json.dumps(
                {
                    "rc": os.waitstatus_to_exitcode(status),
                    "signal": signal.Signals(os.WTERMSIG(status)).name
                    if os.WIFSIGNALED(status)
                    else None,
                    "stderr": stderr,
                    "seconds": seconds,
                    "max_rss_mb": usage.ru_maxrss / 1024,
                    "base_rss_mb": base,
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    serve()
