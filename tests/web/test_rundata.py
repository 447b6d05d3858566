"""Loading run folders: what the viewer reads, and a clear BadInput for a broken folder."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mission.errors import BadInput
from tests.web import runs
from web.rundata import load_run


def test_a_full_run_folder_gives_plan_sim_and_mission_geometry(tmp_path):
    run = load_run(runs.write_run(tmp_path / "run"))
    assert run.names == tuple(runs.NAMES)
    assert run.mission_name == "crossing"
    np.testing.assert_allclose(run.starts, runs.STARTS)
    np.testing.assert_allclose(run.goals, runs.GOALS)
    assert run.clearance_m == 1.0
    np.testing.assert_allclose(run.geofence[0], [-12, -12, 0])
    assert [type(ob).__name__ for ob in run.obstacles] == ["Sphere", "Box", "Cylinder"]
    np.testing.assert_allclose(run.obstacles[1].half_extents, [1.0, 0.5, 1.0])
    assert run.sim is not None
    assert run.duration_s == pytest.approx(runs.SIM_S)
    assert run.sim.adjacency.dtype == bool


def test_plan_only_folder_has_no_simulation_and_lasts_until_the_last_arrival(tmp_path):
    run = load_run(runs.write_run(tmp_path / "run", sim=False, mission=False))
    assert run.sim is None
    assert run.clearance_m is None
    assert run.duration_s == pytest.approx(runs.DURATION_S)


def test_sim_vehicles_are_reordered_to_the_plan_order(tmp_path):
    folder = runs.write_run(tmp_path / "run", mission=False)
    arrays = runs.sim_arrays()
    order = [2, 0, 3, 1]
    shuffled = dict(arrays)
    shuffled["names"] = arrays["names"][order]
    for key in ("gamma", "gamma_dot", "x", "x_des"):
        shuffled[key] = arrays[key][:, order]
    shuffled["adjacency"] = arrays["adjacency"][:, order][:, :, order]
    np.savez(folder / "sim.npz", **shuffled)
    run = load_run(folder)
    np.testing.assert_array_equal(run.sim.x, arrays["x"])
    np.testing.assert_array_equal(run.sim.adjacency, arrays["adjacency"])


def _plan(folder):
    return json.loads((folder / "plan.json").read_text())


def _break_plan(key):
    def corrupt(folder):
        plan = _plan(folder)
        if key == "format":
            plan["format"] = "fleetsync.plan/0"
        elif key == "vehicles":
            plan["vehicles"] = []
        elif key == "points":
            plan["vehicles"][1]["control_points"] = [[0.0, 1.0]]
        elif key == "t_final":
            plan["vehicles"][0]["t_final"] = -1.0
        elif key == "name":
            del plan["vehicles"][2]["name"]
        elif key == "duplicate":
            plan["vehicles"][1]["name"] = plan["vehicles"][0]["name"]
        (folder / "plan.json").write_text(json.dumps(plan))

    return corrupt


def _write_sim(change):
    def corrupt(folder):
        arrays = runs.sim_arrays()
        change(arrays)
        np.savez(folder / "sim.npz", **arrays)

    return corrupt


CORRUPTIONS = {
    "no plan.json": (lambda f: (f / "plan.json").unlink(), "plan.json", "no plan.json"),
    "bad JSON": (lambda f: (f / "plan.json").write_text('{"format": '), "plan.json", "line 1"),
    "wrong format tag": (_break_plan("format"), "plan.json", "fleetsync.plan/1"),
    "no vehicles": (_break_plan("vehicles"), "plan.json", "vehicles"),
    "2-D control points": (_break_plan("points"), "plan.json", "vehicles[1].control_points"),
    "negative t_final": (_break_plan("t_final"), "plan.json", "vehicles[0].t_final"),
    "missing name": (_break_plan("name"), "plan.json", "vehicles[2].name"),
    "duplicate name": (_break_plan("duplicate"), "plan.json", "more than once"),
    "npz not a zip": (lambda f: (f / "sim.npz").write_bytes(b"not a zip"), "sim.npz", "npz"),
    "npz missing x": (_write_sim(lambda a: a.pop("x")), "sim.npz", "x"),
    "npz wrong shape": (
        _write_sim(lambda a: a.update(gamma=a["gamma"][:, :3])),
        "sim.npz",
        "gamma must have shape",
    ),
    "npz decreasing t": (
        _write_sim(lambda a: a.update(t=a["t"][::-1].copy())),
        "sim.npz",
        "strictly increasing",
    ),
    "npz R wrong shape": (
        _write_sim(lambda a: a.update(R=np.zeros((len(a["t"]), 4, 3)))),
        "sim.npz",
        "R must have shape",
    ),
    "npz NaN": (
        _write_sim(lambda a: a["x"].__setitem__((5, 1, 0), np.nan)),
        "sim.npz",
        "non-finite",
    ),
    "npz other vehicles": (
        _write_sim(lambda a: a.update(names=np.array(["a", "b", "c", "d"]))),
        "sim.npz",
        "do not match",
    ),
    "bad mission.yaml": (
        lambda f: (f / "mission.yaml").write_text("vehicles: [\n"),
        "mission.yaml",
        "YAML",
    ),
    "bad metrics.json": (
        lambda f: (f / "metrics.json").write_text("[1, 2"),
        "metrics.json",
        "not valid JSON",
    ),
}


@pytest.mark.parametrize("case", sorted(CORRUPTIONS))
def test_a_corrupt_run_folder_raises_bad_input_naming_the_file(tmp_path, case):
    corrupt, filename, phrase = CORRUPTIONS[case]
    folder = runs.write_run(tmp_path / "run")
    corrupt(folder)
    with pytest.raises(BadInput) as info:
        load_run(folder)
    message = str(info.value)
    assert filename in message
    assert phrase in message


def test_a_missing_folder_or_a_file_raises_bad_input(tmp_path):
    with pytest.raises(BadInput, match="no such run folder"):
        load_run(tmp_path / "nowhere")
    (tmp_path / "file").write_text("x")
    with pytest.raises(BadInput, match="not a folder"):
        load_run(tmp_path / "file")


def test_a_mission_and_trajectories_give_the_same_run_as_the_folder(tmp_path):
    from mission.loader import load_mission
    from web.rundata import run_from_mission

    folder = runs.write_run(tmp_path / "run", sim=False)
    from_folder = load_run(folder)
    direct = run_from_mission(
        load_mission(folder / "mission.yaml"), from_folder.names, from_folder.trajectories
    )
    assert direct.clearance_m == from_folder.clearance_m
    assert len(direct.obstacles) == len(from_folder.obstacles) == 3
    np.testing.assert_array_equal(direct.geofence[1], from_folder.geofence[1])
    assert direct.source == "crossing" and direct.sim is None


def test_a_vehicle_with_breaks_is_read_as_a_piecewise_trajectory(tmp_path):
    from planner.trajectory import circle_trajectory

    circle = circle_trajectory([0, 0, 2], 2.0, 1.0, 0.0, 12.0)
    plan = runs.plan_dict(2)
    plan["vehicles"][1] = {
        "name": "orbit",
        "t_final": 12.0,
        "breaks": circle.breaks.tolist(),
        "control_points": circle.control_points.tolist(),
    }
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "plan.json").write_text(json.dumps(plan))
    run = load_run(folder)
    t = np.linspace(0.0, 12.0, 37)
    np.testing.assert_allclose(run.trajectories[1].evaluate(t), circle.evaluate(t))
    assert run.duration_s == 12.0
