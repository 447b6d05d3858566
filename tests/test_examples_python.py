"""The scripts of examples/python run as a newcomer runs them: in a process of their own.

Each script is started with this interpreter, must exit 0 within its time budget, and print
the line that shows it did its job. Each writes only into the folder it is given (here a
pytest temporary folder) or into none.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "python"

#: script -> (arguments, a line its output must contain)
CASES = {
    "plan_alone.py": ([], "certified feasible: True"),
    "certify_given_plan.py": ([], "certified: True"),
    "coordination_law.py": ([], "spread 2.00 s -> 0.0"),
    "view_run_folder.py": (["-o", "{out}"], "mission.html"),
}

#: generous for a 2-core machine under load; a cold numba cache compiles the closed loop
#: (view_run_folder.py), which alone can take 20 s there
TIMEOUT_S = 240


def test_every_script_has_a_case():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(CASES)


@pytest.mark.parametrize("script", sorted(CASES))
def test_example_runs(script, tmp_path):
    arguments, expected = CASES[script]
    out = tmp_path / "out"
    command = [sys.executable, str(EXAMPLES / script), *(a.format(out=out) for a in arguments)]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    done = subprocess.run(
        command, capture_output=True, text=True, timeout=TIMEOUT_S, cwd=tmp_path, env=env
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert expected in done.stdout, done.stdout
    if script == "view_run_folder.py":
        html = out / "mission.html"
        assert html.stat().st_size > 100_000
        assert (out / "run" / "plan.json").exists()
    else:  # the others write nothing
        assert sorted(tmp_path.iterdir()) == []
