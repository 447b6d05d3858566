"""Time coordination over time-varying networks (Sections III-IV of Cichella et al. 2015).

Graph matrices (Q_n of Remark 2, Laplacians, Lbar), the coordination law (20) as numba kernels,
network models that give the adjacency A(t), the network's quality of service (17), and desired
offsets o(t). Imports nothing else of fleetsync.
"""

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
