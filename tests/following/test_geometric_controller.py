"""Geometric controller: kernels against the numpy reference, feed-forward, error maps, tracking."""

from __future__ import annotations

import numpy as np
import numpy_quadrotor_reference as ref
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from fleetsync.following import (
    FleetParams,
    GeometricGains,
    QuadrotorState,
    chain_rule,
    crazyflie,
    geometric_control,
    quadrotor_1p5kg,
    simulate_tracking,
    sinusoidal_disturbance,
)

PRESETS = [quadrotor_1p5kg(), crazyflie()]


def circle(t, radius, speed, height=2.0):
    """x_d(t) and four derivatives (len(t), 5, 3) of a horizontal circle, and a heading yaw."""
    w = speed / radius
    t = np.asarray(t, dtype=float)
    out = np.zeros((t.size, 5, 3))
    for k in range(5):
        # d^k/dt^k [cos wt, sin wt] = w^k [cos(wt + k pi/2), sin(wt + k pi/2)]
        out[:, k, 0] = radius * w**k * np.cos(w * t + k * np.pi / 2)
        out[:, k, 1] = radius * w**k * np.sin(w * t + k * np.pi / 2)
    out[:, 0, 2] = height
    yaw = np.column_stack([w * t + np.pi / 2, np.full(t.size, w), np.zeros(t.size)])
    return out, yaw


def random_reference(rng):
    r = rng.normal(size=(5, 3))
    r[2] *= 2.0
    return r


def test_kernel_matches_numpy_reference_pointwise():
    rng = np.random.default_rng(11)
    for params in PRESETS:
        n = 6
        gains = GeometricGains.for_vehicle(params)
        fleet = FleetParams.from_params(params, n)
        s = QuadrotorState(
            x=rng.normal(size=(n, 3)), v=rng.normal(size=(n, 3)),
            R=Rotation.random(n, random_state=rng.integers(1 << 30)).as_matrix(),
            Omega=rng.normal(size=(n, 3)),
        )  # fmt: skip
        reference = np.stack([random_reference(rng) for _ in range(n)])
        yaw = rng.normal(size=(n, 3))
        out = geometric_control(s, reference, yaw, fleet, gains)
        for i in range(n):
            f, M, x_pf, Rc, Wc, eW, _ = ref.controller(
                s.x[i], s.v[i], s.R[i], s.Omega[i], reference[i], yaw[i], params.mass_kg,
                params.inertia_kgm2, params.gravity_mps2, gains.k_x, gains.k_v, gains.k_R,
                gains.k_Omega,
            )  # fmt: skip
            scale_m = np.abs(M).max() + params.mass_kg * 1e-3
            assert out.thrust_n[i] == pytest.approx(f, rel=1e-11, abs=1e-12)
            np.testing.assert_allclose(out.moment_nm[i], M, atol=1e-10 * scale_m)
            np.testing.assert_allclose(out.x_pf[i], x_pf, atol=1e-12)
            np.testing.assert_allclose(out.R_d[i], Rc, atol=1e-12)
            np.testing.assert_allclose(out.Omega_d[i], Wc, atol=1e-9 * (1 + np.abs(Wc).max()))
            np.testing.assert_allclose(out.e_Omega[i], eW, atol=1e-9 * (1 + np.abs(eW).max()))


def test_tracking_kernel_matches_numpy_reference_over_a_run():
    params = quadrotor_1p5kg()
    gains = GeometricGains.for_vehicle(params)
    dt, steps = 2e-3, 300
    reference, yaw = circle(dt * np.arange(steps + 1), radius=2.0, speed=2.0)
    R0 = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    x0, v0, w0 = reference[0, 0] + [0.4, -0.3, 0.2], np.array([0.5, 1.0, 0.0]), np.zeros(3)

    def dist(t):
        return np.array([0.3, 0.01, 0.02, 0.005]) * np.sin(3.0 * t + np.arange(4))

    d = sinusoidal_disturbance(1, 0.3, [[0.01, 0.02, 0.005]], 3.0 / (2 * np.pi), np.arange(4.0))
    log = simulate_tracking(
        QuadrotorState(x=[x0], v=[v0], R=[R0], Omega=[w0]), FleetParams.from_params(params, 1),
        gains, reference[:, None], yaw[:, None], dt, disturbance=d,
    )  # fmt: skip
    states, x_pf = ref.track(params, gains, x0, v0, R0, w0, reference, yaw, dt, dist)
    np.testing.assert_allclose(log.x[:, 0], states[:, 0:3], atol=1e-10)
    np.testing.assert_allclose(log.R[:, 0].reshape(-1, 9), states[:, 6:15], atol=1e-10)
    np.testing.assert_allclose(log.Omega[:, 0], states[:, 15:18], atol=1e-8)
    np.testing.assert_allclose(log.x_pf[:-1, 0], x_pf, atol=1e-10)


def continuous_flow(params, gains, s0, t0, reference_fn, yaw_fn, span, steps):
    """Closed loop in continuous time (controller re-evaluated at every RK stage), numpy."""
    m, J, g = params.mass_kg, params.inertia_kgm2, params.gravity_mps2

    def rhs(t, s):
        x, v, R, W = s
        f, M, *_ = ref.controller(x, v, R, W, reference_fn(t), yaw_fn(t), m, J, g,
                                  gains.k_x, gains.k_v, gains.k_R, gains.k_Omega)  # fmt: skip
        return ref.derivative(x, v, R, W, f, M, m, J, g)

    h = span / steps
    s, t = s0, t0
    for _ in range(steps):
        k1 = rhs(t, s)
        k2 = rhs(t + h / 2, tuple(a + h / 2 * k for a, k in zip(s, k1, strict=True)))
        k3 = rhs(t + h / 2, tuple(a + h / 2 * k for a, k in zip(s, k2, strict=True)))
        k4 = rhs(t + h, tuple(a + h * k for a, k in zip(s, k3, strict=True)))
        s = tuple(
            a + h / 6 * (p + 2 * q + 2 * r + w)
            for a, p, q, r, w in zip(s, k1, k2, k3, k4, strict=True)
        )
        t += h
    return s


def test_feed_forward_is_the_true_rate_of_the_desired_attitude_and_errors_obey_lee():
    """Along the continuous closed loop: Rc' = Rc hat(Omega_c), Rc'' = Rc (hat(Omegadot_c) +
    hat(Omega_c)^2) (the feed-forward), d/dt Psi = e_R . e_Omega and d/dt e_R = C e_Omega with
    C = (tr(R^T Rc) I - R^T Rc)/2 (Lee et al. Prop. 1). A flipped e_R or an e_Omega in the wrong
    frame (Omega - Omega_c) breaks the last two."""
    params = quadrotor_1p5kg()
    gains = GeometricGains.for_vehicle(params)
    m, J, g = params.mass_kg, params.inertia_kgm2, params.gravity_mps2

    def reference_fn(t):
        # A quintic in t per axis: the derivatives are exact.
        c = np.array([[1.0, 0.5, -0.3, 0.2], [2.0, -0.4, 0.5, -0.1], [3.0, 0.3, 0.2, 0.15]])
        p = [np.polynomial.Polynomial([*row, 0.04, -0.01]) for row in c]
        return np.array([[pk.deriv(d)(t) if d else pk(t) for pk in p] for d in range(5)])

    def yaw_fn(t):
        return np.array([0.4 + 0.6 * t + 0.2 * t**2, 0.6 + 0.4 * t, 0.4])

    R0 = Rotation.from_rotvec([0.5, -0.7, 1.1]).as_matrix()  # 77 deg from level
    s_mid = (np.array([1.5, 1.2, 2.0]), np.array([0.3, -0.8, 0.4]), R0, np.array([0.7, -0.5, 0.9]))
    eps = 2e-3
    states = {0: s_mid}
    for k in (-2, -1, 1, 2):
        states[k] = continuous_flow(params, gains, s_mid, 0.0, reference_fn, yaw_fn, k * eps,
                                    abs(k) * 40)  # fmt: skip

    def outputs(k):
        x, v, R, W = states[k]
        s = QuadrotorState(x=[x], v=[v], R=[R], Omega=[W])
        t = k * eps
        return geometric_control(s, reference_fn(t)[None], yaw_fn(t)[None],
                                 FleetParams.from_params(params, 1), gains), R  # fmt: skip

    out = {k: outputs(k) for k in states}
    Rc = {k: o.R_d[0] for k, (o, _) in out.items()}
    o0, R_now = out[0]
    Wc = o0.Omega_d[0]
    # Five-point stencils (error O(eps^4); the plain central difference is off by 5e-4 here,
    # shrinking as eps^2, the vehicle being 77 deg from level with fast attitude dynamics).
    dRc = (-Rc[2] + 8 * Rc[1] - 8 * Rc[-1] + Rc[-2]) / (12 * eps)
    np.testing.assert_allclose(dRc, Rc[0] @ ref.hat(Wc), atol=1e-5)
    # Second derivative, against the reference's Omegadot_c (the kernel's moment, which uses it,
    # equals the reference's: test_kernel_matches_numpy_reference_pointwise).
    x, v, R, W = states[0]
    *_, Rc_ref, Wc_ref, _, dWc = ref.controller(x, v, R, W, reference_fn(0.0), yaw_fn(0.0), m, J,
                                                g, gains.k_x, gains.k_v, gains.k_R,
                                                gains.k_Omega)  # fmt: skip
    np.testing.assert_allclose(Rc_ref, Rc[0], atol=1e-12)
    ddRc = (-Rc[2] + 16 * Rc[1] - 30 * Rc[0] + 16 * Rc[-1] - Rc[-2]) / (12 * eps**2)
    hat_dWc = Rc_ref.T @ ddRc - ref.hat(Wc_ref) @ ref.hat(Wc_ref)
    np.testing.assert_allclose(ref.vee(hat_dWc), dWc, atol=2e-4 * (1 + np.abs(dWc).max()))
    np.testing.assert_allclose(hat_dWc, -hat_dWc.T, atol=2e-4 * (1 + np.abs(dWc).max()))

    # Lee's error identities, with the kernel's e_R and e_Omega.
    e_r = {k: o.x_pf[0, 6:9] for k, (o, _) in out.items()}
    psi = {k: 0.5 * np.trace(np.eye(3) - Rc[k].T @ Rk) for k, (_, Rk) in out.items()}
    e_w = o0.e_Omega[0]

    def d_dt(q):
        return (-q[2] + 8 * q[1] - 8 * q[-1] + q[-2]) / (12 * eps)

    d_psi = d_dt(psi)
    assert d_psi == pytest.approx(e_r[0] @ e_w, abs=1e-5)
    C = 0.5 * (np.trace(R_now.T @ Rc[0]) * np.eye(3) - R_now.T @ Rc[0])
    np.testing.assert_allclose(d_dt(e_r), C @ e_w, atol=1e-5)
    assert np.linalg.norm(e_w) > 0.1  # the check is not vacuous


def test_attitude_error_sign_and_restoring_moment():
    params = quadrotor_1p5kg()
    gains = GeometricGains.for_vehicle(params)
    fleet = FleetParams.from_params(params, 3)
    theta = np.deg2rad(30.0)
    axes = np.eye(3)
    R = Rotation.from_rotvec(axes * theta).as_matrix()
    s = QuadrotorState(x=np.zeros((3, 3)), v=np.zeros((3, 3)), R=R, Omega=np.zeros((3, 3)))
    reference = np.zeros((3, 5, 3))  # hover at the origin: R_d = I (yaw 0)
    out = geometric_control(s, reference, np.zeros((3, 3)), fleet, gains)
    np.testing.assert_allclose(out.R_d, np.broadcast_to(np.eye(3), (3, 3, 3)), atol=1e-12)
    # Rolled by +30 deg about axis k: e_R = sin(30 deg) e_k, and the moment turns it back.
    np.testing.assert_allclose(out.x_pf[:, 6:9], np.sin(theta) * axes, atol=1e-12)
    # (The moment also holds feed-forward terms: tilted, the vehicle starts to fall and R_d
    # starts to turn, so it is not -k_R e_R exactly.)
    for k in range(3):
        assert out.moment_nm[k, k] < -0.5 * gains.k_R[k] * np.sin(theta)


def test_no_damping_when_the_attitude_error_is_frozen():
    """A vehicle rigidly offset from a rotating R_d (R = R_d E0, Omega = E0^T Omega_d) has
    e_Omega = 0: the body-rate error lives in the body frame. The common mistake
    e_Omega = Omega - Omega_d leaves it nonzero."""
    params = quadrotor_1p5kg()
    gains = GeometricGains.for_vehicle(params)
    fleet = FleetParams.from_params(params, 1)
    reference, yaw = circle(np.array([0.7]), radius=2.0, speed=2.0)
    probe = QuadrotorState(x=reference[:, 0], v=reference[:, 1], R=[np.eye(3)], Omega=[[0.0] * 3])
    first = geometric_control(probe, reference, yaw, fleet, gains)
    # The desired frame does not depend on R or Omega up to the thrust feed-forward; iterate.
    E0 = Rotation.from_rotvec([0.4, 0.2, -0.6]).as_matrix()
    R, W = first.R_d[0] @ E0, E0.T @ first.Omega_d[0]
    for _ in range(20):
        s = QuadrotorState(x=reference[:, 0], v=reference[:, 1], R=[R], Omega=[W])
        out = geometric_control(s, reference, yaw, fleet, gains)
        R, W = out.R_d[0] @ E0, E0.T @ out.Omega_d[0]
    np.testing.assert_allclose(out.e_Omega[0], 0.0, atol=1e-9)
    assert np.linalg.norm(W - out.Omega_d[0]) > 0.1  # the wrong frame would not give zero


@pytest.mark.parametrize("params", PRESETS, ids=lambda p: p.name)
def test_tracks_a_2mps_circle_from_an_offset_start(params):
    gains = GeometricGains.for_vehicle(params)
    dt, steps = 1e-3, 8000
    t = dt * np.arange(steps + 1)
    reference, yaw = circle(t, radius=2.0, speed=2.0)
    R0 = Rotation.from_rotvec([0.2, -0.15, 0.4]).as_matrix()
    x0 = reference[0, 0] + [0.6, -0.4, -0.3]
    s0 = QuadrotorState(x=[x0], v=[[0.0, 0.0, 0.0]], R=[R0], Omega=[[0.0, 0.0, 0.0]])
    log = simulate_tracking(s0, FleetParams.from_params(params, 1), gains, reference[:, None],
                            yaw[:, None], dt)  # fmt: skip
    e_x = np.linalg.norm(log.x_pf[:, 0, 0:3], axis=1)
    assert e_x[0] > 0.7
    assert e_x[t >= 6.0].max() < 1e-3
    assert np.linalg.norm(log.x_pf[:, 0, 6:9], axis=1)[t >= 6.0].max() < 1e-3


@settings(max_examples=8, deadline=None)
@given(
    axis=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(
        lambda a: np.linalg.norm(a) > 0.1
    ),
    angle_deg=st.floats(1.0, 85.0),
)
def test_converges_from_attitude_errors_below_90_deg(axis, angle_deg):
    params = quadrotor_1p5kg()
    gains = GeometricGains.for_vehicle(params)
    dt, steps = 1e-3, 6000
    goal = np.array([[0.0, 0.0, 10.0]])
    reference = np.zeros((steps + 1, 1, 5, 3))
    reference[:, :, 0] = goal
    u = np.asarray(axis) / np.linalg.norm(axis)
    R0 = Rotation.from_rotvec(u * np.deg2rad(angle_deg)).as_matrix()
    s0 = QuadrotorState(x=goal, v=[[0.0] * 3], R=[R0], Omega=[[0.0] * 3])
    log = simulate_tracking(s0, FleetParams.from_params(params, 1), gains, reference,
                            np.zeros((steps + 1, 1, 3)), dt)  # fmt: skip
    e_r = np.linalg.norm(log.x_pf[:, 0, 6:9], axis=1)
    assert e_r[0] == pytest.approx(np.sin(np.deg2rad(angle_deg)), rel=1e-6)
    assert e_r[-1] < 1e-4
    assert np.linalg.norm(log.x_pf[-1, 0, 0:6]) < 1e-3
    # Psi = (1/2) tr(I - R_d^T R) ends near 0: the vehicle is upright, not in another equilibrium.
    assert log.R[-1, 0, 2, 2] > 0.999999


@settings(max_examples=20, deadline=None)
@given(
    g=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
    gd=st.floats(0.2, 2.0),
)
def test_chain_rule_matches_derivatives_of_the_composition(g, gd):
    """x_d(gamma(t)) for a cubic path and a quartic gamma(t): numpy composes the polynomials
    (p(gamma) is a polynomial in t), whose derivatives are exact."""
    path = [np.polynomial.Polynomial(c) for c in ([0.0, 1.0, 0.5, -0.2], [1.0, -0.3, 0.1, 0.05],
                                                  [2.0, 0.2, -0.4, 0.3])]  # fmt: skip
    gamma = np.polynomial.Polynomial([0.3, gd, *g])
    composed = [p(gamma) for p in path]
    derivs = np.array([[p.deriv(d)(gamma(0.0)) if d else p(gamma(0.0)) for p in path]
                       for d in range(5)])  # fmt: skip
    gdot = [gamma.deriv(d)(0.0) for d in range(1, 5)]
    out = chain_rule(derivs[None], *gdot)[0]
    for d in range(5):
        exact = np.array([c.deriv(d)(0.0) if d else c(0.0) for c in composed])
        np.testing.assert_allclose(out[d], exact, rtol=1e-12, atol=1e-12)


def test_controller_bad_input_raises_value_error():
    params = quadrotor_1p5kg()
    fleet = FleetParams.from_params(params, 2)
    s = QuadrotorState.hover(np.zeros((2, 3)))
    gains = GeometricGains.for_vehicle(params)
    with pytest.raises(ValueError, match="reference must have shape"):
        geometric_control(s, np.zeros((2, 3, 3)), np.zeros((2, 3)), fleet, gains)
    with pytest.raises(ValueError, match="k_R must be positive"):
        GeometricGains(k_x=1.0, k_v=1.0, k_R=[1.0, -1.0, 1.0], k_Omega=1.0)
    with pytest.raises(ValueError, match="damping_ratio"):
        GeometricGains.for_vehicle(params, damping_ratio=0.0)
    with pytest.raises(ValueError, match="dt_s"):
        simulate_tracking(s, fleet, gains, np.zeros((3, 2, 5, 3)), np.zeros((3, 2, 3)), 0.0)
