"""planner.plan's diagnoses after the solve: solver stops, every vehicle named, the binding limit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fleetsync.planner import Constraint, PlanningInfeasible, PlanningProblem, plan
from fleetsync.planner.scenarios import swap8_problem


@pytest.mark.parametrize(
    ("changes", "status", "setting"),
    [
        ({"ipopt_max_iter": 1}, "Maximum_Iterations_Exceeded", "settings.ipopt_max_iter"),
        ({"max_wall_time_s": 1e-3}, "Maximum_WallTime_Exceeded", "settings.max_wall_time_s"),
    ],
    ids=["iterations", "wall-time"],
)
def test_ipopt_stopping_on_its_limit_is_a_solver_stop_not_a_clearance(changes, status, setting):
    # swap8's last point is >= E apart: nothing shows it infeasible, IPOPT just stopped
    with pytest.raises(PlanningInfeasible) as info:
        plan(swap8_problem().with_settings(**changes))
    err = info.value
    assert err.constraint == Constraint.SOLVER
    assert status in err.detail
    assert setting in err.suggestion
    assert "reduce E" not in err.suggestion
    # the message does not call a solver stop a constraint that "cannot be met": the
    # local solver found no solution, which proves nothing
    assert not err.proved
    assert str(err).startswith("the local solver found no solution")
    assert "cannot" not in str(err)


def _pair(**changes) -> PlanningProblem:
    """Two identical vehicles 10 m apart, each flying 20 m along x (the review's speedmax2)."""
    v = np.array([[0.5, 0.0, 0.0], [0.5, 0.0, 0.0]])
    args = dict(
        names=("a", "b"),
        starts=np.array([[0.0, 0.0, 5.0], [0.0, 10.0, 5.0]]),
        goals=np.array([[20.0, 0.0, 5.0], [20.0, 10.0, 5.0]]),
        v_min=0.3,
        v_max=4.0,
        a_max=4.0,
        clearance=1.0,
        t_final=6.0,
        objective="energy",
        start_velocities=v,
        goal_velocities=v,
    )
    args.update(changes)
    return PlanningProblem(**args)


def test_every_vehicle_that_cannot_meet_the_speed_limit_is_named():
    # 20 m in 6 s from and to 0.5 m/s: 3.33 m/s on average, within the pre-check's 3.4 m/s,
    # but no curve that starts and ends at 0.5 m/s keeps under 3.4 m/s. With a_max = 20 m/s^2
    # only the speed binds: at a_max = 4 m/s^2 the two limits bind together, and which of them
    # IPOPT's last point shows after 1000 iterations differed between machines
    with pytest.raises(PlanningInfeasible) as info:
        plan(_pair(v_max=3.4, a_max=20.0))
    err = info.value
    assert err.constraint == Constraint.SPEED_MAX
    assert set(err.vehicles) == {"a", "b"}
    assert "alone, each of them" not in str(err)  # moving ends: a slower curve changes them


def _room(t_final: float, v_max: float) -> PlanningProblem:
    """Four vehicles swap diagonal corners of a 14 m room with E = 10.5 m (never possible)."""
    starts = np.array([[-6, -6, 5], [6, -6, 5], [6, 6, 5], [-6, 6, 5]], float)
    return PlanningProblem(
        names=("a", "b", "c", "d"),
        starts=starts,
        goals=-starts * [1, 1, -1],
        v_min=0.3,
        v_max=v_max,
        a_max=4.0 * v_max / 5.0,
        clearance=10.5,
        degree=6,
        t_final=t_final,
        objective="energy",
        geofence=(np.array([-7.0, -7.0, 4.9]), np.array([7.0, 7.0, 5.1])),
    )


@pytest.mark.parametrize(("t_final", "v_max"), [(5.0, 5.0), (20.0, 5.0), (5.0, 50.0)])
def test_clearance_that_no_time_can_meet_is_blamed_not_the_speed(t_final, v_max):
    with pytest.raises(PlanningInfeasible) as info:
        plan(_room(t_final, v_max))
    err = info.value
    assert err.constraint == Constraint.CLEARANCE
    assert "reduce E" in err.suggestion
    assert not err.each_alone


def _hover_hops(starts, goals) -> PlanningProblem:
    """Crazyflie-sized hover-to-hover hops in the plane z = 1.25 m on degree 6 (fuzz211)."""
    rest = np.zeros((len(starts), 3))
    return PlanningProblem(
        names=tuple(f"v{i + 1}" for i in range(len(starts))),
        starts=np.array(starts, dtype=float), goals=np.array(goals, dtype=float),
        v_min=0.0, v_max=1.0, a_max=2.0, clearance=0.35, degree=6, t_final=9.4,
        objective="energy", start_velocities=rest, goal_velocities=rest,
        start_accelerations=rest, goal_accelerations=rest,
        geofence=(np.array([-4.0, -4.0, 1.25]), np.array([4.0, 4.0, 1.25])),
    )  # fmt: skip


def test_a_vehicle_with_one_free_control_point_is_planned_and_diagnosed():
    # hover to hover on degree 6 fixes six of the seven control points; in the plane a short
    # hop's NLP then has a single row (the trust ball of the free point): CasADi indexed its
    # 1 x 1 multiplier vector into a row and the Hessian build raised a RuntimeError, which
    # the CLI reported as an internal error while diagnosing a fleet's speed limit
    hop = _hover_hops([[2.52, 0.71, 1.25]], [[2.61, -0.06, 1.25]])
    result = plan(hop)
    assert result.stats.n_constraints == 1
    assert result.stats.status == "Solve_Succeeded"
    # 5.3 m in 9.4 s from and to a hover on degree 6 needs more than 1 m/s: the diagnosis
    # plans each vehicle alone, the hop included, and names the one that cannot make it
    fleet = _hover_hops([[0.63, 2.41, 1.25], [2.52, 0.71, 1.25]],
                        [[2.7, -2.5, 1.25], [2.61, -0.06, 1.25]])  # fmt: skip
    with pytest.raises(PlanningInfeasible) as info:
        plan(fleet)
    assert info.value.constraint == Constraint.SPEED_MAX
    # IPOPT is a local solver: its failure alone is stated as such, not as "cannot meet"
    assert "the local solver found no plan for v1 even when planned alone" in str(info.value)
    assert "cannot meet" not in str(info.value)
    assert not info.value.proved
    assert info.value.each_alone  # E and the other vehicles play no part


def test_the_time_a_vehicle_needs_alone_is_named_and_is_enough():
    """From a hover to a hover, the hint's t* is one at which each vehicle named plans alone
    (its limit-free curve flown slower), and the fleet's hops then plan too."""
    import re

    from fleetsync.planner.diagnosis import _single

    fleet = _hover_hops([[0.63, 2.41, 1.25], [2.52, 0.71, 1.25]],
                        [[2.7, -2.5, 1.25], [2.61, -0.06, 1.25]])  # fmt: skip
    with pytest.raises(PlanningInfeasible) as info:
        plan(fleet)
    found = re.search(
        r"alone, each of them meets its limits with t\* of ([0-9.]+) s", str(info.value)
    )
    assert found, str(info.value)
    t_alone = float(found.group(1))
    assert t_alone > fleet.t_final
    at_hint = dataclasses.replace(fleet, t_final=t_alone)
    for i in range(fleet.n):
        assert plan(_single(at_hint, i)).stats.status in (
            "Solve_Succeeded",
            "Solved_To_Acceptable_Level",
        )
    assert plan(at_hint).stats.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def test_a_proved_infeasibility_says_no_plan_can_and_a_local_failure_says_what_was_tried():
    # proved: the straight line is the shortest path, 56.6 m in 1 s needs 56.6 m/s
    with pytest.raises(PlanningInfeasible) as info:
        plan(dataclasses.replace(swap8_problem(), t_final=1.0))
    assert info.value.proved
    assert "no plan can meet it" in str(info.value)
    assert "local solver" not in str(info.value)
    # not proved: IPOPT stopped after one iteration; the message names what was tried
    with pytest.raises(PlanningInfeasible) as info:
        plan(swap8_problem().with_settings(ipopt_max_iter=1))
    assert not info.value.proved
    message = str(info.value)
    assert message.startswith("the local solver found no solution")
    assert "no plan can" not in message and "cannot" not in message
    assert "tried: " in message and "lazy round" in message and "initial guess" in message


def test_rounds_after_a_failed_one_are_capped_in_iterations_and_wall_time():
    """The 84 s round that ended infeasible: after a failure every round gets at most
    _FAILED_ROUND_ITER iterations and a CPU-time cap from the rounds before it."""
    from fleetsync.planner import solve

    setup, state, run = solve._setup(swap8_problem())
    state.uncapped = True  # past the capped early rounds
    options, _ = solve._round_options(setup, state, 3, run)
    assert options["ipopt.max_iter"] == setup.problem.settings.ipopt_max_iter
    run.failed_rounds, run.longest_round_s = 1, 1.5
    options, _ = solve._round_options(setup, state, 3, run)
    assert options["ipopt.max_iter"] == solve._FAILED_ROUND_ITER
    assert options["ipopt.max_cpu_time"] == max(
        solve._FAILED_ROUND_FLOOR_S, solve._FAILED_ROUND_FACTOR * 1.5
    )


def test_two_vehicles_that_must_pass_in_a_corridor_narrower_than_e_are_proved_infeasible():
    # a and b swap ends of a corridor 4 m wide and 2 m high: when they pass (same x) they
    # are at most sqrt(4^2 + 2^2) = 4.47 m apart, so E = 5 m is impossible whatever the path
    problem = PlanningProblem(
        names=("a", "b"), starts=np.array([[-6.0, 0, 5], [6.0, 0, 5]]),
        goals=np.array([[6.0, 0, 5], [-6.0, 0, 5]]), v_min=0.0, v_max=5.0, a_max=5.0,
        clearance=5.0, degree=6, t_final=10.0, objective="energy",
        geofence=(np.array([-7.0, -2, 4]), np.array([7.0, 2, 6])),
    )  # fmt: skip
    with pytest.raises(PlanningInfeasible) as info:
        plan(problem)
    err = info.value
    assert err.proved and err.constraint == Constraint.CLEARANCE
    assert "no plan can meet it" in str(err) and "swap order along x" in str(err)
    assert err.targets["clearance"] <= 20**0.5
