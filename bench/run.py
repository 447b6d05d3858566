"""Wall and CPU time of the everyday commands, cold and warm, and where a ``run``'s time goes.

Each case runs the command in a fresh Python process, as a user would; one JSON line per case
(``--cases``, default all but ``npz``):

- ``cold``: ``fleetsync run`` of the mission (``--mission``, default the main example
  ``examples/swap8-certified.yaml``) after the numba on-disk caches of the kernels
  (``__pycache__/*.nbi``, ``*.nbc`` under following/, mission/, coordination/, planner/,
  verify/, geometry/) are deleted, as after a fresh install: numba compiles every kernel the
  run needs;
- ``warm``: the same command into a new folder (best of ``--repeats``), the kernels loaded
  from the cache;
- ``reuse``: the same command again into a folder it has written, so that every stage's inputs
  are unchanged and every stage is reused (best of ``--repeats``);
- ``validate``: ``fleetsync validate`` of the mission, and ``help``: ``fleetsync --help``, each
  the installed console script (best of ``--repeats``), with ``total_s`` and ``total_cpu_s``
  only;
- ``npz``: writing ``sim.npz`` of a 49-vehicle flight (a ring of 49 SE(3) vehicles at 1 kHz,
  logged at 100 Hz for ``--npz-duration`` simulated seconds) with ``np.savez`` and with
  ``np.savez_compressed``: ``write_s`` and ``write_cpu_s``, ``read_s`` (``np.load`` of every
  array, as the viewer reads it), ``size_mb``.

The process imports what ``fleetsync run`` imports, in the same order: the CLI first, each
stage's libraries in that stage, so that a cold run starts compiling as early as the command
does. Fields: ``total_s`` (the process, start to exit, as the user waits); ``imports_s`` (all
the time spent in import statements, wherever they ran: the CLI's, and numpy, scipy, cvxpy,
casadi, matplotlib, numba inside the stages); the stages ``plan_s``, ``certify_s``,
``simulate_s`` as the CLI times them, and any other stage it times (``rho_s``: the flights
that bound the tracking error in a safety chain's rounds), each with the imports it does
(``simulate_s`` includes ``numba_s``, the loop's compilation or cache load, the wait for the
background compilation of a cold cache, and the verdict); ``figures_s`` (the command's time on the PNGs: handing each
to the figure process of ``mission.figureproc`` after its stage, and waiting for that process
at the end; or drawing them, without it); ``other_s`` (the command beyond its stages and
figures: tables, report, files); ``startup_shutdown_s`` (interpreter start, the CLI's import
and exit: the process beyond the command); ``cpu_s`` and ``children_cpu_s`` (CPU time of the
process and of the processes it waited for, the figure process and a cold cache's
compilation: less sensitive to a shared machine than the wall times); ``total_cpu_s`` (the
same, measured from outside: the process start to exit and every child). ``exit_code``
is the command's: 0 for the main example; with ``--mission examples/swap8.yaml`` (the paper's
scenario, whose flight breaks the vehicles' limits) 3, after writing every file.

Every command runs with Python's bytecode cache as a user's install has it (``child_env``:
``PYTHONDONTWRITEBYTECODE`` is dropped), and the best of the repeats is taken, so the
first repeat writes what the others read.

The machine is shared: run it when it is quiet, and read the numbers as such (each line
holds the load average, ``load_1min``). Usage::

    python bench/run.py [--repeats 2] [--cold-repeats 1] [--mission examples/swap8-certified.yaml]
                        [--cases cold warm reuse validate help npz] [--npz-duration 30]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
KERNEL_PACKAGES = ("following", "mission", "coordination", "planner", "verify", "geometry")

# Runs in the fresh process: times the imports, the command and its figures.
DRIVER = r"""
import builtins, io, json, resource, sys, time
t0 = time.perf_counter()
# Imports are timed where they happen (the CLI imports each stage's libraries in that stage):
# the outermost import statements, summed. The closed loop is wrapped once
# fleetsync.mission.closed_loop is imported, to read the loop's compilation time (the
# simulation stage imports simulate_closed_loop from it when it flies).
imports = [0.0]
depth = [0]
numba = [0.0]
real_import = builtins.__import__
LOOP = "fleetsync.mission.closed_loop"
def wrap_simulation():
    loop = sys.modules[LOOP]
    inner = loop.simulate_closed_loop
    def timed_sim(*a, **k):
        log = inner(*a, **k)
        numba[0] += log.compile_time_s
        return log
    loop.simulate_closed_loop = timed_sim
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
        if not wrap_simulation.done and LOOP in sys.modules:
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


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


STAGES = ("plan", "certify", "simulate")


def child_env() -> dict[str, str]:
    """The commands' environment: this one, the tree first on the path, bytecode cached.

    ``PYTHONDONTWRITEBYTECODE`` is dropped: a user's install reads its compiled modules
    (pip compiles them on install; an editable install writes them on the first import),
    while with the variable set (as in the development machine's environment) every process
    compiled fleetsync's sources again, about 0.2 s of a reused ``run`` there.
    """
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def run_case(mission: Path, out: Path) -> dict:
    env = child_env()
    cpu0 = _children_cpu()
    start = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-c", DRIVER, str(mission), str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
    )
    total = time.perf_counter() - start
    total_cpu = _children_cpu() - cpu0
    if r.returncode != 0:
        raise SystemExit(f"driver failed ({r.returncode}):\n{r.stderr}")
    inner = json.loads(r.stdout.strip().splitlines()[-1])
    stages = inner["stages"]
    # the figures are written after the stages (write_plan, write_certificate, ...)
    accounted = sum(stages.values()) + inner["figures_s"]
    return {
        "total_s": round(total, 2),
        "total_cpu_s": round(total_cpu, 2),
        "imports_s": round(inner["imports_s"], 2),
        "plan_s": round(stages.get("plan", 0.0), 2),
        "certify_s": round(stages.get("certify", 0.0), 2),
        "simulate_s": round(stages.get("simulate", 0.0), 2),
        # any other stage the command timed (e.g. "rho": the flights of a safety chain's rho)
        **{f"{k}_s": round(v, 2) for k, v in stages.items() if k not in STAGES},
        "numba_s": round(inner["numba_s"], 2),
        "figures_s": round(inner["figures_s"], 2),
        "other_s": round(inner["command_s"] - accounted, 2),
        "startup_shutdown_s": round(total - inner["command_s"], 2),
        "cpu_s": round(inner["cpu_s"], 2),
        "children_cpu_s": round(inner["children_cpu_s"], 2),
        "exit_code": inner["exit_code"],
    }


def console_script() -> list[str]:
    """The installed ``fleetsync`` script (next to this Python), or ``python -m`` its module."""
    script = Path(sys.executable).with_name("fleetsync")
    if script.exists():
        return [str(script)]
    return [sys.executable, "-m", "fleetsync.mission.cli"]


def command_case(args: list[str]) -> dict:
    """One run of ``fleetsync ARGS``: wall and CPU time (the process and its children)."""
    env = child_env()
    cpu0 = _children_cpu()
    start = time.perf_counter()
    r = subprocess.run(console_script() + args, capture_output=True, cwd=ROOT, env=env)
    total = time.perf_counter() - start
    return {"total_s": round(total, 3), "total_cpu_s": round(_children_cpu() - cpu0, 3),
            "exit_code": r.returncode}  # fmt: skip


def best(cases: list[dict]) -> dict:
    """The fastest of repeated runs, with every run's wall time beside it."""
    out = min(cases, key=lambda r: r["total_s"])
    return {**out, "runs_s": [r["total_s"] for r in cases]}


def flight_log_arrays(n: int, duration_s: float) -> dict[str, np.ndarray]:
    """The arrays of ``sim.npz`` (``mission.simulate.sim_arrays``) for a ring of n SE(3) vehicles.

    The flight of ``bench/simulate.py``'s ``ring{n}`` (each vehicle to the antipodal point in
    8.8 s over a 20 m range network, random disturbances), flown for ``duration_s`` at 1 kHz and
    logged at 100 Hz, as ``fleetsync run`` logs it.
    """
    sys.path.insert(0, str(ROOT / "bench"))
    from simulate import _paths  # the bench's own paths

    from fleetsync.coordination.networks import RangeLimited
    from fleetsync.following import random_disturbance
    from fleetsync.mission.closed_loop import ClosedLoopOptions, SE3Follower, simulate_closed_loop
    from fleetsync.mission.simulate import sim_arrays

    angles = 2 * np.pi * np.arange(n) / n
    starts = np.stack([28.3 * np.cos(angles), 28.3 * np.sin(angles), np.full(n, 10.0)], axis=1)
    gamma0 = np.where(np.arange(n) % 4 == 0, 0.2, 0.0)
    disturbance = random_disturbance(
        n, 1.0, [0.02, 0.02, 0.005], duration_s=duration_s + 1.0, period_s=0.5, seed=7
    )
    options = ClosedLoopOptions(
        follower=SE3Follower(disturbance=disturbance), duration_s=duration_s, a=1.5, b=3.6,
        delta=3.0, gamma0=gamma0, dt_s=1e-3, log_dt_s=0.01,
    )  # fmt: skip
    log = simulate_closed_loop(_paths(starts, 8.8), RangeLimited(20.0), options)
    names = SimpleNamespace(names=[f"uav{i + 1}" for i in range(n)])
    return sim_arrays(names, log)  # type: ignore[arg-type]


def npz_cases(n: int, duration_s: float, repeats: int, folder: Path) -> list[dict]:
    """``np.savez`` against ``np.savez_compressed`` on one flight's arrays (best of repeats)."""
    arrays = flight_log_arrays(n, duration_s)
    raw_mb = sum(a.nbytes for a in arrays.values()) / 1e6
    out = []
    for name, save in (("savez", np.savez), ("savez_compressed", np.savez_compressed)):
        path = folder / f"{name}.npz"
        runs = []
        for _ in range(max(1, repeats)):
            cpu, start = time.process_time(), time.perf_counter()
            with path.open("wb") as handle:  # as RunFolder.write_npz writes it
                save(handle, allow_pickle=True, **arrays)
            write = (time.perf_counter() - start, time.process_time() - cpu)
            cpu, start = time.process_time(), time.perf_counter()
            with np.load(path, allow_pickle=True) as data:
                for key in data.files:
                    data[key]
            read = (time.perf_counter() - start, time.process_time() - cpu)
            runs.append((write, read))
        write, read = min(runs)
        out.append({
            "case": f"npz_{name}", "vehicles": n, "simulated_s": duration_s,
            "samples": int(arrays["t"].size), "arrays_mb": round(raw_mb, 1),
            "size_mb": round(path.stat().st_size / 1e6, 2),
            "write_s": round(write[0], 3), "write_cpu_s": round(write[1], 3),
            "read_s": round(read[0], 3), "read_cpu_s": round(read[1], 3),
        })  # fmt: skip
    return out


CASES = ("cold", "warm", "reuse", "validate", "help", "npz")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", type=Path, default=ROOT / "examples" / "swap8-certified.yaml")
    parser.add_argument("--repeats", type=int, default=2,
                        help="warm, reuse, validate and help runs (the best is printed)")  # fmt: skip
    parser.add_argument(
        "--cold-repeats", type=int, default=1,
        help="cold runs, each after clearing the caches (the best is printed, all in cold_runs_s)",
    )  # fmt: skip
    parser.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES[:-1]))
    parser.add_argument("--npz-vehicles", type=int, default=49)
    parser.add_argument("--npz-duration", type=float, default=30.0, help="simulated s")
    args = parser.parse_args()
    repeats = max(1, args.repeats)

    def machine() -> dict:
        return {"python": platform.python_version(), "cpus": os.cpu_count(),
                "load_1min": round(os.getloadavg()[0], 2)}  # fmt: skip

    mission = {"mission": args.mission.name}
    with tempfile.TemporaryDirectory() as tmp:
        # a new folder per run: in the same folder every stage would be reused ("reuse" below)
        if "cold" in args.cases:
            colds = []
            for k in range(max(1, args.cold_repeats)):
                cleared = clear_numba_cache()
                colds.append(run_case(args.mission, Path(tmp) / f"cold{k}"))
            cold = min(colds, key=lambda r: r["total_s"])
            print(json.dumps({"case": "cold", **mission, "cache_files_cleared": cleared, **cold,
                              "cold_runs_s": [r["total_s"] for r in colds],
                              "cold_runs_cpu_s": [r["total_cpu_s"] for r in colds],
                              **machine()}), flush=True)  # fmt: skip
        if "warm" in args.cases or "reuse" in args.cases:
            warm = best([run_case(args.mission, Path(tmp) / f"warm{k}") for k in range(repeats)])
            if "warm" in args.cases:
                print(json.dumps({"case": "warm", **mission, **warm, **machine()}), flush=True)
        if "reuse" in args.cases:
            # into a folder written above: every stage's inputs unchanged
            reuse = best([run_case(args.mission, Path(tmp) / "warm0") for _ in range(repeats)])
            print(json.dumps({"case": "reuse", **mission, **reuse, **machine()}), flush=True)
        if "validate" in args.cases:
            validate = best([command_case(["validate", str(args.mission)]) for _ in range(repeats)])
            print(json.dumps({"case": "validate", **mission, **validate, **machine()}), flush=True)
        if "help" in args.cases:
            shown = best([command_case(["--help"]) for _ in range(repeats)])
            print(json.dumps({"case": "help", **shown, **machine()}), flush=True)
        if "npz" in args.cases:
            for line in npz_cases(args.npz_vehicles, args.npz_duration, repeats, Path(tmp)):
                print(json.dumps({**line, **machine()}), flush=True)


if __name__ == "__main__":
    main()
