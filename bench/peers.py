"""Side by side: fleetsync's 1 kHz closed loop and crazyflow 0.4.0's compiled JAX batch.

One JSON line per (tool, size), the sizes interleaved (for each size, both tools, in an order
that alternates from one size to the next), each tool in a fresh process:

- ``fleetsync``: :func:`fleetsync.mission.closed_loop.simulate_closed_loop` on the ring case of
  ``bench/simulate.py`` (n vehicles on a circle of 28.3 m, each to the antipodal point on a
  degree-8 Bezier path in 8.8 s): the SE(3) rigid body of each vehicle (RK4 at 1 kHz, float64),
  the geometric controller with rotor saturation and random input disturbances, the range
  network (20 m, :class:`fleetsync.coordination.networks.RangeLimited`) and law (20) on its
  links, logged at 100 Hz (adjacency included); one thread.
- ``crazyflow``: ``crazyflow.Sim`` with ``Dynamics.first_principles`` (rigid body with rotor
  forces and torques of the Crazyflie cf21B_500 model, quaternion attitude), ``Control.state``
  (its Mellinger state and attitude controllers and the force-torque-to-rotor mapping, all at
  1 kHz) and ``Integrator.rk4`` at 1 kHz, in JAX's default float32, one world of n drones
  compiled by XLA (``Sim.step(n_steps)`` is one ``jax.lax.scan``), each drone holding a hover
  set-point at its start; no network, no coordination. XLA may use every core.

fleetsync is timed with its log at ``--log-dt`` intervals: 0.01 s (what a mission logs: every
vehicle's state and the n x n links 100 times a second; at 1024 vehicles the links alone are
1 MB a sample, and the kernel zeroing the log's fresh pages is part of the loop's CPU time) and
1 s (the loop with almost no log, as crazyflow, which records nothing). crazyflow's
``log_dt_s`` is not used.

Fields: ``us_per_vehicle_step`` (wall) and ``cpu_us_per_vehicle_step`` (CPU of the whole
process, every thread) of the best of ``--repeats`` timed runs of ``--seconds`` simulated
seconds after a warm-up (numba's cache load, XLA's compilation), ``warmup_s``, ``model``,
``load_average_1min``.

crazyflow is installed in a virtual environment of its own, never in the project's: by
default ``~/.cache/fleetsync-bench/crazyflow-venv``, created and filled with
``pip install crazyflow==0.4.0`` (which brings JAX for the CPU) on the first run.

Usage::

    python bench/peers.py [--sizes 8 32 64 256 1024] [--seconds 3] [--repeats 2]
                          [--tools fleetsync crazyflow] [--venv PATH] [--log-dt 0.01 1.0]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

CRAZYFLOW = "crazyflow==0.4.0"
DEFAULT_VENV = Path.home() / ".cache" / "fleetsync-bench" / "crazyflow-venv"
HERE = Path(__file__).resolve()

FLEETSYNC_MODEL = (
    "SE(3) rigid body (RK4, 1 kHz, float64) + geometric controller + rotor saturation + "
    "random input disturbance + range network 20 m + law (20), ring of n to antipodes"
)
CRAZYFLOW_MODEL = (
    "first_principles rigid body (cf21B_500, RK4, 1 kHz, float32) + Mellinger state/attitude "
    "controller + force-torque to rotor velocities, hover set-points; no network, no law"
)


def _venv_python(venv: Path) -> Path:
    """The virtual environment's interpreter, the environment created and crazyflow installed
    into it first if its interpreter cannot import crazyflow."""
    python = venv / "bin" / "python"
    if python.exists():
        probe = subprocess.run([python, "-c", "import crazyflow"], capture_output=True)
        if probe.returncode == 0:
            return python
    venv.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run([python, "-m", "pip", "install", "-q", CRAZYFLOW], check=True)
    return python


def _timed(run, repeats):
    """Best wall and CPU (s) of ``repeats`` calls of run() -> (wall_s, cpu_s)."""
    results = [run() for _ in range(repeats)]
    return min(r[0] for r in results), min(r[1] for r in results)


def _fleetsync(n: int, seconds: float, repeats: int, log_dt_s: float) -> dict:
    import importlib.util

    import numpy as np

    from fleetsync.coordination.networks import RangeLimited
    from fleetsync.following import random_disturbance
    from fleetsync.mission.closed_loop import ClosedLoopOptions, SE3Follower, simulate_closed_loop

    spec = importlib.util.spec_from_file_location("simulate_bench", HERE.parent / "simulate.py")
    assert spec is not None and spec.loader is not None
    simulate_bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(simulate_bench)
    angle = 2 * np.pi * np.arange(n) / n
    ring = np.column_stack([28.3 * np.cos(angle), 28.3 * np.sin(angle), np.full(n, 10.0)])
    trajectories = simulate_bench._paths(ring, 8.8)
    gamma0 = np.zeros(n)
    gamma0[::4] = 0.2
    offsets = np.zeros((n, 3))
    offsets[-1] = [-3.0, 2.0, 0.0]
    disturbance = random_disturbance(
        n, 1.0, [0.02, 0.02, 0.005], duration_s=seconds + 1.0, period_s=0.5, seed=7
    )
    options = ClosedLoopOptions(
        duration_s=seconds, a=1.5, b=3.6, delta=3.0, gamma0=gamma0, dt_s=1e-3, log_dt_s=log_dt_s,
        follower=SE3Follower(disturbance=disturbance, position_offset_m=offsets),
    )  # fmt: skip
    network = RangeLimited(20.0)
    start = time.perf_counter()
    log = simulate_closed_loop(trajectories, network, options)
    warmup_s = time.perf_counter() - start

    def run():
        out = simulate_closed_loop(trajectories, network, options)
        return out.wall_time_s, out.cpu_time_s

    wall, cpu = _timed(run, repeats)
    steps = round(log.t[-1] / log.dt_s)
    return {
        "steps": steps,
        "warmup_s": round(warmup_s, 2),
        "wall_s": wall,
        "cpu_s": cpu,
        "model": FLEETSYNC_MODEL,
        "log_dt_s": log_dt_s,
        "mean_link_fraction": round(float(log.adjacency.mean()) * n / max(n - 1, 1), 3),
        "numba": __import__("numba").__version__,
    }


def _crazyflow(n: int, seconds: float, repeats: int, log_dt_s: float) -> dict:
    import crazyflow  # sets SCIPY_ARRAY_API before anything imports scipy
    import jax
    import numpy as np
    from crazyflow import Control, Dynamics, Sim
    from crazyflow.sim.integration import Integrator

    start = time.perf_counter()
    sim = Sim(
        n_worlds=1, n_drones=n, dynamics=Dynamics.first_principles, control=Control.state,
        integrator=Integrator.rk4, freq=1000, state_freq=1000, attitude_freq=1000,
        force_torque_freq=1000, device="cpu",
    )  # fmt: skip
    sim.reset()
    command = np.zeros((1, n, 16), dtype=np.float32)
    command[..., :3] = np.asarray(sim.data.states.pos)  # hover where each drone starts
    command[..., :3] += np.array([0.0, 0.0, 0.5], dtype=np.float32)
    command[..., 12] = 1.0  # identity quaternion (x, y, z, w): yaw 0
    sim.state_control(command)
    chunk = 1000  # steps per compiled scan: Sim.step compiles once per n_steps
    chunks = max(1, round(seconds * 1000 / chunk))
    for _ in range(2):  # the first call compiles; the second lets the data's types settle
        sim.step(chunk)
        jax.block_until_ready(sim.data.states.pos)
    warmup_s = time.perf_counter() - start

    def run():
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for _ in range(chunks):
            sim.step(chunk)
        jax.block_until_ready(sim.data.states.pos)
        return time.perf_counter() - wall0, time.process_time() - cpu0

    wall, cpu = _timed(run, repeats)
    height = np.asarray(sim.data.states.pos)[0, :, 2]
    return {
        "steps": chunks * chunk,
        "warmup_s": round(warmup_s, 2),
        "wall_s": wall,
        "cpu_s": cpu,
        "model": CRAZYFLOW_MODEL,
        "crazyflow": crazyflow.__version__,
        "jax": jax.__version__,
        "hover_height_range_m": [round(float(height.min()), 3), round(float(height.max()), 3)],
    }


def _worker(tool: str, n: int, seconds: float, repeats: int, log_dts: list[float]) -> None:
    measure = _fleetsync if tool == "fleetsync" else _crazyflow
    for log_dt_s in log_dts if tool == "fleetsync" else log_dts[:1]:
        out = measure(n, seconds, repeats, log_dt_s)
        per = out["steps"] * n
        line = {
            "tool": tool,
            "n": n,
            "us_per_vehicle_step": round(out.pop("wall_s") / per * 1e6, 3),
            "cpu_us_per_vehicle_step": round(out.pop("cpu_s") / per * 1e6, 3),
            **out,
            "load_average_1min": round(os.getloadavg()[0], 2),
        }
        print(json.dumps(line), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[8, 32, 64, 256, 1024])
    parser.add_argument("--seconds", type=float, default=3.0, help="simulated seconds timed")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--tools", nargs="*", default=["fleetsync", "crazyflow"])
    parser.add_argument("--venv", type=Path, default=DEFAULT_VENV)
    parser.add_argument(
        "--log-dt", type=float, nargs="*", default=[0.01, 1.0],
        help="fleetsync's log intervals (s), one line each",
    )  # fmt: skip
    parser.add_argument("--worker", choices=["fleetsync", "crazyflow"], help=argparse.SUPPRESS)
    parser.add_argument("--n", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker is not None:
        _worker(args.worker, args.n, args.seconds, args.repeats, args.log_dt)
        return
    pythons = {"fleetsync": Path(sys.executable)}
    if "crazyflow" in args.tools:
        pythons["crazyflow"] = _venv_python(args.venv)
    env = os.environ | {"OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1")}
    for k, n in enumerate(args.sizes):
        order = args.tools if k % 2 == 0 else args.tools[::-1]
        for tool in order:
            cmd = [str(pythons[tool]), str(HERE), "--worker", tool, "--n", str(n),
                   "--seconds", str(args.seconds), "--repeats", str(args.repeats),
                   "--log-dt", *map(str, args.log_dt)]  # fmt: skip
            done = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=HERE.parent)
            lines = [s for s in done.stdout.splitlines() if s.startswith("{")]
            if done.returncode != 0 or not lines:
                error = done.stderr.strip().splitlines()[-1:] or ["no output"]
                print(json.dumps({"tool": tool, "n": n, "error": error[0]}), flush=True)
                continue
            for line in lines:
                print(line, flush=True)


if __name__ == "__main__":
    sys.exit(main())
