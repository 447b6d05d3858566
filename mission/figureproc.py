"""A run folder's figures, drawn in a second Python process while the command goes on.

Drawing the eight PNGs of ``fleetsync run`` (matplotlib's import, the artists, the Agg
rendering) took about 2 s of a 5.7 s warm run, all of it on the critical path although no
later stage reads a figure. :class:`FigureProcess` draws them in one second process per
command, from their inputs (a :class:`FigureJob`: the builder's name and its arguments,
pickled), while the command certifies and simulates. On Linux the process is forked from
the command at its first figure, so it has numpy and the planner already and only imports
matplotlib; elsewhere a new interpreter starts with the command and imports all of them
(about 0.6 s more CPU) while the command plans (:data:`START`). On two cores the figures
then cost the command only the last figure's wait. A process limited to one CPU draws them
itself: there a second process would only add its start. A busy machine gives the same
trade: the process pays off when a core is free.

The figures are the same bytes: the builder runs the same code on the same numbers
(pickle carries floats and arrays exactly) and Agg's output depends on nothing else. Each
file is written atomically (``mission.runfolder.atomic_write``), so an interrupted command
leaves each figure complete or absent: the process turns SIGTERM into KeyboardInterrupt,
which removes its temporary file.

This module imports neither numpy nor matplotlib.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import pickle
import select
import signal
import subprocess
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from queue import SimpleQueue
from typing import IO, Any

__all__ = ["START", "FigureError", "FigureJob", "FigureProcess", "draw"]

_ROOT = Path(__file__).resolve().parents[1]

#: How the figure process starts: forked from the command at its first figure (Linux:
#: fork is cheap and safe for a child that only draws), or a new interpreter at once.
START = "fork" if sys.platform == "linux" else "spawn"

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

    def __init__(self, process: Any = None) -> None:
        self._process = process  # a Popen, a _Forked, or None until the first figure (fork)
        self._queue: SimpleQueue[bytes | None] = SimpleQueue()
        self._feeder: threading.Thread | None = None
        self._closed = False
        self._submitted = 0
        if process is not None:
            self._start_feeder()

    @classmethod
    def start(cls) -> FigureProcess | None:
        """A figure process; None (figures are then drawn in the command) when this process
        may use a single CPU, where a second process only adds its start, or when it cannot
        be started.

        On Linux the process is forked from the command at its first figure, when the
        command has imported numpy and the planner already (:data:`START`); elsewhere a
        new interpreter starts now and imports them while the command plans.
        """
        if _usable_cpus() < 2:
            return None
        if START == "fork":
            return cls()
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

    def _start_feeder(self) -> None:
        self._feeder = threading.Thread(target=self._feed, name="figures", daemon=True)
        self._feeder.start()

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
        frame = pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL)
        if self._process is None:
            self._process = _fork()
            self._start_feeder()
        self._queue.put(frame)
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
        assert self._feeder is not None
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
        if self._process is None:  # never forked
            return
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
    """The figure process started as a new interpreter: :func:`_serve` on stdin, stdout."""
    report_to = sys.stdout.buffer
    sys.stdout = sys.stderr  # a builder's print must not reach the report
    _serve(sys.stdin.buffer, report_to)


def _serve(jobs_in: IO[bytes], report_to: IO[bytes]) -> None:
    """Draw each job read from ``jobs_in``; at the end, a pickled report on ``report_to``,
    ``{"written": [names], "failed": [(name, message)]}``. SIGTERM and SIGINT stop it
    (KeyboardInterrupt: the file being written is removed) without a report."""

    def interrupted(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, interrupted)
    jobs: SimpleQueue[FigureJob | None] = SimpleQueue()
    threading.Thread(target=_read_jobs, args=(jobs_in, jobs), daemon=True).start()
    written: list[str] = []
    failed: list[tuple[str, str]] = []
    try:
        # the imports before the first job arrives (while the command plans, when spawned)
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


def _fork() -> _Forked:
    """Fork the figure process from the command (Linux).

    The child has every module the command has imported (numpy, the planner: about 0.6 s
    of CPU a new interpreter spends again) and imports matplotlib. It runs :func:`_serve`
    and leaves with ``os._exit``: a forked child must neither return into the command's
    stack nor run the command's exit handlers or flush copies of its output buffers (its
    descriptors 0-2 are /dev/null; its report goes through its own pipe). Signals are
    blocked across the fork, so an interrupt cannot reach the child before its handlers.
    """
    jobs_r, jobs_w = os.pipe()
    report_r, report_w = os.pipe()
    stop = {signal.SIGINT, signal.SIGTERM}
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, stop)
    try:
        pid = os.fork()
    except OSError:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        for fd in (jobs_r, jobs_w, report_r, report_w):
            os.close(fd)
        raise
    if pid == 0:  # the child
        status = 1
        try:
            null = os.open(os.devnull, os.O_RDWR)
            for fd in (0, 1, 2):
                os.dup2(null, fd)
            # only its own pipes: a copy of another figure process's jobs pipe would keep
            # that one from ever reading its end (nor are the command's files its own)
            keep = sorted((jobs_r, report_w))
            os.closerange(3, keep[0])
            os.closerange(keep[0] + 1, keep[1])
            os.closerange(keep[1] + 1, _max_fd())
            signal.signal(signal.SIGINT, signal.default_int_handler)
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
            with os.fdopen(jobs_r, "rb") as jobs_in, os.fdopen(report_w, "wb") as report_to:
                _serve(jobs_in, report_to)
            status = 0
        except BaseException:
            pass
        finally:
            os._exit(status)
    signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
    os.close(jobs_r)
    os.close(report_w)
    return _Forked(pid, os.fdopen(jobs_w, "wb"), os.fdopen(report_r, "rb"))


def _max_fd() -> int:
    try:
        return int(os.sysconf("SC_OPEN_MAX"))
    except (ValueError, OSError):
        return 4096


class _Forked:
    """A forked figure process, with what :class:`FigureProcess` uses of ``Popen``."""

    def __init__(self, pid: int, stdin: IO[bytes], stdout: IO[bytes]) -> None:
        self.pid = pid
        self.stdin: IO[bytes] | None = stdin
        self.stdout = stdout
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def send_signal(self, signum: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, signum)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def communicate(self, timeout: float | None = None) -> tuple[bytes, bytes]:
        """The report (all the process writes) and its exit, within ``timeout`` seconds."""
        deadline = None if timeout is None else time.monotonic() + timeout
        chunks = []
        if not self.stdout.closed:
            fd = self.stdout.fileno()
            while True:
                left = None if deadline is None else max(deadline - time.monotonic(), 0.0)
                if not select.select([fd], [], [], left)[0]:
                    raise subprocess.TimeoutExpired("figure process", timeout or 0.0)
                if not (data := os.read(fd, 1 << 16)):
                    break
                chunks.append(data)
            self.stdout.close()
        if self.returncode is None:
            self.returncode = os.waitstatus_to_exitcode(os.waitpid(self.pid, 0)[1])
        return b"".join(chunks), b""
