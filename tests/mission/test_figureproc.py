"""The figure process (mission.figureproc): the same PNGs as drawing them in the command,
every one on disk when the block ends, and a failing figure reported, not lost."""

from __future__ import annotations

import numpy as np
import pytest

import fleetsync.mission.figureproc
from fleetsync.mission.errors import NotCertified
from fleetsync.mission.figureproc import FigureError, FigureJob, FigureProcess
from fleetsync.mission.runfolder import RunFolder

T = np.linspace(0.0, 10.0, 201)


@pytest.fixture(
    autouse=True,
    params=["fork", "spawn"] if fleetsync.mission.figureproc.START == "fork" else ["spawn"],
)
def start(request, monkeypatch):
    """Each test with the process forked from the command (Linux) and as a new interpreter."""
    monkeypatch.setattr(fleetsync.mission.figureproc, "START", request.param)
    return request.param


MU = 0.5 + 0.4 * np.sin(T)


def _draw_all(run: RunFolder) -> None:
    run.draw_figure("qos", "fleetsync.mission.figures:qos_figure", T, MU, 2.0, title="QoS")
    run.draw_figure(
        "x_tc",
        "fleetsync.mission.figures:x_tc_figure",
        {"V-A": (T, np.exp(-T)), "V-B": (T, np.exp(-2 * T))},
    )


def test_background_figures_are_the_bytes_drawn_in_the_command(tmp_path):
    here, there = RunFolder(tmp_path / "here"), RunFolder(tmp_path / "there")
    _draw_all(here)  # no figure process: drawn now
    with there.figures_in_background():
        _draw_all(there)
    for name in ("qos.png", "x_tc.png"):
        a = (here.path / "figures" / name).read_bytes()
        assert a == (there.path / "figures" / name).read_bytes()
        assert a.startswith(b"\x89PNG")
    assert not [p for p in there.path.rglob(".*")]  # no temporary file left


def test_figures_asked_for_are_written_when_the_block_raises_a_user_error(tmp_path):
    run = RunFolder(tmp_path / "run")
    with pytest.raises(NotCertified), run.figures_in_background():
        _draw_all(run)
        raise NotCertified("not certified")  # exit 3 comes after every file is written
    assert {p.name for p in (run.path / "figures").iterdir()} == {"qos.png", "x_tc.png"}


def test_a_failing_figure_is_an_internal_error_naming_it_after_the_others(tmp_path):
    run = RunFolder(tmp_path / "run")
    with pytest.raises(FigureError, match="figure broken failed: "), run.figures_in_background():
        run.draw_figure(
            "broken", "fleetsync.mission.figures:qos_figure", T, MU[:5], 2.0
        )  # lengths differ
        _draw_all(run)
    assert {p.name for p in (run.path / "figures").iterdir()} == {"qos.png", "x_tc.png"}


def test_only_figure_builders_are_run(tmp_path):
    process = FigureProcess.start()
    assert process is not None
    process.submit(FigureJob(tmp_path, "evil", "os:system", ("true",)))
    with pytest.raises(FigureError, match="not a figure builder"):
        process.finish()


def test_no_process_when_nothing_is_drawn(tmp_path, monkeypatch):
    def refuse() -> None:
        raise AssertionError("started a figure process for a command that draws nothing")

    monkeypatch.setattr(FigureProcess, "start", staticmethod(refuse))
    run = RunFolder(tmp_path / "run")
    with run.figures_in_background(start=False):
        _draw_all(run)  # drawn here
    assert (run.path / "figures" / "qos.png").is_file()


def test_on_one_cpu_the_figures_are_drawn_in_the_command(tmp_path, monkeypatch):
    monkeypatch.setattr(fleetsync.mission.figureproc, "usable_cpus", lambda: 1)
    assert FigureProcess.start() is None
    run = RunFolder(tmp_path / "run")
    with run.figures_in_background():
        _draw_all(run)
    assert {p.name for p in (run.path / "figures").iterdir()} == {"qos.png", "x_tc.png"}


def test_two_figure_processes_finish_in_any_order(tmp_path):
    first, second = FigureProcess.start(), FigureProcess.start()
    assert first is not None and second is not None
    for process, folder in ((first, tmp_path / "a"), (second, tmp_path / "b")):
        process.submit(
            FigureJob(folder, "qos", "fleetsync.mission.figures:qos_figure", (T, MU, 2.0))
        )
    assert first.finish(timeout_s=60) == ["qos"]
    assert second.finish(timeout_s=60) == ["qos"]
