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

from web.rundata import RunData

__all__ = [
    "Frame",
    "close_pairs",
    "frame_at",
    "link_pairs",
    "log_times",
    "min_separation",
    "plot_indices",
    "positions_at",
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


def plot_indices(count: int, max_points: int) -> NDArray[np.intp]:
    """At most max_points evenly spread sample indices of 0..count-1, both ends included."""
    if count <= max_points:
        return np.arange(count)
    return np.unique(np.linspace(0, count - 1, max_points).round().astype(np.intp))
