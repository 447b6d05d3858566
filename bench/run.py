"""Wall time of ``fleetsync run examples/swap8.yaml``, cold and warm, and where it goes.

Each case runs the command in a fresh Python process, as a user would; one JSON line per case:

- ``cold``: the numba on-disk caches of the kernels (``__pycache__/*.nbi``, ``*.nbc`` under
  following/, mission/, coordination/, planner/, verify/) are deleted first, as after a fresh
  install: numba compiles every kernel the run needs;
- ``warm``: the same command again (best of ``--repeats``), the kernels loaded from the cache.

Fields: ``total_s`` (the process, start to exit, as the user waits), ``imports_s`` (importing
the CLI and the stages' libraries: numpy, scipy, cvxpy, casadi, matplotlib, numba), the
stages ``plan_s``, ``certify_s``, ``simulate_s`` (as the CLI times them; ``simulate_s``
includes ``numba_s``, the loop's compilation or cache load, the wait for the background
compilation of a cold cache, and the verdict), ``figures_s`` (every PNG written, all after the
stages), ``other_s`` (the rest of the command: tables, report, files) and ``startup_shutdown_s`` (interpreter start and exit, what the
process took beyond the command). ``exit_code`` is the command's: swap8 is the paper's
scenario and its flight breaks the vehicles' limits, so it exits 3 after writing every file.

The machine is shared: run it when it is quiet, and read the numbers as such. Usage::

    python bench/run.py [--repeats 2] [--mission examples/swap8.yaml]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KERNEL_PACKAGES = ("following", "mission", "coordination", "planner", "verify")

# Runs in the fresh process: times the imports, the command and its figures.
DRIVER = r"""
import io, json, sys, time
t0 = time.perf_counter()
from rich.console import Console
import mission.commands as commands
from mission.errors import FleetsyncError
import mission.closed_loop, mission.certify, mission.pipeline, mission.simulate, mission.report
import planner, verify, matplotlib.figure, cvxpy, casadi, scipy.linalg
imports = time.perf_counter() - t0
from mission.runfolder import RunFolder
figures = [0.0]
write_figure = RunFolder.write_figure
def timed(self, *a, **k):
    s = time.perf_counter()
    try:
        return write_figure(self, *a, **k)
    finally:
        figures[0] += time.perf_counter() - s
RunFolder.write_figure = timed
numba = [0.0]
simulate = mission.closed_loop.simulate_closed_loop
def timed_sim(*a, **k):
    log = simulate(*a, **k)
    numba[0] += log.compile_time_s
    return log
mission.closed_loop.simulate_closed_loop = timed_sim
mission.simulate.simulate_closed_loop = timed_sim
stages = {}
Stages = commands.Stages
class Timed(Stages):
    def __init__(self, console):
        super().__init__(console)
        self.timings = stages
commands.Stages = Timed
from pathlib import Path
t1 = time.perf_counter()
code = 0
try:
    commands.command_run(Path(sys.argv[1]), Path(sys.argv[2]), True, None,
                         Console(file=io.StringIO(), width=120))
except FleetsyncError as exc:
    code = exc.exit_code
command = time.perf_counter() - t1
print(json.dumps({"imports_s": imports, "command_s": command, "stages": stages,
                  "figures_s": figures[0], "numba_s": numba[0], "exit_code": code}))
"""


def clear_numba_cache() -> int:
    """Delete the kernels' numba cache files; returns how many."""
    removed = 0
    for package in KERNEL_PACKAGES:
        for pattern in ("*.nbi", "*.nbc"):
            for f in (ROOT / package).rglob(f"__pycache__/{pattern}"):
                f.unlink()
                removed += 1
    return removed


def run_case(mission: Path, out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    start = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-c", DRIVER, str(mission), str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
    )
    total = time.perf_counter() - start
    if r.returncode != 0:
        raise SystemExit(f"driver failed ({r.returncode}):\n{r.stderr}")
    inner = json.loads(r.stdout.strip().splitlines()[-1])
    stages = inner["stages"]
    # the figures are written after the stages (write_plan, write_certificate, ...)
    accounted = sum(stages.values()) + inner["figures_s"]
    return {
        "total_s": round(total, 2),
        "imports_s": round(inner["imports_s"], 2),
        "plan_s": round(stages.get("plan", 0.0), 2),
        "certify_s": round(stages.get("certify", 0.0), 2),
        "simulate_s": round(stages.get("simulate", 0.0), 2),
        "numba_s": round(inner["numba_s"], 2),
        "figures_s": round(inner["figures_s"], 2),
        "other_s": round(inner["command_s"] - accounted, 2),
        "startup_shutdown_s": round(total - inner["imports_s"] - inner["command_s"], 2),
        "exit_code": inner["exit_code"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", type=Path, default=ROOT / "examples" / "swap8.yaml")
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    machine = {"python": platform.python_version(), "cpus": os.cpu_count(),
               "load_1min": round(os.getloadavg()[0], 2)}  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        # a new folder per run: in the same folder every stage would be reused ("reuse" below)
        cleared = clear_numba_cache()
        cold = run_case(args.mission, Path(tmp) / "cold")
        print(json.dumps({"case": "cold", "mission": args.mission.name,
                          "cache_files_cleared": cleared, **cold, **machine}))  # fmt: skip
        warm = min((run_case(args.mission, Path(tmp) / f"warm{k}") for k in range(args.repeats)),
                   key=lambda r: r["total_s"])  # fmt: skip
        print(json.dumps({"case": "warm", "mission": args.mission.name, **warm, **machine}))
        reuse = run_case(args.mission, Path(tmp) / "cold")  # every stage's inputs unchanged
        print(json.dumps({"case": "reuse", "mission": args.mission.name, **reuse, **machine}))


if __name__ == "__main__":
    main()
