"""metrics.json, typed: what the commands and the report read of a flight's metrics.

The closed-loop metrics (:mod:`fleetsync.mission.metrics`) and the flight verdict
(:mod:`fleetsync.mission.verdict`) are written to metrics.json as they are computed (README,
"Files a run writes"); a later command reads the file back. Both the fresh metrics and the
file reach the tables and report.md as one :class:`FlightMetrics`, whose keys are spelt here
only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import cast

from fleetsync.mission.jsonvalues import opt_float, req_float

# the checks and intervals of metrics.json are the verdict's own records, read back
from fleetsync.mission.verdict import Check as VerdictCheck
from fleetsync.mission.verdict import Interval as VerdictInterval

__all__ = ["FlightMetrics", "VerdictCheck", "VerdictInterval", "VerdictRecord"]


def _names(value: object) -> tuple[str, ...]:
    if value is None:
        return ()
    if not isinstance(value, list | tuple):
        raise TypeError(f"expected a list of names, got {value!r}")
    return tuple(str(v) for v in value)


def _records(value: object) -> list[Mapping[str, object]]:
    if not isinstance(value, list):
        raise TypeError(f"expected a list of objects, got {value!r}")
    return [cast(Mapping[str, object], v) for v in value]


@dataclass(frozen=True)
class VerdictRecord:
    """The flight verdict of metrics.json (``flight_verdict``)."""

    ok: bool
    checks: tuple[VerdictCheck, ...]
    intervals: tuple[VerdictInterval, ...]

    @classmethod
    def from_dict(cls, doc: Mapping[str, object]) -> VerdictRecord:
        """Raises KeyError or TypeError if a key is missing or of the wrong kind."""
        checks = tuple(
            VerdictCheck(
                key=str(c["key"]),
                label=str(c.get("label", c["key"])),
                ok=bool(c["ok"]),
                worst=opt_float(c.get("worst")),
                limit=opt_float(c.get("limit")),
                unit=str(c.get("unit") or ""),
                vehicles=_names(c.get("vehicles")),
                t_s=opt_float(c.get("t_s")),
                message=str(c.get("message") or ""),
            )
            for c in _records(doc.get("checks", []))
        )
        intervals = tuple(
            VerdictInterval(
                key=str(i["key"]),
                t_start_s=req_float(i["t_start_s"]),
                t_end_s=req_float(i["t_end_s"]),
                vehicles=_names(i.get("vehicles")),
            )
            for i in _records(doc.get("intervals", []))
        )
        return cls(bool(doc["ok"]), checks, intervals)

    @property
    def failed(self) -> list[str]:
        """The keys of the checks that fail."""
        return [c.key for c in self.checks if not c.ok]


@dataclass(frozen=True)
class FlightMetrics:
    """What the tables and report.md say of a flight (metrics.json's keys of the same names).

    ``document`` is metrics.json as written (every key), ``verdict`` its flight verdict
    (None for metrics without one). Times in s, distances in m.
    """

    document: Mapping[str, object]
    coordinated: bool
    already_coordinated: bool
    coordination_time_s: float | None
    arrival_spread_s: float | None
    max_x_tc_norm: float | None
    final_x_tc_norm: float | None
    min_separation_m: float | None
    min_separation_time_s: float | None
    min_separation_pair: tuple[str, ...] | None
    clearance_m: float
    separation_ok: bool
    gamma_dot_min: float
    gamma_dot_max: float
    speed_limit_ok: bool
    accel_limit_ok: bool
    follower: str | None
    network: str | None
    step_s: float | None
    duration_s: float | None
    verdict: VerdictRecord | None

    @classmethod
    def from_document(cls, doc: Mapping[str, object]) -> FlightMetrics:
        """The metrics of a flight, fresh or read back from metrics.json.

        Raises
        ------
        KeyError, TypeError
            A key is missing or of the wrong kind (an edited or truncated file).
        """
        verdict = doc.get("flight_verdict")
        follower, network = doc.get("follower"), doc.get("network")
        pair = doc.get("min_separation_pair")
        return cls(
            document=doc,
            coordinated=bool(doc["coordinated"]),
            already_coordinated=bool(doc["already_coordinated"]),
            coordination_time_s=opt_float(doc.get("coordination_time_s")),
            arrival_spread_s=opt_float(doc.get("arrival_spread_s")),
            max_x_tc_norm=opt_float(doc.get("max_x_tc_norm")),
            final_x_tc_norm=opt_float(doc.get("final_x_tc_norm")),
            min_separation_m=opt_float(doc.get("min_separation_m")),
            min_separation_time_s=opt_float(doc.get("min_separation_time_s")),
            min_separation_pair=None if pair is None else _names(pair),
            clearance_m=req_float(doc["clearance_m"]),
            separation_ok=bool(doc["separation_ok"]),
            gamma_dot_min=req_float(doc["gamma_dot_min"]),
            gamma_dot_max=req_float(doc["gamma_dot_max"]),
            speed_limit_ok=bool(doc["speed_limit_ok"]),
            accel_limit_ok=bool(doc["accel_limit_ok"]),
            follower=None if follower is None else str(follower),
            network=None if network is None else str(network),
            step_s=opt_float(doc.get("step_s")),
            duration_s=opt_float(doc.get("duration_s")),
            verdict=None
            if verdict is None
            else VerdictRecord.from_dict(cast(Mapping[str, object], verdict)),
        )

    @property
    def ok(self) -> bool:
        """The flight verdict passed (a flight without a verdict has nothing that failed)."""
        return self.verdict is None or self.verdict.ok

    def values(self, keys: Sequence[str]) -> list[object]:
        """The typed values of these fields, in order (the report's metrics table)."""
        return [getattr(self, key) for key in keys]
