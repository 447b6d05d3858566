"""Certified bounds are printed as bounds, never as if they were the distance."""

from __future__ import annotations

import re

HOP_IN_A_ROOM = """
name: hop
vehicles:
  - {name: a, start: [0, 0, 1], goal: [2, 0, 1], goal_velocity: [0, 0, 0]}
  - {name: b, start: [0, 3, 1], goal: [2, 3, 1], goal_velocity: [0, 0, 0]}
vehicle_defaults: {limits: {v_min: 0.0}, planning_limits: {v_min: 0.0}}
geofence: {min: [-1, -1, 1], max: [3, 4, 1]}
network: {type: all_to_all, qos_window_s: 1.0}
"""


def test_the_wall_distance_is_labelled_a_lower_bound() -> None:
    """ "closest 0.2421 m from a wall" printed a loose certified lower bound (the plan came
    0.3999 m close) as if it were the distance."""
    from fleetsync.mission.commands import plan_summary_lines
    from fleetsync.mission.loader import mission_from_text
    from fleetsync.mission.pipeline import plan_mission

    m = mission_from_text(HOP_IN_A_ROOM)
    lines = plan_summary_lines(plan_mission(m), m)
    fence = next(line for line in lines if "geofence" in line)
    assert "closest" not in fence and "from a wall" not in fence
    assert re.search(r">= [0-9.]+ m from the walls \(certified lower bound", fence), fence
    # every printed distance of the plan summary is a bound or a range
    for line in lines:
        for number in re.finditer(r"(\S+) [0-9.]+ m\b", line):
            assert number.group(1) in (">=", "..", "E", "=", "kept", "bound"), line
