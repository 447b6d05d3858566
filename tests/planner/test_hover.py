"""Hover-to-hover missions: vehicles that start and end at rest, or hold still in place."""

from __future__ import annotations

import numpy as np
import pytest

from fleetsync.geometry.trajectory import bezier_trajectory
from fleetsync.planner import Constraint, PlanningInfeasible, PlanningProblem, plan
from fleetsync.planner.scenarios import certify_arguments
from fleetsync.verify.plan_check import certify_plan

ZERO = np.zeros((4, 3))


def _cross(**changes) -> PlanningProblem:
    """Three vehicles crossing over the origin at 1 m height, the fourth hovering there."""
    args = {
        "names": ("a", "b", "c", "d"),
        "starts": np.array([[-4.0, 0.0, 1.0], [4.0, 0.0, 1.0], [0.0, -4.0, 1.0], [0.0, 0.0, 1.0]]),
        "goals": np.array([[4.0, 0.0, 1.0], [-4.0, 0.0, 1.0], [0.0, 4.0, 1.0], [0.0, 0.0, 1.0]]),
        "v_min": 0.0,
        "v_max": 2.0,
        "a_max": 3.0,
        "clearance": 0.5,
        "degree": 8,
        "t_final": 9.0,
        "start_velocities": ZERO,
        "goal_velocities": ZERO,
        "start_accelerations": ZERO,
        "goal_accelerations": ZERO,
        "geofence": (np.array([-6.0, -6.0, 0.2]), np.array([6.0, 6.0, 3.0])),
    }
    args.update(changes)
    return PlanningProblem(**args)


@pytest.fixture(scope="module")
def hover():
    problem = _cross()
    return problem, plan(problem)


def test_hover_to_hover_plan_is_certified_with_zero_end_speed_and_acceleration(hover):
    problem, result = hover
    cert = certify_plan(list(result.trajectories), **certify_arguments(problem))
    assert cert.feasible, cert.violations
    assert cert.tightness >= 1.0
    for k in (1, 2):  # at rest at both ends: velocity and acceleration zero
        for tr in result.trajectories:
            ends = tr.evaluate(np.array([0.0, tr.duration]), derivative=k)
            np.testing.assert_allclose(ends, 0.0, atol=1e-9)
    # the certified minimum speed is the hover itself, and it meets v_d,min = 0
    assert min(v.speed_min.lower for v in cert.vehicles) == pytest.approx(0.0, abs=1e-6)


def test_a_vehicle_whose_start_is_its_goal_holds_still_and_the_others_keep_clear(hover):
    problem, result = hover
    held = result.trajectories[3]
    np.testing.assert_array_equal(held.control_points[0], np.broadcast_to([0.0, 0.0, 1.0], (9, 3)))
    t = np.linspace(0.0, 9.0, 2001)
    x = result.evaluate(t)
    gaps = np.linalg.norm(x[:3] - x[3][None], axis=-1)
    assert gaps.min() >= problem.clearance  # the crossing vehicles go around it
    assert np.ptp(x[:3, :, :2], axis=1).max() > 7.0  # and still fly to their goals


def test_holding_still_follows_the_boundary_velocities_not_only_the_position():
    moving_end = ZERO.copy()
    moving_end[3] = [0.5, 0.0, 0.0]  # d must leave its spot: not a hover
    problem = _cross(goal_velocities=moving_end)
    assert problem.holds_still.tolist() == [False, False, False, False]
    assert _cross().holds_still.tolist() == [False, False, False, True]


def test_rest_at_an_end_with_a_positive_lower_speed_bound_is_refused_with_a_valid_hint():
    with pytest.raises(PlanningInfeasible) as info:
        plan(_cross(v_min=0.2))
    err = info.value
    assert err.constraint is Constraint.SPEED_MIN
    assert err.targets == {"v_min": 0.0}
    assert "v_d,min = 0" in err.suggestion


def test_the_min_speed_certificate_is_vacuous_at_zero_lower_bound_and_never_divides():
    still = bezier_trajectory(np.full((6, 3), 1.0), 5.0)
    mover = bezier_trajectory(np.linspace([5.0, 0.0, 1.0], [9.0, 0.0, 1.0], 6), 5.0)
    with np.errstate(all="raise"):
        cert = certify_plan([still, mover], v_min=0.0, v_max=2.0, a_max=1.0, clearance=1.0)
    assert cert.feasible
    assert cert.vehicles[0].speed_min.upper == 0.0
    refused = certify_plan([still, mover], v_min=0.1, v_max=2.0, a_max=1.0, clearance=1.0)
    assert not refused.feasible and "min speed (1a) violated" in refused.violations[0]


def test_a_free_final_time_starts_where_the_rest_to_rest_guess_has_room_below_the_limits():
    """The show transition from rest to rest: at the starting t* the guess must stay below
    95 % of v_d,max and a_d,max, or the first (held) round has no room for detours."""
    from fleetsync.planner.extrema import dynamics_bounds
    from fleetsync.planner.initial_guess import initial_guess, initial_t_final
    from fleetsync.planner.scenarios import show_transition_problem

    problem = show_transition_problem()
    t = initial_t_final(problem)
    bounds = dynamics_bounds(initial_guess(problem, t), np.full(problem.n, t), 1e-6)
    assert np.all(bounds.speed_max_upper <= 0.95 * problem.v_max)
    assert np.all(bounds.accel_max_upper <= 0.95 * problem.a_max)
    longest = float(np.max(np.linalg.norm(problem.goals - problem.starts, axis=1)))
    assert t < 2.5 * longest / float(problem.v_max[0])  # and not needlessly slow


def test_minimum_energy_from_rest_with_a_free_time_flies_at_its_upper_bound():
    """Flown slower, a rest-to-rest plan keeps its paths and clearances and has s^-3 of its
    energy: the optimum is t* = t_final_bounds[1] exactly, planned as a fixed time (left free,
    IPOPT ran out of iterations pushing t* there on a fuzzed mission). The same fleet at a
    fixed t* of its bound has the same plan; with a weighted objective t* stays inside."""
    free = _cross(t_final=None, t_final_bounds=(0.5, 40.0), objective="energy")
    result = plan(free)
    assert all(tr.duration == 40.0 for tr in result.trajectories)
    assert certify_plan(list(result.trajectories), **certify_arguments(free)).feasible
    fixed = plan(_cross(t_final=40.0, objective="energy"))
    for a, b in zip(result.trajectories, fixed.trajectories, strict=True):
        np.testing.assert_allclose(a.control_points, b.control_points, atol=1e-9)
    weighted = plan(_cross(t_final=None, t_final_bounds=(0.5, 40.0), objective="weighted"))
    assert max(tr.duration for tr in weighted.trajectories) < 40.0


def test_many_vehicles_meeting_in_3d_are_layered_at_the_meeting_point():
    """32 vehicles through one point with z free: the guess spreads them over levels at least
    E apart, neighbours in heading on different levels, all inside the geofence."""
    from fleetsync.planner.initial_guess import initial_guess
    from fleetsync.planner.scenarios import circle_antipodal_problem

    problem = circle_antipodal_problem(32, planar=False)
    guess = initial_guess(problem, 20.0)
    heights = _midpoints(guess)[:, 2]
    levels = np.unique(np.round(heights, 9))
    assert levels.size >= 3
    assert np.min(np.diff(levels)) >= problem.clearance
    heading = np.arctan2(*(problem.goals - problem.starts)[:, 1::-1].T)
    order = np.argsort(heading)
    assert np.all(np.abs(np.diff(heights[order])) >= problem.clearance)
    lo, hi = problem.geofence
    assert np.all((guess >= lo) & (guess <= hi))


def _midpoints(points: np.ndarray) -> np.ndarray:
    from fleetsync.geometry import bernstein

    return np.stack([bernstein.evaluate(p, np.array([0.5]))[0] for p in points])
