"""Reference problems: swap8 of the paper (Section V), the ringN family and the hard cases.

swap8 (the same problem as ``examples/swap8.yaml``, a test keeps them equal): eight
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

The hard cases users fly (issue 17), where every straight line meets the others in one point:

- circle-antipodalN: N vehicles on one circle of radius 60 m at 10 m height, each to the
  antipodal point through the shared centre, fixed t* = 20 s (6 m/s on average), E = 1 m,
  swap8's limits and energy objective; planar (z pinned at 10 m) or 3-D (z in [0, 20] m);
- show25: a drone-show transition, 25 vehicles from a 5 x 5 grid of 2 m spacing to a ring of
  radius 8 m at 5 m height, grid point to ring slot in order of angle, hover to hover (zero
  boundary velocity and acceleration, v_d,min = 0), v_d,max = 3 m/s, a_d,max = 3 m/s^2,
  E = 1 m, minimum time (free t* in [1, 60] s), z free in [1, 10] m;
- clutter12: 8 vehicles on a circle of radius 16 m swap through a field of 12 obstacles
  (8 cylinders of radius 0.7 m and 4 boxes of 1.6 m, on a jittered 4 x 3 lattice, seed 12),
  planar at 3 m, obstacle clearance 0.5 m, t* = 12 s, v_d in [0.5, 6] m/s, a_d,max = 4;
- lab16-3d: 16 Crazyflies in a 15.8 m lab swap two rows: from x = -6 m to x = 6 m, the
  vehicle at y to -y (0.9 m apart), so that every line meets at the centre; start and goal
  heights 1-2 m (a fixed pattern, from a user's random mission), z free in [0.5, 3.5] m,
  E = 0.3 m, fixed t* = 23.72 s, the Crazyflie preset's desired limits (v_d in [0.2, 1.5] m/s,
  a_d,max = 5 m/s^2), energy objective.

The scale cases of issue 31:

- sphere-swapN: N vehicles on a sphere of radius 15 m about (0, 0, 20) m (a Fibonacci
  lattice), each to its antipode through the centre, hover to hover (zero boundary velocity
  and acceleration, v_d,min = 0), fixed t* = 20 s, E = 1 m, swap8's v_d,max and a_d,max,
  energy objective, in a box 5 m beyond the sphere;
- show-sphereN: a drone-show transition of N vehicles from a square grid of 2 m spacing at
  1 m height (the launch pads) to a Fibonacci lattice on a sphere whose lattice spacing is
  about 2.2 m, centred 3 m above its own radius, each pad to its slot by the assignment of
  least total squared distance (scipy's linear_sum_assignment, as show tools assign), hover
  to hover, v_d,max = 3 m/s, a_d,max = 3 m/s^2, E = 1 m, minimum time (free t* in [1, 120] s),
  in a box 3 m beyond both shapes (above 0.5 m).
"""

from __future__ import annotations

from typing import TypedDict

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry.obstacles import Box, Cylinder, Obstacle
from fleetsync.planner.problem import PlannerSettings, PlanningProblem

__all__ = [
    "certify_arguments",
    "circle_antipodal_problem",
    "cluttered_problem",
    "fibonacci_sphere",
    "lab_swap_problem",
    "ring_problem",
    "show_sphere_problem",
    "show_transition_problem",
    "sphere_swap_problem",
    "swap8_problem",
]

SWAP8_T_FINAL_S = 9.74
SWAP8_HEIGHT_M = 10.0
RING_PACE_S_PER_M = 8.8 / 20.0  # t* per metre of ring radius
CIRCLE_RADIUS_M = 60.0
CIRCLE_T_FINAL_S = 20.0
SHOW_HEIGHT_M = 5.0
SHOW_RING_M = 8.0


def _check_fleet_size(n: object) -> None:
    """ValueError unless n is an integer >= 2 (a scenario's vehicle count)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")


class _HoverEnds(TypedDict):
    """PlanningProblem's boundary keywords (:func:`_hover_ends`)."""

    start_velocities: NDArray[np.float64]
    goal_velocities: NDArray[np.float64]
    start_accelerations: NDArray[np.float64]
    goal_accelerations: NDArray[np.float64]


def _hover_ends(n: int) -> _HoverEnds:
    """PlanningProblem's boundary keywords of n vehicles that start and end hovering."""
    rest = np.zeros((n, 3))
    return {
        "start_velocities": rest,
        "goal_velocities": rest,
        "start_accelerations": rest,
        "goal_accelerations": rest,
    }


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
    radius = 2.0 * n if isinstance(n, (int, np.integer)) else 0.0
    return _antipodal(n, radius, "r", RING_PACE_S_PER_M * radius, planar=True, settings=settings)


def circle_antipodal_problem(
    n: int, *, planar: bool = True, settings: PlannerSettings | None = None
) -> PlanningProblem:
    """circle-antipodalN (module docstring): n vehicles on a 60 m circle swap through its centre."""
    return _antipodal(n, CIRCLE_RADIUS_M, "c", CIRCLE_T_FINAL_S, planar=planar, settings=settings)


def _antipodal(
    n: int,
    radius_m: float,
    prefix: str,
    t_final_s: float,
    *,
    planar: bool,
    settings: PlannerSettings | None,
) -> PlanningProblem:
    """n vehicles evenly on a circle of ``radius_m`` at swap8's height, each to its antipode."""
    _check_fleet_size(n)
    angle = 2.0 * np.pi * np.arange(n) / n
    starts = np.c_[radius_m * np.cos(angle), radius_m * np.sin(angle), np.full(n, SWAP8_HEIGHT_M)]
    goals = np.c_[-starts[:, :2], starts[:, 2]]
    half = radius_m + 5.0
    z_lo, z_hi = (SWAP8_HEIGHT_M, SWAP8_HEIGHT_M) if planar else (0.0, 2.0 * SWAP8_HEIGHT_M)
    return PlanningProblem(
        names=tuple(f"{prefix}{k + 1}" for k in range(n)),
        starts=starts,
        goals=goals,
        v_min=0.5,
        v_max=10.0,
        a_max=5.0,
        clearance=1.0,
        degree=8,
        t_final=t_final_s,
        objective="energy",
        geofence=(np.array([-half, -half, z_lo]), np.array([half, half, z_hi])),
        settings=settings or PlannerSettings(),
    )


def show_transition_problem(*, settings: PlannerSettings | None = None) -> PlanningProblem:
    """show25 (module docstring): a 5 x 5 grid to a ring, hover to hover, at minimum time."""
    n = 25
    g = 2.0 * (np.arange(5) - 2.0)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    grid = np.c_[gx.ravel(), gy.ravel(), np.full(n, SHOW_HEIGHT_M)]
    # the ring slot of each grid point: both in order of their angle around the centre
    order = np.argsort(np.arctan2(grid[:, 1], grid[:, 0]) + 10.0 * (np.hypot(*grid[:, :2].T) == 0))
    slot = 2.0 * np.pi * np.arange(n) / n - np.pi
    ring = np.c_[SHOW_RING_M * np.cos(slot), SHOW_RING_M * np.sin(slot), np.full(n, SHOW_HEIGHT_M)]
    goals = np.empty_like(grid)
    goals[order] = ring
    half = SHOW_RING_M + 3.0
    return PlanningProblem(
        names=tuple(f"s{k + 1}" for k in range(n)),
        starts=grid,
        goals=goals,
        v_min=0.0,
        v_max=3.0,
        a_max=3.0,
        clearance=1.0,
        degree=8,
        t_final=None,
        t_final_bounds=(1.0, 60.0),
        objective="time",
        **_hover_ends(n),
        geofence=(np.array([-half, -half, 1.0]), np.array([half, half, 2.0 * SHOW_HEIGHT_M])),
        settings=settings or PlannerSettings(),
    )


def cluttered_problem(*, settings: PlannerSettings | None = None) -> PlanningProblem:
    """clutter12 (module docstring): 8 vehicles cross a field of 12 pillars and boxes."""
    n = 8
    angle = 2.0 * np.pi * np.arange(n) / n
    radius = 16.0
    starts = np.c_[radius * np.cos(angle), radius * np.sin(angle), np.full(n, 3.0)]
    goals = np.c_[-starts[:, :2], starts[:, 2]]
    rng = np.random.default_rng(12)
    obstacles: list[Obstacle] = []
    centres = np.array([[x, y] for x in (-9.0, -3.0, 3.0, 9.0) for y in (-6.0, 0.0, 6.0)])
    centres += rng.uniform(-1.0, 1.0, centres.shape)
    for k, (x, y) in enumerate(centres):
        if k % 3 == 2:
            obstacles.append(Box(np.array([x, y, 3.0]), np.array([0.8, 0.8, 3.0])))
        else:
            obstacles.append(Cylinder(np.array([x, y, 3.0]), 0.7, 3.0))
    return PlanningProblem(
        names=tuple(f"k{k + 1}" for k in range(n)),
        starts=starts,
        goals=goals,
        v_min=0.5,
        v_max=6.0,
        a_max=4.0,
        clearance=1.0,
        degree=8,
        t_final=12.0,
        objective="energy",
        geofence=(np.array([-20.0, -20.0, 3.0]), np.array([20.0, 20.0, 3.0])),
        obstacles=tuple(obstacles),
        obstacle_clearance=0.5,
        settings=settings or PlannerSettings(),
    )


SPHERE_SWAP_RADIUS_M = 15.0
SPHERE_SWAP_CENTRE_Z_M = 20.0
SHOW_PAD_SPACING_M = 2.0
SHOW_SLOT_SPACING_M = 2.2


def fibonacci_sphere(n: int, radius_m: float) -> NDArray[np.float64]:
    """n points spread evenly on a sphere of ``radius_m`` about the origin (golden-angle
    spiral), (n, 3) m; neighbouring points lie about ``radius_m * sqrt(4 pi / n)`` apart."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    r = np.sqrt(1.0 - z**2)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * k
    return radius_m * np.c_[r * np.cos(phi), r * np.sin(phi), z]


def sphere_swap_problem(n: int, *, settings: PlannerSettings | None = None) -> PlanningProblem:
    """sphere-swapN (module docstring): n vehicles on a sphere swap to their antipodes, hover to hover."""
    _check_fleet_size(n)
    centre = np.array([0.0, 0.0, SPHERE_SWAP_CENTRE_Z_M])
    offsets = fibonacci_sphere(int(n), SPHERE_SWAP_RADIUS_M)
    half = SPHERE_SWAP_RADIUS_M + 5.0
    return PlanningProblem(
        names=tuple(f"p{k + 1}" for k in range(n)),
        starts=centre + offsets,
        goals=centre - offsets,
        v_min=0.0,
        v_max=10.0,
        a_max=5.0,
        clearance=1.0,
        degree=8,
        t_final=CIRCLE_T_FINAL_S,
        objective="energy",
        **_hover_ends(n),
        geofence=(centre - half, centre + half),
        settings=settings or PlannerSettings(),
    )


def show_sphere_problem(n: int, *, settings: PlannerSettings | None = None) -> PlanningProblem:
    """show-sphereN (module docstring): n drones from launch pads to a sphere, at minimum time."""
    from scipy.optimize import linear_sum_assignment

    _check_fleet_size(n)
    side = int(np.ceil(np.sqrt(n)))
    g = SHOW_PAD_SPACING_M * (np.arange(side) - 0.5 * (side - 1))
    gx, gy = np.meshgrid(g, g, indexing="ij")
    pads = np.c_[gx.ravel(), gy.ravel(), np.ones(side * side)][:n]
    radius = SHOW_SLOT_SPACING_M * np.sqrt(n / (4.0 * np.pi))
    slots = fibonacci_sphere(int(n), radius) + np.array([0.0, 0.0, radius + 3.0])
    cost = np.sum((pads[:, None, :] - slots[None, :, :]) ** 2, axis=2)
    _, slot_of_pad = linear_sum_assignment(cost)
    goals = slots[slot_of_pad]
    both = np.r_[pads, goals]
    return PlanningProblem(
        names=tuple(f"d{k + 1}" for k in range(n)),
        starts=pads,
        goals=goals,
        v_min=0.0,
        v_max=3.0,
        a_max=3.0,
        clearance=1.0,
        degree=8,
        t_final=None,
        t_final_bounds=(1.0, 120.0),
        objective="time",
        **_hover_ends(n),
        geofence=(
            np.r_[both[:, :2].min(axis=0) - 3.0, 0.5],
            both.max(axis=0) + 3.0,
        ),
        settings=settings or PlannerSettings(),
    )


_LAB16_START_Z = (1.5, 1.0, 1.0, 2.0, 1.5, 2.0, 1.0, 1.0, 1.0, 1.0, 1.5, 2.0, 1.0, 1.5, 1.5, 1.0)
_LAB16_GOAL_Z = (2.0, 2.0, 1.0, 1.5, 1.0, 2.0, 1.5, 1.5, 1.0, 1.0, 1.5, 1.5, 1.5, 2.0, 1.5, 2.0)


def lab_swap_problem(*, settings: PlannerSettings | None = None) -> PlanningProblem:
    """lab16-3d (module docstring): 16 Crazyflies swap two rows through one point, in 3-D."""
    n = 16
    y = 0.9 * (np.arange(n) - n // 2)
    starts = np.c_[np.full(n, -6.0), y, _LAB16_START_Z]
    goals = np.c_[np.full(n, 6.0), -y, _LAB16_GOAL_Z]
    return PlanningProblem(
        names=tuple(f"cf{k + 1}" for k in range(n)),
        starts=starts,
        goals=goals,
        v_min=0.2,
        v_max=1.5,
        a_max=5.0,
        clearance=0.3,
        degree=8,
        t_final=23.72,
        objective="energy",
        geofence=(np.array([-7.9, -7.9, 0.5]), np.array([7.9, 7.9, 3.5])),
        settings=settings or PlannerSettings(),
    )


class CertifyArguments(TypedDict):
    """Keywords of ``verify.plan_check.certify_plan`` (:func:`certify_arguments`)."""

    v_min: NDArray[np.float64]
    v_max: NDArray[np.float64]
    a_max: NDArray[np.float64]
    clearance: float
    obstacles: tuple[Obstacle, ...]
    obstacle_clearance: float
    geofence: tuple[NDArray[np.float64], NDArray[np.float64]] | None
    names: tuple[str, ...]


def certify_arguments(problem: PlanningProblem) -> CertifyArguments:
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
