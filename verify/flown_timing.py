r"""The reachable set of the coordination dynamics over the range network that is flown.

A range-limited network links the flown positions p_i(gamma_i) + e_x,i, so the flown
Laplacian L_F(t) differs from any schedule fixed in advance on the links whose distance in
flight is uncertain. The nominal schedule L_C here is the network of the fleet's *central
flight*: law (20) over the range network with the mission's exact initial state, ideal
following and no inputs (:func:`central_schedule`), sampled every 0.02 s. The reachable set on
L_C has that flight, very nearly, as its centre; the uncertainty about it comes from the
following inputs (||alpha|| <= g_alpha rho), the tracking errors (rho) and the links
themselves. With e = gamma - o, law (20) over L_F is law (20) over L_C with one more input
entering like alpha,

.. math::
    \beta_i(t) = a \sum_{j} \big(L_F(t) - L_C(t)\big)_{ij} e_j
        = a \sum_{j:\,(i,j) \in P(t)} s_{ij}(t)\,(e_i - e_j), \quad s_{ij} \in \{-1, 0, 1\},

(range links have weight 1), so |beta_i(t)| <= a sum_{j: (i,j) in P(t)} G_ij(t) wherever
|e_i - e_j| <= G_ij(t): a bounded perturbation on exactly the pair differences of the links
that may differ, P(t). It does not move the fleet's mean (1^T D = 0): tau = mean(e) obeys
tau(t) - t = tau(0) + m(0) (1 - e^{-b t}) / b +- g_alpha rho t / (b sqrt n), m = mean(gamma_dot) - 1.

**The links that may differ.** gamma_i - t = (e_i - tau) + o_i + (tau - t), and the reachable
set bounds e_i - tau above and below on every cell (its signed ``deviation_cells``), so on a
sample interval [t_k, t_k+1] vehicle i flies p_i(gamma) for some gamma in [A_i, B_i] (from
the lower bound at t_k to the upper one at t_k+1) and is within eps_i = rho + max(C_i(B_i) -
C_i(M_i), C_i(M_i) - C_i(A_i)) of p_i(M_i), M_i = (A_i + B_i) / 2, C_i the integral of its
path's speed bound. A link is certain where ||p_i(M_i) - p_j(M_j)|| + eps_i + eps_j <= R,
absent where the distance minus them is > R, possible otherwise; P(t) holds the possible ones
and those certain against L_C (:func:`fleetsync.verify.family.classify_links`).

**Fixed point.** G and the deviation bounds are a hypothesis H: they set P(t) and
beta_bar(t). The reachable set with that input envelope
(:func:`fleetsync.verify.timing.reachable_timing`, per cell) then bounds every pair gap and
deviation by H'. If H' < H on the interior of every cell (strictly; H takes the larger side at
a breakpoint), H holds for all t: let t_1 be the first time a gap or deviation reaches its
bound; on [0, t_1] the hypothesis holds, the flown inputs are within the envelope, and a
flight that continues after t_1 with beta = 0 (also within it) equals this one on [0, t_1],
so the bound keeps it below H at t_1; a contradiction. The iteration starts from the
central flight's reachable set and inflates the uncertain part of H' (its radius about the
centre) by 25 % after a running max over +-0.25 s, plus a floor, until H' < H holds, or gives
up after a few rounds, or once a round's gaps are four times the central flight's (the links
that may change carry too much of the coordination). Everything the reachable set proves then
holds for the flown fleet: the pair gaps (Remark 6), the gamma_dot range and sup
|gamma_ddot| ((6)-(7)).

Cost: the central flight (a few thousand numpy steps), and one reachable set per round.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetsync.geometry.trajectory import Trajectory
from fleetsync.verify.certificate import LaplacianSchedule
from fleetsync.verify.family import RangeFamily, classify_links
from fleetsync.verify.timing import PiecewiseBound, ReachOptions, TimingBound, reachable_timing

__all__ = [
    "FlownTiming",
    "RangePaths",
    "central_schedule",
    "flown_links",
    "range_paths",
    "reachable_flown_timing",
    "speed_bound",
]

FloatArray = NDArray[np.float64]
_INFLATE = 1.25
_FLOOR_S = 1e-9
_FLOOR_REL = 1e-4  # of the largest gap
_SMOOTH_S = 0.25
_MAX_ROUNDS = 8
_DIVERGED = 4.0  # a round's largest gap over the central flight's: the iteration runs away
_SAMPLE_S = 0.02  # the links' sample intervals (the central schedule's and the family's)
_STEP_S = 0.002  # the central flight's integration step


@dataclass(frozen=True, eq=False)
class RangePaths:
    """A range-limited fleet's planned paths and how far the flown vehicles may stray.

    Attributes
    ----------
    position : callable
        tau (..., n) -> p_i(tau_i), (..., n, 3) (m); held at the start before 0 and at the
        goal after t*_i.
    travel : callable
        tau (..., n) -> C_i(tau_i) (m): an upper bound, nondecreasing in tau, on the length of
        path i from 0 to tau_i; C_i(v) - C_i(u) bounds ||p_i(v) - p_i(u)||.
    durations_s : ndarray, shape (n,)
        t*_i (s).
    range_m : float
        R (m).
    rho_m : float
        The tracking bound rho (m).
    offsets_s : ndarray, shape (n,)
        The constant desired offsets o_i (s).
    """

    position: Callable[[FloatArray], FloatArray]
    travel: Callable[[FloatArray], FloatArray]
    durations_s: FloatArray
    range_m: float
    rho_m: float
    offsets_s: FloatArray


def speed_bound(trajectory: Trajectory, times: np.ndarray) -> np.ndarray:
    r"""s_k >= sup ||x'(t)|| on each [t_k, t_k+1] (K,), m/s.

    On a piece, ||x'|| is Lipschitz with constant A_p = max ||x''|| (the largest control
    point of the piece's acceleration hodograph bounds it, by the convex hull), so on a
    stretch [u, w] of one piece sup ||x'|| <= (||x'(u+)|| + ||x'(w-)|| + A_p (w - u)) / 2,
    and never above the piece's velocity hull. A sample interval is cut at the piece breaks
    inside it (the velocity may jump there); after t* the path is held at rest (0).
    """
    from fleetsync.geometry import bernstein as bz

    vel = trajectory.derivative_points(1)
    hull = np.linalg.norm(vel, axis=-1).max(axis=1)  # (P,)
    lip = np.linalg.norm(trajectory.derivative_points(2), axis=-1).max(axis=1)
    breaks, end = trajectory.breaks, trajectory.duration
    cuts = np.clip(times, 0.0, end)
    grid = np.unique(np.concatenate([cuts, breaks]))
    lo, hi = grid[:-1], grid[1:]
    piece = np.clip(np.searchsorted(breaks, 0.5 * (lo + hi), side="right") - 1, 0, hull.size - 1)
    width = breaks[piece + 1] - breaks[piece]
    s_lo, s_hi = np.empty(lo.size), np.empty(lo.size)
    for p in np.unique(piece):
        sel = piece == p
        for ends, out in ((lo, s_lo), (hi, s_hi)):
            tau = np.clip((ends[sel] - breaks[p]) / width[sel], 0.0, 1.0)
            out[sel] = np.linalg.norm(bz.evaluate(vel[p], tau), axis=-1)
    seg = np.minimum(0.5 * (s_lo + s_hi + lip[piece] * (hi - lo)), hull[piece])
    # each sample interval is the union of the stretches between its ends
    first = np.searchsorted(grid, cuts[:-1], side="left")
    last = np.searchsorted(grid, cuts[1:], side="left")
    out = np.zeros(times.size - 1)
    held = last > first  # the rest have zero length: past t*
    if np.any(held):
        out[held] = np.maximum.reduceat(seg, first[held])
    return out


def range_paths(
    trajectories: Sequence[Trajectory],
    *,
    range_m: float,
    rho_m: float,
    offsets_s: ArrayLike,
    sample_dt_s: float = _SAMPLE_S,
) -> RangePaths:
    """:class:`RangePaths` of planned trajectories: exact positions, and the travel from
    their speed bounds (:func:`speed_bound`) on a grid of ``sample_dt_s``."""
    paths = list(trajectories)
    horizon = max(tr.duration for tr in paths)
    times = np.arange(0.0, horizon + 1.5 * sample_dt_s, sample_dt_s)
    speeds = np.stack([speed_bound(tr, times) for tr in paths], axis=1)
    cum = np.vstack([np.zeros((1, len(paths))), np.cumsum(speeds * np.diff(times)[:, None], 0)])

    def position(tau: FloatArray) -> FloatArray:
        tau = np.asarray(tau, dtype=float)
        out = np.empty((*tau.shape, 3))
        for i, tr in enumerate(paths):
            out[..., i, :] = tr.evaluate(tau[..., i].ravel()).reshape(*tau.shape[:-1], 3)
        return out

    def travel(tau: FloatArray) -> FloatArray:
        tau = np.asarray(tau, dtype=float)
        out = np.empty(tau.shape)
        for i in range(len(paths)):
            out[..., i] = np.interp(tau[..., i], times, cum[:, i])
        return out

    return RangePaths(position, travel, np.array([tr.duration for tr in paths]),
                      float(range_m), float(rho_m), np.asarray(offsets_s, dtype=float))  # fmt: skip


def central_schedule(
    paths: RangePaths, a: float, b: float, gamma0: ArrayLike, gamma_dot0: ArrayLike
) -> LaplacianSchedule:
    """The network of the central flight: law (20) over the range links of p_i(gamma_i),
    from gamma(0) (absolute, s) and gamma_dot(0), ideal following, no inputs (semi-implicit
    Euler steps of 2 ms), sampled every 0.02 s until every vehicle has arrived; terminal.
    """
    g = np.asarray(gamma0, dtype=float).copy()
    gd = np.asarray(gamma_dot0, dtype=float).copy()
    n = g.size
    off = ~np.eye(n, dtype=bool)
    per = round(_SAMPLE_S / _STEP_S)
    end = float(paths.durations_s.max()) + 60.0
    # positions on a 2 ms table, linearly interpolated: the central flight only chooses the
    # nominal schedule, which need not be the flight exactly (every link it gets wrong is a
    # link that may differ, and is covered as one)
    taus = np.arange(0.0, float(paths.durations_s.max()) + 2 * _STEP_S, _STEP_S)
    table = paths.position(np.repeat(taus[:, None], n, axis=1))  # (T, n, 3)
    cols = np.arange(n)
    times: list[float] = []
    links: list[NDArray[np.bool_]] = []
    k = 0
    while True:
        u = np.clip(g / _STEP_S, 0.0, taus.size - 1.000001)
        j = u.astype(np.int64)
        w = (u - j)[:, None]
        p = (1.0 - w) * table[j, cols] + w * table[j + 1, cols]
        adj = (np.linalg.norm(p[:, None] - p[None], axis=-1) <= paths.range_m) & off
        if k % per == 0:
            times.append(k * _STEP_S)
            links.append(adj)
            if len(times) > 1 and (np.all(g >= paths.durations_s) or times[-1] >= end):
                break
        lap = np.diag(adj.sum(axis=1)) - adj
        gd = gd + _STEP_S * (-b * (gd - 1.0) - a * lap @ (g - paths.offsets_s))
        g = g + _STEP_S * gd
        k += 1
    return LaplacianSchedule.from_samples(np.array(times), np.array(links, dtype=float))


@dataclass(frozen=True, eq=False)
class FlownTiming:
    """The reachable set over every flown range network (module docstring).

    Attributes
    ----------
    bound : TimingBound
        What it proves for the flown fleet (``valid`` False, with the reason, when the fixed
        point was not reached).
    family : RangeFamily or None
        The link classification of the last round.
    rounds : int
        Fixed-point rounds.
    perturbation_max : float
        The largest beta_bar_i(t) of the last round (1/s).
    """

    bound: TimingBound
    family: RangeFamily | None
    rounds: int
    perturbation_max: float

    def to_dict(self, prefix: str = "reach_flown_") -> dict[str, object]:
        """The bound's flat keys and the fixed point's (``prefix``; NaN as None)."""
        fam = self.family
        pert = self.perturbation_max
        return {
            **self.bound.to_dict(prefix),
            f"{prefix}rounds": int(self.rounds),
            f"{prefix}perturbation_max": float(pert) if math.isfinite(pert) else None,
            f"{prefix}position_error_m": None if fam is None else fam.max_position_error_m,
            f"{prefix}possible_link_intervals": None if fam is None else fam.possible_links,
        }


def _square(pairs_values: FloatArray, n: int) -> FloatArray:
    """(K, P) pair values in np.triu_indices order -> (K, n, n) symmetric, zero diagonal."""
    iu, ju = np.triu_indices(n, 1)
    out = np.zeros((pairs_values.shape[0], n, n))
    out[:, iu, ju] = pairs_values
    out[:, ju, iu] = pairs_values
    return out


def _envelope(family: RangeFamily, gaps: PiecewiseBound, a: float, n: int) -> PiecewiseBound:
    """beta_bar_i = a sum over the links that may differ of the hypothesis' pair gap."""
    assert family.differing is not None and family.tail_differing is not None
    t = family.times
    on_intervals = _square(gaps.max_over(t[:-1], t[1:]), n)
    beta = a * np.einsum("kij,kij->ki", family.differing, on_intervals)
    after = _square(gaps.max_over([t[-1]], [max(t[-1], gaps.times[-1]) + 1.0]), n)[0]
    beta_tail = a * (family.tail_differing * after).sum(axis=1)
    return PiecewiseBound(t, beta, beta_tail)


def _running_max(values: FloatArray, times: FloatArray) -> FloatArray:
    """max over +-_SMOOTH_S of each cell's value (cells of ``times``), per column."""
    from scipy.ndimage import maximum_filter1d

    width = float(np.diff(times).max(initial=_SMOOTH_S))
    size = 2 * max(1, math.ceil(_SMOOTH_S / width)) + 1
    return maximum_filter1d(values, size=size, axis=0, mode="nearest")


def _inflated(
    gaps: PiecewiseBound, deviations: PiecewiseBound
) -> tuple[PiecewiseBound, PiecewiseBound]:
    """The next hypothesis (module docstring): the gaps, and the deviations' radius about
    their centre, by 1 + 25 % after a running max over +-_SMOOTH_S, plus a floor; the running
    max keeps a value that dips towards 0 (two vehicles passing each other in time) from
    needing many rounds for a small absolute change there."""
    scale = max(float(gaps.bounds.max(initial=0.0)), float(gaps.tail.max(initial=0.0)))
    floor = _FLOOR_S + _FLOOR_REL * scale
    g = PiecewiseBound(gaps.times, _INFLATE * _running_max(gaps.bounds, gaps.times) + floor,
                       _INFLATE * gaps.tail + floor)  # fmt: skip
    n = deviations.tail.size // 2

    def widen(up: FloatArray, down: FloatArray, smooth: bool) -> FloatArray:
        centre, radius = 0.5 * (up - down), np.maximum(0.5 * (up + down), 0.0)
        if smooth:
            radius = _running_max(radius, deviations.times)
        wide = _INFLATE * radius + floor
        return np.concatenate([centre + wide, -centre + wide], axis=-1)

    d = deviations
    v = PiecewiseBound(d.times, widen(d.bounds[:, :n], d.bounds[:, n:], True),
                       widen(d.tail[:n], d.tail[n:], False))  # fmt: skip
    return g, v


def _below(got: PiecewiseBound, hypothesis: PiecewiseBound) -> bool:
    """G' < G on the interior of every cell of ``got`` and after its end (module docstring:
    with the larger side at a breakpoint, that is G' < G at every point)."""
    t = got.times
    need = hypothesis.min_over(t[:-1], t[1:])
    after = hypothesis.min_over([t[-1]], [max(t[-1], hypothesis.times[-1]) + 1.0])[0]
    return bool(np.all(got.bounds < need) and np.all(got.tail < after))


def flown_links(
    paths: RangePaths,
    schedule: LaplacianSchedule,
    deviations: PiecewiseBound,
    drift: Callable[[FloatArray], tuple[FloatArray, FloatArray]],
    drift_rate: float,
) -> RangeFamily:
    """The links that may differ from ``schedule`` on each 0.02 s interval (module docstring).

    Parameters
    ----------
    paths : RangePaths
    schedule : LaplacianSchedule
        The nominal network (the central flight's).
    deviations : PiecewiseBound
        Upper bounds of e_i - tau (columns 0..n-1) and of tau - e_i (n..2n-1), s.
    drift : callable
        t -> (centre, radius) of tau(t) - t, s.
    drift_rate : float
        The radius' growth rate (< 1), for the time every vehicle has arrived.
    """
    n = paths.durations_s.size
    o = paths.offsets_s
    down_max = np.maximum(deviations.bounds[:, n:].max(axis=0, initial=0.0), deviations.tail[n:])
    low_c = float(np.min(drift(np.array([0.0, 1e9]))[0]))  # theta_c is monotone in t
    # every vehicle certainly at its goal: t + (lower bound of gamma_i - t) >= t*_i
    arrive = (paths.durations_s + down_max - o - low_c) / (1.0 - drift_rate)
    horizon = max(float(arrive.max()), schedule.period, float(paths.durations_s.max()))
    t = np.arange(0.0, horizon + 1.5 * _SAMPLE_S, _SAMPLE_S)
    t0, t1 = t[:-1], t[1:]
    dev = deviations.max_over(t0, t1)
    c0, _ = drift(t0)
    c1, r1 = drift(t1)
    lower = (t0 + np.minimum(c0, c1) - r1)[:, None] - dev[:, n:] + o
    upper = (t1 + np.maximum(c0, c1) + r1)[:, None] + dev[:, :n] + o
    mid = 0.5 * (lower + upper)
    centre = paths.position(mid)
    here = paths.travel(mid)
    eps = paths.rho_m + np.maximum(paths.travel(upper) - here, here - paths.travel(lower))
    dist = np.linalg.norm(centre[:, :, None] - centre[:, None], axis=-1)
    band = eps[:, :, None] + eps[:, None, :]
    goals = paths.position(paths.durations_s[None] + 1.0)[0]
    goal_distance = np.linalg.norm(goals[:, None] - goals[None], axis=-1)
    own = paths.travel(np.repeat(t1[:, None], n, 1)) - paths.travel(np.repeat(t0[:, None], n, 1))
    return classify_links(
        schedule, t, dist - band, dist + band, goal_distance, range_m=paths.range_m,
        rho_m=paths.rho_m, timing_bound_s=float(0.5 * (upper - lower).max(initial=0.0)),
        max_position_error_m=float(eps.max(initial=0.0)),
        sample_motion_m=float(own.max(initial=0.0)),
    )  # fmt: skip


def reachable_flown_timing(
    paths: RangePaths,
    a: float,
    b: float,
    gamma0: ArrayLike,
    gamma_dot0: ArrayLike,
    *,
    alpha_ball: float,
    cell_s: float = 0.025,
) -> FlownTiming:
    r"""Bound the timing of law (20) over every network the flown range-limited fleet makes.

    Parameters
    ----------
    paths : RangePaths
        The planned paths, range R, rho and the constant offsets o.
    a, b : float
        Gains of (20).
    gamma0, gamma_dot0 : array_like, shape (n,)
        gamma_i(0) (s, absolute: vehicle i starts at p_i(gamma_i(0))) and gamma_dot_i(0).
    alpha_ball : float
        r with ||alpha(t)|| <= r (g_alpha rho).
    cell_s : float
        The reachable set's cell width (s).

    Returns
    -------
    FlownTiming
    """
    g0 = np.asarray(gamma0, dtype=float)
    gd0 = np.asarray(gamma_dot0, dtype=float)
    n = g0.size
    e0 = g0 - paths.offsets_s
    covers = (
        f"every network the flown fleet can produce within its certified timing errors "
        f"(range {paths.range_m:g} m, rho = {paths.rho_m:.3g} m)"
    )
    drift_rate = alpha_ball / (b * math.sqrt(n))
    tau0, m0 = float(e0.mean()), float(gd0.mean()) - 1.0

    def drift(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """tau(t) - t: its centre and radius (module docstring)."""
        return tau0 + m0 * -np.expm1(-b * t) / b, drift_rate * t

    schedule = central_schedule(paths, a, b, g0, gd0)

    def reach(envelope: PiecewiseBound | None) -> TimingBound:
        return reachable_timing(
            schedule, a, b, e0, gd0, alpha_ball=alpha_ball, input_envelope=envelope,
            options=ReachOptions(cell_s=cell_s, resolve=True),
        )  # fmt: skip

    def fail(bound: TimingBound, reason: str, fam: RangeFamily | None, rounds: int,
             pert: float) -> FlownTiming:  # fmt: skip
        return FlownTiming(
            replace(bound, valid=False, reason=reason, covers=covers), fam, rounds, pert
        )

    central = reach(None)
    if not central.valid or central.pair_gap_cells is None or central.deviation_cells is None:
        return fail(central, central.reason, None, 0, math.nan)
    if not drift_rate < 1.0:
        return fail(central, f"rho = {paths.rho_m:.3g} m lets the fleet's virtual time drift "
                    "faster than t", None, 0, math.nan)  # fmt: skip
    gaps, devs = _inflated(central.pair_gap_cells, central.deviation_cells)
    fam: RangeFamily | None = None
    pert = math.nan
    got = central
    rounds = 0
    for rounds in range(1, _MAX_ROUNDS + 1):
        fam = flown_links(paths, schedule, devs, drift, drift_rate)
        envelope = _envelope(fam, gaps, a, n)
        pert = max(float(envelope.bounds.max(initial=0.0)), float(envelope.tail.max()))
        got = reach(envelope)
        if not got.valid or got.pair_gap_cells is None or got.deviation_cells is None:
            return fail(got, got.reason, fam, rounds, pert)
        if _below(got.pair_gap_cells, gaps) and _below(got.deviation_cells, devs):
            return FlownTiming(replace(got, covers=covers), fam, rounds, pert)
        if got.max_gap_s > _DIVERGED * central.max_gap_s + _FLOOR_S:
            break  # the iteration runs away: more rounds only take longer to say so
        gaps, devs = _inflated(got.pair_gap_cells, got.deviation_cells)
    assert fam is not None
    return fail(
        got,
        f"the links that may change in flight ({fam.possible_links} link-intervals, a vehicle up "
        f"to {fam.max_position_error_m:.3g} m from where its timing puts it) feed back more "
        f"timing error than they remove: no self-consistent bound in {rounds} rounds "
        f"(perturbation up to {pert:.3g} 1/s). To cover the flown network: keep the planned "
        "pair distances farther from the range R than the two vehicles may be from their "
        "planned positions, lower the initial errors or rho, or use a network that does not "
        "depend on positions",
        fam, rounds, pert,
    )  # fmt: skip
