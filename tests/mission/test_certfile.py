"""certificate.json and metrics.json, typed: what is written reads back the same."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

from fleetsync.mission.certfile import (
    CertificateRow,
    ChainRecord,
    ChainRound,
    LossyCoverage,
    MissionCertificate,
    RowSeparation,
    guaranteeing_rows,
)
from fleetsync.mission.metricsfile import FlightMetrics
from tests.conftest import ROOT


def _json(doc: object) -> object:
    """As the run folder writes it: NaN and infinities become null."""
    from fleetsync.mission.runfolder import _finite

    return json.loads(json.dumps(_finite(doc), allow_nan=False))


def _certificate() -> MissionCertificate:
    valid = CertificateRow(
        "SDP full", True, 1.7, 4.0, 0.4, "", "this schedule only", True,
        admissible_error=0.2, meets_21=True, binding="speed (6)",
        separation=RowSeparation(1.2, 0.9, 0.2, 0.1), admissible_gamma_offset_s=0.07,
        admissible_position_offset_m=0.1,
    )  # fmt: skip
    failing = CertificateRow(
        "SDP (28)", True, 0.5, 26.0, 3.0, "", "this schedule only", True,
        admissible_error=math.inf, meets_21=False, binding="acceleration (7)",
        restore=("(21) fails: ...", "gains: ..."), admissible_gamma_offset_s=None,
    )  # fmt: skip
    invalid = CertificateRow(
        "paper", False, None, None, None, "(31) has no solution", "any network", True,
        valid_if=("b >= 13.5 (a, mu, T kept)",), valid_if_note="no QoS mu <= 1 makes it valid",
    )  # fmt: skip
    return MissionCertificate(
        mission="m", a=1.5, b=3.6, delta=3.0, n_vehicles=8, network="lossy", qos_window_s=1.0,
        qos_mu=0.3, qos_mu_t_s=0.0, qos_mu_hat_max=None, qos_final_network_held_s=0.0,
        schedule_intervals=11, schedule_horizon_s=8.8, schedule_sample_dt_s=0.02,
        schedule_closure="terminal", covers="this schedule only", x_tc0_norm=3.0,
        gamma_offset_s=1.5, gamma_offset_position_m=7.5, rho=0.1, rho_source="--rho",
        g_alpha=0.5, laplacian_norm_max=8.0, planned_separation_m=1.5,
        record={"paper_valid": False, "full_valid": True, "full_envelope": "a; b",
                "full_floquet_rate_per_s": 1.8},
        rows=(invalid, failing, valid), certified=False,
        not_certified_because=("the guaranteed separation is below E",),
        lossy=LossyCoverage(20, 18, 15, 0.55, 1.2, "a loss realisation ...", 1.25),
        tuned_record={"tuned_a": 2.0, "tuned_b": 14.0, "tuned_delta_m_per_s": 3.0,
                      "tuned_objective": "separation", "tuned_value": 1.1,
                      "tuned_full_valid": True, "tuned_evaluated": 40, "tuned_at_edge": "",
                      "tuned_own_value": None},
        chain=ChainRecord(1.0, "auto", 0.5, 1.5, 1.2, True, None,
                          (ChainRound(0.0, 1.0, 0.3, 0.7), ChainRound(0.5, 1.5, 0.3, 1.2))),
    )  # fmt: skip


def test_a_certificate_reads_back_as_written():
    cert = _certificate()
    doc = _json(cert.to_document())
    back = MissionCertificate.from_document(doc)
    assert _json(back.to_document()) == doc
    assert list(doc) == list(_json(back.to_document()))  # the keys keep their order
    assert back.rows[1].admissible_error is None  # an infinite bound is written null
    assert back.rows == tuple(
        r if r.admissible_error != math.inf else replace(r, admissible_error=None)
        for r in cert.rows
    )
    assert back.chain == cert.chain and back.lossy == cert.lossy
    assert back.tuned is not None and back.tuned.b == 14.0 and back.tuned.own_value is None
    assert back.full_valid and back.full_envelope == "a; b" and back.flown is None


def test_only_valid_covering_rows_that_meet_21_guarantee_a_separation():
    cert = _certificate()
    assert [r.source for r in guaranteeing_rows(cert.rows)] == ["SDP full"]
    assert cert.guaranteed_separation_m == 1.2  # the chain's last round
    assert replace(cert, chain=None).guaranteed_separation_m == 1.2
    # a loss realisation drawn that keeps less: the flight is promised no more than it
    assert cert.lossy is not None
    worse = replace(cert.lossy, min_guaranteed_m=0.9)
    assert replace(cert, chain=None, lossy=worse).guaranteed_separation_m == 0.9


def test_a_truncated_certificate_is_refused():
    doc = _json(_certificate().to_document())
    assert isinstance(doc, dict)
    del doc["qos_mu"]
    with pytest.raises(KeyError):
        MissionCertificate.from_document(doc)


def test_a_real_certificate_reads_back_as_written():
    from fleetsync.mission.certify import certify_plan_outcome
    from fleetsync.mission.loader import load_mission
    from fleetsync.mission.pipeline import plan_mission

    m = load_mission(ROOT / "examples" / "orbit2.yaml")  # given paths: no planner
    out = certify_plan_outcome(m, plan_mission(m), 0.05, "--rho")
    doc = _json(out.certificate.to_document())
    assert _json(MissionCertificate.from_document(doc).to_document()) == doc
    assert doc == _json(out.document) and doc["table"] == _json(out.table)


def test_metrics_without_a_pair_show_none():
    doc = {
        "coordinated": True, "already_coordinated": False, "coordination_time_s": 2,
        "clearance_m": 1.0, "separation_ok": True, "gamma_dot_min": 0.9, "gamma_dot_max": 1.1,
        "speed_limit_ok": True, "accel_limit_ok": True, "min_separation_pair": None,
        "flight_verdict": {"ok": False, "checks": [{"key": "separation", "ok": False}],
                           "intervals": [{"key": "separation", "t_start_s": 1, "t_end_s": 2}]},
    }  # fmt: skip
    metrics = FlightMetrics.from_document(doc)
    assert metrics.min_separation_pair is None and metrics.coordination_time_s == 2.0
    assert metrics.verdict is not None and metrics.verdict.failed == ["separation"]
    assert not metrics.ok and metrics.verdict.intervals[0].t_end_s == 2.0
