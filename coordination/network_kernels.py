"""The compiled (numba) adjacency A(t) of a network model, for the closed loop.

Apart from :mod:`fleetsync.coordination.networks` so that the network models (read by a
mission's validation, its metrics and its certificate) do not import numba; that module still
exports both kernels by name, importing this one on first use.

Two forms of the same A(t) = S(t) * [||x_i - x_j|| <= R] * M(floor(t / T_u)):

- :func:`adjacency_kernel` (and :func:`adjacency_core`): the brute-force dense matrix, every
  ordered pair tested, a new (n, n) array per call; the reference.
- :func:`links_core`: the closed loop's, in place in a :class:`LinkScratch` that lives for a
  run. The schedule-and-loss weights S_ij M_ij are recomputed only when the segment or the loss
  update changes; the range mask, symmetric, is tested once per unordered pair, and between
  rebuilds only for the pairs whose distance was within a skin of R at the last rebuild
  (a Verlet list, with the rebuild decided from the displacements actually flown, so the links
  are exactly the brute-force ones: see :func:`links_core`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from fleetsync.coordination._jit import INTERNAL, TIME_SLACK

__all__ = [
    "LinkScratch",
    "adjacency_core",
    "adjacency_kernel",
    "links_adjacency",
    "links_core",
    "links_kernel",
]

#: relative allowance of the Verlet classification for the rounding of the distances (the
#: rounding of a sum of three squares and its square root is below 4e-16 relative)
_ROUNDING = 1e-9


class LinkScratch(NamedTuple):
    """The links of one run, updated in place by :func:`links_core` (n vehicles).

    Attributes
    ----------
    linked : ndarray, shape (n, n), uint8
        [||x_i - x_j|| <= R] off the diagonal (symmetric: the squares of x_i - x_j and of
        x_j - x_i are the same numbers), 0 on it.
    weights_t : ndarray, shape (n, n), float64
        Transposed weights: weights_t[j, i] = S_ij(t) M_ij(t) of the segment and update in
        ``key``, 0 on the diagonal (row j: who hears vehicle j).
    key : ndarray, shape (5,), int64
        Segment and loss update of ``weights_t`` (-1: none yet), 1 if every off-diagonal
        weight is exactly 1, the state of ``linked`` (0: tested at this step only, 1: with a
        valid Verlet list, 2: every pair linked, for R = inf) and the band's number of pairs.
    reference_m : ndarray, shape (n, 3)
        Positions at the last rebuild of the Verlet list (m).
    band : ndarray, shape (max(n (n - 1) / 2, 1), 2), int64
        The pairs (i < j) whose distance was within ``skin_m`` of R at the last rebuild.
    skin_m : float
        Half-width of the band (m); 0 tests every pair at every step.
    columns : ndarray, shape (3, n)
        Work space: the positions of a rebuild, one row per axis (m).
    near : ndarray, shape (n,), uint8
        Work space: a row's band flags at a rebuild.
    """

    linked: NDArray[np.uint8]
    weights_t: NDArray[np.float64]
    key: NDArray[np.int64]
    reference_m: NDArray[np.float64]
    band: NDArray[np.int64]
    skin_m: float
    columns: NDArray[np.float64]
    near: NDArray[np.uint8]

    @staticmethod
    def empty(n: int, skin_m: float) -> LinkScratch:
        """Fresh links for n vehicles (nothing computed yet) with a band of ``skin_m`` (m).

        Parameters
        ----------
        n : int
            Number of vehicles.
        skin_m : float
            Half-width of the Verlet band (m), >= 0; it changes the cost, never the links.

        Returns
        -------
        LinkScratch
        """
        if not skin_m >= 0.0:
            raise ValueError(f"skin_m must be >= 0, got {skin_m}")
        key = np.array([-1, -1, 0, 0, 0], dtype=np.int64)
        return LinkScratch(
            linked=np.zeros((n, n), dtype=np.uint8),
            weights_t=np.zeros((n, n)),
            key=key,
            reference_m=np.zeros((n, 3)),
            band=np.zeros((max(n * (n - 1) // 2, 1), 2), dtype=np.int64),
            skin_m=float(skin_m),
            columns=np.zeros((3, n)),
            near=np.zeros(n, dtype=np.uint8),
        )


@njit(cache=True)
def adjacency_kernel(
    schedule_times: NDArray[np.float64],
    schedule_adjacency: NDArray[np.float64],
    range_m: float,
    loss_period_s: float,
    loss_masks: NDArray[np.float64],
    t: float,
    positions: NDArray[np.float64],
) -> NDArray[np.float64]:
    """A(t) = S(t) * [||x_i - x_j|| <= R] * M(floor(t / T_u)) off the diagonal, shape (n, n).

    Parameters are the fields of :class:`CompiledNetwork`, the time t (s) and the positions
    (n, 3) (m) of the vehicles at t. Returns float64 weights (0 or the schedule's weight).
    """
    return adjacency_core(
        schedule_times, schedule_adjacency, range_m, loss_period_s, loss_masks, t, positions
    )


@njit(**INTERNAL)
def _segment_and_update(schedule_times, n_seg, loss_period_s, n_upd, t):
    """Schedule segment s (last start <= t) and loss update u = floor(t / T_u), clipped."""
    seg = 0
    # last segment whose start is <= t (linear scan: schedules are short)
    for s in range(1, n_seg):
        if schedule_times[s] <= t + TIME_SLACK:
            seg = s
        else:
            break
    upd = 0
    if t > 0.0 and loss_period_s < np.inf:
        upd = int(np.floor(t / loss_period_s + TIME_SLACK))
        if upd > n_upd - 1:
            upd = n_upd - 1
    return seg, upd


@njit(**INTERNAL)
def adjacency_core(
    schedule_times, schedule_adjacency, range_m, loss_period_s, loss_masks, t, positions
):
    """:func:`adjacency_kernel` for compiled callers (no Python wrapper compiled)."""
    n = positions.shape[0]
    if schedule_adjacency.shape[1] != n or loss_masks.shape[1] != n:
        raise ValueError("adjacency_kernel: positions must be (n, 3) for the compiled n")
    seg, upd = _segment_and_update(
        schedule_times, schedule_adjacency.shape[0], loss_period_s, loss_masks.shape[0], t
    )
    r2 = range_m * range_m
    out = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            w = schedule_adjacency[seg, i, j] * loss_masks[upd, i, j]
            if w == 0.0:
                continue
            dx = positions[i, 0] - positions[j, 0]
            dy = positions[i, 1] - positions[j, 1]
            dz = positions[i, 2] - positions[j, 2]
            if dx * dx + dy * dy + dz * dz <= r2:
                out[i, j] = w
    return out


@njit(**INTERNAL)
def _refresh_weights(schedule_adjacency, loss_masks, seg, upd, links):
    """weights_t[j, i] = S_ij M_ij of segment seg and update upd, if not already those."""
    key = links.key
    if key[0] == seg and key[1] == upd:
        return
    n = schedule_adjacency.shape[1]
    wt = links.weights_t
    ones = 1
    for i in range(n):
        for j in range(n):
            w = 0.0
            if i != j:
                # the product in the brute force's order, so the weights are the same numbers
                w = schedule_adjacency[seg, i, j] * loss_masks[upd, i, j]
                if w != 1.0:
                    ones = 0
            wt[j, i] = w
    key[0] = seg
    key[1] = upd
    key[2] = ones


@njit(**INTERNAL)
def _in_range(positions, i, j, r2):
    """1 if ||x_i - x_j||^2 <= R^2 as the brute force computes it, else 0."""
    dx = positions[i, 0] - positions[j, 0]
    dy = positions[i, 1] - positions[j, 1]
    dz = positions[i, 2] - positions[j, 2]
    return 1 if dx * dx + dy * dy + dz * dz <= r2 else 0


@njit(**INTERNAL)
def _rebuild(positions, range_m, links, verlet):
    """Every pair tested; with ``verlet``, the band (i < j) and the reference positions.

    Row by row over all j, on the coordinates laid out per axis, so that the row is one vector
    loop (twice the pairs of i < j, but no strided writes to the column); row i's tests of
    (i, j) and the mirror's of (j, i) give the same numbers ((-x)^2 = x^2).
    """
    n = positions.shape[0]
    r2 = range_m * range_m
    linked = links.linked
    band = links.band
    skin = links.skin_m
    columns = links.columns
    near = links.near
    for i in range(n):
        for c in range(3):
            columns[c, i] = positions[i, c]
    xs = columns[0]
    ys = columns[1]
    zs = columns[2]
    count = 0
    for i in range(n):
        x_i = xs[i]
        y_i = ys[i]
        z_i = zs[i]
        row = linked[i]
        for j in range(n):
            dx = x_i - xs[j]
            dy = y_i - ys[j]
            dz = z_i - zs[j]
            d2 = dx * dx + dy * dy + dz * dz
            row[j] = 1 if d2 <= r2 else 0
            if verlet:
                d = np.sqrt(d2)
                # not (... > ...): a NaN or infinite distance goes into the band
                far = abs(d - range_m) > skin + _ROUNDING * (d + range_m)
                near[j] = 0 if far else 1
        row[i] = 0
        if verlet:
            for j in range(i + 1, n):
                if near[j] != 0:
                    band[count, 0] = i
                    band[count, 1] = j
                    count += 1
    if verlet:
        for i in range(n):
            for c in range(3):
                links.reference_m[i, c] = positions[i, c]
    links.key[3] = 1 if verlet else 0
    links.key[4] = count


@njit(**INTERNAL)
def _all_linked(positions, links):
    """With R^2 = inf and every position finite, every pair is linked (d^2 <= inf: a sum of
    squares of finite differences is a number or +inf, never NaN); True if so, filled once."""
    for i in range(positions.shape[0]):
        for c in range(3):
            if not np.isfinite(positions[i, c]):
                return False
    if links.key[3] != 2:
        linked = links.linked
        n = positions.shape[0]
        for i in range(n):
            for j in range(n):
                linked[i, j] = 0 if i == j else 1
        links.key[3] = 2
        links.key[4] = 0
    return True


@njit(**INTERNAL)
def _max_displacement(positions, reference_m):
    """max_i ||x_i - x_i,ref|| (m); NaN or inf when a position is not finite."""
    worst = 0.0
    for i in range(positions.shape[0]):
        dx = positions[i, 0] - reference_m[i, 0]
        dy = positions[i, 1] - reference_m[i, 1]
        dz = positions[i, 2] - reference_m[i, 2]
        d2 = dx * dx + dy * dy + dz * dz
        if not d2 <= worst:  # NaN propagates
            worst = d2
    return np.sqrt(worst)


@njit(**INTERNAL)
def links_core(
    schedule_times, schedule_adjacency, range_m, loss_period_s, loss_masks, t, positions, links
):
    r"""The links A(t) of :func:`adjacency_core`, in place in ``links`` (a :class:`LinkScratch`).

    A_ij = ``weights_t[j, i]`` if ``linked[i, j]``, else 0 (:func:`links_adjacency`), equal
    to the brute force's number for number. The range mask is tested for every pair (i < j)
    at a rebuild; between rebuilds only for the band, the pairs with
    | ||x_i - x_j|| - R | <= s + 1e-9 (d + R) at the last rebuild (skin s). A pair outside
    the band cannot have crossed R while every vehicle moved less than s / 2 since then:

    .. math::
        \big|\, \|x_i - x_j\| - \|x_i^{ref} - x_j^{ref}\| \,\big|
            \le \|x_i - x_i^{ref}\| + \|x_j - x_j^{ref}\| \le 2 D,

    so the list is rebuilt at the first step with 2 D >= s, D = max_i ||x_i - x_i^ref|| as
    flown (no speed bound is assumed; a NaN or infinite position rebuilds). The 1e-9 relative
    allowance exceeds the rounding of the computed distances (below 4e-16 relative) by far,
    so the floating-point test d^2 <= R^2 of a pair outside the band gives what it gave at the
    rebuild. R <= 0 or a skin of 0 test every pair at every step; R^2 = inf links every pair
    while every position is finite (and tests them all otherwise).

    Parameters
    ----------
    schedule_times, schedule_adjacency, range_m, loss_period_s, loss_masks
        The fields of :class:`fleetsync.coordination.networks.CompiledNetwork` (s, -, m, s, -).
    t : float
        Time (s).
    positions : ndarray, shape (n, 3)
        Positions of the vehicles at t (m).
    links : LinkScratch
        The run's links, updated in place.
    """
    n = positions.shape[0]
    if schedule_adjacency.shape[1] != n or loss_masks.shape[1] != n:
        raise ValueError("links_core: positions must be (n, 3) for the compiled n")
    if links.linked.shape[0] != n or links.weights_t.shape[0] != n:
        raise ValueError("links_core: links must be a LinkScratch for n vehicles")
    seg, upd = _segment_and_update(
        schedule_times, schedule_adjacency.shape[0], loss_period_s, loss_masks.shape[0], t
    )
    _refresh_weights(schedule_adjacency, loss_masks, seg, upd, links)
    if range_m * range_m == np.inf and _all_linked(positions, links):
        return
    skin = links.skin_m
    verlet = range_m > 0.0 and range_m * range_m < np.inf and skin > 0.0
    if verlet and links.key[3] == 1:
        if 2.0 * _max_displacement(positions, links.reference_m) < skin:
            r2 = range_m * range_m
            band = links.band
            linked = links.linked
            for p in range(links.key[4]):
                i = band[p, 0]
                j = band[p, 1]
                v = _in_range(positions, i, j, r2)
                linked[i, j] = v
                linked[j, i] = v
            return
    _rebuild(positions, range_m, links, verlet)


@njit(cache=True)
def links_kernel(
    schedule_times: NDArray[np.float64],
    schedule_adjacency: NDArray[np.float64],
    range_m: float,
    loss_period_s: float,
    loss_masks: NDArray[np.float64],
    t: float,
    positions: NDArray[np.float64],
    links: LinkScratch,
) -> None:
    """:func:`links_core` from Python (the closed loop calls the core).

    Parameters
    ----------
    schedule_times, schedule_adjacency, range_m, loss_period_s, loss_masks
        The fields of :class:`fleetsync.coordination.networks.CompiledNetwork`.
    t : float
        Time (s).
    positions : ndarray, shape (n, 3)
        Positions at t (m).
    links : LinkScratch
        Updated in place.
    """
    links_core(
        schedule_times, schedule_adjacency, range_m, loss_period_s, loss_masks, t, positions, links
    )


@njit(cache=True)
def links_adjacency(links: LinkScratch) -> NDArray[np.float64]:
    """The dense A of ``links`` (A_ij = weights_t[j, i] where linked[i, j]), shape (n, n).

    Parameters
    ----------
    links : LinkScratch
        Links after :func:`links_core`.

    Returns
    -------
    ndarray, shape (n, n)
        What :func:`adjacency_kernel` returns for the same inputs.
    """
    n = links.linked.shape[0]
    out = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if links.linked[i, j] != 0:
                out[i, j] = links.weights_t[j, i]
    return out
