"""The commands end to end on a small mission: files, exit codes, determinism, --force,
SIGINT, export, sweep."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.conftest import ROOT

SQUARE4 = ROOT / "tests" / "data" / "square4.yaml"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """`fleetsync run` on square4, once for the module."""
    out = tmp_path_factory.mktemp("runs") / "square4"
    r = subprocess.run(
        [sys.executable, "-m", "fleetsync.mission.cli", "run", str(SQUARE4), "-o", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    # square4's initial gamma offsets (0.5 s) are far beyond its admissible error (21): the
    # run writes every file and then says the mission is not certified (exit 3)
    assert r.returncode == 3, r.stderr + r.stdout
    assert "not certified" in r.stderr and "(21)" in r.stderr
    return out, r


def test_run_writes_the_whole_run_folder(run_dir):
    out, r = run_dir
    for name in (
        "mission.yaml",
        "plan.json",
        "certificate.json",
        "sim.npz",
        "metrics.json",
        "report.md",
    ):
        assert (out / name).is_file(), name
    figures = {p.name for p in (out / "figures").iterdir()}
    assert {"plan_paths.png", "sim_coordination.png", "sim_qos.png", "sim_x_tc.png"} <= figures
    plan = json.loads((out / "plan.json").read_text())
    assert plan["format"] == "fleetsync.plan/1"
    assert plan["certified"]["feasible"] is True
    assert plan["certified"]["min_separation_lower_m"] >= 1.0
    sim = np.load(out / "sim.npz")
    assert sim["gamma"].shape[1] == 4 and sim["x"].shape[1:] == (4, 3)
    assert sim["adjacency"].dtype == bool
    report = (out / "report.md").read_text()
    assert "## Plan" in report and "## Coordination certificate" in report
    assert "![coordination](figures/sim_coordination.png)" in report
    assert "mission summary" in r.stdout and "stages:" in r.stdout


def test_a_rerun_reuses_what_did_not_change_and_needs_force_for_what_did(run_dir, cli, tmp_path):
    import shutil

    out, first = run_dir
    out = Path(shutil.copytree(out, tmp_path / "copy"))  # the module's folder stays as it was
    before = {f: (out / f).read_bytes() for f in ("plan.json", "certificate.json", "sim.npz")}
    r = cli("run", SQUARE4, "-o", out)
    assert r.exit_code == first.returncode
    for name in ("plan.json", "certificate.json", "sim.npz, metrics.json"):
        assert f"reused {out}/{name}" in " ".join(r.stdout.split())
    assert {f: (out / f).read_bytes() for f in before} == before
    # another network: the certificate and the flight must be replaced, the plan need not
    changed = _write_variant(tmp_path, lambda d: d["network"].update(type="range", range_m=30.0))
    r = cli("run", changed, "-o", out)
    assert r.exit_code == 2
    assert "made from other network" in r.stderr and "--force" in r.stderr
    assert {f: (out / f).read_bytes() for f in before} == before
    r = cli("run", changed, "-o", out, "--force")
    assert r.exit_code in (0, 3), r.stderr
    assert f"reused {out}/plan.json" in " ".join(r.stdout.split())
    assert (out / "plan.json").read_bytes() == before["plan.json"]
    assert json.loads((out / "certificate.json").read_text())["network"] == "range"
    # a planner setting replans
    replanned = _write_variant(tmp_path, lambda d: d["planner"].update(degree=7))
    r = cli("plan", replanned, "-o", out)
    assert r.exit_code == 2 and "made from other planner" in r.stderr


def test_same_mission_same_metrics(run_dir, tmp_path, cli):
    out, _ = run_dir
    r = cli("simulate", SQUARE4, "-o", tmp_path / "again")
    assert r.exit_code == 0, r.stderr
    first = json.loads((out / "metrics.json").read_text())
    second = json.loads((tmp_path / "again" / "metrics.json").read_text())
    assert first == second


def _write_variant(tmp_path: Path, change) -> Path:
    doc = yaml.safe_load(SQUARE4.read_text())
    change(doc)
    f = tmp_path / "variant.yaml"
    f.write_text(yaml.safe_dump(doc))
    return f


def test_final_time_too_short_is_diagnosed(tmp_path, cli):
    f = _write_variant(tmp_path, lambda d: d["planner"]["final_time"].update(value=2.0))
    r = cli("plan", f, "-o", tmp_path / "run")
    assert r.exit_code == 3
    # the constraint with its equation, the vehicles, and what to relax
    assert "(1a) cannot be met for a, b, c, d" in r.stderr
    assert "v_d,max" in r.stderr and "final time" in r.stderr
    assert not (tmp_path / "run" / "plan.json").exists()


def test_obstacle_on_a_start_is_diagnosed(tmp_path, cli):
    f = _write_variant(
        tmp_path,
        lambda d: d.update(obstacles=[{"type": "sphere", "center": [-6, -6, 5], "radius": 1.0}]),
    )
    r = cli("plan", f, "-o", tmp_path / "run")
    assert r.exit_code == 3
    assert "obstacle clearance" in r.stderr and "start of a" in r.stderr
    assert not (tmp_path / "run").exists()  # a failed plan leaves no (empty) run folder


def _corridor_swap(d, clearance, margin=0.0):
    """Two vehicles swap ends of a corridor 4 m wide and 2 m high, E = ``clearance``."""
    d["clearance"] = clearance
    d["planner"]["clearance_margin"] = margin
    d["geofence"] = {"min": [-7, -2, 4], "max": [7, 2, 6]}
    d["vehicles"] = [
        {"name": "a", "start": [-6, 0, 5], "goal": [6, 0, 5]},
        {"name": "b", "start": [6, 0, 5], "goal": [-6, 0, 5]},
    ]
    d["coordination"]["initial_gamma"] = {}


def test_clearance_larger_than_the_room_is_diagnosed(tmp_path, cli):
    # they can never be 9 m apart when they pass each other
    r = cli("plan", _write_variant(tmp_path, lambda d: _corridor_swap(d, 9.0)), "-o",
            tmp_path / "run")  # fmt: skip
    assert r.exit_code == 3, r.stderr
    assert "(3) cannot be met for a, b" in r.stderr
    assert "clearance" in r.stderr and "E" in r.stderr
    assert not (tmp_path / "run" / "plan.json").exists()


def test_a_clearance_raised_by_the_margin_says_so(tmp_path, cli):
    # the planner and the path certificate see E + planner.clearance_margin only: a fuzzed
    # mission with E = 0.35 m and a margin of 0.5 m read "E = 0.85 m"
    planned = _write_variant(tmp_path, lambda d: _corridor_swap(d, 5.0, margin=4.0))
    r = cli("plan", planned, "-o", tmp_path / "planned")
    assert r.exit_code == 3, r.stderr
    assert "E = 9 m" in r.stderr
    assert "E there is E + planner.clearance_margin = 5 + 4 = 9 m" in " ".join(r.stderr.split())

    def given(d):  # a circle of radius 2 m flown 180 deg apart: 4 m, held to 3.5 + 1 m
        d["clearance"] = 3.5
        d["planner"]["clearance_margin"] = 1.0
        d["vehicles"] = d["vehicles"][:2]
        d["coordination"]["initial_gamma"] = {}
        circle = {"type": "circle", "center": [0, 0, 5], "radius": 2.0, "speed": 1.0,
                  "duration": 10.0}  # fmt: skip
        d["paths"] = {"a": {**circle, "phase_deg": 0.0}, "b": {**circle, "phase_deg": 180.0}}
        d["vehicles"][0].update(start=[2.0, 0.0, 5.0], goal=[2.0, 0.0, 5.0])
        d["vehicles"][1].update(start=[-2.0, 0.0, 5.0], goal=[-2.0, 0.0, 5.0])

    r = cli("plan", _write_variant(tmp_path, given), "-o", tmp_path / "given")
    assert r.exit_code == 3, r.stderr
    text = " ".join(r.stderr.split())
    assert "the given paths fail their certificate" in text and "E = 4.5 m" in text
    assert "E there is E + planner.clearance_margin = 3.5 + 1 = 4.5 m" in text


@pytest.mark.parametrize(
    ("t_final", "words"),
    [(2.0, "(the straight line)"), (3.6, "even when planned alone")],
)
def test_a_vehicle_that_fails_alone_is_not_told_a_smaller_e_helps(tmp_path, cli, t_final, words):
    """The time is too short for each vehicle on its own (the straight line; a hover-to-hover
    polynomial's peak speed): E and its margin play no part, so the message leaves them out."""

    def short(d):
        _corridor_swap(d, 1.0, margin=0.5)
        d["vehicle_defaults"].update(start_velocity=[0, 0, 0], goal_velocity=[0, 0, 0])
        d["vehicle_defaults"]["planning_limits"]["v_min"] = 0.0
        d["planner"]["final_time"]["value"] = t_final

    r = cli("plan", _write_variant(tmp_path, short), "-o", tmp_path / "run")
    assert r.exit_code == 3, r.stderr
    text = " ".join(r.stderr.split())
    assert words in text
    assert "clearance_margin" not in text and "smaller margin" not in text


def test_export_round_trips_within_a_millimetre(run_dir, tmp_path, cli):
    from fleetsync.planner import Plan
    from fleetsync.planner.export import PolynomialExport, evaluate_uav_trajectories  # noqa: F401

    out, _ = run_dir
    r = cli("export", out, "--format", "crazyswarm", "-o", tmp_path / "cs")
    assert r.exit_code == 0, r.stderr
    plan = Plan.from_dict(json.loads((out / "plan.json").read_text()))
    for name, tr in zip(plan.names, plan.trajectories, strict=True):
        table = np.loadtxt(tmp_path / "cs" / f"{name}.csv", delimiter=",", skiprows=1, ndmin=2)
        t = np.linspace(0, tr.duration, 501)
        starts = np.concatenate([[0.0], np.cumsum(table[:, 0])])
        k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(table) - 1)
        local = t - starts[k]
        pos = np.stack(
            [np.polynomial.polynomial.polyval(local, table[k, 1 + 8 * ax : 9 + 8 * ax].T).diagonal()
             for ax in range(3)], axis=-1)  # fmt: skip
        assert np.abs(pos - tr.evaluate(t)).max() < 1e-3
    r = cli("export", out, "--format", "csv", "--rate", "50", "-o", tmp_path / "csv")
    assert r.exit_code == 0
    rows = np.loadtxt(tmp_path / "csv" / "a.csv", delimiter=",", skiprows=1)
    assert rows.shape[1] == 10 and rows[-1, 0] == pytest.approx(plan.trajectories[0].duration)


def test_export_writes_one_file_per_vehicle_inside_its_folder(tmp_path, cli):
    """Vehicle names are not file names: ``../a`` stays inside the folder, ``x/1`` and
    ``x:1`` do not overwrite each other, and the table names the files written."""
    d = yaml.safe_load(SQUARE4.read_text())
    names = ["../a", "x/1", "x:1", ".hidden"]
    for v, name in zip(d["vehicles"], names, strict=True):
        v["name"] = name
    for key in ("initial_gamma", "initial_gamma_dot"):
        d.get("coordination", {}).pop(key, None)
    mission = tmp_path / "m.yaml"
    mission.write_text(yaml.safe_dump(d))
    r = cli("plan", mission, "-o", tmp_path / "run")
    assert r.exit_code == 0, r.stderr
    r = cli("export", tmp_path / "run", "--format", "csv", "-o", tmp_path / "out")
    assert r.exit_code == 0, r.stderr
    written = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert written == ["_._a.csv", "_hidden.csv", "x_1-2.csv", "x_1.csv"]
    assert not list(tmp_path.glob("*.csv"))  # nothing outside the export folder
    for name in written:
        assert name in r.stdout


def test_view_export_writes_one_html_file(run_dir, tmp_path, cli):
    out, _ = run_dir
    r = cli("view", out, "--export", tmp_path / "mission.html")
    assert r.exit_code == 0, r.stderr
    html = (tmp_path / "mission.html").read_text()
    assert html.lstrip().lower().startswith("<!doctype html") or "<html" in html[:500].lower()


def test_view_missing_run_folder(cli, tmp_path):
    r = cli("view", tmp_path / "nothing-here")
    assert r.exit_code == 2
    assert "no such run folder" in r.stderr


def test_sigint_leaves_no_half_written_file(tmp_path):
    out = tmp_path / "interrupted"
    proc = subprocess.Popen(
        [sys.executable, "-m", "fleetsync.mission.cli", "run", str(SQUARE4), "-o", str(out)],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env={**os.environ, "COLUMNS": "120"},
    )
    # interrupt while files are being written (the plan stage writes first)
    deadline = time.time() + 120
    while time.time() < deadline and not (out / "mission.yaml").exists():
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert b"Traceback" not in err
    # an interrupted run is not a success (typer returned its 130, and the run exited 0)
    assert proc.returncode == 130 and b"interrupted" in err, (proc.returncode, err[-300:])
    for f in out.rglob("*"):
        if f.is_dir():
            continue
        assert not f.name.startswith("."), f"temporary file left: {f}"
        if f.suffix == ".json":
            json.loads(f.read_text())
        elif f.suffix == ".npz":
            np.load(f)["t"]
        elif f.suffix == ".png":
            assert f.read_bytes()[-8:] == b"IEND\xaeB`\x82"
        elif f.suffix in (".yaml", ".md"):
            assert f.read_text().strip()


def test_certify_command_with_tuning(tmp_path, cli):
    out = tmp_path / "cert"
    r = cli("certify", SQUARE4, "-o", out, "--tune")
    assert r.exit_code == 3, r.stderr  # square4's initial gammas exceed (21): not certified
    doc = json.loads((out / "certificate.json").read_text())
    assert doc["format"] == "fleetsync.certificate/1"
    assert doc["qos_mu"] == pytest.approx(1.0)  # all-to-all
    assert doc["full_valid"] is True and doc["full_recheck_valid"] is True
    sources = {row["source"]: row for row in doc["table"]}
    assert set(sources) == {"paper", "SDP (28)", "SDP full", "reachable set"}
    assert sources["paper"]["valid"] is False  # (31) is vacuous for a = 1.5, b = 3.6
    assert "tuned gains: a =" in r.stdout
    assert doc["tuned_full_valid"] is True
    assert "coordination certificates" in r.stdout
    # after --tune the refusal says what the search found, not to run --tune
    text = " ".join((r.stdout + r.stderr).split())
    assert "`fleetsync certify --tune` searches" not in text
    met = doc["tuned_admissible_met"]
    assert f"(21) met: {'yes' if met else 'no'}" in text
    found = "the tuned gains (" if met else "--tune found none in its search that meets (21)"
    assert found in " ".join(doc["not_certified_because"])


def test_tuning_a_network_no_gains_certify_says_so(tmp_path, cli):
    # links of 1 m between vehicles 12 m apart: never connected, so no gains certify and the
    # tuned value is undefined; formatting it crashed certify --tune (fuzz600)
    mission = _write_variant(
        tmp_path, lambda d: d.update(network={"type": "range", "range_m": 1.0})
    )
    r = cli("certify", mission, "-o", tmp_path / "cert", "--tune")
    assert r.exit_code == 3, r.stdout + r.stderr
    assert "internal error" not in r.stdout + r.stderr
    text = " ".join(r.stdout.split())
    assert "tuned gains: none of the" in text and "has a valid certificate" in text
    doc = json.loads((tmp_path / "cert" / "certificate.json").read_text())
    assert doc["tuned_full_valid"] is False and doc["tuned_value"] is None
    assert (tmp_path / "cert" / "tuned.yaml").exists()


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        (lambda d: d["network"].update(qos_window_s=50.0), "network.qos_window_s", "longer"),
        (lambda d: d["network"].update(delay_s=1e6), "network.delay_s", "not shorter"),
        (lambda d: d["network"].update(delay_s=0.0049), "network.delay_s", "one 0.01 s step"),
        (lambda d: d["simulation"].update(step_s=10.0), "simulation.step_s", "ten steps"),
        (lambda d: d["network"].update(type="lossy", seed=-1), "network.seed", "greater than"),
        (lambda d: d["coordination"].update(leader=["a", "a"]), "leader[1]", "twice"),
    ],
)
def test_times_and_seeds_that_cannot_work_are_field_errors(tmp_path, cli, change, field, words):
    """Checks that need the mission's length run before anything is simulated or written."""
    r = cli("simulate", _write_variant(tmp_path, change), "-o", tmp_path / "run")
    assert r.exit_code == 2, r.stderr
    assert field in r.stderr and words in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "run").exists()


def test_view_of_a_mission_file_plans_and_exports(tmp_path, cli):
    r = cli("view", SQUARE4, "--export", tmp_path / "m.html")
    assert r.exit_code == 0, r.stderr
    assert (tmp_path / "m.html").stat().st_size > 10_000


def test_plan_prints_the_certified_table_and_writes_its_figures(tmp_path, cli):
    from fleetsync.planner import Plan

    out = tmp_path / "run"
    r = cli("plan", SQUARE4, "-o", out)
    assert r.exit_code == 0, r.stderr
    doc = json.loads((out / "plan.json").read_text())
    assert doc["certified"]["feasible"] is True
    assert {p.name for p in (out / "figures").iterdir()} == {
        "plan_paths.png",
        "plan_speed_accel.png",
        "plan_separation.png",
    }
    plan = Plan.from_dict(doc)
    certified = {v["name"]: v for v in doc["certified"]["vehicles"]}
    rows = {line.split("│")[1].strip(): line for line in r.stdout.splitlines() if "│" in line}
    for name, tr in zip(plan.names, plan.trajectories, strict=True):
        t = np.linspace(0.0, tr.duration, 4001)
        length = np.linalg.norm(np.diff(tr.evaluate(t), axis=0), axis=1).sum()
        cells = [c.strip() for c in rows[name].split("│")[2:-1]]
        v = certified[name]
        assert float(cells[0]) == pytest.approx(length, abs=0.01)  # path length, m
        assert float(cells[1]) == pytest.approx(tr.duration, abs=1e-3)  # t*, s
        low, high = (float(x) for x in cells[2].split(" - "))  # certified speed range, m/s
        assert low == pytest.approx(v["speed_min_lower_mps"], abs=0.006)
        assert high == pytest.approx(v["speed_max_upper_mps"], abs=0.006)
        assert float(cells[3]) == pytest.approx(v["accel_max_upper_mps2"], abs=0.006)
        assert cells[4] == v["closest_neighbour"] and cells[4] in plan.names
        assert float(cells[5].removeprefix(">=")) == pytest.approx(
            v["closest_separation_lower_m"], abs=6e-4
        )


def _hover_free_time(d, objective, t_max):
    d["vehicle_defaults"].update(start_velocity=[0, 0, 0], goal_velocity=[0, 0, 0])
    d["vehicle_defaults"]["planning_limits"]["v_min"] = 0.0
    d["planner"].update(objective=objective, final_time={"type": "free", "max": t_max})
    d.pop("simulation")


def test_a_free_final_time_on_its_bound_says_what_to_change(tmp_path, cli):
    """Minimum energy from a hover with a free t* flies as slowly as final_time.max allows:
    plan says so, and what to set; a weighted plan inside its bounds gets no note."""
    f = _write_variant(tmp_path, lambda d: _hover_free_time(d, "energy", 40.0))
    r = cli("validate", f)
    assert "minimum energy hover to hover: t* goes to its upper bound, 40 s" in " ".join(
        r.stdout.split()
    )
    r = cli("plan", f, "-o", tmp_path / "run")
    assert r.exit_code == 0, r.stderr
    text = " ".join(r.stdout.split())
    assert "note: t* = 40 s is planner.final_time.max" in text
    assert "give planner.final_time a fixed value or a smaller max" in text
    from fleetsync.mission.loader import load_mission
    from fleetsync.mission.report import mission_report

    plan_doc = json.loads((tmp_path / "run" / "plan.json").read_text())
    report = mission_report(load_mission(f), plan_doc=plan_doc, lengths=[1.0] * 4)
    assert "- note: t* = 40 s is planner.final_time.max" in report
    f = _write_variant(tmp_path, lambda d: _hover_free_time(d, "weighted", 40.0))
    r = cli("plan", f, "-o", tmp_path / "weighted")
    assert r.exit_code == 0, r.stderr
    assert "final_time.max" not in r.stdout
    assert "goes to its upper bound" not in cli("validate", f).stdout


def test_arrival_offsets_in_yaml_are_met(tmp_path, cli):
    from fleetsync.planner import Plan

    def change(d):
        d["arrival"] = {"type": "offsets", "offsets": {"b": 1.0, "d": 2.0}}

    out = tmp_path / "run"
    r = cli("plan", _write_variant(tmp_path, change), "-o", out)
    assert r.exit_code == 0, r.stderr
    plan = Plan.from_dict(json.loads((out / "plan.json").read_text()))
    np.testing.assert_allclose(plan.t_final, [5.0, 6.0, 5.0, 7.0])


def test_arrival_before_the_start_is_a_field_error(tmp_path, cli):
    def change(d):
        d["arrival"] = {"type": "offsets", "offsets": {"c": -6.0}}

    r = cli("plan", _write_variant(tmp_path, change), "-o", tmp_path / "run")
    assert r.exit_code == 2
    assert "arrival.offsets.c" in r.stderr and "> 0 s" in r.stderr
    assert "Traceback" not in r.stderr


def test_solver_limit_names_the_mission_key_to_raise(tmp_path, cli):
    f = _write_variant(tmp_path, lambda d: d["planner"].update(max_iterations=1))
    r = cli("plan", f, "-o", tmp_path / "run")
    assert r.exit_code == 3
    assert "planner.max_iterations" in r.stderr and "settings." not in r.stderr
    assert not (tmp_path / "run").exists()


def test_boundary_accelerations_from_yaml_are_met(tmp_path, cli):
    from fleetsync.planner import Plan

    def change(d):
        d["vehicles"][0]["start_velocity"] = [1.0, 1.0, 0.0]
        d["vehicles"][0]["start_acceleration"] = [0.5, 0.0, 0.0]
        d["vehicle_defaults"]["goal_acceleration"] = [0.0, 0.0, 0.0]

    out = tmp_path / "run"
    r = cli("plan", _write_variant(tmp_path, change), "-o", out)
    assert r.exit_code == 0, r.stderr
    plan = Plan.from_dict(json.loads((out / "plan.json").read_text()))
    a = plan.trajectories[0]
    np.testing.assert_allclose(a.evaluate(np.array([0.0]), derivative=1)[0], [1, 1, 0], atol=1e-6)
    np.testing.assert_allclose(a.evaluate(np.array([0.0]), derivative=2)[0], [0.5, 0, 0], atol=1e-6)
    for tr in plan.trajectories:
        end = np.array([tr.duration])
        np.testing.assert_allclose(tr.evaluate(end, derivative=2)[0], 0.0, atol=1e-6)


def test_a_plan_its_certificate_rejects_is_never_written(tmp_path, cli, monkeypatch):
    """The planner's own check is not trusted: the independent certificate decides."""
    import dataclasses

    from fleetsync.mission import pipeline

    real = pipeline.certify_trajectories

    def rejecting(m, trajectories):
        cert = real(m, trajectories)
        return dataclasses.replace(cert, feasible=False, violations=("clearance: a-b 0.9 m",))

    monkeypatch.setattr(pipeline, "certify_trajectories", rejecting)
    r = cli("plan", SQUARE4, "-o", tmp_path / "run")
    assert r.exit_code == 3
    assert "fails its certificate" in r.stderr and "a-b 0.9 m" in r.stderr
    assert not (tmp_path / "run" / "plan.json").exists()


def test_metrics_report_the_speed_each_vehicle_arrives_with(run_dir):
    """The reference holds the goal after arrival: the speed it stops from is reported."""
    from fleetsync.planner import Plan

    out, _ = run_dir
    metrics = json.loads((out / "metrics.json").read_text())
    plan = Plan.from_dict(json.loads((out / "plan.json").read_text()))
    for tr, v in zip(plan.trajectories, metrics["arrival_speed_mps"], strict=True):
        end = np.linalg.norm(tr.evaluate(np.array([tr.duration]), derivative=1)[0])
        assert v == pytest.approx(end, rel=0.01)  # gamma_dot ~ 1 at arrival


def test_plan_stage_shows_the_planners_rounds():
    """Each lazy round reaches the spinner of the plan stage (long plans show progress)."""
    import io

    from rich.console import Console

    from fleetsync.mission import commands
    from fleetsync.mission.loader import load_mission
    from fleetsync.mission.pipeline import plan_mission

    shown: list[str] = []
    console = Console(file=io.StringIO(), force_terminal=True)
    with commands.Stages(console).stage("plan", "planning") as note:
        plan_mission(load_mission(SQUARE4), progress=lambda text: (shown.append(text), note(text)))
    assert shown and shown[0].startswith("round 1: ")
    assert "conditions on" in shown[0] and "iterations" in shown[0]


def test_without_a_terminal_every_stage_logs_its_status_and_steps(tmp_path, cli, monkeypatch):
    # rich draws no spinner into a log or a pipe: a batch job's log of a long plan showed
    # nothing for minutes. There each stage prints its status, then its steps as lines
    # (every step here: LOG_EVERY_S = 0), and its time
    from fleetsync.mission import commands

    monkeypatch.setattr(commands, "LOG_EVERY_S", 0.0)
    r = cli("run", SQUARE4, "-o", tmp_path / "run")
    lines = r.stdout.splitlines()
    assert "plan: planning and certifying trajectories (CasADi/IPOPT)" in lines
    assert any(line.startswith("  plan: round 1: ") for line in lines)
    assert any(line.startswith("simulate: ") for line in lines)
    assert any(line.startswith("  simulate: ") and line.endswith(" s") for line in lines)
    assert any(line.startswith("done simulate in ") for line in lines)
    # a stage's lines come before its "done" line, one step per line
    assert lines.index("plan: planning and certifying trajectories (CasADi/IPOPT)") < min(
        k for k, line in enumerate(lines) if line.startswith("done plan in ")
    )


def test_a_log_thins_a_flood_of_steps_but_keeps_a_step_that_stood(monkeypatch):
    """Without a terminal a stage prints a step at most every LOG_EVERY_S: a lazy round's
    result that came just after an iteration report was dropped, because the next round's
    first report replaced it. A step that stayed the latest for that long is printed now;
    the steps of a flood are still thinned."""
    import io

    from rich.console import Console

    from fleetsync.mission import commands

    clock = [0.0]
    monkeypatch.setattr(commands.time, "perf_counter", lambda: clock[0])
    out = io.StringIO()
    console = Console(file=out, force_terminal=False, width=200)
    with commands.Stages(console).stage("plan", "planning") as note:
        for t, text in [
            (2.5, "round 1: IPOPT iteration 5"),  # printed: 2 s since the status line
            (3.0, "round 1: done"),  # held back: 0.5 s after the last line
            (5.5, "round 2: IPOPT iteration 3"),  # the result stood 2.5 s: both are printed
            *[(6.0 + 0.01 * k, f"flood {k}") for k in range(100)],  # thinned away
            (8.0, "round 2: done"),  # 2.5 s after the last printed line
        ]:
            clock[0] = t
            note(text)
    steps = [line.strip() for line in out.getvalue().splitlines() if line.startswith("  plan: ")]
    assert steps == [
        "plan: round 1: IPOPT iteration 5",
        "plan: round 1: done",
        "plan: round 2: IPOPT iteration 3",
        "plan: round 2: done",
    ]
