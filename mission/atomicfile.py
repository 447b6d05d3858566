"""Atomic writes of one file: a temporary file next to it, renamed into place on success.

``os.replace`` is atomic on POSIX, so an interrupted command leaves each file either complete
or absent. The run folder (:mod:`fleetsync.mission.runfolder`) writes every result through
:func:`atomic_write`, and the figure process (:mod:`fleetsync.mission.figureproc`) its PNGs
through :func:`write_figure`; both stand on this module, which imports neither numpy nor
matplotlib (the figure worker must stay light to start).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from contextlib import AbstractContextManager
from pathlib import Path
from typing import IO, Literal, Protocol, overload

from fleetsync.mission.errors import OutputNotWritable

__all__ = ["SavesFigure", "atomic_write", "writable_folder", "write_figure"]


class SavesFigure(Protocol):
    """What :func:`write_figure` needs of a figure: matplotlib's ``Figure.savefig``."""

    def savefig(self, fname: IO[bytes], *, format: str, dpi: int) -> None:
        """Write the figure to a file handle (matplotlib's signature)."""


def writable_folder(folder: Path, option: str = "-o") -> None:
    """Check that ``folder`` can be made (if missing) and written, without making it.

    Called before a command's work, so that an output it cannot write is refused at once, as
    bad input naming ``option``, not after minutes of planning as an internal error. A
    temporary folder is made and removed in the nearest folder that exists, so a command
    refused later (bad input, an infeasible plan) leaves no empty run folder behind.

    Raises
    ------
    OutputNotWritable
        A part of the path is a regular file, or nothing can be created there (a read-only
        file system, no permission, /proc).
    """
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise OutputNotWritable(folder, f"{existing} is not a folder", option)
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".fleetsync-probe.", dir=existing))
    except OSError as exc:
        raise OutputNotWritable(folder, exc.strerror or type(exc).__name__, option) from None


@overload
def atomic_write(path: Path, mode: Literal["w"] = "w") -> AbstractContextManager[IO[str]]: ...
@overload
def atomic_write(path: Path, mode: Literal["wb"]) -> AbstractContextManager[IO[bytes]]: ...


def atomic_write(path: Path, mode: str = "w") -> AbstractContextManager[IO[str] | IO[bytes]]:
    """Open a temporary file next to ``path``; rename it onto ``path`` only on success.

    Text for ``mode="w"``, bytes for ``"wb"``.

    Raises
    ------
    OutputNotWritable
        The temporary file cannot be made next to ``path`` (a read-only file system, a
        folder without write permission, a parent that is a regular file).
    """
    return _atomic_write(path, mode)


@contextlib.contextmanager
def _atomic_write(path: Path, mode: str) -> Iterator[IO[str] | IO[bytes]]:
    """:func:`atomic_write`, one generator for both modes (the overloads type its file)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise OutputNotWritable(path, exc.strerror or type(exc).__name__) from None
    # mkstemp makes the file private (0600); results are ordinary files (0666 less umask)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        with os.fdopen(fd, mode) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_figure(folder: Path, name: str, figure: SavesFigure, dpi: int = 90) -> Path:
    """Save a matplotlib Figure as ``folder/figures/NAME.png``, atomically.

    The figures come with their margins set (fixed, or a layout engine), so no tight
    bounding box (a second draw) is needed; 90 dpi keeps a 7-inch figure 630 pixels wide.
    """
    target = Path(folder) / "figures" / f"{name}.png"
    with atomic_write(target, "wb") as handle:
        figure.savefig(handle, format="png", dpi=dpi)
    return target
