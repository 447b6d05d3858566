"""The flight verdict (mission.verdict): each check trips on a constructed flight, passes on a
clean one, and `simulate` / `run` exit 3 on a flight that breaks a limit, after writing."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from fleetsync.geometry.obstacles import Sphere
from fleetsync.mission.verdict import FlightEnvelope, flight_verdict
from tests.conftest import ROOT

SQUARE4 = ROOT / "tests" / "data" / "square4.yaml"
N, K = 3, 201
T = np.linspace(0.0, 2.0, K)


def clean_flight():
    """Three level vehicles 10 m apart at z = 5, flying +x at 2 m/s: every check passes."""
    x = np.zeros((K, N, 3))
    x[:, :, 0] = 2.0 * T[:, None]
    x[:, :, 1] = 10.0 * np.arange(N)
    x[:, :, 2] = 5.0
    xdot = np.zeros((K, N, 3))
    xdot[:, :, 0] = 2.0
    return dict(
        t=T,
        x=x,
        R=np.broadcast_to(np.eye(3), (K, N, 3, 3)).copy(),
        xdot_des=xdot,
        xddot_des=np.zeros((K, N, 3)),
        gamma=np.broadcast_to(T[:, None], (K, N)).copy(),
        e_x_norm=np.full((K, N), 0.05),
        rotor_thrust_n=np.full((K, N, 4), 3.7),
    )


def envelope(**changes):
    base = dict(
        names=("a", "b", "c"),
        clearance_m=1.0,
        v_min_mps=0.0,
        v_max_mps=5.0,
        a_max_mps2=8.0,
        t_final_s=1.5,
        tilt_max_deg=66.0,
        rotor_thrust_min_n=0.0,
        rotor_thrust_max_n=9.2,
        obstacles=(Sphere(np.array([2.0, -5.0, 5.0]), 1.0),),
        obstacle_clearance_m=0.5,
        geofence=(np.array([-1.0, -1.0, 0.0]), np.array([5.0, 21.0, 10.0])),
    )
    return FlightEnvelope(**(base | changes))


def verdict(flight=None, **env):
    return flight_verdict(**(flight or clean_flight()), envelope=envelope(**env))


def test_a_clean_flight_passes_every_check_in_the_documented_shape():
    v = verdict()
    d = v.to_dict()
    assert d["ok"] is True and d["intervals"] == []
    keys = ["separation", "obstacle", "geofence", "altitude", "tilt", "thrust", "speed",
            "acceleration", "position_error"]  # fmt: skip
    assert [c["key"] for c in d["checks"]] == keys
    for c in d["checks"]:
        assert set(c) == {"key", "label", "ok", "worst", "limit", "unit", "vehicles", "t_s",
                          "message"}  # fmt: skip
        assert c["ok"] is True
    assert json.loads(json.dumps(d)) == d  # JSON-ready, no NaN
    sep = v.check("separation")
    assert sep.worst == pytest.approx(10.0) and sep.limit == 1.0
    assert v.check("obstacle").worst == pytest.approx(4.0)  # the sphere is 5 m from "a"


def test_separation_trips_with_the_pair_time_and_interval():
    f = clean_flight()
    close = (T >= 0.5) & (T <= 0.8)
    f["x"][close, 1, 1] = f["x"][close, 0, 1] + 0.6  # b comes within 0.6 m of a
    v = verdict(f)
    c = v.check("separation")
    assert not v.ok and not c.ok
    assert c.worst == pytest.approx(0.6) and set(c.vehicles) == {"a", "b"}
    assert 0.5 <= c.t_s <= 0.8 and "E = 1 m" in c.message
    (iv,) = [i for i in v.intervals if i.key == "separation"]
    assert (iv.t_start_s, iv.t_end_s) == (pytest.approx(0.5), pytest.approx(0.8))
    assert set(iv.vehicles) == {"a", "b"}
    assert [c.key for c in v.failed] == ["separation"]


def test_a_separation_just_below_e_is_printed_below_it():
    # a fuzzed flight came 0.29995 m close at E = 0.3 m and read "0.300 m ... < E = 0.3 m"
    f = clean_flight()
    f["x"][:, 1, 1] = f["x"][:, 0, 1] + 0.99996
    c = verdict(f).check("separation")
    assert not c.ok
    assert c.message.startswith("0.99996 m (a-b at t = 0.00 s) < E = 1 m")


@pytest.mark.parametrize(
    ("margin", "advised", "not_advised"),
    [
        (0.0, "plan with planner.clearance_margin: auto", "move the given paths"),
        ("auto", "give a margin in metres instead, larger than that", "plan with planner"),
        (None, "move the given paths farther apart", "clearance_margin"),
    ],
    ids=["margin", "auto", "given-paths"],
)
def test_a_separation_failure_advises_what_the_mission_can_still_change(
    margin, advised, not_advised
):
    # a mission planned with auto whose chain did not close was told to use auto (fuzz209)
    f = clean_flight()
    f["x"][:, 1, 1] = f["x"][:, 0, 1] + 0.9  # b flies 0.9 m from a throughout
    message = verdict(f, clearance_margin=margin).check("separation").message
    assert advised in message and not_advised not in message
    if margin == "auto":
        assert "0.1 m inside E" in message and "chain_reason" in message


def test_obstacle_trips_on_the_flown_distance_with_the_planners_clearance():
    f = clean_flight()
    f["x"][100, 0] = [2.0, -3.8, 5.0]  # 0.2 m from the sphere's surface
    v = verdict(f)
    c = v.check("obstacle")
    assert not c.ok and c.worst == pytest.approx(0.2) and c.limit == 0.5
    assert c.vehicles == ("a",) and c.t_s == pytest.approx(T[100])
    assert verdict(f, obstacle_clearance_m=0.1).check("obstacle").ok


def test_geofence_trips_on_an_excursion_but_not_on_a_pinned_axis():
    f = clean_flight()
    f["x"][150:, 2, 1] = 23.5  # c leaves the fence by 2.5 m in y
    c = verdict(f).check("geofence")
    assert not c.ok and c.worst == pytest.approx(2.5) and c.vehicles == ("c",)
    # min == max on z: "constant height", a deviation from it is the position error
    pinned = (np.array([-1.0, -1.0, 5.0]), np.array([5.0, 21.0, 5.0]))
    g = clean_flight()
    g["x"][:, :, 2] += 0.3
    assert verdict(g, geofence=pinned).check("geofence").ok


def test_altitude_trips_below_the_ground():
    f = clean_flight()
    f["x"][180, 1, 2] = -0.9
    c = verdict(f, geofence=None).check("altitude")
    assert not c.ok and c.worst == pytest.approx(-0.9) and c.vehicles == ("b",)
    assert c.limit == 0.0


def test_tilt_trips_past_the_limit():
    f = clean_flight()
    angle = np.radians(100.0)
    f["R"][60:70, 2] = [[1, 0, 0], [0, np.cos(angle), -np.sin(angle)],
                        [0, np.sin(angle), np.cos(angle)]]  # fmt: skip
    v = verdict(f)
    c = v.check("tilt")
    assert not c.ok and c.worst == pytest.approx(100.0) and c.vehicles == ("c",)
    (iv,) = [i for i in v.intervals if i.key == "tilt"]
    assert (iv.t_start_s, iv.t_end_s) == (pytest.approx(T[60]), pytest.approx(T[69]))


def test_thrust_trips_on_saturation_and_does_not_apply_without_rotors():
    f = clean_flight()
    f["rotor_thrust_n"][10, 0, 2] = 12.0
    c = verdict(f).check("thrust")
    assert not c.ok and c.worst == pytest.approx(12.0) and c.limit == 9.2
    f["rotor_thrust_n"][10, 0, 2] = -1.0  # below u_min = 0 saturates too
    low = verdict(f).check("thrust")
    assert not low.ok and low.worst == pytest.approx(-1.0) and low.limit == 0.0  # the low rotor
    assert low.t_s == pytest.approx(T[10]) and low.vehicles == ("a",)
    f["rotor_thrust_n"] = None
    c = verdict(f).check("thrust")
    assert c.ok and c.worst is None and "not applicable" in c.message


def test_speed_and_acceleration_trip_on_the_commanded_motion_including_the_arrival():
    f = clean_flight()
    f["xdot_des"][190, 1] = [6.0, 0.0, 0.0]  # after t* = 1.5 s: arrival counts
    f["xddot_des"][195, 2] = [0.0, 9.0, 0.0]
    v = verdict(f)
    assert v.check("speed").worst == pytest.approx(6.0) and not v.check("speed").ok
    acc = v.check("acceleration")
    assert not acc.ok and acc.worst == pytest.approx(9.0) and acc.t_s == pytest.approx(T[195])


def test_the_lower_speed_bound_holds_on_the_path_only():
    f = clean_flight()
    f["xdot_des"][T > 1.6] = 0.0  # at rest after arrival (t* = 1.5 s)
    assert verdict(f, v_min_mps=1.0).check("speed").ok
    f["xdot_des"][50] = 0.0  # at rest on the path
    assert not verdict(f, v_min_mps=1.0).check("speed").ok


def test_position_error_is_held_to_rho_when_given():
    f = clean_flight()
    f["e_x_norm"][30, 1] = 0.4
    assert verdict(f).check("position_error").ok  # no bound: reported only
    c = verdict(f, position_error_max_m=0.3).check("position_error")
    fleet = float(np.sqrt(np.sum(f["e_x_norm"][30] ** 2)))  # rho bounds the stacked error
    assert not c.ok and c.worst == pytest.approx(fleet) and c.vehicles == ("b",)
    # every vehicle within rho alone, but not the fleet together: still a failure
    g = clean_flight()
    g["e_x_norm"][30] = 0.25
    assert not verdict(g, position_error_max_m=0.3).check("position_error").ok
    assert (
        verdict(g, position_error_max_m=0.25 * np.sqrt(g["e_x_norm"].shape[1]) + 1e-9)
        .check("position_error")
        .ok
    )


def test_a_diverged_flight_fails():
    f = clean_flight()
    f["x"][120:, 0] = np.nan
    v = verdict(f)
    assert not v.check("separation").ok and not v.check("altitude").ok


def _violating(tmp_path):
    """square4 planned tight (margin 1e-6): its flight comes 0.98 m close, E = 1 m.

    Not margin 0: a plan at exactly E passes the planner's own final check or not by the
    rounding allowance of its branch and bound, which depends on the clearance grid.
    """
    doc = yaml.safe_load(SQUARE4.read_text())
    doc["planner"]["margin"] = 1e-6
    f = tmp_path / "tight.yaml"
    f.write_text(yaml.safe_dump(doc))
    return f


@pytest.mark.parametrize("command", ["simulate", "run"])
def test_a_flight_that_breaks_e_exits_3_after_writing_every_file(tmp_path, cli, command):
    out = tmp_path / "out"
    r = cli(command, _violating(tmp_path), "-o", out)
    assert r.exit_code == 3, r.stderr
    assert (
        "separation" in r.stderr
        and "E = 1 m" in r.stderr
        and "planner.clearance_margin" in r.stderr
    )
    names = ["mission.yaml", "plan.json", "sim.npz", "metrics.json"]
    if command == "run":
        names += ["certificate.json", "report.md"]
    for name in names:
        assert (out / name).is_file(), name
    assert (out / "figures" / "sim_separation.png").is_file()
    verdict_doc = json.loads((out / "metrics.json").read_text())["flight_verdict"]
    assert verdict_doc["ok"] is False
    assert [c["key"] for c in verdict_doc["checks"] if not c["ok"]] == ["separation"]
    assert any(i["key"] == "separation" for i in verdict_doc["intervals"])
    assert "FAIL" in r.stdout and "flight verdict" in r.stdout
    if command == "run":
        assert "Flight verdict" in (out / "report.md").read_text()


def test_a_failure_after_arrival_names_the_braking_not_the_following():
    """Past t_i* the reference is the stop after arrival: a vehicle that goes below the ground
    there is told to end at rest or leave room beyond its goal, not to track better."""
    f = clean_flight()
    f["x"][180:, 0, 2] = -0.5  # a, after t* = 1.5 s (T[180] = 1.8 s)
    c = verdict(f).check("altitude")
    assert not c.ok and "after the arrival (a at t* = 1.5 s)" in c.message
    assert "goal_velocity: [0, 0, 0]" in c.message
    f = clean_flight()
    f["x"][100:110, 0, 2] = -0.5  # before its arrival: the usual advice
    c = verdict(f).check("altitude")
    assert not c.ok and "after the arrival" not in c.message
