r"""The trajectory-generation problem (Problem 1 of the paper, Section II-A) as plain data.

A :class:`PlanningProblem` holds, in SI units, everything :func:`fleetsync.planner.plan` needs:

- n vehicles with fixed start and goal positions (m) and optional boundary velocity (m/s)
  and acceleration (m/s^2);
- the desired limits of (1a)-(1b) per vehicle: v_d,min <= ||x'(t)|| <= v_d,max and
  ||x''(t)|| <= a_d,max; with v_d,min = 0 the lower bound is vacuous and a vehicle may start
  and end hovering (zero boundary velocity and acceleration, planned and certified like any
  other boundary condition) or hold still for the whole mission (start = goal, at rest);
- the arrival rule: simultaneous arrival (2), :math:`t_i^* = t^*`, or a schedule
  :math:`t_i^* = t^* + o_i` of arrival offsets; t* fixed or free within bounds;
- the temporal clearance (3) :math:`\|x_i(t) - x_j(t)\| \ge E` for every pair at the same t;
- a geofence box and static obstacles (sphere, box, cylinder) with a clearance;
- the objective: "energy" (:math:`\sum_i \int_0^{t_i^*} \|x_i''\|^2 dt`), "time" (t*) or
  "weighted" (energy + time_weight * t*).

The dataclasses validate their input (ValueError naming the argument) and store read-only
numpy arrays. :class:`PlanningInfeasible` is what :func:`fleetsync.planner.plan` raises when a
pre-check or the solve shows the problem cannot be met.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetsync.geometry.constraint_names import Constraint
from fleetsync.geometry.obstacles import Obstacle, check_obstacles

__all__ = ["Objective", "PlannerSettings", "PlanningInfeasible", "PlanningProblem"]

FloatArray = NDArray[np.float64]
Objective = Literal["energy", "time", "weighted"]
_OBJECTIVES = ("energy", "time", "weighted")


def _readonly(a: FloatArray) -> FloatArray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def _points(value: ArrayLike, name: str, n: int | None = None) -> FloatArray:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 1:
        raise ValueError(f"{name} must have shape (n, 3), got {a.shape}")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name} must have shape ({n}, 3) to match start, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return _readonly(a)


def _per_vehicle(value: ArrayLike, n: int, name: str, *, positive: bool) -> FloatArray:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"{name} must be a float or have shape ({n},), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    if positive and np.any(a <= 0.0):
        raise ValueError(f"{name} must be > 0, got {a.tolist()}")
    if not positive and np.any(a < 0.0):
        raise ValueError(f"{name} must be >= 0, got {a.tolist()}")
    return _readonly(a)


_UNSET = np.empty(0)
_UNSET.setflags(write=False)


def _unset() -> FloatArray:
    """Default of the optional per-vehicle arrays: not given (``None`` means the same)."""
    return _UNSET


def _given(value: object) -> bool:
    return value is not None and value is not _UNSET


def _boundary_rows(value: ArrayLike | None, name: str, n: int) -> FloatArray:
    """Boundary velocities/accelerations (n, 3); NaN rows are free (None: all free)."""
    if not _given(value):
        return _readonly(np.full((n, 3), np.nan))
    a = np.asarray(value, dtype=np.float64)
    if a.shape != (n, 3):
        raise ValueError(f"{name} must have shape ({n}, 3) or be None, got {a.shape}")
    nan = np.isnan(a)
    if np.any(nan.any(axis=1) & ~nan.all(axis=1)):
        raise ValueError(f"{name}: a row must be all finite or all NaN (free)")
    if np.any(np.isinf(a)):
        raise ValueError(f"{name} must not hold infinities")
    return _readonly(a)


@dataclass(frozen=True)
class PlannerSettings:
    """Numerical settings of the planner (defaults are what the benchmarks use).

    Attributes
    ----------
    speed_pieces : int
        Pieces per vehicle for the speed and acceleration coefficients when they are added.
    obstacle_pieces : int
        Pieces per vehicle for the obstacle conditions (a box face or cylinder side holds
        for a whole piece, so a path around a corner needs several).
    trust_radius_m : float or None
        Bound on the move of every control point per lazy round (Euclidean, and per
        coordinate), m. Pairs whose certified distance exceeds E + 2 * trust_radius_m (and
        obstacle pieces whose control-point box grown by it keeps the clearance) are pruned:
        they cannot come within E during the round. None: max(E, 1 m).
    detour_factor : float
        Lateral detour of the initial guess: vehicles that meet near a common point pass it
        on a regular polygon of side detour_factor * E (a consistent rotation that breaks the
        symmetry of head-on swaps).
    detour_spread : float
        Relative variation of the detour with the vehicle's heading, d (1 + spread cos h).
    detour_lift : float
        Vertical detour of the guess, in units of E, alternating up and down (z free only).
    tightness_tol : float
        An active clearance piece whose true minimum exceeds E (1 + tightness_tol) is bisected.
    margin : float
        Relative planning margin on every limit, so that the certificate (with its tolerance)
        still proves the plan feasible: E (1 + margin), v_d,max (1 - margin), ...
    max_rounds : int
        Most lazy rounds (solve, certify, add constraints, re-centre the trust region).
    round_iter_cap : int
        IPOPT iterations of a round in the first half of max_rounds; a round that reaches it
        is continued from its point like one whose trust region binds (0: no cap). Once a
        capped round steps less than half the trust radius, the later rounds are not capped
        (IPOPT, not the trust region, limits them). The last round always converges within
        ipopt_max_iter.
    ipopt_max_iter : int
        IPOPT iteration limit per round.
    ipopt_tol : float
        IPOPT convergence tolerance (fixed final time).
    free_time_tol : float
        IPOPT convergence tolerance of the rounds of a free final time. Minimum time has a
        flat valley in the control points (only t* and a small energy term price them):
        on show25, 1e-4 stops at a t* 0.13 % above the 1e-7 optimum in 45 IPOPT iterations
        instead of 85 (its closest pair then certifies at 1.36 E, not at E: that optimum
        is limited by speed and acceleration alone). While t* is held (the rounds only seek a feasible start), 10 times
        this. Set it to ipopt_tol for the tight optimum. Feasibility is unaffected: the
        rows are met to 1e-9 and every plan is certified on the polynomial.
    max_wall_time_s : float
        IPOPT wall-time limit per round, s.
    """

    speed_pieces: int = 2
    obstacle_pieces: int = 8
    trust_radius_m: float | None = None
    detour_factor: float = 1.1
    detour_spread: float = 0.0
    detour_lift: float = 0.5
    tightness_tol: float = 0.01
    margin: float = 1e-3
    max_rounds: int = 30
    round_iter_cap: int = 15
    ipopt_max_iter: int = 1000
    ipopt_tol: float = 1e-7
    free_time_tol: float = 1e-4
    max_wall_time_s: float = 600.0

    def __post_init__(self) -> None:
        for name in (
            "speed_pieces",
            "obstacle_pieces",
            "max_rounds",
            "ipopt_max_iter",
            "round_iter_cap",
        ):
            v = getattr(self, name)
            low = 0 if name == "round_iter_cap" else 1
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
        if not math.isfinite(self.detour_lift) or self.detour_lift < 0.0:
            raise ValueError(f"detour_lift must be finite and >= 0, got {self.detour_lift!r}")
        for name in ("detour_factor", "ipopt_tol", "free_time_tol", "max_wall_time_s"):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0.0:
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        for name in ("tightness_tol", "margin", "detour_spread"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0.0 or v >= 0.5:
                raise ValueError(f"{name} must be in [0, 0.5), got {v!r}")
        r = self.trust_radius_m
        if r is not None and (not math.isfinite(r) or r <= 0.0):
            raise ValueError(f"trust_radius_m must be None or finite and > 0, got {r!r}")


if TYPE_CHECKING:
    from typing_extensions import TypedDict, Unpack

    class _ProblemOptions(TypedDict, total=False):
        """The optional fields of :class:`PlanningProblem` as its constructor accepts them."""

        degree: int
        t_final: float | None
        t_final_bounds: tuple[float, float]
        arrival_offsets: ArrayLike | None
        objective: Objective
        time_weight: float
        start_velocities: ArrayLike | None
        goal_velocities: ArrayLike | None
        start_accelerations: ArrayLike | None
        goal_accelerations: ArrayLike | None
        geofence: tuple[ArrayLike, ArrayLike] | None
        obstacles: Sequence[Obstacle]
        obstacle_clearance: float
        pieces: int
        settings: PlannerSettings

    class _SettingsChanges(TypedDict, total=False):
        """The fields of :class:`PlannerSettings` that :meth:`PlanningProblem.with_settings`
        replaces."""

        speed_pieces: int
        obstacle_pieces: int
        trust_radius_m: float | None
        detour_factor: float
        detour_spread: float
        detour_lift: float
        tightness_tol: float
        margin: float
        max_rounds: int
        round_iter_cap: int
        ipopt_max_iter: int
        ipopt_tol: float
        free_time_tol: float
        max_wall_time_s: float


class PlanningInfeasible(Exception):
    """Problem 1 has no solution the planner can find, with a diagnosis.

    Attributes
    ----------
    constraint : Constraint
        The constraint that cannot be met, e.g. ``Constraint.CLEARANCE`` (printed
        ``clearance (3)``); ``Constraint.SOLVER`` when IPOPT stopped (an iteration or time
        limit) at a point that violates no limit.
    vehicles : tuple of str
        The vehicles involved.
    detail : str
        What was found (numbers in SI units).
    suggestion : str
        What to relax.
    targets : dict of str to float
        The values the suggestion names, by PlanningProblem field (``t_final``,
        ``t_final_max`` for the upper bound of a free t*, ``v_max``, ``v_min``, ``a_max``,
        ``clearance``), rounded so that each one alone passes the check that failed; empty
        when the suggestion names no value.
    each_alone : bool
        Each vehicle named fails on its own (its ends, limits and time): the clearance E and
        the other vehicles play no part, so a smaller E would not help.
    proved : bool
        The detail is a proof that no plan can meet the constraint (a necessary bound that
        fails, an end point inside an obstacle, a curve no free control point can change).
        False when the local solver (IPOPT) found no solution: that proves nothing, and the
        message says so (with what was tried).
    """

    def __init__(
        self,
        constraint: Constraint,
        vehicles: Sequence[str],
        detail: str,
        suggestion: str,
        *,
        targets: Mapping[str, float] | None = None,
        each_alone: bool = False,
        proved: bool = True,
    ):
        if not isinstance(constraint, Constraint):
            raise TypeError(f"constraint must be a Constraint, got {constraint!r}")
        self.constraint = constraint
        self.vehicles = tuple(vehicles)
        self.detail = detail
        self.suggestion = suggestion
        self.targets = dict(targets or {})
        self.each_alone = each_alone
        self.proved = bool(proved) and constraint is not Constraint.SOLVER
        who = f" for {', '.join(self.vehicles)}" if self.vehicles else ""
        if self.proved:
            text = f"{constraint.label} cannot be met{who}, no plan can meet it: {detail}"
        else:
            # a local solver's failure proves nothing: say what happened, not "cannot"
            label = "" if constraint is Constraint.SOLVER else f" ({constraint.label})"
            text = (
                f"the local solver found no solution{who}{label}, which does not prove that "
                f"none exists: {detail}"
            )
        super().__init__(f"{text}; {suggestion}")


@dataclass(frozen=True, eq=False)
class PlanningProblem:
    r"""Problem 1 (paper, Section II-A): n Bezier trajectories x_i on [0, t_i^*].

    Attributes
    ----------
    names : tuple of str
        Vehicle names.
    starts, goals : ndarray, shape (n, 3)
        Fixed end points x_i(0) and x_i(t_i^*), m.
    v_min, v_max, a_max : ndarray, shape (n,)
        Desired limits v_d,min, v_d,max (m/s) and a_d,max (m/s^2) of (1a)-(1b); a float is
        broadcast. v_min = 0 makes the lower speed bound vacuous: the vehicle may start or
        end at rest (a zero boundary velocity, which needs v_min = 0) and holds still when
        its start is its goal (:attr:`holds_still`).
    clearance : float
        E of (3), m: ||x_i(t) - x_j(t)|| >= E for every pair at the same time t.
    degree : int
        Bezier degree N (3 <= N <= 20).
    t_final : float or None
        Fixed shared t* (s), or None for a free final time within t_final_bounds.
    t_final_bounds : (float, float)
        Bounds of a free t*, s.
    arrival_offsets : ndarray, shape (n,)
        o_i with t_i^* = t* + o_i, s (zeros: simultaneous arrival (2)). Non-zero offsets need
        a fixed t_final (the shared time grid of the pair conditions depends on it).
    objective : {"energy", "time", "weighted"}
        energy :math:`\sum_i \int_0^{t_i^*} \|x_i''(t)\|^2 dt` (m^2/s^3, exact in the control
        points); time t*; weighted energy + time_weight * t*. With a fixed t_final every
        objective reduces to the energy.
    time_weight : float
        Weight of t* in "weighted", m^2/s^4 (energy per second of mission).
    start_velocities, goal_velocities : ndarray (n, 3)
        Boundary velocities x'(0), x'(t_i^*), m/s; NaN rows (or None) are free.
    start_accelerations, goal_accelerations : ndarray (n, 3)
        Boundary accelerations, m/s^2; NaN rows (or None) are free.
    geofence : (ndarray (3,), ndarray (3,)) or None
        Box lo <= x_i(t) <= hi every path must stay in, m; lo == hi on an axis pins it (a
        planar mission at one height).
    obstacles : tuple of geometry.obstacles.Obstacle
        Static obstacles.
    obstacle_clearance : float
        Required distance from every path to every obstacle, m.
    pieces : int
        Initial number of de Casteljau pieces of the clearance time grid (refined where needed:
        bisected where the initial guess needs it, split at the closest approach where a
        binding piece is not tight). The default 1 lets the guess alone decide where pieces
        are needed: every pair piece is 2N + 1 rows, and pairs that start or end close (a
        drone-show grid of 2 m spacing) otherwise carry rows on every piece near their ends.
        show25 took 26 IPOPT iterations on 3271 rows (0.9 s CPU) with 1 piece, 45 on 6722
        (3.1 s) with 4; the circle and ring cases refine to the same grid either way.
    settings : PlannerSettings
        Numerical settings.
    guess : (ndarray (n, N+1, 3), float) or None
        Where the solve starts: control points and t* (s) of a plan of these vehicles (the
        plan at E that the safety chain replans at E + margin), in place of the bent and
        routed lines of :func:`fleetsync.planner.initial_guess.initial_guess`. The end points
        and boundary rows are the problem's whatever the guess holds.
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
    # the stored (validated) types; __init__ accepts the wider input types of the stub below
    arrival_offsets: FloatArray = field(default_factory=_unset)
    objective: Objective = "weighted"
    time_weight: float = 10.0
    start_velocities: FloatArray = field(default_factory=_unset)
    goal_velocities: FloatArray = field(default_factory=_unset)
    start_accelerations: FloatArray = field(default_factory=_unset)
    goal_accelerations: FloatArray = field(default_factory=_unset)
    geofence: tuple[FloatArray, FloatArray] | None = None
    obstacles: tuple[Obstacle, ...] = field(default_factory=tuple)
    obstacle_clearance: float = 0.0
    pieces: int = 1
    settings: PlannerSettings = field(default_factory=PlannerSettings)
    guess: tuple[FloatArray, float] | None = None

    if TYPE_CHECKING:
        # what the generated __init__ (one parameter per field) accepts, for the type checker
        # only: __post_init__ converts and validates it. The optional fields are given by
        # keyword (_ProblemOptions), as every caller does

        def __init__(
            self,
            names: Sequence[str],
            starts: ArrayLike,
            goals: ArrayLike,
            v_min: ArrayLike,
            v_max: ArrayLike,
            a_max: ArrayLike,
            clearance: float,
            **options: Unpack[_ProblemOptions],
        ) -> None: ...

    def __post_init__(self) -> None:
        names = tuple(str(s) for s in self.names)
        n = len(names)
        if n < 1 or len(set(names)) != n:
            raise ValueError(f"names must be at least one distinct name, got {list(names)}")
        setattr_ = object.__setattr__
        setattr_(self, "names", names)
        setattr_(self, "starts", _points(self.starts, "starts", n))
        setattr_(self, "goals", _points(self.goals, "goals", n))
        setattr_(self, "v_min", _per_vehicle(self.v_min, n, "v_min", positive=False))
        setattr_(self, "v_max", _per_vehicle(self.v_max, n, "v_max", positive=True))
        setattr_(self, "a_max", _per_vehicle(self.a_max, n, "a_max", positive=True))
        if np.any(self.v_min >= self.v_max):
            raise ValueError(
                f"v_min must be < v_max for every vehicle, got v_min={self.v_min.tolist()} "
                f"v_max={self.v_max.tolist()}"
            )
        e = float(self.clearance)
        if not math.isfinite(e) or e <= 0.0:
            raise ValueError(f"clearance must be finite and > 0 m, got {self.clearance!r}")
        setattr_(self, "clearance", e)
        deg = self.degree
        if isinstance(deg, bool) or not isinstance(deg, (int, np.integer)) or not 3 <= deg <= 20:
            raise ValueError(f"degree must be an integer in [3, 20], got {deg!r}")
        setattr_(self, "degree", int(deg))
        self._check_time(n)
        if self.objective not in _OBJECTIVES:
            raise ValueError(f"objective must be one of {_OBJECTIVES}, got {self.objective!r}")
        w = float(self.time_weight)
        if not math.isfinite(w) or w < 0.0:
            raise ValueError(f"time_weight must be finite and >= 0, got {self.time_weight!r}")
        setattr_(self, "time_weight", w)
        for name in (
            "start_velocities",
            "goal_velocities",
            "start_accelerations",
            "goal_accelerations",
        ):
            setattr_(self, name, _boundary_rows(getattr(self, name), name, n))
        self._check_geofence()
        self._check_obstacles()
        has_acc = np.isfinite(self.start_accelerations).all(axis=1) | np.isfinite(
            self.goal_accelerations
        ).all(axis=1)
        if np.any(has_acc) and self.degree < 5:
            raise ValueError(
                f"degree must be >= 5 when boundary accelerations are given, got {self.degree}"
            )
        p = self.pieces
        if isinstance(p, bool) or not isinstance(p, (int, np.integer)) or not 1 <= p <= 64:
            raise ValueError(f"pieces must be an integer in [1, 64], got {p!r}")
        setattr_(self, "pieces", int(p))
        if not isinstance(self.settings, PlannerSettings):
            raise ValueError(f"settings must be a PlannerSettings, got {type(self.settings)}")
        self._check_guess(n)

    def _check_guess(self, n: int) -> None:
        if self.guess is None:
            return
        points, t_guess = self.guess
        pts = np.array(points, dtype=float)
        if pts.shape != (n, self.degree + 1, 3) or not np.all(np.isfinite(pts)):
            raise ValueError(
                f"guess must hold finite control points of shape ({n}, {self.degree + 1}, 3), "
                f"got {pts.shape}"
            )
        t = float(t_guess)
        if not math.isfinite(t) or t <= 0.0:
            raise ValueError(f"guess t* must be finite and > 0 s, got {t_guess!r}")
        pts.setflags(write=False)
        object.__setattr__(self, "guess", (pts, t))

    def _check_time(self, n: int) -> None:
        setattr_ = object.__setattr__
        if self.t_final is not None:
            t = float(self.t_final)
            if not math.isfinite(t) or t <= 0.0:
                raise ValueError(f"t_final must be None or finite and > 0 s, got {self.t_final!r}")
            setattr_(self, "t_final", t)
        try:
            bounds = tuple(float(b) for b in self.t_final_bounds)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"t_final_bounds must be two floats: {exc}") from None
        if len(bounds) != 2 or not all(math.isfinite(b) for b in bounds):
            raise ValueError(f"t_final_bounds must be two finite floats, got {self.t_final_bounds}")
        if not 0.0 < bounds[0] < bounds[1]:
            raise ValueError(f"t_final_bounds must satisfy 0 < lo < hi, got {bounds}")
        setattr_(self, "t_final_bounds", bounds)
        offsets = self.arrival_offsets if _given(self.arrival_offsets) else np.zeros(n)
        offsets = np.asarray(offsets, dtype=np.float64)
        if offsets.shape == ():
            offsets = np.full(n, float(offsets))
        if offsets.shape != (n,) or not np.all(np.isfinite(offsets)):
            raise ValueError(
                f"arrival_offsets must be finite with shape ({n},), got {self.arrival_offsets!r}"
            )
        if np.any(offsets != 0.0) and self.t_final is None:
            raise ValueError(
                "arrival_offsets need a fixed t_final (the time grid of the clearance "
                "conditions depends on it)"
            )
        if self.t_final is not None and np.any(self.t_final + offsets <= 0.0):
            raise ValueError(
                f"arrival_offsets must keep every t_final + offset > 0 s, got {offsets.tolist()}"
            )
        setattr_(self, "arrival_offsets", _readonly(offsets))

    def _check_geofence(self) -> None:
        if self.geofence is None:
            return
        try:
            lo, hi = (np.asarray(b, dtype=np.float64) for b in self.geofence)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"geofence must be (lo (3,), hi (3,)) or None: {exc}") from None
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(np.r_[lo, hi])):
            raise ValueError(f"geofence must be (lo (3,), hi (3,)) finite, got {self.geofence!r}")
        if np.any(lo > hi):
            raise ValueError(f"geofence must have lo <= hi, got lo={lo.tolist()} hi={hi.tolist()}")
        object.__setattr__(self, "geofence", (_readonly(lo), _readonly(hi)))

    def _check_obstacles(self) -> None:
        object.__setattr__(self, "obstacles", check_obstacles(self.obstacles))
        c = float(self.obstacle_clearance)
        if not math.isfinite(c) or c < 0.0:
            raise ValueError(f"obstacle_clearance must be finite and >= 0 m, got {c!r}")
        object.__setattr__(self, "obstacle_clearance", c)

    # ------------------------------------------------------------------ derived quantities

    @property
    def n(self) -> int:
        """Number of vehicles."""
        return len(self.names)

    @property
    def at_rest(self) -> NDArray[np.bool_]:
        """Per vehicle: True if it starts and ends at rest (hover to hover).

        Both boundary velocities are given as zero, and the boundary accelerations are zero
        or free. Such a curve flown slower, x(t / s), keeps its ends.
        """

        def zero_or_free(rows: FloatArray) -> NDArray[np.bool_]:
            return np.all(np.nan_to_num(rows, nan=0.0) == 0.0, axis=1)

        return (
            np.all(np.isfinite(self.start_velocities), axis=1)
            & np.all(np.isfinite(self.goal_velocities), axis=1)
            & zero_or_free(self.start_velocities)
            & zero_or_free(self.goal_velocities)
            & zero_or_free(self.start_accelerations)
            & zero_or_free(self.goal_accelerations)
        )

    @property
    def holds_still(self) -> NDArray[np.bool_]:
        """Per vehicle: True if it hovers in place for the whole mission.

        A vehicle whose goal is its start and that is :attr:`at_rest` at both ends is planned
        as the constant curve x_i(t) = start: it holds still, and the clearance (3) of every
        other vehicle is kept from it. This needs v_d,min = 0 (a lower speed bound cannot
        hold at rest; the pre-check says so).
        """
        return np.all(self.starts == self.goals, axis=1) & self.at_rest

    def durations(self, t_final: float) -> FloatArray:
        """t_i^* = t* + o_i, s, shape (n,)."""
        return t_final + np.asarray(self.arrival_offsets)

    def with_settings(self, **changes: Unpack[_SettingsChanges]) -> PlanningProblem:
        """A copy with some PlannerSettings fields replaced."""
        return replace(self, settings=replace(self.settings, **changes))
