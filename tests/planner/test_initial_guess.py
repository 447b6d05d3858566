"""The initial guess where many vehicles meet at one point: interleaved rings, certified clear."""

from __future__ import annotations

import numpy as np

from planner import bernstein as bz
from planner.initial_guess import initial_guess
from planner.scenarios import circle_antipodal_problem


def _closest(points: np.ndarray) -> float:
    """Certified lower bound of the smallest pair distance on the whole curves, m."""
    iu, ju = np.triu_indices(points.shape[0], 1)
    coeffs = bz.squared_norm_batch(points[iu] - points[ju])
    lower, _, _ = bz.certified_minimum_batch(coeffs, 1e-6)
    return float(np.sqrt(max(float(lower.min()), 0.0)))


def _at_middle(points: np.ndarray) -> np.ndarray:
    """Every vehicle's guessed position halfway through its flight, (n, 3) m."""
    return np.array([bz.evaluate(p, np.array([0.5]))[0] for p in points])


def _one_roundabout_radius(n: int, factor: float, clearance: float) -> float:
    """Radius of one regular n-gon roundabout of side factor * E, m."""
    return factor * clearance / (2.0 * np.sin(np.pi / n))


def test_planar_guess_for_64_vehicles_is_clear_on_rings_much_tighter_than_one_roundabout():
    """IPOPT starts feasible, and near the plan: two rings at ~6 m, not one 11.2 m roundabout."""
    problem = circle_antipodal_problem(64)
    guess = initial_guess(problem, 20.0)
    factor = problem.settings.detour_factor
    assert _closest(guess) >= 0.99 * factor * problem.clearance
    radius = np.linalg.norm(_at_middle(guess)[:, :2], axis=1)
    assert radius.max() < 0.7 * _one_roundabout_radius(64, factor, problem.clearance)
    assert np.unique(np.round(radius, 6)).size >= 2  # more than one ring
    assert np.all(guess[:, :, 2] == 10.0)  # still in the plane
    assert np.array_equal(guess, initial_guess(problem, 20.0))  # deterministic


def test_sixteen_vehicles_keep_the_single_roundabout():
    """Below the ring threshold (18 at one point) every vehicle passes on one polygon."""
    problem = circle_antipodal_problem(16)
    guess = initial_guess(problem, 20.0)
    factor = problem.settings.detour_factor
    assert _closest(guess) >= 0.99 * factor * problem.clearance
    radius = np.linalg.norm(_at_middle(guess)[:, :2], axis=1)
    assert np.allclose(radius, radius[0])


def test_guess_in_3d_keeps_its_height_levels():
    """With z free the 3-D guess spreads the fleet over height levels (rings are planar)."""
    problem = circle_antipodal_problem(64, planar=False)
    guess = initial_guess(problem, 20.0)
    heights = _at_middle(guess)[:, 2]
    assert np.unique(np.round(heights, 6)).size >= 3
    radius = np.linalg.norm(_at_middle(guess)[:, :2], axis=1)
    assert np.allclose(radius, radius[0])


def test_3d_guess_takes_a_level_count_whose_roundabouts_close_up():
    """64 vehicles on floor(sqrt(32)) = 5 levels left the last and first by heading 4 ranks
    apart on one level (0.90 m at the meeting): the guess takes a clear count instead."""
    factor = circle_antipodal_problem(2).settings.detour_factor
    for n in (32, 64):
        problem = circle_antipodal_problem(n, planar=False)
        guess = initial_guess(problem, 20.0)
        assert _closest(guess) >= 0.99 * factor * problem.clearance
        heights = np.unique(np.round(_at_middle(guess)[:, 2], 6))
        assert heights.size >= 3 and n % heights.size == 0
        assert np.array_equal(guess, initial_guess(problem, 20.0))  # deterministic


def _wall_problem(fence_top: float):
    from planner import PlanningProblem
    from planner.obstacles import Box

    starts = np.array([[-8.0, -3.0, 2.0], [-8.0, 3.0, 2.0], [8.0, -3.0, 2.0], [8.0, 3.0, 2.0]])
    return PlanningProblem(
        names=("w1", "w2", "w3", "w4"),
        starts=starts,
        goals=starts * np.array([-1.0, -1.0, 1.0]),
        v_min=0.0,
        v_max=3.0,
        a_max=3.0,
        clearance=1.0,
        t_final=14.0,
        objective="energy",
        start_velocities=np.zeros((4, 3)),
        goal_velocities=np.zeros((4, 3)),
        start_accelerations=np.zeros((4, 3)),
        goal_accelerations=np.zeros((4, 3)),
        obstacles=(Box(np.array([0.0, 0.0, 2.5]), np.array([0.5, 10.0, 2.5])),),
        obstacle_clearance=0.5,
        geofence=(np.array([-10.0, -10.0, 0.5]), np.array([10.0, 10.0, fence_top])),
    )


def test_a_wall_across_the_room_is_crossed_over_the_top():
    """A wall as wide as the geofence leaves no way round: the guess climbs over it (the
    lateral push alone left every path through it and IPOPT declared the mission
    infeasible), and the plan is found and certified."""
    from planner import plan
    from planner.scenarios import certify_arguments
    from verify.plan_check import certify_plan

    problem = _wall_problem(8.0)
    guess = initial_guess(problem, 14.0)
    wall = problem.obstacles[0]
    taus = np.linspace(0.0, 1.0, 201)
    for points in guess:
        assert np.min(wall.signed_distance(bz.evaluate(points, taus))) >= 0.5
    top = max(float(bz.evaluate(p, taus)[:, 2].max()) for p in guess)
    assert 5.5 <= top <= 8.0 + 1e-9
    result = plan(problem)
    assert certify_plan(list(result.trajectories), **certify_arguments(problem)).feasible
