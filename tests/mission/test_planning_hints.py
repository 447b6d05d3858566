"""The planner's hints name values that ``validate`` accepts and that fix what they say.

A user reads the exit-3 message, copies the suggested number into the mission file and runs
again: that mission must validate, and where the hint is the whole fix (a boundary speed
below v_d,min) plan. A hint "at least" (a necessary bound, such as the straight-line time)
must at least pass validate.
"""

from __future__ import annotations

import copy
import re

import pytest

from fleetsync.mission.errors import NotCertified
from fleetsync.mission.loader import mission_from_dict
from fleetsync.mission.pipeline import plan_mission, pre_check_mission


def _mission(**planner) -> dict:
    return {
        "name": "hints",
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


def _hint(message: str, pattern: str) -> float:
    found = re.search(pattern, message)
    assert found, f"no hint matching {pattern!r} in: {message}"
    return float(found.group(1))


def _failure(d: dict) -> str:
    with pytest.raises(NotCertified) as info:
        plan_mission(mission_from_dict(d))
    return str(info.value)


NUMBER = r"([0-9.]+(?:e[+-]?[0-9]+)?)"


def test_too_short_a_final_time_suggests_a_time_and_a_speed_that_validate_accepts():
    d = _mission(final_time={"type": "fixed", "value": 1.5})
    msg = _failure(d)
    t_hint = _hint(msg, rf"final time to at least {NUMBER} s")
    v_hint = _hint(msg, rf"v_d,max of a to {NUMBER} m/s")
    longer = copy.deepcopy(d)
    longer["planner"]["final_time"]["value"] = t_hint  # "at least": necessary, validates
    mission_from_dict(longer)
    faster = copy.deepcopy(d)
    faster["vehicles"][0]["planning_limits"] = {"v_max": v_hint}
    mission_from_dict(faster)  # validates (14 m/s physical, above the hint)


def test_every_vehicle_too_slow_gets_its_own_speed_hint_and_together_they_fix_it():
    d = _mission(final_time={"type": "fixed", "value": 2.5})
    d["vehicles"][1]["goal"] = [0, 14, 5]  # b: 24 m, a: 20 m in 2.5 s, both over 8 m/s
    d["vehicle_defaults"]["planning_limits"]["v_max"] = 7.0
    msg = _failure(d)
    hints = {name: _hint(msg, rf"of {name} to {NUMBER} m/s") for name in ("a", "b")}
    assert hints["b"] > hints["a"] > 7.0
    faster = copy.deepcopy(d)
    for v in faster["vehicles"]:
        v["planning_limits"] = {"v_max": hints[v["name"]]}
    pre_check_mission(mission_from_dict(faster))  # the speed check of the hint passes


def test_a_speed_hint_above_the_physical_limit_says_so():
    d = _mission(final_time={"type": "fixed", "value": 1.0})  # needs 20 m/s > 14 m/s
    msg = _failure(d)
    v_hint = _hint(msg, rf"v_d,max of a to {NUMBER} m/s")
    assert v_hint >= 14.0
    assert "physical limits.v_max = 14" in msg


def test_rest_to_rest_in_too_short_a_time_suggests_a_time_and_an_acceleration_that_validate():
    d = _mission(final_time={"type": "fixed", "value": 3.5})
    for v in d["vehicles"]:
        v["start_velocity"] = v["goal_velocity"] = [0.0, 0.0, 0.0]
    d["vehicle_defaults"]["planning_limits"]["v_min"] = 0.0
    msg = _failure(d)
    t_hint = _hint(msg, rf"final time to at least {NUMBER} s")
    a_hint = _hint(msg, rf"a_d,max of [ab] to {NUMBER} m/s\^2")
    longer = copy.deepcopy(d)
    longer["planner"]["final_time"]["value"] = t_hint
    mission_from_dict(longer)
    stronger = copy.deepcopy(d)
    stronger["vehicle_defaults"]["planning_limits"]["a_max"] = a_hint
    mission_from_dict(stronger)  # 6.5 m/s^2 < the physical 12 m/s^2


def test_a_slow_boundary_speed_suggests_a_lower_bound_that_validate_accepts_and_plans():
    d = _mission(final_time={"type": "fixed", "value": 8.0})
    d["vehicles"][0]["start_velocity"] = [0.3, 0.0, 0.0]
    msg = _failure(d)
    v_min = _hint(msg, rf"lower v_d,min of a to {NUMBER} m/s")
    assert 0.0 < v_min <= 0.3
    slower = copy.deepcopy(d)
    slower["vehicles"][0]["planning_limits"] = {"v_min": v_min}
    assert plan_mission(mission_from_dict(slower)).certificate.feasible
