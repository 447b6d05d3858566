"""``import fleetsync``: the few calls a Python user needs, documented, light to import."""

from __future__ import annotations

import inspect
import json
import subprocess
import sys

import pytest

import fleetsync
from tests.conftest import ROOT

HEAVY = ("casadi", "numba", "cvxpy", "clarabel", "scipy.optimize", "matplotlib.pyplot", "viser")


@pytest.mark.parametrize("name", [n for n in fleetsync.__all__ if n != "__version__"])
def test_each_public_name_resolves_and_is_documented(name):
    obj = getattr(fleetsync, name)
    assert inspect.getdoc(obj), f"fleetsync.{name} has no docstring"
    assert name in dir(fleetsync)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'plan_missions'"):
        fleetsync.plan_missions  # noqa: B018


def test_importing_fleetsync_loads_no_solver():
    code = "import sys, json, fleetsync; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(json.loads(out.stdout))
    assert not loaded & set(HEAVY), loaded & set(HEAVY)


def test_run_mission_returns_what_the_command_writes(tmp_path):
    result = fleetsync.run_mission(ROOT / "tests" / "data" / "square4.yaml", tmp_path / "run")
    assert result.folder == tmp_path / "run"
    on_disk = json.loads((tmp_path / "run" / "certificate.json").read_text())
    assert result.certificate == on_disk
    assert result.metrics["flight_verdict"]["ok"] == (
        not any("flight" in r for r in result.reasons)
    )
    assert result.promised == (not result.reasons)
    assert result.flown_separation_m == on_disk.get("flown_separation_m", result.flown_separation_m)
    assert result.flown_separation_m >= 1.0  # square4 keeps E = 1 m in flight
    # the same call again reuses every stage, as the command does
    again = fleetsync.run_mission(tmp_path / "run")
    assert "reused" in again.log and again.certificate == result.certificate


def test_run_mission_raises_bad_input_naming_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nvehicles: []\n")
    with pytest.raises(fleetsync.BadInput, match=r"bad\.yaml"):
        fleetsync.run_mission(bad, tmp_path / "run")
