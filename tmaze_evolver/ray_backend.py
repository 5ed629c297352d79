"""Ray back-end: a generation's trials evaluated by Ray workers, on this machine or a cluster.

The GA stays on the driver. `RayEvaluator.evaluate` splits the population into chunks of whole
genomes (each with all its trial seeds), runs each chunk as a Ray task on the fast evaluator
(`FastEvaluator` in the worker process, on `threads_per_worker` cores) and reassembles the rows in
order. A row's trial does not depend on the other rows of its batch, so the result is the local
evaluator's, bit for bit, whatever the chunking.

Tasks rather than actors: Ray's scheduler hands each chunk to whichever worker is free (across
nodes, and across concurrent runs sharing one evaluator), re-runs a chunk whose worker died
(`max_retries`) and replaces the dead process. Each worker process keeps its `FastEvaluator`, and
with it the batch simulator, from one generation to the next.

Without an address a private Ray instance is started on this machine: every server bound to
127.0.0.1, no dashboard, no usage statistics, a fresh authentication token, session files in a
temporary directory; `close()` (or leaving the `with` block) shuts it down and removes them.

`RayEvaluator` is thread-safe, so `run.run_evolution(..., parallel_runs=N)` can evolve N of a
study's independent runs at once, each in its own driver thread, all sharing one evaluator.
"""

from __future__ import annotations

import functools
import ipaddress
import logging
import math
import os
import secrets
import shutil
import sys
import tempfile
from types import TracebackType
from typing import Any

import numpy as np

from tmaze_controller.genome import validate_genomes
from tmaze_sim.outcome import TrialOutcome
from tmaze_sim.task_config import TaskConfig

from .evaluation import EvaluationResult
from .fast import FastEvaluator, result_from_outcomes

# Environment of a private local instance, set before `import ray` (Ray reads some at import) and
# inherited by the processes ray.init starts.
_LOCAL_ENV = {
    # Ray's documented opt-out of usage statistics.
    "RAY_USAGE_STATS_ENABLED": "0",
    # Single-node mode: the node's address, and so every server Ray binds, becomes 127.0.0.1
    # (on Linux, ray.init otherwise rewrites _node_ip_address='127.0.0.1' to the outward IP).
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
}


def _evaluate_chunk(
    genomes: np.ndarray,
    trial_seeds: np.ndarray,
    max_steps: int,
    threads: int,
    task: TaskConfig,
) -> list[TrialOutcome]:
    """Ray task body: per-row outcomes (genome-major) of genomes x trial_seeds in `task`."""
    outcomes, _ = _worker_evaluator(threads, task).run(genomes, trial_seeds, max_steps)
    return outcomes


@functools.cache
def _worker_evaluator(threads: int, task: TaskConfig) -> FastEvaluator:
    """This worker process's evaluator of a task, kept so its simulator is reused across
    generations."""
    return FastEvaluator(nthread=threads, task=task)


class RayEvaluator:
    """`Evaluator` back-end (see evaluation.py) on Ray workers; also a context manager.

    address: a running cluster ("HOST:6379", "auto", "ray://HOST:10001"); None starts a private
    local instance of num_cpus CPUs (default: all). If this process is already connected to Ray,
    that connection is used as it is and left open. chunk_size: genomes per task (default: the
    population split evenly over the cluster's CPUs / threads_per_worker). threads_per_worker:
    cores each task's simulator uses (the CPUs it reserves). max_retries: re-runs of a chunk whose
    worker died. task: the task every trial runs (default the paper's).
    """

    def __init__(
        self,
        address: str | None = None,
        chunk_size: int | None = None,
        threads_per_worker: int = 1,
        max_retries: int = 3,
        num_cpus: int | None = None,
        task: TaskConfig | None = None,
    ) -> None:
        if chunk_size is not None and chunk_size < 1:
            raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
        if threads_per_worker < 1:
            raise ValueError(f"threads_per_worker must be >= 1, got {threads_per_worker}")
        if max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, got {max_retries}")
        self.chunk_size = chunk_size
        self.threads_per_worker = threads_per_worker
        self.task = TaskConfig() if task is None else task
        self._temp_dir: str | None = None
        self._saved_env: dict[str, str | None] = {}
        self._owns_ray = False
        self._ray: Any = None  # the ray module, imported lazily: an optional extra
        try:
            self._ray = self._connect(address, num_cpus)
        except BaseException:
            self.close()  # restores the environment set for a local instance
            raise
        self._task = self._ray.remote(_evaluate_chunk).options(
            num_cpus=threads_per_worker, max_retries=max_retries, retry_exceptions=False
        )

    def _connect(self, address: str | None, num_cpus: int | None) -> Any:
        """Import Ray and connect (or start the local instance); returns the ray module."""
        imported = sys.modules.get("ray")
        if imported is not None and imported.is_initialized():
            return imported
        if address is None:
            self._set_env({**_LOCAL_ENV, "RAY_AUTH_TOKEN": secrets.token_hex(32)})
        import ray

        self._ray = ray  # from here on, close() shuts down whatever ray.init left running
        if address is not None:
            self._owns_ray = True
            ray.init(address=address, logging_level=logging.WARNING)
            return ray
        # The address ray.init would give the node: loopback unless ray was imported before
        # _LOCAL_ENV was set, in which case refuse rather than listen on the network.
        node_ip = ray.util.get_node_ip_address()
        if not ipaddress.ip_address(node_ip).is_loopback:
            raise RuntimeError(
                f"a local Ray instance would listen on {node_ip}: ray was imported before "
                "RayEvaluator could set RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0; set it before "
                "importing ray, or pass an address"
            )
        self._temp_dir = tempfile.mkdtemp(prefix="tmaze-ray-")
        self._owns_ray = True
        ray.init(
            num_cpus=num_cpus,
            include_dashboard=False,
            _node_ip_address=node_ip,
            _temp_dir=self._temp_dir,
            logging_level=logging.WARNING,
        )
        return ray

    def _set_env(self, values: dict[str, str]) -> None:
        for key, value in values.items():
            self._saved_env[key] = os.environ.get(key)
            os.environ[key] = value

    def _slots(self) -> int:
        """How many chunks the cluster runs at once now (nodes may join or leave)."""
        cpus = self._ray.cluster_resources().get("CPU", 0)
        return max(1, int(cpus) // self.threads_per_worker)

    def evaluate(
        self, genomes: np.ndarray, trial_seeds: np.ndarray, max_steps: int
    ) -> EvaluationResult:
        genomes = validate_genomes(genomes)
        seeds = np.asarray(trial_seeds, np.int64).reshape(-1)
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
        p = len(genomes)
        size = self.chunk_size or math.ceil(p / self._slots())
        refs = [
            self._task.remote(
                genomes[i : i + size],
                seeds,
                max_steps,
                self.threads_per_worker,
                self.task,
            )
            for i in range(0, p, size)
        ]
        outcomes = [row for chunk in self._ray.get(refs) for row in chunk]
        return result_from_outcomes(outcomes, p, len(seeds))

    def close(self) -> None:
        """Shut down the Ray instance this evaluator started or connected (not a borrowed one)."""
        if self._owns_ray and self._ray is not None:
            self._ray.shutdown()
            self._owns_ray = False
        if self._temp_dir is not None:
            shutil.rmtree(self._temp_dir, ignore_errors=True)
            self._temp_dir = None
        for key, value in self._saved_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        self._saved_env = {}

    def __enter__(self) -> RayEvaluator:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
