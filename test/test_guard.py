"""ROS-free pieces of the nodes' defences: throttled warnings, guarded callbacks, the bounded
event parser, the cmd_vel conversion check, and the settling of a stopping node."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from tmaze_ros.entry import settle
from tmaze_ros.guard import ThrottledLog, guarded
from tmaze_ros.nodes.sim_node import twist_command
from tmaze_sim.events import MAX_EVENT_CHARS, EventError, count_field, parse_event


class Logger:
    def __init__(self):
        self.lines = []

    def warning(self, message):
        self.lines.append(message)


def test_a_flood_is_logged_once_a_second_with_a_count():
    now = [0.0]
    logger = Logger()
    log = ThrottledLog(logger, period_s=1.0, clock=lambda: now[0])
    for _ in range(1000):  # 1000 bad messages within 0.5 s
        log.warning("cmd", "bad command")
        now[0] += 0.0005
    assert logger.lines == ["bad command"]
    now[0] = 1.2
    log.warning("cmd", "bad command")
    assert len(logger.lines) == 2 and "999 more like it" in logger.lines[1]
    log.warning("other", "another kind")  # kinds are throttled separately
    assert logger.lines[-1] == "another kind" and log.counts == {"cmd": 1001, "other": 1}


def test_guarded_callbacks_log_and_drop_and_services_still_answer():
    logger = Logger()
    log = ThrottledLog(logger)

    def explode(*_):
        raise RecursionError("maximum recursion depth exceeded")

    assert guarded(log, "topic", explode)(object()) is None
    response = SimpleNamespace(success=True, message="")
    assert guarded(log, "service", explode)(object(), response) is response
    assert response.success is False and "RecursionError" in response.message
    assert len(logger.lines) == 2 and logger.lines[0].startswith("topic: dropped (RecursionError")
    assert guarded(log, "ok", lambda m: m * 2)(21) == 42


@pytest.mark.parametrize(
    "text",
    [
        "[" * 2000,  # RecursionError inside json, not a JSONDecodeError
        "{" * 5000,
        "x" * (MAX_EVENT_CHARS + 1),
        "not json",
        "[1, 2]",
        "null",
        '"\\ud800"',
        b"{}",
        None,
    ],
)
def test_parse_event_refuses_with_an_event_error_only(text):
    with pytest.raises(EventError):
        parse_event(text)


def test_parse_event_reads_events_and_fields():
    event = parse_event(json.dumps({"event": "episode_start", "seed": 3, "stamp_ns": -1}))
    assert event["event"] == "episode_start"
    assert count_field(event, "seed") == 3
    assert count_field(event, "stamp_ns") is None and count_field(event, "absent") is None
    assert count_field({"seed": True}, "seed") is None


@pytest.mark.parametrize(
    "linear, angular",
    [(1.0e308, 0.0), (0.0, -1.7e308), (-1.0e308, 1.0e308), (np.nan, 0.0), (0.0, np.inf)],
)
def test_a_cmd_vel_that_overflows_as_wheel_speeds_is_refused(linear, angular):
    wheels, problem = twist_command(linear, angular)
    assert problem and np.array_equal(wheels, np.zeros(2))


def test_an_ordinary_cmd_vel_converts():
    wheels, problem = twist_command(0.05, 0.0)
    assert problem is None and np.allclose(wheels, [2.5, 2.5], atol=0.0068)  # one motor step


def test_cmd_vel_is_read_as_the_epuck_ros2_driver_reads_it():
    """The driver's arithmetic: (2 v -+ w L) / (2 r) with L = 0.05685 m and r = 0.02 m, whole
    motor steps of 0.0068 rad/s truncated toward zero, at most 1108 of them; the controller's
    cmd_vel for wheel speeds [1, 5] comes back as [1, 5] to within one step."""
    from tmaze_controller.controller import twist_from_wheel_speeds

    wheels, problem = twist_command(0.05, 1.0)
    left, right = (0.1 - 0.05685) / 0.04, (0.1 + 0.05685) / 0.04
    assert problem is None
    assert np.array_equal(wheels, [int(left / 0.0068) * 0.0068, int(right / 0.0068) * 0.0068])
    wheels, _ = twist_command(-10.0, 0.0)
    assert np.array_equal(wheels, [-1108 * 0.0068] * 2)
    linear, angular = twist_from_wheel_speeds(np.array([1.0, 5.0]))
    wheels, _ = twist_command(float(linear), float(angular))
    assert np.all(np.abs(wheels - [1.0, 5.0]) < 0.0068)


def test_a_stopping_node_settles_once_its_work_stops_coming():
    backlog = [5]  # five messages had reached it; one is taken in per wait
    done = []

    def wait():
        if backlog[0]:
            backlog[0] -= 1
            done.append(1)

    assert settle(lambda: len(done), wait, idle_s=0.05, max_s=5.0)
    assert len(done) == 5


def test_settling_gives_up_on_a_source_that_keeps_sending():
    done = []
    assert not settle(lambda: len(done), lambda: done.append(1), idle_s=0.05, max_s=0.2)
    assert done
