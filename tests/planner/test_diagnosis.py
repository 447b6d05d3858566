"""planner.plan's diagnoses after the solve: solver stops, every vehicle named, the binding limit."""

from __future__ import annotations

import numpy as np
import pytest

from planner import PlanningInfeasible, PlanningProblem, plan
from planner.scenarios import swap8_problem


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
    assert err.constraint == "solver (IPOPT)"
    assert status in err.detail
    assert setting in err.suggestion
    assert "reduce E" not in err.suggestion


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
    # 20 m in 6 s from and to 0.5 m/s: 3.33 m/s on average, more than 4 m/s at the peak
    with pytest.raises(PlanningInfeasible) as info:
        plan(_pair())
    err = info.value
    assert err.constraint == "max speed (1a)"
    assert set(err.vehicles) == {"a", "b"}
