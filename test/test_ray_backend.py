"""Ray back-end on a private local Ray instance: the in-process evaluator's results, bit for bit.

One Ray instance serves the whole module (starting one takes seconds); the CLI and the fault
test's evaluators borrow it. `ray` is deliberately not imported here: RayEvaluator must set its
environment before the first `import ray` to keep the instance on loopback.
"""

import csv
import ipaddress
import os
import threading
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tmaze_cli.main import main
from tmaze_evolver import ray_backend
from tmaze_evolver.config import EvolutionConfig, with_strategy
from tmaze_evolver.evaluation import trial_seeds_for_generation
from tmaze_evolver.fast import FastEvaluator
from tmaze_evolver.ga import GAConfig, GeneticAlgorithm
from tmaze_evolver.ray_backend import RayEvaluator
from tmaze_evolver.run import TIMING_COLUMNS, run_evolution
from tmaze_evolver.strategy import STRATEGIES
from tmaze_sim.task_config import TASK_PRESETS

SMALL = EvolutionConfig(
    runs=2, generations=2, trials=2, max_steps=60, seed=5, ga=GAConfig(population=6)
)
CLI_SIZE = [
    "--runs",
    "2",
    "--generations",
    "2",
    "--population",
    "6",
    "--trials",
    "2",
    "--steps",
    "60",
    "--seed",
    "5",
]  # SMALL, as flags


pytestmark = pytest.mark.slow  # Ray


@pytest.fixture(scope="module")
def ray_evaluator():
    # chunk_size 4 splits 6 genomes unevenly (4 + 2): reassembly across unequal chunks.
    with RayEvaluator(num_cpus=2, chunk_size=4) as evaluator:
        yield evaluator


@pytest.fixture(scope="module")
def local_study(tmp_path_factory):
    """SMALL evolved by the in-process evaluator: the reference for every comparison."""
    out = tmp_path_factory.mktemp("local")
    run_evolution(SMALL, out, FastEvaluator(nthread=1), progress=False)
    return out


def read_rows(run_dir: Path) -> list[dict]:
    with open(run_dir / "generations.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        for col in TIMING_COLUMNS:
            del row[col]
    return rows


def assert_same_study(out: Path, reference: Path) -> None:
    for k in range(SMALL.runs):
        rows = read_rows(out / f"run_{k}")
        assert len(rows) == SMALL.generations
        assert rows == read_rows(reference / f"run_{k}")
        np.testing.assert_array_equal(
            np.load(out / f"run_{k}" / "best_genome.npy"),
            np.load(reference / f"run_{k}" / "best_genome.npy"),
        )


def test_evaluate_equals_the_fast_evaluator(ray_evaluator):
    genomes = GeneticAlgorithm(SMALL.ga, 11).ask()
    seeds = trial_seeds_for_generation(11, 0, SMALL.trials)
    expected = FastEvaluator(nthread=1).evaluate(genomes, seeds, SMALL.max_steps)
    got = ray_evaluator.evaluate(genomes, seeds, SMALL.max_steps)
    for name in ("fitness", "steps", "rewards", "repeats", "reward_visits", "routes_completed"):
        np.testing.assert_array_equal(getattr(got, name), getattr(expected, name), err_msg=name)
    assert got.reward_sequences == expected.reward_sequences


def test_cli_ray_backend_writes_the_local_generations_csv(ray_evaluator, local_study, tmp_path):
    out = tmp_path / "ray"
    assert (
        main(
            [
                "evolve",
                "--preset",
                "smoke",
                *CLI_SIZE,
                "--backend",
                "ray",
                "--chunk-size",
                "2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert_same_study(out, local_study)


def test_cli_refuses_ray_flags_with_the_fast_backend(tmp_path):
    assert main(["evolve", "--preset", "smoke", "--chunk-size", "2", "--out", str(tmp_path)]) == 2


class StopAfter:
    """Wraps an evaluator; sets `stop` once `calls` generations have been evaluated."""

    def __init__(self, inner: RayEvaluator, calls: int, stop: threading.Event) -> None:
        self.inner, self.left, self.stop = inner, calls, stop
        self.lock = threading.Lock()

    def evaluate(self, genomes, trial_seeds, max_steps):
        result = self.inner.evaluate(genomes, trial_seeds, max_steps)
        with self.lock:
            self.left -= 1
            if self.left <= 0:
                self.stop.set()
        return result


def test_concurrent_runs_stopped_and_resumed_equal_the_local_study(
    ray_evaluator, local_study, tmp_path
):
    stop = threading.Event()
    first = run_evolution(
        SMALL,
        tmp_path,
        StopAfter(ray_evaluator, 1, stop),
        progress=False,
        parallel_runs=SMALL.runs,
        stop=stop,
    )
    assert first and not all(s.completed for s in first)
    second = run_evolution(
        SMALL, tmp_path, ray_evaluator, resume=True, progress=False, parallel_runs=SMALL.runs
    )
    assert [s.run_index for s in second] == list(range(SMALL.runs))
    assert all(s.completed for s in second)
    assert_same_study(tmp_path, local_study)


def dies_once(marker: Path):
    """A Ray task body that is the back-end's, except that the first chunk to create `marker`
    exits its worker process after one control step. Defined in a function, so that Ray ships
    it to the workers by value (they cannot import this test module)."""

    def evaluate_chunk(genomes, trial_seeds, max_steps, threads, task):
        try:
            # O_EXCL: of all chunks, exactly one creates the marker and dies.
            os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return ray_backend._evaluate_chunk(genomes, trial_seeds, max_steps, threads, task)

        def exit_after_first_step(*_):
            os._exit(1)

        evaluator = ray_backend._worker_evaluator(threads, task)
        evaluator.run(genomes, trial_seeds, max_steps, on_step=exit_after_first_step)
        raise AssertionError("the worker outlived its first step")

    return evaluate_chunk


def test_worker_killed_mid_generation_leaves_the_result_unchanged(
    ray_evaluator, local_study, tmp_path, monkeypatch
):
    marker = tmp_path / "fault-marker"
    # The evaluator built next sends this body to its tasks (Ray retries a chunk whose worker
    # died; the marker now existing, the retry runs normally).
    monkeypatch.setattr(ray_backend, "_evaluate_chunk", dies_once(marker))
    with RayEvaluator(chunk_size=2) as faulty:  # borrows the module's Ray instance
        run_evolution(SMALL, tmp_path / "ray", faulty, progress=False, parallel_runs=SMALL.runs)
    assert marker.exists()  # a worker did exit mid-chunk, and its chunk was retried
    assert_same_study(tmp_path / "ray", local_study)


def _ray_descendants(root: int) -> set[int]:
    """Processes below root whose command line names Ray (gcs_server, raylet, ray::* workers)."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                # The parent pid is the 2nd field after the parenthesised command name.
                stat = (entry / "stat").read_text()
                parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue  # a process that ended meanwhile
    found, frontier = set(), {root}
    while frontier:
        found |= frontier
        frontier = {pid for pid, ppid in parents.items() if ppid in frontier} - found
    return {pid for pid in found - {root} if b"ray" in _cmdline(pid).lower()}


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _socket_inodes(pid: int) -> set[str]:
    inodes = set()
    try:
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            target = os.readlink(fd)
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    except OSError:
        pass
    return inodes


def _address(hex_address: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address:
    """/proc/net address field (host byte order, per 32-bit word) -> IP address."""
    raw = bytes.fromhex(hex_address)
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
    address = ipaddress.ip_address(words)
    return getattr(address, "ipv4_mapped", None) or address


def _bound_sockets() -> dict[str, tuple[str, object]]:
    """inode -> (protocol, local address) of listening TCP and unconnected UDP sockets."""
    bound = {}
    for proto, waiting_state in (("tcp", "0A"), ("tcp6", "0A"), ("udp", "07"), ("udp6", "07")):
        lines = Path(f"/proc/net/{proto}").read_text().splitlines()[1:]
        for line in lines:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state == waiting_state:
                bound[inode] = (proto, _address(local.split(":")[0]))
    return bound


def test_local_instance_listens_on_loopback_only(ray_evaluator):
    ray_evaluator.evaluate(GeneticAlgorithm(SMALL.ga, 1).ask()[:2], [1], 5)
    ray_pids = _ray_descendants(os.getpid())
    assert ray_pids, "no Ray processes found"
    bound = _bound_sockets()
    exposed = [
        (pid, *bound[inode])
        for pid in ray_pids
        for inode in _socket_inodes(pid)
        if inode in bound and not bound[inode][1].is_loopback
    ]
    # This process (the Ray driver) is checked for TCP listeners only: other tests' ROS
    # participants in it may hold UDP sockets, and Ray's servers are gRPC over TCP.
    exposed += [
        (os.getpid(), *bound[inode])
        for inode in _socket_inodes(os.getpid())
        if inode in bound and bound[inode][0].startswith("tcp") and not bound[inode][1].is_loopback
    ]
    assert not exposed, f"sockets beyond loopback: {exposed}"


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_every_strategy_in_another_task_equals_the_fast_evaluator(
    ray_evaluator, strategy, tmp_path
):
    """The back-end half of the strategy contract: a run of each strategy in the memory task on
    Ray writes the in-process run's generations.csv and best genome."""
    task = TASK_PRESETS["memory"]
    config = with_strategy(replace(SMALL, runs=1, task=task), strategy)
    run_evolution(config, tmp_path / "fast", FastEvaluator(nthread=1, task=task), progress=False)
    # borrows the module's Ray connection (RayEvaluator leaves a borrowed one open)
    with RayEvaluator(chunk_size=4, task=task) as evaluator:
        run_evolution(config, tmp_path / "ray", evaluator, progress=False)
    assert read_rows(tmp_path / "ray" / "run_0") == read_rows(tmp_path / "fast" / "run_0")
    for name in ("best_genome.npy", "agent_genome.json"):
        assert (tmp_path / "ray" / "run_0" / name).read_bytes() == (
            tmp_path / "fast" / "run_0" / name
        ).read_bytes()
