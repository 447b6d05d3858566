"""A capsule obstacle (a tilted beam) end to end: validate, plan and its certificate, the
scene file read by the viewer, the figures and the viewer's mesh. The capsule is one class
of geometry.obstacles and one model of the mission schema: everything else asks the
obstacle protocol."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from fleetsync.geometry.obstacles import Capsule
from fleetsync.web.rundata import load_run, read_plan

BEAM = {"type": "capsule", "a": [-8.0, 0.0, 3.0], "b": [8.0, 0.0, 7.0], "radius": 0.4}
MISSION = {
    "name": "beam3",
    "seed": 1,
    "vehicle_defaults": {
        "limits": {"v_min": 0.0, "v_max": 8.0, "a_max": 8.0},
        "planning_limits": {"v_min": 0.3, "v_max": 5.0, "a_max": 4.0},
        "model": {"type": "quadrotor", "preset": "1.5kg"},
    },
    # three vehicles cross under, through and over a beam tilted 14 degrees
    "vehicles": [
        {"name": "a", "start": [-4, -6, 5], "goal": [-4, 6, 5]},
        {"name": "b", "start": [0, -6, 5], "goal": [0, 6, 5]},
        {"name": "c", "start": [4, -6, 5], "goal": [4, 6, 5]},
    ],
    "clearance": 1.0,
    "geofence": {"min": [-10, -10, 0], "max": [10, 10, 10]},
    "obstacles": [BEAM],
    "planner": {
        "degree": 6,
        "objective": "energy",
        "margin": 0.05,
        "final_time": {"type": "fixed", "value": 6.0},
    },
    "coordination": {"a": 1.5, "b": 3.6, "delta": 3.0},
    "network": {"type": "all_to_all", "qos_window_s": 1.0},
    "following": {"type": "ideal"},
    "simulation": {"step_s": 0.01, "duration_s": 7.0},
}


def _write(tmp_path: Path, mission: dict) -> Path:
    path = tmp_path / "beam3.yaml"
    path.write_text(yaml.safe_dump(mission))
    return path


@pytest.fixture
def planned(cli, tmp_path):
    """The mission planned by `fleetsync plan` (about a second): its run folder."""
    r = cli("plan", _write(tmp_path, MISSION), "-o", tmp_path / "run")
    assert r.exit_code == 0, r.stderr
    text = " ".join(r.stdout.split())
    assert "certified obstacle distance >=" in text and "plan is feasible" in text
    return tmp_path / "run"


def test_validate_describes_the_capsule(cli, tmp_path):
    r = cli("validate", _write(tmp_path, MISSION))
    assert r.exit_code == 0, r.stderr
    text = " ".join(r.stdout.split())
    assert "1 obstacle(s), kept 0.5 m away: capsule r = 0.4 m from (-8,0,3) to (8,0,7)" in text


def test_validate_rejects_a_capsule_with_one_end(cli, tmp_path):
    bad = {**MISSION, "obstacles": [{**BEAM, "b": BEAM["a"]}]}
    r = cli("validate", _write(tmp_path, bad))
    assert r.exit_code == 2
    assert "obstacles[0]" in r.stderr and "must differ from a" in r.stderr


def test_plan_keeps_and_certifies_the_clearance_to_the_beam(planned):
    cert = json.loads((planned / "plan.json").read_text())["certified"]
    assert cert["feasible"] is True
    rows = cert["obstacles"]
    assert len(rows) == 3 and all(o["distance_lower_m"] >= 0.5 for o in rows)
    # dense sampling agrees: never below the certified lower bound, near its upper bound
    beam = Capsule(BEAM["a"], BEAM["b"], BEAM["radius"])
    _, names, trajectories = read_plan(planned / "plan.json")
    for row in rows:
        tr = trajectories[names.index(row["vehicle"])]
        d = np.asarray(beam.signed_distance(tr.evaluate(np.linspace(0.0, tr.duration, 20001))))
        assert d.min() >= row["distance_lower_m"] - 1e-9
        assert d.min() <= row["distance_upper_m"] + 1e-4
    # the middle vehicle's straight line went through the beam
    assert beam.signed_distance(np.array([0.0, 0.0, 5.0])) < 0
    assert (planned / "figures" / "plan_paths.png").is_file()


def test_scene_json_carries_the_capsule_to_the_viewer(planned):
    scene = json.loads((planned / "scene.json").read_text())
    assert scene["obstacles"] == [BEAM]
    run = load_run(planned)
    (beam,) = run.obstacles
    assert isinstance(beam, Capsule) and beam.to_scene() == BEAM


def test_the_viewer_draws_the_capsule_as_its_mesh(planned, monkeypatch):
    from fleetsync.web.viewer import build_scene, close_server, open_server

    server = open_server("127.0.0.1", 0)
    drawn = {}
    add = server.scene.add_mesh_simple

    def record(name, vertices, faces, **kwargs):
        drawn[name] = (vertices, faces)
        return add(name, vertices, faces, **kwargs)

    monkeypatch.setattr(server.scene, "add_mesh_simple", record)
    try:
        build_scene(server, load_run(planned), gui=False)
    finally:
        close_server(server)
    vertices, faces = drawn["/obstacles/0"]
    beam = Capsule(BEAM["a"], BEAM["b"], BEAM["radius"])
    assert faces.shape[1] == 3 and np.max(np.abs(beam.signed_distance(vertices))) < 1e-5
