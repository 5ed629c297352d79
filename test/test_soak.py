"""The soak (test/soak.py) at the slow tier's length: the graph as processes in lockstep for
TMAZE_SOAK_S seconds of wall time (60 by default; the 30-minute figures are in
docs/reliability.md), the recorder splitting its bag every 120 s of simulation time. Fails on a
node's memory growing beyond soak.RSS_GROWTH_BOUND, a lost step, an episode that differs from
the fast evaluator's, or a split file that cannot be read."""

from __future__ import annotations

import os

import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.slow


def test_the_graph_runs_for_a_while_in_bounded_memory_losing_no_step(tmp_path):
    from soak import soak

    duration = float(os.environ.get("TMAZE_SOAK_S", "60"))
    assert soak(duration, tmp_path, steps=500, split_s=120.0, sample_s=5.0) == 0
