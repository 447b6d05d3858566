r"""Bernstein coefficient conditions as an NLP with exact, structured derivatives.

Every condition of Problem 1 that the planner imposes is a row of one of two kinds, in the
scaled decision vector z (control points and, for a free final time, the time variables):

*squared-norm rows* (speed (1a), acceleration (1b), clearance (3), sphere and cylinder
obstacles). A block is a curve piece of degree M in ``dim`` coordinates whose control points
are affine in z, :math:`Y = A_b z + y_b` (restriction matrices of de Casteljau subdivision
and derivative matrices applied to the control points). Its rows are the Bernstein
coefficients of the squared norm (docs/math.md, "Problem 1", products),

.. math::
    c_k(Y) = s_b \sum_{a + c = k} w_{ac} \langle Y_a, Y_c \rangle, \qquad
    w_{ac} = \binom{M}{a}\binom{M}{c} / \binom{2M}{a+c}, \quad k = 0..2M,

optionally plus a time term :math:`\beta (\alpha z_v + \gamma)^2` (the t* of a free final
time). By the convex hull property, :math:`\ell \le c_k \le u` for all k implies
:math:`\ell \le s_b \|Y(\tau)\|^2 \le u` on the whole piece: a sufficient condition.

*linear rows* (faces of boxes and cylinders, geofence rows of time-dependent control
points, the definition S = t*^2), optionally with the same time term.

Because :math:`c_k` is a quadratic form in Y with one weight per (a, c) pair, its Jacobian in
Y has one term per entry, :math:`\partial c_k / \partial Y_{a,d} = 2 s_b w_{a,k-a} Y_{k-a,d}`,
and its Hessian is constant in Y, :math:`\partial^2 (\lambda^\top c) / \partial Y_{a,d}
\partial Y_{c,d} = 2 s_b w_{ac} \lambda_{a+c}`. So the Jacobian in z is
:math:`J_Y(z) A` and the Hessian of the Lagrangian is :math:`A^\top H_Y(\lambda) A` plus the
objective's Hessian: exact derivatives assembled from sparse numeric matrices in numpy and
handed to IPOPT as CasADi functions (``jac_g``, ``hess_lag``), instead of CasADi's symbolic
differentiation of a large expression graph. Building the NLP then costs milliseconds, and
the row count, not the graph size, sets the solve time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any, TypeAlias, TypedDict

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry import bernstein as bz

if TYPE_CHECKING:
    import scipy.sparse as sp

__all__ = [
    "LinearBlock",
    "NlpStructure",
    "SquaredNormBatch",
    "SquaredNormBlock",
    "TimeTerm",
    "assemble",
    "build_solver",
    "nlp_functions",
    "row_values",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# casadi ships no type stubs: MX/SX/DM/Sparsity/Function/Callback are all this one alias
CasadiExpr: TypeAlias = Any
# nlpsol options: IPOPT's numbers, flags and names, and CasADi objects (the derivative
# functions of :func:`build_solver`, an iteration callback)
NlpOptions: TypeAlias = "dict[str, bool | int | float | str | CasadiExpr]"


class IpoptStats(TypedDict, total=False):
    """The keys of an IPOPT ``nlpsol``'s ``stats()`` that the planner reads."""

    return_status: str
    iter_count: int
    iterations: dict[str, list[float]]  # per-iteration histories (``inf_du``, ...)


@dataclass(frozen=True)
class TimeTerm:
    r"""The term :math:`\beta (\alpha z_v + \gamma)^2` added to every row of a block."""

    var: int
    alpha: float
    gamma: float
    beta: float


@dataclass(frozen=True)
class SquaredNormBlock:
    r"""Rows :math:`s \cdot \mathrm{coef}_k \|Y(\tau)\|^2 (+ \text{time term}) \in [lb, ub]`.

    Attributes
    ----------
    key : tuple
        Identifies the condition (kind, vehicles, piece); used for warm starts and diagnosis.
    ymap : scipy.sparse matrix, shape ((M+1) * dim, nz)
        Y = ymap @ z + y0, rows ordered (a, d) -> a * dim + d.
    y0 : ndarray, shape ((M+1) * dim,)
    degree : int
        M.
    dim : int
        Components of Y.
    scale : float
        s.
    lb, ub : float
        Bounds of every row.
    time : TimeTerm or None
    """

    key: tuple
    ymap: sp.csr_matrix
    y0: FloatArray
    degree: int
    dim: int
    scale: float
    lb: float
    ub: float
    time: TimeTerm | None = None

    @property
    def n_rows(self) -> int:
        """2M + 1."""
        return 2 * self.degree + 1


@dataclass(frozen=True)
class SquaredNormBatch:
    """B squared-norm blocks of one degree and dimension, built at once (same bounds).

    Attributes
    ----------
    keys : tuple of tuple
        One key per block.
    ymap : scipy.sparse matrix, shape (B * (M+1) * dim, nz)
        The blocks' Y maps stacked in key order.
    y0 : ndarray, shape (B * (M+1) * dim,)
    degree, dim : int
    scale : ndarray, shape (B,)
    lb, ub : float
    """

    keys: tuple[tuple, ...]
    ymap: sp.csr_matrix
    y0: FloatArray
    degree: int
    dim: int
    scale: FloatArray
    lb: float
    ub: float

    @property
    def n_blocks(self) -> int:
        """B."""
        return len(self.keys)

    @property
    def n_rows(self) -> int:
        """B (2M + 1)."""
        return self.n_blocks * (2 * self.degree + 1)


@dataclass(frozen=True)
class LinearBlock:
    """Rows a @ z + c (+ time term) in [lb, ub].

    Attributes
    ----------
    key : tuple
    a : scipy.sparse matrix, shape (r, nz)
    c, lb, ub : ndarray, shape (r,)
    time : TimeTerm or None
    """

    key: tuple
    a: sp.csr_matrix
    c: FloatArray
    lb: FloatArray
    ub: FloatArray
    time: TimeTerm | None = None

    @property
    def n_rows(self) -> int:
        """r."""
        return int(self.a.shape[0])


Block = SquaredNormBlock | SquaredNormBatch | LinearBlock


@dataclass(frozen=True)
class NlpStructure:
    """Numeric description of all rows (see module docstring), ready for CasADi.

    Attributes
    ----------
    nz : int
        Length of z.
    m : int
        Number of rows.
    keys : tuple of tuple
        Block keys in row order.
    row_start : ndarray, shape (blocks + 1,)
        Rows of block b are row_start[b]:row_start[b+1].
    a : sparse (ny, nz); y0 : (ny,)
        Stacked control-point maps of the squared-norm blocks.
    jy_rows, jy_cols, jy_sel, jy_w : ndarray
        J_Y entries: row, Y column, value jy_w * Y[jy_sel].
    hy_rows, hy_cols, hy_lam, hy_w : ndarray
        H_Y entries (both triangles): value hy_w * lambda[hy_lam].
    lin : sparse (m, nz); lin_c : (m,)
        Linear parts and constants.
    t_rows, t_var, t_alpha, t_gamma, t_beta : ndarray
        Time terms, one per (row).
    lb, ub : ndarray, shape (m,)
    """

    nz: int
    m: int
    keys: tuple[tuple, ...]
    row_start: IntArray
    a: sp.csr_matrix
    y0: FloatArray
    jy_rows: IntArray
    jy_cols: IntArray
    jy_sel: IntArray
    jy_w: FloatArray
    hy_rows: IntArray
    hy_cols: IntArray
    hy_lam: IntArray
    hy_w: FloatArray
    lin: sp.csr_matrix
    lin_c: FloatArray
    t_rows: IntArray
    t_var: IntArray
    t_alpha: FloatArray
    t_gamma: FloatArray
    t_beta: FloatArray
    lb: FloatArray
    ub: FloatArray

    def rows_of(self, b: int) -> slice:
        """Row slice of block b."""
        return slice(int(self.row_start[b]), int(self.row_start[b + 1]))


@lru_cache(maxsize=64)
def _templates(degree: int, dim: int) -> tuple[IntArray, ...]:
    """Local J_Y and H_Y patterns of one squared-norm block (unit scale)."""
    m1 = degree + 1
    pm = bz.product_matrix(degree, degree).reshape(2 * degree + 1, m1, m1)
    a_idx, c_idx = np.meshgrid(np.arange(m1), np.arange(m1), indexing="ij")
    k_idx = a_idx + c_idx
    w = pm[k_idx, a_idx, c_idx]  # w_ac, the product weights
    d = np.arange(dim)
    # J_Y: d c_k / d Y_{a,d} = 2 w_{a,k-a} Y_{k-a,d}: one entry per (a, c) and component
    j_rows = np.repeat(k_idx.ravel(), dim)
    j_cols = (a_idx.ravel()[:, None] * dim + d[None, :]).ravel()
    j_sel = (c_idx.ravel()[:, None] * dim + d[None, :]).ravel()
    j_w = np.repeat(2.0 * w.ravel(), dim)
    # H_Y: entry (a d, c d) = 2 w_ac lambda_{a+c}
    h_rows = j_cols
    h_cols = j_sel
    h_lam = j_rows
    h_w = j_w
    out = tuple(
        np.ascontiguousarray(x) for x in (j_rows, j_cols, j_sel, j_w, h_rows, h_cols, h_lam, h_w)
    )
    for x in out:
        x.setflags(write=False)
    return out


def assemble(blocks: Sequence[Block], nz: int) -> NlpStructure:
    """Stack the blocks into one :class:`NlpStructure` (vectorised per batch)."""
    import scipy.sparse as sp

    keys: list[tuple] = []
    sizes: list[int] = []
    for blk in blocks:
        if isinstance(blk, SquaredNormBatch):
            keys.extend(blk.keys)
            sizes.extend([2 * blk.degree + 1] * blk.n_blocks)
        else:
            keys.append(blk.key)
            sizes.append(blk.n_rows)
    row_start = np.zeros(len(keys) + 1, dtype=np.int64)
    np.cumsum(sizes, out=row_start[1:])
    m = int(row_start[-1])
    lb = np.empty(m)
    ub = np.empty(m)
    ymaps, y0s = [], []
    jy: list[list[NDArray]] = [[] for _ in range(4)]
    hy: list[list[NDArray]] = [[] for _ in range(4)]
    lin_blocks: list[sp.coo_matrix] = []
    lin_rows: list[IntArray] = []
    lin_c = np.zeros(m)
    t_rows, t_var, t_alpha, t_gamma, t_beta = [], [], [], [], []
    y_off = 0
    r0 = 0
    for blk in blocks:
        r1 = r0 + blk.n_rows
        lb[r0:r1] = blk.lb
        ub[r0:r1] = blk.ub
        if isinstance(blk, (SquaredNormBlock, SquaredNormBatch)):
            count = blk.n_blocks if isinstance(blk, SquaredNormBatch) else 1
            scale = np.broadcast_to(np.asarray(blk.scale, dtype=np.float64), (count,))
            ymaps.append(sp.csr_matrix(blk.ymap))
            y0s.append(np.asarray(blk.y0, dtype=np.float64))
            jr, jc, js, jw, hr, hc, hl, hw = _templates(blk.degree, blk.dim)
            rows_per = 2 * blk.degree + 1
            y_per = (blk.degree + 1) * blk.dim
            r_off = (r0 + rows_per * np.arange(count))[:, None]
            y_offs = (y_off + y_per * np.arange(count))[:, None]
            jy[0].append((jr[None, :] + r_off).ravel())
            jy[1].append((jc[None, :] + y_offs).ravel())
            jy[2].append((js[None, :] + y_offs).ravel())
            jy[3].append((jw[None, :] * scale[:, None]).ravel())
            hy[0].append((hr[None, :] + y_offs).ravel())
            hy[1].append((hc[None, :] + y_offs).ravel())
            hy[2].append((hl[None, :] + r_off).ravel())
            hy[3].append((hw[None, :] * scale[:, None]).ravel())
            y_off += count * y_per
        else:
            lin_blocks.append(sp.coo_matrix(blk.a))
            lin_rows.append(np.arange(r0, r1))
            lin_c[r0:r1] = blk.c
        time_term = getattr(blk, "time", None)
        if time_term is not None:
            t_rows.append(np.arange(r0, r1))
            t_var.append(np.full(r1 - r0, time_term.var))
            t_alpha.append(np.full(r1 - r0, time_term.alpha))
            t_gamma.append(np.full(r1 - r0, time_term.gamma))
            t_beta.append(np.full(r1 - r0, time_term.beta))
        r0 = r1

    def cat(parts: list, dtype: type = np.float64) -> NDArray:
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype=dtype)

    a = sp.vstack(ymaps, format="csr") if ymaps else sp.csr_matrix((0, nz))
    if lin_blocks:
        rows = np.concatenate([lr[blk.row] for lr, blk in zip(lin_rows, lin_blocks, strict=True)])
        cols = np.concatenate([blk.col for blk in lin_blocks])
        vals = np.concatenate([blk.data for blk in lin_blocks])
        lin = sp.csr_matrix((vals, (rows, cols)), shape=(m, nz))
    else:
        lin = sp.csr_matrix((m, nz))
    return NlpStructure(
        nz=nz,
        m=m,
        keys=tuple(keys),
        row_start=row_start,
        a=a,
        y0=cat(y0s),
        jy_rows=cat(jy[0], np.int64),
        jy_cols=cat(jy[1], np.int64),
        jy_sel=cat(jy[2], np.int64),
        jy_w=cat(jy[3]),
        hy_rows=cat(hy[0], np.int64),
        hy_cols=cat(hy[1], np.int64),
        hy_lam=cat(hy[2], np.int64),
        hy_w=cat(hy[3]),
        lin=lin,
        lin_c=lin_c,
        t_rows=cat(t_rows, np.int64),
        t_var=cat(t_var, np.int64),
        t_alpha=cat(t_alpha),
        t_gamma=cat(t_gamma),
        t_beta=cat(t_beta),
        lb=lb,
        ub=ub,
    )


def row_values(st: NlpStructure, z: FloatArray) -> FloatArray:
    """The rows g(z) evaluated in numpy (for diagnosis and checks), shape (m,)."""
    z = np.asarray(z, dtype=np.float64)
    g = st.lin @ z + st.lin_c
    if st.a.shape[0]:
        y = st.a @ z + st.y0
        np.add.at(g, st.jy_rows, 0.5 * st.jy_w * y[st.jy_sel] * y[st.jy_cols])
    if st.t_rows.size:
        u = st.t_alpha * z[st.t_var] + st.t_gamma
        np.add.at(g, st.t_rows, st.t_beta * u * u)
    return g


# --------------------------------------------------------------------------- CasADi side


def _sparsity(
    rows: IntArray, cols: IntArray, shape: tuple[int, int]
) -> tuple[CasadiExpr, IntArray]:
    """CasADi sparsity of the unique (row, col) entries and each entry's nonzero index."""
    import casadi as ca
    import scipy.sparse as sp

    key = cols.astype(np.int64) * shape[0] + rows.astype(np.int64)  # column-major order
    uniq, inverse = np.unique(key, return_inverse=True)
    csc = sp.csc_matrix((np.ones(uniq.size), (uniq % shape[0], uniq // shape[0])), shape=shape)
    csc.sort_indices()
    spy = ca.Sparsity(shape[0], shape[1], csc.indptr.tolist(), csc.indices.tolist())
    return spy, inverse


def _dm(a: sp.spmatrix) -> CasadiExpr:
    import casadi as ca
    import scipy.sparse as sp

    csc = sp.csc_matrix(a)
    csc.sum_duplicates()
    csc.sort_indices()
    spy = ca.Sparsity(csc.shape[0], csc.shape[1], csc.indptr.tolist(), csc.indices.tolist())
    return ca.DM(spy, csc.data)


def _entries(v: CasadiExpr, index: IntArray) -> CasadiExpr:
    """The entries ``v[index]`` of a CasADi column as a column.

    CasADi returns a row when it indexes a 1 x 1 matrix with a list, and a fleet's NLP can
    have a single constraint row (the diagnosis re-plans one vehicle alone) or a single
    variable.
    """
    import casadi as ca

    return ca.reshape(v[index.tolist()], index.size, 1)


def _weighted_pick(
    v: CasadiExpr, w: FloatArray, sel: IntArray, inv: IntArray, nnz: int
) -> CasadiExpr:
    r"""The nonzeros :math:`\sum_{e: inv_e = q} w_e v_{sel_e}`, q = 0..nnz-1, as a CasADi column.

    Every entry of the squared-norm templates has its own (row, column) (one c = k - a per
    (k, a), one (a, c) per Hessian entry), so ``inv`` is normally a permutation: then the
    nonzeros are an indexed pick of v times a constant, which CasADi builds in a fraction of
    the time of the selection-matrix product it needs when entries must be summed (the same
    values: each sum has one term).
    """
    import casadi as ca
    import scipy.sparse as sp

    if inv.size == nnz:
        order = np.empty_like(inv)
        order[inv] = np.arange(inv.size)
        return ca.DM(w[order].tolist()) * _entries(v, sel[order])
    pick = sp.csr_matrix((w, (inv, sel)), shape=(nnz, v.shape[0]))
    return ca.mtimes(_dm(pick), v)


def nlp_functions(
    st: NlpStructure, objective: CasadiExpr, z_sym: CasadiExpr
) -> dict[str, CasadiExpr]:
    r"""The CasADi functions IPOPT calls, with the structured exact derivatives.

    Parameters
    ----------
    st : NlpStructure
    objective : casadi.MX
        f(z), an expression in ``z_sym``; its gradient and Hessian come from CasADi's AD
        (the objective is small: one quadratic form per vehicle).
    z_sym : casadi.MX
        The symbol z, shape (nz, 1).

    Returns
    -------
    dict
        ``grad_f`` (z, p) -> (f, grad f), ``jac_g`` (z, p) -> (g, dg/dz) and ``hess_lag``
        (z, p, lam_f, lam_g) -> triu(lam_f Hf + sum_r lam_g,r H_r), plus the expression ``g``.
    """
    import casadi as ca
    import scipy.sparse as sp

    z = z_sym
    nz, m = st.nz, st.m
    p = ca.MX.sym("p", 0, 1)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", m)
    ny = st.a.shape[0]
    g = ca.mtimes(_dm(st.lin), z) + st.lin_c
    jac = _dm(st.lin)
    hess = ca.MX(nz, nz)
    if ny:
        a = _dm(st.a)
        y = ca.mtimes(a, z) + st.y0
        spy, inv = _sparsity(st.jy_rows, st.jy_cols, (m, ny))
        # one weight times one Y entry per Jacobian nonzero (module docstring)
        jy = ca.MX(spy, _weighted_pick(y, st.jy_w, st.jy_sel, inv, spy.nnz()))
        g = g + 0.5 * ca.mtimes(jy, y)  # c(Y) is homogeneous quadratic: Y . grad c = 2 c
        jac = jac + ca.mtimes(jy, a)
        sph, invh = _sparsity(st.hy_rows, st.hy_cols, (ny, ny))
        hy = ca.MX(sph, _weighted_pick(lam_g, st.hy_w, st.hy_lam, invh, sph.nnz()))
        hess = hess + ca.mtimes(a.T, ca.mtimes(hy, a))
    if st.t_rows.size:
        nt = st.t_rows.size
        u = st.t_alpha * _entries(z, st.t_var) + st.t_gamma
        scatter = sp.csr_matrix((st.t_beta, (st.t_rows, np.arange(nt))), shape=(m, nt))
        g = g + ca.mtimes(_dm(scatter), u * u)
        spj, invj = _sparsity(st.t_rows, st.t_var, (m, nz))
        jsel = sp.csr_matrix(
            (2.0 * st.t_beta * st.t_alpha, (invj, np.arange(nt))), shape=(spj.nnz(), nt)
        )
        jac = jac + ca.MX(spj, ca.mtimes(_dm(jsel), u))
        sph2, invh2 = _sparsity(st.t_var, st.t_var, (nz, nz))
        hsel2 = sp.csr_matrix(
            (2.0 * st.t_beta * st.t_alpha**2, (invh2, st.t_rows)), shape=(sph2.nnz(), m)
        )
        hess = hess + ca.MX(sph2, ca.mtimes(_dm(hsel2), lam_g))
    hf, gf = ca.hessian(objective, z)
    hess = ca.triu(hess + lam_f * hf)
    return {
        "g": g,
        "grad_f": ca.Function("grad_f", [z, p], [objective, gf]),
        "jac_g": ca.Function("jac_g", [z, p], [g, jac]),
        "hess_lag": ca.Function("hess_lag", [z, p, lam_f, lam_g], [hess]),
    }


def build_solver(
    st: NlpStructure,
    objective: CasadiExpr,
    z_sym: CasadiExpr,
    options: NlpOptions,
    name: str = "fleet_plan",
) -> CasadiExpr:
    """An IPOPT ``nlpsol`` for min f(z) s.t. lb <= g(z) <= ub with :func:`nlp_functions`.

    Parameters
    ----------
    st : NlpStructure
    objective : casadi.MX
        f(z) in ``z_sym``.
    z_sym : casadi.MX
        The symbol z, shape (nz, 1).
    options : dict
        nlpsol options (``ipopt.*``).
    name : str
        Name of the CasADi function (shown in its errors and statistics).

    Returns
    -------
    casadi.Function
        The solver; call it with x0, lbx, ubx, lbg, ubg (and lam_g0, lam_x0).
    """
    import casadi as ca

    fns = nlp_functions(st, objective, z_sym)
    opts = dict(options)
    opts["grad_f"] = fns["grad_f"]
    opts["jac_g"] = fns["jac_g"]
    opts["hess_lag"] = fns["hess_lag"]
    return ca.nlpsol(name, "ipopt", {"x": z_sym, "f": objective, "g": fns["g"]}, opts)
