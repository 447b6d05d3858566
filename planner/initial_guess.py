r"""Initial guess of Problem 1: straight lines bent by a consistent lateral detour.

Straight lines flown at constant speed meet head-on when vehicles swap through a common point
(swap8, rings): there the clearance conditions have no preferred side and IPOPT stalls on
the symmetric saddle. The guess bends every conflicting vehicle to the same side of its
direction of travel by a lateral bump :math:`b(\tau) = d_i\, \beta(\tau)`, so the fleet passes
the meeting point as a roundabout: a consistent rotation, the same for every vehicle
relative to its own heading.

:math:`\beta` is the least-energy bump with :math:`\beta(0) = \beta(1) = 0`,
:math:`\beta(1/2) = 1` and free end slopes, the natural cubic spline
:math:`\beta = 3\sigma - 4\sigma^3`, :math:`\sigma = \min(\tau, 1 - \tau)`, fitted in the
degree-N Bernstein basis by least squares (on rings the solved lateral offsets keep this
shape to a few per cent). The size is chosen so that m vehicles meeting at one point pass
it on a regular m-gon of side ``detour_factor * E``,
:math:`d = \text{detour\_factor}\, E / (2 \sin(\pi / m))`, optionally varied with the heading
by ``detour_spread`` (default 0: measured on rings, a +-2 % variation made IPOPT wander to
other local optima and doubled the solve time). When z is free, the conflicting vehicles
also climb or descend by ``detour_lift * E`` (alternating, in heading order): a planar
roundabout is a saddle of the 3-D problem, which IPOPT leaves only with tiny, heavily
regularised steps (swap8 in 3-D: 5.3 s without the lift, 0.4 s with it). When many vehicles
meet at one point (m >= 18) they are spread over L levels ``detour_factor * E`` apart (in
turn by heading, as far as the geofence allows), and each level's vehicles share a
roundabout of m / L sides, so the detour shrinks with the number of levels: on
circle-antipodal32 in 3-D, four levels took the plan from 201 IPOPT iterations in 15 lazy
rounds to 44 in 3 (57.5 s to 14.5 s of CPU). L = floor(sqrt(m / 2)) balances the lift against
the roundabout, but when L does not divide m the last and first vehicles by heading share a
level only m mod L ranks apart, closer than the polygon side: 64 vehicles on 5 levels passed
0.90 m apart in the guess, and the plan took 272 IPOPT iterations (~180 s). Of the counts
3..2 floor(sqrt(m / 2)) the guess therefore takes the least-energy one whose pairs are
certified 0.99 detour_factor E apart (as for the planar rings): 8 levels for 64 and 128
vehicles, 4 for 32; on circle-antipodal64-3d 153 iterations instead of 272 (114 s of CPU).
Obstacles on a path
add a bump around them: sideways, over or under, whichever the geofence allows with the
smallest push (a wall across the room is crossed over its top). In a dense cluster no single
push clears the neighbours too (dense-cluster10: four bent lines 2 m deep in the obstacles);
a vehicle whose bent line stays short of the obstacle clearance by more than a round's
trust radius is routed through the free space instead (:mod:`fleetsync.planner.route`: a
lattice search with networkx, and a Bezier fitted to the route by arc length).

In the plane (z pinned) a single roundabout of m vehicles needs a radius of about
:math:`m E / (2\pi)`: 11.2 m for 64 vehicles, where the planned fleet passes on two
interleaved rings of about 4.6 and 5.8 m, and the lazy rounds spent 16 trust regions of 1 m
walking there (225 IPOPT iterations on circle-antipodal64). The guess may therefore split the
vehicles, in heading order, over L interleaved rings (rank mod L): ring r is a roundabout of
m / L sides grown by r * detour_factor * E. Interleaved rings alone cross: two neighbours by
heading on rings of different radius meet where their lateral offsets pass each other
(0.53 m apart on two rings of 64). The planned fleet avoids that by running its outer rings
faster through the meeting point (the outer vehicle trails the line's pace by 0.44 m 4 s
before the centre and leads it by 0.44 m 4 s after, the inner one the reverse), so the rings
turn together; the guess does the same with an along-track term
:math:`k (r - (L - 1) / 2)\, \text{detour\_factor}\, E\, (-\sin 2 \pi \tau)`. Of the
candidates L in {1, 2, 3, 4, 6, 8} (L dividing the conflicting vehicles) and
k in {1, 1.25, 1.5, 2, 3}, the one of least energy
:math:`\sum_i \int \|x_i''\|^2 d\tau` whose pairs are certified
0.99 detour_factor E apart is taken, if it saves at least 20 % of the single roundabout's
energy (on 32 vehicles the two are within 1 % and the single one is kept). On
circle-antipodal64 this is L = 2, k = 1.25: 57 IPOPT iterations in 5 rounds instead of 225
in 16.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry import bernstein as bz
from fleetsync.geometry.obstacles import Obstacle
from fleetsync.planner.problem import PlanningProblem

__all__ = ["initial_guess", "initial_t_final", "routed_vehicles"]

FloatArray = NDArray[np.float64]

_RING_MIN_MEETING = 18  # vehicles meeting at one point before rings are tried
_RING_COUNTS = (2, 3, 4, 6, 8)
_RING_ALONG = (1.0, 1.25, 1.5, 2.0, 3.0)
_RING_SAVING = 0.8  # rings are taken when their guess needs at most this share of the energy


def initial_t_final(problem: PlanningProblem) -> float:
    r"""t* to start from: the fixed one, or a generous pace the guess itself can fly, s.

    The pace is :math:`t \ge 1.2 L / (0.75 v_{d,\max})` and :math:`2 \sqrt{L / a_{d,\max}}`
    from the straight lines. Boundary conditions and detours change the guess's speed
    profile: from rest to rest it peaks near twice its mean speed, and on show25 that pace
    left the guess at 2.87 of 3 m/s and 2.96 of 3 m/s^2. A first round held at such a t*
    (module docstring of planner.solve) has no room for the detours the clearance needs
    and was spent proving that (185 IPOPT iterations, 350 in all; 84 with the room). The
    certified peaks of the guess are therefore measured and t* stretched until they are
    within 95 % of the limits (speed scales as 1/t and acceleration as 1/t^2 where the
    boundary conditions are zero, so two passes settle it).
    """
    from fleetsync.planner.extrema import dynamics_bounds

    p = problem
    if p.t_final is not None:
        return float(p.t_final)
    length = np.linalg.norm(p.goals - p.starts, axis=1)
    need = np.maximum(1.2 * length / (0.75 * p.v_max), 2.0 * np.sqrt(length / p.a_max))
    lo, hi = p.t_final_bounds
    t = float(np.clip(np.max(need - p.arrival_offsets), lo, hi))
    for _ in range(2):
        durations = t + p.arrival_offsets
        peaks = dynamics_bounds(initial_guess(p, t), durations, 1e-3)
        scale = max(
            float(np.max(peaks.speed_max_upper / (0.95 * p.v_max))),
            float(np.sqrt(np.max(peaks.accel_max_upper / (0.95 * p.a_max)))),
        )
        if scale <= 1.0:
            break
        t = float(np.clip(t * scale, lo, hi))
    return t


def _lateral(direction: FloatArray) -> FloatArray:
    """Unit horizontal vector to the left of a direction of travel (z x d)."""
    left = np.cross([0.0, 0.0, 1.0], direction)
    norm = np.linalg.norm(left)
    if norm < 1e-9:
        return np.array([1.0, 0.0, 0.0])
    return left / norm


def _spline_bump(degree: int) -> FloatArray:
    """Bernstein coefficients (N+1,) of the natural-spline bump (module docstring), ends 0."""
    tau = np.linspace(0.0, 1.0, 8 * degree + 1)
    sigma = np.minimum(tau, 1.0 - tau)
    target = 3.0 * sigma - 4.0 * sigma**3
    basis = bz.evaluate(np.eye(degree + 1), tau)  # (m, N+1): b_{k,N}(tau)
    inner, *_ = np.linalg.lstsq(basis[:, 1:-1], target, rcond=None)
    return np.r_[0.0, inner, 0.0]


def _level_counts(p: PlanningProblem, m: int) -> tuple[int, ...]:
    """Candidate numbers of height levels for m vehicles meeting at one point; () if none.

    L0 = floor(sqrt(m / 2)) levels (at least 2), and, when L0 >= 3, every L in
    [3, 2 L0] the geofence leaves room for (levels ``detour_factor`` E apart around the common
    height): :func:`initial_guess` takes the least-energy clear one (module docstring).
    """
    if p.geofence is not None and p.geofence[0][2] == p.geofence[1][2]:
        return ()
    spacing = p.settings.detour_factor
    base = max(2, int(np.floor(np.sqrt(m / 2.0))))
    most = 2 * base
    if p.geofence is not None:
        z = np.r_[p.starts[:, 2], p.goals[:, 2]]
        room = min(z.min() - p.geofence[0][2], p.geofence[1][2] - z.max())  # m each way
        most = min(most, int(2.0 * room / (spacing * p.clearance)) + 1)
        base = max(2, min(base, most))
    if base == 2:
        return (2,)
    return (base, *(k for k in range(3, most + 1) if k != base))


def _levels(
    p: PlanningProblem, conflicts: NDArray[np.int64], delta: FloatArray, levels: int
) -> FloatArray:
    """Height offset (in units of E) of each vehicle at the meeting point; 0 if z is pinned.

    Conflicting vehicles sorted by heading take levels 0, 1, ..., L-1 in turn, the levels
    ``detour_factor`` E apart around the common height; L = 2 is the alternating
    +-``detour_lift`` of the smaller fleets.
    """
    out = np.zeros(p.n)
    if p.geofence is not None and p.geofence[0][2] == p.geofence[1][2]:
        return out
    who = np.flatnonzero(conflicts > 0)
    if who.size == 0:
        return out
    order = who[np.argsort(np.arctan2(delta[who, 1], delta[who, 0]), kind="stable")]
    if levels == 2:
        out[order] = np.where(np.arange(order.size) % 2 == 0, 1.0, -1.0) * p.settings.detour_lift
        return out
    spacing = p.settings.detour_factor
    out[order] = ((np.arange(order.size) % levels) - 0.5 * (levels - 1)) * spacing
    return out


def _odd_bump(degree: int) -> FloatArray:
    """Bernstein coefficients (N+1,) of -sin(2 pi tau), least squares, ends 0."""
    tau = np.linspace(0.0, 1.0, 8 * degree + 1)
    basis = bz.evaluate(np.eye(degree + 1), tau)
    inner, *_ = np.linalg.lstsq(basis[:, 1:-1], -np.sin(2.0 * np.pi * tau), rcond=None)
    return np.r_[0.0, inner, 0.0]


def _ring_order(
    p: PlanningProblem, conflicts: NDArray[np.int64], delta: FloatArray
) -> NDArray[np.int64]:
    """Rank of each conflicting vehicle by heading (-1: not conflicting)."""
    out = np.full(p.n, -1, dtype=np.int64)
    who = np.flatnonzero(conflicts > 0)
    order = who[np.argsort(np.arctan2(delta[who, 1], delta[who, 0]), kind="stable")]
    out[order] = np.arange(order.size)
    return out


def _energy(points: FloatArray) -> float:
    r""":math:`\sum_i \int_0^1 \|x_i''(\tau)\|^2 d\tau` of control points (n, N+1, 3)."""
    from fleetsync.planner.formulation import gram_matrix

    big_n = points.shape[1] - 1
    d2 = bz.derivative_matrix(big_n - 1) @ bz.derivative_matrix(big_n)
    h = d2.T @ gram_matrix(big_n - 2) @ d2
    return float(np.einsum("nad,ab,nbd->", points, h, points))


def _clear(points: FloatArray, distance: float) -> bool:
    """Are all pairs certified at least ``distance`` apart on the whole curves?"""
    n = points.shape[0]
    iu, ju = np.triu_indices(n, 1)
    coeffs = bz.squared_norm_batch(points[iu] - points[ju])
    close = coeffs.min(axis=1) < distance**2  # the hull proves the others
    if not close.any():
        return True
    lower, _, _ = bz.certified_minimum_batch(coeffs[close], 1e-3 * distance**2)
    return bool(np.all(lower >= distance**2))


def _conflicts(problem: PlanningProblem, lines: FloatArray, reach: float) -> NDArray[np.int64]:
    """Per vehicle, how many others come within ``reach`` of it at the same time on the lines."""
    n = problem.n
    if n < 2:
        return np.zeros(n, dtype=np.int64)
    iu, ju = np.triu_indices(n, 1)
    coeffs = bz.squared_norm_batch(lines[iu] - lines[ju])
    lower, _, _ = bz.certified_minimum_batch(coeffs, 1e-3 * reach**2)
    close = lower < reach**2
    count = np.zeros(n, dtype=np.int64)
    np.add.at(count, iu[close], 1)
    np.add.at(count, ju[close], 1)
    return count


def initial_guess(problem: PlanningProblem, t_final: float) -> FloatArray:
    """Control points (n, N+1, 3), m: bent straight lines, routed through clutter.

    Boundary velocities and accelerations fix the second and third control points; pinned
    geofence axes are held; interior points are clipped into the geofence. In the plane,
    when many vehicles meet at one point, the least-energy clear guess among roundabouts of
    1, 2, 3, 4, 6 or 8 interleaved rings is taken (module docstring). A vehicle whose bent
    line still comes closer to an obstacle than the obstacle clearance is routed through the
    free space instead (:func:`_routed`, :mod:`fleetsync.planner.route`).
    """
    points = _bumped_guess(problem, t_final)
    _TAKEN.pop("last", None)
    if problem.obstacles:
        points = _routed(problem, t_final, points)
    return points


# a route keeps the obstacle clearance plus these shares of E, the first that connects
_ROUTE_GROW = (0.5, 0.05)
# the lattice of the last problem routed: initial_t_final and the solve ask for the guess
# of one problem up to three times (at different t*), the routes do not depend on t*
_ROUTES: dict[str, tuple[PlanningProblem, dict[int, FloatArray | None]]] = {}
# the vehicles whose routed curve the last guess of that problem took
_TAKEN: dict[str, tuple[PlanningProblem, tuple[int, ...]]] = {}


def routed_vehicles(problem: PlanningProblem) -> tuple[int, ...]:
    """The vehicles the last :func:`initial_guess` of this problem routed (free-space routes)."""
    last = _TAKEN.get("last")
    return last[1] if last is not None and last[0] is problem else ()


def _route_box(p: PlanningProblem, grow: float) -> tuple[FloatArray, FloatArray]:
    """The region of the lattice: the geofence, cut to the ends and obstacles with room, m."""
    los = [p.starts.min(axis=0), p.goals.min(axis=0)]
    his = [p.starts.max(axis=0), p.goals.max(axis=0)]
    for ob in p.obstacles:
        lo_o, hi_o = ob.aabb()
        los.append(np.asarray(lo_o, dtype=np.float64))
        his.append(np.asarray(hi_o, dtype=np.float64))
    pad = 2.0 * grow + 2.0 * p.clearance
    lo, hi = np.min(los, axis=0) - pad, np.max(his, axis=0) + pad
    if p.geofence is not None:
        lo = np.clip(lo, p.geofence[0], p.geofence[1])
        hi = np.clip(hi, p.geofence[0], p.geofence[1])
    return lo, hi


def _routes(p: PlanningProblem, who: list[int]) -> dict[int, FloatArray | None]:
    """Free-space routes (k, 3) of the vehicles ``who`` (None: no route), cached per problem."""
    from fleetsync.planner import route as rt

    cached = _ROUTES.get("last")
    if cached is None or cached[0] is not p:
        cached = (p, {})
        _ROUTES["last"] = cached
    known = cached[1]
    todo = [i for i in who if i not in known]
    if todo:
        for grow in (p.obstacle_clearance + share * p.clearance for share in _ROUTE_GROW):
            lat = rt.lattice(p.obstacles, _route_box(p, grow), 0.5 * p.clearance, grow)
            for i in todo:
                known[i] = rt.route(lat, p.obstacles, p.starts[i], p.goals[i])
            todo = [i for i in todo if known[i] is None]
            if not todo:
                break
    return {i: known[i] for i in who}


def _obstacle_gap(p: PlanningProblem, points: FloatArray, taus: FloatArray) -> float:
    """Smallest sampled distance of a curve (N+1, 3) to the obstacles, m."""
    x = bz.evaluate(points, taus)
    return min(float(np.min(ob.signed_distance(x))) for ob in p.obstacles)


def _routed(p: PlanningProblem, t_final: float, points: FloatArray) -> FloatArray:
    """The guess with the vehicles that come far closer to an obstacle than its clearance routed.

    Far closer: by more than the trust radius of a round (settings.trust_radius_m, or
    max(E, 1 m)). Such a vehicle's curve is fitted to its free-space route (planner.route: a lattice of
    the geofence, A* with networkx, string pulling, a least-squares Bezier by arc length
    with the boundary control points held), and kept when it stays farther from the
    obstacles than the bent line.
    """
    from fleetsync.planner.route import fit_route

    taus = np.linspace(0.0, 1.0, 8 * p.degree + 1)
    need = p.obstacle_clearance * (1.0 + p.settings.margin) + p.settings.margin * p.clearance
    gaps = {i: _obstacle_gap(p, points[i], taus) for i in range(p.n)}
    moving = np.linalg.norm(p.goals - p.starts, axis=1) > 1e-9
    # a bent line that one round's trust region can push clear is kept: IPOPT moves it out
    # locally (clutter12: one line 0.8 m short of its 0.5 m clearance; routed, the plan took
    # 150 IPOPT iterations in 12 rounds instead of 130 in 9)
    reach = p.settings.trust_radius_m or max(p.clearance, 1.0)
    who = [i for i in range(p.n) if need - gaps[i] > reach and moving[i]]
    _TAKEN["last"] = (p, ())
    if not who:
        return points
    taken = []
    out = points.copy()
    durations = t_final + np.asarray(p.arrival_offsets)
    big_n = p.degree
    for i, way in _routes(p, who).items():
        if way is None:
            continue
        ends = _with_boundary(p, i, points[i], float(durations[i]))
        fixed = {0: ends[0], big_n: ends[big_n]}
        for k, given in (
            (1, p.start_velocities[i]),
            (big_n - 1, p.goal_velocities[i]),
            (2, p.start_accelerations[i]),
            (big_n - 2, p.goal_accelerations[i]),
        ):
            if np.all(np.isfinite(given)):
                fixed[k] = ends[k]
        fitted = fit_route(way, big_n, fixed)
        if p.geofence is not None:
            fitted[1:-1] = np.clip(fitted[1:-1], *p.geofence)
        fitted = _with_boundary(p, i, fitted, float(durations[i]))
        if _obstacle_gap(p, fitted, taus) > gaps[i]:
            out[i] = fitted
            taken.append(i)
    _TAKEN["last"] = (p, tuple(taken))
    return out


def _bumped_guess(problem: PlanningProblem, t_final: float) -> FloatArray:
    """The bent straight lines of :func:`initial_guess`, before routing."""
    p = problem
    n, big_n = p.n, p.degree
    s = np.linspace(0.0, 1.0, big_n + 1)
    delta = p.goals - p.starts
    lines = p.starts[:, None, :] + s[None, :, None] * delta[:, None, :]
    e = p.clearance
    factor = p.settings.detour_factor
    conflicts = _conflicts(p, lines, 2.0 * factor * e)
    m = int(conflicts.max()) + 1 if n > 1 else 1
    counts = _level_counts(p, m)
    planar = not counts
    lift = _levels(p, conflicts, delta, counts[0] if counts else 2)
    single = _bent(p, t_final, lines, conflicts, m, lift, None, 1, 0.0)
    if not planar and len(counts) > 1:
        return _least_energy_levels(p, t_final, lines, conflicts, delta, m, counts, single)
    if not planar or m < _RING_MIN_MEETING or p.obstacles:
        return single
    rank = _ring_order(p, conflicts, delta)
    count = int(np.count_nonzero(rank >= 0))
    e_single = _energy(single)
    candidates = [(e_single, 0, single)]
    for rings in _RING_COUNTS:
        if count % rings != 0 or m // rings < 3:
            continue  # the last and first by heading would share a ring
        for k in _RING_ALONG:
            guess = _bent(p, t_final, lines, conflicts, m, lift, rank % rings, rings, k)
            candidates.append((_energy(guess), len(candidates), guess))
    candidates.sort(key=lambda c: (c[0], c[1]))
    need = 0.99 * factor * e  # the polygon side of the single roundabout
    for energy, _, guess in candidates:
        if guess is single or energy > _RING_SAVING * e_single:
            return single
        if _clear(guess, need):
            return guess
    return single


def _least_energy_levels(
    p: PlanningProblem,
    t_final: float,
    lines: FloatArray,
    conflicts: NDArray[np.int64],
    delta: FloatArray,
    m: int,
    counts: tuple[int, ...],
    first: FloatArray,
) -> FloatArray:
    """Of the level counts (``first`` is the guess of ``counts[0]``), the least-energy clear one.

    Clear: every pair certified 0.99 ``detour_factor`` E apart. When none is clear,
    ``first`` is kept.
    """
    need = 0.99 * p.settings.detour_factor * p.clearance
    candidates = [(_energy(first), 0, first)]
    for k, levels in enumerate(counts[1:], start=1):
        lift = _levels(p, conflicts, delta, levels)
        guess = _bent(p, t_final, lines, conflicts, m, lift, None, 1, 0.0)
        candidates.append((_energy(guess), k, guess))
    candidates.sort(key=lambda c: (c[0], c[1]))
    for _, _, guess in candidates:
        if _clear(guess, need):
            return guess
    return first


def _bent(
    p: PlanningProblem,
    t_final: float,
    lines: FloatArray,
    conflicts: NDArray[np.int64],
    m: int,
    lift: FloatArray,
    ring: NDArray[np.int64] | None,
    n_rings: int,
    along_gain: float,
) -> FloatArray:
    """The bent lines of one roundabout: ``n_rings`` interleaved rings (ring index per vehicle).

    Ring r is ``r * detour_factor * E`` outside the polygon of m / n_rings sides; a vehicle
    of ring r also runs ``along_gain * (r - (n_rings - 1) / 2) * detour_factor * E`` behind
    the line's pace before the meeting point and as far ahead after it (-sin(2 pi tau)), so
    the outer rings pass it faster: the rings turn together and keep their interleaving.
    """
    n, big_n = p.n, p.degree
    delta = p.goals - p.starts
    e = p.clearance
    factor = p.settings.detour_factor
    # vehicles on one level share the roundabout: a polygon of m / levels sides
    per_level = m
    n_levels = np.unique(lift[conflicts > 0]).size
    if n_levels > 2:
        per_level = int(np.ceil(m / n_levels))
    if n_rings > 1:
        per_level = m // n_rings
    d = factor * e / (2.0 * np.sin(np.pi / per_level)) if per_level >= 2 else 0.0
    bump = _spline_bump(big_n)
    odd = _odd_bump(big_n)
    taus = np.linspace(0.0, 1.0, 65)
    points = lines.copy()
    for i in range(n):
        length = float(np.linalg.norm(delta[i]))
        u = _lateral(delta[i])
        heading = np.arctan2(delta[i, 1], delta[i, 0])
        d_i = 0.0
        if conflicts[i] > 0:
            spread = 1.0 + p.settings.detour_spread * np.cos(heading)
            d_i = d * spread
            if ring is not None and ring[i] >= 0:
                d_i += ring[i] * factor * e
                ahead = along_gain * (ring[i] - 0.5 * (n_rings - 1)) * factor * e
                points[i] += ahead * odd[:, None] * (delta[i] / length)[None, :]
            d_i = min(d_i, 0.25 * length)
        points[i] += d_i * bump[:, None] * u[None, :]
        if lift[i] != 0.0:
            # off the common plane too: a planar roundabout is a saddle when z is free
            points[i, :, 2] += lift[i] * e * bump
        duration = t_final + float(p.arrival_offsets[i])
        points[i] = _around_obstacles(p, i, points[i], duration, u, bump, taus)
    _apply_boundary(p, points, t_final)
    if p.geofence is not None:
        lo, hi = p.geofence
        points[:, 1:-1] = np.clip(points[:, 1:-1], lo, hi)
    return points


def _around_obstacles(
    p: PlanningProblem,
    i: int,
    points: FloatArray,
    duration: float,
    lateral: FloatArray,
    bump: FloatArray,
    taus: FloatArray,
) -> FloatArray:
    """Vehicle i's control points (N+1, 3) bent off every obstacle its path crosses.

    For each obstacle the path comes closer to than the obstacle clearance plus E/2, the
    bump is pushed sideways (either side of ``lateral``) or over or under the obstacle, in
    whichever of these directions the geofence leaves free (not on a pinned axis) clears it
    with the smallest push (grown by 30 % until the sampled path clears the obstacle inside
    the geofence): a wall across the whole room is crossed over the top, a pillar around its
    side. A push that clears it but runs into an obstacle already passed is taken only when
    no push clears both: a box and a sphere 0.4 m apart across a path were passed one at a
    time, the box on the side of the sphere and the sphere back into the box, and IPOPT
    stopped infeasible between them (a 12-vehicle mission with room to go round both). When
    no direction clears it, the lateral push away from its centre is kept.

    Clearances are measured on the curve with its boundary control points set
    (:func:`_with_boundary`): from a hover on degree 6 those fix all but the middle point, and
    a push measured without them climbed 2 m over a box on paper but 0.55 m short of its top
    once the ends were set, so IPOPT started inside the box and stopped infeasible.
    """
    e = p.clearance
    need_clear = p.obstacle_clearance + 0.5 * e
    lo, hi = p.geofence if p.geofence is not None else (np.full(3, -np.inf), np.full(3, np.inf))
    free = hi - lo > 1e-9
    up = np.array([0.0, 0.0, 1.0])
    directions = [d for d in (lateral, -lateral, up, -up) if not np.any(np.abs(d[~free]) > 1e-12)]
    passed: list[Obstacle] = []  # obstacles handled so far (cleared where a push could)
    for ob in p.obstacles:
        path = bz.evaluate(_with_boundary(p, i, points, duration), taus)
        dist = np.asarray(ob.signed_distance(path))
        q = int(np.argmin(dist))
        need = need_clear - float(dist[q])
        shape = 4.0 * taus[q] * (1.0 - taus[q])
        if need <= 0.0 or shape < 0.2:  # clear, or at an end point (the pre-check's case)
            if need <= 0.0:
                passed.append(ob)
            continue
        best: tuple[bool, float, FloatArray] | None = None  # (runs into a passed one, push, ...)
        for direction in directions:
            push = need / shape
            for _ in range(16):
                moved = points + push * bump[:, None] * direction[None, :]
                sampled = bz.evaluate(_with_boundary(p, i, moved, duration), taus)
                inside = bool(np.all((sampled >= lo - 1e-9) & (sampled <= hi + 1e-9)))
                if inside and float(np.min(ob.signed_distance(sampled))) >= need_clear:
                    hits = any(
                        float(np.min(other.signed_distance(sampled))) < need_clear
                        for other in passed
                    )
                    if best is None or (hits, push) < best[:2]:
                        best = (hits, push, moved)
                    if not hits:
                        break
                push *= 1.3
        if best is None:
            side = float((ob.center - path[q]) @ lateral)
            away = -1.0 if side > 0.0 else 1.0
            points = points + away * 1.2 * need / shape * bump[:, None] * lateral[None, :]
        else:
            points = best[2]
            passed.append(ob)
    return points


def _apply_boundary(p: PlanningProblem, points: FloatArray, t_final: float) -> None:
    """Set the control points fixed by boundary velocities and accelerations, in place."""
    durations = t_final + p.arrival_offsets
    for i in range(p.n):
        points[i] = _with_boundary(p, i, points[i], float(durations[i]))


def _with_boundary(p: PlanningProblem, i: int, points: FloatArray, duration: float) -> FloatArray:
    r"""Vehicle i's control points (N+1, 3) with those its boundary conditions fix, a copy.

    :math:`P_1 = P_0 + v_0 t_i / N`, :math:`P_2 = 2 P_1 - P_0 + a_0 t_i^2 / (N (N - 1))`, and
    the same from the goal end, for the boundary velocities and accelerations given.
    """
    big_n = p.degree
    out = points.copy()
    t = duration
    v0, vf = p.start_velocities[i], p.goal_velocities[i]
    a0, af = p.start_accelerations[i], p.goal_accelerations[i]
    if np.all(np.isfinite(v0)):
        out[1] = out[0] + v0 * t / big_n
    if np.all(np.isfinite(vf)):
        out[big_n - 1] = out[big_n] - vf * t / big_n
    if np.all(np.isfinite(a0)):
        out[2] = 2 * out[1] - out[0] + a0 * t**2 / (big_n * (big_n - 1))
    if np.all(np.isfinite(af)):
        out[big_n - 2] = 2 * out[big_n - 1] - out[big_n] + af * t**2 / (big_n * (big_n - 1))
    return out
