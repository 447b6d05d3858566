"""The coordination law (20) alone: six virtual times agree over a switching network.

No mission, no paths: only :mod:`fleetsync.coordination`. Six vehicles start with virtual
times gamma_i(0) spread over 2 s and gamma_dot(0) = 1. The network switches every 0.25 s
between two matchings (1-2, 3-4, 5-6 and 2-3, 4-5, 6-1): each graph alone is disconnected,
their union is a ring, so the QoS mu of (17) over a window of T = 0.5 s is positive and law
(20), gamma_ddot = -b (gamma_dot - 1) - a L(t) gamma (ideal following: alpha = 0),
drives the spread max gamma - min gamma to 0. Nothing is written.

    python examples/python/coordination_law.py
"""

from __future__ import annotations

import numpy as np

from fleetsync.coordination import (
    Scheduled,
    coordination_acceleration,
    laplacian,
    mu_exact,
    q_matrix,
)

N = 6
A_GAIN, B_GAIN = 1.5, 3.6  # the paper's gains a (1/s^2) and b (1/s), Section V
PERIOD_S, HORIZON_S, STEP_S = 0.5, 20.0, 1e-3


def switching_network() -> Scheduled:
    """Two alternating matchings of six vehicles, 0.25 s each, repeated up to the horizon."""
    even = [(0, 1), (2, 3), (4, 5)]
    odd = [(1, 2), (3, 4), (5, 0)]
    k = round(HORIZON_S / (PERIOD_S / 2))
    times = np.arange(k + 1) * (PERIOD_S / 2)
    return Scheduled(times, [even if s % 2 == 0 else odd for s in range(k)], n_vehicles=N)


def main() -> None:
    network = switching_network()
    # QoS (17) of one period, repeated: how well the network connects over a window T
    one_period = laplacian(network.segment_adjacency()[:2].astype(float))
    qos = mu_exact([0.0, PERIOD_S / 2, PERIOD_S], one_period, PERIOD_S, extension="periodic")
    print(f"QoS: mu = {qos.mu:.3f} over T = {qos.window_s:g} s (each graph alone: mu = 0)")

    gamma = np.array([0.0, 2.0, 0.5, 1.5, 1.0, 0.25])  # gamma_i(0), s
    gamma_dot = np.ones(N)
    no_alpha = np.zeros(N)  # ideal following: x_PF = 0, so alpha = 0
    no_offsets = np.zeros(N)  # simultaneous arrival: o = 0
    no_leader = np.zeros(N)  # no virtual leader (m = 0 recovers the paper)
    positions = np.zeros((N, 3))  # a schedule ignores where the vehicles are
    q = q_matrix(N)  # Remark 2: xi = Q gamma (18) is the disagreement

    spread0 = gamma.max() - gamma.min()
    steps = round(HORIZON_S / STEP_S)
    for k in range(steps + 1):
        t = k * STEP_S
        if k % round(2.0 / STEP_S) == 0:
            x_tc = np.linalg.norm(np.r_[q @ gamma, gamma_dot - 1.0])  # ||[xi; z]||
            spread = gamma.max() - gamma.min()
            print(f"t = {t:5.1f} s  spread = {spread:.2e} s  ||x_TC|| = {x_tc:.2e}")
        adjacency = network.adjacency(t, positions).astype(float)
        gamma_ddot = coordination_acceleration(
            gamma, gamma_dot, adjacency, no_alpha, no_offsets, A_GAIN, B_GAIN, no_leader, 0.0
        )
        # exact for gamma_ddot held over the step, as the mission's closed loop integrates
        gamma = gamma + STEP_S * gamma_dot + 0.5 * STEP_S**2 * gamma_ddot
        gamma_dot = gamma_dot + STEP_S * gamma_ddot
    print(f"spread {spread0:.2f} s -> {spread:.3f} s in {HORIZON_S:g} s: law (20) coordinates")


if __name__ == "__main__":
    main()
