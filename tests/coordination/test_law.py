"""Law (20): the numba kernels against its matrix form, and the closed-loop rate of the ODE."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from fleetsync.coordination.graphs import laplacian, q_matrix
from fleetsync.coordination.law import alpha_term, coordination_acceleration, error_dynamics_matrix

PAPER_A, PAPER_B = 1.5, 3.6


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(2, 9),
    seed=st.integers(0, 2**32 - 1),
    directed=st.booleans(),
    with_leader=st.booleans(),
)
def test_kernel_matches_matrix_form(n: int, seed: int, directed: bool, with_leader: bool) -> None:
    rng = np.random.default_rng(seed)
    adj = rng.uniform(0.0, 2.0, (n, n)) * (rng.random((n, n)) < 0.6)
    if not directed:
        adj = np.triu(adj, 1) + np.triu(adj, 1).T
    np.fill_diagonal(adj, rng.uniform(-5, 5, n))  # the diagonal must be ignored
    gamma, gamma_dot, alpha, offsets = rng.normal(size=(4, n)) * [[3], [0.5], [1], [2]]
    gamma_dot += 1.0
    a, b = rng.uniform(0.1, 5.0, 2)
    mask = (rng.random(n) < 0.5).astype(float) if with_leader else np.zeros(n)
    g0 = rng.normal() * 3

    got = coordination_acceleration(gamma, gamma_dot, adj, alpha, offsets, a, b, mask, g0)

    lap = laplacian(adj)
    e = gamma - offsets
    want = -b * (gamma_dot - 1) - a * lap @ e - alpha - a * mask * (e - g0)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 8), seed=st.integers(0, 2**32 - 1), delta=st.floats(0.01, 10.0))
def test_alpha_term_matches_formula(n: int, seed: int, delta: float) -> None:
    rng = np.random.default_rng(seed)
    xdot_d, e_x = rng.normal(size=(2, n, 3)) * 3
    xdot_d[0] = 0.0  # a hovering reference gives alpha = 0, never a division by zero
    got = alpha_term(xdot_d, e_x, delta)
    want = np.einsum("ik,ik->i", xdot_d, e_x) / (np.linalg.norm(xdot_d, axis=1) + delta)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    assert got[0] == 0.0


def test_alpha_sign_slows_a_vehicle_that_lags() -> None:
    # vehicle behind its reference: e_x = x_d - x points along the motion, so alpha > 0 and the
    # law decelerates gamma (Remark 4)
    xdot_d = np.array([[2.0, 0, 0]])
    e_x = np.array([[0.5, 0, 0]])
    alpha = alpha_term(xdot_d, e_x, 3.0)
    assert alpha[0] == pytest.approx(2.0 * 0.5 / 5.0)
    acc = coordination_acceleration(
        np.zeros(1), np.ones(1), np.zeros((1, 1)), alpha, np.zeros(1), 1.5, 3.6, np.zeros(1), 0.0
    )
    assert acc[0] < 0


def _simulate(adj, gamma0, offsets, a, b, t_end, mask=None, leader=False):
    n = len(gamma0)
    mask = np.zeros(n) if mask is None else mask
    zeros = np.zeros(n)

    def rhs(t, y):
        g, gd = y[:n], y[n:]
        g0 = t if leader else 0.0
        acc = coordination_acceleration(g, gd, adj, zeros, offsets, a, b, mask, g0)
        return np.concatenate([gd, acc])

    t_eval = np.linspace(0.0, t_end, 401)
    y0 = np.concatenate([gamma0, np.ones(n)])
    sol = solve_ivp(rhs, (0, t_end), y0, t_eval=t_eval, rtol=1e-10, atol=1e-12, method="DOP853")
    assert sol.success
    return sol.t, sol.y[:n].T, sol.y[n:].T


def test_all_to_all_coordinates_at_the_eigenvalue_rate() -> None:
    # the paper's V-A: n = 8, a = 1.5, b = 3.6, its initial virtual times
    n = 8
    adj = np.ones((n, n)) - np.eye(n)
    gamma0 = np.array([2.0, 0, 0, 3.0, 0, 1.0, 0, 1.5])
    t, gamma, gamma_dot = _simulate(adj, gamma0, np.zeros(n), PAPER_A, PAPER_B, 8.0)

    q = q_matrix(n)
    x_tc = np.hstack([gamma @ q.T, gamma_dot - 1.0])
    a_mat = error_dynamics_matrix(adj, PAPER_A, PAPER_B)
    # the nonlinear-looking kernel integrates to exactly the linear error system
    for k in range(0, len(t), 40):
        np.testing.assert_allclose(x_tc[k], expm(a_mat * t[k]) @ x_tc[0], atol=1e-7)

    # spectrum: s^2 + b s + a n = 0 (n-1 times) and -b (mean speed); slowest rate b/2 = 1.8 1/s
    eig = np.linalg.eigvals(a_mat)
    rate = -eig.real.max()
    assert rate == pytest.approx(PAPER_B / 2, rel=1e-9)
    roots = np.roots([1.0, PAPER_B, PAPER_A * n])
    for r in roots:
        assert np.sum(np.abs(eig - r) < 1e-6) == n - 1
    assert np.sum(np.abs(eig + PAPER_B) < 1e-6) == 1

    # the measured decay of ||x_TC|| follows that rate (least-squares slope of its log)
    norm = np.linalg.norm(x_tc, axis=1)
    late = t >= 1.0
    slope = np.polyfit(t[late], np.log(norm[late]), 1)[0]
    assert -slope == pytest.approx(rate, rel=0.1)
    assert norm[-1] < 1e-5 * norm[0]
    assert np.ptp(gamma[-1]) < 1e-5
    assert np.abs(gamma_dot[-1] - 1).max() < 1e-5


def test_offsets_set_the_coordinated_differences() -> None:
    n = 4
    adj = np.zeros((n, n))
    for i in range(n):  # a ring
        adj[i, (i + 1) % n] = adj[(i + 1) % n, i] = 1.0
    offsets = np.array([0.0, 1.0, -2.0, 0.5])
    _, gamma, gamma_dot = _simulate(adj, np.zeros(n), offsets, 2.0, 3.0, 20.0)
    np.testing.assert_allclose(gamma[-1] - gamma[-1, 0], offsets - offsets[0], atol=1e-5)
    np.testing.assert_allclose(gamma_dot[-1], 1.0, atol=1e-5)


def test_virtual_leader_pins_absolute_time() -> None:
    adj = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], dtype=float)  # a line; leader talks to 0
    mask = np.array([1.0, 0.0, 0.0])
    gamma0 = np.array([2.0, -1.0, 3.0])
    offsets = np.array([0.0, 0.5, 1.0])
    t, gamma, _ = _simulate(adj, gamma0, offsets, 2.0, 3.0, 80.0, mask=mask, leader=True)
    np.testing.assert_allclose(gamma[-1] - offsets, t[-1], atol=1e-3)
    # without the leader the fleet agrees, but not on absolute time
    t2, gamma2, _ = _simulate(adj, gamma0, offsets, 2.0, 3.0, 25.0)
    assert np.ptp(gamma2[-1] - offsets) < 1e-4
    assert abs(gamma2[-1, 0] - offsets[0] - t2[-1]) > 0.5


def test_bad_input_raises() -> None:
    n = 3
    z = np.zeros(n)
    with pytest.raises(ValueError, match="adjacency"):
        coordination_acceleration(z, z, np.zeros((2, 2)), z, z, 1.0, 1.0, z, 0.0)
    with pytest.raises(ValueError, match="offsets"):
        coordination_acceleration(z, z, np.zeros((n, n)), z, np.zeros(2), 1.0, 1.0, z, 0.0)
    with pytest.raises(ValueError, match="gains"):
        coordination_acceleration(z, z, np.zeros((n, n)), z, z, -1.0, 1.0, z, 0.0)
    with pytest.raises(ValueError, match="delta"):
        alpha_term(np.zeros((n, 3)), np.zeros((n, 3)), 0.0)
    with pytest.raises(ValueError, match="e_x"):
        alpha_term(np.zeros((n, 3)), np.zeros((n + 1, 3)), 1.0)
    with pytest.raises(ValueError, match="adjacency"):
        error_dynamics_matrix(np.zeros((3, 2)), 1.0, 1.0)
