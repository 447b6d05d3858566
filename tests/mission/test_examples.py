"""Every shipped example through every command a user runs on it (issue 16).

A file added to examples/ joins the matrix by being there. ``validate`` and ``plan`` take the
mission file; ``certify``, ``simulate``, ``run`` then take the plan's folder, one after the
other, as a user's session does, and ``view --export`` and ``export`` the folder ``run`` made. ``simulate`` and ``run`` may exit 3 when the simulated flight breaks a
limit (swap8 breaks E in flight, as in the paper); then every file is still written and the
message names the failing check.
"""

from __future__ import annotations

import json
import shutil

import pytest

from tests.conftest import EXAMPLES, ROOT, digest_differences, run_digest

EXAMPLE_FILES = sorted(EXAMPLES.glob("*.yaml"))
#: examples that close the safety chain (README): run must exit 0 on them
CLOSES_THE_CHAIN = (
    "swap8-certified", "crazyflie5", "lab6", "show36", "room6", "survey6", "range6",
)  # fmt: skip

PLAN_FILES = ("mission.yaml", "scene.json", "plan.json", "figures/plan_paths.png")
SIM_FILES = (*PLAN_FILES, "sim.npz", "metrics.json", "figures/sim_separation.png")
RUN_FILES = (*SIM_FILES, "certificate.json", "report.md")


#: plan, certificate and verdict of every example as `fleetsync run` makes them. It was
#: recorded before the package moved under the fleetsync namespace (40b83c4), and the
#: refactoring kept every number; a commit that changes a number on purpose records the
#: file again and says which numbers moved and why (first: rho flown for by independent
#: flights, the braking stops in the certified network, the planner's routed guesses; then
#: the reachable-set row, which the safety chain closes on, and every template recorded;
#: range6 with the reachable set over the flown range network)
REFERENCE = json.loads((ROOT / "tests" / "data" / "examples_reference.json").read_text())


def _ok(result, command: str, allowed=(0,)) -> None:
    assert result.exit_code in allowed, (
        f"`fleetsync {command}` exited {result.exit_code}\n{result.stderr[-2000:]}"
    )
    assert "internal error" not in result.stderr and "Traceback" not in result.stderr


def _written(folder, names, command: str) -> None:
    missing = [name for name in names if not (folder / name).exists()]
    assert not missing, f"`fleetsync {command}` did not write {missing} in {folder}"


def _not_certified_explained(result, folder, command: str) -> bool:
    """Exit 3 of certify or run: certificate.json says why the mission is not promised."""
    cert = json.loads((folder / "certificate.json").read_text())
    if cert["certified"] and cert.get("chain_closed", True):
        return False
    assert "not certified" in result.stderr, f"`fleetsync {command}`: {result.stderr[-500:]}"
    valid = [r for r in cert["table"] if r["valid"]]
    if valid and not any(r.get("meets_21") for r in valid):  # (21) fails: say what meets it
        assert "what would meet it" in result.stderr, result.stderr[-500:]
    return True


def _failed_checks_named(result, folder, command: str) -> None:
    """Exit 3 of a flight: the message names a failing check of the flight verdict."""
    if result.exit_code != 3:
        return
    verdict = json.loads((folder / "metrics.json").read_text()).get("flight_verdict")
    if verdict["ok"] and command == "run" and _not_certified_explained(result, folder, command):
        return
    assert verdict is not None and not verdict["ok"], (
        f"`fleetsync {command}` exited 3 without a failing flight verdict in metrics.json"
    )
    failing = [c for c in verdict["checks"] if not c["ok"]]
    assert failing
    assert any(c["label"] in result.stderr or c["key"] in result.stderr for c in failing), (
        f"exit 3 names none of the failing checks {[c['label'] for c in failing]}: "
        f"{result.stderr[-500:]}"
    )


def test_there_are_examples():
    assert len(EXAMPLE_FILES) >= 2


@pytest.mark.parametrize("example", EXAMPLE_FILES, ids=lambda p: p.stem)
def test_every_command_runs_on_the_example(cli, planned_example, tmp_path, example):
    """A user's session on the file: each command in turn on one run folder.

    ``plan`` starts the folder from the mission file (run once per session,
    ``planned_example``: the browser tests view the same folder), and a copy of it goes on:
    ``certify``, ``simulate`` and ``run`` take the folder (as the README shows), so each does
    its own stage and reuses what the commands before it made; the final ``run`` must still give the reference digest, which
    was recorded from a ``run`` of the file into a new folder: reuse changes no number.
    """
    result = cli("validate", example)
    _ok(result, "validate")
    assert example.stem in result.stdout

    result, planned = planned_example(example)
    _ok(result, "plan")
    _written(planned, PLAN_FILES, "plan")
    run_dir = tmp_path / "run"
    shutil.copytree(planned, run_dir)

    result = cli("certify", run_dir)
    _ok(result, "certify", (0, 3))
    _written(run_dir, ("plan.json", "certificate.json", "scene.json"), "certify")
    if result.exit_code == 3:
        assert _not_certified_explained(result, run_dir, "certify")

    result = cli("simulate", run_dir)
    _ok(result, "simulate", (0, 3))
    _written(run_dir, SIM_FILES, "simulate")
    _failed_checks_named(result, run_dir, "simulate")

    result = cli("run", run_dir)
    _ok(result, "run", (0, 3))
    _written(run_dir, RUN_FILES, "run")
    _failed_checks_named(result, run_dir, "run")

    if example.stem in REFERENCE:
        changed = digest_differences(REFERENCE[example.stem], run_digest(run_dir))
        assert not changed, f"{example.stem}: {len(changed)} differences, {changed[:10]}"

    if example.stem in CLOSES_THE_CHAIN:
        # the missions the README promises: certified, E guaranteed on the flown plan, clean
        assert result.exit_code == 0, result.stderr
        doc = json.loads((run_dir / "certificate.json").read_text())
        metrics = json.loads((run_dir / "metrics.json").read_text())
        assert doc["certified"] and doc["chain_closed"]
        assert doc["guaranteed_separation_m"] >= doc["clearance_m"]
        assert metrics["min_separation_m"] >= doc["guaranteed_separation_m"]
        assert metrics["flight_verdict"]["ok"]

    # a run folder is a target too: nothing changed, so every stage is reused
    again = cli("run", run_dir)
    assert again.exit_code == result.exit_code
    assert "reused" in again.stdout and "done simulate" not in again.stdout

    html = tmp_path / f"{example.stem}.html"
    _ok(cli("view", run_dir, "--export", html, "--fps", "4"), "view --export")
    text = html.read_text(encoding="utf-8")
    assert "__VISER_EMBED_DATA__" in text

    names = json.loads((run_dir / "scene.json").read_text())["names"]
    for fmt in ("crazyswarm", "csv"):
        out = tmp_path / f"export-{fmt}"
        _ok(cli("export", run_dir, "--format", fmt, "-o", out), f"export --format {fmt}")
        _written(out, [f"{name}.csv" for name in names], f"export --format {fmt}")


def test_the_installed_paper_mission_is_examples_swap8():
    """`fleetsync paper` without an argument reads the copy installed with the package."""
    from fleetsync.mission.paper import SWAP8_MISSION

    assert SWAP8_MISSION.read_bytes() == (EXAMPLES / "swap8.yaml").read_bytes()
