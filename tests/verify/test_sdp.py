"""SDP and transition-matrix certificates: engine pieces, structure, and the paper's all-to-all case."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from fleetsync.coordination.graphs import laplacian, q_matrix
from fleetsync.coordination.law import error_dynamics_matrix
from fleetsync.verify import sdp
from fleetsync.verify.certificate import LaplacianSchedule
from fleetsync.verify.paper_bounds import paper_bounds
from fleetsync.verify.sdp_full import FullStateOptions, certify_full_state, invariant_blocks
from fleetsync.verify.sdp_reduced import ReducedOptions, certify_reduced

N8_ALL = LaplacianSchedule.from_adjacency([0.0, 1.0], np.ones((1, 8, 8)), "periodic")


def _ring(n: int, hops: int = 1) -> np.ndarray:
    adj = np.zeros((n, n))
    for i in range(n):
        for h in range(1, hops + 1):
            adj[i, (i + h) % n] = adj[(i + h) % n, i] = 1.0
    return adj


def _random_schedule(seed: int, n: int, s: int, p: float = 0.5) -> LaplacianSchedule:
    rng = np.random.default_rng(seed)
    adj = []
    for _ in range(s):
        a = np.triu((rng.random((n, n)) < p).astype(float), 1)
        adj.append(a + a.T)
    adj[0] = np.ones((n, n))  # keeps the union connected
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.2, 0.6, s))])
    return LaplacianSchedule.from_adjacency(t, np.array(adj), "periodic")


def _block_system(seed: int, n: int, closure: str = "periodic") -> sdp.PiecewiseSystem:
    """The first invariant block of a random schedule (gains 1.5, 3.0) as a piecewise system."""
    sched = _random_schedule(seed, n, 3)
    q = q_matrix(n)
    blk = invariant_blocks(q @ sched.laplacians @ q.T)[0]
    a_seg = np.array([blk.a_matrix(s, 1.5, 3.0) for s in range(sched.num_intervals)])
    a_term = a_seg[-1] if closure == "terminal" else None
    return sdp.PiecewiseSystem(sched.switch_times, a_seg, closure, a_term)


# ---------------------------------------------------------------- the paper's all-to-all case


def test_paper_all_to_all_sdp_certifies_the_true_rate_where_the_chain_fails() -> None:
    a, b = 1.5, 3.6
    # the true rate of the error dynamics: eigenvalues of s^2 + b s + a n = 0
    true_rate = -np.linalg.eigvals(error_dynamics_matrix(np.ones((8, 8)), a, b)).real.max()
    assert true_rate == pytest.approx(1.8)
    assert not paper_bounds(a, b, 8, 1.0, 1.0).valid
    assert not certify_reduced(N8_ALL, a, b).valid  # the chain fails with SDP constants too
    for form in ("sampled", "pwl"):
        cert = certify_full_state(N8_ALL, a, b, form=form)
        assert cert.valid, cert.reason
        assert cert.recheck.valid
        assert 0.9 * true_rate <= cert.rate <= true_rate
        assert cert.floquet_rate == pytest.approx(true_rate, rel=1e-9)
        assert 1.0 <= cert.kappa1 < 5.0
        assert 0.0 < cert.kappa2 < 1.0
        assert cert.block_sizes == (2, 1)  # n - 1 identical 2x2 blocks certified once, + mean


def test_full_state_certificate_lifts_to_original_coordinates() -> None:
    cert = certify_full_state(N8_ALL, 1.5, 3.6)
    w = cert.w_knots
    assert w.shape == (2, 15, 15)
    a_mat = error_dynamics_matrix(np.ones((8, 8)), 1.5, 3.6)
    # the sampled condition over the one interval, in the original coordinates [xi; z]
    f = sla.expm(a_mat * 1.0)
    gap = w[0] - np.exp(2 * cert.rate * 1.0) * f.T @ w[1] @ f
    assert np.linalg.eigvalsh(gap)[0] >= -1e-12 * np.abs(w[0]).max()
    assert np.allclose(w[0], w[1])  # periodic closure
    d = cert.to_dict()
    assert d["full_valid"] is True and d["full_recheck_valid"] is True
    assert d["full_rate_fraction_of_floquet"] > 0.9


def test_sdp_tightens_the_transition_matrix_certificate() -> None:
    sched = _random_schedule(3, 4, 6)
    lyap = certify_full_state(sched, 1.5, 3.6, engine="lyapunov", with_gain=False)
    tight = certify_full_state(sched, 1.5, 3.6, engine="sdp", with_gain=False)
    assert lyap.valid and tight.valid
    assert tight.engine == "sdp" and lyap.engine == "lyapunov"
    assert tight.rate >= lyap.rate * 0.999
    # at a common rate the SDP's transient constant is no worse
    rate = 0.8 * lyap.floquet_rate
    lyap = certify_full_state(sched, 1.5, 3.6, engine="lyapunov", rate=rate, with_gain=False)
    tight = certify_full_state(sched, 1.5, 3.6, engine="sdp", rate=rate, with_gain=False)
    assert lyap.valid and tight.valid
    assert tight.kappa1 <= lyap.kappa1 * 1.01


def test_fixed_rate_and_unreachable_rate() -> None:
    sched = _random_schedule(5, 4, 4)
    top = certify_full_state(sched, 1.0, 2.0, with_gain=False).floquet_rate
    half = certify_full_state(sched, 1.0, 2.0, rate=0.5 * top, with_gain=False)
    assert half.valid and half.rate == pytest.approx(0.5 * top, rel=1e-6)
    over = certify_full_state(sched, 1.0, 2.0, rate=1.01 * top)
    assert not over.valid and "not below" in over.reason


def test_never_connected_network_has_no_certificate() -> None:
    adj = np.zeros((2, 4, 4))
    adj[0, 0, 1] = adj[0, 1, 0] = 1.0
    adj[1, 2, 3] = adj[1, 3, 2] = 1.0  # the union is two components: PE fails
    sched = LaplacianSchedule.from_adjacency([0.0, 0.5, 1.0], adj)
    cert = certify_full_state(sched, 1.0, 2.0)
    assert not cert.valid and "Floquet" in cert.reason
    red = certify_reduced(sched, 1.0, 2.0)
    assert not red.valid and not red.p_valid


def test_terminal_schedule_with_disconnected_final_graph_fails() -> None:
    adj = np.ones((2, 4, 4))
    adj[1] = 0.0
    sched = LaplacianSchedule.from_adjacency([0.0, 1.0, 2.0], adj, "terminal")
    assert not certify_full_state(sched, 1.0, 2.0).valid
    # the same graphs repeated periodically are PE
    periodic = LaplacianSchedule.from_adjacency([0.0, 1.0, 2.0], adj, "periodic")
    assert certify_full_state(periodic, 1.0, 2.0).valid


# -------------------------------------------------------------------------------- structure


def test_all_to_all_with_blackouts_is_one_merged_2x2_block() -> None:
    n = 6
    lbar = q_matrix(n) @ laplacian(np.array([np.ones((n, n)), np.zeros((n, n))])) @ q_matrix(n).T
    blocks = invariant_blocks(lbar)
    assert len(blocks) == 1 and blocks[0].d == 1 and len(blocks[0].bases) == n - 1


def test_circulant_graphs_commute_and_split_into_scalar_blocks() -> None:
    n = 8
    q = q_matrix(n)
    lbar = q @ laplacian(np.array([_ring(n, 1), _ring(n, 2), np.zeros((n, n))])) @ q.T
    blocks = invariant_blocks(lbar)
    assert all(blk.d == 1 for blk in blocks)
    assert sum(len(blk.bases) for blk in blocks) == n - 1
    assert len(blocks) < n - 1  # the ring spectra repeat: copies are merged


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(3, 7), s=st.integers(1, 4))
def test_blocks_are_an_orthonormal_invariant_decomposition(seed: int, n: int, s: int) -> None:
    rng = np.random.default_rng(seed)
    q = q_matrix(n)
    kind = seed % 4
    mirror = np.eye(n)[::-1]  # the relabelling i -> n - 1 - i
    mats = []
    for _ in range(s):
        if kind in (0, 3):  # random graphs: generally nothing to split
            a = np.triu((rng.random((n, n)) < 0.5).astype(float), 1)
            a = a + a.T
            # kind 3: every graph symmetric under the mirror, generally not commuting: only
            # the commutant (the mirror's eigenspaces, at least) splits them
            mats.append(np.maximum(a, mirror @ a @ mirror) if kind == 3 else a)
        elif kind == 1:  # circulant: commuting
            mats.append(_ring(n, int(rng.integers(1, n // 2 + 1))) * rng.uniform(0.5, 2))
        else:  # all-to-all or nothing
            mats.append(np.ones((n, n)) * float(rng.integers(0, 2)))
    lbars = q @ laplacian(np.array(mats)) @ q.T
    blocks = invariant_blocks(lbars)
    if kind == 3:  # split into at least two invariant subspaces (blocks or copies)
        assert sum(len(blk.bases) for blk in blocks) >= 2
    u = np.hstack([b for blk in blocks for b in blk.bases])
    assert u.shape == (n - 1, n - 1)
    assert np.allclose(u.T @ u, np.eye(n - 1), atol=1e-9)
    for blk in blocks:
        for basis in blk.bases:
            for s_i, lb in enumerate(lbars):
                # invariant, and the copy's restriction is the block's
                assert np.allclose(lb @ basis, basis @ (basis.T @ lb @ basis), atol=1e-8)
                assert np.allclose(basis.T @ lb @ basis, blk.lbars[s_i], atol=1e-8)


# ---------------------------------------------------------------------------- engine pieces


def test_floquet_rate_of_a_constant_system_is_its_spectral_abscissa() -> None:
    a_mat = np.array([[0.0, 1.0], [-4.0, -1.0]])
    system = sdp.PiecewiseSystem(np.array([0.0, 0.3, 1.0]), np.array([a_mat, a_mat]), "periodic")
    assert sdp.floquet_rate(system) == pytest.approx(0.5, rel=1e-10)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), frac=st.floats(0.05, 0.95))
def test_transition_matrix_certificate_satisfies_its_knot_lmis(seed: int, frac: float) -> None:
    system = _block_system(seed, 4)
    f = sdp.transition_matrices(system)
    rate = frac * sdp.floquet_rate(system, f)
    qk = system.steps[:, None, None] * np.eye(system.m)[None]
    w = sdp.sampled_lyapunov(f, system.steps, rate, qk, "periodic")
    assert w is not None
    for k in range(system.num_intervals):
        gap = w[k] - np.exp(2 * rate * system.steps[k]) * f[k].T @ w[k + 1] @ f[k]
        assert np.linalg.eigvalsh(gap)[0] > 0
    assert np.all(sdp.sampled_rates(f, system.steps, w, "periodic") >= rate)


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    frac=st.floats(0.05, 0.95),
    probe=st.floats(0.0, 2.0),
    closure=st.sampled_from(["periodic", "terminal"]),
)
def test_the_cholesky_test_of_the_knot_lmis_agrees_with_the_rates_they_prove(
    seed: int, frac: float, probe: float, closure: str
) -> None:
    """sampled_lmis_hold(W, rate) is min(sampled_rates(W)) >= rate, away from equality."""
    system = _block_system(seed, 4, closure)
    a_term = system.a_terminal
    f = sdp.transition_matrices(system)
    rate = frac * sdp.floquet_rate(system, f)
    assume(rate > 1e-3)
    qk = system.steps[:, None, None] * np.eye(system.m)[None]
    w = sdp.sampled_lyapunov(f, system.steps, rate, qk, closure, a_term)
    assert w is not None
    proved = float(sdp.sampled_rates(f, system.steps, w, closure, a_term).min())
    asked = probe * proved
    assume(abs(asked - proved) > 1e-6 * max(proved, 1.0))
    assert sdp.sampled_lmis_hold(f, system.steps, w, asked, closure, a_term) == (asked < proved)


@settings(max_examples=30, deadline=None)
@given(m=st.integers(1, 5), seed=st.integers(0, 10_000))
def test_svec_is_an_isometry_that_smat_inverts(m: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    x, y = rng.standard_normal((2, m, m))
    x, y = x + x.T, y + y.T
    assert np.allclose(sdp.smat(sdp.svec(x), m), x)
    assert sdp.svec(x) @ sdp.svec(y) == pytest.approx(np.trace(x @ y))


def _cvxpy_optimum(system: sdp.PiecewiseSystem, kind: str, rate: float) -> float:
    """The same SDP written independently in cvxpy: its optimal t (or sigma), or inf."""
    import cvxpy as cp

    k_int, m = system.num_intervals, system.m
    periodic = system.closure == "periodic"
    nvar = k_int if periodic else k_int + 1
    w = [cp.Variable((m, m), symmetric=True) for _ in range(nvar)]
    t = cp.Variable()
    eye = np.eye(m)
    cons = [wk >> eye for wk in w]
    f = sdp.transition_matrices(system)
    b_mat = np.vstack([np.zeros((m - m // 2, m // 2)), -np.eye(m // 2)])

    def lmi(lyap: cp.Expression, we: cp.Variable) -> cp.Constraint:
        if kind != "gain":
            return lyap << -1e-6 * eye
        wb = we @ b_mat
        big = cp.bmat([[lyap, wb], [wb.T, -t * np.eye(m // 2)]])
        return big << -1e-7 * np.eye(m + m // 2)

    for k in range(k_int):
        nxt = w[(k + 1) % nvar]
        ak, hk = system.a_mats[k], system.steps[k]
        if kind == "sampled":
            cons.append(w[k] - np.exp(2 * rate * hk) * (f[k].T @ nxt @ f[k]) >> 1e-6 * eye)
            continue
        for we in (w[k], nxt):
            cons.append(lmi((nxt - w[k]) / hk + ak.T @ we + we @ ak + 2 * rate * we, we))
    if not periodic:
        at, wt = system.terminal_matrix, w[-1]
        cons.append(lmi(at.T @ wt + wt @ at + 2 * rate * wt, wt))
    if kind == "sampled":
        cons.append(w[0] << t * eye)
    elif kind == "pwl":
        cons += [wk << t * eye for wk in w]
    prob = cp.Problem(cp.Minimize(t), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return math.nan  # no verdict
    if prob.status == "infeasible":
        return math.inf
    return float(t.value) if prob.status == "optimal" else math.nan


@settings(max_examples=10, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    kind=st.sampled_from(["sampled", "pwl", "gain"]),
    closure=st.sampled_from(["periodic", "terminal"]),
    frac=st.floats(0.1, 0.6),
)
def test_sdps_assembled_for_clarabel_match_the_same_sdp_written_in_cvxpy(
    seed: int, kind: str, closure: str, frac: float
) -> None:
    """The conic data built directly for Clarabel are the LMIs of the docstrings, at every rate."""
    system = _block_system(seed, 3, closure)
    rate = frac * sdp.floquet_rate(system)
    assume(rate > 1e-3)  # a disconnected final graph of a terminal schedule: no decay to certify
    m = system.m
    if kind == "sampled":
        w = sdp.SampledSDP(system, sdp.transition_matrices(system)).solve(rate)
        ours = math.inf if w is None else float(np.linalg.eigvalsh(w[0])[-1])
    elif kind == "pwl":
        w = sdp.PwlSDP(system).solve(rate)
        ours = math.inf if w is None else float(np.linalg.eigvalsh(w)[:, -1].max())
    else:
        b_mat = np.vstack([np.zeros((m - m // 2, m // 2)), -np.eye(m // 2)])
        got = sdp.PwlGainSDP(system, b_mat).solve(rate)
        ours = math.inf if got is None else got[1]
    theirs = _cvxpy_optimum(system, kind, rate)
    assume(not math.isnan(theirs))  # cvxpy's own solve inaccurate: nothing to compare with
    if math.isinf(theirs):
        assert math.isinf(ours)
    else:
        assert ours == pytest.approx(theirs, rel=2e-3, abs=1e-5)


def test_one_assembled_sdp_is_solved_at_many_rates() -> None:
    a_mat = np.array([[0.0, 1.0], [-2.0, -1.5]])
    system = sdp.PiecewiseSystem(np.array([0.0, 0.5, 1.0]), np.array([a_mat, a_mat]), "periodic")
    f = sdp.transition_matrices(system)
    solver = sdp.SampledSDP(system, f)
    w1, w2 = solver.solve(0.2), solver.solve(0.6)
    assert w1 is not None and w2 is not None
    assert np.all(sdp.sampled_rates(f, system.steps, w1, "periodic") >= 0.2)
    assert np.all(sdp.sampled_rates(f, system.steps, w2, "periodic") >= 0.6)
    assert solver.solve(0.76) is None  # above the true rate 0.75 no certificate exists


def test_schedule_validation_names_the_problem() -> None:
    lap = laplacian(np.ones((2, 3, 3)))
    with pytest.raises(ValueError, match="start at 0"):
        LaplacianSchedule(np.array([1.0, 2.0, 3.0]), lap)
    with pytest.raises(ValueError, match="strictly increasing"):
        LaplacianSchedule(np.array([0.0, 2.0, 1.0]), lap)
    with pytest.raises(ValueError, match="shape"):
        LaplacianSchedule(np.array([0.0, 1.0]), lap)
    directed = lap.copy()
    directed[0, 0, 1] -= 0.5
    directed[0, 0, 0] += 0.5
    with pytest.raises(ValueError, match="symmetric"):
        LaplacianSchedule(np.array([0.0, 1.0, 2.0]), directed)
    with pytest.raises(ValueError, match="closure"):
        LaplacianSchedule(np.array([0.0, 1.0, 2.0]), lap, "forever")
    with pytest.raises(ValueError, match="form"):
        certify_full_state(N8_ALL, 1.5, 3.6, form="spline")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="b must"):
        certify_full_state(N8_ALL, 1.5, -3.6)
    with pytest.raises(ValueError, match="kappa1_max"):
        certify_full_state(N8_ALL, 1.5, 3.6, kappa1_max=0.5)


def test_both_certificates_check_their_options_with_one_message_per_problem() -> None:
    for make in (FullStateOptions, ReducedOptions):
        with pytest.raises(ValueError) as err:
            make(form="pwl", engine="lyapunov")
        assert (
            str(err.value)
            == "engine='lyapunov' gives sampled certificates only; use form='sampled'"
        )
        with pytest.raises(ValueError, match="subdivisions must be an integer >= 1, got 0"):
            make(subdivisions=0)
    for certify in (certify_full_state, certify_reduced):
        with pytest.raises(ValueError, match=r"a must be finite and > 0, got -1\.5"):
            certify(N8_ALL, -1.5, 3.6)
        with pytest.raises(TypeError, match="unexpected keyword argument 'engines'"):
            certify(N8_ALL, 1.5, 3.6, engines="sdp")
    with pytest.raises(ValueError, match="sdp_knots"):
        FullStateOptions(sdp_knots=0)


def test_keywords_replace_the_fields_of_the_option_object() -> None:
    sched = _random_schedule(5, 4, 3)
    opts = FullStateOptions(engine="lyapunov", with_gain=False, envelope=())
    by_object = certify_full_state(sched, 1.5, 3.6, opts)
    by_keywords = certify_full_state(
        sched, 1.5, 3.6, engine="lyapunov", with_gain=False, envelope=()
    )
    assert by_object.engine == "lyapunov" and math.isnan(by_object.kappa2)
    assert (by_object.rate, by_object.kappa1) == (by_keywords.rate, by_keywords.kappa1)
    pinned = certify_full_state(sched, 1.5, 3.6, opts, rate=0.5 * by_object.rate)
    assert pinned.rate == pytest.approx(0.5 * by_object.rate, rel=1e-6)
    assert opts.rate is None  # the object itself is not changed


def test_reduced_certificate_constants_bound_p_between_knots() -> None:
    sched = _random_schedule(11, 4, 3)
    cert = certify_reduced(sched, 1.0, 10.0)
    assert cert.p_valid and cert.recheck.valid
    # P(t) between knots follows P' = -F P - P F - c3 I from the next knot: sample it densely
    q = q_matrix(4)
    c1, c2, c3 = cert.chain.c1, cert.chain.c2, cert.chain.c3
    ratio = 1.0 / 10.0
    for k in range(sched.num_intervals):
        f = -ratio * q @ sched.laplacians[k] @ q.T
        h = sched.durations[k]
        p_next = cert.p_knots[k + 1]
        for tau in np.linspace(0.0, h, 15):
            e = sla.expm(f * tau)
            g = sdp.symmetric_gram_integral(f, tau, np.eye(3)) if tau > 0 else np.zeros((3, 3))
            p_t = e @ p_next @ e + c3 * g
            ev = np.linalg.eigvalsh(p_t)
            assert c1 * (1 - 1e-9) <= ev[0] and ev[-1] <= c2 * (1 + 1e-9)
    assert math.isfinite(cert.chain.kappa1)


def test_schedule_from_samples_merges_held_samples() -> None:
    n = 3
    full, empty = np.ones((n, n)), np.zeros((n, n))
    times = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    hist = np.array([full, full, empty, empty, full, full])
    sched = LaplacianSchedule.from_samples(times, hist, "terminal")
    assert np.allclose(sched.switch_times, [0.0, 0.2, 0.4, 0.5])
    assert np.allclose(sched.laplacians[1], 0.0)
    assert np.allclose(sched.laplacians[0], sched.laplacians[2])
    with pytest.raises(ValueError, match="adjacency_history"):
        LaplacianSchedule.from_samples(times, hist[:-1])


def test_the_full_state_certificate_reports_each_phase_it_runs() -> None:
    """progress(text) names the block, the rates tried, the gain certificate and the re-check."""
    sched = LaplacianSchedule.from_adjacency(
        [0.0, 0.4, 1.0], np.array([np.ones((4, 4)), np.eye(4)[[1, 0, 3, 2]]]), "periodic"
    )
    seen: list[str] = []
    cert = certify_full_state(sched, 1.5, 3.6, progress=seen.append)
    assert cert.valid
    assert any(t.startswith("block 1 of ") and "rate" in t for t in seen)
    assert any(t.startswith("gain certificate") for t in seen)
    assert any(t.startswith("independent re-check on 2 intervals (7 states)") for t in seen)
    assert any(t.endswith("(try 1)") for t in seen)  # each rate the search tries is shown


def _random_periodic(n: int, k: int, seed: int) -> LaplacianSchedule:
    rng = np.random.default_rng(seed)
    adj = np.triu((rng.random((k, n, n)) < 0.3).astype(float), 1)
    adj = adj + np.swapaxes(adj, 1, 2)
    adj[3::10] = 0.0  # blackouts
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.2, k))])
    return LaplacianSchedule.from_adjacency(times, adj, "periodic")


def test_auto_falls_back_to_the_sdp_on_a_poor_block_only_when_that_sdp_is_affordable(
    monkeypatch,
) -> None:
    """Lyapunov reaches 0.93 of the top on this block; the SDP fallback lifts it, unless the
    SDP is larger than SDP_FALLBACK_MAX_SIZE (one Clarabel iteration could outlast the budget)."""
    import fleetsync.verify.sdp_full as sdp_full

    sched = _random_periodic(8, 20, 2015)
    seen: list[str] = []
    cert = certify_full_state(sched, 1.5, 3.6, sdp_max_size=0.0, envelope=(), progress=seen.append)
    assert cert.valid and any(note.startswith("fallback: block") for note in cert.notes)
    assert any("SDP on" in t for t in seen)
    monkeypatch.setattr(sdp_full, "SDP_FALLBACK_MAX_SIZE", 1.0)
    seen.clear()
    capped = certify_full_state(
        sched, 1.5, 3.6, sdp_max_size=0.0, envelope=(), progress=seen.append
    )
    assert capped.valid and not any("fallback" in note for note in capped.notes)
    assert not any("SDP on" in t for t in seen)
    assert capped.rate < cert.rate


@settings(max_examples=50, deadline=None)
@given(st.floats(0.05, 40.0), st.floats(1e-3, 60.0), st.integers(0, 2**31 - 1))
def test_the_gram_integral_is_exact_on_short_and_long_intervals(rate, t, seed) -> None:
    # G(t) = int_0^t e^{A^T s} e^{A s} ds = X - e^{A^T t} X e^{A t}, A^T X + X A = -I, for a
    # stable A whose fastest mode is -rate: Van Loan on the whole interval formed e^{-A^T t},
    # which overflowed once rate t passed ~700
    rng = np.random.default_rng(seed)
    a = -np.diag([rate, 1.0, 0.2]) + 0.1 * rng.standard_normal((3, 3))
    assume(np.linalg.eigvals(a).real.max() < -0.05)
    x = sla.solve_continuous_lyapunov(a.T, -np.eye(3))
    e = sla.expm(a * t)
    exact = x - e.T @ x @ e
    g = sdp.symmetric_gram_integral(a, t, np.eye(3))
    assert np.all(np.isfinite(g))
    assert np.allclose(g, exact, rtol=1e-8, atol=1e-12 * np.abs(x).max())


def test_a_fast_block_held_long_is_certified() -> None:
    # 30 vehicles linked all-to-all for one 30 s interval: (a/b) n = 25 1/s. The overflow
    # made SDP (28) report "not exponentially stable" for the most connected network there is
    n = 30
    schedule = LaplacianSchedule(np.array([0.0, 30.0]), laplacian(np.ones((n, n)))[None])
    cert = certify_reduced(schedule, 3.0, 3.6)
    assert cert.p_valid and cert.recheck.valid, cert.reason


def test_a_critically_damped_terminal_block_near_its_rate_gives_no_scipy_warning() -> None:
    """A_T = [[0, 1], [-1, -2]] (b^2 = 4 a lambda: a double eigenvalue -1, from a lossy fuzzed
    mission) probed 1e-6 below its rate: scipy warned that trsyl perturbed the nearly
    defective pair, on the user's terminal. The knots returned, if any, are positive definite."""
    import warnings

    a_term = np.array([[0.0, 1.0], [-0.9999999999999999, -2.0]])
    steps = np.array([0.5])
    transitions = sla.expm(a_term * steps[0])[None]
    q = steps[:, None, None] * np.eye(2)[None]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        w = sdp.sampled_lyapunov(
            transitions, steps, 0.9999989850988537, q, "terminal", a_term, np.diag([1.0, 0.1])
        )
    assert w is None or np.all(np.linalg.eigvalsh(w)[:, 0] > 0)
