"""The reachable-set bound of the coordination dynamics against an independent truth.

The truth: exact transition matrices (scipy.linalg.expm of the augmented matrix [[A h, B h],
[0, 0]] per fine cell, on a grid of its own) and, for each direction and final time t*, the
admissible piecewise-constant input that maximises c^T x(t*) (per cell alpha = r g / ||g||
for ||alpha|| <= r, alpha_bar sign(g) for |alpha_i| <= alpha_bar_i, g the cell's effect on
c^T x(t*)): a value some admissible input reaches, so a lower bound of the true sup. The bound
must exceed it everywhere, including past the end of its own grid (its steady closure), and
stay within a small factor of it.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fleetsync.coordination.graphs import laplacian, q_matrix
from fleetsync.verify.certificate import LaplacianSchedule
from fleetsync.verify.timing import (
    PiecewiseBound,
    ReachOptions,
    TimingBound,
    reachable_timing,
    timing_directions,
)


def _a_matrix(lap: np.ndarray, a: float, b: float) -> np.ndarray:
    n = lap.shape[0]
    q = q_matrix(n)
    out = np.zeros((2 * n - 1, 2 * n - 1))
    out[: n - 1, n - 1 :] = q
    out[n - 1 :, : n - 1] = -a * lap @ q.T
    out[n - 1 :, n - 1 :] = -b * np.eye(n)
    return out


def _laplacian_at(schedule: LaplacianSchedule, t: float) -> np.ndarray:
    if schedule.closure == "periodic":
        t = t % schedule.period
    elif t >= schedule.period:
        return schedule.laplacians[-1]
    s = int(np.searchsorted(schedule.switch_times, t, side="right")) - 1
    return schedule.laplacians[min(max(s, 0), schedule.num_intervals - 1)]


def _cells(schedule: LaplacianSchedule, t_end: float, h: float) -> list[tuple[float, float]]:
    edges = set(schedule.switch_times.tolist())
    if schedule.closure == "periodic":
        k = 1
        while k * schedule.period < t_end:
            edges |= set((schedule.switch_times + k * schedule.period).tolist())
            k += 1
    pts = sorted({0.0, t_end} | {e for e in edges if 0.0 < e < t_end})
    out = []
    for lo, hi in itertools.pairwise(pts):
        c = max(1, math.ceil((hi - lo) / h))
        out += [(lo + i * (hi - lo) / c, (hi - lo) / c) for i in range(c)]
    return out


def true_values(schedule, a, b, e0, gd0, dirs, t_star, ball, box, h=0.01):
    """(c^T Phi(t*, 0) x0, the largest input part reached) for each row c of ``dirs``."""
    n = schedule.n
    m = 2 * n - 1
    x0 = np.concatenate([q_matrix(n) @ e0, gd0 - 1.0])
    b_mat = np.zeros((m, n))
    b_mat[n - 1 :] = -np.eye(n)
    rows = dirs.copy()
    reached = np.zeros(dirs.shape[0])
    cache: dict = {}
    for lo, w in reversed(_cells(schedule, t_star, h)):
        lap = _laplacian_at(schedule, lo + 0.5 * w)
        key = (lap.tobytes(), w)
        if key not in cache:
            big = np.zeros((m + n, m + n))
            big[:m, :m] = _a_matrix(lap, a, b) * w
            big[:m, m:] = b_mat * w
            e = sla.expm(big)
            cache[key] = (e[:m, :m], e[:m, m:])
        step, gain = cache[key]
        g = rows @ gain  # the effect on c^T x(t*) of a constant alpha on this cell
        if np.isfinite(ball):
            reached += ball * np.linalg.norm(g, axis=1)
        else:
            reached += np.abs(g) @ box
        rows = rows @ step
    return rows @ x0, reached


def _truth(schedule, a, b, e0, gd0, ball, box, times):
    """Largest pair gap, gamma_dot - 1, 1 - gamma_dot reached at the given times."""
    n = schedule.n
    m = 2 * n - 1
    pair_dirs, _ = timing_directions(n)
    zdir = np.zeros((n, m))
    zdir[:, n - 1 :] = np.eye(n)
    dirs = np.vstack([pair_dirs, zdir])
    p = pair_dirs.shape[0]
    gap, up, down = np.zeros(p), np.full(n, -np.inf), np.full(n, -np.inf)
    for t in times:
        lin, inp = true_values(schedule, a, b, e0, gd0, dirs, float(t), ball, box)
        gap = np.maximum(gap, np.abs(lin[:p]) + inp[:p])
        up = np.maximum(up, lin[p:] + inp[p:])
        down = np.maximum(down, -lin[p:] + inp[p:])
    return gap, up, down


def _random_schedule(rng, n, intervals, closure):
    adj = []
    for _ in range(intervals):
        x = np.triu((rng.random((n, n)) < 0.6).astype(float), 1)
        adj.append(x + x.T)
    if closure == "terminal":
        adj[-1] = np.ones((n, n)) - np.eye(n)  # a connected tail: the bound exists
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.3, 1.5, intervals))])
    return LaplacianSchedule(times, laplacian(np.array(adj)), closure)


def _check(bound: TimingBound, gap, up, down, pairs, factor):
    got = bound.pair_gap_s[pairs[:, 0], pairs[:, 1]]
    assert np.all(got >= gap * (1 - 1e-9) - 1e-12), (got, gap)
    assert np.all(bound.gamma_dot_max - 1.0 >= up * (1 - 1e-9) - 1e-12)
    assert np.all(1.0 - bound.gamma_dot_min >= down * (1 - 1e-9) - 1e-12)
    assert got.max() <= factor * gap.max()
    assert (bound.gamma_dot_max - 1.0).max() <= factor * up.max()


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(2, 8),
    intervals=st.integers(1, 4),
    closure=st.sampled_from(["terminal", "periodic"]),
    ball_input=st.booleans(),
)
def test_bound_holds_and_is_tight_on_random_schedules(seed, n, intervals, closure, ball_input):
    rng = np.random.default_rng(seed)
    schedule = _random_schedule(rng, n, intervals, closure)
    a, b = float(rng.uniform(0.5, 3.0)), float(rng.uniform(1.0, 4.0))
    e0 = rng.normal(0.0, 0.3, n)
    gd0 = 1.0 + rng.normal(0.0, 0.05, n)
    ball = float(rng.uniform(0.05, 0.3)) if ball_input else math.inf
    box = np.full(n, math.inf) if ball_input else rng.uniform(0.02, 0.2, n)
    bound = reachable_timing(schedule, a, b, e0, gd0, alpha_ball=ball, alpha_box=box)
    if not bound.valid:
        # only a periodic schedule whose network never connects everyone may have no bound
        assert closure == "periodic"
        return
    # past the end of the grid too: the steady closure must hold there
    times = np.linspace(0.0, bound.horizon_s + 3.0, 50)
    gap, up, down = _truth(schedule, a, b, e0, gd0, ball, box, times)
    _, pairs = timing_directions(n)
    _check(bound, gap, up, down, pairs, factor=1.5)


def test_input_term_bounds_a_coordinated_start():
    """x(0) = 0: every gap comes from the following input alone (dropping it gives 0)."""
    n = 4
    adj = np.ones((n, n)) - np.eye(n)
    adj[0, 1] = adj[1, 0] = 0.0
    schedule = LaplacianSchedule.from_adjacency([0.0, 2.0], adj[None], closure="terminal")
    bound = reachable_timing(schedule, 1.5, 3.6, np.zeros(n), np.ones(n), alpha_ball=0.1)
    gap, up, down = _truth(schedule, 1.5, 3.6, np.zeros(n), np.ones(n), 0.1,
                           np.full(n, np.inf), np.linspace(0.0, 8.0, 40))  # fmt: skip
    assert gap.max() > 1e-3
    _, pairs = timing_directions(n)
    _check(bound, gap, up, down, pairs, factor=1.25)


def test_an_exact_start_with_no_input_is_bounded_where_a_coordinate_stays_zero():
    """Ideal following (no input) from an exact state with gamma_dot(0) = 1: the fleet's mean
    speed stays exactly 1, a coordinate of the box is 0, and the steady closure must still
    prove its contraction (theta, a ratio over that coordinate, was 1 by rounding)."""
    n = 4
    adj = np.ones((n, n)) - np.eye(n)
    schedule = LaplacianSchedule.from_adjacency([0.0, 2.0], adj[None], closure="terminal")
    e0 = np.array([0.004, 0.0, 0.0, 0.0])
    bound = reachable_timing(schedule, 1.5, 3.6, e0, np.ones(n), alpha_ball=0.0)
    assert bound.valid, bound.reason
    assert bound.theta < 0.1
    gap, up, down = _truth(schedule, 1.5, 3.6, e0, np.ones(n), 0.0, np.full(n, np.inf),
                           np.linspace(0.0, 8.0, 81))  # fmt: skip
    _, pairs = timing_directions(n)
    _check(bound, gap, up, down, pairs, factor=1.25)


def test_sup_between_coarse_samples_is_enclosed():
    """Cells of 0.3 s on an underdamped network: the peaks fall between the samples."""
    n = 3
    adj = np.ones((n, n)) - np.eye(n)
    schedule = LaplacianSchedule.from_adjacency([0.0, 1.0], adj[None], closure="terminal")
    a, b = 4.0, 0.8
    e0 = np.array([0.0, 0.0, 0.0])
    gd0 = np.array([1.3, 0.8, 1.0])  # gaps start at 0 and peak inside the first cell
    bound = reachable_timing(
        schedule, a, b, e0, gd0, alpha_ball=0.0, options=ReachOptions(cell_s=0.3)
    )
    gap, up, down = _truth(schedule, a, b, e0, gd0, 0.0, np.full(n, np.inf),
                           np.linspace(0.0, 10.0, 801))  # fmt: skip
    _, pairs = timing_directions(n)
    _check(bound, gap, up, down, pairs, factor=3.0)


def test_gamma_ddot_bound_holds():
    """sup |gamma_ddot_i| >= |(A^T e_z,i)^T x(t)| + |alpha_i(t)| reached (alpha at t is free)."""
    rng = np.random.default_rng(3)
    n = 5
    schedule = _random_schedule(rng, n, 3, "terminal")
    a, b, ball = 2.0, 3.0, 0.15
    e0, gd0 = rng.normal(0.0, 0.2, n), np.ones(n)
    bound = reachable_timing(schedule, a, b, e0, gd0, alpha_ball=ball)
    m = 2 * n - 1
    best = np.zeros(n)
    for t in np.linspace(0.05, schedule.period + 4.0, 40):
        rows = np.zeros((n, m))
        rows[:, n - 1 :] = np.eye(n)
        acc = rows @ _a_matrix(_laplacian_at(schedule, float(t)), a, b)
        lin, inp = true_values(schedule, a, b, e0, gd0, acc, float(t), ball, np.full(n, np.inf))
        best = np.maximum(best, np.abs(lin) + inp + ball)
    assert np.all(bound.gamma_ddot_max >= best)
    # the gaps of a vehicle's links peak at different times: the sum of their sups is loose
    assert bound.gamma_ddot_max.max() <= 2.0 * best.max()


def test_initial_box_covers_every_initial_state_in_it():
    rng = np.random.default_rng(5)
    n = 4
    schedule = _random_schedule(rng, n, 2, "terminal")
    e0, gd0 = rng.normal(0.0, 0.1, n), np.ones(n)
    radii = (np.full(n, 0.05), np.full(n, 0.02))
    bound = reachable_timing(schedule, 1.5, 3.0, e0, gd0, initial_box=radii)
    _, pairs = timing_directions(n)
    for corner in range(6):
        sign = np.random.default_rng(corner).choice([-1.0, 1.0], size=(2, n))
        e, g = e0 + sign[0] * radii[0], gd0 + sign[1] * radii[1]
        gap, up, _down = _truth(schedule, 1.5, 3.0, e, g, 0.0, np.full(n, np.inf),
                               np.linspace(0.0, 8.0, 60))  # fmt: skip
        got = bound.pair_gap_s[pairs[:, 0], pairs[:, 1]]
        assert np.all(got >= gap - 1e-12)
        assert np.all(bound.gamma_dot_max - 1.0 >= up - 1e-12)


def test_no_bound_when_the_tail_never_connects():
    n = 3
    adj = np.zeros((1, n, n))
    adj[0, 0, 1] = adj[0, 1, 0] = 1.0  # vehicle 2 never hears anyone
    schedule = LaplacianSchedule.from_adjacency([0.0, 1.0], adj, closure="terminal")
    bound = reachable_timing(schedule, 1.5, 3.0, np.zeros(n), np.ones(n), alpha_ball=0.1)
    assert not bound.valid and bound.reason
    assert np.all(np.isnan(bound.pair_gap_s))


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**16),
    n=st.integers(2, 5),
    cells=st.lists(st.integers(1, 30), min_size=2, max_size=4),
    envelope=st.booleans(),
)
def test_splitting_an_interval_at_a_cell_edge_changes_no_bound(seed, n, cells, envelope):
    """One Laplacian held over a run of cells, given as one interval or as several: the same
    system, the same bound. The one interval is summed once for every grid point (the shared
    pass of a run of one cell type), the split one cell by cell for each grid point (the
    continuation), so a window that the shared pass sums wrongly, or resumes from the wrong
    rows, fails here. A second, different interval before the run makes both paths meet."""
    rng = np.random.default_rng(seed)
    h = 0.025
    first = rng.random((n, n)) < 0.6
    adj_first = np.triu(first, 1) + np.triu(first, 1).T
    adj_held = np.ones((n, n)) - np.eye(n)
    lead = int(rng.integers(1, 12))
    split = np.concatenate([[0.0], np.cumsum([lead, *cells]) * h])
    merged = np.array([0.0, lead * h, split[-1]])
    adjacency = np.array([adj_first, *[adj_held] * len(cells)], dtype=float)
    options = ReachOptions(cell_s=h, window_s=(int(rng.integers(60, 120)) + 0.5) * h,
                           resolve=True)  # fmt: skip
    kwargs = {"alpha_ball": float(rng.uniform(0, 0.05)), "alpha_box": rng.uniform(0, 0.05, n),
              "options": options}  # fmt: skip
    if envelope:
        # its steps inside cells: a step on a cell edge is, by rounding, on one side of the
        # edge in one schedule and on the other in the other (both sound, not the same)
        inner = rng.choice(np.arange(1, lead + sum(cells) + 20), 6, replace=False)
        edges = np.concatenate([[0.0], (np.sort(inner) + 0.5) * h])
        kwargs["input_envelope"] = PiecewiseBound(edges, rng.uniform(0, 0.02, (6, n)),
                                                  rng.uniform(0, 0.01, n))  # fmt: skip
    start = (rng.normal(0, 0.05, n), 1.0 + rng.normal(0, 0.02, n))
    one = reachable_timing(LaplacianSchedule.from_adjacency(merged, adjacency[:2], "terminal"),
                           1.5, 3.6, *start, **kwargs)  # fmt: skip
    many = reachable_timing(LaplacianSchedule.from_adjacency(split, adjacency, "terminal"),
                            1.5, 3.6, *start, **kwargs)  # fmt: skip
    assert one.valid and many.valid
    for name in ("pair_gap_s", "gamma_dot_max", "gamma_dot_min", "gamma_ddot_max"):
        np.testing.assert_allclose(getattr(many, name), getattr(one, name), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(many.deviation_cells.bounds, one.deviation_cells.bounds,
                               rtol=1e-9, atol=1e-15)  # fmt: skip


def test_same_inputs_same_numbers():
    rng = np.random.default_rng(11)
    schedule = _random_schedule(rng, 4, 3, "periodic")
    args = (schedule, 1.5, 3.0, rng.normal(0, 0.2, 4), np.ones(4))
    one = reachable_timing(*args, alpha_ball=0.1)
    two = reachable_timing(*args, alpha_ball=0.1)
    assert np.array_equal(one.pair_gap_s, two.pair_gap_s)
    assert np.array_equal(one.gamma_ddot_max, two.gamma_ddot_max)


@pytest.mark.parametrize("bad", [{"alpha_ball": -1.0}, {"options": ReachOptions(cell_s=0.0)}])
def test_rejects_bad_arguments(bad):
    schedule = LaplacianSchedule.from_adjacency([0.0, 1.0], (np.ones((2, 2)) - np.eye(2))[None])
    with pytest.raises(ValueError):
        reachable_timing(schedule, 1.0, 1.0, np.zeros(2), np.ones(2), **bad)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(3, 6),
    weight=st.floats(0.3, 2.0),
    ball=st.booleans(),
    resolve=st.booleans(),
)
def test_a_symmetric_fleet_sums_one_direction_per_kind_with_the_same_bounds(
    seed, n, weight, ball, resolve
):
    # all-to-all links of one weight commute with every permutation of the vehicles, so the
    # input support of every pair (and z pair, z, deviation) is one number; the shortcut that
    # sums one representative of each must give every bound the full sums give, on starts
    # that are not symmetric at all
    import fleetsync.verify.timing as timing

    rng = np.random.default_rng(seed)
    link = weight * (np.ones((n, n)) - np.eye(n))
    sched = LaplacianSchedule.from_adjacency([0.0, 2.0, 5.0], [link, link], "terminal")
    g0, gd0 = rng.uniform(-0.05, 0.05, n), 1.0 + rng.uniform(-0.02, 0.02, n)
    inputs = {"alpha_ball": 0.03} if ball else {"alpha_box": np.full(n, 0.02)}
    options = ReachOptions(cell_s=0.05, resolve=resolve)
    real = timing._symmetric_representatives
    taken = []
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(timing, "_symmetric_representatives",
                      lambda *a: taken.append(real(*a)) or taken[-1])  # fmt: skip
        fast = reachable_timing(sched, 1.5, 3.6, g0, gd0, options=options, **inputs)
        patch.setattr(timing, "_symmetric_representatives", lambda *a: None)
        full = reachable_timing(sched, 1.5, 3.6, g0, gd0, options=options, **inputs)
    assert len(taken) == 1 and taken[0] is not None  # the shortcut was taken
    assert fast.valid and full.valid
    for name in ("pair_gap_s", "gamma_dot_max", "gamma_dot_min", "gamma_ddot_max"):
        np.testing.assert_allclose(getattr(fast, name), getattr(full, name), rtol=1e-12,
                                   atol=1e-15, err_msg=name)  # fmt: skip
    if resolve:
        np.testing.assert_allclose(fast.deviation_cells.bounds, full.deviation_cells.bounds,
                                   rtol=1e-12, atol=1e-15)  # fmt: skip


def test_only_a_fleet_that_every_permutation_maps_to_itself_shares_its_supports():
    import fleetsync.verify.timing as timing

    n = 4
    link = np.ones((n, n)) - np.eye(n)
    uneven = link.copy()
    uneven[0, 1] = uneven[1, 0] = 2.0
    sizes = (6, n, 2 * n - 1, 0)
    for adj, box, extra, shared in [
        (link, np.full(n, np.inf), None, True),
        (link, np.full(n, 0.1), None, True),
        (uneven, np.full(n, np.inf), None, False),  # one pair's link is heavier
        (link, np.array([0.1, 0.1, 0.2, 0.1]), None, False),  # one vehicle's input is larger
        (link, np.full(n, np.inf), np.ones((5, n)), False),  # a second input, per vehicle
    ]:
        sched = LaplacianSchedule.from_adjacency([0.0, 1.0], [adj], "terminal")
        grid = timing._grid(sched, 1.5, 3.6, 0.25, 1.0)
        rep = timing._symmetric_representatives(grid, box, extra, sizes)
        assert (rep is not None) == shared
        if shared:
            assert rep.tolist()[:12] == [0] * 6 + [6] * 6 and set(rep[12:16]) == {12}
