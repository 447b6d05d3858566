"""Loading run folders: what the viewer reads, and a clear RunDataError for a broken folder."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fleetsync.web.errors import RunDataError
from fleetsync.web.rundata import load_run
from tests.web import runs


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


def _edit_scene(change):
    def corrupt(folder):
        doc = json.loads((folder / "scene.json").read_text())
        change(doc)
        (folder / "scene.json").write_text(json.dumps(doc))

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
    "scene.json not JSON": (
        lambda f: (f / "scene.json").write_text("{"),
        "scene.json",
        "not valid JSON",
    ),
    "scene.json wrong format": (
        _edit_scene(lambda d: d.update(format="fleetsync.scene/0")),
        "scene.json",
        "fleetsync.scene/1",
    ),
    "scene.json geofence inverted": (
        _edit_scene(lambda d: d["geofence"].update(max=[12, 12, -1])),
        "scene.json",
        "geofence",
    ),
    "scene.json obstacle type": (
        _edit_scene(lambda d: d["obstacles"][1].update(type="cone")),
        "scene.json",
        "obstacles[1].type",
    ),
    "scene.json limits length": (
        _edit_scene(lambda d: d["limits"].update(v_max_mps=[1.0])),
        "scene.json",
        "limits.v_max_mps",
    ),
    "scene.json clearance": (
        _edit_scene(lambda d: d.update(clearance_m="one")),
        "scene.json",
        "clearance_m",
    ),
    "scene.json without a plan vehicle": (
        _edit_scene(lambda d: d.update(names=["uav1", "uav2", "uav3", "x"])),
        "plan.json",
        "uav4",
    ),
    "bad metrics.json verdict": (
        lambda f: (f / "metrics.json").write_text(
            json.dumps({"flight_verdict": {"ok": True, "checks": [{"key": "sep"}]}})
        ),
        "metrics.json",
        "flight_verdict.checks[0].ok",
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
    with pytest.raises(RunDataError) as info:
        load_run(folder)
    message = str(info.value)
    assert filename in message
    assert phrase in message


def test_a_missing_folder_or_a_file_raises_bad_input(tmp_path):
    with pytest.raises(RunDataError, match="no such run folder"):
        load_run(tmp_path / "nowhere")
    (tmp_path / "file").write_text("x")
    with pytest.raises(RunDataError, match="not a folder"):
        load_run(tmp_path / "file")


def test_an_old_folder_with_only_mission_yaml_gives_the_same_scene(tmp_path):
    new = load_run(runs.write_run(tmp_path / "new"))
    old = load_run(runs.write_run(tmp_path / "old", legacy=True))
    assert not (tmp_path / "old" / "scene.json").exists()
    assert old.mission_name == new.mission_name == "crossing"
    assert old.clearance_m == new.clearance_m == 1.0
    assert old.qos_window_s == new.qos_window_s
    for a, b in zip(old.geofence, new.geofence, strict=True):
        np.testing.assert_array_equal(a, b)
    assert [type(ob) for ob in old.obstacles] == [type(ob) for ob in new.obstacles]
    np.testing.assert_allclose(old.obstacles[2].half_height, new.obstacles[2].half_height)
    np.testing.assert_array_equal(old.limits.v_max_mps, runs.V_MAX)
    np.testing.assert_array_equal(new.limits.a_max_mps2, runs.A_MAX)
    np.testing.assert_array_equal(old.limits.v_d_max_mps, new.limits.v_d_max_mps)


def test_a_bad_legacy_mission_yaml_raises_naming_the_file(tmp_path):
    folder = runs.write_run(tmp_path / "run", legacy=True)
    (folder / "mission.yaml").write_text("vehicles: [\n")
    with pytest.raises(RunDataError, match=r"mission\.yaml: not valid YAML"):
        load_run(folder)
    (folder / "mission.yaml").write_text("vehicles: [{name: uav1}]\ngeofence: {min: [0, 0]}\n")
    with pytest.raises(RunDataError, match=r"mission\.yaml: geofence\.min"):
        load_run(folder)


def test_limits_are_reordered_to_the_plan_order(tmp_path):
    folder = runs.write_run(tmp_path / "run")
    doc = runs.scene_dict()
    order = [3, 1, 0, 2]
    doc["names"] = [doc["names"][i] for i in order]
    doc["limits"]["v_max_mps"] = [runs.V_MAX[i] for i in order]
    doc["limits"]["a_max_mps2"] = [runs.A_MAX[i] for i in order]
    (folder / "scene.json").write_text(json.dumps(doc))
    run = load_run(folder)
    np.testing.assert_array_equal(run.limits.v_max_mps, runs.V_MAX)
    np.testing.assert_array_equal(run.limits.a_max_mps2, runs.A_MAX)


def test_the_flight_verdict_of_metrics_json_is_read_and_its_absence_tolerated(tmp_path):
    folder = runs.write_run(tmp_path / "run")
    assert load_run(folder).verdict is None
    (folder / "metrics.json").write_text(json.dumps({"flight_verdict": runs.VERDICT}))
    verdict = load_run(folder).verdict
    assert verdict.ok is False
    assert [c.key for c in verdict.checks] == ["separation", "accel"]
    sep = verdict.checks[0]
    assert (sep.ok, sep.worst, sep.limit, sep.unit) == (False, 0.4, 1.0, "m")
    assert sep.vehicles == ("uav1", "uav2") and sep.t_s == 3.0
    assert verdict.intervals[0].t_start_s == 2.9 and verdict.intervals[0].t_end_s == 3.1
    assert verdict.label_of("accel") == "acceleration"


def test_a_vehicle_with_breaks_is_read_as_a_piecewise_trajectory(tmp_path):
    from fleetsync.geometry.trajectory import circle_trajectory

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


def test_the_viewer_imports_nothing_of_the_mission_layer():
    import subprocess
    import sys

    code = (
        "import sys, web, web.viewer, web.export, web.rundata, web.timeline\n"
        "print(sorted(m for m in sys.modules if m == 'mission' or m.startswith('mission.')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
