r"""The P(t)-certificate of (28) for the reduced system (27), and the chain (31)-(35) on it.

For phi' = F(t) phi with F = -(a/b) Lbar(t), Lbar = Q L Q^T (27), a certificate is a P(t)
with

.. math::
    c_1 I \le P(t) \le c_2 I, \qquad \dot P - \frac{a}{b}(\bar L P + P \bar L) \le -c_3 I \quad (28),

from which :func:`fleetsync.verify.paper_bounds.chain_bounds` builds (31), (34), (35) exactly as the
paper does, with the numerical c1, c2, c3 in place of the paper's c3/(2n), c3/(2 gamma_bar),
and ||L|| bounded by the schedule's largest Laplacian norm.

Forms (see :mod:`fleetsync.verify.sdp`): "sampled" (default) P_k >= E_k^T P_{k+1} E_k + c3 G_k with
E_k = e^{F_k h_k}, G_k = int_0^{h_k} e^{F_k s} e^{F_k s} ds, P following the Lyapunov flow
P' + F P + P F = -c3 I between knots (exact); "pwl" P affine between knots, (28) at both
ends (docs/math.md). Engines: the periodic Lyapunov equation over the transition matrices
("lyapunov", any size) and the SDP minimising max_k lambda_max(P_k) with c3 = 1 ("sdp",
Clarabel, :class:`fleetsync.verify.sdp.SampledSDP`). P is block diagonal along the invariant subspaces of the Laplacians
(:func:`fleetsync.verify.sdp_full.invariant_blocks`).

The constants c1, c2, c3 used are those recomputed by :func:`fleetsync.verify.recheck.recheck_reduced`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from fleetsync.coordination.graphs import q_matrix
from fleetsync.verify import sdp
from fleetsync.verify.certificate import (
    ChainBounds,
    LaplacianSchedule,
    RecheckReport,
    ReducedCertificate,
)
from fleetsync.verify.options import Engine, Form, check_form_engine, check_gains
from fleetsync.verify.paper_bounds import chain_bounds
from fleetsync.verify.recheck import recheck_reduced
from fleetsync.verify.sdp_full import SDP_MAX_SIZE, Block, invariant_blocks

if TYPE_CHECKING:
    from typing_extensions import TypedDict, Unpack

    class _ReducedOverrides(TypedDict, total=False):
        """The fields of :class:`ReducedOptions` that :func:`certify_reduced` takes as keywords."""

        form: Form
        engine: Engine
        subdivisions: int
        sdp_max_size: float


__all__ = ["ReducedOptions", "certify_reduced", "min_gain_b_reduced"]

FloatArray = NDArray[np.float64]


def _nan_chain() -> ChainBounds:
    nan = math.nan
    return ChainBounds(nan, nan, nan, nan, nan, False, nan, nan, nan, nan, nan, nan)


def _gram_integrals(system: sdp.PiecewiseSystem) -> FloatArray:
    """G_k = int_0^{h_k} e^{F_k^T s} e^{F_k s} ds for every knot interval."""
    return sdp.symmetric_gram_integral(system.a_mats, system.steps, np.eye(system.m))


@dataclass(frozen=True)
class ReducedOptions:
    r"""How :func:`certify_reduced` computes its P(t) certificate (one argument check).

    Attributes
    ----------
    form : {"sampled", "pwl"}
        Certificate form (module docstring).
    engine : {"auto", "sdp", "lyapunov"}
        "lyapunov" is available for the sampled form only; "auto" uses the SDP on blocks whose
        SDP size (:func:`fleetsync.verify.sdp.sdp_size`) is at most ``sdp_max_size``, and falls back to
        the Lyapunov equation when the SDP fails.
    subdivisions : int
        Knots per schedule interval.
    sdp_max_size : float
        Largest SDP size (:func:`fleetsync.verify.sdp.sdp_size`) the "auto" engine gives to the SDP.
    """

    form: Form = "sampled"
    engine: Engine = "auto"
    subdivisions: int = 1
    sdp_max_size: float = SDP_MAX_SIZE

    def __post_init__(self) -> None:
        check_form_engine(self.form, self.engine, self.subdivisions)


def certify_reduced(
    schedule: LaplacianSchedule,
    a: float,
    b: float,
    options: ReducedOptions | None = None,
    *,
    blocks: list[Block] | None = None,
    **overrides: Unpack[_ReducedOverrides],
) -> ReducedCertificate:
    r"""P(t)-certificate of (28) for this schedule, and (31)-(35) with its constants.

    Parameters
    ----------
    schedule : LaplacianSchedule
    a, b : float
        Gains of (20), > 0.
    options : ReducedOptions, optional
        Form, engine and knots (default: ``ReducedOptions()``).
    blocks : list of Block, optional
        :func:`fleetsync.verify.sdp_full.invariant_blocks` of the schedule's Q L Q^T, when the caller
        certifies one schedule for several gains (they depend on the schedule only).
    **overrides
        Fields of :class:`ReducedOptions` (``form="pwl"``, ``engine="sdp"``, ...) that replace
        those of ``options``; an unknown name is a TypeError.

    Returns
    -------
    ReducedCertificate
        ``valid`` only if the P certificate passes its re-check and (31) is solvable with its
        constants.
    """
    t0 = time.perf_counter()
    check_gains(a, b)
    opts = replace(options or ReducedOptions(), **overrides)
    n = schedule.n
    q = q_matrix(n)
    ratio = a / b
    if blocks is None:
        blocks = invariant_blocks(q @ schedule.laplacians @ q.T)
    knots, segment = sdp.knot_grid(schedule.switch_times, opts.subdivisions)
    engines_used: set[str] = set()
    p_full = np.zeros((knots.size, n - 1, n - 1))
    failure = ""
    for blk in blocks:
        f_seg = -ratio * blk.lbars
        system = sdp.PiecewiseSystem(
            knots, f_seg[segment], schedule.closure,
            f_seg[-1] if schedule.closure == "terminal" else None,
        )  # fmt: skip
        p_b, used = _block_certificate(blk, system, ratio, opts)
        if p_b is None:
            failure = (
                "no P(t) satisfies (28) for a block: phi' = -(a/b) Lbar phi is not exponentially "
                "stable for this schedule (the network is not PE, or the final graph of a "
                "terminal schedule is disconnected)"
            )
            break
        engines_used.add(used)
        for u in blk.bases:
            p_full += u @ p_b @ u.T
    engine_used = "+".join(sorted(engines_used)) or "none"
    if failure:
        rc = recheck_reduced(schedule, a, b, form=opts.form, knot_times=knots, p_knots=p_full[:0])
        return ReducedCertificate(
            valid=False,
            p_valid=False,
            reason=failure,
            chain=_nan_chain(),
            form=opts.form,
            engine=engine_used,
            knot_times=knots,
            p_knots=p_full,
            recheck=rc,
            solve_time_s=time.perf_counter() - t0,
            covers=schedule.covers(),
        )
    rc = recheck_reduced(schedule, a, b, form=opts.form, knot_times=knots, p_knots=p_full)
    chain, reason = _chain(rc, a, b, schedule.laplacian_norm)
    return ReducedCertificate(
        valid=rc.valid and chain.solvable,
        p_valid=rc.valid,
        reason=reason,
        chain=chain,
        form=opts.form,
        engine=engine_used,
        knot_times=knots,
        p_knots=p_full,
        recheck=rc,
        solve_time_s=time.perf_counter() - t0,
        covers=schedule.covers(),
    )


def _block_certificate(
    blk: Block, system: sdp.PiecewiseSystem, ratio: float, opts: ReducedOptions
) -> tuple[FloatArray | None, str]:
    """One block's P knots (None if neither engine finds one) and the engine that found them.

    The SDP where the engine rule gives it the block, then (sampled form, engine not "sdp")
    the periodic Lyapunov equation over the transition matrices when the SDP fails.
    """
    form, engine, closure = opts.form, opts.engine, system.closure
    eye = np.eye(blk.d)
    lmax = max(float(np.linalg.eigvalsh(lb)[-1]) for lb in blk.lbars)
    p_lower = 1.0 / (2.0 * ratio * max(lmax, 1e-12))
    est_cones = (2 if form == "sampled" else 4) * system.num_intervals + 1
    want_sdp = (
        form == "pwl"
        or engine == "sdp"
        or (engine == "auto" and sdp.sdp_size(est_cones, blk.d) <= opts.sdp_max_size)
    )
    if want_sdp:
        prob: sdp.SampledSDP | sdp.PwlSDP
        if form == "sampled":
            prob = sdp.SampledSDP(
                system,
                sdp.transition_matrices(system),
                dissipation=_gram_integrals(system),
                terminal_dissipation=eye if closure == "terminal" else None,
                objective="max",
                lower=p_lower,
            )
        else:
            prob = sdp.PwlSDP(system, margin=1.0, lower=p_lower)
        p_b = prob.solve(0.0)
        if p_b is not None:
            return p_b, "sdp"
    if form == "sampled" and engine != "sdp":
        p_b = sdp.sampled_lyapunov(
            sdp.transition_matrices(system),
            system.steps,
            0.0,
            _gram_integrals(system),
            closure,
            system.a_terminal,
            eye,
        )
        if p_b is not None:
            return p_b, "lyapunov"
    return None, "none"


def _chain(rc: RecheckReport, a: float, b: float, laplacian_norm: float) -> tuple[ChainBounds, str]:
    """(31)-(35) with the re-checked c1, c2, c3, and why the certificate fails ("" if valid)."""
    if not rc.valid:
        return _nan_chain(), "re-check failed: " + "; ".join(rc.failures)
    chain = chain_bounds(rc.c1, rc.c2, rc.c3, a=a, b=b, laplacian_norm=max(laplacian_norm, 1e-12))
    if chain.solvable:
        return chain, ""
    return chain, (
        "condition (31) has no solution with the certified c1, c2, c3 "
        f"(margin {chain.condition31_margin:.4g} < 0): the chain is vacuous for these gains"
    )


def min_gain_b_reduced(
    schedule: LaplacianSchedule,
    a: float,
    b: float,
    *,
    b_max_factor: float = 1e4,
    rel_tol: float = 1e-2,
    known_invalid: bool = False,
) -> float:
    r"""Smallest b' >= b for which the SDP (28) certificate and its chain (31) are valid, a kept.

    A larger b slows (27) (F = -(a/b) Lbar) but widens the first diagonal entry b - k of (31)
    and shrinks its coupling k = (a/b) ||L||, so the chain closes for all large b in
    practice; b' is found by doubling b until :func:`certify_reduced` is valid, then by
    bisection to ``rel_tol`` (each step re-certifies (28)). inf if no b' <= ``b_max_factor``
    b is valid. Returns b itself when the certificate is already valid (``known_invalid``:
    the caller has just found b invalid, so it is not certified again).
    """

    q = q_matrix(schedule.n)
    blocks = invariant_blocks(q @ schedule.laplacians @ q.T)  # shared by every b tried

    def ok(bb: float) -> bool:
        return certify_reduced(schedule, a, bb, blocks=blocks).valid

    if not known_invalid and ok(b):
        return float(b)
    lo, hi = b, 2.0 * b
    while not ok(hi):
        lo, hi = hi, 2.0 * hi
        if hi > b_max_factor * b:
            return math.inf
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return float(hi)
