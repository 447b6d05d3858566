r"""The independent re-check in block coordinates, for schedules whose Laplacians commute.

If the reduced Laplacians Lbar_s = Q L_s Q^T of a schedule commute (all-to-all networks,
blackouts, circulant graphs), they share orthonormal eigenvectors u_1 .. u_{n-1}, and the
orthogonal change of coordinates

.. math::
    y = S x, \quad S = \begin{bmatrix} u_i^T & 0 \\ 0 & u_i^T Q \\ \vdots & \vdots \\
    0 & 1^T / \sqrt{n} \end{bmatrix} \quad (\text{rows } 2i, 2i+1, \ldots, 2n-2)

turns A(t) = [[0, Q], [-a L(t) Q^T, -b I]] into n-1 blocks [[0, 1], [-a ell_i(t), -b]]
(ell_i(t) = u_i^T Lbar(t) u_i) and the mean-speed mode -b, and B alpha into
B_y beta, beta = S_z alpha with S_z = [u_i^T Q; 1^T / sqrt(n)] (the z-parts of S's rows),
B_y = blockdiag([0; -1], ..., -1). Copies with the same ell_i(t) for every t form a group;
with one W block per group (as :mod:`fleetsync.verify.sdp_full` certifies them) every bound of
:mod:`fleetsync.verify.recheck` (norms, generalised eigenvalues of block-diagonal matrices) is
the largest over the groups, so the re-check runs on one copy per group: 3 states for an
all-to-all network instead of 2n-1.

Nothing of this is taken on trust; the re-check computes S itself from the schedule and checks
(:func:`block_transform`):

- orthogonality: eps >= ||S S^T - I||_2 (the computed product, its Frobenius norm, and the
  rounding of the product, 1.01 m eps ||S||_F^2); then ||S|| <= sqrt(1 + eps) and
  ||S^{-1}|| <= 1 / sqrt(1 - eps), so kappa1 and kappa2 of y carry to x times
  sqrt((1 + eps) / (1 - eps)) (and ||beta|| <= sqrt(1 + eps) ||alpha||);
- decoupling: for every distinct Laplacian, delta_s >= ||S A_s S^{-1} - D_s||_2 with D_s the
  block-diagonal matrix of the groups' representatives: the computed S A_s S^T - D_s in
  Frobenius norm (off-block terms and the spread of ell_i inside a group), the rounding of the
  two products (2.02 m eps || |S| |A_s| |S|^T ||_F), and S A_s (S^{-1} - S^T), at most
  sqrt((1 + eps) / (1 - eps)) eps ||A_s||_2 (<= sqrt(||A_s||_1 ||A_s||_inf)). These delta_s are carried into every bound as a
  perturbation of the block system (:class:`fleetsync.verify.recheck.Perturbation`);
- the claim: the block form of W (:class:`BlockKnots`) must reproduce the certificate's own
  ``w_knots`` (S^T blockdiag(W) S v = W_k v for two random probe vectors v at every knot,
  to 1e-8 relative), so the function re-checked is the certificate's. Its soundness does not
  rest on that test: V(y) = y^T blockdiag(W) y is re-checked as a certificate of the system
  on its own.

When any of these fails (Laplacians that do not commute, a claim that does not match), the
re-check runs in the original coordinates, as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from fleetsync.coordination.graphs import q_matrix
from fleetsync.verify.certificate import LaplacianSchedule, RecheckReport
from fleetsync.verify.recheck import (
    BlockKnots,
    GainClaim,
    Perturbation,
    System,
    dynamics_matrix,
    recheck_full_state,
    recheck_system,
)

__all__ = [
    "BlockTransform",
    "block_transform",
    "recheck_in_blocks",
    "recheck_with_blocks",
    "transform_defects",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
_EPS = float(np.finfo(np.float64).eps)
MAX_DISTINCT_LAPLACIANS = 64
"""Above this many distinct Laplacians the commutation test (quadratic in their number) is
not tried and the re-check runs in the original coordinates."""
MAX_ORTHOGONALITY_DEFECT = 1e-8
CLAIM_TOL = 1e-8  # relative mismatch of the probes W_k v allowed between the claim and w_knots
_GROUP_TOL = 1e-9  # ell sequences this close (relative to ||L||) share a W block


@dataclass(frozen=True, eq=False)
class BlockTransform:
    r"""The re-check's own block coordinates of a schedule (module docstring).

    Attributes
    ----------
    s : ndarray, shape (2n-1, 2n-1)
        S, rows (u_i^T, 0), (0, u_i^T Q) for each eigenvector, then (0, 1^T / sqrt(n)).
    group : ndarray of int, shape (n-1,)
        Group of each eigenvector.
    ells : ndarray, shape (G, S)
        Representative ell(t) of each group (its first member's), per schedule interval.
    eps : float
        Bound of ||S S^T - I||_2.
    delta : ndarray, shape (S,)
        Bound of ||S A_s S^{-1} - D_s||_2 for each schedule interval (1/s).
    """

    s: FloatArray
    group: IntArray
    ells: FloatArray
    eps: float
    delta: FloatArray

    @property
    def factor(self) -> float:
        """sqrt((1 + eps) / (1 - eps)) >= ||S|| ||S^{-1}||: what a bound in y costs in x."""
        return math.sqrt((1.0 + self.eps) / (1.0 - self.eps))


def _commuting(lbars: FloatArray, scale: float) -> bool:
    return all(
        np.abs(x @ y - y @ x).max() <= 1e-9 * scale * scale
        for i, x in enumerate(lbars)
        for y in lbars[i + 1 :]
    )


def _groups(ell: FloatArray, scale: float) -> IntArray:
    """Group of each column of ell (U, n-1): columns within _GROUP_TOL x scale of a first one."""
    group = np.empty(ell.shape[1], dtype=np.int64)
    reps: list[int] = []
    for i in range(ell.shape[1]):
        for g, j in enumerate(reps):
            if np.abs(ell[:, i] - ell[:, j]).max() <= _GROUP_TOL * scale:
                group[i] = g
                break
        else:
            group[i] = len(reps)
            reps.append(i)
    return group


def _block_diagonal(blocks: FloatArray, tail: float) -> FloatArray:
    """blockdiag(blocks[0], ..., blocks[c-1], tail) of 2 x 2 blocks, shape (2c+1, 2c+1)."""
    c = blocks.shape[0]
    out = np.zeros((2 * c + 1, 2 * c + 1))
    idx = np.arange(c)
    for i in range(2):
        for j in range(2):
            out[2 * idx + i, 2 * idx + j] = blocks[:, i, j]
    out[-1, -1] = tail
    return out


def _rep_blocks(ell: FloatArray, a: float, b: float) -> FloatArray:
    """[[0, 1], [-a ell, -b]] for each ell, shape (len(ell), 2, 2)."""
    out = np.zeros((ell.size, 2, 2))
    out[:, 0, 1] = 1.0
    out[:, 1, 0] = -a * ell
    out[:, 1, 1] = -b
    return out


def _norm2_bound(x: FloatArray) -> float:
    """||X||_2 <= sqrt(||X||_1 ||X||_inf), inflated for the rounding of the sums."""
    one = float(np.abs(x).sum(axis=0).max())
    inf = float(np.abs(x).sum(axis=1).max())
    return math.sqrt(one * inf) * (1.0 + 2.0 * x.shape[0] * _EPS)


def block_transform(schedule: LaplacianSchedule, a: float, b: float) -> BlockTransform | None:
    r"""S, the groups and the checked bounds eps and delta_s (module docstring); None if the
    Laplacians do not commute (or are too many to test) or S is not orthogonal to 1e-8.

    The eigenvectors are those of a random combination sum_s r_s Lbar_s (fixed seed) of the
    distinct reduced Laplacians; on a repeated eigenvalue of it every Lbar_s is a multiple of
    the identity, so any orthonormal basis serves.
    """
    n = schedule.n
    q = q_matrix(n)
    flat = np.ascontiguousarray(schedule.laplacians.reshape(schedule.num_intervals, -1))
    index: dict[bytes, int] = {}
    inverse = np.array([index.setdefault(row.tobytes(), len(index)) for row in flat])
    if len(index) > MAX_DISTINCT_LAPLACIANS:
        return None
    first = np.array([int(np.flatnonzero(inverse == u)[0]) for u in range(len(index))])
    laps = schedule.laplacians[first]
    lbars = q @ laps @ q.T
    lbars = 0.5 * (lbars + np.swapaxes(lbars, 1, 2))
    scale = max(1.0, float(np.abs(lbars).max()))
    if not _commuting(lbars, scale):
        return None
    rng = np.random.default_rng(20261224)
    combo = np.tensordot(rng.standard_normal(first.size), lbars, axes=1)
    _, vecs = np.linalg.eigh(combo)
    ell_u = np.einsum("ji,ujk,ki->ui", vecs, lbars, vecs)  # (U, n-1)
    group = _groups(ell_u, scale)
    reps = np.array([int(np.flatnonzero(group == g)[0]) for g in range(int(group.max()) + 1)])

    m = 2 * n - 1
    s = np.zeros((m, m))
    s[0 : 2 * (n - 1) : 2, : n - 1] = vecs.T
    s[1 : 2 * (n - 1) : 2, n - 1 :] = vecs.T @ q
    s[-1, n - 1 :] = 1.0 / math.sqrt(n)
    eps, delta_u = transform_defects(s, laps, ell_u[:, reps[group]], a, b)
    if not eps < MAX_ORTHOGONALITY_DEFECT:
        return None
    return BlockTransform(
        s=s,
        group=group,
        ells=ell_u[inverse][:, reps].T.copy(),
        eps=eps,
        delta=delta_u[inverse],
    )


def transform_defects(
    s: FloatArray, laps: FloatArray, ells: FloatArray, a: float, b: float
) -> tuple[float, FloatArray]:
    r"""(eps, delta_u): eps >= ||S S^T - I||_2 and delta_u >= ||S A_u S^{-1} - D_u||_2 for any S.

    A_u = A(L_u) (:func:`fleetsync.verify.recheck.dynamics_matrix`), D_u the block-diagonal
    [[0, 1], [-a ells[u, i], -b]] (copy i) and -b (module docstring). eps: the computed
    ||S S^T - I||_F plus the product's rounding 1.01 m eps ||S||_F^2 (|| |S| |S|^T ||_F <=
    ||S||_F^2); delta_u: the computed ||S A_u S^T - D_u||_F, the rounding of its two
    products, 2.02 m eps || |S| |A_u| |S|^T ||_F, and S A_u (S^{-1} - S^T) = S A_u S^{-1}
    (I - S S^T), at most sqrt((1 + eps) / (1 - eps)) eps ||A_u||_2. Every norm computed is
    inflated by its own rounding (relative m eps). delta_u is inf when eps >= 1 (S may be
    singular).

    Parameters
    ----------
    s : ndarray, shape (2n-1, 2n-1)
        The transform, rows as in :class:`BlockTransform`.
    laps : ndarray, shape (U, n, n)
        Laplacians.
    ells : ndarray, shape (U, n-1)
        The representative eigenvalue of each copy under each Laplacian.
    a, b : float
        Gains of (20).
    """
    m = s.shape[0]
    n = (m + 1) // 2
    q = q_matrix(n)
    s_fro2 = float(np.sum(s * s))
    defect = s @ s.T
    defect[np.diag_indices(m)] -= 1.0
    eps = float(np.linalg.norm(defect)) * (1.0 + m * _EPS) + 1.01 * m * _EPS * s_fro2
    delta_u = np.full(laps.shape[0], math.inf)
    if not eps < 1.0:
        return eps, delta_u
    cond = math.sqrt((1.0 + eps) / (1.0 - eps))
    s_abs = np.abs(s)
    for u in range(laps.shape[0]):
        a_full = dynamics_matrix(laps[u], a, b, q)
        resid = s @ a_full @ s.T
        resid -= _block_diagonal(_rep_blocks(ells[u], a, b), -b)
        bound = s_abs @ np.abs(a_full) @ s_abs.T
        delta_u[u] = (
            float(np.linalg.norm(resid)) * (1.0 + m * _EPS)
            + 2.02 * m * _EPS * float(np.linalg.norm(bound)) * (1.0 + 2.02 * m * _EPS)
            + cond * eps * _norm2_bound(a_full)
        )
    return eps, delta_u


def _match(tr: BlockTransform, claim: BlockKnots, k1: int) -> IntArray | None:
    """Claim group of each of the re-check's groups (matching ell sequences), None if one has none
    or the claim's shapes are wrong."""
    g_own, s_int = tr.ells.shape
    ells = np.asarray(claim.ells, dtype=float)
    w = np.asarray(claim.w)
    if ells.ndim != 2 or ells.shape[1] != s_int or w.shape != (ells.shape[0], k1, 2, 2):
        return None
    if np.asarray(claim.mean).shape != (k1,):
        return None
    scale = max(1.0, float(np.abs(tr.ells).max()))
    out = np.empty(g_own, dtype=np.int64)
    for g in range(g_own):
        gap = np.abs(ells - tr.ells[g]).max(axis=1)
        j = int(np.argmin(gap))
        if gap[j] > 1e-7 * scale:
            return None
        out[g] = j
    return out


def _claim_matches(
    tr: BlockTransform, claim: BlockKnots, which: IntArray, w_knots: FloatArray
) -> bool:
    """S^T blockdiag(W) S V = W_k V for two random probe columns V at every knot (Freivalds);
    True for an empty ``w_knots`` (a certificate that keeps only its block form)."""
    w_full = np.asarray(w_knots, dtype=float)
    if w_full.size == 0:
        return True  # no matrices stored in the original coordinates: nothing to tie to
    k1 = w_full.shape[0]
    m = tr.s.shape[0]
    if w_full.shape != (k1, m, m) or not np.all(np.isfinite(w_full)):
        return False
    probes = np.random.default_rng(7).standard_normal((m, 2))
    y = tr.s @ probes  # (m, 2)
    pairs = y[:-1].reshape(-1, 2, 2)  # copy c: rows (2c, 2c+1)
    blocks = np.asarray(claim.w, dtype=float)[which[tr.group]]  # (n-1, K+1, 2, 2)
    mean = np.asarray(claim.mean, dtype=float)
    for k in range(k1):
        dy = np.einsum("cij,cjp->cip", blocks[:, k], pairs).reshape(-1, 2)
        lifted = tr.s.T @ np.vstack([dy, mean[k] * y[-1:]])
        direct = w_full[k] @ probes
        scale = float(np.abs(w_full[k]).max()) * float(np.abs(probes).sum(axis=0).max())
        if np.abs(lifted - direct).max() > CLAIM_TOL * max(scale, 1e-300):
            return False
    return True


def _rep_knots(claim: BlockKnots, which: IntArray) -> FloatArray:
    """blockdiag(W of each of the re-check's groups, w_mean) at every knot, (K+1, 2G+1, 2G+1)."""
    w = np.asarray(claim.w, dtype=float)[which]  # (G, K+1, 2, 2)
    w = 0.5 * (w + np.swapaxes(w, -1, -2))  # V = y^T W y sees the symmetric part only
    mean = np.asarray(claim.mean, dtype=float)
    return np.array([_block_diagonal(w[:, k], float(mean[k])) for k in range(mean.size)])


def recheck_in_blocks(
    schedule: LaplacianSchedule,
    a: float,
    b: float,
    *,
    form: str,
    knot_times: FloatArray,
    w_knots: object,
    w_blocks: BlockKnots,
    rate: float,
    gain: GainClaim | None,
    rel_tol: float,
) -> RecheckReport | None:
    r"""The re-check of :func:`fleetsync.verify.recheck.recheck_full_state` in block coordinates.

    Runs :func:`fleetsync.verify.recheck.recheck_system` on one copy per group (module
    docstring) with the checked delta_s as a perturbation, then scales kappa1 and kappa2 by
    sqrt((1 + eps) / (1 - eps)) and c1, c2 by 1 -+ eps (the spectrum of S^T W_y S lies in
    [(1 - eps) lambda_min, (1 + eps) lambda_max] of W_y). None when the structure or the
    claim does not allow it (the caller re-checks in the original coordinates then).
    """
    kt = np.asarray(knot_times, dtype=float)
    tr = block_transform(schedule, a, b)
    if tr is None:
        return None
    k1 = kt.size
    which = _match(tr, w_blocks, k1)
    if which is None or not _claim_matches(tr, w_blocks, which, np.asarray(w_knots)):
        return None
    gain_rep = None
    if gain is not None:
        g_claim = gain.blocks
        g_which = None if g_claim is None else _match(tr, g_claim, k1)
        if g_claim is None or g_which is None:
            return None
        if not _claim_matches(tr, g_claim, g_which, np.asarray(gain.w_knots)):
            return None
        gain_rep = _rep_knots(g_claim, g_which)
    mid = 0.5 * (kt[1:] + kt[:-1])
    seg = np.clip(
        np.searchsorted(schedule.switch_times, mid, side="right") - 1,
        0,
        schedule.num_intervals - 1,
    )
    g_count = tr.ells.shape[0]
    one_input = np.array([[0.0], [-1.0]])
    b_rep = np.zeros((2 * g_count + 1, g_count + 1))
    for g in range(g_count):
        b_rep[2 * g : 2 * g + 2, g : g + 1] = one_input
    b_rep[-1, -1] = -1.0
    system = System(
        a_mats=np.array([_block_diagonal(_rep_blocks(tr.ells[:, s], a, b), -b) for s in seg]),
        steps=np.diff(kt),
        a_term=_block_diagonal(_rep_blocks(tr.ells[:, -1], a, b), -b),
        b_mat=b_rep,
        periodic=schedule.closure == "periodic",
        pert=Perturbation(delta=tr.delta[seg], delta_terminal=float(tr.delta[-1])),
    )
    failures: list[str] = []
    w_rep = _rep_knots(w_blocks, which)
    if np.linalg.eigvalsh(w_rep)[:, 0].min() <= 0 or (
        gain_rep is not None and np.linalg.eigvalsh(gain_rep)[:, 0].min() <= 0
    ):
        return None  # not positive definite: the original coordinates say where
    rc = recheck_system(system, form, w_rep, rate, gain, gain_rep, rel_tol, failures)
    return replace(
        rc,
        kappa1=rc.kappa1 * tr.factor,
        kappa2=rc.kappa2 * tr.factor,
        c1=rc.c1 * (1.0 - tr.eps),
        c2=rc.c2 * (1.0 + tr.eps),
    )


def recheck_with_blocks(
    schedule: LaplacianSchedule,
    a: float,
    b: float,
    *,
    form: str,
    knot_times: FloatArray,
    w_knots: FloatArray,
    rate: float,
    gain: GainClaim | None = None,
    rel_tol: float = 5e-3,
    blocks: BlockKnots | None = None,
) -> RecheckReport:
    """:func:`recheck_in_blocks` when ``blocks`` is given and the structure allows it, else
    :func:`fleetsync.verify.recheck.recheck_full_state` (same arguments and report)."""
    if blocks is not None:
        fast = recheck_in_blocks(
            schedule, a, b, form=form, knot_times=knot_times, w_knots=w_knots,
            w_blocks=blocks, rate=rate, gain=gain, rel_tol=rel_tol,
        )  # fmt: skip
        if fast is not None:
            return fast
    return recheck_full_state(
        schedule, a, b, form=form, knot_times=knot_times, w_knots=w_knots, rate=rate,
        gain=gain, rel_tol=rel_tol,
    )  # fmt: skip
