"""The planner and the plan certificate around capsules (tilted beams): the shape is asked
only through the obstacle protocol (its keep-out conditions, distances and fcl object)."""

from __future__ import annotations

import numpy as np
import pytest

from fleetsync.geometry.obstacles import Capsule
from fleetsync.planner import PlanningProblem, plan
from fleetsync.planner.scenarios import certify_arguments
from fleetsync.verify.plan_check import certify_plan


def _crossing(beam: Capsule) -> PlanningProblem:
    """Two vehicles crossing at right angles through the origin at 5 m height."""
    return PlanningProblem(
        names=("a", "b"),
        starts=np.array([[-10.0, 0.0, 5.0], [0.0, -10.0, 5.0]]),
        goals=np.array([[10.0, 0.0, 5.0], [0.0, 10.0, 5.0]]),
        v_min=0.5,
        v_max=10.0,
        a_max=5.0,
        clearance=1.0,
        t_final=5.0,
        objective="energy",
        obstacles=(beam,),
        obstacle_clearance=0.5,
    )


@pytest.mark.parametrize(
    "beam",
    [
        # tilted in a vertical plane across both paths: the radial rows are in a turned frame
        Capsule([-4.0, 4.0, 3.0], [4.0, -4.0, 7.0], 0.6),
        # a short lying pole at the crossing, along x: radial rows in (y, z), caps along x
        Capsule([-1.5, 0.0, 5.0], [1.5, 0.0, 5.0], 0.5),
        # a steep post, nearly vertical
        Capsule([0.2, -0.1, 1.0], [-0.2, 0.1, 9.0], 0.8),
    ],
    ids=["tilted", "lying", "post"],
)
def test_capsules_are_planned_around_and_certified(beam):
    problem = _crossing(beam)
    assert beam.signed_distance(np.array([0.0, 0.0, 5.0])) < 0  # the straight lines hit it
    result = plan(problem)
    cert = certify_plan(list(result.trajectories), **certify_arguments(problem))
    assert cert.feasible, cert.violations
    x = result.evaluate(np.linspace(0.0, 5.0, 20001))
    d = np.asarray(beam.signed_distance(x.reshape(-1, 3))).reshape(2, -1).min(axis=1)
    for o in cert.obstacles:
        assert 0.5 <= o.lower <= d[o.vehicle] + 1e-9
        assert d[o.vehicle] <= o.upper + 1e-4  # dense samples, not the exact minimum
