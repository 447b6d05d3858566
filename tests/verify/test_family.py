"""The certificate over every flown range network (verify/family.py) against flown systems.

Two laws are checked against simulation: every flown link pattern stays within the family's
bound d(t) on ||L_F - L_N||, and every system in the family obeys the family's constants.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.coordination.graphs import laplacian, q_matrix
from fleetsync.verify.certificate import LaplacianSchedule
from fleetsync.verify.family import (
    RangeFamily,
    RangeFleet,
    certify_range_family,
    exposure,
    perturbed_constants,
    range_family,
    transition_bound,
)
from fleetsync.verify.recheck import dynamics_matrix
from fleetsync.verify.sdp_full import certify_full_state

A_GAIN, B_GAIN = 1.0, 2.0


def _line_positions(starts, goals, tstar, t):
    """Straight lines flown at constant speed over [0, t*_i], clamped: p_i(t), shape (K, n, 3)."""
    frac = np.clip(t[:, None] / tstar[None], 0.0, 1.0)[..., None]
    return starts[None] + frac * (goals - starts)[None]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 100_000), range_m=st.floats(2.0, 9.0))
def test_every_flown_link_pattern_is_within_the_family(seed: int, range_m: float) -> None:
    """Flown positions p_i(gamma_i) + e_i with |gamma_i - t| <= Delta_i, ||e_i|| <= rho."""
    rng = np.random.default_rng(seed)
    n, dt = 4, 0.02
    starts = rng.uniform(-4, 4, (n, 3))
    goals = rng.uniform(-4, 4, (n, 3))
    tstar = rng.uniform(1.0, 3.0, n)
    v_dmax = float((np.linalg.norm(goals - starts, axis=1) / tstar).max())
    times = np.arange(0.0, tstar.max() + 1.5 * dt, dt)  # a sample at or after max t*
    pos = _line_positions(starts, goals, tstar, times)
    adj = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1) <= range_m
    adj &= ~np.eye(n, dtype=bool)[None]
    schedule = LaplacianSchedule.from_samples(times, adj.astype(float), closure="terminal")
    rho, s_bound, drift, drift_rate = 0.05, 0.03, 0.01, 0.002
    offsets = np.zeros(n)
    fleet = RangeFleet(
        pos, times, tstar, range_m=range_m, v_dmax=v_dmax, rho_m=rho, offsets_s=offsets
    )
    fam = range_family(
        schedule, fleet, timing_bound_s=s_bound, drift_s=drift, drift_rate=drift_rate
    )
    # a flown realisation: smooth timing errors and tracking errors at their bounds' edges
    probe = np.sort(rng.uniform(0.0, fam.times[-1] + 1.0, 400))
    phase = rng.uniform(0, 2 * np.pi, n)
    delta = (s_bound + drift + drift_rate * probe)[:, None] * np.sin(7.0 * probe[:, None] + phase)
    gamma = probe[:, None] + delta
    flown = _line_positions(starts, goals, tstar, gamma.ravel()).reshape(probe.size, n, n, 3)
    flown = flown[:, np.arange(n), np.arange(n)]  # vehicle i at its own gamma_i
    err = rng.normal(size=(probe.size, n, 3))
    flown += rho * err / np.linalg.norm(err, axis=-1, keepdims=True)
    linked = np.linalg.norm(flown[:, :, None] - flown[:, None], axis=-1) <= range_m
    linked &= ~np.eye(n, dtype=bool)[None]
    lap_f = laplacian(linked.astype(float))
    seg = np.clip(np.searchsorted(schedule.switch_times, probe, side="right") - 1, 0, None)
    lap_n = schedule.laplacians[np.minimum(seg, schedule.num_intervals - 1)]
    k = np.searchsorted(fam.times, probe, side="right") - 1
    bound = np.where(k < fam.deviation.size, fam.deviation[np.minimum(k, fam.deviation.size - 1)],
                     fam.tail)  # fmt: skip
    gap = np.linalg.norm(lap_f - lap_n, ord=2, axis=(1, 2))
    assert np.all(gap <= bound + 1e-9), (gap - bound).max()
    # and the family's max ||L_F|| (what (21) of its row uses) bounds every flown Laplacian
    assert np.linalg.norm(lap_f, ord=2, axis=(1, 2)).max() <= fam.laplacian_norm + 1e-9


def _flown_transition(schedule, extra, t_end, switches, steps_per_unit=100):
    """Phi_F(t, 0) of x' = A(L_N + D) x on a fine grid holding every switch of L_N and D."""
    n = schedule.n
    q = q_matrix(n)
    grid = np.linspace(0.0, t_end, int(steps_per_unit * t_end) + 1)
    grid = np.unique(np.concatenate([grid, schedule.switch_times, switches]))
    phi = np.eye(2 * n - 1)
    norms = [1.0]
    for t0, t1 in itertools.pairwise(grid):
        mid = 0.5 * (t0 + t1)
        s = min(int(np.searchsorted(schedule.switch_times, mid, side="right") - 1),
                schedule.num_intervals - 1)  # fmt: skip
        lap = schedule.laplacians[s] + extra(mid)
        phi = sla.expm(dynamics_matrix(lap, A_GAIN, B_GAIN, q) * (t1 - t0)) @ phi
        norms.append(float(np.linalg.norm(phi, 2)))
    return grid, np.array(norms)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 100_000), share=st.floats(0.2, 0.9))
def test_every_system_in_the_family_obeys_its_constants(seed: int, share: float) -> None:
    """||Phi_F(t, 0)|| <= kappa1_F e^{-rate_F t} for links toggling anywhere in the family."""
    rng = np.random.default_rng(seed)
    n = 3
    adj = np.ones((n, n)) - np.eye(n)
    first = adj.copy()
    first[0, 1] = first[1, 0] = 0.0
    schedule = LaplacianSchedule.from_adjacency([0.0, 1.0, 2.5], np.stack([first, adj]),
                                                closure="terminal")  # fmt: skip
    cert = certify_full_state(schedule, A_GAIN, B_GAIN)
    assert cert.valid
    k_bound = transition_bound(schedule, A_GAIN, B_GAIN, cert)
    assert k_bound >= cert.kappa1 - 1e-9
    # one possible link (0, 1) (present in L_N only after t = 1) over a window sized so that
    # the small gain K a J_lambda is about ``share``
    width = share / (k_bound * A_GAIN * 2.0)
    dt = 2.5 / math.ceil(2.5 / min(0.01, width / 10))
    times = np.linspace(0.0, 2.5, round(2.5 / dt) + 1)
    start = rng.uniform(0.2, 2.5 - width)
    dev = np.where((times[:-1] >= start) & (times[:-1] < start + width), 2.0, 0.0)
    fam = RangeFamily(times, dev, 0.0, 0.0, 0.0, int((dev > 0).sum()), 0)
    constants = perturbed_constants(cert, k_bound, A_GAIN, fam)
    assert constants is not None
    rate, kappa1, _, gain = constants
    assert 0.0 < gain < 1.0
    edge = np.zeros((n, n))
    edge[0, 0] = edge[1, 1] = 1.0
    edge[0, 1] = edge[1, 0] = -1.0
    flips = np.sort(rng.uniform(start, start + width, 6))

    def extra(t: float) -> np.ndarray:
        if not start <= t < start + width or np.searchsorted(flips, t) % 2:
            return np.zeros((n, n))
        return edge if t < 1.0 else -edge  # add the link where L_N lacks it, cut it where not

    switches = np.concatenate([[start, start + width], flips])
    grid, norms = _flown_transition(schedule, extra, 5.0, switches)
    assert np.all(norms <= kappa1 * np.exp(-rate * grid) * (1 + 1e-6))


def test_exposure_is_the_discounted_integral_of_the_deviation() -> None:
    times = np.linspace(0.0, 2.0, 201)
    dev = np.zeros(200)
    dev[50:60] = 3.0  # 0.1 s at d = 3
    fam = RangeFamily(times, dev, 0.0, 0.0, 0.0, 10, 0)
    assert exposure(fam, 0.0) == pytest.approx(0.3)
    assert exposure(fam, 2.0) == pytest.approx(3.0 * (1 - math.exp(-0.2)) / 2.0)
    tail = RangeFamily(times, dev, 1.0, 0.0, 0.0, 10, 0)
    assert exposure(tail, 0.0) == math.inf and exposure(tail, 2.0) == pytest.approx(0.5)


def _two_vehicle_case(gap_m: float, range_m: float):
    times = np.arange(0.0, 2.0 + 1e-9, 0.02)
    starts = np.array([[0.0, 0.0, 1.0], [0.0, gap_m, 1.0]])
    goals = starts + np.array([2.0, 0.0, 0.0])
    tstar = np.array([2.0, 2.0])
    pos = _line_positions(starts, goals, tstar, times)
    adj = np.broadcast_to(
        np.array([[0.0, 1.0], [1.0, 0.0]]) * (gap_m <= range_m), (times.size, 2, 2)
    )
    schedule = LaplacianSchedule.from_samples(times, adj, closure="terminal")
    cert = certify_full_state(schedule, A_GAIN, B_GAIN)
    fleet = RangeFleet(
        pos, times, tstar, range_m=range_m, v_dmax=1.0, rho_m=0.05, offsets_s=np.zeros(2)
    )
    return certify_range_family(
        schedule, cert, A_GAIN, B_GAIN, fleet, g_alpha=0.5, x_tc0_norm=0.01, drift_s=0.0
    )


def test_links_far_from_the_range_leave_the_nominal_certificate_unchanged() -> None:
    fam = _two_vehicle_case(3.0, 5.0)
    assert fam.valid and fam.small_gain == 0.0 and fam.family is not None
    assert fam.family.possible_links == 0
    assert "every network the flown fleet can produce" in fam.covers


def test_links_at_the_range_are_not_covered_and_say_what_to_change() -> None:
    fam = _two_vehicle_case(3.0, 3.05)
    assert not fam.valid and fam.family is not None and fam.family.possible_links > 0
    assert "range R" in fam.reason and "small gain" in fam.reason


def test_transition_bound_holds_from_every_start_time() -> None:
    """K >= sup_{s <= t} ||Phi_N(t, s)|| e^{lambda (t - s)}, starts inside intervals included."""
    n = 3
    full = np.ones((n, n)) - np.eye(n)
    first, second = full.copy(), full.copy()
    first[0, 1] = first[1, 0] = 0.0
    second[1, 2] = second[2, 1] = 0.0
    schedule = LaplacianSchedule.from_adjacency(
        [0.0, 1.0, 2.5, 4.0], np.stack([first, full, second]), closure="terminal"
    )
    cert = certify_full_state(schedule, A_GAIN, B_GAIN)
    k_bound = transition_bound(schedule, A_GAIN, B_GAIN, cert)
    q = q_matrix(n)
    grid = np.unique(np.concatenate([np.linspace(0.0, 7.0, 281), schedule.switch_times]))
    steps = []
    for t0, t1 in itertools.pairwise(grid):
        s = min(int(np.searchsorted(schedule.switch_times, 0.5 * (t0 + t1), side="right") - 1),
                schedule.num_intervals - 1)  # fmt: skip
        steps.append(
            sla.expm(dynamics_matrix(schedule.laplacians[s], A_GAIN, B_GAIN, q) * (t1 - t0))
        )
    worst = 0.0
    for i in range(0, len(steps), 4):
        phi = np.eye(2 * n - 1)
        for j in range(i, len(steps)):
            phi = steps[j] @ phi
            worst = max(
                worst, np.linalg.norm(phi, 2) * math.exp(cert.rate * (grid[j + 1] - grid[i]))
            )
    assert worst > 1.0  # the transient is real
    assert k_bound >= worst


def test_a_fleet_whose_shapes_disagree_or_whose_samples_stop_early_is_refused() -> None:
    times = np.arange(0.0, 2.0 + 1e-9, 0.5)
    pos = np.zeros((times.size, 2, 3))
    with pytest.raises(ValueError, match="shape"):
        RangeFleet(pos, times, [2.0, 2.0, 2.0], range_m=5.0, v_dmax=1.0, rho_m=0.1,
                   offsets_s=np.zeros(3))  # fmt: skip
    with pytest.raises(ValueError, match="times must reach max t"):
        RangeFleet(pos, times, [2.0, 2.5], range_m=5.0, v_dmax=1.0, rho_m=0.1,
                   offsets_s=np.zeros(2))  # fmt: skip


# ----------------------------------------------------- the constants against their inputs


def _crossing_fleet(range_m: float, dt: float, rho: float):
    """Two vehicles passing each other 3 m apart at 2 m/s each, linked at the ends."""
    times = np.arange(0.0, 2.0 + 1e-9, dt)
    starts = np.array([[0.0, 0.0, 1.0], [4.0, 3.0, 1.0]])
    goals = np.array([[4.0, 0.0, 1.0], [0.0, 3.0, 1.0]])
    tstar = np.array([2.0, 2.0])
    pos = _line_positions(starts, goals, tstar, times)
    d = np.linalg.norm(pos[:, 0] - pos[:, 1], axis=-1)
    adj = np.zeros((times.size, 2, 2))
    adj[:, 0, 1] = adj[:, 1, 0] = d <= range_m
    schedule = LaplacianSchedule.from_samples(times, adj, closure="terminal")
    fleet = RangeFleet(
        pos, times, tstar, range_m=range_m, v_dmax=2.0, rho_m=rho, offsets_s=np.zeros(2)
    )
    return schedule, fleet, starts, goals, tstar


def _overlap(lo, hi, a, b):
    return max(0.0, min(hi, b) - max(lo, a))


def _reference_family(schedule, fleet, starts, goals, tstar, times, s_bound, drift, rate):
    """d on each interval, max eps, possible and certain link-intervals, in plain loops."""
    n = tstar.size
    v, rho, r = fleet.v_dmax, fleet.rho_m, fleet.range_m
    pos = _line_positions(starts, goals, tstar, times)  # clamped lines: the goals held
    dev = np.zeros(times.size - 1)
    worst_eps, possible, certain = 0.0, 0, 0
    for k in range(times.size - 1):
        t0, t1 = times[k], times[k + 1]
        mid = 0.5 * (t0 + t1)
        seg = min(int(np.searchsorted(schedule.switch_times, mid, side="right")) - 1,
                  schedule.num_intervals - 1)  # fmt: skip
        # every t in [t0, t1] with |gamma - t| <= Delta(t1) (the larger end: Theta grows):
        # the time spent moving from t0 to t1 + Delta, or from t0 - Delta to t1
        e, moving = [], []
        for i in range(n):
            delta = s_bound + fleet.offsets_s[i] + drift + rate * t1
            ahead = _overlap(t0, t1 + delta, 0.0, tstar[i])
            behind = _overlap(t0 - delta, t1, 0.0, tstar[i])
            e.append(rho + v * max(ahead, behind))
            moving.append(v * _overlap(t0, t1, 0.0, tstar[i]))
        worst_eps = max(worst_eps, *e)
        plus, minus = np.zeros((n, n)), np.zeros((n, n))
        for i, j in itertools.combinations(range(n), 2):
            d0 = np.linalg.norm(pos[k, i] - pos[k, j])
            d1 = np.linalg.norm(pos[k + 1, i] - pos[k + 1, j])
            # d moves at most (v_i + v_j) dt: within the cones from both ends
            spread = 0.5 * (moving[i] + moving[j])
            low, high = 0.5 * (d0 + d1) - spread, 0.5 * (d0 + d1) + spread
            linked = schedule.laplacians[seg][i, j] < 0.0
            may_link = low - e[i] - e[j] <= r
            may_cut = high + e[i] + e[j] > r
            certain += high + e[i] + e[j] <= r
            if may_link and not linked:
                plus[i, j] = plus[j, i] = 1.0
            if may_cut and linked:
                minus[i, j] = minus[j, i] = 1.0
            possible += (may_link and not linked) or (may_cut and linked)
        dev[k] = max(np.linalg.eigvalsh(laplacian(plus))[-1],
                     np.linalg.eigvalsh(laplacian(minus))[-1])  # fmt: skip
    return dev, worst_eps, possible, certain


@pytest.mark.parametrize(
    ("range_m", "dt", "s_bound", "drift", "rate"),
    [(5.01, 0.02, 0.03, 0.01, 0.002), (5.3, 0.25, 0.05, 0.0, 0.0), (3.2, 0.1, 0.2, 0.05, 0.01)],
)
def test_the_family_is_the_documented_classification_of_its_inputs(
    range_m, dt, s_bound, drift, rate
) -> None:
    """d(t), eps, the link counts and the in-sample motion v h, recomputed pair by pair.

    Kills the mutant that drops the in-sample motion v_d,max h from the distance bounds or
    from the position errors (the soundness test above samples the flown links only where
    the bound is loose)."""
    schedule, fleet, starts, goals, tstar = _crossing_fleet(range_m, dt, 0.01)
    fam = range_family(schedule, fleet, timing_bound_s=s_bound, drift_s=drift, drift_rate=rate)
    dev, worst_eps, possible, certain = _reference_family(
        schedule, fleet, starts, goals, tstar, fam.times, s_bound, drift, rate
    )
    assert fam.times[0] == 0.0 and np.allclose(np.diff(fam.times), dt)
    assert fam.times[-1] - s_bound - drift - rate * fam.times[-1] > tstar.max()  # all arrived
    assert np.array_equal(fam.deviation > 0, dev > 0)
    np.testing.assert_allclose(fam.deviation, dev, rtol=1e-12, atol=1e-12)
    assert fam.max_position_error_m == pytest.approx(worst_eps, rel=1e-12)
    assert fam.sample_motion_m == pytest.approx(fleet.v_dmax * dt, rel=1e-9)
    assert (fam.possible_links, fam.certain_links) == (possible, certain)


def test_the_in_sample_motion_decides_a_link_at_the_edge() -> None:
    """Parallel vehicles at a constant 5 m: with R just below 5 - 2 eps, only the v_d,max h
    widening of the distance (and of eps) makes the link possible (v h = 0.5 m)."""
    times = np.arange(0.0, 2.0 + 1e-9, 0.25)
    starts = np.array([[0.0, 0.0, 1.0], [0.0, 5.0, 1.0]])
    goals = starts + np.array([4.0, 0.0, 0.0])
    tstar = np.array([2.0, 2.0])
    pos = _line_positions(starts, goals, tstar, times)
    range_m = 5.0 - 2 * (0.01 + 2.0 * 0.02) - 0.5 * 1.0  # below every sample's 5 - 2 eps
    schedule = LaplacianSchedule(np.array([0.0, 4.0]), np.zeros((1, 2, 2)), "terminal")
    fleet = RangeFleet(pos, times, tstar, range_m=range_m, v_dmax=2.0, rho_m=0.01,
                       offsets_s=np.zeros(2))  # fmt: skip
    fam = range_family(schedule, fleet, timing_bound_s=0.02, drift_s=0.0, drift_rate=0.0)
    moving = fam.times[1:] <= 2.0
    assert np.all(fam.deviation[moving] == pytest.approx(2.0))  # the link may appear


def test_the_family_certificate_is_the_fixed_point_of_its_constants() -> None:
    """small gain = K a J_lambda with K the transition bound, xi_sup = (kappa1 ||x0|| +
    kappa2 g_alpha rho) / (1 - gain) below the S the family was built with, kappa2 =
    kappa2_N / (1 - gain): kills dropping K from the small gain and accepting the first S."""
    schedule, fleet, *_ = _crossing_fleet(5.01, 0.002, 0.001)
    cert = certify_full_state(schedule, A_GAIN, B_GAIN)
    x0, g_alpha = 0.002, 0.5
    fc = certify_range_family(
        schedule, cert, A_GAIN, B_GAIN, fleet, g_alpha=g_alpha, x_tc0_norm=x0, drift_s=0.0
    )
    assert fc.valid, fc.reason
    assert fc.family is not None and fc.rounds >= 2  # the first S was not self-consistent
    k_bound = transition_bound(schedule, A_GAIN, B_GAIN, cert)
    assert k_bound > 2.0 and fc.transition_bound == k_bound
    s_bound = fc.family.timing_bound_s
    drift_rate = g_alpha * fleet.rho_m / (B_GAIN * math.sqrt(2))
    again = range_family(schedule, fleet, timing_bound_s=s_bound, drift_s=0.0,
                         drift_rate=drift_rate)  # fmt: skip
    np.testing.assert_array_equal(again.deviation, fc.family.deviation)
    j_lambda = exposure(again, cert.rate)
    gain = k_bound * A_GAIN * j_lambda
    assert 0.1 < gain < 1.0
    assert fc.small_gain == pytest.approx(gain, rel=1e-12)
    xi = (cert.kappa1 * x0 + cert.kappa2 * g_alpha * fleet.rho_m) / (1.0 - gain)
    assert fc.xi_sup == pytest.approx(xi, rel=1e-12)
    assert fc.xi_sup < s_bound  # the fixed point: the family built with S proves S' < S
    assert fc.kappa2 == pytest.approx(cert.kappa2 / (1.0 - gain), rel=1e-12)
    frac = fc.rate / cert.rate
    decay_gain = k_bound * A_GAIN * exposure(again, cert.rate - fc.rate)
    assert 0.0 < frac <= 1.0 and decay_gain <= gain + 0.25 * (1.0 - gain) + 1e-12
    assert fc.kappa1 == pytest.approx(cert.kappa1 / (1.0 - decay_gain), rel=1e-12)


def test_a_nominal_switch_inside_a_sample_interval_is_covered() -> None:
    """L_N switching off the family's sample grid (a loss update at 0.93 s, samples every
    0.02 s): the bound holds on both sides of the switch, not only at the midpoint."""
    times = np.arange(0.0, 2.0 + 1e-9, 0.02)
    starts = np.array([[0.0, 0.0, 1.0], [0.0, 3.0, 1.0]])
    goals = starts + np.array([2.0, 0.0, 0.0])
    tstar = np.array([2.0, 2.0])
    pos = _line_positions(starts, goals, tstar, times)
    link = laplacian(np.array([[0.0, 1.0], [1.0, 0.0]]))
    for first, second in ((0 * link, link), (link, 0 * link)):
        schedule = LaplacianSchedule(np.array([0.0, 0.93, 4.0]), np.stack([first, second]),
                                     "terminal")  # fmt: skip
        fleet = RangeFleet(pos, times, tstar, range_m=10.0, v_dmax=1.0, rho_m=0.01,
                           offsets_s=np.zeros(2))  # fmt: skip
        fam = range_family(schedule, fleet, timing_bound_s=0.01, drift_s=0.0, drift_rate=0.0)
        probe = np.linspace(0.0, 2.0, 2001)[:-1] + 0.0005
        k = np.searchsorted(fam.times, probe, side="right") - 1
        nominal = np.where((probe < 0.93)[:, None, None], first, second)
        gap = np.linalg.norm(link[None] - nominal, ord=2, axis=(1, 2))  # flown: always linked
        assert np.all(fam.deviation[k] >= gap - 1e-12)
