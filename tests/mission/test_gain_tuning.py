"""Gains tuned inside the run (issue 30, item 3): ``run --tune``, ``coordination.gains: auto``,
and ``certify --tune`` on a run folder without ``--force``."""

from __future__ import annotations

import json

import pytest
import yaml

from fleetsync.mission.loader import load_mission

# Two vehicles 3 m apart, one starting 0.05 s ahead in gamma (ideal following: rho = 0,
# proved); the gain search finds gains that keep more separation than the paper's (a = 1.5,
# b = 3.6, delta = 3).
AHEAD = """
name: ahead
vehicles:
  - {name: a, start: [0, 0, 1], goal: [2, 0, 1]}
  - {name: b, start: [0, 3, 1], goal: [2, 3, 1]}
network: {type: all_to_all, qos_window_s: 1.0}
coordination: {initial_gamma: {a: 0.05}}
"""


def _text(r) -> str:
    return " ".join((r.stdout + r.stderr).split())


@pytest.fixture
def mission(tmp_path):
    path = tmp_path / "ahead.yaml"
    path.write_text(AHEAD)
    return path


def test_a_run_that_tunes_certifies_and_flies_the_tuned_gains(tmp_path, cli, mission):
    searched = cli("certify", mission, "-o", tmp_path / "search", "--tune")
    found = json.loads((tmp_path / "search" / "certificate.json").read_text())
    assert searched.exit_code == 0 and found["tuned_value"] > found["tuned_own_value"]

    out = tmp_path / "tuned"
    r = cli("run", mission, "-o", out, "--tune")
    assert r.exit_code == 0, _text(r)
    assert "the run certifies and flies them" in _text(r)
    cert = json.loads((out / "certificate.json").read_text())
    fragment = yaml.safe_load((out / "tuned.yaml").read_text())["coordination"]
    kept = load_mission(out / "mission_tuned.yaml")
    flown = load_mission(out / "mission.yaml")
    # the certificate, the kept file and the folder's mission all hold the searched gains
    gains = (fragment["a"], fragment["b"], fragment["delta"])
    assert (kept.coordination.a, kept.coordination.b, kept.coordination.delta) == gains
    assert (flown.coordination.a, flown.coordination.b, flown.coordination.delta) == gains
    assert (cert["a"], cert["b"]) == gains[:2] == (found["tuned_a"], found["tuned_b"])
    assert gains[:2] != (1.5, 3.6)
    assert kept.coordination.gains == "given"  # the kept file flies them without a search
    assert kept.coordination.initial_gamma == {"a": 0.05}  # the rest is the user's mission
    assert cert["certified"] is True
    guaranteed = max(r["guaranteed_separation_m"] or -1.0 for r in cert["table"])
    assert guaranteed >= 1.0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["flight_verdict"]["ok"] is True
    assert metrics["min_separation_m"] >= guaranteed - 1e-9  # the promise holds in flight
    assert "tuned gains: a =" in (out / "report.md").read_text()

    # the search and every stage are reused; so is the kept file in the same folder
    again = cli("run", mission, "-o", out, "--tune")
    assert again.exit_code == 0 and "reused from mission_tuned.yaml" in _text(again)
    for name in ("plan.json", "certificate.json", "sim.npz"):
        assert f"reused {out}/{name}" in _text(again)
    kept_run = cli("run", out / "mission_tuned.yaml", "-o", out)
    assert kept_run.exit_code == 0, _text(kept_run)
    assert "--force" not in _text(kept_run) and f"reused {out}/sim.npz" in _text(kept_run)


def test_gains_auto_in_the_mission_is_run_tune(tmp_path, cli, mission):
    auto = tmp_path / "auto.yaml"
    auto.write_text(AHEAD.replace("coordination: {", "coordination: {gains: auto, "))
    r = cli("run", auto, "-o", tmp_path / "auto")
    assert r.exit_code == 0, _text(r)
    by_flag = cli("run", mission, "-o", tmp_path / "flag", "--tune")
    assert by_flag.exit_code == 0
    a, b = (load_mission(tmp_path / d / "mission.yaml").coordination for d in ("auto", "flag"))
    assert (a.a, a.b, a.delta) == (b.a, b.b, b.delta)
    # certify alone on a mission with gains: auto certifies the tuned gains too
    c = cli("certify", auto, "-o", tmp_path / "auto-certify")
    assert c.exit_code == 0, _text(c)
    cert = json.loads((tmp_path / "auto-certify" / "certificate.json").read_text())
    assert (cert["a"], cert["b"]) == (a.a, a.b)


def test_tuning_a_run_folder_needs_no_force_but_other_changes_still_do(tmp_path, cli, mission):
    out = tmp_path / "run"
    assert cli("run", mission, "-o", out).exit_code == 0
    # certify --tune on the folder: the search is a new input, nothing is lost
    r = cli("certify", out, "--tune")
    assert r.exit_code in (0, 3) and "--force" not in _text(r), _text(r)
    assert (out / "tuned.yaml").exists()
    # run --tune on the folder replaces the untuned certificate and flight unforced
    r = cli("run", mission, "-o", out, "--tune")
    assert r.exit_code == 0, _text(r)
    # but a change the user made (here the network) still needs --force, before any work
    edited = tmp_path / "edited.yaml"
    edited.write_text(AHEAD.replace("qos_window_s: 1.0", "qos_window_s: 2.0"))
    refused = cli("run", edited, "-o", out, "--tune")
    assert refused.exit_code == 2
    assert "made from other network" in _text(refused) and "--force" in _text(refused)


def test_a_run_that_tuned_does_not_advise_the_search_it_ran(tmp_path, cli):
    # 0.5 s ahead in lanes 2 m apart, with a gain a that is four times the paper's: (7)
    # fails on the reachable set by 7.7 m/s^2 (so the search is advised), and no gains keep
    # E, since the first 0.5 s of error alone costs 2 m at the speed the paths reach
    far = tmp_path / "far.yaml"
    far.write_text(
        AHEAD.replace("{a: 0.05}", "{a: 0.5}, a: 4")
        .replace("[0, 3, 1]", "[0, 2, 1]").replace("[2, 3, 1]", "[2, 2, 1]")
    )  # fmt: skip
    untuned = cli("certify", far, "-o", tmp_path / "certify")
    assert untuned.exit_code == 3 and "certify --tune` searches" in _text(untuned)
    r = cli("run", far, "-o", tmp_path / "run", "--tune")
    assert r.exit_code == 3, _text(r)
    assert "certify --tune` searches" not in _text(r)
    assert "this run's search (tuned.yaml) found none that do better" in _text(r)
