"""``fleetsync.run_mission``: ``fleetsync run`` from Python, with its results typed.

The command line and this call run the same stages (:func:`fleetsync.mission.commands.
command_run`) into the same run folder, reusing what did not change; the call returns what
the command prints as a :class:`RunResult` instead of an exit code. Bad input still raises
:class:`fleetsync.mission.errors.BadInput`; a mission that is not promised (no certificate,
(21) fails, the chain does not close, or the flight verdict fails) is a result, not an
exception: ``promised`` is False and ``reasons`` says why.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import SupportsFloat, SupportsIndex, TypeAlias, cast

from fleetsync.mission.errors import NotCertified

__all__ = ["RunResult", "run_mission"]

#: a document's value as :class:`RunResult`'s properties hand it to float(): unchecked, so
#: that a hand-edited file raises what float() raises
_FloatLike: TypeAlias = "SupportsFloat | SupportsIndex | str"


@dataclass(frozen=True)
class RunResult:
    """What ``fleetsync run`` made of a mission.

    Attributes
    ----------
    folder : Path
        The run folder (plan.json, certificate.json, sim.npz, metrics.json, report.md).
    promised : bool
        The mission is certified, the safety chain closes and the flight verdict passes:
        ``fleetsync run`` exits 0.
    reasons : tuple of str
        Why it is not promised (empty when it is): each the message the command prints.
    certificate : dict
        ``certificate.json`` as written (README, "Files a run writes"); empty when the
        run stopped before it (an infeasible plan).
    metrics : dict
        ``metrics.json`` as written, with the ``flight_verdict``; empty when not flown.
    log : str
        What the command printed.
    """

    folder: Path
    promised: bool
    reasons: tuple[str, ...]
    # the JSON documents as read: the properties below hand their values to float() as they
    # come (_FloatLike); the typed readers (certfile.MissionCertificate,
    # metricsfile.FlightMetrics) check more, and would change what a hand-edited file raises.
    certificate: dict[str, object]
    metrics: dict[str, object]
    log: str

    @property
    def guaranteed_separation_m(self) -> float | None:
        """The separation the certificate guarantees on the flown plan (m), if any."""
        value = self.certificate.get("guaranteed_separation_m")
        return None if value is None else float(cast(_FloatLike, value))

    @property
    def flown_separation_m(self) -> float | None:
        """The smallest pair separation of the flight (m)."""
        return float(cast(_FloatLike, self.metrics["min_separation_m"])) if self.metrics else None


def _read(path: Path) -> dict[str, object]:
    """A result file of the run; empty where the run stopped before writing it (no plan)."""
    return json.loads(path.read_text()) if path.exists() else {}


def run_mission(
    mission: str | Path,
    out: str | Path | None = None,
    *,
    force: bool = False,
    rho: float | None = None,
    tune: bool = False,
) -> RunResult:
    """Plan, certify and fly a mission into a run folder, as ``fleetsync run`` does.

    Parameters
    ----------
    mission : str or Path
        A mission file, or a run folder (its ``mission.yaml``; results go back into it).
    out : str or Path, optional
        The run folder; default ``runs/<mission name>`` (or the run folder given).
    force : bool
        Replace results made from other inputs (``--force``).
    rho : float, optional
        A declared tracking bound, m (``--rho``).
    tune : bool
        Search the coordination gains first and fly the tuned ones (``--tune``).

    Returns
    -------
    RunResult

    Raises
    ------
    BadInput
        The mission file, the folder or an option is wrong.
    """
    from rich.console import Console

    from fleetsync.mission.commands import command_run, default_run_dir, open_run

    target = Path(mission)
    buffer = io.StringIO()
    console = Console(file=buffer, width=120, force_terminal=False)
    folder = Path(out) if out is not None else None
    if folder is None:
        m = open_run(target, None, force, console)[0]
        folder = target if target.is_dir() else default_run_dir(m)
    reasons: tuple[str, ...] = ()
    try:
        command_run(target, folder, force, rho, console, tune=tune)
    except NotCertified as exc:
        reasons = tuple(str(exc).split("; and "))
    return RunResult(
        folder=folder,
        promised=not reasons,
        reasons=reasons,
        certificate=_read(folder / "certificate.json"),
        metrics=_read(folder / "metrics.json"),
        log=buffer.getvalue(),
    )
