"""Stage records: which inputs each stage read, so a run folder's results are reused safely."""

from __future__ import annotations

import json

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.mission.errors import BadInput
from fleetsync.mission.loader import mission_from_dict
from fleetsync.mission.stages import (
    STAGE_FILES,
    check_stage,
    read_stages,
    record_stage,
    refusal,
    stage_inputs,
)
from tests.conftest import ROOT

SQUARE4 = ROOT / "tests" / "data" / "square4.yaml"


def doc() -> dict:
    return yaml.safe_load(SQUARE4.read_text())


def changed(edit, stage: str) -> set[str]:
    base, other = doc(), doc()
    edit(other)
    a = stage_inputs(mission_from_dict(base), stage)
    b = stage_inputs(mission_from_dict(other), stage)
    return {k for k in a if a[k] != b[k]}


def test_a_network_edit_reaches_certify_and_simulate_but_not_plan():
    def edit(d):
        d["network"] = {"type": "range", "range_m": 15.0}

    assert changed(edit, "plan") == set()
    assert changed(edit, "certify") == {"network"}
    assert changed(edit, "simulate") == {"network"}


def test_a_planner_edit_reaches_every_stage():
    def edit(d):
        d["planner"]["degree"] = 7

    for stage in ("plan", "certify", "simulate"):
        assert changed(edit, stage) == {"planner"}


def test_a_vehicle_model_reaches_only_the_simulation():
    def edit(d):
        d["vehicle_defaults"]["model"] = {"type": "ideal"}

    assert changed(edit, "plan") == changed(edit, "certify") == set()
    assert changed(edit, "simulate") == {"vehicles.model"}


def test_options_are_inputs():
    m = mission_from_dict(doc())
    assert stage_inputs(m, "certify", {"rho": 0.1}) != stage_inputs(m, "certify", {"rho": 0.2})


@settings(max_examples=30, deadline=None)
@given(st.floats(0.5, 3.0), st.sampled_from(["plan", "certify", "simulate"]))
def test_inputs_are_a_function_of_the_mission(clearance, stage):
    d1, d2 = doc(), doc()
    d1["clearance"] = d2["clearance"] = clearance
    assert stage_inputs(mission_from_dict(d1), stage) == stage_inputs(mission_from_dict(d2), stage)


def test_check_stage_reuses_only_complete_results_of_the_same_inputs(tmp_path):
    m = mission_from_dict(doc())
    inputs = stage_inputs(m, "simulate")
    # nothing there: run it, nothing to force
    c = check_stage(tmp_path, "simulate", inputs)
    assert not c.reusable and not c.needs_force
    # results without a record are of unknown inputs
    for f in STAGE_FILES["simulate"]:
        (tmp_path / f).write_text("x")
    c = check_stage(tmp_path, "simulate", inputs)
    assert c.changed == ("unknown",) and c.needs_force
    assert "unknown inputs" in refusal(tmp_path, [c])
    # recorded: reusable
    (tmp_path / "stages.json").write_text(json.dumps(record_stage(tmp_path, "simulate", inputs)))
    assert check_stage(tmp_path, "simulate", inputs).reusable
    # one file missing: not reusable, and nothing to force for the missing one
    (tmp_path / "metrics.json").unlink()
    assert not check_stage(tmp_path, "simulate", inputs).reusable
    (tmp_path / "metrics.json").write_text("x")
    # another network: must be forced, and the refusal names the section
    d = doc()
    d["network"] = {"type": "range", "range_m": 15.0}
    c = check_stage(tmp_path, "simulate", stage_inputs(mission_from_dict(d), "simulate"))
    assert c.changed == ("network",) and c.needs_force
    message = refusal(tmp_path, [c])
    assert "sim.npz, metrics.json made from other network" in message and "--force" in message


def test_a_refusal_names_the_option_that_changed(tmp_path):
    """A certificate made with another --rho must be forced, and the refusal names it; one
    made without --tune is recomputed with it unforced (the search adds to the same
    certificate: nothing the folder holds is lost)."""
    m = mission_from_dict(doc())
    before = stage_inputs(m, "certify", {"rho": 0.1, "tune": False})
    (tmp_path / "certificate.json").write_text("x")
    (tmp_path / "stages.json").write_text(json.dumps(record_stage(tmp_path, "certify", before)))
    c = check_stage(tmp_path, "certify", stage_inputs(m, "certify", {"rho": 0.2, "tune": False}))
    assert c.changed == ("--rho",) and c.needs_force
    assert "certificate.json made from other option --rho;" in refusal(tmp_path, [c])
    c = check_stage(tmp_path, "certify", stage_inputs(m, "certify", {"rho": 0.1, "tune": True}))
    assert c.changed == ("--tune",) and not c.reusable and not c.needs_force
    assert refusal(tmp_path, [c]) is None
    # a command that changes coordination itself (a run that tunes) replaces what differs
    # there, and nothing else
    d = doc()
    d["coordination"] = {"a": 0.7}
    c = check_stage(tmp_path, "certify", stage_inputs(mission_from_dict(d), "certify",
                                                      {"rho": 0.1, "tune": False}))  # fmt: skip
    assert c.changed == ("coordination",) and c.needs_force
    assert refusal(tmp_path, [c], new_inputs=("coordination",)) is None
    assert "made from other coordination" in refusal(tmp_path, [c])


def test_a_foreign_stage_record_is_bad_input(tmp_path):
    (tmp_path / "stages.json").write_text('{"format": "other/9"}')
    with pytest.raises(BadInput, match=r"stages\.json"):
        read_stages(tmp_path)
    (tmp_path / "stages.json").write_text("{not json")
    with pytest.raises(BadInput, match=r"stages\.json"):
        read_stages(tmp_path)
