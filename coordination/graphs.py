"""Graph matrices of the coordination problem: Q_n (Remark 2), Laplacians, Lbar = Q L Q^T.

All functions are pure and take and return numpy arrays.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["laplacian", "projected_laplacian", "q_matrix", "switch_indices"]


def q_matrix(n: int) -> NDArray[np.float64]:
    r"""The matrix Q_n of Remark 2, shape (n-1, n).

    Built by the paper's recursion

    .. math::
        Q_k = \begin{bmatrix} \sqrt{(k-1)/k} & -\frac{1}{\sqrt{k(k-1)}} 1_{k-1}^T \\
              0 & Q_{k-1} \end{bmatrix}, \qquad Q_2 = [1/\sqrt2, -1/\sqrt2],

    so that :math:`Q 1_n = 0` and :math:`Q Q^T = I_{n-1}`; the rows of Q are an orthonormal
    basis of the complement of span(1), so xi = Q gamma (18) vanishes exactly when all
    gamma_i are equal.

    Parameters
    ----------
    n : int
        Number of vehicles, n >= 2.

    Returns
    -------
    ndarray, shape (n - 1, n)

    Examples
    --------
    >>> import numpy as np
    >>> q = q_matrix(4)
    >>> bool(np.allclose(q @ np.ones(4), 0) and np.allclose(q @ q.T, np.eye(3)))
    True
    """
    if n < 2:
        raise ValueError(f"q_matrix needs n >= 2, got {n}")
    q = np.zeros((n - 1, n))
    for row in range(n - 1):
        k = n - row  # size of the recursion level this row belongs to
        q[row, row] = np.sqrt((k - 1) / k)
        q[row, row + 1 :] = -1.0 / np.sqrt(k * (k - 1))
    return q


def laplacian(adjacency: ArrayLike) -> NDArray[np.float64]:
    """Graph Laplacian L = D - A of one adjacency matrix or a stack of them.

    Parameters
    ----------
    adjacency : array_like, shape (..., n, n)
        Link weights (bool or float); the diagonal is ignored. For the paper's
        undirected networks (Assumption 2) it is symmetric; a directed adjacency
        (row i lists whom vehicle i hears) gives the in-degree Laplacian.

    Returns
    -------
    ndarray, shape (..., n, n)
        L with L 1 = 0.

    Examples
    --------
    A path of three vehicles, 1 - 2 - 3:

    >>> laplacian([[0, 1, 0], [1, 0, 1], [0, 1, 0]])
    array([[ 1., -1.,  0.],
           [-1.,  2., -1.],
           [ 0., -1.,  1.]])
    """
    a = np.asarray(adjacency, dtype=float).copy()
    n = a.shape[-1]
    idx = np.arange(n)
    a[..., idx, idx] = 0.0
    lap = 0.0 - a  # not -a, which prints the zeros of missing links as -0.
    lap[..., idx, idx] = a.sum(axis=-1)
    return lap


def projected_laplacian(lap: ArrayLike, q: ArrayLike | None = None) -> NDArray[np.float64]:
    """Lbar = Q L Q^T, shape (..., n-1, n-1), the reduced Laplacian of (17).

    Its spectrum is that of L without the zero eigenvalue of the vector 1.
    """
    lap = np.asarray(lap, dtype=float)
    if q is None:
        q = q_matrix(lap.shape[-1])
    q = np.asarray(q, dtype=float)
    return q @ lap @ q.T


def switch_indices(adjacency_history: ArrayLike) -> NDArray[np.int64]:
    """The samples of a history whose graph differs from the one before, with 0 first.

    Two samples are one graph when their off-diagonal weights are equal (the diagonal is
    ignored, as :func:`laplacian` ignores it; a NaN weight differs from itself), so the
    Laplacians of the samples between two switches are equal, entry for entry. Compared on
    the weights as given (bool or float), without forming a float copy of the history.

    Parameters
    ----------
    adjacency_history : array_like, shape (K, n, n)
        Adjacency at each sample, K >= 1.

    Returns
    -------
    ndarray of int, shape (S,)
        Indices 0 = j_0 < j_1 < ... of the first sample of each run of equal graphs.

    Examples
    --------
    >>> silent, linked = np.zeros((2, 2), dtype=bool), np.ones((2, 2), dtype=bool)
    >>> loops = np.eye(2, dtype=bool)  # silent with a diagonal: the same graph
    >>> switch_indices([silent, loops, linked, linked, silent]).tolist()
    [0, 2, 4]
    """
    adj = np.asarray(adjacency_history)
    n = adj.shape[-1]
    off = ~np.eye(n, dtype=bool)
    differs = np.any((adj[1:] != adj[:-1]) & off, axis=(1, 2))
    return np.r_[0, 1 + np.flatnonzero(differs)].astype(np.int64)
