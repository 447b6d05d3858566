"""Bernstein algebra against an independent reference built with numpy.polynomial.

The reference writes p(tau) = sum_k c_k C(N,k) tau^k (1-tau)^(N-k) with Polynomial
arithmetic, so it shares no code with geometry.bernstein.
"""

from __future__ import annotations

from math import comb

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import Polynomial

from fleetsync.geometry import bernstein as bz

DENSE = np.linspace(0.0, 1.0, 1001)
EPS = np.finfo(np.float64).eps
SETTINGS = settings(max_examples=40, deadline=None, derandomize=True)


LONG = np.longdouble


def reference(c: np.ndarray) -> Polynomial:
    """Power-basis Polynomial of a scalar Bernstein polynomial, in extended precision.

    The power basis is ill-conditioned near tau = 1 for degree 20 (coefficients ~ 3^N), so
    the reference is built and evaluated in long double to stay far more accurate than the
    tolerances asserted against it.
    """
    n = len(c) - 1
    tau = Polynomial(np.array([0.0, 1.0], dtype=LONG))
    one_minus = Polynomial(np.array([1.0, -1.0], dtype=LONG))
    total = Polynomial(np.array([0.0], dtype=LONG))
    for k, ck in enumerate(np.asarray(c, dtype=LONG)):
        total = total + ck * comb(n, k) * tau**k * one_minus ** (n - k)
    return total


def at(poly: Polynomial, tau) -> np.ndarray:
    return np.asarray(poly(np.asarray(tau, dtype=LONG)), dtype=np.float64)


@st.composite
def curves(draw, min_degree: int = 1, max_degree: int = 20, dim: int | None = None):
    """Random coefficients (N+1,) or (N+1, dim) from a seeded generator."""
    degree = draw(st.integers(min_degree, max_degree))
    seed = draw(st.integers(0, 2**32 - 1))
    scale = draw(st.sampled_from([1e-2, 1.0, 30.0]))
    rng = np.random.default_rng(seed)
    shape = (degree + 1,) if dim is None else (degree + 1, dim)
    return scale * rng.normal(size=shape)


def close(a, b, scale: float, rtol: float = 1e-9) -> None:
    np.testing.assert_allclose(a, b, rtol=0, atol=rtol * max(scale, 1e-300))


@SETTINGS
@given(curves(), st.floats(0.0, 1.0))
def test_evaluate_matches_reference_and_monomial_form(c, tau):
    ref = reference(c)
    scale = np.abs(c).max()
    close(bz.evaluate(c, DENSE), at(ref, DENSE), scale)
    close(bz.evaluate(c, tau), at(ref, tau), scale)
    n = len(c) - 1
    to_m, from_m = bz.to_monomial_matrix(n), bz.from_monomial_matrix(n)
    mono = bz.to_monomial(c)
    # floating-point error bounds of the two (ill-conditioned) basis changes
    mono_err = 4 * (n + 1) * EPS * (np.abs(to_m) @ np.abs(c))
    ref_coef = np.pad(ref.coef.astype(np.float64), (0, n + 1 - len(ref.coef)))
    np.testing.assert_allclose(mono, ref_coef, rtol=0, atol=mono_err.max() + 1e-300)
    np.testing.assert_allclose(
        np.polynomial.polynomial.polyval(DENSE, mono),
        at(ref, DENSE),
        rtol=0,
        atol=mono_err.sum() + 4 * (n + 1) * EPS * np.abs(mono).sum(),
    )
    back_err = np.abs(from_m) @ (mono_err + 4 * (n + 1) * EPS * np.abs(mono))
    np.testing.assert_allclose(bz.from_monomial(mono), c, rtol=0, atol=back_err.max())
    np.testing.assert_allclose(from_m @ to_m, np.eye(n + 1), atol=1e-6)


@SETTINGS
@given(curves(dim=3))
def test_evaluate_is_exact_at_the_ends(c):
    assert np.array_equal(bz.evaluate(c, 0.0), c[0])
    assert np.array_equal(bz.evaluate(c, 1.0), c[-1])


@SETTINGS
@given(curves())
def test_derivative_matches_reference(c):
    d = bz.derivative(c)
    assert d.shape == (len(c) - 1,)
    close(bz.evaluate(d, DENSE), at(reference(c).deriv(), DENSE), len(c) * np.abs(c).max())
    close(bz.derivative_matrix(len(c) - 1) @ c, d, len(c) * np.abs(c).max(), 1e-14)


def test_derivative_of_a_constant_is_zero():
    assert np.array_equal(bz.derivative(np.array([[1.0, 2.0, 3.0]])), np.zeros((1, 3)))
    assert bz.derivative_matrix(0).shape == (1, 1)


@SETTINGS
@given(curves(), st.integers(0, 6))
def test_elevation_keeps_the_polynomial(c, r):
    e = bz.elevate(c, r)
    assert e.shape == (len(c) + r,)
    close(bz.evaluate(e, DENSE), bz.evaluate(c, DENSE), np.abs(c).max())
    close(bz.elevation_matrix(len(c) - 1, r) @ c, e, np.abs(c).max(), 1e-13)
    # elevated coefficients are convex combinations: the hull can only shrink
    lo, hi = bz.coefficient_bounds(e)
    assert c.min() - 1e-12 * np.abs(c).max() <= lo and hi <= c.max() + 1e-12 * np.abs(c).max()


@SETTINGS
@given(curves(dim=3), st.floats(0.0, 1.0))
def test_subdivision_pieces_reproduce_the_curve(c, tau):
    left, right = bz.subdivide(c, tau)
    scale = np.abs(c).max()
    close(bz.evaluate(left, DENSE), bz.evaluate(c, tau * DENSE), scale)
    close(bz.evaluate(right, DENSE), bz.evaluate(c, tau + (1 - tau) * DENSE), scale)
    lm, rm = bz.subdivision_matrices(len(c) - 1, tau)
    close(lm @ c, left, scale, 1e-12)
    close(rm @ c, right, scale, 1e-12)


@SETTINGS
@given(curves(dim=2), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_restriction_reparametrises_the_piece(c, u, v):
    tau0, tau1 = min(u, v), max(u, v)
    if tau1 - tau0 < 1e-6:
        tau1 = min(tau0 + 1e-3, 1.0)
        tau0 = tau1 - 1e-3
    piece = bz.restrict(c, tau0, tau1)
    close(
        bz.evaluate(piece, DENSE),
        bz.evaluate(c, tau0 + (tau1 - tau0) * DENSE),
        np.abs(c).max(),
    )
    close(bz.restriction_matrix(len(c) - 1, tau0, tau1) @ c, piece, np.abs(c).max(), 1e-12)


@SETTINGS
@given(curves(max_degree=12), curves(max_degree=12))
def test_product_matches_reference(a, b):
    p = bz.product(a, b)
    assert p.shape == (len(a) + len(b) - 1,)
    scale = np.abs(a).max() * np.abs(b).max()
    close(bz.evaluate(p, DENSE), at(reference(a) * reference(b), DENSE), scale)
    pm = bz.product_matrix(len(a) - 1, len(b) - 1)
    close(pm @ np.outer(a, b).ravel(), p, scale, 1e-12)


@SETTINGS
@given(curves(dim=3), curves(dim=3))
def test_dot_and_squared_norm_match_pointwise_values(a, b):
    scale = np.abs(a).max() * np.abs(b).max()
    va, vb = bz.evaluate(a, DENSE), bz.evaluate(b, DENSE)
    close(bz.evaluate(bz.dot(a, b), DENSE), np.sum(va * vb, axis=1), scale)
    sq = bz.squared_norm(a)
    assert sq.shape == (2 * len(a) - 1,)
    close(bz.evaluate(sq, DENSE), np.sum(va**2, axis=1), np.abs(a).max() ** 2)
    close(bz.squared_norm_batch(np.stack([a, 2 * a])), np.stack([sq, 4 * sq]), np.abs(sq).max())


@SETTINGS
@given(curves())
def test_integral_matches_reference(c):
    integ = reference(c).integ()
    close(bz.integral(c), float(integ(LONG(1.0)) - integ(LONG(0.0))), np.abs(c).max())


@SETTINGS
@given(curves(dim=3))
def test_coefficient_bounds_contain_every_value(c):
    lo, hi = bz.coefficient_bounds(c)
    values = bz.evaluate(c, DENSE)
    slack = 1e-12 * np.abs(c).max()
    assert np.all(values >= lo - slack) and np.all(values <= hi + slack)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(curves(), st.sampled_from([1e-3, 1e-6]))
def test_certified_extrema_contain_the_dense_extremum(c, tol):
    dense = np.linspace(0.0, 1.0, 20001)
    values = bz.evaluate(c, dense)
    width_tol = tol * max(1.0, np.abs(c).max())
    lo_min = bz.certified_minimum(c, width_tol)
    # the dense minimum is a point value, so it bounds the true minimum from above
    assert lo_min.lower <= values.min()
    assert lo_min.upper - lo_min.lower <= width_tol
    assert lo_min.upper == pytest.approx(bz.evaluate(c, lo_min.tau), abs=1e-12 * np.abs(c).max())
    # the witness is at least as good as dense sampling up to the interval width
    assert lo_min.upper <= values.min() + width_tol
    hi_max = bz.certified_maximum(c, width_tol)
    assert hi_max.upper >= values.max()
    assert hi_max.upper - hi_max.lower <= width_tol
    assert hi_max.lower >= values.max() - width_tol


@settings(max_examples=15, deadline=None, derandomize=True)
@given(st.integers(1, 20), st.integers(0, 2**32 - 1))
def test_batched_minimum_equals_single_calls(degree, seed):
    c = np.random.default_rng(seed).normal(size=(7, degree + 1))
    tol = np.array([1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8])
    lo, hi, tau = bz.certified_minimum_batch(c, tol)
    for k in range(7):
        single = bz.certified_minimum(c[k], tol[k])
        # same boxes and witnesses; BLAS may round a batched product differently in the last bit
        assert (lo[k], hi[k], tau[k]) == pytest.approx(
            (single.lower, single.upper, single.tau), rel=1e-12, abs=1e-14
        )
        assert hi[k] - lo[k] <= tol[k]
        assert lo[k] <= bz.evaluate(c[k], np.linspace(0, 1, 5001)).min()


def test_certified_minimum_of_a_double_root_converges():
    # (tau - 0.3)^2 (tau - 0.8)^2 has two minima of 0 with zero slope: the hardest case
    mono = np.polynomial.polynomial.polyfromroots([0.3, 0.3, 0.8, 0.8])
    ext = bz.certified_minimum(bz.from_monomial(mono), 1e-9)
    assert ext.lower <= 0.0 <= ext.upper <= 1e-9
    assert min(abs(ext.tau - 0.3), abs(ext.tau - 0.8)) < 1e-3


def test_kernels_agree_with_numpy_evaluation():
    rng = np.random.default_rng(3)
    for degree in (0, 1, 2, 3, 7, 10):
        c = rng.normal(size=(degree + 1, 3))
        for tau in (0.0, 0.37, 1.0):
            np.testing.assert_allclose(bz.evaluate_kernel(c, tau), bz.evaluate(c, tau), atol=1e-13)
        breaks = np.array([0.0, 2.5])
        state = bz.trajectory_state_kernel(breaks, c[None], 1.0)
        d1 = bz.derivative(c)
        np.testing.assert_allclose(state[0], bz.evaluate(c, 0.4), atol=1e-13)
        np.testing.assert_allclose(state[1], bz.evaluate(d1, 0.4) / 2.5, atol=1e-12)
        np.testing.assert_allclose(
            state[2], bz.evaluate(bz.derivative(d1), 0.4) / 2.5**2, atol=1e-11
        )
        after = bz.trajectory_state_kernel(breaks, c[None], 3.0)
        np.testing.assert_array_equal(after, np.vstack([c[-1], np.zeros((2, 3))]))


def test_the_kernels_into_a_dirty_scratch_give_the_kernels_numbers():
    # the closed loop evaluates every vehicle into its reference rows with one scratch that
    # the vehicle before it left full: nothing of it may leak into the next evaluation
    from numba import njit

    from fleetsync.geometry.bernstein_kernels import evaluate_into, trajectory_state_into

    @njit
    def into(breaks, points, t, tau, work, out):
        trajectory_state_into(breaks, points, t, work, out)
        evaluate_into(points[0], tau, work, out[3])

    rng = np.random.default_rng(5)
    for degree in (1, 3, 8):
        c = rng.normal(size=(1, degree + 1, 3))
        breaks = np.array([0.0, 2.5])
        for t in (-1.0, 0.0, 1.0, 2.5, 3.0):
            work = np.full((degree + 4, 3), 1e300)
            out = np.full((5, 3), np.nan)
            into(breaks, c, t, 0.37, work, out)
            np.testing.assert_array_equal(out[:3], bz.trajectory_state_kernel(breaks, c, t))
            np.testing.assert_array_equal(out[3], bz.evaluate_kernel(c[0], 0.37))
            assert np.isnan(out[4]).all()  # rows beyond the state are not touched


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: bz.evaluate(np.zeros((0, 3)), 0.5), "coeffs"),
        (lambda: bz.evaluate([1.0, np.nan], 0.5), "coeffs must be finite"),
        (lambda: bz.evaluate([1.0, 2.0], [[0.5]]), "tau"),
        (lambda: bz.subdivide([1.0, 2.0], 1.5), "tau"),
        (lambda: bz.restrict([1.0, 2.0], 0.6, 0.4), "tau0 < tau1"),
        (lambda: bz.elevation_matrix(-1), "degree"),
        (lambda: bz.elevate([1.0, 2.0], r=-2), "r must"),
        (lambda: bz.dot(np.zeros((3, 2)), np.zeros((3, 3))), "shapes"),
        (lambda: bz.certified_minimum([1.0, 2.0], tol=0.0), "tol"),
        (lambda: bz.certified_minimum(np.zeros((3, 2))), "scalar polynomial"),
        (lambda: bz.certified_minimum_batch(np.zeros((2, 3)), tol=np.ones(3)), "tol"),
    ],
)
def test_bad_input_names_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_linear_maps_apply_to_casadi_symbols():
    # the planner multiplies symbolic control points by these numpy matrices
    import casadi

    degree = 6
    rng = np.random.default_rng(5)
    values = rng.normal(size=(degree + 1, 3))
    points = casadi.SX.sym("P", degree + 1, 3)
    lm, _ = bz.subdivision_matrices(degree, 0.3)
    maps = {
        "derivative": (bz.derivative_matrix(degree), bz.derivative(values)),
        "elevation": (bz.elevation_matrix(degree, 2), bz.elevate(values, 2)),
        "subdivision": (lm, bz.subdivide(values, 0.3)[0]),
        "restriction": (
            bz.restriction_matrix(degree, 0.2, 0.7),
            bz.restrict(values, 0.2, 0.7),
        ),
    }
    for name, (matrix, expected) in maps.items():
        fn = casadi.Function(name, [points], [casadi.mtimes(matrix, points)])
        np.testing.assert_allclose(np.array(fn(values)), expected, atol=1e-12, err_msg=name)
    x = points[:, 0]
    sq = casadi.mtimes(bz.product_matrix(degree, degree), casadi.vec(casadi.mtimes(x, x.T)))
    fn = casadi.Function("sq", [points], [sq])
    np.testing.assert_allclose(
        np.array(fn(values)).ravel(), bz.product(values[:, 0], values[:, 0]), atol=1e-12
    )
