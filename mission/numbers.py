"""Numbers in messages: as few digits as still show how a value compares with its bound."""

from __future__ import annotations

__all__ = ["shown_below"]


def shown_below(value: float, bound: float) -> str:
    """``value`` (< ``bound``) with the fewest significant digits (3 to 9) that read below it.

    A distance of 0.29996 m against E = 0.3 m reads "0.29996", not "0.300"; a value that no
    nine digits separate from the bound is given in full (the shortest repr that round-trips).

    Examples
    --------
    >>> shown_below(0.156467249, 0.3003), shown_below(0.29996, 0.3)
    ('0.156', '0.29996')
    """
    for digits in range(3, 10):
        shown = f"{value:.{digits}g}"
        if float(shown) < bound:
            return shown
    return repr(float(value))
