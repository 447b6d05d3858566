"""A run folder's figures, drawn in a second Python process while the command goes on.

Drawing the eight PNGs of ``fleetsync run`` (matplotlib's import, the artists, the Agg
rendering) took about 2 s of a 5.7 s warm run, all of it on the critical path although no
later stage reads a figure. :class:`FigureProcess` hands each figure's inputs (a
:class:`FigureJob`: the builder's name and its arguments, pickled) to one worker process of
a :class:`concurrent.futures.ProcessPoolExecutor`, which draws them while the command
certifies and simulates. On Linux the worker is forked from the command at its first figure
(:data:`START`), so it has numpy and the planner already and only imports matplotlib (its
initializer does that at once); elsewhere it is a new interpreter. On two cores the figures
then cost the command only the last figure's wait. A process limited to one CPU draws them
itself: there a second process would only add its start. A busy machine gives the same
trade: the process pays off when a core is free.

The figures are the same bytes: the builder runs the same code on the same numbers
(pickle carries floats and arrays exactly) and Agg's output depends on nothing else. Each
file is written atomically (``mission.atomicfile.write_figure``), so an interrupted command
leaves each figure complete or absent: Ctrl-C reaches the worker too (it is in the
command's process group), whose KeyboardInterrupt removes its temporary file, and
:meth:`FigureProcess.abort` cancels the figures not yet started.

This module imports neither numpy nor matplotlib.
"""

from __future__ import annotations

import importlib
import os
import sys
import traceback
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

from fleetsync.mission.atomicfile import write_figure

__all__ = ["START", "FigureError", "FigureJob", "FigureProcess", "draw"]

#: How the worker starts (a :mod:`multiprocessing` start method): forked from the command at
#: its first figure on Linux (cheap, and safe for a child that only draws), else a new
#: interpreter.
START = "fork" if sys.platform == "linux" else "spawn"

#: Modules whose functions may build a figure (``module:function``): the worker imports
#: these (and matplotlib) first thing, before its first job.
BUILDER_MODULES = ("fleetsync.mission.figures", "fleetsync.planner.figures")


class FigureError(RuntimeError):
    """A figure could not be drawn (a bug: the command exits 1 after its other files)."""


@dataclass(frozen=True)
class FigureJob:
    """One PNG of a run folder: ``figures/<name>.png`` = ``builder(*args, **kwargs)``.

    Attributes
    ----------
    folder : Path
        The run folder.
    name : str
        File name without ``.png``.
    builder : str
        ``"module:function"``, a function of one of :data:`BUILDER_MODULES` that returns a
        matplotlib Figure.
    args, kwargs
        Its arguments (picklable: arrays, plans, floats).
    dpi : int
        Resolution of the PNG, dots per inch.
    """

    folder: Path
    name: str
    builder: str
    args: tuple[object, ...] = ()
    kwargs: dict[str, object] = field(default_factory=dict)
    dpi: int = 90


def draw(job: FigureJob) -> Path:
    """Build the job's figure and write it (atomically), in this process."""
    module, _, function = job.builder.partition(":")
    if module not in BUILDER_MODULES:
        raise ValueError(f"{job.builder}: not a figure builder of {', '.join(BUILDER_MODULES)}")
    figure = getattr(importlib.import_module(module), function)(*job.args, **job.kwargs)
    return write_figure(job.folder, job.name, figure, dpi=job.dpi)


def _prepare_worker() -> None:
    """The worker's imports, before its first job arrives."""
    import matplotlib.backends.backend_agg  # noqa: F401

    for module in BUILDER_MODULES:
        importlib.import_module(module)


class FigureProcess:
    """The second process that draws a command's figures (module docstring).

    :meth:`submit` returns at once; :meth:`finish` waits for every figure and raises
    :class:`FigureError` if one failed; :meth:`abort` cancels the figures not yet drawn.
    The worker is started at the first :meth:`submit`, so a command that draws nothing
    starts none.
    """

    def __init__(self, start_method: str) -> None:
        self._start_method = start_method
        self._pool: ProcessPoolExecutor | None = None
        self._jobs: list[tuple[str, Future[Path]]] = []
        self._closed = False

    @classmethod
    def start(cls) -> FigureProcess | None:
        """A figure process; None (figures are then drawn in the command) when this process
        may use a single CPU, where a second process only adds its start."""
        if usable_cpus() < 2:
            return None
        return cls(START)

    def submit(self, job: FigureJob) -> None:
        """Queue a figure (its arguments are pickled by the pool, so later changes to them
        in the command do not reach it once it is sent)."""
        if self._closed:
            raise RuntimeError("the figure process has finished")
        if self._pool is None:
            import multiprocessing

            self._pool = ProcessPoolExecutor(
                max_workers=1,
                mp_context=multiprocessing.get_context(self._start_method),
                initializer=_prepare_worker,
            )
        self._jobs.append((job.name, self._pool.submit(draw, job)))

    def finish(self, timeout_s: float = 600.0) -> list[str]:
        """Wait until every queued figure is written; returns the names written.

        Raises
        ------
        FigureError
            A figure failed (its name and the last line of its error), the worker died, or
            the figures took longer than ``timeout_s`` seconds.
        """
        self._closed = True
        if self._pool is None:  # nothing was drawn: no worker was started
            return []
        written: list[str] = []
        failed: list[tuple[str, str]] = []
        try:
            for name, future in self._jobs:
                try:
                    future.result(timeout=timeout_s)
                    written.append(name)
                except FutureTimeout:
                    raise FigureError(
                        f"the figure process did not finish in {timeout_s:g} s"
                    ) from None
                except BrokenProcessPool as exc:
                    raise FigureError(f"the figure process died ({exc})") from None
                except Exception as exc:
                    failed.append((name, traceback.format_exception_only(exc)[-1].strip()))
        finally:
            self._pool.shutdown(wait=True, cancel_futures=True)
        if failed:
            raise FigureError("; ".join(f"figure {name} failed: {text}" for name, text in failed))
        return written

    def abort(self) -> None:
        """Cancel the figures not yet started and let the worker end (the one it is drawing
        is written completely, or removed by the interrupt that stopped it)."""
        self._closed = True
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity where the platform tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1
