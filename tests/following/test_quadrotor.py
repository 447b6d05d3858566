"""Rigid-body physics, allocation/saturation, hover and step response of following.quadrotor."""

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
    QuadrotorParams,
    QuadrotorState,
    crazyflie,
    quadrotor_1p5kg,
    rigid_body_rk4_kernel,
    saturate_wrench_kernel,
    simulate_tracking,
)

PRESETS = [quadrotor_1p5kg(), crazyflie()]


def free_body(inertia):
    return QuadrotorParams(
        mass_kg=1.2,
        inertia_kgm2=inertia,
        arm_length_m=0.2,
        rotor_thrust_min_n=0.0,
        rotor_thrust_max_n=5.0,
        yaw_moment_coefficient_m=0.01,
        gravity_mps2=0.0,
    )


def energy_and_momentum(state, m, J):
    s = QuadrotorState.from_packed(state)
    h = np.einsum("nij,jk,nk->ni", s.R, J, s.Omega)  # inertial angular momentum R J Omega
    e = 0.5 * np.einsum("ni,ij,nj->n", s.Omega, J, s.Omega) + 0.5 * m * (s.v**2).sum(axis=1)
    return e, h


@settings(max_examples=15, deadline=None)
@given(
    w=st.lists(st.floats(-4.0, 4.0), min_size=3, max_size=3),
    axis=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
    angle=st.floats(0.0, 3.0),
)
def test_torque_free_body_conserves_energy_momentum_and_stays_on_so3(w, axis, angle):
    # An asymmetric, non-diagonal inertia: the tumbling is not a rotation about a fixed axis.
    J = np.array([[0.03, 0.004, -0.002], [0.004, 0.05, 0.003], [-0.002, 0.003, 0.07]])
    p = free_body(J)
    fleet = FleetParams.from_params(p, 1)
    rot = Rotation.from_rotvec(np.asarray(axis) * angle).as_matrix()
    s0 = QuadrotorState(x=[[1.0, 2.0, 3.0]], v=[[0.5, -0.2, 0.1]], R=[rot], Omega=[w]).packed()
    e0, h0 = energy_and_momentum(s0, p.mass_kg, J)
    state = s0.copy()
    zero_f, zero_m = np.zeros(1), np.zeros((1, 3))
    for _ in range(3000):
        rigid_body_rk4_kernel(state, zero_f, zero_m, fleet.kernel_arrays(), 1e-3)
    e1, h1 = energy_and_momentum(state, p.mass_kg, J)
    scale = max(e0[0], 1e-3)
    assert abs(e1[0] - e0[0]) <= 1e-7 * scale
    assert np.linalg.norm(h1 - h0) <= 1e-7 * max(np.linalg.norm(h0), 1e-3)
    R = state[0, 6:15].reshape(3, 3)
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-13
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-13)
    # No force, no gravity: straight line at constant speed.
    np.testing.assert_allclose(state[0, 0:3], s0[0, 0:3] + 3.0 * s0[0, 3:6], atol=1e-12)


def test_rk4_kernel_matches_numpy_reference_step():
    p = quadrotor_1p5kg()
    rng = np.random.default_rng(3)
    n = 5
    fleet = FleetParams.from_params(p, n)
    R = Rotation.random(n, random_state=4).as_matrix()
    s = QuadrotorState(x=rng.normal(size=(n, 3)), v=rng.normal(size=(n, 3)), R=R,
                       Omega=rng.normal(size=(n, 3)))  # fmt: skip
    f = rng.uniform(5, 20, n)
    M = rng.normal(scale=0.3, size=(n, 3))
    state = s.packed()
    rigid_body_rk4_kernel(state, f, M, fleet.kernel_arrays(), 2e-3)
    for i in range(n):
        x, v, Ri, W = ref.rk4(s.x[i], s.v[i], s.R[i], s.Omega[i], f[i], M[i], p.mass_kg,
                              p.inertia_kgm2, 9.81, 2e-3)  # fmt: skip
        np.testing.assert_allclose(state[i], np.concatenate([x, v, Ri.ravel(), W]), atol=1e-13)


@pytest.mark.parametrize("params", PRESETS, ids=lambda p: p.name)
def test_allocation_maps_equal_rotor_thrust_to_pure_thrust(params):
    B = params.allocation_matrix()
    w = B @ np.full(4, 0.1)
    assert w[0] == pytest.approx(0.4)
    np.testing.assert_allclose(w[1:], 0.0, atol=1e-15)
    # Raising the rotors on the +b2 (left) side rolls the vehicle about +b1 (right-hand rule).
    theta = np.pi / 4 + np.arange(4) * np.pi / 2
    left = np.sin(theta) > 0
    assert (B @ left.astype(float))[1] > 0
    assert np.linalg.matrix_rank(B) == 4


@settings(max_examples=30, deadline=None)
@given(
    f=st.floats(-10.0, 60.0),
    m=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
)
def test_saturation_keeps_every_rotor_within_limits_and_passes_feasible_wrenches(f, m):
    p = quadrotor_1p5kg()
    fleet = FleetParams.from_params(p, 1)
    f_out, m_out = np.empty(1), np.empty((1, 3))
    saturate_wrench_kernel(np.array([f]), np.array([m]), fleet.kernel_arrays(), f_out, m_out)
    B = p.allocation_matrix()
    u_cmd = np.linalg.solve(B, np.concatenate([[f], m]))
    u_out = np.linalg.solve(B, np.concatenate([f_out, m_out[0]]))
    assert np.all(u_out >= p.rotor_thrust_min_n - 1e-9)
    assert np.all(u_out <= p.rotor_thrust_max_n + 1e-9)
    np.testing.assert_allclose(u_out, np.clip(u_cmd, p.rotor_thrust_min_n, p.rotor_thrust_max_n),
                               atol=1e-9)  # fmt: skip
    if np.all((u_cmd >= p.rotor_thrust_min_n) & (u_cmd <= p.rotor_thrust_max_n)):
        np.testing.assert_allclose(np.concatenate([f_out, m_out[0]]), [f, *m], atol=1e-9)


def hover_reference(points, steps):
    reference = np.zeros((steps + 1, len(points), 5, 3))
    reference[:, :, 0, :] = points
    return reference


@pytest.mark.parametrize("params", PRESETS, ids=lambda p: p.name)
def test_hover_holds(params):
    points = np.array([[0.0, 0.0, 1.0], [3.0, -2.0, 5.0]])
    fleet = FleetParams.from_params(params, 2)
    steps = 3000
    log = simulate_tracking(QuadrotorState.hover(points, [0.0, 1.0]), fleet,
                            GeometricGains.for_vehicle(params), hover_reference(points, steps),
                            np.tile([[[0.0, 0, 0], [1.0, 0, 0]]], (steps + 1, 1, 1)), 1e-3)  # fmt: skip
    assert np.abs(log.x - points).max() < 1e-9
    np.testing.assert_allclose(log.thrust_n[-1], params.hover_thrust_n, rtol=1e-9)


@pytest.mark.parametrize("params", PRESETS, ids=lambda p: p.name)
def test_position_step_settles(params):
    fleet = FleetParams.from_params(params, 1)
    start = np.array([[0.0, 0.0, 1.0]])
    goal = np.array([[1.0, -0.5, 1.5]])
    steps = 6000
    log = simulate_tracking(QuadrotorState.hover(start), fleet, GeometricGains.for_vehicle(params),
                            hover_reference(goal, steps), np.zeros((steps + 1, 1, 3)), 1e-3)  # fmt: skip
    err = np.linalg.norm(log.x[:, 0] - goal[0], axis=1)
    assert err[-1] < 1e-3  # settled
    assert err[4000:].max() < 1e-2  # and stays
    # The approach is well damped: projected on the step direction, overshoot below 10 %.
    direction = (goal - start)[0] / np.linalg.norm(goal - start)
    progress = (log.x[:, 0] - start[0]) @ direction / np.linalg.norm(goal - start)
    assert progress.max() < 1.10
    R = log.R[:, 0]
    assert np.abs(np.einsum("kji,kjl->kil", R, R) - np.eye(3)).max() < 1e-12


def test_bad_parameters_raise_value_error():
    good = dict(
        mass_kg=1.0, inertia_kgm2=[0.01, 0.01, 0.02], arm_length_m=0.2, rotor_thrust_min_n=0.0,
        rotor_thrust_max_n=5.0, yaw_moment_coefficient_m=0.01,
    )  # fmt: skip
    QuadrotorParams(**good)
    for key, value, word in [
        ("mass_kg", -1.0, "mass_kg"),
        ("inertia_kgm2", [[0.01, 0.1, 0], [0, 0.01, 0], [0, 0, 0.02]], "symmetric"),
        ("inertia_kgm2", [0.01, -0.01, 0.02], "positive definite"),
        ("rotor_thrust_max_n", 1.0, "hover"),
        ("rotor_thrust_min_n", 6.0, "rotor thrust limits"),
        ("configuration", "h", "configuration"),
    ]:
        with pytest.raises(ValueError, match=word):
            QuadrotorParams(**{**good, key: value})
    with pytest.raises(ValueError, match="params must hold 3"):
        FleetParams.from_params([quadrotor_1p5kg()] * 2, 3)
    with pytest.raises(ValueError, match="R must have shape"):
        QuadrotorState(x=np.zeros((2, 3)), v=np.zeros((2, 3)), R=np.zeros((3, 3, 3)),
                       Omega=np.zeros((2, 3)))  # fmt: skip
