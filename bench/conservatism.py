"""How conservative the certified timing bounds are against campaigns of flights (issue 30).

For each mission: the plan ``fleetsync run`` flies (the safety chain's plan under
``clearance_margin: auto``), N independent flights of it (``fly_campaign``: one when the
disturbance model has nothing random, every flight of it), and the certificate of that plan
with rho the largest position error of those flights. Printed per mission, one JSON line:

- ``gap_certified_s``: the reachable set's max_ij sup_t |gamma_i - gamma_j| (the pair timing
  gap Remark 6 uses; for a range network the row over the flown network); ``gap_full_state_s``: the same through the full-state certificate,
  sqrt(2) (kappa1 ||x_TC(0)|| + kappa2 g_alpha rho) (from its timing loss over v_d,max);
- ``gap_flown_s``: the largest ``peak_gamma_spread_s`` over the flights;
- ``gamma_dot_excursion_certified`` and ``_flown``: max(gamma_dot_max - 1, 1 - gamma_dot_min);
- the ratios certified / flown (``gap_ratio``, ``gap_ratio_full_state``,
  ``gamma_dot_ratio``), the goal (``goal_ratio`` 3 at the median over the missions), the wall
  and CPU time of the flights and of the certificate.

The last line (``"case": "median"``) gives the medians over the missions. Run from the
repository root::

    python bench/conservatism.py                       # the examples, 100 flights each
    python bench/conservatism.py --flights 300 --missions examples/show36.yaml
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MISSIONS = ("swap8-certified", "crazyflie5", "show36", "room6", "survey6", "range6")
GOAL_RATIO = 3.0


def _timed(fn):
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def _excursion(high: float, low: float) -> float:
    return max(high - 1.0, 1.0 - low)


def measure(path: Path, flights: int) -> dict[str, object]:
    """One mission's line (module docstring)."""
    from fleetsync.mission.certify import certify_mission
    from fleetsync.mission.loader import load_mission
    from fleetsync.mission.pipeline import certify_trajectories
    from fleetsync.mission.sweep import fly_campaign, mission_trajectories, random_seed_keys

    m = load_mission(path)
    trajectories, plan_wall, plan_cpu = _timed(lambda: mission_trajectories(m))
    runs = flights if random_seed_keys(m) else 1
    rows, fly_wall, fly_cpu = _timed(lambda: fly_campaign(m, trajectories, runs))
    rho = max(float(r["rho_m"]) for r in rows)
    planned = certify_trajectories(m, trajectories).to_dict()["min_separation_lower_m"]
    cert, cert_wall, cert_cpu = _timed(
        lambda: certify_mission(
            m, trajectories, planned_separation_m=planned, rho=rho, rho_source="scenario"
        )
    )
    doc = cert.document
    full = next((r for r in cert.certificate.rows if r.source == "SDP full"), None)
    v_dmax = max(v.planning_limits.v_max for v in m.vehicles)
    gap_full = (
        full.separation.timing_loss_m / v_dmax
        if full is not None and full.separation is not None and full.separation.timing_loss_m
        else None
    )
    gap_flown = max(float(r["peak_gamma_spread_s"]) for r in rows)
    excursion_flown = _excursion(
        max(float(r["gamma_dot_max"]) for r in rows), min(float(r["gamma_dot_min"]) for r in rows)
    )
    # a range network: the row over the network that is flown, not the planned one's
    reach = "reach_flown_" if doc.get("reach_flown_valid") is not None else "reach_"
    gap = doc.get(f"{reach}max_gap_s")
    high, low = doc.get(f"{reach}gamma_dot_max"), doc.get(f"{reach}gamma_dot_min")
    excursion = (
        _excursion(float(high), float(low)) if high is not None and low is not None else None
    )

    def ratio(certified: object, flown: float) -> float | None:
        if certified is None or flown <= 0:
            return None
        return float(certified) / flown

    return {
        "case": path.stem,
        "vehicles": len(m.vehicles),
        "flights": runs,
        "rho_m": rho,
        "gap_certified_s": gap,
        "gap_full_state_s": gap_full,
        "gap_flown_s": gap_flown,
        "gap_ratio": ratio(gap, gap_flown),
        "gap_ratio_full_state": ratio(gap_full, gap_flown),
        "gamma_dot_excursion_certified": excursion,
        "gamma_dot_excursion_flown": excursion_flown,
        "gamma_dot_ratio": ratio(excursion, excursion_flown),
        "goal_ratio": GOAL_RATIO,
        "plan_s": round(plan_wall, 2),
        "plan_cpu_s": round(plan_cpu, 2),
        "flights_s": round(fly_wall, 2),
        "flights_cpu_s": round(fly_cpu, 2),
        "certify_s": round(cert_wall, 2),
        "certify_cpu_s": round(cert_cpu, 2),
    }


def _median(lines: list[dict[str, object]], key: str) -> float | None:
    values = [float(x) for x in (line[key] for line in lines) if isinstance(x, (int, float))]
    values = [v for v in values if math.isfinite(v)]
    return statistics.median(values) if values else None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--missions", nargs="*", type=Path, default=None)
    parser.add_argument("--flights", type=int, default=100)
    args = parser.parse_args(argv)
    paths = args.missions or [ROOT / "examples" / f"{name}.yaml" for name in DEFAULT_MISSIONS]
    lines = []
    for path in paths:
        line = measure(path, args.flights)
        lines.append(line)
        print(json.dumps(line), flush=True)
    medians = {
        k: _median(lines, k) for k in ("gap_ratio", "gap_ratio_full_state", "gamma_dot_ratio")
    }
    met = all(
        v is not None and v <= GOAL_RATIO for k, v in medians.items() if k != "gap_ratio_full_state"
    )
    print(json.dumps({"case": "median", **medians, "goal_ratio": GOAL_RATIO, "goal_met": met}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
