r"""Communication network models: the adjacency A(t) that the law (20) sees.

Every model gives the adjacency two ways that agree exactly:

- ``model.adjacency(t, positions)``: plain numpy, the reference, returns (n, n) bool;
- ``model.compile(n, duration_s)`` -> :class:`CompiledNetwork`, arrays for the numba
  :func:`adjacency_kernel` that the simulation loop calls every step:

.. math::
    A_{ij}(t) = S_{ij}(t)\, [\|x_i - x_j\| \le R]\, M_{ij}(\lfloor t / T_u \rfloor),
    \qquad i \ne j, \quad A_{ii} = 0,

with S(t) a piecewise-constant schedule, R a communication range (inf: none) and M a packet-loss
mask redrawn every update period T_u. Row i lists the vehicles that vehicle i hears, so a
directed model may give A != A^T (graphs.laplacian is then the in-degree Laplacian).

Models: :class:`AllToAll` (V-A), :class:`RangeLimited` (V-B, R = 20 m), :class:`Lossy` (each link
dropped with probability p per update, seeded), :class:`Scheduled` (edge lists held over time
intervals), and, outside the paper's guarantee (Assumption 2: bidirectional, no delay), directed
variants of Scheduled and Lossy and :class:`Delayed`. Each model has ``within_paper_guarantee``.
Models compose by wrapping: ``Lossy(0.2, 0.1, seed=1, base=RangeLimited(20.0))``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetsync.coordination._jit import TIME_SLACK

__all__ = [
    "TIME_SLACK",
    "AllToAll",
    "CompiledNetwork",
    "Delayed",
    "Lossy",
    "NetworkModel",
    "RangeLimited",
    "Scheduled",
    "adjacency_core",
    "adjacency_kernel",
    "adjacency_series",
]


@dataclass(frozen=True, eq=False)
class CompiledNetwork:
    """Arrays of a network model for :func:`adjacency_kernel` (A(t) in the module docstring).

    Attributes
    ----------
    schedule_times : ndarray, shape (S+1,)
        Switching times (s), strictly increasing, schedule_times[0] = 0. Segment s holds on
        [schedule_times[s], schedule_times[s+1]); the last segment is held for later t and the
        first for t < 0.
    schedule_adjacency : ndarray, shape (S, n, n), float64
        S_ij per segment (all ones off the diagonal when nothing is scheduled).
    range_m : float
        Communication range R (m); inf for none.
    loss_period_s : float
        Update period T_u of the loss masks (s); inf when there is no loss.
    loss_masks : ndarray, shape (U, n, n), float64
        M_ij per update u = floor(t / T_u), clipped to [0, U-1] (ones when there is no loss).
    delay_s : float
        Communication delay (s), 0 for none. The kernel gives which links exist; a delay is
        applied by the loop, which feeds the neighbours' states of t - delay_s to
        :func:`fleetsync.coordination.law.coordination_acceleration_delayed`.
    directed : bool
        True if A(t) may be non-symmetric.
    within_paper_guarantee : bool
        False for directed links or a delay (outside Assumption 2 of the paper).
    duration_s : float
        The horizon the arrays were compiled for (loss masks cover [0, duration_s]).
    """

    schedule_times: NDArray[np.float64]
    schedule_adjacency: NDArray[np.float64]
    range_m: float
    loss_period_s: float
    loss_masks: NDArray[np.float64]
    delay_s: float
    directed: bool
    within_paper_guarantee: bool
    duration_s: float

    @property
    def n(self) -> int:
        """Number of vehicles."""
        return int(self.schedule_adjacency.shape[1])

    def adjacency(self, t: float, positions: ArrayLike) -> NDArray[np.float64]:
        """A(t) from the compiled arrays (calls :func:`adjacency_kernel`), shape (n, n)."""
        from fleetsync.coordination.network_kernels import adjacency_kernel

        pos = _check_positions(positions, self.n)
        return adjacency_kernel(
            self.schedule_times,
            self.schedule_adjacency,
            self.range_m,
            self.loss_period_s,
            self.loss_masks,
            float(t),
            pos,
        )


#: the compiled kernels, in :mod:`fleetsync.coordination.network_kernels`: imported (with numba)
#: on first use, so that the network models (which a mission's validation and the metrics
#: read) do not load numba
_KERNELS = ("adjacency_core", "adjacency_kernel")

if TYPE_CHECKING:
    from fleetsync.coordination.network_kernels import adjacency_core, adjacency_kernel


def __getattr__(name: str) -> object:
    if name in _KERNELS:
        from fleetsync.coordination import network_kernels

        return getattr(network_kernels, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@runtime_checkable
class NetworkModel(Protocol):
    r"""What every network model provides: the links A(t) that the law (20) sees.

    A model says, at every time t and for the vehicles' positions at t, which vehicle hears
    which. It gives that twice, and the two must agree exactly: :meth:`adjacency` in plain
    numpy, the reference that the certificate samples along the plan, and :meth:`compile`,
    arrays for the numba :func:`adjacency_kernel` that the simulation loop calls every step.
    The kernel computes one form only (the module docstring),

    .. math::
        A_{ij}(t) = S_{ij}(t)\, [\|x_i - x_j\| \le R]\, M_{ij}(\lfloor t / T_u \rfloor),

    so a model is a choice of the schedule S, the range R and the loss masks M (and the
    delay applied by the loop); one that does not fit this form needs a new kernel term.

    To add a model: write a frozen dataclass with these four members, check its parameters
    in ``__post_init__`` (``ValueError`` naming the parameter), and let it wrap a ``base``
    model if it restricts another's links (as :class:`RangeLimited` and :class:`Lossy` do,
    combining their arrays with ``dataclasses.replace`` of the base's). A mission file
    reaches it through a network type of :mod:`fleetsync.mission.spec` (a member of the
    ``Network`` union) whose ``links`` builds it and which says whether it is ``random``
    and ``needs_positions``. The tests of ``tests/coordination/test_networks.py`` hold a
    model to the contract: the compiled adjacency equals :meth:`adjacency` at every t.

    Attributes
    ----------
    directed : bool
        True if A(t) may be non-symmetric (i hears j while j does not hear i); the Laplacian
        is then the in-degree one (:func:`fleetsync.coordination.graphs.laplacian`). Outside
        Assumption 2 of the paper.
    within_paper_guarantee : bool
        True if the model keeps Assumption 2 (two-way links, no delay). Only such a network
        can be certified as flown: for the others the certificate's rows certify the two-way,
        undelayed network and say that they cover nothing flown. A wrapping model is within
        the guarantee only if its base is too.

    Notes
    -----
    What is random: a model is deterministic given its parameters. Randomness (the losses
    of :class:`Lossy`) comes from a seed, one independent stream per update
    (``numpy.random.default_rng([seed, u])``), so :meth:`adjacency` at any t and
    :meth:`compile` give the same links, and a rerun the same flight; the mission's network
    type marks such a model ``random``, and a sweep draws its seed per run.

    What it certifies: the certificate (:mod:`fleetsync.mission.certify`) samples
    :meth:`adjacency` along the planned positions at gamma = t up to the last arrival and
    holds the final Laplacian afterwards (a periodic :class:`Scheduled` is certified over
    one period instead). That is exactly the flown network when the links do not depend on
    positions; for a :class:`RangeLimited` model the flown fleet links other vehicles than
    the plan, and only the flown-family row (every link pattern the flown fleet can make)
    covers the flight.
    """

    @property
    def directed(self) -> bool:
        """True if A(t) may be non-symmetric (outside Assumption 2)."""
        ...

    @property
    def within_paper_guarantee(self) -> bool:
        """True if the links are two-way and undelayed (Assumption 2 of the paper)."""
        ...

    def adjacency(self, t: float, positions: ArrayLike) -> NDArray[np.bool_]:
        """The links at time ``t``: row i lists the vehicles that vehicle i hears.

        Parameters
        ----------
        t : float
            Mission time, s (before 0 the first links hold, after the last change the last).
        positions : array_like, shape (n, 3)
            The vehicles' positions at t, m (read only by models whose links depend on them).

        Returns
        -------
        ndarray, shape (n, n), bool
            A(t), False on the diagonal.
        """
        ...

    def compile(self, n: int, duration_s: float) -> CompiledNetwork:
        """The arrays of :func:`adjacency_kernel` that give :meth:`adjacency` on [0, duration_s].

        Parameters
        ----------
        n : int
            Number of vehicles.
        duration_s : float
            The horizon to cover, s (loss masks are drawn for every update up to it).

        Returns
        -------
        CompiledNetwork
            ``compile(n, T).adjacency(t, x)`` equals ``adjacency(t, x)`` for t in [0, T].
        """
        ...


def _check_positions(positions: ArrayLike, n: int | None = None) -> NDArray[np.float64]:
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3 or pos.shape[0] < 1:
        raise ValueError(f"positions must be an (n, 3) array, got shape {pos.shape}")
    if n is not None and pos.shape[0] != n:
        raise ValueError(f"positions must have {n} rows (one per vehicle), got {pos.shape[0]}")
    return pos


def _check_compile_args(n: int, duration_s: float) -> None:
    if int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n}")
    if not (np.isfinite(duration_s) and duration_s >= 0):
        raise ValueError(f"duration_s must be finite and >= 0, got {duration_s}")


def _off_diagonal_ones(n: int) -> NDArray[np.bool_]:
    return ~np.eye(n, dtype=bool)


def _in_range(positions: NDArray[np.float64], range_m: float) -> NDArray[np.bool_]:
    # the same sum of squares, in the same order, as adjacency_kernel (bitwise agreement)
    d = positions[:, None, :] - positions[None, :, :]
    d2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]
    return d2 <= range_m * range_m


def _base_compiled(n: int, duration_s: float) -> CompiledNetwork:
    return CompiledNetwork(
        schedule_times=np.array([0.0, max(duration_s, 0.0) or 1.0]),
        schedule_adjacency=_off_diagonal_ones(n)[None].astype(np.float64),
        range_m=math.inf,
        loss_period_s=math.inf,
        loss_masks=np.ones((1, n, n)),
        delay_s=0.0,
        directed=False,
        within_paper_guarantee=True,
        duration_s=float(duration_s),
    )


@dataclass(frozen=True)
class AllToAll:
    """Every vehicle hears every other at all times (Section V-A: l_ii = n-1, l_ij = -1).

    Nothing is random and nothing depends on positions: the certificate covers the flown
    network exactly. The base of the wrapping models.
    """

    @property
    def directed(self) -> bool:
        """False: every link is two-way."""
        return False

    @property
    def within_paper_guarantee(self) -> bool:
        """True."""
        return True

    def adjacency(self, t: float, positions: ArrayLike) -> NDArray[np.bool_]:
        """Ones off the diagonal, shape (n, n) bool."""
        pos = _check_positions(positions)
        return _off_diagonal_ones(pos.shape[0])

    def compile(self, n: int, duration_s: float) -> CompiledNetwork:
        """Arrays for :func:`adjacency_kernel` over [0, duration_s] (s)."""
        _check_compile_args(n, duration_s)
        return _base_compiled(n, duration_s)


@dataclass(frozen=True)
class RangeLimited:
    """A link between i and j iff ||x_i - x_j|| <= range_m (Section V-B uses 20 m).

    The links depend on the positions: the certificate samples them along the plan, and
    the flown fleet, off its plan by its timing and tracking errors, links others; the
    flown-family row of the certificate covers those. Not random.

    Parameters
    ----------
    range_m : float
        Communication range R > 0 (m).
    base : NetworkModel, optional
        Links further restricted by range (default all-to-all), e.g. a :class:`Scheduled`.
    """

    range_m: float
    base: NetworkModel | None = None

    def __post_init__(self) -> None:
        if not (self.range_m > 0):
            raise ValueError(f"range_m must be > 0 (m), got {self.range_m}")
        if self.base is not None and not isinstance(self.base, NetworkModel):
            raise ValueError(f"base must be a network model, got {type(self.base).__name__}")

    @property
    def _base(self) -> NetworkModel:
        return self.base if self.base is not None else AllToAll()

    @property
    def directed(self) -> bool:
        """The base's (range itself is symmetric)."""
        return self._base.directed

    @property
    def within_paper_guarantee(self) -> bool:
        """The base's."""
        return self._base.within_paper_guarantee

    def adjacency(self, t: float, positions: ArrayLike) -> NDArray[np.bool_]:
        """Base links between vehicles at most range_m apart, shape (n, n) bool."""
        pos = _check_positions(positions)
        return self._base.adjacency(t, pos) & _in_range(pos, self.range_m)

    def compile(self, n: int, duration_s: float) -> CompiledNetwork:
        """Arrays for :func:`adjacency_kernel` over [0, duration_s] (s)."""
        _check_compile_args(n, duration_s)
        inner = self._base.compile(n, duration_s)
        return dataclasses.replace(inner, range_m=min(inner.range_m, float(self.range_m)))


@dataclass(frozen=True, eq=False)
class Lossy:
    """Random packet loss: each link is dropped with probability p, redrawn every period_s.

    Update u covers [u period_s, (u+1) period_s). Its draws come from
    ``numpy.random.default_rng([seed, u])`` (one independent stream per update, so the link
    state at any t is reproducible without replaying earlier updates), one uniform per link:
    per link and per update independent Bernoulli(1 - p) survivals. Undirected: one draw per
    unordered pair (the mask is symmetric); directed: one per ordered pair.

    The random model: the certificate certifies the realisation of ``seed`` (the one the
    simulation flies) and estimates, from other seeds, how likely a flight's own draw is
    certified. The links do not depend on positions (unless the base's do).

    Parameters
    ----------
    p : float
        Drop probability in [0, 1].
    period_s : float
        Update period (s), > 0.
    seed : int
        Non-negative seed.
    base : NetworkModel, optional
        The links that can be lost (default all-to-all).
    directed : bool
        Drop the two directions of a link independently (outside the paper's guarantee).
    """

    p: float
    period_s: float
    seed: int
    base: NetworkModel | None
    directed_loss: bool

    def __init__(
        self,
        p: float,
        period_s: float,
        seed: int,
        base: NetworkModel | None = None,
        directed: bool = False,
    ) -> None:
        if not (0.0 <= p <= 1.0):
            raise ValueError(f"p (drop probability) must be in [0, 1], got {p}")
        if not (period_s > 0 and np.isfinite(period_s)):
            raise ValueError(f"period_s must be finite and > 0 (s), got {period_s}")
        if isinstance(seed, bool) or int(seed) != seed or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed}")
        if base is not None and not isinstance(base, NetworkModel):
            raise ValueError(f"base must be a network model, got {type(base).__name__}")
        object.__setattr__(self, "p", float(p))
        object.__setattr__(self, "period_s", float(period_s))
        object.__setattr__(self, "seed", int(seed))
        object.__setattr__(self, "base", base)
        object.__setattr__(self, "directed_loss", bool(directed))

    @property
    def _base(self) -> NetworkModel:
        return self.base if self.base is not None else AllToAll()

    @property
    def directed(self) -> bool:
        """True with directed losses, or a directed base."""
        return self.directed_loss or self._base.directed

    @property
    def within_paper_guarantee(self) -> bool:
        """False with directed losses; else the base's."""
        return not self.directed_loss and self._base.within_paper_guarantee

    def update_index(self, t: float) -> int:
        """u = floor(t / period_s + TIME_SLACK), 0 for t <= 0."""
        return int(np.floor(t / self.period_s + TIME_SLACK)) if t > 0 else 0

    def mask(self, update: int, n: int) -> NDArray[np.bool_]:
        """Surviving links of update ``update`` for n vehicles, shape (n, n) bool."""
        draws = np.random.default_rng([int(self.seed), int(update)]).random((n, n))
        keep = draws >= self.p
        if not self.directed_loss:
            upper = np.triu(keep, 1)
            keep = upper | upper.T
        np.fill_diagonal(keep, False)
        return keep

    def adjacency(self, t: float, positions: ArrayLike) -> NDArray[np.bool_]:
        """Base links that survive the current update, shape (n, n) bool."""
        pos = _check_positions(positions)
        return self._base.adjacency(t, pos) & self.mask(self.update_index(t), pos.shape[0])

    def compile(self, n: int, duration_s: float) -> CompiledNetwork:
        """Arrays for :func:`adjacency_kernel`; loss masks for every update in [0, duration_s].

        Memory: (floor(duration_s / period_s) + 1) n^2 float64 values.
        """
        _check_compile_args(n, duration_s)
        inner = self._base.compile(n, duration_s)
        if inner.loss_period_s < math.inf:
            raise ValueError("base must not itself be Lossy: use one Lossy with the combined p")
        n_updates = int(np.floor(duration_s / self.period_s)) + 1
        masks = np.stack([self.mask(u, n) for u in range(n_updates)]).astype(np.float64)
        return dataclasses.replace(
            inner,
            loss_period_s=float(self.period_s),
            loss_masks=masks,
            directed=self.directed,
            within_paper_guarantee=self.within_paper_guarantee,
        )


@dataclass(frozen=True, eq=False)
class Scheduled:
    """A scripted switching topology: edge list s holds on [times[s], times[s+1]).

    The first list also holds for t < 0 and the last one after times[-1] (a finite schedule
    ends with its final graph held forever). Not random; the links do not depend on
    positions, so the certificate covers the flown network (a mission's periodic schedule
    is certified over one period with the periodic closure).

    Parameters
    ----------
    times : array_like, shape (S+1,)
        Switching times (s), strictly increasing, times[0] = 0.
    edges : sequence of S sequences of (i, j)
        Links of each interval, by vehicle index 0..n_vehicles-1. Undirected: (i, j) links both
        ways. Directed: (i, j) means vehicle i hears vehicle j.
    n_vehicles : int
        Number of vehicles (validates the indices).
    directed : bool
        Directed links (outside the paper's guarantee).
    """

    times: NDArray[np.float64]
    edges: tuple[tuple[tuple[int, int], ...], ...]
    n_vehicles: int
    directed_links: bool = False

    def __init__(
        self,
        times: ArrayLike,
        edges: Sequence[Sequence[tuple[int, int]]],
        n_vehicles: int,
        directed: bool = False,
    ) -> None:
        t = np.asarray(times, dtype=np.float64)
        if t.ndim != 1 or t.size < 2:
            raise ValueError(
                f"times must be a 1-D array of S+1 >= 2 switching times, got {t.shape}"
            )
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ValueError("times must be finite and strictly increasing")
        if t[0] != 0.0:
            raise ValueError(f"times[0] must be 0 (the mission clock's start), got {t[0]}")
        if int(n_vehicles) != n_vehicles or n_vehicles < 1:
            raise ValueError(f"n_vehicles must be a positive integer, got {n_vehicles}")
        n = int(n_vehicles)
        if len(edges) != t.size - 1:
            raise ValueError(
                f"edges must hold one edge list per interval: {t.size - 1} for {t.size} times, "
                f"got {len(edges)}"
            )
        checked = []
        for s, seg in enumerate(edges):
            pairs = []
            for e in seg:
                if len(e) != 2:
                    raise ValueError(f"edges[{s}] has {e!r}, not a pair (i, j)")
                i, j = e
                for v in (i, j):
                    if int(v) != v or not (0 <= v < n):
                        raise ValueError(
                            f"edges[{s}] names vehicle {v}, but vehicles are 0..{n - 1} "
                            f"(n_vehicles = {n})"
                        )
                if i == j:
                    raise ValueError(f"edges[{s}] has a self-loop ({i}, {j})")
                pairs.append((int(i), int(j)))
            checked.append(tuple(pairs))
        t.setflags(write=False)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "edges", tuple(checked))
        object.__setattr__(self, "n_vehicles", n)
        object.__setattr__(self, "directed_links", bool(directed))

    @property
    def directed(self) -> bool:
        """True when (i, j) means only that i hears j."""
        return self.directed_links

    @property
    def within_paper_guarantee(self) -> bool:
        """True for two-way links."""
        return not self.directed_links

    def segment_adjacency(self) -> NDArray[np.bool_]:
        """The adjacency of every interval, shape (S, n, n) bool."""
        n = self.n_vehicles
        out = np.zeros((len(self.edges), n, n), dtype=bool)
        for s, seg in enumerate(self.edges):
            for i, j in seg:
                out[s, i, j] = True
                if not self.directed_links:
                    out[s, j, i] = True
        return out

    def segment_index(self, t: float) -> int:
        """Index s of the interval holding at t (clipped to the first and last)."""
        s = int(np.searchsorted(self.times, t + TIME_SLACK, side="right")) - 1
        return min(max(s, 0), len(self.edges) - 1)

    def adjacency(self, t: float, positions: ArrayLike) -> NDArray[np.bool_]:
        """The scheduled links at t, shape (n, n) bool."""
        _check_positions(positions, self.n_vehicles)
        return self.segment_adjacency()[self.segment_index(t)]

    def compile(self, n: int, duration_s: float) -> CompiledNetwork:
        """Arrays for :func:`adjacency_kernel` (the whole schedule, whatever duration_s)."""
        _check_compile_args(n, duration_s)
        if n != self.n_vehicles:
            raise ValueError(
                f"n = {n} does not match the schedule's n_vehicles = {self.n_vehicles}"
            )
        base = _base_compiled(n, duration_s)
        return dataclasses.replace(
            base,
            schedule_times=np.array(self.times, dtype=np.float64),
            schedule_adjacency=self.segment_adjacency().astype(np.float64),
            directed=self.directed,
            within_paper_guarantee=self.within_paper_guarantee,
        )


@dataclass(frozen=True)
class Delayed:
    """A base network whose messages arrive delay_s late (outside the paper's guarantee).

    The links are those of the base model at t; what crosses them is the sender's state at
    t - delay_s. The simulation loop keeps that history (CompiledNetwork.delay_s). The
    certificate certifies the undelayed base and covers nothing flown (Theorem 1 has no
    delay); nothing here is random but the base.

    Parameters
    ----------
    base : NetworkModel
    delay_s : float
        Communication delay (s), >= 0.
    """

    base: NetworkModel
    delay_s: float

    def __post_init__(self) -> None:
        if not isinstance(self.base, NetworkModel):
            raise ValueError(f"base must be a network model, got {type(self.base).__name__}")
        if not (np.isfinite(self.delay_s) and self.delay_s >= 0):
            raise ValueError(f"delay_s must be finite and >= 0 (s), got {self.delay_s}")

    @property
    def directed(self) -> bool:
        """The base's."""
        return self.base.directed

    @property
    def within_paper_guarantee(self) -> bool:
        """False for a positive delay; else the base's."""
        return self.delay_s == 0 and self.base.within_paper_guarantee

    def adjacency(self, t: float, positions: ArrayLike) -> NDArray[np.bool_]:
        """The base model's links at t, shape (n, n) bool."""
        return self.base.adjacency(t, positions)

    def compile(self, n: int, duration_s: float) -> CompiledNetwork:
        """The base arrays with delay_s set."""
        inner = self.base.compile(n, duration_s)
        return dataclasses.replace(
            inner,
            delay_s=inner.delay_s + float(self.delay_s),
            within_paper_guarantee=self.within_paper_guarantee,
        )


def adjacency_series(
    model: NetworkModel, times: ArrayLike, positions: ArrayLike
) -> NDArray[np.bool_]:
    """``model.adjacency(t_k, positions[k])`` at every sample, shape (K, n, n) bool.

    The same links, drawn once per update where the model is :class:`Lossy` (or a
    :class:`Delayed` one): a mission's network sampled every 20 ms along its plan redrew the
    loss mask of the current update at every sample, ten times per 0.2 s update.

    Parameters
    ----------
    model : NetworkModel
    times : array_like, shape (K,)
        Sample times (s).
    positions : array_like, shape (K, n, 3)
        Positions of the vehicles at each sample (m).
    """
    t = np.asarray(times, dtype=float)
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 3 or pos.shape[0] != t.shape[0]:
        raise ValueError(f"positions must have shape ({t.shape[0]}, n, 3), got {pos.shape}")
    if isinstance(model, Delayed):
        return adjacency_series(model.base, t, pos)
    if isinstance(model, Lossy):
        links = adjacency_series(model._base, t, pos)
        updates = [model.update_index(float(tk)) for tk in t]
        masks = {u: model.mask(u, pos.shape[1]) for u in dict.fromkeys(updates)}
        return links & np.stack([masks[u] for u in updates])
    return np.stack([model.adjacency(float(tk), pos[k]) for k, tk in enumerate(t)])
