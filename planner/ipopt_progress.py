"""Progress from inside an IPOPT solve: the iteration and the constraint violation, throttled.

A lazy round of a large or nearly infeasible mission can run IPOPT for minutes (30 Crazyflies
in a small room: 308 iterations in 122 s, then 362 in 195 s); the round's own line only comes
at its end. :class:`IterationWatch` is an nlpsol ``iteration_callback`` (a ``casadi.Callback``
with the solver's outputs as inputs) that counts IPOPT's iterations and, at most every
``every_s`` seconds once the round has run that long, reports the iteration k, the seconds
so far and the constraint violation max(lb - g, g - ub, 0) of the iterate's g. It never
stops the solve and never changes it: a plan made with the watch is the plan made without it.

One IPOPT iteration can itself take seconds (a round with every pair and obstacle piece
after the trust radius grew to 16 m: 3-5 s per iteration, 84 s in one round), and the
callback only runs between iterations. :meth:`IterationWatch.running` therefore also starts
a heartbeat thread for the solve (CasADi releases the GIL while IPOPT runs): when
``every_s`` passes without a report, it reports that IPOPT is still inside the next
iteration, with the last iterate's violation. The report callable must then accept calls
from that thread (printing a line does).

This module imports CasADi; :mod:`fleetsync.planner.solve` imports it inside the solve.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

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
    stalled : callable(iteration, seconds, violation), optional
        Called by :meth:`beat` (the heartbeat of :meth:`running`) when ``every_s`` passed
        without a report: IPOPT is inside iteration ``iteration``; the violation is the last
        iterate's (nan before the first).
    clock : callable, optional
        The clock, s (``time.perf_counter``; tests pass their own).
    """

    def __init__(
        self,
        nz: int,
        ng: int,
        lb: NDArray[np.float64],
        ub: NDArray[np.float64],
        report: Callable[[int, float, float], None],
        every_s: float,
        stalled: Callable[[int, float, float], None] | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        ca.Callback.__init__(self)
        self._nz, self._ng = int(nz), int(ng)
        self._lb, self._ub = lb, ub
        self._report = report
        self._stalled = stalled
        self._clock = clock
        self._every_s = float(every_s)
        # the heartbeat's period: a silent stretch is reported within every_s (beat)
        self._tick = max(0.05, min(0.25, 0.25 * self._every_s))
        self.iterations = 0
        self._violation = float("nan")
        self._lock = threading.Lock()
        self._start = clock()
        self._next = self._start + self._every_s
        self._g = list(ca.nlpsol_out()).index("g")
        self.construct("iteration_watch", {})

    def beat(self) -> None:
        """Report that IPOPT is still inside an iteration if ``every_s`` passes silently.

        Called every ``tick`` s (:meth:`running`), it reports once the next beat would come
        after ``every_s`` without a report, so no silent stretch lasts longer than that.
        """
        if self._stalled is None:
            return
        with self._lock:
            now = self._clock()
            if now < self._next - self._tick:
                return
            self._next = now + self._every_s
            inside, violation = self.iterations, self._violation
        try:  # a report must never abort the solve
            self._stalled(inside, now - self._start, violation)
        except Exception:
            pass

    @property
    def tick(self) -> float:
        """Seconds between the heartbeat's calls of :meth:`beat` (at most ``every_s`` / 4)."""
        return self._tick

    @contextmanager
    def running(self) -> Iterator[None]:
        """Context of the solve: a heartbeat thread calls :meth:`beat` while it runs."""
        done = threading.Event()
        with self._lock:
            self._start = self._clock()
            self._next = self._start + self._every_s

        def loop() -> None:
            while not done.wait(self._tick):
                self.beat()

        thread = threading.Thread(target=loop, name="ipopt-heartbeat", daemon=True)
        thread.start()
        try:
            yield
        finally:
            done.set()
            thread.join()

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
        try:  # a report must never abort the solve
            g = np.asarray(arg[self._g]).ravel()
            violation = float(np.max(np.r_[self._lb - g, g - self._ub, 0.0]))
        except Exception:
            violation = float("nan")
        with self._lock:
            self.iterations += 1
            self._violation = violation
            now = self._clock()
            due = now >= self._next
            if due:
                self._next = now + self._every_s
            k = self.iterations - 1  # IPOPT calls back at its start too: iteration 0
        if due:
            try:
                self._report(k, now - self._start, violation)
            except Exception:
                pass
        return [ca.DM(0)]
