r"""Time derivatives of a reference x_d(gamma(t)) from the path derivatives (chain rule).

For a path x_d(.) parametrised by the virtual time gamma (Section II-A), with ' = d/dgamma:

.. math::
    \dot x_d &= x_d' \dot\gamma, \\
    \ddot x_d &= x_d'' \dot\gamma^2 + x_d' \ddot\gamma, \\
    x_d^{(3)} &= x_d''' \dot\gamma^3 + 3 x_d'' \dot\gamma \ddot\gamma + x_d' \gamma^{(3)}, \\
    x_d^{(4)} &= x_d'''' \dot\gamma^4 + 6 x_d''' \dot\gamma^2 \ddot\gamma
        + x_d'' (3 \ddot\gamma^2 + 4 \dot\gamma \gamma^{(3)}) + x_d' \gamma^{(4)}.

The first two lines are the commanded motion of Section II-A behind (6)-(7). gamma^(3) and
gamma^(4) are not given by the law (20) in closed form (they involve the derivative of the
network and of alpha); the closed loop passes 0 for them, which affects only the attitude
feed-forward Omega_d, Omegadot_d and not x_d, xdot_d, xddot_d.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from fleetsync.following import _so3 as so3

__all__ = ["chain_rule", "chain_rule_core", "chain_rule_kernel"]


@njit(cache=True)
def chain_rule_kernel(path, gamma_dot, gamma_ddot, gamma_dddot, gamma_ddddot, out):
    """Chain rule for every vehicle (equations in the module docstring), written into ``out``.

    Parameters
    ----------
    path : ndarray (n, 5, 3)
        x_d and its first four derivatives with respect to gamma.
    gamma_dot, gamma_ddot, gamma_dddot, gamma_ddddot : ndarray (n,)
        Time derivatives of gamma (1, 1/s, 1/s^2, 1/s^3).
    out : ndarray (n, 5, 3)
        x_d and its first four time derivatives.
    """
    chain_rule_core(path, gamma_dot, gamma_ddot, gamma_dddot, gamma_ddddot, out)


@njit(**so3.INTERNAL)
def chain_rule_core(path, gamma_dot, gamma_ddot, gamma_dddot, gamma_ddddot, out):
    """:func:`chain_rule_kernel` for compiled callers (no Python wrapper compiled)."""
    n = path.shape[0]
    for i in range(n):
        g1 = gamma_dot[i]
        g2 = gamma_ddot[i]
        g3 = gamma_dddot[i]
        g4 = gamma_ddddot[i]
        for c in range(3):
            p1 = path[i, 1, c]
            p2 = path[i, 2, c]
            p3 = path[i, 3, c]
            p4 = path[i, 4, c]
            out[i, 0, c] = path[i, 0, c]
            out[i, 1, c] = p1 * g1
            out[i, 2, c] = p2 * g1 * g1 + p1 * g2
            out[i, 3, c] = p3 * g1 * g1 * g1 + 3.0 * p2 * g1 * g2 + p1 * g3
            out[i, 4, c] = (
                p4 * g1 * g1 * g1 * g1
                + 6.0 * p3 * g1 * g1 * g2
                + p2 * (3.0 * g2 * g2 + 4.0 * g1 * g3)
                + p1 * g4
            )


def chain_rule(
    path: ArrayLike,
    gamma_dot: ArrayLike,
    gamma_ddot: ArrayLike,
    gamma_dddot: ArrayLike = 0.0,
    gamma_ddddot: ArrayLike = 0.0,
) -> NDArray[np.float64]:
    """Time derivatives (n, 5, 3) of x_d(gamma(t)) from path derivatives (n, 5, 3).

    The gamma derivatives broadcast to (n,).
    """
    p = np.ascontiguousarray(path, dtype=float)
    if p.ndim != 3 or p.shape[1:] != (5, 3):
        raise ValueError(f"path must have shape (n, 5, 3), got {p.shape}")
    n = p.shape[0]
    g1, g2, g3, g4 = (
        np.ascontiguousarray(np.broadcast_to(np.asarray(g, dtype=float), (n,)))
        for g in (gamma_dot, gamma_ddot, gamma_dddot, gamma_ddddot)
    )
    out = np.empty_like(p)
    chain_rule_kernel(p, g1, g2, g3, g4, out)
    return out
