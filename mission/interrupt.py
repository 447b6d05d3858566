"""Ctrl-C that is never lost inside a compiled kernel's loading or compilation.

Python runs a signal handler at the next bytecode. When that bytecode belongs to a callback
that C code called through ctypes (llvmlite's object-cache notifier, which numba's LLVM
engine calls whenever a kernel compiles or loads from its cache), the KeyboardInterrupt
cannot unwind through the C frames: Python prints "Exception ignored on calling ctypes
callback function" with a traceback, drops the exception, and the command went on to the
end of the run as if no key had been pressed.

:func:`install` puts a handler in place that raises KeyboardInterrupt as the default one
does, except inside such a callback, where it sends SIGINT to the process again a moment
later, so that it lands in ordinary Python code.

An interrupt can also surface as another exception: pybind11 modules (matplotlib's) turn
a KeyboardInterrupt raised while they initialise into ``ImportError("initialization
failed")`` raised from it, which the command reported as an internal error, a bug.
:func:`caused_by_interrupt` tells the command's last handler that such an error is the
interrupt.
"""

from __future__ import annotations

import os
import signal
import threading
from types import FrameType

__all__ = ["caused_by_interrupt", "install", "on_interrupt", "stop_listening"]

#: modules whose Python code runs as callbacks from C (an exception there is lost)
CALLBACK_MODULES = ("llvmlite.",)
#: seconds before an interrupt that fell into a callback is delivered again
RETRY_S = 0.05


def _in_callback(frame: FrameType | None) -> bool:
    while frame is not None:
        if str(frame.f_globals.get("__name__", "")).startswith(CALLBACK_MODULES):
            return True
        frame = frame.f_back
    return False


def on_interrupt(signum: int, frame: FrameType | None) -> None:
    """SIGINT handler: KeyboardInterrupt, or the same signal again soon inside a callback."""
    if _in_callback(frame):
        retry = threading.Timer(RETRY_S, os.kill, (os.getpid(), signum))
        # a daemon: a retry still pending when the command exits is not waited for at the
        # interpreter's shutdown, where its KeyboardInterrupt would end the process by the
        # signal (status -2) instead of with the command's 130
        retry.daemon = True
        retry.start()
        return
    raise KeyboardInterrupt


def caused_by_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is a KeyboardInterrupt or was raised while handling one.

    Follows ``__cause__`` and ``__context__``: a C extension that fails to initialise
    because Ctrl-C arrived raises its own error from the KeyboardInterrupt.
    """
    seen: set[int] = set()
    todo: list[BaseException | None] = [exc]
    while todo:
        link = todo.pop()
        if link is None or id(link) in seen:
            continue
        if isinstance(link, KeyboardInterrupt):
            return True
        seen.add(id(link))
        todo += [link.__cause__, link.__context__]
    return False


def install() -> None:
    """Use :func:`on_interrupt` for SIGINT, where Python's default handler is in place."""
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, on_interrupt)


def stop_listening() -> None:
    """Ignore SIGINT from here on: for a command that is exiting with 130 already.

    A retry of :func:`on_interrupt` can still be pending when the first interrupt has ended
    the command; delivered during the interpreter's shutdown, where the default handler is
    back, it ended the process by the signal (status -2) instead of with 130."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
