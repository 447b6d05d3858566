r"""Lyapunov certificates of a piecewise-constant linear system x' = A(t) x: the shared engine.

The system is given on a knot grid t_0 < ... < t_K with A(t) = A_k on [t_k, t_{k+1}) and a
closure: "periodic" (the grid spans one period and repeats) or "terminal" (A_terminal for
t >= t_K). Two certificate forms, both exact on every interval:

**sampled** (from the transition matrices F_k = e^{A_k h_k}): matrices W_k at the knots with

.. math::
    W_k \ \succeq\ e^{2\lambda h_k} F_k^T W_{k+1} F_k + G_k, \qquad k = 0..K-1,

(W_K = W_0 when periodic; for terminal closure A_T^T W_K + W_K A_T + 2 lambda W_K <= 0).
Between knots V(t, x) = x^T F(t_{k+1}-t)^T W_{k+1} F(t_{k+1}-t) x e^{2 lambda (t_{k+1}-t)}
+ (dissipation) follows the flow exactly, and V jumps down at every knot, so
V(t) <= e^{-2 lambda t} V(0) with no interpolation error at all. With G_k = 0 this proves
the rate lambda; with lambda = 0 and G_k = int_0^{h_k} e^{A^T s} e^{A s} ds it proves
P' + A^T P + P A = -I between knots (the form of (28)). Engines: :func:`sampled_lyapunov`
(the periodic discrete Lyapunov equation over the transition matrices, numpy) and
:class:`SampledSDP` (an SDP solved by Clarabel).

**pwl** (docs/math.md): W(t) continuous and affine on each interval; the LMI
W' + A^T W + W A + 2 lambda W <= -M is affine in t there, so it holds on the whole interval
iff it holds at both ends: :class:`PwlSDP`, and the gain LMI :class:`PwlGainSDP`.

The SDP classes are built once per block and handed to Clarabel in its own conic form by
:class:`ChainedLMIs`: every LMI is a sum of linear maps of the matrix variables in scaled
half-vectorised coordinates, and the rate only rescales stored entries, so a bisection step
is one Clarabel solve. Performance note: written in cvxpy the same problems are DPP and
compile once per block, but that compilation (0.1-0.3 s for each of the ~15 block problems
of swap8) was most of the certify stage; the tests build every problem in cvxpy as well and
check that both give the same optimum (``tests/verify/test_sdp.py``). The constants kappa1,
kappa2 of a certificate are computed by the independent re-check, :mod:`fleetsync.verify.recheck`.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Generic, Literal, TypeVar

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BisectionResult",
    "ChainedLMIs",
    "PiecewiseSystem",
    "PwlGainSDP",
    "PwlSDP",
    "SampledSDP",
    "bisect_rate",
    "floquet_rate",
    "knot_grid",
    "sampled_lmis_hold",
    "sampled_lyapunov",
    "sampled_rates",
    "sdp_size",
    "smat",
    "svec",
    "sym",
    "symmetric_gram_integral",
    "transition_matrices",
]

FloatArray = NDArray[np.float64]
Closure = Literal["periodic", "terminal"]


def sym(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Symmetric part (X + X^T)/2 over the last two axes."""
    return 0.5 * (x + np.swapaxes(x, -1, -2))


# ------------------------------------------------------------------------------ the system


@dataclass(frozen=True, eq=False)
class PiecewiseSystem:
    r"""x' = A_k x on [t_k, t_{k+1}), k = 0..K-1, with a closure.

    Attributes
    ----------
    knot_times : ndarray, shape (K+1,)
        Knots (s), strictly increasing.
    a_mats : ndarray, shape (K, m, m)
        A on each knot interval (1/s).
    closure : {"periodic", "terminal"}
    a_terminal : ndarray, shape (m, m) or None
        A held for t >= t_K (terminal closure only).
    """

    knot_times: FloatArray
    a_mats: FloatArray
    closure: Closure
    a_terminal: FloatArray | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.knot_times, dtype=float)
        a = np.asarray(self.a_mats, dtype=float)
        if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
            raise ValueError("knot_times must be 1-D, with >= 2 strictly increasing entries")
        if a.ndim != 3 or a.shape[0] != t.size - 1 or a.shape[1] != a.shape[2]:
            raise ValueError(f"a_mats must have shape (K, m, m) with K = {t.size - 1}")
        if self.closure not in ("periodic", "terminal"):
            raise ValueError(f"closure must be 'periodic' or 'terminal', got {self.closure!r}")
        if self.closure == "terminal":
            if self.a_terminal is None:
                raise ValueError("a_terminal is required for terminal closure")
            at = np.asarray(self.a_terminal, dtype=float)
            if at.shape != a.shape[1:]:
                raise ValueError(f"a_terminal must have shape {a.shape[1:]}")
            object.__setattr__(self, "a_terminal", at)
        object.__setattr__(self, "knot_times", t)
        object.__setattr__(self, "a_mats", a)

    @property
    def steps(self) -> FloatArray:
        """Knot interval lengths h_k (s)."""
        return np.diff(self.knot_times)

    @property
    def terminal_matrix(self) -> FloatArray:
        """A_terminal (terminal closure only; ValueError for a periodic system)."""
        if self.a_terminal is None:
            raise ValueError("a periodic system has no terminal matrix")
        return self.a_terminal

    @property
    def m(self) -> int:
        """State dimension."""
        return int(self.a_mats.shape[1])

    @property
    def num_intervals(self) -> int:
        """K."""
        return int(self.a_mats.shape[0])


def knot_grid(
    switch_times: ArrayLike, subdivisions: int | ArrayLike = 1, max_step: float = math.inf
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Knots: every switching time, each interval split into ``subdivisions`` equal pieces.

    An interval longer than ``max_step`` (s) is split into more pieces, none longer than it:
    the sampled form is exact on any grid that contains the switching times, and a long
    interval held on one knot overflows the growth factor e^{lambda h} (one 5000 s interval
    at b = 10 made e^{lambda h} = inf and the Lyapunov solve raised on NaNs).

    Returns
    -------
    knot_times : ndarray, shape (K+1,)
    segment : ndarray of int, shape (K,)
        The schedule interval each knot interval lies in.
    """
    t = np.asarray(switch_times, dtype=float)
    s = t.size - 1
    sub = np.broadcast_to(np.asarray(subdivisions), (s,)).astype(int)
    if np.any(sub < 1):
        raise ValueError("subdivisions must be >= 1")
    if not max_step > 0.0:
        raise ValueError(f"max_step must be > 0 (s), got {max_step}")
    if math.isfinite(max_step):
        sub = np.maximum(sub, np.ceil(np.diff(t) / max_step).astype(int))
    pieces = [np.linspace(t[i], t[i + 1], sub[i] + 1)[:-1] for i in range(s)]
    knots = np.concatenate([*pieces, t[-1:]])
    return knots, np.repeat(np.arange(s), sub)


def transition_matrices(system: PiecewiseSystem) -> FloatArray:
    """F_k = expm(A_k h_k), shape (K, m, m)."""
    return sla.expm(system.a_mats * system.steps[:, None, None])


def floquet_rate(system: PiecewiseSystem, transitions: FloatArray | None = None) -> float:
    r"""Best exponential rate any certificate can prove (1/s).

    Periodic: -ln rho(Phi)/period with Phi = F_{K-1} ... F_0 the monodromy matrix;
    terminal: -max Re eig(A_terminal) (the transient before t_K does not limit the rate).
    """
    if system.closure == "terminal":
        return float(-np.linalg.eigvals(system.terminal_matrix).real.max())
    f = transition_matrices(system) if transitions is None else transitions
    phi = np.eye(system.m)
    log_scale = 0.0  # phi is kept at norm 1 (a long period underflowed it to rho = 0: rate inf)
    for fk in f:
        phi = fk @ phi
        norm = float(np.abs(phi).max())
        if norm == 0.0 or not math.isfinite(norm):
            return math.inf if norm == 0.0 else -math.inf
        phi /= norm
        log_scale += math.log(norm)
    rho = float(np.abs(np.linalg.eigvals(phi)).max())
    period = float(system.knot_times[-1] - system.knot_times[0])
    if rho <= 0.0:
        return math.inf
    return -(math.log(rho) + log_scale) / period


def symmetric_gram_integral(
    a_mat: FloatArray, h: float | FloatArray, weight: FloatArray
) -> FloatArray:
    r"""G = int_0^h e^{A^T s} R e^{A s} ds by Van Loan's block exponential, then doublings.

    ``a_mat`` (m, m) with a scalar ``h``, or a stack (K, m, m) with h of shape (K,): one
    batched matrix exponential for all of them. On a step :math:`\delta = h / 2^j` with
    :math:`\|A\|_1 \delta \le 1/2`,

    .. math::
        \exp\left(\begin{bmatrix} -A^T & R \\ 0 & A \end{bmatrix} \delta\right)
        = \begin{bmatrix} e^{-A^T\delta} & X \\ 0 & e^{A\delta} \end{bmatrix},
        \quad G_\delta = e^{A^T \delta} X,

    and j doublings :math:`G_{2\delta} = G_\delta + e^{A^T\delta} G_\delta e^{A\delta}`.
    Van Loan on a whole long interval forms :math:`e^{-A^T h}`, which overflowed for a fast
    block held long (30 vehicles linked all-to-all, (a/b) n = 25 1/s over one 30 s interval)
    and turned a PE network's certificate into "not exponentially stable".
    """
    a = np.asarray(a_mat, dtype=float)
    stack = a.ndim == 3
    a = a if stack else a[None]
    steps = np.broadcast_to(np.asarray(h, dtype=float), (a.shape[0],))
    m = a.shape[1]
    norm1 = np.abs(a).sum(axis=1).max(axis=1)
    halvings = np.ceil(np.log2(np.maximum(norm1 * steps / 0.5, 1.0))).astype(int)
    c = np.zeros((a.shape[0], 2 * m, 2 * m))
    c[:, :m, :m] = -np.swapaxes(a, 1, 2)
    c[:, :m, m:] = weight
    c[:, m:, m:] = a
    f = sla.expm(c * (steps / 2.0**halvings)[:, None, None])
    flow = f[:, m:, m:]  # e^{A delta}
    g = sym(np.swapaxes(flow, 1, 2) @ f[:, :m, m:])
    for level in range(int(halvings.max(initial=0))):
        k = halvings > level
        g[k] = sym(g[k] + np.swapaxes(flow[k], 1, 2) @ g[k] @ flow[k])
        flow[k] = flow[k] @ flow[k]
    return g if stack else g[0]


# --------------------------------------------------------------------- sampled, numpy engine


def sampled_lyapunov(
    transitions: FloatArray,
    steps: FloatArray,
    rate: float,
    dissipation: FloatArray,
    closure: Closure,
    a_terminal: FloatArray | None = None,
    terminal_weight: FloatArray | None = None,
) -> FloatArray | None:
    r"""Knot matrices of the sampled certificate from the transition matrices (numpy).

    Solves W_k = e^{2 lambda h_k} F_k^T W_{k+1} F_k + Q_k with Q_k = ``dissipation[k]`` >= 0:
    for periodic closure W_0 is the solution of the discrete Lyapunov equation of the
    monodromy, W_0 = Psi^T W_0 Psi + Gamma, which exists iff lambda is below the Floquet rate;
    for terminal closure W_K solves A_T^T W + W A_T + 2 lambda W = -R_T. Then the knots
    follow backwards in time, a stable recursion.

    Returns
    -------
    ndarray, shape (K+1, m, m), or None if lambda is not below the achievable rate.
    """
    k_int, m, _ = transitions.shape
    with np.errstate(over="ignore", invalid="ignore"):
        g = transitions * np.exp(rate * steps)[:, None, None]
    if not np.all(np.isfinite(g)):
        return None  # e^{lambda h} overflowed: no answer at this rate (split long intervals)
    if closure == "periodic":
        psi = np.eye(m)
        gamma = np.zeros((m, m))
        with np.errstate(over="ignore", invalid="ignore"):
            for k in range(k_int):
                gamma += psi.T @ dissipation[k] @ psi
                psi = g[k] @ psi
        if not (np.all(np.isfinite(psi)) and np.all(np.isfinite(gamma))):
            return None
        if float(np.abs(np.linalg.eigvals(psi)).max()) >= 1.0 - 1e-12:
            return None
        w_end = sla.solve_discrete_lyapunov(psi.T, sym(gamma))
    else:
        assert a_terminal is not None
        at = a_terminal + rate * np.eye(m)
        if float(np.linalg.eigvals(at).real.max()) >= -1e-12:
            return None
        r_t = np.eye(m) if terminal_weight is None else terminal_weight
        with warnings.catch_warnings():
            # Near the top rate a critically damped A_T (b^2 = 4 a lambda: a double eigenvalue)
            # leaves A_T + lambda I a nearly defective pair close to 0, and LAPACK's trsyl
            # perturbs it (scipy warns). Whatever it returns is checked: positive definite
            # below, then the LMIs and the independent re-check in the callers.
            warnings.filterwarnings("ignore", 'Input "a" has an eigenvalue pair', RuntimeWarning)
            w_end = sla.solve_continuous_lyapunov(at.T, -r_t)
    w = np.empty((k_int + 1, m, m))
    w[k_int] = sym(w_end)
    for k in range(k_int - 1, -1, -1):
        w[k] = sym(g[k].T @ w[k + 1] @ g[k] + dissipation[k])
    if closure == "periodic":
        w[k_int] = w[0]
    if not np.all(np.isfinite(w)) or not _positive_definite(w):
        return None
    return w


def sampled_rates(
    transitions: FloatArray,
    steps: FloatArray,
    w: FloatArray,
    closure: Closure,
    a_terminal: FloatArray | None = None,
) -> FloatArray:
    r"""Largest rate each knot condition of the sampled form proves (1/s), shape (K,) or (K+1,).

    lambda_k = -ln(mu_k)/(2 h_k) with mu_k the largest generalised eigenvalue of
    (F_k^T W_{k+1} F_k, W_k), computed for all knots at once through the Cholesky factors of
    the W_k; for terminal closure one more entry, -max eig(A^T W + W A, W)/2. -inf where a
    W_k is not positive definite.
    """
    k_int = transitions.shape[0]
    ws = sym(w[: k_int + 1])
    try:
        chol = np.linalg.cholesky(ws)
    except np.linalg.LinAlgError:
        return np.full(k_int + (closure == "terminal"), -math.inf)
    nxt = ws[1 : k_int + 1]
    lhs = sym(np.swapaxes(transitions, 1, 2) @ nxt @ transitions)
    left = np.linalg.solve(chol[:k_int], lhs)
    red = np.linalg.solve(chol[:k_int], np.swapaxes(left, 1, 2))
    mu = np.linalg.eigvalsh(sym(red))[:, -1]
    with np.errstate(divide="ignore"):
        out = np.where(mu > 0, -np.log(np.maximum(mu, 1e-300)) / (2.0 * steps), math.inf)
    if closure == "terminal":
        assert a_terminal is not None
        wk = ws[-1]
        lt = chol[-1]
        m = sym(a_terminal.T @ wk + wk @ a_terminal)
        red_t = np.linalg.solve(lt, np.linalg.solve(lt, m).T)
        out = np.append(out, -0.5 * np.linalg.eigvalsh(sym(red_t))[-1])
    return np.asarray(out, dtype=float)


def _positive_definite(mats: FloatArray) -> bool:
    """Whether every matrix of the stack is numerically positive definite (Cholesky succeeds)."""
    try:
        np.linalg.cholesky(mats)
    except np.linalg.LinAlgError:
        return False
    return True


def sampled_lmis_hold(
    transitions: FloatArray,
    steps: FloatArray,
    w: FloatArray,
    rate: float,
    closure: Closure,
    a_terminal: FloatArray | None = None,
) -> bool:
    r"""Whether the sampled-form knot conditions hold at ``rate``: min(:func:`sampled_rates`) >= rate.

    .. math::
        W_k - e^{2 \lambda h_k} F_k^T W_{k+1} F_k \succ 0 \; (k < K), \qquad
        -(A_T^T W_K + W_K A_T) - 2 \lambda W_K \succ 0 \; \text{(terminal closure)},

    each decided by one Cholesky factorisation (a third of the work of the generalised
    eigenvalues :func:`sampled_rates` computes, and none of its solves): the question a rate
    search asks of every candidate W. W_k positive definite is required too.
    """
    k_int = transitions.shape[0]
    ws = sym(w[: k_int + 1])
    if not _positive_definite(ws):
        return False
    grow = np.exp(2.0 * rate * steps)[:, None, None]
    gap = ws[:k_int] - grow * sym(np.swapaxes(transitions, 1, 2) @ ws[1:] @ transitions)
    if not _positive_definite(sym(gap)):
        return False
    if closure == "terminal":
        assert a_terminal is not None
        wk = ws[-1]
        return _positive_definite(-sym(a_terminal.T @ wk + wk @ a_terminal) - 2.0 * rate * wk)
    return True


# ----------------------------------------------------------------------------- SDP helpers


def sdp_size(num_cones: int, cone_size: int) -> float:
    r"""Size of a chained-LMI SDP, the quantity the engine rule compares (dimensionless).

    size = C (e / 105)^{2.5}, with C PSD cones of side m and e = m(m+1)/2 entries each:
    one 14 x 14 cone (105 entries) counts 1. An interior-point iteration on these chained
    LMIs factors a banded KKT system whose blocks have e^2 entries, and the iteration count
    grows slowly, so the work per solve grows like C e^{2.5} (fitted on 21 cones of side 14
    and of side 30, whose solve times differ by a factor 43 = (465/105)^{2.5}). A size is a
    property of the problem, the same on every machine; the threshold the engine compares it
    with (:data:`fleetsync.verify.sdp_full.SDP_MAX_SIZE`) is what fixes the cost one accepts.
    """
    entries = cone_size * (cone_size + 1) / 2.0
    return num_cones * (entries / 105.0) ** 2.5


@functools.lru_cache(maxsize=64)
def _triangle(m: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(rows, cols) of Clarabel's PSD-triangle order: upper triangle, column by column."""
    cols, rows = np.triu_indices(m)[::-1]
    order = np.lexsort((rows, cols))
    r, c = rows[order], cols[order]
    r.setflags(write=False)
    c.setflags(write=False)
    return r, c


def svec(x: FloatArray) -> FloatArray:
    r"""Scaled half-vectorisation (..., m, m) -> (..., m(m+1)/2), Clarabel's PSDTriangleConeT order.

    Off-diagonal entries are scaled by sqrt(2), so <svec X, svec Y> = trace(X Y).
    """
    m = x.shape[-1]
    r, c = _triangle(m)
    scale = np.where(r == c, 1.0, math.sqrt(2.0))
    return np.asarray(x[..., r, c] * scale)


def smat(v: FloatArray, m: int) -> FloatArray:
    """Inverse of :func:`svec`: (..., m(m+1)/2) -> symmetric (..., m, m)."""
    r, c = _triangle(m)
    scale = np.where(r == c, 1.0, 1.0 / math.sqrt(2.0))
    out = np.zeros((*v.shape[:-1], m, m))
    out[..., r, c] = v * scale
    out[..., c, r] = v * scale
    return out


def _linear_map(fn: Callable[[FloatArray], FloatArray], m: int) -> FloatArray:
    """Matrix of the linear map svec(W) -> svec(fn(W)) for symmetric m x m W, (e_out, e_in)."""
    e_in = m * (m + 1) // 2
    basis = smat(np.eye(e_in), m)  # (e_in, m, m)
    return np.asarray(svec(fn(basis)).T)


class ChainedLMIs:
    r"""A linear SDP over symmetric matrix variables W_0..W_{V-1} and scalars, in Clarabel's form.

    Each LMI is C + sum_j coef_j * Map_j(W_{v_j}) + sum_i s_i S_i >= 0 (one PSD cone), where
    a coefficient is 1 or a parameter p[slot] given at solve time (the rate enters only through
    such factors). The conic data are assembled once: every Map_j is the matrix of a linear
    map in scaled half-vectorised coordinates (:func:`svec`), so a re-solve at a new rate only
    rescales stored entries and calls Clarabel, with no modelling layer to compile. Clarabel
    solves min q^T x s.t. b - A x in K with x = [svec W_0, ..., svec W_{V-1}, scalars].

    Parameters
    ----------
    m : int
        Side of every matrix variable.
    num_mats, num_scalars : int
    """

    def __init__(self, m: int, num_mats: int, num_scalars: int) -> None:
        self.m, self.num_mats, self.num_scalars = m, num_mats, num_scalars
        self._e = m * (m + 1) // 2
        self._rows: list[NDArray[np.int64]] = []
        self._cols: list[NDArray[np.int64]] = []
        self._vals: list[FloatArray] = []
        self._slots: list[NDArray[np.int64]] = []
        self._b: list[FloatArray] = []
        self._cones: list[int] = []
        self._next_row = 0
        self.objective = np.zeros(num_mats * self._e + num_scalars)

    def scalar_index(self, i: int) -> int:
        return self.num_mats * self._e + i

    def add(
        self,
        size: int,
        const: FloatArray | None,
        terms: list[tuple[int, FloatArray, int]],
        scalars: Sequence[tuple[int, FloatArray]] = (),
    ) -> None:
        """One LMI of side ``size``: terms (variable, map (e_out, e_in), slot or -1), scalars (index, S)."""
        r0 = self._next_row
        e_out = size * (size + 1) // 2
        for var, mat, slot in terms:
            rr, cc = np.nonzero(mat)
            self._rows.append(r0 + rr)
            self._cols.append(var * self._e + cc)
            self._vals.append(-mat[rr, cc])
            self._slots.append(np.full(rr.size, slot))
        for idx, s_mat in scalars:
            col = svec(s_mat)
            rr = np.flatnonzero(col)
            self._rows.append(r0 + rr)
            self._cols.append(np.full(rr.size, self.scalar_index(idx)))
            self._vals.append(-col[rr])
            self._slots.append(np.full(rr.size, -1))
        self._b.append(np.zeros(e_out) if const is None else svec(const))
        self._cones.append(size)
        self._next_row += e_out

    def freeze(self) -> None:
        """Concatenate the stored entries (call once, after the last :meth:`add`)."""
        self._r = np.concatenate(self._rows)
        self._c = np.concatenate(self._cols)
        self._v = np.concatenate(self._vals)
        self._s = np.concatenate(self._slots)
        self._bvec = np.concatenate(self._b)

    def solve(self, params: FloatArray, time_limit_s: float = math.inf) -> FloatArray | None:
        """x at the optimum for these parameter values, or None if Clarabel found none.

        ``time_limit_s`` is Clarabel's own time limit: a solve stopped by it returns None.
        """
        import clarabel
        import scipy.sparse as sp

        p = np.append(np.asarray(params, dtype=float), 1.0)  # slot -1 -> factor 1
        nx = self.objective.size
        a_mat = sp.csc_matrix(
            (self._v * p[self._s], (self._r, self._c)), shape=(self._next_row, nx)
        )
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        # the re-check decides validity and the LMIs carry a margin: 1e-6 gaps suffice
        settings.tol_gap_abs = 1e-6
        settings.tol_gap_rel = 1e-6
        settings.tol_feas = 1e-7
        settings.direct_solve_method = "faer"  # supernodal LDL: faster on the larger blocks
        if math.isfinite(time_limit_s):
            settings.time_limit = max(float(time_limit_s), 1e-3)
        cones = [clarabel.PSDTriangleConeT(k) for k in self._cones]
        solver = clarabel.DefaultSolver(
            sp.csc_matrix((nx, nx)), self.objective, a_mat, self._bvec, cones, settings
        )
        sol = solver.solve()
        if str(sol.status) not in ("Solved", "AlmostSolved"):
            return None
        x = np.asarray(sol.x, dtype=float)
        return x if np.all(np.isfinite(x)) else None

    def matrices(self, x: FloatArray) -> FloatArray:
        """The matrix variables of a solution, (V, m, m)."""
        return smat(x[: self.num_mats * self._e].reshape(self.num_mats, self._e), self.m)


def _identity_map(m: int) -> FloatArray:
    return np.eye(m * (m + 1) // 2)


def _congruence_map(f: FloatArray) -> FloatArray:
    """svec(W) -> svec(F^T W F)."""
    return _linear_map(lambda w: np.swapaxes(f, 0, 1) @ w @ f, f.shape[0])


def _lyapunov_map(a_mat: FloatArray) -> FloatArray:
    """svec(W) -> svec(A^T W + W A)."""
    return _linear_map(lambda w: a_mat.T @ w + w @ a_mat, a_mat.shape[0])


def _knots(lmis: ChainedLMIs, x: FloatArray | None, closure: str) -> FloatArray | None:
    """Knot matrices (K+1, m, m) of a solution; a periodic closure repeats W_0 at the end."""
    if x is None:
        return None
    w = sym(lmis.matrices(x))
    return np.concatenate([w, w[:1]]) if closure == "periodic" else w


class SampledSDP:
    r"""SDP of the sampled form, assembled once and solved for many rates (Clarabel).

    Variables W_k (knot matrices), t. Constraints

    .. math::
        W_k - p_k F_k^T W_{k+1} F_k - G_k \succeq \epsilon I, \quad W_k \succeq \ell I,

    p_k = e^{2 lambda h_k} (set per solve), terminal A_T^T W_K + W_K A_T + 2 lambda W_K <=
    -eps I, and the objective: "w0" minimises t with W_0 <= t I (the transient bound from
    t = 0 only needs W_0), "max" minimises t with every W_k <= t I.

    Parameters
    ----------
    system : PiecewiseSystem
    transitions : ndarray, shape (K, m, m)
    dissipation : ndarray, shape (K, m, m), optional
        G_k (constant); None for none.
    terminal_dissipation : ndarray, shape (m, m), optional
        D_T in -(A_T^T W_K + W_K A_T) - 2 lambda W_K - D_T >= eps I (terminal closure).
    objective : {"w0", "max"}
    lower : float
        l, the normalisation W_k >= l I.
    margin : float
        eps, strictness kept against solver tolerances.
    """

    def __init__(
        self,
        system: PiecewiseSystem,
        transitions: FloatArray,
        *,
        dissipation: FloatArray | None = None,
        terminal_dissipation: FloatArray | None = None,
        objective: Literal["w0", "max"] = "w0",
        lower: float = 1.0,
        margin: float = 1e-6,
    ) -> None:
        k_int, m = system.num_intervals, system.m
        self.system = system
        self.steps = system.steps
        nvar = k_int if system.closure == "periodic" else k_int + 1
        lmis = ChainedLMIs(m, nvar, 1)
        eye, ident = np.eye(m), _identity_map(m)
        lam_slot = k_int  # parameters: p_0..p_{K-1}, lambda
        for k in range(k_int):
            nxt = (k + 1) % nvar
            const = -margin * eye if dissipation is None else -dissipation[k] - margin * eye
            terms = [(k, ident, -1), (nxt, -_congruence_map(transitions[k]), k)]
            lmis.add(m, const, terms)
        if system.closure == "terminal":
            const = -margin * eye
            if terminal_dissipation is not None:
                const = const - terminal_dissipation
            last = nvar - 1
            lyap = _lyapunov_map(system.terminal_matrix)
            lmis.add(m, const, [(last, -lyap, -1), (last, -2.0 * ident, lam_slot)])
        for k in range(nvar):
            lmis.add(m, -lower * eye, [(k, ident, -1)])
        for k in range(1 if objective == "w0" else nvar):
            lmis.add(m, None, [(k, -ident, -1)], [(0, eye)])
        lmis.objective[lmis.scalar_index(0)] = 1.0
        lmis.freeze()
        self.lmis = lmis

    def solve(self, rate: float, time_limit_s: float = math.inf) -> FloatArray | None:
        """Knot matrices (K+1, m, m) at this rate, or None if the solver found none."""
        params = np.append(np.exp(2.0 * rate * self.steps), max(rate, 0.0))
        return _knots(self.lmis, self.lmis.solve(params, time_limit_s), self.system.closure)


class PwlSDP:
    r"""SDP of the piecewise-linear form (docs/math.md), assembled once, solved per rate.

    W_k at the knots, W affine in between; for each interval and both ends e in {k, k+1}:

    .. math::
        \frac{W_{k+1} - W_k}{h_k} + A_k^T W_e + W_e A_k + 2\lambda W_e \preceq -M,

    l I <= W_k <= t I, minimise t (periodic: W_K = W_0; terminal: A_T^T W_K + W_K A_T +
    2 lambda W_K <= -M). M = ``margin`` I (a strictness margin for a rate certificate, or
    c3 I for (28)).
    """

    def __init__(
        self,
        system: PiecewiseSystem,
        *,
        margin: float = 1e-6,
        lower: float = 1.0,
    ) -> None:
        k_int, m = system.num_intervals, system.m
        self.system = system
        nvar = k_int if system.closure == "periodic" else k_int + 1
        lmis = ChainedLMIs(m, nvar, 1)
        eye, ident = np.eye(m), _identity_map(m)
        steps = system.steps
        for k in range(k_int):
            nxt = (k + 1) % nvar
            lyap = _lyapunov_map(system.a_mats[k])
            for e in (k, nxt):
                terms = [(nxt, -ident / steps[k], -1), (k, ident / steps[k], -1)]
                terms += [(e, -lyap, -1), (e, -2.0 * ident, 0)]
                lmis.add(m, -margin * eye, terms)
        if system.closure == "terminal":
            last = nvar - 1
            lyap = _lyapunov_map(system.terminal_matrix)
            lmis.add(m, -margin * eye, [(last, -lyap, -1), (last, -2.0 * ident, 0)])
        for k in range(nvar):
            lmis.add(m, -lower * eye, [(k, ident, -1)])
            lmis.add(m, None, [(k, -ident, -1)], [(0, eye)])
        lmis.objective[lmis.scalar_index(0)] = 1.0
        lmis.freeze()
        self.lmis = lmis

    def solve(self, rate: float, time_limit_s: float = math.inf) -> FloatArray | None:
        """Knot matrices (K+1, m, m) at this rate, or None."""
        x = self.lmis.solve(np.array([max(rate, 0.0)]), time_limit_s)
        return _knots(self.lmis, x, self.system.closure)


class PwlGainSDP:
    r"""Gain LMI of the piecewise-linear form, assembled once, solved per rate lambda_u.

    .. math::
        \begin{bmatrix} W' + A^T W + W A + 2\lambda_u W & W B \\ B^T W & -\sigma I
        \end{bmatrix} \preceq -\epsilon I \ \text{at both ends}, \quad W \succeq I,

    minimise sigma. Then V' <= -2 lambda_u V + sigma ||u||^2 and, from x(0) = 0,
    ||x(t)|| <= sqrt(sigma / (2 lambda_u)) sup ||u||.
    """

    def __init__(self, system: PiecewiseSystem, b_mat: FloatArray, *, margin: float = 1e-7):
        k_int, m = system.num_intervals, system.m
        r = b_mat.shape[1]
        size = m + r
        self.system = system
        nvar = k_int if system.closure == "periodic" else k_int + 1
        lmis = ChainedLMIs(m, nvar, 1)
        steps = system.steps

        def pad(w: FloatArray) -> FloatArray:
            out = np.zeros((*w.shape[:-2], size, size))
            out[..., :m, :m] = w
            return out

        def ends_map(a_mat: FloatArray) -> FloatArray:
            def fn(w: FloatArray) -> FloatArray:
                out = pad(a_mat.T @ w + w @ a_mat)
                wb = w @ b_mat
                out[..., :m, m:] = wb
                out[..., m:, :m] = np.swapaxes(wb, -1, -2)
                return out

            return _linear_map(fn, m)

        pad_map = _linear_map(pad, m)
        sigma_block = np.zeros((size, size))
        sigma_block[m:, m:] = np.eye(r)
        const = -margin * np.eye(size)
        for k in range(k_int):
            nxt = (k + 1) % nvar
            lyap = ends_map(system.a_mats[k])
            for e in (k, nxt):
                terms = [(nxt, -pad_map / steps[k], -1), (k, pad_map / steps[k], -1)]
                terms += [(e, -lyap, -1), (e, -2.0 * pad_map, 0)]
                lmis.add(size, const, terms, [(0, sigma_block)])
        if system.closure == "terminal":
            last = nvar - 1
            lyap = ends_map(system.terminal_matrix)
            terms = [(last, -lyap, -1), (last, -2.0 * pad_map, 0)]
            lmis.add(size, const, terms, [(0, sigma_block)])
        eye, ident = np.eye(m), _identity_map(m)
        for k in range(nvar):
            lmis.add(m, -eye, [(k, ident, -1)])
        lmis.objective[lmis.scalar_index(0)] = 1.0
        lmis.freeze()
        self.lmis = lmis

    def solve(
        self, rate_u: float, time_limit_s: float = math.inf
    ) -> tuple[FloatArray, float] | None:
        """(knot matrices (K+1, m, m), sigma) at this rate, or None."""
        x = self.lmis.solve(np.array([max(rate_u, 0.0)]), time_limit_s)
        w = _knots(self.lmis, x, self.system.closure)
        if x is None or w is None:
            return None
        return w, float(x[self.lmis.scalar_index(0)])


# ----------------------------------------------------------------------------- bisection


#: what a feasibility test of :func:`bisect_rate` returns for a feasible rate
PayloadT = TypeVar("PayloadT")


@dataclass(frozen=True)
class BisectionResult(Generic[PayloadT]):
    """Outcome of :func:`bisect_rate`: the best feasible rate and what its test returned."""

    rate: float
    payload: PayloadT | None  # None: only ``lo`` was feasible, without a payload
    steps: int


def bisect_rate(
    feasible: Callable[[float], PayloadT | None],
    lo: float,
    hi: float,
    *,
    rel_tol: float = 1e-3,
    max_steps: int = 40,
    try_hi_first: bool = True,
    lo_payload: PayloadT | None = None,
) -> BisectionResult[PayloadT]:
    """Largest rate in [lo, hi] for which ``feasible(rate)`` returns a payload (not None).

    ``lo`` is taken as feasible with ``lo_payload`` (None if unknown). When ``try_hi_first``
    the top is tried first (it is often feasible: no bisection needed).
    """
    best_rate, best = lo, lo_payload
    steps = 0
    if try_hi_first and max_steps > 0:
        steps += 1
        res = feasible(hi)
        if res is not None:
            return BisectionResult(hi, res, steps)
    while steps < max_steps and (hi - best_rate) > rel_tol * max(hi, 1e-12):
        mid = 0.5 * (best_rate + hi)
        steps += 1
        res = feasible(mid)
        if res is not None:
            best_rate, best = mid, res
        else:
            hi = mid
    return BisectionResult(best_rate, best, steps)
