"""The re-check's constants and rounding allowances against independent (exact) computations.

The re-check (verify/recheck.py) is a floating-point computation with stated allowances, not
interval arithmetic: these tests pin each allowance and constant to an independent truth, so
that removing one (the mutants of the issue "a guarantee that is a guarantee") fails a test:

- the rounding allowance of the generalised eigenvalue (``_gen_max``) and of the enclosure of
  a norm (``enclose``): exact rational arithmetic on 2 x 2 cases, about half of which numpy's
  value alone underestimates;
- the terminal tail term of kappa1: the exact transition matrices of a terminal schedule
  (scipy.linalg.expm), on a dense grid past the last knot.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import scipy.linalg as sla
from hypothesis import example, given, settings
from hypothesis import strategies as st

from fleetsync.coordination.graphs import laplacian, q_matrix
from fleetsync.verify import recheck
from fleetsync.verify.certificate import LaplacianSchedule
from fleetsync.verify.recheck import dynamics_matrix, enclose, recheck_full_state


def _exact(x: float) -> Fraction:
    return Fraction(float(x))


def _at_least_gen_max(x: float, m: np.ndarray, w: np.ndarray) -> bool:
    """x >= lambda_max(M, W) exactly: det(M - l W) = A l^2 + B l + C, A = det W > 0."""
    (m11, m12), (_, m22) = ((_exact(v) for v in row) for row in m)
    (w11, w12), (_, w22) = ((_exact(v) for v in row) for row in w)
    qa = w11 * w22 - w12 * w12
    qb = -(m11 * w22 + m22 * w11 - 2 * m12 * w12)
    qc = m11 * m22 - m12 * m12
    v = _exact(x)
    return 2 * qa * v + qb >= 0 and qa * v * v + qb * v + qc >= 0


def _at_least_norm(s: float, r: np.ndarray) -> bool:
    """s >= ||R||_2 exactly: s^2 >= lambda_max(R^T R)."""
    (r11, r12), (r21, r22) = ((_exact(v) for v in row) for row in r)
    g11, g22, g12 = r11 * r11 + r21 * r21, r12 * r12 + r22 * r22, r11 * r12 + r21 * r22
    x = _exact(s) ** 2
    return 2 * x >= g11 + g22 and (x - g11) * (x - g22) - g12 * g12 >= 0


def _ill_conditioned(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u, _ = np.linalg.qr(rng.standard_normal((2, 2)))
    w = u @ np.diag([1.0, 10.0 ** rng.uniform(-8, 0)]) @ u.T
    m = rng.standard_normal((2, 2))
    return 0.5 * (m + m.T), 0.5 * (w + w.T)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
@example(seed=0)  # numpy's eigenvalue alone is below the exact one on these
@example(seed=3)
@example(seed=5)
def test_the_generalised_eigenvalue_allowance_covers_the_rounding(seed: int) -> None:
    m, w = _ill_conditioned(seed)
    assert _at_least_gen_max(recheck._gen_max(m, w), m, w)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
@example(seed=0)  # numpy's 2-norm alone is below the exact one on these
@example(seed=2)
@example(seed=5)
def test_the_enclosure_allowance_covers_the_rounding_of_the_norm(seed: int) -> None:
    """A = -I: f(s) = e^{-s} ||R||, so the sup is ||R||_2 at s = 0, evaluated once."""
    r = np.random.default_rng(seed).standard_normal((2, 2))
    sup, integral = enclose(-np.eye(2), 1.0, None, r, 1e-3, refine="sup")
    assert _at_least_norm(sup, r)
    exact_integral = (1.0 - math.exp(-1.0)) * float(np.linalg.norm(r, 2))
    assert integral >= exact_integral  # and not below the integral
    assert sup <= float(np.linalg.norm(r, 2)) * (1 + 1e-12)  # the allowance is small


def _terminal_case(a: float, b: float, h: float, share: float):
    """A terminal schedule (one short interval, then the link held) and hand-made knots.

    W_K solves the terminal Lyapunov equation at rate lambda; W_0 = c I with c just large
    enough for the knot condition, so the knots alone see almost no transient and kappa1
    is carried by the terminal tail term ||W_K^{-1/2}||."""
    lap = laplacian(np.array([[0.0, 1.0], [1.0, 0.0]]))
    sched = LaplacianSchedule(np.array([0.0, h]), lap[None], "terminal")
    q = q_matrix(2)
    a_mat = dynamics_matrix(lap, a, b, q)
    top = -float(np.linalg.eigvals(a_mat).real.max())
    lam = share * top
    w_k = sla.solve_continuous_lyapunov((a_mat + lam * np.eye(3)).T, -np.eye(3))
    w_k = 0.5 * (w_k + w_k.T)
    f = sla.expm(a_mat * h)
    c = 1.01 * float(np.linalg.eigvalsh(math.exp(2 * lam * h) * f.T @ w_k @ f)[-1])
    return sched, a_mat, lam, np.stack([c * np.eye(3), w_k])


@settings(max_examples=12, deadline=None)
@given(
    b=st.floats(0.4, 1.2),
    h=st.floats(0.005, 0.05),
    share=st.floats(0.3, 0.9),
)
@example(b=0.6, h=0.01, share=0.5)
def test_kappa1_bounds_the_exact_flow_past_the_last_knot(b: float, h: float, share: float) -> None:
    """||Phi(t, 0)|| e^{lambda t} <= kappa1 for t up to 60 s, Phi from exact expm: kills the
    mutant that drops the terminal tail term ||W_K^{-1/2}|| of kappa1."""
    a = 1.0
    sched, a_mat, lam, w = _terminal_case(a, b, h, share)
    rep = recheck_full_state(
        sched, a, b, form="sampled", knot_times=sched.switch_times, w_knots=w, rate=lam
    )
    assert rep.valid, rep.failures
    times = np.linspace(0.0, 60.0, 6001)
    step = sla.expm(a_mat * (times[1] - times[0]))
    phi = sla.expm(a_mat * 0.0)
    worst = 0.0
    for t in times:
        worst = max(worst, float(np.linalg.norm(phi, 2)) * math.exp(lam * t))
        phi = step @ phi
    assert worst > 1.05  # a real transient, carried by the tail
    assert rep.kappa1 >= worst
    # and the constant is the documented one: sqrt(lambda_max W_0) ||W_K^{-1/2}|| here
    tail = 1.0 / math.sqrt(float(np.linalg.eigvalsh(w[-1])[0]))
    assert rep.kappa1 >= math.sqrt(float(np.linalg.eigvalsh(w[0])[-1])) * tail * (1 - 1e-12)


def test_every_certificate_says_its_recheck_is_floating_point() -> None:
    """The certificate says what its re-check is: floating point with stated allowances."""
    from fleetsync.verify.certificate import RECHECK_ARITHMETIC
    from fleetsync.verify.sdp_full import certify_full_state
    from fleetsync.verify.sdp_reduced import certify_reduced

    lap = laplacian(np.array([[0.0, 1.0], [1.0, 0.0]]))
    sched = LaplacianSchedule(np.array([0.0, 1.0]), lap[None], "periodic")
    full = certify_full_state(sched, 1.0, 2.0).to_dict()
    reduced = certify_reduced(sched, 1.0, 20.0).to_dict()
    assert full["full_recheck_arithmetic"] == RECHECK_ARITHMETIC
    assert reduced["sdp28_recheck_arithmetic"] == RECHECK_ARITHMETIC
    assert "not interval arithmetic" in RECHECK_ARITHMETIC
    assert "expm with no error bound" in RECHECK_ARITHMETIC
