"""Reference problems: swap8 of the paper (Section V) and the ringN benchmark family.

swap8 (DESIGN.md, "Reference scenarios"; the same problem as ``examples/swap8.yaml``): eight
quadrotors at the corners and edge midpoints of a 40 m x 40 m room at one height (z = 10 m),
each flying to the opposite point, arriving together, E = 1 m. The paper does not give its
planner's limits or objective; these settings reproduce its timeline:

- fixed t* = 9.74 s: the paper's fleet *arrives* at t ~ 8.8 s after starting with gamma(0)
  = (2, 0, 0, 3, 0, 1, 0, 1.5) s, and law (20) settles every gamma on t plus the mean of
  those offsets, 0.94 s, so the paths themselves last 8.8 + 0.94 s;
- energy objective :math:`\\sum_i \\int \\|x_i''\\|^2 dt`, degree 8;
- desired limits v_d,min = 0.5 m/s, v_d,max = 10 m/s, a_d,max = 5 m/s^2 (the corner vehicles
  need 56.6 m / 9.74 s = 5.8 m/s on average);
- geofence x, y in [-25, 25] m with z pinned at 10 m ("maintaining constant equal height";
  the geofence is 5 m wider than the room because points on the boundary itself cannot be
  certified inside).

ringN: N vehicles on a circle of radius 2N m at z = 10 m, each flying to the antipodal point,
with swap8's limits and objective, E = 1 m, and t* = 8.8 s * (2N m) / (20 m): 8.8 s per 20 m
of radius, the paper's pace across the room, scaled with the radius.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.problem import PlannerSettings, PlanningProblem

__all__ = ["certify_arguments", "ring_problem", "swap8_problem"]

SWAP8_T_FINAL_S = 9.74
SWAP8_HEIGHT_M = 10.0
RING_PACE_S_PER_M = 8.8 / 20.0  # t* per metre of ring radius


def swap8_problem(
    *, planar: bool = True, degree: int = 8, settings: PlannerSettings | None = None
) -> PlanningProblem:
    """swap8 of the paper (module docstring); planar=False frees z within [0, 20] m."""
    corners = np.array(
        [[-20, -20], [0, -20], [20, -20], [20, 0], [20, 20], [0, 20], [-20, 20], [-20, 0]],
        dtype=np.float64,
    )
    z = np.full(8, SWAP8_HEIGHT_M)
    starts = np.c_[corners, z]
    goals = np.c_[-corners, z]
    if planar:
        fence = (np.array([-25.0, -25.0, SWAP8_HEIGHT_M]), np.array([25.0, 25.0, SWAP8_HEIGHT_M]))
    else:
        fence = (np.array([-25.0, -25.0, 0.0]), np.array([25.0, 25.0, 20.0]))
    return PlanningProblem(
        names=tuple(f"uav{k + 1}" for k in range(8)),
        starts=starts,
        goals=goals,
        v_min=0.5,
        v_max=10.0,
        a_max=5.0,
        clearance=1.0,
        degree=degree,
        t_final=SWAP8_T_FINAL_S,
        objective="energy",
        geofence=fence,
        settings=settings or PlannerSettings(),
    )


def ring_problem(n: int, *, settings: PlannerSettings | None = None) -> PlanningProblem:
    """ringN (module docstring): n >= 2 vehicles, radius 2n m, antipodal goals."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    radius = 2.0 * n
    angle = 2.0 * np.pi * np.arange(n) / n
    starts = np.c_[radius * np.cos(angle), radius * np.sin(angle), np.full(n, SWAP8_HEIGHT_M)]
    goals = np.c_[-starts[:, :2], starts[:, 2]]
    half = radius + 5.0
    return PlanningProblem(
        names=tuple(f"r{k + 1}" for k in range(n)),
        starts=starts,
        goals=goals,
        v_min=0.5,
        v_max=10.0,
        a_max=5.0,
        clearance=1.0,
        degree=8,
        t_final=RING_PACE_S_PER_M * radius,
        objective="energy",
        geofence=(np.array([-half, -half, SWAP8_HEIGHT_M]), np.array([half, half, SWAP8_HEIGHT_M])),
        settings=settings or PlannerSettings(),
    )


def certify_arguments(problem: PlanningProblem) -> dict[str, Any]:
    """Keyword arguments of ``verify.plan_check.certify_plan`` for a problem's limits."""
    return {
        "v_min": np.asarray(problem.v_min),
        "v_max": np.asarray(problem.v_max),
        "a_max": np.asarray(problem.a_max),
        "clearance": problem.clearance,
        "obstacles": tuple(problem.obstacles),
        "obstacle_clearance": problem.obstacle_clearance,
        "geofence": problem.geofence,
        "names": problem.names,
    }
