"""Bad mission input: one clear message naming the field, exit code 2, no traceback."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from fleetsync.mission.errors import BadInput
from fleetsync.mission.loader import load_mission, mission_from_dict
from tests.conftest import EXAMPLES


def base() -> dict:
    return yaml.safe_load((EXAMPLES / "swap8.yaml").read_text())


def message(data: dict) -> str:
    with pytest.raises(BadInput) as info:
        mission_from_dict(data, "m.yaml")
    return str(info.value)


def test_examples_load():
    swap8 = load_mission(EXAMPLES / "swap8.yaml")
    assert len(swap8.vehicles) == 8
    assert swap8.coordination.initial_gamma == {"uav1": 2.0, "uav4": 3.0, "uav6": 1.0, "uav8": 1.5}
    # vehicle_defaults reach every vehicle
    assert all(v.planning_limits.v_max == 10.0 and v.limits.v_max == 14.0 for v in swap8.vehicles)
    orbit = load_mission(EXAMPLES / "orbit2.yaml")
    assert set(orbit.paths) == {"uav1", "uav2"}
    assert [s.t for s in orbit.coordination.offsets] == [0, 40, 54, 90]


def test_vehicle_overrides_defaults():
    d = base()
    d["vehicles"][2]["limits"] = {"v_max": 20.0}
    m = mission_from_dict(d)
    assert m.vehicles[2].limits.v_max == 20.0
    assert m.vehicles[2].limits.a_max == 12.0  # the rest still from the defaults
    assert m.vehicles[1].limits.v_max == 14.0


def test_missing_file(cli, tmp_path: Path):
    r = cli("validate", tmp_path / "absent.yaml")
    assert r.exit_code == 2
    assert "absent.yaml: no such file" in r.stderr
    assert "Traceback" not in r.stderr + r.stdout


def test_yaml_syntax_error_has_line_and_column(cli, tmp_path: Path):
    f = tmp_path / "bad.yaml"
    f.write_text("name: x\nvehicles:\n  - {name: a, start: [0, 0, 0]\n  - b\n")
    r = cli("validate", f)
    assert r.exit_code == 2
    assert "YAML syntax error at line 4, column" in r.stderr
    assert "Traceback" not in r.stderr


def test_unknown_key_suggests_nearest():
    d = base()
    d["vehicles"][3]["limits"] = {"v_mx": 12.0}
    msg = message(d)
    assert "vehicles[3].limits.v_mx: unknown key 'v_mx'; did you mean 'v_max'?" in msg
    d = base()
    d["clearence"] = 2.0
    assert "clearence: unknown key 'clearence'; did you mean 'clearance'?" in message(d)


def test_unknown_key_of_a_union_member_lists_that_members_keys():
    d = base()
    d["obstacles"] = [
        {"type": "box", "min": [0, 0, 9], "max": [1, 1, 11]},
        {"type": "cylinder", "center": [5, 5, 0], "radius": 1.0, "hieght": 12.0},
    ]
    msg = message(d)
    assert "obstacles[0].box.min: unknown key 'min'; valid keys are type, center, size" in msg
    assert "obstacles[1].cylinder.hieght: unknown key 'hieght'; did you mean 'height'?" in msg


def test_a_typo_in_vehicle_defaults_is_reported_once_where_it_is_written():
    d = base()
    d["vehicle_defaults"]["model"]["masss_kg"] = 1.5
    d["vehicle_defaults"]["limits"]["v_mx"] = 12.0
    d["vehicles"][2]["limits"] = {"a_mx": 9.0}  # the vehicle's own typo stays its own
    msg = message(d)
    lines = msg.splitlines()[1:]
    assert (
        "  vehicle_defaults.model.masss_kg: unknown key 'masss_kg'; did you mean 'mass_kg'?"
        in lines
    )
    assert "  vehicle_defaults.limits.v_mx: unknown key 'v_mx'; did you mean 'v_max'?" in lines
    assert "  vehicles[2].limits.a_mx: unknown key 'a_mx'; did you mean 'a_max'?" in lines
    assert len(lines) == 3


def test_wrong_type_names_the_field():
    d = base()
    d["vehicles"][3]["limits"] = {"v_max": "fast"}
    msg = message(d)
    assert msg.startswith("m.yaml: vehicles[3].limits.v_max:")
    assert "'fast'" in msg
    d = base()
    d["vehicles"][0]["start"] = [0, 0]
    assert "vehicles[0].start" in message(d)


def test_duplicate_names():
    d = base()
    d["vehicles"][5]["name"] = "uav2"
    msg = message(d)
    assert "vehicles[5].name: duplicate vehicle name 'uav2' (also vehicles[1])" in msg


def test_fewer_than_two_vehicles():
    d = base()
    d["vehicles"] = d["vehicles"][:1]
    d["coordination"]["initial_gamma"] = {"uav1": 2.0}
    d["following"]["initial_offsets"] = {}
    assert "vehicles: a cooperative mission needs at least 2 vehicles, got 1" in message(d)


@pytest.mark.parametrize(
    ("field", "value", "path"),
    [
        ("limits", {"v_max": 9.0}, "vehicles[3].limits.v_max"),  # v_max <= v_d,max breaks (1a)
        ("limits", {"a_max": 5.0}, "vehicles[3].limits.a_max"),  # a_d,max = a_max breaks (1b)
        ("limits", {"v_min": 0.6}, "vehicles[3].planning_limits.v_min"),  # v_min >= v_d,min
        ("planning_limits", {"v_min": 11.0}, "vehicles[3].planning_limits.v_max"),
    ],
)
def test_limits_break_1a_1b(field, value, path):
    d = base()
    d["vehicles"][3][field] = value
    msg = message(d)
    assert f"m.yaml: {path}:" in msg
    assert "(1a)" in msg or "(1b)" in msg


@pytest.mark.parametrize("value", [0.0, -1.0])
def test_clearance_must_be_positive(value):
    d = base()
    d["clearance"] = value
    assert f"clearance: Input should be greater than 0 (got {value})" in message(d)


def test_starts_and_goals_closer_than_clearance():
    d = base()
    d["vehicles"][1]["start"] = [-19.5, -20, 10]
    msg = message(d)
    assert "vehicles[1].start: uav2 and uav1 start 0.5 m apart, closer than the clearance" in msg
    d = base()
    d["vehicles"][1]["goal"] = [19.8, 20, 10]
    assert "vehicles[1].goal" in message(d)


def test_point_outside_geofence():
    d = base()
    d["vehicles"][4]["goal"] = [-30, -20, 10]
    assert "vehicles[4].goal: uav5 goal [-30.0, -20.0, 10.0] is outside the geofence" in message(d)


def test_geofence_must_be_ordered():
    d = base()
    d["geofence"] = {"min": [0, 0, 0], "max": [10, -1, 10]}
    assert "geofence.max[1]: must not be below min[1]" in message(d)


def test_geofence_axis_with_min_equal_max_pins_the_height():
    d = base()
    d["geofence"] = {"min": [-25, -25, 10], "max": [25, 25, 10]}
    assert mission_from_dict(d, "m.yaml").geofence.max[2] == 10  # a planar mission
    d["vehicles"][2]["start"] = [20, -20, 10.5]
    assert "vehicles[2].start: uav3 start [20.0, -20.0, 10.5] is outside the geofence" in message(d)


def test_unknown_vehicle_in_schedule_and_gamma():
    d = base()
    d["network"] = {
        "type": "schedule",
        "schedule": [{"t_start": 0, "t_end": 5, "edges": [["uav1", "uav9"]]}],
    }
    assert "network.schedule[0].edges[0][1]: unknown vehicle 'uav9'" in message(d)
    d = base()
    d["coordination"]["initial_gamma"] = {"uav0": 1.0}
    assert "coordination.initial_gamma.uav0: unknown vehicle 'uav0'" in message(d)


def test_negative_gain():
    d = base()
    d["coordination"]["b"] = -3.6
    assert "coordination.b: Input should be greater than 0" in message(d)


@pytest.mark.parametrize("text", ["", "# only a comment\n", "[1, 2, 3]\n", "just a string\n"])
def test_empty_or_non_mapping(cli, tmp_path: Path, text: str):
    f = tmp_path / "m.yaml"
    f.write_text(text)
    r = cli("validate", f)
    assert r.exit_code == 2
    assert "m.yaml:" in r.stderr
    assert "Traceback" not in r.stderr


def test_nan_and_inf_rejected():
    d = base()
    d["clearance"] = float("nan")
    assert "clearance" in message(d)
    d = base()
    d["vehicles"][0]["goal"] = [float("inf"), 0, 10]
    assert "vehicles[0].goal[0]" in message(d)


def test_alias_bomb_is_refused(tmp_path: Path):
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for k in range(1, 9):
        lines.append(f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 10) + "]")
    lines.append("vehicles: *a8")
    f = tmp_path / "bomb.yaml"
    f.write_text("\n".join(lines))
    with pytest.raises(BadInput, match="expands to more than"):
        load_mission(f)


def test_binary_file(tmp_path: Path):
    f = tmp_path / "bin.yaml"
    f.write_bytes(bytes(range(256)))
    with pytest.raises(BadInput, match=r"bin\.yaml"):
        load_mission(f)


def test_duplicate_yaml_key(tmp_path: Path):
    f = tmp_path / "dup.yaml"
    f.write_text("clearance: 1\nclearance: 2\nvehicles: []\n")
    with pytest.raises(BadInput, match="duplicate key 'clearance'"):
        load_mission(f)


def test_validate_prints_summary(cli):
    r = cli("validate", EXAMPLES / "swap8.yaml")
    assert r.exit_code == 0, r.stderr
    assert "8 vehicles" in r.stdout
    assert "range-limited, R = 20 m" in r.stdout
    assert "mission is valid" in r.stdout


def test_model_is_frozen_and_copyable():
    m = load_mission(EXAMPLES / "swap8.yaml")
    m2 = copy.deepcopy(m)
    assert m2 == m


# --------------------------------------------------------------------------- hovering


def _hover_mission(**vehicle_changes) -> dict:
    """Three vehicles hover to hover across a room (start and goal at rest)."""
    rest = [0.0, 0.0, 0.0]
    vehicle = {"start_velocity": rest, "goal_velocity": rest, **vehicle_changes}
    return {
        "name": "hover",
        "vehicle_defaults": {
            "limits": {"v_min": 0.0},
            "planning_limits": {"v_min": 0.0, "v_max": 2.0, "a_max": 3.0},
            "model": {"type": "ideal"},
        },
        "vehicles": [
            {"name": "a", "start": [-4, 0, 1], "goal": [4, 0, 1], **vehicle},
            {"name": "b", "start": [4, 0, 1], "goal": [-4, 0, 1], **vehicle},
            {"name": "c", "start": [0, -4, 1], "goal": [0, 0, 1], **vehicle},
        ],
        "clearance": 0.5,
        "planner": {"final_time": {"type": "fixed", "value": 9.0}},
    }


def test_a_vehicle_may_hover_when_both_lower_speed_bounds_are_zero():
    m = mission_from_dict(_hover_mission())
    assert all(v.may_hover for v in m.vehicles)
    d = _hover_mission()
    d["vehicle_defaults"]["limits"]["v_min"] = 0.1  # v_d,min = 0 below a physical v_min > 0
    msg = message(d)
    assert "vehicles[0].planning_limits.v_min" in msg and "both be 0" in msg


def test_rest_at_an_end_needs_a_zero_lower_speed_bound_and_says_which_fields(cli, tmp_path):
    d = _hover_mission()
    d["vehicle_defaults"]["planning_limits"]["v_min"] = 0.5
    msg = message(d)
    assert "vehicles[*].start_velocity: every vehicle is at rest" in msg  # all three, one line
    assert "set both limits.v_min and planning_limits.v_min to 0" in msg
    f = tmp_path / "m.yaml"
    f.write_text(yaml.safe_dump(d))
    r = cli("validate", f)
    assert r.exit_code == 2 and "start_velocity" in r.stderr and "Traceback" not in r.stderr


def test_hover_to_hover_mission_plans_and_certifies():
    from fleetsync.mission.pipeline import plan_mission

    outcome = plan_mission(mission_from_dict(_hover_mission()))
    assert outcome.certificate.feasible
    speeds = outcome.plan.evaluate([0.0, 9.0], derivative=1)
    assert abs(speeds).max() < 1e-9
    # an end at rest is a hover: the path does not arrive (or leave) still accelerating
    accelerations = outcome.plan.evaluate([0.0, 9.0], derivative=2)
    assert abs(accelerations).max() < 1e-9


def test_an_end_at_rest_is_a_hover_unless_the_file_frees_its_acceleration():
    m = mission_from_dict(_hover_mission())
    assert all(v.start_acceleration == v.goal_acceleration == [0.0] * 3 for v in m.vehicles)
    d = _hover_mission(goal_acceleration=None, start_acceleration=[0.5, 0, 0])
    d["vehicles"][2]["goal_velocity"] = [0.0, 1.0, 0.0]  # arrives moving: acceleration free
    m = mission_from_dict(d)
    assert m.vehicles[0].goal_acceleration is None  # null in the file: free
    assert m.vehicles[0].start_acceleration == [0.5, 0.0, 0.0]  # given: kept
    d = _hover_mission()
    d["vehicles"][2]["goal_velocity"] = [0.0, 1.0, 0.0]
    assert mission_from_dict(d).vehicles[2].goal_acceleration is None


def test_crazyflie_preset_gets_crazyflie_sized_limits_unless_the_mission_gives_them():
    from fleetsync.mission.spec import CRAZYFLIE_LIMITS, CRAZYFLIE_PLANNING_LIMITS

    d = _hover_mission()
    d["vehicle_defaults"] = {"model": {"type": "quadrotor", "preset": "crazyflie"}}
    for v in d["vehicles"]:
        v.pop("start_velocity"), v.pop("goal_velocity")
    d["vehicles"][1]["planning_limits"] = {"v_max": 1.0}
    m = mission_from_dict(d)
    a, b = m.vehicles[0], m.vehicles[1]
    assert a.limits.model_dump() == CRAZYFLIE_LIMITS
    assert a.planning_limits.model_dump() == CRAZYFLIE_PLANNING_LIMITS
    assert b.planning_limits.v_max == 1.0  # given keys win
    assert b.planning_limits.a_max == CRAZYFLIE_PLANNING_LIMITS["a_max"]  # the rest from the preset
    one_five = mission_from_dict(_hover_mission())
    assert one_five.vehicles[0].limits.v_max == 14.0  # other presets keep the general defaults


def _at_gap(gap: float) -> dict:
    d = _hover_mission()
    d["planner"]["margin"] = 1e-3
    d["vehicles"][0]["start"] = [0.0, 0.0, 1.0]
    d["vehicles"][2]["start"] = [-gap, 0.0, 1.0]  # beside a: exactly gap apart in floats
    d["vehicles"][2]["goal"] = [-gap, 4.0, 1.0]
    return d


@pytest.mark.parametrize(
    ("gap", "margin", "shown"),
    [
        (0.2, 1e-3, "0.2"),
        (0.156467249, 1e-3, "0.156"),
        (0.50049, 1e-3, "0.5"),  # below E (1 + margin) = 0.5005 m, which the message gives
        (float(np.nextafter(0.5, 0.0)), 0.0, "0.49999999999999994"),  # one ulp below E
    ],
)
def test_a_distance_below_the_clearance_reads_below_it(gap, margin, shown):
    """The distance has the fewest digits that show it below the clearance, never equal to it."""
    d = _at_gap(gap)
    d["planner"]["margin"] = margin
    assert f"start {shown} m apart, closer than" in message(d)


def test_validate_and_plan_agree_at_the_clearance_boundary():
    """Starts exactly E (1 + margin) apart pass validate and plan; one ulp closer fails both."""
    from fleetsync.mission.pipeline import plan_mission
    from fleetsync.mission.translate import planning_problem
    from fleetsync.planner import Constraint, PlanningInfeasible, plan

    gap = 0.5 * (1.0 + 1e-3)
    m = mission_from_dict(_at_gap(gap))
    assert plan_mission(m).certificate.feasible
    closer = float(np.nextafter(gap, 0.0))
    assert "vehicles[2].start" in message(_at_gap(closer))
    problem = planning_problem(m)
    starts = np.array(problem.starts)
    starts[2, 0] = -closer
    with pytest.raises(PlanningInfeasible) as info:
        plan(dataclasses.replace(problem, starts=starts))
    assert info.value.constraint is Constraint.CLEARANCE


# --------------------------------------------------------------------------- network types
NETWORKS = {
    "all_to_all": {"type": "all_to_all"},
    "range": {"type": "range", "range_m": 12.0},
    "lossy": {"type": "lossy", "loss_probability": 0.3, "update_period_s": 0.2, "seed": 4},
    "schedule": {
        "type": "schedule",
        "periodic": True,
        "schedule": [{"t_start": 0.0, "t_end": 1.0, "edges": [["uav1", "uav2"]]}],
    },
}


@pytest.mark.parametrize(
    ("network", "key", "owner"),
    [
        ("lossy", "range_m", "range"),
        ("all_to_all", "seed", "lossy"),
        ("range", "periodic", "schedule"),
        ("schedule", "loss_probability", "lossy"),
    ],
)
def test_a_key_of_another_network_type_names_the_field_and_the_type(network, key, owner):
    d = base()
    d["network"] = {**NETWORKS[network], key: NETWORKS[owner].get(key, 1)}
    msg = message(d)
    assert f"network.{key}: not a field of network type {network}" in msg, msg
    assert f"did you mean type: {owner}?" in msg, msg


def test_a_network_without_type_is_all_to_all_and_keeps_its_paths():
    d = base()
    d["network"] = {"qos_window_s": 2.0}
    m = mission_from_dict(d)
    assert m.network.type == "all_to_all" and m.network.qos_window_s == 2.0
    d = base()
    del d["network"]
    assert mission_from_dict(d).network.type == "all_to_all"
    # the paths of network errors stay as before the types (no tag in them)
    d = base()
    d["network"] = {"type": "lossy", "seed": -1}
    assert "network.seed: Input should be greater than or equal to 0" in message(d)
    d["network"] = {"type": "lossy", "sed": 1}
    assert "network.sed: unknown key 'sed'; did you mean 'seed'?" in message(d)
    d["network"] = {"type": "star"}
    msg = message(d)
    assert "network.type: Input should be 'all_to_all', 'range', 'lossy' or 'schedule'" in msg


def test_each_network_type_knows_its_model_what_is_random_and_what_needs_positions():
    from fleetsync.coordination.networks import AllToAll, Delayed, Lossy, RangeLimited, Scheduled

    kinds = {"all_to_all": AllToAll, "range": RangeLimited, "lossy": Lossy, "schedule": Scheduled}
    for name, network in NETWORKS.items():
        d = base()
        d["network"] = network
        m = mission_from_dict(d)
        model = m.network.to_model(m.names, 3.0)
        assert type(model) is kinds[name]
        assert m.network.random == (name == "lossy")
        assert m.network.needs_positions == (name == "range")
        assert (m.network.period_s is not None) == (name == "schedule")
        d["network"] = {**network, "delay_s": 0.05}
        m = mission_from_dict(d)
        delayed = m.network.to_model(m.names, 3.0)
        assert isinstance(delayed, Delayed) and type(delayed.base) is kinds[name]
    d = base()
    d["network"] = NETWORKS["schedule"]
    m = mission_from_dict(d)
    sched = m.network.to_model(m.names, 3.0)
    assert isinstance(sched, Scheduled)
    assert list(sched.times) == [0.0, 1.0, 2.0, 3.0]  # periodic: repeated up to the horizon


def test_a_network_as_another_type_keeps_the_common_keys():
    d = base()  # swap8: range, R = 20 m, T = 1 s
    d["network"]["qos_window_s"] = 2.0
    m = mission_from_dict(d)
    lossy = m.network.as_type("lossy")
    assert lossy.type == "lossy" and lossy.qos_window_s == 2.0 and lossy.seed == 0
    back = lossy.as_type("range")
    assert back.type == "range" and back.range_m == 20.0  # the default range, Section V-B


def test_network_summary_lines_are_those_of_each_type():
    from fleetsync.mission.summary import network_description

    expected = {
        "all_to_all": "all-to-all; QoS window T = 1 s",
        "range": "range-limited, R = 12 m; QoS window T = 1 s",
        "lossy": "lossy all-to-all, p = 0.3 per 0.2 s update, seed 4; QoS window T = 1 s",
        "schedule": "scripted schedule of 1 interval(s), periodic; QoS window T = 1 s",
    }
    for name, network in NETWORKS.items():
        d = base()
        d["network"] = network
        assert network_description(mission_from_dict(d)) == expected[name]
