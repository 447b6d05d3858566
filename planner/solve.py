r"""Problem 1 with CasADi and IPOPT: certified Bernstein constraints, generated lazily.

The decision variables are the interior control points of every vehicle's Bezier curve (the
end points are the fixed start and goal) and, when it is free, the final time t*. Each
condition of Problem 1 is imposed as a *sufficient* condition on Bernstein coefficients: a
Bernstein polynomial lies within the hull of its coefficients, so

- speed (1a):        v_d,min^2 t_i*^2 <= coef_k( ||P'||^2 on a piece ) <= v_d,max^2 t_i*^2,
- acceleration (1b): coef_k( ||P''||^2 on a piece ) <= a_d,max^2 t_i*^4,
- clearance (3):     coef_k( ||P_i - P_j||^2 on a piece ) >= E^2   (same time t),
- obstacles:         the same for a sphere (horizontal distance for a cylinder, a separating
                     face for a box),

with the pieces cut by de Casteljau subdivision (:func:`planner.bernstein.restriction_matrix`,
applied to the CasADi symbols): the conservatism of a piece shrinks quadratically with its
length. The energy :math:`\sum_i \int_0^{t_i^*} \|x_i''\|^2 dt` is an exact quadratic in the
control points (Bernstein Gram matrix).

Pair conditions are generated lazily: a pair gets conditions only on pieces where the
current iterate comes close (coefficient minimum below (2E)^2); after each solve every
piece of every pair is re-checked, the pieces that fall short are added, and the pieces
whose condition binds while the curve itself keeps well clear are split in two, so the plan
tightens toward E. The solve is warm-started from the previous round.

Performance: the NLP is built from SX expressions once per round; on swap8 a round takes a
few tenths of a second; the number of rounds is reported.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from math import comb

import numpy as np
from numpy.typing import NDArray

from planner import bernstein
from planner.obstacles import Box, Cylinder, Sphere
from planner.plan import Plan, SolverStats
from planner.problem import PlanningInfeasible, PlanningProblem
from planner.trajectory import Trajectory

__all__ = ["initial_guess", "plan"]

FloatArray = NDArray[np.float64]

#: relative margins that keep a certified plan strictly inside its limits after IPOPT's
#: tolerance and the certifier's interval width
_SEP_MARGIN = 1e-3
_LIMIT_MARGIN = 1e-3
_IPOPT_OPTIONS = {
    "ipopt.print_level": int(__import__("os").environ.get("FLEETSYNC_IPOPT_PRINT", "0")),
    "print_time": False,
    "ipopt.tol": 1e-6,
    "ipopt.constr_viol_tol": 1e-9,
    "ipopt.acceptable_tol": 1e-4,
    "ipopt.acceptable_constr_viol_tol": 1e-9,
    "ipopt.acceptable_iter": 5,
    "ipopt.max_iter": 1000,
    "ipopt.sb": "yes",
    "expand": True,
    "ipopt.hessian_approximation": __import__("os").environ.get("FLEETSYNC_HESS", "exact"),
}


def initial_guess(problem: PlanningProblem, t_final: float) -> FloatArray:
    """Control points (n, N+1, 3): straight lines bent to each vehicle's right.

    A swap through a common point is symmetric: the straight lines all meet at the centre and
    every gradient of a clearance condition there vanishes by symmetry. Bending every path
    the same way (to the right of its direction, in proportion to its length, slightly
    different per vehicle) turns the crossing into a roundabout that IPOPT can refine.
    """
    n, degree = problem.n, problem.degree
    k = np.arange(degree + 1) / degree
    d = problem.goals - problem.starts
    horiz = np.linalg.norm(d[:, :2], axis=1)
    right = np.zeros((n, 3))
    ok = horiz > 1e-9
    right[ok, 0] = d[ok, 1] / horiz[ok]
    right[ok, 1] = -d[ok, 0] / horiz[ok]
    right[~ok, 0] = 1.0
    length = np.linalg.norm(d, axis=1)
    amplitude = (0.12 + 0.02 * np.arange(n) / max(n, 1)) * np.maximum(length, problem.clearance)
    bump = np.sin(np.pi * k)
    points = problem.starts[:, None, :] + k[None, :, None] * d[:, None, :]
    points = points + (amplitude[:, None] * bump[None, :])[:, :, None] * right[:, None, :]
    # boundary velocities: move the second and second-to-last points accordingly
    durations = t_final + problem.arrival_offsets
    for i in range(n):
        if np.all(np.isfinite(problem.start_velocities[i])):
            points[i, 1] = points[i, 0] + problem.start_velocities[i] * durations[i] / degree
        if np.all(np.isfinite(problem.goal_velocities[i])):
            points[i, -2] = points[i, -1] - problem.goal_velocities[i] * durations[i] / degree
    return points


def _gram(degree: int) -> FloatArray:
    """G_ab = int_0^1 b_{a,M} b_{b,M} dtau for degree M."""
    m = degree
    return np.array(
        [[comb(m, a) * comb(m, b) / comb(2 * m, a + b) / (2 * m + 1) for b in range(m + 1)]
         for a in range(m + 1)]
    )  # fmt: skip


@dataclass
class _Pieces:
    """Dyadic pieces [u0, u1] of a curve or pair, and which of them carry conditions."""

    active: set[tuple[float, float]] = field(default_factory=set)


def _dyadic(count: int, extra: FloatArray | None = None) -> list[tuple[float, float]]:
    cuts = set(np.linspace(0.0, 1.0, count + 1).tolist())
    if extra is not None:
        cuts |= {float(c) for c in extra if 0.0 < c < 1.0}
    edges = sorted(cuts)
    return list(itertools.pairwise(edges))


class _Formulation:
    """Restriction matrices and coefficient maps of one problem (numpy, cached)."""

    def __init__(self, problem: PlanningProblem, t_fixed: float | None) -> None:
        self.p = problem
        self.n = problem.n
        self.N = problem.degree
        self.t_fixed = t_fixed
        self.offsets = problem.arrival_offsets
        self.timed = bool(np.any(self.offsets != 0))
        self._cache: dict[tuple[int, float, float], FloatArray] = {}
        N = self.N
        self.D1 = bernstein.derivative_matrix(N)
        self.D2 = bernstein.derivative_matrix(N - 1) @ self.D1
        self.prod = {m: bernstein.product_matrix(m, m) for m in (N, N - 1, N - 2)}
        self.gram = _gram(N - 2)
        if self.timed:
            assert t_fixed is not None
            horizon = t_fixed + self.offsets.max()
            self.horizon = horizon
            self.ends = (t_fixed + self.offsets) / horizon
        else:
            self.horizon = 1.0
            self.ends = np.ones(self.n)

    def restriction(self, degree: int, u0: float, u1: float) -> FloatArray:
        key = (degree, u0, u1)
        if key not in self._cache:
            self._cache[key] = bernstein.restriction_matrix(degree, u0, u1)
        return self._cache[key]

    def vehicle_piece(self, i: int, u0: float, u1: float) -> tuple[str, FloatArray | None]:
        """How vehicle i's curve maps onto the pair piece [u0, u1] of the common horizon.

        Returns ("moving", R) with R acting on the control points, or ("held", None) when
        the vehicle has arrived and holds its goal.
        """
        end = self.ends[i]
        if u0 >= end - 1e-12:
            return "held", None
        return "moving", self.restriction(self.N, u0 / end, min(u1 / end, 1.0))

    def pair_pieces(self) -> list[tuple[float, float]]:
        return _dyadic(self.p.pieces * 2, self.ends if self.timed else None)


def _coefficient_min(values: FloatArray) -> float:
    return float(values.min())


def _sq_coeffs(points: FloatArray) -> FloatArray:
    return bernstein.squared_norm(points)


def plan(
    problem: PlanningProblem,
    *,
    progress: Callable[[str], None] | None = None,
    max_rounds: int = 12,
) -> Plan:
    """Solve Problem 1 (module docstring) and return the plan.

    Raises
    ------
    PlanningInfeasible
        A pre-check proves the problem infeasible, or IPOPT fails; the exception names the
        constraint, the vehicles and what to relax.
    """
    import casadi as ca

    _pre_check(problem)
    p = problem
    n, N = p.n, p.degree
    free_time = p.t_final is None
    t_guess = _time_guess(p)
    form = _Formulation(p, None if free_time else p.t_final)
    points = initial_guess(p, t_guess)
    e_eff = p.clearance * (1.0 + _SEP_MARGIN)
    v_hi = p.v_max * (1.0 - _LIMIT_MARGIN)
    v_lo = p.v_min * (1.0 + _LIMIT_MARGIN)
    a_hi = p.a_max * (1.0 - _LIMIT_MARGIN)

    vehicle_pieces = [set(_dyadic(p.pieces)) for _ in range(n)]
    accel_pieces = [set(_dyadic(p.pieces)) for _ in range(n)]
    pair_grid = form.pair_pieces()
    pairs: dict[tuple[int, int], set[tuple[float, float]]] = {}
    # Energy pulls the bent guess back toward straight lines, so pairs whose straight lines
    # meet are the ones that will need conditions: seed them from both.
    straight = (
        p.starts[:, None, :]
        + np.linspace(0, 1, N + 1)[None, :, None] * (p.goals - p.starts)[:, None, :]
    )
    _add_close_pairs(form, straight, pairs, pair_grid, (2.0 * p.clearance) ** 2)
    _add_close_pairs(form, points, pairs, pair_grid, (2.0 * p.clearance) ** 2)
    obstacle_pieces = _obstacle_pieces(p, form, points)

    stats = {"build": 0.0, "solve": 0.0, "iters": 0, "rounds": 0, "ncon": 0, "nvar": 0}
    x_prev: FloatArray | None = None
    t_prev = t_guess
    status = ""
    for round_ in range(max_rounds):
        stats["rounds"] = round_ + 1
        t0 = time.perf_counter()
        nlp = _build(ca, p, form, vehicle_pieces, accel_pieces, pairs, obstacle_pieces,
                     e_eff, v_lo, v_hi, a_hi, free_time)  # fmt: skip
        solver = ca.nlpsol("planner", "ipopt", nlp["problem"], _IPOPT_OPTIONS)
        x0 = nlp["pack"](points, t_prev) if x_prev is None else x_prev
        t1 = time.perf_counter()
        result = solver(x0=x0, lbx=nlp["lbx"], ubx=nlp["ubx"], lbg=nlp["lbg"], ubg=nlp["ubg"])
        t2 = time.perf_counter()
        st = solver.stats()
        stats["build"] += t1 - t0
        stats["solve"] += t2 - t1
        stats["iters"] += int(st.get("iter_count", 0))
        stats["ncon"] = int(nlp["lbg"].size)
        stats["nvar"] = int(np.asarray(x0).size)
        status = st.get("return_status", "")
        x = np.asarray(result["x"]).ravel()
        if not st.get("success", False) and status != "Solved_To_Acceptable_Level":
            _diagnose(p, nlp, np.asarray(result["g"]).ravel(), status)
        points, t_prev = nlp["unpack"](x)
        x_prev = x
        if progress is not None:
            progress(f"round {round_ + 1}: {status}, {stats['ncon']} constraints")
        changed = _refine(form, points, pairs, pair_grid, e_eff)
        changed |= _refine_vehicles(form, points, t_prev, vehicle_pieces, accel_pieces,
                                    v_lo, v_hi, a_hi)  # fmt: skip
        if not changed:
            break
    durations = t_prev + p.arrival_offsets
    trajectories = tuple(
        Trajectory(np.array([0.0, durations[i]]), points[i][None]) for i in range(n)
    )
    solver_stats = SolverStats(
        build_time_s=stats["build"],
        solve_time_s=stats["solve"],
        iterations=stats["iters"],
        n_constraints=stats["ncon"],
        n_pair_rounds=stats["rounds"],
        n_variables=stats["nvar"],
        status=status,
    )
    return Plan(p.names, trajectories, solver_stats)


def _time_guess(p: PlanningProblem) -> float:
    if p.t_final is not None:
        return float(p.t_final)
    length = np.linalg.norm(p.goals - p.starts, axis=1)
    guess = float(np.max(1.15 * length / (0.7 * p.v_max) - p.arrival_offsets))
    lo, hi = p.t_final_bounds
    return float(np.clip(guess, lo, hi))


def _pre_check(p: PlanningProblem) -> None:
    """Infeasibility that needs no solve: time too short, an obstacle on an end point."""
    length = np.linalg.norm(p.goals - p.starts, axis=1)
    t_max = p.t_final if p.t_final is not None else p.t_final_bounds[1]
    durations = t_max + p.arrival_offsets
    if np.any(durations <= 0):
        bad = [p.names[i] for i in np.flatnonzero(durations <= 0)]
        raise PlanningInfeasible(
            "arrival schedule", bad, "an arrival offset makes t_i* <= 0", "raise t* or the offset"
        )
    need = length / p.v_max
    slow = np.flatnonzero(need > durations * (1 - _LIMIT_MARGIN))
    if slow.size:
        worst = slow[np.argmax(need[slow] - durations[slow])]
        raise PlanningInfeasible(
            "speed limit v_d,max (1a)",
            [p.names[i] for i in slow],
            f"{p.names[worst]} must cover at least {length[worst]:.3g} m in {durations[worst]:.3g} s, "
            f"i.e. {length[worst] / durations[worst]:.3g} m/s > v_d,max = {p.v_max[worst]:g} m/s",
            f"give it at least {need[worst]:.3g} s (final time), or raise v_d,max",
        )
    for k, ob in enumerate(p.obstacles):
        for label, pts in (("start", p.starts), ("goal", p.goals)):
            d = np.asarray(ob.signed_distance(pts))
            hit = np.flatnonzero(d < p.obstacle_clearance)
            if hit.size:
                raise PlanningInfeasible(
                    "obstacle clearance",
                    [p.names[i] for i in hit],
                    f"obstacle {k} ({type(ob).__name__.lower()}) is {d[hit[0]]:.3g} m from the "
                    f"{label} of {p.names[hit[0]]}, within the clearance {p.obstacle_clearance:g} m",
                    f"move the obstacle or the {label}, or lower planner.obstacle_clearance",
                )


def _pair_coeffs(
    form: _Formulation, points: FloatArray, i: int, j: int, piece: tuple[float, float]
) -> FloatArray:
    def curve(v: int) -> FloatArray:
        kind, r = form.vehicle_piece(v, *piece)
        if kind == "held":
            return np.repeat(points[v, -1][None], form.N + 1, axis=0)
        return r @ points[v]

    return _sq_coeffs(curve(i) - curve(j))


def _add_close_pairs(
    form: _Formulation,
    points: FloatArray,
    pairs: dict[tuple[int, int], set[tuple[float, float]]],
    grid: list[tuple[float, float]],
    threshold: float,
) -> bool:
    changed = False
    for i in range(form.n):
        for j in range(i + 1, form.n):
            for piece in grid:
                if piece in pairs.get((i, j), set()):
                    continue
                if _coefficient_min(_pair_coeffs(form, points, i, j, piece)) < threshold:
                    pairs.setdefault((i, j), set()).add(piece)
                    changed = True
    return changed


def _refine(
    form: _Formulation,
    points: FloatArray,
    pairs: dict[tuple[int, int], set[tuple[float, float]]],
    grid: list[tuple[float, float]],
    e_eff: float,
) -> bool:
    """Add pieces that come close; split binding pieces whose curve keeps well clear."""
    changed = _add_close_pairs(form, points, pairs, grid, (1.5 * e_eff) ** 2)
    e2 = e_eff**2
    for key, pieces in pairs.items():
        for piece in list(pieces):
            coeffs = _pair_coeffs(form, points, *key, piece)
            binding = coeffs.min() < e2 * (1 + 1e-3)
            if not binding or piece[1] - piece[0] < 1.0 / 512:
                continue
            true_min = bernstein.certified_minimum(coeffs, tol=1e-6 * e2).lower
            if true_min > e2 * 1.04**2:
                mid = 0.5 * (piece[0] + piece[1])
                pieces.discard(piece)
                pieces.update({(piece[0], mid), (mid, piece[1])})
                changed = True
    return changed


def _refine_vehicles(
    form: _Formulation,
    points: FloatArray,
    t_final: float,
    speed_pieces: list[set[tuple[float, float]]],
    accel_pieces: list[set[tuple[float, float]]],
    v_lo: FloatArray,
    v_hi: FloatArray,
    a_hi: FloatArray,
) -> bool:
    """Split speed/acceleration pieces whose coefficient bound binds far from the curve."""
    changed = False
    N = form.N
    durations = t_final + form.offsets
    for i in range(form.n):
        vel = form.D1 @ points[i]
        acc = form.D2 @ points[i]
        for pieces, curve, degree, hi, lo in (
            (
                speed_pieces[i],
                vel,
                N - 1,
                (v_hi[i] * durations[i]) ** 2,
                (v_lo[i] * durations[i]) ** 2,
            ),
            (accel_pieces[i], acc, N - 2, (a_hi[i] * durations[i] ** 2) ** 2, None),
        ):
            for piece in list(pieces):
                if piece[1] - piece[0] < 1.0 / 256:
                    continue
                sq = _sq_coeffs(form.restriction(degree, *piece) @ curve)
                split = False
                if sq.max() > hi * (1 - 1e-3):
                    split = bernstein.certified_maximum(sq, tol=1e-6 * hi).upper < hi * 0.98
                if not split and lo is not None and lo > 0 and sq.min() < lo * (1 + 1e-3):
                    split = bernstein.certified_minimum(sq, tol=1e-6 * lo).lower > lo * 1.02
                if split:
                    mid = 0.5 * (piece[0] + piece[1])
                    pieces.discard(piece)
                    pieces.update({(piece[0], mid), (mid, piece[1])})
                    changed = True
    return changed


def _obstacle_pieces(
    p: PlanningProblem, form: _Formulation, points: FloatArray
) -> list[tuple[int, int, tuple[float, float], int]]:
    """(vehicle, obstacle, piece, face) for pieces of the guess near an obstacle.

    ``face`` picks a separating face of a box (axis * 2 + side) from the guess.
    """
    out = []
    grid = _dyadic(p.pieces * 4)
    for k, ob in enumerate(p.obstacles):
        reach = p.obstacle_clearance + 2.0 * p.clearance
        lo_b, hi_b = ob.aabb()
        for i in range(p.n):
            for piece in grid:
                cp = form.restriction(form.N, *piece) @ points[i]
                lo, hi = cp.min(axis=0), cp.max(axis=0)
                if np.any(lo > hi_b + reach) or np.any(hi < lo_b - reach):
                    continue
                face = -1
                if isinstance(ob, Box):
                    gaps = np.concatenate([(lo_b - hi), (lo - hi_b)])  # below / above per axis
                    best = int(np.argmax(gaps))
                    face = (best % 3) * 2 + (best // 3)
                out.append((i, k, piece, face))
    return out


_KERNELS: dict[int, dict[str, object]] = {}


def _kernels(ca: object, degree: int) -> dict[str, object]:
    """SX kernels of one piece's coefficients, mapped over pieces in the MX problem.

    Written once per degree: IPOPT's derivatives then come from the small kernels instead
    of from one large expression graph (which made CasADi's symbolic Jacobian and Hessian
    the dominant cost).
    """
    if degree in _KERNELS:
        return _KERNELS[degree]
    N = degree
    SX = ca.SX  # type: ignore[attr-defined]

    def sq(points: object, m: int) -> object:
        prod = ca.sparsify(ca.DM(bernstein.product_matrix(m, m)))  # type: ignore[attr-defined]
        return ca.mtimes(prod, ca.vec(ca.mtimes(points, points.T)))  # type: ignore[attr-defined]

    pa, pb = SX.sym("pa", N + 1, 3), SX.sym("pb", N + 1, 3)
    r = SX.sym("r", N + 1, N + 1)
    rv = SX.sym("rv", N, N)
    ra = SX.sym("ra", N - 1, N - 1)
    d1 = ca.DM(bernstein.derivative_matrix(N))  # type: ignore[attr-defined]
    d2 = ca.DM(bernstein.derivative_matrix(N - 1) @ bernstein.derivative_matrix(N))  # type: ignore[attr-defined]
    out = {
        "pair": ca.Function("pair", [pa, pb, r], [sq(ca.mtimes(r, pa - pb), N)]),  # type: ignore[attr-defined]
        "speed": ca.Function("speed", [pa, rv], [sq(ca.mtimes(rv, ca.mtimes(d1, pa)), N - 1)]),  # type: ignore[attr-defined]
        "accel": ca.Function("accel", [pa, ra], [sq(ca.mtimes(ra, ca.mtimes(d2, pa)), N - 2)]),  # type: ignore[attr-defined]
    }
    _KERNELS[degree] = out
    return out


def _build(
    ca: object,
    p: PlanningProblem,
    form: _Formulation,
    speed_pieces: list[set[tuple[float, float]]],
    accel_pieces: list[set[tuple[float, float]]],
    pairs: dict[tuple[int, int], set[tuple[float, float]]],
    obstacle_pieces: list[tuple[int, int, tuple[float, float], int]],
    e_eff: float,
    v_lo: FloatArray,
    v_hi: FloatArray,
    a_hi: FloatArray,
    free_time: bool,
) -> dict:
    """The NLP of the current round (CasADi MX over mapped SX kernels), bounds and labels."""
    n, N = p.n, p.degree
    MX = ca.MX  # type: ignore[attr-defined]
    DM = ca.DM  # type: ignore[attr-defined]
    k = _kernels(ca, N)
    inner = MX.sym("P", n * (N - 1) * 3)
    t_sym = MX.sym("T") if free_time else None
    t_star = t_sym if free_time else DM(float(p.t_final))  # type: ignore[arg-type]
    curves = []
    for i in range(n):
        block = ca.reshape(inner[i * (N - 1) * 3 : (i + 1) * (N - 1) * 3], N - 1, 3)  # type: ignore[attr-defined]
        curves.append(ca.vertcat(DM(p.starts[i]).T, block, DM(p.goals[i]).T))  # type: ignore[attr-defined]
    durations = [t_star + float(p.arrival_offsets[i]) for i in range(n)]

    g: list = []
    lbg: list[FloatArray] = []
    ubg: list[FloatArray] = []
    labels: list[tuple[str, tuple[int, ...]]] = []

    def add(expr: object, lo: FloatArray | float, hi: FloatArray | float, label: str,
            who: list[tuple[int, ...]] | tuple[int, ...], rows_per: int | None = None) -> None:  # fmt: skip
        expr = ca.vec(expr)  # type: ignore[attr-defined]
        size = int(expr.numel())  # type: ignore[attr-defined]
        g.append(expr)
        lbg.append(np.broadcast_to(np.asarray(lo, dtype=float), (size,)).copy())
        ubg.append(np.broadcast_to(np.asarray(hi, dtype=float), (size,)).copy())
        if isinstance(who, list):
            per = rows_per or 1
            for w in who:
                labels.extend([(label, w)] * per)
        else:
            labels.extend([(label, who)] * size)

    def mapped(name: str, args: list[list[object]]) -> object:
        count = len(args[0])
        f = k[name].map(count)  # type: ignore[attr-defined]
        return f(*[ca.horzcat(*a) for a in args])  # type: ignore[attr-defined]

    # speed (1a) and acceleration (1b), one column of coefficients per piece
    for name, pieces_of, degree, label in (
        ("speed", speed_pieces, N - 1, "speed limits (1a)"),
        ("accel", accel_pieces, N - 2, "acceleration limit (1b)"),
    ):
        curve_args, r_args, scale_cols, lo_cols, who = [], [], [], [], []
        for i in range(n):
            for piece in sorted(pieces_of[i]):
                curve_args.append(curves[i])
                r_args.append(DM(form.restriction(degree, *piece)))
                if name == "speed":
                    scale_cols.append(1.0 / (v_hi[i] ** 2 * durations[i] ** 2))
                    lo_cols.append((v_lo[i] / v_hi[i]) ** 2 if v_lo[i] > 0 else -np.inf)
                else:
                    scale_cols.append(1.0 / (a_hi[i] ** 2 * durations[i] ** 4))
                    lo_cols.append(-np.inf)
                who.append((i,))
        if not curve_args:
            continue
        coeffs = mapped(name, [curve_args, r_args])
        scaled = coeffs * ca.repmat(ca.horzcat(*scale_cols), coeffs.size1(), 1)  # type: ignore[attr-defined]
        rows = int(coeffs.size1())
        add(scaled, np.repeat(lo_cols, rows), 1.0, label, who, rows)

    for i in range(n):
        ti = durations[i]
        if np.all(np.isfinite(p.start_velocities[i])):
            add((curves[i][1, :] - curves[i][0, :]).T * N - DM(p.start_velocities[i]) * ti,
                0.0, 0.0, "start velocity", (i,))  # fmt: skip
        if np.all(np.isfinite(p.goal_velocities[i])):
            add((curves[i][N, :] - curves[i][N - 1, :]).T * N - DM(p.goal_velocities[i]) * ti,
                0.0, 0.0, "goal velocity", (i,))  # fmt: skip

    gram = DM(form.gram)
    energy = 0
    for i in range(n):
        acc = ca.mtimes(DM(form.D2), curves[i])  # type: ignore[attr-defined]
        energy = energy + ca.sum1(ca.sum2(acc * ca.mtimes(gram, acc))) / durations[i] ** 3  # type: ignore[attr-defined]

    def on_piece(v: int, piece: tuple[float, float]) -> tuple[object, object]:
        kind, r = form.vehicle_piece(v, *piece)
        if kind == "held":
            return DM(np.repeat(p.goals[v][None], N + 1, axis=0)), DM(np.eye(N + 1))
        return curves[v], DM(r)

    # clearance (3): one mapped kernel over every active pair piece; a held vehicle's
    # restriction is the identity on its constant goal points
    pa_args, pb_args, r_args, who = [], [], [], []
    for (i, j), pieces in sorted(pairs.items()):
        for piece in sorted(pieces):
            (ca_i, r_i), (ca_j, r_j) = on_piece(i, piece), on_piece(j, piece)
            # both vehicles share the piece's time interval; apply each one's restriction
            pa_args.append(ca.mtimes(r_i, ca_i))  # type: ignore[attr-defined]
            pb_args.append(ca.mtimes(r_j, ca_j))  # type: ignore[attr-defined]
            r_args.append(DM(np.eye(N + 1)))
            who.append((i, j))
    if pa_args:
        coeffs = mapped("pair", [pa_args, pb_args, r_args])
        add(coeffs / e_eff**2, 1.0, np.inf, "clearance E (3)", who, int(coeffs.size1()))

    for i, kk, piece, face in obstacle_pieces:
        ob = p.obstacles[kk]
        cp = ca.mtimes(DM(form.restriction(N, *piece)), curves[i])  # type: ignore[attr-defined]
        clear = p.obstacle_clearance * (1.0 + _SEP_MARGIN) + 1e-6
        if isinstance(ob, Sphere):
            c = k["pair"](cp, DM(np.repeat(ob.center[None], N + 1, axis=0)), DM(np.eye(N + 1)))  # type: ignore[operator]
            add(c / (ob.radius + clear) ** 2, 1.0, np.inf, "obstacle clearance", (i,))
        elif isinstance(ob, Cylinder):
            top = ob.center[2] + ob.half_height + clear
            bottom = ob.center[2] - ob.half_height - clear
            zs = np.array([p.starts[i, 2], p.goals[i, 2]])
            if np.all(zs > top):
                add(cp[:, 2], top, np.inf, "obstacle clearance", (i,))
            elif np.all(zs < bottom):
                add(cp[:, 2], -np.inf, bottom, "obstacle clearance", (i,))
            else:
                centre = np.repeat(np.append(ob.center[:2], 0.0)[None], N + 1, axis=0)
                flat = ca.horzcat(cp[:, 0:2], DM.zeros(N + 1, 1))  # type: ignore[attr-defined]
                c = k["pair"](flat, DM(centre), DM(np.eye(N + 1)))  # type: ignore[operator]
                add(c / (ob.radius + clear) ** 2, 1.0, np.inf, "obstacle clearance", (i,))
        else:
            axis, side = divmod(face, 2)
            lo_b, hi_b = ob.aabb()
            if side == 0:  # stay below the box's face on this axis
                add(cp[:, axis], -np.inf, lo_b[axis] - clear, "obstacle clearance", (i,))
            else:
                add(cp[:, axis], hi_b[axis] + clear, np.inf, "obstacle clearance", (i,))

    objective = {"energy": energy, "time": t_star, "weighted": energy + p.time_weight * t_star}[
        p.objective
    ]
    x = ca.vertcat(inner, t_sym) if free_time else inner  # type: ignore[attr-defined]
    nx = int(x.numel())
    lbx = np.full(nx, -np.inf)
    ubx = np.full(nx, np.inf)
    if p.geofence is not None:
        lo, hi = p.geofence
        lbx[: n * (N - 1) * 3] = np.tile(np.repeat(lo, N - 1), n)
        ubx[: n * (N - 1) * 3] = np.tile(np.repeat(hi, N - 1), n)
    if free_time:
        length = np.linalg.norm(p.goals - p.starts, axis=1)
        lbx[-1] = max(p.t_final_bounds[0], float(np.max(length / p.v_max - p.arrival_offsets)))
        ubx[-1] = p.t_final_bounds[1]

    def pack(points: FloatArray, t_value: float) -> FloatArray:
        # column-major reshape inside CasADi: the block of vehicle i is (N-1, 3) by columns
        inner_values = np.concatenate([points[i, 1:-1].ravel(order="F") for i in range(n)])
        return np.concatenate([inner_values, [t_value]]) if free_time else inner_values

    def unpack(values: FloatArray) -> tuple[FloatArray, float]:
        out = np.empty((n, N + 1, 3))
        for i in range(n):
            block = values[i * (N - 1) * 3 : (i + 1) * (N - 1) * 3].reshape((N - 1, 3), order="F")
            out[i] = np.vstack([p.starts[i], block, p.goals[i]])
        t_value = float(values[-1]) if free_time else float(p.t_final)  # type: ignore[arg-type]
        return out, t_value

    # normalise the objective at the guess so IPOPT's tolerances mean the same on any fleet
    t0 = _time_guess(p)
    scale = 1.0 / max(abs(_objective_value(p, form, initial_guess(p, t0), t0)), 1e-9)
    return {
        "problem": {"x": x, "f": objective * scale, "g": ca.vertcat(*g)},  # type: ignore[attr-defined]
        "lbx": lbx,
        "ubx": ubx,
        "lbg": np.concatenate(lbg) if lbg else np.zeros(0),
        "ubg": np.concatenate(ubg) if ubg else np.zeros(0),
        "labels": labels,
        "pack": pack,
        "unpack": unpack,
    }


def _objective_value(p: PlanningProblem, form: _Formulation, points: FloatArray, t: float) -> float:
    durations = t + p.arrival_offsets
    energy = sum(
        float(np.sum((form.D2 @ points[i]) * (form.gram @ (form.D2 @ points[i]))))
        / durations[i] ** 3
        for i in range(p.n)
    )
    return {"energy": energy, "time": t, "weighted": energy + p.time_weight * t}[p.objective]


def _diagnose(p: PlanningProblem, nlp: dict, g_values: FloatArray, status: str) -> None:
    """Name the constraint group that IPOPT could not satisfy, and raise."""
    lbg, ubg = nlp["lbg"], nlp["ubg"]
    violation = np.maximum(lbg - g_values, g_values - ubg)
    violation = np.where(np.isfinite(violation), violation, 0.0)
    if violation.size == 0 or violation.max() <= 1e-6:
        raise PlanningInfeasible(
            "the solver", p.names, f"IPOPT stopped with status {status}",
            "relax the limits or give a longer final time",
        )  # fmt: skip
    worst: dict[str, float] = {}
    who: dict[str, set[int]] = {}
    for v, (label, vehicles) in zip(violation, nlp["labels"], strict=True):
        if v > 1e-6:
            worst[label] = max(worst.get(label, 0.0), float(v))
            who.setdefault(label, set()).update(vehicles)
    label = max(worst, key=worst.__getitem__)
    hints = {
        "clearance E (3)": "lower the clearance E, give a longer final time, or move starts/goals apart",
        "speed limits (1a)": "raise v_d,max or give a longer final time",
        "acceleration limit (1b)": "raise a_d,max or give a longer final time",
        "obstacle clearance": "move the obstacle, lower planner.obstacle_clearance, or widen the geofence",
        "start velocity": "change the boundary velocity",
        "goal velocity": "change the boundary velocity",
    }
    names = [p.names[i] for i in sorted(who[label])]
    raise PlanningInfeasible(
        label,
        names,
        f"IPOPT ({status}) could not meet it (worst scaled violation {worst[label]:.3g})",
        hints.get(label, "relax the mission"),
    )
