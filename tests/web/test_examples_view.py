"""The shipped examples in the viewer, and exit codes of ``fleetsync view``: only the user's
wrong input is exit 2; a failure of the viewer's own code is an internal error (exit 1)."""

from __future__ import annotations

import io

import numpy as np
import pytest
from rich.console import Console

from fleetsync.web.rundata import load_run
from fleetsync.web.viewer import build_scene, close_server, open_server
from tests.conftest import EXAMPLES


@pytest.fixture(scope="module")
def swap8_plan(tmp_path_factory):
    """examples/swap8.yaml planned (no simulation): its geofence is flat on z."""
    from fleetsync.mission.commands import command_plan

    folder = tmp_path_factory.mktemp("swap8") / "run"
    command_plan(EXAMPLES / "swap8.yaml", folder, False, Console(file=io.StringIO()))
    return folder


def test_swap8_with_its_flat_geofence_views_and_exports(cli, swap8_plan, tmp_path):
    run = load_run(swap8_plan)
    server = open_server("127.0.0.1", 0)
    try:
        viewer = build_scene(server, run, environment_map=False)
        viewer.seek(4.13)
        assert viewer.time == pytest.approx(4.13)
    finally:
        close_server(server)
    out = tmp_path / "swap8.html"
    result = cli("view", swap8_plan, "--export", out, "--fps", "5")
    assert result.exit_code == 0, result.stderr
    assert out.stat().st_size > 100_000


def test_a_bad_fps_is_bad_input_naming_the_option(cli, swap8_plan, tmp_path):
    result = cli("view", swap8_plan, "--export", tmp_path / "m.html", "--fps", "0")
    assert result.exit_code == 2
    assert "--fps" in result.stderr
    assert not (tmp_path / "m.html").exists()


def test_a_mission_too_long_for_the_default_rate_exports_at_a_lower_one(
    cli, swap8_plan, tmp_path, monkeypatch
):
    """Without --fps a long mission is recorded at the rate the frame cap allows; a rate
    the user asks for that exceeds it is refused with the rate that would do."""
    import fleetsync.web.export

    monkeypatch.setattr(
        fleetsync.web.export, "MAX_FRAMES", 60
    )  # swap8's ~10 s at 20 fps: 200 frames
    duration = load_run(swap8_plan).duration_s
    out = tmp_path / "m.html"
    result = cli("view", swap8_plan, "--export", out)
    assert result.exit_code == 0, result.stderr
    rate = 59 / duration
    assert f"{rate:.3g} frames per second" in " ".join(result.stdout.split())
    assert out.read_text(encoding="utf-8").count("__VISER_EMBED_DATA__") >= 1
    result = cli("view", swap8_plan, "--export", tmp_path / "n.html", "--fps", "20")
    assert result.exit_code == 2
    assert f"lower fps to at most {np.floor(rate * 100) / 100:.3g} Hz" in " ".join(
        result.stderr.split()
    )
    assert not (tmp_path / "n.html").exists()


def test_a_value_error_of_the_viewers_own_code_is_an_internal_error(
    cli, swap8_plan, tmp_path, monkeypatch
):
    import fleetsync.web.viewer

    def broken(*args, **kwargs):
        raise ValueError("lo and hi must be (3,)")

    monkeypatch.setattr(fleetsync.web.viewer.MissionViewer, "_build_scene", broken)
    result = cli("view", swap8_plan, "--export", tmp_path / "m.html")
    assert result.exit_code == 1
    assert "internal error" in result.stderr and "ValueError" in result.stderr


def test_view_of_a_mission_file_plans_into_a_folder_and_says_it_is_the_plan(cli, tmp_path):
    folder, out = tmp_path / "run", tmp_path / "m.html"
    result = cli("view", EXAMPLES / "swap8.yaml", "--plan-only", "-o", folder, "--export", out)
    assert result.exit_code == 0, result.stderr
    assert (folder / "scene.json").is_file() and (folder / "plan.json").is_file()
    assert not (folder / "sim.npz").exists()
    text = out.read_text(encoding="utf-8")
    assert "from plan at nominal pace" in text and "from simulation" not in text


def test_a_corrupt_scene_file_is_bad_input_naming_it(cli, swap8_plan, tmp_path):
    import shutil

    folder = tmp_path / "run"
    shutil.copytree(swap8_plan, folder)
    (folder / "scene.json").write_text('{"format": "fleetsync.scene/1", "names": []}')
    result = cli("view", folder, "--export", tmp_path / "m.html")
    assert result.exit_code == 2
    assert "scene.json" in result.stderr and "names" in result.stderr
    (folder / "scene.json").unlink()  # a folder from before scene.json: mission.yaml is read
    result = cli("view", folder, "--export", tmp_path / "m.html")
    assert result.exit_code == 0, result.stderr


def test_a_bad_fps_for_a_mission_file_is_refused_before_planning(cli, tmp_path, monkeypatch):
    import fleetsync.mission.pipeline

    def must_not_plan(*args, **kwargs):
        raise AssertionError("planned before checking --fps")

    monkeypatch.setattr(fleetsync.mission.pipeline, "plan_mission", must_not_plan)
    result = cli("view", EXAMPLES / "swap8.yaml", "--export", tmp_path / "m.html", "--fps", "-1")
    assert result.exit_code == 2 and "--fps" in result.stderr
