r"""Certificate of a planned fleet: separation, speed, acceleration, obstacles, geofence.

Every quantity is bounded on the polynomials themselves, never on samples alone
(docs/math.md, "Problem 1", certification of a returned plan):

- **separation (3)**: for vehicles i, j at the *same* time t, the two trajectories are split
  on the union of their breaks (a vehicle that has arrived is held at its goal), and on
  each sub-interval :math:`\|x_i - x_j\|^2` is a Bernstein polynomial of degree 2N
  (``bernstein.squared_norm_batch``); its minimum is certified by branch and bound
  (``bernstein.certified_minimum_batch``) for all pairs at once;
- **speed and acceleration (1a)-(1b)**: on a piece of length h (the leading
  ``dynamics_pieces`` of each trajectory: the path, not a stop flown after it),
  :math:`\dot x = h^{-1} dx/d\tau` and :math:`\ddot x = h^{-2} d^2x/d\tau^2` (chain rule),
  so :math:`\|\dot x\|^2` and :math:`\|\ddot x\|^2` are Bernstein polynomials whose
  extrema are certified the same way;
- **obstacles**: python-fcl distance between the vehicle point and the obstacle at
  samples; the distance is 1-Lipschitz in the point and the point moves at most at the
  certified maximum speed :math:`\bar v`, so between samples :math:`d_a, d_b` a time
  :math:`\Delta t` apart :math:`d(t) \ge (d_a + d_b - \bar v \Delta t)/2
  \ge \min(d_a, d_b) - \bar v \Delta t / 2`; intervals whose bound is not within tol of
  the best sample are bisected. A piece whose control-point bounding box is far from the
  obstacle is bounded by the box's distance (convex hull) without sampling;
- **geofence**: each coordinate is bounded by its coefficients (convex hull), refined by
  certified minima/maxima where the hull reaches a face. An axis with lo == hi pins every
  path to that coordinate (a planar mission); a plane cannot be certified through rounded
  arithmetic, so such an axis is checked within ``PINNED_AXIS_SLACK_M`` on either side.

A square-distance tolerance is chosen per polynomial so that the width of the interval of
the distance itself, :math:`\sqrt{U} - \sqrt{L}`, is at most ``tol``. Lower bounds
subtract a floating-point rounding allowance, so they are sound for the computed
coefficients.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import TYPE_CHECKING, TypedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetsync.geometry import bernstein as bz
from fleetsync.geometry.constraint_names import Constraint
from fleetsync.geometry.obstacles import Obstacle, check_obstacles
from fleetsync.geometry.trajectory import Trajectory

if TYPE_CHECKING:  # python-fcl is imported lazily; it has no type stubs
    import fcl
    from typing_extensions import Unpack

__all__ = [
    "GeofenceCheck",
    "Interval",
    "ObstacleDistance",
    "PairSeparation",
    "PlanCertificate",
    "PlanCheckOptions",
    "VehicleBounds",
    "certify_plan",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
_EPS = float(np.finfo(np.float64).eps)
PINNED_AXIS_SLACK_M = 1e-6  # half-width of a geofence axis with lo == hi, m
_SAMPLE_TAUS = np.linspace(0.0, 1.0, 9)


# --------------------------------------------------------------------------- result types


@dataclass(frozen=True)
class Interval:
    """Certified interval lower <= value <= upper of an extremum over time.

    ``t`` (s) is where the point value among the bounds (the upper bound of a minimum, the
    lower bound of a maximum) was attained.
    """

    lower: float
    upper: float
    t: float

    @property
    def width(self) -> float:
        """upper - lower."""
        return self.upper - self.lower


@dataclass(frozen=True)
class PairSeparation:
    """Certified minimum over t of ||x_i(t) - x_j(t)|| (m), i < j, attained near t_at (s).

    ``refined`` is False for a pair pruned because its coefficient bound was already far
    above the clearance: its interval is [coefficient bound, a point value], valid but wide.
    """

    i: int
    j: int
    lower: float
    upper: float
    t_at: float
    refined: bool

    @property
    def width(self) -> float:
        """upper - lower, m."""
        return self.upper - self.lower


@dataclass(frozen=True)
class VehicleBounds:
    """Certified speed range (m/s) and maximum acceleration (m/s^2) of one vehicle on [0, t*]."""

    index: int
    name: str
    speed_min: Interval
    speed_max: Interval
    accel_max: Interval


@dataclass(frozen=True)
class ObstacleDistance:
    """Certified minimum over t of the distance (m) from vehicle to obstacle (index in the input)."""

    vehicle: int
    obstacle: int
    lower: float
    upper: float
    t_at: float

    @property
    def width(self) -> float:
        """upper - lower, m."""
        return self.upper - self.lower


@dataclass(frozen=True)
class GeofenceCheck:
    """Certified extent of one vehicle's path against the geofence box.

    position_min[c] is a lower bound of min_t x_c(t) and position_max[c] an upper bound of
    max_t x_c(t) (m); margin (m) = min over axes of (position_min - lo, hi - position_max),
    a lower bound of how far inside the box the path stays; inside = margin >= 0.
    """

    vehicle: int
    position_min: tuple[float, float, float]
    position_max: tuple[float, float, float]
    margin: float
    inside: bool


class VehicleRecord(TypedDict):
    """One vehicle of :meth:`PlanCertificate.to_dict` (``vehicles``)."""

    name: str
    v_min_mps: float
    v_max_mps: float
    a_max_mps2: float
    speed_min_lower_mps: float
    speed_min_upper_mps: float
    speed_min_t_s: float
    speed_max_lower_mps: float
    speed_max_upper_mps: float
    speed_max_t_s: float
    accel_max_lower_mps2: float
    accel_max_upper_mps2: float
    accel_max_t_s: float
    closest_neighbour: str | None
    closest_separation_lower_m: float | None
    closest_separation_upper_m: float | None


class PairRecord(TypedDict):
    """One pair of :meth:`PlanCertificate.to_dict` (``pairs``)."""

    vehicle_i: str
    vehicle_j: str
    separation_lower_m: float
    separation_upper_m: float
    t_s: float
    refined: bool


class ObstacleRecord(TypedDict):
    """One vehicle-obstacle distance of :meth:`PlanCertificate.to_dict` (``obstacles``)."""

    vehicle: str
    obstacle: int
    distance_lower_m: float
    distance_upper_m: float
    t_s: float


class GeofenceRecord(TypedDict):
    """One vehicle's geofence check of :meth:`PlanCertificate.to_dict` (``geofence``)."""

    vehicle: str
    margin_m: float
    x_min_lower_m: float
    y_min_lower_m: float
    z_min_lower_m: float
    x_max_upper_m: float
    y_max_upper_m: float
    z_max_upper_m: float
    inside: bool


class PlanCertificateRecord(TypedDict):
    """:meth:`PlanCertificate.to_dict`: flat, JSON-ready (SI units in the key names).

    ``min_separation_pair`` is None exactly when ``min_separation_lower_m`` is.
    """

    feasible: bool
    tightness: float | None
    clearance_m: float
    obstacle_clearance_m: float
    tol: float
    tolerance_achieved: float
    n_vehicles: int
    n_pairs: int
    n_pairs_refined: int
    min_separation_lower_m: float | None
    min_separation_upper_m: float | None
    min_separation_t_s: float | None
    min_separation_pair: list[str] | None
    geofence_inside: bool | None
    violations: list[str]
    vehicles: list[VehicleRecord]
    pairs: list[PairRecord]
    obstacles: list[ObstacleRecord]
    geofence: list[GeofenceRecord]


@dataclass(frozen=True)
class PlanCertificate:
    """Everything ``certify_plan`` proved about a plan.

    Attributes
    ----------
    names : vehicle names, in the order of the trajectories.
    clearance, obstacle_clearance : the limits E and the obstacle clearance, m.
    tol : requested interval width (m, m/s, m/s^2).
    pairs : one PairSeparation per pair i < j.
    vehicles : one VehicleBounds per vehicle.
    obstacles : one ObstacleDistance per (vehicle, obstacle).
    geofence : one GeofenceCheck per vehicle, empty without a geofence.
    limits : (v_min, v_max, a_max) per vehicle, arrays (n,).
    feasible : True iff every certified bound meets its limit (lower bounds of minima
        >= their limit, upper bounds of maxima <= theirs).
    tightness : certified minimum separation lower bound / E (NaN for one vehicle).
    violations : human-readable, one per unmet limit, naming constraint and vehicles.
    """

    names: tuple[str, ...]
    clearance: float
    obstacle_clearance: float
    tol: float
    pairs: tuple[PairSeparation, ...]
    vehicles: tuple[VehicleBounds, ...]
    obstacles: tuple[ObstacleDistance, ...]
    geofence: tuple[GeofenceCheck, ...]
    limits: tuple[FloatArray, FloatArray, FloatArray]
    feasible: bool
    tightness: float
    violations: tuple[str, ...]

    @property
    def min_separation(self) -> PairSeparation | None:
        """The pair with the least certified lower bound (None for one vehicle)."""
        if not self.pairs:
            return None
        return min(self.pairs, key=lambda p: (p.lower, p.upper))

    def closest_neighbour(self, i: int) -> PairSeparation | None:
        """The pair involving vehicle i with the least certified upper bound."""
        return self.closest_neighbours[i]

    @cached_property
    def closest_neighbours(self) -> tuple[PairSeparation | None, ...]:
        """:meth:`closest_neighbour` of every vehicle, in one pass over the pairs.

        O(pairs) for the whole table (asking each vehicle in turn scanned every pair per
        vehicle: O(n^3), 11.6 s of a 256-drone plan); ties as :meth:`closest_neighbour`
        breaks them, by (upper, lower), then the first pair in order.
        """
        best: list[PairSeparation | None] = [None] * len(self.names)
        for p in self.pairs:
            key = (p.upper, p.lower)
            for v in (p.i, p.j):
                held = best[v]
                if held is None or key < (held.upper, held.lower):
                    best[v] = p
        return tuple(best)

    @property
    def tolerance_achieved(self) -> float:
        """Largest width among refined separation, speed and acceleration intervals."""
        widths = [p.width for p in self.pairs if p.refined]
        for v in self.vehicles:
            widths += [v.speed_min.width, v.speed_max.width, v.accel_max.width]
        return max(widths) if widths else 0.0

    def to_dict(self) -> PlanCertificateRecord:
        """Flat, JSON-ready summary (SI units in the key names; non-finite numbers are None).

        Keys: ``feasible``, ``tightness``, ``clearance_m``, ``obstacle_clearance_m``,
        ``tol``, ``tolerance_achieved``, ``n_vehicles``, ``n_pairs``, ``n_pairs_refined``,
        ``min_separation_lower_m``, ``min_separation_upper_m``, ``min_separation_t_s``,
        ``min_separation_pair`` ([name_i, name_j]), ``geofence_inside`` (None without a
        geofence), ``violations`` (list of str), and lists of flat records:
        ``vehicles`` (name, v_min_mps, v_max_mps, a_max_mps2, speed_min_lower_mps,
        speed_min_upper_mps, speed_min_t_s, speed_max_lower_mps, speed_max_upper_mps,
        speed_max_t_s, accel_max_lower_mps2, accel_max_upper_mps2, accel_max_t_s,
        closest_neighbour, closest_separation_lower_m, closest_separation_upper_m),
        ``pairs`` (vehicle_i, vehicle_j, separation_lower_m, separation_upper_m, t_s,
        refined), ``obstacles`` (vehicle, obstacle, distance_lower_m, distance_upper_m, t_s),
        ``geofence`` (vehicle, margin_m, x_min_lower_m, y_min_lower_m, z_min_lower_m,
        x_max_upper_m, y_max_upper_m, z_max_upper_m, inside).
        """
        names = self.names
        best = self.min_separation
        v_min, v_max, a_max = self.limits
        vehicles: list[VehicleRecord] = []
        for v in self.vehicles:
            near = self.closest_neighbour(v.index)
            other = None if near is None else names[near.j if near.i == v.index else near.i]
            vehicles.append(
                {
                    "name": v.name,
                    "v_min_mps": float(v_min[v.index]),
                    "v_max_mps": float(v_max[v.index]),
                    "a_max_mps2": float(a_max[v.index]),
                    "speed_min_lower_mps": v.speed_min.lower,
                    "speed_min_upper_mps": v.speed_min.upper,
                    "speed_min_t_s": v.speed_min.t,
                    "speed_max_lower_mps": v.speed_max.lower,
                    "speed_max_upper_mps": v.speed_max.upper,
                    "speed_max_t_s": v.speed_max.t,
                    "accel_max_lower_mps2": v.accel_max.lower,
                    "accel_max_upper_mps2": v.accel_max.upper,
                    "accel_max_t_s": v.accel_max.t,
                    "closest_neighbour": other,
                    "closest_separation_lower_m": None if near is None else near.lower,
                    "closest_separation_upper_m": None if near is None else near.upper,
                }
            )
        out: PlanCertificateRecord = {
            "feasible": self.feasible,
            "tightness": _finite_or_none(self.tightness),
            "clearance_m": self.clearance,
            "obstacle_clearance_m": self.obstacle_clearance,
            "tol": self.tol,
            "tolerance_achieved": self.tolerance_achieved,
            "n_vehicles": len(names),
            "n_pairs": len(self.pairs),
            "n_pairs_refined": sum(p.refined for p in self.pairs),
            "min_separation_lower_m": None if best is None else best.lower,
            "min_separation_upper_m": None if best is None else best.upper,
            "min_separation_t_s": None if best is None else best.t_at,
            "min_separation_pair": None if best is None else [names[best.i], names[best.j]],
            "geofence_inside": all(g.inside for g in self.geofence) if self.geofence else None,
            "violations": list(self.violations),
            "vehicles": vehicles,
            "pairs": [
                {
                    "vehicle_i": names[p.i],
                    "vehicle_j": names[p.j],
                    "separation_lower_m": p.lower,
                    "separation_upper_m": p.upper,
                    "t_s": p.t_at,
                    "refined": p.refined,
                }
                for p in self.pairs
            ],
            "obstacles": [
                {
                    "vehicle": names[o.vehicle],
                    "obstacle": o.obstacle,
                    "distance_lower_m": o.lower,
                    "distance_upper_m": o.upper,
                    "t_s": o.t_at,
                }
                for o in self.obstacles
            ],
            "geofence": [
                {
                    "vehicle": names[g.vehicle],
                    "margin_m": g.margin,
                    "x_min_lower_m": g.position_min[0],
                    "y_min_lower_m": g.position_min[1],
                    "z_min_lower_m": g.position_min[2],
                    "x_max_upper_m": g.position_max[0],
                    "y_max_upper_m": g.position_max[1],
                    "z_max_upper_m": g.position_max[2],
                    "inside": g.inside,
                }
                for g in self.geofence
            ],
        }
        return out


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


# --------------------------------------------------------------------------- validation


def _per_vehicle(value: ArrayLike, n: int, name: str) -> FloatArray:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"{name} must be a float or an array of shape ({n},), got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0.0):
        raise ValueError(f"{name} must be finite and >= 0, got {a.tolist()}")
    return a


def _check_inputs(
    trajectories: Sequence[Trajectory],
    names: Sequence[str] | None,
    clearance: float,
    obstacle_clearance: float,
    tol: float,
    geofence: tuple[ArrayLike, ArrayLike] | None,
) -> tuple[tuple[str, ...], tuple[FloatArray, FloatArray] | None]:
    if len(trajectories) == 0:
        raise ValueError("trajectories must hold at least one Trajectory")
    for k, tr in enumerate(trajectories):
        if not isinstance(tr, Trajectory):
            raise ValueError(f"trajectories[{k}] must be a Trajectory, got {type(tr).__name__}")
    n = len(trajectories)
    if names is None:
        names = tuple(f"v{k}" for k in range(n))
    names = tuple(str(s) for s in names)
    if len(names) != n:
        raise ValueError(f"names must have one entry per trajectory ({n}), got {len(names)}")
    if len(set(names)) != n:
        raise ValueError("names must be unique")
    if not math.isfinite(clearance) or clearance <= 0.0:
        raise ValueError(f"clearance must be finite and > 0, got {clearance!r}")
    if not math.isfinite(obstacle_clearance) or obstacle_clearance < 0.0:
        raise ValueError(f"obstacle_clearance must be finite and >= 0, got {obstacle_clearance!r}")
    if not math.isfinite(tol) or tol <= 0.0:
        raise ValueError(f"tol must be finite and > 0, got {tol!r}")
    box = None
    if geofence is not None:
        try:
            lo, hi = (np.asarray(b, dtype=np.float64) for b in geofence)
        except (TypeError, ValueError):
            raise ValueError("geofence must be a pair (lo (3,), hi (3,))") from None
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(lo) & np.isfinite(hi)):
            raise ValueError(
                f"geofence must be a pair (lo (3,), hi (3,)) of finite values, got {geofence!r}"
            )
        if np.any(lo > hi):
            raise ValueError(
                f"geofence lo must be <= hi on every axis, got lo={lo.tolist()}, hi={hi.tolist()}"
            )
        pinned = lo == hi
        box = (lo - PINNED_AXIS_SLACK_M * pinned, hi + PINNED_AXIS_SLACK_M * pinned)
    return names, box


# --------------------------------------------------------------------------- helpers


def _elevate_to(points: FloatArray, degree: int) -> FloatArray:
    """Elevate (..., N+1, 3) control points to the given degree along axis -2."""
    n = points.shape[-2] - 1
    if n == degree:
        return points
    return np.einsum("ij,...jc->...ic", bz.elevation_matrix(n, degree - n), points)


def _distance_tol(tol: float, known_lower: FloatArray) -> FloatArray:
    r"""Square-distance tolerance so that sqrt(U) - sqrt(L) <= tol.

    sqrt(U) - sqrt(L) = (U - L)/(sqrt U + sqrt L) <= (U - L)/(2 sqrt(known_lower)) when
    U >= L >= known_lower >= 0, and sqrt(U) - sqrt(L) <= sqrt(U - L) always.
    """
    return np.maximum(tol * tol, 2.0 * tol * np.sqrt(np.maximum(known_lower, 0.0)))


def _sqrt0(x: FloatArray) -> FloatArray:
    return np.sqrt(np.maximum(x, 0.0))


def _reduce_min(
    group: IntArray, lower: FloatArray, upper: FloatArray, t: FloatArray, n_groups: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Per group: min of lower, min of upper and the t of the least upper (rows in any order)."""
    lo = np.full(n_groups, np.inf)
    hi = np.full(n_groups, np.inf)
    np.minimum.at(lo, group, lower)
    np.minimum.at(hi, group, upper)
    at = np.zeros(n_groups)
    order = np.lexsort((upper, group))  # per group, first row has the least upper
    first = np.ones(order.size, dtype=bool)
    first[1:] = group[order][1:] != group[order][:-1]
    at[group[order][first]] = t[order][first]
    return lo, hi, at


# --------------------------------------------------------------------------- separation


def _pair_rows(
    trajectories: Sequence[Trajectory], degree: int
) -> tuple[FloatArray, IntArray, FloatArray, FloatArray, FloatArray, IntArray]:
    """Difference curves x_i - x_j on the union of both break sets, for every pair i < j.

    Returns (diff (R, N+1, 3), pair index (R,), t0 (R,), h (R,), scale_p (R,)) plus the
    (P, 2) array of pairs; a vehicle past its duration is held at its goal.
    """
    n = len(trajectories)
    keys = [tuple(tr.breaks.tolist()) for tr in trajectories]
    by_key: dict[tuple[float, ...], list[int]] = {}
    for k, key in enumerate(keys):
        by_key.setdefault(key, []).append(k)
    key_list = list(by_key)
    pieces_cache: dict[tuple[int, int, int], FloatArray] = {}
    union_cache: dict[tuple[int, int], FloatArray] = {}

    ii, jj = np.triu_indices(n, k=1)
    pairs = np.stack([ii, jj], axis=1)
    key_index = {key: q for q, key in enumerate(key_list)}
    kidx = np.array([key_index[key] for key in keys])
    diffs, owners, t0s, hs, scales = [], [], [], [], []
    ka_all, kb_all = np.minimum(kidx[ii], kidx[jj]), np.maximum(kidx[ii], kidx[jj])
    for ka, kb in sorted(set(zip(ka_all.tolist(), kb_all.tolist(), strict=True))):
        sel = np.flatnonzero((ka_all == ka) & (kb_all == kb))
        if (ka, kb) not in union_cache:
            merged = np.union1d(key_list[ka], key_list[kb])
            span = max(merged[-1], 1.0)
            keep = np.concatenate([[True], np.diff(merged) > 1e-12 * span])
            union_cache[(ka, kb)] = merged[keep]
        union = union_cache[(ka, kb)]

        def pieces(v: int, ka: int = ka, kb: int = kb, union: FloatArray = union) -> FloatArray:
            if (v, ka, kb) not in pieces_cache:
                pieces_cache[(v, ka, kb)] = _elevate_to(trajectories[v].pieces_on(union), degree)
            return pieces_cache[(v, ka, kb)]

        pi = np.stack([pieces(v) for v in ii[sel]])  # (g, L, N+1, 3)
        pj = np.stack([pieces(v) for v in jj[sel]])
        d = pi - pj
        n_int = union.shape[0] - 1
        diffs.append(d.reshape(-1, degree + 1, 3))
        owners.append(np.repeat(sel, n_int))
        t0s.append(np.tile(union[:-1], sel.size))
        hs.append(np.tile(np.diff(union), sel.size))
        pscale = np.maximum(np.abs(pi).max(axis=(2, 3)), np.abs(pj).max(axis=(2, 3)))
        scales.append(pscale.reshape(-1))
    return (
        np.concatenate(diffs),
        np.concatenate(owners),
        np.concatenate(t0s),
        np.concatenate(hs),
        np.concatenate(scales),
        pairs,
    )


def _certify_pairs(
    trajectories: Sequence[Trajectory], clearance: float, tol: float, prune_factor: float
) -> tuple[PairSeparation, ...]:
    n = len(trajectories)
    if n < 2:
        return ()
    degree = max(tr.degree for tr in trajectories)
    diff, owner, t0, h, pscale, pairs = _pair_rows(trajectories, degree)
    n_pairs = pairs.shape[0]
    d2 = bz.squared_norm_batch(diff)
    dmax = np.abs(diff).max(axis=(1, 2))
    # rounding of the restriction, the difference and the Gram products (see module doc)
    allowance = 16.0 * (degree + 1) * _EPS * (3.0 * dmax**2 + 2.0 * dmax * pscale)
    coef_lower = d2.min(axis=1) - allowance
    pair_coef_lower = np.full(n_pairs, np.inf)
    np.minimum.at(pair_coef_lower, owner, coef_lower)
    refine_pair = _sqrt0(pair_coef_lower) < prune_factor * clearance
    refine = refine_pair[owner]

    lower = np.empty(d2.shape[0])
    upper = np.empty(d2.shape[0])
    tau = np.empty(d2.shape[0])
    if refine.any():
        rows = np.flatnonzero(refine)
        lo, hi, ta = bz.certified_minimum_batch(d2[rows], _distance_tol(tol, coef_lower[rows]))
        lower[rows], upper[rows], tau[rows] = lo - allowance[rows], hi, ta
    if (~refine).any():
        rows = np.flatnonzero(~refine)
        basis = bz.evaluate(np.eye(d2.shape[1]), _SAMPLE_TAUS)  # (S, 2N+1)
        values = d2[rows] @ basis.T
        best = values.argmin(axis=1)
        lower[rows] = coef_lower[rows]
        upper[rows] = values[np.arange(rows.size), best]
        tau[rows] = _SAMPLE_TAUS[best]
    lo, hi, at = _reduce_min(owner, lower, upper, t0 + tau * h, n_pairs)
    lo_m, hi_m = _sqrt0(lo), _sqrt0(hi)
    return tuple(
        PairSeparation(int(i), int(j), float(a), float(b), float(t), bool(r))
        for (i, j), a, b, t, r in zip(pairs, lo_m, hi_m, at, refine_pair, strict=True)
    )


# --------------------------------------------------------------------------- speed, accel


def _norm_extrema(
    trajectories: Sequence[Trajectory], order: int, tol: float
) -> tuple[list[Interval], list[Interval]]:
    """Certified min and max over [0, t*] of ||d^order x / dt^order|| for every vehicle."""
    degree = max(max(tr.degree - order, 0) for tr in trajectories)
    blocks, owner, t0, h = [], [], [], []
    for v, tr in enumerate(trajectories):
        blocks.append(_elevate_to(tr.derivative_points(order), degree))
        owner.append(np.full(tr.n_pieces, v))
        t0.append(tr.breaks[:-1])
        h.append(np.diff(tr.breaks))
    pts = np.concatenate(blocks)
    owner_a, t0_a, h_a = np.concatenate(owner), np.concatenate(t0), np.concatenate(h)
    sq = bz.squared_norm_batch(pts)
    allowance = 16.0 * (degree + 1) * _EPS * 3.0 * np.abs(pts).max(axis=(1, 2)) ** 2
    n = len(trajectories)

    lo, hi, ta = bz.certified_minimum_batch(sq, _distance_tol(tol, sq.min(axis=1) - allowance))
    min_lo, min_hi, min_t = _reduce_min(owner_a, lo - allowance, hi, t0_a + ta * h_a, n)
    endpoint = np.maximum(sq[:, 0], sq[:, -1])
    lo, hi, ta = bz.certified_maximum_batch(sq, _distance_tol(tol, endpoint))
    # the max over pieces is minus the min of the negated bounds
    neg_lo, neg_hi, max_t = _reduce_min(owner_a, -(hi + allowance), -lo, t0_a + ta * h_a, n)
    mins = [
        Interval(float(a), float(b), float(t))
        for a, b, t in zip(_sqrt0(min_lo), _sqrt0(min_hi), min_t, strict=True)
    ]
    maxs = [
        Interval(float(a), float(b), float(t))
        for a, b, t in zip(_sqrt0(-neg_hi), _sqrt0(-neg_lo), max_t, strict=True)
    ]
    return mins, maxs


# --------------------------------------------------------------------------- obstacles


def _piece_obstacle_distance(
    points: FloatArray,
    t0: float,
    h: float,
    point_distance: Callable[[FloatArray], float],
    v_bar: float,
    tol: float,
    n_initial: int = 16,
    max_samples: int = 20_000,
) -> tuple[float, float, float]:
    r"""Branch and bound in time on one (sub-)piece with the Lipschitz bound.

    Between samples d_a, d_b a time dt apart, the distance is at least
    (d_a + d_b - v_bar dt) / 2 (it is 1-Lipschitz in the point, which moves at most at
    v_bar); intervals whose bound is not within tol of the best sample are bisected, up to
    max_samples distance queries. Returns (lower, upper, t_at).
    """

    def distances(taus: FloatArray) -> FloatArray:
        return np.array([point_distance(x) for x in bz.evaluate(points, taus)])

    taus = np.linspace(0.0, 1.0, n_initial + 1)
    values = distances(taus)
    best_k = int(values.argmin())
    upper, t_best = float(values[best_k]), float(taus[best_k])
    a_tau, b_tau = taus[:-1], taus[1:]
    a_val, b_val = values[:-1], values[1:]
    settled = np.inf
    used = taus.size
    while a_tau.size:
        bound = 0.5 * (a_val + b_val - v_bar * (b_tau - a_tau) * h)
        active = bound < upper - tol
        if used + int(active.sum()) > max_samples:
            active[:] = False
        if (~active).any():
            settled = min(settled, float(bound[~active].min()))
        a_tau, b_tau, a_val, b_val = a_tau[active], b_tau[active], a_val[active], b_val[active]
        if not a_tau.size:
            break
        mid = 0.5 * (a_tau + b_tau)
        mid_val = distances(mid)
        used += mid.size
        k = int(mid_val.argmin())
        if mid_val[k] < upper:
            upper, t_best = float(mid_val[k]), float(mid[k])
        a_tau, b_tau = np.concatenate([a_tau, mid]), np.concatenate([mid, b_tau])
        a_val, b_val = np.concatenate([a_val, mid_val]), np.concatenate([mid_val, b_val])
    return min(settled, upper), upper, t0 + t_best * h


_PROBE_RADIUS = 1e-9  # the vehicle point as a tiny fcl sphere; added back to the distance


def _certify_obstacles(
    trajectories: Sequence[Trajectory],
    obstacles: Sequence[Obstacle],
    speed_max: list[Interval],
    limit: float,
    clearance: float,
    tol: float,
    prune_factor: float,
    max_depth: int = 6,
) -> tuple[ObstacleDistance, ...]:
    """Vehicle-to-obstacle distance intervals: hull-box pruning, then Lipschitz sampling.

    Every piece of every vehicle is bisected (de Casteljau, all at once) up to
    ``max_depth`` times; a sub-piece whose control-point bounding box is at least
    prune_factor * max(obstacle_clearance, E) from the obstacle (exact box distance,
    ``Obstacle.box_distance``) is settled with that distance as its lower bound, since the
    sub-curve lies in the hull of its control points. The remaining sub-pieces are sampled
    with python-fcl and the Lipschitz bound (:func:`_piece_obstacle_distance`). The upper
    bound is the least fcl point distance seen (piece ends and samples).
    """
    if not obstacles:
        return ()
    import fcl

    request = fcl.DistanceRequest()
    probe = fcl.CollisionObject(fcl.Sphere(_PROBE_RADIUS), fcl.Transform(np.zeros(3)))
    threshold = prune_factor * max(limit, clearance)
    degree = max(tr.degree for tr in trajectories)
    lm, rm = bz.subdivision_matrices(degree, 0.5)
    pts0 = np.concatenate([_elevate_to(tr.control_points, degree) for tr in trajectories])
    owner0 = np.concatenate([np.full(tr.n_pieces, v) for v, tr in enumerate(trajectories)])
    t00 = np.concatenate([tr.breaks[:-1] for tr in trajectories])
    h0 = np.concatenate([np.diff(tr.breaks) for tr in trajectories])
    n = len(trajectories)
    witness_taus = np.linspace(0.0, 1.0, 5)

    results = []
    for o, ob in enumerate(obstacles):
        obj = ob.fcl_object()

        def point_distance(x: FloatArray, obj: fcl.CollisionObject = obj) -> float:
            probe.setTranslation(x)
            d = fcl.distance(obj, probe, request, fcl.DistanceResult())
            # fcl reports -1 on contact; the unsigned distance 0 keeps the bound 1-Lipschitz
            return max(d + _PROBE_RADIUS, 0.0) if d >= 0.0 else 0.0

        lower = np.full(n, np.inf)
        upper = np.full(n, np.inf)
        t_at = np.zeros(n)
        # witnesses: exact point distances along every piece
        for b in range(pts0.shape[0]):
            for tau, x in zip(witness_taus, bz.evaluate(pts0[b], witness_taus), strict=True):
                d = point_distance(x)
                if d < upper[owner0[b]]:
                    upper[owner0[b]], t_at[owner0[b]] = d, t00[b] + tau * h0[b]
        pts, owner, t0, h = pts0, owner0, t00, h0
        for depth in range(max_depth + 1):
            lo_box, hi_box = pts.min(axis=1), pts.max(axis=1)
            scale = np.abs(pts).max(axis=(1, 2))
            d_box = ob.box_distance(lo_box, hi_box) - 1e-12 * (1.0 + scale)
            settle = d_box >= threshold
            np.minimum.at(lower, owner[settle], d_box[settle])
            keep = ~settle
            pts, owner, t0, h = pts[keep], owner[keep], t0[keep], h[keep]
            if depth == max_depth or not pts.shape[0]:
                break
            pts = np.concatenate(
                [np.einsum("ij,bjc->bic", lm, pts), np.einsum("ij,bjc->bic", rm, pts)]
            )
            owner = np.concatenate([owner, owner])
            t0 = np.concatenate([t0, t0 + h / 2])
            h = np.concatenate([h / 2, h / 2])
        for b in range(pts.shape[0]):
            v = int(owner[b])
            # a local speed bound on the sub-piece: |x_c'| <= max_k |d_kc| / h per axis
            local = float(np.linalg.norm(np.abs(bz.derivative(pts[b])).max(axis=0))) / h[b]
            lo_p, up_p, t_p = _piece_obstacle_distance(
                pts[b],
                float(t0[b]),
                float(h[b]),
                point_distance,
                min(speed_max[v].upper, local),
                tol,
            )
            lower[v] = min(lower[v], lo_p)
            if up_p < upper[v]:
                upper[v], t_at[v] = up_p, t_p
        for v, tr in enumerate(trajectories):
            lo_v, up_v = min(lower[v], upper[v]), upper[v]
            if up_v <= 0.0:
                # in contact: report the penetration depth as a negative upper bound
                up_v = min(up_v, float(ob.signed_distance(tr.evaluate(t_at[v]))))
                lo_v = min(lo_v, up_v)
            results.append(ObstacleDistance(v, o, float(lo_v), float(up_v), float(t_at[v])))
    results.sort(key=lambda r: (r.vehicle, r.obstacle))
    return tuple(results)


# --------------------------------------------------------------------------- geofence


def _certify_geofence(
    trajectories: Sequence[Trajectory], box: tuple[FloatArray, FloatArray], tol: float
) -> tuple[GeofenceCheck, ...]:
    lo_box, hi_box = box
    checks = []
    for v, tr in enumerate(trajectories):
        comps = np.transpose(tr.control_points, (0, 2, 1)).reshape(-1, tr.degree + 1)  # (K*3, N+1)
        axis = np.tile(np.arange(3), tr.n_pieces)
        allowance = 4.0 * (tr.degree + 1) * _EPS * np.abs(comps).max(axis=1)
        cmin = comps.min(axis=1) - allowance
        cmax = comps.max(axis=1) + allowance
        # only where the hull reaches a face is the certified extremum needed
        near_lo = cmin < lo_box[axis]
        near_hi = cmax > hi_box[axis]
        if near_lo.any():
            rows = np.flatnonzero(near_lo)
            cmin[rows] = bz.certified_minimum_batch(comps[rows], tol)[0] - allowance[rows]
        if near_hi.any():
            rows = np.flatnonzero(near_hi)
            cmax[rows] = bz.certified_maximum_batch(comps[rows], tol)[1] + allowance[rows]
        pmin = np.array([cmin[axis == c].min() for c in range(3)])
        pmax = np.array([cmax[axis == c].max() for c in range(3)])
        margin = float(min((pmin - lo_box).min(), (hi_box - pmax).min()))
        checks.append(
            GeofenceCheck(
                v,
                (float(pmin[0]), float(pmin[1]), float(pmin[2])),
                (float(pmax[0]), float(pmax[1]), float(pmax[2])),
                margin,
                margin >= 0.0,
            )
        )
    return tuple(checks)


# --------------------------------------------------------------------------- main entry


@dataclass(frozen=True)
class PlanCheckOptions:
    r"""How :func:`certify_plan` refines its bounds and names the vehicles (one argument check).

    Attributes
    ----------
    tol : float
        Requested width of each refined interval (m, m/s, m/s^2), > 0.
    names : sequence of str, optional
        Vehicle names used in violations and to_dict (default v0, v1, ...).
    prune_factor : float
        Pairs whose coefficient bound already exceeds prune_factor * E (and obstacle pieces
        whose hull is that far) are not refined: their interval stays
        [coefficient bound, a point value]. Finite and >= 1.
    dynamics_pieces : sequence of int (n,), optional
        How many leading pieces of each trajectory the speed and acceleration limits
        (1a)-(1b) hold on (default: all). The pieces after them (what a vehicle flies once
        its path has ended, such as a braking stop, which slows to rest below v_d,min) are
        certified for separation, obstacles and the geofence only.
    """

    tol: float = 1e-4
    names: Sequence[str] | None = None
    prune_factor: float = 2.0
    dynamics_pieces: Sequence[int] | None = None

    def __post_init__(self) -> None:
        # tol, names and dynamics_pieces are checked with the trajectories they refer to
        if not math.isfinite(self.prune_factor) or self.prune_factor < 1.0:
            raise ValueError(f"prune_factor must be finite and >= 1, got {self.prune_factor!r}")


class PlanCheckOverrides(TypedDict, total=False):
    """The fields of :class:`PlanCheckOptions` that :func:`certify_plan` takes as keywords."""

    tol: float
    names: Sequence[str] | None
    prune_factor: float
    dynamics_pieces: Sequence[int] | None


def certify_plan(
    trajectories: Sequence[Trajectory],
    *,
    v_min: ArrayLike,
    v_max: ArrayLike,
    a_max: ArrayLike,
    clearance: float,
    obstacles: Sequence[Obstacle] = (),
    obstacle_clearance: float = 0.0,
    geofence: tuple[ArrayLike, ArrayLike] | None = None,
    options: PlanCheckOptions | None = None,
    **overrides: Unpack[PlanCheckOverrides],
) -> PlanCertificate:
    r"""Certify a fleet plan against (1a)-(1b), (3), obstacles and a geofence.

    Parameters
    ----------
    trajectories : sequence of Trajectory
        One per vehicle; times are shared (all start at t = 0) and a vehicle that has
        arrived is held at its goal, so different durations (arrival offsets) are handled.
    v_min, v_max : float or array_like (n,)
        Desired speed limits v_d,min, v_d,max of (1a), m/s, over each vehicle's [0, t_i*].
        v_min = 0 makes the lower bound vacuous (a vehicle that may start or end at rest, or
        hold still): it is then never a violation, and no ratio to it is formed.
    a_max : float or array_like (n,)
        Desired acceleration limit a_d,max of (1b), m/s^2.
    clearance : float
        E of (3), m: ||x_i(t) - x_j(t)|| >= E for every pair at every common time t.
    obstacles : sequence of geometry.obstacles.Obstacle
    obstacle_clearance : float
        Required distance from each vehicle to each obstacle, m.
    geofence : (lo (3,), hi (3,)) or None
        Box every path must stay in, m; lo == hi on an axis pins it (checked within
        ``PINNED_AXIS_SLACK_M``).
    options : PlanCheckOptions, optional
        Refinement tolerance, pruning, vehicle names and the pieces the dynamics limits hold
        on (default: ``PlanCheckOptions()``).
    **overrides
        Fields of :class:`PlanCheckOptions` (``tol=1e-3``, ``names=[...]``, ...) that replace
        those of ``options``; an unknown name is a TypeError.

    Returns
    -------
    PlanCertificate
        feasible is True iff every certified bound meets its limit.
    """
    opts = replace(options or PlanCheckOptions(), **overrides)
    tol, prune_factor = opts.tol, opts.prune_factor
    names_t, box = _check_inputs(
        trajectories, opts.names, float(clearance), float(obstacle_clearance), float(tol), geofence
    )
    n = len(trajectories)
    lim_vmin = _per_vehicle(v_min, n, "v_min")
    lim_vmax = _per_vehicle(v_max, n, "v_max")
    lim_amax = _per_vehicle(a_max, n, "a_max")
    obstacles = check_obstacles(obstacles)
    clearance, obstacle_clearance, tol = float(clearance), float(obstacle_clearance), float(tol)

    dynamic = _leading_pieces(trajectories, opts.dynamics_pieces)
    pairs = _certify_pairs(trajectories, clearance, tol, prune_factor)
    speed_min, speed_max = _norm_extrema(dynamic, 1, tol)
    _, accel_max = _norm_extrema(dynamic, 2, tol)
    vehicles = tuple(
        VehicleBounds(k, names_t[k], speed_min[k], speed_max[k], accel_max[k]) for k in range(n)
    )
    # the obstacle sampling's Lipschitz bound needs the speed of every piece flown
    flown_speed = speed_max if dynamic is trajectories else _norm_extrema(trajectories, 1, tol)[1]
    obstacle_d = _certify_obstacles(
        trajectories, obstacles, flown_speed, obstacle_clearance, clearance, tol, prune_factor
    )
    fence = _certify_geofence(trajectories, box, tol) if box is not None else ()

    violations = _violations(
        names_t,
        pairs,
        vehicles,
        obstacle_d,
        fence,
        clearance,
        obstacle_clearance,
        (lim_vmin, lim_vmax, lim_amax),
    )
    tightness = min(p.lower for p in pairs) / clearance if pairs else math.nan
    return PlanCertificate(
        names=names_t,
        clearance=clearance,
        obstacle_clearance=obstacle_clearance,
        tol=tol,
        pairs=pairs,
        vehicles=vehicles,
        obstacles=obstacle_d,
        geofence=fence,
        limits=(lim_vmin, lim_vmax, lim_amax),
        feasible=not violations,
        tightness=float(tightness),
        violations=tuple(violations),
    )


def _leading_pieces(
    trajectories: Sequence[Trajectory], counts: Sequence[int] | None
) -> Sequence[Trajectory]:
    """Each trajectory cut to its first ``counts[i]`` pieces (the trajectories if None)."""
    if counts is None:
        return trajectories
    if len(counts) != len(trajectories):
        raise ValueError(
            f"dynamics_pieces must give one count per trajectory ({len(trajectories)}), "
            f"got {len(counts)}"
        )
    out: list[Trajectory] = []
    for i, (tr, k) in enumerate(zip(trajectories, counts, strict=True)):
        if isinstance(k, bool) or int(k) != k or not 1 <= k <= tr.n_pieces:
            raise ValueError(
                f"dynamics_pieces[{i}] must be an integer in [1, {tr.n_pieces}], got {k!r}"
            )
        k = int(k)
        out.append(
            tr if k == tr.n_pieces else Trajectory(tr.breaks[: k + 1], tr.control_points[:k])
        )
    if all(a is b for a, b in zip(out, trajectories, strict=True)):
        return trajectories
    return out


def _verdict(proved_violated: bool) -> str:
    return "violated" if proved_violated else "not certified (interval straddles the limit)"


def _violations(
    names: tuple[str, ...],
    pairs: tuple[PairSeparation, ...],
    vehicles: tuple[VehicleBounds, ...],
    obstacle_d: tuple[ObstacleDistance, ...],
    fence: tuple[GeofenceCheck, ...],
    clearance: float,
    obstacle_clearance: float,
    limits: tuple[FloatArray, FloatArray, FloatArray],
) -> list[str]:
    out = []
    for p in sorted(pairs, key=lambda p: p.lower):
        if p.lower < clearance:
            out.append(
                f"{Constraint.CLEARANCE} {_verdict(p.upper < clearance)}: {names[p.i]} and {names[p.j]} "
                f"separation in [{p.lower:.4g}, {p.upper:.4g}] m near t = {p.t_at:.3f} s, "
                f"E = {clearance:.4g} m"
            )
    v_min, v_max, a_max = limits
    for v in vehicles:
        k = v.index
        if v.speed_max.upper > v_max[k]:
            out.append(
                f"{Constraint.SPEED_MAX} {_verdict(v.speed_max.lower > v_max[k])}: {v.name} speed up to "
                f"[{v.speed_max.lower:.4g}, {v.speed_max.upper:.4g}] m/s near t = "
                f"{v.speed_max.t:.3f} s, v_d,max = {v_max[k]:.4g} m/s"
            )
        # v_d,min = 0 (a vehicle that may hover) makes the lower bound of (1a) vacuous
        if v_min[k] > 0.0 and v.speed_min.lower < v_min[k]:
            out.append(
                f"{Constraint.SPEED_MIN} {_verdict(v.speed_min.upper < v_min[k])}: {v.name} speed down to "
                f"[{v.speed_min.lower:.4g}, {v.speed_min.upper:.4g}] m/s near t = "
                f"{v.speed_min.t:.3f} s, v_d,min = {v_min[k]:.4g} m/s"
            )
        if v.accel_max.upper > a_max[k]:
            out.append(
                f"{Constraint.ACCEL_MAX} {_verdict(v.accel_max.lower > a_max[k])}: {v.name} "
                f"acceleration up to [{v.accel_max.lower:.4g}, {v.accel_max.upper:.4g}] m/s^2 "
                f"near t = {v.accel_max.t:.3f} s, a_d,max = {a_max[k]:.4g} m/s^2"
            )
    for o in obstacle_d:
        if o.lower < obstacle_clearance or o.upper <= 0.0:
            out.append(
                f"{Constraint.OBSTACLE} {_verdict(o.upper < obstacle_clearance or o.upper <= 0.0)}: "
                f"{names[o.vehicle]} to obstacle {o.obstacle} distance in "
                f"[{o.lower:.4g}, {o.upper:.4g}] m near t = {o.t_at:.3f} s, "
                f"required {obstacle_clearance:.4g} m"
            )
    for g in fence:
        if not g.inside:
            out.append(
                f"{Constraint.GEOFENCE}: {names[g.vehicle]} path may leave the box by up to {-g.margin:.4g} m "
                f"(certified extent {[round(float(x), 4) for x in g.position_min]} to "
                f"{[round(float(x), 4) for x in g.position_max]} m)"
            )
    return out
