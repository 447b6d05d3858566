"""Bounded input disturbances, and the path-following error x_PF (11) with its SO(3) maps."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from fleetsync.following import (
    FleetParams,
    GeometricGains,
    InputDisturbance,
    QuadrotorState,
    attitude_error,
    constant_disturbance,
    hat,
    no_disturbance,
    path_following_error,
    quadrotor_1p5kg,
    random_disturbance,
    simulate_tracking,
    sinusoidal_disturbance,
    vee,
)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    thrust=st.floats(0.0, 3.0),
    moment=st.floats(0.0, 0.2),
    period=st.floats(0.01, 0.5),
)
def test_random_disturbance_stays_within_its_bounds_and_is_seeded(seed, thrust, moment, period):
    n = 3
    d = random_disturbance(n, thrust, [moment, 0.5 * moment, 0.1 * moment], duration_s=4.0,
                           period_s=period, seed=seed)  # fmt: skip
    bound = np.array([thrust, moment, 0.5 * moment, 0.1 * moment])
    samples = np.array([d.evaluate(t) for t in np.linspace(-1.0, 6.0, 701)])
    assert np.all(np.abs(samples) <= bound + 1e-12)
    assert np.all(d.bound() <= bound + 1e-12)
    again = random_disturbance(n, thrust, [moment, 0.5 * moment, 0.1 * moment], duration_s=4.0,
                               period_s=period, seed=seed)  # fmt: skip
    np.testing.assert_array_equal(samples, [again.evaluate(t) for t in np.linspace(-1, 6, 701)])
    # Continuous: linear between knots, so a step of dt moves it by at most 2 bound dt / period.
    jump = np.abs(np.diff(samples, axis=0)).max(axis=(0, 1))
    assert np.all(jump <= 2 * bound * (7.0 / 700) / period + 1e-12)


def test_random_disturbance_differs_between_seeds_and_vehicles():
    a = random_disturbance(4, 1.0, 0.1, duration_s=2.0, seed=1)
    b = random_disturbance(4, 1.0, 0.1, duration_s=2.0, seed=2)
    assert not np.allclose(a.evaluate(0.55), b.evaluate(0.55))
    values = a.evaluate(0.55)
    assert len(np.unique(values[:, 0])) == 4


def test_constant_and_sinusoid_values_and_sums():
    c = constant_disturbance(2, [0.5, -0.5], [0.01, 0.02, -0.03])
    np.testing.assert_allclose(
        c.evaluate(3.0), [[0.5, 0.01, 0.02, -0.03], [-0.5, 0.01, 0.02, -0.03]]
    )
    s = sinusoidal_disturbance(2, 1.0, 0.1, frequency_hz=2.0, phase_rad=0.3)
    t = 0.137
    np.testing.assert_allclose(s.evaluate(t)[:, 0], np.sin(2 * np.pi * 2.0 * t + 0.3))
    np.testing.assert_allclose(s.evaluate(t)[:, 3], 0.1 * np.sin(2 * np.pi * 2.0 * t + 0.3))
    r = random_disturbance(2, 0.2, 0.01, duration_s=1.0, seed=5)
    total = c + s + r
    np.testing.assert_allclose(total.evaluate(t), c.evaluate(t) + s.evaluate(t) + r.evaluate(t))
    np.testing.assert_allclose(total.bound(), c.bound() + s.bound() + r.bound())
    np.testing.assert_array_equal(no_disturbance(2).evaluate(1.0), 0.0)


def test_disturbance_bad_input_raises_value_error():
    with pytest.raises(ValueError, match="moment to"):
        constant_disturbance(2, 0.1, [0.1, 0.2])
    with pytest.raises(ValueError, match="amplitudes must be >= 0"):
        sinusoidal_disturbance(1, -1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="period_s"):
        random_disturbance(1, 1.0, 0.1, duration_s=1.0, period_s=0.0)
    with pytest.raises(ValueError, match="2 and 3 vehicles"):
        no_disturbance(2) + no_disturbance(3)


def test_disturbed_hover_error_is_bounded_and_grows_with_the_disturbance():
    params = quadrotor_1p5kg()
    fleet = FleetParams.from_params(params, 2)
    steps = 5000
    point = np.array([[0.0, 0.0, 5.0], [4.0, 0.0, 5.0]])
    reference = np.zeros((steps + 1, 2, 5, 3))
    reference[:, :, 0] = point
    # Vehicle 2 gets twice the disturbance of vehicle 1 (same seed-drawn shape).
    shape = random_disturbance(1, 1.0, 0.02, duration_s=5.0, period_s=0.2, seed=3)
    table = np.concatenate([shape.random_table, 2 * shape.random_table], axis=1)
    z = np.zeros((2, 4))
    d = InputDisturbance(z, z, z, z, random_period_s=0.2, random_table=table)
    log = simulate_tracking(QuadrotorState.hover(point), fleet, GeometricGains.for_vehicle(params),
                            reference, np.zeros((steps + 1, 2, 3)), 1e-3, disturbance=d)  # fmt: skip
    err = np.linalg.norm(log.x_pf[:, :, 0:3], axis=2).max(axis=0)
    assert 1e-3 < err[0] < 0.2
    assert err[1] > 1.5 * err[0]


@settings(max_examples=25, deadline=None)
@given(
    axis=st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
        lambda a: np.linalg.norm(a) > 0.1
    ),
    angle=st.floats(0.0, np.pi),
    seed=st.integers(0, 1000),
)
def test_attitude_error_is_sin_angle_times_axis(axis, angle, seed):
    u = np.asarray(axis) / np.linalg.norm(axis)
    R_d = Rotation.random(random_state=seed).as_matrix()
    R = R_d @ Rotation.from_rotvec(u * angle).as_matrix()
    np.testing.assert_allclose(attitude_error(R, R_d), np.sin(angle) * u, atol=1e-12)


def test_hat_vee_and_path_following_error_signs():
    w = np.array([[0.3, -1.2, 2.0], [1.0, 0.0, -0.5]])
    u = np.array([0.7, 0.1, -0.4])
    np.testing.assert_allclose(hat(w) @ u, np.cross(w, u))
    np.testing.assert_allclose(vee(hat(w)), w)
    R = Rotation.random(2, random_state=0).as_matrix()
    x_pf = path_following_error(
        x=[[0.0, 0, 0], [1, 1, 1]], v=[[1.0, 0, 0], [0, 0, 0]], R=R,
        x_d=[[1.0, 0, 0], [1, 1, 1]], xdot_d=[[1.0, 0, 0], [0, 2, 0]], R_d=R,
    )  # fmt: skip
    # e_x = x_d - x (8): a vehicle behind its reference has e_x along the path.
    np.testing.assert_allclose(x_pf[0], [1, 0, 0, 0, 0, 0, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(x_pf[1], [0, 0, 0, 0, 2, 0, 0, 0, 0], atol=1e-15)
    with pytest.raises(ValueError, match="x_d must have shape"):
        path_following_error(np.zeros((2, 3)), np.zeros((2, 3)), R, np.zeros((3, 3)),
                             np.zeros((2, 3)), R)  # fmt: skip
