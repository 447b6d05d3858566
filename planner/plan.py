"""The planner's result: one trajectory per vehicle, with solver statistics, and plan.json.

plan.json (format ``fleetsync.plan/1``)::

    {"format": "fleetsync.plan/1", "mission": str, "degree": N,
     "vehicles": [{"name": str, "t_final": float, "control_points": [[x, y, z], ...]}],
     "solver": {...}, "certified": {...}}

A curve is x(t) = sum_k P_k b_{k,N}(t / t_final), t in [0, t_final] (m, s). A piecewise path
(K > 1 pieces, e.g. a given circle) also carries ``"breaks": [t_0, ..., t_K]`` and its
``"control_points"`` is then a list of K lists of points. ``"solver"`` holds
:class:`SolverStats`; ``"certified"`` (written by the mission layer) the certificate.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import TypedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetsync.geometry.records import PLAN_FORMAT, fleet_from_plan, trajectory_record
from fleetsync.geometry.trajectory import Trajectory

__all__ = ["PLAN_FORMAT", "Plan", "SolverStats"]

FloatArray = NDArray[np.float64]


class PlanRecord(TypedDict):
    """:meth:`Plan.to_dict`: plan.json's content (module docstring)."""

    format: str
    mission: str
    degree: int
    vehicles: list[dict[str, object]]  # geometry.records.trajectory_record, one per vehicle
    solver: dict[str, object]  # SolverStats.to_dict


@dataclass(frozen=True)
class SolverStats:
    """How the plan was found (zeros and status "given" for given paths).

    Attributes
    ----------
    build_time_s : float
        Time spent assembling the NLPs (numpy structures and CasADi functions), s.
    solve_time_s : float
        Time inside IPOPT, summed over the lazy rounds, s.
    iterations : int
        IPOPT iterations, summed over the rounds.
    n_constraints : int
        Rows of the last NLP.
    n_pair_rounds : int
        Lazy rounds (solve, check, add conditions, re-centre the trust region).
    n_variables : int
        Length of the decision vector of the last NLP.
    status : str
        IPOPT's return status of the last round.
    check_time_s : float
        Time in the planner's own certified checks between rounds, s.
    total_time_s : float
        Wall time of :func:`fleetsync.planner.plan`, s.
    n_pairs_constrained : int
        Vehicle pairs with clearance conditions in the last NLP (of n (n - 1) / 2).
    """

    build_time_s: float = 0.0
    solve_time_s: float = 0.0
    iterations: int = 0
    n_constraints: int = 0
    n_pair_rounds: int = 0
    n_variables: int = 0
    status: str = "given"
    check_time_s: float = 0.0
    total_time_s: float = 0.0
    n_pairs_constrained: int = 0

    def to_dict(self) -> dict[str, object]:
        """Flat dict of the fields (SI units)."""
        return asdict(self)


@dataclass(frozen=True, eq=False)
class Plan:
    """Trajectories of a fleet, in vehicle order.

    Attributes
    ----------
    names : tuple of str
    trajectories : tuple of Trajectory
        A planned vehicle has one Bezier piece on [0, t_i*].
    stats : SolverStats
    mission : str
        Mission name written to plan.json.
    """

    names: tuple[str, ...]
    trajectories: tuple[Trajectory, ...]
    stats: SolverStats = field(default_factory=SolverStats)
    mission: str = ""

    def __post_init__(self) -> None:
        names = tuple(str(s) for s in self.names)
        trajectories = tuple(self.trajectories)
        if len(names) != len(trajectories) or not names:
            raise ValueError(
                f"names and trajectories must have the same non-zero length, got {len(names)} "
                f"and {len(trajectories)}"
            )
        for k, tr in enumerate(trajectories):
            if not isinstance(tr, Trajectory):
                raise ValueError(f"trajectories[{k}] must be a Trajectory, got {type(tr).__name__}")
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "trajectories", trajectories)

    @classmethod
    def from_trajectories(cls, names: Sequence[str], trajectories: Sequence[Trajectory]) -> Plan:
        """A plan of given paths (no solver)."""
        return cls(tuple(names), tuple(trajectories))

    @property
    def degree(self) -> int:
        """Bezier degree N (the largest, if given paths differ)."""
        return max(tr.degree for tr in self.trajectories)

    @property
    def t_final(self) -> NDArray[np.float64]:
        """Each vehicle's t_i*, s, shape (n,)."""
        return np.array([tr.duration for tr in self.trajectories])

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> NDArray[np.float64]:
        """Positions (derivative 0, m) or time derivatives (m/s^k) of every vehicle.

        Parameters
        ----------
        t : float or array_like, shape (m,)
            Times, s. Outside [0, t_i*] a vehicle is held at its start or goal.
        derivative : int
            Order k of the time derivative.

        Returns
        -------
        ndarray, shape (n, m, 3)
        """
        times = np.atleast_1d(np.asarray(t, dtype=np.float64))
        if times.ndim != 1:
            raise ValueError(f"t must be a float or a 1-D array, got shape {times.shape}")
        return np.stack([tr.evaluate(times, derivative=derivative) for tr in self.trajectories])

    def to_dict(self) -> PlanRecord:
        """plan.json's content (module docstring), with the solver statistics."""
        vehicles = []
        for name, tr in zip(self.names, self.trajectories, strict=True):
            vehicles.append(trajectory_record(name, tr))
        return {
            "format": PLAN_FORMAT,
            "mission": self.mission,
            "degree": self.degree,
            "vehicles": vehicles,
            "solver": self.stats.to_dict(),
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, object]) -> Plan:
        """Read plan.json's content (module docstring).

        Raises
        ------
        ValueError
            The document is not a plan; the message names the key, e.g.
            ``vehicles[2].t_final must be finite and > 0 s, got -1``.
        """
        names, trajectories = fleet_from_plan(doc)
        solver = (doc.get("solver") if isinstance(doc, Mapping) else None) or {}
        if not isinstance(solver, Mapping):
            raise ValueError("'solver' must be a mapping")
        known = {f.name for f in fields(SolverStats)}
        stats = SolverStats(**{k: solver[k] for k in known if k in solver})
        mission = doc.get("mission") if isinstance(doc, Mapping) else None
        return cls(names, trajectories, stats, str(mission) if mission else "")
