"""Time coordination over time-varying networks (Sections III-IV of Cichella et al. 2015).

Usable alone from Python on numpy arrays; imports nothing else of fleetsync. The
network-model protocol, :class:`NetworkModel`, is the extension point for a new network
(CONTRIBUTING.md, "Adding a network model").

::

    graphs      Q_n of Remark 2, Laplacians L = D - A, Lbar = Q L Q^T
    law         the coordination law (20) as numba kernels, its alpha term, and the
                error-dynamics matrix of [xi; z]
    networks    network models that give the adjacency A(t): AllToAll (V-A), RangeLimited
                (V-B), Lossy, Scheduled, Delayed, and their compiled form for the closed loop
    qos         the quality of service (17): mu exactly for a piecewise-constant L(t), the
                running estimate mu_hat of Fig. 5
    offsets     desired offsets o(t) and the virtual leader gamma_0(t) = t

The ``*_core`` kernels (called from compiled code only) stay in their modules.

Examples
--------
>>> import numpy as np
>>> from fleetsync.coordination import laplacian, q_matrix
>>> q = q_matrix(3)
>>> bool(abs(q @ q.T - np.eye(2)).max() < 1e-12), laplacian(np.ones((3, 3))).diagonal().tolist()
(True, [2.0, 2.0, 2.0])
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

#: public name -> module that defines it, imported on first use: the graphs and QoS modules
#: (used by the metrics) do not load numba, which the kernels of law, networks, offsets need
_HOME = {
    "laplacian": "fleetsync.coordination.graphs",
    "projected_laplacian": "fleetsync.coordination.graphs",
    "q_matrix": "fleetsync.coordination.graphs",
    "alpha_term": "fleetsync.coordination.law",
    "coordination_acceleration": "fleetsync.coordination.law",
    "coordination_acceleration_delayed": "fleetsync.coordination.law",
    "error_dynamics_matrix": "fleetsync.coordination.law",
    "AllToAll": "fleetsync.coordination.networks",
    "CompiledNetwork": "fleetsync.coordination.networks",
    "Delayed": "fleetsync.coordination.networks",
    "Lossy": "fleetsync.coordination.networks",
    "NetworkModel": "fleetsync.coordination.networks",
    "RangeLimited": "fleetsync.coordination.networks",
    "Scheduled": "fleetsync.coordination.networks",
    "adjacency_kernel": "fleetsync.coordination.networks",
    "OffsetSchedule": "fleetsync.coordination.offsets",
    "VirtualLeader": "fleetsync.coordination.offsets",
    "offsets_kernel": "fleetsync.coordination.offsets",
    "QoS": "fleetsync.coordination.qos",
    "mu_exact": "fleetsync.coordination.qos",
    "mu_hat": "fleetsync.coordination.qos",
    "window_lambda_min": "fleetsync.coordination.qos",
}

__all__ = [
    "AllToAll",
    "CompiledNetwork",
    "Delayed",
    "Lossy",
    "NetworkModel",
    "OffsetSchedule",
    "QoS",
    "RangeLimited",
    "Scheduled",
    "VirtualLeader",
    "adjacency_kernel",
    "alpha_term",
    "coordination_acceleration",
    "coordination_acceleration_delayed",
    "error_dynamics_matrix",
    "laplacian",
    "mu_exact",
    "mu_hat",
    "offsets_kernel",
    "projected_laplacian",
    "q_matrix",
    "window_lambda_min",
]

if TYPE_CHECKING:
    from fleetsync.coordination.graphs import laplacian, projected_laplacian, q_matrix
    from fleetsync.coordination.law import (
        alpha_term,
        coordination_acceleration,
        coordination_acceleration_delayed,
        error_dynamics_matrix,
    )
    from fleetsync.coordination.networks import (
        AllToAll,
        CompiledNetwork,
        Delayed,
        Lossy,
        NetworkModel,
        RangeLimited,
        Scheduled,
        adjacency_kernel,
    )
    from fleetsync.coordination.offsets import OffsetSchedule, VirtualLeader, offsets_kernel
    from fleetsync.coordination.qos import QoS, mu_exact, mu_hat, window_lambda_min


def __getattr__(name: str) -> object:
    if name in _HOME:
        return getattr(import_module(_HOME[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
