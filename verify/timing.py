r"""Reachable set of the time-coordination dynamics: what separation and (6)-(7) use, bounded directly.

Remark 6 needs the pairwise timing differences gamma_i - gamma_j, (6)-(7) the range of
gamma_dot and of gamma_ddot. The chain bounds them through sup ||x_TC|| <= kappa1
||x_TC(0)|| + kappa2 sup ||alpha||; here they are bounded from the exact solution of the
linear time-varying error dynamics (DESIGN.md "Time coordination", x = [xi; z], xi = Q (gamma
- o), z = gamma_dot - 1):

.. math::
    x(t) = \Phi(t, 0) x_0 + \int_0^t \Phi(t, s) B \alpha(s)\, ds, \qquad
    \dot x = A(t) x + B \alpha, \quad A = \begin{bmatrix} 0 & Q \\ -a L Q^T & -b I
    \end{bmatrix},\ B = \begin{bmatrix} 0 \\ -I \end{bmatrix}.

Support function. For a direction c, an initial box x_0 in x_c + G [-1, 1]^p and inputs with
||alpha(s)|| <= r and |alpha_i(s)| <= alpha_bar_i (the path-following coupling of law (20):
|alpha_i| <= g_alpha ||e_x,i||, ||alpha|| <= g_alpha ||e_x||),

.. math::
    \sup c^T x(t) = c^T \Phi(t,0) x_c + \|G^T \Phi(t,0)^T c\|_1
        + \int_0^t \min\big(r \|w(s)\|,\ \textstyle\sum_i \bar\alpha_i |w_i(s)|\big) ds,
    \quad w(s) = B^T \Phi(t, s)^T c

(the per-instant maximiser is alpha = r w / ||w|| or alpha_i = alpha_bar_i sign w_i; the
min of the two supports bounds the support of the intersection).

Directions: c_ij = [Q^T... ] with c_ij^T x = (gamma_i - o_i) - (gamma_j - o_j) (c = [Q (u_i
- u_j); 0], as Q^T Q = I - 1 1^T / n), d_ij with d_ij^T x = z_i - z_j, e_{z,i}, and the unit
vectors of x (their supports bound |x_k(t)| coordinate by coordinate: the box Z(t)).

Integral, rigorously, on a grid of cells of width h that never straddle a switch. On a cell
[s_0, s_1] with A constant, w(s)^T = v^T e^{A (s_1 - s)} B, v = Phi(t, s_1)^T c; with f
vector-valued and smooth, f = (linear interpolation of its ends) + e with ||e(tau)|| <=
tau (h - tau)/2 sup ||f''|| (Peano kernel), ||f''|| <= ||v|| e^{mu h} ||A^2 B|| (mu = log
norm of A, clipped at 0), and ||.|| of the interpolation is below the interpolation of ||.||:

.. math::
    \int_{cell} \|w\| \le \tfrac{h}{2}\big(\|w(s_0)\| + \|w(s_1)\|\big)
        + \tfrac{h^3}{12} \|v\| e^{\mu h} \|A^2 B\|

and likewise per component with ||A^2 b_i||. Memory: the integral over the last M cells
is summed so; the older part is c^T Phi(t_k, t_{k-M}) y with y in the input reachable set
at t_{k-M}, bounded by |Phi(t_k, t_{k-M})^T c|^T Y(t_{k-M}) with Y that set's box (the unit
directions' input supports), which the grid computes first.

Between samples. Every trajectory has |c^T x(t_k + tau)| <= S_k + tau D and <= S_{k+1} +
(h - tau) D with D a bound of |d/dt c^T x| on the cell, so sup_cell <= (S_k + S_{k+1} + h D)/2.
For a pair D = sup_cell |z_i - z_j| (c_ij^T B = 0), itself enclosed so with the crude slope
||A^T d_ij|| e^{mu h} (||Z_k|| + h r_in) + |alpha_i| + |alpha_j| (||x|| on the cell by
Groenwall); gamma_ddot_i = -a sum_j L_ij ... gives |gamma_ddot_i| <= a sum_j |L_ij|
|e_i - e_j| + b |z_i| + |alpha_i| with the cell sups, and for z_i, D = that, solved for its
own b |z_i| term: zc <= ((Z_k + Z_{k+1})/2 + h/2 (G_i + |alpha_i|)) / (1 - b h/2).

Infinite horizon. The grid covers the switching horizon and then, terminal closure, the final
Laplacian held for M more cells (periodic closure: whole periods until every grid point of the
last one has a full window). Beyond it every window is one of the last ones ("steady"):
|c^T x(t_k)| <= R_c + |Phi_M^T c|^T |x(t_{k-M})| with R_c the window's input support and
Phi_M its transition matrix. With K = max over the steady phases of |Phi_M| restricted to the
unit directions, the box U of every |x(t_k)| obeys U <= F(U) = max(Z_grid, R + K U). The
super-solution S = (I - K)^{-1} (Z_grid + R) > 0 proves rho(K) <= theta = max_j (K S)_j / S_j
(Collatz-Wielandt); theta < 1 is checked, F is then a contraction, every sub-solution is below
its fixed point and the iterates F^k(S) stay above it: U <= F^k(S). The steady bound of any
direction is R_c + |Phi_M^T c|^T U. A theta >= 1 (a window too short for the transient, a
final network that is not connected) gives no bound (``valid = False``).

Cost. A window of M cells is summed for every grid point, D directions of n inputs a cell:
K M D n in general. Where the cells of a window are all of one type (a network held
constant: all-to-all, lossless, or the terminal tail) the rows are the same at every such grid
point and are summed once (``_window_supports``): M D n, and the examples' shows certify in
seconds; a range network whose links change every second pays the general cost on the part
of each window before its current run. Where every link has one weight and the input set
is a ball or an even box (a show's all-to-all network), every pair direction has the same
input support, and so has every z pair, z and deviation direction: the shared pass sums one
of each (``_symmetric_representatives``), M (m + 4) n instead of M D n (256 vehicles: D =
66 047). The full windows' old part, |Phi_M^T c| against the box at t_{k-M}, is one product
per type for a block of M grid points.

Arithmetic: numpy/LAPACK double precision, transition matrices by scipy.linalg.expm without
an error bound (as :data:`fleetsync.verify.certificate.RECHECK_ARITHMETIC` states for the
re-check); the cell bounds are inflated by a relative 64 m eps (cells + 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from fleetsync.coordination.graphs import q_matrix
from fleetsync.verify.certificate import LaplacianSchedule
from fleetsync.verify.recheck import dynamics_matrix

__all__ = ["PiecewiseBound", "ReachOptions", "TimingBound", "reachable_timing", "timing_directions"]

FloatArray = NDArray[np.float64]
_EPS = float(np.finfo(np.float64).eps)
_BLOCK_ROWS = 2_000_000  # floats of direction rows propagated at once (memory, not result)


@dataclass(frozen=True)
class ReachOptions:
    """How :func:`reachable_timing` resolves time.

    Attributes
    ----------
    cell_s : float
        Largest cell width h (s).
    window_s : float or None
        Memory window (s); None: 8 over the tail's decay rate, at most 60 s.
    resolve : bool
        Also return the pair gaps and the deviations of every cell (``pair_gap_cells``,
        ``deviation_cells``).
    """

    cell_s: float = 0.025
    window_s: float | None = None
    resolve: bool = False


@dataclass(frozen=True, eq=False)
class PiecewiseBound:
    r"""A bound that is constant on the intervals of a grid and after its end.

    ``bounds[k]`` holds on the closed interval [times[k], times[k+1]], ``tail`` on
    [times[-1], inf): an input envelope |beta_i(t)| <= beta_bar_i(t) of
    :func:`reachable_timing`, or its per-cell pair gaps (``resolve=True``).

    Attributes
    ----------
    times : ndarray, shape (K+1,)
        Increasing breakpoints from 0 (s).
    bounds : ndarray, shape (K, c)
        The bound on each interval (c components).
    tail : ndarray, shape (c,)
        The bound after ``times[-1]``.
    """

    times: FloatArray
    bounds: FloatArray
    tail: FloatArray

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        v = np.asarray(self.bounds, dtype=float)
        tail = np.asarray(self.tail, dtype=float)
        if t.ndim != 1 or v.ndim != 2 or v.shape[0] != t.size - 1 or tail.shape != v.shape[1:]:
            raise ValueError(
                f"need times (K+1,), bounds (K, c), tail (c,); got {t.shape}, {v.shape}, "
                f"{tail.shape}"
            )
        if t.size and (t[0] != 0.0 or np.any(np.diff(t) <= 0)):
            raise ValueError("times must increase from 0")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "bounds", v)
        object.__setattr__(self, "tail", tail)

    def _reduce(self, lo: FloatArray, hi: FloatArray, op: np.ufunc, closed: bool) -> FloatArray:
        # every interval that touches [lo_c, hi_c] (closed: a breakpoint belongs to both
        # sides) or meets its interior (open), the tail as interval K
        ext = np.vstack([self.bounds, self.tail[None]])
        first = np.searchsorted(self.times[1:], lo, side="left" if closed else "right")
        last = np.searchsorted(self.times, hi, side="right" if closed else "left") - 1
        last = np.maximum(last, first)
        out = ext[first].copy()
        for off in range(1, int((last - first).max(initial=0)) + 1):
            k = np.minimum(first + off, last)
            out = op(out, ext[k])
        return out

    def max_over(self, lo: ArrayLike, hi: ArrayLike) -> FloatArray:
        """(C, c): the largest bound anywhere on each closed interval [lo_j, hi_j] (lo >= 0).

        At a breakpoint the bound is the larger of its two sides: what holds there."""
        return self._reduce(np.asarray(lo, float), np.asarray(hi, float), np.maximum, True)

    def min_over(self, lo: ArrayLike, hi: ArrayLike) -> FloatArray:
        """(C, c): the smallest bound on the interior of each interval (lo_j, hi_j), lo < hi.

        With breakpoints taking the larger side (:meth:`max_over`), a value below it on
        every open interval is below the bound at every point of the closed one."""
        return self._reduce(np.asarray(lo, float), np.asarray(hi, float), np.minimum, False)


@dataclass(frozen=True, eq=False)
class TimingBound:
    r"""What the reachable set of the coordination dynamics proves (module docstring).

    Attributes
    ----------
    valid : bool
        The infinite-horizon closure was certified (theta < 1); otherwise the arrays are NaN.
    reason : str
        Why it is not valid, or "".
    pair_gap_s : ndarray, shape (n, n)
        sup_{t >= 0} |(gamma_i - o_i) - (gamma_j - o_j)| (s), symmetric, zero diagonal.
    gamma_dot_max, gamma_dot_min : ndarray, shape (n,)
        sup and inf over t >= 0 of gamma_dot_i (dimensionless).
    gamma_ddot_max : ndarray, shape (n,)
        sup_{t >= 0} |gamma_ddot_i| (1/s).
    horizon_s : float
        End of the grid (s); beyond it, the steady closure.
    cell_s : float
        Largest cell width h (s).
    window_s : float
        Memory window M h (s) of the input integrals.
    theta : float
        Collatz-Wielandt bound of the steady window's box matrix K (< 1 when valid).
    cells : int
        Cells on the grid.
    input_ball : float
        r: ||alpha(t)|| <= r (1/s... units of alpha, as in (20)).
    input_box : ndarray, shape (n,)
        alpha_bar: |alpha_i(t)| <= alpha_bar_i (inf: not used).
    covers : str
        The networks it covers (the schedule's, :meth:`LaplacianSchedule.covers`).
    pair_gap_cells : PiecewiseBound or None
        With ``resolve=True``: the pair gaps of every cell (columns in np.triu_indices order)
        and, as its tail, of the steady closure (s).
    deviation_cells : PiecewiseBound or None
        With ``resolve=True``: sup of (e_i - mean e) (columns 0..n-1) and of -(e_i - mean e)
        (columns n..2n-1) on every cell, e = gamma - o (s): each vehicle's timing relative to
        the fleet's mean, signed.
    """

    valid: bool
    reason: str
    pair_gap_s: FloatArray
    gamma_dot_max: FloatArray
    gamma_dot_min: FloatArray
    gamma_ddot_max: FloatArray
    horizon_s: float
    cell_s: float
    window_s: float
    theta: float
    cells: int
    input_ball: float
    input_box: FloatArray
    covers: str
    pair_gap_cells: PiecewiseBound | None = None
    deviation_cells: PiecewiseBound | None = None

    @property
    def max_gap_s(self) -> float:
        """max_{i, j} sup_t |(gamma_i - o_i) - (gamma_j - o_j)| (s)."""
        return float(self.pair_gap_s.max())

    def to_dict(self, prefix: str = "reach_") -> dict[str, object]:
        """Flat keys with ``prefix`` (per-vehicle arrays as their worst value)."""

        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            f"{prefix}valid": bool(self.valid),
            f"{prefix}reason": self.reason,
            f"{prefix}max_gap_s": num(self.max_gap_s),
            f"{prefix}gamma_dot_max": num(float(self.gamma_dot_max.max())),
            f"{prefix}gamma_dot_min": num(float(self.gamma_dot_min.min())),
            f"{prefix}gamma_ddot_max_per_s": num(float(self.gamma_ddot_max.max())),
            f"{prefix}horizon_s": num(self.horizon_s),
            f"{prefix}cell_s": num(self.cell_s),
            f"{prefix}window_s": num(self.window_s),
            f"{prefix}theta": num(self.theta),
            f"{prefix}cells": int(self.cells),
            f"{prefix}covers": self.covers,
        }


def timing_directions(n: int) -> tuple[FloatArray, NDArray[np.int64]]:
    r"""Directions c_ij (c_ij^T x = e_i - e_j) for i < j, rows in np.triu_indices order, and the pairs.

    Returns
    -------
    (directions, pairs) : ndarray (P, 2n - 1), ndarray of int (P, 2)
    """
    q = q_matrix(n)
    iu, ju = np.triu_indices(n, 1)
    eye = np.eye(n)
    out = np.zeros((iu.size, 2 * n - 1))
    out[:, : n - 1] = (eye[iu] - eye[ju]) @ q.T
    return out, np.stack([iu, ju], axis=1).astype(np.int64)


@dataclass(frozen=True)
class _Grid:
    """Cells of the grid: their type (interval of constant A and width) and the type tables."""

    times: FloatArray  # (K + 1,)
    ctype: NDArray[np.int64]  # (K,)
    steady: NDArray[np.int64]  # grid indices whose window is one of the steady ones
    a_mats: FloatArray  # (T, m, m)
    steps: FloatArray  # (T, m, m) e^{A h}
    widths: FloatArray  # (T,)
    grow: FloatArray  # (T,) e^{max(mu, 0) h}
    laps: FloatArray  # (T, n, n)


def _grid(
    schedule: LaplacianSchedule,
    a: float,
    b: float,
    cell_s: float,
    window_s: float,
    horizon_s: float = 0.0,
) -> _Grid:
    """Cells of width <= cell_s on each interval, then the closure's extra cells (docstring).

    A terminal closure holds the final Laplacian on cells up to ``horizon_s`` first, so that
    the steady window lies past it (an input envelope is constant there)."""
    n = schedule.n
    q = q_matrix(n)
    durs = schedule.durations
    counts = np.maximum(1, np.ceil(durs / cell_s - 1e-9).astype(np.int64))
    per_interval = [(s, float(durs[s] / counts[s]), int(counts[s])) for s in range(durs.size)]
    typical = min(float(durs.min()), cell_s) if schedule.closure == "periodic" else cell_s
    m_cells = max(1, math.ceil(window_s / typical - 1e-9))
    if schedule.closure == "terminal":
        held = math.ceil(max(0.0, horizon_s - float(durs.sum())) / cell_s - 1e-9)
        per_interval.append((durs.size - 1, cell_s, m_cells + 1 + held))
        base = [(s, w, c) for s, w, c in per_interval]
    else:
        per_period = int(counts.sum())
        periods = max(2, math.ceil((m_cells + per_period) / per_period))
        base = per_interval * periods
    types: dict[tuple[int, float], int] = {}
    ctype: list[int] = []
    widths: list[float] = []
    for s, w, c in base:
        key = (s, w)
        types.setdefault(key, len(types))
        ctype += [types[key]] * c
        widths += [w] * c
    times = np.concatenate([[0.0], np.cumsum(widths)])
    ct = np.asarray(ctype, dtype=np.int64)
    k_total = ct.size
    if schedule.closure == "terminal":
        steady = np.array([k_total])
    else:
        steady = np.arange(k_total - int(counts.sum()) + 1, k_total + 1)
    t_count = len(types)
    m = 2 * n - 1
    a_mats = np.empty((t_count, m, m))
    steps = np.empty((t_count, m, m))
    tw = np.empty(t_count)
    grow = np.empty(t_count)
    laps = np.empty((t_count, n, n))
    for (s, w), k in types.items():
        a_mats[k] = dynamics_matrix(schedule.laplacians[s], a, b, q)
        steps[k] = sla.expm(a_mats[k] * w)
        tw[k] = w
        mu = float(np.linalg.eigvalsh(0.5 * (a_mats[k] + a_mats[k].T))[-1])
        grow[k] = math.exp(max(mu, 0.0) * w)
        laps[k] = schedule.laplacians[s]
    return _Grid(times, ct, steady, a_mats, steps, tw, grow, laps)


@dataclass(frozen=True, eq=False)
class _Directions:
    """Directions as differences of base rows: c_d = base[plus_d] - base[minus_d].

    A pair's row c_ij^T Phi is the difference of two rows of [Q^T, 0] Phi, so only the 3n - 1
    base rows are propagated (n^3 work per step, not the n^4 of every pair's own row).
    ``minus`` = len(base) stands for no row.
    """

    base: FloatArray
    plus: NDArray[np.int64]
    minus: NDArray[np.int64]

    @property
    def rows(self) -> FloatArray:
        """The directions themselves, (D, m)."""
        return self.derive(self.base[None])[0]

    def derive(self, v_base: FloatArray) -> FloatArray:
        """(k, D, m) rows of every direction from (k, D_b, m) rows of the base."""
        ext = np.concatenate([v_base, np.zeros((v_base.shape[0], 1, v_base.shape[2]))], axis=1)
        return ext[:, self.plus] - ext[:, self.minus]


@dataclass(frozen=True, eq=False)
class _CellTerms:
    """What the input support of one cell needs besides its rows (``_window_supports``)."""

    dirs: _Directions
    n: int
    ball: float
    box: FloatArray
    use_ball: bool
    use_box: bool
    widths: FloatArray  # (T,) h of each cell type
    grow: FloatArray  # (T,) e^{max(mu, 0) h}
    a2b_ball: FloatArray  # (T,) ||A^2 B||
    a2b_cols: FloatArray  # (T, n) ||A^2 b_i||

    @staticmethod
    def of(grid: _Grid, dirs: _Directions, ball: float, box: FloatArray) -> _CellTerms:
        n = box.size
        a2b = np.einsum("tij,tjk->tik", grid.a_mats, grid.a_mats)[:, :, n - 1 :]  # A^2 B up to sign
        return _CellTerms(dirs, n, ball, box, math.isfinite(ball),
                          bool(np.all(np.isfinite(box))), grid.widths, grid.grow,
                          np.linalg.norm(a2b, ord=2, axis=(1, 2)),
                          np.linalg.norm(a2b, axis=1))  # fmt: skip

    def input_rows(self, vb: FloatArray) -> FloatArray:
        """w = B^T Phi^T c of every direction (up to sign) from the base rows vb (k, D_b, m)."""
        return self.dirs.derive(vb[:, :, self.n - 1 :])

    def ends(self, w: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(||w||, sum_i alpha_bar_i |w_i|) per direction, zeros where the set is not used."""
        shape = w.shape[:2]
        ball = np.sqrt(np.einsum("kdi,kdi->kd", w, w)) if self.use_ball else np.zeros(shape)
        boxed = np.abs(w) @ self.box if self.use_box else np.zeros(shape)
        return ball, boxed

    def bound(
        self,
        vb: FloatArray,
        e0: tuple[FloatArray, FloatArray],
        e1: tuple[FloatArray, FloatArray],
        types: NDArray[np.int64],
    ) -> tuple[FloatArray, FloatArray]:
        """alpha's support on a cell of each type (module docstring, "Integral"), (k, D),
        and the h^3 remainder's factor of each direction (for beta's), from the rows vb at
        the cell's right end and the ends e0 (left), e1 (right) of w."""
        dirs = self.dirs
        h = self.widths[types]
        # ||c^T Phi|| <= ||base_plus|| + ||base_minus||: the h^3 term is small, the
        # triangle inequality spares a norm over every direction's full row
        norm_b = np.sqrt(np.einsum("kbm,kbm->kb", vb, vb))
        norm_b = np.concatenate([norm_b, np.zeros((vb.shape[0], 1))], axis=1)
        tail = (h**3 / 12.0 * self.grow[types])[:, None] * (
            norm_b[:, dirs.plus] + norm_b[:, dirs.minus]
        )
        out = np.full(tail.shape, np.inf)
        if self.use_ball:
            ends = e0[0] + e1[0]
            out = self.ball * (0.5 * h[:, None] * ends + tail * self.a2b_ball[types][:, None])
        if self.use_box:
            ends = e0[1] + e1[1]
            curv = self.a2b_cols[types] @ self.box
            out = np.minimum(out, 0.5 * h[:, None] * ends + tail * curv[:, None])
        return out, tail


def _symmetric_representatives(
    grid: _Grid, box: FloatArray, extra: FloatArray | None, sizes: tuple[int, int, int, int]
) -> NDArray[np.int64] | None:
    r"""The direction whose input support each direction shares, where the fleet is symmetric.

    Where every cell's Laplacian links every pair with one weight (L = w (n I - 1 1^T):
    all-to-all, lossless, a show's network) and the input set is a ball or a box with equal
    sides, the dynamics of gamma commute with every permutation P of the vehicles, and so does
    the input set: the input support of e_i - e_j over a window,
    :math:`\int \sup_{\alpha} (e_i - e_j)^T \Phi(t, s) B \alpha\, ds`, is that of
    e_1 - e_2 for every pair, and likewise for z_i - z_j, z_i and e_i - mean e. The shared
    pass then sums 3 (4 with the deviations) directions and the m unit ones instead of
    D = n (n - 1) + n + m (+ n), the bulk of a large show's certificate. A second input
    (``extra``) is per vehicle: no representatives.

    ``sizes`` = (p pairs, n, m, deviations). Returns rep (D,) of direction indices, or None.
    """
    p, n, m, devs = sizes
    if extra is not None or not np.all(box == box[0]) or n < 3:
        return None
    off = ~np.eye(n, dtype=bool)
    for lap in grid.laps:
        weights = lap[off]
        if not np.all(weights == weights[0]):
            return None
    units = np.arange(2 * p + n, 2 * p + n + m)
    dev = np.full(devs, 2 * p + n + m, dtype=np.int64)
    return np.concatenate([np.zeros(p, dtype=np.int64), np.full(p, p), np.full(n, 2 * p),
                           units, dev]).astype(np.int64)  # fmt: skip


def _runs(ctype: NDArray[np.int64]) -> NDArray[np.int64]:
    """run[k] (k = 0..K): how many cells before t_k, back from cell k - 1, share its type."""
    run = np.zeros(ctype.size + 1, dtype=np.int64)
    for k in range(1, ctype.size + 1):
        run[k] = run[k - 1] + 1 if k >= 2 and ctype[k - 1] == ctype[k - 2] else 1
    return run


def _window_supports(
    grid: _Grid,
    dirs: _Directions,
    m_cells: int,
    ball: float,
    box: FloatArray,
    units: slice,
    extra: FloatArray | None = None,
    rep: NDArray[np.int64] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Input supports at every grid point, and the steady windows' |Phi_M^T c| (docstring).

    ``extra`` (K, n): a second input beta added to alpha, |beta_i| <= extra[k, i] on cell k;
    its support (the box integral of the docstring with the cell's own box) adds to alpha's
    (the support of a sum of sets is the sum of their supports).

    ``rep`` (D,): the direction whose input support each direction shares
    (:func:`_symmetric_representatives`); the shared pass then sums only those.

    Grid point k sums the cells k - 1, k - 2, ... of its window (at most M) with the rows
    Phi(t_k, s)^T c. Where those cells are all of one type t (the run of ``_runs``), the rows
    are base e^{A_t h j}, the same at every such k: they are propagated once per type (the
    shared pass), and each grid point takes their prefix sum; only the part of a window
    beyond its run is propagated for the grid point itself (the continuation), in blocks of
    grid points in lockstep. A network held constant (all-to-all, a terminal tail) costs M
    cells, not K M.

    Returns (S_in (K + 1, D), V_steady (len(steady), D, m)).
    """
    terms = _CellTerms.of(grid, dirs, ball, box)
    shared_terms, expand = terms, None
    if rep is not None:
        reduced = np.unique(rep)
        shared_terms = _CellTerms.of(
            grid, _Directions(dirs.base, dirs.plus[reduced], dirs.minus[reduced]), ball, box
        )
        expand = np.searchsorted(reduced, rep)
    k_total = grid.ctype.size
    m = dirs.base.shape[1]
    d = dirs.plus.size
    ks_all = np.arange(1, k_total + 1)
    span = np.minimum(m_cells, ks_all)  # cells in each window
    shared = np.minimum(_runs(grid.ctype)[1:], span)
    kind = grid.ctype[ks_all - 1]
    s_in = np.zeros((k_total + 1, d))
    # grid point -> its rows where its run ends (a continuation), or its derived rows at the
    # end of its window (a steady one without continuation); type -> derived rows of a full
    # window of that type
    starts: dict[int, FloatArray] = {}
    ends: dict[int, FloatArray] = {}
    canonical: dict[int, FloatArray] = {}
    steady = set(grid.steady.tolist())
    for t in np.unique(kind):
        sel = kind == t
        _shared_pass((terms, shared_terms, expand), grid, int(t),
                     (ks_all[sel], shared[sel], span[sel]), m_cells, extra, s_in,
                     (starts, ends, canonical, steady))  # fmt: skip
    v_steady = np.zeros((grid.steady.size, d, m))
    # blocks of M grid points: the old part of k reads s_in[k - M], final before it; the
    # continuations within a block in chunks of at most _BLOCK_ROWS floats of rows (their
    # (k, D, m) rows are the memory), the full windows in one product per type (at 256
    # vehicles, one grid point at a time read the (D, m) rows from memory 1000 times: 12 s)
    block = max(1, m_cells)
    chunk = max(1, _BLOCK_ROWS // max(1, d * m))
    allowance = 1.0 + 64.0 * m * (k_total + 2) * _EPS
    abs_canonical = {t: np.abs(rows) for t, rows in canonical.items()}
    steady_at = {int(k): pos for pos, k in enumerate(grid.steady.tolist())}
    for k0 in range(1, k_total + 1, block):
        ks = np.arange(k0, min(k0 + block, k_total + 1))
        acc = s_in[ks]
        cont = shared[ks - 1] < span[ks - 1]
        old = ks >= m_cells
        y = s_in[np.maximum(ks - m_cells, 0)][:, units]  # input box at t_{k-M} (if old)
        continuing = np.flatnonzero(cont)
        for c0 in range(0, continuing.size, chunk):
            sel = continuing[c0 : c0 + chunk]
            acc[sel], v_cont = _continue(terms, grid, ks[sel], shared[ks[sel] - 1],
                                         span[ks[sel] - 1], starts, acc[sel], extra)  # fmt: skip
            aged = old[sel]
            acc[sel[aged]] += np.einsum("kdm,km->kd", np.abs(v_cont[aged]), y[sel[aged]])
            for row, k in enumerate(ks[sel].tolist()):
                if k in steady_at:
                    v_steady[steady_at[k]] = v_cont[row]
        # a full window within one run: one |Phi_M^T c| per type, one product for all
        for t, rows_abs in abs_canonical.items():
            rows = ~cont & old & (kind[ks - 1] == t)
            if np.any(rows):
                acc[rows] += y[rows] @ rows_abs.T
        s_in[ks] = acc * allowance
    # the steady grid points without a continuation (those with one were kept above)
    for k, pos in steady_at.items():
        if 1 <= k <= k_total and not shared[k - 1] < span[k - 1]:
            v_steady[pos] = ends[k] if k in ends else canonical[int(kind[k - 1])]
    return s_in, v_steady


def _shared_pass(
    all_terms: tuple[_CellTerms, _CellTerms, NDArray[np.int64] | None],
    grid: _Grid,
    t: int,
    points: tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]],
    m_cells: int,
    extra: FloatArray | None,
    s_in: FloatArray,
    out: tuple[dict[int, FloatArray], dict[int, FloatArray], dict[int, FloatArray], set[int]],
) -> None:
    """The cells j < shared[k] of the grid points ks whose last cell is of type t
    (``points`` = (ks, shared, span)), into s_in[ks] (``_window_supports``).

    ``all_terms`` = (terms, shared_terms, expand): the directions' terms, those of the
    directions whose supports are summed (all, or the representatives), and each direction's
    position among them (None: all are summed).

    ``out`` = (starts, ends, canonical, steady): the rows at j = shared[k] of the grid points
    that continue go into starts[k]; the derived rows at the end of the window of a steady
    grid point that does not, into ends[k]; those of a full window of type t, into
    canonical[t]."""
    terms, summed, expand = all_terms
    ks, shared, span = points
    starts, ends, canonical, steady = out
    length = int(shared.max(initial=0))
    types = np.array([t])
    vb = terms.dirs.base[None].copy()
    w1 = summed.input_rows(vb)
    e1 = summed.ends(w1)
    w1_abs = np.abs(w1[0])
    prefix = np.zeros(summed.dirs.plus.size)
    resume = {int(j): ks[(shared == j) & (shared < span)] for j in np.unique(shared)}
    finish = {int(k): int(j) for k, j in zip(ks, shared, strict=True) if int(k) in steady}
    for j in range(length):
        vb_new = vb @ grid.steps[t]
        w0 = summed.input_rows(vb_new)
        e0 = summed.ends(w0)
        bound, tail = summed.bound(vb, e0, e1, types)
        prefix = prefix + bound[0]
        live = ks[shared > j]
        if extra is not None and live.size:
            # beta's support on cell k - 1 - j of every grid point whose run covers it
            w0_abs = np.abs(w0[0])
            beta = extra[live - 1 - j]  # (k, n)
            h = float(grid.widths[t])
            s_in[live] += (0.5 * h * (w0_abs + w1_abs) @ beta.T).T + np.outer(
                beta @ terms.a2b_cols[t], tail[0]
            )
            w1_abs = w0_abs
        done = ks[shared == j + 1]
        if done.size:
            s_in[done] += prefix if expand is None else prefix[expand]
        vb, e1 = vb_new, e0
        for k in resume.get(j + 1, ()):
            starts[int(k)] = vb[0].copy()
        for k, last in finish.items():
            if last == j + 1 and k not in starts:
                ends[k] = terms.dirs.derive(vb)[0]
        if j + 1 == m_cells:
            canonical[t] = terms.dirs.derive(vb)[0]


def _continue(
    terms: _CellTerms,
    grid: _Grid,
    ks: NDArray[np.int64],
    start: NDArray[np.int64],
    span: NDArray[np.int64],
    starts: dict[int, FloatArray],
    acc: FloatArray,
    extra: FloatArray | None,
) -> tuple[FloatArray, FloatArray]:
    """The cells start[k] <= j < span[k] of the grid points ks, in lockstep from the rows
    where their runs end; (acc with them, the derived rows at j = span) (``_window_supports``).

    The grid points are taken longest remainder first, so the ones still summing are always
    the first ``live`` rows: each step works on slices, and a finished row keeps its rows."""
    order = np.argsort(start - span, kind="stable")
    ks, start, span = ks[order], start[order], span[order]
    remaining = span - start
    vb = np.stack([starts[int(k)] for k in ks])
    w1 = terms.input_rows(vb)
    e1 = terms.ends(w1)
    w1_abs = np.abs(w1) if extra is not None else None
    out = acc[order].copy()
    for jj in range(int(remaining[0])):
        live = int(np.count_nonzero(remaining > jj))
        cell = ks[:live] - 1 - (start[:live] + jj)
        types = grid.ctype[cell]
        vb_new = np.matmul(vb[:live], grid.steps[types])
        w0 = terms.input_rows(vb_new)
        e0 = terms.ends(w0)
        bound, tail = terms.bound(vb[:live], e0, (e1[0][:live], e1[1][:live]), types)
        if extra is not None and w1_abs is not None:
            beta = extra[cell]  # (k, n): each row's own cell
            w0_abs = np.abs(w0)
            h = grid.widths[types]
            ends_b = np.einsum("kdi,ki->kd", w0_abs + w1_abs[:live], beta)
            bound = (
                bound
                + 0.5 * h[:, None] * ends_b
                + tail * np.einsum("ki,ki->k", terms.a2b_cols[types], beta)[:, None]
            )
            w1_abs = w0_abs
        out[:live] += bound
        vb[:live] = vb_new
        e1 = e0
    back = np.empty_like(order)
    back[order] = np.arange(order.size)
    return out[back], terms.dirs.derive(vb)[back]


def _steady_box(
    z_grid: FloatArray, r_units: FloatArray, k_units: FloatArray
) -> tuple[FloatArray, float]:
    """U >= sup_t |x(t)| beyond the grid, and theta (docstring's closure); U = inf if theta >= 1.

    Any rhs' >= rhs gives a super-solution S = (I - K)^{-1} rhs' ((I - K)^{-1} = sum K^k >= 0),
    from which the iterates still converge to the fixed point. A component of rhs that is
    (nearly) 0 (no input, an exact initial state, gamma_dot(0) = 1) puts theta =
    max (K S)_j / S_j at 1 by rounding; then S is taken from rhs + max(rhs), which proves
    theta < 1 whenever rho(K) is well below it.
    """
    m = z_grid.size
    base = z_grid + r_units
    best: tuple[float, FloatArray] | None = None
    theta = math.inf
    for floor in (1e-9, 1.0):
        rhs = base + floor * float(base.max(initial=0.0)) + 1e-300
        try:
            s = np.linalg.solve(np.eye(m) - k_units, rhs)
        except np.linalg.LinAlgError:
            return np.full(m, np.inf), math.inf
        if not np.all(np.isfinite(s)) or np.any(s <= 0.0):
            return np.full(m, np.inf), math.inf
        s = s * (1.0 + 1e-9) + 1e-300
        theta = float(np.max((k_units @ s) / s))
        # a margin below 1: theta is computed in floating point, and a K with rho(K) = 1 (a
        # mode that does not decay) must not pass on rounding
        if theta < 1.0 - 1e-6 and not np.any(k_units @ s + base > s):
            if best is None or theta < best[0]:
                best = (theta, s)
            if theta <= 0.5:
                break
    if best is None:
        return np.full(m, np.inf), theta
    theta, s = best
    u = s
    for _ in range(64):
        u = np.maximum(z_grid, r_units + k_units @ u)
    return u * (1.0 + 1e-12), theta


def _default_window(schedule: LaplacianSchedule, a: float, b: float) -> float:
    """8 / lambda (s) with lambda the decay rate of the tail (terminal) or the Floquet rate."""
    q = q_matrix(schedule.n)
    if schedule.closure == "terminal":
        a_t = dynamics_matrix(schedule.laplacians[-1], a, b, q)
        rate = -float(np.linalg.eigvals(a_t).real.max())
    else:
        phi = np.eye(2 * schedule.n - 1)
        for lap, h in zip(schedule.laplacians, schedule.durations, strict=True):
            phi = sla.expm(dynamics_matrix(lap, a, b, q) * h) @ phi
        top = float(np.abs(np.linalg.eigvals(phi)).max())
        rate = -math.log(top) / schedule.period if top > 0 else math.inf
    if not rate > 1e-6 * max(b, 1.0):  # a zero mode in floating point: no decay to use
        return math.nan
    return min(8.0 / rate, 60.0)


def _invalid(n: int, reason: str, ball: float, box: FloatArray, covers: str) -> TimingBound:
    nan = np.full(n, np.nan)
    return TimingBound(False, reason, np.full((n, n), np.nan), nan, nan.copy(), nan.copy(),
                       math.nan, math.nan, math.nan, math.nan, 0, ball, box, covers)  # fmt: skip


def _box_arg(name: str, value: ArrayLike | None, n: int, default: float) -> FloatArray:
    arr = np.full(n, default) if value is None else np.broadcast_to(
        np.asarray(value, dtype=float), (n,)
    ).copy()  # fmt: skip
    if np.any(np.isnan(arr)) or np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0 (or inf), got {arr}")
    return arr


def _envelope_horizon(schedule: LaplacianSchedule, envelope: PiecewiseBound | None) -> float:
    """Where an input envelope's tail begins (0 without one), after checking it."""
    if envelope is None:
        return 0.0
    n = schedule.n
    if schedule.closure != "terminal":
        raise ValueError("an input envelope needs the terminal closure")
    if envelope.bounds.shape[1] != n or np.any(envelope.bounds < 0) or np.any(envelope.tail < 0):
        raise ValueError(f"input_envelope must bound {n} inputs by values >= 0")
    return float(envelope.times[-1])


def reachable_timing(
    schedule: LaplacianSchedule,
    a: float,
    b: float,
    gamma0: ArrayLike,
    gamma_dot0: ArrayLike,
    *,
    alpha_ball: float = 0.0,
    alpha_box: ArrayLike | None = None,
    initial_box: tuple[ArrayLike, ArrayLike] | None = None,
    input_envelope: PiecewiseBound | None = None,
    options: ReachOptions | None = None,
) -> TimingBound:
    r"""Bound the timing gaps, gamma_dot and gamma_ddot of law (20) over t >= 0 (module docstring).

    Parameters
    ----------
    schedule : LaplacianSchedule
        L(t), with its closure (what follows its last switching time).
    a, b : float
        Gains of (20), 1/s^2 and 1/s.
    gamma0, gamma_dot0 : array_like, shape (n,)
        gamma_i(0) - o_i (s, with o_i the constant desired offsets) and gamma_dot_i(0)
        (dimensionless); the centre of the initial box.
    alpha_ball : float
        r >= 0 with ||alpha(t)|| <= r (g_alpha rho for a fleet bound rho); inf: not used.
    alpha_box : array_like, shape (n,), optional
        alpha_bar_i with |alpha_i(t)| <= alpha_bar_i (g_alpha rho_i); inf (default) not used.
    initial_box : (array_like, array_like), optional
        Radii (s, and dimensionless) of gamma_i(0) and gamma_dot_i(0) about the centre.
    input_envelope : PiecewiseBound, optional
        A second input beta entering like alpha, |beta_i(t)| <= beta_bar_i(t) (columns n):
        a flown network's links that may differ from the schedule's
        (:mod:`fleetsync.verify.flown_timing`). Needs the terminal closure; the grid then
        runs past ``input_envelope.times[-1]`` before its steady window, where beta_bar is
        the envelope's tail.
    options : ReachOptions, optional
        The cell width, the memory window and whether to resolve the cells.

    Returns
    -------
    TimingBound
    """
    opts = ReachOptions() if options is None else options
    cell_s, window_s, resolve = opts.cell_s, opts.window_s, opts.resolve
    g0 = np.asarray(gamma0, dtype=float)
    gd0 = np.asarray(gamma_dot0, dtype=float)
    n = schedule.n
    if g0.shape != (n,) or gd0.shape != (n,):
        raise ValueError(f"gamma0 and gamma_dot0 must have shape ({n},)")
    if not (a >= 0 and b > 0 and cell_s > 0 and math.isfinite(cell_s)):
        raise ValueError(f"need a >= 0, b > 0, cell_s > 0; got a={a}, b={b}, cell_s={cell_s}")
    if not alpha_ball >= 0:
        raise ValueError(f"alpha_ball must be >= 0, got {alpha_ball}")
    box = _box_arg("alpha_box", alpha_box, n, math.inf)
    covers = schedule.covers()
    window = _default_window(schedule, a, b) if window_s is None else float(window_s)
    if not window > 0:
        return _invalid(n, "the tail of the schedule does not decay (its final network is not "
                        "connected, or b = 0): no timing bound holds for all t", alpha_ball, box,
                        covers)  # fmt: skip
    grid = _grid(schedule, a, b, cell_s, window, _envelope_horizon(schedule, input_envelope))
    extra = (
        None if input_envelope is None else input_envelope.max_over(grid.times[:-1], grid.times[1:])
    )
    m = 2 * n - 1
    q = q_matrix(n)
    pair_dirs, pairs = timing_directions(n)
    p = pairs.shape[0]
    eye_n = np.eye(n)
    zpair = np.zeros((p, m))
    zpair[:, n - 1 :] = eye_n[pairs[:, 0]] - eye_n[pairs[:, 1]]
    zdir = np.zeros((n, m))
    zdir[:, n - 1 :] = eye_n
    # base rows: [Q^T, 0] (e_i - mean e) and the unit vectors; every direction is a difference
    base = np.vstack([np.hstack([q.T, np.zeros((n, n))]), np.eye(m)])
    none = base.shape[0]
    zrow = n + (n - 1) + np.arange(n)  # the unit rows of z_i
    # with resolve, also e_i - mean e itself (the base rows [Q^T, 0]), for each vehicle's
    # timing window in flight
    devs = np.arange(n) if resolve else np.zeros(0, dtype=np.int64)
    plus = np.concatenate([pairs[:, 0], zrow[pairs[:, 0]], zrow, n + np.arange(m), devs])
    minus = np.concatenate([pairs[:, 1], zrow[pairs[:, 1]], np.full(n + m + devs.size, none)])
    directions = _Directions(base, plus.astype(np.int64), minus.astype(np.int64))
    dirs = directions.rows
    assert np.allclose(dirs[:p], pair_dirs) and np.allclose(dirs[p : 2 * p], zpair)
    assert np.allclose(dirs[2 * p : 2 * p + n], zdir)
    sl_gap, sl_zp, sl_z = slice(0, p), slice(p, 2 * p), slice(2 * p, 2 * p + n)
    units = slice(2 * p + n, 2 * p + n + m)
    sl_dev = slice(2 * p + n + m, 2 * p + n + m + devs.size)
    m_cells = max(1, math.ceil(window / float(grid.widths.min()) - 1e-9))
    m_cells = min(m_cells, grid.ctype.size)

    # the initial state's part, exactly along the grid
    rg, rz = (np.zeros(n), np.zeros(n)) if initial_box is None else (
        _box_arg("initial_box[0]", initial_box[0], n, 0.0),
        _box_arg("initial_box[1]", initial_box[1], n, 0.0),
    )  # fmt: skip
    x0 = np.zeros((m, 1 + 2 * n))
    x0[: n - 1, 0] = q @ g0
    x0[n - 1 :, 0] = gd0 - 1.0
    x0[: n - 1, 1 : 1 + n] = q * rg
    x0[n - 1 :, 1 + n :] = np.diag(rz)
    # the centre and the box's generators that are not zero (an exact start has none)
    x0 = x0[:, np.concatenate([[True], rg > 0, rz > 0])]
    k_total = grid.ctype.size
    traj = np.empty((k_total + 1, m, x0.shape[1]))
    traj[0] = x0
    for k in range(k_total):
        traj[k + 1] = grid.steps[grid.ctype[k]] @ traj[k]
    rep = _symmetric_representatives(grid, box, extra, (p, n, m, devs.size))
    s_in, v_steady = _window_supports(grid, directions, m_cells, alpha_ball, box, units, extra,
                                      rep)  # fmt: skip
    # closure: the steady windows' input part (without their old part) and |Phi_M|
    steady = grid.steady
    abs_steady = np.abs(v_steady)
    r_steady = s_in[steady] - np.einsum(
        "sdm,sm->sd", abs_steady, s_in[steady - m_cells][:, units]
    )  # fmt: skip
    # up and down: c^T Phi x0 (from the base rows' projections: a direction is a difference
    # of two) plus the box's spread, plus the input support; in chunks, and down in the
    # place of the input support, since (K + 1, D) arrays are what the memory goes to (82 MB
    # each at 100 vehicles)
    up = np.empty_like(s_in)
    down = s_in
    chunk = max(1, _BLOCK_ROWS // max(1, dirs.shape[0] * x0.shape[1]))
    for k0 in range(0, k_total + 1, chunk):
        rows = slice(k0, k0 + chunk)
        proj = directions.derive(base @ traj[rows])  # (k, D, columns)
        centre, spread = proj[:, :, 0], np.abs(proj[:, :, 1:]).sum(axis=2)
        up[rows] = centre + spread + s_in[rows]
        down[rows] = -centre + spread + s_in[rows]
    del s_in
    z_box = np.maximum(up[:, units], down[:, units])  # not a view of a (K + 1, D) array
    k_units = abs_steady[:, units, :].max(axis=0)
    u_box, theta = _steady_box(z_box.max(axis=0), np.maximum(r_steady[:, units].max(axis=0), 0),
                               k_units)  # fmt: skip
    if not math.isfinite(theta) or not theta < 1.0 - 1e-6:
        return _invalid(n, f"the steady closure fails (theta = {theta:.4g} >= 1): a longer "
                        "window_s or a schedule whose tail decays faster", alpha_ball, box,
                        covers)  # fmt: skip
    tail = np.maximum(r_steady, 0.0) + np.einsum("sdm,m->sd", abs_steady, u_box)
    del abs_steady, v_steady
    prob = _Problem(pairs, dirs, (sl_gap, sl_zp, sl_z), a, b, alpha_ball, box, covers,
                    extra, None if input_envelope is None else input_envelope.tail,
                    sl_dev if resolve else None)  # fmt: skip
    bound = _enclose_cells(grid, prob, _Samples(up, down, z_box, tail, u_box), resolve)
    return replace(bound, theta=theta, window_s=float(m_cells * grid.widths.min()))


@dataclass(frozen=True, eq=False)
class _Problem:
    """The directions and the data of the enclosure."""

    pairs: NDArray[np.int64]
    dirs: FloatArray
    slices: tuple[slice, slice, slice]
    a: float
    b: float
    ball: float
    box: FloatArray
    covers: str
    extra: FloatArray | None = None  # (K, n) the envelope's bound on each cell
    extra_tail: FloatArray | None = None  # (n,) and after the grid
    deviations: slice | None = None  # the rows of e_i - mean e, when resolved


@dataclass(frozen=True, eq=False)
class _Samples:
    """Supports at the grid points (+c, -c), the unit box Z, the steady bound and its box U."""

    up: FloatArray
    down: FloatArray
    z_box: FloatArray
    tail: FloatArray
    u_box: FloatArray


def _enclose_cells(grid: _Grid, prob: _Problem, smp: _Samples, resolve: bool) -> TimingBound:
    """Sups over the cells of the grid and of the steady closure (docstring, between samples).

    Cell by cell independent, so computed in chunks of cells (the pairs' (cells, n (n - 1) / 2)
    arrays are what the memory goes to); the maxima are taken over the chunks."""
    sl_z = prob.slices[2]
    n = prob.box.size
    tail_row = smp.tail.max(axis=0)
    steady_types = np.unique(grid.ctype[grid.steady[:, None] - 1 - np.arange(1)].ravel())
    # cells of the grid: (left, right) sample supports; steady cells: the tail value both ends
    types = np.concatenate([grid.ctype, steady_types])
    # |alpha_i + beta_i| <= min(alpha_bar_i, r) + beta_bar_i on each cell (beta: the envelope)
    in_i = np.broadcast_to(np.minimum(prob.box, prob.ball), (types.size, n)).copy()
    r_in = np.full(types.size, min(prob.ball, float(np.linalg.norm(prob.box))))
    if prob.extra is not None and prob.extra_tail is not None:
        beta = np.vstack([prob.extra, np.repeat(prob.extra_tail[None], steady_types.size, 0)])
        in_i += beta
        r_in += np.linalg.norm(beta, axis=1)
    znorm = np.concatenate([np.linalg.norm(smp.z_box[:-1], axis=1),
                            np.full(steady_types.size, float(np.linalg.norm(smp.u_box)))])  # fmt: skip
    # ||A^T d|| of every z-pair direction, per cell type
    at_d = np.linalg.norm(np.einsum("tji,dj->tdi", grid.a_mats, prob.dirs[prob.slices[1]]), axis=2)
    if np.any(1.0 - 0.5 * prob.b * grid.widths <= 0):
        raise ValueError("cell_s too large for b: need b h / 2 < 1")
    p = prob.pairs.shape[0]
    chunk = max(1, _BLOCK_ROWS // max(1, 4 * p + n * n))
    gap_cells = np.empty((types.size, p))
    dev_cells = np.empty((types.size, 2 * n)) if prob.deviations is not None else None
    z_hi = np.full(n, -np.inf)
    z_lo = np.full(n, -np.inf)
    slope_max = np.full(n, -np.inf)
    for c0 in range(0, types.size, chunk):
        rows = np.arange(c0, min(c0 + chunk, types.size))
        cell = _CellChunk(grid, prob, smp, tail_row, rows, types[rows], in_i[rows])
        cellnorm = grid.grow[cell.types] * (znorm[rows] + cell.h * r_in[rows])  # Groenwall
        gap, zp, slope = cell.pairs(at_d[cell.types] * cellnorm[:, None])
        gap_cells[rows] = gap
        z_hi = np.maximum(
            z_hi, (0.5 * (cell.sum_ends("up", sl_z) + cell.h[:, None] * slope)).max(0)
        )
        z_lo = np.maximum(z_lo, (0.5 * (cell.sum_ends("down", sl_z)
                                        + cell.h[:, None] * slope)).max(0))  # fmt: skip
        slope_max = np.maximum(slope_max, slope.max(axis=0))
        if dev_cells is not None and prob.deviations is not None:
            # e_i - mean e moves at |z_i - mean z| <= (1/n) sum_j |z_i - z_j| on the cell
            zp_m = np.zeros((rows.size, n, n))
            zp_m[:, prob.pairs[:, 0], prob.pairs[:, 1]] = zp
            zp_m[:, prob.pairs[:, 1], prob.pairs[:, 0]] = zp
            rate = zp_m.sum(axis=2) / n
            sl = prob.deviations
            hi = 0.5 * (cell.sum_ends("up", sl) + cell.h[:, None] * rate)
            lo = 0.5 * (cell.sum_ends("down", sl) + cell.h[:, None] * rate)
            dev_cells[rows] = np.hstack([hi, lo])
    gap_sup = np.zeros((n, n))
    gap_sup[prob.pairs[:, 0], prob.pairs[:, 1]] = gap_cells.max(axis=0)
    gap_sup = gap_sup + gap_sup.T
    k_grid = grid.ctype.size
    cells_gap = deviations = None
    if resolve:
        cells_gap = PiecewiseBound(grid.times, gap_cells[:k_grid], gap_cells[k_grid:].max(axis=0))
    if dev_cells is not None:
        deviations = PiecewiseBound(grid.times, dev_cells[:k_grid], dev_cells[k_grid:].max(axis=0))
    return TimingBound(
        valid=True,
        reason="",
        pair_gap_s=gap_sup,
        gamma_dot_max=1.0 + z_hi,
        gamma_dot_min=1.0 - z_lo,
        gamma_ddot_max=slope_max,
        horizon_s=float(grid.times[-1]),
        cell_s=float(grid.widths.max()),
        window_s=math.nan,
        theta=math.nan,
        cells=int(grid.ctype.size),
        input_ball=float(prob.ball),
        input_box=prob.box,
        covers=prob.covers,
        pair_gap_cells=cells_gap,
        deviation_cells=deviations,
    )


@dataclass(frozen=True, eq=False)
class _CellChunk:
    """Consecutive cells of ``_enclose_cells``: their ends' supports, and the pair bounds."""

    grid: _Grid
    prob: _Problem
    smp: _Samples
    tail_row: FloatArray
    rows: NDArray[np.int64]
    types: NDArray[np.int64]
    in_i: FloatArray

    @property
    def h(self) -> FloatArray:
        return self.grid.widths[self.types]

    def _ends(self, x: FloatArray, sl: slice) -> tuple[FloatArray, FloatArray]:
        """x at the left and the right end of each cell, directions sl; a steady cell (after
        the grid's cells) has the tail's bound at both."""
        on_grid = self.rows[self.rows < self.grid.ctype.size]
        held = np.repeat(self.tail_row[sl][None], self.rows.size - on_grid.size, 0)
        return np.vstack([x[on_grid, sl], held]), np.vstack([x[on_grid + 1, sl], held])

    def sum_ends(self, which: str, sl: slice) -> FloatArray:
        """left + right of the support ``which`` ("up", "down", or "both": the larger)."""
        if which == "both":
            up, down = self._ends(self.smp.up, sl), self._ends(self.smp.down, sl)
            return np.maximum(up[0], down[0]) + np.maximum(up[1], down[1])
        return np.add(*self._ends(self.smp.up if which == "up" else self.smp.down, sl))

    def pairs(self, crude_norm: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(gap, zp, slope) on each cell: the sups of |e_i - e_j|, |z_i - z_j| and
        |gamma_ddot_i| (module docstring, "Between samples"), from the crude slope's
        ||A^T d|| ||x|| part."""
        prob, h, n = self.prob, self.h, self.prob.box.size
        sl_gap, sl_zp, sl_z = prob.slices
        first, second = prob.pairs[:, 0], prob.pairs[:, 1]
        # crude slopes of z_i - z_j: ||A^T d|| ||x|| + |alpha_i| + |alpha_j|
        crude = crude_norm + self.in_i[:, first] + self.in_i[:, second]
        zp_ends = self.sum_ends("both", sl_zp)
        zp = 0.5 * (zp_ends + h[:, None] * crude)
        zp_ends = 0.5 * zp_ends
        gap = 0.5 * (self.sum_ends("both", sl_gap) + h[:, None] * zp)
        weights = -self.grid.laps[self.types]  # off-diagonal link weights w_ij >= 0
        idx = np.arange(n)
        weights[:, idx, idx] = 0.0
        zabs = 0.5 * self.sum_ends("both", sl_z)
        denom = 1.0 - 0.5 * prob.b * h
        gap_ends = gap - 0.5 * h[:, None] * zp
        gap_m = np.zeros((self.rows.size, n, n))
        slope = np.zeros((self.rows.size, n))
        for _ in range(3):
            # each pass bounds gamma_ddot from the gaps, then z_i - z_j from gamma_ddot, then
            # the gaps again: every quantity stays an upper bound, each pass can only lower it
            gap_m[:, first, second] = gap
            gap_m[:, second, first] = gap
            g_i = prob.a * np.einsum("kij,kij->ki", weights, gap_m)
            zc = (zabs + 0.5 * h[:, None] * (g_i + self.in_i)) / denom[:, None]
            slope = g_i + prob.b * zc + self.in_i  # sup_cell |gamma_ddot_i|
            zp = np.minimum(zp, zp_ends + 0.5 * h[:, None] * (slope[:, first] + slope[:, second]))
            gap = np.minimum(gap, gap_ends + 0.5 * h[:, None] * zp)
        return gap, zp, slope
