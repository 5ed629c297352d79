"""The dynamics measures (tmaze_controller.dynamics) on networks whose answer is known: an
exact contraction, a matrix of known spectrum, the latch circuit (stable) and an evolved agent
(chaotic, as a 1e-8 difference in its state grows to full scale within a lap)."""

from pathlib import Path

import numpy as np
import pytest

from tmaze_controller.circuit import build_circuit
from tmaze_controller.dynamics import (
    lyapunov_exponent,
    saturated_share,
    spectral_radius,
    trial_record,
)
from tmaze_controller.genome import (
    GENOME_LENGTH,
    N_INPUTS,
    N_NEURONS,
    W_RR_SIZE,
    W_XR_SIZE,
    load_genome,
)
from tmaze_controller.network import LEAK

AGENTS = Path(__file__).resolve().parents[1] / "config" / "agents"


def test_a_network_without_weights_keeps_only_the_leak():
    """All weights zero: R(t) = p R(t-1), so a displacement shrinks by p every step."""
    inputs = np.zeros((200, N_INPUTS))
    assert lyapunov_exponent(np.zeros(GENOME_LENGTH), inputs) == pytest.approx(np.log(LEAK))


def test_the_spectral_radius_ignores_the_unused_diagonal():
    genome = np.zeros(GENOME_LENGTH)
    w_rr = np.zeros((int(np.sqrt(W_RR_SIZE)),) * 2)
    w_rr[0, 1] = w_rr[1, 0] = 3.0  # a 2-cycle: eigenvalues +-3
    np.fill_diagonal(w_rr, 100.0)  # carried, not used by eq. 1
    genome[W_XR_SIZE : W_XR_SIZE + W_RR_SIZE] = w_rr.ravel()
    assert spectral_radius(genome) == pytest.approx(3.0)


def test_saturated_share_counts_unit_steps_beyond_the_threshold():
    assert saturated_share(np.array([[0.99, 0.1], [-0.97, 0.5]])) == 0.5


def test_the_latch_circuit_contracts_and_an_evolved_agent_is_chaotic():
    circuit = build_circuit().genome
    inputs, activity = trial_record(circuit, seed=0, max_steps=1500)
    assert lyapunov_exponent(circuit, inputs) < -1.0
    agent = load_genome(AGENTS / "paper" / "run_0" / "agent_genome.json")
    inputs, _ = trial_record(agent, seed=0, max_steps=1500)
    assert lyapunov_exponent(agent, inputs) > 0.05
    assert activity.shape == (len(inputs), N_NEURONS)
