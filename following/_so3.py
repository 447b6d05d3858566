"""Allocation-free 3-vector and 3x3-matrix arithmetic on tuples, for the numba kernels.

The fleet kernels run once per vehicle per step (1 kHz); a small numpy temporary costs a heap
allocation each, which would dominate the cost. These helpers keep every intermediate value of
the dynamics and the controller on the stack: a vector is a 3-tuple, a matrix a row-major
9-tuple (m[3 i + j] = M_ij). LLVM inlines them into the calling kernel.

numba's on-disk cache of these kernels is keyed by this file's path and time stamp, not by
its module name (``fleetsync.following._so3`` since the package moved under one namespace):
an entry compiled under the old name is invalidated only when this file changes.
"""

from __future__ import annotations

import math
from typing import Any

from numba import njit

# Any: numba takes these internal options, which its stubs do not list among njit's keywords
INTERNAL: dict[str, Any] = {"cache": True, "no_cpython_wrapper": True, "no_cfunc_wrapper": True}
"""njit options of a kernel only ever called from compiled code: it needs neither a CPython
wrapper nor a C-callable one, whose generation (and their LLVM optimisation and machine code,
again in every caller that links the kernel) is a good part of a cold compilation
(``no_cpython_wrapper`` and ``no_cfunc_wrapper`` are numba options its type stubs omit).

A public kernel that Python calls too is a thin ``@njit(cache=True)`` function around such a
core, so that compiled callers call the core and never compile the wrappers. Constant integer
arguments are avoided in calls between kernels: numba compiles a separate specialisation of
the callee for each literal value (``row(m, 0)``, ``row(m, 1)``, ... were three compilations)."""


@njit(**INTERNAL)
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(**INTERNAL)
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(**INTERNAL)
def scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


@njit(**INTERNAL)
def axpy(a, s, b):
    """a + s b."""
    return (a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2])


@njit(**INTERNAL)
def mul(a, b):
    """Componentwise product (diagonal gain times vector)."""
    return (a[0] * b[0], a[1] * b[1], a[2] * b[2])


@njit(**INTERNAL)
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(**INTERNAL)
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(**INTERNAL)
def norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit(**INTERNAL)
def matvec(m, a):
    """M a."""
    return (
        m[0] * a[0] + m[1] * a[1] + m[2] * a[2],
        m[3] * a[0] + m[4] * a[1] + m[5] * a[2],
        m[6] * a[0] + m[7] * a[1] + m[8] * a[2],
    )


@njit(**INTERNAL)
def tmatvec(m, a):
    """M^T a."""
    return (
        m[0] * a[0] + m[3] * a[1] + m[6] * a[2],
        m[1] * a[0] + m[4] * a[1] + m[7] * a[2],
        m[2] * a[0] + m[5] * a[1] + m[8] * a[2],
    )


@njit(**INTERNAL)
def matmul(p, q):
    """P Q."""
    return (
        p[0] * q[0] + p[1] * q[3] + p[2] * q[6],
        p[0] * q[1] + p[1] * q[4] + p[2] * q[7],
        p[0] * q[2] + p[1] * q[5] + p[2] * q[8],
        p[3] * q[0] + p[4] * q[3] + p[5] * q[6],
        p[3] * q[1] + p[4] * q[4] + p[5] * q[7],
        p[3] * q[2] + p[4] * q[5] + p[5] * q[8],
        p[6] * q[0] + p[7] * q[3] + p[8] * q[6],
        p[6] * q[1] + p[7] * q[4] + p[8] * q[7],
        p[6] * q[2] + p[7] * q[5] + p[8] * q[8],
    )


@njit(**INTERNAL)
def tmatmul(p, q):
    """P^T Q."""
    return (
        p[0] * q[0] + p[3] * q[3] + p[6] * q[6],
        p[0] * q[1] + p[3] * q[4] + p[6] * q[7],
        p[0] * q[2] + p[3] * q[5] + p[6] * q[8],
        p[1] * q[0] + p[4] * q[3] + p[7] * q[6],
        p[1] * q[1] + p[4] * q[4] + p[7] * q[7],
        p[1] * q[2] + p[4] * q[5] + p[7] * q[8],
        p[2] * q[0] + p[5] * q[3] + p[8] * q[6],
        p[2] * q[1] + p[5] * q[4] + p[8] * q[7],
        p[2] * q[2] + p[5] * q[5] + p[8] * q[8],
    )


@njit(**INTERNAL)
def columns(c0, c1, c2):
    """The matrix [c0 c1 c2] with the given columns."""
    return (c0[0], c1[0], c2[0], c0[1], c1[1], c2[1], c0[2], c1[2], c2[2])


@njit(**INTERNAL)
def third_column(m):
    """R e3, the body z axis b3 of an attitude R."""
    return (m[2], m[5], m[8])


@njit(**INTERNAL)
def r_hat(m, w):
    """R hat(w): row i is row_i(R) x w, since r^T hat(w) = (r x w)^T."""
    r0 = cross((m[0], m[1], m[2]), w)
    r1 = cross((m[3], m[4], m[5]), w)
    r2 = cross((m[6], m[7], m[8]), w)
    return (r0[0], r0[1], r0[2], r1[0], r1[1], r1[2], r2[0], r2[1], r2[2])


@njit(**INTERNAL)
def skew_vee(m):
    """(M - M^T)^vee / 2, the vee of the skew part of M."""
    return (0.5 * (m[7] - m[5]), 0.5 * (m[2] - m[6]), 0.5 * (m[3] - m[1]))


@njit(**INTERNAL)
def orthonormalise(m):
    """One Newton-Schulz step towards the polar factor: R (3 I - R^T R) / 2.

    For R^T R = I + E it leaves an error O(|E|^2); one step per integration step keeps R on
    SO(3) to rounding, since RK4 moves it off by O(h^5) only.
    """
    g = tmatmul(m, m)
    c = (3.0 - g[0], -g[1], -g[2], -g[3], 3.0 - g[4], -g[5], -g[6], -g[7], 3.0 - g[8])
    p = matmul(m, c)
    return (
        0.5 * p[0],
        0.5 * p[1],
        0.5 * p[2],
        0.5 * p[3],
        0.5 * p[4],
        0.5 * p[5],
        0.5 * p[6],
        0.5 * p[7],
        0.5 * p[8],
    )


@njit(**INTERNAL)
def unit_with_derivatives(u, du, ddu):
    r"""b = u/|u| and its first two time derivatives.

    .. math::
        \dot b = \frac{\dot u}{n} - u\frac{\dot n}{n^2}, \quad
        \ddot b = \frac{\ddot u}{n} - 2\dot u \frac{\dot n}{n^2} - u \frac{\ddot n}{n^2}
                  + 2 u \frac{\dot n^2}{n^3},

    with n = |u|, n' = u.u'/n, n'' = (u'.u' + u.u'')/n - (u.u')^2/n^3.
    """
    n = norm(u)
    nd = dot(u, du) / n
    ndd = (dot(du, du) + dot(u, ddu)) / n - nd * nd / n
    inv = 1.0 / n
    b = scale(inv, u)
    db = axpy(scale(inv, du), -nd * inv * inv, u)
    ddb = scale(inv, ddu)
    ddb = axpy(ddb, -2.0 * nd * inv * inv, du)
    ddb = axpy(ddb, -ndd * inv * inv + 2.0 * nd * nd * inv * inv * inv, u)
    return b, db, ddb
