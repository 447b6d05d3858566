r"""Certificates of a plan and of its coordination (Cichella et al. 2015, Theorem 1).

Usable alone from Python on numpy arrays; stands on geometry and coordination only. Each
certificate is a frozen result type that says what it covers (``covers``) and whether it is
valid; every coordination certificate's constants are those of an independent numpy
re-check, not the solver's. The names below are imported on first use, so that
``import fleetsync.verify.plan_check`` does not load the SDP engines.

::

    plan_check     Problem 1's constraints proved on the Bernstein polynomials: speed and
                   acceleration (1a)-(1b), separation (3), obstacles, geofence
    certificate    the input schedule L(t) and the result types below, each with to_dict()
    paper_bounds   the paper's analytical chain: the rate (23) under PE (17), P(t) of (28),
                   condition (31), kappa1 (34) and kappa2 (35)
    sdp            the shared engine: Lyapunov certificates of x' = A(t) x on a knot grid
                   (sampled and piecewise-linear forms; Clarabel SDPs, Lyapunov equations)
    sdp_reduced    a numerical P(t) of (28) for the reduced system (27), and the chain
                   (31)-(35) built on its constants
    sdp_full       a full-state certificate W(t) of the error dynamics of law (20): rate,
                   kappa1 and kappa2 of (22) without the chain
    recheck        the independent re-check of the (28) and full-state certificates
    feasibility    bound (21) (corrected, docs/errata.md) and Remark 6's separation
    tuning         gains a, b, delta searched for the best certified (21) or separation
    family         the full-state certificate extended to every network a range-limited
                   fleet can fly within its certified errors
    timing         the reachable set of the coordination dynamics: pair timing gaps, the
                   gamma_dot range and sup |gamma_ddot| bounded directly
    flown_timing   that reachable set over every network a range-limited fleet can fly,
                   the links that may change a perturbation iterated to a fixed point
    options        the argument checks the certificates share

Wide calls take an option object (:class:`FullStateOptions`, :class:`ReducedOptions`,
:class:`TuningOptions`, :class:`PlanCheckOptions`) whose fields may also be given as
keywords, which replace those of the object.

Examples
--------
>>> import numpy as np
>>> from fleetsync.verify import LaplacianSchedule, certify_full_state
>>> ring = np.roll(np.eye(4), 1, axis=1)
>>> schedule = LaplacianSchedule.from_adjacency([0.0, 1.0], (ring + ring.T)[None])
>>> cert = certify_full_state(schedule, 1.5, 3.6, engine="lyapunov", envelope=())
>>> bool(cert.valid and cert.rate > 0 and cert.kappa1 >= 1)
True
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

#: public name -> module that defines it
_HOME = {
    # plan certificate
    "PlanCertificate": "plan_check",
    "PlanCheckOptions": "plan_check",
    "certify_plan": "plan_check",
    # the input schedule and the result types
    "LaplacianSchedule": "certificate",
    "AdmissibleError": "certificate",
    "ChainBounds": "certificate",
    "FullStateCertificate": "certificate",
    "PaperBounds": "certificate",
    "RecheckReport": "certificate",
    "ReducedCertificate": "certificate",
    "SeparationBound": "certificate",
    "TuningResult": "certificate",
    # coordination certificates and their options
    # (not the function paper_bounds: the name is its module's, set on import)
    "chain_bounds": "paper_bounds",
    "paper_bounds_for_schedule": "paper_bounds",
    "ReducedOptions": "sdp_reduced",
    "certify_reduced": "sdp_reduced",
    "min_gain_b_reduced": "sdp_reduced",
    "FullStateOptions": "sdp_full",
    "certify_full_state": "sdp_full",
    "GainClaim": "recheck",
    "recheck_full_state": "recheck",
    "recheck_reduced": "recheck",
    "MissionLimits": "feasibility",
    "admissible_error": "feasibility",
    "alpha_gain": "feasibility",
    "guaranteed_separation": "feasibility",
    "TuningOptions": "tuning",
    "tune_gains": "tuning",
    "FamilyCertificate": "family",
    "RangeFamily": "family",
    "RangeFleet": "family",
    "certify_range_family": "family",
    "range_family": "family",
    "PiecewiseBound": "timing",
    "ReachOptions": "timing",
    "TimingBound": "timing",
    "reachable_timing": "timing",
    "FlownTiming": "flown_timing",
    "RangePaths": "flown_timing",
    "range_paths": "flown_timing",
    "reachable_flown_timing": "flown_timing",
}

__all__ = [
    "AdmissibleError",
    "ChainBounds",
    "FamilyCertificate",
    "FlownTiming",
    "FullStateCertificate",
    "FullStateOptions",
    "GainClaim",
    "LaplacianSchedule",
    "MissionLimits",
    "PaperBounds",
    "PiecewiseBound",
    "PlanCertificate",
    "PlanCheckOptions",
    "RangeFamily",
    "RangeFleet",
    "RangePaths",
    "ReachOptions",
    "RecheckReport",
    "ReducedCertificate",
    "ReducedOptions",
    "SeparationBound",
    "TimingBound",
    "TuningOptions",
    "TuningResult",
    "admissible_error",
    "alpha_gain",
    "certify_full_state",
    "certify_plan",
    "certify_range_family",
    "certify_reduced",
    "chain_bounds",
    "guaranteed_separation",
    "min_gain_b_reduced",
    "paper_bounds_for_schedule",
    "range_family",
    "range_paths",
    "reachable_flown_timing",
    "reachable_timing",
    "recheck_full_state",
    "recheck_reduced",
    "tune_gains",
]

if TYPE_CHECKING:
    from fleetsync.verify.certificate import (
        AdmissibleError,
        ChainBounds,
        FullStateCertificate,
        LaplacianSchedule,
        PaperBounds,
        RecheckReport,
        ReducedCertificate,
        SeparationBound,
        TuningResult,
    )
    from fleetsync.verify.family import (
        FamilyCertificate,
        RangeFamily,
        RangeFleet,
        certify_range_family,
        range_family,
    )
    from fleetsync.verify.feasibility import (
        MissionLimits,
        admissible_error,
        alpha_gain,
        guaranteed_separation,
    )
    from fleetsync.verify.flown_timing import (
        FlownTiming,
        RangePaths,
        range_paths,
        reachable_flown_timing,
    )
    from fleetsync.verify.paper_bounds import chain_bounds, paper_bounds_for_schedule
    from fleetsync.verify.plan_check import PlanCertificate, PlanCheckOptions, certify_plan
    from fleetsync.verify.recheck import GainClaim, recheck_full_state, recheck_reduced
    from fleetsync.verify.sdp_full import FullStateOptions, certify_full_state
    from fleetsync.verify.sdp_reduced import ReducedOptions, certify_reduced, min_gain_b_reduced
    from fleetsync.verify.timing import PiecewiseBound, ReachOptions, TimingBound, reachable_timing
    from fleetsync.verify.tuning import TuningOptions, tune_gains


def __getattr__(name: str) -> object:
    if name in _HOME:
        return getattr(import_module(f"fleetsync.verify.{_HOME[name]}"), name)
    raise AttributeError(f"module 'fleetsync.verify' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
