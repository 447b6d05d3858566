r"""A certificate that covers every network a range-limited fleet can fly (docs/math.md).

A full-state certificate (:mod:`fleetsync.verify.sdp_full`) covers one schedule: the nominal
Laplacian L_N(t) of the planned positions at gamma = t. A range-limited network links the
*flown* positions, which differ from the planned ones by the timing error and the tracking
error, so the flown Laplacian L_F(t) differs from L_N(t) on the links whose planned
distance is within those errors of the range R. This module certifies the family of every
L_F(t) the flown fleet can produce.

**The family.** Vehicle i flies at p_d,i(gamma_i(t)) + e_x,i(t) with ||e_x,i|| <= rho, and

.. math::
    |\gamma_i(t) - t| \le \Delta_i(t) = S + |o_i| + \Theta(t), \qquad
    \Theta(t) = |\tau(0)| + \frac{|m(0)|}{b} + \frac{g_\alpha \rho}{b \sqrt n}\, t,

with S >= sup ||xi|| (|gamma_i - o_i - tau| <= ||Q^T xi|| = ||xi||), tau = mean(gamma - o)
and m = mean(gamma_dot) - 1: the mean of law (20) obeys m' = -b m - mean(alpha) (1^T L = 0)
and |mean(alpha)| <= ||alpha|| / sqrt(n) <= g_alpha rho / sqrt(n), so |tau(t) - t| <= Theta(t).
With s_i a bound on the speed of path i on each sample interval (``speed_bound_mps``;
v_d,max up to t*_i and 0 after, by default) and C_i its integral from 0, vehicle i is within

.. math::
    \epsilon_i \le \rho + \max\big(C_i(t_{k+1} + \Delta) - C_i(t_k),\
        C_i(t_{k+1}) - C_i(t_k - \Delta)\big), \qquad \Delta = \max(\Delta_i(t_k),
        \Delta_i(t_{k+1}))

of p_d,i(t) for every t in the sample interval [t_k, t_{k+1}] (the distance the path
covers between t and gamma_i, the interval's own motion included). The planned distance
d_ij moves at most (s_i + s_j) on it, so it stays within the cones from both ends:
(d_k + d_{k+1}) / 2 +- (C_i + C_j over the interval) / 2.
A link is then certainly present where the upper end
plus eps_i + eps_j is <= R, certainly absent where the lower end minus it is > R, possible
otherwise. Relative to L_N on the interval, D = L_F - L_N is a difference of two Laplacians
of link sets P+ (possible or certain, not in L_N) and P- (possible or absent, in L_N):
-L(P-) <= D <= L(P+) (where L_N switches inside a sample interval, P+ takes the links absent
from L_N somewhere on it and P- those present somewhere), so

.. math::
    \|D(t)\|_2 \le d(t) = \max(\lambda_{\max} L(P_+), \lambda_{\max} L(P_-)).

**The bound.** The flown dynamics are the nominal ones with the extra input a D Q^T xi
entering like alpha: x' = A_N x + B (alpha + a D Q^T xi). The nominal certificate gives
||Phi_N(t, 0)|| <= kappa1 e^{-lambda t}, ||x_alpha(t)|| <= kappa2 sup ||alpha|| from rest,
and (:func:`transition_bound`) ||Phi_N(t, s)|| <= K e^{-lambda (t - s)} for all s <= t.
With J_mu = sup_t int_0^t e^{-mu (t - s)} d(s) ds (:func:`exposure`) and ||xi|| <= ||x||,
variation of constants and superposition give, for every flown link pattern in the family,

.. math::
    \|x_{TC}(t)\| \le \frac{\kappa_1}{1 - K a J_\mu} e^{-(\lambda - \mu) t} \|x_{TC}(0)\|
    + \frac{\kappa_2}{1 - K a J_\lambda} \sup \|\alpha\|
    \qquad (K a J_\lambda \le K a J_\mu < 1),

the first from y = e^{(lambda - mu) t} ||x|| and Groenwall-free small gain on [0, t], the
second with x(0) = 0. S enters the family, so it is a fixed point: a family built with S
whose bound gives sup ||xi|| <= S' < S proves it (the first time ||xi|| reached S the
bound, which only uses [0, t], would give S' < S).

Cost: O(K n^2) for the classification and one eigenvalue per sample interval; the
transition bound needs a few hundred small matrix exponentials.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from fleetsync.coordination.graphs import laplacian, q_matrix
from fleetsync.verify.certificate import FullStateCertificate, LaplacianSchedule

__all__ = [
    "FamilyCertificate",
    "RangeFamily",
    "RangeFleet",
    "certify_range_family",
    "exposure",
    "perturbed_constants",
    "range_family",
    "transition_bound",
]

FloatArray = NDArray[np.float64]
_RATE_FRACTIONS = (1.0, 0.9, 0.75, 0.5, 0.35, 0.25, 0.15, 0.1, 0.05)
_GAIN_SLACK = 0.25  # the decay's small gain may use this share of the room 1 - g_sup
_MAX_ROUNDS = 12


@dataclass(frozen=True, eq=False)
class RangeFamily:
    r"""The flown networks of a range-limited fleet, against the nominal schedule.

    Attributes
    ----------
    times : ndarray, shape (K+1,)
        Sample times (s), from 0 past the time every vehicle has certainly arrived.
    deviation : ndarray, shape (K,)
        d on each sample interval: a bound on ||L_F(t) - L_N(t)||_2.
    tail : float
        d after ``times[-1]`` (the fleet at its goals, links within 2 rho of R).
    timing_bound_s : float
        S, the bound on sup ||xi|| the family was built with (s).
    max_position_error_m : float
        Largest eps_i(t) (m).
    possible_links : int
        Link-intervals that may differ from the nominal schedule.
    certain_links : int
        Link-intervals certainly present.
    sample_motion_m : float
        v_d,max h, the part of ``max_position_error_m`` that is the planned motion within one
        sample interval (m): there even with no timing or tracking error.
    laplacian_norm : float
        A bound on max_t ||L_F(t)||_2 over every flown network of the family: the largest
        Laplacian of the links possible or certain on a sample interval or after the grid
        (NaN when not computed). (21) of the family's row uses it, not the nominal max ||L||.
    differing : ndarray of bool, shape (K, n, n), optional
        The links that may differ from L_N on each sample interval (P+ or P-, symmetric).
    tail_differing : ndarray of bool, shape (n, n), optional
        Those after ``times[-1]``.
    """

    times: FloatArray
    deviation: FloatArray
    tail: float
    timing_bound_s: float
    max_position_error_m: float
    possible_links: int
    certain_links: int
    sample_motion_m: float = 0.0
    laplacian_norm: float = math.nan
    differing: NDArray[np.bool_] | None = field(default=None, repr=False)
    tail_differing: NDArray[np.bool_] | None = field(default=None, repr=False)

    @property
    def exposure_s(self) -> float:
        """int d(t) dt over the grid (s): how long, and how strongly, links may differ."""
        return float(np.dot(self.deviation, np.diff(self.times)))


@dataclass(frozen=True, eq=False)
class RangeFleet:
    r"""A range-limited fleet's planned motion and the bounds on how far the flown one strays.

    The input of :func:`range_family` and :func:`certify_range_family`; one argument check
    (the shapes agree, and the samples reach every arrival).

    Attributes
    ----------
    positions : array_like, shape (K+1, n, 3)
        Planned positions p_d,i(t) at ``times`` (m), held at the goals after t*_i.
    times : array_like, shape (K+1,)
        Uniform sample times from 0 (s) up to at least max t*_i; the grid is extended, with
        the goals held, until every vehicle has certainly arrived.
    durations_s : array_like, shape (n,)
        t*_i (s).
    range_m : float
        R, the communication range (m).
    v_dmax : float
        The planning speed bound v_d,max (m/s).
    rho_m : float
        The path-following bound rho (m).
    offsets_s : array_like, shape (n,)
        |o_i|, the largest desired offset of each vehicle (s).
    speed_bound_mps : array_like, shape (K, n), optional
        s_i,k >= sup ||p_d,i'|| on each sample interval [t_k, t_k+1] (m/s); by default
        v_d,max up to t*_i and 0 after. The distance a vehicle covers in a time window is
        then at most the integral of s_i over it, not v_d,max times its length.
    """

    positions: FloatArray
    times: FloatArray
    durations_s: FloatArray
    range_m: float
    v_dmax: float
    rho_m: float
    offsets_s: FloatArray
    speed_bound_mps: FloatArray | None = None

    def __post_init__(self) -> None:
        for name in ("positions", "times", "durations_s", "offsets_s"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        k1, n = self.times.size, self.durations_s.size
        if self.speed_bound_mps is not None:
            speeds = np.asarray(self.speed_bound_mps, dtype=float)
            if speeds.shape != (k1 - 1, n) or not np.all(speeds >= 0):
                raise ValueError(
                    f"speed_bound_mps must be >= 0 with shape (K, n) = {(k1 - 1, n)}, got "
                    f"{speeds.shape}"
                )
            object.__setattr__(self, "speed_bound_mps", speeds)
        if self.positions.shape != (k1, n, 3) or self.offsets_s.shape != (n,):
            raise ValueError(
                f"positions must have shape (K+1, n, 3) = {(k1, n, 3)} and offsets_s (n,) = "
                f"{(n,)} for {k1} times and {n} durations, got {self.positions.shape} and "
                f"{self.offsets_s.shape}"
            )
        if self.times[-1] < self.durations_s.max() - 1e-9:
            raise ValueError("times must reach max t*_i")


def range_family(
    schedule: LaplacianSchedule,
    fleet: RangeFleet,
    *,
    timing_bound_s: float,
    drift_s: float,
    drift_rate: float,
) -> RangeFamily:
    r"""Classify the flown links on every sample interval (module docstring, "The family").

    Parameters
    ----------
    schedule : LaplacianSchedule
        The nominal schedule the certificate covers (terminal closure).
    fleet : RangeFleet
        Planned positions, times, arrival times, range, speed bound, rho and offsets.
    timing_bound_s : float
        S >= sup ||xi|| (s), which bounds every |gamma_i - o_i - tau|.
    drift_s, drift_rate : float
        Theta(t) = drift_s + drift_rate t bounds |tau(t) - t| (s, dimensionless).

    Returns
    -------
    RangeFamily
    """
    range_m, rho_m, offsets_s = fleet.range_m, fleet.rho_m, fleet.offsets_s
    t, pos, tstar = fleet.times, fleet.positions, fleet.durations_s
    step = float(t[1] - t[0])
    if not 0.0 <= drift_rate < 1.0:
        raise ValueError(f"drift_rate must be in [0, 1), got {drift_rate}")
    s_top = float(timing_bound_s)
    # Grid on, goals held, until t - Delta_i(t) > t*_i for all i: every vehicle has arrived.
    arrived = tstar.max() + s_top + float(np.max(offsets_s)) + drift_s
    extra = max(0, math.ceil((arrived / (1.0 - drift_rate) - t[-1]) / step) + 1)
    t = np.concatenate([t, t[-1] + step * np.arange(1, extra + 1)])
    pos = np.concatenate([pos, np.repeat(pos[-1:], extra, axis=0)])
    window = s_top + np.asarray(offsets_s, dtype=float)[None, :]
    window = window + (drift_s + drift_rate * t)[:, None]  # Delta_i(t), (K+1, n)
    win = np.maximum(window[:-1], window[1:])  # on each sample interval (Theta grows)
    travel = _travel(fleet, t)
    # |p_d,i(gamma) - p_d,i(t)| <= C_i(t + |gamma - t|) - C_i(t) (ahead) or C_i(t) - C_i(t -
    # |gamma - t|) (behind), C_i the integral of the speed bound; over the interval,
    # t in [t_k, t_k+1], so both include the interval's own motion
    ahead = travel(t[1:, None] + win) - travel(t[:-1, None] + 0.0 * win)
    behind = travel(t[1:, None] + 0.0 * win) - travel(np.maximum(t[:-1, None] - win, 0.0))
    eps_int = rho_m + np.maximum(ahead, behind)
    own = travel(t[1:, None] + 0.0 * win) - travel(t[:-1, None] + 0.0 * win)  # within it
    dist = np.linalg.norm(pos[:, :, None, :] - pos[:, None, :, :], axis=-1)
    # d_ij moves at most (s_i + s_j) on an interval: it stays within both ends' cones
    mid = 0.5 * (dist[:-1] + dist[1:])
    cone = 0.5 * (own[:, :, None] + own[:, None, :])
    lo, hi = mid - cone, mid + cone
    band = eps_int[:, :, None] + eps_int[:, None, :]
    goal = np.linalg.norm(pos[-1, :, None] - pos[-1, None, :], axis=-1)
    return classify_links(
        schedule, t, lo - band, hi + band, goal, range_m=range_m, rho_m=rho_m,
        timing_bound_s=s_top, max_position_error_m=float(eps_int.max()),
        sample_motion_m=float(own.max(initial=0.0)),
    )  # fmt: skip


def classify_links(
    schedule: LaplacianSchedule,
    times: FloatArray,
    low: FloatArray,
    high: FloatArray,
    goal_distance: FloatArray,
    *,
    range_m: float,
    rho_m: float,
    timing_bound_s: float,
    max_position_error_m: float,
    sample_motion_m: float,
) -> RangeFamily:
    """The family of flown links from bounds on the flown pair distances (module docstring).

    Parameters
    ----------
    schedule : LaplacianSchedule
        The nominal schedule L_N the differences are taken against.
    times : ndarray, shape (K+1,)
        The sample intervals' ends (s).
    low, high : ndarray, shape (K, n, n)
        Bounds on every flown distance ||x_i - x_j|| on each interval (m).
    goal_distance : ndarray, shape (n, n)
        Distances between the goals, where the fleet is held after ``times[-1]`` (m).
    range_m, rho_m : float
        R, and the tracking bound that moves a vehicle about its goal (m).
    timing_bound_s, max_position_error_m, sample_motion_m : float
        Recorded in the family as they are.
    """
    t = times
    n = goal_distance.shape[0]
    # L_N on each sample interval: where the schedule switches inside one (a loss pattern or
    # schedule whose switches fall off the sample grid), D(t) = L_F - L_N(t) is bounded by the
    # links absent from some L_N there (P+) and present in some (P-)
    last = schedule.num_intervals - 1
    first_seg = np.clip(np.searchsorted(schedule.switch_times, t[:-1], side="right") - 1, 0, last)
    last_seg = np.clip(np.searchsorted(schedule.switch_times, t[1:], side="left") - 1, 0, last)
    last_seg = np.maximum(last_seg, first_seg)
    linked = schedule.laplacians < 0.0  # off-diagonal: linked in L_N
    in_all = linked[first_seg].copy()
    in_any = linked[first_seg].copy()
    for k in np.flatnonzero(last_seg > first_seg):
        span = linked[first_seg[k] : last_seg[k] + 1]
        in_all[k], in_any[k] = span.all(axis=0), span.any(axis=0)
    off = ~np.eye(n, dtype=bool)[None]
    may_link = (low <= range_m) & off
    may_cut = (high > range_m) & off
    plus = may_link & ~in_all
    minus = may_cut & in_any
    deviation = np.maximum(_lambda_max(plus), _lambda_max(minus))
    # After times[-1] every vehicle is at its goal within rho (the grid ends past arrival).
    goal = goal_distance
    final = schedule.laplacians[-1] < 0.0
    tail_plus = (goal - 2.0 * rho_m <= range_m) & ~final & off[0]
    tail_minus = (goal + 2.0 * rho_m > range_m) & final & off[0]
    tail = float(max(_lambda_max(tail_plus[None])[0], _lambda_max(tail_minus[None])[0]))
    tail_links = (goal - 2.0 * rho_m <= range_m) & off[0]
    flown_norm = max(float(_lambda_max(may_link).max(initial=0.0)),
                     float(_lambda_max(tail_links[None])[0]))  # fmt: skip
    return RangeFamily(
        times=t,
        deviation=deviation,
        tail=tail,
        timing_bound_s=timing_bound_s,
        max_position_error_m=max_position_error_m,
        possible_links=int((plus | minus).sum() // 2),
        certain_links=int(((high <= range_m) & off).sum() // 2),
        sample_motion_m=sample_motion_m,
        laplacian_norm=flown_norm,
        differing=plus | minus,
        tail_differing=tail_plus | tail_minus,
    )


def _travel(fleet: RangeFleet, t: FloatArray) -> Callable[[FloatArray], FloatArray]:
    """C(tau) (..., n): the integral from 0 of vehicle i's speed bound up to tau_(..., i), m.

    With ``speed_bound_mps`` it is piecewise linear on ``fleet.times`` (constant past their
    end, where the goals are held); without, v_d,max min(tau, t*_i) exactly.
    """
    tstar, v_dmax, speeds = fleet.durations_s, fleet.v_dmax, fleet.speed_bound_mps
    if speeds is None:
        return lambda tau: v_dmax * np.clip(tau, 0.0, tstar)
    own = fleet.times
    cum = np.vstack([np.zeros((1, speeds.shape[1])), np.cumsum(speeds * np.diff(own)[:, None], 0)])

    def travel(tau: FloatArray) -> FloatArray:
        tau = np.asarray(tau, dtype=float)
        out = np.empty(tau.shape)
        for i in range(cum.shape[1]):
            out[..., i] = np.interp(tau[..., i], own, cum[:, i])
        return out

    return travel


def _lambda_max(links: NDArray[np.bool_]) -> FloatArray:
    """Largest Laplacian eigenvalue of each link set (K, n, n) -> (K,); 0 for no links."""
    out = np.zeros(links.shape[0])
    some = links.any(axis=(1, 2))
    if some.any():
        out[some] = np.linalg.eigvalsh(laplacian(links[some].astype(float)))[:, -1]
    return out


def exposure(family: RangeFamily, mu: float) -> float:
    r"""J_mu = sup_t int_0^t e^{-mu (t - s)} d(s) ds, exact for piecewise-constant d (1/s * s).

    On an interval with d = d_k, j(t) moves monotonically from j(t_k) towards d_k / mu, so
    the sup is attained at an interval end or, with a non-zero tail, approached as
    t -> inf (d_tail / mu; infinite for mu = 0).
    """
    h = np.diff(family.times)
    j = 0.0
    best = 0.0
    for d_k, h_k in zip(family.deviation, h, strict=True):
        if mu > 0.0:
            decay = math.exp(-mu * h_k)
            j = decay * j + d_k * (-math.expm1(-mu * h_k)) / mu
        else:
            j += d_k * h_k
        best = max(best, j)
    if family.tail > 0.0:
        best = max(best, family.tail / mu if mu > 0.0 else math.inf)
    return best


def transition_bound(
    schedule: LaplacianSchedule, a: float, b: float, certificate: FullStateCertificate
) -> float:
    r"""K with ||Phi_N(t, s)|| <= K e^{-lambda (t - s)} for every 0 <= s <= t.

    From knot t_j the certificate's V (anchored at W_j) gives ||Phi(t, t_j)|| <=
    sqrt(lambda_max W_j) F e^{-lambda (t - t_j)}, F = max_k sup_{tau <= h_k}
    ||e^{(A_k + lambda) tau} W_k^{-1/2}|| (and ||W_K^{-1/2}|| on the tail); from s inside
    interval k, Phi(t, s) = Phi(t, t_{k+1}) e^{A_k (t_{k+1} - s)}, so

    .. math::
        K = \max_j \sqrt{\lambda_{\max} W_j}\; F\;
            \max\big(1, \max_k \sup_{\sigma \le h_k} \|e^{(A_k + \lambda)\sigma}\|\big).

    Both sups are upper bounds from the re-check's enclosure. For the "pwl" form V = x^T W(t)
    x directly: K = kappa1 = sqrt(c2 / c1). NaN for an invalid certificate.
    """
    from fleetsync.verify.recheck import dynamics_matrix, enclose, inverse_sqrt

    if not certificate.valid:
        return math.nan
    if certificate.form == "pwl":
        return float(certificate.kappa1)
    n = schedule.n
    q = q_matrix(n)
    knots = certificate.knot_times
    w = certificate.w_knots
    lam = certificate.rate
    eye = np.eye(2 * n - 1)
    mid = 0.5 * (knots[1:] + knots[:-1])
    seg = np.clip(np.searchsorted(schedule.switch_times, mid, side="right") - 1, 0, None)
    f_sup = 1.0 / math.sqrt(float(np.linalg.eigvalsh(w[-1])[0]))
    e_sup = 1.0
    for k, s in enumerate(seg):
        shifted = dynamics_matrix(schedule.laplacians[s], a, b, q) + lam * eye
        step = float(knots[k + 1] - knots[k])
        f_sup = max(f_sup, enclose(shifted, step, None, inverse_sqrt(w[k]), 1e-3, refine="sup")[0])
        e_sup = max(e_sup, enclose(shifted, step, None, eye, 1e-3, refine="sup")[0])
    w_top = math.sqrt(float(np.linalg.eigvalsh(w)[:, -1].max()))
    return w_top * f_sup * e_sup


@dataclass(frozen=True)
class FamilyCertificate:
    r"""The full-state certificate extended to every flown range network (module docstring).

    Proves ||x_TC(t)|| <= kappa1 e^{-rate t} ||x_TC(0)|| + kappa2 sup ||alpha|| for every link
    pattern the flown fleet can produce within its certified errors, and sup ||xi|| <=
    ``xi_sup``.

    Attributes
    ----------
    valid : bool
    reason : str
        Why it is not valid (with what would make it so), or "".
    rate : float
        lambda - mu (1/s).
    kappa1, kappa2 : float
    xi_sup : float
        S' = kappa1_sup ||x_TC(0)|| + kappa2 g_alpha rho, the proven sup ||xi|| (s).
    small_gain : float
        K a J_lambda (< 1 for a valid certificate).
    transition_bound : float
        K.
    family : RangeFamily or None
        The last family built.
    rounds : int
        Fixed-point rounds on S.
    covers : str
    """

    valid: bool
    reason: str
    rate: float
    kappa1: float
    kappa2: float
    xi_sup: float
    small_gain: float
    transition_bound: float
    family: RangeFamily | None
    rounds: int
    covers: str = field(default="")

    def to_dict(self, prefix: str = "flown_") -> dict[str, object]:
        """Flat keys with ``prefix`` (SI; NaN as None)."""

        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        fam = self.family
        return {
            f"{prefix}valid": bool(self.valid),
            f"{prefix}reason": self.reason,
            f"{prefix}rate_per_s": num(self.rate),
            f"{prefix}kappa1": num(self.kappa1),
            f"{prefix}kappa2": num(self.kappa2),
            f"{prefix}xi_sup": num(self.xi_sup),
            f"{prefix}small_gain": num(self.small_gain),
            f"{prefix}transition_bound": num(self.transition_bound),
            f"{prefix}rounds": int(self.rounds),
            f"{prefix}covers": self.covers,
            f"{prefix}position_error_m": None if fam is None else fam.max_position_error_m,
            f"{prefix}possible_link_intervals": None if fam is None else fam.possible_links,
            f"{prefix}certain_link_intervals": None if fam is None else fam.certain_links,
            f"{prefix}exposure_s": None if fam is None else fam.exposure_s,
            f"{prefix}tail_deviation": None if fam is None else fam.tail,
            f"{prefix}laplacian_norm_max": None if fam is None else num(fam.laplacian_norm),
        }


def certify_range_family(
    schedule: LaplacianSchedule,
    certificate: FullStateCertificate,
    a: float,
    b: float,
    fleet: RangeFleet,
    *,
    g_alpha: float,
    x_tc0_norm: float,
    drift_s: float,
) -> FamilyCertificate:
    r"""Certify every flown range network (module docstring), or say why not.

    Parameters
    ----------
    schedule : LaplacianSchedule
        The nominal schedule ``certificate`` covers.
    certificate : FullStateCertificate
        Its full-state certificate (re-checked).
    a, b : float
        Gains of (20).
    fleet : RangeFleet
        The planned motion (on uniform times up to at least max t*_i), range R, v_d,max,
        rho and offsets.
    g_alpha : float
        The alpha gain g_alpha.
    x_tc0_norm : float
        ||x_TC(0)||.
    drift_s : float
        |tau(0)| + |m(0)|/b (s); the drift rate is g_alpha rho / (b sqrt(n)).

    Returns
    -------
    FamilyCertificate
    """
    n = schedule.n
    nan = math.nan
    range_m, rho_m = fleet.range_m, fleet.rho_m
    covers = (
        f"every network the flown fleet can produce within the certified errors (range "
        f"{range_m:g} m, timing and rho = {rho_m:.3g} m)"
    )

    def fail(
        reason: str, fam: RangeFamily | None, rounds: int, gain: float, k: float
    ) -> FamilyCertificate:
        return FamilyCertificate(False, reason, nan, nan, nan, nan, gain, k, fam, rounds, covers)

    if not certificate.valid:
        return fail("the nominal full-state certificate is not valid", None, 0, nan, nan)
    lam, kappa1, kappa2 = certificate.rate, certificate.kappa1, certificate.kappa2
    nominal_xi = kappa1 * x_tc0_norm + kappa2 * g_alpha * rho_m
    drift_rate = g_alpha * rho_m / (b * math.sqrt(n))
    if not drift_rate < 1.0:
        return fail(f"rho = {rho_m:.3g} m lets the fleet's virtual time drift faster than t",
                    None, 0, nan, nan)  # fmt: skip
    s_bound = 1.05 * nominal_xi + 1e-9
    fam: RangeFamily | None = None
    gain = nan
    k_bound = nan  # K >= 1 (t = s): computed only once a family passes with K = 1
    for rounds in range(1, _MAX_ROUNDS + 1):
        fam = range_family(
            schedule, fleet, timing_bound_s=s_bound, drift_s=drift_s, drift_rate=drift_rate
        )
        j_lambda = exposure(fam, lam)
        if a * j_lambda < 1.0 and math.isnan(k_bound):
            k_bound = transition_bound(schedule, a, b, certificate)
        gain = max(k_bound, 1.0) * a * j_lambda if math.isfinite(k_bound) else a * j_lambda
        if not gain < 1.0:
            tolerated = (
                f"a discounted exposure of {1.0 / (k_bound * a):.3g} s" if math.isfinite(k_bound)
                else f"at most a discounted exposure of {1.0 / a:.3g} s (1/a, as K >= 1)"
            )  # fmt: skip
            sampled = fam.sample_motion_m
            has_errors = x_tc0_norm > 0.0 or rho_m > 0.0 or drift_s > 0.0
            return fail(
                f"the flown links may differ from the planned ones on {fam.possible_links} "
                f"sample intervals (exposure int d dt = {fam.exposure_s:.3g} s; a vehicle "
                f"may be up to {fam.max_position_error_m:.3g} m from its planned position at "
                "the same time (rho, the timing bound and the drift of its gamma from t), of "
                f"which {sampled:.3g} m is the planned motion within one sample interval of "
                "the network); the "
                f"certificate tolerates {tolerated} (small gain K a J >= {gain:.3g} >= 1)."
                " To cover the flown network: keep the planned pair distances farther from "
                "the range R than the two vehicles may be from their planned positions"
                + (", lower the initial errors or rho" if has_errors else "")
                + ", or use a network that does not depend on positions",
                fam, rounds, gain, k_bound,
            )  # fmt: skip
        xi = (kappa1 * x_tc0_norm + kappa2 * g_alpha * rho_m) / (1.0 - gain)
        if xi < s_bound:
            break
        s_bound = 1.05 * xi
    else:
        return fail(
            "no self-consistent timing bound: the family grows as fast as the bound it needs",
            fam, _MAX_ROUNDS, gain, k_bound,
        )  # fmt: skip
    assert fam is not None
    constants = perturbed_constants(certificate, k_bound, a, fam)
    if constants is None:
        return fail("no positive decay rate survives the flown links", fam, rounds, gain, k_bound)
    rate, k1, k2, _ = constants
    return FamilyCertificate(
        valid=True, reason="", rate=rate, kappa1=k1, kappa2=k2, xi_sup=xi, small_gain=gain,
        transition_bound=k_bound, family=fam, rounds=rounds, covers=covers,
    )  # fmt: skip


def perturbed_constants(
    certificate: FullStateCertificate, k_bound: float, a: float, family: RangeFamily
) -> tuple[float, float, float, float] | None:
    r"""(rate, kappa1, kappa2, g) of every system x' = A_N x + B (alpha + a D Q^T xi) in ``family``.

    g = K a J_lambda must be < 1; the rate is lambda - mu for the largest listed fraction
    (lambda - mu)/lambda whose decay gain K a J_mu stays within a quarter of the room 1 - g,
    kappa1 = kappa1_N / (1 - K a J_mu) and kappa2 = kappa2_N / (1 - g) (module docstring).
    None when g >= 1 or no rate is left.

    Parameters
    ----------
    certificate : FullStateCertificate
        The nominal certificate (its rate, kappa1 and kappa2).
    k_bound : float
        K of :func:`transition_bound`.
    a : float
        Gain a of (20).
    family : RangeFamily
        d(t) on the sample intervals and after them.
    """
    lam = certificate.rate
    gain = k_bound * a * exposure(family, lam)
    if not gain < 1.0:
        return None
    limit = gain + _GAIN_SLACK * (1.0 - gain)
    for frac in _RATE_FRACTIONS:
        decay_gain = k_bound * a * exposure(family, lam * (1.0 - frac))
        if decay_gain <= limit:
            return (
                frac * lam,
                certificate.kappa1 / (1.0 - decay_gain),
                certificate.kappa2 / (1.0 - gain),
                gain,
            )
    return None
