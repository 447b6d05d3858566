"""What `fleetsync validate` tells a user: every problem of a file at once, and the space flown."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from tests.conftest import EXAMPLES, ROOT


def _mission_file(tmp_path: Path, mission: dict, name: str) -> Path:
    """The mission written as YAML to tmp_path / name (replacing what was there)."""
    path = tmp_path / name
    path.write_text(yaml.safe_dump(mission))
    return path


def test_every_schema_problem_is_reported_at_once(cli, tmp_path):
    d = yaml.safe_load((EXAMPLES / "swap8.yaml").read_text())
    d["vehicles"][0]["limits"] = {"v_max": -1}
    d["vehicles"][1]["colour"] = "red"
    d["clearance"] = "fast"
    path = _mission_file(tmp_path, d, "bad.yaml")
    r = cli("validate", path)
    assert r.exit_code == 2
    assert "3 problems" in r.stderr
    for field in ("vehicles[0].limits.v_max", "vehicles[1].colour", "clearance"):
        assert field in r.stderr
    assert "Traceback" not in r.stderr


def test_every_cross_field_problem_is_reported_at_once(cli, tmp_path):
    d = yaml.safe_load((EXAMPLES / "swap8.yaml").read_text())
    d["vehicles"][1]["name"] = "uav1"  # a duplicate
    d["vehicles"][2]["goal"] = [40, 20, 10]  # outside the geofence
    d["coordination"]["initial_gamma"]["uav9"] = 1.0  # no such vehicle
    d["clearance"] = -1.0  # a schema problem: the cross-field rules then do not run
    path = _mission_file(tmp_path, d, "bad.yaml")
    r = cli("validate", path)
    assert r.exit_code == 2 and "clearance" in r.stderr and "problems" not in r.stderr
    d["clearance"] = 1.0
    _mission_file(tmp_path, d, path.name)
    r = cli("validate", path)
    assert r.exit_code == 2
    assert "3 problems" in r.stderr
    for field in ("vehicles[1].name", "vehicles[2].goal", "coordination.initial_gamma.uav9"):
        assert field in r.stderr
    assert "Traceback" not in r.stderr


def test_many_problems_are_listed_up_to_a_limit(cli, tmp_path):
    vehicles = [  # each 1 cm from the one before: a different neighbour in every message
        {"name": f"v{i}", "start": [0, 0.01 * i, 1], "goal": [2.0 * i + 2, 5, 1]} for i in range(40)
    ]
    path = _mission_file(tmp_path, {"vehicles": vehicles}, "pile.yaml")
    r = cli("validate", path)
    assert r.exit_code == 2
    lines = r.stderr.splitlines()
    assert "39 problems" in lines[0]  # one per vehicle, each naming its closest earlier start
    assert "... and 14 more" in r.stderr and len(lines) == 27


def test_the_same_problem_of_many_vehicles_is_one_line(cli, tmp_path):
    """A vehicle_defaults setting that breaks a rule for every vehicle is said once."""
    d = yaml.safe_load((EXAMPLES / "swap8.yaml").read_text())
    d["vehicle_defaults"]["goal_velocity"] = [0, 0, 0]  # at rest, but v_d,min = 0.5
    d["vehicles"][2]["planning_limits"] = {"v_min": 0.0}  # uav3 may hover: it is fine
    path = _mission_file(tmp_path, d, "m.yaml")
    r = cli("validate", path)
    assert r.exit_code == 2
    text = " ".join(r.stderr.split())
    assert "vehicles[0, 1, 3, 4, 5, 6, 7].goal_velocity: each of uav1, uav2, uav4" in text
    assert "uav3" not in text
    d["vehicles"][2].pop("planning_limits")
    _mission_file(tmp_path, d, path.name)
    r = cli("validate", path)
    assert "vehicles[*].goal_velocity: every vehicle is at rest there" in " ".join(r.stderr.split())


def test_a_valid_file_that_cannot_be_planned_says_why(cli, tmp_path):
    d = yaml.safe_load((EXAMPLES / "swap8.yaml").read_text())
    d["obstacles"] = [{"type": "sphere", "center": [20, 0, 10], "radius": 1.0}]  # on uav4's start
    path = _mission_file(tmp_path, d, "m.yaml")
    r = cli("validate", path)
    assert r.exit_code == 3, r.stderr
    assert "mission is valid" not in r.stdout and "cannot be planned" in r.stdout
    assert "the start of uav4 is inside obstacle 0" in r.stderr
    d["obstacles"] = []
    d["planner"]["final_time"]["value"] = 2.0  # 56.6 m at v_d,max = 10 m/s takes 5.7 s
    _mission_file(tmp_path, d, path.name)
    r = cli("validate", path)
    assert r.exit_code == 3 and "raise the final time to at least 5.663 s" in r.stderr, r.stderr


def test_one_problem_reads_as_one_line(cli, tmp_path):
    d = yaml.safe_load((EXAMPLES / "swap8.yaml").read_text())
    d["clearance"] = "fast"
    path = _mission_file(tmp_path, d, "bad.yaml")
    r = cli("validate", path)
    assert r.exit_code == 2
    assert "problems" not in r.stderr and "clearance" in r.stderr


def test_summary_names_geofence_and_obstacles(cli, tmp_path):
    r = cli("validate", EXAMPLES / "swap8.yaml")
    assert r.exit_code == 0
    assert "z = 10 m (pinned)" in r.stdout and "no obstacles" in r.stdout
    d = yaml.safe_load((EXAMPLES / "swap8.yaml").read_text())
    d["geofence"] = {"min": [-25, -25, 0], "max": [25, 25, 20]}
    d["obstacles"] = [{"type": "cylinder", "center": [0, 0, 0], "radius": 2, "height": 30}]
    path = _mission_file(tmp_path, d, "pillar.yaml")
    r = cli("validate", path)
    assert r.exit_code == 0, r.stderr
    text = " ".join(r.stdout.split())  # rich wraps long lines
    assert "z in [0, 20] m" in text
    assert "1 obstacle(s), kept 0.5 m away" in text and "cylinder r = 2 m, h = 30 m" in text


def test_plan_summary_names_the_certified_obstacle_distance_and_geofence(cli, tmp_path):
    d = yaml.safe_load((ROOT / "tests" / "data" / "square4.yaml").read_text())
    d["obstacles"] = [{"type": "sphere", "center": [0, 0, 5], "radius": 1.0}]
    d["geofence"] = {"min": [-10, -10, 5], "max": [10, 10, 5]}  # constant height
    path = _mission_file(tmp_path, d, "m.yaml")
    r = cli("plan", path, "-o", tmp_path / "run")
    assert r.exit_code == 0, r.stderr
    text = " ".join(r.stdout.split())
    cert = json.loads((tmp_path / "run" / "plan.json").read_text())["certified"]
    worst = min(o["distance_lower_m"] for o in cert["obstacles"])
    assert f"certified obstacle distance >= {worst:.4f} m" in text
    assert worst >= 0.5  # planner.obstacle_clearance's default
    assert "certified inside the geofence" in text and "z held constant" in text
