"""Hostile mission files: validate always answers with exit code 2 and a message, never a
traceback or a hang (property test)."""

from __future__ import annotations

from pathlib import Path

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
