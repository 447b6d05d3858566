"""The broad phase of the clearance conditions (issue 31, item 4).

:func:`fleetsync.planner.pairs.near_pairs` finds, per piece of the shared pair grid, the
pairs whose control-point boxes lie closer than a distance, with a k-d tree instead of all
n (n - 1) / 2 pairs; ``pair_table(..., within=d)`` expands only those. The planner may leave
a pair piece without rows only because it cannot come within E in the round, so every piece
the broad phase leaves out must be at least ``within`` apart on its curves: checked here
against dense samples of the curves, an independent truth.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.geometry import bernstein as bz
from fleetsync.planner.pairs import near_pairs, pair_table

DEGREE = 5


def _fleet(seed: int, n: int, spread: float) -> tuple[np.ndarray, np.ndarray]:
    """n random degree-5 curves in a box of side ``spread`` m, and their durations (s)."""
    rng = np.random.default_rng(seed)
    starts = rng.uniform(-spread, spread, (n, 1, 3))
    points = starts + np.cumsum(rng.normal(0.0, 1.5, (n, DEGREE + 1, 3)), axis=1)
    durations = rng.uniform(5.0, 10.0, n)
    return points, durations


def _brute_near(restricted: np.ndarray, within: float) -> set[tuple[int, int, int]]:
    lo, hi = restricted.min(axis=2), restricted.max(axis=2)
    out = set()
    for k in range(restricted.shape[0]):
        for i in range(restricted.shape[1]):
            for j in range(i + 1, restricted.shape[1]):
                gap = np.maximum(0.0, np.maximum(lo[k, j] - hi[k, i], lo[k, i] - hi[k, j]))
                if float(gap @ gap) < within**2:
                    out.add((k, i, j))
    return out


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(2, 24),
    spread=st.floats(1.0, 40.0),
    within=st.floats(0.1, 8.0),
)
def test_the_broad_phase_finds_exactly_the_pieces_whose_boxes_come_near(seed, n, spread, within):
    rng = np.random.default_rng(seed)
    restricted = rng.uniform(-spread, spread, (3, n, 1, 3)) + rng.normal(0.0, 1.0, (3, n, 4, 3))
    k, i, j = near_pairs(restricted, within)
    assert set(zip(k.tolist(), i.tolist(), j.tolist(), strict=True)) == _brute_near(
        restricted, within
    )
    assert np.all(i < j)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 16), within=st.floats(0.5, 6.0))
def test_a_piece_the_broad_phase_leaves_out_is_at_least_within_apart(seed, n, within):
    points, durations = _fleet(seed, n, 12.0)
    grid = np.linspace(0.0, 1.0, 5)
    full = pair_table(n, grid, {}, points, durations)
    near = pair_table(n, grid, {}, points, durations, within=within)
    key = lambda t, e: (int(t.i[e]), int(t.j[e]), float(t.u0[e]), float(t.u1[e]))  # noqa: E731
    kept = {key(near, e): near.coeffs[e] for e in range(near.i.size)}
    taus = np.linspace(0.0, 1.0, 257)
    basis = bz.evaluate(np.eye(2 * DEGREE + 1), taus)
    for e in range(full.i.size):
        k = key(full, e)
        if k in kept:  # the same coefficients where the piece is kept
            np.testing.assert_allclose(kept[k], full.coeffs[e], rtol=1e-13, atol=0.0)
            continue
        # the squared distance on the piece, sampled densely (the coefficients are exact)
        assert float(np.min(basis @ full.coeffs[e])) >= within**2 * (1.0 - 1e-9), k
    assert len(kept) <= full.i.size


def test_every_piece_that_comes_within_reach_is_kept_and_a_spread_fleet_keeps_few():
    """A piece whose curves come closer than ``within`` (dense samples of its exact
    coefficients) must keep its entry, in a spread fleet (40 vehicles over 800 m) and a
    crowded one (over 10 m); the spread one expands a small share of the pieces."""
    taus = np.linspace(0.0, 1.0, 257)
    basis = bz.evaluate(np.eye(2 * DEGREE + 1), taus)
    grid = np.linspace(0.0, 1.0, 3)
    for spread, within in ((400.0, 3.0), (5.0, 3.0)):
        points, durations = _fleet(1, 40, spread)
        full = pair_table(40, grid, {}, points, durations)
        near = pair_table(40, grid, {}, points, durations, within=within)
        kept = set(zip(near.i.tolist(), near.j.tolist(), near.u0.tolist(), strict=True))
        closest = np.min(full.coeffs @ basis.T, axis=1)  # squared distance per piece
        for e in np.flatnonzero(closest < within**2):
            assert (int(full.i[e]), int(full.j[e]), float(full.u0[e])) in kept
        if spread > 100.0:
            assert near.i.size < 0.1 * full.i.size
