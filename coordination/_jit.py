"""numba options of the coordination kernels that only compiled code calls.

The simulation loop (:mod:`fleetsync.mission.closed_loop`) calls the ``*_core`` kernels; each public
``*_kernel`` (or :func:`fleetsync.coordination.law.alpha_term`, ...) that Python calls is a thin
``@njit(cache=True)`` function around its core, so the loop never compiles the Python and C
wrappers of the kernels it calls (see :data:`fleetsync.following._so3.INTERNAL`, the same options).
"""

from __future__ import annotations

from typing import Any

INTERNAL: dict[str, Any] = {"cache": True, "no_cpython_wrapper": True, "no_cfunc_wrapper": True}
