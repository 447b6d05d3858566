"""A run folder's figures, drawn in a second Python process while the command goes on.

Drawing the eight PNGs of ``fleetsync run`` (matplotlib's import, the artists, the Agg
rendering) took about 2 s of a 5.7 s warm run, all of it on the critical path although no
later stage reads a figure. :class:`FigureProcess` starts one Python process per command,
which imports matplotlib while the command plans, and draws each figure from its inputs
(a :class:`FigureJob`: the builder's name and its arguments, pickled) while the command
certifies and simulates. On two cores the figures then cost the command only the last
figure's wait; on one core the second process would only add its own start and imports
(about 0.6 s of CPU: the interpreter, numpy and the planner package, which the command has
imported already), so a process limited to one CPU draws them itself. A busy machine gives
the same trade: the process pays off when a core is free.

The figures are the same bytes: the builder runs the same code on the same numbers
(pickle carries floats and arrays exactly) and Agg's output depends on nothing else. Each
file is written atomically (``mission.runfolder.atomic_write``), so an interrupted command
leaves each figure complete or absent: the process turns SIGTERM into KeyboardInterrupt,
which removes its temporary file.

This module imports neither numpy nor matplotlib, so starting the process costs the
command nothing but the ``Popen``.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import pickle
import signal
import subprocess
import sys
import threading
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from queue import SimpleQueue
from typing import IO, Any

__all__ = ["FigureError", "FigureJob", "FigureProcess", "draw"]

_ROOT = Path(__file__).resolve().parents[1]

#: Modules whose functions may build a figure (``module:function``): the process imports
#: these (and matplotlib) first thing, before the first job arrives.
BUILDER_MODULES = ("mission.figures", "planner.figures")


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
    args: tuple[Any, ...] = ()
    kwargs: dict[str, Any] = field(default_factory=dict)
    dpi: int = 90


def draw(job: FigureJob) -> Path:
    """Build the job's figure and write it (atomically), in this process."""
    from mission.runfolder import RunFolder

    module, _, function = job.builder.partition(":")
    if module not in BUILDER_MODULES:
        raise ValueError(f"{job.builder}: not a figure builder of {', '.join(BUILDER_MODULES)}")
    figure = getattr(importlib.import_module(module), function)(*job.args, **job.kwargs)
    return RunFolder(job.folder, force=True).write_figure(job.name, figure, dpi=job.dpi)


class FigureProcess:
    """The second process that draws a command's figures (module docstring).

    :meth:`submit` returns at once (a thread feeds the process, so a large job never blocks
    the command on a full pipe); :meth:`finish` waits for every figure and raises
    :class:`FigureError` if one failed; :meth:`abort` stops the process, whose files are
    then each complete or absent.
    """

    def __init__(self, process: subprocess.Popen[bytes]) -> None:
        self._process = process
        self._queue: SimpleQueue[bytes | None] = SimpleQueue()
        self._feeder = threading.Thread(target=self._feed, name="figures", daemon=True)
        self._feeder.start()
        self._closed = False
        self._submitted = 0

    @classmethod
    def start(cls) -> FigureProcess | None:
        """Start the process; None (figures are then drawn in the command) when this process
        may use a single CPU, where a second process only adds its start, or when it cannot
        be started."""
        if _usable_cpus() < 2:
            return None
        code = f"import sys; sys.path.insert(0, {str(_ROOT)!r}); from mission.figureproc import serve; serve()"
        try:
            process = subprocess.Popen(
                [sys.executable, "-c", code],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
            )
        except OSError:
            return None
        return cls(process)

    def _feed(self) -> None:
        stdin = self._process.stdin
        assert stdin is not None
        with contextlib.suppress(OSError, ValueError):  # the process died: finish() says so
            while (frame := self._queue.get()) is not None:
                stdin.write(len(frame).to_bytes(8, "little") + frame)
                stdin.flush()
        with contextlib.suppress(OSError, ValueError):
            stdin.close()

    def submit(self, job: FigureJob) -> None:
        """Queue a figure (its arguments are pickled now, so later changes do not reach it)."""
        if self._closed:
            raise RuntimeError("the figure process has finished")
        self._queue.put(pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL))
        self._submitted += 1

    def finish(self, timeout_s: float = 600.0) -> list[str]:
        """Wait until every queued figure is written; returns the names written.

        Raises
        ------
        FigureError
            A figure failed, or the process died (its message and traceback's last line).
        """
        if not self._submitted:  # a command that failed before its first figure: no wait
            self.abort()
            return []
        self._closed = True
        self._queue.put(None)
        self._feeder.join(timeout_s)
        self._release_stdin()
        try:
            out, err = self._process.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.abort()
            raise FigureError(f"the figure process did not finish in {timeout_s:g} s") from None
        try:
            report: dict[str, Any] = pickle.loads(out)
        except Exception:
            tail = err.decode(errors="replace").strip().splitlines()[-3:]
            raise FigureError(
                f"the figure process exited with code {self._process.returncode}"
                + (": " + " / ".join(tail) if tail else "")
            ) from None
        if report["failed"]:
            raise FigureError(
                "; ".join(f"figure {name} failed: {text}" for name, text in report["failed"])
            )
        return list(report["written"])

    def _release_stdin(self) -> None:
        """Close the jobs' pipe (the feeder has, unless it is stuck) and forget it, so that
        ``communicate`` only reads."""
        stdin, self._process.stdin = self._process.stdin, None
        if stdin is not None:
            with contextlib.suppress(OSError, ValueError):
                stdin.close()

    def abort(self, timeout_s: float = 10.0) -> None:
        """Stop the process (SIGTERM: it removes the temporary file it is writing)."""
        self._closed = True
        self._queue.put(None)
        self._release_stdin()
        if self._process.poll() is None:
            with contextlib.suppress(OSError):
                self._process.send_signal(signal.SIGTERM)
        try:
            self._process.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.communicate()


def _usable_cpus() -> int:
    """CPUs this process may run on (its affinity where the platform tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _read_jobs(stdin: IO[bytes], jobs: SimpleQueue[FigureJob | None]) -> None:
    """Read the length-prefixed pickled jobs as they come, until the command closes the pipe."""
    try:
        while len(header := stdin.read(8)) == 8:
            jobs.put(pickle.loads(stdin.read(int.from_bytes(header, "little"))))
    finally:
        jobs.put(None)


def serve() -> None:
    """The figure process: draw each job read from stdin; at the end, a pickled report on
    stdout, ``{"written": [names], "failed": [(name, message)]}``."""

    def interrupted(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, interrupted)
    report_to = sys.stdout.buffer
    sys.stdout = sys.stderr  # a builder's print must not reach the report
    jobs: SimpleQueue[FigureJob | None] = SimpleQueue()
    threading.Thread(target=_read_jobs, args=(sys.stdin.buffer, jobs), daemon=True).start()
    written: list[str] = []
    failed: list[tuple[str, str]] = []
    try:
        # the imports while the command plans; the first job waits for them otherwise
        import matplotlib.backends.backend_agg  # noqa: F401

        for module in BUILDER_MODULES:
            importlib.import_module(module)
        while (job := jobs.get()) is not None:
            try:
                draw(job)
                written.append(job.name)
            except Exception as exc:
                last = traceback.format_exception_only(exc)[-1].strip()
                failed.append((job.name, last))
    except KeyboardInterrupt:
        return
    report_to.write(pickle.dumps({"written": written, "failed": failed}))
    report_to.flush()
