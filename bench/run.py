"""Wall time of ``fleetsync run examples/swap8.yaml``, cold and warm, and where it goes.

Each case runs the command in a fresh Python process, as a user would; one JSON line per case:

- ``cold``: the numba on-disk caches of the kernels (``__pycache__/*.nbi``, ``*.nbc`` under
  following/, mission/, coordination/, planner/, verify/) are deleted first, as after a fresh
  install: numba compiles every kernel the run needs;
- ``warm``: the same command again (best of ``--repeats``), the kernels loaded from the cache.

The process imports what ``fleetsync run`` imports, in the same order: the CLI first, each
stage's libraries in that stage, so that a cold run starts compiling as early as the command
does. Fields: ``total_s`` (the process, start to exit, as the user waits); ``imports_s`` (all
the time spent in import statements, wherever they ran: the CLI's, and numpy, scipy, cvxpy,
casadi, matplotlib, numba inside the stages); the stages ``plan_s``, ``certify_s``,
``simulate_s`` as the CLI times them (each with the imports it does; ``simulate_s`` includes
``numba_s``, the loop's compilation or cache load, the wait for the background compilation of
a cold cache, and the verdict); ``figures_s`` (the command's time on the PNGs: handing each
to the figure process of ``mission.figureproc`` after its stage, and waiting for that process
at the end; or drawing them, without it); ``other_s`` (the command beyond its stages and
figures: tables, report, files); ``startup_shutdown_s`` (interpreter start, the CLI's import
and exit: the process beyond the command); ``cpu_s`` and ``children_cpu_s`` (CPU time of the
process and of the processes it waited for, the figure process and a cold cache's
compilation: less sensitive to a shared machine than the wall times). ``exit_code``
is the command's: swap8 is the paper's scenario and its flight breaks the vehicles' limits, so
it exits 3 after writing every file.

The machine is shared: run it when it is quiet, and read the numbers as such. Usage::

    python bench/run.py [--repeats 2] [--cold-repeats 1] [--mission examples/swap8.yaml]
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
import builtins, io, json, resource, sys, time
t0 = time.perf_counter()
# Imports are timed where they happen (the CLI imports each stage's libraries in that stage):
# the outermost import statements, summed. The simulation is wrapped once mission.simulate is
# imported, to read the loop's compilation time.
imports = [0.0]
depth = [0]
numba = [0.0]
real_import = builtins.__import__
def wrap_simulation():
    simulate = sys.modules["mission.simulate"]
    inner = simulate.simulate_closed_loop
    def timed_sim(*a, **k):
        log = inner(*a, **k)
        numba[0] += log.compile_time_s
        return log
    simulate.simulate_closed_loop = timed_sim
    wrap_simulation.done = True
wrap_simulation.done = False
def timed_import(*args, **kwargs):
    if depth[0]:
        return real_import(*args, **kwargs)
    depth[0] += 1
    start = time.perf_counter()
    try:
        return real_import(*args, **kwargs)
    finally:
        imports[0] += time.perf_counter() - start
        depth[0] -= 1
        if not wrap_simulation.done and "mission.simulate" in sys.modules:
            wrap_simulation()
builtins.__import__ = timed_import
import fleetsync.mission.cli
import fleetsync.mission.commands as commands
from fleetsync.mission.figureproc import FigureProcess
from fleetsync.mission.runfolder import RunFolder
figures = [0.0]
in_figure = [0]
def timed(cls, method):
    inner = getattr(cls, method)
    def wrapper(self, *a, **k):
        if in_figure[0]:  # draw_figure calls write_figure when it draws here
            return inner(self, *a, **k)
        in_figure[0] += 1
        s = time.perf_counter()
        try:
            return inner(self, *a, **k)
        finally:
            figures[0] += time.perf_counter() - s
            in_figure[0] -= 1
    setattr(cls, method, wrapper)
timed(RunFolder, "write_figure")  # a figure drawn here
timed(RunFolder, "draw_figure")  # here, or handed to the figure process
timed(FigureProcess, "finish")  # the wait for the figure process
stages = {}
Stages = commands.Stages
class Timed(Stages):
    def __init__(self, console):
        super().__init__(console)
        self.timings = stages
commands.Stages = Timed
t1 = time.perf_counter()
startup = t1 - t0
code = 0
sys.argv = ["fleetsync", "run", sys.argv[1], "-o", sys.argv[2], "--force"]
sys.stdout = io.StringIO()  # the command's tables
try:
    fleetsync.mission.cli.main()  # as the console script runs it (garbage collection settings included)
except SystemExit as exc:
    code = exc.code or 0
sys.stdout = sys.__stdout__
command = time.perf_counter() - t1
own = resource.getrusage(resource.RUSAGE_SELF)
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"imports_s": imports[0], "startup_s": startup, "command_s": command,
                  "stages": stages, "figures_s": figures[0], "numba_s": numba[0],
                  "cpu_s": own.ru_utime + own.ru_stime,
                  "children_cpu_s": kids.ru_utime + kids.ru_stime, "exit_code": code}))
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
        "startup_shutdown_s": round(total - inner["command_s"], 2),
        "cpu_s": round(inner["cpu_s"], 2),
        "children_cpu_s": round(inner["children_cpu_s"], 2),
        "exit_code": inner["exit_code"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", type=Path, default=ROOT / "examples" / "swap8.yaml")
    parser.add_argument("--repeats", type=int, default=2, help="warm runs (the best is printed)")
    parser.add_argument(
        "--cold-repeats", type=int, default=1,
        help="cold runs, each after clearing the caches (the best is printed, all in cold_runs_s)",
    )  # fmt: skip
    args = parser.parse_args()
    machine = {"python": platform.python_version(), "cpus": os.cpu_count(),
               "load_1min": round(os.getloadavg()[0], 2)}  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        # a new folder per run: in the same folder every stage would be reused ("reuse" below)
        colds = []
        for k in range(max(1, args.cold_repeats)):
            cleared = clear_numba_cache()
            colds.append(run_case(args.mission, Path(tmp) / f"cold{k}"))
        cold = min(colds, key=lambda r: r["total_s"])
        print(json.dumps({"case": "cold", "mission": args.mission.name,
                          "cache_files_cleared": cleared, **cold,
                          "cold_runs_s": [r["total_s"] for r in colds], **machine}))  # fmt: skip
        warm = min((run_case(args.mission, Path(tmp) / f"warm{k}") for k in range(args.repeats)),
                   key=lambda r: r["total_s"])  # fmt: skip
        print(json.dumps({"case": "warm", "mission": args.mission.name, **warm, **machine}))
        reuse = run_case(args.mission, Path(tmp) / "cold0")  # every stage's inputs unchanged
        print(json.dumps({"case": "reuse", "mission": args.mission.name, **reuse, **machine}))


if __name__ == "__main__":
    main()
