"""Monte Carlo campaigns: parsing --vary, and a Dask LocalCluster equal to a serial run."""

from __future__ import annotations

import pytest

from mission.errors import BadInput
from mission.loader import load_mission
from mission.sweep import parse_variation, run_sweep, sweep_payloads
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
        update={"network": doc.network.model_copy(update={"type": "lossy", "update_period_s": 0.1})}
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
