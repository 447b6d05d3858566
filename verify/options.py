"""The argument checks the certificates share: one message per problem.

:class:`fleetsync.verify.sdp_full.FullStateOptions` and
:class:`fleetsync.verify.sdp_reduced.ReducedOptions` take the same form, engine and knot
options; they were checked by two copies that had drifted apart in their messages. Both
option objects call :func:`check_form_engine`, and both certificates :func:`check_gains`.
"""

from __future__ import annotations

import math
from typing import Literal

__all__ = ["Engine", "Form", "check_count", "check_form_engine", "check_gains"]

Form = Literal["sampled", "pwl"]
Engine = Literal["auto", "sdp", "lyapunov"]


def check_gains(a: float, b: float) -> tuple[float, float]:
    """The gains of (20) as floats, after checking both are finite and > 0.

    Parameters
    ----------
    a, b : float
        Gains of (20).

    Returns
    -------
    (float, float)
        ``(float(a), float(b))``.

    Raises
    ------
    ValueError
        If either is not finite and > 0.
    """
    for name, v in (("a", a), ("b", b)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v}")
    return float(a), float(b)


def check_count(name: str, value: int) -> None:
    """Raise ValueError unless ``value`` is an integer >= 1.

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    value : int
        The value checked (a float with an integer value passes).
    """
    if int(value) != value or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value}")


def check_form_engine(form: str, engine: str, subdivisions: int) -> None:
    """Check the certificate form, the engine, their combination and the knot subdivisions.

    Parameters
    ----------
    form : str
        "sampled" or "pwl".
    engine : str
        "auto", "sdp" or "lyapunov"; "lyapunov" gives sampled certificates only.
    subdivisions : int
        Knots per schedule interval, an integer >= 1.

    Raises
    ------
    ValueError
        On the first of these that fails.
    """
    if form not in ("sampled", "pwl"):
        raise ValueError(f"form must be 'sampled' or 'pwl', got {form!r}")
    if engine not in ("auto", "sdp", "lyapunov"):
        raise ValueError(f"engine must be 'auto', 'sdp' or 'lyapunov', got {engine!r}")
    if form == "pwl" and engine == "lyapunov":
        raise ValueError("engine='lyapunov' gives sampled certificates only; use form='sampled'")
    check_count("subdivisions", subdivisions)
