"""Bound (21) (ERRATA form), the guaranteed separation of Remark 6, and gain tuning."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.coordination.graphs import laplacian, q_matrix
from fleetsync.verify.certificate import LaplacianSchedule
from fleetsync.verify.feasibility import (
    MissionLimits,
    admissible_error,
    alpha_gain,
    coordination_gain_bound,
    guaranteed_separation,
    required_clearance,
    x_tc_norm,
)
from fleetsync.verify.sdp_full import certify_full_state
from fleetsync.verify.tuning import tune_gains

LIMITS = MissionLimits(v_min=0.5, v_max=6.0, a_max=8.0, v_dmin=1.0, v_dmax=5.0, a_dmax=3.0)


def _worst_case_limits_hold(m, kappa1, kappa2, lim, g, g_alpha):
    """(6)-(7) under the worst case the proof allows, evaluated directly (not via the module)."""
    kappa = kappa1 + g_alpha * kappa2
    gd_min, gd_max = 1.0 - kappa * m, 1.0 + kappa * m
    gdd_max = g * kappa * m + g_alpha * m
    ok6 = np.all(gd_min * lim.v_dmin >= lim.v_min - 1e-12) and np.all(
        gd_max * lim.v_dmax <= lim.v_max + 1e-12
    )
    ok7 = np.all(gdd_max * lim.v_dmax + gd_max**2 * lim.a_dmax <= lim.a_max * (1 + 1e-12))
    return bool(ok6 and ok7)


@settings(max_examples=80, deadline=None)
@given(
    kappa1=st.floats(1.0, 50.0),
    kappa2=st.floats(0.0, 20.0),
    a=st.floats(0.1, 5.0),
    b=st.floats(0.1, 20.0),
    lnorm=st.floats(0.5, 32.0),
    g_alpha=st.floats(0.05, 1.0),
    v_dmax=st.floats(0.5, 10.0),
    margin=st.floats(1.01, 3.0),
    a_dmax=st.floats(0.5, 5.0),
    a_ratio=st.floats(1.01, 6.0),
)
def test_admissible_error_is_exactly_where_the_limits_stop_holding(
    kappa1, kappa2, a, b, lnorm, g_alpha, v_dmax, margin, a_dmax, a_ratio
) -> None:
    lim = MissionLimits(
        v_min=0.5 * v_dmax / margin,
        v_max=v_dmax * margin,
        a_max=a_dmax * a_ratio,
        v_dmin=0.5 * v_dmax,
        v_dmax=v_dmax,
        a_dmax=a_dmax,
    )
    res = admissible_error(kappa1, kappa2, lim, a=a, b=b, laplacian_norm=lnorm, g_alpha=g_alpha)
    g = coordination_gain_bound(a, b, lnorm)
    assert res.bound > 0
    assert _worst_case_limits_hold(res.bound, kappa1, kappa2, lim, g, g_alpha)
    assert not _worst_case_limits_hold(res.bound * 1.001 + 1e-12, kappa1, kappa2, lim, g, g_alpha)
    assert res.binding in {
        "speed (6)",
        "acceleration (7), gamma_dot^2 term",
        "acceleration (7), combined",
    }
    assert res.bound == min(res.speed_term, res.accel_term, res.combined_term)
    # (21) shrinks as kappa = kappa1 + g_alpha kappa2 (>= 1) and ||L|| grow: the bound at
    # kappa = 1, ||L|| = 0 caps every certificate's (the law a lossy network's draws skip by)
    best = admissible_error(1.0, 0.0, lim, a=a, b=b, laplacian_norm=0.0, g_alpha=g_alpha)
    assert res.bound <= best.bound


def test_binding_limit_and_meets() -> None:
    tight_speed = MissionLimits(
        v_min=0.99, v_max=5.01, a_max=100.0, v_dmin=1.0, v_dmax=5.0, a_dmax=1.0
    )
    res = admissible_error(4.0, 0.5, tight_speed, a=1.5, b=3.6, laplacian_norm=8.0)
    assert res.binding == "speed (6)"
    assert res.bound == pytest.approx(0.002 / 4.5)
    assert res.meets is None
    res = admissible_error(
        4.0, 0.5, tight_speed, a=1.5, b=3.6, laplacian_norm=8.0, x_tc0_norm=1e-4, rho=1e-4
    )
    assert res.meets is True
    res = admissible_error(
        4.0, 0.5, tight_speed, a=1.5, b=3.6, laplacian_norm=8.0, x_tc0_norm=1.0, rho=0.0
    )
    assert res.meets is False
    assert res.to_dict()["admissible_met"] is False


def test_limits_without_room_give_zero() -> None:
    lim = MissionLimits(v_min=1.0, v_max=6.0, a_max=8.0, v_dmin=1.0, v_dmax=5.0, a_dmax=3.0)
    assert admissible_error(4.0, 0.5, lim, a=1.5, b=3.6, laplacian_norm=8.0).bound == 0.0
    lim = MissionLimits(v_min=0.5, v_max=6.0, a_max=3.0, v_dmin=1.0, v_dmax=5.0, a_dmax=3.0)
    assert admissible_error(4.0, 0.5, lim, a=1.5, b=3.6, laplacian_norm=8.0).bound == 0.0


def test_per_vehicle_limits_take_the_worst_vehicle() -> None:
    shared = admissible_error(3.0, 1.0, LIMITS, a=1.5, b=3.6, laplacian_norm=8.0)
    per = MissionLimits(
        v_min=[0.5, 0.5, 0.99], v_max=6.0, a_max=8.0, v_dmin=1.0, v_dmax=5.0, a_dmax=3.0
    )
    worse = admissible_error(3.0, 1.0, per, a=1.5, b=3.6, laplacian_norm=8.0)
    assert worse.bound < shared.bound and worse.binding == "speed (6)"


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000), n=st.integers(2, 9), a=st.floats(0.1, 4.0), b=st.floats(0.1, 10.0)
)
def test_g_bounds_the_coordination_acceleration(seed, n, a, b) -> None:
    # |gamma_ddot_i + alpha_i| = |(b z + a L Q^T xi)_i| <= G ||x_TC||
    rng = np.random.default_rng(seed)
    adj = np.triu((rng.random((n, n)) < 0.6).astype(float), 1)
    lap = laplacian(adj + adj.T)
    lnorm = np.linalg.eigvalsh(lap)[-1]
    q = q_matrix(n)
    mat = np.hstack([a * lap @ q.T, b * np.eye(n)])
    assert np.linalg.norm(mat, 2) <= coordination_gain_bound(a, b, lnorm) * (1 + 1e-12)


def test_x_tc_norm_ignores_a_common_shift_and_uses_offsets() -> None:
    g = np.array([2.0, 0.0, 0.0, 3.0])
    gd = np.array([1.0, 1.2, 0.8, 1.0])
    base = x_tc_norm(g, gd)
    assert x_tc_norm(g + 7.0, gd) == pytest.approx(base)
    assert x_tc_norm(g, np.ones(4)) == pytest.approx(np.linalg.norm(g - g.mean()))
    assert x_tc_norm(g, np.ones(4), offsets0=g) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="gamma0"):
        x_tc_norm([1.0], [1.0])
    with pytest.raises(ValueError, match="offsets0"):
        x_tc_norm(g, gd, offsets0=[0.0])


def test_guaranteed_separation_and_required_clearance_agree() -> None:
    kw = {"kappa1": 4.0, "kappa2": 0.4, "x_tc0_norm": 0.05, "rho": 0.1, "v_dmax": 5.0}
    need = required_clearance(**kw, min_separation_m=0.5)
    sep = guaranteed_separation(need, **kw, min_separation_m=0.5)
    assert sep.guaranteed_m == pytest.approx(0.5)
    assert sep.required_clearance_m == pytest.approx(need)
    xi_sup = 4.0 * 0.05 + 0.4 * 0.1
    assert sep.timing_loss_m == pytest.approx(math.sqrt(2) * 5.0 * xi_sup)
    assert sep.following_loss_m == pytest.approx(math.sqrt(2) * 0.1)
    # a smaller alpha gain (larger delta) needs less clearance
    assert required_clearance(**kw, g_alpha=alpha_gain(5.0, 3.0)) < required_clearance(**kw)
    low = guaranteed_separation(1.0, **kw)
    assert low.guaranteed_m < 1.0 and low.to_dict()["guaranteed_separation_m"] == low.guaranteed_m


def test_swap8_style_separation_with_a_certificate() -> None:
    # all-to-all, paper gains: the full-state certificate gives a usable margin where the
    # paper's chain gives none
    sched = LaplacianSchedule.from_adjacency([0.0, 1.0], np.ones((1, 8, 8)))
    cert = certify_full_state(sched, 1.5, 3.6)
    gamma0 = np.array([2.0, 0, 0, 3.0, 0, 1.0, 0, 1.5])
    x0 = x_tc_norm(gamma0, np.ones(8))
    sep = guaranteed_separation(
        1.0, kappa1=cert.kappa1, kappa2=cert.kappa2, x_tc0_norm=x0, rho=0.0, v_dmax=6.5
    )
    assert sep.xi_sup == pytest.approx(cert.kappa1 * x0)
    assert sep.guaranteed_m < 1.0 < sep.required_clearance_m


@pytest.mark.parametrize(
    "call, word",
    [
        (
            lambda: MissionLimits(v_min=-0.1, v_max=6, a_max=8, v_dmin=1, v_dmax=5, a_dmax=3),
            "v_min",
        ),
        (
            lambda: MissionLimits(
                v_min=[1, 2], v_max=[1, 2, 3], a_max=8, v_dmin=1, v_dmax=5, a_dmax=3
            ),
            "shape",
        ),
        (
            lambda: admissible_error(1.0, 1.0, LIMITS, a=1, b=1, laplacian_norm=1, g_alpha=2.0),
            "g_alpha",
        ),
        (lambda: admissible_error(-1.0, 1.0, LIMITS, a=1, b=1, laplacian_norm=1), "kappa1"),
        (lambda: admissible_error(1.0, 1.0, LIMITS, a=1, b=1, laplacian_norm=1, rho=-1.0), "rho"),
        (lambda: alpha_gain(5.0, 0.0), "delta"),
        (
            lambda: guaranteed_separation(-1.0, kappa1=1, kappa2=1, x_tc0_norm=0, rho=0, v_dmax=1),
            "planned",
        ),
        (lambda: required_clearance(1, 1, x_tc0_norm=math.nan, rho=0, v_dmax=1), "x_tc0_norm"),
    ],
)
def test_bad_input_names_the_argument(call, word) -> None:
    with pytest.raises(ValueError, match=word):
        call()


# ------------------------------------------------------------------------------- tuning


def _small_schedule() -> LaplacianSchedule:
    ring = np.zeros((4, 4))
    for i in range(4):
        ring[i, (i + 1) % 4] = ring[(i + 1) % 4, i] = 1.0
    return LaplacianSchedule.from_adjacency([0.0, 0.6, 1.0], np.array([ring, np.zeros((4, 4))]))


def test_tuning_strictly_improves_the_missions_own_gains_and_reports_the_best_it_tried() -> None:
    sched = _small_schedule()
    own = (1.5, 3.6)
    calls = []
    res = tune_gains(
        sched, LIMITS, start=own, a_range=(0.3, 3.0), b_range=(1.0, 10.0), deltas=(1.0, 3.0),
        progress=lambda done, total: calls.append((done, total)),
    )  # fmt: skip
    assert res.certificate.valid
    assert res.delta == 3.0  # a larger delta never hurts bound (21)
    first = res.history[0]
    assert tuple(first[:2]) == own
    assert res.value > first[3]  # strictly better than the mission's own gains
    finite = res.history[np.isfinite(res.history[:, 3])]
    assert res.value == finite[:, 3].max()
    # the reported certificate is the default engine's at the tuned gains
    default = certify_full_state(sched, res.a, res.b, rate_tol=1e-2)
    assert res.certificate.kappa1 == pytest.approx(default.kappa1)
    again = admissible_error(
        res.certificate.kappa1, res.certificate.kappa2, LIMITS, a=res.a, b=res.b,
        laplacian_norm=sched.laplacian_norm, g_alpha=alpha_gain(6.0, res.delta),
    )  # fmt: skip
    assert res.admissible.bound == pytest.approx(again.bound)
    assert res.to_dict()["tuned_a"] == res.a
    assert calls and calls[-1][0] == calls[-1][1] == res.evaluated  # progress reached the end
    assert all(done <= total for done, total in calls)
    assert "delta = 3 m/s, the largest tried" in res.at_edge  # the optimum may lie beyond
    on_edge = [e for e in res.at_edge if e.startswith(("a =", "b ="))]
    assert bool(on_edge) == (res.a in (0.3, 3.0) or res.b in (1.0, 10.0))


def test_tuning_for_separation_maximises_the_guaranteed_separation() -> None:
    sched = _small_schedule()
    kw = dict(x_tc0_norm=0.5, rho=0.1, planned_separation_m=30.0, v_dmax=5.0)
    res = tune_gains(sched, LIMITS, objective="separation", start=(1.5, 3.6), **kw)
    sep = guaranteed_separation(
        30.0, kappa1=res.certificate.kappa1, kappa2=res.certificate.kappa2, x_tc0_norm=0.5,
        rho=0.1, v_dmax=5.0, g_alpha=alpha_gain(6.0, res.delta),
    )  # fmt: skip
    assert res.value == pytest.approx(sep.guaranteed_m)
    assert res.value > res.history[0, 3]
    with pytest.raises(ValueError, match="separation"):
        tune_gains(sched, LIMITS, objective="separation")


def test_tuning_for_separation_takes_the_best_gains_that_meet_21() -> None:
    # Remark 6's separation is guaranteed only where (21) holds: here the largest bound of
    # the search (29.57 m) fails (21), and the tuner used to return those gains
    sched = _small_schedule()
    kw = dict(x_tc0_norm=0.05, rho=0.01, planned_separation_m=30.0, v_dmax=5.0)
    res = tune_gains(sched, LIMITS, objective="separation", start=(1.5, 3.6), **kw)
    assert res.admissible.meets
    failing = 0
    for a, b, delta, value in res.history:
        cert = certify_full_state(sched, a, b, rate_tol=1e-2)
        if not cert.valid:
            continue
        adm = admissible_error(
            cert.kappa1, cert.kappa2, LIMITS, a=a, b=b, laplacian_norm=sched.laplacian_norm,
            g_alpha=alpha_gain(6.0, delta), x_tc0_norm=0.05, rho=0.01,
        )  # fmt: skip
        if adm.meets:
            assert value <= res.value  # the best of those that meet (21)
        elif value > res.value:
            failing += 1
    assert failing  # a larger bound that nothing guarantees was on offer


def test_tuning_for_rate_respects_the_mission() -> None:
    sched = _small_schedule()
    res = tune_gains(
        sched, LIMITS, objective="rate", a_range=(0.3, 3.0), b_range=(1.0, 10.0),
        x_tc0_norm=1e-3, rho=1e-3, deltas=(1.0, 3.0),
    )  # fmt: skip
    assert res.certificate.valid and res.admissible.meets
    assert res.value == pytest.approx(res.certificate.rate, rel=0.05)
    assert res.delta == 3.0  # ties go to the larger delta
    with pytest.raises(ValueError, match="objective"):
        tune_gains(sched, LIMITS, objective="speed")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="a_range"):
        tune_gains(sched, LIMITS, a_range=(2.0, 1.0))


def test_a_hovering_vehicle_is_allowed():
    # (1a): 0 <= v_min < v_d,min, so a multirotor that can hover has v_min = 0
    lim = MissionLimits(v_min=0.0, v_max=6.0, a_max=8.0, v_dmin=1.0, v_dmax=5.0, a_dmax=3.0)
    assert float(lim.v_min[0]) == 0.0


def test_a_plan_that_may_stop_makes_the_min_speed_term_vacuous() -> None:
    """v_min = v_d,min = 0 (hover missions): (6)'s low side holds for any gamma_dot >= 0."""
    hover = MissionLimits(v_min=0.0, v_max=6.0, a_max=80.0, v_dmin=0.0, v_dmax=1.0, a_dmax=1.0)
    adm = admissible_error(1.0, 0.0, hover, a=1.0, b=1.0, laplacian_norm=1.0)
    assert math.isfinite(adm.speed_term)
    assert adm.speed_term == pytest.approx(5.0)  # v_max / v_d,max - 1 alone
    moving = MissionLimits(v_min=0.0, v_max=6.0, a_max=80.0, v_dmin=0.5, v_dmax=1.0, a_dmax=1.0)
    assert admissible_error(1.0, 0.0, moving, a=1.0, b=1.0, laplacian_norm=1.0).speed_term == 1.0
    with pytest.raises(ValueError, match="v_min = 0"):
        MissionLimits(v_min=0.1, v_max=6.0, a_max=8.0, v_dmin=0.0, v_dmax=1.0, a_dmax=1.0)


def test_meets_is_no_when_the_initial_error_alone_exceeds_the_bound() -> None:
    big = admissible_error(2.0, 1.0, LIMITS, a=1.5, b=3.6, laplacian_norm=4.0, x_tc0_norm=5.0)
    assert big.meets is False  # whatever rho is, max(||x_TC(0)||, rho) >= 5 > bound
    small = admissible_error(2.0, 1.0, LIMITS, a=1.5, b=3.6, laplacian_norm=4.0, x_tc0_norm=0.0)
    assert small.meets is None  # rho decides


@settings(max_examples=80, deadline=None)
@given(
    kappa1=st.floats(1.0, 20.0),
    kappa2=st.floats(0.0, 10.0),
    needed=st.floats(0.0, 2.0),
    v_min=st.sampled_from([0.0, 0.2]),
    g_alpha=st.floats(0.05, 1.0),
)
def test_restoring_limits_make_21_admit_the_needed_error(
    kappa1, kappa2, needed, v_min, g_alpha
) -> None:
    from fleetsync.verify.feasibility import restoring_limits

    lim = MissionLimits(v_min=v_min, v_max=8.0, a_max=12.0, v_dmin=0.5, v_dmax=6.0, a_dmax=5.0)
    kw = dict(a=1.5, b=3.6, laplacian_norm=4.0, g_alpha=g_alpha)
    adm = admissible_error(kappa1, kappa2, lim, **kw)
    fix = restoring_limits(adm, lim, needed, g_alpha=g_alpha)
    if not fix.feasible:
        return
    v_dmin = 0.0 if fix.v_dmin_zero else max(fix.v_dmin_min, 1e-9)
    if v_dmin == 0.0 and v_min > 0:
        return
    new = MissionLimits(
        v_min=v_min,
        v_max=8.0,
        a_max=12.0,
        v_dmin=max(v_dmin, 0.0) if fix.v_dmin_zero else max(v_dmin, 0.5 * (v_min > 0)),
        v_dmax=min(6.0, fix.v_dmax_max),
        a_dmax=fix.a_dmax_max,
    )
    again = admissible_error(kappa1, kappa2, new, **kw)
    assert again.bound >= needed * (1 - 1e-9) - 1e-12
