r"""Desired offsets o(t) and the virtual leader of the coordination law (20).

The fleet is coordinated when gamma_i - gamma_j = o_i(t) - o_j(t) for all i, j (o = 0 is the
paper's simultaneous arrival (15)). :class:`OffsetSchedule` holds piecewise-constant offsets,
e.g. the phase-on-orbit separations of the flight test (Fig. 10b: 180, 90, 180, 270 deg), and
:class:`VirtualLeader` describes a reference gamma_0(t) = t (absolute time, the "virtual
vehicle" of the paper's footnote 3) heard by chosen vehicles, which adds
-a m_i (gamma_i - o_i - gamma_0) to their gamma_ddot.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from fleetsync.coordination._jit import INTERNAL
from fleetsync.coordination.networks import TIME_SLACK

__all__ = ["OffsetSchedule", "VirtualLeader", "offsets_core", "offsets_kernel"]


@njit(cache=True)
def offsets_kernel(
    times: NDArray[np.float64], offsets: NDArray[np.float64], t: float
) -> NDArray[np.float64]:
    """o(t) from an :class:`OffsetSchedule`'s arrays, shape (n,); for the simulation loop.

    Row s of ``offsets`` holds on [times[s], times[s+1]) (with the networks' TIME_SLACK at the
    switches); the first row holds before times[0], the last after times[-1].
    """
    return offsets_core(times, offsets, t)


@njit(**INTERNAL)
def offsets_core(times, offsets, t):
    """:func:`offsets_kernel` for compiled callers (no Python wrapper compiled)."""
    n_seg = offsets.shape[0]
    seg = 0
    for s in range(1, n_seg):
        if times[s] <= t + TIME_SLACK:
            seg = s
        else:
            break
    return offsets[seg].copy()


def _readonly(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a = np.ascontiguousarray(a, dtype=np.float64).copy()
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class OffsetSchedule:
    """Piecewise-constant desired offsets: o(t) = offsets[s] on [times[s], times[s+1]).

    The last row is held after times[-1] (and the first before times[0]).

    Parameters
    ----------
    times : array_like, shape (S+1,)
        Switching times (s), strictly increasing, times[0] = 0; times[-1] may be inf.
    offsets : array_like, shape (S, n)
        Desired offsets o_i (s of virtual time) of each interval; only differences matter.

    Attributes
    ----------
    times, offsets : ndarray
        Read-only contiguous float64 copies, the arrays :func:`offsets_kernel` takes.
    """

    times: NDArray[np.float64]
    offsets: NDArray[np.float64]

    def __init__(self, times: ArrayLike, offsets: ArrayLike) -> None:
        t = np.asarray(times, dtype=np.float64)
        o = np.asarray(offsets, dtype=np.float64)
        if t.ndim != 1 or t.size < 2:
            raise ValueError(f"times must be 1-D with S+1 >= 2 switching times, got {t.shape}")
        if not np.all(np.isfinite(t[:-1])) or np.isnan(t[-1]) or np.any(np.diff(t) <= 0):
            raise ValueError("times must be strictly increasing, finite except times[-1] = inf")
        if t[0] != 0.0:
            raise ValueError(f"times[0] must be 0 (the mission clock's start), got {t[0]}")
        if o.ndim != 2 or o.shape[0] != t.size - 1 or o.shape[1] < 1:
            raise ValueError(
                f"offsets must have shape (S, n) with S = {t.size - 1} intervals, got {o.shape}"
            )
        if not np.all(np.isfinite(o)):
            raise ValueError("offsets must be finite")
        object.__setattr__(self, "times", _readonly(t))
        object.__setattr__(self, "offsets", _readonly(o))

    @classmethod
    def constant(cls, offsets: ArrayLike, duration_s: float = 1.0) -> OffsetSchedule:
        """Offsets that never change (e.g. a scheduled arrival: o_i = t_i* - t*)."""
        o = np.atleast_1d(np.asarray(offsets, dtype=np.float64))
        if o.ndim != 1:
            raise ValueError(f"offsets must be 1-D (n,), got shape {o.shape}")
        if not duration_s > 0:
            raise ValueError(f"duration_s must be > 0 (s), got {duration_s}")
        return cls([0.0, float(duration_s)], o[None])

    @classmethod
    def from_phase_deg(
        cls, times: ArrayLike, phase_deg: ArrayLike, orbit_period_s: float
    ) -> OffsetSchedule:
        """Offsets from phase-on-orbit angles for vehicles sharing one closed orbit.

        On an orbit flown in orbit_period_s at constant speed, being phi degrees ahead means
        being phi / 360 * orbit_period_s ahead in virtual time: o_i = phi_i / 360 * P.

        Parameters
        ----------
        times : array_like, shape (S+1,)
            Switching times (s).
        phase_deg : array_like, shape (S, n)
            Phase of each vehicle (deg) per interval, e.g. [[180, 0], [90, 0], ...] for a
            separation of 180 then 90 deg between vehicle 0 and vehicle 1.
        orbit_period_s : float
            Time to fly the orbit once at gamma_dot = 1 (s).
        """
        if not (np.isfinite(orbit_period_s) and orbit_period_s > 0):
            raise ValueError(f"orbit_period_s must be finite and > 0 (s), got {orbit_period_s}")
        return cls(times, np.asarray(phase_deg, dtype=np.float64) / 360.0 * orbit_period_s)

    @property
    def n(self) -> int:
        """Number of vehicles."""
        return int(self.offsets.shape[1])

    @property
    def switch_times(self) -> NDArray[np.float64]:
        """Times (s) where o(t) changes (interior entries of times)."""
        return self.times[1:-1]

    def at(self, t: float | ArrayLike) -> NDArray[np.float64]:
        """o(t): shape (n,) for a scalar t, (m, n) for t of shape (m,)."""
        tt = np.asarray(t, dtype=np.float64)
        s = np.searchsorted(self.times, tt + TIME_SLACK, side="right") - 1
        s = np.clip(s, 0, self.offsets.shape[0] - 1)
        return self.offsets[s].copy()


@dataclass(frozen=True)
class VirtualLeader:
    """A virtual leader gamma_0(t) = t + gamma0_at_zero heard by the vehicles ``linked``.

    Parameters
    ----------
    linked : sequence of int
        Indices of the vehicles that hear the leader.
    n_vehicles : int
        Number of vehicles (validates the indices).
    weight : float
        Link weight m_i > 0 of each leader link (1 is an ordinary link).
    gamma0_at_zero : float
        gamma_0(0) (s); 0 keeps the mission on absolute time.
    """

    linked: tuple[int, ...]
    n_vehicles: int
    weight: float = 1.0
    gamma0_at_zero: float = 0.0

    def __init__(
        self,
        linked: Sequence[int],
        n_vehicles: int,
        weight: float = 1.0,
        gamma0_at_zero: float = 0.0,
    ) -> None:
        if int(n_vehicles) != n_vehicles or n_vehicles < 1:
            raise ValueError(f"n_vehicles must be a positive integer, got {n_vehicles}")
        idx = tuple(int(i) for i in linked)
        for i, raw in zip(idx, linked, strict=True):
            if i != raw or not (0 <= i < n_vehicles):
                raise ValueError(
                    f"linked names vehicle {raw}, but vehicles are 0..{int(n_vehicles) - 1}"
                )
        if len(set(idx)) != len(idx):
            raise ValueError(f"linked lists a vehicle twice: {list(idx)}")
        if not idx:
            raise ValueError("linked must name at least one vehicle")
        if not (np.isfinite(weight) and weight > 0):
            raise ValueError(f"weight must be finite and > 0, got {weight}")
        if not np.isfinite(gamma0_at_zero):
            raise ValueError(f"gamma0_at_zero must be finite, got {gamma0_at_zero}")
        object.__setattr__(self, "linked", idx)
        object.__setattr__(self, "n_vehicles", int(n_vehicles))
        object.__setattr__(self, "weight", float(weight))
        object.__setattr__(self, "gamma0_at_zero", float(gamma0_at_zero))

    def gain_mask(self) -> NDArray[np.float64]:
        """leader_gain_mask of :func:`fleetsync.coordination.law.coordination_acceleration`, shape (n,)."""
        m = np.zeros(self.n_vehicles)
        m[list(self.linked)] = self.weight
        return m

    def gamma0(self, t: float | ArrayLike) -> float | NDArray[np.float64]:
        """gamma_0(t) = t + gamma0_at_zero (s); a float for a scalar t."""
        g = np.asarray(t, dtype=np.float64) + self.gamma0_at_zero
        return float(g) if g.ndim == 0 else g
