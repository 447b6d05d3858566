"""Run folders across commands: what is reused, what is refused, and what a given plan does."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.conftest import ROOT, digest_differences, run_digest

SQUARE4 = ROOT / "tests" / "data" / "square4.yaml"


def variant(tmp_path, name: str, **changes) -> object:
    """square4, with small initial gamma errors (so (21) can hold), and ``changes``."""
    d = yaml.safe_load(SQUARE4.read_text())
    d["name"] = name
    d["coordination"]["initial_gamma"] = {"a": 0.004}
    for key, value in changes.items():
        section, _, field = key.partition("__")
        if field:
            d.setdefault(section, {})[field] = value
        else:
            d[section] = value
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


def cert(folder) -> dict:
    return json.loads((folder / "certificate.json").read_text())


def plan_sep(folder) -> float:
    return json.loads((folder / "plan.json").read_text())["certified"]["min_separation_lower_m"]


def test_a_numeric_clearance_margin_is_planned(cli, tmp_path):
    r = cli("plan", variant(tmp_path, "m05", planner__clearance_margin=0.5), "-o", tmp_path / "a")
    assert r.exit_code == 0, r.stderr
    assert plan_sep(tmp_path / "a") >= 1.5


def test_certified_means_a_guaranteed_separation_of_at_least_E(cli, tmp_path):
    # 20 ms of initial error: more separation lost to timing (0.1 m by the reachable set)
    # than the plan's 5 % of tightness above E leaves
    late = {"a": 0.02}
    out = tmp_path / "bare"
    r = cli("certify", variant(tmp_path, "bare", coordination__initial_gamma=late), "-o", out)
    doc = cert(out)
    best = max(row["guaranteed_separation_m"] or -1 for row in doc["table"] if row["valid"])
    assert best < 1.0  # planned at E, timing costs some of it
    assert r.exit_code == 3 and not doc["certified"]
    assert "below E" in r.stderr and "clearance_margin" in r.stderr
    out = tmp_path / "auto"
    auto = variant(tmp_path, "auto", planner__clearance_margin="auto",
                   coordination__initial_gamma=late)  # fmt: skip
    r = cli("certify", auto, "-o", out)
    assert r.exit_code == 0, r.stderr
    assert cert(out)["certified"] and cert(out)["guaranteed_separation_m"] >= 1.0


def test_a_given_plan_is_certified_as_it_is_and_never_replanned(cli, tmp_path):
    auto = variant(tmp_path, "auto", planner__clearance_margin="auto")
    assert cli("certify", auto, "-o", tmp_path / "first").exit_code == 0
    given = tmp_path / "first" / "plan.json"
    r = cli("certify", auto, "-o", tmp_path / "second", "--plan", given)
    assert r.exit_code == 0, r.stderr
    assert (tmp_path / "second" / "plan.json").read_bytes() == given.read_bytes()
    # a plan that breaks the mission's own limits is not certified
    assert cli("plan", variant(tmp_path, "bare"), "-o", tmp_path / "bare").exit_code == 0
    strict = variant(tmp_path, "strict", clearance=1.6)
    r = cli("certify", strict, "-o", tmp_path / "third", "--plan", tmp_path / "bare" / "plan.json")
    assert r.exit_code == 3 and "fails this mission's plan certificate" in r.stderr


def test_simulating_an_auto_margin_mission_flies_the_chains_plan(cli, tmp_path):
    # errors large enough that the plan at E (5 % above it) cannot be promised
    auto = variant(tmp_path, "auto", planner__clearance_margin="auto",
                   coordination__initial_gamma={"a": 0.04})  # fmt: skip
    r = cli("simulate", auto, "-o", tmp_path / "s")
    assert r.exit_code == 0, r.stderr
    assert cert(tmp_path / "s")["chain_closed"]  # the plan came out of the chain
    assert plan_sep(tmp_path / "s") > 1.05


def test_a_new_rho_judges_the_flight_again(cli, tmp_path):
    m = variant(tmp_path, "se3", following={"type": "se3"}, simulation={"step_s": 0.002})
    out = tmp_path / "r"
    cli("run", m, "-o", out)
    r = cli("run", out, "--rho", "0.001", "--force")
    assert "reused " + str(out) + "/sim.npz" not in " ".join(r.stdout.split())
    metrics = json.loads((out / "metrics.json").read_text())
    check = next(c for c in metrics["flight_verdict"]["checks"] if c["key"] == "position_error")
    assert not check["ok"] and check["limit"] == 0.001


@pytest.mark.parametrize("first", ["simulate", "certify"])
def test_a_run_after_another_command_holds_the_flight_to_the_certificates_rho(cli, tmp_path, first):
    """``run`` on a folder that ``simulate`` (a flight judged with no rho) or ``certify`` (a
    rho measured by flights, no flight) started: the run's verdict holds its flight to the
    certificate's rho, whether it certifies anew or reuses the certificate; the flight of
    ``simulate`` is not reused as if it had been judged so (issue 29, item 1)."""
    m = variant(tmp_path, "se3", following={"type": "se3"}, simulation={"step_s": 0.002})
    out = tmp_path / "r"
    assert cli(first, m, "-o", out).exit_code == 0
    if first == "simulate":
        alone = json.loads((out / "metrics.json").read_text())["flight_verdict"]["checks"]
        assert next(c for c in alone if c["key"] == "position_error")["limit"] is None
    r = cli("run", out)
    assert r.exit_code == 0, r.stderr  # no --force: the run replaces a verdict it judges anew
    assert "reused " + str(out) + "/sim.npz" not in " ".join(r.stdout.split())
    if first == "simulate":  # and says why it flies again
        assert "not judged against this certificate's rho" in " ".join(r.stdout.split())
    rho = cert(out)["rho"]
    checks = json.loads((out / "metrics.json").read_text())["flight_verdict"]["checks"]
    check = next(c for c in checks if c["key"] == "position_error")
    assert rho > 0 and check["limit"] == rho and check["ok"]
    again = cli("run", out)  # now the flight was judged by this certificate: reused
    assert "reused " + str(out) + "/sim.npz" in " ".join(again.stdout.split())
    flown = cli("simulate", out)  # and by a command that does not certify: no --force
    assert flown.exit_code == 0, flown.stderr
    assert "reused " + str(out) + "/sim.npz" in " ".join(flown.stdout.split())


@pytest.fixture(scope="module")
def se3_mission_and_fresh_run(tmp_path_factory):
    """The SE(3) variant of square4 (rho measured by its one flight: nothing random) and
    the folder of a ``run`` of it into a new folder, in a process of its own."""
    tmp = tmp_path_factory.mktemp("order")
    m = variant(tmp, "se3", following={"type": "se3"}, simulation={"step_s": 0.002})
    fresh = tmp / "fresh"
    done = subprocess.run(
        [sys.executable, "-m", "fleetsync.mission.cli", "run", str(m), "-o", str(fresh)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return m, fresh


@settings(
    max_examples=6,
    deadline=None,
    derandomize=True,  # the same orders on every machine: CI flies what a developer flies
    suppress_health_check=[HealthCheck.function_scoped_fixture],  # cli keeps no state
)
@given(before=st.lists(st.sampled_from(["plan", "certify", "simulate", "run"]), max_size=3))
def test_the_order_of_the_commands_on_a_folder_changes_no_number(
    cli, se3_mission_and_fresh_run, before
):
    """Any session of plan, certify, simulate and run on one folder, then run: the folder
    holds what a run into a new folder holds (plan, certificate, verdict), each flight judged
    against the certificate's rho, and nothing asked for --force on the way."""
    m, fresh = se3_mission_and_fresh_run
    out = Path(tempfile.mkdtemp()) / "session"
    for k, command in enumerate([*before, "run"]):
        r = cli(command, m, "-o", out) if k == 0 else cli(command, out)
        assert r.exit_code == 0, f"{[*before, 'run']}: {command}: {r.stderr[-1000:]}"
    changed = digest_differences(run_digest(fresh), run_digest(out))
    assert not changed, f"after {before}: {changed[:5]}"
    checks = json.loads((out / "metrics.json").read_text())["flight_verdict"]["checks"]
    assert next(c for c in checks if c["key"] == "position_error")["limit"] == cert(out)["rho"]
    shutil.rmtree(out.parent)


def test_simulate_after_certify_holds_the_flight_to_the_folders_certificate(cli, tmp_path):
    """The folder holds a certificate of this plan with a rho measured by flights: the flight
    ``simulate`` then flies is judged against that rho, as ``run`` would judge it."""
    m = variant(tmp_path, "se3", following={"type": "se3"}, simulation={"step_s": 0.002})
    out = tmp_path / "c"
    assert cli("certify", m, "-o", out).exit_code == 0
    r = cli("simulate", out)
    assert r.exit_code == 0, r.stderr
    checks = json.loads((out / "metrics.json").read_text())["flight_verdict"]["checks"]
    check = next(c for c in checks if c["key"] == "position_error")
    assert check["limit"] == cert(out)["rho"] > 0


def test_a_damaged_result_is_bad_input_and_force_recomputes_it(cli, tmp_path):
    m = variant(tmp_path, "dmg")
    out = tmp_path / "d"
    first = cli("certify", m, "-o", out).exit_code
    (out / "certificate.json").write_text("{}")
    r = cli("certify", out)
    assert r.exit_code == 2 and "certificate.json" in r.stderr and "--force" in r.stderr
    assert cli("certify", out, "--force").exit_code == first
    assert "table" in cert(out)
    (out / "stages.json").write_text("garbage")
    assert cli("certify", out).exit_code == 2
    assert cli("certify", out, "--force").exit_code == first
    assert json.loads((out / "stages.json").read_text())["format"] == "fleetsync.stages/1"


@pytest.mark.parametrize("missing", ["plan.json"])
def test_a_deleted_plan_is_planned_again(cli, tmp_path, missing):
    m = variant(tmp_path, "del")
    out = tmp_path / "x"
    cli("plan", m, "-o", out)

    def curves(folder):
        return [
            v["control_points"] for v in json.loads((folder / "plan.json").read_text())["vehicles"]
        ]

    before = curves(out)
    copy = shutil.copytree(out, tmp_path / "y")
    (copy / missing).unlink()
    r = cli("plan", copy)
    assert r.exit_code == 0, r.stderr
    assert curves(copy) == before  # deterministic: the same curves


def test_results_of_another_fleetsync_version_are_recomputed_not_reused(cli, tmp_path):
    mission, out = variant(tmp_path, "version"), tmp_path / "run"
    assert cli("plan", mission, "-o", out).exit_code == 0
    stages = json.loads((out / "stages.json").read_text())
    assert stages["stages"]["plan"]["inputs"]["fleetsync"]
    stages["stages"]["plan"]["inputs"]["fleetsync"] = "0.0.1"  # as an older install wrote it
    (out / "stages.json").write_text(json.dumps(stages))
    r = cli("plan", mission, "-o", out)
    assert r.exit_code == 2 and "made from other fleetsync version" in r.stderr, r.stderr
    assert cli("plan", mission, "-o", out, "--force").exit_code == 0
    assert cli("plan", mission, "-o", out).exit_code == 0  # the same version: reused
