"""The safety chain's second plan: at E + margin from the bent lines, or from the plan at E.

Under ``planner.clearance_margin: auto`` the chain plans at E, certifies that plan, and plans
again at E + margin (:func:`fleetsync.mission.safety.close_chain`). That second plan starts
from the plan at E (``plan_mission(..., start=)``, ``PlanningProblem.guess``). For each
mission this script plans at E, then at E + margin both ways, and prints one JSON line:
the margin (the example's reference certificate's, or ``--margin``), ``e_cpu_s``, and for
``cold`` (from the bent and routed lines) and ``warm`` (from the plan at E) the wall and CPU
seconds, IPOPT iterations and the certified planned separation. It measures, it never
asserts a time.

Usage::

    python bench/chain.py [--missions examples/swap8-certified.yaml ...] [--margin 0.1]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
AUTO_EXAMPLES = ("swap8-certified", "crazyflie5", "lab6", "room6", "range6")


def _timed(call):  # -> (result, wall s, CPU s)
    wall, cpu = time.perf_counter(), time.process_time()
    out = call()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def chain_case(path: Path, margin: float | None) -> dict[str, object]:
    """Plan ``path`` at E, then at E + margin from the bent lines and from the plan at E."""
    from fleetsync.mission.loader import load_mission
    from fleetsync.mission.pipeline import plan_mission
    from fleetsync.mission.safety import planning_mission

    m = load_mission(path)
    if margin is None:
        reference = json.loads((ROOT / "tests" / "data" / "examples_reference.json").read_text())
        margin = float(reference[path.stem]["certificate"].get("clearance_margin_m") or 0.0)
    at_e, _, e_cpu = _timed(lambda: plan_mission(m))
    wider = planning_mission(m, margin)
    row: dict[str, object] = {"mission": path.stem, "margin_m": margin, "e_cpu_s": round(e_cpu, 3)}
    for name, start in (("cold", None), ("warm", at_e)):
        out, wall, cpu = _timed(lambda start=start: plan_mission(wider, start=start))
        row[f"{name}_wall_s"] = round(wall, 3)
        row[f"{name}_cpu_s"] = round(cpu, 3)
        row[f"{name}_iterations"] = out.plan.stats.iterations
        row[f"{name}_separation_m"] = out.planned_separation_m
    row["blas_threads"] = os.environ.get("OPENBLAS_NUM_THREADS")
    return row


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--missions", nargs="+", type=Path,
        default=[ROOT / "examples" / f"{name}.yaml" for name in AUTO_EXAMPLES],
    )  # fmt: skip
    parser.add_argument("--margin", type=float, default=None, help="m (default: the reference's)")
    args = parser.parse_args(argv)
    for path in args.missions:
        print(json.dumps(chain_case(path, args.margin)), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
