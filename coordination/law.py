r"""The time-coordination law (20) as numba kernels, vectorised over the vehicles.

The law drives the virtual times gamma_i (4) of the n vehicles:

.. math::
    \ddot\gamma = -b (\dot\gamma - 1_n) - a L(t) (\gamma - o(t)) - \bar\alpha(x_{PF})
                    - a\, m \odot (\gamma - o(t) - \gamma_0(t) 1_n)

where L(t) is the Laplacian of the network at time t, o(t) the desired offsets (the fleet is
coordinated when gamma_i - gamma_j = o_i - o_j; o = 0 is the paper's simultaneous arrival), and
the last term is an optional virtual leader gamma_0(t) (absolute time) heard by the vehicles
with m_i > 0 (m = 0 recovers the paper exactly).

The kernels are compiled with ``@njit(cache=True)`` so that they are ordinary callables from
Python; the simulation loop calls their ``*_core`` versions at every step (the same code
without the Python wrapper, :mod:`fleetsync.coordination._jit`). Argument shapes are checked with
constant-message ValueErrors (numba cannot format messages).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from fleetsync.coordination._jit import INTERNAL
from fleetsync.coordination.graphs import laplacian, q_matrix

if TYPE_CHECKING:
    from fleetsync.coordination.network_kernels import LinkScratch

__all__ = [
    "alpha_term",
    "alpha_term_core",
    "coordination_acceleration",
    "coordination_acceleration_delayed",
    "coordination_acceleration_delayed_core",
    "coordination_acceleration_links",
    "coordination_acceleration_links_core",
    "error_dynamics_matrix",
]


@njit(cache=True)
def coordination_acceleration(
    gamma: NDArray[np.float64],
    gamma_dot: NDArray[np.float64],
    adjacency: NDArray[np.float64],
    alpha: NDArray[np.float64],
    offsets: NDArray[np.float64],
    a: float,
    b: float,
    leader_gain_mask: NDArray[np.float64],
    leader_gamma: float,
) -> NDArray[np.float64]:
    r"""Coordination control input gamma_ddot of law (20), with offsets and a virtual leader.

    .. math::
        \ddot\gamma_i = -b (\dot\gamma_i - 1)
            - a \sum_j A_{ij} \big((\gamma_i - o_i) - (\gamma_j - o_j)\big)
            - \bar\alpha_i - a\, m_i (\gamma_i - o_i - \gamma_0)

    i.e. ``-b z - a L (gamma - o) - alpha`` with L = diag(A 1) - A (the paper's (20) in matrix
    form; its sum form over the neighbour set N_i for o = 0, m = 0).

    Parameters
    ----------
    gamma, gamma_dot : ndarray, shape (n,)
        Virtual times gamma_i (s) and their rates (dimensionless).
    adjacency : ndarray, shape (n, n), float64
        Link weights at this instant; row i lists whom vehicle i hears (A_ij > 0), the diagonal
        is ignored. Symmetric for the paper's bidirectional networks (Assumption 2).
    alpha : ndarray, shape (n,)
        Path-following term alpha_i of (20) (see :func:`alpha_term`); zeros for ideal following.
    offsets : ndarray, shape (n,)
        Desired offsets o_i (s) at this instant.
    a, b : float
        Coordination gains of (20), a >= 0 (1/s^2), b >= 0 (1/s).
    leader_gain_mask : ndarray, shape (n,), float64
        m_i, weight of the link from the virtual leader to vehicle i (all zero: no leader).
    leader_gamma : float
        gamma_0(t) of the virtual leader (s); t for a leader that keeps absolute time.

    Returns
    -------
    ndarray, shape (n,)
        gamma_ddot (1/s).
    """
    if offsets.shape[0] != gamma.shape[0]:
        raise ValueError("coordination_acceleration: gamma_dot, alpha and offsets must be (n,)")
    # what every neighbour hears without delay is its own coordination state gamma_j - o_j
    return coordination_acceleration_delayed_core(
        gamma,
        gamma_dot,
        gamma - offsets,
        adjacency,
        alpha,
        offsets,
        a,
        b,
        leader_gain_mask,
        leader_gamma,
    )


@njit(cache=True)
def coordination_acceleration_delayed(
    gamma: NDArray[np.float64],
    gamma_dot: NDArray[np.float64],
    heard: NDArray[np.float64],
    adjacency: NDArray[np.float64],
    alpha: NDArray[np.float64],
    offsets: NDArray[np.float64],
    a: float,
    b: float,
    leader_gain_mask: NDArray[np.float64],
    leader_gamma: float,
) -> NDArray[np.float64]:
    r"""Law (20) when the neighbours' states arrive late (outside the paper's Assumption 2).

    .. math::
        \ddot\gamma_i = -b (\dot\gamma_i - 1)
            - a \sum_j A_{ij} \big((\gamma_i - o_i) - h_j\big) - \bar\alpha_i
            - a\, m_i (\gamma_i - o_i - \gamma_0)

    where h_j = gamma_j(t - tau) - o_j(t - tau) is the coordination state vehicle j sent tau
    seconds ago. With h = gamma - offsets it equals :func:`coordination_acceleration`.

    Parameters
    ----------
    heard : ndarray, shape (n,)
        h_j, the delayed coordination states (s) as received.

    The other parameters are those of :func:`coordination_acceleration`.
    """
    return coordination_acceleration_delayed_core(
        gamma, gamma_dot, heard, adjacency, alpha, offsets, a, b, leader_gain_mask, leader_gamma
    )


@njit(**INTERNAL)
def coordination_acceleration_delayed_core(
    gamma, gamma_dot, heard, adjacency, alpha, offsets, a, b, leader_gain_mask, leader_gamma
):
    """:func:`coordination_acceleration_delayed` for compiled callers (no Python wrapper)."""
    n = gamma.shape[0]
    if heard.shape[0] != n:
        raise ValueError("coordination_acceleration_delayed: heard must be (n,)")
    if gamma_dot.shape[0] != n or alpha.shape[0] != n or offsets.shape[0] != n:
        raise ValueError(
            "coordination_acceleration_delayed: gamma_dot, alpha and offsets must be (n,)"
        )
    if leader_gain_mask.shape[0] != n:
        raise ValueError("coordination_acceleration_delayed: leader_gain_mask must be (n,)")
    if adjacency.shape[0] != n or adjacency.shape[1] != n:
        raise ValueError("coordination_acceleration_delayed: adjacency must be (n, n)")
    if a < 0.0 or b < 0.0:
        raise ValueError("coordination_acceleration_delayed: gains a and b must be >= 0")
    out = np.empty(n)
    for i in range(n):
        e_i = gamma[i] - offsets[i]
        consensus = 0.0
        for j in range(n):
            if j != i:
                w = adjacency[i, j]
                if w != 0.0:
                    consensus += w * (e_i - heard[j])
        leader = leader_gain_mask[i] * (e_i - leader_gamma)
        out[i] = -b * (gamma_dot[i] - 1.0) - a * (consensus + leader) - alpha[i]
    return out


@njit(**INTERNAL)
def _unit_consensus(e, heard, linked, consensus):
    """consensus_i += sum over j in order of (e_i - h_j) where linked[j, i] (unit weights).

    Four rows of ``linked`` per pass over i, each sum still taking j = 0, 1, 2, ... in turn:
    the running sums are read and written a quarter as often.
    """
    n = e.shape[0]
    j = 0
    while j + 4 <= n:
        h0 = heard[j]
        h1 = heard[j + 1]
        h2 = heard[j + 2]
        h3 = heard[j + 3]
        r0 = linked[j]
        r1 = linked[j + 1]
        r2 = linked[j + 2]
        r3 = linked[j + 3]
        for i in range(n):
            e_i = e[i]
            acc = consensus[i]
            acc += (e_i - h0) if r0[i] != 0 else 0.0
            acc += (e_i - h1) if r1[i] != 0 else 0.0
            acc += (e_i - h2) if r2[i] != 0 else 0.0
            acc += (e_i - h3) if r3[i] != 0 else 0.0
            consensus[i] = acc
        j += 4
    while j < n:
        h_j = heard[j]
        row = linked[j]
        for i in range(n):
            consensus[i] += (e[i] - h_j) if row[i] != 0 else 0.0
        j += 1


@njit(cache=True)
def coordination_acceleration_links(
    gamma: NDArray[np.float64],
    gamma_dot: NDArray[np.float64],
    heard: NDArray[np.float64],
    links: LinkScratch,
    alpha: NDArray[np.float64],
    offsets: NDArray[np.float64],
    a: float,
    b: float,
    leader_gain_mask: NDArray[np.float64],
    leader_gamma: float,
) -> NDArray[np.float64]:
    r""":func:`coordination_acceleration_links_core` from Python (the closed loop calls the core).

    .. math::
        \ddot\gamma_i = -b (\dot\gamma_i - 1)
            - a \sum_j A_{ij} \big((\gamma_i - o_i) - h_j\big) - \bar\alpha_i
            - a\, m_i (\gamma_i - o_i - \gamma_0)

    with A_ij = links.weights_t[j, i] where links.linked[i, j] (law (20) with delayed states,
    :func:`coordination_acceleration_delayed`).

    Parameters
    ----------
    gamma, gamma_dot : ndarray, shape (n,)
        Virtual times (s) and their rates (-).
    heard : ndarray, shape (n,)
        The coordination states h_j heard (s).
    links : LinkScratch
        The links, after :func:`fleetsync.coordination.network_kernels.links_core`.
    alpha : ndarray, shape (n,)
        Path-following term of (20).
    offsets : ndarray, shape (n,)
        Desired offsets o_i (s).
    a, b : float
        Gains of (20), >= 0 (1/s^2, 1/s).
    leader_gain_mask : ndarray, shape (n,)
        m_i of the virtual leader.
    leader_gamma : float
        gamma_0(t) (s).

    Returns
    -------
    ndarray, shape (n,)
        gamma_ddot (1/s), the numbers of :func:`coordination_acceleration_delayed` on the dense
        adjacency, bit for bit.
    """
    return coordination_acceleration_links_core(
        gamma, gamma_dot, heard, links, alpha, offsets, a, b, leader_gain_mask, leader_gamma
    )


@njit(**INTERNAL)
def coordination_acceleration_links_core(
    gamma, gamma_dot, heard, links, alpha, offsets, a, b, leader_gain_mask, leader_gamma
):
    r"""Law (20) of :func:`coordination_acceleration_delayed` on the closed loop's links.

    The same numbers as :func:`coordination_acceleration_delayed_core` with the adjacency of
    ``links`` (a :class:`fleetsync.coordination.network_kernels.LinkScratch`, A_ij =
    weights_t[j, i] where linked[i, j]), bit for bit: each vehicle's consensus sum
    sum_j A_ij (e_i - h_j), e_i = gamma_i - o_i, adds its terms in the same order (j = 0, 1,
    ...), from +0, with the same products; a pair without a link adds +0, which leaves a sum
    that started at +0 unchanged (x + 0 = x, and a round-to-nearest sum is -0 only if both
    terms are). The sums of all i advance together over j, so the loop over i is a vector
    loop over contiguous rows of ``linked`` and ``weights_t`` (w = 1 exactly when every
    weight is 1: 1 * x = x).

    Parameters are those of :func:`coordination_acceleration_delayed`, ``links`` in place of
    ``adjacency``.
    """
    n = gamma.shape[0]
    if heard.shape[0] != n or gamma_dot.shape[0] != n or alpha.shape[0] != n:
        raise ValueError("coordination_acceleration_links: heard, gamma_dot, alpha must be (n,)")
    if offsets.shape[0] != n or leader_gain_mask.shape[0] != n:
        raise ValueError("coordination_acceleration_links: offsets, leader mask must be (n,)")
    linked = links.linked
    weights_t = links.weights_t
    if linked.shape[0] != n or linked.shape[1] != n or weights_t.shape[1] != n:
        raise ValueError("coordination_acceleration_links: links must be for n vehicles")
    if a < 0.0 or b < 0.0:
        raise ValueError("coordination_acceleration_links: gains a and b must be >= 0")
    e = np.empty(n)
    for i in range(n):
        e[i] = gamma[i] - offsets[i]
    consensus = np.zeros(n)
    if links.key[2] == 1:
        _unit_consensus(e, heard, linked, consensus)
    else:
        for j in range(n):
            h_j = heard[j]
            row = linked[j]
            w_row = weights_t[j]
            for i in range(n):
                w = w_row[i]
                term = w * (e[i] - h_j)
                consensus[i] += term if (row[i] != 0 and w != 0.0) else 0.0
    out = np.empty(n)
    for i in range(n):
        leader = leader_gain_mask[i] * (e[i] - leader_gamma)
        out[i] = -b * (gamma_dot[i] - 1.0) - a * (consensus[i] + leader) - alpha[i]
    return out


@njit(cache=True)
def alpha_term(
    xdot_d: NDArray[np.float64], e_x: NDArray[np.float64], delta: float
) -> NDArray[np.float64]:
    r"""Path-following dependent term of (20), one value per vehicle.

    .. math::
        \bar\alpha_i = \frac{\dot x_{d,i}^T e_{x,i}}{\|\dot x_{d,i}\| + \delta}

    with e_x,i = x_d,i - x_i (8). A vehicle behind its reference (e_x along xdot_d) gets
    alpha_i > 0, which slows its gamma_i so the reference waits for it (Remark 4).

    Parameters
    ----------
    xdot_d : ndarray, shape (n, 3)
        Commanded velocities dx_d,i(gamma_i(t))/dt (m/s).
    e_x : ndarray, shape (n, 3)
        Position errors x_d,i - x_i (m).
    delta : float
        Design parameter delta > 0 (m/s).

    Returns
    -------
    ndarray, shape (n,)
        alpha; it carries the units of e_x (m) and enters gamma_ddot (1/s) as is, as in (20).
    """
    return alpha_term_core(xdot_d, e_x, delta)


@njit(**INTERNAL)
def alpha_term_core(xdot_d, e_x, delta):
    """:func:`alpha_term` for compiled callers (no Python wrapper compiled)."""
    n = xdot_d.shape[0]
    if e_x.shape[0] != n or xdot_d.shape[1] != 3 or e_x.shape[1] != 3:
        raise ValueError("alpha_term: xdot_d and e_x must both be (n, 3)")
    if not delta > 0.0:
        raise ValueError("alpha_term: delta must be > 0")
    out = np.empty(n)
    for i in range(n):
        dot = 0.0
        sq = 0.0
        for k in range(3):
            dot += xdot_d[i, k] * e_x[i, k]
            sq += xdot_d[i, k] * xdot_d[i, k]
        out[i] = dot / (np.sqrt(sq) + delta)
    return out


def error_dynamics_matrix(adjacency: ArrayLike, a: float, b: float) -> NDArray[np.float64]:
    r"""State matrix of the time-coordination error dynamics for one network.

    With xi = Q (gamma - o) (18) and z = gamma_dot - 1 (19), law (20) gives exactly (L 1 = 0,
    so L (gamma - o) = L Q^T xi; o constant):

    .. math::
        \frac{d}{dt}\begin{bmatrix}\xi\\ z\end{bmatrix} =
        \begin{bmatrix} 0 & Q \\ -a L Q^T & -b I_n \end{bmatrix}
        \begin{bmatrix}\xi\\ z\end{bmatrix}
        - \begin{bmatrix}0\\ I_n\end{bmatrix}\bar\alpha

    Parameters
    ----------
    adjacency : array_like, shape (n, n)
        Link weights (row i: whom vehicle i hears).
    a, b : float
        Gains of (20), >= 0.

    Returns
    -------
    ndarray, shape (2n - 1, 2n - 1)
    """
    adj = np.asarray(adjacency, dtype=float)
    if adj.ndim != 2 or adj.shape[0] != adj.shape[1] or adj.shape[0] < 2:
        raise ValueError(f"adjacency must be a square (n, n) array with n >= 2, got {adj.shape}")
    if a < 0 or b < 0:
        raise ValueError(f"gains a and b must be >= 0, got a={a}, b={b}")
    n = adj.shape[0]
    q = q_matrix(n)
    lap = laplacian(adj)
    top = np.hstack([np.zeros((n - 1, n - 1)), q])
    bottom = np.hstack([-a * lap @ q.T, -b * np.eye(n)])
    return np.vstack([top, bottom])
