r"""The mission as a function of time: positions, links, close pairs and the plotted series.

With a simulation log, positions are interpolated linearly between log samples and the
links of an instant are those of the latest log sample at or before it (the network is
sample-and-hold in the simulation). Without one, the plan is shown at nominal pace:
:math:`\gamma_i(t) = t`, :math:`x_i = x_{d,i}(t)` (held at the goal after :math:`t_i^*`),
and no links are drawn, since which links a range-limited or lossy network would have had
is only known from a simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist

from fleetsync.web.rundata import RunData

__all__ = [
    "Frame",
    "Separation",
    "below_intervals",
    "close_pairs",
    "closest_pairs_of_run",
    "commanded_speeds_and_accels",
    "extremes",
    "frame_at",
    "link_pairs",
    "log_times",
    "min_separation",
    "nearest_pairs",
    "plot_indices",
    "positions_at",
    "separation",
    "speeds_and_accels",
    "velocities_at",
]

FloatArray = NDArray[np.float64]

#: Sample rate of the nominal-pace timeline when there is no simulation log, Hz.
NOMINAL_RATE_HZ = 50.0
_MAX_NOMINAL_SAMPLES = 5000


@dataclass(frozen=True, eq=False)
class Frame:
    """The state of the fleet at one instant.

    Attributes
    ----------
    t : float
        Mission time, s.
    x : ndarray, shape (n, 3)
        Vehicle positions, m.
    x_des : ndarray, shape (n, 3)
        Reference positions x_d,i(gamma_i(t)), m.
    wxyz : ndarray, shape (n, 4)
        Attitudes (scalar-first quaternions) of the latest log sample; level without a log
        of R.
    links : ndarray, shape (p, 2), int
        Undirected communication links (i < j) at t; empty without a simulation.
    close : ndarray, shape (q, 2), int
        Pairs i < j closer than the clearance E at t (empty if E is unknown).
    """

    t: float
    x: FloatArray
    x_des: FloatArray
    wxyz: FloatArray
    links: NDArray[np.intp]
    close: NDArray[np.intp]


def log_times(run: RunData) -> FloatArray:
    """The sample times of the timeline, s: the log times, or a nominal grid."""
    if run.sim is not None:
        return run.sim.t
    duration = run.duration_s
    count = int(min(_MAX_NOMINAL_SAMPLES, np.ceil(duration * NOMINAL_RATE_HZ) + 1))
    return np.linspace(0.0, duration, max(count, 2))


def _plan_positions(run: RunData, times: FloatArray) -> FloatArray:
    return np.stack([tr.evaluate(times) for tr in run.trajectories], axis=1)


def _interpolate(t_log: FloatArray, values: FloatArray, times: FloatArray) -> FloatArray:
    """Linear interpolation along axis 0, held constant outside the log."""
    tt = np.clip(times, t_log[0], t_log[-1])
    k = np.clip(np.searchsorted(t_log, tt, side="right") - 1, 0, t_log.shape[0] - 2)
    w = (tt - t_log[k]) / (t_log[k + 1] - t_log[k])
    w = w.reshape((-1,) + (1,) * (values.ndim - 1))
    return (1.0 - w) * values[k] + w * values[k + 1]


def positions_at(run: RunData, times: ArrayLike, *, reference: bool = False) -> FloatArray:
    """Positions of every vehicle at the given times.

    Parameters
    ----------
    run : RunData
    times : array_like, shape (m,)
        Mission times, s.
    reference : bool
        Give the references x_d,i(gamma_i(t)) instead of the actual positions.

    Returns
    -------
    ndarray, shape (m, n, 3), m.
    """
    tt = np.atleast_1d(np.asarray(times, dtype=np.float64))
    if tt.ndim != 1 or not np.all(np.isfinite(tt)):
        raise ValueError(f"times must be a finite 1-D array of seconds, got shape {tt.shape}")
    if run.sim is None:
        return _plan_positions(run, tt)
    values = run.sim.x_des if reference else run.sim.x
    return _interpolate(run.sim.t, values, tt)


def link_pairs(adjacency: NDArray[np.bool_]) -> NDArray[np.intp]:
    """Undirected links i < j of an adjacency matrix (a link in either direction counts)."""
    a = np.asarray(adjacency, dtype=bool)
    sym = np.triu(a | a.T, k=1)
    return np.argwhere(sym)


def close_pairs(x: ArrayLike, clearance_m: float | None) -> NDArray[np.intp]:
    """Pairs i < j whose distance is strictly less than the clearance E.

    Parameters
    ----------
    x : array_like, shape (n, 3)
        Positions, m.
    clearance_m : float or None
        E, m; None gives no pairs.
    """
    p = np.asarray(x, dtype=np.float64)
    if clearance_m is None or p.shape[0] < 2:
        return np.empty((0, 2), dtype=np.intp)
    pairs = cKDTree(p).query_pairs(r=clearance_m, output_type="ndarray")
    if pairs.size == 0:
        return np.empty((0, 2), dtype=np.intp)
    d = np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1)
    return np.sort(pairs[d < clearance_m].astype(np.intp), axis=1)


def frame_at(run: RunData, t: float) -> Frame:
    """The fleet at mission time t (clamped to the timeline), s."""
    t = float(np.clip(t, 0.0, run.duration_s))
    x = positions_at(run, [t])[0]
    x_des = positions_at(run, [t], reference=True)[0]
    wxyz = np.tile([1.0, 0.0, 0.0, 0.0], (run.n_vehicles, 1))
    if run.sim is not None:
        k = int(np.clip(np.searchsorted(run.sim.t, t, side="right") - 1, 0, len(run.sim.t) - 1))
        links = link_pairs(run.sim.adjacency[k])
        if run.sim.wxyz is not None:
            wxyz = run.sim.wxyz[k]
    else:
        links = np.empty((0, 2), dtype=np.intp)
    return Frame(
        t=t, x=x, x_des=x_des, wxyz=wxyz, links=links, close=close_pairs(x, run.clearance_m)
    )


def min_separation(x: ArrayLike) -> FloatArray:
    r"""The smallest pairwise distance :math:`\min_{i<j} \|x_i - x_j\|` at each time.

    Parameters
    ----------
    x : array_like, shape (K, n, 3), n >= 2
        Positions, m.

    Returns
    -------
    ndarray, shape (K,), m.
    """
    p = np.asarray(x, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[1] < 2:
        raise ValueError(f"x must have shape (K, n, 3) with n >= 2, got {p.shape}")
    return np.array([pdist(frame).min() for frame in p])


def nearest_pairs(x: ArrayLike, count: int) -> list[tuple[int, int, float]]:
    """The count closest pairs (i < j, distance m) of one instant, closest first.

    Parameters
    ----------
    x : array_like, shape (n, 3)
        Positions, m.
    count : int
        How many pairs at most.
    """
    p = np.asarray(x, dtype=np.float64)
    n = p.shape[0]
    if n < 2 or count < 1:
        return []
    dist = pdist(p)  # condensed order = triu_indices order
    i, j = np.triu_indices(n, k=1)
    k = min(count, dist.size)
    best = np.argpartition(dist, k - 1)[:k] if k < dist.size else np.arange(dist.size)
    best = best[np.lexsort((best, dist[best]))]
    return [(int(i[m]), int(j[m]), float(dist[m])) for m in best]


def extremes(times: ArrayLike, values: ArrayLike, max_points: int) -> tuple[FloatArray, FloatArray]:
    """A series decimated to at most max_points points that keeps each bin's extremes.

    The samples are cut into max_points // 2 bins of consecutive samples; each bin gives two
    points, at its first sample's time and at its middle sample's time: the bin's smallest
    and largest value of each column, in the order they occur. Every peak and every dip of
    the series is therefore plotted at its exact value (moved by less than one bin in time),
    which keeping every k-th sample does not do. A short series is returned as it is.

    Parameters
    ----------
    times : array_like, shape (K,)
        Increasing sample times, s.
    values : array_like, shape (K, ...)
        The series (one or more columns); NaN where undefined.
    max_points : int
        At most this many points (>= 2).

    Returns
    -------
    (x, y)
        x of shape (M,) and y of shape (M, ...), M <= max_points.
    """
    t = np.asarray(times, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    count = t.shape[0]
    if count <= max_points:
        return t.copy(), v.copy()
    edges = np.unique(np.linspace(0, count, max(1, max_points // 2) + 1).round().astype(np.intp))
    starts, ends = edges[:-1], edges[1:]
    flat = v.reshape(count, -1)
    low = np.where(np.isnan(flat), np.inf, flat)
    high = np.where(np.isnan(flat), -np.inf, flat)
    cols = np.arange(flat.shape[1])
    out = np.empty((2 * len(starts), flat.shape[1]))
    for b, (a, e) in enumerate(zip(starts, ends, strict=True)):
        k_min = a + np.argmin(low[a:e], axis=0)
        k_max = a + np.argmax(high[a:e], axis=0)
        v_min, v_max = flat[k_min, cols], flat[k_max, cols]
        min_first = k_min <= k_max
        out[2 * b] = np.where(min_first, v_min, v_max)
        out[2 * b + 1] = np.where(min_first, v_max, v_min)
    x = np.empty(2 * len(starts))
    x[0::2], x[1::2] = t[starts], t[(starts + ends) // 2]
    return x, out.reshape((2 * len(starts), *v.shape[1:]))


def plot_indices(count: int, max_points: int) -> NDArray[np.intp]:
    """At most max_points evenly spread sample indices of 0..count-1, both ends included."""
    if count <= max_points:
        return np.arange(count)
    return np.unique(np.linspace(0, count - 1, max_points).round().astype(np.intp))


@dataclass(frozen=True, eq=False)
class Separation:
    """The closest pair of the fleet at each sample time.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Sample times, s.
    d : ndarray, shape (K,)
        min_{i<j} ||x_i - x_j||, m.
    pair : ndarray, shape (K, 2), int
        The pair (i < j) that attains it.
    """

    t: FloatArray
    d: FloatArray
    pair: NDArray[np.intp]

    @property
    def closest(self) -> tuple[float, int, int, float]:
        """The closest approach over the timeline: (t s, i, j, distance m), first if tied."""
        k = int(np.argmin(self.d))
        return float(self.t[k]), int(self.pair[k, 0]), int(self.pair[k, 1]), float(self.d[k])


def separation(run: RunData, times: ArrayLike | None = None) -> Separation:
    """The closest pair and its distance at each time (the log times by default).

    Raises
    ------
    ValueError
        The fleet has fewer than two vehicles.
    """
    if run.n_vehicles < 2:
        raise ValueError("separation needs at least two vehicles")
    tt = log_times(run) if times is None else np.asarray(times, dtype=np.float64)
    x = positions_at(run, tt)
    n = run.n_vehicles
    i, j = np.triu_indices(n, k=1)
    d = np.empty(len(tt))
    pair = np.empty((len(tt), 2), dtype=np.intp)
    for k, frame in enumerate(x):
        dist = pdist(frame)  # condensed order = triu_indices order
        m = int(np.argmin(dist))
        d[k], pair[k] = dist[m], (i[m], j[m])
    return Separation(t=tt, d=d, pair=pair)


def below_intervals(t: ArrayLike, values: ArrayLike, limit: float) -> list[tuple[float, float]]:
    """Maximal time intervals [t_a, t_b] over which samples are strictly below limit.

    An interval runs from its first to its last sample below the limit (a single sample
    gives a zero-length interval), so that every flagged sample is covered.

    Parameters
    ----------
    t : array_like, shape (K,)
        Increasing times, s.
    values : array_like, shape (K,)
    limit : float
    """
    tt, v = np.asarray(t, dtype=np.float64), np.asarray(values, dtype=np.float64)
    below = np.concatenate([[False], v < limit, [False]])
    edges = np.flatnonzero(np.diff(below.astype(np.int8)))
    return [(float(tt[a]), float(tt[b - 1])) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def commanded_speeds_and_accels(run: RunData) -> tuple[FloatArray, FloatArray] | None:
    """Commanded speed ||xdot_d,i|| (m/s) and acceleration ||xddot_d,i|| (m/s^2) at the log
    times, shape (K, n) each: what the flight verdict holds to v_max and a_max (the log's
    xdot_des, xddot_des). None without them (no log, or a log from before they were kept).
    """
    sim = run.sim
    if sim is None or sim.xdot_des is None or sim.xddot_des is None:
        return None
    return np.linalg.norm(sim.xdot_des, axis=-1), np.linalg.norm(sim.xddot_des, axis=-1)


def speeds_and_accels(run: RunData, times: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Speed ||v_i|| (m/s) and acceleration magnitude ||a_i|| (m/s^2), shape (K, n) each.

    From the simulation log: the logged velocity when there is one (else the derivative of
    the positions), differentiated once more for the acceleration. Without a log: the
    planned derivatives x_i'(t), x_i''(t) at nominal pace.
    """
    if run.sim is None:
        v = np.stack([tr.evaluate(times, derivative=1) for tr in run.trajectories], axis=1)
        a = np.stack([tr.evaluate(times, derivative=2) for tr in run.trajectories], axis=1)
        return np.linalg.norm(v, axis=-1), np.linalg.norm(a, axis=-1)
    sim = run.sim
    vel = sim.v if sim.v is not None else np.gradient(sim.x, sim.t, axis=0)
    acc = np.gradient(vel, sim.t, axis=0)
    speed = _interpolate(sim.t, np.linalg.norm(vel, axis=-1), times)
    accel = _interpolate(sim.t, np.linalg.norm(acc, axis=-1), times)
    return speed, accel


def velocities_at(run: RunData, t: float, log_velocity: FloatArray | None = None) -> FloatArray:
    """Every vehicle's velocity at mission time t, shape (n, 3), m/s: the logged v (else the
    derivative of the logged positions), interpolated; the planned x_i'(t) without a log.

    log_velocity, the velocity at every log time (K, n, 3), saves differentiating the
    positions again on every call.
    """
    t = float(np.clip(t, 0.0, run.duration_s))
    sim = run.sim
    if sim is None:
        return np.stack([tr.evaluate(np.array([t]), derivative=1)[0] for tr in run.trajectories])
    if log_velocity is None:
        log_velocity = sim.v if sim.v is not None else np.gradient(sim.x, sim.t, axis=0)
    return _interpolate(sim.t, log_velocity, np.array([t]))[0]


def closest_pairs_of_run(run: RunData, count: int) -> list[tuple[int, int, float, float]]:
    """The count pairs that come closest over the timeline, closest first: (i, j, their
    smallest distance m, when s), each pair once (at its own closest approach)."""
    n = run.n_vehicles
    if n < 2 or count < 1:
        return []
    times = log_times(run)
    i, j = np.triu_indices(n, k=1)
    best = np.full(i.size, np.inf)
    when = np.zeros(i.size)
    chunk = max(1, 2_000_000 // i.size)  # bounded memory: chunk * pairs distances at once
    for k0 in range(0, len(times), chunk):
        x = positions_at(run, times[k0 : k0 + chunk])
        d = np.stack([pdist(frame) for frame in x])  # (chunk, pairs), triu order
        k = np.argmin(d, axis=0)
        low = d[k, np.arange(i.size)]
        better = low < best
        best[better], when[better] = low[better], times[k0 + k[better]]
    order = np.lexsort((np.arange(i.size), best))[:count]
    return [(int(i[m]), int(j[m]), float(best[m]), float(when[m])) for m in order]
