r"""Metrics of a closed-loop run, from the simulation arrays, as one flat JSON-ready dict.

:func:`simulation_metrics` returns these keys (SI units; per-vehicle values are lists in the
order of ``names``; ``None`` where a quantity does not exist):

Coordination (law (20), Section III-A)
    ``initial_gamma_spread_s``    max_ij |e_i - e_j| at the first sample, e = gamma - o (s)
    ``peak_gamma_spread_s``       the largest spread of the run (s); the initial one unless
                                  an offset switch or a disturbance later pulls the fleet apart
    ``coordination_threshold_s``  the coordination band: 1 % of the peak spread, but at least
                                  0.01 E / max v_max (s), the time disagreement that moves no
                                  vehicle by more than 1 % of the clearance E along its path
                                  (a smaller one is rounding as far as the mission is
                                  concerned, whatever its relative size)
    ``coordination_time_s``       first sample time after which the spread stays below the
                                  threshold to the end of the run; None if it never does;
                                  the first sample's time (0 s) for a fleet that is already
                                  coordinated
    ``coordinated``               whether that happened
    ``already_coordinated``       the spread is inside the band at every sample: the fleet
                                  never needed coordinating (coordination time 0 s)
    ``offset_switch_times_s``     times at which the desired offsets o(t) change
    ``settling_times_s``          per switch, how long the spread takes to stay below 1 % of
                                  its peak after that switch (until the next one); None for a
                                  switch the fleet does not settle from (Fig. 10b)
    ``max_gamma_spread_final``    the spread at the last sample (s)
    ``max_x_tc_norm``, ``final_x_tc_norm``
                                  ||x_TC|| = ||[xi; z]||, xi = Q (gamma - o) (18),
                                  z = gamma_dot - 1 (19) (Fig. 8, Theorem 1)
    ``gamma_dot_min``, ``gamma_dot_max``, ``gamma_ddot_abs_max``
                                  range of the coordination rates, for limits (6)-(7)
Arrival
    ``t_final_nominal_s``         each path's duration t_i* (s)
    ``arrival_times_s``           first time gamma_i reaches t_i* (linear interpolation
                                  between samples); None for a vehicle that never arrives
    ``arrival_spread_s``          max - min of the arrival times; None unless all arrived
    ``arrival_schedule_error_s``  max - min of (arrival_i - t_i*): 0 when every vehicle is
                                  late or early by the same amount; None unless all arrived
    ``arrival_speed_mps``         commanded speed at the last sample before arrival, per
                                  vehicle (None if it never arrives). The reference then
                                  brakes to rest with continuous acceleration
                                  (:mod:`fleetsync.mission.braking`); the peaks below include the braking
Separation (Fig. 9, (26))
    ``min_separation_m``, ``min_separation_time_s``, ``min_separation_pair``
                                  least ||x_i - x_j|| over samples and pairs of the flown
                                  positions, when, and the two names; None for one vehicle
    ``min_separation_desired_m``, ``min_separation_desired_time_s``
                                  the same for the references x_d(gamma(t))
    ``clearance_m``, ``separation_ok``   E, and min_separation_m >= E (False if any flown
                                         position is NaN; True for a single vehicle)
Commanded motion (13): xdot_d = x'(gamma) gamma_dot, xddot_d = x'' gamma_dot^2 + x' gamma_ddot
    ``peak_commanded_speed_mps``, ``peak_commanded_accel_mps2``   per vehicle
    ``v_max_mps``, ``a_max_mps2``                                 the limits, per vehicle
    ``speed_ratio``, ``accel_ratio``                              peak / limit, per vehicle
    ``speed_limit_ok``, ``accel_limit_ok``                        every ratio <= 1
    ``speed_limit_violations``, ``accel_limit_violations``        names over the limit (or NaN)
    ``commanded_from_finite_differences``
                                  True if xdot_d / xddot_d were not given and were estimated
                                  from x_des by second-order finite differences in t
Run
    ``names``, ``n_vehicles``, ``n_samples``, ``t_start_s``, ``t_end_s``
    ``all_finite``                gamma, gamma_dot and x are finite at every sample
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import SupportsFloat

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetsync.coordination.graphs import q_matrix

__all__ = [
    "FleetLimits",
    "RunSamples",
    "coordination_time",
    "gamma_spread",
    "settling_times",
    "simulation_metrics",
    "x_tc_norm",
]

_COORDINATED_FRACTION = 0.01
_ABS_THRESHOLD_S = 1e-9
_CLEARANCE_FRACTION = 0.01  # the band's floor: 1 % of E at the fastest vehicle's v_max
_PAIR_CHUNK = 2_000_000  # pair-samples per chunk of the separation scan (bounded memory)


def _f(x: SupportsFloat | None) -> float | None:
    """A JSON-safe float (None for NaN/inf or None)."""
    if x is None:
        return None
    v = float(x)
    return v if np.isfinite(v) else None


def _as_2d(name: str, a: ArrayLike, k: int, n: int | None = None) -> NDArray[np.float64]:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[0] != k or (n is not None and arr.shape[1] != n):
        want = f"({k}, {'n' if n is None else n})"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    return arr


def _as_3d(name: str, a: ArrayLike, k: int, n: int) -> NDArray[np.float64]:
    arr = np.asarray(a, dtype=np.float64)
    if arr.shape != (k, n, 3):
        raise ValueError(f"{name} must have shape ({k}, {n}, 3), got {arr.shape}")
    return arr


def _as_per_vehicle(name: str, a: ArrayLike, n: int, positive: bool) -> NDArray[np.float64]:
    arr = np.asarray(a, dtype=np.float64)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), one value per vehicle, got {arr.shape}")
    if positive and not np.all(arr > 0):
        raise ValueError(f"{name} must be > 0 for every vehicle, got {arr.tolist()}")
    return arr


def gamma_spread(gamma: ArrayLike, offsets: ArrayLike | None = None) -> NDArray[np.float64]:
    """max_ij |(gamma_i - o_i) - (gamma_j - o_j)| per sample, shape (K,) (s)."""
    g = np.asarray(gamma, dtype=np.float64)
    if g.ndim != 2:
        raise ValueError(f"gamma must have shape (K, n), got {g.shape}")
    e = g if offsets is None else g - _as_2d("offsets", offsets, g.shape[0], g.shape[1])
    return np.ptp(e, axis=1)


def coordination_time(
    t: ArrayLike,
    spread: ArrayLike,
    fraction: float = _COORDINATED_FRACTION,
    floor_s: float = _ABS_THRESHOLD_S,
) -> tuple[float | None, float]:
    """First sample time after which spread stays below max(fraction * max(spread), floor_s).

    The reference is the largest spread of the run: the initial one for a fleet that starts
    apart (Section V), and the disagreement an offset switch or a disturbance causes for a
    fleet that starts coordinated (the flight test, Fig. 10). ``floor_s`` is the band below
    which a spread does not matter (the metrics pass 0.01 E / v_max, module docstring); a
    fleet inside it at every sample gives t[0]. Returns (time or None if the last sample is not
    below, threshold); the threshold is at least 1e-9 s.
    """
    tt = np.asarray(t, dtype=np.float64)
    s = np.asarray(spread, dtype=np.float64)
    if s.shape != tt.shape or s.ndim != 1 or s.size < 1:
        raise ValueError(f"t and spread must be 1-D of equal length, got {tt.shape}, {s.shape}")
    if not 0 < fraction < 1:
        raise ValueError(f"fraction must be in (0, 1), got {fraction}")
    peak = float(np.nanmax(s)) if np.any(np.isfinite(s)) else 0.0
    # below 1 ns is rounding, not disagreement
    threshold = max(fraction * peak, floor_s, _ABS_THRESHOLD_S)
    below = s < threshold  # NaN (a diverged run) counts as not below
    if not below[-1]:
        return None, float(threshold)
    above = np.flatnonzero(~below)
    k = int(above[-1]) + 1 if above.size else 0
    return float(tt[k]), float(threshold)


def settling_times(
    t: ArrayLike, spread: ArrayLike, offsets: ArrayLike | None, floor_s: float = _ABS_THRESHOLD_S
) -> tuple[list[float], list[float | None]]:
    """Switch times of the desired offsets, and how long the fleet takes to settle after each.

    Between one switch and the next, the settling time is :func:`coordination_time` of that
    stretch of the spread, counted from the switch; None if the fleet is not settled when the
    next switch (or the end of the run) comes.
    """
    tt = np.asarray(t, dtype=np.float64)
    s = np.asarray(spread, dtype=np.float64)
    if offsets is None:
        return [], []
    o = np.asarray(offsets, dtype=np.float64)
    starts = np.flatnonzero(np.any(o[1:] != o[:-1], axis=1)) + 1
    if starts.size == 0:
        return [], []
    ends = np.append(starts[1:], tt.size)
    times, settle = [], []
    for a, b in zip(starts, ends, strict=True):
        done, _ = coordination_time(tt[a:b], s[a:b], floor_s=floor_s)
        times.append(float(tt[a]))
        settle.append(None if done is None else float(done - tt[a]))
    return times, settle


def x_tc_norm(
    gamma: ArrayLike, gamma_dot: ArrayLike, offsets: ArrayLike | None = None
) -> NDArray[np.float64]:
    r"""||x_TC|| = ||[xi; z]|| per sample, xi = Q (gamma - o) (18), z = gamma_dot - 1 (19).

    Parameters
    ----------
    gamma, gamma_dot : array_like, shape (K, n)
    offsets : array_like, shape (K, n), optional
        Desired offsets o(t_k) (s); zeros if omitted.

    Returns
    -------
    ndarray, shape (K,)
    """
    g = np.asarray(gamma, dtype=np.float64)
    if g.ndim != 2:
        raise ValueError(f"gamma must have shape (K, n), got {g.shape}")
    k, n = g.shape
    gd = _as_2d("gamma_dot", gamma_dot, k, n)
    e = g if offsets is None else g - _as_2d("offsets", offsets, k, n)
    z2 = np.sum((gd - 1.0) ** 2, axis=1)
    if n < 2:
        return np.sqrt(z2)
    xi = e @ q_matrix(n).T
    return np.sqrt(np.sum(xi**2, axis=1) + z2)


def _arrival_times(
    t: NDArray[np.float64], gamma: NDArray[np.float64], t_final: NDArray[np.float64]
) -> list[float | None]:
    out: list[float | None] = []
    for i in range(gamma.shape[1]):
        g = gamma[:, i]
        hit = np.flatnonzero(g >= t_final[i])
        if hit.size == 0:
            out.append(None)
            continue
        k = int(hit[0])
        if k == 0:
            out.append(float(t[0]))
            continue
        # gamma is smooth (C^1): interpolate between the samples around the crossing
        frac = (t_final[i] - g[k - 1]) / (g[k] - g[k - 1])
        out.append(float(t[k - 1] + frac * (t[k] - t[k - 1])))
    return out


def _min_separation(x: NDArray[np.float64]) -> tuple[float, int, int, int] | None:
    """(distance, sample, i, j) of the closest pair over all samples; None for n < 2."""
    k_count, n, _ = x.shape
    if n < 2:
        return None
    iu, ju = np.triu_indices(n, 1)
    chunk = max(1, _PAIR_CHUNK // iu.size)
    best: tuple[float, int, int, int] | None = None
    for k0 in range(0, k_count, chunk):
        block = x[k0 : k0 + chunk]
        d = np.linalg.norm(block[:, iu] - block[:, ju], axis=-1)  # (chunk, pairs)
        if np.all(np.isnan(d)):
            continue
        flat = int(np.nanargmin(d))
        kk, pp = divmod(flat, iu.size)
        if best is None or d[kk, pp] < best[0]:
            best = (float(d[kk, pp]), k0 + kk, int(iu[pp]), int(ju[pp]))
    return best


def _peaks(
    v: NDArray[np.float64], limit: NDArray[np.float64], names: Sequence[str]
) -> tuple[list[float | None], list[float | None], bool, list[str]]:
    """Per-vehicle peak norm, peak / limit, all within the limit, names over it (NaN: over)."""
    norms = np.linalg.norm(v, axis=-1)
    peak = np.where(np.all(np.isfinite(norms), axis=0), norms.max(axis=0), np.nan)
    ratio = peak / limit
    over = [names[int(i)] for i in np.flatnonzero(~(ratio <= 1.0))]
    return [_f(p) for p in peak], [_f(r) for r in ratio], not over, over


@dataclass(frozen=True)
class RunSamples:
    """The sampled arrays of one closed-loop run that :func:`simulation_metrics` reads.

    Attributes
    ----------
    t : array_like, shape (K,)
        Sample times (s), strictly increasing.
    gamma, gamma_dot, gamma_ddot : array_like, shape (K, n)
        Virtual times (s), their rates (-) and the coordination input (1/s).
    x, x_des : array_like, shape (K, n, 3)
        Flown and desired positions (m).
    xdot_d, xddot_d : array_like, shape (K, n, 3), or None
        Commanded velocity (m/s) and acceleration (m/s^2); None: estimated from x_des.
    offsets : array_like, shape (K, n), or None
        Desired offsets o(t_k) (s); None: zeros.
    """

    t: ArrayLike
    gamma: ArrayLike
    gamma_dot: ArrayLike
    gamma_ddot: ArrayLike
    x: ArrayLike
    x_des: ArrayLike
    xdot_d: ArrayLike | None = None
    xddot_d: ArrayLike | None = None
    offsets: ArrayLike | None = None


@dataclass(frozen=True)
class FleetLimits:
    """What the metrics of a run hold it to: the fleet's names, clearance, limits, durations.

    Attributes
    ----------
    names : sequence of str, length n
        Vehicle names.
    clearance_m : float
        Required separation E (m), >= 0.
    v_max, a_max : array_like, shape (n,)
        Vehicle limits v_i,max (m/s), a_i,max (m/s^2) of (13), > 0.
    t_final_nominal : array_like, shape (n,)
        Path durations t_i* (s), > 0.
    """

    names: Sequence[str]
    clearance_m: float
    v_max: ArrayLike
    a_max: ArrayLike
    t_final_nominal: ArrayLike


@dataclass(frozen=True)
class _Checked:
    """The validated arrays of a run and its limits, with the commanded motion."""

    t: NDArray[np.float64]
    gamma: NDArray[np.float64]
    gamma_dot: NDArray[np.float64]
    gamma_ddot: NDArray[np.float64]
    x: NDArray[np.float64]
    x_des: NDArray[np.float64]
    vel: NDArray[np.float64]
    acc: NDArray[np.float64]
    offsets: NDArray[np.float64] | None
    names: list[str]
    clearance_m: float
    v_max: NDArray[np.float64]
    a_max: NDArray[np.float64]
    t_final: NDArray[np.float64]
    finite_diff: bool  # vel and acc estimated from x_des


def _checked(run: RunSamples, fleet: FleetLimits) -> _Checked:
    """Validate a run and its limits (ValueError naming the argument), in argument order."""
    tt = np.asarray(run.t, dtype=np.float64)
    if tt.ndim != 1 or tt.size < 1:
        raise ValueError(f"t must be 1-D with at least one sample, got shape {tt.shape}")
    if not np.all(np.isfinite(tt)) or np.any(np.diff(tt) <= 0):
        raise ValueError("t must be finite and strictly increasing")
    k = tt.size
    g = _as_2d("gamma", run.gamma, k)
    n = g.shape[1]
    if n < 1:
        raise ValueError("gamma must have at least one vehicle (column)")
    gd = _as_2d("gamma_dot", run.gamma_dot, k, n)
    gdd = _as_2d("gamma_ddot", run.gamma_ddot, k, n)
    xx = _as_3d("x", run.x, k, n)
    xd = _as_3d("x_des", run.x_des, k, n)
    names = [str(s) for s in fleet.names]
    if len(names) != n:
        raise ValueError(f"names must have {n} entries (one per vehicle), got {len(names)}")
    clearance_m = fleet.clearance_m
    if not (np.isfinite(clearance_m) and clearance_m >= 0):
        raise ValueError(f"clearance_m must be finite and >= 0 (m), got {clearance_m}")
    vmax = _as_per_vehicle("v_max", fleet.v_max, n, positive=True)
    amax = _as_per_vehicle("a_max", fleet.a_max, n, positive=True)
    tfin = _as_per_vehicle("t_final_nominal", fleet.t_final_nominal, n, positive=True)
    off = None if run.offsets is None else _as_2d("offsets", run.offsets, k, n)

    finite_diff = run.xdot_d is None or run.xddot_d is None
    if finite_diff and k < 3:
        raise ValueError("xdot_d and xddot_d must be given when there are fewer than 3 samples")
    vel = (
        np.gradient(xd, tt, axis=0, edge_order=2)
        if run.xdot_d is None
        else _as_3d("xdot_d", run.xdot_d, k, n)
    )
    acc = (
        np.gradient(vel, tt, axis=0, edge_order=2)
        if run.xddot_d is None
        else _as_3d("xddot_d", run.xddot_d, k, n)
    )
    return _Checked(
        t=tt,
        gamma=g,
        gamma_dot=gd,
        gamma_ddot=gdd,
        x=xx,
        x_des=xd,
        vel=vel,
        acc=acc,
        offsets=off,
        names=names,
        clearance_m=clearance_m,
        v_max=vmax,
        a_max=amax,
        t_final=tfin,
        finite_diff=finite_diff,
    )


def simulation_metrics(run: RunSamples, fleet: FleetLimits) -> dict[str, object]:
    """Metrics of one closed-loop run (the keys are listed in the module docstring).

    Parameters
    ----------
    run : RunSamples
        The run's sampled arrays (times, coordination states, positions, commanded motion).
    fleet : FleetLimits
        Names, clearance E, limits and path durations the run is held to.

    Returns
    -------
    dict
        Flat, JSON-serialisable (floats, ints, bools, lists, None; no NaN).

    Raises
    ------
    ValueError
        An array of the wrong shape or a value out of range, named.
    """
    c = _checked(run, fleet)
    finite = bool(
        np.all(np.isfinite(c.gamma))
        and np.all(np.isfinite(c.gamma_dot))
        and np.all(np.isfinite(c.x))
    )
    return {
        "names": c.names,
        "n_vehicles": c.gamma.shape[1],
        "n_samples": c.t.size,
        "t_start_s": float(c.t[0]),
        "t_end_s": float(c.t[-1]),
        "all_finite": finite,
        **_coordination_metrics(c),
        **_arrival_metrics(c),
        **_separation_metrics(c, finite),
        **_motion_metrics(c),
    }


def _coordination_metrics(c: _Checked) -> dict[str, object]:
    """The coordination keys of :func:`simulation_metrics` (module docstring)."""
    tt, g, gd, off = c.t, c.gamma, c.gamma_dot, c.offsets
    spread = gamma_spread(g, off)
    band_floor = _CLEARANCE_FRACTION * float(c.clearance_m) / float(c.v_max.max())
    t_coord, threshold = coordination_time(tt, spread, floor_s=band_floor)
    switch_times, settle = settling_times(tt, spread, off, floor_s=band_floor)
    xtc = x_tc_norm(g, gd, off)
    return {
        "initial_gamma_spread_s": _f(spread[0]),
        "peak_gamma_spread_s": _f(np.nanmax(spread)) if np.any(np.isfinite(spread)) else None,
        "coordination_threshold_s": _f(threshold),
        "coordination_time_s": t_coord,
        "coordinated": t_coord is not None,
        "already_coordinated": bool(np.all(spread < threshold)),
        "offset_switch_times_s": switch_times,
        "settling_times_s": settle,
        "max_gamma_spread_final": _f(spread[-1]),
        "max_x_tc_norm": _f(np.nanmax(xtc)) if np.any(np.isfinite(xtc)) else None,
        "final_x_tc_norm": _f(xtc[-1]),
        "gamma_dot_min": _f(np.nanmin(gd)),
        "gamma_dot_max": _f(np.nanmax(gd)),
        "gamma_ddot_abs_max": _f(np.nanmax(np.abs(c.gamma_ddot))),
    }


def _arrival_metrics(c: _Checked) -> dict[str, object]:
    """The arrival keys of :func:`simulation_metrics` (module docstring)."""
    g, tfin = c.gamma, c.t_final
    arrivals = _arrival_times(c.t, g, tfin)
    speed = np.linalg.norm(c.vel, axis=2)
    arrival_speed = []
    for i in range(g.shape[1]):
        hit = np.flatnonzero(g[:, i] >= tfin[i])
        arrival_speed.append(None if hit.size == 0 else _f(speed[max(int(hit[0]) - 1, 0), i]))
    all_arrived = all(a is not None for a in arrivals)
    arr = np.array([a if a is not None else np.nan for a in arrivals])
    return {
        "t_final_nominal_s": [float(v) for v in tfin],
        "arrival_times_s": arrivals,
        "arrival_spread_s": _f(np.ptp(arr)) if all_arrived else None,
        "arrival_schedule_error_s": _f(np.ptp(arr - tfin)) if all_arrived else None,
        "arrival_speed_mps": arrival_speed,
    }


def _separation_metrics(c: _Checked, finite: bool) -> dict[str, object]:
    """The separation keys of :func:`simulation_metrics`; ``finite``: the run has no NaN."""
    tt, names, clearance_m = c.t, c.names, c.clearance_m
    sep = _min_separation(c.x)
    sep_des = _min_separation(c.x_des)
    # a diverged run (NaN) never counts as separated: the NaN samples could hide a collision
    if c.gamma.shape[1] < 2:
        separation_ok = True
    else:
        separation_ok = finite and sep is not None and sep[0] >= clearance_m
    return {
        "min_separation_m": None if sep is None else _f(sep[0]),
        "min_separation_time_s": None if sep is None else float(tt[sep[1]]),
        "min_separation_pair": None if sep is None else [names[sep[2]], names[sep[3]]],
        "min_separation_desired_m": None if sep_des is None else _f(sep_des[0]),
        "min_separation_desired_time_s": None if sep_des is None else float(tt[sep_des[1]]),
        "clearance_m": float(clearance_m),
        "separation_ok": bool(separation_ok),
    }


def _motion_metrics(c: _Checked) -> dict[str, object]:
    """The commanded-motion keys of :func:`simulation_metrics` (module docstring)."""
    speed_peak, speed_ratio, speed_ok, speed_over = _peaks(c.vel, c.v_max, c.names)
    accel_peak, accel_ratio, accel_ok, accel_over = _peaks(c.acc, c.a_max, c.names)
    return {
        "peak_commanded_speed_mps": speed_peak,
        "peak_commanded_accel_mps2": accel_peak,
        "v_max_mps": [float(v) for v in c.v_max],
        "a_max_mps2": [float(v) for v in c.a_max],
        "speed_ratio": speed_ratio,
        "accel_ratio": accel_ratio,
        "speed_limit_ok": speed_ok,
        "accel_limit_ok": accel_ok,
        "speed_limit_violations": speed_over,
        "accel_limit_violations": accel_over,
        "commanded_from_finite_differences": bool(c.finite_diff),
    }
