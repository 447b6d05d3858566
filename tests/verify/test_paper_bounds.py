"""The paper's analytical chain: (23), (31), (34), (35), and the smallest b that makes (31) solvable."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.coordination.graphs import q_matrix
from fleetsync.verify.certificate import LaplacianSchedule
from fleetsync.verify.paper_bounds import chain_bounds, gamma_bar, min_gain_b, paper_bounds, s_norms


def _condition31(c1, c2, c3, beta1, lam, a, b, lnorm):
    """The 2x2 matrix of (31), written out independently of the module."""
    k = (a / b) * lnorm
    off = -k * (2.0 * c2 + beta1)
    return np.array([[c3 - 2.0 * lam * c2, off], [off, beta1 * (b - k - lam)]])


def test_paper_gains_give_a_vacuous_bound_and_the_b_they_would_need() -> None:
    # docs/errata.md, "(23), (31)": a = 1.5, b = 3.6, n = 8, T = 1, mu = 1 (all-to-all)
    res = paper_bounds(1.5, 3.6, 8, 1.0, 1.0)
    assert not res.valid
    assert math.isnan(res.rate) and math.isnan(res.kappa1) and math.isnan(res.kappa2)
    assert "vacuous" in res.reason and "13.5" in res.reason
    assert 13.0 < res.b_min < 14.0
    assert res.gamma_bar == pytest.approx(0.1775, abs=1e-3)
    # kappa1 (34) does not depend on lambda_TC: the formal value the paper would give
    assert res.chain.kappa1 == pytest.approx(26.2, abs=0.3)
    d = res.to_dict()
    assert d["paper_valid"] is False and d["paper_rate_per_s"] is None
    assert "beta1" in d["paper_conventions"] and "gamma_lambda" in d["paper_conventions"]


def test_b_min_separates_solvable_from_vacuous() -> None:
    b_min = min_gain_b(1.5, 8, 1.0, 1.0)
    assert not paper_bounds(1.5, 0.99 * b_min, 8, 1.0, 1.0).valid
    above = paper_bounds(1.5, 1.01 * b_min, 8, 1.0, 1.0)
    assert above.valid and above.rate > 0 and math.isfinite(above.kappa2)
    assert above.rate < above.gamma_bar  # lambda_TC < gamma_lambda (23)


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(2, 40),
    mu=st.floats(0.05, 1.0),
    t=st.floats(0.2, 5.0),
)
def test_remark5_best_rate_is_mu_over_4t2(n: int, mu: float, t: float) -> None:
    b = 1.0
    a = b / (n * t)  # (24)
    best = gamma_bar(a, b, n, mu, t)
    assert best == pytest.approx(mu / (4.0 * t * t), rel=1e-12)
    for ratio in (0.5, 2.0):
        assert gamma_bar(ratio * a, b, n, mu, t) < best


@settings(max_examples=60, deadline=None)
@given(
    c1=st.floats(0.01, 5.0),
    extra=st.floats(0.0, 20.0),
    c3=st.floats(0.1, 10.0),
    a=st.floats(0.1, 5.0),
    b=st.floats(0.5, 60.0),
    lnorm=st.floats(0.5, 20.0),
)
def test_chain_rate_is_the_edge_of_condition_31(c1, extra, c3, a, b, lnorm) -> None:
    c2 = c1 + extra
    ch = chain_bounds(c1, c2, c3, a=a, b=b, laplacian_norm=lnorm)
    lam0 = _condition31(c1, c2, c3, ch.beta1, 0.0, a, b, lnorm)
    solvable_at_zero = np.linalg.eigvalsh(lam0)[0] > 1e-12 * np.abs(lam0).max()
    if ch.solvable:
        lam = ch.lambda_tc
        at = _condition31(c1, c2, c3, ch.beta1, lam, a, b, lnorm)
        assert np.linalg.eigvalsh(at)[0] >= -1e-8 * np.abs(at).max()
        over = _condition31(c1, c2, c3, ch.beta1, lam * 1.001 + 1e-9, a, b, lnorm)
        assert np.linalg.eigvalsh(over)[0] < 0
        assert ch.kappa2 > 0 and ch.kappa1 >= 1.0
    else:
        assert not solvable_at_zero or ch.condition31_margin <= 1e-9
        assert math.isnan(ch.lambda_tc) and math.isnan(ch.kappa2)


@settings(max_examples=30, deadline=None)
@given(a=st.floats(0.2, 5.0), n=st.integers(2, 20), mu=st.floats(0.05, 1.0), t=st.floats(0.2, 3.0))
def test_b_min_is_the_first_solvable_gain(a, n, mu, t) -> None:
    b_min = min_gain_b(a, n, mu, t)
    assert math.isfinite(b_min) and b_min > math.sqrt(a * n)
    assert paper_bounds(a, b_min * 1.001, n, mu, t).valid
    assert not paper_bounds(a, b_min * 0.999, n, mu, t).valid


def test_kappa2_errata_form_is_the_derivation_not_the_print() -> None:
    res = paper_bounds(1.5, 20.0, 8, 1.0, 1.0)
    ch = res.chain
    assert res.valid
    lo = min(ch.c1, ch.beta1 / 2)
    expected = ch.s_inv_norm * (2 * ch.c2 + ch.beta1) / (ch.lambda_tc * lo)
    assert ch.kappa2 == pytest.approx(expected, rel=1e-12)
    literal = ch.s_inv_norm * math.sqrt(max(ch.c2, ch.beta1 / 2) / lo) * 2 * ch.c2 + ch.beta1
    assert ch.kappa2_paper_literal == pytest.approx(literal, rel=1e-12)
    assert "errata" in ch.kappa2_form


@pytest.mark.parametrize("n", [2, 3, 7])
@pytest.mark.parametrize("b", [0.3, 1.0, 3.6, 25.0])
def test_s_norms_match_the_matrix(n: int, b: float) -> None:
    q = q_matrix(n)
    s = np.block([[b * np.eye(n - 1), q], [np.zeros((n, n - 1)), np.eye(n)]])
    sv = np.linalg.svd(s, compute_uv=False)
    got = s_norms(b)
    assert got[0] == pytest.approx(sv[0], rel=1e-12)
    assert got[1] == pytest.approx(1.0 / sv[-1], rel=1e-12)


def test_c1_follows_errata_for_large_a_over_b() -> None:
    # a/b > 1: c3/(2n) would be invalid; the converse-Lyapunov value c3/(2 (a/b) n) is used
    res = paper_bounds(4.0, 2.0, 5, 0.5, 1.0)
    assert res.chain.c1 == pytest.approx(1.0 / (2 * 2.0 * 5))
    res = paper_bounds(1.0, 4.0, 5, 0.5, 1.0)
    assert res.chain.c1 == pytest.approx(1.0 / (2 * 5))


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"a": 0.0}, "a must"),
        ({"b": -1.0}, "b must"),
        ({"n": 1}, "n must"),
        ({"n": 2.5}, "n must"),
        ({"mu": 0.0}, "mu must"),
        ({"window_s": math.inf}, "window_s must"),
    ],
)
def test_bad_input_names_the_argument(kwargs, word) -> None:
    args = {"a": 1.5, "b": 3.6, "n": 8, "mu": 1.0, "window_s": 1.0, **kwargs}
    with pytest.raises(ValueError, match=word):
        paper_bounds(**args)


def test_chain_rejects_inconsistent_constants() -> None:
    with pytest.raises(ValueError, match="c1 must be <= c2"):
        chain_bounds(2.0, 1.0, 1.0, a=1.0, b=1.0, laplacian_norm=1.0)
    with pytest.raises(ValueError, match="laplacian_norm"):
        chain_bounds(1.0, 1.0, 1.0, a=1.0, b=1.0, laplacian_norm=0.0)


def test_printed_23_over_claims_for_short_windows_and_is_not_used_there() -> None:
    # all-to-all, n = 3, T = 0.08 s: mu = 1 and (27) decays at exactly (a/b) n mu = 3 1/s
    a, b, n, t = 1.0, 1.0, 3, 0.08
    true_rate = (a / b) * n * 1.0
    res = paper_bounds(a, b, n, 1.0, t)
    assert res.gamma_bar > true_rate  # (23) as printed claims a faster decay than exists
    assert res.gamma_lambda <= true_rate
    assert res.gamma_lambda == pytest.approx((a / b) * n / (1 + (a / b) * n * t) ** 2)
    # at T = 1 s both forms agree: every figure of the paper is unchanged
    one = paper_bounds(1.5, 3.6, 8, 1.0, 1.0)
    assert one.gamma_lambda == pytest.approx(one.gamma_bar)


def test_rate_above_the_fastest_possible_is_reported_not_used() -> None:
    # weighted links can give mu > 1; (23) then exceeds (a/b) n, which no P of (28) can match
    res = paper_bounds(0.3, 3.0, 3, 5.0, 1.0)
    assert res.gamma_lambda > 0.3
    assert not res.valid and "outside the range" in res.reason
    assert math.isnan(res.rate)


def test_paper_bounds_for_a_schedule_uses_its_exact_qos() -> None:
    from fleetsync.verify.certificate import LaplacianSchedule
    from fleetsync.verify.paper_bounds import paper_bounds_for_schedule

    n = 8
    all_to_all = LaplacianSchedule.from_adjacency([0.0, 1.0], np.ones((1, n, n)))
    res = paper_bounds_for_schedule(all_to_all, 1.5, 3.6, 1.0)
    assert res.mu == pytest.approx(1.0) and not res.valid  # the paper's case, vacuous
    assert paper_bounds_for_schedule(all_to_all, 1.5, 20.0, 1.0).valid
    # a blackout longer than the window: PE fails for that T
    adj = np.array([np.ones((n, n)), np.zeros((n, n))])
    gappy = LaplacianSchedule.from_adjacency([0.0, 1.0, 3.0], adj)
    res = paper_bounds_for_schedule(gappy, 1.5, 20.0, 1.0)
    assert not res.valid and "PE (17) fails" in res.reason
    assert paper_bounds_for_schedule(gappy, 1.5, 20.0, 3.0).mu > 0


def test_smallest_qos_and_range_of_a_that_make_the_paper_chain_valid() -> None:
    from fleetsync.verify.paper_bounds import min_qos_mu, valid_gains_a

    a, b, n, t = 1.0, 30.0, 4, 1.0
    mu_min = min_qos_mu(a, b, n, t)
    assert 0 < mu_min < 1
    assert paper_bounds(a, b, n, mu_min * 1.001, t).valid
    assert not paper_bounds(a, b, n, mu_min * 0.999, t).valid
    a_range = valid_gains_a(b, n, 0.5, t)
    assert a_range is not None
    lo, hi = a_range
    assert paper_bounds(math.sqrt(lo * hi), b, n, 0.5, t).valid
    assert paper_bounds(hi * 0.999, b, n, 0.5, t).valid
    assert not paper_bounds(hi * 1.001, b, n, 0.5, t).valid
    assert min_qos_mu(1.5, 3.6, 8, 1.0) == math.inf  # swap8's gains: no network can help


def test_smallest_b_that_makes_the_sdp28_chain_valid() -> None:
    from fleetsync.verify.sdp_reduced import certify_reduced, min_gain_b_reduced

    sched = LaplacianSchedule.from_adjacency([0.0, 1.0], np.ones((1, 8, 8)), "periodic")
    assert not certify_reduced(sched, 1.5, 3.6).valid
    b_min = min_gain_b_reduced(sched, 1.5, 3.6)
    assert certify_reduced(sched, 1.5, b_min).valid
    assert not certify_reduced(sched, 1.5, 0.85 * b_min).valid
