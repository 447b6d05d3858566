"""The stop after a path's arrival: :mod:`fleetsync.geometry.braking`, re-exported here.

The braking piece moved to the geometry layer so that the planner, which cannot import the
mission layer, constrains the same stop the flown reference appends.
"""

from fleetsync.geometry.braking import (
    BRAKING_JERK_STEP_MPS3,
    MIN_BRAKING_S,
    braking_duration,
    with_braking,
)

__all__ = ["BRAKING_JERK_STEP_MPS3", "MIN_BRAKING_S", "braking_duration", "with_braking"]
