"""How a refused mission reads: proved infeasible, or not planned by the local solver."""

from __future__ import annotations

import pytest

from fleetsync.mission.errors import NotCertified
from fleetsync.mission.loader import mission_from_dict
from fleetsync.mission.pipeline import plan_mission


def _mission(**planner) -> dict:
    return {
        "name": "refusals",
        "vehicle_defaults": {
            "limits": {"v_min": 0.0, "v_max": 14.0, "a_max": 12.0},
            "planning_limits": {"v_min": 0.5, "v_max": 10.0, "a_max": 5.0},
            "model": {"type": "ideal"},
        },
        "vehicles": [
            {"name": "a", "start": [-10, 0, 5], "goal": [10, 0, 5]},
            {"name": "b", "start": [0, -10, 5], "goal": [0, 10, 5]},
        ],
        "clearance": 1.0,
        "planner": {"degree": 6, **planner},
    }


def _refusal(d: dict) -> str:
    with pytest.raises(NotCertified) as info:
        plan_mission(mission_from_dict(d))
    return str(info.value)


def test_a_proved_infeasible_mission_says_no_plan_can_meet_it():
    # 20 m in 1.5 s needs 13.3 m/s > v_d,max = 10 m/s whatever the path: a proof
    msg = _refusal(_mission(final_time={"type": "fixed", "value": 1.5}))
    assert "mission 'refusals' is infeasible" in msg
    assert "no plan can meet it" in msg
    assert "local solver" not in msg


def test_a_mission_the_local_solver_does_not_solve_says_so_and_what_it_tried():
    # one IPOPT iteration per round: the solver stops, which proves nothing
    msg = _refusal(_mission(final_time={"type": "fixed", "value": 6.0}, max_iterations=1))
    assert "mission 'refusals' was not planned" in msg
    assert "the local solver found no solution" in msg
    assert "cannot meet" not in msg and "is infeasible" not in msg and "no plan can" not in msg
    assert "tried: " in msg and "initial guess" in msg
