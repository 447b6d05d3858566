r"""Bernstein polynomials on tau in [0, 1]: the one algebra the planner, verifier and viewer share.

A Bernstein polynomial of degree N with coefficients (control points) c_0..c_N is

.. math::
    p(\tau) = \sum_{k=0}^{N} c_k\, b_{k,N}(\tau), \qquad
    b_{k,N}(\tau) = \binom{N}{k} \tau^k (1-\tau)^{N-k}.

Conventions: the coefficient axis is axis 0 and any trailing axes are components
(``(N+1,)`` is a scalar polynomial, ``(N+1, 3)`` a curve in R^3). Every linear map is also
available as a matrix ``A`` acting on axis 0 (``A @ coeffs``) so that the CasADi planner can
apply it to symbolic control points; the matrices are plain numpy arrays.

Facts used everywhere (docs/math.md, "Problem 1"):

- convex hull: :math:`\min_k c_k \le p(\tau) \le \max_k c_k`, with equality at the ends
  (:math:`p(0) = c_0`, :math:`p(1) = c_N`);
- de Casteljau subdivision shrinks the hull quadratically in the piece width, which is
  what makes the branch-and-bound extremum (:func:`certified_minimum`) converge fast;
- products: the product of degrees M and N has degree M+N with coefficients
  :math:`c_k = \sum_{i+j=k} \binom{M}{i}\binom{N}{j} / \binom{M+N}{k}\, a_i b_j`;
- integral: :math:`\int_0^1 p = \sum_k c_k / (N+1)`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import comb
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Extremum",
    "certified_maximum",
    "certified_maximum_batch",
    "certified_minimum",
    "certified_minimum_batch",
    "coefficient_bounds",
    "derivative",
    "derivative_matrix",
    "dot",
    "elevate",
    "elevation_matrix",
    "evaluate",
    "evaluate_kernel",
    "from_monomial",
    "from_monomial_matrix",
    "integral",
    "product",
    "product_matrix",
    "restrict",
    "restriction_matrix",
    "squared_norm",
    "squared_norm_batch",
    "subdivide",
    "subdivision_matrices",
    "to_monomial",
    "to_monomial_matrix",
    "trajectory_state_kernel",
]

FloatArray = NDArray[np.float64]

# Rounding allowance of the branch-and-bound, in units of eps * max|c| per de Casteljau level:
# each level is a convex combination, so its rounding error is at most ~eps * max|c|.
_EPS = float(np.finfo(np.float64).eps)


# --------------------------------------------------------------------------- validation


def _coeffs(coeffs: ArrayLike, name: str = "coeffs") -> FloatArray:
    c = np.asarray(coeffs, dtype=np.float64)
    if c.ndim == 0 or c.shape[0] == 0:
        raise ValueError(
            f"{name} must have at least one coefficient along axis 0, got shape {c.shape}"
        )
    if not np.all(np.isfinite(c)):
        raise ValueError(f"{name} must be finite")
    return c


def _degree(degree: int, name: str = "degree") -> int:
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 0:
        raise ValueError(f"{name} must be an integer >= 0, got {degree!r}")
    return int(degree)


def _unit_tau(tau: float, name: str = "tau") -> float:
    t = float(tau)
    if not np.isfinite(t) or t < 0.0 or t > 1.0:
        raise ValueError(f"{name} must lie in [0, 1], got {tau!r}")
    return t


def _binomials(n: int) -> FloatArray:
    return np.array([comb(n, k) for k in range(n + 1)], dtype=np.float64)


def _matmul0(matrix: FloatArray, c: FloatArray) -> FloatArray:
    """Apply a matrix to axis 0 of a coefficient array with any trailing component axes."""
    return np.tensordot(matrix, c, axes=(1, 0))


def _readonly(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------- evaluation


def evaluate(coeffs: ArrayLike, tau: ArrayLike) -> FloatArray:
    r"""Evaluate a Bernstein polynomial by de Casteljau's algorithm.

    De Casteljau's recursion :math:`c^{(r)}_k = (1-\tau) c^{(r-1)}_k + \tau c^{(r-1)}_{k+1}`
    uses only convex combinations for tau in [0, 1], so it is numerically stable and exact
    at the ends (:math:`p(0) = c_0`, :math:`p(1) = c_N`). Values of tau outside [0, 1]
    extrapolate the polynomial (with the usual loss of stability).

    Parameters
    ----------
    coeffs : array_like, shape (N+1, *s)
        Bernstein coefficients along axis 0.
    tau : float or array_like, shape (m,)
        Parameter values.

    Returns
    -------
    ndarray, shape (m, *s), or (*s) for a scalar tau.

    Examples
    --------
    >>> evaluate([0.0, 1.0, 0.0], [0.0, 0.5, 1.0])  # 2 tau (1 - tau)
    array([0. , 0.5, 0. ])
    """
    c = _coeffs(coeffs)
    t = np.asarray(tau, dtype=np.float64)
    scalar = t.ndim == 0
    if t.ndim > 1:
        raise ValueError(f"tau must be a float or a 1-D array, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("tau must be finite")
    t = np.atleast_1d(t)
    n = c.shape[0] - 1
    b = np.broadcast_to(c, (t.size, *c.shape)).copy()
    tt = t.reshape((-1, 1) + (1,) * (c.ndim - 1))
    s = 1.0 - tt
    for r in range(1, n + 1):
        b[:, : n - r + 1] = s * b[:, : n - r + 1] + tt * b[:, 1 : n - r + 2]
    out = b[:, 0]
    return out[0] if scalar else out


# --------------------------------------------------------------------------- linear maps


@lru_cache(maxsize=256)
def _derivative_matrix(degree: int) -> FloatArray:
    if degree == 0:
        return _readonly(np.zeros((1, 1)))
    d = np.zeros((degree, degree + 1))
    idx = np.arange(degree)
    d[idx, idx] = -degree
    d[idx, idx + 1] = degree
    return _readonly(d)


def derivative_matrix(degree: int) -> FloatArray:
    r"""Matrix D with ``derivative(c) == D @ c``: :math:`d/d\tau`, (D c)_k = N (c_{k+1} - c_k).

    Parameters
    ----------
    degree : int
        Degree N of the polynomial differentiated.

    Returns
    -------
    ndarray, shape (N, N+1); for N = 0 the (1, 1) zero matrix (the derivative of a
    constant is the degree-0 zero polynomial).
    """
    return _derivative_matrix(_degree(degree)).copy()


def derivative(coeffs: ArrayLike) -> FloatArray:
    r"""Derivative d/dtau: a degree N-1 polynomial with coefficients N (c_{k+1} - c_k).

    For a curve on [0, t*] with tau = t / t*, the time derivative is this divided by t*.

    Parameters
    ----------
    coeffs : array_like, shape (N+1, *s)

    Returns
    -------
    ndarray, shape (N, *s); shape (1, *s) of zeros when N = 0.
    """
    c = _coeffs(coeffs)
    n = c.shape[0] - 1
    if n == 0:
        return np.zeros_like(c)
    return n * np.diff(c, axis=0)


@lru_cache(maxsize=256)
def _elevation_matrix(degree: int, r: int) -> FloatArray:
    n = degree
    e = np.zeros((n + r + 1, n + 1))
    for i in range(n + r + 1):
        for j in range(max(0, i - r), min(n, i) + 1):
            e[i, j] = comb(n, j) * comb(r, i - j) / comb(n + r, i)
    return _readonly(e)


def elevation_matrix(degree: int, r: int = 1) -> FloatArray:
    r"""Matrix of degree elevation from N to N + r (the polynomial is unchanged).

    :math:`E_{ij} = \binom{N}{j}\binom{r}{i-j} / \binom{N+r}{i}`.

    Returns
    -------
    ndarray, shape (N+r+1, N+1)
    """
    return _elevation_matrix(_degree(degree), _degree(r, "r")).copy()


def elevate(coeffs: ArrayLike, r: int = 1) -> FloatArray:
    """Degree elevation by r: the same polynomial written with N + r + 1 coefficients.

    Parameters
    ----------
    coeffs : array_like, shape (N+1, *s)
    r : int
        Number of degrees to add, r >= 0.

    Returns
    -------
    ndarray, shape (N+r+1, *s)
    """
    c = _coeffs(coeffs)
    return _matmul0(_elevation_matrix(c.shape[0] - 1, _degree(r, "r")), c)


def subdivide(coeffs: ArrayLike, tau: float) -> tuple[FloatArray, FloatArray]:
    r"""Split a polynomial at tau into its pieces on [0, tau] and [tau, 1], each on [0, 1].

    The left coefficients are the first entries :math:`c^{(r)}_0` of de Casteljau's triangle
    and the right ones its last entries :math:`c^{(N-k)}_k`.

    Parameters
    ----------
    coeffs : array_like, shape (N+1, *s)
    tau : float in [0, 1]

    Returns
    -------
    left, right : ndarray, shape (N+1, *s) each, with left(u) = p(tau u) and
    right(u) = p(tau + (1 - tau) u).
    """
    c = _coeffs(coeffs)
    t = _unit_tau(tau)
    n = c.shape[0] - 1
    b = c.copy()
    left = [b[0].copy()]
    right = [b[n].copy()]
    for r in range(1, n + 1):
        b[: n - r + 1] = (1.0 - t) * b[: n - r + 1] + t * b[1 : n - r + 2]
        left.append(b[0].copy())
        right.append(b[n - r].copy())
    return np.stack(left), np.stack(right[::-1])


@lru_cache(maxsize=256)
def _subdivision_matrices(degree: int, tau: float) -> tuple[FloatArray, FloatArray]:
    left, right = subdivide(np.eye(degree + 1), tau)
    return _readonly(left), _readonly(right)


def subdivision_matrices(degree: int, tau: float) -> tuple[FloatArray, FloatArray]:
    r"""Matrices (Lm, Rm) with ``subdivide(c, tau) == (Lm @ c, Rm @ c)``.

    :math:`(L_m)_{ij} = b_{j,i}(\tau)`, :math:`(R_m)_{ij} = b_{j-i,N-i}(\tau)`.

    Returns
    -------
    Lm, Rm : ndarray, shape (N+1, N+1) each
    """
    lm, rm = _subdivision_matrices(_degree(degree), _unit_tau(tau))
    return lm.copy(), rm.copy()


def restrict(coeffs: ArrayLike, tau0: float, tau1: float) -> FloatArray:
    r"""Coefficients of the piece on [tau0, tau1], reparametrised to [0, 1].

    Computed by blossoming: the k-th coefficient is the polar form
    :math:`P(\tau_0^{\langle N-k \rangle}, \tau_1^{\langle k \rangle})`, i.e. de Casteljau
    with N-k steps at tau0 and k steps at tau1 (only convex combinations, no division).

    Parameters
    ----------
    coeffs : array_like, shape (N+1, *s)
    tau0, tau1 : float, 0 <= tau0 < tau1 <= 1

    Returns
    -------
    ndarray, shape (N+1, *s): q(u) = p(tau0 + (tau1 - tau0) u).
    """
    c = _coeffs(coeffs)
    t0 = _unit_tau(tau0, "tau0")
    t1 = _unit_tau(tau1, "tau1")
    if not t0 < t1:
        raise ValueError(f"restrict needs tau0 < tau1, got tau0={tau0!r}, tau1={tau1!r}")
    return _matmul0(_restriction_matrix(c.shape[0] - 1, t0, t1), c)


@lru_cache(maxsize=1024)
def _restriction_matrix(degree: int, tau0: float, tau1: float) -> FloatArray:
    n = degree
    # Row k of the result runs de Casteljau on the identity with N-k steps at tau0, k at tau1.
    b = np.broadcast_to(np.eye(n + 1), (n + 1, n + 1, n + 1)).copy()
    k = np.arange(n + 1)
    for r in range(1, n + 1):
        t = np.where(r <= n - k, tau0, tau1)[:, None, None]
        b[:, : n - r + 1] = (1.0 - t) * b[:, : n - r + 1] + t * b[:, 1 : n - r + 2]
    return _readonly(b[:, 0, :].copy())


def restriction_matrix(degree: int, tau0: float, tau1: float) -> FloatArray:
    """Matrix of :func:`restrict`: ``restrict(c, tau0, tau1) == restriction_matrix(N, tau0, tau1) @ c``.

    Returns
    -------
    ndarray, shape (N+1, N+1)
    """
    t0 = _unit_tau(tau0, "tau0")
    t1 = _unit_tau(tau1, "tau1")
    if not t0 < t1:
        raise ValueError(f"restriction_matrix needs tau0 < tau1, got {tau0!r}, {tau1!r}")
    return _restriction_matrix(_degree(degree), t0, t1).copy()


# --------------------------------------------------------------------------- products


@lru_cache(maxsize=256)
def _product_matrix(m: int, n: int) -> FloatArray:
    p = np.zeros((m + n + 1, (m + 1) * (n + 1)))
    bm, bn, bmn = _binomials(m), _binomials(n), _binomials(m + n)
    for i in range(m + 1):
        for j in range(n + 1):
            p[i + j, i * (n + 1) + j] = bm[i] * bn[j] / bmn[i + j]
    return _readonly(p)


def product_matrix(m: int, n: int) -> FloatArray:
    r"""Matrix of the Bernstein product of degrees m and n.

    ``product(a, b) == product_matrix(m, n) @ np.outer(a, b).ravel()`` for scalar a, b:
    :math:`c_k = \sum_{i+j=k} \binom{m}{i}\binom{n}{j}/\binom{m+n}{k}\, a_i b_j`.

    Returns
    -------
    ndarray, shape (m+n+1, (m+1)(n+1))
    """
    return _product_matrix(_degree(m, "m"), _degree(n, "n")).copy()


def product(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Componentwise product of two polynomials (trailing axes broadcast).

    Parameters
    ----------
    a : array_like, shape (M+1, *s)
    b : array_like, shape (N+1, *s)

    Returns
    -------
    ndarray, shape (M+N+1, *s)
    """
    ca = _coeffs(a, "a")
    cb = _coeffs(b, "b")
    m, n = ca.shape[0] - 1, cb.shape[0] - 1
    try:
        trailing = np.broadcast_shapes(ca.shape[1:], cb.shape[1:])
    except ValueError:
        raise ValueError(
            f"a and b must have broadcastable component axes, got {ca.shape[1:]} and {cb.shape[1:]}"
        ) from None
    pad = (1,) * len(trailing)
    sa = ca * _binomials(m).reshape((-1, *pad[: ca.ndim - 1]))
    sb = cb * _binomials(n).reshape((-1, *pad[: cb.ndim - 1]))
    out = np.zeros((m + n + 1, *trailing))
    for i in range(m + 1):
        out[i : i + n + 1] += sa[i] * sb
    return out / _binomials(m + n).reshape((-1, *pad))


def dot(a: ArrayLike, b: ArrayLike) -> FloatArray:
    r"""Scalar polynomial :math:`\langle a(\tau), b(\tau) \rangle` of two vector curves.

    Parameters
    ----------
    a : array_like, shape (M+1, d)
    b : array_like, shape (N+1, d)

    Returns
    -------
    ndarray, shape (M+N+1,)
    """
    ca = _coeffs(a, "a")
    cb = _coeffs(b, "b")
    if ca.ndim != 2 or cb.ndim != 2 or ca.shape[1] != cb.shape[1]:
        raise ValueError(
            f"a and b must have shapes (M+1, d) and (N+1, d) with one d, got {ca.shape}, {cb.shape}"
        )
    return product(ca, cb).sum(axis=1)


def squared_norm(coeffs: ArrayLike) -> FloatArray:
    r"""Squared norm :math:`\|c(\tau)\|^2` of a curve (sum over all trailing axes), degree 2N.

    Parameters
    ----------
    coeffs : array_like, shape (N+1, *s)

    Returns
    -------
    ndarray, shape (2N+1,)
    """
    c = _coeffs(coeffs)
    p = product(c, c)
    return p.reshape(p.shape[0], -1).sum(axis=1)


def squared_norm_batch(coeffs: ArrayLike) -> FloatArray:
    """Squared norms of many curves at once.

    Parameters
    ----------
    coeffs : array_like, shape (m, N+1, d)

    Returns
    -------
    ndarray, shape (m, 2N+1): row p is ``squared_norm(coeffs[p])``.
    """
    c = np.asarray(coeffs, dtype=np.float64)
    if c.ndim != 3 or c.shape[1] == 0:
        raise ValueError(f"coeffs must have shape (m, N+1, d), got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError("coeffs must be finite")
    n = c.shape[1] - 1
    gram = np.einsum("pic,pjc->pij", c, c).reshape(c.shape[0], -1)
    return gram @ _product_matrix(n, n).T


def integral(coeffs: ArrayLike) -> FloatArray:
    r"""Integral over [0, 1]: :math:`\int_0^1 p = \sum_k c_k / (N+1)`.

    Parameters
    ----------
    coeffs : array_like, shape (N+1, *s)
        Bernstein coefficients along axis 0.

    Returns
    -------
    ndarray, shape (*s) (a 0-d array for a scalar polynomial)

    Examples
    --------
    >>> float(integral([0.0, 1.0, 0.0]))  # int_0^1 2 tau (1 - tau) dtau
    0.3333333333333333
    """
    c = _coeffs(coeffs)
    return c.sum(axis=0) / c.shape[0]


def coefficient_bounds(coeffs: ArrayLike) -> tuple[FloatArray, FloatArray]:
    r"""Convex-hull bounds :math:`\min_k c_k \le p(\tau) \le \max_k c_k` for tau in [0, 1].

    Returns
    -------
    lo, hi : ndarray, shape (*s) each
    """
    c = _coeffs(coeffs)
    return c.min(axis=0), c.max(axis=0)


# --------------------------------------------------------------------------- monomial basis


@lru_cache(maxsize=256)
def _to_monomial_matrix(degree: int) -> FloatArray:
    n = degree
    m = np.zeros((n + 1, n + 1))
    for k in range(n + 1):
        for j in range(k + 1):
            m[k, j] = comb(n, k) * comb(k, j) * (-1.0) ** (k - j)
    return _readonly(m)


@lru_cache(maxsize=256)
def _from_monomial_matrix(degree: int) -> FloatArray:
    n = degree
    m = np.zeros((n + 1, n + 1))
    for j in range(n + 1):
        for k in range(j + 1):
            m[j, k] = comb(j, k) / comb(n, k)
    return _readonly(m)


def to_monomial_matrix(degree: int) -> FloatArray:
    r"""Matrix M with a = M c, a the ascending power coefficients: p = sum_k a_k tau^k.

    :math:`M_{kj} = \binom{N}{k}\binom{k}{j}(-1)^{k-j}` for j <= k. Ill-conditioned for
    large N (entries grow like 3^N): use it for interfacing, not for computing.
    """
    return _to_monomial_matrix(_degree(degree)).copy()


def from_monomial_matrix(degree: int) -> FloatArray:
    r"""Inverse of :func:`to_monomial_matrix`: :math:`c_j = \sum_{k \le j} \binom{j}{k} / \binom{N}{k}\, a_k`."""
    return _from_monomial_matrix(_degree(degree)).copy()


def to_monomial(coeffs: ArrayLike) -> FloatArray:
    """Ascending monomial coefficients a (p = sum_k a_k tau^k) of a Bernstein polynomial.

    Returns
    -------
    ndarray, shape (N+1, *s), ready for ``numpy.polynomial.polynomial.polyval``.
    """
    c = _coeffs(coeffs)
    return _matmul0(_to_monomial_matrix(c.shape[0] - 1), c)


def from_monomial(mono: ArrayLike) -> FloatArray:
    """Bernstein coefficients of the polynomial sum_k a_k tau^k (ascending powers, degree = len - 1)."""
    a = _coeffs(mono, "mono")
    return _matmul0(_from_monomial_matrix(a.shape[0] - 1), a)


# --------------------------------------------------------------------------- certified extrema


@dataclass(frozen=True)
class Extremum:
    """A certified interval for the extremum of a scalar polynomial on [0, 1].

    Attributes
    ----------
    lower, upper : float
        lower <= true extremum <= upper.
    tau : float
        Parameter where the point value bounding the extremum was attained (the upper bound
        of a minimum, the lower bound of a maximum): a witness.
    """

    lower: float
    upper: float
    tau: float

    @property
    def width(self) -> float:
        """upper - lower."""
        return self.upper - self.lower


def _batch_tol(tol: ArrayLike, m: int) -> FloatArray:
    t = np.asarray(tol, dtype=np.float64)
    if t.ndim > 1 or (t.ndim == 1 and t.shape[0] != m):
        raise ValueError(f"tol must be a float or an array of shape ({m},), got shape {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(t <= 0.0):
        raise ValueError(f"tol must be finite and > 0, got {tol!r}")
    return np.broadcast_to(t, (m,)).copy()


def certified_minimum_batch(
    coeffs: ArrayLike,
    tol: ArrayLike = 1e-6,
    *,
    max_depth: int = 52,
    max_boxes: int = 4096,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    r"""Certified minima of many scalar polynomials on [0, 1], by branch and bound.

    Every polynomial starts as one box [0, 1]. A box's lower bound is the least of its
    Bernstein coefficients (convex hull); the upper bound of a polynomial is the least point
    value seen so far (box ends are exact values c_0, c_N; each bisection adds the midpoint).
    A box whose lower bound is within tol of the current upper bound is settled, and the rest
    are bisected by de Casteljau at 1/2 (hull error shrinks like width^2). All boxes of all
    polynomials are processed together as one array.

    The lower bound subtracts an allowance for rounding of (levels + 1) * N * eps * max|c|
    (each de Casteljau level is a convex combination), so it is sound in floating point for
    the given coefficients. For the same reason a requested tol below the floating-point
    resolution 4 (max_depth + 1) N eps max|c| is raised to it.

    Parameters
    ----------
    coeffs : array_like, shape (m, N+1)
        One scalar polynomial per row.
    tol : float or array_like, shape (m,)
        Requested width upper - lower per polynomial, > 0.
    max_depth : int
        Most bisection levels.
    max_boxes : int
        Most live boxes per polynomial (a guard for plateaus flatter than tol over a wide
        range). A polynomial that reaches either limit stops refining: its interval stays
        valid but may be wider than tol.

    Returns
    -------
    lower, upper, tau : ndarray, shape (m,) each
        lower <= min_{[0,1]} p <= upper = p(tau).
    """
    c = np.asarray(coeffs, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] == 0:
        raise ValueError(f"coeffs must have shape (m, N+1), got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError("coeffs must be finite")
    max_depth = _degree(max_depth, "max_depth")
    m, n1 = c.shape
    n = n1 - 1
    max_boxes = _degree(max_boxes, "max_boxes")
    scale = np.abs(c).max(axis=1) if m else np.zeros(0)
    resolution = 4.0 * (max_depth + 1) * max(n, 1) * _EPS * scale
    tol_arr = np.maximum(_batch_tol(tol, m), resolution)
    lm, rm = _subdivision_matrices(n, 0.5)
    lmt, rmt = lm.T.copy(), rm.T.copy()

    first_is_min = c[:, 0] <= c[:, n]
    upper = np.where(first_is_min, c[:, 0], c[:, n])
    tau = np.where(first_is_min, 0.0, 1.0)
    settled = np.full(m, np.inf)

    owner = np.arange(m)
    start = np.zeros(m)
    box = c.copy()
    for depth in range(max_depth + 1):
        if box.shape[0] == 0:
            break
        allowance = (depth + 1) * max(n, 1) * _EPS * scale[owner]
        box_lower = box.min(axis=1) - allowance
        active = box_lower < upper[owner] - tol_arr[owner]
        if depth == max_depth:
            active[:] = False
        crowded = np.bincount(owner[active], minlength=m) > max_boxes // 2
        active &= ~crowded[owner]
        done = ~active
        np.minimum.at(settled, owner[done], box_lower[done])
        if not active.any():
            break
        box, owner, start = box[active], owner[active], start[active]
        half = 0.5**depth / 2.0
        left = box @ lmt
        right = box @ rmt
        mid_value = left[:, n]
        mid_tau = start + half
        best = np.full(m, np.inf)
        np.minimum.at(best, owner, mid_value)
        improved = best < upper
        hit = (mid_value == best[owner]) & improved[owner]
        tau[owner[hit]] = mid_tau[hit]
        upper = np.where(improved, best, upper)
        box = np.concatenate([left, right])
        owner = np.concatenate([owner, owner])
        start = np.concatenate([start, start + half])
    lower = np.minimum(settled, upper)
    return lower, upper, tau


def certified_maximum_batch(
    coeffs: ArrayLike,
    tol: ArrayLike = 1e-6,
    *,
    max_depth: int = 52,
    max_boxes: int = 4096,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Certified maxima of many scalar polynomials: the minima of -p.

    Returns
    -------
    lower, upper, tau : ndarray, shape (m,) each
        p(tau) = lower <= max_{[0,1]} p <= upper.
    """
    lo, hi, tau = certified_minimum_batch(
        -np.asarray(coeffs, dtype=np.float64), tol, max_depth=max_depth, max_boxes=max_boxes
    )
    return -hi, -lo, tau


def _single(coeffs: ArrayLike) -> FloatArray:
    c = _coeffs(coeffs)
    if c.ndim != 1:
        raise ValueError(f"coeffs must be a scalar polynomial of shape (N+1,), got {c.shape}")
    return c[None, :]


def certified_minimum(coeffs: ArrayLike, tol: float = 1e-6) -> Extremum:
    """Certified minimum of a scalar Bernstein polynomial on [0, 1] (see :func:`certified_minimum_batch`).

    Parameters
    ----------
    coeffs : array_like, shape (N+1,)
    tol : float
        Requested width upper - lower, > 0.

    Returns
    -------
    Extremum
        lower <= min p <= upper = p(tau), upper - lower <= tol (unless tol is below the
        floating-point rounding allowance).
    """
    lo, hi, tau = certified_minimum_batch(_single(coeffs), tol)
    return Extremum(float(lo[0]), float(hi[0]), float(tau[0]))


def certified_maximum(coeffs: ArrayLike, tol: float = 1e-6) -> Extremum:
    """Certified maximum of a scalar Bernstein polynomial on [0, 1].

    Returns
    -------
    Extremum
        p(tau) = lower <= max p <= upper, upper - lower <= tol.
    """
    lo, hi, tau = certified_maximum_batch(_single(coeffs), tol)
    return Extremum(float(lo[0]), float(hi[0]), float(tau[0]))


# --------------------------------------------------------------------------- numba kernels

#: the compiled kernels, in :mod:`fleetsync.geometry.bernstein_kernels`: imported (with numba)
#: on first use, so that the algebra does not load numba
_KERNELS = ("evaluate_core", "evaluate_kernel", "trajectory_state_core", "trajectory_state_kernel")

if TYPE_CHECKING:
    # the cores are outside __all__: ``x as x`` re-exports them (mission.closed_loop imports them)
    from fleetsync.geometry.bernstein_kernels import evaluate_core as evaluate_core
    from fleetsync.geometry.bernstein_kernels import evaluate_kernel, trajectory_state_kernel
    from fleetsync.geometry.bernstein_kernels import trajectory_state_core as trajectory_state_core


def __getattr__(name: str) -> object:
    if name in _KERNELS:
        from fleetsync.geometry import bernstein_kernels

        return getattr(bernstein_kernels, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
