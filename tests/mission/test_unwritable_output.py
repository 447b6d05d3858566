"""An output that cannot be written is bad input naming its option (exit 2), not a bug.

Each case is refused before any planning, with the option (``-o`` or ``--export``), the
place and the operating system's reason, and leaves what was already written untouched.
The tests run as root in CI, where permission bits do not stop a write: the cases are ones
that stop root too (a path below a regular file, /proc, /sys, a read-only file system).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from tests.conftest import ROOT

SQUARE4 = ROOT / "tests" / "data" / "square4.yaml"


@pytest.fixture
def read_only_folder(tmp_path):
    """A read-only tmpfs (mounted for the test), or /sys where mounting is not allowed."""
    mount = tmp_path / "ro"
    mount.mkdir()
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro", "tmpfs", str(mount)],
                          capture_output=True)  # fmt: skip
    if made.returncode != 0:
        yield Path("/sys/fleetsync-test")  # refused to root too ("Operation not permitted")
        return
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True)


def _refused(result, option: str, place) -> None:
    assert result.exit_code == 2, (result.exit_code, result.stderr)
    assert "internal error" not in result.stderr and "Traceback" not in result.stderr
    assert f"{option} {place}" in result.stderr.replace("\n", ""), result.stderr
    assert "cannot write there" in result.stderr


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """A run folder with a plan (for export and view --export)."""
    from fleetsync.mission.cli import main  # noqa: F401  (the entry point the cli fixture uses)

    folder = tmp_path_factory.mktemp("planned") / "run"
    done = subprocess.run(
        ["fleetsync", "plan", str(SQUARE4), "-o", str(folder)], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    return folder


def test_o_below_a_regular_file(cli, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    result = cli("plan", SQUARE4, "-o", blocker / "run")
    _refused(result, "-o", blocker / "run")
    assert blocker.read_text() == "not a folder"


def test_o_under_proc(cli):
    _refused(cli("plan", SQUARE4, "-o", "/proc/fleetsync/run"), "-o", "/proc/fleetsync/run")


def test_a_read_only_file_system(cli, read_only_folder):
    target = read_only_folder / "run"
    result = cli("run", SQUARE4, "-o", target)
    _refused(result, "-o", target)
    assert "done plan" not in result.stdout  # refused before the work, not after it


def test_export_into_a_read_only_folder(cli, planned, read_only_folder):
    before = sorted(p.name for p in planned.iterdir())
    result = cli("export", planned, "--format", "csv", "-o", read_only_folder / "csv")
    _refused(result, "-o", read_only_folder / "csv")
    assert sorted(p.name for p in planned.iterdir()) == before


def test_view_export_into_a_read_only_folder(cli, planned, read_only_folder):
    target = read_only_folder / "mission.html"
    _refused(cli("view", planned, "--export", target), "--export", read_only_folder)


def test_view_export_onto_a_folder(cli, planned, tmp_path):
    result = cli("view", planned, "--export", tmp_path)
    assert result.exit_code == 2 and "is a folder" in result.stderr
