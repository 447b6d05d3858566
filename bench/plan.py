"""Planner benchmark: one JSON line per case (swap8, rings, and the hard cases users fly).

    python bench/plan.py                 # swap8, ring8, ring16, ring32, ring64
    python bench/plan.py --hard          # circle-antipodal 16-128 (planar, 3-D), show25, clutter12, lab16-3d
    python bench/plan.py --cases dense-cluster10   # 10 vehicles through a dense obstacle cluster
    python bench/plan.py --quick         # swap8 and ring8 (CI smoke)
    python bench/plan.py --scale         # sphere-swap40, circle-antipodal64/128-3d, show-sphere256/1000
    python bench/plan.py --cases ring16 circle-antipodal64-3d show25   # chosen cases
    python bench/plan.py --repeat 3      # each case three times (the machine is shared)

Cases (planner.scenarios): swap8 of the paper as examples/swap8.yaml states it (a test keeps
the two equal): fixed t* = 9.74 s, so that the fleet arrives at 8.8 s after its gamma offsets,
energy, degree 8, planar at 10 m; and ringN, N vehicles on a circle of radius 2N m at 10 m
height, each flying to the antipodal point, E = 1 m, swap8's limits (v_d in [0.5, 10] m/s,
a_d,max = 5 m/s^2) and objective, t* = 8.8 s * 2N / 20. Every line prints its settings and: the
NLP build and IPOPT solve time (s, summed over the lazy rounds), the planner's wall time, IPOPT
iterations, constraint rows and variables of the last round, lazy rounds, pairs with clearance
rows, the certification time of verify.plan_check.certify_plan (s) and its verdict and
tightness (certified minimum separation / E). The hard cases (planner.scenarios:
circle-antipodalN[-3d], show25, clutter12, lab16-3d; dense-clusterN of planner.dense_scenarios:
N vehicles through a dense cluster of 19 spheres, boxes and cylinders, which the routed initial
guess of planner.route threads) and ring64 print their goal beside the figures
(``goal_s``, plan + certify wall time; ``goal_cpu_s``, CPU time, for the shows) and
``goal_met`` (certified and within the goal). The scale cases of issue 31 (``--scale``):
sphere-swapN (N vehicles on a sphere to their antipodes, hover to hover) and show-sphereN
(N drones from launch pads to a sphere at minimum time) of planner.scenarios.
``total_cpu_s`` is the process's CPU time for the same span: on a machine shared with other
jobs it moves much less than the wall time (IPOPT and MUMPS run in this process, one BLAS
thread). Figures only: nothing is asserted.

OpenBLAS threads are set to 1 unless OPENBLAS_NUM_THREADS is set: on this 2-core machine
shared with other jobs, the threaded BLAS inside MUMPS spent most of its time spinning.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fleetsync.planner import PlanningProblem, plan  # noqa: E402
from fleetsync.planner.scenarios import (  # noqa: E402
    certify_arguments,
    circle_antipodal_problem,
    cluttered_problem,
    lab_swap_problem,
    ring_problem,
    show_sphere_problem,
    show_transition_problem,
    sphere_swap_problem,
    swap8_problem,
)
from fleetsync.verify.plan_check import certify_plan  # noqa: E402

ALL_CASES = ("swap8", "ring8", "ring16", "ring32", "ring64")
QUICK_CASES = ("swap8", "ring8")
HARD_CASES = (
    *(f"circle-antipodal{n}" for n in (16, 32, 64, 128)),
    *(f"circle-antipodal{n}-3d" for n in (16, 32, 64, 128)),
    "show25",
    "clutter12",
    "lab16-3d",
)
# plan + certify wall time to reach on the 2-core machine, s (issue 17; the 3-D fleets and
# sphere-swap40 issue 31's)
GOALS_S = {
    "ring64": 10.0,
    "circle-antipodal64": 30.0,
    "circle-antipodal64-3d": 20.0,
    "circle-antipodal128": 120.0,
    "circle-antipodal128-3d": 60.0,
    "show25": 3.0,
    "sphere-swap40": 20.0,
}
# issue 31's scale goals
SCALE_CASES = (
    "sphere-swap40",
    "circle-antipodal64-3d",
    "circle-antipodal128-3d",
    "show-sphere256",
    "show-sphere1000",
)
# plan + certify CPU time to reach, s (issue 31: the shows)
GOALS_CPU_S = {"show-sphere256": 15.0, "show-sphere1000": 120.0}


def problem_for(case: str) -> PlanningProblem:
    """The PlanningProblem of a case name (swap8, swap8_3d, ringN)."""
    if case == "swap8":
        return swap8_problem()
    if case == "swap8_3d":
        return swap8_problem(planar=False)
    if case.startswith("ring") and case[4:].isdigit():
        return ring_problem(int(case[4:]))
    if case.startswith("circle-antipodal"):
        rest = case[len("circle-antipodal") :]
        planar = not rest.endswith("-3d")
        count = rest.removesuffix("-3d")
        if count.isdigit():
            return circle_antipodal_problem(int(count), planar=planar)
    if case == "show25":
        return show_transition_problem()
    for prefix, make in (
        ("sphere-swap", sphere_swap_problem),
        ("show-sphere", show_sphere_problem),
    ):
        if case.startswith(prefix) and case[len(prefix) :].isdigit():
            return make(int(case[len(prefix) :]))
    if case == "clutter12":
        return cluttered_problem()
    if case == "lab16-3d":
        return lab_swap_problem()
    if case.startswith("dense-cluster") and case[len("dense-cluster") :].isdigit():
        from fleetsync.planner.dense_scenarios import dense_cluster_problem

        return dense_cluster_problem(int(case[len("dense-cluster") :]))
    raise SystemExit(
        f"unknown case {case!r} (swap8, swap8_3d, ringN, circle-antipodalN[-3d], show25, "
        "clutter12, lab16-3d, dense-clusterN, sphere-swapN, show-sphereN)"
    )


def settings_of(problem: PlanningProblem) -> dict:
    """The problem's settings as printed in the JSON line."""
    fence = problem.geofence
    return {
        "n": problem.n,
        "degree": problem.degree,
        "t_final_s": None if problem.t_final is None else round(problem.t_final, 6),
        "objective": problem.objective,
        "clearance_m": problem.clearance,
        "v_min_mps": float(problem.v_min.min()),
        "v_max_mps": float(problem.v_max.max()),
        "a_max_mps2": float(problem.a_max.max()),
        "radius_m": float(max(abs(problem.starts[:, :2]).max(), 0.0)),
        "geofence_m": None if fence is None else [fence[0].tolist(), fence[1].tolist()],
    }


def run_case(case: str, problem: PlanningProblem) -> dict:
    """Plan, certify, and collect the figures of one case."""
    c0, t0 = time.process_time(), time.perf_counter()
    result = plan(problem)
    t1 = time.perf_counter()
    cert = certify_plan(list(result.trajectories), **certify_arguments(problem))
    t2, c2 = time.perf_counter(), time.process_time()
    s = result.stats
    closest = cert.min_separation
    return {
        "case": case,
        "settings": settings_of(problem),
        "build_time_s": round(s.build_time_s, 4),
        "solve_time_s": round(s.solve_time_s, 4),
        "check_time_s": round(s.check_time_s, 4),
        "plan_time_s": round(t1 - t0, 4),
        "certify_time_s": round(t2 - t1, 4),
        "total_time_s": round(t2 - t0, 4),
        "total_cpu_s": round(c2 - c0, 4),
        "ipopt_iterations": s.iterations,
        "n_constraints": s.n_constraints,
        "n_variables": s.n_variables,
        "n_pairs_constrained": s.n_pairs_constrained,
        "n_pairs": problem.n * (problem.n - 1) // 2,
        "lazy_rounds": s.n_pair_rounds,
        "status": s.status,
        "feasible": bool(cert.feasible),
        "tightness": round(float(cert.tightness), 5),
        "min_separation_lower_m": None if closest is None else round(float(closest.lower), 6),
        "goal_s": GOALS_S.get(case),
        "goal_cpu_s": GOALS_CPU_S.get(case),
        "goal_met": _goal_met(case, bool(cert.feasible), t2 - t0, c2 - c0),
        "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
    }


def _goal_met(case: str, certified: bool, wall_s: float, cpu_s: float) -> bool | None:
    """Certified within the case's goal (None: the case has none)."""
    if case in GOALS_CPU_S:
        return certified and cpu_s < GOALS_CPU_S[case]
    if case in GOALS_S:
        return certified and wall_s < GOALS_S[case]
    return None


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only swap8 and ring8")
    parser.add_argument("--hard", action="store_true", help="the hard cases (module docstring)")
    parser.add_argument("--scale", action="store_true", help="issue 31's scale goals")
    parser.add_argument("--cases", nargs="*", help="e.g. swap8 ring16 (also swap8_3d)")
    parser.add_argument("--repeat", type=int, default=1, help="runs per case")
    args = parser.parse_args(argv)
    cases = args.cases or (
        QUICK_CASES
        if args.quick
        else HARD_CASES
        if args.hard
        else SCALE_CASES
        if args.scale
        else ALL_CASES
    )
    for case in cases:
        problem = problem_for(case)
        for k in range(max(args.repeat, 1)):
            line = run_case(case, problem)
            line["run"] = k + 1
            print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
