"""A dense obstacle cluster that a bumped straight-line guess cannot thread (bench and tests).

dense-clusterN: N vehicles on a circle of radius 15 m at 3 m height swap to the antipodal
points through a cluster of 19 obstacles packed around the centre (spheres, boxes and
cylinders on a jittered hexagonal lattice 4.6 m apart, seed 7, 1.1-1.4 m in size), with an
obstacle clearance of 1 m, E = 1 m, z free in [0.5, 9] m inside a 40 m fence: the gaps between
the grown obstacles leave about 1 m to thread, while every straight line crosses the cluster
through its middle. Fixed t* = 14 s, v_d in [0, 6] m/s, a_d,max = 4 m/s^2, energy, degree 8.
"""

from __future__ import annotations

import numpy as np

from fleetsync.geometry.obstacles import Box, Cylinder, Obstacle, Sphere
from fleetsync.planner.problem import PlannerSettings, PlanningProblem

__all__ = ["dense_cluster_obstacles", "dense_cluster_problem"]


def dense_cluster_obstacles(seed: int = 7) -> tuple[Obstacle, ...]:
    """The cluster of dense-clusterN (module docstring): 19 obstacles around the origin."""
    rng = np.random.default_rng(seed)
    spacing = 5.5
    centres = [np.zeros(2)]
    for ring in (1, 2):
        for k in range(6 * ring):
            side, step = divmod(k, ring)
            a0, a1 = np.pi / 3 * side, np.pi / 3 * (side + 1)
            p0 = ring * spacing * np.array([np.cos(a0), np.sin(a0)])
            p1 = ring * spacing * np.array([np.cos(a1), np.sin(a1)])
            centres.append(p0 + (p1 - p0) * step / ring)
    out: list[Obstacle] = []
    for k, c in enumerate(centres):
        x, y = c + rng.uniform(-0.4, 0.4, 2)
        size = float(rng.uniform(1.0, 1.3))
        if k % 3 == 0:
            out.append(Cylinder(np.array([x, y, 4.0]), size, 5.0))
        elif k % 3 == 1:
            out.append(Box(np.array([x, y, 4.0]), np.array([size, size, 5.0])))
        else:
            out.append(Sphere(np.array([x, y, 3.0]), size + 0.3))
    return tuple(out)


def dense_cluster_problem(
    n: int = 10, *, seed: int = 7, settings: PlannerSettings | None = None
) -> PlanningProblem:
    """dense-clusterN (module docstring)."""
    angle = 2.0 * np.pi * (np.arange(n) + 0.25) / n
    radius = 15.0
    starts = np.c_[radius * np.cos(angle), radius * np.sin(angle), np.full(n, 3.0)]
    goals = np.c_[-starts[:, :2], starts[:, 2]]
    return PlanningProblem(
        names=tuple(f"d{k + 1}" for k in range(n)),
        starts=starts,
        goals=goals,
        v_min=0.0,
        v_max=6.0,
        a_max=4.0,
        clearance=1.0,
        degree=8,
        t_final=14.0,
        objective="energy",
        geofence=(np.array([-20.0, -20.0, 1.5]), np.array([20.0, 20.0, 4.5])),
        obstacles=dense_cluster_obstacles(seed),
        obstacle_clearance=1.0,
        settings=settings or PlannerSettings(),
    )
