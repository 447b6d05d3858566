"""planner.plan's diagnoses after the solve: solver stops, every vehicle named, the binding limit."""

from __future__ import annotations

import pytest

from planner import PlanningInfeasible, plan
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
