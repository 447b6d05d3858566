"""The re-check in block coordinates (verify/recheck_blocks.py) against independent truths.

- its transform's defects (||S S^T - I||, ||S A S^{-1} - D||) against exact rational
  arithmetic (fractions), on transforms deliberately made non-orthogonal in a way the computed residual
  S A S^T - D does not see (so dropping the S^{-1} - S^T allowance fails);
- the perturbation allowances (``recheck.drift``, the proved rate of a perturbed system)
  against exact transition matrices (scipy.linalg.expm) of A + E for the worst-aligned E;
- the PWL and terminal allowances and the gain LMI's kappa2 against A + E for the worst E;
- certificates of commuting schedules (all-to-all, blackouts, circulant graphs), re-checked in
  block coordinates: their kappa1, kappa2 and rate bound the exact flow, and agree with the
  re-check in the original coordinates; a tampered block claim is caught.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.coordination.graphs import laplacian, q_matrix
from fleetsync.verify import recheck, recheck_blocks
from fleetsync.verify.certificate import LaplacianSchedule
from fleetsync.verify.recheck import (
    BlockKnots,
    GainClaim,
    Perturbation,
    dynamics_matrix,
    recheck_full_state,
)
from fleetsync.verify.recheck_blocks import block_transform, recheck_with_blocks, transform_defects
from fleetsync.verify.sdp_full import certify_full_state

Exact = list[list[Fraction]]


def _exact(x: np.ndarray) -> Exact:
    return [[Fraction(float(v)) for v in row] for row in x]


def _mul(x: Exact, y: Exact) -> Exact:
    return [
        [
            sum((a * b for a, b in zip(row, col, strict=True)), Fraction(0))
            for col in zip(*y, strict=True)
        ]
        for row in x
    ]


def _sub(x: Exact, y: Exact) -> Exact:
    return [[a - b for a, b in zip(r, t, strict=True)] for r, t in zip(x, y, strict=True)]


def _eye(m: int) -> Exact:
    return [[Fraction(int(i == j)) for j in range(m)] for i in range(m)]


def _inverse(x: Exact) -> Exact:
    """Gauss-Jordan in rationals (exact)."""
    m = len(x)
    aug = [row[:] + e for row, e in zip(x, _eye(m), strict=True)]
    for c in range(m):
        piv = next(r for r in range(c, m) if aug[r][c] != 0)
        aug[c], aug[piv] = aug[piv], aug[c]
        inv = 1 / aug[c][c]
        aug[c] = [v * inv for v in aug[c]]
        for r in range(m):
            if r != c and aug[r][c] != 0:
                f = aug[r][c]
                aug[r] = [v - f * p for v, p in zip(aug[r], aug[c], strict=True)]
    return [row[m:] for row in aug]


def _norm_below(x: Exact, bound: float) -> bool:
    """||X||_2 < bound exactly: bound^2 I - X^T X positive definite (rational LDL^T pivots)."""
    m = len(x[0])
    xt = [list(col) for col in zip(*x, strict=True)]
    g = _sub([[Fraction(bound) ** 2 * e for e in row] for row in _eye(m)], _mul(xt, x))
    for c in range(m):
        if g[c][c] <= 0:
            return False
        for r in range(c + 1, m):
            f = g[r][c] / g[c][c]
            g[r] = [v - f * p for v, p in zip(g[r], g[c], strict=True)]
    return True


def _circulant(n: int, hops: tuple[int, ...]) -> np.ndarray:
    adj = np.zeros((n, n))
    for i in range(n):
        for h in hops:
            adj[i, (i + h) % n] = adj[(i + h) % n, i] = 1.0
    return adj


def _graph(kind: str, n: int) -> np.ndarray:
    if kind == "complete":
        return np.ones((n, n)) - np.eye(n)
    if kind == "empty":
        return np.zeros((n, n))
    if kind == "ring":
        return _circulant(n, (1,))
    return _circulant(n, (1, 2))  # ring with chords: commutes with the ring


@st.composite
def commuting_schedules(draw, max_n: int = 7, max_s: int = 5):
    """Switching among circulant graphs (complete, empty, ring, ring with chords): they commute."""
    n = draw(st.integers(3, max_n))
    kinds = draw(
        st.lists(
            st.sampled_from(["complete", "empty", "ring", "chords"]), min_size=1, max_size=max_s
        )
    )
    closure = draw(st.sampled_from(["periodic", "terminal"]))
    if closure == "terminal" and kinds[-1] == "empty":
        kinds[-1] = "ring"
    if all(k == "empty" for k in kinds):
        kinds[0] = "complete"
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    durations = rng.uniform(0.1, 0.6, len(kinds))
    adj = np.array([_graph(k, n) for k in kinds])
    sched = LaplacianSchedule.from_adjacency(np.r_[0.0, np.cumsum(durations)], adj, closure)
    a = draw(st.floats(0.5, 3.0))
    b = draw(st.floats(1.0, 5.0))
    return sched, a, b


# ----------------------------------------------------------------------- the transform


def _skewed(tr_s: np.ndarray, n: int, eps: float) -> np.ndarray:
    """S (I + F), F = eps diag(I_xi, -I_z): F A + A F has no xi-z coupling, F A - A F has.

    The computed S A S^T - D then stays near 2 eps b while S A S^{-1} - D is near 2 eps a n:
    only the allowance for S^{-1} != S^T covers the difference."""
    f = np.diag(np.r_[np.full(n - 1, eps), np.full(n, -eps)])
    return tr_s @ (np.eye(2 * n - 1) + f)


@settings(max_examples=12, deadline=None)
@given(
    n=st.integers(3, 5),
    kind=st.sampled_from(["complete", "ring", "chords"]),
    log_eps=st.floats(-9.0, -4.0),
    a=st.floats(1.0, 3.0),
    b=st.floats(0.05, 0.5),
)
def test_the_transform_defects_bound_the_exact_ones(n, kind, log_eps, a, b) -> None:
    lap = laplacian(_graph(kind, n))
    sched = LaplacianSchedule(np.array([0.0, 1.0]), lap[None], "terminal")
    tr = block_transform(sched, a, b)
    assert tr is not None
    s = _skewed(tr.s, n, 10.0**log_eps)
    ells = tr.ells[tr.group][:, 0][None]  # (1, n-1): each copy's representative
    eps, delta = transform_defects(s, lap[None], ells, a, b)
    s_x = _exact(s)
    m = 2 * n - 1
    s_t = [list(col) for col in zip(*s_x, strict=True)]
    assert _norm_below(_sub(_mul(s_x, s_t), _eye(m)), eps)
    d = np.zeros((m, m))
    for i in range(n - 1):
        d[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = [[0.0, 1.0], [-a * ells[0, i], -b]]
    d[-1, -1] = -b
    a_x = _exact(dynamics_matrix(lap, a, b, q_matrix(n)))
    assert _norm_below(_sub(_mul(_mul(s_x, a_x), _inverse(s_x)), _exact(d)), float(delta[0]))
    # the orthogonality defect carries to kappa: ||S|| ||S^{-1}|| <= sqrt((1+eps)/(1-eps))
    sv = np.linalg.svd(s, compute_uv=False)
    assert sv[0] / sv[-1] <= math.sqrt((1.0 + eps) / (1.0 - eps)) * (1.0 + 1e-12)


def test_the_transform_of_an_all_to_all_network_is_orthogonal_and_decouples() -> None:
    n = 100
    adj = np.array([_graph("complete", n), _graph("empty", n)])
    sched = LaplacianSchedule.from_adjacency(np.array([0.0, 0.3, 0.4]), adj, "periodic")
    tr = block_transform(sched, 1.5, 3.6)
    assert tr is not None
    assert tr.ells.shape == (1, 2)  # one group: every copy sees n, then 0
    np.testing.assert_allclose(tr.ells[0], [n, 0.0], atol=1e-10)
    assert tr.eps < 1e-11 and tr.delta.max() < 1e-8


def test_laplacians_that_do_not_commute_get_no_transform() -> None:
    n = 5
    path = np.zeros((n, n))
    for i in range(n - 1):
        path[i, i + 1] = path[i + 1, i] = 1.0
    star = np.zeros((n, n))
    star[0, 1:] = star[1:, 0] = 1.0
    sched = LaplacianSchedule.from_adjacency(np.array([0.0, 0.5, 1.0]), np.array([path, star]))
    assert block_transform(sched, 1.0, 2.0) is None


# ----------------------------------------------------------------- the perturbation bounds


def _worst_perturbations(w: np.ndarray, delta: float) -> list[np.ndarray]:
    """E with ||E|| = delta aligned with W's extreme eigenvectors (largest in the W metric)."""
    _, v = np.linalg.eigh(w)
    lo, hi = v[:, :1], v[:, -1:]
    return [sign * delta * x @ y.T for sign in (1.0, -1.0) for x, y in ((hi, lo), (lo, hi))]


def _stable_pair(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    ell = rng.uniform(0.5, 20.0)
    a_mat = np.array([[0.0, 1.0], [-rng.uniform(0.5, 3.0) * ell, -rng.uniform(1.0, 5.0)]])
    u, _ = np.linalg.qr(rng.standard_normal((2, 2)))
    w = u @ np.diag([1.0, 10.0 ** rng.uniform(-4, 0)]) @ u.T
    return a_mat, 0.5 * (w + w.T)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), h=st.floats(0.05, 0.6), log_delta=st.floats(-5.0, -2.5))
def test_drift_bounds_the_exact_change_of_the_flow(seed, h, log_delta) -> None:
    a_mat, w = _stable_pair(seed)
    delta = 10.0**log_delta
    bound = recheck.drift(a_mat, w, h, delta)
    ev, v = np.linalg.eigh(w)
    root, inv = (v * np.sqrt(ev)) @ v.T, (v / np.sqrt(ev)) @ v.T
    worst = 0.0
    for e in _worst_perturbations(w, delta):
        for tau in np.linspace(0.0, h, 41)[1:]:
            diff = sla.expm((a_mat + e) * tau) - sla.expm(a_mat * tau)
            worst = max(worst, float(np.linalg.norm(root @ diff @ inv, 2)))
    assert worst <= bound


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), h=st.floats(0.05, 0.6), log_delta=st.floats(-5.0, -3.0))
def test_a_perturbed_system_keeps_the_rate_the_allowance_leaves(seed, h, log_delta) -> None:
    """The rate proved for A with ||E|| <= delta is at most the exact rate of every A + E."""
    a_mat, w0 = _stable_pair(seed)
    f = sla.expm(a_mat * h)
    w1 = np.linalg.inv(f).T @ w0 @ np.linalg.inv(f) * math.exp(-1.0 * h)  # rate 0.5 exactly
    w1 = 0.5 * (w1 + w1.T)
    w = np.array([w0, w1])
    delta = 10.0**log_delta
    pert = Perturbation(delta=np.array([delta]), delta_terminal=0.0)
    steps = np.array([h])
    proved = recheck._proved_rate(a_mat[None], steps, w, False, -np.eye(2) * 10.0, pert)
    rates = []
    for e in _worst_perturbations(w0, delta):
        fe = sla.expm((a_mat + e) * h)
        mu = float(sla.eigh(fe.T @ w1 @ fe, w0, eigvals_only=True)[-1])
        rates.append(-math.log(mu) / (2.0 * h))
    assert proved <= min(rates)
    assert proved < recheck._proved_rate(a_mat[None], steps, w, False, -np.eye(2) * 10.0)


# ------------------------------------------------------------------------ end to end


def _flow_check(sched, a, b, cert, seed, periods=2, dt=0.02) -> None:
    """||x(t)|| <= kappa1 e^{-rate t} ||x0|| and the forced response <= kappa2, exact flow."""
    n = sched.n
    m = 2 * n - 1
    rng = np.random.default_rng(seed)
    if sched.closure == "periodic":
        plan = [
            (lap, h)
            for _ in range(periods)
            for lap, h in zip(sched.laplacians, sched.durations, strict=True)
        ]
    else:
        plan = [*zip(sched.laplacians, sched.durations, strict=True), (sched.laplacians[-1], 2.0)]
    x0 = rng.standard_normal(m)
    x, xf, t = x0.copy(), np.zeros(m), 0.0
    worst_free, worst_forced = 0.0, 0.0
    for lap, h in plan:
        steps = max(1, math.ceil(h / dt))
        aug = np.zeros((m + n, m + n))
        aug[:m, :m] = dynamics_matrix(lap, a, b, q_matrix(n))
        aug[:m, m:][n - 1 :] = -np.eye(n)
        e = sla.expm(aug * (h / steps))
        for _ in range(steps):
            alpha = rng.standard_normal(n)
            alpha /= np.linalg.norm(alpha)
            x = e[:m, :m] @ x
            xf = e[:m, :m] @ xf + e[:m, m:] @ alpha
            t += h / steps
            bound = cert.kappa1 * np.linalg.norm(x0) * math.exp(-cert.rate * t)
            worst_free = max(worst_free, float(np.linalg.norm(x)) / bound)
            worst_forced = max(worst_forced, float(np.linalg.norm(xf)) / cert.kappa2)
    assert worst_free <= 1.0 + 1e-9
    assert worst_forced <= 1.0 + 1e-9


def _spy_blocks(monkeypatch) -> list[bool]:
    used: list[bool] = []
    inner = recheck_blocks.recheck_in_blocks

    def spy(*args, **kwargs):
        rc = inner(*args, **kwargs)
        used.append(rc is not None)
        return rc

    monkeypatch.setattr(recheck_blocks, "recheck_in_blocks", spy)
    return used


@settings(max_examples=25, deadline=None)
@given(net=commuting_schedules(), seed=st.integers(0, 1000))
def test_a_block_rechecked_certificate_bounds_the_exact_flow(net, seed) -> None:
    sched, a, b = net
    with pytest.MonkeyPatch.context() as mp:
        used = _spy_blocks(mp)
        cert = certify_full_state(sched, a, b, engine="lyapunov", envelope=())
    if not cert.valid:
        return
    assert used and all(used)  # commuting: every re-check ran in block coordinates
    _flow_check(sched, a, b, cert, seed)
    # the original coordinates prove the same numbers from the same matrices
    full = recheck_full_state(
        sched, a, b, form=cert.form, knot_times=cert.knot_times, w_knots=cert.w_knots,
        rate=cert.rate, gain=GainClaim(cert.gain_rate, cert.w_gain_knots, cert.gain_form),
    )  # fmt: skip
    assert full.valid
    assert cert.kappa1 == pytest.approx(full.kappa1, rel=2e-2)
    assert cert.kappa2 == pytest.approx(full.kappa2, rel=2e-2)


def _all_to_all_case(n: int = 12):
    adj = np.array([_graph("complete", n), _graph("empty", n), _graph("complete", n)])
    sched = LaplacianSchedule.from_adjacency(np.array([0.0, 0.2, 0.3, 0.5]), adj, "periodic")
    cert = certify_full_state(sched, 1.5, 3.6, engine="lyapunov", envelope=())
    assert cert.valid
    return sched, cert


def _claim(sched, cert, w_full, which):
    """The block form of a lifted W read back through the re-check's own transform."""
    tr = block_transform(sched, 1.5, 3.6)
    w_y = tr.s @ w_full @ tr.s.T  # (K+1, m, m), block-diagonal
    first = int(np.flatnonzero(tr.group == 0)[0])
    blocks = w_y[:, 2 * first : 2 * first + 2, 2 * first : 2 * first + 2]
    return BlockKnots(ells=tr.ells.copy(), w=blocks[None].copy(), mean=w_y[:, -1, -1].copy())


def test_a_claim_read_back_from_w_knots_is_rechecked_in_blocks(monkeypatch) -> None:
    sched, cert = _all_to_all_case()
    used = _spy_blocks(monkeypatch)
    rc = recheck_with_blocks(
        sched, 1.5, 3.6, form="sampled", knot_times=cert.knot_times, w_knots=cert.w_knots,
        rate=cert.rate, blocks=_claim(sched, cert, cert.w_knots, 0),
    )  # fmt: skip
    assert used == [True] and rc.valid
    assert rc.kappa1 == pytest.approx(cert.kappa1, rel=1e-6)


def test_a_tampered_block_claim_is_caught(monkeypatch) -> None:
    """W_1 of the claim (and w_knots, lifted from it) shrunk: V jumps up, the rate fails."""
    sched, cert = _all_to_all_case()
    tr = block_transform(sched, 1.5, 3.6)
    claim = _claim(sched, cert, cert.w_knots, 0)
    w = claim.w.copy()
    w[0, 1] *= 0.5
    bad = BlockKnots(ells=claim.ells, w=w, mean=claim.mean)
    d = np.zeros_like(cert.w_knots)
    for k in range(d.shape[0]):
        blk = np.kron(np.eye(sched.n - 1), w[0, k])
        d[k, :-1, :-1] = blk
        d[k, -1, -1] = claim.mean[k]
    lifted = tr.s.T @ d @ tr.s
    used = _spy_blocks(monkeypatch)
    rc = recheck_with_blocks(
        sched, 1.5, 3.6, form="sampled", knot_times=cert.knot_times, w_knots=lifted,
        rate=cert.rate, blocks=bad,
    )  # fmt: skip
    assert used == [True]
    assert not rc.valid


def test_a_claim_that_does_not_match_w_knots_is_rechecked_in_the_original_coordinates(
    monkeypatch,
) -> None:
    sched, cert = _all_to_all_case()
    claim = _claim(sched, cert, cert.w_knots, 0)
    w = cert.w_knots.copy()
    w[1] *= 0.5  # the stored matrices, not the claim, are what the re-check must judge
    used = _spy_blocks(monkeypatch)
    rc = recheck_with_blocks(
        sched, 1.5, 3.6, form="sampled", knot_times=cert.knot_times, w_knots=w,
        rate=cert.rate, blocks=claim,
    )  # fmt: skip
    assert used == [False]
    assert not rc.valid


@pytest.mark.parametrize("n", [2, 5])
def test_long_intervals_keep_the_rate_of_the_original_coordinates(n) -> None:
    """orbit2's schedule: one graph held 164 s, knots 12.6 s apart, e^{A h} ~ e^{-25}: the
    allowances must shrink with the flow (absolute ones cost 2.4 % of the rate there)."""
    full = np.ones((2, n, n)) - np.eye(n)
    sched = LaplacianSchedule.from_samples(np.array([0.0, 164.44]), full, "terminal")
    cert = certify_full_state(sched, 3.0, 5.0, envelope=())
    assert cert.valid
    rc = recheck_full_state(
        sched, 3.0, 5.0, form=cert.form, knot_times=cert.knot_times, w_knots=cert.w_knots,
        rate=cert.rate, gain=GainClaim(cert.gain_rate, cert.w_gain_knots, cert.gain_form),
    )  # fmt: skip
    assert rc.valid
    assert cert.rate == pytest.approx(rc.rate + rc.worst_margin, rel=1e-6)
    assert cert.kappa1 == pytest.approx(rc.kappa1, rel=1e-6)
    assert cert.kappa2 == pytest.approx(rc.kappa2, rel=1e-6)


def _lmi_rate(a_mat: np.ndarray, w0: np.ndarray, w1: np.ndarray, h: float) -> float:
    """The PWL rate of recheck._pwl_decay for one interval, computed here (both ends)."""
    dw = (w1 - w0) / h
    out = math.inf
    for we in (w0, w1):
        m = dw + a_mat.T @ we + we @ a_mat
        out = min(out, -0.5 * float(sla.eigh(0.5 * (m + m.T), we, eigvals_only=True)[-1]))
    return out


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), h=st.floats(0.05, 0.6), log_delta=st.floats(-4.0, -2.0))
def test_the_pwl_and_terminal_allowances_cover_the_worst_perturbation(seed, h, log_delta) -> None:
    """-(1/2) lambda_max(W' + A^T W + W A, W) falls by at most ||W^{1/2} E W^{-1/2}|| (both the
    PWL and the terminal condition): the re-check's rate with the allowance is at most that
    of A + E for the worst-aligned E, and the gain LMI's kappa2 at least that of A + E."""
    a_mat, w0 = _stable_pair(seed)
    w1 = w0 * (1.0 + 0.3 * h)
    w = np.array([w0, w1])
    delta = 10.0**log_delta
    pert = Perturbation(delta=np.array([delta]), delta_terminal=delta)
    steps = np.array([h])
    proved, *_ = recheck._pwl_decay(a_mat[None], steps, w, False, a_mat, [], pert)
    worst = math.inf
    for e in _worst_perturbations(w0, delta) + _worst_perturbations(w1, delta):
        worst = min(worst, _lmi_rate(a_mat + e, w0, w1, h), _lmi_rate(a_mat + e, w1, w1, 1e300))
    assert proved <= worst + 1e-12 * abs(worst)
    # the gain LMI on a Lyapunov W of A (A^T P + P A = -I, held constant): kappa2 with the
    # allowance covers every A + E
    p = sla.solve_continuous_lyapunov(a_mat.T, -np.eye(2))
    w = np.array([p, p])
    b_mat = np.array([[0.0], [-1.0]])
    ev_p = np.linalg.eigvalsh(p)
    lam_u = 0.25 / float(ev_p[-1])
    delta = min(delta, 0.1 * lam_u / math.sqrt(ev_p[-1] / ev_p[0]))  # the LMI holds at 1.1 lam_u
    pert = Perturbation(delta=np.array([delta]), delta_terminal=delta)
    failures: list[str] = []
    k2 = recheck._pwl_gain(a_mat[None], steps, w, False, a_mat, b_mat, lam_u, None, failures, pert)
    assert not failures
    for e in _worst_perturbations(p, delta):
        fails: list[str] = []
        k2_e = recheck._pwl_gain((a_mat + e)[None], steps, w, False, a_mat + e, b_mat, lam_u,
                                 None, fails)  # fmt: skip
        assert fails or k2 >= k2_e * (1.0 - 1e-12)


@pytest.mark.parametrize("form", ["sampled", "pwl"])
def test_sdp_certificates_rechecked_in_blocks_bound_the_exact_flow(form, monkeypatch) -> None:
    """The "auto" engine (SDP blocks, the PWL gain LMI): decay and gain re-checked in blocks."""
    n = 6
    adj = np.array([_graph("complete", n), _graph("empty", n), _graph("ring", n)])
    sched = LaplacianSchedule.from_adjacency(np.array([0.0, 0.3, 0.45, 0.8]), adj, "periodic")
    used = _spy_blocks(monkeypatch)
    cert = certify_full_state(sched, 1.5, 3.6, form=form)
    assert cert.valid and used and all(used)
    assert cert.gain_form == "pwl"
    _flow_check(sched, 1.5, 3.6, cert, seed=3)
    full = recheck_full_state(
        sched, 1.5, 3.6, form=cert.form, knot_times=cert.knot_times, w_knots=cert.w_knots,
        rate=cert.rate, gain=GainClaim(cert.gain_rate, cert.w_gain_knots, cert.gain_form),
    )  # fmt: skip
    assert full.valid
    assert cert.kappa1 == pytest.approx(full.kappa1, rel=2e-2)
    assert cert.kappa2 == pytest.approx(full.kappa2, rel=1e-6)
