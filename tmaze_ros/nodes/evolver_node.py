"""`evolver_node` (ROS node `tmaze_evolver`): evolution runs behind start and stop services.

Services (std_srvs/Trigger): `~/start` reads the run parameters and starts `run_evolution` in a
worker thread (refused while one runs); `~/stop` asks it to stop after the current generation's
checkpoint, so the run can be resumed (`resume:=true`, then `~/start`). Bad parameters refuse
the start; what only the run finds (runs already in out_dir without resume, a ROS node missing
for the ros back-end) ends it with a "failed" progress event and an error in the log.

Topic `~/progress` (std_msgs/String, JSON): after every generation {"event": "generation", run,
generation, generations, best, mean, best_so_far, mean_steps, elapsed}; when the worker ends,
one {"event": "finished" | "stopped", "runs": [per-run summary]} or {"event": "failed", "error"}.

Parameters
  preset            smoke | quick | paper (tmaze_evolver.config.PRESETS), default quick
  runs, generations, population, trials, max_steps, seed
                    integers overriding the preset's values; -1 (the default) = the preset's (the
                    override table tmaze_evolver.config.OVERRIDES, as `tmaze evolve`'s flags)
  task, task_set    the task (a preset of tmaze_sim.task_config.TASK_PRESETS, default paper) and
                    KNOB=VALUE overrides on it, as `tmaze evolve --task/--set` take them; recorded
                    in each run's config.json
  init_from         a genome file or run directory whose agent the first population is bred
                    from, as `tmaze evolve --init-from` takes it ("": the random start)
  strategy, strategy_set
                    the search strategy (tmaze_evolver.strategy.STRATEGIES, default ga) and its
                    KEY=VALUE settings, as `tmaze evolve --strategy/--strategy-set` take them
  out_dir           output directory (required); one run_<k> folder per run
  resume            continue from the checkpoints in out_dir
  backend           fast (in-process FastEvaluator, all cores) | ros (RosEvaluator: each trial
                    an episode of the running `tmaze_sim` and `tmaze_controller` nodes); names
                    as in tmaze_evolver.config.BACKENDS
  autostart         start at once, as if ~/start were called

The worker thread never touches the node's executor; with the ros back-end its evaluator spins
its own node. rclpy is imported only once `main` has applied the tmaze ROS environment defaults.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from tmaze_contract.topics import SERVICE_QUEUE_DEPTH
from tmaze_evolver.config import (
    OVERRIDES,
    PRESETS,
    EvolutionConfig,
    Override,
    backend_name,
    evolution_config,
    with_strategy,
)
from tmaze_evolver.evaluation import Evaluator
from tmaze_evolver.fast import FastEvaluator
from tmaze_evolver.run import GenerationRecord, RunSummary, init_source, run_evolution
from tmaze_evolver.strategy import DEFAULT_STRATEGY, STRATEGIES
from tmaze_ros import interfaces
from tmaze_ros.entry import node_main
from tmaze_ros.params import declare_string_array, declare_task, descriptor, task_of

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

NODE_NAME = "tmaze_evolver"
BACKENDS = ("fast", "ros")  # of tmaze_evolver.config.BACKENDS, the ones this node offers
DEFAULT_PRESET = "quick"
PROGRESS_DEPTH = 100  # a subscriber that lags a few generations still sees every one
PRESET_VALUE = -1  # an override parameter at this value keeps the preset's


def progress_message(record: GenerationRecord, generations: int) -> dict[str, Any]:
    """The ~/progress document of one finished generation."""
    return {
        "event": "generation",
        "run": record.run_index,
        "generation": record.generation,
        "generations": generations,
        "best": record.best,
        "mean": record.mean,
        "best_so_far": record.best_so_far,
        "mean_steps": record.mean_steps_best,
        "elapsed": record.elapsed_s,
    }


def _summary(summary: RunSummary) -> dict[str, Any]:
    return {
        "run": summary.run_index,
        "run_dir": str(summary.run_dir),
        "generations_done": summary.generations_done,
        "best_fitness": summary.best_fitness,
        "completed": summary.completed,
    }


class EvolverNode:
    """The `tmaze_evolver` node; `.node` is the rclpy Node to add to an executor."""

    def __init__(
        self,
        *,
        context: Context | None = None,
        parameter_overrides: Sequence[Parameter] | None = None,
    ) -> None:
        """Create the node, declare its parameters and services; start if autostart."""
        ros = interfaces.ros()
        self.node = ros.Node(
            NODE_NAME,
            context=context,
            parameter_overrides=None if parameter_overrides is None else list(parameter_overrides),
        )
        n = self.node
        # Everything but autostart is read by each ~/start, so it may change between runs.
        n.declare_parameter(
            "preset", DEFAULT_PRESET, descriptor(f"one of {', '.join(sorted(PRESETS))}")
        )
        # Each override holds a value (rclpy's GetParameters answers nothing for a request
        # naming one without, so ros2 param dump would show none): PRESET_VALUE keeps the
        # preset's.
        for o in OVERRIDES:
            n.declare_parameter(
                o.name,
                PRESET_VALUE,
                descriptor(
                    f"overrides the preset's {o.name}: {o.help} ({PRESET_VALUE}: the preset's)",
                    integers=(PRESET_VALUE, o.maximum),
                ),
            )
        declare_task(n, read_only=False)
        n.declare_parameter(
            "init_from",
            "",
            descriptor("genome file or run directory to breed the first population from"),
        )
        n.declare_parameter(
            "strategy",
            DEFAULT_STRATEGY,
            descriptor(f"the search strategy: one of {', '.join(STRATEGIES)}"),
        )
        declare_string_array(
            n, "strategy_set", "KEY=VALUE settings of the strategy, as --strategy-set takes them"
        )
        n.declare_parameter("out_dir", "", descriptor("output directory (required)"))
        n.declare_parameter(
            "resume", False, descriptor("continue the runs in out_dir from their checkpoints")
        )
        n.declare_parameter("backend", BACKENDS[0], descriptor(f"one of {', '.join(BACKENDS)}"))
        autostart = bool(
            n.declare_parameter(
                "autostart", False, descriptor("start an evolution at start-up", read_only=True)
            ).value
        )
        self._progress = n.create_publisher(ros.String, "~/progress", PROGRESS_DEPTH)
        services = ros.QoSProfile(depth=SERVICE_QUEUE_DEPTH)
        n.create_service(ros.Trigger, "~/start", self._on_start, qos_profile=services)
        n.create_service(ros.Trigger, "~/stop", self._on_stop, qos_profile=services)
        self._lock = threading.Lock()  # start/stop arrive on executor threads, destroy on another
        self._worker: threading.Thread | None = None
        self._stop = threading.Event()
        if autostart:
            ok, message = self.start()
            if not ok:
                n.get_logger().error(f"autostart refused: {message}")

    # --- control -------------------------------------------------------------------------------

    @property
    def running(self) -> bool:
        """Whether an evolution is in progress."""
        return self._worker is not None and self._worker.is_alive()

    def start(self) -> tuple[bool, str]:
        """Start an evolution from the current parameters; (accepted, why)."""
        with self._lock:
            if self.running:
                return False, "an evolution is already running; call ~/stop first"
            try:
                config, out_dir, resume, backend = self._request()
            except ValueError as error:
                return False, str(error)
            self._stop = threading.Event()
            self._worker = threading.Thread(
                target=self._work,
                args=(config, out_dir, resume, backend, self._stop),
                name="tmaze_evolver_run",
                daemon=True,  # a second Ctrl-C must end the process; checkpoints are atomic
            )
            self._worker.start()
        message = (
            f"{'resuming' if resume else 'started'}: {config.runs} run(s) x "
            f"{config.generations} generations x {config.ga.population} genomes x {config.trials} "
            f"trials x <= {config.max_steps} steps, seed {config.seed}, {backend} back-end, "
            f"into {out_dir}"
        )
        self.node.get_logger().info(message)
        return True, message

    def stop(self) -> tuple[bool, str]:
        """Ask the running evolution to stop after its current generation; (accepted, why)."""
        with self._lock:
            if not self.running:
                return False, "no evolution is running"
            self._stop.set()
        return True, "stopping after the current generation's checkpoint"

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the worker to end; whether it has."""
        worker = self._worker
        if worker is not None:
            worker.join(timeout)
        return not self.running

    def destroy(self) -> None:
        """Stop any evolution at its next checkpoint, wait for it, destroy the node."""
        if self.stop()[0]:
            self.node.get_logger().info("stopping the evolution after the current generation")
            try:
                self.wait()
            except KeyboardInterrupt:
                self.node.get_logger().warning(
                    "generation abandoned; the previous checkpoint stands (resume from it)"
                )
        self.node.destroy_node()

    def _override(self, override: Override) -> int | None:
        """An override's value (None: the preset's); ValueError below its minimum."""
        value = self.node.get_parameter(override.name).value
        if value is None or value == PRESET_VALUE:
            return None
        if value < override.minimum:
            raise ValueError(
                f"parameter {override.name} must be at least {override.minimum} "
                f"({PRESET_VALUE}: the preset's), got {value}"
            )
        return int(value)

    def _request(self) -> tuple[EvolutionConfig, str, bool, str]:
        """The run the parameters describe, or a ValueError saying what is wrong."""
        get = self.node.get_parameter
        overrides = {o.name: self._override(o) for o in OVERRIDES}
        config = evolution_config(str(get("preset").value), overrides)
        config = replace(config, task=task_of(self.node))
        if start := str(get("init_from").value):
            path, sha256 = init_source(start, "parameter init_from")
            config = replace(config, init_from=path, init_sha256=sha256)
        config = with_strategy(
            config, str(get("strategy").value), list(get("strategy_set").value), "strategy_set"
        )
        out_dir = str(get("out_dir").value)
        if not out_dir:
            raise ValueError("parameter out_dir is empty: set it to the output directory")
        backend = backend_name(str(get("backend").value), BACKENDS)
        return config, out_dir, bool(get("resume").value), backend

    # --- worker --------------------------------------------------------------------------------

    def _evaluator(self, backend: str, config: EvolutionConfig) -> Evaluator:
        if backend == "ros":
            from tmaze_ros.ros_backend import RosEvaluator

            return RosEvaluator(self.node.context, node_name=f"{NODE_NAME}_episodes")
        return FastEvaluator(task=config.task)

    def _work(
        self,
        config: EvolutionConfig,
        out_dir: str,
        resume: bool,
        backend: str,
        stop: threading.Event,
    ) -> None:
        """The worker thread: one evolution, its end announced on ~/progress either way."""

        def on_generation(record: GenerationRecord) -> None:
            self._publish(progress_message(record, config.generations))

        try:
            evaluator = self._evaluator(backend, config)
            try:
                summaries = run_evolution(
                    config,
                    out_dir,
                    evaluator,
                    resume=resume,
                    progress=False,
                    stop=stop,
                    on_generation=on_generation,
                )
            finally:
                close = getattr(evaluator, "close", None)
                if close is not None:
                    close()
        except Exception as error:  # the thread's only way to report: log and publish it
            self.node.get_logger().error(f"evolution failed: {type(error).__name__}: {error}")
            self._publish({"event": "failed", "error": f"{type(error).__name__}: {error}"})
            return
        completed = len(summaries) == config.runs and all(s.completed for s in summaries)
        self.node.get_logger().info(
            f"evolution {'finished' if completed else 'stopped at a checkpoint'} in {out_dir}"
        )
        self._publish(
            {
                "event": "finished" if completed else "stopped",
                "runs": list(map(_summary, summaries)),
            }
        )

    def _publish(self, document: dict[str, Any]) -> None:
        if not self.node.context.ok():  # shut down under a running worker: nobody to tell
            return
        self._progress.publish(interfaces.ros().String(data=json.dumps(document)))

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = self.start()
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = self.stop()
        return response


def _parser() -> argparse.ArgumentParser:
    """Command line of the evolver node; ROS arguments follow --ros-args."""
    p = argparse.ArgumentParser(
        prog="evolver_node",
        description="tmaze evolution node (ROS 2 node name 'tmaze_evolver'): services ~/start and "
        "~/stop, progress on ~/progress.",
        epilog="Everything from --ros-args on goes to ROS, e.g. --ros-args -p preset:=paper "
        "-p out_dir:=runs/paper -p backend:=ros -p autostart:=true",
    )
    p.add_argument("--preset", choices=sorted(PRESETS), help="sets preset")
    p.add_argument("--out", help="sets out_dir")
    p.add_argument("--backend", choices=BACKENDS, help="sets backend")
    p.add_argument("--resume", action="store_true", help="sets resume")
    p.add_argument("--start", action="store_true", help="sets autostart")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point: parse arguments, start ROS, spin until shut down."""
    return node_main(
        "evolver_node",
        _parser(),
        argv,
        lambda a: {
            "preset": a.preset,
            "out_dir": a.out,
            "backend": a.backend,
            "resume": a.resume or None,
            "autostart": a.start or None,
        },
        lambda overrides: EvolverNode(parameter_overrides=overrides),
    )


if __name__ == "__main__":
    sys.exit(main())
