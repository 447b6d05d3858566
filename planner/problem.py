"""Problem 1 of the paper as data: what the planner must find.

A :class:`PlanningProblem` holds numpy arrays only, so the planner can be used from Python
without any mission file.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from planner.obstacles import Box, Cylinder, Sphere

__all__ = ["PlanningInfeasible", "PlanningProblem"]

FloatArray = NDArray[np.float64]
Objective = Literal["energy", "time", "weighted"]


class PlanningInfeasible(Exception):
    """Problem 1 has no solution the planner can find, with a diagnosis.

    Attributes
    ----------
    constraint : str
        The constraint that cannot be met, e.g. ``"clearance (3)"``.
    vehicles : tuple of str
        The vehicles involved.
    suggestion : str
        What to relax.
    """

    def __init__(self, constraint: str, vehicles: Sequence[str], detail: str, suggestion: str):
        self.constraint = constraint
        self.vehicles = tuple(vehicles)
        self.detail = detail
        self.suggestion = suggestion
        who = f" for {', '.join(self.vehicles)}" if self.vehicles else ""
        super().__init__(f"{constraint} cannot be met{who}: {detail}; {suggestion}")


@dataclass(frozen=True, eq=False)
class PlanningProblem:
    r"""Problem 1: n Bezier trajectories meeting (1a)-(1b), (2) or a schedule, and (3).

    Attributes
    ----------
    names : tuple of str
    starts, goals : ndarray (n, 3)
        Fixed end points, m.
    v_min, v_max, a_max : ndarray (n,)
        Desired limits v_d,min, v_d,max (m/s), a_d,max (m/s^2) of (1a)-(1b).
    clearance : float
        E of (3), m: ||x_i(t) - x_j(t)|| >= E for all t and pairs (same time t).
    degree : int
        Bezier degree N.
    t_final : float or None
        Fixed shared final time t* (s); None for a free one in ``t_final_bounds``.
    t_final_bounds : (float, float)
        Bounds of a free t* (s).
    arrival_offsets : ndarray (n,)
        t_i* = t* + offset_i (s); zeros for simultaneous arrival (2).
    objective : "energy" | "time" | "weighted"
        energy: sum_i int_0^{t_i*} ||x_i''||^2 dt (exact in the control points); time: t*;
        weighted: energy + time_weight t*.
    time_weight : float
    start_velocities, goal_velocities : ndarray (n, 3)
        Boundary velocities, m/s; NaN rows are free.
    geofence : (ndarray (3,), ndarray (3,)) or None
        Box every position must stay in, m.
    obstacles : tuple of Sphere | Box | Cylinder
    obstacle_clearance : float
        Distance kept from every obstacle, m.
    pieces : int
        Initial de Casteljau pieces per curve for the speed, acceleration and clearance
        conditions (a power of 2; pieces are split further where a condition is tight).
    """

    names: tuple[str, ...]
    starts: FloatArray
    goals: FloatArray
    v_min: FloatArray
    v_max: FloatArray
    a_max: FloatArray
    clearance: float
    degree: int = 8
    t_final: float | None = None
    t_final_bounds: tuple[float, float] = (0.5, 600.0)
    arrival_offsets: FloatArray | None = None
    objective: Objective = "weighted"
    time_weight: float = 10.0
    start_velocities: FloatArray | None = None
    goal_velocities: FloatArray | None = None
    geofence: tuple[FloatArray, FloatArray] | None = None
    obstacles: tuple[Sphere | Box | Cylinder, ...] = field(default_factory=tuple)
    obstacle_clearance: float = 0.0
    pieces: int = 4

    def __post_init__(self) -> None:
        n = len(self.names)
        if n < 1:
            raise ValueError("names must name at least one vehicle")

        def arr(name: str, shape: tuple[int, ...], fill: float | None = None) -> None:
            value = getattr(self, name)
            if value is None:
                if fill is None:
                    raise ValueError(f"{name} is required")
                value = np.full(shape, fill)
            a = np.array(value, dtype=float)
            if a.shape == () and len(shape) == 1:
                a = np.full(shape, float(a))
            if a.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)

        arr("starts", (n, 3))
        arr("goals", (n, 3))
        arr("v_min", (n,))
        arr("v_max", (n,))
        arr("a_max", (n,))
        arr("arrival_offsets", (n,), 0.0)
        arr("start_velocities", (n, 3), np.nan)
        arr("goal_velocities", (n, 3), np.nan)
        for name in ("starts", "goals", "v_min", "v_max", "a_max", "arrival_offsets"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"{name} must be finite")
        if np.any(self.v_min < 0) or np.any(self.v_max <= self.v_min) or np.any(self.a_max <= 0):
            raise ValueError("limits must satisfy 0 <= v_min < v_max and a_max > 0")
        if not self.clearance > 0:
            raise ValueError(f"clearance must be > 0 m, got {self.clearance}")
        if not 3 <= self.degree <= 20:
            raise ValueError(f"degree must be in 3..20, got {self.degree}")
        if self.t_final is not None and not self.t_final > 0:
            raise ValueError(f"t_final must be > 0 s, got {self.t_final}")
        lo, hi = self.t_final_bounds
        if not 0 < lo < hi:
            raise ValueError(f"t_final_bounds must satisfy 0 < lo < hi, got {self.t_final_bounds}")
        if self.objective not in ("energy", "time", "weighted"):
            raise ValueError(f"objective must be energy, time or weighted, got {self.objective!r}")
        if self.pieces < 1 or self.pieces & (self.pieces - 1):
            raise ValueError(f"pieces must be a power of 2, got {self.pieces}")
        if self.t_final is None and np.any(self.arrival_offsets != 0):
            raise ValueError("arrival offsets need a fixed t_final (the time grid depends on it)")
        object.__setattr__(self, "obstacles", tuple(self.obstacles))

    @property
    def n(self) -> int:
        return len(self.names)
