"""Trajectory: evaluation and time derivatives, holding outside [0, t*], circles, arc length."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.geometry.trajectory import Trajectory, bezier_trajectory, circle_trajectory

SETTINGS = settings(max_examples=30, deadline=None, derandomize=True)


@st.composite
def trajectories(draw, max_pieces: int = 3):
    """Random piecewise curves (not necessarily continuous across breaks)."""
    degree = draw(st.integers(1, 12))
    pieces = draw(st.integers(1, max_pieces))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    breaks = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 5.0, pieces))])
    return Trajectory(breaks, rng.normal(scale=4.0, size=(pieces, degree + 1, 3)))


def interior_times(traj: Trajectory, rng: np.random.Generator, margin: float) -> np.ndarray:
    """Times at least `margin` away from every break (finite differences stay on one piece)."""
    k = rng.integers(0, traj.n_pieces, 20)
    lo, hi = traj.breaks[k] + margin, traj.breaks[k + 1] - margin
    return lo + rng.uniform(0.0, 1.0, 20) * (hi - lo)


@SETTINGS
@given(trajectories(), st.integers(0, 2**32 - 1))
def test_derivatives_match_central_differences(traj, seed):
    h = 1e-4
    t = interior_times(traj, np.random.default_rng(seed), 2 * h)
    x, v, a = (traj.evaluate(t, d) for d in range(3))
    v_fd = (traj.evaluate(t + h) - traj.evaluate(t - h)) / (2 * h)
    a_fd = (traj.evaluate(t + h, 1) - traj.evaluate(t - h, 1)) / (2 * h)
    scale_v = np.abs(v).max() + np.abs(traj.evaluate(t, 3)).max() * h**2
    np.testing.assert_allclose(v, v_fd, atol=1e-5 * (1 + scale_v))
    scale_a = np.abs(a).max() + np.abs(traj.evaluate(t, 3)).max()
    np.testing.assert_allclose(a, a_fd, atol=1e-5 * (1 + scale_a))
    assert x.shape == v.shape == a.shape == (20, 3)


@SETTINGS
@given(trajectories())
def test_outside_the_duration_the_vehicle_is_held(traj):
    before = np.array([-3.0, -1e-9])
    after = traj.duration + np.array([1e-9, 7.0])
    np.testing.assert_array_equal(traj.evaluate(before), np.tile(traj.start, (2, 1)))
    np.testing.assert_array_equal(traj.evaluate(after), np.tile(traj.goal, (2, 1)))
    for d in (1, 2, 3):
        assert np.all(traj.evaluate(np.concatenate([before, after]), d) == 0.0)
    np.testing.assert_array_equal(traj.evaluate(traj.duration), traj.goal)
    np.testing.assert_array_equal(traj.evaluate(0.0), traj.start)
    assert traj.evaluate(0.5).shape == (3,)


@SETTINGS
@given(trajectories(), st.integers(0, 2**32 - 1))
def test_pieces_on_a_finer_break_set_reproduce_the_curve(traj, seed):
    rng = np.random.default_rng(seed)
    extra = rng.uniform(0.0, traj.duration + 2.0, 4)
    breaks = np.unique(np.concatenate([traj.breaks, extra, [traj.duration + 2.0]]))
    pieces = traj.pieces_on(breaks)
    refined = Trajectory(breaks, pieces)
    t = np.linspace(0.0, breaks[-1], 777)
    # at own breaks the two pick different sides of a possibly discontinuous curve
    t = t[np.min(np.abs(t[:, None] - traj.breaks[None, :]), axis=1) > 1e-9]
    np.testing.assert_allclose(refined.evaluate(t), traj.evaluate(t), atol=1e-9 * 4.0)


def test_pieces_on_rejects_a_break_set_that_skips_own_breaks():
    traj = Trajectory(np.array([0.0, 1.0, 2.0]), np.zeros((2, 4, 3)))
    with pytest.raises(ValueError, match="own breaks"):
        traj.pieces_on(np.array([0.0, 2.0]))


def test_circle_is_accurate_to_a_micrometre_at_constant_speed():
    center, radius, speed, phase = np.array([1.0, -2.0, 3.0]), 2.0, 1.3, 0.4
    traj = circle_trajectory(center, radius, speed, phase, duration=40.0)
    assert traj.degree == 7 and traj.n_pieces > 1
    t = np.linspace(0.0, 40.0, 100_001)
    omega = speed / radius
    exact = center + radius * np.stack(
        [np.cos(phase + omega * t), np.sin(phase + omega * t), np.zeros_like(t)], axis=1
    )
    error = np.linalg.norm(traj.evaluate(t) - exact, axis=1).max()
    print(f"circle max position error: {error:.3e} m over {traj.n_pieces} pieces")
    assert error <= 1e-6
    speeds = np.linalg.norm(traj.evaluate(t, 1), axis=1)
    np.testing.assert_allclose(speeds, speed, rtol=1e-6)
    accel = np.linalg.norm(traj.evaluate(t, 2), axis=1)
    np.testing.assert_allclose(accel, speed**2 / radius, rtol=1e-5)
    # C^3 across breaks: the Hermite pieces match position and three derivatives
    inner = traj.breaks[1:-1]
    for d in range(4):
        left = traj.evaluate(inner - 1e-12, d)
        right = traj.evaluate(inner, d)
        np.testing.assert_allclose(left, right, atol=1e-6 * (1 + omega**d * radius))
    assert traj.length() == pytest.approx(speed * 40.0, rel=1e-7)


def test_clockwise_circle_for_negative_speed():
    traj = circle_trajectory(np.zeros(3), 1.0, -1.0, 0.0, duration=1.0)
    v0 = traj.evaluate(0.0, 1)
    assert v0[1] < 0.0  # at phase 0 counter-clockwise would move towards +y


@SETTINGS
@given(trajectories(max_pieces=2))
def test_length_matches_a_dense_polyline(traj):
    polyline = 0.0
    for k in range(traj.n_pieces):
        # sample each piece on its own closed interval: pieces may jump at a break
        piece = Trajectory(np.array([0.0, 1.0]), traj.control_points[k : k + 1])
        x = piece.evaluate(np.linspace(0.0, 1.0, 20_001))
        fine = np.linalg.norm(np.diff(x, axis=0), axis=1).sum()
        coarse = np.linalg.norm(np.diff(x[::2], axis=0), axis=1).sum()
        polyline += fine + (fine - coarse) / 3.0  # Richardson: the chord error is O(h^2)
    assert traj.length() == pytest.approx(polyline, rel=1e-9)


def test_straight_line_length_is_exact():
    p = np.linspace([0.0, 0.0, 0.0], [3.0, 4.0, 12.0], 6)
    traj = bezier_trajectory(p, 2.0)
    assert traj.length() == pytest.approx(13.0, rel=1e-12)
    assert traj.duration == 2.0 and traj.degree == 5 and traj.n_pieces == 1


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: Trajectory(np.array([1.0, 2.0]), np.zeros((1, 3, 3))), r"breaks\[0\]"),
        (lambda: Trajectory(np.array([0.0, 2.0, 1.0]), np.zeros((2, 3, 3))), "increasing"),
        (lambda: Trajectory(np.array([0.0, 2.0]), np.zeros((2, 3, 3))), "control_points"),
        (lambda: bezier_trajectory(np.zeros((4, 2)), 1.0), "control_points"),
        (lambda: bezier_trajectory(np.zeros((4, 3)), 0.0), "duration"),
        (lambda: circle_trajectory(np.zeros(3), -1.0, 1.0, 0.0, 5.0), "radius"),
        (lambda: circle_trajectory(np.zeros(3), 1.0, 1.0, 0.0, 5.0, degree=6), "odd"),
        (lambda: circle_trajectory(np.zeros(2), 1.0, 1.0, 0.0, 5.0), "center"),
        (lambda: bezier_trajectory(np.zeros((4, 3)), 1.0).evaluate(0.5, -1), "derivative"),
        (lambda: bezier_trajectory(np.zeros((4, 3)), 1.0).evaluate(np.nan), "finite"),
    ],
)
def test_bad_input_names_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()
