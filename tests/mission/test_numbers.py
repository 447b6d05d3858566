"""Numbers in messages read on the side of their bound that they are on."""

from __future__ import annotations

import math

from hypothesis import assume, given
from hypothesis import strategies as st

from fleetsync.mission.numbers import shown_below

_finite = st.floats(min_value=-1e9, max_value=1e9, allow_nan=False, allow_infinity=False)


@given(_finite, _finite)
def test_a_value_below_its_bound_reads_below_it_and_close_to_itself(a, b):
    value, bound = min(a, b), max(a, b)
    assume(value < bound)
    shown = shown_below(value, bound)
    assert float(shown) < bound
    assert math.isclose(float(shown), value, rel_tol=5e-3, abs_tol=1e-300)
