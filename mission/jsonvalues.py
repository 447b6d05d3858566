"""Values read back from the run folder's JSON files, checked as they are read.

certificate.json (:mod:`fleetsync.mission.certfile`) and metrics.json
(:mod:`fleetsync.mission.metricsfile`) write a non-finite number as null; reading one back
gives NaN where a number is required and None where it may be absent. A value of another
kind is an edited or broken file: TypeError, which the readers turn into a message naming
the file.
"""

from __future__ import annotations

import math

__all__ = ["opt_float", "req_float"]


def opt_float(value: object) -> float | None:
    """A number of the document, None for JSON null (a non-finite number is written null)."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError(f"expected a number, got {value!r}")
    return float(value)


def req_float(value: object) -> float:
    """A number of the document; NaN for JSON null."""
    out = opt_float(value)
    return math.nan if out is None else out
