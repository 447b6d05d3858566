"""Benchmark of the full-state coordination certificate (bisection included), one JSON line per case.

Periodic switching schedules with K intervals (K knots: the switching times) among random
graphs (edge probability 0.3, every 10th interval a blackout with no links), durations drawn
in [0.05, 0.2] s, gains a = 1.5, b = 3.6 (the paper's); a commuting family (all-to-all
with blackouts) to show the eigen-structure split; and a lossy all-to-all network of 36
vehicles (each link kept with probability 0.5, redrawn every 0.2 s: one 71-state block
with no symmetry, the largest dense case a show fleet meets; ``10x100-lossy``, a 10-vehicle lab on
such a network). ``100-all`` and ``256-all``: a show's all-to-all network held for 20 s (terminal
closure; ``*-all-120``: 120 s, the knots every 0.26-0.65 s that MAX_STEP_SPAN asks for); ``100x50-all`` and ``256x50-all``: all-to-all with blackouts, 50 intervals. Every
certificate is re-checked independently, the figures are those of the re-check: in block
coordinates when the Laplacians commute (``recheck_coordinates``: "blocks",
:mod:`fleetsync.verify.recheck_blocks`), else in the original ones. ``solve_cpu_s`` is the CPU
time beside ``solve_time_s``; ``peak_rss_mb`` the process's peak resident memory so far (run a
case alone, ``--cases 100-all``, for its own figure).

    python bench/certify.py                      # all cases, engine "auto"
    python bench/certify.py --engine lyapunov    # transition-matrix certificates only
    python bench/certify.py --cases 8x50 32x50   # a subset
    python bench/certify.py --cases 100-all      # one case per process: its own peak_rss_mb
    python bench/certify.py --cases swap8-stage  # the certify stage of a mission, as the CLI runs it
    python bench/certify.py --cases floquet-distribution --schedules 60
    python bench/certify.py --cases swap8-tune range12-tune   # certify --tune, goal < 20 s
    python bench/certify.py --cases paper-vb range6  # Section V-B and range6 through `run`
    python bench/certify.py --cases show100-stage    # the certify stage of a 100-drone show

``floquet-distribution``: certified rate / Floquet rate over random stable periodic
schedules (n in {4, 8, 12, 16}, 4-24 intervals of 0.05-0.4 s, edge probability 0.15-0.6,
10 % blackouts, a in [0.5, 3], b in [1, 12] log-uniform, seeds 0, 1, ...): median, 5 %
quantile, minimum and the share at least 0.95 of the kappa1-capped certificate (the one (21)
uses), and the same for the fastest rate certified (``best_*``: the certificate's envelope,
uncapped kappa1; the goal: 95 % of schedules at least 0.95).

Small dense LAPACK calls dominate; BLAS threads only cost on a loaded 2-core machine, so
OPENBLAS_NUM_THREADS defaults to 1 here (set it to override). solve_time_s is the wall time
of certify_full_state (problem construction, cvxpy compilation, all solves, re-check), not of
importing cvxpy. The script measures, it never asserts a time.

The ``*-stage`` cases time :func:`fleetsync.mission.certify.certify_mission` on an example mission
(planned once, untimed): QoS, the paper's chain, SDP (28), the full-state certificate and
(21), i.e. the "certify" stage that ``fleetsync certify`` reports (the stage limits BLAS to
one thread itself, so the environment does not change it), in wall and CPU seconds.

``paper-vb`` (``bench/missions/paper-vb.yaml``: Section V-B's range network, +-0.05 s of
initial gamma error), ``range6`` (``examples/range6.yaml``) and ``lab10``
(``bench/missions/lab10.yaml``: ten Crazyflies on a lossy radio, 59 loss draws certified in
each chain round) run ``fleetsync run`` whole into a temporary folder: ``promised`` (its exit 0), the row that certifies
(``guarantee_source``), the guaranteed and the flown separation beside E, the clearance
margin and the safety chain's rounds, the rounds of the flown reachable set's fixed point,
the stages' wall times as the command prints them, and ``total_s`` with ``total_cpu_s``
(this process and its children) beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Literal

# set before numpy is imported (the imports below are lazy for that reason)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

STAGES = {"swap8-stage": "examples/swap8.yaml"}
TUNE = ("swap8-tune", "range12-tune")
#: the certify stage of a generated show (``show_stage``): n drones, grid to a vertical ring
SHOWS = {"show100-stage": 100, "show256-stage": 256}
#: whole missions through ``fleetsync run`` (the safety chain's rounds included): range
#: networks whose links change, certified over the network that is flown (issue 30's goals)
MISSIONS = {
    "paper-vb": "bench/missions/paper-vb.yaml",
    "range6": "examples/range6.yaml",
    "lab10": "bench/missions/lab10.yaml",
}


def range12_mission():  # -> Mission
    """12 vehicles on a 16 m circle swap to the antipodal point, range network R = 20 m."""
    import math

    from fleetsync.mission.loader import mission_from_dict

    vehicles = []
    for i in range(12):
        th = 2 * math.pi * i / 12
        start = [16 * math.cos(th), 16 * math.sin(th), 5.0 + 0.5 * (i % 3)]
        goal = [-start[0], -start[1], start[2]]
        vehicles.append({"name": f"v{i}", "start": start, "goal": goal})
    return mission_from_dict(
        {
            "name": "range12",
            "vehicles": vehicles,
            "vehicle_defaults": {
                "limits": {"v_min": 0.0, "v_max": 14.0, "a_max": 12.0},
                "planning_limits": {"v_min": 0.5, "v_max": 10.0, "a_max": 5.0},
            },
            "clearance": 1.0,
            "planner": {"degree": 7, "final_time": {"type": "fixed", "value": 12.0}},
            "coordination": {"initial_gamma": {"v0": 0.5}},
            "network": {"type": "range", "range_m": 20.0, "qos_window_s": 1.0},
        }
    )


CASES = {
    "8x50": (8, 50, "random"),
    "16x50": (16, 50, "random"),
    "32x50": (32, 50, "random"),
    "32x10": (32, 10, "random"),
    "32x50-all": (32, 50, "all-to-all"),
    "36x100-lossy": (36, 100, "lossy"),
    "10x100-lossy": (10, 100, "lossy"),
    "100-all": (100, 20, "held"),  # held: the second number is the horizon (s)
    "256-all": (256, 20, "held"),
    "100-all-120": (100, 120, "held"),
    "256-all-120": (256, 120, "held"),
    "100x50-all": (100, 50, "all-to-all"),
    "256x50-all": (256, 50, "all-to-all"),
}


def schedule(n: int, k: int, kind: str, seed: int = 2015):  # -> LaplacianSchedule
    """Periodic switching schedule with k intervals (module docstring)."""
    import numpy as np

    from fleetsync.verify.certificate import LaplacianSchedule

    if kind == "held":  # a show's all-to-all network, held for k seconds (terminal closure)
        full = np.ones((2, n, n)) - np.eye(n)
        return LaplacianSchedule.from_samples(np.array([0.0, float(k)]), full, "terminal")
    rng = np.random.default_rng(seed)
    adj = np.empty((k, n, n))
    for s in range(k):
        if kind == "all-to-all":
            a = np.ones((n, n))
        else:
            a = np.triu((rng.random((n, n)) < (0.5 if kind == "lossy" else 0.3)).astype(float), 1)
            a = a + a.T
        adj[s] = 0.0 if s % 10 == 3 and kind != "lossy" else a
    steps = np.full(k, 0.2) if kind == "lossy" else rng.uniform(0.05, 0.2, k)
    times = np.concatenate([[0.0], np.cumsum(steps)])
    return LaplacianSchedule.from_adjacency(times, adj, "periodic")


def run(
    name: str,
    engine: Literal["auto", "sdp", "lyapunov"],
    form: Literal["sampled", "pwl"],
    kappa1_max: float,
) -> dict[str, object]:
    import resource

    from fleetsync.verify.sdp_full import certify_full_state

    n, k, kind = CASES[name]
    sched = schedule(n, k, kind)
    t0, c0 = time.perf_counter(), time.process_time()
    cert = certify_full_state(sched, 1.5, 3.6, engine=engine, form=form, kappa1_max=kappa1_max)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {
        "case": name,
        "n": n,
        "K": sched.num_intervals,
        "horizon_s": float(sched.switch_times[-1]),
        "network": kind,
        "form": cert.form,
        "engine": cert.engine,
        "block_sizes": list(cert.block_sizes),
        "solve_time_s": round(wall, 3),
        "solve_cpu_s": round(cpu, 3),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        "knot_intervals": int(cert.knot_times.size - 1),
        "recheck_coordinates": _recheck_coordinates(sched),
        "bisection_steps": cert.bisection_steps,
        "rate_certified_per_s": round(cert.rate, 5) if cert.valid else None,
        "floquet_rate_per_s": round(cert.floquet_rate, 5),
        "rate_fraction": round(cert.rate / cert.floquet_rate, 4) if cert.valid else None,
        "kappa1": round(cert.kappa1, 4) if cert.valid else None,
        "kappa1_cap": kappa1_max,
        "kappa2": round(cert.kappa2, 4) if cert.valid else None,
        "gain_form": cert.gain_form,
        "recheck_valid": cert.recheck.valid,
        "reason": cert.reason,
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
    }


def _recheck_coordinates(sched) -> str:  # sched: LaplacianSchedule
    """ "blocks" when the schedule's Laplacians commute (the re-check's own transform exists)."""
    try:
        from fleetsync.verify.recheck_blocks import block_transform
    except ImportError:  # a tree before the block re-check, measured for comparison
        return "original"
    return "original" if block_transform(sched, 1.5, 3.6) is None else "blocks"


def run_stage(name: str) -> dict[str, object]:
    from pathlib import Path

    from fleetsync.mission.certify import certify_mission
    from fleetsync.mission.loader import load_mission
    from fleetsync.mission.pipeline import plan_mission

    mission = load_mission(Path(__file__).resolve().parents[1] / STAGES[name])
    outcome = plan_mission(mission)
    planned = outcome.certificate.to_dict()["min_separation_lower_m"]
    t0, c0 = time.perf_counter(), time.process_time()
    cert = certify_mission(mission, list(outcome.plan.trajectories), planned_separation_m=planned)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    doc = cert.document
    return {
        "case": name,
        "n": doc["n_vehicles"],
        "stage_time_s": round(wall, 3),
        "stage_cpu_s": round(cpu, 3),
        "full_valid": doc["full_valid"],
        "rate_certified_per_s": doc["full_rate_per_s"],
        "rate_fraction": doc["full_rate_fraction_of_floquet"],
        "kappa1": doc["full_kappa1"],
        "kappa2": doc["full_kappa2"],
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
    }


def show_stage(name: str) -> dict[str, object]:
    """certify_mission of a generated show: n drones rest to rest from a grid 2.5 m apart at
    5 m to a vertical ring (spacing 2.5 m) in 20 s, all-to-all, ideal following with a declared
    rho of 0.01 m, gamma_1(0) = 0.01 s. The paths are straight degree-7 Bezier curves (the
    certify stage does not need the planner's: the bench times the certificate)."""
    import math
    import resource

    import numpy as np

    from fleetsync.geometry.trajectory import Trajectory
    from fleetsync.mission.certify import certify_mission
    from fleetsync.mission.loader import mission_from_dict

    n = SHOWS[name]
    side, radius = math.ceil(math.sqrt(n)), n * 2.5 / (2 * math.pi)
    vehicles = []
    for i in range(n):
        row, col = divmod(i, side)
        th = 2 * math.pi * i / n
        vehicles.append({
            "name": f"d{i:03d}",
            "start": [2.5 * (col - side / 2), 2.5 * (row - side / 2), 5.0],
            "goal": [radius * math.cos(th), 0.0, 30.0 + radius * math.sin(th)],
        })  # fmt: skip
    mission = mission_from_dict({
        "name": name,
        "vehicles": vehicles,
        "vehicle_defaults": {
            "limits": {"v_min": 0.0, "v_max": 12.0, "a_max": 10.0},
            "planning_limits": {"v_min": 0.0, "v_max": 8.0, "a_max": 4.0},
            "start_velocity": [0, 0, 0],
            "goal_velocity": [0, 0, 0],
        },
        "planner": {"final_time": {"type": "fixed", "value": 20.0}},
        "network": {"type": "all_to_all", "qos_window_s": 1.0},
        "coordination": {"initial_gamma": {"d000": 0.01}},
        "following": {"type": "ideal", "tracking_bound_m": 0.01},
    })  # fmt: skip
    share = np.array([0.0, 0.0, 0.0, 0.5, 0.5, 1.0, 1.0, 1.0])  # rest to rest, monotone
    paths = [
        Trajectory(np.array([0.0, 20.0]), (np.asarray(v.start) + share[:, None]
                                           * (np.asarray(v.goal) - np.asarray(v.start)))[None])
        for v in mission.vehicles
    ]  # fmt: skip
    t0, c0 = time.perf_counter(), time.process_time()
    cert = certify_mission(mission, paths, planned_separation_m=1.5)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    doc = cert.document
    return {
        "case": name,
        "n": n,
        "stage_time_s": round(wall, 3),
        "stage_cpu_s": round(cpu, 3),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "certified": doc["certified"],
        "guarantee_source": doc["guarantee_source"],
        "reach_max_gap_s": doc.get("reach_max_gap_s"),
        "full_valid": doc["full_valid"],
    }


def run_whole_mission(name: str) -> dict[str, object]:
    """``fleetsync run`` of ``MISSIONS[name]`` into a temporary folder (module docstring)."""
    import re
    import resource
    import tempfile
    from pathlib import Path

    from fleetsync import run_mission

    def cpu() -> float:
        own, kids = (
            resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
        )
        return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime

    path = Path(__file__).resolve().parents[1] / MISSIONS[name]
    with tempfile.TemporaryDirectory() as folder:
        t0, c0 = time.perf_counter(), cpu()
        result = run_mission(path, Path(folder) / "run")
        wall, used = time.perf_counter() - t0, cpu() - c0
    doc = result.certificate
    stages = re.search(r"stages: (.*)", result.log)
    return {
        "case": name,
        "n": doc.get("n_vehicles"),
        "promised": result.promised,
        "certified": doc.get("certified"),
        "guarantee_source": doc.get("guarantee_source"),
        "clearance_m": doc.get("clearance_m"),
        "guaranteed_separation_m": result.guaranteed_separation_m,
        "flown_separation_m": result.flown_separation_m,
        "clearance_margin_m": doc.get("clearance_margin_m"),
        "chain_rounds": doc.get("chain_rounds"),
        "flown_reachable_rounds": doc.get("reach_flown_rounds"),
        "stages": stages.group(1) if stages else None,
        "total_s": round(wall, 3),
        "total_cpu_s": round(used, 3),
        "reasons": list(result.reasons),
    }


def random_schedule(seed: int):  # -> (LaplacianSchedule, a, b)
    """A random periodic schedule of the engine-quality distribution (module docstring)."""
    import numpy as np

    from fleetsync.verify.certificate import LaplacianSchedule

    rng = np.random.default_rng(seed)
    n = int(rng.choice([4, 8, 12, 16]))
    k = int(rng.integers(4, 25))
    adj = np.empty((k, n, n))
    for s in range(k):
        a = np.triu((rng.random((n, n)) < rng.uniform(0.15, 0.6)).astype(float), 1)
        adj[s] = a + a.T
        if rng.random() < 0.1:
            adj[s] = 0.0  # a blackout
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.4, k))])
    a_gain = float(np.exp(rng.uniform(np.log(0.5), np.log(3.0))))
    b_gain = float(np.exp(rng.uniform(np.log(1.0), np.log(12.0))))
    return LaplacianSchedule.from_adjacency(times, adj, "periodic"), a_gain, b_gain


def run_distribution(count: int, engine: Literal["auto", "sdp", "lyapunov"]) -> dict[str, object]:
    """Certified rate / Floquet rate over ``count`` random stable schedules up to n = 16."""
    import numpy as np

    from fleetsync.verify.sdp_full import certify_full_state

    fractions: list[float] = []
    best: list[float] = []
    times: list[float] = []
    sizes: list[int] = []
    invalid = 0
    seed = 0
    while len(times) < count:
        sched, a, b = random_schedule(seed)
        seed += 1
        t0 = time.perf_counter()
        cert = certify_full_state(sched, a, b, engine=engine)
        if not cert.floquet_rate > 1e-9:
            continue  # not exponentially stable: nothing to certify
        times.append(time.perf_counter() - t0)
        sizes.append(sched.n)
        if cert.valid:
            fractions.append(cert.rate / cert.floquet_rate)
            best.append(cert.best_rate / cert.floquet_rate)
        else:
            invalid += 1
            fractions.append(0.0)
            best.append(0.0)
    frac = np.asarray(fractions)
    return {
        "case": "floquet-distribution",
        "engine": engine,
        "schedules": count,
        "n_values": sorted(set(sizes)),
        "invalid": invalid,
        "rate_fraction_median": round(float(np.median(frac)), 4),
        "rate_fraction_p05": round(float(np.quantile(frac, 0.05)), 4),
        "rate_fraction_min": round(float(frac.min()), 4),
        "share_at_least_0.95": round(float(np.mean(frac >= 0.95)), 4),
        "best_rate_fraction_median": round(float(np.median(best)), 4),
        "best_rate_fraction_min": round(float(np.min(best)), 4),
        "best_share_at_least_0.95": round(float(np.mean(np.asarray(best) >= 0.95)), 4),
        "goal": "best_share_at_least_0.95 >= 0.95",
        "time_median_s": round(float(np.median(times)), 3),
        "time_max_s": round(float(np.max(times)), 3),
    }


def run_tune(name: str) -> dict[str, object]:
    """certify_mission with --tune's search (mission planned once, untimed)."""
    from pathlib import Path

    from fleetsync.mission.certify import certify_mission
    from fleetsync.mission.loader import load_mission
    from fleetsync.mission.pipeline import plan_mission

    root = Path(__file__).resolve().parents[1]
    mission = (
        load_mission(root / STAGES["swap8-stage"]) if name == "swap8-tune" else range12_mission()
    )
    outcome = plan_mission(mission)
    planned = outcome.certificate.to_dict()["min_separation_lower_m"]
    t0, c0 = time.perf_counter(), time.process_time()
    cert = certify_mission(
        mission, list(outcome.plan.trajectories), planned_separation_m=planned, tune=True
    )
    doc = cert.document
    return {
        "case": name,
        "n": doc["n_vehicles"],
        "stage_time_s": round(time.perf_counter() - t0, 3),
        "stage_cpu_s": round(time.process_time() - c0, 3),
        "goal_s": 20.0,
        "objective": doc["tuned_objective"],
        "own_value": doc["tuned_own_value"],
        "tuned_value": doc["tuned_value"],
        "tuned_a": doc["tuned_a"],
        "tuned_b": doc["tuned_b"],
        "tuned_delta": doc["tuned_delta_m_per_s"],
        "evaluated": doc["tuned_evaluated"],
        "tuned_engine": doc["tuned_full_engine"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    every = [*CASES, *STAGES, *SHOWS, *TUNE, *MISSIONS, "floquet-distribution"]
    parser.add_argument("--cases", nargs="*", default=every, choices=every)
    parser.add_argument("--engine", default="auto", choices=["auto", "sdp", "lyapunov"])
    parser.add_argument("--form", default="sampled", choices=["sampled", "pwl"])
    parser.add_argument("--kappa1-max", type=float, default=10.0)
    parser.add_argument("--schedules", type=int, default=60, help="floquet-distribution size")
    args = parser.parse_args()
    import cvxpy  # noqa: F401  (import time, ~0.6 s, is not part of a certificate's cost)

    for name in args.cases:
        if name in STAGES:
            print(json.dumps(run_stage(name)), flush=True)
        elif name in TUNE:
            print(json.dumps(run_tune(name)), flush=True)
        elif name in MISSIONS:
            print(json.dumps(run_whole_mission(name)), flush=True)
        elif name in SHOWS:
            print(json.dumps(show_stage(name)), flush=True)
        elif name == "floquet-distribution":
            print(json.dumps(run_distribution(args.schedules, args.engine)), flush=True)
        else:
            print(json.dumps(run(name, args.engine, args.form, args.kappa1_max)), flush=True)


if __name__ == "__main__":
    main()
