"""The reachable set over the flown range network (verify/flown_timing.py) against flights.

The independent truth is law (20) integrated over the network the fleet actually makes: a
link (i, j) is present exactly when the flown positions p_i(gamma_i) + e_i and p_j(gamma_j) +
e_j are within R, with tracking errors ||e_i|| <= rho and following inputs ||alpha|| <= g
rho of their own choosing. Every flown pair gap, gamma_dot and gamma_ddot must stay within
what the certificate proves at that time.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import minimum_spanning_tree

from fleetsync.geometry.trajectory import Trajectory
from fleetsync.verify.certificate import LaplacianSchedule
from fleetsync.verify.flown_timing import (
    RangePaths,
    flown_links,
    reachable_flown_timing,
    speed_bound,
)
from fleetsync.verify.timing import PiecewiseBound, ReachOptions, reachable_timing

A_GAIN, B_GAIN, DT = 1.0, 2.0, 0.02


def _lines(start, goal, tstar, t):
    """A straight line at constant speed over [0, t*], held at the goal: p(t), (..., 3)."""
    frac = np.clip(np.asarray(t, dtype=float) / tstar, 0.0, 1.0)[..., None]
    return start + frac * (goal - start)


def _paths(starts, goals, tstar, range_m, rho):
    """RangePaths of straight lines: exact positions, and travel v_i min(tau, t*_i)."""
    n = starts.shape[0]
    speed = np.linalg.norm(goals - starts, axis=1) / tstar

    def position(tau):
        tau = np.asarray(tau, dtype=float)
        return np.stack([_lines(starts[i], goals[i], tstar[i], tau[..., i]) for i in range(n)],
                        axis=-2)  # fmt: skip

    def travel(tau):
        return speed * np.clip(np.asarray(tau, dtype=float), 0.0, tstar)

    return RangePaths(position, travel, tstar, range_m, rho, np.zeros(n))


def _planned_schedule(starts, goals, tstar, range_m):
    """The planned network at gamma = t, sampled every DT until past t*."""
    n = starts.shape[0]
    times = np.arange(0.0, tstar.max() + 1.5 * DT, DT)
    pos = np.stack([_lines(starts[i], goals[i], tstar[i], times) for i in range(n)], axis=1)
    adj = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1) <= range_m
    adj &= ~np.eye(n, dtype=bool)[None]
    return LaplacianSchedule.from_samples(times, adj.astype(float), closure="terminal")


def _fleet(seed: int, n: int, rho: float):
    """Random crossing lines and a range that cuts some planned link while they fly."""
    rng = np.random.default_rng(seed)
    starts = rng.uniform(-6, 6, (n, 3)) * [1, 1, 0.2]
    goals = rng.uniform(-6, 6, (n, 3)) * [1, 1, 0.2]
    tstar = np.full(n, float(rng.uniform(3.0, 5.0)))
    times = np.arange(0.0, tstar.max() + 1.5 * DT, DT)
    pos = np.stack([_lines(starts[i], goals[i], tstar[i], times) for i in range(n)], axis=1)
    dist = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
    iu = np.triu_indices(n, 1)
    # a range inside the span of the planned pair distances, so links change in flight, and
    # past the goals' longest spanning-tree edge, so the fleet at its goals is connected
    spans = dist[:, iu[0], iu[1]]
    tree = minimum_spanning_tree(dist[-1]).toarray()
    range_m = max(float(np.quantile(spans, rng.uniform(0.55, 0.8))), float(tree.max()) + 0.5)
    return _paths(starts, goals, tstar, range_m, rho), (starts, goals, tstar), rng


def _fly(shape, range_m, gamma0, gd0, rho, ball, rng, t_end, dt=2e-4):
    """Law (20) over the flown network; returns times, gamma, gamma_dot, gamma_ddot."""
    starts, goals, tstar = shape
    n = gamma0.size
    phase = rng.uniform(0, 2 * np.pi, (n, 3))
    freq = rng.uniform(0.5, 3.0, (n, 3))
    a_dir = rng.normal(size=n)
    a_dir /= np.linalg.norm(a_dir)
    a_freq = rng.uniform(0.3, 2.0)
    g, gd = gamma0.astype(float).copy(), gd0.astype(float).copy()
    out_t, out_g, out_gd, out_gdd = [], [], [], []
    steps = round(t_end / dt)
    for k in range(steps + 1):
        t = k * dt
        e = np.sin(freq * t + phase)  # a tracking error of norm up to rho
        e *= rho / max(float(np.linalg.norm(e, axis=1).max()), 1.0)
        p = np.stack([_lines(starts[i], goals[i], tstar[i], g[i]) for i in range(n)]) + e
        adj = np.linalg.norm(p[:, None] - p[None], axis=-1) <= range_m
        np.fill_diagonal(adj, False)
        lap = np.diag(adj.sum(axis=1)) - adj
        alpha = ball * np.sign(np.sin(a_freq * t)) * a_dir
        gdd = -B_GAIN * (gd - 1.0) - A_GAIN * lap @ g - alpha
        out_t.append(t)
        out_g.append(g.copy())
        out_gd.append(gd.copy())
        out_gdd.append(gdd)
        gd = gd + dt * gdd  # semi-implicit Euler: gamma uses the new gamma_dot
        g = g + dt * gd
    return np.array(out_t), np.array(out_g), np.array(out_gd), np.array(out_gdd)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), n=st.integers(3, 4), rho=st.sampled_from([0.0, 0.05]))
def test_every_flight_over_the_flown_network_stays_within_the_certified_timing(
    seed: int, n: int, rho: float
) -> None:
    paths, shape, rng = _fleet(seed, n, rho)
    gamma0 = rng.uniform(-0.08, 0.08, n)
    gd0 = 1.0 + rng.uniform(-0.02, 0.02, n)
    ball = 0.3 * rho
    cert = reachable_flown_timing(paths, A_GAIN, B_GAIN, gamma0, gd0, alpha_ball=ball)
    assume(cert.bound.valid)  # a refusal says why (tested below); most of these certify
    cells = cert.bound.pair_gap_cells
    assert cells is not None
    t, g, gd, gdd = _fly(shape, paths.range_m, gamma0, gd0, rho, ball, rng,
                         t_end=float(paths.durations_s.max()) + 6.0)  # fmt: skip
    iu, ju = np.triu_indices(n, 1)
    flown_gap = np.abs(g[:, iu] - g[:, ju])
    bound = cells.max_over(t, t)
    # integration error of the Euler flight: O(dt) on gaps of O(0.1 s)
    assert np.all(flown_gap <= bound + 2e-4), (flown_gap - bound).max()
    assert np.all(gd <= cert.bound.gamma_dot_max + 2e-4)
    assert np.all(gd >= cert.bound.gamma_dot_min - 2e-4)
    assert np.all(np.abs(gdd) <= cert.bound.gamma_ddot_max + 1e-2)


def _two_lanes():
    """Two vehicles flying apart at 0.625 m/s each (d = 4 + 1.25 t), the third within 4.5 m
    of both at the end, so that the fleet stays connected."""
    starts = np.array([[0.0, 0.0, 0.0], [0.0, 4.0, 0.0], [0.0, 2.0, 0.0]])
    goals = np.array([[0.0, -2.5, 0.0], [0.0, 6.5, 0.0], [0.0, 2.0, 0.0]])
    return starts, goals, np.full(3, 4.0)


def test_a_link_that_breaks_early_in_flight_is_covered_and_the_planned_network_alone_is_not():
    """Vehicles 1 and 2 start 0.4 and 0.2 s ahead, so the 1-2 link they fly breaks at
    about 0.3 s, not the planned 0.6 s (R = 4.75 m): the flight's gaps exceed the planned
    network's reachable set, and stay inside the one over the flown network."""
    starts, goals, tstar = _two_lanes()
    gamma0 = np.array([0.4, 0.2, -0.6])
    gd0 = np.ones(3)
    planned = reachable_timing(_planned_schedule(starts, goals, tstar, 4.75), A_GAIN, B_GAIN,
                               gamma0, gd0, options=ReachOptions(resolve=True))  # fmt: skip
    flown = reachable_flown_timing(_paths(starts, goals, tstar, 4.75, 0.0), A_GAIN, B_GAIN,
                                   gamma0, gd0, alpha_ball=0.0)  # fmt: skip
    assert flown.bound.valid, flown.bound.reason
    rng = np.random.default_rng(0)
    t, g, _, _ = _fly((starts, goals, tstar), 4.75, gamma0, gd0, 0.0, 0.0, rng, t_end=8.0)
    iu, ju = np.triu_indices(3, 1)
    flown_gap = np.abs(g[:, iu] - g[:, ju])
    assert planned.pair_gap_cells is not None and flown.bound.pair_gap_cells is not None
    over = flown_gap - planned.pair_gap_cells.max_over(t, t)
    assert over.max() > 1e-3  # the planned network's bound does not hold in flight
    assert np.all(flown_gap <= flown.bound.pair_gap_cells.max_over(t, t) + 2e-4)


def test_links_whose_distance_stays_at_the_range_with_large_errors_are_refused_saying_why():
    """Two vehicles side by side at exactly the range for the whole flight, with 0.5 s of
    timing error and rho = 0.05 m: the link may flip at any time, and the iteration runs
    away; the refusal names the links and what to change."""
    starts = np.array([[0.0, 0.0, 0.0], [0.0, 5.0, 0.0], [0.0, 2.5, 0.0]])
    goals = starts + np.array([6.0, 0.0, 0.0])
    paths = _paths(starts, goals, np.full(3, 3.0), 5.0, 0.05)
    out = reachable_flown_timing(paths, A_GAIN, B_GAIN, np.array([0.5, -0.5, 0.0]), np.ones(3),
                                 alpha_ball=0.5)  # fmt: skip
    assert not out.bound.valid
    assert "links that may change in flight" in out.bound.reason
    assert "range R" in out.bound.reason


def test_a_piecewise_bound_takes_the_larger_side_at_a_breakpoint():
    bound = PiecewiseBound(np.array([0.0, 1.0, 2.0]), np.array([[1.0], [3.0]]), np.array([2.0]))
    np.testing.assert_array_equal(bound.max_over([1.0, 0.2, 2.5], [1.0, 0.8, 3.0])[:, 0],
                                  [3.0, 1.0, 2.0])  # fmt: skip
    # the interior of (0, 2) meets both intervals; (0, 1) only the first
    np.testing.assert_array_equal(bound.min_over([0.0, 0.0, 1.5], [2.0, 1.0, 5.0])[:, 0],
                                  [1.0, 1.0, 2.0])  # fmt: skip
    with pytest.raises(ValueError):
        PiecewiseBound(np.array([0.0, 1.0]), np.zeros((2, 1)), np.zeros(1))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 100_000), pieces=st.integers(1, 3), dt=st.sampled_from([0.02, 0.1]))
def test_the_speed_bound_is_above_the_speed_anywhere_in_each_sample_interval(seed, pieces, dt):
    """The Lipschitz bound of a Bezier path's speed against the speed sampled 50 times finer
    (after t* the path is held: speed 0, which the bound must also allow)."""
    rng = np.random.default_rng(seed)
    breaks = np.concatenate([[0.0], np.cumsum(rng.uniform(0.3, 2.0, pieces))])
    points = rng.uniform(-5, 5, (pieces, 6, 3))
    points[1:, 0] = points[:-1, -1]  # continuous
    path = Trajectory(breaks, points)
    times = np.arange(0.0, path.duration + 2 * dt, dt)
    bound = speed_bound(path, times)
    fine = np.linspace(0.0, times[-1], 50 * times.size)
    speed = np.linalg.norm(path.evaluate(fine, 1), axis=1)
    k = np.minimum(np.searchsorted(times, fine, side="right") - 1, bound.size - 1)
    assert np.all(speed <= bound[k] * (1 + 1e-9) + 1e-9), (speed - bound[k]).max()
    assert np.all(bound[times[:-1] >= path.duration] == 0.0)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 100_000), rho=st.sampled_from([0.0, 0.1]))
def test_every_flight_within_the_hypothesis_makes_only_links_the_family_allows(seed, rho):
    """The classification law: take any timing within the hypothesis' windows (each vehicle's
    deviation from the fleet's mean within its bounds, the mean's drift within its centre and
    radius) and any tracking error within rho; every link that differs from the nominal
    schedule at the flown positions is one the family lists as possibly differing."""
    paths, shape, rng = _fleet(seed, 3, rho)
    n = 3
    schedule = _planned_schedule(*shape, paths.range_m)
    cells = np.arange(0.0, 8.0 + 1e-9, 0.1)
    centre = rng.uniform(-0.2, 0.2, (cells.size - 1, n))
    radius = rng.uniform(0.0, 0.1, (cells.size - 1, n))
    devs = PiecewiseBound(cells, np.hstack([centre + radius, radius - centre]),
                          np.full(2 * n, 0.3))  # fmt: skip
    tau0, m0, rate = 0.05, 0.02, 0.1

    def drift(t):
        return tau0 + m0 * -np.expm1(-B_GAIN * t) / B_GAIN, rate * t

    fam = flown_links(paths, schedule, devs, drift, rate)
    assert fam.differing is not None and fam.tail_differing is not None
    probe = np.sort(rng.uniform(0.0, fam.times[-1] + 2.0, 600))
    up, down = (devs.max_over(probe, probe)[:, :n], devs.max_over(probe, probe)[:, n:])
    # the windows' ends, where a link flips last, and points inside them
    frac = rng.choice([0.0, 1.0, 0.5], size=(probe.size, n))
    frac = np.where(rng.random((probe.size, n)) < 0.3, rng.uniform(0, 1, (probe.size, n)), frac)
    dev = -down + (up + down) * frac
    c, r = drift(probe)
    mean = c + r * rng.choice([-1.0, 1.0], size=probe.size)
    gamma = probe[:, None] + dev + mean[:, None]
    err = rng.normal(size=(probe.size, n, 3))
    err *= rho / np.linalg.norm(err, axis=-1, keepdims=True)
    flown = paths.position(gamma) + err
    linked = np.linalg.norm(flown[:, :, None] - flown[:, None], axis=-1) <= paths.range_m
    linked &= ~np.eye(n, dtype=bool)[None]
    seg = np.clip(np.searchsorted(schedule.switch_times, probe, side="right") - 1, 0,
                  schedule.num_intervals - 1)  # fmt: skip
    nominal = schedule.laplacians[seg] < 0.0
    k = np.searchsorted(fam.times, probe, side="right") - 1
    inside = k < fam.differing.shape[0]
    allowed = np.where(inside[:, None, None], fam.differing[np.minimum(k, fam.differing.shape[0] - 1)],
                       fam.tail_differing[None])  # fmt: skip
    assert not np.any((linked != nominal) & ~allowed)
