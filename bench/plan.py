"""Planner benchmark: one JSON line per case (swap8, and rings of N vehicles).

    python bench/plan.py                 # swap8, ring8, ring16, ring32, ring64
    python bench/plan.py --quick         # swap8 and ring8
    python bench/plan.py --cases ring16  # chosen cases

ringN: N vehicles on a circle of radius 2N m at 10 m height, each flying to the antipodal
point, E = 1 m, swap8's limits (v_d in [0.5, 10] m/s, a_d,max = 5 m/s^2) and objective
(energy), with a fixed final time that scales with the radius: t* = 8.8 s * 2N / 20.
The figures: build and solve time of the NLP (s), IPOPT iterations, constraint count,
lazy rounds, certification time (s) and the certified tightness (min separation / E).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mission.loader import load_mission  # noqa: E402
from mission.translate import planning_problem  # noqa: E402
from planner import PlanningProblem, plan  # noqa: E402
from verify.plan_check import certify_plan  # noqa: E402


def ring_problem(n: int) -> PlanningProblem:
    radius = 2.0 * n
    angles = 2 * np.pi * np.arange(n) / n
    starts = np.stack([radius * np.cos(angles), radius * np.sin(angles), np.full(n, 10.0)], 1)
    return PlanningProblem(
        names=tuple(f"uav{i + 1}" for i in range(n)),
        starts=starts,
        goals=starts * np.array([-1.0, -1.0, 1.0]),
        v_min=np.full(n, 0.5),
        v_max=np.full(n, 10.0),
        a_max=np.full(n, 5.0),
        clearance=1.0,
        degree=8,
        t_final=8.8 * radius / 20.0,
        objective="energy",
    )


def run_case(name: str, problem: PlanningProblem) -> dict:
    t0 = time.perf_counter()
    result = plan(problem)
    t1 = time.perf_counter()
    cert = certify_plan(
        result.trajectories,
        v_min=problem.v_min,
        v_max=problem.v_max,
        a_max=problem.a_max,
        clearance=problem.clearance,
        geofence=problem.geofence,
        names=problem.names,
    )
    t2 = time.perf_counter()
    s = result.stats
    return {
        "case": name,
        "n": problem.n,
        "degree": problem.degree,
        "t_final_s": float(result.t_final.max()),
        "objective": problem.objective,
        "clearance_m": problem.clearance,
        "build_time_s": round(s.build_time_s, 4),
        "solve_time_s": round(s.solve_time_s, 4),
        "plan_time_s": round(t1 - t0, 4),
        "certify_time_s": round(t2 - t1, 4),
        "total_time_s": round(t2 - t0, 4),
        "ipopt_iterations": s.iterations,
        "n_constraints": s.n_constraints,
        "n_variables": s.n_variables,
        "lazy_rounds": s.n_pair_rounds,
        "status": s.status,
        "feasible": cert.feasible,
        "tightness": round(float(cert.tightness), 5),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only swap8 and ring8")
    parser.add_argument("--cases", nargs="*", help="e.g. swap8 ring16")
    args = parser.parse_args()
    cases = args.cases or (["swap8", "ring8"] if args.quick else
                           ["swap8", "ring8", "ring16", "ring32", "ring64"])  # fmt: skip
    for name in cases:
        if name == "swap8":
            problem = planning_problem(load_mission(ROOT / "examples" / "swap8.yaml"))
        elif name.startswith("ring"):
            problem = ring_problem(int(name[4:]))
        else:
            raise SystemExit(f"unknown case {name!r}")
        print(json.dumps(run_case(name, problem)), flush=True)


if __name__ == "__main__":
    main()
