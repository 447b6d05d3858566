r"""Piecewise Bezier trajectories x(t) in R^3 and the two given path types (Bezier, circle).

A trajectory with breaks :math:`0 = t_0 < t_1 < \dots < t_K` and control points
:math:`P_{kj}` is, on piece k,

.. math::
    x(t) = \sum_{j=0}^{N} P_{kj}\, b_{j,N}(\tau), \qquad \tau = \frac{t - t_k}{h_k},
    \quad h_k = t_{k+1} - t_k,

so by the chain rule :math:`x^{(d)}(t) = h_k^{-d}\, d^d x / d\tau^d`. A planned vehicle has
K = 1 (docs/math.md, "Problem 1": :math:`x_i(t) = \sum_k P_{ik} b_{k,N}(t / t_i^*)`); a given
circle has K > 1. Before t = 0 and after t = duration the vehicle is held at its start or
goal with zero derivatives (a vehicle that has arrived waits there).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import factorial

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetsync.geometry import bernstein as bz

__all__ = ["Trajectory", "bezier_trajectory", "circle_trajectory"]

FloatArray = NDArray[np.float64]


def _readonly(a: ArrayLike) -> FloatArray:
    out = np.array(a, dtype=np.float64)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A piecewise Bezier curve x(t) in R^3 on [0, duration] (seconds, metres).

    Attributes
    ----------
    breaks : ndarray, shape (K+1,)
        Piece boundaries in s; breaks[0] == 0, strictly increasing.
    control_points : ndarray, shape (K, N+1, 3)
        Control points of piece k in m, on tau = (t - breaks[k]) / (breaks[k+1] - breaks[k]).
    """

    breaks: FloatArray
    control_points: FloatArray

    def __post_init__(self) -> None:
        breaks = np.asarray(self.breaks, dtype=np.float64)
        points = np.asarray(self.control_points, dtype=np.float64)
        if breaks.ndim != 1 or breaks.shape[0] < 2:
            raise ValueError(f"breaks must have shape (K+1,) with K >= 1, got {breaks.shape}")
        if not np.all(np.isfinite(breaks)):
            raise ValueError("breaks must be finite")
        if breaks[0] != 0.0:
            raise ValueError(f"breaks[0] must be 0, got {breaks[0]!r}")
        if np.any(np.diff(breaks) <= 0.0):
            raise ValueError("breaks must be strictly increasing")
        k = breaks.shape[0] - 1
        if points.ndim != 3 or points.shape[0] != k or points.shape[2] != 3 or points.shape[1] < 1:
            raise ValueError(
                f"control_points must have shape ({k}, N+1, 3) to match {k + 1} breaks, "
                f"got {points.shape}"
            )
        if not np.all(np.isfinite(points)):
            raise ValueError("control_points must be finite")
        object.__setattr__(self, "breaks", _readonly(breaks))
        object.__setattr__(self, "control_points", _readonly(points))

    @property
    def degree(self) -> int:
        """Polynomial degree N of every piece."""
        return self.control_points.shape[1] - 1

    @property
    def n_pieces(self) -> int:
        """Number of pieces K."""
        return self.control_points.shape[0]

    @property
    def duration(self) -> float:
        """t* = breaks[-1], s."""
        return float(self.breaks[-1])

    @property
    def start(self) -> FloatArray:
        """x(0), m, shape (3,)."""
        return self.control_points[0, 0].copy()

    @property
    def goal(self) -> FloatArray:
        """x(t*), m, shape (3,)."""
        return self.control_points[-1, -1].copy()

    def derivative_points(self, order: int = 1) -> FloatArray:
        r"""Control points of :math:`d^{order} x / dt^{order}` per piece, in m/s^order.

        :math:`h_k^{-d} D^d P_k`, the Bernstein derivative of each piece scaled by the chain
        rule. Shape (K, max(N - order, 0) + 1, 3) (a zero piece once order > N).
        """
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
            raise ValueError(f"order must be an integer >= 0, got {order!r}")
        points = np.array(self.control_points)
        for _ in range(order):
            points = np.stack([bz.derivative(p) for p in points])
        h = np.diff(self.breaks)
        return points / h[:, None, None] ** order

    def derivative_norm_bound(self, order: int = 1, splits: int = 1) -> float:
        r"""An upper bound of :math:`\max_t \|d^{order} x / dt^{order}\|`, in m/s^order.

        The largest control point of the derivative's pieces (convex hull), after splitting
        the curve at its breaks and at ``splits`` equal sub-intervals of [0, t*]: one
        high-degree piece's hull can be twice the maximum (14.2 m/s for a swap8 path that
        peaks at 7.23), the subdivided hulls converge to it from above (64: within 3 %).
        """
        split = self.subdivided(splits)
        return float(np.linalg.norm(split.derivative_points(order), axis=-1).max())

    def subdivided(self, splits: int) -> Trajectory:
        """The same curve, split at its breaks and at ``splits`` equal sub-intervals of [0, t*].

        For several bounds of one curve (:meth:`derivative_norm_bound` of each order on the
        result, ``splits=1``) the subdivision is paid once.
        """
        if isinstance(splits, bool) or not isinstance(splits, (int, np.integer)) or splits < 1:
            raise ValueError(f"splits must be an integer >= 1, got {splits!r}")
        if splits == 1:
            return self
        fine = np.unique(np.concatenate([self.breaks, np.linspace(0.0, self.duration, splits + 1)]))
        return Trajectory(fine, self.pieces_on(fine))

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """Position (derivative=0) or its time derivatives at times t.

        Parameters
        ----------
        t : float or array_like, shape (m,)
            Times in s. Before 0 and after duration the vehicle is held: the position is
            the start or the goal and every derivative is 0. At an interior break the
            right-hand piece is used; at t = duration the last piece (left limit).
        derivative : int
            0 position (m), 1 velocity (m/s), 2 acceleration (m/s^2), ...

        Returns
        -------
        ndarray, shape (m, 3), or (3,) for a scalar t.
        """
        tt = np.asarray(t, dtype=np.float64)
        scalar = tt.ndim == 0
        if tt.ndim > 1:
            raise ValueError(f"t must be a float or a 1-D array, got shape {tt.shape}")
        if not np.all(np.isfinite(tt)):
            raise ValueError("t must be finite")
        tt = np.atleast_1d(tt)
        if isinstance(derivative, bool) or not isinstance(derivative, (int, np.integer)):
            raise ValueError(f"derivative must be an integer >= 0, got {derivative!r}")
        if derivative < 0:
            raise ValueError(f"derivative must be an integer >= 0, got {derivative!r}")
        points = self.derivative_points(derivative)
        out = np.zeros((tt.shape[0], 3))
        inside = (tt >= 0.0) & (tt <= self.duration)
        piece = np.clip(np.searchsorted(self.breaks, tt, side="right") - 1, 0, self.n_pieces - 1)
        h = np.diff(self.breaks)
        tau = np.clip((tt - self.breaks[piece]) / h[piece], 0.0, 1.0)
        for k in np.unique(piece[inside]):
            sel = inside & (piece == k)
            out[sel] = bz.evaluate(points[k], tau[sel])
        if derivative == 0:
            out[tt < 0.0] = self.start
            out[tt > self.duration] = self.goal
        return out[0] if scalar else out

    def length(self) -> float:
        r"""Arc length :math:`\int_0^{t^*} \|\dot x\|\,dt = \sum_k \int_0^1 \|dx/d\tau\|\,d\tau`, m.

        Adaptive Gauss-Kronrod per piece to 1e-12 relative (QUADPACK's 21-point rule and
        error estimate, as ``scipy.integrate.quad`` uses them, in numpy: that import takes
        0.3-0.5 s, more than a reused run), so the result is accurate to about 1e-9 relative
        even where the speed has a kink at zero.
        """
        total = 0.0
        for points in self.control_points:
            if points.shape[0] == 1:
                continue
            total += _speed_integral(bz.derivative(points))
        return total

    def pieces_on(self, breaks: ArrayLike) -> FloatArray:
        """Control points of the trajectory re-split on a finer break set.

        Parameters
        ----------
        breaks : array_like, shape (L+1,)
            Strictly increasing times in s, containing every break of this trajectory
            that lies inside (breaks[0], breaks[-1]), and the duration if it lies inside.
            Intervals after the duration (or before 0) are the held end point, written as
            a constant curve of the same degree.

        Returns
        -------
        ndarray, shape (L, N+1, 3)
            Piece l is x(t) on [breaks[l], breaks[l+1]], reparametrised to tau in [0, 1].
        """
        b = np.asarray(breaks, dtype=np.float64)
        if b.ndim != 1 or b.shape[0] < 2 or not np.all(np.isfinite(b)) or np.any(np.diff(b) <= 0):
            raise ValueError(
                f"breaks must be a finite strictly increasing array of length >= 2, got {b!r}"
            )
        n1 = self.degree + 1
        own = self.breaks
        slack = 1e-12 * max(self.duration, 1.0)
        out = np.empty((b.shape[0] - 1, n1, 3))
        for l in range(b.shape[0] - 1):
            t0, t1 = b[l], b[l + 1]
            if t0 >= self.duration - slack:
                out[l] = self.goal
                continue
            if t1 <= slack:
                out[l] = self.start
                continue
            k = int(
                np.clip(np.searchsorted(own, t0 + slack, side="right") - 1, 0, self.n_pieces - 1)
            )
            if t0 < own[k] - slack or t1 > own[k + 1] + slack:
                raise ValueError(
                    f"breaks must contain the trajectory's own breaks: interval [{t0}, {t1}] "
                    f"crosses a break in {own.tolist()}"
                )
            h = own[k + 1] - own[k]
            tau0 = min(max((t0 - own[k]) / h, 0.0), 1.0)
            tau1 = min(max((t1 - own[k]) / h, 0.0), 1.0)
            if tau0 == 0.0 and tau1 == 1.0:
                out[l] = self.control_points[k]
            else:
                out[l] = bz.restrict(self.control_points[k], tau0, tau1)
        return out


def bezier_trajectory(control_points: ArrayLike, duration: float) -> Trajectory:
    """One Bezier curve x(t) = sum_k P_k b_{k,N}(t / duration) as a single-piece Trajectory.

    Parameters
    ----------
    control_points : array_like, shape (N+1, 3), m
    duration : float, s, > 0
    """
    points = np.asarray(control_points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 1:
        raise ValueError(f"control_points must have shape (N+1, 3), got {points.shape}")
    duration = float(duration)
    if not np.isfinite(duration) or duration <= 0.0:
        raise ValueError(f"duration must be finite and > 0, got {duration!r}")
    return Trajectory(np.array([0.0, duration]), points[None])


def _hermite_functionals(degree: int) -> FloatArray:
    """Rows map Bernstein coefficients to d^j/dtau^j at tau = 0 and tau = 1, j < (N+1)/2."""
    m = (degree + 1) // 2
    rows_start, rows_end = [], []
    basis = np.eye(degree + 1)
    for _ in range(m):
        rows_start.append(basis[0])
        rows_end.append(basis[-1])
        basis = bz.derivative(basis)
    return np.vstack(rows_start + rows_end)


def circle_trajectory(
    center: ArrayLike,
    radius: float,
    speed: float,
    phase_rad: float,
    duration: float,
    degree: int = 7,
    *,
    max_error_m: float = 1e-7,
) -> Trajectory:
    r"""A circle flown at constant speed, as piecewise Bezier curves (the orbit flight test).

    :math:`x(t) = c + r[\cos(\phi + \omega t), \sin(\phi + \omega t), 0]`, :math:`\omega = v/r`
    (counter-clockwise about +z for v > 0; v < 0 flies clockwise). Each piece spans an
    angle :math:`\Delta` and is the two-point Hermite interpolant of degree N (odd) that
    matches the position and the first (N-1)/2 derivatives at both ends, so the trajectory
    is C^{(N-1)/2} (C^3 for N = 7). The interpolation error satisfies

    .. math::
        \|x - p\| \le \sqrt2\, r\, \frac{\Delta^{N+1}}{(N+1)!\, 4^{(N+1)/2}},

    and the number of pieces is the least that keeps this below max_error_m.

    Parameters
    ----------
    center : array_like, shape (3,), m
    radius : float, m, > 0
    speed : float, m/s (signed: negative is clockwise)
    phase_rad : float, rad, angle of the start point
    duration : float, s, > 0
    degree : int, odd, >= 1
    max_error_m : float, m, > 0: bound on the position error of the approximation
    """
    c = np.asarray(center, dtype=np.float64)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ValueError(f"center must be a finite array of shape (3,), got {center!r}")
    radius, speed, phase = float(radius), float(speed), float(phase_rad)
    duration, max_error_m = float(duration), float(max_error_m)
    if not np.isfinite(radius) or radius <= 0.0:
        raise ValueError(f"radius must be finite and > 0, got {radius!r}")
    if not np.isfinite(speed):
        raise ValueError(f"speed must be finite, got {speed!r}")
    if not np.isfinite(phase):
        raise ValueError(f"phase_rad must be finite, got {phase!r}")
    if not np.isfinite(duration) or duration <= 0.0:
        raise ValueError(f"duration must be finite and > 0, got {duration!r}")
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 1:
        raise ValueError(f"degree must be an odd integer >= 1, got {degree!r}")
    if degree % 2 == 0:
        raise ValueError(f"degree must be odd (Hermite data at both ends), got {degree}")
    if not np.isfinite(max_error_m) or max_error_m <= 0.0:
        raise ValueError(f"max_error_m must be finite and > 0, got {max_error_m!r}")

    n = int(degree)
    m = (n + 1) // 2
    omega = speed / radius
    sweep = abs(omega) * duration
    # largest piece angle whose Hermite error bound stays below max_error_m
    delta_max = (max_error_m * factorial(n + 1) * 4.0**m / (np.sqrt(2.0) * radius)) ** (
        1.0 / (n + 1)
    )
    n_pieces = max(1, int(np.ceil(sweep / delta_max)))
    breaks = np.linspace(0.0, duration, n_pieces + 1)
    h = duration / n_pieces
    delta = omega * h  # signed angle per piece
    system = _hermite_functionals(n)
    orders = np.arange(m)
    points = np.empty((n_pieces, n + 1, 3))
    for k in range(n_pieces):
        rhs = np.zeros((2 * m, 3))
        for end, angle in enumerate((phase + omega * breaks[k], phase + omega * breaks[k + 1])):
            # d^j/dtau^j of r [cos, sin](angle0 + delta tau) = r delta^j [cos, sin](angle + j pi/2)
            shifted = angle + orders * np.pi / 2.0
            scale = radius * delta**orders
            rhs[end * m : (end + 1) * m, 0] = scale * np.cos(shifted)
            rhs[end * m : (end + 1) * m, 1] = scale * np.sin(shifted)
        rhs[0, :] += c
        rhs[m, :] += c
        points[k] = np.linalg.solve(system, rhs)
    return Trajectory(breaks, points)


# QUADPACK's 21-point Gauss-Kronrod rule on [-1, 1] (qk21): the nodes, the Kronrod weights and
# the weights of the 10-point Gauss rule on the odd nodes (zero on the others)
_GK21_X = np.array(
    [
        0.995657163025808080735527280689003,
        0.973906528517171720077964012084452,
        0.930157491355708226001207180059508,
        0.865063366688984510732096688423493,
        0.780817726586416897063717578345042,
        0.679409568299024406234327365114874,
        0.562757134668604683339000099272694,
        0.433395394129247190799265943165784,
        0.294392862701460198131126603103866,
        0.148874338981631210884826001129720,
        0.0,
    ]
)
_GK21_X = np.concatenate([_GK21_X, -_GK21_X[-2::-1]])
_GK21_WK = np.array(
    [
        0.011694638867371874278064396062192,
        0.032558162307964727478818972459390,
        0.054755896574351996031381300244580,
        0.075039674810919952767043140916190,
        0.093125454583697605535065465083366,
        0.109387158802297641899210590325805,
        0.123491976262065851077958109831074,
        0.134709217311473325928054001771707,
        0.142775938577060080797094273138717,
        0.147739104901338491374841515972068,
        0.149445554002916905664936468389821,
    ]
)
_GK21_WK = np.concatenate([_GK21_WK, _GK21_WK[-2::-1]])
_GK21_WG = np.zeros(21)
_GK21_WG[1:10:2] = _GK21_WG[19:10:-2] = [
    0.066671344308688137593568809893332,
    0.149451349150580593145776339657697,
    0.219086362515982043995534934228163,
    0.269266719309996355091226921569469,
    0.295524224714752870173892994651338,
]
_EPS = float(np.finfo(np.float64).eps)
_TINY = float(np.finfo(np.float64).tiny)


def _gk21(d: FloatArray, a: float, b: float) -> tuple[float, float]:
    """The integral of ||d(tau)|| over [a, b] by the 21-point rule, with QUADPACK's error."""
    half = 0.5 * (b - a)
    f = np.linalg.norm(bz.evaluate(d, 0.5 * (a + b) + half * _GK21_X), axis=-1)
    kronrod = float(_GK21_WK @ f)
    gauss = float(_GK21_WG @ f)
    res_abs = abs(half) * float(_GK21_WK @ np.abs(f))
    res_asc = abs(half) * float(_GK21_WK @ np.abs(f - 0.5 * kronrod))
    err = abs((kronrod - gauss) * half)
    if res_asc != 0.0 and err != 0.0:
        err = res_asc * min(1.0, (200.0 * err / res_asc) ** 1.5)
    if res_abs > _TINY / (50.0 * _EPS):
        err = max(50.0 * _EPS * res_abs, err)
    return kronrod * half, err


def _speed_integral(d: FloatArray, rel_tol: float = 1e-12, limit: int = 500) -> float:
    """The integral over [0, 1] of ||d(tau)|| for a Bernstein curve ``d`` (a derivative).

    Bisects the interval of largest estimated error (as QUADPACK's QAGS, without its
    extrapolation, which a kink does not need) until the errors sum to at most ``rel_tol`` of
    the integral or ``limit`` intervals.
    """
    pieces = [(0.0, 1.0, *_gk21(d, 0.0, 1.0))]
    while len(pieces) < limit:
        total = sum(p[2] for p in pieces)
        if sum(p[3] for p in pieces) <= rel_tol * abs(total):
            break
        worst = max(range(len(pieces)), key=lambda k: pieces[k][3])
        a, b, _, _ = pieces.pop(worst)
        mid = 0.5 * (a + b)
        if not a < mid < b:  # no room left to bisect
            pieces.append((a, b, *_gk21(d, a, b)))
            break
        pieces += [(a, mid, *_gk21(d, a, mid)), (mid, b, *_gk21(d, mid, b))]
    return sum(p[2] for p in pieces)
