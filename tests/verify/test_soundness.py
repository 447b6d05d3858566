"""Soundness: certified bounds hold on exactly simulated error dynamics; wrong certificates are caught.

The error dynamics d/dt [xi; z] = A(t) [xi; z] + B alpha are integrated exactly (matrix
exponential of the augmented system on every step, steps aligned with the switching times),
independently of the certificate code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from fleetsync.coordination.graphs import laplacian, q_matrix
from fleetsync.verify.certificate import LaplacianSchedule
from fleetsync.verify.paper_bounds import min_gain_b, paper_bounds
from fleetsync.verify.recheck import GainClaim, recheck_full_state
from fleetsync.verify.sdp_full import certify_full_state
from fleetsync.verify.sdp_reduced import certify_reduced


def _a_matrix(lap: np.ndarray, a: float, b: float) -> np.ndarray:
    n = lap.shape[0]
    q = q_matrix(n)
    return np.block([[np.zeros((n - 1, n - 1)), q], [-a * lap @ q.T, -b * np.eye(n)]])


def simulate(
    sched: LaplacianSchedule,
    a: float,
    b: float,
    x0: np.ndarray,
    periods: int,
    dt: float,
    alpha: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Exact x(t) on a grid of steps <= dt; alpha[j] (unit vectors) held on step j.

    For terminal closure the last Laplacian is held for ``periods`` more schedule lengths.
    Returns (times, states, sup ||alpha||).
    """
    n = sched.n
    m = 2 * n - 1
    times, states = [0.0], [x0.copy()]
    x = x0.copy()
    t = 0.0
    j = 0
    sup_alpha = 0.0
    if sched.closure == "periodic":
        plan = [
            (lap, h)
            for _ in range(periods)
            for lap, h in zip(sched.laplacians, sched.durations, strict=True)
        ]
    else:
        tail = (sched.laplacians[-1], periods * sched.period)
        plan = [*zip(sched.laplacians, sched.durations, strict=True), tail]
    for lap, h in plan:
        steps = max(1, math.ceil(h / dt))
        hs = h / steps
        aug = np.zeros((m + n, m + n))
        aug[:m, :m] = _a_matrix(lap, a, b)
        aug[:m, m:][n - 1 :] = -np.eye(n)
        e = sla.expm(aug * hs)
        for _ in range(steps):
            u = np.zeros(n) if alpha is None else alpha[j % len(alpha)]
            sup_alpha = max(sup_alpha, float(np.linalg.norm(u)))
            x = e[:m, :m] @ x + e[:m, m:] @ u
            t += hs
            j += 1
            times.append(t)
            states.append(x.copy())
    return np.asarray(times), np.asarray(states), sup_alpha


@st.composite
def networks(draw, max_n: int = 5, max_s: int = 5):
    """Random switching among random graphs, some disconnected; PE in the integral sense."""
    n = draw(st.integers(3, max_n))
    s = draw(st.integers(1, max_s))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    closure = draw(st.sampled_from(["periodic", "terminal"]))
    adj = []
    for _ in range(s):
        p = rng.choice([0.0, 0.3, 0.6, 1.0])
        a = np.triu((rng.random((n, n)) < p).astype(float), 1)
        adj.append(a + a.T)
    adj = np.array(adj)
    union = laplacian(adj.sum(axis=0))
    assume(np.linalg.eigvalsh(union)[1] > 1e-9)  # connected in the integral sense
    if closure == "terminal":
        assume(np.linalg.eigvalsh(laplacian(adj[-1]))[1] > 1e-9)
    durations = rng.uniform(0.05, 1.0, s)
    sched = LaplacianSchedule.from_adjacency(np.r_[0.0, np.cumsum(durations)], adj, closure)
    a = draw(st.floats(0.3, 3.0))
    b = draw(st.floats(0.5, 5.0))
    return sched, a, b, seed


def _check_bound(sched, a, b, cert, seed, periods=3, dt=0.02):
    rng = np.random.default_rng(seed + 1)
    n = sched.n
    x0 = rng.standard_normal(2 * n - 1)
    t, x, _ = simulate(sched, a, b, x0, periods, dt)
    bound = cert.kappa1 * np.linalg.norm(x0) * np.exp(-cert.rate * t)
    norms = np.linalg.norm(x, axis=1)
    assert np.all(norms <= bound * (1 + 1e-9) + 1e-12), float((norms / bound).max())
    # forced response from rest, unit-norm alpha redrawn every step
    alpha = rng.standard_normal((len(t), n))
    alpha /= np.linalg.norm(alpha, axis=1)[:, None]
    _, xf, sup_a = simulate(sched, a, b, np.zeros(2 * n - 1), periods, dt, alpha)
    assert np.linalg.norm(xf, axis=1).max() <= cert.kappa2 * sup_a * (1 + 1e-9)
    # and both together: (22) with ||alpha|| in place of ||x_PF||
    _, xb, _ = simulate(sched, a, b, x0, periods, dt, alpha)
    both = bound[: len(xb)] + cert.kappa2 * sup_a
    assert np.all(np.linalg.norm(xb, axis=1) <= both * (1 + 1e-9) + 1e-12)


@settings(max_examples=18, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(net=networks())
def test_transition_matrix_certificate_bounds_the_simulation(net) -> None:
    sched, a, b, seed = net
    cert = certify_full_state(sched, a, b, engine="lyapunov")
    if not cert.valid:
        # PE alone does not make the second-order law stable for every (a, b): switching can
        # pump energy in (low b). Then no certificate may exist: check the monodromy matrix.
        assert "Floquet" in cert.reason
        assert sched.closure == "periodic"
        phi = np.eye(2 * sched.n - 1)
        for lap, h in zip(sched.laplacians, sched.durations, strict=True):
            phi = sla.expm(_a_matrix(lap, a, b) * h) @ phi
        assert np.abs(np.linalg.eigvals(phi)).max() >= 1.0 - 1e-9
        return
    assert 0 < cert.rate <= cert.floquet_rate
    _check_bound(sched, a, b, cert, seed)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(net=networks(max_n=4, max_s=4), form=st.sampled_from(["sampled", "pwl"]))
def test_sdp_certificate_bounds_the_simulation(net, form) -> None:
    sched, a, b, seed = net
    cert = certify_full_state(
        sched, a, b, form=form, engine="sdp", subdivisions=2 if form == "pwl" else 1
    )
    assume(cert.valid)  # the PWL form may need more knots than given; the sampled one never fails
    _check_bound(sched, a, b, cert, seed)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(net=networks(max_n=4, max_s=4), big_b=st.floats(20.0, 60.0))
def test_sdp28_chain_bounds_the_simulation_when_valid(net, big_b) -> None:
    sched, a, _, seed = net
    red = certify_reduced(sched, a, big_b)
    assert red.p_valid
    assume(red.valid)
    rng = np.random.default_rng(seed)
    x0 = rng.standard_normal(2 * sched.n - 1)
    t, x, _ = simulate(sched, a, big_b, x0, 3, 0.02)
    bound = red.kappa1 * np.linalg.norm(x0) * np.exp(-red.rate * t)
    assert np.all(np.linalg.norm(x, axis=1) <= bound * (1 + 1e-9))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(net=networks(max_n=4, max_s=3))
def test_paper_chain_bounds_the_simulation_when_valid(net) -> None:
    sched, a, _, seed = net
    assume(sched.closure == "periodic")
    # window T = period: every window integral is the same, so mu is exact
    n = sched.n
    q = q_matrix(n)
    integral = np.einsum("s,sij->ij", sched.durations, sched.laplacians)
    mu = float(np.linalg.eigvalsh(q @ integral @ q.T / (n * sched.period))[0])
    assume(mu > 1e-3)
    b = 1.05 * min_gain_b(a, n, mu, sched.period)
    assume(math.isfinite(b))
    res = paper_bounds(a, b, n, mu, sched.period)
    assert res.valid
    x0 = np.random.default_rng(seed).standard_normal(2 * n - 1)
    t, x, _ = simulate(sched, a, b, x0, 3, 0.02)
    bound = res.kappa1 * np.linalg.norm(x0) * np.exp(-res.rate * t)
    assert np.all(np.linalg.norm(x, axis=1) <= bound)


def test_never_connected_at_any_instant_but_pe_is_certified() -> None:
    # two perfect matchings of 4 vehicles: every graph is disconnected, the union is a cycle
    m1, m2 = np.zeros((4, 4)), np.zeros((4, 4))
    for i, j in [(0, 1), (2, 3)]:
        m1[i, j] = m1[j, i] = 1.0
    for i, j in [(1, 2), (3, 0)]:
        m2[i, j] = m2[j, i] = 1.0
    sched = LaplacianSchedule.from_adjacency([0.0, 0.5, 1.0], np.array([m1, m2]))
    for engine in ("lyapunov", "sdp"):
        cert = certify_full_state(sched, 1.5, 3.6, engine=engine)
        assert cert.valid and cert.rate > 0.9 * cert.floquet_rate
        _check_bound(sched, 1.5, 3.6, cert, seed=3, periods=5)


# ------------------------------------------------------------------ wrong certificates


def _valid_cert(seed: int = 7):
    rng = np.random.default_rng(seed)
    n = 4
    adj = []
    for _ in range(4):
        a = np.triu((rng.random((n, n)) < 0.5).astype(float), 1)
        adj.append(a + a.T)
    adj[1] = np.ones((n, n))
    sched = LaplacianSchedule.from_adjacency([0.0, 0.4, 0.7, 1.3, 1.6], np.array(adj))
    cert = certify_full_state(sched, 1.2, 2.5)
    assert cert.valid
    return sched, cert


def _recheck(sched, cert, gain_rate=None, **changes):
    args = {
        "form": cert.form,
        "knot_times": cert.knot_times,
        "w_knots": cert.w_knots,
        "rate": cert.rate,
        "gain": GainClaim(
            cert.gain_rate if gain_rate is None else gain_rate,
            cert.w_gain_knots,
            cert.gain_form,
            sigma=None if math.isnan(cert.sigma) else cert.sigma,
        ),
    }
    args.update(changes)
    return recheck_full_state(sched, 1.2, 2.5, **args)


def test_recheck_accepts_the_certificate_as_computed() -> None:
    sched, cert = _valid_cert()
    rc = _recheck(sched, cert)
    assert (
        rc.valid and rc.rate == pytest.approx(cert.rate) and rc.kappa1 == pytest.approx(cert.kappa1)
    )


@settings(max_examples=12, deadline=None)
@given(
    which=st.sampled_from(["rate", "shrink", "indefinite", "knot", "gain_rate", "gains"]),
    k=st.integers(0, 3),
)
def test_a_perturbed_certificate_is_caught(which: str, k: int) -> None:
    sched, cert = _valid_cert()
    w = cert.w_knots.copy()
    if which == "rate":
        rc = _recheck(sched, cert, rate=1.05 * cert.floquet_rate)  # no certificate can prove it
    elif which == "shrink":
        w[k] *= 1e-3
        if k == 0:
            w[-1] = w[0]
        rc = _recheck(sched, cert, w_knots=w)
    elif which == "indefinite":
        ev, v = np.linalg.eigh(w[k])
        ev[0] = -abs(ev[0])
        w[k] = (v * ev) @ v.T
        rc = _recheck(sched, cert, w_knots=w)
    elif which == "knot":
        knots = np.delete(cert.knot_times, k + 1)  # a switching time is no longer a knot
        rc = _recheck(sched, cert, knot_times=knots, w_knots=np.delete(w, k + 1, axis=0))
    elif which == "gain_rate":
        rc = _recheck(sched, cert, gain_rate=1.05 * cert.floquet_rate)
    else:  # the same matrices checked against other gains
        rc = recheck_full_state(
            sched, 0.3, 0.6, form=cert.form, knot_times=cert.knot_times, w_knots=w, rate=cert.rate
        )
    assert not rc.valid
    assert rc.failures
    assert math.isnan(rc.rate) and math.isnan(rc.kappa1)


def _dense_norms(a_mat, h, left, right, points=4001):
    s = np.linspace(0.0, h, points)
    step = sla.expm(a_mat * (s[1] - s[0]))
    ys = np.empty((points, *right.shape))
    ys[0] = right
    for j in range(1, points):
        ys[j] = step @ ys[j - 1]
    return s, np.linalg.norm(ys if left is None else left @ ys, ord=2, axis=(1, 2))


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 100_000),
    h=st.floats(0.05, 2.0),
    rotation=st.floats(0.0, 30.0),
    shape=st.sampled_from(["decay", "gain"]),
    refine=st.sampled_from(["sup", "integral", "both"]),
)
def test_the_recheck_enclosure_bounds_the_norm_it_encloses(
    seed, h, rotation, shape, refine
) -> None:
    """sup and integral of ||L e^{As} R|| are bounded even on coarse cells (rel_tol 0.5),
    whichever of the two drives the refinement."""
    from fleetsync.verify.recheck import enclose

    left, right, a_mat = _enclosure_case(seed, rotation, shape)
    sup, integral = enclose(a_mat, h, left, right, rel_tol=0.5, refine=refine)
    s, vals = _dense_norms(a_mat, h, left, right)
    assert sup >= vals.max() * (1 - 1e-9)
    assert integral >= np.trapezoid(vals, s) * (1 - 1e-6)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 100_000),
    h=st.floats(0.05, 2.0),
    rotation=st.floats(0.0, 30.0),
    shape=st.sampled_from(["decay", "gain"]),
    rel_tol=st.sampled_from([0.02, 0.005]),
)
def test_the_adaptive_enclosure_of_the_sup_is_within_its_tolerance(
    seed, h, rotation, shape, rel_tol
) -> None:
    """The branch and bound stops only when its bound is within rel_tol of a sampled value:
    it is never looser than (1 + rel_tol) x the true sup (a dense grid: at an interior
    maximum its error is second order), however wide it leaves the cells far below it."""
    from fleetsync.verify.recheck import enclose

    left, right, a_mat = _enclosure_case(seed, rotation, shape)
    sup, _ = enclose(a_mat, h, left, right, rel_tol=rel_tol, refine="sup")
    _, vals = _dense_norms(a_mat, h, left, right, points=20001)
    assert vals.max() * (1 - 1e-9) <= sup <= vals.max() * (1 + rel_tol) * (1 + 1e-5)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 100_000),
    h=st.floats(0.05, 12.0),
    scale=st.floats(0.1, 20.0),
    weighted=st.booleans(),
)
def test_the_gramian_bound_holds_for_the_worst_input_direction(seed, h, scale, weighted) -> None:
    """G = int e^{As} B B^T e^{A^T s} (Van Loan and doubling) matches quadrature, and
    sqrt(h lambda_max(L G L^T)) bounds ||L int e^{A(h-s)} B alpha|| for the alpha aligned with
    the top direction u, whose response is int ||B^T e^{A^T s} L^T u|| (Cauchy-Schwarz)."""
    from scipy.integrate import quad_vec

    from fleetsync.verify.recheck import _forced_bound, forced_gramian

    rng = np.random.default_rng(seed)
    m, r = 4, 2
    a_mat = scale * rng.standard_normal((m, m)) / 2 - 0.5 * np.eye(m)
    b_mat = rng.standard_normal((m, r))
    assume(np.linalg.eigvals(a_mat * h).real.max() < 30)  # e^{Ah} representable
    left = None
    if weighted:
        w = rng.standard_normal((m, m))
        left = w @ w.T + 0.1 * np.eye(m)
    gram, err = forced_gramian(a_mat, h, b_mat)
    reference, _ = quad_vec(
        lambda s: sla.expm(a_mat * s) @ b_mat @ b_mat.T @ sla.expm(a_mat.T * s), 0.0, h,
        epsrel=1e-10, epsabs=0.0,
    )  # fmt: skip
    np.testing.assert_allclose(gram, reference, rtol=1e-7, atol=1e-9 * np.abs(reference).max())
    bound = _forced_bound(gram, err, h, left)
    lmat = np.eye(m) if left is None else left
    u = np.linalg.eigh(lmat @ gram @ lmat.T)[1][:, -1]
    s = np.linspace(0.0, h, 2001)
    step = sla.expm(a_mat.T * (s[1] - s[0]))
    v, vals = lmat.T @ u, []
    for _ in s:
        vals.append(np.linalg.norm(b_mat.T @ v))
        v = step @ v
    assert bound >= np.trapezoid(vals, s) * (1 - 1e-4)


def _enclosure_case(seed: int, rotation: float, shape: str):
    rng = np.random.default_rng(seed)
    m = 3
    a_mat = rng.standard_normal((m, m)) + rotation * np.array(
        [[0, 1, 0], [-1, 0, 0], [0, 0, 0]]
    )  # fast rotation: the norm oscillates between grid points
    w = rng.standard_normal((m, m))
    w = w @ w.T + 0.05 * np.eye(m)
    ev, v = np.linalg.eigh(w)
    if shape == "decay":  # ||e^{As} W^{-1/2}||, the kappa1 integrand
        left, right = None, (v / np.sqrt(ev)) @ v.T
    else:  # ||W^{1/2} e^{As} B||, the kappa2 integrand
        left, right = (v * np.sqrt(ev)) @ v.T, rng.standard_normal((m, 2))
    return left, right, a_mat


def test_a_periodic_pwl_gain_certificate_whose_w_jumps_up_at_the_period_is_rejected() -> None:
    sched = LaplacianSchedule.from_adjacency([0.0, 1.0], np.ones((1, 4, 4)), "periodic")
    cert = certify_full_state(sched, 1.5, 3.6, form="pwl")
    assert cert.valid and cert.gain_form == "pwl"
    wg = cert.w_gain_knots.copy()
    args = dict(form="pwl", knot_times=cert.knot_times, w_knots=cert.w_knots, rate=cert.rate)
    claim = GainClaim(cert.gain_rate, wg.copy(), "pwl")
    assert recheck_full_state(sched, 1.5, 3.6, gain=claim, **args).valid
    wg[-1] = 0.5 * wg[0]  # V would drop by half along the period and jump back up at its end
    rc = recheck_full_state(sched, 1.5, 3.6, gain=GainClaim(cert.gain_rate, wg, "pwl"), **args)
    assert not rc.valid
    assert any("gain certificate, periodic closure" in f for f in rc.failures)


@settings(max_examples=4, deadline=None)
@given(
    duration=st.sampled_from([5000.0, 800.0]),
    b=st.floats(5.0, 10.0),
    second=st.booleans(),
)
def test_a_long_interval_gets_an_answer_that_bounds_the_exact_flow(duration, b, second) -> None:
    """One 5000 s interval (n = 2, a = 1, b = 10) raised LinAlgError (inf/NaN) in the Lyapunov
    solve: e^{lambda h} overflowed. Now long intervals are split, and the answer is checked
    against the exact transition matrices."""
    lap = laplacian(np.array([[0, 1], [1, 0]]))
    if second:  # a short blackout after the long interval
        sched = LaplacianSchedule(
            np.array([0.0, duration, duration + 1.0]), np.array([lap, 0 * lap]), "periodic"
        )
    else:
        sched = LaplacianSchedule(np.array([0.0, duration]), lap[None], "periodic")
    cert = certify_full_state(sched, 1.0, b)
    assert cert.valid, cert.reason
    assert cert.rate > 0.0 and math.isfinite(cert.kappa1) and math.isfinite(cert.kappa2)
    assert cert.rate <= cert.floquet_rate * (1 + 1e-9) + 1e-12
    # the Floquet rate of the exact monodromy (scaled products: no underflow)
    phi_log = 0.0
    phi = np.eye(3)
    for lp, h in zip(sched.laplacians, sched.durations, strict=True):
        pieces = math.ceil(h)
        step = sla.expm(_a_matrix(lp, 1.0, b) * (h / pieces))
        for _ in range(pieces):
            phi = step @ phi
            s = np.abs(phi).max()
            phi /= s
            phi_log += math.log(s)
    exact = -(math.log(np.abs(np.linalg.eigvals(phi)).max()) + phi_log) / sched.period
    assert cert.floquet_rate == pytest.approx(exact, rel=1e-6)
    _check_bound(sched, 1.0, b, cert, seed=3, periods=2, dt=duration / 400)
