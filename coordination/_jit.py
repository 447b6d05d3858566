"""numba options of the coordination kernels that only compiled code calls, and TIME_SLACK.

The simulation loop (:mod:`fleetsync.mission.closed_loop`) calls the ``*_core`` kernels; each public
``*_kernel`` (or :func:`fleetsync.coordination.law.alpha_term`, ...) that Python calls is a thin
``@njit(cache=True)`` function around its core, so the loop never compiles the Python and C
wrappers of the kernels it calls (see :data:`fleetsync.following._so3.INTERNAL`, the same options).
"""

from __future__ import annotations

from typing import Any

# Any: numba takes these internal options, which its stubs do not list among njit's keywords
INTERNAL: dict[str, Any] = {"cache": True, "no_cpython_wrapper": True, "no_cfunc_wrapper": True}

TIME_SLACK = 1e-9
"""Allowance at switching instants: update u starts at (u - TIME_SLACK) T_u and a schedule
segment TIME_SLACK seconds before its time, so that a floating-point t on a boundary falls in the
interval it names (0.3 / 0.1 = 2.9999999999999996 must be update 3, not 2)."""
