"""What `fleetsync validate` tells a user: every problem of a file at once, and the space flown."""

from __future__ import annotations

import json

import yaml

from tests.conftest import EXAMPLES, ROOT


def test_every_schema_problem_is_reported_at_once(cli, tmp_path):
    d = yaml.safe_load((EXAMPLES / "swap8.yaml").read_text())
    d["vehicles"][0]["limits"] = {"v_max": -1}
    d["vehicles"][1]["colour"] = "red"
    d["clearance"] = "fast"
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(d))
    r = cli("validate", path)
    assert r.exit_code == 2
    assert "3 problems" in r.stderr
    for field in ("vehicles[0].limits.v_max", "vehicles[1].colour", "clearance"):
        assert field in r.stderr
    assert "Traceback" not in r.stderr


def test_one_problem_reads_as_one_line(cli, tmp_path):
    d = yaml.safe_load((EXAMPLES / "swap8.yaml").read_text())
    d["clearance"] = "fast"
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(d))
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
    path = tmp_path / "pillar.yaml"
    path.write_text(yaml.safe_dump(d))
    r = cli("validate", path)
    assert r.exit_code == 0, r.stderr
    text = " ".join(r.stdout.split())  # rich wraps long lines
    assert "z in [0, 20] m" in text
    assert "1 obstacle(s), kept 0.5 m away" in text and "cylinder r = 2 m, h = 30 m" in text


def test_plan_summary_names_the_certified_obstacle_distance_and_geofence(cli, tmp_path):
    d = yaml.safe_load((ROOT / "tests" / "data" / "square4.yaml").read_text())
    d["obstacles"] = [{"type": "sphere", "center": [0, 0, 5], "radius": 1.0}]
    d["geofence"] = {"min": [-10, -10, 5], "max": [10, 10, 5]}  # constant height
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(d))
    r = cli("plan", path, "-o", tmp_path / "run")
    assert r.exit_code == 0, r.stderr
    text = " ".join(r.stdout.split())
    cert = json.loads((tmp_path / "run" / "plan.json").read_text())["certified"]
    worst = min(o["distance_lower_m"] for o in cert["obstacles"])
    assert f"certified obstacle distance >= {worst:.4f} m" in text
    assert worst >= 0.5  # planner.obstacle_clearance's default
    assert "certified inside the geofence" in text and "z held constant" in text
