r"""Quality of service of the network: the PE-like condition (17) and its estimate of Fig. 5.

Assumption 3 (17) asks for T > 0 and mu in (0, 1] with

.. math::
    \frac{1}{nT} \int_t^{t+T} \bar L(\tau)\, d\tau \ \ge\ \mu I_{n-1} \quad \forall t \ge 0,
    \qquad \bar L = Q L Q^T .

:func:`mu_exact` gives the largest such mu for a piecewise-constant L(t), exactly;
:func:`mu_hat` is the running estimate of Fig. 5 from a recorded adjacency history,

.. math::
    \hat\mu(t) = \lambda_{\min}\Big(\frac{1}{nT} \int_{t-T}^{t} \bar L(\tau)\, d\tau\Big),
    \quad t \ge T .

For a directed network (L not symmetric) only the symmetric part of the window integral enters
a quadratic form, so lambda_min is taken of that part.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetsync.coordination.graphs import laplacian, q_matrix, switch_indices

__all__ = ["QoS", "mu_exact", "mu_hat", "window_lambda_min"]

Extension = Literal["hold", "none", "periodic"]

# a window start within this many seconds of the first sample counts as starting on it
_SLACK_S = 1e-9


@dataclass(frozen=True)
class QoS:
    """Quality of service (17) of a network.

    Attributes
    ----------
    mu : float
        The largest mu with (1/(nT)) int_t^{t+T} Lbar >= mu I for every window start t
        (dimensionless, in [0, 1] for 0/1 links).
    t_at : float
        A window start t (s) where the infimum is attained.
    window_s : float
        The window length T (s).
    """

    mu: float
    t_at: float
    window_s: float

    def to_dict(self) -> dict[str, float]:
        """Flat keys: qos_mu (-), qos_t_at_s (s), qos_window_s (s)."""
        return {"qos_mu": self.mu, "qos_t_at_s": self.t_at, "qos_window_s": self.window_s}


def _check_window(window_s: float) -> float:
    if not (np.isfinite(window_s) and window_s > 0):
        raise ValueError(f"window_s must be finite and > 0 (s), got {window_s}")
    return float(window_s)


def _check_times(times: ArrayLike, name: str, min_size: int) -> NDArray[np.float64]:
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1 or t.size < min_size:
        raise ValueError(
            f"{name} must be 1-D with at least {min_size} entries, got shape {t.shape}"
        )
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError(f"{name} must be finite and strictly increasing")
    return t


class _PiecewiseIntegral:
    """F(t) = int_{t_0}^t L for L = laps[s] on [times[s], times[s+1]) (last one held after)."""

    def __init__(self, times: NDArray[np.float64], laps: NDArray[np.float64]) -> None:
        self.times = times
        self.laps = laps
        dt = np.diff(times)
        cum = np.cumsum(laps * dt[:, None, None], axis=0)
        self.cum = np.concatenate([np.zeros((1, *laps.shape[1:])), cum])  # (S+1, n, n)

    def __call__(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        s = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.laps) - 1)
        return self.cum[s] + self.laps[s] * (t - self.times[s])[:, None, None]


def window_lambda_min(window_integrals: ArrayLike, window_s: float) -> NDArray[np.float64]:
    """lambda_min((1/(nT)) Q W Q^T) for window integrals W = int L of shape (..., n, n).

    Uses the symmetric part of Q W Q^T (the quadratic form of (17)).
    """
    w = np.asarray(window_integrals, dtype=np.float64)
    n = w.shape[-1]
    q = q_matrix(n)
    lbar = q @ w @ q.T
    lbar = 0.5 * (lbar + np.swapaxes(lbar, -1, -2))
    return np.linalg.eigvalsh(lbar / (n * window_s))[..., 0]


#: windows whose integrals are formed at once by :func:`mu_hat` (bounds its memory)
_WINDOW_CHUNK = 64


def mu_hat(times: ArrayLike, adjacency_history: ArrayLike, window_s: float) -> NDArray[np.float64]:
    r"""The running QoS estimate of Fig. 5 from a recorded adjacency history.

    .. math::
        \hat\mu(t_k) = \lambda_{\min}\Big(\frac{1}{nT}\int_{t_k - T}^{t_k} Q L(\tau) Q^T d\tau\Big)

    The integral is exact for the sample-and-hold network of a fixed-step simulation: the
    adjacency recorded at t_j holds on [t_j, t_{j+1}) (the last sample is not integrated).

    Consecutive equal samples are one piece of the integrand, and a window inside one piece
    s has :math:`\hat\mu = \lambda_{\min}(Q L_s Q^T / n)\,(t_k - t_{lo}) / T`, one
    eigenvalue per piece instead of one per window (a network that never changes, as
    all-to-all, costs one). The other windows' integrals are formed ``_WINDOW_CHUNK`` at a
    time, so memory grows with the pieces, not with K n^2.

    Parameters
    ----------
    times : array_like, shape (K,)
        Sample times (s), strictly increasing.
    adjacency_history : array_like, shape (K, n, n)
        Adjacency at each sample (bool or float weights), n >= 2.
    window_s : float
        Window length T (s), at most times[-1] - times[0].

    Returns
    -------
    ndarray, shape (K,)
        mu_hat(t_k); NaN where t_k - T < times[0] (the window is not yet full).
    """
    t = _check_times(times, "times", 2)
    adj = np.asarray(adjacency_history)
    if adj.dtype != np.bool_:
        adj = adj.astype(np.float64, copy=False)
    if adj.ndim != 3 or adj.shape[0] != t.size or adj.shape[1] != adj.shape[2]:
        raise ValueError(
            f"adjacency_history must have shape (K, n, n) with K = {t.size}, got {adj.shape}"
        )
    if adj.shape[1] < 2:
        raise ValueError("adjacency_history needs n >= 2 vehicles for a QoS")
    window = _check_window(window_s)
    span = t[-1] - t[0]
    if window > span + _SLACK_S:
        raise ValueError(
            f"window_s = {window} s is longer than the recorded history ({span:.6g} s)"
        )
    held = adj[:-1]
    firsts = switch_indices(held)
    edges = np.r_[t[firsts], t[-1]]
    laps = laplacian(held[firsts])
    integral = _PiecewiseIntegral(edges, laps)
    start = t - window
    full = start >= t[0] - _SLACK_S
    out = np.full(t.size, np.nan)
    idx = np.flatnonzero(full)
    if idx.size == 0:
        return out
    lo = np.maximum(start[idx], t[0])
    hi = t[idx]
    last = len(laps) - 1
    piece_lo = np.clip(np.searchsorted(edges, lo, side="right") - 1, 0, last)
    piece_hi = np.clip(np.searchsorted(edges, hi, side="left") - 1, 0, last)
    inside = piece_lo == piece_hi
    if np.any(inside):
        pieces, which = np.unique(piece_lo[inside], return_inverse=True)
        per_second = window_lambda_min(laps[pieces], 1.0)
        out[idx[inside]] = per_second[which] * (hi[inside] - lo[inside]) / window
    across = np.flatnonzero(~inside)
    for chunk in range(0, across.size, _WINDOW_CHUNK):
        k = across[chunk : chunk + _WINDOW_CHUNK]
        w = integral(hi[k]) - integral(lo[k])
        out[idx[k]] = window_lambda_min(w, window)
    return out


def mu_exact(
    switch_times: ArrayLike,
    laplacians: ArrayLike,
    window_s: float,
    extension: Extension = "hold",
) -> QoS:
    r"""Exact QoS mu (17) of a piecewise-constant schedule: L(t) = laplacians[s] on [t_s, t_{s+1}).

    mu = inf_t lambda_min((1/(nT)) int_t^{t+T} Lbar). Between two consecutive candidate starts
    in {t_s} u {t_s - T} neither end of the window crosses a switch, so the window integral is
    affine in t there; lambda_min is concave, so its minimum over that stretch is at one of
    its ends. Evaluating every candidate therefore gives the infimum exactly.

    Parameters
    ----------
    switch_times : array_like, shape (S+1,)
        Switching times t_0 < ... < t_S (s).
    laplacians : array_like, shape (S, n, n)
        Laplacian of each interval (rows sum to 0), n >= 2.
    window_s : float
        Window length T (s).
    extension : {"hold", "none", "periodic"}
        What follows t_S: "hold" the final Laplacian is held forever (a finite mission) and
        windows start anywhere in [t_0, inf); "none" only windows inside [t_0, t_S] count (needs
        T <= t_S - t_0); "periodic" the schedule repeats with period t_S - t_0.

    Returns
    -------
    QoS

    Examples
    --------
    Four vehicles linked all-to-all for one second, then silent for one, repeating: every
    window of T = 2 s holds the complete graph for half its length, so mu = 1/2.

    >>> import numpy as np
    >>> from coordination.graphs import laplacian
    >>> full, silent = laplacian(np.ones((4, 4))), np.zeros((4, 4))
    >>> qos = mu_exact([0.0, 1.0, 2.0], [full, silent], window_s=2.0, extension="periodic")
    >>> round(qos.mu, 12)
    0.5
    """
    t = _check_times(switch_times, "switch_times", 2)
    laps = np.asarray(laplacians, dtype=np.float64)
    if laps.ndim != 3 or laps.shape[0] != t.size - 1 or laps.shape[1] != laps.shape[2]:
        raise ValueError(
            f"laplacians must have shape (S, n, n) with S = {t.size - 1} intervals, "
            f"got {laps.shape}"
        )
    if laps.shape[1] < 2:
        raise ValueError("laplacians need n >= 2 vehicles for a QoS")
    row_sums = np.abs(laps.sum(axis=2)).max(axis=1)
    bad = np.flatnonzero(row_sums > 1e-9 * max(1.0, np.abs(laps).max()))
    if bad.size:
        raise ValueError(
            f"laplacians[{bad[0]}] is not a Laplacian (its rows must sum to 0; "
            "pass graphs.laplacian(adjacency))"
        )
    window = _check_window(window_s)
    t0, t_end = t[0], t[-1]
    period = t_end - t0
    integral = _PiecewiseIntegral(t, laps)

    if extension == "hold":
        # for starts >= t_S every window sees the final Laplacian alone: same value as at t_S
        cand = np.concatenate([t, t - window])
        cand = cand[(cand >= t0) & (cand <= t_end)]

        def window_integral(s: NDArray[np.float64]) -> NDArray[np.float64]:
            return integral(s + window) - integral(s)

    elif extension == "none":
        if window > period + _SLACK_S:
            raise ValueError(
                f"window_s = {window} s is longer than the schedule ({period:.6g} s); "
                "use extension='hold' or 'periodic'"
            )
        last_start = max(t_end - window, t0)
        cand = np.concatenate([t, t - window, [last_start]])
        cand = cand[(cand >= t0) & (cand <= last_start)]

        def window_integral(s: NDArray[np.float64]) -> NDArray[np.float64]:
            return integral(np.minimum(s + window, t_end)) - integral(s)

    elif extension == "periodic":
        total = integral(np.array([t_end]))[0]

        def periodic(x: NDArray[np.float64]) -> NDArray[np.float64]:
            m = np.floor((x - t0) / period)
            r = np.clip(x - m * period, t0, t_end)
            return total[None] * m[:, None, None] + integral(r)

        cand = np.concatenate([t[:-1], t0 + np.mod(t[:-1] - window - t0, period)])

        def window_integral(s: NDArray[np.float64]) -> NDArray[np.float64]:
            return periodic(s + window) - periodic(s)

    else:
        raise ValueError(f"extension must be 'hold', 'none' or 'periodic', got {extension!r}")

    cand = np.unique(np.concatenate([cand, [t0]]))
    values = window_lambda_min(window_integral(cand), window)
    k = int(np.argmin(values))
    return QoS(mu=float(values[k]), t_at=float(cand[k]), window_s=window)
