"""Time coordination over time-varying networks (Sections III-IV of Cichella et al. 2015).

Graph matrices (Q_n of Remark 2, Laplacians, Lbar), the coordination law (20) as numba kernels,
network models that give the adjacency A(t), the network's quality of service (17), and desired
offsets o(t). Imports nothing else of fleetsync.
"""

from coordination.graphs import laplacian, projected_laplacian, q_matrix
from coordination.law import (
    alpha_term,
    coordination_acceleration,
    coordination_acceleration_delayed,
    error_dynamics_matrix,
)
from coordination.networks import (
    AllToAll,
    CompiledNetwork,
    Delayed,
    Lossy,
    NetworkModel,
    RangeLimited,
    Scheduled,
    adjacency_kernel,
)
from coordination.offsets import OffsetSchedule, VirtualLeader, offsets_kernel
from coordination.qos import QoS, mu_exact, mu_hat, window_lambda_min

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
