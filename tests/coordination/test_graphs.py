"""Q_n of Remark 2, Laplacians and Lbar = Q L Q^T."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.coordination.graphs import laplacian, projected_laplacian, q_matrix


@settings(max_examples=20, deadline=None)
@given(n=st.integers(2, 40))
def test_q_is_an_orthonormal_basis_of_the_complement_of_ones(n: int) -> None:
    q = q_matrix(n)
    assert q.shape == (n - 1, n)
    np.testing.assert_allclose(q @ np.ones(n), 0.0, atol=1e-12)
    np.testing.assert_allclose(q @ q.T, np.eye(n - 1), atol=1e-12)


def test_q2_is_the_papers() -> None:
    np.testing.assert_allclose(q_matrix(2), [[1 / np.sqrt(2), -1 / np.sqrt(2)]])


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 8), seed=st.integers(0, 2**32 - 1))
def test_lbar_has_the_spectrum_of_l_without_the_zero_of_ones(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    adj = np.triu(rng.uniform(0, 1, (n, n)) * (rng.random((n, n)) < 0.6), 1)
    lap = laplacian(adj + adj.T)
    np.testing.assert_allclose(lap @ np.ones(n), 0.0, atol=1e-12)
    full = np.sort(np.linalg.eigvalsh(lap))
    reduced = np.sort(np.linalg.eigvalsh(projected_laplacian(lap)))
    # L 1 = 0 and L is symmetric: removing one zero eigenvalue leaves the spectrum of Lbar
    np.testing.assert_allclose(reduced, full[1:], atol=1e-10)


def test_laplacian_ignores_the_diagonal_and_stacks() -> None:
    adj = np.array([[[5.0, 1.0], [1.0, -3.0]], [[0.0, 0.0], [0.0, 0.0]]])
    np.testing.assert_array_equal(laplacian(adj), [[[1, -1], [-1, 1]], [[0, 0], [0, 0]]])


def test_q_matrix_rejects_one_vehicle() -> None:
    with pytest.raises(ValueError, match="n >= 2"):
        q_matrix(1)
