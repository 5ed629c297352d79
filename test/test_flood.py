"""A hostile publisher flooding a topic the simulator or the controller subscribes, at
2000 messages a second, must not collapse the lockstep loop (it fell to 2 to 7 steps a second:
answers pushed out of the simulator's queue, then 0.5 s until each re-send).

sim_node and controller_node run as `ros2 run` starts them, in lockstep; this process counts the
simulator's steps on /odom, without a flood and under each flood in turn (a publisher process of
its own, test/flood_publisher.py). The rates are printed; what is asserted is only a generous
ratio to the unflooded rate measured beside it, never a speed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from timeouts import scaled

rclpy = pytest.importorskip("rclpy")

REPO = Path(__file__).resolve().parents[1]
FLOOD_RATE_HZ = 2000
WINDOW_S = 2.0  # 2 s of lockstep is about a thousand steps: ratios to within a few %
MIN_RATIO = 0.3
DEADLINE_S = 120.0
FLOODED = ("ps0", "camera/image_raw", "wheel_velocities", "cmd_vel", "task/events", "/clock")
CONTROL_PERIOD_NS = 64_000_000


def node(module: str, *args: str, log) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"import sys; from tmaze_ros.nodes.{module} import main; sys.exit(main())",
            *args,
        ],
        env=os.environ,
        stdout=log,
        stderr=subprocess.STDOUT,
    )


def stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=scaled(30))
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


class StepCounter:
    """The simulator's sim time, from the stamps of its /odom, spun on a thread of its own; an
    episode that ends (the task's rules end one after some 10,000 steps) is followed by the
    next at once."""

    def __init__(self, context) -> None:
        import threading

        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String
        from std_srvs.srv import Trigger

        self.node = rclpy.create_node("step_counter", context=context)
        self.stamp_ns = 0
        self.node.create_subscription(Odometry, "odom", self._on_odom, 100)
        self.node.create_subscription(String, "task/events", self._on_event, 100)
        self._reset = self.node.create_client(Trigger, "/tmaze_sim/reset_episode")
        self._request = Trigger.Request()
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on_odom(self, msg) -> None:
        self.stamp_ns = max(self.stamp_ns, msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)

    def _on_event(self, msg) -> None:
        if '"episode_end"' in msg.data:
            self._reset.call_async(self._request)

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.02)

    def steps_per_s(self, seconds: float) -> float:
        """Steps the simulator made in the next ``seconds`` of wall time, per second."""
        began, t0 = time.monotonic(), self.stamp_ns
        time.sleep(seconds)  # the measurement window itself, not a wait for a condition
        return (self.stamp_ns - t0) / CONTROL_PERIOD_NS / (time.monotonic() - began)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.executor.shutdown()
        self.node.destroy_node()


def wait_for(predicate, timeout=DEADLINE_S) -> bool:
    deadline = time.monotonic() + scaled(timeout)
    while time.monotonic() < deadline and not predicate():
        time.sleep(0.05)
    return predicate()


def test_floods_do_not_collapse_the_lockstep_loop(ros_context, tmp_path):
    log = (tmp_path / "nodes.log").open("w+")
    read_log = lambda: Path(log.name).read_text()  # noqa: E731
    nodes = [
        node("sim_node", "--ros-args", "-p", "max_steps:=10000000", log=log),
        node(
            "controller_node",
            "--genome-file",
            str(REPO / "config/example_genome.json"),
            "--ros-args",
            "-p",
            "use_sim_time:=true",  # as the launch starts it: /clock subscribed
            log=log,
        ),
    ]
    counter = StepCounter(ros_context)
    rates: dict[str, float] = {}
    try:
        assert wait_for(lambda: counter.stamp_ns > 50 * CONTROL_PERIOD_NS), read_log()
        baseline = [counter.steps_per_s(WINDOW_S)]
        for topic in FLOODED:
            out = (tmp_path / f"flood-{topic.strip('/').replace('/', '-')}.log").open("w+")
            flood = subprocess.Popen(
                [sys.executable, str(REPO / "test/flood_publisher.py"), topic, str(FLOOD_RATE_HZ)],
                env=os.environ,
                stdout=out,
                stderr=subprocess.STDOUT,
            )
            try:
                flood_log = Path(out.name)
                assert wait_for(lambda: "flooding" in flood_log.read_text()), topic  # noqa: B023
                rates[topic] = counter.steps_per_s(WINDOW_S)
            finally:
                stop(flood)
                out.close()
            print(f"{topic}: {Path(out.name).read_text().splitlines()[-1]}")
            baseline.append(counter.steps_per_s(WINDOW_S))
        assert all(p.poll() is None for p in nodes), read_log()
    finally:
        for p in nodes:
            stop(p)
        counter.close()
        log.close()
    unflooded = sorted(baseline)[len(baseline) // 2]
    print(
        f"lockstep steps/s: {unflooded:.0f} unflooded (median of {[round(b) for b in baseline]}), "
        + ", ".join(f"{t} {r:.0f}" for t, r in rates.items())
    )
    slow = {t: round(r / unflooded, 2) for t, r in rates.items() if r < MIN_RATIO * unflooded}
    assert not slow, f"flooded at {FLOOD_RATE_HZ} Hz, steps/s fell to these fractions: {slow}"
