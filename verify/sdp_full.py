r"""Full-state certificate of the coordination error dynamics (Theorem 1 without the chain).

With xi = Q gamma, z = gamma_dot - 1 and L 1 = 0 the error dynamics are exactly (docs/errata.md)

.. math::
    \frac{d}{dt}\begin{bmatrix}\xi\\ z\end{bmatrix} =
    \underbrace{\begin{bmatrix} 0 & Q \\ -a L(t) Q^T & -b I \end{bmatrix}}_{A(t)}
    \begin{bmatrix}\xi\\ z\end{bmatrix} + \underbrace{\begin{bmatrix}0\\ -I\end{bmatrix}}_{B}\alpha .

A certificate W(t) proves ||x_TC(t)|| <= kappa1 ||x_TC(0)|| e^{-lambda t} + kappa2 sup||alpha||
(and ||alpha|| <= ||x_PF||, so (22)).

Structure used (all exact):

- the mean-speed mode decouples: with the orthogonal T x = [xi; Q z; 1^T z / sqrt(n)],
  T A T^T = blockdiag([[0, I], [-a Lbar, -b I]], -b), so only the (2n-2) block is certified
  and the mean mode (rate b) is lifted back with W = 1;
- the eigen-structure of the Laplacians: the reduced block splits further along any
  orthogonal decomposition of R^{n-1} that every Lbar_s leaves invariant (the eigenspaces of
  a generic symmetric element of their commutant). When all Laplacians commute (all-to-all,
  blackouts, circulant graphs) this gives (n-1) 2x2 blocks, and blocks with identical
  eigenvalue sequences are certified once. A block-diagonal W loses nothing: averaging any
  certificate over the sign flips of the blocks (which commute with A(t)) gives one;
- the certificate form "sampled" (default) uses the transition matrices, so knots are needed
  at switching times only (no interpolation error); "pwl" is the piecewise-linear form of
  docs/math.md;
- the rate bisection runs first on the transition-matrix (Lyapunov-equation) certificate,
  which is cheap and valid, and the SDP (Clarabel, assembled once per block by
  verify.sdp.ChainedLMIs) only tightens it, on blocks small enough for it to pay.

The result is always re-checked independently, its constants are the ones reported: in block
coordinates by :mod:`fleetsync.verify.recheck_blocks` when the Laplacians commute (the re-check
builds and checks its own transform, and carries its defects into every bound), else in the
original coordinates by :mod:`fleetsync.verify.recheck`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from fleetsync.coordination.graphs import q_matrix
from fleetsync.verify import sdp
from fleetsync.verify.certificate import FullStateCertificate, LaplacianSchedule, RecheckReport
from fleetsync.verify.options import Engine, Form, check_count, check_form_engine, check_gains
from fleetsync.verify.recheck import BlockKnots, GainClaim
from fleetsync.verify.recheck_blocks import recheck_with_blocks

if TYPE_CHECKING:
    from typing_extensions import TypedDict, Unpack

    class _FullStateOverrides(TypedDict, total=False):
        """The fields of :class:`FullStateOptions` that :func:`certify_full_state` takes as keywords."""

        form: Form
        engine: Engine
        rate: float | None
        kappa1_max: float
        subdivisions: int
        sdp_knots: int
        rate_tol: float
        max_sdp_solves: int
        sdp_max_size: float
        with_gain: bool
        time_budget_s: float
        envelope: tuple[float, ...]


__all__ = [
    "SDP_MAX_SIZE",
    "Block",
    "Engine",
    "Form",
    "FullStateOptions",
    "certify_full_state",
    "invariant_blocks",
]

FloatArray = NDArray[np.float64]

_WEIGHTS = (0.1, 1.0, 10.0)  # ratio of the y- to the xi-part of the dissipation, searched
_GAIN_WEIGHTS = (0.1, 1.0, 10.0, 100.0)
_GAIN_FRACTIONS = (0.25, 0.4, 0.55, 0.7, 0.85)

STABILITY_FLOOR_PER_S = 1e-9
"""Floquet rates at or below this (1/s) are taken as 0: not exponentially stable. A
disconnected terminal graph has a zero eigenvalue that rounding returns as +-1e-16, which
otherwise passed as a positive rate and sent the search after a certificate that cannot
exist (its failure then blamed kappa1_max)."""

SDP_MAX_SIZE = 30.0
"""Largest :func:`fleetsync.verify.sdp.sdp_size` the "auto" engine solves as an SDP (about 30 chained
14 x 14 cones, a fraction of a second with Clarabel on a laptop core); larger blocks get the
transition-matrix Lyapunov certificate."""
SDP_FALLBACK_MAX_SIZE = 600.0
"""Largest SDP the "auto" engine tries as a fallback on a block the Lyapunov engine did
poorly on. A solve costs about 0.03 s per unit of size on one core of the 2-core reference
machine (sizes 13, 65, 221: 0.41, 2.4, 6.8 s), so 600 is about the 20 s fallback budget.
Clarabel checks its time limit only between iterations: a 70-state block on 8 coarse knots
(size 49 000, a 36-vehicle fleet without symmetry) spent minutes in one solve before this."""
ENVELOPE_FRACTIONS = (0.95, 0.99)
"""Fractions of the top rate certified beside the kappa1-capped one (see certify_full_state)."""
ENVELOPE_KAPPA1_MAX = 1e6
RECHECK_TOL = 5e-3
"""Relative looseness of the re-check's enclosures of kappa1 and kappa2 (the certificate
that (21) uses)."""
ENVELOPE_RECHECK_TOL = 0.05
"""The same for the envelope's kappa1, a figure only reported. Near the top rate the W_k are
ill-conditioned and the growth bound between knots is steep: at 0.99 of the top a 5e-3
enclosure took 222 norms per interval (36 vehicles, 71 states), most of a mission's certify
stage."""
ENVELOPE_FALLBACK = 0.5
MAX_STEP_SPAN = 100.0
"""Largest max(b, ||A_s||_2) h of one knot interval: longer schedule intervals get more knots
(:func:`fleetsync.verify.sdp.knot_grid`), so e^{2 lambda h} (lambda <= b) stays below e^200 and
the transition matrices far from underflow."""
POOR_FRACTION = 0.95  # "auto" tries the other engine on a block below this share of its top
_SMALL_SDP_SIZE = 3.0  # below this one SDP solve at the top rate is tried before the search


# ------------------------------------------------------------------------------- structure


@dataclass(frozen=True, eq=False)
class Block:
    r"""An invariant block of the reduced dynamics, certified once for all its copies.

    Attributes
    ----------
    bases : tuple of ndarray, each (n-1, d)
        Orthonormal bases U of the copies (subspaces of R^{n-1} invariant under every Lbar_s,
        on which the restrictions U^T Lbar_s U coincide).
    lbars : ndarray, shape (S, d, d)
        U^T Lbar_s U for each schedule interval.
    """

    bases: tuple[FloatArray, ...]
    lbars: FloatArray

    @property
    def d(self) -> int:
        """Dimension of the subspace (the block state has 2d)."""
        return int(self.lbars.shape[1])

    def a_matrix(self, s: int, a: float, b: float) -> FloatArray:
        """[[0, I], [-a U^T Lbar_s U, -b I]], shape (2d, 2d)."""
        d = self.d
        out = np.zeros((2 * d, 2 * d))
        out[:d, d:] = np.eye(d)
        out[d:, :d] = -a * self.lbars[s]
        out[d:, d:] = -b * np.eye(d)
        return out

    def b_matrix(self) -> FloatArray:
        """[0; -I], shape (2d, d): the block's share U^T Q alpha of the input."""
        d = self.d
        return np.vstack([np.zeros((d, d)), -np.eye(d)])


def _unique_matrices(mats: FloatArray, tol: float) -> list[FloatArray]:
    """The matrices in first-seen order, each dropped if within ``tol`` (max abs) of an earlier
    kept one; exact repeats (most of a long schedule's graphs) are removed first, at once."""
    flat = np.ascontiguousarray(mats.reshape(mats.shape[0], -1))
    # rows as bytes: np.unique(axis=0) views a row as n^2 structured fields, 0.5 s at n = 256
    seen: dict[bytes, int] = {}
    for i, row in enumerate(flat):
        seen.setdefault(row.tobytes(), i)
    kept: list[int] = []
    for i in sorted(seen.values()):
        if not kept or np.abs(flat[kept] - flat[i]).max(axis=1).min() > tol:
            kept.append(int(i))
    return [mats[i] for i in kept]


def invariant_blocks(
    lbars: FloatArray, *, tol: float = 1e-9, max_commutant_dim: int = 40
) -> list[Block]:
    r"""Orthogonal decomposition of R^{n-1} into subspaces invariant under every Lbar_s.

    If the Lbar_s commute, a generic combination sum_s r_s Lbar_s has the common eigenvectors
    (on a repeated eigenvalue every Lbar_s is scalar), so the blocks are 1-dimensional; those
    with the same eigenvalue sequence over s are merged into one Block. Otherwise the
    eigenspaces of a generic symmetric element of the commutant {X : X Lbar_s = Lbar_s X}
    are invariant; its dimension is found from the null space of the commutator map (for
    n - 1 <= ``max_commutant_dim``). The random coefficients use a fixed seed.

    Parameters
    ----------
    lbars : ndarray, shape (S, d, d)
        Reduced Laplacians Q L_s Q^T.
    tol : float
        Relative tolerance for equal matrices, commutation and eigenvalue clusters.
    max_commutant_dim : int
        Largest d for which the commutant is computed; above it the space is one block.
    """
    lbars = np.asarray(lbars, dtype=float)
    s_int, d, _ = lbars.shape
    scale = max(1.0, float(np.abs(lbars).max()))
    uniq = _unique_matrices(lbars, tol * scale)
    rng = np.random.default_rng(20150101)
    commuting = all(
        np.abs(x @ y - y @ x).max() <= 1e3 * tol * scale * scale
        for i, x in enumerate(uniq)
        for y in uniq[i + 1 :]
    )
    if commuting:
        combo = np.zeros_like(uniq[0])
        for u in uniq:
            combo = combo + rng.standard_normal() * u
        _, vecs = np.linalg.eigh(sdp.sym(combo))
        ell = np.einsum("ji,sjk,ki->si", vecs, lbars, vecs)  # (S, d)
        groups: dict[tuple[float, ...], list[int]] = {}
        for i in range(d):
            key = tuple(np.round(ell[:, i] / (1e-7 * scale)).astype(np.int64).tolist())
            groups.setdefault(key, []).append(i)
        return [
            Block(
                bases=tuple(vecs[:, [i]] for i in idx),
                lbars=ell[:, idx[0]].reshape(s_int, 1, 1).copy(),
            )
            for idx in groups.values()
        ]
    if d <= max_commutant_dim:
        # gram = sum_u K_u^T K_u with K_u = u (x) I - I (x) u, the commutator X -> XU - UX
        # on vec(X), expanded as sum (u^T u) (x) I + I (x) (u^T u) - C - C^T with
        # C = sum_u u^T (x) u, one (d^2, S) x (S, d^2) product: forming each K_u^T K_u costs
        # d^6 flops (seconds per matrix at d = 35, for every distinct graph of a lossy network)
        eye = np.eye(d)
        stack = np.asarray(uniq)
        uu = np.einsum("sji,sjk->ik", stack, stack)
        cross = stack.transpose(0, 2, 1).reshape(len(uniq), d * d).T @ stack.reshape(-1, d * d)
        cross = cross.reshape(d, d, d, d).transpose(0, 2, 1, 3).reshape(d * d, d * d)
        gram = np.kron(uu, eye) + np.kron(eye, uu) - cross - cross.T
        ev, vec = np.linalg.eigh(gram)
        null = vec[:, ev <= 1e3 * tol * scale * scale * max(1.0, ev.max() / scale**2)]
        if null.shape[1] > 1:
            x = (null @ rng.standard_normal(null.shape[1])).reshape(d, d)
            xv, xs = np.linalg.eigh(sdp.sym(x))
            cuts = np.flatnonzero(np.diff(xv) > 1e-6 * max(1.0, np.abs(xv).max())) + 1
            parts = np.split(np.arange(d), cuts)
            blocks: list[Block] = []
            for idx in parts:
                u = xs[:, idx]
                leak = max(np.abs(lb @ u - u @ (u.T @ lb @ u)).max() for lb in uniq)
                if leak > 1e-7 * scale:
                    blocks = []
                    break
                blocks.append(Block(bases=(u,), lbars=np.einsum("ji,sjk,kl->sil", u, lbars, u)))
            if len(blocks) > 1:
                return blocks
    return [Block(bases=(np.eye(d),), lbars=lbars.copy())]


def _block_transform(block: Block, copy: int, q: FloatArray) -> FloatArray:
    """Rows of T for one copy: [[U^T, 0], [0, U^T Q]], shape (2d, 2n-1)."""
    u = block.bases[copy]
    d = u.shape[1]
    n1 = u.shape[0]
    n = n1 + 1
    out = np.zeros((2 * d, 2 * n - 1))
    out[:d, :n1] = u.T
    out[d:, n1:] = u.T @ q
    return out


def _lift(
    blocks: list[Block], w_blocks: list[FloatArray], n: int, mean_weight: float
) -> FloatArray:
    """W_full(t_k) = sum_copies T_c^T W_block T_c + w_mean t_m^T t_m, shape (K+1, 2n-1, 2n-1)."""
    q = q_matrix(n)
    k1 = w_blocks[0].shape[0]
    if all(blk.d == 1 for blk in blocks):
        return _lift_scalar(blocks, w_blocks, q, mean_weight)
    out = np.zeros((k1, 2 * n - 1, 2 * n - 1))
    for blk, wb in zip(blocks, w_blocks, strict=True):
        for c in range(len(blk.bases)):
            t = _block_transform(blk, c, q)
            out += t.T @ wb @ t
    t_mean = np.zeros(2 * n - 1)
    t_mean[n - 1 :] = 1.0 / math.sqrt(n)
    out += mean_weight * np.outer(t_mean, t_mean)[None]
    return sdp.sym(out)


def _lift_scalar(
    blocks: list[Block], w_blocks: list[FloatArray], q: FloatArray, mean_weight: float
) -> FloatArray:
    r""":func:`_lift` for 1-dimensional blocks (commuting Laplacians), by group projectors.

    With P_g = sum_{copies} u u^T and Z_g = Q^T P_g Q (the copies of block g share its 2 x 2
    W_g = [[p, r], [r, s]]), W_full = [[sum p_g P_g, sum r_g P_g Q], [sum r_g Q^T P_g,
    sum s_g Z_g + w_mean 1 1^T / n]]: G scaled projectors per part and knot instead of a
    (2n-1)^2 outer product per copy and knot.
    """
    n1, n = q.shape
    k1 = w_blocks[0].shape[0]
    proj = np.empty((len(blocks), n1, n1))
    for g, blk in enumerate(blocks):
        u = np.hstack(blk.bases)
        proj[g] = sdp.sym(u @ u.T)
    wb = sdp.sym(np.stack(w_blocks))  # (G, K+1, 2, 2)
    pq = proj @ q  # (G, n-1, n)
    zz = sdp.sym(q.T @ pq)  # (G, n, n)
    out = np.empty((k1, 2 * n - 1, 2 * n - 1))
    parts = (
        (out[:, :n1, :n1], wb[:, :, 0, 0], proj),
        (out[:, :n1, n1:], wb[:, :, 0, 1], pq),
        (out[:, n1:, :n1], wb[:, :, 0, 1], np.swapaxes(pq, 1, 2)),
        (out[:, n1:, n1:], wb[:, :, 1, 1], zz),
    )
    # written in place, group by group: a (K+1, n, n) temporary per part costs more than the
    # products (1 GB of W at n = 256 over 120 s)
    for view, weight, basis in parts:
        np.multiply(weight[0][:, None, None], basis[0], out=view)
        for g in range(1, len(blocks)):
            view += weight[g][:, None, None] * basis[g]
    out[:, n1:, n1:] += mean_weight / n
    return out  # symmetric by construction: every part is, and the cross terms are mirrored


def _block_knots(
    blocks: list[Block], w_blocks: list[FloatArray], mean_weight: float
) -> BlockKnots | None:
    """The re-check's hint of W in block coordinates (1-dimensional blocks only, else None)."""
    if not all(blk.d == 1 for blk in blocks):
        return None
    return BlockKnots(
        ells=np.array([blk.lbars[:, 0, 0] for blk in blocks]),
        w=np.stack(w_blocks),
        mean=np.full(w_blocks[0].shape[0], mean_weight),
    )


# --------------------------------------------------------------------------- block engines


@dataclass
class _BlockProblem:
    """One block on the fine knot grid, and the coarse grid its sampled SDP is solved on."""

    block: Block
    system: sdp.PiecewiseSystem
    transitions: FloatArray
    top: float
    use_sdp: bool
    coarse: NDArray[np.int64]
    sdp_problem: sdp.SampledSDP | sdp.PwlSDP | None = None
    gain_problem: sdp.PwlGainSDP | None = None
    deadline: float = math.inf  # time.perf_counter() after which no SDP solve starts

    def time_left(self) -> float:
        """Seconds an SDP solve may take (Clarabel's time limit); <= 0: none may start."""
        return self.deadline - time.perf_counter()

    def weights(self, ratio: float) -> tuple[FloatArray, FloatArray]:
        d = self.block.d
        r = np.diag(np.r_[np.ones(d), ratio * np.ones(d)])
        return self.system.steps[:, None, None] * r[None], r

    def coarse_system(self) -> tuple[sdp.PiecewiseSystem, FloatArray]:
        """The system on the coarse knots: F over a coarse interval = product of the fine ones."""
        idx = self.coarse
        m = self.system.m
        prods = []
        for i in range(idx.size - 1):
            p = np.eye(m)
            for j in range(idx[i], idx[i + 1]):
                p = self.transitions[j] @ p
            prods.append(p)
        sys_c = sdp.PiecewiseSystem(
            self.system.knot_times[idx],
            self.system.a_mats[idx[:-1]],  # not used by the sampled SDP, only for shapes
            self.system.closure,
            self.system.a_terminal,
        )
        return sys_c, np.asarray(prods)

    def expand(self, w_coarse: FloatArray, rate: float) -> FloatArray:
        r"""Knot matrices on the fine grid: W_j = e^{2 rate h_j} F_j^T W_{j+1} F_j inside each coarse interval.

        V then follows the flow exactly between coarse knots (the fine LMIs hold with equality)
        and still jumps down at the coarse knots.
        """
        idx = self.coarse
        steps = self.system.steps
        out = np.empty((self.system.num_intervals + 1, self.system.m, self.system.m))
        for i in range(idx.size - 1):
            out[idx[i + 1]] = w_coarse[i + 1]
            for j in range(idx[i + 1] - 1, idx[i], -1):
                f = self.transitions[j]
                out[j] = sdp.sym(math.exp(2.0 * rate * steps[j]) * f.T @ out[j + 1] @ f)
            out[idx[i]] = w_coarse[i]
        return out


def _coarse_indices(knot_times: FloatArray, count: int) -> NDArray[np.int64]:
    """About ``count`` coarse intervals: the knots nearest to equally spaced times, ends included."""
    k_int = knot_times.size - 1
    if count >= k_int:
        return np.arange(k_int + 1)
    targets = np.linspace(knot_times[0], knot_times[-1], count + 1)
    idx = np.searchsorted(knot_times, targets)
    idx = np.clip(idx, 0, k_int)
    return np.unique(np.concatenate([[0], idx, [k_int]]))


def _proxy_kappa(w: FloatArray) -> float:
    """sqrt(lambda_max(W_0) / min_k lambda_min(W_k)): kappa1 at the knots."""
    ev = np.linalg.eigvalsh(w)
    return math.sqrt(ev[0, -1] / ev[:, 0].min())


def _gain_estimate(w: FloatArray, bmat: FloatArray) -> float:
    """max_k ||W_k^{1/2} B|| / sqrt(min_k lambda_min(W_k)): the recursion's bound times lambda_u."""
    ev = np.linalg.eigvalsh(w)[:, 0].min()
    top = float(np.linalg.eigvalsh(bmat.T @ w @ bmat)[:, -1].max())
    return math.sqrt(top / ev)


def _lyapunov_at(
    bp: _BlockProblem,
    rate: float,
    cap: float,
    weights: tuple[float, ...] = _WEIGHTS,
    for_gain: bool = False,
) -> tuple[FloatArray, float] | None:
    """Transition-matrix certificate at this rate, the best over dissipation weights.

    Scored by kappa1 at the knots (decay) or by the gain estimate (``for_gain``); None if no
    weight gives one (with kappa1 <= cap for decay).
    """
    best: tuple[FloatArray, float] | None = None
    for ratio in weights:
        q, r = bp.weights(ratio)
        w = sdp.sampled_lyapunov(
            bp.transitions, bp.system.steps, rate, q, bp.system.closure, bp.system.a_terminal, r
        )
        if w is None:
            continue
        holds = sdp.sampled_lmis_hold(
            bp.transitions, bp.system.steps, w, rate * (1.0 - 1e-9), bp.system.closure,
            bp.system.a_terminal,
        )  # fmt: skip
        if not holds:
            continue
        kap = _gain_estimate(w, bp.block.b_matrix()) if for_gain else _proxy_kappa(w)
        if kap <= cap and (best is None or kap < best[1]):
            best = (w, kap)
    return best


def _sampled_sdp_at(bp: _BlockProblem, rate: float, cap: float) -> tuple[FloatArray, float] | None:
    if bp.sdp_problem is None:
        sys_c, f_c = bp.coarse_system()
        bp.sdp_problem = sdp.SampledSDP(sys_c, f_c, objective="w0")
    if bp.time_left() <= 0:
        return None
    w_c = bp.sdp_problem.solve(rate, bp.time_left())
    if w_c is None:
        return None
    w = bp.expand(w_c, rate)
    if not np.all(np.isfinite(w)) or np.linalg.eigvalsh(w)[:, 0].min() <= 0:
        return None
    rates = sdp.sampled_rates(
        bp.transitions, bp.system.steps, w, bp.system.closure, bp.system.a_terminal
    )
    if rates.min() < rate * (1.0 - 1e-9):
        return None
    kap = _proxy_kappa(w)
    return (w, kap) if kap <= cap else None


def _pwl_sdp_at(bp: _BlockProblem, rate: float, cap: float) -> tuple[FloatArray, float] | None:
    if bp.sdp_problem is None:
        bp.sdp_problem = sdp.PwlSDP(bp.system)
    if bp.time_left() <= 0:
        return None
    w = bp.sdp_problem.solve(rate, bp.time_left())
    if w is None:
        return None
    ev = np.linalg.eigvalsh(w)
    if ev[:, 0].min() <= 0:
        return None
    if _pwl_rate(bp.system, w) < rate * (1.0 - 1e-9):
        return None
    kap = math.sqrt(ev[:, -1].max() / ev[:, 0].min())
    return (w, kap) if kap <= cap else None


_BlockSolver = Callable[[_BlockProblem, float, float], "tuple[FloatArray, float] | None"]


def _sdp_rate_search(
    solver: _BlockSolver,
    bp: _BlockProblem,
    lo: float,
    lo_payload: tuple[FloatArray, float] | None,
    hi: float,
    top: float,
    cap: float,
    max_solves: int,
    rel_tol: float,
) -> tuple[float, tuple[FloatArray, float] | None, int]:
    r"""Largest rate in [lo, hi] with an SDP certificate of kappa1 <= cap, in few solves.

    Near the top rate the smallest kappa1 grows like (top - lambda)^(-p) (p = 1/2 for a simple
    Floquet pole); each solve returns kappa1(lambda), so the next rate is where that model
    (p fitted from two solves, 1/2 from one) meets 0.97 cap, kept inside the bracket of known
    feasible/infeasible rates (bisection when the model points outside it); it stops once a
    certificate within 7 % of the cap is found.
    """
    best_rate, best = lo, lo_payload
    bad = hi * (1.0 + 1e-12)  # smallest rate known infeasible (none yet: just above hi)
    points: list[tuple[float, float]] = []
    solves = 0
    guess = 0.5 * (lo + hi)
    while solves < max_solves and (bad - best_rate) > rel_tol * top:
        lam = min(
            max(guess, best_rate + 0.05 * (bad - best_rate)),
            min(hi, bad - 0.05 * (bad - best_rate)),
        )
        solves += 1
        res = solver(bp, lam, math.inf)
        if res is None:
            bad = lam
        else:
            points.append((lam, res[1]))
            if res[1] <= cap:
                best_rate, best = lam, res
            else:
                bad = lam
        guess = 0.5 * (best_rate + bad)
        if points:
            (l1, k1) = points[-1]
            p = 0.5
            if len(points) >= 2:
                (l0, k0) = points[-2]
                den = math.log((top - l0) / (top - l1)) if l0 != l1 else 0.0
                if den != 0.0 and k1 > 0 and k0 > 0:
                    p = min(max(math.log(k1 / k0) / den, 0.1), 2.0)
            predicted = top - (top - l1) * (k1 / (0.97 * cap)) ** (1.0 / p)
            if best_rate < predicted < bad:
                guess = predicted
        if bad >= hi and best_rate >= hi * (1.0 - rel_tol):
            break
        if best is not None and best[1] >= 0.93 * cap and best_rate > lo:
            break  # at the cap already: more rate would cost solves for little
    return best_rate, best, solves


def _pwl_rate(system: sdp.PiecewiseSystem, w: FloatArray) -> float:
    """Largest rate the PWL LMIs prove for these knot matrices (block coordinates)."""
    import scipy.linalg as sla

    best = math.inf
    steps = system.steps
    for k in range(system.num_intervals):
        ak = system.a_mats[k]
        dw = (w[k + 1] - w[k]) / steps[k]
        for we in (w[k], w[k + 1]):
            m = sdp.sym(dw + ak.T @ we + we @ ak)
            best = min(best, -0.5 * sla.eigh(m, we, eigvals_only=True)[-1])
    if system.closure == "terminal":
        at, wt = system.terminal_matrix, w[-1]
        best = min(best, -0.5 * sla.eigh(sdp.sym(at.T @ wt + wt @ at), wt, eigvals_only=True)[-1])
    return best


# ------------------------------------------------------------------------------ main entry


@dataclass(frozen=True)
class FullStateOptions:
    r"""How :func:`certify_full_state` searches for its certificate (one argument check).

    Attributes
    ----------
    form : {"sampled", "pwl"}
        Decay certificate form (see :mod:`fleetsync.verify.sdp`).
    engine : {"auto", "sdp", "lyapunov"}
        "lyapunov": transition-matrix Lyapunov equations only (sampled form); "sdp":
        Clarabel on every block, bracketed by the Lyapunov certificate; "auto": the SDP on
        blocks whose SDP size (:func:`fleetsync.verify.sdp.sdp_size`) is at most ``sdp_max_size``.
    rate : float, optional
        Certify this rate (1/s) instead of searching for the largest.
    kappa1_max : float
        Cap on kappa1 at the knots that defines "feasible" in the bisection, > 1.
    subdivisions : int
        Knots per schedule interval (1: the switching times).
    sdp_knots : int
        Knots per period the sampled SDP is solved on (equally spaced among the knots) when
        the SDP on every knot would be larger than ``sdp_max_size``; the solution is expanded
        to every knot by the flow.
    rate_tol : float
        Relative tolerance of the Lyapunov bisection (the SDP one uses max(rate_tol, 1e-2)).
    max_sdp_solves : int
        SDP solves allowed per block in the bisection.
    sdp_max_size : float
        Largest SDP solved (:func:`fleetsync.verify.sdp.sdp_size`; the default, 30, is about 30
        chained 14 x 14 PSD cones).
    with_gain : bool
        Compute kappa2 (else NaN).
    time_budget_s : float
        Wall time (s) since the call within which fallbacks run (their SDP solves under
        Clarabel's time limit, so a fallback may end unfinished on a slow machine: the
        primary result, which has no time limit and is deterministic, is kept then):
        "auto" tries the SDP (on the coarse knots) on a block where the Lyapunov engine found
        no certificate or a rate below POOR_FRACTION (0.95) of the block's top, keeping the
        better, if that SDP's size is at most ``SDP_FALLBACK_MAX_SIZE``; a certificate the
        re-check rejects is computed again with the Lyapunov engine (or, from the Lyapunov
        engine, on twice the knots) before it is given up.
    envelope : tuple of float
        Fractions of the top rate min(Floquet, b) also certified, with the Lyapunov engine and
        no kappa1 cap (``ENVELOPE_KAPPA1_MAX``), when the searched rate is below them: faster
        decay at the price of a larger kappa1, re-checked like the rest, with enclosures
        within ``ENVELOPE_RECHECK_TOL`` (``FullStateCertificate.envelope``). When no
        certificate meets ``kappa1_max`` the first is tried at ``ENVELOPE_FALLBACK`` of the
        top rate, uncapped, before giving up. Not used with a given ``rate`` or the "pwl"
        form; () turns it off.
    """

    form: Form = "sampled"
    engine: Engine = "auto"
    rate: float | None = None
    kappa1_max: float = 10.0
    subdivisions: int = 1
    sdp_knots: int = 8
    rate_tol: float = 1e-3
    max_sdp_solves: int = 4
    sdp_max_size: float = SDP_MAX_SIZE
    with_gain: bool = True
    time_budget_s: float = 20.0
    envelope: tuple[float, ...] = ENVELOPE_FRACTIONS

    def __post_init__(self) -> None:
        check_form_engine(self.form, self.engine, self.subdivisions)
        if not self.kappa1_max > 1.0:
            raise ValueError(f"kappa1_max must be > 1, got {self.kappa1_max}")
        if self.rate is not None and not (math.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"rate must be finite and > 0 (1/s), got {self.rate}")
        check_count("sdp_knots", self.sdp_knots)


@dataclass(frozen=True)
class _Setup:
    """Phase 1's result: the invariant blocks, their systems on the knot grid, the engine rule."""

    blocks: list[Block]
    problems: list[_BlockProblem]
    sizes: list[float]  # sdp.sdp_size of each block's decay SDP
    knots: FloatArray
    floquet: float  # min(Floquet rate over the blocks, b), 1/s
    engine_used: str  # "sdp", "lyapunov" or "mixed"
    block_sizes: tuple[int, ...]


def _setup(schedule: LaplacianSchedule, a: float, b: float, opts: FullStateOptions) -> _Setup:
    r"""Phase 1: blocks, knot grid, transition matrices, Floquet rates and the engine rule.

    Engine rule (problem size, :func:`fleetsync.verify.sdp.sdp_size`): a block's sampled SDP is solved
    on every knot when that problem's size is at most ``sdp_max_size``, else on the
    ``sdp_knots`` coarse knots; "auto" uses the SDP on a block when its decay SDP (on the
    grid just chosen; every interval for "pwl") has size <= ``sdp_max_size``, and the
    transition-matrix Lyapunov equations otherwise.
    """
    form, engine, sdp_max_size = opts.form, opts.engine, opts.sdp_max_size
    n = schedule.n
    q = q_matrix(n)
    lbars = q @ schedule.laplacians @ q.T
    blocks = invariant_blocks(lbars)
    block_sizes = (*(2 * blk.d for blk in blocks), 1)
    a_segs = [
        np.array([blk.a_matrix(s, a, b) for s in range(schedule.num_intervals)]) for blk in blocks
    ]
    scale = max([b, *(float(np.linalg.norm(x, 2, axis=(1, 2)).max()) for x in a_segs)])
    knots, segment = sdp.knot_grid(
        schedule.switch_times, opts.subdivisions, max_step=MAX_STEP_SPAN / scale
    )
    all_knots = np.arange(knots.size)
    few_knots = _coarse_indices(knots, int(opts.sdp_knots))
    problems: list[_BlockProblem] = []
    sizes: list[float] = []
    for blk, a_seg in zip(blocks, a_segs, strict=True):
        system = sdp.PiecewiseSystem(
            knots,
            a_seg[segment],
            schedule.closure,
            a_seg[-1] if schedule.closure == "terminal" else None,
        )
        trans = sdp.transition_matrices(system)
        top = min(sdp.floquet_rate(system, trans), b)
        coarse = all_knots
        if sdp.sdp_size(2 * system.num_intervals + 2, 2 * blk.d) > sdp_max_size:
            coarse = few_knots
        if form == "sampled":
            cones = 2 * (coarse.size - 1) + 2
        else:
            cones = 4 * system.num_intervals + 1
        size = sdp.sdp_size(cones, 2 * blk.d)
        use_sdp = form == "pwl" or engine == "sdp" or (engine == "auto" and size <= sdp_max_size)
        problems.append(_BlockProblem(blk, system, trans, top, use_sdp, coarse))
        sizes.append(size)
    engines = {bp.use_sdp for bp in problems}
    engine_used = "sdp" if engines == {True} else ("lyapunov" if engines == {False} else "mixed")
    floquet = min(min(bp.top for bp in problems), b)
    return _Setup(blocks, problems, sizes, knots, floquet, engine_used, block_sizes)


def _block_decay(
    bp: _BlockProblem,
    size: float,
    hi: float,
    top: float,
    opts: FullStateOptions,
    note: Callable[[str], None] = lambda text: None,
) -> tuple[float, tuple[FloatArray, float] | None, int]:
    """Phase 2, one block: (rate, (W knots, kappa1 at the knots) or None, solves).

    The transition-matrix bisection first (the whole answer for a Lyapunov block, a bracket
    for an SDP block), then the SDP search tightens it below ``hi``.
    """
    form, rate, kappa1_max, rate_tol = opts.form, opts.rate, opts.kappa1_max, opts.rate_tol
    steps = 0
    lam_b: float = 0.0
    payload: tuple[FloatArray, float] | None = None
    tried = 0

    def lyapunov_at(lam: float) -> tuple[FloatArray, float] | None:
        nonlocal tried
        tried += 1
        note(f"Lyapunov certificate at rate {lam:.4g} 1/s (try {tried})")
        return _lyapunov_at(bp, lam, kappa1_max)

    def sdp_at(problem: _BlockProblem, lam: float, cap: float) -> tuple[FloatArray, float] | None:
        nonlocal tried
        tried += 1
        note(f"SDP on {problem.coarse.size - 1} knots at rate {lam:.4g} 1/s (try {tried})")
        return (_sampled_sdp_at if form == "sampled" else _pwl_sdp_at)(problem, lam, cap)

    if form == "sampled":
        # only a bracket when the SDP follows: a coarse tolerance is enough
        lyap = sdp.bisect_rate(
            lyapunov_at,
            0.0,
            hi,
            rel_tol=max(rate_tol, 2e-2) if bp.use_sdp else rate_tol,
            max_steps=1 if rate is not None else 40,
        )
        steps += lyap.steps
        lam_b, payload = lyap.rate, lyap.payload
    if not bp.use_sdp or (rate is not None and payload is not None):
        return lam_b, payload, steps
    solver = sdp_at
    if rate is not None:
        res = solver(bp, rate, kappa1_max)
        return (rate, res, steps + 1) if res is not None else (lam_b, payload, steps + 1)
    # not at the very top: the SDP is ill-posed on the boundary of feasibility
    s_hi = max(lam_b, hi * (1.0 - max(rate_tol, 5e-3)))
    if size <= _SMALL_SDP_SIZE:  # small: the top itself is often feasible (e.g. all-to-all)
        res = solver(bp, s_hi, kappa1_max)
        steps += 1
        if res is not None:
            lam_b, payload = s_hi, res
    if lam_b < s_hi:
        lam_b, payload, solves = _sdp_rate_search(
            solver, bp, lam_b, payload, s_hi, min(top, bp.top), kappa1_max,
            opts.max_sdp_solves, max(rate_tol, 1e-2),
        )  # fmt: skip
        steps += solves
    return lam_b, payload, steps


def _common_rate_knots(
    setup: _Setup,
    results: list[tuple[float, FloatArray]],
    form: Form,
    kappa1_max: float,
    n: int,
    lift: bool = True,
) -> tuple[float, FloatArray, BlockKnots | None]:
    """Phase 3: the common rate (the smallest block's), W in the original coordinates and, for
    1-dimensional blocks, in block coordinates (the re-check's hint).

    A certificate for a higher rate is one for a lower rate; cheap (Lyapunov) blocks are
    re-solved at the common rate, where their kappa1 is smaller.
    """
    lam = min(r for r, _ in results)
    w_blocks: list[FloatArray] = []
    for bp, (lam_b, w) in zip(setup.problems, results, strict=True):
        if lam_b > lam and form == "sampled" and not bp.use_sdp:
            again = _lyapunov_at(bp, lam, kappa1_max)
            if again is not None:
                w = again[0]
        # normalise: sampled -> lambda_max(W_0) = 1 (then kappa1 = max over blocks);
        # pwl -> lambda_min = 1 at the knots (W >= I)
        ev = np.linalg.eigvalsh(w)
        w_blocks.append(w / (ev[0, -1] if form == "sampled" else ev[:, 0].min()))
    hint = _block_knots(setup.blocks, w_blocks, 1.0)
    if not lift and hint is not None:
        return lam, np.zeros((0, 2 * n - 1, 2 * n - 1)), hint
    return lam, _lift(setup.blocks, w_blocks, n, 1.0), hint


@dataclass(frozen=True)
class _Gain:
    """Phase 4's result: the gain certificate for kappa2 (none: w is None)."""

    form: str
    rate: float
    w: FloatArray | None
    sigma: float | None
    solves: int
    blocks: BlockKnots | None = None


def _recheck_claim(
    schedule: LaplacianSchedule,
    a: float,
    b: float,
    form: Form,
    knots: FloatArray,
    w_full: FloatArray,
    lam: float,
    gain: _Gain,
    rel_tol: float,
    w_blocks: BlockKnots | None = None,
) -> RecheckReport:
    """Phase 5: the independent re-check of the claimed rate, the gain certificate with it."""

    def recheck(claim: float) -> RecheckReport:
        return recheck_with_blocks(
            schedule,
            a,
            b,
            form=form,
            knot_times=knots,
            w_knots=w_full,
            rate=claim,
            # the solver's sigma is only approximately the Schur complement the LMI needs:
            # the re-check recomputes it from W (kappa2 is the re-check's)
            gain=None
            if gain.w is None
            else GainClaim(gain.rate, gain.w, gain.form, sigma=None, blocks=gain.blocks),
            rel_tol=rel_tol,
            blocks=w_blocks,
        )

    # knots filled in by the flow hold their LMI with equality: claim a hair less
    claim = lam * (1.0 - 1e-7)
    rc = recheck(claim)
    proved = claim + rc.worst_margin  # what the knot matrices prove
    if not rc.valid and math.isfinite(proved) and 0.99 * lam < proved < claim:
        # the independent re-check proves a rate a rounding error below the solver's:
        # claim the re-check's own figure (it decides validity either way)
        rc = recheck(proved * (1.0 - 1e-6))
    return rc


def _invalid(
    reason: str,
    schedule: LaplacianSchedule,
    form: str,
    engine: str,
    floquet: float,
    t0: float,
    steps: int,
    block_sizes: tuple[int, ...],
) -> FullStateCertificate:
    n = schedule.n
    empty = np.zeros((0, 2 * n - 1, 2 * n - 1))
    nan = math.nan
    rc = RecheckReport(False, form, nan, nan, nan, nan, nan, nan, nan, (reason,))
    return FullStateCertificate(
        valid=False,
        reason=reason,
        rate=nan,
        floquet_rate=floquet,
        kappa1=nan,
        kappa2=nan,
        form=form,
        engine=engine,
        knot_times=np.zeros(0),
        w_knots=empty,
        gain_rate=nan,
        w_gain_knots=empty,
        sigma=nan,
        block_sizes=block_sizes,
        bisection_steps=steps,
        solve_time_s=time.perf_counter() - t0,
        recheck=rc,
        covers=schedule.covers(),
    )


def certify_full_state(
    schedule: LaplacianSchedule,
    a: float,
    b: float,
    options: FullStateOptions | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    **overrides: Unpack[_FullStateOverrides],
) -> FullStateCertificate:
    r"""Certify ||x_TC(t)|| <= kappa1 ||x_TC(0)|| e^{-lambda t} + kappa2 sup ||alpha|| for a schedule.

    The rate is the largest lambda (up to ``rate_tol`` relative, below the Floquet rate and
    b) for which a certificate with kappa1 <= ``kappa1_max`` at the knots is found; or the
    given ``rate``. kappa2 comes from a second certificate at a rate lambda_u chosen among
    fractions of lambda: the gain LMI (piecewise linear) where the SDP is small, else the
    transition-matrix certificate and the recursion of :func:`fleetsync.verify.recheck.recheck_full_state`.

    Phases: (1) blocks, systems and the engine rule (:func:`_setup`); (2) a decay certificate
    per block (:func:`_block_decay`); (3) the common rate and W in the original coordinates
    (:func:`_common_rate_knots`); (4) the gain certificate (:func:`_gain_certificate`);
    (5) the independent re-check, whose constants are the ones reported.

    Parameters
    ----------
    schedule : LaplacianSchedule
    a, b : float
        Gains of (20).
    options : FullStateOptions, optional
        How the certificate is searched for (default: ``FullStateOptions()``).
    progress : callable, optional
        progress(text): the phase being computed (block, rate tried, gain certificate,
        re-check, envelope), for a caller to show while a large certificate runs.
    **overrides
        Fields of :class:`FullStateOptions` (``engine="lyapunov"``, ``kappa1_max=3.0``, ...)
        that replace those of ``options``; an unknown name is a TypeError.

    Returns
    -------
    FullStateCertificate
        ``valid`` False (with the reason) if no certificate was found or the re-check failed.
    """
    t0 = time.perf_counter()
    check_gains(a, b)  # before the options: a wrong gain is named first, as it always was
    opts = replace(options or FullStateOptions(), **overrides)
    note = progress if progress is not None else (lambda text: None)
    cert = _certify_once(schedule, a, b, opts, note)
    if (
        opts.rate is not None
        or not opts.envelope
        or opts.form != "sampled"
        or not cert.floquet_rate > STABILITY_FLOOR_PER_S
    ):
        return cert
    top = cert.floquet_rate * (1.0 - 1e-6)

    def uncapped(frac: float, gain: bool, tol: float) -> FullStateCertificate:
        def step(text: str) -> None:
            note(f"faster rate {frac:g} x the top, kappa1 uncapped: {text}")

        faster = replace(
            opts, engine="lyapunov", rate=frac * top, kappa1_max=ENVELOPE_KAPPA1_MAX,
            with_gain=gain, time_budget_s=0.0,
        )  # fmt: skip
        # an envelope entry keeps only (rate, kappa1): no W in the original coordinates
        # when the re-check can do without (block coordinates), 1 GB at n = 256 over 120 s
        return _certify_once(schedule, a, b, faster, step, recheck_rel_tol=tol, keep_knots=keep)

    keep = True
    if not cert.valid and cert.reason.startswith("no certificate with kappa1"):
        rescue = uncapped(ENVELOPE_FALLBACK, opts.with_gain, RECHECK_TOL)
        if rescue.valid:
            cert = replace(
                rescue, notes=(*rescue.notes, f"no certificate met kappa1 <= {opts.kappa1_max:g}: "
                               f"certified at {ENVELOPE_FALLBACK:g} of the top rate, uncapped"),
            )  # fmt: skip
    if not cert.valid:
        return cert
    pairs = [(cert.rate, cert.kappa1)]
    keep = False
    for frac in opts.envelope:
        if frac * top > cert.rate * (1.0 + 1e-9):
            extra = uncapped(frac, False, ENVELOPE_RECHECK_TOL)
            if extra.valid:
                pairs.append((extra.rate, extra.kappa1))
    return replace(cert, envelope=tuple(sorted(pairs)), solve_time_s=time.perf_counter() - t0)


@dataclass
class _Decays:
    """Phase 2's result over the blocks: each block's (rate, W knots), until one has none."""

    results: list[tuple[float, FloatArray]]
    steps: int = 0
    fallbacks: list[str] = field(default_factory=list)
    failed_size: int | None = None  # states of the block no certificate was found for


def _decay_per_block(
    setup: _Setup,
    opts: FullStateOptions,
    top: float,
    deadline: float,
    note: Callable[[str], None],
) -> _Decays:
    """Phase 2: a decay certificate for each block, stopping at the first block without one."""
    out = _Decays([])
    count = len(setup.problems)
    for i, (bp, size) in enumerate(zip(setup.problems, setup.sizes, strict=True)):
        hi = min(top, bp.top * (1.0 - 1e-6)) if opts.rate is None else opts.rate

        def block_note(text: str, i: int = i, d: int = 2 * bp.block.d) -> None:
            note(f"block {i + 1} of {count} ({d} states): {text}")

        lam_b, payload, steps = _block_decay(bp, size, hi, top, opts, block_note)
        out.steps += steps
        poor = payload is None or (opts.rate is None and lam_b < POOR_FRACTION * hi)
        if (
            poor
            and opts.engine == "auto"
            and not bp.use_sdp
            and size <= SDP_FALLBACK_MAX_SIZE
            and time.perf_counter() < deadline
        ):
            lam_b, payload = _sdp_fallback(bp, size, hi, top, opts, deadline, block_note,
                                           (lam_b, payload), out)  # fmt: skip
        if payload is None:
            out.failed_size = 2 * bp.block.d
            return out
        out.results.append((lam_b, payload[0]))
    return out


def _sdp_fallback(
    bp: _BlockProblem,
    size: float,
    hi: float,
    top: float,
    opts: FullStateOptions,
    deadline: float,
    note: Callable[[str], None],
    first: tuple[float, tuple[FloatArray, float] | None],
    out: _Decays,
) -> tuple[float, tuple[FloatArray, float] | None]:
    """The better of ``first`` and the SDP on the coarse knots, for a block the Lyapunov engine
    failed or did poorly on although it is too large for the SDP rule (solves, and the note of
    a fallback kept, go to ``out``)."""
    lam_b, payload = first
    bp.use_sdp, bp.deadline = True, deadline
    lam2, pay2, steps2 = _block_decay(bp, size, hi, top, opts, note)
    bp.deadline = math.inf
    out.steps += steps2
    if pay2 is not None and (payload is None or lam2 > lam_b):
        out.fallbacks.append(
            f"block of size {2 * bp.block.d}: SDP on {bp.coarse.size - 1} knots "
            f"({lam2 / hi:.3f} of its top rate, Lyapunov {lam_b / hi:.3f})"
        )
        return lam2, pay2
    bp.use_sdp = False
    return lam_b, payload


def _certify_once(
    schedule: LaplacianSchedule,
    a: float,
    b: float,
    opts: FullStateOptions,
    note: Callable[[str], None] = lambda text: None,
    recheck_rel_tol: float = RECHECK_TOL,
    keep_knots: bool = True,
) -> FullStateCertificate:
    """One certificate search (:func:`certify_full_state` without the envelope).

    ``keep_knots`` False: W is not lifted to the original coordinates when it has a block form
    (the certificate's w_knots is then empty and its re-check runs in block coordinates).
    """
    t0 = time.perf_counter()
    a, b = check_gains(a, b)
    form, rate = opts.form, opts.rate
    setup = _setup(schedule, a, b, opts)
    floquet = setup.floquet
    if not floquet > STABILITY_FLOOR_PER_S:
        return _invalid(
            "the schedule is not exponentially stable (Floquet rate <= 0): the network is not "
            "connected in the integral sense (PE fails) or a terminal Laplacian is disconnected",
            schedule, form, setup.engine_used, floquet, t0, 0, setup.block_sizes,
        )  # fmt: skip
    top = floquet * (1.0 - 1e-6)
    if rate is not None and rate >= top:
        return _invalid(
            f"rate {rate:g} 1/s is not below the best achievable rate {floquet:.6g} 1/s",
            schedule, form, setup.engine_used, floquet, t0, 0, setup.block_sizes,
        )  # fmt: skip

    deadline = t0 + opts.time_budget_s
    decays = _decay_per_block(setup, opts, top, deadline, note)
    if decays.failed_size is not None:
        return _invalid(
            f"no certificate with kappa1 <= {opts.kappa1_max:g} was found for a block of size "
            f"{decays.failed_size} (try a larger kappa1_max, more sdp_knots, or engine='sdp')",
            schedule, form, setup.engine_used, floquet, t0, decays.steps, setup.block_sizes,
        )  # fmt: skip
    n = schedule.n
    lam, w_full, w_blocks = _common_rate_knots(
        setup, decays.results, form, opts.kappa1_max, n, keep_knots
    )

    gain = _Gain(form, math.nan, None, None, 0)
    if opts.with_gain:
        note(f"gain certificate (kappa2) below rate {lam:.4g} 1/s")
        gain = _gain_certificate(
            setup.problems, lam, b, n, setup.blocks, opts.sdp_max_size, opts.engine
        )
        decays.steps += gain.solves

    where = "" if w_blocks is None else ", in blocks if the Laplacians commute"
    note(f"independent re-check on {setup.knots.size - 1} intervals ({2 * n - 1} states){where}")
    rc = _recheck_claim(
        schedule, a, b, form, setup.knots, w_full, lam, gain, recheck_rel_tol, w_blocks
    )
    if not rc.valid and form == "sampled" and time.perf_counter() < deadline:
        # a certificate the independent re-check rejects: refine (more SDP knots) or change
        # engine before giving up, within what is left of the budget
        retry = replace(
            opts, engine="lyapunov",
            subdivisions=opts.subdivisions if opts.engine != "lyapunov" else 2 * opts.subdivisions,
            sdp_knots=2 * opts.sdp_knots, time_budget_s=max(deadline - time.perf_counter(), 0.0),
        )  # fmt: skip
        other = _certify_once(
            schedule, a, b, retry,
            lambda text: note(f"re-check failed, retrying with the Lyapunov engine: {text}"),
        )  # fmt: skip
        if other.valid:
            return other
    return _result(schedule, opts, setup, decays, gain, rc, w_full, t0)


def _result(
    schedule: LaplacianSchedule,
    opts: FullStateOptions,
    setup: _Setup,
    decays: _Decays,
    gain: _Gain,
    rc: RecheckReport,
    w_full: FloatArray,
    t0: float,
) -> FullStateCertificate:
    """The certificate of one search, its constants those of the re-check ``rc``."""
    n = schedule.n
    engines = {bp.use_sdp for bp in setup.problems}
    engine_used = "sdp" if engines == {True} else ("lyapunov" if engines == {False} else "mixed")
    notes = (
        f"bisection top = min(Floquet rate, b) = {setup.floquet:.6g} 1/s",
        f"kappa1 cap at the knots = {opts.kappa1_max:g}",
        f"knots: switching times x {opts.subdivisions}; sampled SDP on "
        f"{min(bp.coarse.size for bp in setup.problems) - 1} of them",
        f"kappa2 from a {gain.form} gain certificate",
        *(f"fallback: {f}" for f in decays.fallbacks),
    )
    valid = rc.valid
    empty = np.zeros((0, 2 * n - 1, 2 * n - 1))
    return FullStateCertificate(
        valid=valid,
        reason="" if valid else "re-check failed: " + "; ".join(rc.failures),
        rate=rc.rate if valid else math.nan,
        floquet_rate=setup.floquet,
        kappa1=rc.kappa1 if valid else math.nan,
        kappa2=rc.kappa2 if valid else math.nan,
        form=opts.form,
        engine=engine_used,
        knot_times=setup.knots,
        w_knots=w_full,
        gain_rate=gain.rate,
        w_gain_knots=empty if gain.w is None else gain.w,
        sigma=math.nan if gain.sigma is None else gain.sigma,
        block_sizes=setup.block_sizes,
        bisection_steps=decays.steps,
        solve_time_s=time.perf_counter() - t0,
        recheck=rc,
        covers=schedule.covers(),
        notes=notes,
        gain_form=gain.form,
    )


def _gain_certificate(
    problems: list[_BlockProblem],
    lam: float,
    b: float,
    n: int,
    blocks: list[Block],
    sdp_max_size: float,
    engine: str,
) -> _Gain:
    """Phase 4: the gain certificate (lambda_u, W_u (K+1, 2n-1, 2n-1)) minimising a kappa2 estimate.

    The piecewise-linear gain LMI is used when every block's gain SDP has size at most
    ``sdp_max_size`` (it is much tighter than the recursion); otherwise transition-matrix
    certificates at lambda_u, chosen by the continuous-time estimate
    sup_k ||W_k^{1/2} B|| / lambda_u of the recursion.
    """
    k_int = problems[0].system.num_intervals
    small = engine != "lyapunov" and all(
        sdp.sdp_size(3 * k_int + 1, 3 * bp.block.d) <= sdp_max_size for bp in problems
    )
    if small:
        got = _gain_search(problems, "pwl", lam, b, n, blocks)
        if got.w is not None:
            return got
        # the PWL gain LMI may need more knots than the grid has: fall back
        fallback = _gain_search(problems, "sampled", lam, b, n, blocks)
        return replace(fallback, solves=fallback.solves + got.solves)
    return _gain_search(problems, "sampled", lam, b, n, blocks)


def _gain_search(
    problems: list[_BlockProblem],
    gain_form: str,
    lam: float,
    b: float,
    n: int,
    blocks: list[Block],
) -> _Gain:
    """The best gain certificate of one form over lambda_u = f lambda, f in _GAIN_FRACTIONS.

    The kappa2 estimate is unimodal in f in practice (too small a lambda_u: the 1/lambda_u
    of the bound; too large: W_u must grow), so the three middle fractions are tried first
    and an end one only while the best lies at the edge of those tried.
    """
    solves = 0

    def at(frac: float) -> tuple[float, float, list[FloatArray], float] | None:
        nonlocal solves
        lam_u = frac * lam
        w_list: list[FloatArray] = []
        sig = 0.0
        estimate = 1.0 / lam_u  # the mean-speed mode with W = 1
        for bp in problems:
            if gain_form == "sampled":
                got = _lyapunov_at(bp, lam_u, math.inf, _GAIN_WEIGHTS, for_gain=True)
                solves += 1
                if got is None:
                    return None
                w = got[0] / np.linalg.eigvalsh(got[0])[:, 0].min()
                estimate = max(estimate, got[1] / lam_u)
            else:
                if bp.gain_problem is None:
                    bp.gain_problem = sdp.PwlGainSDP(bp.system, bp.block.b_matrix())
                res = bp.gain_problem.solve(lam_u, bp.time_left())
                solves += 1
                if res is None:
                    return None
                w, s_b = res
                w = w / min(1.0, np.linalg.eigvalsh(w)[:, 0].min())
                sig = max(sig, s_b)
            w_list.append(w)
        if gain_form == "pwl":
            sig = max(sig, 1.0 / (2.0 * (b - lam_u)))  # mean-speed mode with w = 1
            estimate = math.sqrt(sig / (2.0 * lam_u))
        return estimate, lam_u, w_list, sig

    fracs = _GAIN_FRACTIONS
    tried: dict[int, tuple[float, float, list[FloatArray], float] | None] = {}
    lo, hi = 1, len(fracs) - 2
    for i in range(lo, hi + 1):
        tried[i] = at(fracs[i])
    while True:
        found = {i: r for i, r in tried.items() if r is not None}
        if not found:
            edge = [i for i in (lo - 1, hi + 1) if 0 <= i < len(fracs)]
        else:
            arg = min(found, key=lambda i: found[i][0])
            edge = [i for i in ((lo - 1,) if arg == lo else (hi + 1,) if arg == hi else ())]
            edge = [i for i in edge if 0 <= i < len(fracs)]
        if not edge:
            break
        for i in edge:
            tried[i] = at(fracs[i])
            lo, hi = min(lo, i), max(hi, i)
    results = [r for r in tried.values() if r is not None]
    best = min(results, key=lambda r: r[0]) if results else None
    if best is None:
        return _Gain(gain_form, math.nan, None, None, solves)
    _, lam_u, w_list, sig = best
    return _Gain(
        gain_form,
        lam_u,
        _lift(blocks, w_list, n, 1.0),
        sig if gain_form == "pwl" else None,
        solves,
        _block_knots(blocks, w_list, 1.0),
    )
