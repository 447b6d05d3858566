"""Monte Carlo campaigns: parsing --vary, and a Dask LocalCluster equal to a serial run."""

from __future__ import annotations

import pytest

from fleetsync.mission.errors import BadInput
from fleetsync.mission.loader import load_mission
from fleetsync.mission.sweep import parse_variation, run_sweep, sweep_payloads
from tests.conftest import ROOT

SQUARE4 = ROOT / "tests" / "data" / "square4.yaml"


def test_parse_variation():
    assert parse_variation("following.disturbances.seed").kind == "seed"
    v = parse_variation("network.loss_probability=0:0.5")
    assert v.kind == "range" and [v.value(None, k, 6) for k in (0, 5)] == [0.0, 0.5]
    assert parse_variation("coordination.a=1,2").value(None, 3, 4) == 2.0
    for bad in ("coordination.a", "x=1:nan", "=3", "network.range_m=a:b"):
        with pytest.raises(BadInput):
            parse_variation(bad)


def test_invalid_varied_value_is_reported_once():
    m = load_mission(SQUARE4)
    with pytest.raises(BadInput, match=r"network\.loss_probability"):
        sweep_payloads(m, [parse_variation("network.loss_probability=0:3")], 4)


def test_dask_local_cluster_equals_serial():
    doc = load_mission(SQUARE4)
    m = doc.model_copy(
        update={"network": doc.network.as_type("lossy").model_copy(update={"update_period_s": 0.1})}
    )
    variations = [
        parse_variation("network.seed"),
        parse_variation("network.loss_probability=0:0.5"),
        parse_variation("initial_gamma_spread=0:2"),
    ]
    serial = run_sweep(m, variations, 4, serial=True)
    parallel = run_sweep(m, variations, 4, workers=2)
    assert serial.rows == parallel.rows
    assert [r["run"] for r in parallel.rows] == [0, 1, 2, 3]
    assert serial.rows[0]["network.loss_probability"] == 0.0
    assert serial.rows[-1]["network.loss_probability"] == 0.5
    assert 0.0 <= serial.summary["fraction_kept_clearance"] <= 1.0
    assert serial.summary["runs"] == 4


def _lossy_disturbed(tmp_path):
    """square4 on a lossy network with SE(3) following and random disturbances."""
    import yaml

    doc = yaml.safe_load(SQUARE4.read_text())
    doc["network"] = {"type": "lossy", "loss_probability": 0.3, "update_period_s": 0.1}
    doc["following"] = {
        "type": "se3",
        "disturbances": {"thrust": {"kind": "random", "bound": 0.5}, "seed": 7},
    }
    doc["simulation"] = {"step_s": 0.002, "duration_s": 6.0}
    path = tmp_path / "lossy4.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_runs_draw_their_own_seeds_from_the_master_seed(tmp_path):
    m = load_mission(_lossy_disturbed(tmp_path))
    payloads = sweep_payloads(m, [], 3)
    seeds = [
        (p["doc"]["following"]["disturbances"]["seed"], p["doc"]["network"]["seed"])
        for p in payloads
    ]
    assert len(set(seeds)) == 3  # three different draws: a Monte Carlo campaign
    assert all(p["varied"]["network.seed"] == p["doc"]["network"]["seed"] for p in payloads)
    # reproducible: the same mission and master seed give the same seeds
    assert seeds == [
        (p["doc"]["following"]["disturbances"]["seed"], p["doc"]["network"]["seed"])
        for p in sweep_payloads(m, [], 3)
    ]
    other = m.model_copy(update={"seed": m.seed + 1})
    assert sweep_payloads(other, [], 1)[0]["doc"]["network"]["seed"] != seeds[0][1]
    # an explicit --vary of a seed wins, and --fixed-seeds keeps the mission's own
    varied = sweep_payloads(m, [parse_variation("network.seed")], 2)
    assert [p["doc"]["network"]["seed"] for p in varied] == [0, 1]
    fixed = sweep_payloads(m, [], 2, fixed_seeds=True)
    assert {p["doc"]["following"]["disturbances"]["seed"] for p in fixed} == {7}
    assert all("network.seed" not in p["varied"] for p in fixed)


def test_deterministic_missions_draw_no_seeds():
    payloads = sweep_payloads(load_mission(SQUARE4), [], 2)
    assert all(p["varied"] == {} for p in payloads)


def test_campaign_on_a_real_dask_cluster_equals_a_local_run(cli, tmp_path):
    """A `dask scheduler` and two `dask worker` processes, as a user starts them on a cluster."""
    import csv
    import json
    import shutil
    import subprocess
    import time

    dask = shutil.which("dask")
    assert dask, "the dask command-line tools come with dask[distributed]"
    mission = _lossy_disturbed(tmp_path)
    info = tmp_path / "scheduler.json"
    common = {"cwd": ROOT, "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [
        subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(info)],
            **common,
        )
    ]  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert info.exists(), "the scheduler did not start"
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [dask, "worker", "--scheduler-file", str(info), "--nthreads", "1",
                     "--no-dashboard", "--no-nanny"],
                    **common,
                )
            )  # fmt: skip
        address = json.loads(info.read_text())["address"]
        r = cli("sweep", mission, "--runs", "4", "--scheduler", address, "-o", tmp_path / "c")
        assert r.exit_code in (0, 3), r.stderr
        with open(tmp_path / "c" / "runs.csv") as f:
            rows = list(csv.DictReader(f))
        from dask.distributed import Client

        with Client(address, timeout="20s") as client:
            ran = client.run_on_scheduler(lambda dask_scheduler: list(dask_scheduler.task_prefixes))
            workers = client.scheduler_info()["workers"]
        assert "simulate_run" in ran  # the runs went through this scheduler
        assert len(workers) == 2
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
    local = run_sweep(load_mission(mission), [], 4, serial=True)
    assert [int(row["run"]) for row in rows] == [0, 1, 2, 3]
    assert len({row["network.seed"] for row in rows}) == 4
    for row, ref in zip(rows, local.rows, strict=True):
        assert row == {key: "" if value is None else str(value) for key, value in ref.items()}
    # every run is judged by the whole flight verdict, and one that fails fails the campaign
    failing = [ref for ref in local.rows if not ref["verdict_ok"]]
    assert all(
        {"thrust_ok", "thrust_worst", "separation_ok", "tilt_worst"} <= set(row) for row in rows
    )
    assert r.exit_code == (3 if failing else 0), r.stderr
    for ref in failing:
        assert f"run {ref['run']} (" in r.stderr
        assert all(
            key[: -len("_ok")] in r.stderr
            for key, ok in ref.items()
            if key.endswith("_ok") and key != "verdict_ok" and ok is False
        )
    assert local.summary["fraction_verdict_ok"] == 1 - len(failing) / 4


@pytest.mark.parametrize("margin", [0.4, "auto"])
def test_a_campaign_flies_the_plan_that_run_certifies(cli, tmp_path, margin):
    """With planner.clearance_margin the plan `run` flies is planned at E + margin (auto: out
    of the safety chain); a campaign must fly that plan, not one at E."""
    import json

    import yaml

    from fleetsync.planner import Plan

    doc = yaml.safe_load(SQUARE4.read_text())
    # 40 ms: more timing loss than the plan at E (5 % above it) leaves, so auto replans
    doc["coordination"]["initial_gamma"] = {"a": 0.04}
    doc["planner"]["clearance_margin"] = margin
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(doc))
    r = cli("plan", path, "-o", tmp_path / "run")
    assert r.exit_code == 0, r.stderr
    planned = Plan.from_dict(json.loads((tmp_path / "run" / "plan.json").read_text()))
    m = load_mission(path)
    from fleetsync.mission.sweep import mission_trajectories

    flown = mission_trajectories(m)
    for a, b in zip(planned.trajectories, flown, strict=True):
        assert a.duration == pytest.approx(b.duration)
        assert abs(a.evaluate(0.5 * a.duration) - b.evaluate(0.5 * a.duration)).max() < 1e-6
    result = run_sweep(m, [], 1, serial=True)
    assert result.rows[0]["min_separation_m"] > m.clearance + 0.1  # not the plan at E


def test_a_campaign_flies_the_same_rows_serially_on_threads_and_on_dask(monkeypatch, tmp_path):
    """fly_campaign flies its flights in turn (one CPU), on threads of this process (the
    compiled loop releases the GIL) or, when they would take long here, on a local Dask
    cluster; every run is a pure function of (mission, k), so the rows do not depend on it."""
    import fleetsync.mission.sweep as sweep

    m = load_mission(_lossy_disturbed(tmp_path))
    paths = sweep.mission_trajectories(m)
    cpus = "fleetsync.mission.figureproc.usable_cpus"
    monkeypatch.setattr(cpus, lambda: 1)
    serial = sweep.fly_campaign(m, paths, 4)
    monkeypatch.setattr(cpus, lambda: 2)
    threads = []
    real = sweep._run_on_threads
    monkeypatch.setattr(sweep, "_run_on_threads", lambda *a: threads.append(1) or real(*a))
    on_threads = sweep.fly_campaign(m, paths, 4)
    monkeypatch.setattr(sweep, "DASK_WORTH_S", 0.0)
    on_dask = sweep.fly_campaign(m, paths, 4)
    assert threads == [1]  # the second campaign ran on threads, the third did not
    assert [r["run"] for r in serial] == [0, 1, 2, 3]
    assert on_threads == serial and on_dask == serial
    assert len({r["rho_m"] for r in serial}) == 4  # four independent draws
