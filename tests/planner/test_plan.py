"""planner.Plan: evaluation of the fleet and plan.json's format (fleetsync.plan/1)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.geometry.trajectory import Trajectory, bezier_trajectory, circle_trajectory
from fleetsync.planner import Plan, SolverStats
from fleetsync.planner.plan import PLAN_FORMAT


def _plan(seed: int = 0, n: int = 3, degree: int = 5) -> Plan:
    rng = np.random.default_rng(seed)
    trajectories = [
        bezier_trajectory(rng.normal(size=(degree + 1, 3)), float(rng.uniform(1.0, 5.0)))
        for _ in range(n)
    ]
    stats = SolverStats(
        build_time_s=0.1,
        solve_time_s=0.2,
        iterations=7,
        n_constraints=30,
        n_pair_rounds=2,
        n_variables=12,
        status="Solve_Succeeded",
    )
    return Plan(tuple(f"v{k}" for k in range(n)), tuple(trajectories), stats, "demo")


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 5), degree=st.integers(3, 9))
def test_to_dict_from_dict_round_trip_through_json(seed, n, degree):
    original = _plan(seed, n, degree)
    doc = json.loads(json.dumps(original.to_dict()))
    assert doc["format"] == PLAN_FORMAT
    assert doc["degree"] == degree
    back = Plan.from_dict(doc)
    assert back.names == original.names
    assert back.mission == "demo"
    assert back.stats == original.stats
    for a, b in zip(original.trajectories, back.trajectories, strict=True):
        np.testing.assert_array_equal(a.breaks, b.breaks)
        np.testing.assert_array_equal(a.control_points, b.control_points)


def test_plan_json_layout_matches_design():
    doc = _plan().to_dict()
    v = doc["vehicles"][0]
    assert set(v) == {"name", "t_final", "control_points"}
    assert np.asarray(v["control_points"]).shape == (6, 3)


def test_piecewise_path_carries_breaks_and_round_trips():
    circle = circle_trajectory(np.zeros(3), 2.0, 1.0, 0.0, 8.0)
    plan = Plan(("orbit",), (circle,))
    doc = json.loads(json.dumps(plan.to_dict()))
    v = doc["vehicles"][0]
    assert "breaks" in v and np.asarray(v["control_points"]).ndim == 3
    back = Plan.from_dict(doc)
    np.testing.assert_array_equal(back.trajectories[0].control_points, circle.control_points)
    assert back.stats.status == "given"


def test_evaluate_has_shape_fleet_by_time_by_axis_and_holds_arrived_vehicles():
    plan = _plan(n=3)
    t = np.linspace(-1.0, 6.0, 50)
    x = plan.evaluate(t)
    v = plan.evaluate(t, derivative=1)
    assert x.shape == (3, 50, 3) and v.shape == (3, 50, 3)
    for i, tr in enumerate(plan.trajectories):
        after = t > tr.duration
        np.testing.assert_allclose(x[i, after], np.tile(tr.goal, (after.sum(), 1)))
        np.testing.assert_allclose(v[i, after], 0.0)
        np.testing.assert_allclose(x[i, t < 0], np.tile(tr.start, ((t < 0).sum(), 1)))
    assert plan.evaluate(1.0).shape == (3, 1, 3)
    np.testing.assert_allclose(plan.t_final, [tr.duration for tr in plan.trajectories])


@pytest.mark.parametrize(
    ("doc", "word"),
    [
        ({"format": "other/1"}, "format"),
        ({"format": PLAN_FORMAT, "vehicles": []}, "vehicles"),
        (
            {"format": PLAN_FORMAT, "vehicles": [{"name": "a"}]},
            r"vehicles\[0\]\.t_final is missing",
        ),
        (
            {
                "format": PLAN_FORMAT,
                "vehicles": [{"name": "a", "t_final": -1.0, "control_points": [[0, 0, 0]] * 4}],
            },
            "vehicles",
        ),
        ("not a dict", "format"),
    ],
)
def test_from_dict_rejects_bad_documents(doc, word):
    with pytest.raises(ValueError, match=word):
        Plan.from_dict(doc)


def test_plan_rejects_mismatched_names():
    tr = bezier_trajectory(np.zeros((4, 3)) + np.arange(4)[:, None], 1.0)
    with pytest.raises(ValueError, match="names"):
        Plan(("a", "b"), (tr,))
    with pytest.raises(ValueError, match="trajectories"):
        Plan(("a",), ("not a trajectory",))  # type: ignore[arg-type]
    assert isinstance(Plan.from_trajectories(["a"], [tr]).trajectories[0], Trajectory)
