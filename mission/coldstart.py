"""Start compiling the closed loop early, in other processes, when numba's cache is cold.

The first simulation after an install compiles the closed loop (several seconds of numba).
:func:`compile_in_background` starts :func:`fleetsync.mission.simulate.warm_up` in a second process as
soon as a command knows that it will fly a mission, so the compilation runs while the command
imports its libraries, plans and certifies; :func:`wait_for_compilation` lets it finish before
the simulation loads every kernel from the cache.

This module imports neither numpy nor numba: the decision whether to start is taken from the
cache files themselves, before the command's heavy imports. When numba keeps its cache next to
the sources (``__pycache__``, the default for a writable install) the loop is taken as
compiled when the index of :func:`fleetsync.mission.closed_loop._run_steps` is newer than its source, as
numba itself decides; otherwise (``NUMBA_CACHE_DIR``, a read-only install) numba is asked.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

__all__ = ["compile_in_background", "wait_for_compilation"]

_ROOT = Path(__file__).resolve().parents[1]
_LOOP_SOURCE = _ROOT / "mission" / "closed_loop.py"


def _in_tree_cache_state() -> bool | None:
    """True/False: the loop's in-tree numba cache is fresh/missing or stale; None: unknown."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    cache = _LOOP_SOURCE.parent / "__pycache__"
    if not os.access(cache if cache.is_dir() else cache.parent, os.W_OK):
        return None  # numba then caches elsewhere (a user-wide folder)
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    indexes = list(cache.glob(f"closed_loop._run_steps-*.{tag}.nbi"))
    source_mtime = _LOOP_SOURCE.stat().st_mtime
    return any(index.stat().st_mtime >= source_mtime for index in indexes)


def _loop_is_cached() -> bool:
    """Whether numba's cache holds a compiled closed loop for the current source."""
    state = _in_tree_cache_state()
    if state is not None:
        return state
    from fleetsync.mission.closed_loop import (
        _run_steps,
    )  # imports numba: only when the files can't tell

    try:  # numba's cache internals; if they move, take the cache as warm and do nothing
        # Any: numba's private cache object, which its stubs do not describe
        cache: Any = getattr(_run_steps, "_cache", None)
        return bool(cache._cache_file._load_index())
    except Exception:
        return True


def warm_up_process(mission_path: Path, part: str) -> subprocess.Popen[bytes]:
    """``mission.simulate.warm_up(mission_path, part)`` in a new Python process.

    For ``part="all"`` that process starts the ``"step"`` one first thing, before its own
    imports (about a second), so both compile from the start.
    """
    path = str(mission_path)
    code = f"import sys; sys.path.insert(0, {str(_ROOT)!r}); "
    if part == "all":
        code += (
            "from pathlib import Path; from fleetsync.mission.coldstart import warm_up_process; "
            f"step = warm_up_process(Path({path!r}), 'step'); "
            f"from fleetsync.mission.simulate import warm_up; warm_up({path!r}, 'all', step)"
        )
    else:
        code += f"from fleetsync.mission.simulate import warm_up; warm_up({path!r}, {part!r})"
    return subprocess.Popen(
        [sys.executable, "-c", code],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def compile_in_background(mission_path: Path) -> subprocess.Popen[bytes] | None:
    """On a cold numba cache, compile the closed loop for this mission in other processes.

    Returns the process (see :func:`wait_for_compilation`), or None when the cache is warm.
    The process is :func:`fleetsync.mission.simulate.warm_up`, which splits the compilation over two
    processes.
    """
    if _loop_is_cached():
        return None
    return warm_up_process(mission_path, "all")


def wait_for_compilation(process: subprocess.Popen[bytes] | None, timeout_s: float = 300.0) -> None:
    """Let a :func:`compile_in_background` process finish (it writes numba's cache)."""
    if process is None:
        return
    try:
        process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
