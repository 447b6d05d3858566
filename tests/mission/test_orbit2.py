"""orbit2 (Fig. 10): the phase on the orbit follows the desired offsets after every switch."""

from __future__ import annotations

import numpy as np
import pytest

from fleetsync.mission.certify import certify_mission
from fleetsync.mission.loader import load_mission
from fleetsync.mission.pipeline import given_trajectories
from fleetsync.mission.simulate import simulate_mission
from tests.conftest import EXAMPLES

PERIOD_S = 2 * np.pi * 2.0 / 1.0  # one revolution of the 2 m circle at 1 m/s


@pytest.fixture(scope="module")
def orbit2():
    m = load_mission(EXAMPLES / "orbit2.yaml")
    return m, given_trajectories(m)


@pytest.fixture(scope="module")
def orbit2_run(orbit2):
    m, trajectories = orbit2
    return simulate_mission(m, trajectories)


def _phase_deg(log, k):
    x = log.x[k]
    ang = np.arctan2(x[:, 1], x[:, 0])
    return np.degrees((ang[1] - ang[0]) % (2 * np.pi))


def test_given_circles_are_the_paths(orbit2):
    _, trajectories = orbit2
    pts = np.stack([tr.evaluate(np.linspace(0, 50, 200)) for tr in trajectories])
    assert np.allclose(np.linalg.norm(pts[..., :2], axis=-1), 2.0, atol=1e-6)
    assert np.allclose(trajectories[1].evaluate(0.0), [-2, 0, 1], atol=1e-9)


def test_phase_error_converges_after_each_switch(orbit2_run):
    log = orbit2_run.log
    # desired phase separation: 180 deg shifted by the offset d_2 (s of path time)
    desired = 180.0 + log.offsets[:, 1] / PERIOD_S * 360.0
    switches = [40.0, 54.0, 90.0]
    for t_switch, target in zip(switches, [90.0, 180.0, 270.0], strict=True):
        just_after = np.searchsorted(log.t, t_switch + 0.5)
        settled = np.searchsorted(log.t, t_switch + 8.0)
        assert abs(_phase_deg(log, just_after) - target) > 10.0  # a real step to follow
        assert abs(_phase_deg(log, settled) - target) < 2.0
        assert abs(desired[settled] - target) < 0.01  # the YAML rounds pi to 3.1416
    m = orbit2_run.metrics
    assert m["separation_ok"]
    # the fleet starts coordinated: each switch is what it settles from (Fig. 10b)
    assert m["offset_switch_times_s"] == pytest.approx(switches, abs=0.01)
    assert all(s is not None and 1.0 < s < 8.0 for s in m["settling_times_s"])
    assert m["coordinated"] and m["coordination_time_s"] == pytest.approx(
        90.0 + m["settling_times_s"][-1], abs=0.01
    )
    # catching up a quarter revolution stays within the vehicles' speed and acceleration
    # limits, and the fleet is back at the nominal pace at the end
    assert m["speed_limit_ok"] and m["accel_limit_ok"]
    assert np.allclose(log.gamma_dot[-1], 1.0, atol=1e-3)


def test_certificates_for_orbit2(orbit2):
    m, trajectories = orbit2
    ideal = m.model_copy(update={"following": m.following.model_copy(update={"type": "ideal"})})
    out = certify_mission(ideal, trajectories, planned_separation_m=3.9)
    rows = {r["source"]: r for r in out.table}
    assert out.document["qos_mu"] == pytest.approx(1.0)
    # the paper's chain is vacuous for the flight test's gains a = 3, b = 5 with n = 2
    assert not rows["paper"]["valid"]
    assert "b must exceed" in rows["paper"]["reason"]
    full = rows["SDP full"]
    assert full["valid"]
    # two vehicles, all-to-all: the error dynamics are s^2 + b s + 2a, whose slowest
    # decay rate is b/2 = 2.5 (complex pair); a certificate can never claim more
    assert 0 < full["lambda"] <= 2.5 + 1e-9
    assert full["meets_21"] is True  # orbit2 starts coordinated: x_TC(0) = 0, rho = 0
    # the offsets move the phase to 90 and 270 deg, 2.83 m apart on the circle: the 3.9 m of
    # the paths at 180 deg, which Remark 6 bounds, is not the geometry flown
    from fleetsync.mission.certify import OFFSETS_REASON

    assert full["guaranteed_separation_m"] is None
    assert out.document["not_certified_because"] == [OFFSETS_REASON]
