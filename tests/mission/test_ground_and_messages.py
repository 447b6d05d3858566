"""A plan below the ground, or whose stops after arrival meet or leave the fence, is refused
with what to change; error messages print verbatim."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from fleetsync.geometry.trajectory import bezier_trajectory
from fleetsync.mission.loader import mission_from_dict
from fleetsync.mission.pipeline import below_ground

MISSION = {
    "vehicles": [
        {"name": "a", "start": [0, 0, 1], "goal": [10, 0, 1]},
        {"name": "b", "start": [0, 5, 1], "goal": [10, 5, 1]},
    ]
}


def test_a_path_under_the_ground_is_found_on_the_polynomial_not_at_samples():
    m = mission_from_dict(MISSION)
    level = bezier_trajectory(np.array([[0, 5, 1], [5, 5, 1], [10, 5, 1.0]]), 4.0)
    # dips to z = 1 - 2 * 1.05 * 0.5 = -0.05 m at mid-flight only (quadratic Bezier)
    dipping = bezier_trajectory(np.array([[0, 0, 1], [5, 0, -1.1], [10, 0, 1.0]]), 4.0)
    (below,) = below_ground(m, [dipping, level])
    assert str(below).startswith("a down to z = -0.05 m at t = 2 s") and not below.after_arrival
    assert below_ground(m, [level, level]) == []
    fenced = mission_from_dict(MISSION | {"geofence": {"min": [-1, -1, -5], "max": [11, 6, 5]}})
    assert below_ground(fenced, [dipping, level]) == []  # the fence's floor is certified


def test_the_stop_after_a_fast_descending_arrival_is_held_to_the_ground_too():
    """A vehicle that arrives 0.5 m above the ground descending at 2.2 m/s brakes past its
    goal along its arrival direction: under the ground, fence or no fence."""
    descent = bezier_trajectory(np.array([[0, 0, 5.0], [10, 0, 0.5]]), 5.0)
    level = bezier_trajectory(np.array([[0, 5, 1], [10, 5, 1.0]]), 5.0)
    fenced = mission_from_dict(MISSION | {"geofence": {"min": [-1, -1, 0], "max": [30, 6, 6]}})
    for m in (mission_from_dict(MISSION), fenced):
        (below,) = below_ground(m, [descent, level])
        assert below.after_arrival and below.vehicle == "a" and below.z_m < 0.0
        assert below.t_s > 5.0 and "goal_velocity: [0, 0, 0]" in str(below)


def test_error_messages_are_printed_as_they_are(cli, tmp_path):
    """Messages hold field paths, names and YAML: '[x, y]' must not be read as rich markup."""
    d = MISSION | {"coordination": {"initial_gamma": {"[x, y]": 1.0}}}
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(d))
    r = cli("validate", path)
    assert r.exit_code == 2 and "unknown vehicle '[x, y]'" in r.stderr, r.stderr


# The stops after arrival are part of the plan now: tests/planner/test_stop_in_plan.py plans
# converging stops apart and refuses a stop that cannot fit in the fence before any solve.


def test_the_flown_certificate_bounds_the_separation_through_the_stops():
    """The plan's certified separation is that of the reference flown, stops included: the
    margin chain builds its guarantee on it."""
    from fleetsync.mission.braking import with_braking
    from fleetsync.mission.pipeline import certify_trajectories

    m = mission_from_dict(MISSION)
    a = bezier_trajectory(np.array([[0, 0, 1], [10, 0, 1.0]]), 4.0)  # 2.5 m/s, brakes on
    parked = bezier_trajectory(np.array([[12.3, 0, 1], [12.3, 0, 1.0]]), 4.0)
    stop_end = with_braking(a, m.vehicles[0].planning_limits.a_max).goal
    cert = certify_trajectories(m, [a, parked])
    expected = 12.3 - stop_end[0]
    assert 0.0 < expected < 1.0
    assert cert.min_separation.lower == pytest.approx(expected, abs=1e-3)
