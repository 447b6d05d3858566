r"""Independent numpy re-check of the coordination certificates, in the original coordinates.

Nothing here uses the solver code of :mod:`fleetsync.verify.sdp`, :mod:`fleetsync.verify.sdp_full` or
:mod:`fleetsync.verify.sdp_reduced`: the error dynamics are rebuilt from the schedule and the gains,

.. math::
    A(t) = \begin{bmatrix} 0 & Q \\ -a L(t) Q^T & -b I \end{bmatrix}, \quad
    B = \begin{bmatrix} 0 \\ -I \end{bmatrix} \quad\text{on } x_{TC} = [\xi; z],

(and F(t) = -(a/b) Q L(t) Q^T for (28)), and the constants a certificate proves are
recomputed from its knot matrices alone (:func:`recheck_system`, on any piecewise-constant
system: :mod:`fleetsync.verify.recheck_blocks` runs it in block coordinates): each LMI at every
knot gives, through a generalised eigenvalue, the largest rate (or c3) it holds for; a
certificate is valid only if those are at least what it claims, and the numbers reported are
the recomputed ones.

Knot conditions checked (K intervals [t_k, t_{k+1}], every switching time must be a knot):

- sampled: W_k >= e^{2 lambda h_k} F_k^T W_{k+1} F_k with F_k = e^{A_k h_k} (W_K := W_0 when
  periodic), terminal: A_T^T W_K + W_K A_T + 2 lambda W_K <= 0. Then
  kappa1 = sqrt(lambda_max W_0) max_k sup_{tau <= h_k} ||e^{(A_k + lambda) tau} W_k^{-1/2}||
  (the terminal tail contributes ||W_K^{-1/2}||), by an enclosure of the sup whose growth
  bound holds for that 2-norm function (:func:`enclose`);
- pwl: (W_{k+1} - W_k)/h_k + A_k^T W_e + W_e A_k + 2 lambda W_e <= 0 at e = k, k+1;
  kappa1 = sqrt(c2/c1) with c1, c2 the extreme eigenvalues at the knots (W affine: they
  are attained there);
- gain, sampled: with x(0) = 0 and ||alpha|| <= 1, r_k >= ||x(t_k)||_{W_k} obeys
  r_{k+1} <= e^{-lambda_u h_k} r_k + g_k, and between knots
  ||x|| <= sup ||e^{A_k tau} W_k^{-1/2}|| r_k + g'_k: kappa2 is the largest of these bounds
  (periodic: the fixed point of the recursion over a period). g_k bounds
  ||W_{k+1}^{1/2} int_0^{h_k} e^{A_k(h_k-s)} B alpha(s) ds|| by the smaller of
  int_0^{h_k} ||W_{k+1}^{1/2} e^{A_k s} B|| ds and sqrt(h_k lambda_max(W_{k+1}^{1/2} G_k
  W_{k+1}^{1/2})), G_k = int_0^{h_k} e^{A_k s} B B^T e^{A_k^T s} ds (Cauchy-Schwarz:
  u^T int M alpha <= (u^T int M M^T u)^{1/2} (int ||alpha||^2)^{1/2}); g'_k likewise with
  W = I, and G_tau <= G_{h_k} for tau <= h_k (:func:`forced_gramian`);
- gain, pwl: [[M, W B], [B^T W, -sigma I]] <= 0 with M = W' + A^T W + W A + 2 lambda_u W at both
  ends: sigma >= lambda_max(B^T W (-M)^{-1} W B), kappa2 = sqrt(sigma / (2 lambda_u c1_u));
- (28), sampled: P_k - E_k P_{k+1} E_k >= c3 G_k with E_k = e^{F_k h_k}, G_k = int_0^{h_k} E^2;
  c1, c2 from closed-form bounds between knots (F is symmetric); pwl: -(P' + F P + P F) >= c3 I
  at both ends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from fleetsync.coordination.graphs import q_matrix
from fleetsync.verify.certificate import LaplacianSchedule, RecheckReport

__all__ = [
    "BlockKnots",
    "GainClaim",
    "Perturbation",
    "System",
    "drift",
    "dynamics_matrix",
    "enclose",
    "forced_gramian",
    "inverse_sqrt",
    "metric_delta",
    "recheck_full_state",
    "recheck_reduced",
    "recheck_system",
]

FloatArray = NDArray[np.float64]
_EPS = float(np.finfo(np.float64).eps)
_REL_CLAIM = 1e-6  # a claim may exceed the recomputed value by this relative amount only


def _sym(x: FloatArray) -> FloatArray:
    return 0.5 * (x + np.swapaxes(x, -1, -2))


def _interval_laplacians(
    schedule: LaplacianSchedule, knot_times: FloatArray, failures: list[str]
) -> FloatArray | None:
    """Laplacian in force on each knot interval; None (with a failure) if the grid is unfit."""
    t = schedule.switch_times
    kt = np.asarray(knot_times, dtype=float)
    if kt.ndim != 1 or kt.size < 2 or np.any(np.diff(kt) <= 0):
        failures.append("knot times must be strictly increasing")
        return None
    scale = max(1.0, t[-1])
    if abs(kt[0] - t[0]) > 1e-12 * scale or abs(kt[-1] - t[-1]) > 1e-12 * scale:
        failures.append(f"knots must span [{t[0]:g}, {t[-1]:g}] s")
        return None
    missing = [s for s in t if np.abs(kt - s).min() > 1e-12 * scale]
    if missing:
        failures.append(
            f"switching time {missing[0]:g} s is not a knot (A must be constant on intervals)"
        )
        return None
    mid = 0.5 * (kt[1:] + kt[:-1])
    seg = np.clip(np.searchsorted(t, mid, side="right") - 1, 0, schedule.num_intervals - 1)
    return schedule.laplacians[seg]


def dynamics_matrix(lap: FloatArray, a: float, b: float, q: FloatArray) -> FloatArray:
    """A = [[0, Q], [-a L Q^T, -b I]] of the error dynamics on [xi; z], rebuilt here (2n-1)."""
    n = lap.shape[0]
    out = np.zeros((2 * n - 1, 2 * n - 1))
    out[: n - 1, n - 1 :] = q
    out[n - 1 :, : n - 1] = -a * lap @ q.T
    out[n - 1 :, n - 1 :] = -b * np.eye(n)
    return out


def _gen_max(m: FloatArray, w: FloatArray) -> float:
    """Largest generalised eigenvalue of (m, w), w positive definite; inflated for rounding."""
    w = _sym(w)
    m = _sym(m)
    ev_w = np.linalg.eigvalsh(w)
    val = float(sla.eigh(m, w, eigvals_only=True)[-1])
    # backward-stable Cholesky reduction: |error| <~ c m eps (||M|| / lambda_min(W) + |val| cond(W))
    cond = ev_w[-1] / ev_w[0]
    err = 64.0 * _EPS * w.shape[0] * (np.linalg.norm(m, 2) / ev_w[0] + abs(val) * cond)
    return val + err


def inverse_sqrt(w: FloatArray) -> FloatArray:
    """W^{-1/2} of a symmetric positive definite W (eigendecomposition)."""
    ev, v = np.linalg.eigh(_sym(w))
    return (v / np.sqrt(ev)) @ v.T


def _sqrt(w: FloatArray) -> FloatArray:
    ev, v = np.linalg.eigh(_sym(w))
    return (v * np.sqrt(ev)) @ v.T


def _metric_growth(a_mat: FloatArray, w: FloatArray) -> float:
    """Growth rate of ||x||_W along x' = A x (log norm of A in the W metric)."""
    return float(sla.eigh(_sym(w @ a_mat), _sym(w), eigvals_only=True)[-1])


@dataclass(frozen=True, eq=False)
class Perturbation:
    r"""Bounds ||E_k||_2 <= delta_k of an unknown perturbation of the A_k the re-check is given.

    The block path (:mod:`fleetsync.verify.recheck_blocks`) re-checks a block-diagonal D_k and
    carries the true A_k = D_k + E_k through these allowances (:func:`drift`).

    Attributes
    ----------
    delta : ndarray, shape (K,)
        Bound of ||E_k||_2 on each knot interval (1/s).
    delta_terminal : float
        The same for the terminal matrix A_T (1/s).
    """

    delta: FloatArray
    delta_terminal: float


def metric_delta(w: FloatArray, delta: float) -> float:
    """||W^{1/2} E W^{-1/2}||_2 <= sqrt(cond W) ||E||_2: a perturbation's size in the W metric."""
    if delta == 0.0:
        return 0.0
    ev = np.linalg.eigvalsh(_sym(w))
    return math.sqrt(ev[-1] / ev[0]) * delta * (1.0 + 64.0 * _EPS * w.shape[0])


def drift(a_mat: FloatArray, w: FloatArray, h: float, delta: float, shift: float = 0.0) -> float:
    r"""phi >= sup_{tau <= h} ||W^{1/2} (e^{(A+E) tau} - e^{A tau}) W^{-1/2}||_2, any ||E||_2 <= delta.

    Variation of constants, Delta(tau) = e^{(A+E) tau} - e^{A tau} = int_0^tau e^{(A+E)(tau-s)}
    E e^{A s} ds. In the metric ||x||_W, with F >= sup_{tau <= h} ||e^{A tau}||_W (enclosed,
    :func:`enclose`), d_W = ||W^{1/2} E W^{-1/2}|| <= sqrt(cond W) delta and
    phi(tau) = sup_{sigma <= tau} ||Delta(sigma)||_W, ||e^{(A+E)(tau-s)}||_W <= F + phi(tau), so

    .. math::
        \phi(\tau) \le \tau\, d_W\, F\, (F + \phi(\tau))
        \;\Rightarrow\; \phi(h) \le \frac{h\, d_W F^2}{1 - h\, d_W F}
        \quad (h\, d_W F < 1).

    (A Groenwall bound with the log norm of A in the W metric, e^{mu_W h}, is e^{39} too
    large on a 0.65 s interval of a 100-vehicle all-to-all network.) With ``shift`` = gamma
    the same is done for A + gamma I (the same E): then ||Delta(tau)||_W <= e^{-gamma tau}
    phi_gamma, which keeps the allowance relative to a flow that decays over a long interval
    (12.6 s at rate 2: e^{-25}, below an absolute phi_0 of 1e-12). 0 for delta = 0 (the
    full-coordinate re-check); inf when h d_W F >= 1/2.
    """
    d_w = metric_delta(w, delta)
    if d_w == 0.0:
        return 0.0
    root = _sqrt(w)
    shifted = a_mat + shift * np.eye(a_mat.shape[0])
    f_sup, _ = enclose(shifted, h, root, inverse_sqrt(w), 0.1, refine="sup")
    x = h * d_w * f_sup
    if not x < 0.5:
        return math.inf
    return h * d_w * f_sup * f_sup / (1.0 - x)


def _shifts(rate: float) -> tuple[float, ...]:
    """The decay rates gamma tried in :func:`drift` for a flow decaying at ``rate`` (1/s)."""
    return (0.0,) if not rate > 0.0 else (0.0, 0.5 * rate, 0.9 * rate)


_NEGLIGIBLE = 1e-9  # an allowance this small beside what it is added to: no further gamma tried


def _end_drift(
    a_mat: FloatArray, w: FloatArray, h: float, delta: float, rate: float, scale: float
) -> float:
    """min over gamma of e^{-gamma h} phi_gamma >= ||W^{1/2} Delta(h) W^{-1/2}|| (:func:`drift`).

    The gammas are tried in turn (0 first) until one gives at most 1e-9 ``scale`` (each is a
    valid bound: the minimum of those tried is one); an enclosure per gamma is the cost.
    """
    best = math.inf
    for g in _shifts(rate):
        best = min(best, math.exp(-g * h) * drift(a_mat, w, h, delta, g))
        if best <= _NEGLIGIBLE * scale:
            break
    return best


Refine = Literal["sup", "integral", "both"]


def enclose(
    a_mat: FloatArray,
    h: float,
    left: FloatArray | None,
    right: FloatArray,
    rel_tol: float,
    max_points: int = 4096,
    *,
    refine: Refine = "both",
    target: float | None = None,
) -> tuple[float, float]:
    r"""Upper bounds of sup and integral over [0, h] of f(s) = ||L e^{A s} R||_2 (L = I if None).

    Growth bound. For 0 <= e, e^{A s} commutes with e^{A e}, so a step can be split off on
    either side:

    .. math::
        L e^{A(s+e)} R = (L e^{Ae} L^{-1})(L e^{A s} R) = (L e^{A s} R)(R^{-1} e^{Ae} R),

    the second for square invertible R. Hence f(s + e) <= f(s) ||L e^{Ae} L^{-1}||_2 and
    f(s + e) <= f(s) ||R^{-1} e^{Ae} R||_2. Each factor is the norm of e^{Ae} in a metric
    ||x||_M = sqrt(x^T M x): M = L^T L for the left one, M = R^{-T} R^{-1} for the right one
    (x = R y). Along x' = A x, d/dt ||x||_M^2 = 2 x^T sym(M A) x <= 2 mu_M ||x||_M^2 with
    mu_M = lambda_max(M^{-1/2} sym(M A) M^{-1/2}), the log norm of A in that metric, so by
    Groenwall the factor is <= e^{mu_M e}. Both are valid; the smaller mu is used (for the
    decay function ||e^{(A+lambda)s} W_k^{-1/2}|| the right one, M = W_k; for the gain
    integrand ||W^{1/2} e^{As} B|| the left one, M = W). With g = max(mu, 0), on a cell
    [s_c, s_c + w_c]:

    .. math::
        \sup_{cell} f <= f(s_c) e^{g w_c}, \qquad
        \int_{cell} f <= f(s_c) (e^{g w_c} - 1) / g \quad (f(s_c) w_c \text{ if } g = 0).

    Branch and bound. [0, h] starts as 8 equal cells; a cell is halved (its midpoint
    y = e^{A w/2} y(s_c), one cached exponential per depth) while it can raise the answer:
    for the sup, while its bound exceeds (1 + rel_tol) x the largest f evaluated (a lower
    bound of the sup, so the answer is within rel_tol of it); for the integral, while the
    bounds exceed the left sums sum_c f(s_c) w_c by more than rel_tol of them in total (the
    cells with the largest share of the excess first). ``refine`` says which of the two
    drives the splitting; the other is returned too, a valid but looser bound. A ``target``
    (another upper bound of the integral the caller has) stops the integral's refinement
    once the left sums reach it: the enclosure would not come below it. Where f is
    far below its maximum, the cells stay wide: a 2-norm (an SVD) per evaluated point is the
    cost, and a uniform grid fine enough everywhere needs several times more of them.
    At most ``max_points`` evaluations (the bounds are then looser, still upper bounds).
    Every norm is inflated for the rounding of the products of step matrices (a relative
    64 N m eps, N the number of points evaluated, at least the length of any product).

    Returns
    -------
    (sup_bound, integral_bound) : tuple of float
    """
    m = a_mat.shape[0]
    metric = np.eye(m) if left is None else left.T @ left
    growth = _metric_growth(a_mat, metric)
    if right.shape[0] == right.shape[1] and np.linalg.cond(right) < 1e12:
        r_inv = np.linalg.inv(right)
        growth = min(growth, _metric_growth(a_mat, r_inv.T @ r_inv))
    g = max(growth, 0.0)

    def norms(ys: FloatArray) -> FloatArray:
        return np.linalg.norm(ys if left is None else left @ ys, ord=2, axis=(1, 2))

    cells0 = 8
    width0 = h / cells0
    steps = [sla.expm(a_mat * width0)]  # steps[d] = e^{A width0 / 2^d}
    grid = np.empty((cells0 + 1, *right.shape))
    grid[0] = right
    for j in range(cells0):
        grid[j + 1] = steps[0] @ grid[j]
    f_grid = norms(grid)
    best = float(f_grid.max())  # f at evaluated points: a lower bound of the sup
    # the cells' points y(s_c), in a buffer that doubles when full: appending to a stack of
    # full-size matrices with np.concatenate copied all of them on every round
    ys = np.empty((4 * cells0, *right.shape))
    ys[:cells0] = grid[:-1]
    size = cells0
    f, depth = f_grid[:-1], np.zeros(cells0, dtype=np.int64)
    evaluated = cells0 + 1

    def bounds(
        f: FloatArray, depth: NDArray[np.int64]
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        width = width0 * np.exp2(-depth.astype(float))
        sup_c = f * np.exp(g * width)
        int_c = f * (np.expm1(g * width) / g if g > 0.0 else width)
        return sup_c, int_c, f * width

    while True:
        sup_c, int_c, left_sum = bounds(f, depth)
        split = np.zeros(f.size, dtype=bool)
        if refine in ("sup", "both"):
            split |= sup_c > best * (1.0 + rel_tol)
        if refine in ("integral", "both"):
            slack = int_c - left_sum
            allowed = rel_tol * float(left_sum.sum())
            beaten = target is not None and float(left_sum.sum()) >= target
            if float(slack.sum()) > allowed and not beaten:
                split |= slack > allowed / f.size
        count = int(split.sum())
        if count == 0 or evaluated + count > max_points:
            break
        d_new = depth[split] + 1
        while len(steps) <= int(d_new.max()):
            steps.append(sla.expm(a_mat * (width0 * 2.0 ** -len(steps))))
        if size + count > ys.shape[0]:
            grown = np.empty((max(2 * ys.shape[0], size + count), *right.shape))
            grown[:size] = ys[:size]
            ys = grown
        src = ys[:size][split]
        mids = ys[size : size + count]
        for d in np.unique(d_new):
            sel = d_new == d
            mids[sel] = steps[int(d)] @ src[sel]
        f_mid = norms(mids)
        size += count
        evaluated += count
        best = max(best, float(f_mid.max()))
        f = np.concatenate([f, f_mid])
        depth[split] += 1
        depth = np.concatenate([depth, d_new])
    rounding = 1.0 + 64.0 * _EPS * m * (evaluated + 1)
    return float(sup_c.max()) * rounding, float(int_c.sum()) * rounding


def forced_gramian(a_mat: FloatArray, h: float, b_mat: FloatArray) -> tuple[FloatArray, float]:
    r"""G = int_0^h e^{A s} B B^T e^{A^T s} ds, and a bound on the 2-norm of its rounding error.

    On a step delta = h / 2^j with ||A||_1 delta <= 1/2, Van Loan's exponential

    .. math::
        \exp\left(\begin{bmatrix} -A & B B^T \\ 0 & A^T \end{bmatrix} \delta\right)
        = \begin{bmatrix} e^{-A\delta} & X \\ 0 & e^{A^T\delta} \end{bmatrix},
        \quad G_\delta = e^{A \delta} X,

    then j doublings G_{2 delta} = G_delta + e^{A delta} G_delta e^{A^T delta} (PSD sums, no
    cancellation, where Van Loan on the whole of a long interval would subtract growing
    exponentials). The error bound is 64 m (j + 2) eps ||G||_2.
    """
    m = a_mat.shape[0]
    norm1 = float(np.abs(a_mat).sum(axis=0).max())
    halvings = max(0, math.ceil(math.log2(max(norm1 * h / 0.5, 1.0))))
    delta = h / 2.0**halvings
    block = np.zeros((2 * m, 2 * m))
    block[:m, :m] = -a_mat
    block[:m, m:] = b_mat @ b_mat.T
    block[m:, m:] = a_mat.T
    big = sla.expm(block * delta)
    flow = big[m:, m:].T  # e^{A delta}
    gram = _sym(flow @ big[:m, m:])
    for _ in range(halvings):
        gram = _sym(gram + flow @ gram @ flow.T)
        flow = flow @ flow
    err = 64.0 * m * (halvings + 2) * _EPS * float(np.linalg.norm(gram, 2))
    return gram, err


def _forced_bound(gram: FloatArray, err: float, h: float, left: FloatArray | None) -> float:
    """sqrt(h lambda_max(L G L^T)) >= ||L int_0^h e^{A(h-s)} B alpha ds|| for ||alpha|| <= 1."""
    lg = gram if left is None else left @ gram @ left.T
    scale = 1.0 if left is None else float(np.linalg.norm(left, 2)) ** 2
    top = float(np.linalg.eigvalsh(_sym(lg))[-1])
    return math.sqrt(h * max(top + err * scale + 64.0 * _EPS * lg.shape[0] * abs(top), 0.0))


def _fail(form: str, failures: list[str]) -> RecheckReport:
    nan = math.nan
    return RecheckReport(False, form, nan, nan, nan, nan, nan, nan, nan, tuple(failures))


def _check_knots(
    w: FloatArray, k_int: int, m: int, name: str, failures: list[str]
) -> FloatArray | None:
    w = np.asarray(w, dtype=float)
    if w.shape != (k_int + 1, m, m):
        failures.append(f"{name} must have shape {(k_int + 1, m, m)}, got {w.shape}")
        return None
    if not np.all(np.isfinite(w)):
        failures.append(f"{name} has non-finite entries")
        return None
    scale = max(1.0, float(np.abs(w).max()))
    if np.abs(w - np.swapaxes(w, 1, 2)).max() > 1e-9 * scale:
        failures.append(f"{name} is not symmetric")
        return None
    w = _sym(w)
    ev = np.linalg.eigvalsh(w)[:, 0]
    if ev.min() <= 0:
        k = int(np.argmin(ev))
        failures.append(f"{name}[{k}] is not positive definite (lambda_min = {ev[k]:.3g})")
        return None
    return w


# ---------------------------------------------------------------------------- full state


@dataclass(frozen=True, eq=False)
class BlockKnots:
    r"""W at the knots in block coordinates: S^T blockdiag(W_g for each copy of g, w_mean) S.

    The transform S and the groups are those of :mod:`fleetsync.verify.recheck_blocks`, which
    re-checks a certificate given in this form.

    Attributes
    ----------
    ells : ndarray, shape (G, S)
        Each group's eigenvalue sequence ell(t) of Lbar over the schedule intervals (a
        Laplacian eigenvalue); a copy belongs to the group whose sequence it matches.
    w : ndarray, shape (G, K+1, 2, 2)
        The group's W block at each knot, on (xi_i, z_i) = (u_i^T xi, u_i^T Q z).
    mean : ndarray, shape (K+1,)
        The weight of the mean-speed mode 1^T z / sqrt(n).
    """

    ells: FloatArray
    w: FloatArray
    mean: FloatArray


@dataclass(frozen=True, eq=False)
class GainClaim:
    r"""The gain certificate a full-state certificate claims, for :func:`recheck_full_state`.

    Nothing is checked here: the re-check reports what is wrong with a claim as a failure.

    Attributes
    ----------
    rate : float
        lambda_u, the claimed rate of the gain certificate (1/s).
    w_knots : array_like, shape (K+1, 2n-1, 2n-1)
        Its matrices at the knots.
    form : {"sampled", "pwl"}, optional
        Its form (default: the decay certificate's); the two bounds are independent (the
        response is the sum of the free and the forced one), so the forms may differ.
    sigma : float, optional
        The claimed sigma of the "pwl" gain LMI; None: recomputed from W.
    blocks : BlockKnots, optional
        The same W in block coordinates (a hint for
        :func:`fleetsync.verify.recheck_blocks.recheck_with_blocks`).
    """

    rate: float
    w_knots: ArrayLike
    form: str | None = None
    sigma: float | None = None
    blocks: BlockKnots | None = None


def recheck_full_state(
    schedule: LaplacianSchedule,
    a: float,
    b: float,
    *,
    form: str,
    knot_times: ArrayLike,
    w_knots: ArrayLike,
    rate: float,
    gain: GainClaim | None = None,
    rel_tol: float = 5e-3,
) -> RecheckReport:
    r"""Re-check a full-state certificate (module docstring) in the coordinates [xi; z].

    Parameters
    ----------
    schedule : LaplacianSchedule
    a, b : float
        Gains of (20).
    form : {"sampled", "pwl"}
    knot_times : array_like, shape (K+1,)
        Knots (s); every switching time must be one.
    w_knots : array_like, shape (K+1, 2n-1, 2n-1)
        W at the knots.
    rate : float
        Claimed decay rate (1/s).
    gain : GainClaim, optional
        The gain certificate; kappa2 is NaN without it.
    rel_tol : float
        Relative looseness allowed in the enclosures of sup and integral norms.

    Returns
    -------
    RecheckReport
        rate = min(claimed, recomputed); valid iff every matrix is positive definite, the
        recomputed rate is at least (1 - 1e-6) x the claim and, if given, the gain
        certificate holds.
    """
    gain_form = None if gain is None else gain.form
    failures: list[str] = []
    if form not in ("sampled", "pwl") or gain_form not in (None, "sampled", "pwl"):
        return _fail(str(form), [f"unknown form {form!r} / gain form {gain_form!r}"])
    kt = np.asarray(knot_times, dtype=float)
    laps = _interval_laplacians(schedule, kt, failures)
    if laps is None:
        return _fail(form, failures)
    n = schedule.n
    q = q_matrix(n)
    h = np.diff(kt)
    k_int = h.size
    m = 2 * n - 1
    w = _check_knots(np.asarray(w_knots), k_int, m, "w_knots", failures)
    if w is None:
        return _fail(form, failures)
    wg = None
    if gain is not None:
        wg = _check_knots(np.asarray(gain.w_knots), k_int, m, "w_gain_knots", failures)
    system = System(
        a_mats=np.array([dynamics_matrix(lap, a, b, q) for lap in laps]),
        steps=h,
        a_term=dynamics_matrix(schedule.laplacians[-1], a, b, q),
        b_mat=np.vstack([np.zeros((n - 1, n)), -np.eye(n)]),
        periodic=schedule.closure == "periodic",
    )
    return recheck_system(system, form, w, rate, gain, wg, rel_tol, failures)


@dataclass(frozen=True, eq=False)
class System:
    r"""The piecewise-constant system x' = A_k x + B alpha the re-check is run on.

    Attributes
    ----------
    a_mats : ndarray, shape (K, m, m)
        A_k on each knot interval (1/s).
    steps : ndarray, shape (K,)
        h_k = t_{k+1} - t_k (s).
    a_term : ndarray, shape (m, m)
        A_T, held after the last knot (terminal closure).
    b_mat : ndarray, shape (m, p)
        B.
    periodic : bool
        Periodic closure (else terminal).
    pert : Perturbation, optional
        Bounds of ||A_true - A_k|| carried into every bound (None: A_k exact).
    """

    a_mats: FloatArray
    steps: FloatArray
    a_term: FloatArray
    b_mat: FloatArray
    periodic: bool
    pert: Perturbation | None = None


def recheck_system(
    system: System,
    form: str,
    w: FloatArray,
    rate: float,
    gain: GainClaim | None,
    wg: FloatArray | None,
    rel_tol: float,
    failures: list[str],
) -> RecheckReport:
    """The re-check of knot matrices ``w`` (and gain matrices ``wg``) on ``system`` (module docstring).

    ``failures`` holds what the caller found wrong already (a failure of its own makes the
    report invalid); the rest is appended.
    """
    a_mats, h, a_term = system.a_mats, system.steps, system.a_term
    periodic, b_mat, pert = system.periodic, system.b_mat, system.pert
    if form == "sampled":
        proved, kappa1, c1, c2 = _sampled_decay(a_mats, h, w, periodic, a_term, rate, rel_tol, pert)
    else:
        proved, kappa1, c1, c2 = _pwl_decay(a_mats, h, w, periodic, a_term, failures, pert)
    if not math.isfinite(proved) or proved <= 0:
        failures.append(f"the knot matrices prove no positive rate (got {proved:.6g} 1/s)")
    elif proved < rate * (1.0 - _REL_CLAIM):
        failures.append(
            f"claimed rate {rate:.6g} 1/s but the LMIs hold only up to {proved:.6g} 1/s"
        )
    lam = min(rate, proved) if math.isfinite(proved) else math.nan

    kappa2 = math.nan
    if gain is not None and wg is not None:
        if (gain.form or form) == "sampled":
            kappa2 = _sampled_gain(
                a_mats, h, wg, periodic, a_term, b_mat, gain.rate, rel_tol, failures, pert
            )
        else:
            kappa2 = _pwl_gain(
                a_mats, h, wg, periodic, a_term, b_mat, gain.rate, gain.sigma, failures, pert
            )
    margin = proved - rate if math.isfinite(proved) else math.nan
    valid = not failures
    return RecheckReport(
        valid=valid,
        form=form,
        rate=lam if valid else math.nan,
        kappa1=kappa1 if valid else math.nan,
        kappa2=kappa2 if valid else math.nan,
        c1=c1,
        c2=c2,
        c3=math.nan,
        worst_margin=margin,
        failures=tuple(failures),
    )


def _proved_rate(
    a_mats: FloatArray,
    h: FloatArray,
    w: FloatArray,
    periodic: bool,
    a_term: FloatArray,
    pert: Perturbation | None = None,
) -> float:
    """Largest rate (1/s) the knot matrices prove through the exact transition matrices.

    On interval k, x' W_{k+1} x decays against x' W_k x over h_k by the generalised
    eigenvalue mu_k = lambda_max(F_k^T W_{k+1} F_k, W_k), F_k = exp(A_k h_k): the rate is
    -ln(mu_k) / (2 h_k); a terminal closure adds -lambda_max(A_T^T W_K + W_K A_T, W_K) / 2.
    With a perturbation (A_k + E_k, ||E_k|| <= delta_k), sqrt(mu_k) grows by at most
    ||W_{k+1}^{1/2} W_k^{-1/2}|| x e^{-gamma h_k} :func:`drift` (the transition matrix moves
    by that in the W_k metric; gamma up to 0.9 x the interval's own rate), and the terminal
    rate falls by ||W_K^{1/2} E_T W_K^{-1/2}||.
    """
    k_int = a_mats.shape[0]
    f = sla.expm(a_mats * h[:, None, None])
    nxt = [w[(k + 1) % k_int] if periodic else w[k + 1] for k in range(k_int)]
    proved = math.inf
    for k in range(k_int):
        mu = _gen_max(f[k].T @ nxt[k] @ f[k], w[k])
        if pert is not None and pert.delta[k] > 0.0:
            rho = math.sqrt(max(_gen_max(nxt[k], w[k]), 0.0))
            own = -math.log(mu) / (2.0 * h[k]) if mu > 0 else 0.0
            scale = math.sqrt(max(mu, 0.0)) / max(rho, 1e-300)
            dr = _end_drift(a_mats[k], w[k], float(h[k]), float(pert.delta[k]), own, scale)
            mu = (math.sqrt(max(mu, 0.0)) + rho * dr) ** 2
        proved = min(proved, -math.log(mu) / (2.0 * h[k]) if mu > 0 else math.inf)
    if not periodic:
        term = -0.5 * _gen_max(a_term.T @ w[-1] + w[-1] @ a_term, w[-1])
        if pert is not None:
            term -= metric_delta(w[-1], pert.delta_terminal)
        proved = min(proved, term)
    return proved


def _sampled_decay(
    a_mats: FloatArray,
    h: FloatArray,
    w: FloatArray,
    periodic: bool,
    a_term: FloatArray,
    rate: float,
    rel_tol: float,
    pert: Perturbation | None = None,
) -> tuple[float, float, float, float]:
    k_int, m, _ = a_mats.shape
    proved = _proved_rate(a_mats, h, w, periodic, a_term, pert)
    lam = min(rate, proved)
    eye = np.eye(m)
    sup = 0.0
    for k in range(k_int):
        al = a_mats[k] + lam * eye
        s, _ = enclose(al, h[k], None, inverse_sqrt(w[k]), rel_tol, refine="sup")
        if pert is not None and pert.delta[k] > 0.0:
            # e^{(A+E+lam) tau} W^{-1/2} moves by W^{-1/2} (W^{1/2} Delta_lam W^{-1/2})
            dr = drift(al, w[k], float(h[k]), float(pert.delta[k]))
            s += dr / math.sqrt(np.linalg.eigvalsh(w[k])[0])
        sup = max(sup, s)
    if not periodic:
        sup = max(sup, 1.0 / math.sqrt(np.linalg.eigvalsh(w[-1])[0]))
    used = w[:k_int] if periodic else w
    ev = np.linalg.eigvalsh(used)
    kappa1 = math.sqrt(ev[0, -1]) * sup
    return proved, kappa1, float(ev[:, 0].min()), float(ev[:, -1].max())


def _sampled_gain(
    a_mats: FloatArray,
    h: FloatArray,
    w: FloatArray,
    periodic: bool,
    a_term: FloatArray,
    b_mat: FloatArray,
    gain_rate: float,
    rel_tol: float,
    failures: list[str],
    pert: Perturbation | None = None,
) -> float:
    k_int = a_mats.shape[0]
    proved = _proved_rate(a_mats, h, w, periodic, a_term, pert)
    if not (math.isfinite(proved) and proved > 0) or proved < gain_rate * (1.0 - _REL_CLAIM):
        failures.append(
            f"gain certificate: claimed rate {gain_rate:.6g} 1/s, LMIs hold up to {proved:.6g} 1/s"
        )
        return math.nan
    lam_u = min(gain_rate, proved)
    nxt = [w[(k + 1) % k_int] if periodic else w[k + 1] for k in range(k_int)]
    contraction = np.exp(-lam_u * h)
    g = np.empty(k_int)
    sup_free = np.empty(k_int)
    int_b = np.empty(k_int)
    for k in range(k_int):
        ak = a_mats[k]
        wn = nxt[k]
        sw = _sqrt(wn)
        gram, err = forced_gramian(ak, h[k], b_mat)
        by_gram = _forced_bound(gram, err, h[k], sw)
        # the Gramian bound is the smaller on short intervals (0.93-0.99 of the integral on
        # 0.05-0.2 s, at a third of the cost); the integral where ||W^{1/2} e^{As} B|| decays
        _, by_norm = enclose(ak, h[k], sw, b_mat, rel_tol, refine="integral", target=by_gram)
        g[k] = min(by_gram, by_norm)
        int_b[k] = min(
            by_norm / math.sqrt(np.linalg.eigvalsh(wn)[0]), _forced_bound(gram, err, h[k], None)
        )
        sup_free[k], _ = enclose(ak, h[k], None, inverse_sqrt(w[k]), rel_tol, refine="sup")
        if pert is not None and pert.delta[k] > 0.0:
            g[k], int_b[k], sup_free[k] = _gain_allowances(
                ak,
                w[k],
                wn,
                b_mat,
                float(h[k]),
                float(pert.delta[k]),
                (g[k], int_b[k], sup_free[k]),
                lam_u,
            )
    r = np.empty(k_int + 1)
    if periodic:
        acc = 0.0
        for k in range(k_int):
            acc = contraction[k] * acc + g[k]
        r[0] = acc / (1.0 - float(np.prod(contraction)))
    else:
        r[0] = 0.0
    for k in range(k_int):
        r[k + 1] = contraction[k] * r[k] + g[k]
    kappa2 = float(np.max(sup_free * r[:k_int] + int_b))
    if not periodic:
        wt = w[-1]
        tail_r = max(
            float(r[k_int]), math.sqrt(float(np.linalg.eigvalsh(b_mat.T @ wt @ b_mat)[-1])) / lam_u
        )
        kappa2 = max(kappa2, tail_r / math.sqrt(np.linalg.eigvalsh(wt)[0]))
    return kappa2


def _gain_allowances(
    a_mat: FloatArray,
    w: FloatArray,
    w_next: FloatArray,
    b_mat: FloatArray,
    h: float,
    delta: float,
    bounds: tuple[float, float, float],
    rate: float = 0.0,
) -> tuple[float, float, float]:
    r"""(g_k, g'_k, sup_k) of :func:`_sampled_gain` for A + E, ||E|| <= delta, from those for A.

    With Delta(tau) = e^{(A+E)tau} - e^{A tau} and phi_gamma of :func:`drift` (decay rates
    gamma up to 0.9 ``rate``), I = min_gamma (1 - e^{-gamma h}) / gamma phi_gamma >=
    int_0^h ||Delta(tau)||_W d tau and d = min_gamma phi_gamma >= sup ||Delta||_W:
    ||W_{k+1}^{1/2} int_0^h Delta(h-s) B alpha ds|| <= ||W_{k+1}^{1/2} W_k^{-1/2}|| I
    ||W_k^{1/2} B||, its unweighted twin ||W_k^{-1/2}|| I ||W_k^{1/2} B||, and
    ||Delta(tau) W_k^{-1/2}|| <= ||W_k^{-1/2}|| d.
    """
    g, g_free, sup = bounds
    rho = math.sqrt(max(_gen_max(w_next, w), 0.0))
    wb = math.sqrt(float(np.linalg.eigvalsh(_sym(b_mat.T @ w @ b_mat))[-1]))
    inv = 1.0 / math.sqrt(float(np.linalg.eigvalsh(w)[0]))
    dr, total = math.inf, math.inf
    for s in _shifts(rate):  # in turn, until the allowances are negligible beside the bounds
        phi = drift(a_mat, w, h, delta, s)
        dr = min(dr, phi)
        total = min(total, (h if s == 0.0 else -math.expm1(-s * h) / s) * phi)
        small = rho * total * wb <= _NEGLIGIBLE * g and inv * total * wb <= _NEGLIGIBLE * g_free
        if small and inv * dr <= _NEGLIGIBLE * sup:
            break
    return g + rho * total * wb, g_free + inv * total * wb, sup + inv * dr


def _jumps_up(w: FloatArray) -> bool:
    """W(period) - W(0) is not >= 0: V would jump up where the period restarts (PWL form)."""
    jump = float(np.linalg.eigvalsh(_sym(w[-1] - w[0]))[0])
    return jump < -1e-9 * max(1.0, float(np.abs(w).max()))


def _pwl_decay(
    a_mats: FloatArray,
    h: FloatArray,
    w: FloatArray,
    periodic: bool,
    a_term: FloatArray,
    failures: list[str],
    pert: Perturbation | None = None,
) -> tuple[float, float, float, float]:
    k_int = a_mats.shape[0]
    if periodic and _jumps_up(w):
        failures.append("periodic closure: W(period) must be >= W(0) (V may not jump up)")
    delta = np.zeros(k_int) if pert is None else pert.delta
    proved = math.inf
    for k in range(k_int):
        dw = (w[k + 1] - w[k]) / h[k]
        for we in (w[k], w[k + 1]):
            # E^T W + W E <= 2 ||W^{1/2} E W^{-1/2}|| W: the rate falls by that norm
            lmi = -0.5 * _gen_max(dw + a_mats[k].T @ we + we @ a_mats[k], we)
            proved = min(proved, lmi - metric_delta(we, float(delta[k])))
    if not periodic:
        term = -0.5 * _gen_max(a_term.T @ w[-1] + w[-1] @ a_term, w[-1])
        proved = min(
            proved, term - (0.0 if pert is None else metric_delta(w[-1], pert.delta_terminal))
        )
    ev = np.linalg.eigvalsh(w)
    c1, c2 = float(ev[:, 0].min()), float(ev[:, -1].max())
    return proved, math.sqrt(c2 / c1), c1, c2


def _pwl_gain(
    a_mats: FloatArray,
    h: FloatArray,
    w: FloatArray,
    periodic: bool,
    a_term: FloatArray,
    b_mat: FloatArray,
    gain_rate: float,
    sigma: float | None,
    failures: list[str],
    pert: Perturbation | None = None,
) -> float:
    k_int = a_mats.shape[0]
    if periodic and _jumps_up(w):
        failures.append("gain certificate, periodic closure: W(period) must be >= W(0)")
        return math.nan
    delta = np.zeros(k_int) if pert is None else pert.delta
    worst = 0.0
    ends = []
    for k in range(k_int):
        dw = (w[k + 1] - w[k]) / h[k]
        ends += [(dw, a_mats[k], w[k], delta[k]), (dw, a_mats[k], w[k + 1], delta[k])]
    if not periodic:
        d_t = 0.0 if pert is None else pert.delta_terminal
        ends.append((np.zeros_like(w[-1]), a_term, w[-1], d_t))
    for dw, ak, we, d_k in ends:
        # E^T W + W E <= 2 d_W W: the LMI at lambda_u + d_W holds for A + E at lambda_u
        shift = metric_delta(we, float(d_k))
        mm = _sym(dw + ak.T @ we + we @ ak + 2.0 * (gain_rate + shift) * we)
        ev = np.linalg.eigvalsh(mm)
        if ev[-1] >= -1e-12 * max(1.0, np.abs(mm).max()):
            failures.append("gain LMI: W' + A^T W + W A + 2 lambda_u W is not negative definite")
            return math.nan
        wb = we @ b_mat
        worst = max(worst, float(np.linalg.eigvalsh(wb.T @ np.linalg.solve(-mm, wb))[-1]))
    worst *= 1.0 + 1e-9
    if sigma is not None and worst > sigma * (1.0 + _REL_CLAIM) + 1e-12:
        failures.append(f"gain LMI: claimed sigma {sigma:.6g}, needs {worst:.6g}")
        return math.nan
    c1u = float(np.linalg.eigvalsh(w)[:, 0].min())
    return math.sqrt(worst / (2.0 * gain_rate * c1u))


# ------------------------------------------------------------------------------------ (28)


def recheck_reduced(
    schedule: LaplacianSchedule,
    a: float,
    b: float,
    *,
    form: str,
    knot_times: ArrayLike,
    p_knots: ArrayLike,
) -> RecheckReport:
    r"""Re-check a P(t)-certificate of (28) for phi' = F(t) phi, F = -(a/b) Q L Q^T.

    Returns the constants it proves: c3 (largest dissipation), c1, c2 (bounds of P(t) for all
    t, between knots too), kappa1 = sqrt(c2/c1); valid iff c3 > 0 and every P_k is positive
    definite.
    """
    failures: list[str] = []
    n = schedule.n
    q = q_matrix(n)
    laps = _interval_laplacians(schedule, np.asarray(knot_times, dtype=float), failures)
    if laps is None:
        return _fail(f"p28-{form}", failures)
    kt = np.asarray(knot_times, dtype=float)
    h = np.diff(kt)
    k_int = h.size
    p = _check_knots(np.asarray(p_knots), k_int, n - 1, "p_knots", failures)
    if p is None:
        return _fail(f"p28-{form}", failures)
    ratio = a / b
    lbar = q @ laps @ q.T
    f_mats = -ratio * _sym(lbar)
    f_term = -ratio * _sym(q @ schedule.laplacians[-1] @ q.T)
    periodic = schedule.closure == "periodic"
    if form == "sampled":
        c3, c1, c2 = _p28_sampled(p, h, f_mats, f_term, periodic)
    elif form == "pwl":
        c3, c1, c2 = _p28_pwl(p, h, f_mats, f_term, periodic, failures)
    else:
        return _fail(f"p28-{form}", [f"unknown form {form!r}"])
    if not c3 > 0:
        failures.append(f"(28) does not hold with any c3 > 0 (got {c3:.6g})")
    if not c1 > 0:
        failures.append("P(t) is not bounded below by a positive c1")
    valid = not failures
    nan = math.nan
    return RecheckReport(
        valid=valid,
        form=f"p28-{form}",
        rate=0.0 if valid else nan,
        kappa1=math.sqrt(c2 / c1) if valid else nan,
        kappa2=nan,
        c1=c1 if valid else nan,
        c2=c2 if valid else nan,
        c3=c3 if valid else nan,
        worst_margin=c3,
        failures=tuple(failures),
    )


def _p28_sampled(
    p: FloatArray, h: FloatArray, f_mats: FloatArray, f_term: FloatArray, periodic: bool
) -> tuple[float, float, float]:
    """(c3, c1, c2) of a sampled P certificate of (28); c1, c2 only when c3 > 0 (else inf, 0).

    c3 is the largest c with P_k - E_k P_{k+1} E_k >= c G_k; c1, c2 bound P(t) between knots
    in closed form, F being symmetric (the slowest and fastest modes of each interval).
    """
    k_int = h.size
    nxt = [p[(k + 1) % k_int] if periodic else p[k + 1] for k in range(k_int)]
    c3 = math.inf
    c1, c2 = math.inf, 0.0
    spans = []
    for k in range(k_int):
        ev, v = np.linalg.eigh(f_mats[k])  # eigenvalues of F_k, all <= 0
        e = (v * np.exp(ev * h[k])) @ v.T
        small = np.abs(ev) <= 1e-14
        safe = np.where(small, 1.0, ev)
        gdiag = np.where(small, h[k], np.expm1(2.0 * safe * h[k]) / (2.0 * safe))
        gk = (v * gdiag) @ v.T
        lhs = _sym(p[k] - e @ nxt[k] @ e)
        # largest c with lhs >= c G_k (G_k > 0)
        c3 = min(c3, -_gen_max(-lhs, gk))
        spans.append((-ev[-1], -ev[0], k))
    if not periodic:
        c3 = min(c3, float(np.linalg.eigvalsh(-_sym(f_term @ p[-1] + p[-1] @ f_term))[0]))
    if not c3 > 0:
        return c3, c1, c2
    for slow, fast, k in spans:  # slow = (a/b) lambda_min(Lbar_k), fast = (a/b) lambda_max
        ev_n = np.linalg.eigvalsh(nxt[k])
        pmax, pmin = ev_n[-1], ev_n[0]
        if slow > 1e-14:
            dec = math.exp(-2.0 * slow * h[k])
            top = max(pmax, pmax * dec + c3 * (1.0 - dec) / (2.0 * slow))
        else:
            top = pmax + c3 * h[k]
        if fast > 1e-14:
            dec = math.exp(-2.0 * fast * h[k])
            bot = min(pmin, pmin * dec + c3 * (1.0 - dec) / (2.0 * fast))
        else:
            bot = pmin
        c1, c2 = min(c1, bot), max(c2, top)
    if not periodic:
        ev_t = np.linalg.eigvalsh(p[-1])
        c1, c2 = min(c1, ev_t[0]), max(c2, ev_t[-1])
    return c3, c1, c2


def _p28_pwl(
    p: FloatArray,
    h: FloatArray,
    f_mats: FloatArray,
    f_term: FloatArray,
    periodic: bool,
    failures: list[str],
) -> tuple[float, float, float]:
    """(c3, c1, c2) of a piecewise-linear P certificate of (28): -(P' + F P + P F) >= c3 I at
    both ends of every interval; P affine, so c1, c2 are attained at the knots."""
    k_int = h.size
    c3 = math.inf
    if periodic and np.linalg.eigvalsh(p[k_int] - p[0])[0] < -1e-9 * max(1.0, np.abs(p).max()):
        failures.append("periodic closure: P(period) must be >= P(0)")
    for k in range(k_int):
        dp = (p[k + 1] - p[k]) / h[k]
        for pe in (p[k], p[k + 1]):
            mm = _sym(dp + f_mats[k] @ pe + pe @ f_mats[k])
            c3 = min(c3, float(np.linalg.eigvalsh(-mm)[0]))
    if not periodic:
        c3 = min(c3, float(np.linalg.eigvalsh(-_sym(f_term @ p[-1] + p[-1] @ f_term))[0]))
    ev = np.linalg.eigvalsh(p)
    return c3, float(ev[:, 0].min()), float(ev[:, -1].max())
