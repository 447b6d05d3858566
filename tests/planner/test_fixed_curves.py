"""planner.plan with curves that have no free control point (degree 3, both velocities given)."""

from __future__ import annotations

import numpy as np
import pytest

from fleetsync.geometry.obstacles import Sphere
from fleetsync.planner import Constraint, PlanningInfeasible, PlanningProblem, plan
from fleetsync.planner.scenarios import certify_arguments
from fleetsync.verify.plan_check import certify_plan

V = np.array([[2.0, 0.0, 0.0], [2.0, 0.0, 0.0]])


def _parallel(**changes) -> PlanningProblem:
    """Two vehicles flying 10 m along x, 5 m apart, at 2 m/s at both ends (degree 3)."""
    args = dict(
        names=("a", "b"),
        starts=np.array([[0.0, 0.0, 5.0], [0.0, 5.0, 5.0]]),
        goals=np.array([[10.0, 0.0, 5.0], [10.0, 5.0, 5.0]]),
        v_min=0.3,
        v_max=5.0,
        a_max=4.0,
        clearance=1.0,
        degree=3,
        t_final=5.0,
        objective="energy",
        start_velocities=V,
        goal_velocities=V,
    )
    args.update(changes)
    return PlanningProblem(**args)


def _determined_points(p: PlanningProblem, i: int) -> np.ndarray:
    """P0, P0 + v0 T / 3, P3 - v3 T / 3, P3 of a cubic."""
    t = p.t_final
    return np.array(
        [
            p.starts[i],
            p.starts[i] + p.start_velocities[i] * t / 3.0,
            p.goals[i] - p.goal_velocities[i] * t / 3.0,
            p.goals[i],
        ]
    )


def test_fully_determined_curves_are_planned_as_given_and_certified():
    problem = _parallel()
    result = plan(problem)
    for i, tr in enumerate(result.trajectories):
        np.testing.assert_allclose(tr.control_points[0], _determined_points(problem, i), atol=1e-12)
    cert = certify_plan(list(result.trajectories), **certify_arguments(problem))
    assert cert.feasible, cert.violations


def test_a_free_curve_is_planned_around_a_determined_one():
    # b crosses a's fixed straight line; only b can move (its goal velocity is free)
    problem = _parallel(
        starts=np.array([[0.0, 0.0, 5.0], [5.0, -5.0, 5.0]]),
        goals=np.array([[10.0, 0.0, 5.0], [5.0, 5.0, 5.0]]),
        start_velocities=np.array([[2.0, 0.0, 0.0], [0.0, 2.0, 0.0]]),
        goal_velocities=np.array([[2.0, 0.0, 0.0], [np.nan] * 3]),
    )
    result = plan(problem)
    np.testing.assert_allclose(
        result.trajectories[0].control_points[0], _determined_points(problem, 0), atol=1e-12
    )
    cert = certify_plan(list(result.trajectories), **certify_arguments(problem))
    assert cert.feasible, cert.violations


@pytest.mark.parametrize(
    ("changes", "constraint", "vehicles"),
    [
        # 4 m/s at both ends over 10 m in 5 s: the cubic overshoots, |x''| = 2.4 m/s^2
        (
            {
                "start_velocities": np.array([[4.0, 0.0, 0.0], [2.0, 0.0, 0.0]]),
                "goal_velocities": np.array([[4.0, 0.0, 0.0], [2.0, 0.0, 0.0]]),
                "a_max": 1.0,
            },
            Constraint.ACCEL_MAX,
            {"a"},
        ),
        # the two fixed straight lines cross at t = 2.5 s
        (
            {"goals": np.array([[10.0, 5.0, 5.0], [10.0, 0.0, 5.0]])},
            Constraint.CLEARANCE,
            {"a", "b"},
        ),
        ({"obstacles": (Sphere(np.array([5.0, 0.0, 5.0]), 0.5),)}, Constraint.OBSTACLE, {"a"}),
    ],
    ids=["accel", "clearance", "obstacle"],
)
def test_a_determined_curve_that_violates_a_limit_is_named(changes, constraint, vehicles):
    with pytest.raises(PlanningInfeasible) as info:
        plan(_parallel(**changes))
    err = info.value
    assert err.constraint == constraint
    assert set(err.vehicles) == vehicles
    assert "fixed" in err.detail and "degree" in err.suggestion


REST = np.zeros((2, 3))


def _hover_cross(**changes) -> PlanningProblem:
    """Two vehicles from hover to hover across the diagonals of a 12 m square at degree 5: the
    positions, zero velocities and zero accelerations at both ends fix all six control points,
    so each curve is its straight line; only a free t* is left to the NLP."""
    args = dict(
        names=("a", "b"),
        starts=np.array([[-6.0, -6.0, 5.0], [6.0, -6.0, 5.0]]),
        goals=np.array([[6.0, 6.0, 5.0], [-6.0, 6.0, 5.0]]),
        v_min=0.0,
        v_max=5.0,
        a_max=4.0,
        clearance=1.0,
        degree=5,
        t_final=None,
        t_final_bounds=(1.0, 30.0),
        objective="time",
        start_velocities=REST,
        goal_velocities=REST,
        start_accelerations=REST,
        goal_accelerations=REST,
    )
    args.update(changes)
    return PlanningProblem(**args)


def test_curves_of_fixed_shape_that_no_final_time_separates_are_refused_before_the_solve(
    monkeypatch,
):
    """Arriving together, the two lines meet at the centre at mid-time whatever t*: the refusal
    says so and names the degree, instead of IPOPT failing and blaming the final time."""
    import fleetsync.planner.solve

    def no_solve(*args, **kwargs):
        raise AssertionError("the NLP was built for a problem the pre-check proves infeasible")

    monkeypatch.setattr(fleetsync.planner.solve, "build_solver", no_solve)
    with pytest.raises(PlanningInfeasible) as info:
        plan(_hover_cross())
    err = info.value
    assert err.constraint == Constraint.CLEARANCE and set(err.vehicles) == {"a", "b"}
    assert "no final time separates" in err.detail and "degree" in err.suggestion
    assert "final time" not in err.suggestion


def test_a_free_final_time_alone_plans_without_casadi_warnings(capfd):
    """With every control point fixed, t* is the NLP's only freedom: it is not held at the
    guess (that fixed every variable, and CasADi printed "NLP is overconstrained")."""
    p = _hover_cross(goals=np.array([[6.0, -6.0, 5.0], [6.0, 6.0, 5.0]]), objective="time")
    result = plan(p)
    assert result.trajectories[0].duration < 30.0
    assert "overconstrained" not in capfd.readouterr().err
