"""The command line itself: help, version, and that help and validate stay light."""

from __future__ import annotations

import json
import subprocess
import sys

#: what the everyday commands must not load (seconds of imports between them: numba alone
#: 0.2-0.5 s, scipy.optimize 0.1-0.3 s); bench/run.py times them (cases help, validate)
_HEAVY = (
    "casadi",
    "clarabel",
    "cvxpy",
    "matplotlib",
    "matplotlib.pyplot",
    "numba",
    "scipy.integrate",
    "scipy.optimize",
    "scipy.sparse",
    "viser",
)

_RUN_AND_LIST_MODULES = (
    "import json, sys\n"
    "sys.argv = ['fleetsync', *sys.argv[1:]]\n"
    "from fleetsync.mission.cli import main\n"
    "try:\n    main()\nexcept SystemExit:\n    pass\n"
    "print('MODULES', json.dumps(sorted(sys.modules)))\n"
)


def _modules_after(*args: str) -> tuple[set[str], str]:
    """The modules loaded by ``fleetsync ARGS`` in a fresh interpreter, and its output."""
    from tests.conftest import ROOT

    out = subprocess.run(
        [sys.executable, "-c", _RUN_AND_LIST_MODULES, *args],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    )
    line = next(x for x in out.stdout.splitlines() if x.startswith("MODULES "))
    return set(json.loads(line.removeprefix("MODULES "))), out.stdout


def test_help_does_not_import_heavy_libraries():
    modules, stdout = _modules_after("--help")
    assert "validate" in stdout
    assert sorted(modules & set(_HEAVY)) == []
    assert not any(m == "scipy" or m.startswith("scipy.") for m in modules)


def test_validate_does_not_import_heavy_libraries():
    # validate loads the mission and pre-checks its plan (planner.diagnosis): the schema,
    # numpy and the Bernstein algebra, not the solver, the kernels or the plots
    modules, stdout = _modules_after("validate", "examples/swap8-certified.yaml")
    assert "mission is valid" in stdout
    assert sorted(modules & set(_HEAVY)) == []


def test_version(cli):
    from fleetsync.mission import __version__

    r = cli("--version")
    assert r.exit_code == 0
    assert __version__ in r.stdout


def test_unknown_command_is_a_usage_error(cli):
    r = cli("fly-to-the-moon")
    assert r.exit_code == 2
    assert "Traceback" not in r.stderr


_PLAN_AND_COUNT_BLAS_THREADS = (
    "import json, sys\n"
    "sys.argv = ['fleetsync', 'plan', sys.argv[1], '-o', sys.argv[2]]\n"
    "from fleetsync.mission.cli import main\n"
    "try:\n    main()\nexcept SystemExit:\n    pass\n"
    "from threadpoolctl import threadpool_info\n"
    "print('THREADS', json.dumps(sorted({i['num_threads'] for i in threadpool_info()"
    " if i['internal_api'] == 'openblas'})))\n"
)


def test_the_stages_run_one_blas_thread_unless_the_user_says_otherwise(tmp_path):
    """A second OpenBLAS thread only spun in the planner (and made its path depend on the
    machine's cores): the command runs one, and OPENBLAS_NUM_THREADS still overrides it."""
    import json
    import os

    from tests.conftest import ROOT

    mission = str(ROOT / "tests" / "data" / "square4.yaml")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    for given, expected in ((None, [1]), ("2", [2])):
        run_env = env if given is None else env | {"OPENBLAS_NUM_THREADS": given}
        out = subprocess.run(
            [sys.executable, "-c", _PLAN_AND_COUNT_BLAS_THREADS, mission, str(tmp_path / str(given))],
            capture_output=True, text=True, check=True, env=run_env, cwd=ROOT,
        )  # fmt: skip
        line = next(x for x in out.stdout.splitlines() if x.startswith("THREADS"))
        assert json.loads(line.split(" ", 1)[1]) == expected, out.stderr
        assert (tmp_path / str(given) / "plan.json").is_file()
