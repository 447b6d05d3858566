"""The flight verdict of a run (metrics.json, key ``flight_verdict``), read for the viewer.

The mission layer judges the simulated flight against the mission's limits (separation E of
(3), speed and acceleration of (1a)-(1b), ...) and writes ``{"ok", "checks": [{"key",
"label", "ok", "worst", "limit", "unit", "vehicles", "t_s", "message"}], "intervals":
[{"key", "t_start_s", "t_end_s", "vehicles"}]}``. The viewer shows the checks in its panel and
marks the intervals on the time slider and the charts. Runs without a verdict have none.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import cast

from fleetsync.web.errors import RunDataError

__all__ = ["Check", "FlightVerdict", "Interval", "verdict_from_metrics"]


@dataclass(frozen=True)
class Check:
    """One judged quantity of the flight (worst value against its limit)."""

    key: str
    label: str
    ok: bool
    worst: float | None = None
    limit: float | None = None
    unit: str = ""
    vehicles: tuple[str, ...] = ()
    t_s: float | None = None
    message: str = ""


@dataclass(frozen=True)
class Interval:
    """A time interval [t_start_s, t_end_s] (s) during which a check failed."""

    key: str
    t_start_s: float
    t_end_s: float
    vehicles: tuple[str, ...] = ()


@dataclass(frozen=True)
class FlightVerdict:
    """Whether the flight kept every limit, the checks, and where each failed."""

    ok: bool
    checks: tuple[Check, ...]
    intervals: tuple[Interval, ...]

    def label_of(self, key: str) -> str:
        """The label of the check with this key (the key itself if none)."""
        return next((c.label for c in self.checks if c.key == key), key)


def _fail(path: Path, key: str, message: str) -> RunDataError:
    return RunDataError(path, f"flight_verdict.{key}: {message}")


def _number(path: Path, value: object, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(path, key, f"must be a number, got {value!r}")
    return float(value)


def _maybe_number(path: Path, value: object, key: str) -> float | None:
    return None if value is None else _number(path, value, key)


def _names(path: Path, value: object, key: str) -> tuple[str, ...]:
    if value is None:
        return ()
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise _fail(path, key, f"must be a list of vehicle names, got {value!r}")
    return tuple(value)


def _text(path: Path, value: object, key: str) -> str:
    if not isinstance(value, str):
        raise _fail(path, key, f"must be a string, got {value!r}")
    return value


def _entries(path: Path, doc: Mapping[str, object], key: str) -> list[Mapping[str, object]]:
    value = doc.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, Mapping) for v in value):
        raise _fail(path, key, "must be a list of objects")
    return [cast(Mapping[str, object], v) for v in value]


def verdict_from_metrics(metrics: Mapping[str, object], path: Path) -> FlightVerdict | None:
    """The flight verdict in metrics.json, or None when the run has none.

    Parameters
    ----------
    metrics : mapping
        metrics.json as read.
    path : Path
        The file, for messages.

    Raises
    ------
    RunDataError
        ``flight_verdict`` is present but malformed (the message names the key).
    """
    found = metrics.get("flight_verdict")
    if found is None:
        return None
    if not isinstance(found, Mapping) or not isinstance(found.get("ok"), bool):
        raise RunDataError(path, 'flight_verdict: must be an object with a boolean "ok"')
    doc = cast(Mapping[str, object], found)
    checks = []
    for k, c in enumerate(_entries(path, doc, "checks")):
        where = f"checks[{k}]"
        ok = c.get("ok")
        if not isinstance(ok, bool):
            raise _fail(path, f"{where}.ok", "must be true or false")
        key = _text(path, c.get("key"), f"{where}.key")
        checks.append(
            Check(
                key=key,
                label=_text(path, c.get("label", key), f"{where}.label"),
                ok=ok,
                worst=_maybe_number(path, c.get("worst"), f"{where}.worst"),
                limit=_maybe_number(path, c.get("limit"), f"{where}.limit"),
                unit=_text(path, c.get("unit") or "", f"{where}.unit"),
                vehicles=_names(path, c.get("vehicles"), f"{where}.vehicles"),
                t_s=_maybe_number(path, c.get("t_s"), f"{where}.t_s"),
                message=_text(path, c.get("message") or "", f"{where}.message"),
            )
        )
    intervals = []
    for k, iv in enumerate(_entries(path, doc, "intervals")):
        where = f"intervals[{k}]"
        t0 = _number(path, iv.get("t_start_s"), f"{where}.t_start_s")
        t1 = _number(path, iv.get("t_end_s"), f"{where}.t_end_s")
        if t1 < t0:
            raise _fail(path, where, f"t_end_s {t1} is before t_start_s {t0}")
        intervals.append(
            Interval(
                key=_text(path, iv.get("key"), f"{where}.key"),
                t_start_s=t0,
                t_end_s=t1,
                vehicles=_names(path, iv.get("vehicles"), f"{where}.vehicles"),
            )
        )
    return FlightVerdict(ok=bool(doc["ok"]), checks=tuple(checks), intervals=tuple(intervals))
