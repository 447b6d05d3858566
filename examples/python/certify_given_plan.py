"""Certify the coordination of a given plan: swap8-certified, planned, then certified.

The top-level calls of :mod:`fleetsync`: :func:`fleetsync.load_mission` reads and validates
the YAML, :func:`fleetsync.plan_mission` plans it (Problem 1) and certifies the plan on its
polynomials, and :func:`fleetsync.certify_mission` certifies the time coordination of the
fleet along that plan over the mission's network: the QoS (mu, T) of (17), kappa1, kappa2
and the rate lambda of Theorem 1 from the paper's formulas, from the SDP of (28) and from the
full-state certificate, bound (21), and the separation Remark 6 guarantees for a given
path-following bound rho. Nothing is written (``fleetsync run`` writes certificate.json).

    python examples/python/certify_given_plan.py [--rho 0.01] [--margin 0.6]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import fleetsync

MISSION = Path(__file__).resolve().parents[1] / "swap8-certified.yaml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", type=Path, default=MISSION)
    parser.add_argument(
        "--rho", type=float, default=0.01, help="declared path-following bound rho (m)"
    )
    parser.add_argument("--margin", type=float, default=0.6, help="planned clearance beyond E (m)")
    args = parser.parse_args()

    m = fleetsync.load_mission(args.mission)  # raises fleetsync.BadInput, naming the field
    # plan at E + margin, as a numeric planner.clearance_margin does: the separation that
    # timing and following can take (Remark 6) then still leaves E
    wide = m.model_copy(update={"clearance": m.clearance + args.margin})
    planned = fleetsync.plan_mission(wide)  # a PlanOutcome: .plan and its .certificate
    plan_cert = planned.certificate.to_dict()
    print(
        f"{m.name}: {len(m.vehicles)} vehicles planned at E + {args.margin:g} m = "
        f"{wide.clearance:g} m; plan certified {plan_cert['feasible']}, "
        f"certified minimum separation {plan_cert['min_separation_lower_m']:.3f} m"
    )

    # the coordination certificate of the mission (E = 1 m) along the plan's paths; the
    # separation it starts from is the plan's certified minimum separation (a lower bound, m)
    outcome = fleetsync.certify_mission(
        m,
        list(planned.plan.trajectories),
        planned_separation_m=plan_cert["min_separation_lower_m"],
        rho=args.rho,
    )
    cert = outcome.certificate  # typed; the run folder writes it as certificate.json
    print(f"QoS mu = {cert.qos_mu:.3f} over T = {cert.qos_window_s:g} s")
    # one row per source: the paper, SDP (28), SDP full (kappa1, kappa2, lambda), and the
    # reachable set, which bounds the timing gaps directly and has no kappas
    for row in cert.rows:
        if not row.valid:
            print(f"{row.source}: no valid certificate ({row.reason})")
            continue
        if row.kappa1 is None or row.kappa2 is None or row.rate is None:
            print(f"{row.source}: timing bounded directly, (6)-(7) met: {row.meets_21}")
        else:
            print(
                f"{row.source}: kappa1 = {row.kappa1:.3f}, kappa2 = {row.kappa2:.3f}, "
                f"rate lambda = {row.rate:.3f} 1/s"
            )
        separation = row.guaranteed_separation_m  # Remark 6 with this certificate and rho
        shown = "none" if separation is None else f"{separation:.3f} m"
        print(f"  guaranteed separation (rho = {args.rho:g} m): {shown}")
    flight = cert.guaranteed_separation_m  # the tightest row that covers the flight
    print(
        f"certified: {cert.certified}; guaranteed separation of the flight: "
        f"{'none' if flight is None else f'{flight:.3f} m'}"
    )
    for reason in cert.not_certified_because:
        print(f"  because: {reason}")


if __name__ == "__main__":
    main()
