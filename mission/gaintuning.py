"""Gains tuned inside the run: ``run --tune`` and ``coordination.gains: auto``.

``certify --tune`` searches a, b, delta (:func:`fleetsync.verify.tuning.tune_gains`) and
reports what it found; a run that tunes goes on with them. Its order:

1. the plan of the mission (as ``plan`` makes it; with ``clearance_margin: auto`` the
   chain's first round, at E), and rho along it (declared, ideal, or flown as the chain
   flies it);
2. the certificate's gain search on that plan, scored with that rho (the certificate the
   mission is certified with);
3. when the search found gains with a valid certificate: the tuned mission, written to the
   run folder as ``mission_tuned.yaml`` (the user's file with a, b, delta replaced and
   ``gains`` given, so running the kept file flies the same gains without searching again)
   and ``tuned.yaml`` (the coordination section alone); the run then plans (again, where the
   chain reads the gains), certifies and flies *that* mission, so every guarantee printed is
   the tuned gains'.

The tuned mission is read back from ``mission_tuned.yaml`` both when it is made and when the
folder's search is reused (its inputs unchanged), so a reused run flies bit for bit the
mission a fresh one does.
"""

from __future__ import annotations

from dataclasses import dataclass

import yaml

from fleetsync.mission.certfile import MissionCertificate, TunedGains
from fleetsync.mission.loader import mission_from_text
from fleetsync.mission.spec import Mission

__all__ = ["TunedMission", "read_tuned_mission", "tuned_mission_text", "wants_tuning"]

#: what the first line of a mission_tuned.yaml that keeps the mission's gains says
OWN_GAINS = "with its own gains:"


@dataclass(frozen=True)
class TunedMission:
    """What a run's gain search gave.

    Attributes
    ----------
    mission : Mission
        The mission the run certifies and flies: the tuned one, or the user's own when the
        search found no gains with a valid certificate.
    text : str
        ``mission_tuned.yaml``.
    gains : TunedGains or None
        The search's result (None when it was reused from the folder).
    reused : bool
        Read from the folder's mission_tuned.yaml (the search's inputs did not change).
    """

    mission: Mission
    text: str
    gains: TunedGains | None
    reused: bool

    def describe(self) -> str:
        """One line for the console and the report."""
        c = self.mission.coordination
        if OWN_GAINS in self.text.split("\n", 1)[0]:
            return (
                "tuned gains: none of the gains searched has a valid certificate; the run "
                "certifies and flies the mission's own"
            )
        where = "reused from mission_tuned.yaml" if self.reused else "written to mission_tuned.yaml"
        return (
            f"tuned gains: a = {c.a:.4g} 1/s^2, b = {c.b:.4g} 1/s, delta = {c.delta:.4g} m/s "
            f"({where}); the run certifies and flies them"
        )


def wants_tuning(m: Mission, tune: bool) -> bool:
    """A run tunes its gains when asked (``--tune``) or when the mission says auto."""
    return tune or m.coordination.gains == "auto"


def tuned_mission_text(source_text: str, source_name: str, cert: MissionCertificate) -> str:
    """``mission_tuned.yaml``: the mission file with the gains the search found.

    The file is the user's own mission (its YAML, comments aside) with ``coordination.a``,
    ``b``, ``delta`` replaced and ``coordination.gains`` given, validated as any mission;
    where the search found no gains with a valid certificate, the mission's own gains (so a
    folder's search is reused all the same).

    Raises
    ------
    ValueError
        ``cert`` holds no gain search (certified without tuning): an internal error.
    """
    from fleetsync.mission.certify import tuned_mission_text as with_gains

    tuned = cert.tuned
    if tuned is None:
        raise ValueError("the certificate has no tuned gains (certify with tune=True)")
    data = yaml.safe_load(source_text) or {}
    coordination = dict(data.get("coordination") or {})
    coordination["gains"] = "given"
    data["coordination"] = coordination
    text = yaml.safe_dump(data, sort_keys=False)
    if not tuned.full_valid:
        head = (
            f"# {source_name} {OWN_GAINS} none of the {tuned.evaluated} gains that "
            "`fleetsync run --tune` (or coordination.gains: auto) searched has a valid "
            "certificate\n"
        )
        mission_from_text(head + text, source="mission_tuned.yaml")
        return head + text
    body = with_gains(text, source_name, cert).split("\n", 1)[1]
    return (
        f"# {source_name} with the gains that `fleetsync run --tune` (or coordination.gains: "
        f"auto) found: the largest {tuned.objective} of the search; run this file to fly "
        "them without searching again\n" + body
    )


def read_tuned_mission(text: str) -> Mission:
    """The mission of a ``mission_tuned.yaml`` text (BadInput naming the file if it is not
    one)."""
    return mission_from_text(text, source="mission_tuned.yaml")
