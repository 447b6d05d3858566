"""The planner's result: one trajectory per vehicle, with solver statistics, and plan.json.

plan.json (format ``fleetsync.plan/1``)::

    {"format": "fleetsync.plan/1", "degree": N,
     "vehicles": [{"name": str, "t_final": float, "control_points": [[x, y, z], ...]}]}

A curve is x(t) = sum_k P_k b_{k,N}(t / t_final), t in [0, t_final]. A piecewise path
(K > 1 pieces, e.g. a given circle) also carries ``"breaks": [t_0, ..., t_K]`` and its
``"control_points"`` is then a list of K lists of points.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.trajectory import Trajectory

__all__ = ["PLAN_FORMAT", "Plan", "SolverStats"]

PLAN_FORMAT = "fleetsync.plan/1"


@dataclass(frozen=True)
class SolverStats:
    """How the plan was found (zeros for given paths)."""

    build_time_s: float = 0.0
    solve_time_s: float = 0.0
    iterations: int = 0
    n_constraints: int = 0
    n_pair_rounds: int = 0
    n_variables: int = 0
    status: str = "given"

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(frozen=True, eq=False)
class Plan:
    """Trajectories of a fleet, in vehicle order.

    Attributes
    ----------
    names : tuple of str
    trajectories : tuple of Trajectory
    stats : SolverStats
    """

    names: tuple[str, ...]
    trajectories: tuple[Trajectory, ...]
    stats: SolverStats = field(default_factory=SolverStats)

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "trajectories", tuple(self.trajectories))
        if len(self.names) != len(self.trajectories):
            raise ValueError("one trajectory per name is needed")

    @classmethod
    def from_trajectories(cls, names: Sequence[str], trajectories: Sequence[Trajectory]) -> Plan:
        """A plan of given paths (no solver)."""
        return cls(tuple(names), tuple(trajectories))

    @property
    def degree(self) -> int:
        return max(tr.degree for tr in self.trajectories)

    @property
    def t_final(self) -> NDArray[np.float64]:
        """Each vehicle's t_i*, s."""
        return np.array([tr.duration for tr in self.trajectories])

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> NDArray[np.float64]:
        """Positions (derivative 0) or time derivatives of every vehicle, shape (n, m, 3).

        Outside [0, t_i*] a vehicle is held at its start or goal (derivatives 0).
        """
        times = np.atleast_1d(np.asarray(t, dtype=float))
        return np.stack([tr.evaluate(times, derivative=derivative) for tr in self.trajectories])

    def to_dict(self) -> dict[str, Any]:
        """plan.json's content (module docstring), with the solver statistics."""
        vehicles = []
        for name, tr in zip(self.names, self.trajectories, strict=True):
            entry: dict[str, Any] = {"name": name, "t_final": float(tr.duration)}
            if tr.n_pieces == 1:
                entry["control_points"] = tr.control_points[0].tolist()
            else:
                entry["breaks"] = tr.breaks.tolist()
                entry["control_points"] = tr.control_points.tolist()
            vehicles.append(entry)
        return {
            "format": PLAN_FORMAT,
            "degree": self.degree,
            "vehicles": vehicles,
            "solver": self.stats.to_dict(),
        }

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> Plan:
        """Read plan.json's content; ValueError names what is wrong."""
        if not isinstance(doc, dict) or doc.get("format") != PLAN_FORMAT:
            raise ValueError(f"not a {PLAN_FORMAT} document")
        vehicles = doc.get("vehicles")
        if not isinstance(vehicles, list) or not vehicles:
            raise ValueError("'vehicles' must be a non-empty list")
        names, trajectories = [], []
        for k, v in enumerate(vehicles):
            try:
                name = str(v["name"])
                points = np.asarray(v["control_points"], dtype=float)
                if "breaks" in v:
                    tr = Trajectory(np.asarray(v["breaks"], dtype=float), points)
                else:
                    tr = Trajectory(np.array([0.0, float(v["t_final"])]), points[None])
            except (KeyError, TypeError, ValueError) as exc:
                raise ValueError(f"vehicles[{k}]: {exc}") from None
            names.append(name)
            trajectories.append(tr)
        solver = doc.get("solver") or {}
        known = SolverStats.__dataclass_fields__
        stats = SolverStats(**{k: solver[k] for k in known if k in solver})
        return cls(tuple(names), tuple(trajectories), stats)
