"""Progress from inside an IPOPT solve: the iteration and the constraint violation, throttled.

A lazy round of a large or nearly infeasible mission can run IPOPT for minutes (30 Crazyflies
in a small room: 308 iterations in 122 s, then 362 in 195 s); the round's own line only comes
at its end. :class:`IterationWatch` is an nlpsol ``iteration_callback`` (a ``casadi.Callback``
with the solver's outputs as inputs) that counts IPOPT's iterations and, at most every
``every_s`` seconds once the round has run that long, reports the iteration k, the seconds
so far and the constraint violation max(lb - g, g - ub, 0) of the iterate's g. It never
stops the solve and never changes it: a plan made with the watch is the plan made without it.

This module imports CasADi; :mod:`fleetsync.planner.solve` imports it inside the solve.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np
from numpy.typing import NDArray

__all__ = ["IterationWatch"]


class IterationWatch(ca.Callback):
    """nlpsol ``iteration_callback`` that reports ``(iteration, seconds, violation)`` now and then.

    Parameters
    ----------
    nz, ng : int
        Numbers of variables and constraint rows of the NLP.
    lb, ub : ndarray, shape (ng,)
        Bounds of the rows (the violation is measured against them).
    report : callable(iteration, seconds, violation)
        Called at most every ``every_s`` seconds, the first time ``every_s`` after the start,
        with IPOPT's iteration number (0 at the starting point), the seconds since the start
        and the violation.
    every_s : float
        Seconds between reports (wall time).
    """

    def __init__(
        self,
        nz: int,
        ng: int,
        lb: NDArray[np.float64],
        ub: NDArray[np.float64],
        report: Callable[[int, float, float], None],
        every_s: float,
    ) -> None:
        ca.Callback.__init__(self)
        self._nz, self._ng = int(nz), int(ng)
        self._lb, self._ub = lb, ub
        self._report = report
        self._every_s = float(every_s)
        self.iterations = 0
        self._start = time.perf_counter()
        self._next = self._start + self._every_s
        self._g = list(ca.nlpsol_out()).index("g")
        self.construct("iteration_watch", {})

    def get_n_in(self) -> int:
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        rows = {"x": self._nz, "lam_x": self._nz, "g": self._ng, "lam_g": self._ng, "f": 1}
        return ca.Sparsity.dense(rows.get(name, 0), 1)

    def eval(self, arg: Sequence[ca.DM]) -> list[ca.DM]:
        self.iterations += 1
        now = time.perf_counter()
        if now >= self._next:
            self._next = now + self._every_s
            try:  # a report must never abort the solve
                g = np.asarray(arg[self._g]).ravel()
                violation = float(np.max(np.r_[self._lb - g, g - self._ub, 0.0]))
                # IPOPT calls back at its starting point too: that call is iteration 0
                self._report(self.iterations - 1, now - self._start, violation)
            except Exception:
                pass
        return [ca.DM(0)]
