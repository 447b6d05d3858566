"""Hostile mission files: validate always answers with exit code 2 and a message, never a
traceback or a hang (property test)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.conftest import EXAMPLES

SWAP8 = yaml.safe_load((EXAMPLES / "swap8.yaml").read_text())

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=20,
)


def _paths(doc, prefix=()):
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield (*prefix, k)
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield (*prefix, i)
            yield from _paths(v, (*prefix, i))


PATHS = list(_paths(SWAP8))


def _set(doc, path, value):
    import copy

    out = copy.deepcopy(doc)
    node = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out


def _check(cli, tmp_path: Path, payload: bytes, command: str = "validate"):
    f = tmp_path / "m.yaml"
    f.write_bytes(payload)
    args = (
        [command, f] if command == "validate" else [command, f, "-o", tmp_path / "run", "--force"]
    )
    r = cli(*args)
    assert "Traceback" not in r.stderr + r.stdout
    if r.exit_code == 3:  # a valid file the planner's necessary conditions refuse
        assert "infeasible" in r.stderr, r.stderr
    elif r.exit_code != 0:
        assert r.exit_code == 2, r.stderr
        assert "m.yaml" in r.stderr


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(path=st.sampled_from(PATHS), value=values)
def test_mutated_swap8_never_crashes(cli, tmp_path, path, value):
    doc = _set(SWAP8, path, value)
    _check(cli, tmp_path, yaml.safe_dump(doc, allow_unicode=True).encode())


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(payload=st.binary(max_size=300))
def test_binary_never_crashes(cli, tmp_path, payload):
    _check(cli, tmp_path, payload)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(text=st.text(max_size=200))
def test_random_text_never_crashes(cli, tmp_path, text):
    _check(cli, tmp_path, text.encode("utf-8", "surrogatepass"))


def test_deep_nesting(cli, tmp_path):
    _check(cli, tmp_path, ("vehicles: " + "[" * 5000 + "]" * 5000).encode())
    _check(cli, tmp_path, ("a:\n" + "".join("  " * k + f"k{k}:\n" for k in range(1, 200))).encode())


def test_huge_numbers(cli, tmp_path):
    doc = _set(SWAP8, ("clearance",), 1e308)
    _check(cli, tmp_path, yaml.safe_dump(doc).encode())
    doc = _set(SWAP8, ("simulation", "duration_s"), 1e300)
    _check(cli, tmp_path, yaml.safe_dump(doc).encode())


# --------------------------------------------------------------------------- input that passed
def _write(tmp_path: Path, doc) -> Path:
    f = tmp_path / "m.yaml"
    f.write_text(yaml.safe_dump(doc))
    return f


def _refused(r, *words):
    assert r.exit_code == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stdout + r.stderr
    for word in words:
        assert word in r.stderr, (word, r.stderr)


def _numbers(doc, prefix=()):
    """The path of every number (int or float, not bool) of a mission document."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _numbers(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _numbers(v, (*prefix, i))
    elif isinstance(doc, int | float) and not isinstance(doc, bool):
        yield prefix


def test_a_boolean_is_not_a_clearance(cli, tmp_path):
    r = cli("validate", _write(tmp_path, _set(SWAP8, ("clearance",), True)))
    _refused(r, "clearance: a number is needed, not a boolean (true)")


#: every number of every example (obstacles, given paths, offsets, ...), by example
EXAMPLE_DOCS = {f.stem: yaml.safe_load(f.read_text()) for f in sorted(EXAMPLES.glob("*.yaml"))}
EXAMPLE_NUMBERS = [(name, path) for name, doc in EXAMPLE_DOCS.items() for path in _numbers(doc)]


@pytest.mark.parametrize("value", [True, False])
@pytest.mark.parametrize(
    ("example", "path"),
    EXAMPLE_NUMBERS,
    ids=[f"{name}:{'.'.join(map(str, path))}" for name, path in EXAMPLE_NUMBERS],
)
def test_every_number_of_the_schema_refuses_a_boolean(example, path, value):
    from fleetsync.mission.errors import BadInput
    from fleetsync.mission.loader import _union_tags, format_location, mission_from_dict

    with pytest.raises(BadInput) as info:
        mission_from_dict(_set(EXAMPLE_DOCS[example], path, value), "m.yaml")
    shown = "true" if value else "false"
    where, _, what = str(info.value).removeprefix("m.yaml: ").partition(": ")
    assert what == f"a number is needed, not a boolean ({shown})", info.value
    # the path of the file's key (a union's tag, obstacles[0].cylinder.radius, may be shown)
    untagged = ".".join(p for p in where.split(".") if p not in _union_tags())
    assert untagged == format_location(path), info.value


@pytest.mark.parametrize(
    ("path", "value"),
    [
        (("planner", "clearance_margin"), True),
        (("planner", "degree"), True),
        (("network", "range_m"), False),
        (("following", "tracking_bound_m"), True),
        (("coordination", "offsets"), [{"t": True, "offsets": {"uav1": 1.0}}]),
    ],
)
def test_booleans_in_unions_and_optional_numbers_are_refused(path, value):
    from fleetsync.mission.errors import BadInput
    from fleetsync.mission.loader import mission_from_dict

    with pytest.raises(BadInput, match="a number is needed, not a boolean"):
        mission_from_dict(_set(SWAP8, path, value), "m.yaml")


def _without_duration(doc):
    import copy

    out = copy.deepcopy(doc)
    del out["simulation"]["duration_s"]
    return out


def test_a_final_time_in_milliseconds_is_refused_unless_the_duration_is_given(cli, tmp_path):
    doc = _set(
        _without_duration(SWAP8), ("planner", "final_time"), {"type": "fixed", "value": 20000}
    )
    r = cli("validate", _write(tmp_path, doc))
    _refused(r, "planner.final_time.value", "simulation.duration_s", "20002 s", "3600 s")
    r = cli("plan", _write(tmp_path, doc), "-o", tmp_path / "run")
    _refused(r, "planner.final_time.value")
    assert not (tmp_path / "run").exists()
    # said explicitly, it is not refused for its length
    doc["simulation"]["duration_s"] = 20002.0
    r = cli("validate", _write(tmp_path, doc))
    assert "3600" not in r.stderr and "Traceback" not in r.stderr + r.stdout


def test_validate_prints_the_simulated_duration(cli, tmp_path):
    r = cli("validate", _write(tmp_path, _without_duration(SWAP8)))
    assert r.exit_code == 0, r.stderr
    assert "step 0.001 s for 11.74 s (path length + 2 s)" in r.stdout, r.stdout
    free = _set(_without_duration(SWAP8), ("planner", "final_time"), {"type": "free", "max": 30})
    r = cli("validate", _write(tmp_path, free))
    assert "for path length + 2 s (at most 32 s)" in r.stdout, r.stdout


def test_a_step_too_coarse_for_the_mission_is_refused_before_planning(cli, tmp_path):
    doc = _set(SWAP8, ("simulation", "step_s"), 5)
    r = cli("validate", _write(tmp_path, doc))
    _refused(r, "simulation.step_s", "ten steps")
    r = cli("plan", _write(tmp_path, doc), "-o", tmp_path / "run")
    _refused(r, "simulation.step_s")
    assert not (tmp_path / "run").exists()
    # a free final time: refused when no plan within its bounds leaves ten steps
    free = _set(_without_duration(doc), ("planner", "final_time"), {"type": "free", "max": 30})
    r = cli("validate", _write(tmp_path, free))
    _refused(r, "simulation.step_s", "at most 32 s")
    # a delay shorter than one step needs no plan either
    delayed = _set(SWAP8, ("network", "delay_s"), 0.0005)
    _refused(cli("validate", _write(tmp_path, delayed)), "network.delay_s", "one 0.001 s step")


def test_a_free_final_time_planned_past_the_cap_is_refused_before_simulating():
    """A free t* is known only once planned: the cap is then checked before the flight."""
    from types import SimpleNamespace

    from fleetsync.mission.errors import BadInput
    from fleetsync.mission.loader import mission_from_dict
    from fleetsync.mission.simulate import check_simulation

    doc = _set(_without_duration(SWAP8), ("planner", "final_time"), {"type": "free", "max": 5000})
    m = mission_from_dict(doc, "m.yaml")  # the file alone does not say how long the plan is
    with pytest.raises(BadInput, match=r"simulation\.duration_s: .*simulate 4002 s"):
        check_simulation(m, [SimpleNamespace(duration=4000.0)] * len(m.vehicles))
    check_simulation(m, [SimpleNamespace(duration=20.0)] * len(m.vehicles))


def test_a_key_of_another_network_type_is_refused_by_validate(cli, tmp_path):
    doc = _set(SWAP8, ("network",), {"type": "lossy", "range_m": 20.0, "qos_window_s": 1.0})
    r = cli("validate", _write(tmp_path, doc))
    _refused(r, "network.range_m: not a field of network type lossy", "did you mean type: range?")
