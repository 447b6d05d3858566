"""Which stages of a run folder can be reused: the inputs each stage read, as content hashes.

A stage's result is a function of the mission sections it reads (and of command options such
as ``--rho``). Every stage that writes into a run folder records a SHA-256 of each of those
sections, canonicalised (the resolved mission as JSON with sorted keys), in ``stages.json``:

.. code-block:: json

    {"format": "fleetsync.stages/1",
     "stages": {"plan": {"inputs": {"planner": "3f1c...", "vehicles": "..."},
                         "files": ["plan.json"]}}}

A later command reuses a stage whose recorded inputs equal the mission's and whose files are
all there, and re-runs only the stages whose inputs changed: editing the network re-certifies
and re-simulates but does not replan (unless ``planner.clearance_margin: auto`` makes the plan
depend on the certificate: :class:`fleetsync.mission.runner.MissionRun` then gives the plan the
certificate's inputs). Replacing a result whose inputs changed needs
``--force``, and the refusal names the sections that changed. A folder written before
``stages.json`` existed has results of unknown inputs: they are replaced only with ``--force``.

Sections each stage reads (:data:`STAGE_INPUTS`):

- plan: ``vehicles`` (without their ``model``), ``clearance``, ``arrival``, ``geofence``,
  ``obstacles``, ``paths``, ``planner``;
- certify: the plan's, and ``coordination``, ``network``, ``following`` and the options;
- simulate: the plan's, and ``vehicles.model``, ``coordination``, ``network``,
  ``following``, ``simulation``, ``seed``;
- every stage: the fleetsync version that computed it (``"fleetsync": "0.1.0"``), so that
  an upgrade recomputes rather than reuses.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from fleetsync.mission import __version__
from fleetsync.mission.errors import BadInput
from fleetsync.mission.spec import Mission

__all__ = [
    "STAGE_FILES",
    "STAGE_INPUTS",
    "StageCheck",
    "check_stage",
    "read_stages",
    "record_stage",
    "refusal",
    "stage_inputs",
]

FORMAT = "fleetsync.stages/1"
VERSION_INPUT = "fleetsync"
"""The input that records the version of fleetsync that computed a stage."""
FILENAME = "stages.json"
#: options that add a search to a stage's result and take nothing away from it
SEARCH_OPTIONS = frozenset({"--tune"})

_PLAN = ("vehicles", "clearance", "arrival", "geofence", "obstacles", "paths", "planner")
#: the mission sections each stage reads; ``vehicles`` is hashed without the vehicle models,
#: which only the simulation reads (as ``vehicles.model``)
STAGE_INPUTS: Mapping[str, tuple[str, ...]] = {
    "plan": _PLAN,
    "certify": (*_PLAN, "coordination", "network", "following"),
    # the gain search of ``--tune`` / ``coordination.gains: auto`` reads what certify reads
    "tune": (*_PLAN, "coordination", "network", "following"),
    "simulate": (
        *_PLAN,
        "vehicles.model",
        "coordination",
        "network",
        "following",
        "simulation",
        "seed",
    ),
}
#: the files each stage writes into the run folder (figures aside)
STAGE_FILES: Mapping[str, tuple[str, ...]] = {
    "plan": ("plan.json",),
    "certify": ("certificate.json",),
    "tune": ("tuned.yaml", "mission_tuned.yaml"),
    "simulate": ("sim.npz", "metrics.json"),
}


def _digest(value: object) -> str:
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def stage_inputs(
    m: Mission, stage: str, options: Mapping[str, object] | None = None
) -> dict[str, str]:
    """The content hash of every input of ``stage``, by section name.

    Parameters
    ----------
    m : Mission
        The resolved mission (vehicle defaults merged into each vehicle).
    stage : {"plan", "certify", "simulate"}
        The stage.
    options : mapping, optional
        Command options that change the stage's result (e.g. ``{"rho": 0.3}``), each hashed
        as one more input named after its flag (``--rho``), so a refusal can name it.

    Returns
    -------
    dict
        Section name -> SHA-256 hex digest of its canonical JSON.
    """
    doc = m.model_dump(mode="json")
    out = {}
    for section in STAGE_INPUTS[stage]:
        if section == "vehicles":
            value: object = [
                {k: v for k, v in veh.items() if k != "model"} for veh in doc["vehicles"]
            ]
        elif section == "vehicles.model":
            value = [veh["model"] for veh in doc["vehicles"]]
        else:
            value = doc[section]
        out[section] = _digest(value)
    for name, value in (options or {}).items():
        out[f"--{name}"] = _digest(value)
    # results of another fleetsync version are not reused: the same inputs may give other
    # numbers (a fixed bug, a tighter certificate)
    out[VERSION_INPUT] = __version__
    return out


def read_stages(folder: Path) -> dict[str, object]:
    """The stage records of a run folder (empty when it has none).

    Raises
    ------
    BadInput
        ``stages.json`` exists but is not a record this version reads.
    """
    path = Path(folder) / FILENAME
    if not path.exists():
        return {}
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BadInput(f"{path}: not a readable stage record ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise BadInput(f"{path}: not a {FORMAT} record; pass --force to start the folder afresh")
    stages = doc.get("stages")
    if not isinstance(stages, dict):
        raise BadInput(f"{path}: 'stages' must be a mapping")
    return stages


def record_stage(folder: Path, stage: str, inputs: Mapping[str, str]) -> dict[str, object]:
    """The stage records of ``folder`` with ``stage`` set to ``inputs`` (for writing back)."""
    stages = dict(read_stages(folder))
    stages[stage] = {"inputs": dict(inputs), "files": list(STAGE_FILES[stage])}
    return {"format": FORMAT, "stages": stages}


@dataclass(frozen=True)
class StageCheck:
    """What a run folder holds for one stage.

    Attributes
    ----------
    stage : str
        The stage.
    reusable : bool
        Its files are all there and were made from the same inputs.
    present : tuple of str
        Its result files that exist in the folder.
    changed : tuple of str
        The inputs that differ from the recorded ones (``("unknown",)`` for results without
        a record).
    """

    stage: str
    reusable: bool
    present: tuple[str, ...]
    changed: tuple[str, ...]

    @property
    def needs_force(self) -> bool:
        """Re-running the stage would replace results made from other inputs.

        A change of :data:`SEARCH_OPTIONS` alone does not count: ``--tune`` adds a search to
        the same certificate (the mission's own rows are computed as before), so nothing the
        folder holds is lost by it.
        """
        return self.replaces(())

    def replaces(self, new_inputs: Sequence[str]) -> bool:
        """Re-running the stage would replace results of inputs other than ``new_inputs``
        (and :data:`SEARCH_OPTIONS`), the inputs the command itself changes on purpose."""
        ignored = SEARCH_OPTIONS | set(new_inputs)
        return bool(self.present) and any(k not in ignored for k in self.changed)


def check_stage(folder: Path, stage: str, inputs: Mapping[str, str]) -> StageCheck:
    """Compare a folder's record of ``stage`` with the inputs it would have now."""
    folder = Path(folder)
    present = tuple(f for f in STAGE_FILES[stage] if (folder / f).exists())
    record = read_stages(folder).get(stage)
    if not isinstance(record, dict) or not isinstance(record.get("inputs"), dict):
        changed: tuple[str, ...] = ("unknown",) if present else ()
        return StageCheck(stage, False, present, changed)
    old = record["inputs"]
    # a section read both times and different is the news; only when there is none, the
    # inputs differ in which sections were read (e.g. rho now declared instead of measured)
    changed = tuple(sorted(k for k in set(old) & set(inputs) if old[k] != inputs[k]))
    if not changed and set(old) != set(inputs):
        changed = tuple(sorted(set(old) ^ set(inputs)))
    complete = len(present) == len(STAGE_FILES[stage])
    return StageCheck(stage, complete and not changed, present, changed)


def refusal(
    folder: Path, checks: Sequence[StageCheck], new_inputs: Sequence[str] = ()
) -> str | None:
    """The message refusing to replace results whose inputs changed, or None.

    ``new_inputs``: sections the command changes itself (the tuned ``coordination`` of a
    run with ``--tune``), whose change alone is no reason to refuse."""
    blocked = [c for c in checks if c.replaces(new_inputs)]
    if not blocked:
        return None
    parts = []
    for c in blocked:
        why = (
            "of unknown inputs (no stages.json)"
            if c.changed == ("unknown",)
            else "made from other "
            + ", ".join(
                "fleetsync version"
                if k == VERSION_INPUT
                else (f"option {k}" if k.startswith("--") else k)
                for k in c.changed
                if k not in new_inputs
            )
        )
        parts.append(f"{', '.join(c.present)} {why}")
    return (
        f"{folder}: holds {'; '.join(parts)}; pass --force to replace them, or choose another "
        "folder with -o"
    )
