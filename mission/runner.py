"""The stages of one command in one run folder: each reused when its inputs did not change.

A :class:`MissionRun` plans, certifies and simulates a mission into a run folder, and every
stage first asks :mod:`fleetsync.mission.stages` whether the folder already holds its result, made
from the same inputs; then it reads that result instead of computing it again (the plan is
re-certified on its polynomials all the same: a file is never trusted for a guarantee).
The certificate and the simulation record the digest of the plan they were made from, so a
replaced plan re-runs them.

The safety chain (:mod:`fleetsync.mission.safety`) runs inside :meth:`MissionRun.plan_and_certify`:
with ``planner.clearance_margin: auto``, or when rho has to be measured in simulation, the
plan and its certificate come out of one loop, and the plan's inputs then include what the
certificate reads.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Generic, TypeAlias, TypeVar, cast

from fleetsync.mission.certfile import ChainRecord, MissionCertificate
from fleetsync.mission.errors import BadInput, NotCertified
from fleetsync.mission.runfolder import RunFolder
from fleetsync.mission.safety import (
    ChainOutcome,
    TrackingBound,
    close_chain,
    declared_tracking_bound,
    margin_named,
    measured_tracking_bound,
    planning_mission,
)
from fleetsync.mission.spec import Mission
from fleetsync.mission.stages import (
    STAGE_INPUTS,
    StageCheck,
    check_stage,
    record_stage,
    refusal,
    stage_inputs,
)

if TYPE_CHECKING:
    from contextlib import AbstractContextManager

    from fleetsync.geometry.trajectory import Trajectory
    from fleetsync.mission.certfile import CertifyOutcome
    from fleetsync.mission.gaintuning import TunedMission
    from fleetsync.mission.pipeline import PlanOutcome
    from fleetsync.mission.safety import RhoSource
    from fleetsync.mission.simulate import SimulationOutcome
    from fleetsync.mission.verdict import FlightVerdictEntry
    from fleetsync.planner import Plan
    from fleetsync.verify.plan_check import PlanCertificate

__all__ = [
    "MissionRun",
    "ReusedSimulation",
    "StageResult",
    "chain_record",
    "read_certificate",
    "read_plan",
    "read_plan_outcome",
]

T = TypeVar("T")

#: ``stage(name, status)``: a context manager showing a stage, yielding ``note(text)``
StageView: TypeAlias = "Callable[[str, str], AbstractContextManager[Callable[[str], None]]]"
#: ``bar(name, description)``: a progress bar, yielding ``update(done, total)``
BarView: TypeAlias = "Callable[[str, str], AbstractContextManager[Callable[[float, float], None]]]"
#: a flight: fresh, or read back from metrics.json
Flight: TypeAlias = "SimulationOutcome | ReusedSimulation"

#: what measuring rho in simulation adds to the certificate's inputs
_FLIGHT_SECTIONS = tuple(s for s in STAGE_INPUTS["simulate"] if s not in STAGE_INPUTS["certify"])


@dataclass(frozen=True)
class StageResult(Generic[T]):
    """A stage's result and whether it was read from the folder.

    Attributes
    ----------
    value : PlanOutcome, CertifyOutcome, SimulationOutcome or ReusedSimulation
        A reused certificate is the document read back (a ``CertifyOutcome`` with empty
        ``times`` and ``mu_hat``), a reused simulation a ``ReusedSimulation``.
    reused : bool
        Read from the run folder instead of computed.
    """

    value: T
    reused: bool


@dataclass(frozen=True)
class ReusedSimulation:
    """A simulation read back from ``metrics.json`` (its log stays in ``sim.npz``)."""

    # as SimulationOutcome.metrics (a Flight is either): metrics.json as it was read
    metrics: dict[str, object]

    @property
    def ok(self) -> bool:
        """The flight verdict passed."""
        return bool(cast("FlightVerdictEntry", self.metrics["flight_verdict"])["ok"])

    @property
    def summary(self) -> str:
        """What broke, where, when and what to change (:func:`fleetsync.mission.verdict.verdict_summary`)."""
        from fleetsync.mission.verdict import verdict_summary

        return verdict_summary(cast("FlightVerdictEntry", self.metrics["flight_verdict"]))


#: what a refusal says of the gains of a run that tuned them
TUNED_HINT = (
    "gains: this run's search (tuned.yaml) found none that do better; widen it "
    "(verify.tuning.tune_gains ranges) or change what else is listed"
)


def _after_tuning(cert: CertifyOutcome) -> CertifyOutcome:
    """``cert`` with the advice to search the gains replaced by :data:`TUNED_HINT`."""
    from fleetsync.mission.certify import TUNE_HINT

    doc = cert.certificate
    said = replace(
        doc,
        not_certified_because=tuple(
            w.replace(TUNE_HINT, TUNED_HINT) for w in doc.not_certified_because
        ),
        rows=tuple(
            replace(r, restore=tuple(line.replace(TUNE_HINT, TUNED_HINT) for line in r.restore))
            for r in doc.rows
        ),
    )
    return replace(cert, certificate=said)


def _read_text(path: Path) -> str:
    """A result file's text (BadInput naming it when it cannot be read)."""
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise BadInput(f"{path}: cannot be read ({exc})") from None


def _digest_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class MissionRun:
    """One command's stages of mission ``m`` in run folder ``run``.

    Parameters
    ----------
    m : Mission
        The mission (resolved).
    run : RunFolder
        Where the results go; its ``force`` allows replacing results of other inputs.
    rho : float, optional
        ``--rho``: the tracking bound to certify with, m.
    tune : bool
        ``--tune``: the certificate also searches gains.
    certifies : bool
        The command certifies the plan it flies (``run``), so a flight whose rho is measured
        is judged against the certificate's rho (:attr:`judged_by_certificate`).
    stage : callable(name, status) -> context manager yielding note(str)
        Shows a stage running (``mission.commands.Stages.stage``).
    bar : callable(name, description) -> context manager yielding update(done, total)
        Shows the simulation's progress (``mission.commands.Stages.bar``).
    """

    def __init__(
        self,
        m: Mission,
        run: RunFolder,
        *,
        rho: float | None = None,
        tune: bool = False,
        certifies: bool = False,
        stage: StageView,
        bar: BarView,
    ) -> None:
        self.m = m
        self.run = run
        self.rho = rho
        self.tune = tune
        self.certifies = certifies
        self._stage = stage
        self._bar = bar
        self.chain: ChainOutcome | None = None
        self.tracking: TrackingBound | None = declared_tracking_bound(m, rho)
        #: rho is flown (a campaign): no --rho, no declared bound, not ideal following
        self.measures_rho = self.tracking is None
        #: a :func:`fleetsync.mission.simulate.compile_in_background` process the first flight waits for
        self.compiling: subprocess.Popen[bytes] | None = None
        #: the folder's plan was given (``--plan``): certified as it is, never replanned
        self.given_plan = False
        #: the gains are the search's (``--tune``, ``gains: auto``): a refusal does not
        #: advise the search that already ran
        self.gains_tuned = False

    # ------------------------------------------------------------------ inputs
    @property
    def chained(self) -> bool:
        """Plan and certificate come out of the safety chain's loop (module docstring).

        Only for ``clearance_margin: auto`` and a plan the tool makes: a plan given with
        ``--plan`` is certified as it is, never replanned.
        """
        return self.m.planner.clearance_margin == "auto" and not self.given_plan

    @property
    def judged_by_certificate(self) -> bool:
        """The flight's verdict holds it to the certificate's rho, a bound measured by flights.

        In a command that certifies (``run``) or flies the safety chain's plan, and in any
        command that flies a plan whose certificate the folder holds for these inputs
        (``simulate`` or ``view`` after ``certify`` or ``run``); a ``simulate`` of a plan
        alone has no rho to hold a measured flight to. The simulation then reads
        ``certificate.json`` too (:meth:`inputs`): a flight judged without it, or against
        another certificate, is judged again; one judged against it is reused by every
        command.
        """
        if not self.measures_rho:
            return False
        return self.certifies or self.chained or self.check("certify").reusable

    @property
    def margin_m(self) -> float:
        """A numeric ``planner.clearance_margin`` (0 for auto, whose margin the chain finds)."""
        setting = self.m.planner.clearance_margin
        return 0.0 if setting == "auto" else float(setting)

    def inputs(self, stage: str) -> dict[str, str]:
        """The inputs of ``stage`` now: its mission sections, options and the plan's digest.

        A plan that comes out of the safety chain reads what the certificate reads; a
        certificate whose rho is measured in flight reads what the simulation reads.
        """
        if stage == "plan" and not self.chained:
            return stage_inputs(self.m, "plan")
        if stage == "simulate":
            inputs = stage_inputs(self.m, "simulate", {"rho": self.rho})  # the verdict reads rho
            certificate = self.run.path / "certificate.json"
            if self.judged_by_certificate and certificate.exists():
                inputs["certificate.json"] = _digest_file(certificate)
        elif stage == "tune":
            # the search's plan is a function of the plan's sections, which it reads: not of
            # plan.json, which the tuned mission's chain may replace afterwards
            inputs = stage_inputs(self.m, "tune", {"rho": self.rho})
            if self.measures_rho:
                flight = stage_inputs(self.m, "simulate")
                inputs |= {s: flight[s] for s in _FLIGHT_SECTIONS}
            return inputs
        else:
            options = {"rho": self.rho, "tune": self.tune if stage == "certify" else False}
            inputs = stage_inputs(self.m, "certify", options)
            if self.measures_rho:
                flight = stage_inputs(self.m, "simulate")
                inputs |= {s: flight[s] for s in _FLIGHT_SECTIONS}
        plan_file = self.run.path / "plan.json"
        if stage != "plan" and plan_file.exists():
            inputs["plan.json"] = _digest_file(plan_file)
        return inputs

    def check(self, stage: str) -> StageCheck:
        """What the folder holds for ``stage`` (with --force, an unreadable record is none)."""
        try:
            return check_stage(self.run.path, stage, self.inputs(stage))
        except BadInput:
            if not self.run.force:
                raise
            return StageCheck(stage, False, (), ())

    def refuse_stale(self, stages: Sequence[str], new_inputs: Sequence[str] = ()) -> None:
        """Before any work: refuse to replace results of other inputs unless forced.

        ``new_inputs``: sections this command changes itself (the tuned ``coordination`` of
        a run that tunes its gains); results that differ only in them are replaced freely.

        Raises
        ------
        BadInput
            Naming the files and the inputs that changed.
        """
        if self.run.force:
            return
        if self.judged_by_certificate:
            # the certificate this command makes itself judges the flight: a verdict held to
            # another certificate's rho (or none) is judged again, never refused
            new_inputs = (*new_inputs, "certificate.json")
        checks = [self.check(s) for s in stages]
        plan = checks[list(stages).index("plan")] if "plan" in stages else None
        if (
            plan is not None
            and not plan.reusable
            and (not plan.present or plan.replaces(new_inputs))
        ):
            # a new plan replaces everything made from the old one
            checks = [
                c if c.stage == "plan" or not c.present or c.replaces(new_inputs)
                else StageCheck(c.stage, False, c.present, ("plan.json",))
                for c in checks
            ]  # fmt: skip
        message = refusal(self.run.path, checks, new_inputs)
        if message:
            raise BadInput(message)

    def _record(self, stage: str) -> None:
        try:
            doc = record_stage(self.run.path, stage, self.inputs(stage))
        except BadInput:  # an unreadable record (only reached with --force): start afresh
            (self.run.path / "stages.json").unlink()
            doc = record_stage(self.run.path, stage, self.inputs(stage))
        self.run.write_json("stages.json", doc)

    def _reuse(self, read: Callable[[], T]) -> T | None:
        """``read()`` of a reusable result; None to compute it again when --force is given and
        the file does not read (edited or cut short by hand)."""
        try:
            return read()
        except BadInput:
            if self.run.force:
                return None
            raise

    def _reused_certificate(self) -> CertifyOutcome | None:
        """The folder's certificate.json, reused (None as :meth:`_reuse`).

        A certificate whose rho was measured by flights gives this command its tracking
        bound: the flight it flies next is judged against that rho, as the command that
        certified would have judged it.
        """
        reused = self._reuse(lambda: read_certificate(self.run.path / "certificate.json"))
        said = None if reused is None else reused.certificate
        if said is not None and self.measures_rho and said.rho is not None:
            self.tracking = TrackingBound(said.rho, cast("RhoSource", said.rho_source))
        return reused

    def adopt(self, plan_file: Path) -> None:
        """Make ``plan_file`` (``--plan``) the folder's plan.json, recorded as this mission's.

        Raises
        ------
        BadInput
            No such file, not a plan of this fleet, or the folder holds another plan and
            ``--force`` was not given.
        """
        self.given_plan = True
        if not plan_file.is_file():
            raise BadInput(f"--plan {plan_file}: no such file")
        # refuses another fleet's plan; the certificate comes when the plan stage reads it
        read_plan(self.m, plan_file)
        target = self.run.path / "plan.json"
        if target.exists() and target.resolve() == plan_file.resolve():
            self._record("plan")
            return
        if target.exists() and not self.run.force and target.read_bytes() != plan_file.read_bytes():
            raise BadInput(
                f"{self.run.path}: already holds another plan.json; pass --force to replace it"
            )
        self.run.write_text("plan.json", plan_file.read_text())
        self._record("plan")

    # ------------------------------------------------------------------ stages
    def plan(self, write: Callable[[PlanOutcome], None]) -> StageResult[PlanOutcome]:
        """Plan (or reuse plan.json, re-certified); ``write(outcome)`` writes its files."""
        from fleetsync.mission.pipeline import certify_trajectories, plan_mission

        if self.check("plan").reusable:
            with self._stage("plan", "re-certifying plan.json (inputs unchanged)"):
                outcome = read_plan_outcome(self.m, self.run.path / "plan.json",
                                            certify_trajectories)  # fmt: skip
            if not outcome.certificate.feasible:
                raise NotCertified(
                    f"{self.run.path / 'plan.json'} fails this mission's plan certificate: "
                    + "; ".join(outcome.certificate.violations)
                )
            return StageResult(outcome, True)
        planning = planning_mission(self.m, self.margin_m)
        status = "planning and certifying trajectories (CasADi/IPOPT)"
        if self.margin_m:
            status += f" at E + {self.margin_m:g} m"
        with self._stage("plan", status) as note:
            try:
                outcome = plan_mission(planning, progress=note)
            except NotCertified as exc:
                raise margin_named(exc, self.m, self.margin_m) from None
        write(outcome)
        self._record("plan")
        return StageResult(outcome, False)

    def certify(
        self, outcome: PlanOutcome, write: Callable[[CertifyOutcome], None]
    ) -> StageResult[CertifyOutcome]:
        """Certify the coordination along ``outcome`` with the declared rho (or reuse it)."""
        if self.check("certify").reusable:
            reused = self._reused_certificate()
            if reused is not None:
                return StageResult(reused, True)
        if self.measures_rho:
            self.tracking = self.flown_tracking_bound(outcome)
        assert self.tracking is not None
        cert = self._certify(self.m, outcome, self.tracking.rho_m, tune=self.tune)
        write(cert)
        self._record("certify")
        return StageResult(cert, False)

    def _certify(
        self, m: Mission, outcome: PlanOutcome, rho: float | None, *, tune: bool = False
    ) -> CertifyOutcome:
        """certify_mission with this run's rho and its source (flown when not declared)."""
        from fleetsync.mission.certify import certify_plan_outcome

        source = None if self.tracking is None else self.tracking.source

        status = "searching gains and certifying" if tune else "certifying coordination"
        with self._stage("certify", f"{status} (Clarabel)") as note:
            cert = certify_plan_outcome(m, outcome, rho, source, tune=tune, progress=note)
        if self.gains_tuned:
            cert = _after_tuning(cert)
        if self.tracking is None or rho is None:
            return cert
        said = replace(cert.certificate, rho_statement=self.tracking.statement)
        return replace(cert, certificate=said)

    def tuned(
        self, source_text: str, source_name: str, write_plan: Callable[[PlanOutcome], None]
    ) -> TunedMission:
        """The mission with the gains of the certificate's search (:mod:`fleetsync.mission.gaintuning`).

        Reuses the folder's mission_tuned.yaml when the search's inputs did not change;
        else plans (the folder's plan stage, or the chain's first round at E), takes rho
        along that plan, searches the gains and writes tuned.yaml and mission_tuned.yaml.
        """
        from fleetsync.mission.certify import tuned_fragment
        from fleetsync.mission.gaintuning import (
            TunedMission,
            read_tuned_mission,
            tuned_mission_text,
        )
        from fleetsync.mission.pipeline import plan_mission

        if self.check("tune").reusable:
            text = self._reuse(lambda: _read_text(self.run.path / "mission_tuned.yaml"))
            if text is not None:
                return TunedMission(read_tuned_mission(text), text, None, True)
        if self.chained:
            with self._stage("plan", "planning at E for the gain search (CasADi/IPOPT)") as note:
                outcome = plan_mission(planning_mission(self.m, 0.0), progress=note)
        else:
            outcome = self.plan(write_plan).value
        if self.tracking is None:
            self.tracking = self.flown_tracking_bound(outcome)
        cert = self._certify(self.m, outcome, self.tracking.rho_m, tune=True).certificate
        text = tuned_mission_text(source_text, source_name, cert)
        self.run.write_text("tuned.yaml", tuned_fragment(cert))
        self.run.write_text("mission_tuned.yaml", text)
        self._record("tune")
        return TunedMission(read_tuned_mission(text), text, cert.tuned, False)

    def plan_and_certify(
        self,
        write_plan: Callable[[PlanOutcome], None],
        write_certificate: Callable[[CertifyOutcome], None],
    ) -> tuple[StageResult[PlanOutcome], StageResult[CertifyOutcome]]:
        """Plan and certify; through the safety chain when it is needed (module docstring)."""
        if not self.chained:
            planned = self.plan(write_plan)
            return planned, self.certify(planned.value, write_certificate)
        if self.check("plan").reusable and self.check("certify").reusable:
            reused = self._reused_certificate()
            if reused is not None:
                return self.plan(write_plan), StageResult(reused, True)
        from fleetsync.mission.pipeline import plan_mission

        def plan(m: Mission, start: PlanOutcome | None = None) -> PlanOutcome:
            with self._stage("plan", f"planning at E = {m.clearance:.4g} m (CasADi/IPOPT)") as note:
                return plan_mission(m, progress=note, start=start)

        def measure(m: Mission, outcome: PlanOutcome) -> TrackingBound:
            self.tracking = self.flown_tracking_bound(outcome)  # the round's, for _certify
            return self.tracking

        def probe(m: Mission, outcome: PlanOutcome) -> TrackingBound:
            from fleetsync.mission.simulate import wait_for_compilation
            from fleetsync.mission.sweep import probe_tracking_bound

            with self._stage("rho", "flying a few flights to choose the margin") as _:
                wait_for_compilation(self.compiling)
                self.compiling = None
                self.tracking = probe_tracking_bound(m, list(outcome.plan.trajectories))
            return self.tracking

        from fleetsync.mission.sweep import random_seed_keys

        chain = close_chain(self.m, rho_option=self.rho, plan=plan, certify=self._certify,
                            measure=measure,
                            probe=probe if random_seed_keys(self.m) else None)  # fmt: skip
        self.chain, self.tracking = chain, chain.tracking
        cert = chain.certificate
        write_plan(chain.plan)
        self._record("plan")
        if self.tune:
            cert = self._certify(self.m, chain.plan, None if chain.tracking is None
                                 else chain.tracking.rho_m, tune=True)  # fmt: skip
        cert = replace(cert, certificate=replace(
            cert.certificate, rho=None if chain.tracking is None else chain.tracking.rho_m,
            rho_source=None if chain.tracking is None else chain.tracking.source,
            rho_statement=None if chain.tracking is None else chain.tracking.statement,
            chain=chain_record(self.m, chain),
        ))  # fmt: skip
        write_certificate(cert)
        self._record("certify")
        return StageResult(chain.plan, False), StageResult(cert, False)

    def plan_to_fly(
        self,
        write_plan: Callable[[PlanOutcome], None],
        write_certificate: Callable[[CertifyOutcome], None],
    ) -> StageResult[PlanOutcome]:
        """The plan a flight uses: out of the safety chain when chained (its certificate is
        written too), else :meth:`plan`."""
        if self.chained:
            return self.plan_and_certify(write_plan, write_certificate)[0]
        return self.plan(write_plan)

    def stages_to_fly(self) -> list[str]:
        """The stages a command that flies the plan runs (the chain's plan needs certify)."""
        return ["plan", "certify", "simulate"] if self.chained else ["plan", "simulate"]

    def flown_tracking_bound(self, outcome: PlanOutcome) -> TrackingBound:
        """rho of this mission along ``outcome``'s paths (:func:`campaign_tracking_bound`)."""
        from fleetsync.mission.simulate import wait_for_compilation
        from fleetsync.mission.sweep import campaign_tracking_bound

        with self._bar("rho", "flying for rho") as update:
            wait_for_compilation(self.compiling)
            self.compiling = None
            return campaign_tracking_bound(
                self.m, list(outcome.plan.trajectories), lambda done, total: update(done, total)
            )

    def simulate_fresh(
        self, outcome: PlanOutcome, *, rho: float | None, status: str = "simulating"
    ) -> SimulationOutcome:
        """A closed-loop flight along ``outcome`` (not written)."""
        from fleetsync.mission.simulate import simulate_mission, wait_for_compilation

        with self._bar("simulate", status) as update:
            wait_for_compilation(self.compiling)
            self.compiling = None
            return simulate_mission(self.m, list(outcome.plan.trajectories), progress=update,
                                    rho=rho)  # fmt: skip

    def simulate(
        self, outcome: PlanOutcome, write: Callable[[SimulationOutcome], None]
    ) -> StageResult[Flight]:
        """Fly the plan (or reuse metrics.json), its verdict held to the rho that was used."""
        if self.tracking is None and self.judged_by_certificate:
            self._reused_certificate()  # the folder's certificate for this plan: its rho
        check = self.check("simulate")
        if check.reusable:
            reused = self._reuse(lambda: _read_result(self.run.path / "metrics.json",
                                                      ("flight_verdict",)))  # fmt: skip
            if reused is not None:
                return StageResult(ReusedSimulation(reused), True)
        status = "simulating"
        if check.present and check.changed == ("certificate.json",):
            status = "simulating again: the flight was not judged against this certificate's rho"
        rho = None if self.tracking is None else self.tracking.rho_m
        flight = self.simulate_fresh(outcome, rho=rho, status=status)
        write(flight)
        self._record("simulate")
        return StageResult(flight, False)


def measured(flight: SimulationOutcome) -> TrackingBound:
    """rho measured on a flight (:func:`fleetsync.mission.safety.measured_tracking_bound`)."""
    return TrackingBound(measured_tracking_bound(flight.log.e_x_norm), "measured")


def chain_record(m: Mission, chain: ChainOutcome) -> ChainRecord:
    """certificate.json's record of the safety chain (:class:`fleetsync.mission.certfile.ChainRecord`)."""
    last = chain.rounds[-1] if chain.rounds else None
    return ChainRecord(
        clearance_m=m.clearance,
        margin_setting=m.planner.clearance_margin,
        margin_m=chain.margin_m,
        planned_clearance_m=m.clearance + chain.margin_m,
        guaranteed_separation_m=None if last is None else last.guaranteed_m,
        closed=chain.closed,
        reason=chain.reason,
        rounds=chain.rounds,
    )


def read_plan(m: Mission, path: Path) -> tuple[Plan, bool]:
    """plan.json's plan, and whether its paths were given (not planned).

    Raises
    ------
    BadInput
        The file is not a plan of this mission's vehicles.
    """
    from fleetsync.planner import Plan

    try:
        doc = json.loads(path.read_text())
        plan = Plan.from_dict(doc)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, ValueError) as exc:
        raise BadInput(f"{path}: not a readable plan ({exc})") from None
    if list(plan.names) != m.names:
        raise BadInput(
            f"{path}: plans vehicles {', '.join(plan.names)}, the mission has {', '.join(m.names)}"
        )
    return plan, bool(doc.get("given_paths", False))


def read_plan_outcome(
    m: Mission, path: Path, certify: Callable[[Mission, list[Trajectory]], PlanCertificate]
) -> PlanOutcome:
    """plan.json as a PlanOutcome, certified again on its polynomials (``certify``).

    Raises
    ------
    BadInput
        The file is not a plan of this mission's vehicles.
    """
    from fleetsync.mission.pipeline import PlanOutcome

    plan, given = read_plan(m, path)
    return PlanOutcome(plan, certify(m, list(plan.trajectories)), given=given)


def read_certificate(path: Path) -> CertifyOutcome:
    """certificate.json as a CertifyOutcome (without the mu_hat curve, whose figure exists).

    Raises
    ------
    BadInput
        It is not readable, or not a certificate this version writes (edited by hand).
    """
    import numpy as np

    from fleetsync.mission.certfile import CertifyOutcome

    doc = _read_result(path, ("table", "certified"))
    try:
        cert = MissionCertificate.from_document(doc)
    except (KeyError, TypeError, ValueError) as exc:
        raise BadInput(
            f"{path}: not a certificate of this version ({type(exc).__name__}: {exc}); pass "
            "--force to compute it again"
        ) from None
    return CertifyOutcome(cert, np.empty(0), np.empty(0))


def _read_result(path: Path, keys: Sequence[str]) -> dict[str, object]:
    """A result file to reuse, with the keys it must have.

    Raises
    ------
    BadInput
        It is not readable JSON or lacks a key (edited or cut short by hand).
    """
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BadInput(f"{path}: not readable ({exc}); pass --force to compute it again") from None
    missing = [k for k in keys if not isinstance(doc, dict) or k not in doc]
    if missing:
        raise BadInput(f"{path}: has no {', '.join(missing)}; pass --force to compute it again")
    return doc
