"""Export to uav_trajectories polynomials and sampled CSV, checked through the text itself.

The reference reads the CSV back with numpy.loadtxt and evaluates each row with
numpy.polynomial (independent of planner.export's Horner loop); the truth is
Trajectory.evaluate (de Casteljau on the Bezier pieces).
"""

from __future__ import annotations

import io

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import polynomial as npoly

from fleetsync.geometry.trajectory import Trajectory, bezier_trajectory, circle_trajectory
from fleetsync.planner.export import (
    UAV_TRAJECTORIES_HEADER,
    PolynomialExport,
    evaluate_uav_trajectories,
    evaluate_uav_yaw,
    sample_times,
    sampled_csv,
    to_uav_trajectories,
    uav_trajectories_csv,
)

SETTINGS = settings(max_examples=25, deadline=None, derandomize=True)


def reference_evaluate(text: str, t: np.ndarray, derivative: int = 0) -> np.ndarray:
    """Evaluate the uav_trajectories CSV text at global times in [0, duration]: (m, 4)."""
    rows = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    ends = np.cumsum(rows[:, 0])
    starts = ends - rows[:, 0]
    piece = np.minimum(np.searchsorted(ends, t, side="right"), rows.shape[0] - 1)
    out = np.empty((t.shape[0], 4))
    for p in np.unique(piece):
        sel = piece == p
        coeffs = rows[p, 1:].reshape(4, 8)
        for axis in range(4):
            c = npoly.polyder(coeffs[axis], derivative) if derivative else coeffs[axis]
            out[sel, axis] = npoly.polyval(t[sel] - starts[p], c)
    return out


def continuous_trajectory(
    rng: np.random.Generator, degree: int, n_pieces: int, scale: float = 10.0
) -> Trajectory:
    """Random C0 piecewise Bezier curve with uneven breaks."""
    points = rng.uniform(-scale, scale, (n_pieces, degree + 1, 3))
    points[1:, 0] = points[:-1, -1]
    breaks = np.concatenate([[0.0], np.cumsum(rng.uniform(0.3, 6.0, n_pieces))])
    return Trajectory(breaks, points)


def dense_times(traj: Trajectory, count: int = 4001) -> np.ndarray:
    return np.unique(np.concatenate([np.linspace(0.0, traj.duration, count), traj.breaks]))


def off_breaks(traj: Trajectory, t: np.ndarray) -> np.ndarray:
    """Times away from the interior breaks, where a C0 trajectory's velocity jumps."""
    gap = np.abs(t[:, None] - traj.breaks[None, 1:-1]).min(axis=1, initial=np.inf)
    return t[gap > 1e-9]


def max_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b, axis=1).max())


# --------------------------------------------------------------------------- exact (N <= 7)


@SETTINGS
@given(
    degree=st.integers(0, 7),
    n_pieces=st.integers(1, 3),
    seed=st.integers(0, 2**32 - 1),
)
def test_degree_up_to_7_is_exported_exactly(degree: int, n_pieces: int, seed: int) -> None:
    traj = continuous_trajectory(np.random.default_rng(seed), degree, n_pieces, scale=50.0)
    export = to_uav_trajectories(traj)
    assert export.exact and export.certified
    assert export.n_pieces == n_pieces
    np.testing.assert_allclose(export.durations, np.diff(traj.breaks), rtol=1e-15)
    assert np.all(export.coefficients[:, :3, degree + 1 :] == 0.0)

    text = uav_trajectories_csv(export)
    t = dense_times(traj)
    for derivative in (0, 1, 2):
        tt = off_breaks(traj, t) if derivative else t
        got = reference_evaluate(text, tt, derivative)[:, :3]
        truth = traj.evaluate(tt, derivative)
        scale = 1.0 + float(np.abs(truth).max())
        assert max_error(got, truth) <= 1e-9 * scale
    assert export.max_deviation_m <= 1e-9 * 50.0


def test_circle_path_keeps_its_pieces_and_yaw_rate() -> None:
    circle = circle_trajectory(
        [1.0, -2.0, 1.5], radius=2.0, speed=1.5, phase_rad=0.3, duration=20.0
    )
    export = to_uav_trajectories(circle, yaw=lambda t: 0.75 * t + 0.3)
    assert export.exact and export.n_pieces == circle.n_pieces
    t = dense_times(circle)
    assert max_error(evaluate_uav_trajectories(export, t), circle.evaluate(t)) <= 1e-9
    assert max_error(evaluate_uav_trajectories(export, t, 1), circle.evaluate(t, 1)) <= 1e-9
    # a linear yaw is interpolated exactly by the degree-7 yaw polynomial
    np.testing.assert_allclose(evaluate_uav_yaw(export, t), 0.75 * t + 0.3, atol=1e-9)
    np.testing.assert_allclose(evaluate_uav_yaw(export, t, 1), 0.75, atol=1e-9)


# --------------------------------------------------------------------------- fit (N > 7)


@SETTINGS
@given(
    degree=st.integers(8, 12),
    n_pieces=st.integers(1, 2),
    tol_m=st.sampled_from([1e-3, 1e-4]),
    seed=st.integers(0, 2**32 - 1),
)
def test_high_degree_fit_stays_within_tolerance(
    degree: int, n_pieces: int, tol_m: float, seed: int
) -> None:
    traj = continuous_trajectory(np.random.default_rng(seed), degree, n_pieces)
    export = to_uav_trajectories(traj, tol_m=tol_m)
    assert not export.exact and export.certified
    assert export.max_deviation_m <= tol_m
    assert export.duration == pytest.approx(traj.duration, rel=1e-14)
    # every trajectory break is a piece boundary
    assert np.all(np.min(np.abs(export.breaks[:, None] - traj.breaks[None, :]), axis=0) < 1e-12)

    text = uav_trajectories_csv(export)
    t = dense_times(traj, 20001)
    position_error = max_error(reference_evaluate(text, t)[:, :3], traj.evaluate(t))
    t = off_breaks(traj, t)
    velocity_error = max_error(reference_evaluate(text, t, 1)[:, :3], traj.evaluate(t, 1))
    # the certified bounds hold on a grid far denser than the one the export checked
    assert position_error <= export.max_deviation_m <= tol_m
    assert velocity_error <= export.max_velocity_deviation_mps * (1.0 + 1e-9) + 1e-12
    assert export.sampled_deviation_m <= export.max_deviation_m


def test_certified_bound_is_tight() -> None:
    traj = continuous_trajectory(np.random.default_rng(7), 11, 1)
    export = to_uav_trajectories(traj, tol_m=1e-3)
    t = np.linspace(0.0, traj.duration, 200001)
    worst = max_error(evaluate_uav_trajectories(export, t), traj.evaluate(t))
    assert worst <= export.max_deviation_m <= 1.02 * worst + 1e-12


@pytest.mark.parametrize("max_degree", [3, 5, 7])
def test_fit_is_smooth_at_every_joint(max_degree: int) -> None:
    """Position, velocity and (degree >= 5) acceleration match the trajectory at joints."""
    traj = continuous_trajectory(np.random.default_rng(3), 10, 1)
    export = to_uav_trajectories(traj, max_degree=max_degree, tol_m=1e-4)
    assert export.n_pieces > 2
    assert np.all(export.coefficients[:, :, max_degree + 1 :] == 0.0)
    joints = export.breaks[1:-1]
    ends = export.durations[:-1]
    rows = export.coefficients
    orders = (0, 1, 2) if max_degree >= 5 else (0, 1)
    for m in orders:
        left = np.stack(
            [
                [npoly.polyval(s, npoly.polyder(rows[p, a], m)) for a in range(3)]
                for p, s in enumerate(ends)
            ]
        )
        right = np.stack(
            [[npoly.polyder(rows[p + 1, a], m)[0] for a in range(3)] for p in range(len(ends))]
        )
        truth = traj.evaluate(joints, m)
        scale = 1.0 + float(np.abs(truth).max())
        assert max_error(left, truth) <= 1e-8 * scale
        assert max_error(right, truth) <= 1e-8 * scale


def test_callable_yaw_is_fitted_within_its_tolerance() -> None:
    traj = continuous_trajectory(np.random.default_rng(5), 9, 1)
    export = to_uav_trajectories(traj, yaw=lambda t: np.sin(2.0 * t), tol_yaw_rad=1e-4)
    t = np.linspace(0.0, traj.duration, 20001)
    error = np.abs(evaluate_uav_yaw(export, t) - np.sin(2.0 * t)).max()
    assert error <= 1e-4
    assert export.max_yaw_deviation_rad <= 1e-4
    # Lobatto nodes include both ends, so the yaw is continuous across joints
    starts = evaluate_uav_yaw(export, export.breaks[1:-1])
    lefts = [
        npoly.polyval(h, c)
        for h, c in zip(export.durations[:-1], export.coefficients[:-1, 3], strict=True)
    ]
    np.testing.assert_allclose(lefts, starts, atol=1e-12)


def test_constant_yaw_row() -> None:
    export = to_uav_trajectories(continuous_trajectory(np.random.default_rng(1), 9, 1), yaw=1.25)
    assert np.all(export.coefficients[:, 3, 0] == 1.25)
    assert np.all(export.coefficients[:, 3, 1:] == 0.0)
    assert export.max_yaw_deviation_rad == 0.0


def test_unreachable_tolerances_raise() -> None:
    traj = continuous_trajectory(np.random.default_rng(2), 12, 1)
    with pytest.raises(ValueError, match="tol_m"):
        to_uav_trajectories(traj, tol_m=1e-3, max_pieces=2)
    wrapped = lambda t: np.mod(3.0 * t, 2.0 * np.pi) - np.pi  # noqa: E731 - jumps by 2 pi
    with pytest.raises(ValueError, match="tol_yaw_rad"):
        to_uav_trajectories(traj, yaw=wrapped, max_pieces=64)


# --------------------------------------------------------------------------- evaluation and CSV


def test_evaluation_is_held_outside_the_time_span() -> None:
    traj = continuous_trajectory(np.random.default_rng(4), 8, 2)
    export = to_uav_trajectories(traj)
    t = np.array([-3.0, -1e-9, traj.duration + 1e-9, traj.duration + 5.0])
    for m in (0, 1, 2):
        np.testing.assert_allclose(
            evaluate_uav_trajectories(export, t, m), traj.evaluate(t, m), atol=1e-3
        )
    assert evaluate_uav_trajectories(export, 0.0).shape == (3,)
    np.testing.assert_allclose(evaluate_uav_trajectories(export, -1.0), traj.start, atol=1e-12)


def test_uav_trajectories_csv_parses_back_to_the_same_numbers() -> None:
    traj = continuous_trajectory(np.random.default_rng(6), 10, 2)
    export = to_uav_trajectories(traj, yaw=lambda t: 0.1 * t**2)
    text = uav_trajectories_csv(export)
    lines = text.splitlines()
    assert lines[0] == UAV_TRAJECTORIES_HEADER
    assert lines[0].split(",")[:3] == ["Duration", "x^0", "x^1"]
    assert lines[0].split(",")[-1] == "yaw^7" and len(lines[0].split(",")) == 33
    assert len(lines) == export.n_pieces + 1 and text.endswith("\n")
    rows = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    np.testing.assert_array_equal(rows[:, 0], export.durations)
    np.testing.assert_array_equal(rows[:, 1:].reshape(-1, 4, 8), export.coefficients)


@pytest.mark.parametrize(
    ("duration", "rate_hz", "expected"),
    [
        (2.5, 2.0, [0.0, 0.5, 1.0, 1.5, 2.0, 2.5]),
        (2.55, 2.0, [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 2.55]),
        (0.3, 10.0, [0.0, 0.1, 0.2, 0.3]),  # 0.3 * 10 is 2.9999999999999996 in floating point
    ],
)
def test_sampled_csv_rows(duration: float, rate_hz: float, expected: list[float]) -> None:
    traj = bezier_trajectory(np.random.default_rng(8).uniform(-3.0, 3.0, (9, 3)), duration)
    text = sampled_csv(traj, rate_hz)
    assert text.splitlines()[0] == "t,x,y,z,vx,vy,vz,ax,ay,az"
    data = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    np.testing.assert_allclose(data[:, 0], expected, rtol=0, atol=1e-12)
    assert data[-1, 0] == duration
    t = data[:, 0]
    np.testing.assert_array_equal(data[:, 1:4], traj.evaluate(t))
    np.testing.assert_array_equal(data[:, 4:7], traj.evaluate(t, 1))
    np.testing.assert_array_equal(data[:, 7:10], traj.evaluate(t, 2))
    np.testing.assert_array_equal(sample_times(duration, rate_hz), t)


# --------------------------------------------------------------------------- bad input


TRAJ = bezier_trajectory(np.arange(30.0).reshape(10, 3), 4.0)


def _export() -> PolynomialExport:
    return to_uav_trajectories(TRAJ)


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: to_uav_trajectories(np.zeros((8, 3))), "trajectory"),
        (lambda: to_uav_trajectories(TRAJ, yaw=float("nan")), "yaw"),
        (lambda: to_uav_trajectories(TRAJ, yaw="north"), "yaw"),
        (lambda: to_uav_trajectories(TRAJ, yaw=True), "yaw"),
        (lambda: to_uav_trajectories(TRAJ, yaw=lambda t: 0.0), "yaw"),
        (lambda: to_uav_trajectories(TRAJ, yaw=lambda t: t + np.inf), "yaw"),
        (lambda: to_uav_trajectories(TRAJ, max_degree=0), "max_degree"),
        (lambda: to_uav_trajectories(TRAJ, max_degree=8), "max_degree"),
        (lambda: to_uav_trajectories(TRAJ, max_degree=7.0), "max_degree"),
        (lambda: to_uav_trajectories(TRAJ, max_degree=True), "max_degree"),
        (lambda: to_uav_trajectories(TRAJ, tol_m=0.0), "tol_m"),
        (lambda: to_uav_trajectories(TRAJ, tol_m=-1e-3), "tol_m"),
        (lambda: to_uav_trajectories(TRAJ, tol_m=float("nan")), "tol_m"),
        (lambda: to_uav_trajectories(TRAJ, tol_m=float("inf")), "tol_m"),
        (lambda: to_uav_trajectories(TRAJ, tol_m="1e-3"), "tol_m"),
        (lambda: to_uav_trajectories(TRAJ, tol_yaw_rad=0.0), "tol_yaw_rad"),
        (lambda: to_uav_trajectories(TRAJ, max_pieces=0), "max_pieces"),
        (lambda: uav_trajectories_csv(TRAJ), "export"),
        (lambda: evaluate_uav_trajectories(TRAJ, 0.0), "export"),
        (lambda: evaluate_uav_trajectories(_export(), [0.0, np.nan]), "t"),
        (lambda: evaluate_uav_trajectories(_export(), np.zeros((2, 2))), "t"),
        (lambda: evaluate_uav_trajectories(_export(), 0.0, derivative=-1), "derivative"),
        (lambda: evaluate_uav_yaw(_export(), 0.0, derivative=1.5), "derivative"),
        (lambda: sampled_csv(_export(), 10.0), "trajectory"),
        (lambda: sampled_csv(TRAJ, 0.0), "rate_hz"),
        (lambda: sampled_csv(TRAJ, float("nan")), "rate_hz"),
        (lambda: sampled_csv(TRAJ, -5.0), "rate_hz"),
        (lambda: sampled_csv(TRAJ, 1e12), "rate_hz"),
        (lambda: PolynomialExport(np.array([1.0, 0.0]), np.zeros((2, 4, 8))), "durations"),
        (lambda: PolynomialExport(np.array([1.0]), np.zeros((1, 3, 8))), "coefficients"),
        (lambda: PolynomialExport(np.array([1.0]), np.full((1, 4, 8), np.nan)), "coefficients"),
    ],
)
def test_bad_arguments_raise_value_error_naming_them(call, name: str) -> None:
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        call()
