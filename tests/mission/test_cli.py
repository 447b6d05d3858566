"""The command line itself: help, version, and that help stays light."""

from __future__ import annotations

import subprocess
import sys


def test_help_does_not_import_heavy_libraries():
    code = (
        "import sys\n"
        "sys.argv = ['fleetsync', '--help']\n"
        "from mission.cli import main\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        "heavy = [m for m in ('casadi', 'cvxpy', 'viser', 'clarabel', 'numba', 'matplotlib', 'scipy') if m in sys.modules]\n"
        "print('HEAVY', heavy)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "HEAVY []" in out.stdout
    assert "validate" in out.stdout


def test_version(cli):
    from mission import __version__

    r = cli("--version")
    assert r.exit_code == 0
    assert __version__ in r.stdout


def test_unknown_command_is_a_usage_error(cli):
    r = cli("fly-to-the-moon")
    assert r.exit_code == 2
    assert "Traceback" not in r.stderr
