"""The reachable-set row on swap8-certified: tighter than today's rows, and never exceeded in flight.

Flights of the mission's own disturbance model (three seeds) are flown along its plan; rho is
the largest fleet position error of those flights, so the certificate's precondition
||e_x(t)|| <= rho holds for each of them, and every bound the row certifies must hold on every
flight: the pair timing gaps, the gamma_dot range, |gamma_ddot| and the separation.
"""

from __future__ import annotations

import numpy as np
import pytest

from fleetsync.mission.certify import certify_plan_outcome
from fleetsync.mission.loader import load_mission
from fleetsync.mission.pipeline import plan_mission
from fleetsync.mission.simulate import simulate_mission
from tests.conftest import EXAMPLES

SEEDS = (7, 8, 9)


@pytest.fixture(scope="module")
def campaign():
    m = load_mission(EXAMPLES / "swap8-certified.yaml")
    plan = plan_mission(m)
    logs = [
        simulate_mission(m.model_copy(update={"seed": s}), list(plan.plan.trajectories)).log
        for s in SEEDS
    ]
    rho = max(float(np.sqrt((log.e_x_norm**2).sum(axis=1)).max()) for log in logs)
    cert = certify_plan_outcome(m, plan, rho, "--rho").certificate
    return m, plan, logs, rho, cert


def _row(cert, name):
    return next(r for r in cert.rows if r.source == name)


def test_reachable_row_certifies_with_a_guarantee_closer_to_the_flight(campaign, capsys):
    m, plan, logs, rho, cert = campaign
    reach, full = _row(cert, "reachable set"), _row(cert, "SDP full")
    flown = min(
        float(np.linalg.norm(log.x[:, i] - log.x[:, j], axis=-1).min())
        for log in logs
        for i in range(len(m.vehicles))
        for j in range(i)
    )
    with capsys.disabled():
        print(
            f"\nswap8-certified, rho = {rho:.4g} m, E_plan = {plan.planned_separation_m:.4g} m: "
            f"guaranteed {full.guaranteed_separation_m:.4g} m (SDP full), "
            f"{reach.guaranteed_separation_m:.4g} m (reachable set); flown {flown:.4g} m"
        )
    assert reach.valid and reach.covers_flown and reach.meets_21 is True
    assert cert.record["guarantee_source"] == "reachable set"
    assert reach.guaranteed_separation_m > full.guaranteed_separation_m
    # the timing loss is what the bound shrinks: at least 4 times less than the chain's
    assert reach.separation.timing_loss_m * 4.0 < full.separation.timing_loss_m
    assert reach.guaranteed_separation_m <= flown


def test_no_flight_exceeds_a_certified_bound(campaign):
    m, _, logs, _, cert = campaign
    rec = cert.record
    assert rec["reach_valid"]
    n = len(m.vehicles)
    guaranteed = _row(cert, "reachable set").guaranteed_separation_m
    for log in logs:
        e = log.gamma - log.offsets
        gap = np.abs(e[:, :, None] - e[:, None, :]).max()
        assert gap <= rec["reach_max_gap_s"]
        assert log.gamma_dot.max() <= rec["reach_gamma_dot_max"]
        assert log.gamma_dot.min() >= rec["reach_gamma_dot_min"]
        assert np.abs(log.gamma_ddot).max() <= rec["reach_gamma_ddot_max_per_s"]
        sep = min(
            float(np.linalg.norm(log.x[:, i] - log.x[:, j], axis=-1).min())
            for i in range(n)
            for j in range(i)
        )
        assert sep >= guaranteed
