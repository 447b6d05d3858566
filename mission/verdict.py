r"""The flight verdict: the flown state of a simulation held to the mission's limits.

The plan is certified on its polynomials (:mod:`fleetsync.verify`); this module checks what the
closed loop actually flew, sample by sample of the log, so that a flight that breaks E, an
obstacle, the geofence or a physical limit is reported as such even though its plan is
correct. :func:`flight_verdict` returns one :class:`Check` per key, each passing or giving
its worst case (value, vehicle(s), time), and the time intervals where a check fails:

``separation``    min over pairs of ||x_i - x_j|| (flown) >= E, the clearance of (3)
``obstacle``      min over obstacles of the signed distance of the flown x_i (the exact
                  distances of :mod:`fleetsync.geometry.obstacles`) >= ``planner.obstacle_clearance``
``geofence``      excursion max(lo - x, x - hi, 0) of the flown x_i = 0 on every axis with
                  lo < hi; an axis with lo == hi ("constant height", Section V) states where
                  the plan lies, and the flown deviation from it is the position error
``altitude``      lowest flown z >= the ground: z = 0, or the geofence floor if it is below 0
``tilt``          largest angle between the body axis b_3 = R e_3 and e_3 <= arccos(m g /
                  (4 u_max)), the tilt past which full thrust no longer holds the altitude
                  (90 deg for a vehicle without rotors)
``thrust``        commanded rotor thrusts u = B^-1 [f; M] within [u_min, u_max] (no rotor
                  saturates); not applicable to the ideal follower
``speed``         commanded speed ||xdot_d|| <= v_max of (1a), the braking after arrival
                  included, and >= v_min of (1a) while gamma_i <= t_i*
``acceleration``  commanded ||xddot_d|| = ||x'' gamma_dot^2 + x' gamma_ddot|| <= a_max of (1b),
                  arrival included
``position_error``  largest ||e_x|| = ||x_d - x|| (8); held to the path-following bound rho of
                  (14) when one is given, reported only otherwise

The verdict is ``ok`` when every check is; ``simulate`` and ``run`` exit 3 when it is not.
Commanded values come from the log's x_d(gamma(t)) derivatives, the flown ones from the
integrated state (for the ideal follower they coincide).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Literal, TypedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetsync.geometry.obstacles import Obstacle
from fleetsync.mission.numbers import shown_below

__all__ = [
    "Check",
    "FlightEnvelope",
    "FlightVerdict",
    "Interval",
    "flight_verdict",
    "verdict_summary",
]

_PAIR_CHUNK = 2_000_000  # pair-samples per block of the separation scan (bounded memory)
_TOL = 1e-9  # relative rounding allowance on every limit


def _vector(value: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    a = np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)).copy()
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class FlightEnvelope:
    """What the flown state is held to (SI units, one entry per vehicle where an array).

    Attributes
    ----------
    names : tuple of str
    clearance_m : float
        E of (3).
    v_min_mps, v_max_mps, a_max_mps2 : array (n,)
        The physical limits of (1a)-(1b).
    t_final_s : array (n,)
        Path durations t_i*, where the lower speed bound stops applying.
    tilt_max_deg : array (n,)
        Largest admissible tilt (module docstring).
    rotor_thrust_min_n, rotor_thrust_max_n : array (n,) or None
        Rotor limits; None for vehicles without rotors (ideal follower).
    obstacles : tuple of planner obstacles
    obstacle_clearance_m : float
    geofence : (lo (3,), hi (3,)) or None
    ground_z_m : float
    position_error_max_m : float or None
        rho of (14), if the user gave one.
    clearance_margin : float, "auto" or None
        planner.clearance_margin of a planned mission (m, or "auto"); None when the paths
        are given. It decides what a failed separation check advises: a mission already
        planned with "auto" is not told to use it, and given paths are not replanned.
    """

    names: tuple[str, ...]
    clearance_m: float
    v_min_mps: NDArray[np.float64]
    v_max_mps: NDArray[np.float64]
    a_max_mps2: NDArray[np.float64]
    t_final_s: NDArray[np.float64]
    tilt_max_deg: NDArray[np.float64]
    rotor_thrust_min_n: NDArray[np.float64] | None = None
    rotor_thrust_max_n: NDArray[np.float64] | None = None
    obstacles: tuple[Obstacle, ...] = ()
    obstacle_clearance_m: float = 0.0
    geofence: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    ground_z_m: float = 0.0
    position_error_max_m: float | None = None
    clearance_margin: float | Literal["auto"] | None = 0.0

    def __post_init__(self) -> None:
        n = len(self.names)
        object.__setattr__(self, "names", tuple(str(s) for s in self.names))
        for name in ("v_min_mps", "v_max_mps", "a_max_mps2", "t_final_s", "tilt_max_deg"):
            object.__setattr__(self, name, _vector(getattr(self, name), n, name))
        for name in ("rotor_thrust_min_n", "rotor_thrust_max_n"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _vector(getattr(self, name), n, name))
        if self.geofence is not None:
            lo, hi = (np.asarray(b, dtype=np.float64) for b in self.geofence)
            if lo.shape != (3,) or hi.shape != (3,) or np.any(lo > hi):
                raise ValueError("geofence must be (lo (3,), hi (3,)) with lo <= hi")
            object.__setattr__(self, "geofence", (lo, hi))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))


class CheckEntry(TypedDict):
    """One check of the ``flight_verdict`` entry of metrics.json (:meth:`Check.to_dict`)."""

    key: str
    label: str
    ok: bool
    worst: float | None
    limit: float | None
    unit: str
    vehicles: list[str]
    t_s: float | None
    message: str


class IntervalEntry(TypedDict):
    """One failing stretch of the ``flight_verdict`` entry (:meth:`Interval.to_dict`)."""

    key: str
    t_start_s: float
    t_end_s: float
    vehicles: list[str]


class FlightVerdictEntry(TypedDict):
    """The ``flight_verdict`` entry of metrics.json (:meth:`FlightVerdict.to_dict`)."""

    ok: bool
    checks: list[CheckEntry]
    intervals: list[IntervalEntry]


@dataclass(frozen=True)
class Check:
    """One check of the verdict: passed, or its worst case.

    ``worst`` and ``limit`` are in ``unit`` (None where the check does not apply or has no
    limit); ``vehicles`` and ``t_s`` locate the worst case.
    """

    key: str
    label: str
    ok: bool
    worst: float | None
    limit: float | None
    unit: str
    vehicles: tuple[str, ...]
    t_s: float | None
    message: str

    def to_dict(self) -> CheckEntry:
        return {
            "key": self.key,
            "label": self.label,
            "ok": bool(self.ok),
            "worst": self.worst,
            "limit": self.limit,
            "unit": self.unit,
            "vehicles": list(self.vehicles),
            "t_s": self.t_s,
            "message": self.message,
        }


@dataclass(frozen=True)
class Interval:
    """A stretch of consecutive samples [t_start_s, t_end_s] where check ``key`` fails."""

    key: str
    t_start_s: float
    t_end_s: float
    vehicles: tuple[str, ...]

    def to_dict(self) -> IntervalEntry:
        return {
            "key": self.key,
            "t_start_s": self.t_start_s,
            "t_end_s": self.t_end_s,
            "vehicles": list(self.vehicles),
        }


@dataclass(frozen=True)
class FlightVerdict:
    """All checks, and the intervals where any fails (for the viewer's time slider)."""

    checks: tuple[Check, ...]
    intervals: tuple[Interval, ...] = field(default=())

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    @property
    def failed(self) -> tuple[Check, ...]:
        return tuple(c for c in self.checks if not c.ok)

    def check(self, key: str) -> Check:
        return next(c for c in self.checks if c.key == key)

    def to_dict(self) -> FlightVerdictEntry:
        """The ``flight_verdict`` entry of metrics.json."""
        return {
            "ok": self.ok,
            "checks": [c.to_dict() for c in self.checks],
            "intervals": [i.to_dict() for i in self.intervals],
        }

    def summary(self) -> str:
        """What broke, where, when and what to change (the exit-3 message)."""
        return verdict_summary(self.to_dict())


def verdict_summary(verdict: FlightVerdictEntry) -> str:
    """:meth:`FlightVerdict.summary` of a verdict read back from metrics.json."""
    failed = [c for c in verdict["checks"] if not c["ok"]]
    if not failed:
        return "the flown mission keeps every limit"
    parts = [f"{c['label']}: {c['message']}" for c in failed]
    return (
        "the flown mission breaks " + ", ".join(c["key"] for c in failed) + ". " + "; ".join(parts)
    )


_SEPARATION_CAUSE = (
    "the vehicles leave their planned relative positions while law (20) brings their gammas "
    "together (smaller initial gamma offsets need less) and by their position error (initial "
    "offsets, disturbances, following gains)"
)


def _separation_advice(env: FlightEnvelope, flown_m: float) -> str:
    """What to change when the flight came closer than E, by how the plan was made."""
    if env.clearance_margin is None:
        return f"move the given paths farther apart (they are flown as given): {_SEPARATION_CAUSE}"
    if env.clearance_margin == "auto":
        margin = (
            f"this flight came {env.clearance_m - flown_m:.3g} m inside E: give a margin in "
            "metres instead, larger than that"
            if math.isfinite(flown_m)
            else "give a margin in metres instead"
        )
        return (
            "planner.clearance_margin: auto sizes the margin only when the safety chain "
            "closes (a certificate bounds what the flight loses; certificate.json's "
            f"chain_reason says why it did not); {margin}, or make the mission certifiable: "
            + _SEPARATION_CAUSE
        )
    return (
        "plan with planner.clearance_margin: auto, which adds the room the flight needs as the "
        "certificate bounds it (Remark 6), or give a larger margin in metres: " + _SEPARATION_CAUSE
    )


_ADVICE = {
    "obstacle": "raise planner.obstacle_clearance by the position error, or reduce it",
    "geofence": "enlarge the geofence or move the goals inward: a vehicle that arrives at "
    "speed brakes past its goal (set goal_velocity: [0, 0, 0] to end at rest)",
    "altitude": "raise the paths (start, goal, geofence floor) or reduce the position error",
    "tilt": "reduce following.initial_offsets (the controller pulls a displaced vehicle back "
    "hard), planning_limits.a_max, the coordination gains a, b or the initial gamma offsets "
    "and rates (coordination.initial_gamma, initial_gamma_dot), whose catch-up commands the "
    "acceleration that tilts the vehicle",
    "thrust": "reduce following.initial_offsets, planning_limits.a_max, the coordination "
    "gains or the initial gamma offsets and rates (coordination.initial_gamma, "
    "initial_gamma_dot), whose catch-up commands acceleration, or use a vehicle with more "
    "thrust (model.rotor_thrust_max_n)",
    "speed": "lower planning_limits.v_max or the coordination gains: law (20) speeds a "
    "vehicle up to catch up",
    "acceleration": "lower the coordination gains a, b or the initial gamma offsets: x' "
    "gamma_ddot adds to the planned acceleration",
    "position_error": "raise the following gains, lower the disturbances or the initial "
    "offsets, or give a larger rho",
}


def _intervals(
    key: str, t: NDArray[np.float64], bad: NDArray[np.bool_], names: Sequence[str]
) -> list[Interval]:
    """Runs of consecutive failing samples; ``bad`` is (K, n), a vehicle fails in a run if it
    fails at any of its samples."""
    any_bad = bad.any(axis=1)
    if not any_bad.any():
        return []
    edges = np.diff(np.concatenate([[0], any_bad.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    out = []
    for a, b in zip(starts, ends, strict=True):
        who = np.flatnonzero(bad[a : b + 1].any(axis=0))
        out.append(Interval(key, float(t[a]), float(t[b]), tuple(names[int(i)] for i in who)))
    return out


def _f(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _limit_check(
    key: str,
    label: str,
    unit: str,
    t: NDArray[np.float64],
    value: NDArray[np.float64],
    bad: NDArray[np.bool_],
    limit: NDArray[np.float64],
    names: Sequence[str],
    worst_is_max: bool = True,
) -> tuple[Check, list[Interval]]:
    """A per-sample, per-vehicle quantity (K, n) against a per-vehicle limit (n,).

    The worst case is the largest (or smallest) value among failing samples if any fail,
    else over all samples; NaN values count as failing.
    """
    bad = bad | ~np.isfinite(value)
    pool = np.where(bad, value, np.nan) if bad.any() else value
    filled = np.where(np.isfinite(pool), pool, -np.inf if worst_is_max else np.inf)
    k, i = np.unravel_index(
        int(np.argmax(filled) if worst_is_max else np.argmin(filled)), value.shape
    )
    worst = float(value[k, i])
    who = (names[int(i)],)
    ok = not bad.any()
    rel = "<=" if worst_is_max else ">="
    at = f"{names[int(i)]} at t = {t[k]:.2f} s"
    if ok and key == "geofence":
        message = "every vehicle inside the fence"
    elif ok:
        message = f"worst {worst:.3g} {unit} ({at}) {rel} {limit[i]:.3g} {unit}"
    else:
        message = f"{worst:.3g} {unit} ({at}), limit {limit[i]:.3g} {unit}; {_ADVICE[key]}"
    check = Check(key, label, ok, _f(worst), _f(float(limit[i])), unit, who, float(t[k]), message)
    return check, _intervals(key, t, bad, names)


def _separation(
    t: NDArray[np.float64], x: NDArray[np.float64], env: FlightEnvelope
) -> tuple[Check, list[Interval]]:
    k_count, n, _ = x.shape
    names = env.names
    if n < 2:
        return Check("separation", "separation", True, None, env.clearance_m, "m", (), None,
                     "one vehicle"), []  # fmt: skip
    iu, ju = np.triu_indices(n, 1)
    chunk = max(1, _PAIR_CHUNK // iu.size)
    limit = env.clearance_m * (1 - _TOL)
    bad = np.zeros((k_count, n), dtype=bool)
    best = (math.inf, 0, 0, 0)
    for k0 in range(0, k_count, chunk):
        block = x[k0 : k0 + chunk]
        d = np.linalg.norm(block[:, iu] - block[:, ju], axis=-1)  # (chunk, pairs)
        d = np.where(np.isfinite(d), d, -math.inf)  # a diverged vehicle counts as colliding
        close = d < limit
        kk, pp = np.nonzero(close)
        bad[k0 + kk, iu[pp]] = True
        bad[k0 + kk, ju[pp]] = True
        flat = int(np.argmin(d))
        kk0, pp0 = divmod(flat, iu.size)
        if d[kk0, pp0] < best[0]:
            best = (float(d[kk0, pp0]), k0 + kk0, int(iu[pp0]), int(ju[pp0]))
    dist, k, i, j = best
    pair = (names[i], names[j])
    ok = not bad.any()
    where = f"{pair[0]}-{pair[1]} at t = {t[k]:.2f} s"
    if ok:
        message = f"closest {dist:.3f} m ({where}) >= E = {env.clearance_m:g} m"
    else:
        shown = shown_below(dist, env.clearance_m)
        message = f"{shown} m ({where}) < E = {env.clearance_m:g} m; "
        message += _separation_advice(env, dist)
    check = Check("separation", "separation", ok, _f(dist), env.clearance_m, "m", pair,
                  float(t[k]), message)  # fmt: skip
    return check, _intervals("separation", t, bad, names)


def _obstacle_distance(x: NDArray[np.float64], env: FlightEnvelope) -> NDArray[np.float64]:
    """(K, n) distance from each flown position to the nearest obstacle (m)."""
    points = x.reshape(-1, 3)
    d = np.full(points.shape[0], np.inf)
    for ob in env.obstacles:
        d = np.minimum(d, np.asarray(ob.signed_distance(points), dtype=np.float64))
    d = np.where(np.isfinite(points).all(axis=1), d, np.nan)
    return d.reshape(x.shape[:2])


def flight_verdict(
    t: ArrayLike,
    x: ArrayLike,
    *,
    R: ArrayLike,
    xdot_des: ArrayLike,
    xddot_des: ArrayLike,
    gamma: ArrayLike,
    e_x_norm: ArrayLike,
    rotor_thrust_n: ArrayLike | None,
    envelope: FlightEnvelope,
) -> FlightVerdict:
    """The verdict on one flown simulation (the arrays of sim.npz, module docstring).

    Parameters
    ----------
    t : array_like (K,)
        Sample times (s).
    x : array_like (K, n, 3)
        Flown positions (m).
    R : array_like (K, n, 3, 3)
        Flown attitudes.
    xdot_des, xddot_des : array_like (K, n, 3)
        Commanded velocity (m/s) and acceleration (m/s^2), (13).
    gamma : array_like (K, n)
        Virtual times (s): gamma_i <= t_i* is "on the path".
    e_x_norm : array_like (K, n)
        ||x_d - x|| (m).
    rotor_thrust_n : array_like (K, n, 4) or None
        Commanded rotor thrusts (N); None for the ideal follower.
    envelope : FlightEnvelope

    Returns
    -------
    FlightVerdict
    """
    tt = np.asarray(t, dtype=np.float64)
    xx = np.asarray(x, dtype=np.float64)
    k, n = tt.shape[0], len(envelope.names)
    if xx.shape != (k, n, 3):
        raise ValueError(f"x must have shape ({k}, {n}, 3), got {xx.shape}")
    env = envelope
    names = env.names
    checks: list[Check] = []
    intervals: list[Interval] = []

    def add(result: tuple[Check, list[Interval]]) -> None:
        checks.append(result[0])
        intervals.extend(result[1])

    add(_separation(tt, xx, env))

    if env.obstacles:
        dist = _obstacle_distance(xx, env)
        lim = np.full(n, env.obstacle_clearance_m)
        add(_limit_check("obstacle", "obstacle clearance", "m", tt, dist,
                         dist < lim * (1 - _TOL), lim, names, worst_is_max=False))  # fmt: skip
    else:
        checks.append(Check("obstacle", "obstacle clearance", True, None,
                            env.obstacle_clearance_m, "m", (), None, "no obstacles"))  # fmt: skip

    if env.geofence is not None:
        lo, hi = env.geofence
        free = hi > lo
        over = np.maximum(lo - xx, xx - hi)[..., free]
        excursion = np.maximum(over.max(axis=-1), 0.0) if free.any() else np.zeros((k, n))
        excursion = np.where(np.isfinite(xx).all(axis=-1), excursion, np.nan)
        scale = _TOL * max(1.0, float(np.abs(np.concatenate([lo, hi])).max()))
        add(_limit_check("geofence", "geofence excursion", "m", tt, excursion,
                         excursion > scale, np.zeros(n), names))  # fmt: skip
    else:
        checks.append(Check("geofence", "geofence excursion", True, None, None, "m", (), None,
                            "no geofence"))  # fmt: skip

    z = xx[..., 2]
    ground = np.full(n, env.ground_z_m)
    add(_limit_check("altitude", "lowest altitude", "m", tt, z, z < ground, ground, names,
                     worst_is_max=False))  # fmt: skip

    rr = np.asarray(R, dtype=np.float64)
    tilt = np.degrees(np.arccos(np.clip(rr[..., 2, 2], -1.0, 1.0)))
    add(_limit_check("tilt", "largest tilt", "deg", tt, tilt, tilt > env.tilt_max_deg,
                     env.tilt_max_deg, names))  # fmt: skip

    if rotor_thrust_n is None or env.rotor_thrust_max_n is None:
        checks.append(Check("thrust", "rotor saturation", True, None, None, "N", (), None,
                            "not applicable: no rotors (ideal follower)"))  # fmt: skip
    else:
        u = np.asarray(rotor_thrust_n, dtype=np.float64)
        u_hi = env.rotor_thrust_max_n
        u_lo = env.rotor_thrust_min_n if env.rotor_thrust_min_n is not None else np.zeros(n)
        peak, low = u.max(axis=-1), u.min(axis=-1)
        above = peak > u_hi * (1 + _TOL)
        below = low < u_lo - _TOL * u_hi
        if below.any() and not above.any():
            # a rotor asked for less than it can give (the controller wants a moment that
            # only a negative thrust would make): report the lowest rotor, not the highest
            add(_limit_check("thrust", "rotor saturation", "N", tt, low, below, u_lo, names,
                             worst_is_max=False))  # fmt: skip
        else:
            add(_limit_check("thrust", "rotor saturation", "N", tt, peak, above | below, u_hi,
                             names))  # fmt: skip

    gg = np.asarray(gamma, dtype=np.float64)
    speed = np.linalg.norm(np.asarray(xdot_des, dtype=np.float64), axis=-1)
    slow = (gg <= env.t_final_s) & (speed < env.v_min_mps * (1 - _TOL))
    add(_limit_check("speed", "commanded speed", "m/s", tt, speed,
                     (speed > env.v_max_mps * (1 + _TOL)) | slow, env.v_max_mps, names))  # fmt: skip

    accel = np.linalg.norm(np.asarray(xddot_des, dtype=np.float64), axis=-1)
    add(_limit_check("acceleration", "commanded acceleration", "m/s^2", tt, accel,
                     accel > env.a_max_mps2 * (1 + _TOL), env.a_max_mps2, names))  # fmt: skip

    ex = np.asarray(e_x_norm, dtype=np.float64)
    if env.position_error_max_m is None:
        kk, ii = (
            np.unravel_index(int(np.nanargmax(ex)), ex.shape) if np.isfinite(ex).any() else (0, 0)
        )
        worst = float(ex[kk, ii])
        checks.append(Check("position_error", "position error", True, _f(worst), None, "m",
                            (names[int(ii)],), float(tt[kk]),
                            f"largest {worst:.3g} m ({names[int(ii)]} at t = {tt[kk]:.2f} s); "
                            "no bound rho given"))  # fmt: skip
    else:
        # rho bounds the stacked fleet error ||(e_x,1, ..., e_x,n)|| (mission/safety.py), so
        # that is what is held to it; the vehicle named is the largest contributor
        fleet = np.sqrt(np.sum(ex * ex, axis=1, keepdims=True))
        lim = np.full(n, env.position_error_max_m)
        share = np.where(ex == ex.max(axis=1, keepdims=True), fleet, 0.0)
        add(_limit_check("position_error", "fleet position error", "m", tt, share,
                         share > lim * (1 + _TOL), lim, names))  # fmt: skip
    intervals.sort(key=lambda iv: (iv.t_start_s, iv.key))
    checks = [_after_arrival(c, tt, gg, env) for c in checks]
    return FlightVerdict(tuple(checks), tuple(intervals))


# where a failure after the path's end is the braking's, not the path-following's
_BRAKING_KEYS = ("separation", "obstacle", "geofence", "altitude")


def _after_arrival(
    check: Check, t: NDArray[np.float64], gamma: NDArray[np.float64], env: FlightEnvelope
) -> Check:
    """A failed check whose worst case comes after every vehicle in it passed its path's end.

    There the reference is no longer the certified plan but the stop after arrival
    (:mod:`fleetsync.mission.braking`: a vehicle that arrives at speed brakes past its goal along its
    arrival direction), so the advice is about the goal, not about the flight's errors.
    """
    if check.ok or check.key not in _BRAKING_KEYS or check.t_s is None or not check.vehicles:
        return check
    k = int(np.argmin(np.abs(t - check.t_s)))
    index = {name: i for i, name in enumerate(env.names)}
    who = [index[name] for name in check.vehicles if name in index]
    if not who or not all(gamma[k, i] > env.t_final_s[i] for i in who):
        return check
    arrivals = ", ".join(f"{env.names[i]} at t* = {env.t_final_s[i]:.3g} s" for i in who)
    head = check.message.split("; ")[0]
    advice = (
        f"this is after the arrival ({arrivals}), while the vehicle brakes past its goal along "
        "its arrival direction: end at rest there (goal_velocity: [0, 0, 0]), or leave room "
        "beyond the goal (move it, or the obstacle, the ground or the geofence)"
    )
    return replace(check, message=f"{head}; {advice}")
