"""A soak of the ROS graph: `sim_node`, `controller_node` and `recorder_node` as processes, in
lockstep, episode after episode for a given wall time, the recorder splitting its bag.

    .venv/bin/python test/soak.py --duration 1800 --out /tmp/soak   # the 30-minute soak
    TMAZE_SOAK_S=150 .venv/bin/pytest test/test_soak.py              # the slow tier's short one

The resident memory (VmRSS) of every node process and of this client is sampled every
``--sample-s`` seconds. At the end it checks, and exits 1 (printing why) if one fails:

- memory: no node's RSS grew by more than ``RSS_GROWTH_BOUND`` (MiB, plus ``RSS_GROWTH_FRACTION``
  of its size) between the end of the first episode (imports, the compile, the first bag file and
  DDS's buffers all in place) and the end of the soak;
- no lost step: every episode's outcome (fitness, steps, rewards, sequence) is the fast
  evaluator's for the same genome and trial seed, bit for bit;
- the recording: every episode in the bag is complete, with the run's fitness; the bag may
  lack at most ``RECORDING_LOSS_BOUND`` of the episodes, and of the steps of each topic
  the analyses read (the publishers keep ``PUBLISHER_QUEUE_DEPTH`` messages: a recorder starved
  of CPU for longer loses the older ones; the counts are in the figures);
- every split file of the bag is readable on its own (`read_bag` of the single .mcap) and the
  bag as a whole gives back the episodes.

The figures (duration, episodes, steps, RSS per node at the start and end) are printed and
written to ``OUT/soak.json``. The nodes inherit this process's environment: run standalone, it
claims a ROS domain of its own as a test session does (test/conftest.py).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

if __name__ == "__main__":  # run as a script: claim a domain as a test session does
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import conftest  # noqa: F401  (sets ROS_DOMAIN_ID and the loopback defaults)

from timeouts import scaled

from tmaze_ros.nodes.start import node_command

ROOT = Path(__file__).resolve().parents[1]
GENOME = ROOT / "config" / "example_genome.json"
RSS_GROWTH_BOUND = 32.0  # MiB a node may grow after its first episode over the whole soak
RSS_GROWTH_FRACTION = 0.10  # and this much of its size at the first episode's end
RECORDING_LOSS_BOUND = 0.01  # of the steps (of each topic) and of the episodes the bag may lack
# the topics the analyses read, per step of an episode in the bag (NaN: no message that step)
LOSS_FIELDS = {
    "/odom": lambda t: np.hstack([t.pose, t.twist]),
    "/rnn/activity": lambda t: t.activity,
    "/wheel_velocities": lambda t: t.wheel,
    "/ps0../ps7": lambda t: t.ranges,
    "/imu": lambda t: t.accel,
    "/camera/image_raw": lambda t: t.grey,
}
STOP_S = 20.0  # SIGINT to exit, the recorder finishing its last file included (scaled)


def rss_mib(pid: int) -> float | None:
    """VmRSS of a process in MiB, None once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


@dataclass
class Sampler:
    """RSS of named processes every ``period_s`` on a thread of its own."""

    pids: dict[str, int]
    period_s: float
    samples: list[dict[str, Any]] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)
    _start: float = field(default_factory=time.monotonic)

    def sample(self, mark: str = "") -> dict[str, Any]:
        row: dict[str, Any] = {"t_s": round(time.monotonic() - self._start, 1)}
        row.update({name: rss_mib(pid) for name, pid in self.pids.items()})
        if mark:
            row["mark"] = mark
        self.samples.append(row)
        return row

    def run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.sample()

    def __enter__(self) -> Sampler:
        self._thread = threading.Thread(target=self.run, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def start_nodes(out: Path, split_s: float) -> dict[str, subprocess.Popen]:
    parameters = {
        "sim_node": {"autostart": False, "lockstep": True},
        "controller_node": {"genome_file": GENOME, "lockstep": True},
        "recorder_node": {"output": out / "bag", "max_bag_duration": split_s},
    }
    children = {}
    for name, node_parameters in parameters.items():
        with open(out / f"{name}.log", "wb") as log:
            children[name] = subprocess.Popen(
                node_command(name, node_parameters), stdout=log, stderr=subprocess.STDOUT
            )
    return children


def stop_nodes(children: dict[str, subprocess.Popen]) -> dict[str, int]:
    """SIGINT to the producers, then to the recorder (so that it settles at once); their exit
    statuses (killed ones as negative)."""
    order = [["sim_node", "controller_node"], ["recorder_node"]]
    for names in order:
        for name in names:
            if children[name].poll() is None:
                children[name].send_signal(signal.SIGINT)
        deadline = time.monotonic() + scaled(STOP_S)
        for name in names:
            try:
                children[name].wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                children[name].kill()
                children[name].wait()
    return {name: child.returncode for name, child in children.items()}


def run_episodes(duration_s: float, steps: int, sampler: Sampler) -> list[Any]:
    import rclpy
    from rclpy.context import Context

    from tmaze_ros.ros_backend import RosEvaluator

    context = Context()
    rclpy.init(context=context)
    outcomes = []
    try:
        with RosEvaluator(context, service_timeout_s=scaled(30.0)) as client:
            end = time.monotonic() + duration_s
            seed = 0
            while not outcomes or time.monotonic() < end:
                outcomes.append(client.run_episode(seed, steps))
                if seed == 0:
                    sampler.sample("first episode done")
                seed += 1
    finally:
        context.try_shutdown()
    return outcomes


def check_outcomes(outcomes: list[Any], steps: int) -> list[str]:
    """The ROS outcomes against the fast evaluator's (the controller's reflex fraction aside)."""
    from dataclasses import replace

    from tmaze_controller.genome import load_genome
    from tmaze_evolver.fast import FastEvaluator

    genome = load_genome(GENOME)
    seeds = np.array([o.seed for o in outcomes])
    fast, _ = FastEvaluator(nthread=1).run(genome[None], seeds, steps)
    return [
        f"episode seed {o.seed}: ROS {o} != fast {f}"
        for o, f in zip(outcomes, fast, strict=True)
        if o != replace(f, reflex_active_fraction=None)
    ]


def check_bag(
    bag: Path, outcomes: list[Any]
) -> tuple[list[str], list[dict[str, Any]], dict[str, Any]]:
    """Every split file readable alone; the bag's episodes are the outcomes, complete, gapless."""
    from tmaze_analysis.bag.reader import bag_files, read_bag

    problems = []
    files, _ = bag_files(bag)
    per_file = []
    quiet = logging.getLogger("tmaze_analysis")
    for file in files:
        # alone, a file holds episodes cut at its ends: the reader says so, which is expected
        level = quiet.level
        quiet.setLevel(logging.ERROR)
        try:
            trials = read_bag(file)
        except Exception as exc:  # any failure to read is what the soak looks for
            problems.append(f"{file.name}: unreadable alone ({type(exc).__name__}: {exc})")
            continue
        finally:
            quiet.setLevel(level)
        per_file.append({"file": file.name, "bytes": file.stat().st_size, "episodes": len(trials)})
    trials = read_bag(bag)
    by_seed = {trial.seed: trial for trial in trials}
    lost = [o.seed for o in outcomes if o.seed not in by_seed]
    steps = sum(o.steps for o in outcomes)
    # The publishers keep their last PUBLISHER_QUEUE_DEPTH messages (the topic contract): a
    # recorder starved of CPU for longer loses the older ones, as any subscriber would; lockstep
    # waits for the controller, not for the recorder. The soak counts that loss and bounds it.
    recording = {"episodes_lost": lost, "steps_with_a_topic_lost": {}}
    matched = [(o, by_seed[o.seed]) for o in outcomes if o.seed in by_seed]
    for name, values in LOSS_FIELDS.items():
        # a step without /odom is no step of the episode in the bag; the others are NaN rows
        nan = sum(o.steps - t.n_steps for o, t in matched) if name == "/odom" else 0
        nan += sum(
            int(np.isnan(values(t).reshape(t.n_steps, -1)).any(axis=1).sum())
            for t in trials
            if t.n_steps
        )
        recording["steps_with_a_topic_lost"][name] = nan
        if nan > RECORDING_LOSS_BOUND * steps:
            problems.append(f"the bag lacks {name} in {nan} of {steps} steps")
    if len(lost) > RECORDING_LOSS_BOUND * len(outcomes):
        problems.append(f"the bag lacks episodes {lost} of {len(outcomes)}")
    for outcome, trial in matched:
        if not trial.complete or trial.truncated:
            problems.append(f"episode seed {trial.seed}: not complete in the bag")
        if trial.fitness != outcome.fitness or trial.n_steps > outcome.steps:
            problems.append(
                f"episode seed {outcome.seed}: the bag has {trial.n_steps} steps, fitness "
                f"{trial.fitness}; the run had {outcome.steps} steps, {outcome.fitness}"
            )
    return problems, per_file, recording


def memory_problems(samples: list[dict[str, Any]], names: list[str]) -> list[str]:
    first = next(i for i, s in enumerate(samples) if s.get("mark") == "first episode done")
    problems = []
    for name in names:
        base, last = samples[first][name], samples[-1][name]
        if base is None or last is None:
            problems.append(f"{name}: no RSS sample (exited early?)")
            continue
        bound = RSS_GROWTH_BOUND + RSS_GROWTH_FRACTION * base
        if last - base > bound:
            problems.append(
                f"{name}: RSS grew {last - base:.1f} MiB ({base:.1f} -> {last:.1f}), "
                f"more than the bound of {bound:.1f} MiB"
            )
    return problems


def soak(duration_s: float, out: Path, steps: int, split_s: float, sample_s: float) -> int:
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    children = start_nodes(out, split_s)
    pids = {name: child.pid for name, child in children.items()} | {"client": os.getpid()}
    try:
        with Sampler(pids, sample_s) as sampler:
            sampler.sample("started")
            outcomes = run_episodes(duration_s, steps, sampler)
            sampler.sample("last episode done")
    finally:
        statuses = stop_nodes(children)
    wall_s = time.monotonic() - started
    problems = [f"{n} exited with status {s}" for n, s in statuses.items() if s != 0]
    problems += check_outcomes(outcomes, steps)
    bag_problems, files, recording = check_bag(out / "bag", outcomes)
    problems += bag_problems
    names = list(pids)
    problems += memory_problems(sampler.samples, [n for n in names if n != "client"])
    from tmaze_sim.robot import CONTROL_PERIOD

    first = next(s for s in sampler.samples if s.get("mark") == "first episode done")
    figures = {
        "duration_s": round(wall_s, 1),
        "episodes": len(outcomes),
        "steps": sum(o.steps for o in outcomes),
        "sim_time_s": round(sum(o.steps for o in outcomes) * CONTROL_PERIOD, 1),
        "steps_per_episode": steps,
        "split_s": split_s,
        "bag_files": files,
        "rss_mib": {
            n: {
                "launch": sampler.samples[0][n],
                "start": first[n],  # the end of the first episode: imports and compile done
                "max": max(s[n] for s in sampler.samples if s[n] is not None),
                "end": sampler.samples[-1][n],
            }
            for n in names
        },
        "recording": recording,
        "exit_statuses": statuses,
        "problems": problems,
        "samples": sampler.samples,
    }
    (out / "soak.json").write_text(json.dumps(figures, indent=1))
    summary = {k: v for k, v in figures.items() if k not in ("samples", "bag_files")}
    summary["bag_files"] = len(files)
    print(json.dumps(summary, indent=1))
    for problem in problems:
        print("soak:", problem, file=sys.stderr)
    return 1 if problems else 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=1800.0, help="wall time of episodes, s")
    p.add_argument("--out", type=Path, required=True, help="directory for the bag and logs")
    p.add_argument("--steps", type=int, default=2000, help="steps per episode (2000)")
    p.add_argument(
        "--split-s", type=float, default=300.0, help="recorder's max_bag_duration, sim s (300)"
    )
    p.add_argument("--sample-s", type=float, default=10.0, help="RSS sampling period, s (10)")
    a = p.parse_args(argv)
    return soak(a.duration, a.out, a.steps, a.split_s, a.sample_s)


if __name__ == "__main__":
    sys.exit(main())
