r"""Export of trajectories for real flight stacks: uav_trajectories polynomials and sampled CSV.

The uav_trajectories / Crazyswarm format is piecewise polynomial: piece p lasts
:math:`h_p` seconds and, in its LOCAL time :math:`s \in [0, h_p]`,

.. math::
    x(s) = \sum_{k=0}^{7} a^x_{pk} s^k, \quad \dots, \quad
    \psi(s) = \sum_{k=0}^{7} a^\psi_{pk} s^k,

one CSV row per piece: the duration, then 8 ascending coefficients each for x, y, z and
yaw (m, rad, s). A Bezier piece of degree :math:`N \le 7` on :math:`[t_k, t_k + h]` is
exported exactly: with :math:`\tau = s / h`, the Bernstein coefficients become ascending
powers of tau (:func:`fleetsync.geometry.bernstein.to_monomial`) and :math:`a_k = c_k / h^k`.

For :math:`N > d` (d = max_degree, 7 by default) each piece is split by de Casteljau
bisection and every sub-piece q (degree N, on tau in [0, 1]) is replaced by the degree-d
polynomial p that matches q and its first r = min(2, (d-1)/2) tau-derivatives at both ends
(so for d >= 5 the export is C^2 wherever the trajectory is, and its velocity and
acceleration at every joint are the trajectory's) and is otherwise the least-squares fit

.. math::
    \min_p \int_0^1 \|E p - q\|^2 d\tau = (E p - q)^T G (E p - q), \quad
    G_{ij} = \frac{\binom{N}{i}\binom{N}{j}}{\binom{2N}{i+j}(2N+1)},

E the degree elevation from d to N. The error e = E p - q is itself a degree-N Bernstein
polynomial, so :math:`\max_\tau \|e(\tau)\|^2` is bounded soundly by the branch and bound
on the Bernstein coefficients of :math:`\|e\|^2` (:func:`fleetsync.geometry.bernstein.certified_maximum_batch`);
pieces whose certified bound exceeds tol_m are bisected again. The reported deviation is
recomputed from the exported monomials themselves (converted back to Bernstein form), and
also checked on a dense grid (Horner on the monomials against de Casteljau on the source).

Every function here is pure and returns arrays, a frozen dataclass or text; writing files
(atomically) is the caller's job.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from math import comb, factorial

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetsync.geometry import bernstein as bz
from fleetsync.geometry.trajectory import Trajectory

__all__ = [
    "UAV_TRAJECTORIES_HEADER",
    "PolynomialExport",
    "evaluate_uav_trajectories",
    "evaluate_uav_yaw",
    "sample_times",
    "sampled_csv",
    "to_uav_trajectories",
    "uav_trajectories_csv",
]

FloatArray = NDArray[np.float64]
YawLike = float | Callable[[FloatArray], ArrayLike]

#: Number of coefficients per axis in the uav_trajectories format (degree 7).
N_COEFFS = 8
AXES = ("x", "y", "z", "yaw")
UAV_TRAJECTORIES_HEADER = "Duration," + ",".join(
    f"{axis}^{k}" for axis in AXES for k in range(N_COEFFS)
)
SAMPLED_HEADER = "t,x,y,z,vx,vy,vz,ax,ay,az"

# Samples per exported piece of the dense-grid check (ends included).
_GRID = 17
# Largest number of rows sampled_csv writes (guards against a mistyped rate).
_MAX_SAMPLES = 10_000_000
# Deepest bisection of one trajectory piece; 2^-48 of a piece is far below any clock.
_MAX_DEPTH = 48
_EPS = float(np.finfo(np.float64).eps)


def _readonly(a: ArrayLike) -> FloatArray:
    out = np.array(a, dtype=np.float64)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class PolynomialExport:
    """A trajectory as uav_trajectories pieces, with the certified deviation of the export.

    Attributes
    ----------
    durations : ndarray, shape (P,)
        Piece durations h_p in s (> 0); they sum to the trajectory's duration.
    coefficients : ndarray, shape (P, 4, 8)
        ``coefficients[p, a, k]`` multiplies :math:`s^k` for axis a in (x, y, z, yaw),
        s in [0, h_p] the local time of piece p (m / s^k for x, y, z; rad / s^k for yaw).
    max_deviation_m : float
        Upper bound on :math:`\\max_t \\|x_{export}(t) - x(t)\\|` over [0, duration], m:
        the certified Bernstein bound (when ``certified``) or at least the dense-grid maximum.
    max_velocity_deviation_mps : float
        The same bound for the velocity, m/s.
    sampled_deviation_m : float
        Largest position deviation seen on the dense grid (a lower bound of the true one), m.
    max_yaw_deviation_rad : float
        Largest yaw deviation seen on the dense grid (0 for a constant yaw), rad.
    certified : bool
        True when the Bernstein bound proves max_deviation_m <= tol_m.
    exact : bool
        True when the trajectory's degree is at most max_degree (conversion, no fit).
    source_degree : int
        Bezier degree N of the exported trajectory.
    tol_m : float
        Requested position tolerance, m.
    """

    durations: FloatArray
    coefficients: FloatArray
    max_deviation_m: float = 0.0
    max_velocity_deviation_mps: float = 0.0
    sampled_deviation_m: float = 0.0
    max_yaw_deviation_rad: float = 0.0
    certified: bool = False
    exact: bool = False
    source_degree: int = 0
    tol_m: float = 1e-3

    def __post_init__(self) -> None:
        durations = np.asarray(self.durations, dtype=np.float64)
        coefficients = np.asarray(self.coefficients, dtype=np.float64)
        if durations.ndim != 1 or durations.shape[0] < 1:
            raise ValueError(f"durations must have shape (P,) with P >= 1, got {durations.shape}")
        if not np.all(np.isfinite(durations)) or np.any(durations <= 0.0):
            raise ValueError("durations must be finite and > 0")
        if coefficients.shape != (durations.shape[0], len(AXES), N_COEFFS):
            raise ValueError(
                f"coefficients must have shape ({durations.shape[0]}, 4, 8), "
                f"got {coefficients.shape}"
            )
        if not np.all(np.isfinite(coefficients)):
            raise ValueError("coefficients must be finite")
        object.__setattr__(self, "durations", _readonly(durations))
        object.__setattr__(self, "coefficients", _readonly(coefficients))

    @property
    def n_pieces(self) -> int:
        """Number of pieces P."""
        return self.durations.shape[0]

    @property
    def duration(self) -> float:
        """Total duration, s."""
        return float(self.durations.sum())

    @property
    def breaks(self) -> FloatArray:
        """Start times of the pieces and the end time, shape (P+1,), s."""
        return np.concatenate([[0.0], np.cumsum(self.durations)])


# --------------------------------------------------------------------------- validation


def _check_trajectory(trajectory: object, name: str = "trajectory") -> Trajectory:
    if not isinstance(trajectory, Trajectory):
        raise ValueError(
            f"{name} must be a geometry.trajectory.Trajectory, got {type(trajectory).__name__}"
        )
    return trajectory


def _check_export(export: object) -> PolynomialExport:
    if not isinstance(export, PolynomialExport):
        raise ValueError(f"export must be a PolynomialExport, got {type(export).__name__}")
    return export


def _positive(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    v = float(value)
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def _integer(value: object, name: str, lo: int, hi: int | None = None) -> int:
    if not isinstance(value, bool) and isinstance(value, (int, np.integer)):
        v = int(value)
        if v >= lo and (hi is None or v <= hi):
            return v
    span = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
    raise ValueError(f"{name} must be an integer {span}, got {value!r}")


def _check_derivative(derivative: object) -> int:
    return _integer(derivative, "derivative", 0)


def _times(t: ArrayLike) -> tuple[FloatArray, bool]:
    tt = np.asarray(t, dtype=np.float64)
    if tt.ndim > 1:
        raise ValueError(f"t must be a float or a 1-D array, got shape {tt.shape}")
    if not np.all(np.isfinite(tt)):
        raise ValueError("t must be finite")
    return np.atleast_1d(tt), tt.ndim == 0


# --------------------------------------------------------------------------- fit matrices


def _end_derivative_rows(degree: int, order: int) -> FloatArray:
    """Rows mapping Bernstein coefficients to d^j/dtau^j at tau = 0 and tau = 1, j <= order < degree."""
    basis = np.eye(degree + 1)
    start, end = [], []
    for _ in range(order + 1):
        start.append(basis[0])
        end.append(basis[-1])
        basis = bz.derivative(basis)
    return np.vstack(start + end)


def _continuity_order(degree: int) -> int:
    """Derivative order r matched at both ends of a fitted piece: C^2 from degree 5 on."""
    return min(2, (degree - 1) // 2)


def _gram(degree: int) -> FloatArray:
    r""":math:`G_{ij} = \int_0^1 b_{i,N} b_{j,N} = \binom{N}{i}\binom{N}{j} / (\binom{2N}{i+j}(2N+1))`."""
    n = degree
    i = np.arange(n + 1)
    cn = np.array([comb(n, k) for k in i], dtype=np.float64)
    c2n = np.array([comb(2 * n, k) for k in range(2 * n + 1)], dtype=np.float64)
    return np.outer(cn, cn) / (c2n[i[:, None] + i[None, :]] * (2 * n + 1))


@lru_cache(maxsize=64)
def _fit_matrix(source_degree: int, degree: int) -> FloatArray:
    """Matrix F (d+1, N+1): p = F q is the export polynomial of a degree-N piece q.

    For N <= d, F is the degree elevation (exact). Otherwise F solves the KKT system of the
    least-squares fit in the L2 norm on [0, 1] with the end derivatives up to r matched.
    """
    n, d = source_degree, degree
    if n <= d:
        return bz.elevation_matrix(n, d - n)
    r = _continuity_order(d)
    elev = bz.elevation_matrix(d, n - d)
    gram = _gram(n)
    c_d = _end_derivative_rows(d, r)
    c_n = _end_derivative_rows(n, r)
    m = c_d.shape[0]
    kkt = np.block([[elev.T @ gram @ elev, c_d.T], [c_d, np.zeros((m, m))]])
    rhs = np.vstack([elev.T @ gram, c_n])
    fit = np.linalg.solve(kkt, rhs)[: d + 1]
    fit.setflags(write=False)
    return fit


def _local_monomials(bernstein: FloatArray, durations: FloatArray) -> FloatArray:
    """Ascending coefficients in local time s = h tau of Bernstein pieces (P, d+1, c): c_k / h^k."""
    mono = np.einsum("ij,pjc->pic", bz.to_monomial_matrix(bernstein.shape[1] - 1), bernstein)
    powers = durations[:, None] ** np.arange(bernstein.shape[1])[None, :]
    return mono / powers[:, :, None]


def _lobatto_inverse(degree: int) -> tuple[FloatArray, FloatArray]:
    """Chebyshev-Lobatto nodes on [0, 1] (ends included) and the inverse of their Vandermonde."""
    tau = 0.5 * (1.0 - np.cos(np.pi * np.arange(degree + 1) / degree))
    inverse = np.linalg.inv(np.vander(tau, degree + 1, increasing=True)).astype(np.float64)
    return tau, inverse


def _yaw_values(yaw: Callable[[FloatArray], ArrayLike], t: FloatArray) -> FloatArray:
    values = np.asarray(yaw(t.copy()), dtype=np.float64)
    if values.shape != t.shape or not np.all(np.isfinite(values)):
        raise ValueError(
            f"yaw(t) must return finite angles in rad of the shape of t {t.shape}, "
            f"got shape {values.shape}"
        )
    return values


def _certified_max_norm(error: FloatArray, tol_sq: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Certified [lower, upper] of max_tau ||e(tau)|| for Bernstein curves e (P, M+1, 3)."""
    sq = bz.squared_norm_batch(error)
    lo, hi, _ = bz.certified_maximum_batch(sq, tol_sq)
    return np.sqrt(np.maximum(lo, 0.0)), np.sqrt(np.maximum(hi, 0.0))


# --------------------------------------------------------------------------- export


def _yaw_spec(yaw: object) -> tuple[Callable[[FloatArray], ArrayLike] | None, float]:
    """(function, 0.0) for a callable yaw, (None, constant) for a number; ValueError else."""
    if callable(yaw):
        return yaw, 0.0
    if isinstance(yaw, bool) or not isinstance(yaw, (int, float, np.integer, np.floating)):
        raise ValueError(f"yaw must be a finite angle in rad or a callable, got {yaw!r}")
    value = float(yaw)
    if not np.isfinite(value):
        raise ValueError(f"yaw must be finite, got {yaw!r}")
    return None, value


def _yaw_tau_monomials(
    yaw: Callable[[FloatArray], ArrayLike], starts: FloatArray, spans: FloatArray, degree: int
) -> FloatArray:
    """Ascending tau-coefficients (P, d+1) of the yaw interpolants at the Lobatto nodes."""
    nodes, inverse = _lobatto_inverse(degree)
    values = _yaw_values(yaw, (starts[:, None] + spans[:, None] * nodes).ravel())
    return values.reshape(-1, degree + 1) @ inverse.T


def _yaw_grid_error(
    yaw: Callable[[FloatArray], ArrayLike], starts: FloatArray, spans: FloatArray, degree: int
) -> FloatArray:
    """Largest |interpolant - yaw| per piece on 4d + 3 equispaced points, rad, shape (P,)."""
    tau = np.linspace(0.0, 1.0, 4 * degree + 3)
    model = np.polynomial.polynomial.polyval(
        tau, _yaw_tau_monomials(yaw, starts, spans, degree).T, tensor=True
    )
    truth = _yaw_values(yaw, (starts[:, None] + spans[:, None] * tau).ravel())
    return np.abs(model - truth.reshape(model.shape)).max(axis=1)


@dataclass(frozen=True)
class _Pieces:
    """Sub-pieces of a trajectory: piece `owner`, tau in [u0, u0 + width], coefficients q."""

    q: FloatArray  # (P, N+1, 3), restricted Bernstein coefficients on [0, 1]
    owner: NDArray[np.intp]  # (P,)
    u0: FloatArray  # (P,)
    width: FloatArray  # (P,), powers of 2

    def times(self, traj: Trajectory) -> tuple[FloatArray, FloatArray]:
        """Global start times and durations, s."""
        h = np.diff(traj.breaks)[self.owner]
        return traj.breaks[self.owner] + h * self.u0, h * self.width


def _bisect_until_within(
    traj: Trajectory,
    degree: int,
    tol_m: float,
    yaw: Callable[[FloatArray], ArrayLike] | None,
    tol_yaw_rad: float,
    max_pieces: int,
) -> _Pieces:
    """Bisect pieces until each fit's certified position error <= tol_m (and the yaw's grid error
    <= tol_yaw_rad); breadth first, so every round handles all pending pieces as one batch."""
    n = traj.degree
    exact = n <= degree
    top = max(n, degree)
    error_map = bz.elevation_matrix(degree, top - degree) @ _fit_matrix(
        n, degree
    ) - bz.elevation_matrix(n, top - n)
    # width of the certified interval on ||e||^2: about 0.5 % of tol_m on ||e||
    bnb_tol = 0.01 * tol_m**2
    lm, rm = bz.subdivision_matrices(n, 0.5)
    pending = _Pieces(
        np.array(traj.control_points),
        np.arange(traj.n_pieces),
        np.zeros(traj.n_pieces),
        np.ones(traj.n_pieces),
    )
    done: list[_Pieces] = []
    n_done = 0
    for depth in range(_MAX_DEPTH + 1):
        ok = np.ones(pending.q.shape[0], dtype=bool)
        if not exact:
            error = np.einsum("ij,pjc->pic", error_map, pending.q)
            # never ask the branch and bound for a width below its rounding allowance
            scale = np.abs(bz.squared_norm_batch(error)).max(axis=1)
            _, upper = _certified_max_norm(error, np.maximum(bnb_tol, 1e-10 * scale))
            ok &= upper <= tol_m
        position_ok = bool(ok.all())
        if yaw is not None:
            ok &= _yaw_grid_error(yaw, *pending.times(traj), degree) <= tol_yaw_rad
        done.append(_Pieces(pending.q[ok], pending.owner[ok], pending.u0[ok], pending.width[ok]))
        n_done += int(ok.sum())
        bad = ~ok
        if not bad.any():
            break
        if depth == _MAX_DEPTH or n_done + 2 * int(bad.sum()) > max_pieces:
            what = "tol_yaw_rad" if position_ok else "tol_m"
            raise ValueError(
                f"{what} cannot be met with at most max_pieces={max_pieces} pieces "
                f"(tol_m={tol_m!r}, tol_yaw_rad={tol_yaw_rad!r}); raise the tolerance, "
                "max_pieces or max_degree" + (", or unwrap yaw" if yaw is not None else "")
            )
        q = pending.q[bad]
        owner, u0, half = pending.owner[bad], pending.u0[bad], 0.5 * pending.width[bad]
        pending = _Pieces(
            np.concatenate([np.einsum("ij,pjc->pic", lm, q), np.einsum("ij,pjc->pic", rm, q)]),
            np.concatenate([owner, owner]),
            np.concatenate([u0, u0 + half]),
            np.concatenate([half, half]),
        )
    order = np.lexsort(
        (np.concatenate([p.u0 for p in done]), np.concatenate([p.owner for p in done]))
    )
    return _Pieces(
        np.concatenate([p.q for p in done])[order],
        np.concatenate([p.owner for p in done])[order],
        np.concatenate([p.u0 for p in done])[order],
        np.concatenate([p.width for p in done])[order],
    )


def _certified_deviation(
    coefficients: FloatArray, durations: FloatArray, q: FloatArray, tol_m: float
) -> tuple[FloatArray, FloatArray]:
    """Certified bounds (P,) on the position (m) and velocity (m/s) error of what is written.

    The local monomials a_k are taken back to tau (a_k h^k), to Bernstein form of degree d,
    elevated to max(N, d) and compared with the source piece q; the branch and bound bounds
    ||e||^2 and ||e'||^2 / h^2. The position bound adds the rounding of Horner's rule in
    double and of the back conversion, 4 (d+1) eps sum_k |a_k| h^k.
    """
    d = N_COEFFS - 1
    n = q.shape[1] - 1
    top = max(n, d)
    tau_mono = (
        coefficients[:, :3, :].transpose(0, 2, 1)
        * (durations[:, None] ** np.arange(N_COEFFS))[:, :, None]
    )
    back = np.einsum(
        "ij,pjc->pic", bz.elevation_matrix(d, top - d) @ bz.from_monomial_matrix(d), tau_mono
    )
    error = back - np.einsum("ij,pjc->pic", bz.elevation_matrix(n, top - n), q)
    scale = np.abs(bz.squared_norm_batch(error)).max(axis=1)
    _, position = _certified_max_norm(error, np.maximum(1e-4 * scale, (1e-6 * tol_m) ** 2))
    rounding = 4.0 * N_COEFFS * _EPS * np.linalg.norm(np.abs(tau_mono).sum(axis=1), axis=1)
    velocity_error = (
        np.einsum("ij,pjc->pic", bz.derivative_matrix(top), error) / durations[:, None, None]
    )
    scale = np.abs(bz.squared_norm_batch(velocity_error)).max(axis=1)
    _, velocity = _certified_max_norm(velocity_error, np.maximum(1e-4 * scale, 1e-300))
    return position + rounding, velocity


def _sampled_deviation(
    traj: Trajectory, pieces: _Pieces, coefficients: FloatArray, durations: FloatArray
) -> FloatArray:
    """Largest ||export - x|| per piece on _GRID equispaced local times (ends included), m.

    The truth is each source piece evaluated by de Casteljau at its own tau, so a sub-piece's
    end is its left limit (which matters where the trajectory jumps at a break).
    """
    local = np.linspace(0.0, 1.0, _GRID)
    piece = np.repeat(np.arange(durations.shape[0]), _GRID)
    values = _horner(coefficients, piece, (durations[:, None] * local).ravel(), 0)[:, :3]
    tau = (pieces.u0[:, None] + pieces.width[:, None] * local).ravel()
    owner = np.repeat(pieces.owner, _GRID)
    truth = np.empty_like(values)
    for k in np.unique(owner):
        sel = owner == k
        truth[sel] = bz.evaluate(traj.control_points[k], tau[sel])
    return np.linalg.norm(values - truth, axis=1).reshape(-1, _GRID).max(axis=1)


def to_uav_trajectories(
    trajectory: Trajectory,
    *,
    yaw: YawLike = 0.0,
    max_degree: int = 7,
    tol_m: float = 1e-3,
    tol_yaw_rad: float = 1e-3,
    max_pieces: int = 10_000,
) -> PolynomialExport:
    r"""Piecewise polynomials in the uav_trajectories / Crazyswarm format (module docstring).

    Parameters
    ----------
    trajectory : Trajectory
        Piecewise Bezier curve of degree N (m, s).
    yaw : float or callable
        Constant yaw in rad, or a vectorised function yaw(t) of global time t (s, array of
        shape (m,)) returning continuous (unwrapped) angles in rad of shape (m,). A function
        is interpolated on each piece at the d+1 Chebyshev-Lobatto nodes (ends included, so
        the exported yaw is continuous) and pieces are bisected until the yaw error on a
        dense grid is below tol_yaw_rad.
    max_degree : int in [1, 7]
        Degree d of the exported polynomials (the format holds 8 coefficients; the ones
        above d are 0). If N <= d the export is exact; else it is a fit that matches
        position and the first min(2, (d-1)//2) derivatives at every piece end.
    tol_m : float
        Position tolerance in m, > 0: pieces are bisected until the certified maximum
        deviation of each fitted piece is at most tol_m.
    tol_yaw_rad : float
        Yaw tolerance in rad, > 0 (used only for a callable yaw).
    max_pieces : int
        Most pieces allowed; if the tolerances need more, ValueError.

    Returns
    -------
    PolynomialExport
        Its durations sum to the trajectory's duration; ``max_deviation_m`` is a sound
        bound on the position deviation of the exported polynomials evaluated in double
        precision, ``certified`` says whether it is at most tol_m.
    """
    traj = _check_trajectory(trajectory)
    d = _integer(max_degree, "max_degree", 1, N_COEFFS - 1)
    tol_m = _positive(tol_m, "tol_m")
    tol_yaw_rad = _positive(tol_yaw_rad, "tol_yaw_rad")
    max_pieces = _integer(max_pieces, "max_pieces", 1)
    yaw_fn, yaw_const = _yaw_spec(yaw)

    pieces = _bisect_until_within(traj, d, tol_m, yaw_fn, tol_yaw_rad, max_pieces)
    starts, durations = pieces.times(traj)
    # exact: the source pieces themselves (the powers above N stay exactly 0); else the fit
    exact = traj.degree <= d
    p = pieces.q if exact else np.einsum("ij,pjc->pic", _fit_matrix(traj.degree, d), pieces.q)
    coefficients = np.zeros((durations.shape[0], len(AXES), N_COEFFS))
    coefficients[:, :3, : p.shape[1]] = _local_monomials(p, durations).transpose(0, 2, 1)
    if yaw_fn is None:
        coefficients[:, 3, 0] = yaw_const
    else:
        tau_mono = _yaw_tau_monomials(yaw_fn, starts, durations, d)
        coefficients[:, 3, : d + 1] = tau_mono / durations[:, None] ** np.arange(d + 1)

    position, velocity = _certified_deviation(coefficients, durations, pieces.q, tol_m)
    sampled = float(_sampled_deviation(traj, pieces, coefficients, durations).max())
    yaw_dev = 0.0
    if yaw_fn is not None:
        yaw_dev = float(_yaw_grid_error(yaw_fn, starts, durations, d).max())
    max_dev = max(float(position.max()), sampled)
    return PolynomialExport(
        durations,
        coefficients,
        max_deviation_m=max_dev,
        max_velocity_deviation_mps=float(velocity.max()),
        sampled_deviation_m=sampled,
        max_yaw_deviation_rad=yaw_dev,
        certified=bool(max_dev <= tol_m),
        exact=exact,
        source_degree=traj.degree,
        tol_m=tol_m,
    )


# --------------------------------------------------------------------------- evaluation


def _horner(coefficients: FloatArray, piece: NDArray[np.intp], s: FloatArray, m: int) -> FloatArray:
    """d^m/ds^m of the 4 axes of the given pieces at local times s, by Horner: (len(s), 4)."""
    k = np.arange(N_COEFFS)
    # d^m s^k / ds^m = k! / (k - m)! s^(k - m)
    falling = np.array([factorial(j) / factorial(j - m) if j >= m else 0.0 for j in k])
    c = coefficients[piece] * falling  # (len, 4, 8)
    out = np.zeros((s.shape[0], len(AXES)))
    for j in range(N_COEFFS - 1, m - 1, -1):
        out = out * s[:, None] + c[:, :, j]
    return out


def _evaluate(export: PolynomialExport, t: ArrayLike, derivative: int) -> tuple[FloatArray, bool]:
    ex = _check_export(export)
    m = _check_derivative(derivative)
    tt, scalar = _times(t)
    breaks = ex.breaks
    piece = np.clip(np.searchsorted(breaks, tt, side="right") - 1, 0, ex.n_pieces - 1)
    s = np.clip(tt - breaks[piece], 0.0, ex.durations[piece])
    out = _horner(ex.coefficients, piece, s, m)
    # held before the start and after the end, like Trajectory.evaluate
    outside = (tt < 0.0) | (tt > breaks[-1])
    if m > 0:
        out[outside] = 0.0
    return out, scalar


def evaluate_uav_trajectories(
    export: PolynomialExport, t: ArrayLike, derivative: int = 0
) -> FloatArray:
    """Position (derivative=0) or its time derivatives of exported polynomials at times t.

    Parameters
    ----------
    export : PolynomialExport
    t : float or array_like, shape (m,)
        Global times in s; pieces follow each other from t = 0. Before 0 and after the end
        the position is held at the start or end point and every derivative is 0.
    derivative : int >= 0
        0 position (m), 1 velocity (m/s), 2 acceleration (m/s^2), ...

    Returns
    -------
    ndarray, shape (m, 3), or (3,) for a scalar t.
    """
    out, scalar = _evaluate(export, t, derivative)
    return out[0, :3] if scalar else out[:, :3]


def evaluate_uav_yaw(export: PolynomialExport, t: ArrayLike, derivative: int = 0) -> FloatArray:
    """Yaw (rad) or its time derivatives of exported polynomials at times t (as above).

    Returns
    -------
    ndarray, shape (m,), or a 0-d array for a scalar t.
    """
    out, scalar = _evaluate(export, t, derivative)
    return out[0, 3] if scalar else out[:, 3]


# --------------------------------------------------------------------------- CSV text


def _rows(data: FloatArray) -> str:
    # repr of a Python float is the shortest string that parses back to the same double
    return "".join(",".join(map(repr, row)) + "\n" for row in data.tolist())


def uav_trajectories_csv(export: PolynomialExport) -> str:
    """The uav_trajectories CSV text: the header, then per piece its duration and 32 coefficients.

    Columns: ``Duration,x^0,...,x^7,y^0,...,y^7,z^0,...,z^7,yaw^0,...,yaw^7`` (s, m/s^k,
    rad/s^k), full double precision; ``numpy.loadtxt(..., delimiter=",", skiprows=1)``
    reads back the same numbers.
    """
    ex = _check_export(export)
    table = np.column_stack([ex.durations, ex.coefficients.reshape(ex.n_pieces, -1)])
    return UAV_TRAJECTORIES_HEADER + "\n" + _rows(table)


def sample_times(duration: float, rate_hz: float) -> FloatArray:
    """Times k / rate_hz in [0, duration], with the end point duration always the last one.

    A sample closer than 1e-9 / rate_hz to the end is replaced by the end itself.
    """
    duration = _positive(duration, "duration")
    rate = _positive(rate_hz, "rate_hz")
    count = np.floor(duration * rate + 1e-9)
    if count + 2 > _MAX_SAMPLES:
        raise ValueError(
            f"rate_hz={rate_hz!r} gives more than {_MAX_SAMPLES} samples over {duration} s"
        )
    t = np.arange(int(count) + 1) / rate
    if duration - t[-1] > 1e-9 / rate:
        return np.append(t, duration)
    t[-1] = duration
    return t


def sampled_csv(trajectory: Trajectory, rate_hz: float) -> str:
    """Sampled trajectory as CSV text: ``t,x,y,z,vx,vy,vz,ax,ay,az`` (s, m, m/s, m/s^2).

    Rows at t = k / rate_hz for k = 0, 1, ... and at the end point t = duration, full
    double precision.
    """
    traj = _check_trajectory(trajectory)
    t = sample_times(traj.duration, rate_hz)
    table = np.column_stack([t, traj.evaluate(t), traj.evaluate(t, 1), traj.evaluate(t, 2)])
    return SAMPLED_HEADER + "\n" + _rows(table)
