"""What `fleetsync validate` tells a user: every problem of a file at once, and the space flown."""

from __future__ import annotations

import yaml

from tests.conftest import EXAMPLES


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
