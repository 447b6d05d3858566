r"""A global initial guess through cluttered space: a lattice route, then a Bezier fitted to it.

The bumped straight lines of :mod:`fleetsync.planner.initial_guess` push a path off one
obstacle at a time, sideways, over or under it. In a dense cluster no single push clears the
neighbours too: a fuzzed 12-vehicle mission kept its guesses 0.05-0.46 m from the obstacles
where 1 m was asked, and IPOPT spent rounds (one of 84 s) walking out of them or declared the
round infeasible. There the guess is routed through the free space first:

1. a lattice over the geofence (pinned axes keep one layer; spacing about E / 2, coarser when
   that would exceed ``_MAX_NODES`` nodes), whose nodes keep ``grow`` (the obstacle clearance
   plus E / 2) from every obstacle, by the obstacle protocol's ``signed_distance`` (never the
   shape's type); edges join the face neighbours and the horizontal diagonals whose midpoint is free too;
2. an A* search on it with networkx (Euclidean weights and heuristic) from the node nearest
   the start to the one nearest the goal;
3. the route is shortened by string pulling (a waypoint is dropped when the segment that skips
   it keeps ``grow``, sampled every half lattice step);
4. the degree-N Bezier is fitted by least squares of its free control points to the route
   resampled by arc length at uniform parameter values (a constant pace), with the control
   points the boundary conditions fix held.

The NLP then refines the fitted curve like any other guess: every row, check and certificate
is the same. The lattice is built once per problem and shared by the vehicles.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry import bernstein as bz
from fleetsync.geometry.obstacles import Obstacle

__all__ = ["Lattice", "fit_route", "lattice", "route"]

FloatArray = NDArray[np.float64]

_MAX_NODES = 40_000  # lattice nodes at most (the spacing grows to fit)
_PAD_STEPS = 3  # lattice steps of room around the obstacles, starts and goals


@dataclass(frozen=True)
class Lattice:
    """The free nodes of a lattice and the graph that joins them (:func:`lattice`).

    Attributes
    ----------
    origin : ndarray, shape (3,)
        Position of node (0, 0, 0), m.
    step : ndarray, shape (3,)
        Spacing per axis, m (0 on a pinned axis).
    shape : tuple of int
        Nodes per axis.
    free : ndarray of bool, shape ``shape``
        Nodes that keep ``grow`` from every obstacle.
    grow : float
        The distance the free nodes keep from every obstacle, m.
    graph : networkx.Graph
        Free nodes (flat indices) joined to their free neighbours, weighted by length (m).
    """

    origin: FloatArray
    step: FloatArray
    shape: tuple[int, int, int]
    free: NDArray[np.bool_]
    grow: float
    graph: object

    def position(self, flat: Sequence[int] | NDArray[np.int64]) -> FloatArray:
        """Positions (k, 3) of nodes given by flat index, m."""
        idx = np.stack(np.unravel_index(np.asarray(flat, dtype=np.int64), self.shape), axis=-1)
        return self.origin + idx * self.step

    def nearest_free(self, point: FloatArray) -> int | None:
        """The free node nearest to a point (flat index), None when none is within 3 steps."""
        safe = np.where(self.step > 0, self.step, 1.0)
        centre = np.rint((point - self.origin) / safe).astype(np.int64)
        best: tuple[float, int] | None = None
        span = [range(-3, 4) if self.shape[a] > 1 else range(1) for a in range(3)]
        for off in itertools.product(*span):
            k = centre + np.array(off)
            if np.any(k < 0) or np.any(k >= np.array(self.shape)):
                continue
            if not self.free[tuple(k)]:
                continue
            d = float(np.linalg.norm(self.origin + k * self.step - point))
            flat = int(np.ravel_multi_index(tuple(int(v) for v in k), self.shape))
            if best is None or d < best[0]:
                best = (d, flat)
        return None if best is None else best[1]


def _clearance(obstacles: Sequence[Obstacle], points: FloatArray) -> FloatArray:
    """Smallest signed distance of each point (m, 3) to the obstacles, m."""
    out = np.full(points.shape[0], np.inf)
    for ob in obstacles:
        out = np.minimum(out, np.asarray(ob.signed_distance(points), dtype=np.float64))
    return out


def lattice(
    obstacles: Sequence[Obstacle],
    box: tuple[FloatArray, FloatArray],
    spacing: float,
    grow: float,
) -> Lattice:
    """The free lattice of a box (module docstring, step 1).

    Parameters
    ----------
    obstacles : sequence of Obstacle
    box : (lo, hi)
        The region, m; an axis with lo == hi is pinned (one layer).
    spacing : float
        Wanted spacing, m (grown so that the lattice has at most ``_MAX_NODES`` nodes).
    grow : float
        Distance a free node keeps from every obstacle, m.
    """
    import networkx as nx

    lo, hi = (np.asarray(b, dtype=np.float64) for b in box)
    extent = hi - lo
    moving = extent > 1e-9
    dims = int(np.count_nonzero(moving))
    h = float(spacing)
    if dims:
        volume = float(np.prod(extent[moving] / h + 1.0))
        if volume > _MAX_NODES:
            h *= (volume / _MAX_NODES) ** (1.0 / dims)
    counts = np.where(moving, np.floor(extent / h).astype(np.int64) + 1, 1)
    step = np.where(moving & (counts > 1), extent / np.maximum(counts - 1, 1), 0.0)
    shape = (int(counts[0]), int(counts[1]), int(counts[2]))
    grid = np.stack(np.meshgrid(*(np.arange(c) for c in shape), indexing="ij"), axis=-1)
    nodes = lo + grid.reshape(-1, 3) * step
    free = (_clearance(obstacles, nodes) >= grow).reshape(shape)
    graph = nx.Graph()
    flat = np.arange(free.size).reshape(shape)
    # face neighbours and the diagonals of the horizontal plane: string pulling (route)
    # straightens the staircase, and fewer edges keep the build and the search cheap
    offsets = [
        o
        for o in ((1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, -1, 0))
        if all(o[a] == 0 or shape[a] > 1 for a in range(3))
    ]
    graph.add_nodes_from(flat[free].tolist())
    for off in offsets:
        a = tuple(slice(max(0, -d), shape[k] - max(0, d)) for k, d in enumerate(off))
        b = tuple(slice(max(0, d), shape[k] - max(0, -d)) for k, d in enumerate(off))
        both = free[a] & free[b]
        if not both.any():
            continue
        ia, ib = flat[a][both], flat[b][both]
        mid = lo + 0.5 * (grid[a][both] + grid[b][both]) * step
        ok = _clearance(obstacles, mid) >= grow
        length = float(np.linalg.norm(np.array(off) * step))
        graph.add_weighted_edges_from(
            zip(ia[ok].tolist(), ib[ok].tolist(), itertools.repeat(length), strict=False)
        )
    return Lattice(lo, step, shape, free, float(grow), graph)


def _segment_clear(
    obstacles: Sequence[Obstacle], a: FloatArray, b: FloatArray, grow: float, step: float
) -> bool:
    n = max(2, math.ceil(float(np.linalg.norm(b - a)) / max(step, 1e-3)) + 1)
    s = np.linspace(0.0, 1.0, n)[:, None]
    return bool(np.all(_clearance(obstacles, a + s * (b - a)) >= grow))


def route(
    lat: Lattice, obstacles: Sequence[Obstacle], start: FloatArray, goal: FloatArray
) -> FloatArray | None:
    """A free polyline (k, 3) from start to goal (module docstring, steps 2-3), or None.

    None when start or goal has no free node near it or the lattice does not connect them.
    """
    import networkx as nx

    a, b = lat.nearest_free(start), lat.nearest_free(goal)
    if a is None or b is None:
        return None
    pos = lat.position
    goal_at = tuple(float(c) for c in pos([b])[0])

    def heuristic(u: int, v: int) -> float:
        k = np.unravel_index(u, lat.shape)
        return math.dist([lat.origin[a] + k[a] * lat.step[a] for a in range(3)], goal_at)

    try:
        nodes = nx.astar_path(lat.graph, a, b, heuristic=heuristic, weight="weight")
    except (nx.NetworkXNoPath, nx.NodeNotFound):
        return None
    way = np.vstack([start, pos(nodes), goal])
    check = 0.5 * float(np.min(lat.step[lat.step > 0], initial=1.0))
    # string pulling: from each kept waypoint, on to the last one in free sight
    out = [way[0]]
    k = 0
    while k < len(way) - 1:
        j = k + 1
        while j + 1 < len(way) and _segment_clear(obstacles, way[k], way[j + 1], lat.grow, check):
            j += 1
        out.append(way[j])
        k = j
    return np.array(out)


def fit_route(
    polyline: FloatArray,
    degree: int,
    fixed: dict[int, FloatArray],
    samples: int = 0,
    smooth: float = 0.001,
) -> FloatArray:
    """Control points (N+1, 3) fitted to a polyline by arc length (module docstring, step 4).

    Parameters
    ----------
    polyline : ndarray, shape (k, 3)
        The route, m.
    degree : int
        N.
    fixed : dict of int to ndarray (3,)
        Control points held at their values (the ends and those the boundary conditions fix).
    samples : int
        Points of the resampled route (0: 8 N + 1, at least 4 per route segment).
    smooth : float
        Weight of the control points' second differences against the fit, per sample.
    """
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    arc = np.r_[0.0, np.cumsum(seg)]
    m = samples or max(8 * degree + 1, 4 * len(polyline) + 1)
    tau = np.linspace(0.0, 1.0, m)
    target = np.stack([np.interp(tau * arc[-1], arc, polyline[:, d]) for d in range(3)], axis=1)
    basis = bz.evaluate(np.eye(degree + 1), tau)  # (m, N+1)
    held = sorted(fixed)
    loose = [k for k in range(degree + 1) if k not in fixed]
    out = np.zeros((degree + 1, 3))
    for k in held:
        out[k] = fixed[k]
    # a little smoothing (second differences of the control points, relative weight
    # ``smooth``): the plain fit of a winding route put control points 60 m outside a 40 m
    # geofence, and clipping them into it undid the fit
    d2 = np.diff(np.eye(degree + 1), n=2, axis=0) * math.sqrt(smooth * m)
    rows = np.vstack([basis, d2])
    rhs = np.vstack([target, np.zeros((d2.shape[0], 3))]) - rows[:, held] @ out[held]
    if loose:
        sol, *_ = np.linalg.lstsq(rows[:, loose], rhs, rcond=None)
        out[loose] = sol
    return out
