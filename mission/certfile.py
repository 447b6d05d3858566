"""certificate.json, typed: the mission certificate and its parts, written and read here only.

The certify stage (:mod:`fleetsync.mission.certify`) builds a :class:`MissionCertificate`; the
run folder writes it with :meth:`MissionCertificate.to_document` and a later command reads it
back with :meth:`MissionCertificate.from_document`. Every other module reads typed attributes;
the flat keys of certificate.json (README, "Files a run writes") are spelt in this module.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["OFFSETS_REASON", "guaranteeing_rows"]

OFFSETS_REASON = (
    "the desired offsets (coordination.offsets) move the vehicles off the plan's simultaneous "
    "schedule, and Remark 6 bounds the separation along that schedule only: no separation is "
    "guaranteed for this mission (fly it with `fleetsync simulate` to see the separation)"
)
"""Why no row guarantees a separation when some desired offset is not zero."""


def guaranteeing_rows(table: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The certificate rows whose guaranteed separation holds for the flight (Remark 6).

    A row's bound is Theorem 1's: it holds only for a valid certificate that covers the
    network that is flown and meets (21). A fuzzed auto mission whose (21) failed closed its
    chain on such a row and printed a separation "guaranteed" that nothing proved.
    """
    return [
        r
        for r in table
        if r["valid"]
        and r.get("covers_flown", True)
        and r.get("meets_21") is True
        and r.get("guaranteed_separation_m") is not None
    ]
