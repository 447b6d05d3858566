"""What each ``fleetsync`` command does: run the pipeline's stages, print tables, write the run
folder. The CLI module only parses arguments and calls these functions.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Literal, TypeAlias, cast

import numpy as np
import yaml
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from fleetsync.mission.atomicfile import writable_folder
from fleetsync.mission.certfile import (
    OFFSETS_REASON,
    CertificateRow,
    MissionCertificate,
    TunedGains,
)
from fleetsync.mission.errors import BadInput, NotCertified
from fleetsync.mission.loader import load_mission
from fleetsync.mission.metricsfile import FlightMetrics, VerdictRecord
from fleetsync.mission.runfolder import RunFolder, scene_document
from fleetsync.mission.spec import Mission
from fleetsync.mission.summary import final_time_note, format_value

if TYPE_CHECKING:
    from fleetsync.mission.certfile import CertifyOutcome
    from fleetsync.mission.closed_loop import SimulationLog
    from fleetsync.mission.gaintuning import TunedMission
    from fleetsync.mission.pipeline import PlanOutcome
    from fleetsync.mission.report import PlanDocument
    from fleetsync.mission.runner import Flight, MissionRun, StageResult
    from fleetsync.mission.simulate import SimulationOutcome

__all__ = ["Stages", "default_run_dir", "file_stem", "vehicle_files"]


def default_run_dir(m: Mission) -> Path:
    """``runs/<mission name>`` under the current folder."""
    return Path("runs") / file_stem(m.name)


def _metres(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g} m"


def file_stem(name: str) -> str:
    """A name as one file or folder name: letters, digits, ``-``, ``_``, ``.``, no leading dot.

    Every other character becomes ``_``, so that a vehicle called ``../a`` or ``cf/1`` writes
    inside the folder it is exported to, and on every file system.
    """
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
    return "_" + safe[1:] if safe.startswith(".") else safe


def vehicle_files(names: Sequence[str], suffix: str) -> list[str]:
    """One distinct file name per vehicle (:func:`file_stem`, then ``-2``, ``-3`` on a clash)."""
    out: list[str] = []
    taken: set[str] = set()
    for name in names:
        stem = file_stem(name)
        candidate, k = stem, 1
        while (candidate + suffix).lower() in taken:  # case-insensitive file systems too
            k += 1
            candidate = f"{stem}-{k}"
        taken.add((candidate + suffix).lower())
        out.append(candidate + suffix)
    return out


#: Without a terminal (a log file, a pipe, a batch job) rich draws no spinner or bar, so a
#: stage prints its status once and then its latest step as a line, at most this often (s).
LOG_EVERY_S = 2.0


class Stages:
    """A console that times and shows the stages of a command.

    On a terminal each stage is a spinner (or a bar) that shows its latest step. Without one
    the stage prints its status as a line when it starts and a step line at most every
    :data:`LOG_EVERY_S` seconds, so that a long stage in a log still says what it solves and
    how far along it is.
    """

    def __init__(self, console: Console) -> None:
        self.console = console
        self.timings: dict[str, float] = {}

    def _log_lines(self, name: str, status: str) -> Callable[[str], None]:
        """Print ``name: status`` now; returns ``line(text)``, which prints rate-limited.

        A step is printed if :data:`LOG_EVERY_S` has passed since the last printed line. A
        step held back that stayed the latest for that long (a lazy round's result, then a
        quiet start of the next round) is printed before the next one: only a flood of
        steps is thinned, not the rare ones between them.
        """
        self.console.print(f"{name}: {status}", markup=False, highlight=False, soft_wrap=True)
        last = [time.perf_counter()]
        held: list[tuple[str, float]] = []

        def show(text: str) -> None:
            self.console.print(f"  {name}: {text}", markup=False, highlight=False,
                               soft_wrap=True)  # fmt: skip

        def line(text: str) -> None:
            now = time.perf_counter()
            if held and now - held[0][1] >= LOG_EVERY_S:
                show(held[0][0])
                last[0] = -math.inf
            held.clear()
            if now - last[0] >= LOG_EVERY_S:
                last[0] = now
                show(text)
            else:
                held.append((text, now))

        return line

    def _done(self, name: str, start: float) -> None:
        took = time.perf_counter() - start
        self.timings[name] = self.timings.get(name, 0.0) + took  # the chain runs stages again
        self.console.print(f"[green]done[/] {name} in {took:.2f} s")

    @contextmanager
    def stage(self, name: str, status: str) -> Iterator[Callable[[str], None]]:
        """A spinner with ``status``; yields ``note(text)``, which shows the latest step."""
        from rich.markup import escape

        start = time.perf_counter()
        if not self.console.is_terminal:
            yield self._log_lines(name, status)
        else:
            with self.console.status(f"[bold]{status}[/]", spinner="dots") as spinner:

                def note(text: str) -> None:
                    spinner.update(f"[bold]{status}[/] - {escape(text)}")

                yield note
        self._done(name, start)

    @contextmanager
    def bar(self, name: str, description: str) -> Iterator[Callable[[float, float], None]]:
        """A progress bar; yields ``update(done, total)``."""
        start = time.perf_counter()
        if not self.console.is_terminal:
            line = self._log_lines(name, description)
            yield lambda done, total: line(f"{done:.1f}/{total:.1f} s")
            self._done(name, start)
            return
        progress = Progress(
            TextColumn(f"[bold]{description}[/]"),
            BarColumn(),
            TextColumn("{task.completed:.1f}/{task.total:.1f} s"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=self.console,
            transient=True,
        )
        with progress:
            task = progress.add_task(description, total=1.0)

            def update(done: float, total: float) -> None:
                progress.update(task, completed=done, total=total)

            yield update
        self._done(name, start)


def open_run(
    target: Path, out: Path | None, force: bool, console: Console
) -> tuple[Mission, RunFolder, Stages]:
    """The mission and the run folder of a command.

    ``target`` is a mission file (results go to ``out`` or ``runs/<name>``) or a run folder
    (its ``mission.yaml``; results go back into it unless ``out`` says otherwise).
    """
    if target.is_dir():
        source = target / "mission.yaml"
        if not source.exists():
            raise BadInput(f"{target}: not a run folder (it has no mission.yaml)")
        m = load_mission(source)
        run = RunFolder(out or target, force=force)
    else:
        m = load_mission(target)
        run = RunFolder(out or default_run_dir(m), force=force)
    return m, run, Stages(console)


def _mission_run(
    m: Mission,
    run: RunFolder,
    stages: Stages,
    *,
    plan_file: Path | None = None,
    rho: float | None = None,
    tune: bool = False,
    certifies: bool = False,
) -> MissionRun:
    """The stages of this command; ``plan_file`` (``--plan``) becomes the folder's plan;
    ``certifies``: the command certifies the plan it flies (``run``)."""
    from fleetsync.mission.runner import MissionRun

    job = MissionRun(
        m, run, rho=rho, tune=tune, certifies=certifies, stage=stages.stage, bar=stages.bar
    )
    if plan_file is not None:
        job.adopt(plan_file)
    return job


def _tuning_job(
    job: MissionRun,
    target: Path,
    stages: Stages,
    console: Console,
    write_plan: Callable[[PlanOutcome], None],
    *,
    rho: float | None = None,
) -> tuple[MissionRun, TunedMission]:
    """The job of the tuned mission (``--tune`` or ``coordination.gains: auto``): the gain
    search runs first (:meth:`MissionRun.tuned`), and the stages after it certify and fly
    the gains it found. The background compilation goes on to the new job."""
    source = _mission_file(target)
    tuned = job.tuned(source.read_text(), source.name, write_plan)
    console.print(tuned.describe())
    if not tuned.reused:
        console.print(f"wrote {job.run.path}/tuned.yaml and mission_tuned.yaml")
    out = _mission_run(tuned.mission, job.run, stages, rho=rho, certifies=job.certifies)
    out.compiling, job.compiling = job.compiling, None
    out.gains_tuned = True
    return out, tuned


def _refuse_stale_tuning(job: MissionRun, stages: list[str], tuning: bool) -> None:
    """:meth:`MissionRun.refuse_stale` before any work; a run that tunes changes
    ``coordination`` itself, so results that differ only there are replaced freely (the
    search's own files, tuned.yaml and mission_tuned.yaml, are what ``--tune`` writes: the
    sections it reads are the certificate's, checked here)."""
    if tuning:
        job.refuse_stale(stages, new_inputs=("coordination",))
    else:
        job.refuse_stale(stages)


def _computes(job: MissionRun, stages: list[str]) -> bool:
    """Whether a command computes (so draws the figures of) one of ``stages``, instead of
    reusing every result of the run folder: the figure process is started only then."""
    return not all(job.check(name).reusable for name in stages)


def _reused(console: Console, run: RunFolder, files: str) -> None:
    console.print(f"[green]reused[/] {run.path}/{files} (its inputs did not change)")


def write_mission(run: RunFolder, m: Mission) -> None:
    """The input as resolved (defaults filled in), so a run folder is self-describing, and
    scene.json, what the viewer reads of it (``mission.runfolder.scene_document``)."""
    doc = m.model_dump(mode="json", exclude={"vehicle_defaults"})
    run.write_text("mission.yaml", yaml.safe_dump(doc, sort_keys=False))
    run.write_json("scene.json", scene_document(m))


# --------------------------------------------------------------------------- plan
def plan_table(outcome: PlanOutcome, lengths: Sequence[float] | None = None) -> Table:
    """Per vehicle: length, t*, certified speed range, max acceleration, closest neighbour.

    ``lengths`` are the paths' arc lengths (m) when the command has them already
    (``Trajectory.length`` integrates each piece adaptively).
    """
    cert = outcome.certificate
    d = cert.to_dict()
    if lengths is None:
        lengths = [tr.length() for tr in outcome.plan.trajectories]
    table = Table(title="certified plan", title_justify="left")
    for col in (
        "vehicle",
        "length [m]",
        "t* [s]",
        "speed [m/s]",
        "max accel [m/s2]",
        "closest",
        "separation [m]",
    ):
        table.add_column(col, justify="right" if col != "vehicle" else "left")
    for tr, v, length in zip(outcome.plan.trajectories, d["vehicles"], lengths, strict=True):
        sep = v["closest_separation_lower_m"]
        table.add_row(
            v["name"],
            f"{length:.2f}",
            f"{tr.duration:.3f}",
            f"{v['speed_min_lower_mps']:.2f} - {v['speed_max_upper_mps']:.2f}",
            f"{v['accel_max_upper_mps2']:.2f}",
            str(v["closest_neighbour"] or "-"),
            "-" if sep is None else f">= {sep:.3f}",
        )
    return table


_LowKey: TypeAlias = Literal["x_min_lower_m", "y_min_lower_m", "z_min_lower_m"]
_HighKey: TypeAlias = Literal["x_max_upper_m", "y_max_upper_m", "z_max_upper_m"]
#: the keys of a geofence record (verify.plan_check.GeofenceRecord) of the x, y and z walls
_GEOFENCE_WALLS: tuple[tuple[_LowKey, _HighKey], ...] = (
    ("x_min_lower_m", "x_max_upper_m"),
    ("y_min_lower_m", "y_max_upper_m"),
    ("z_min_lower_m", "z_max_upper_m"),
)


def plan_summary_lines(outcome: PlanOutcome, m: Mission | None = None) -> list[str]:
    d = outcome.certificate.to_dict()
    lines = []
    if d["min_separation_lower_m"] is not None:
        # (the pair is None exactly when the separation is: PlanCertificateRecord)
        a, b = cast("list[str]", d["min_separation_pair"])
        lines.append(
            f"certified minimum separation {d['min_separation_lower_m']:.4f} .. "
            f"{d['min_separation_upper_m']:.4f} m ({a}-{b} at t = {d['min_separation_t_s']:.3f} s), "
            f"E = {d['clearance_m']:g} m, tightness {d['tightness']:.4f}"
        )
    stats = getattr(outcome.plan, "stats", None)
    if stats is not None and not outcome.given:
        lines.append(
            f"IPOPT: {stats.iterations} iterations, {stats.n_constraints} constraints, "
            f"{stats.n_pair_rounds} lazy round(s), build {stats.build_time_s:.3f} s, "
            f"solve {stats.solve_time_s:.3f} s"
        )
    if d.get("obstacles"):
        worst = min(d["obstacles"], key=lambda o: o["distance_lower_m"])
        lines.append(
            f"certified obstacle distance >= {worst['distance_lower_m']:.4f} m "
            f"({worst['vehicle']} from obstacle {worst['obstacle']} at t = {worst['t_s']:.3f} s), "
            f"kept {d['obstacle_clearance_m']:g} m"
        )
    if d.get("geofence") and m is not None and m.geofence is not None:
        lo, hi = m.geofence.min, m.geofence.max
        walls = [  # the walls of axes that are not pinned (min == max holds the height)
            (g[low] - lo[k], hi[k] - g[high], g["vehicle"])
            for g in d["geofence"]
            for k, (low, high) in enumerate(_GEOFENCE_WALLS)
            if lo[k] < hi[k]
        ]
        inside = "inside" if d["geofence_inside"] else "[red]OUTSIDE[/]"
        pinned = [axis for k, axis in enumerate("xyz") if lo[k] == hi[k]]
        text = f"certified {inside} the geofence"
        if walls:
            gap, who = min((min(a, b), v) for a, b, v in walls)
            # a certified lower bound on the distance, not the distance (0.2421 m printed
            # where the plan came 0.3999 m close)
            text += f", every vehicle >= {gap:.4g} m from the walls (certified lower bound; least: {who})"
        if pinned:
            text += f"; {', '.join(pinned)} held constant"
        lines.append(text)
    verdict = "[bold green]feasible[/]" if d["feasible"] else "[bold red]NOT feasible[/]"
    lines.append(f"plan is {verdict} (every certified bound against its limit)")
    if m is not None and not outcome.given:
        t_final = max(tr.duration for tr in outcome.plan.trajectories)
        bound = final_time_note(m, t_final)
        if bound is not None:
            lines.append(f"[yellow]note:[/] {bound}")
    for v in d["violations"]:
        lines.append(f"  [red]violation:[/] {v}")
    return lines


def plan_document(m: Mission, outcome: PlanOutcome) -> PlanDocument:
    """plan.json (README, "Files a run writes"): the curves and their certificate."""
    doc = outcome.plan.to_dict()
    # the plan's keys in their order, "mission" in its place, then the two of plan.json
    return {
        **doc,
        "mission": m.name,
        "given_paths": outcome.given,
        "certified": outcome.certificate.to_dict(),
    }


def write_plan(run: RunFolder, m: Mission, outcome: PlanOutcome) -> None:
    from fleetsync.mission.translate import scene_arguments

    run.write_json("plan.json", plan_document(m, outcome))
    plan = outcome.plan
    run.draw_figure(
        "plan_paths", "fleetsync.planner.figures:paths_figure", plan, **scene_arguments(m)
    )
    run.draw_figure(
        "plan_speed_accel",
        "fleetsync.planner.figures:speed_accel_figure",
        plan,
        v_min=[v.planning_limits.v_min for v in m.vehicles],
        v_max=[v.planning_limits.v_max for v in m.vehicles],
        a_max=[v.planning_limits.a_max for v in m.vehicles],
    )
    run.draw_figure(
        "plan_separation", "fleetsync.planner.figures:separation_figure", plan, m.clearance
    )


def write_plan_checked(run: RunFolder, m: Mission, outcome: PlanOutcome) -> None:
    """Write plan.json and its figures, or refuse (exit 3) given paths that fail the certificate."""
    if not outcome.certificate.feasible:
        from fleetsync.mission.safety import margin_named

        held = float(outcome.certificate.to_dict()["clearance_m"])  # E + margin
        raise margin_named(
            NotCertified(
                "the given paths fail their certificate: "
                + "; ".join(outcome.certificate.violations)
            ),
            m,
            held - m.clearance,
        )
    write_mission(run, m)
    write_plan(run, m, outcome)


def plan_writer(run: RunFolder, m: Mission, *, simulates: bool) -> Callable[[PlanOutcome], None]:
    """What writes a fresh plan: for a command that flies it, the simulation's time settings
    are checked first, so a mission that cannot be simulated leaves nothing behind."""
    from fleetsync.mission.simulate import check_simulation

    def write(outcome: PlanOutcome) -> None:
        if simulates:
            check_simulation(m, list(outcome.plan.trajectories))
        write_plan_checked(run, m, outcome)

    return write


def show_plan(
    console: Console,
    run: RunFolder,
    planned: StageResult[PlanOutcome],
    m: Mission,
    lengths: Sequence[float] | None = None,
) -> None:
    if planned.reused:
        _reused(console, run, "plan.json")
    console.print(plan_table(planned.value, lengths))
    for line in plan_summary_lines(planned.value, m):
        console.print(line)


def command_plan(
    target: Path, out: Path | None, force: bool, console: Console, *, rho: float | None = None
) -> None:
    """``fleetsync plan``: plan, certify, write plan.json and figures; exit 3 if infeasible.

    With ``planner.clearance_margin: auto`` the plan comes out of the safety chain, so its
    certificate is computed (and written) too, with the tuned gains under
    ``coordination.gains: auto``.
    """
    m, run, stages = open_run(target, out, force, console)
    job = _mission_run(m, run, stages, rho=rho)
    names = ["plan", "certify"] if job.chained else ["plan"]
    # the chain's plan depends on the gains: with gains auto, on the tuned ones
    auto = job.chained and m.coordination.gains == "auto"
    _refuse_stale_tuning(job, names, auto)
    with run.figures_in_background(start=_computes(job, names)):
        if auto:
            job, _ = _tuning_job(job, target, stages, console,
                                 lambda o: write_plan_checked(run, m, o), rho=rho)  # fmt: skip
            m = job.m
        if job.chained:
            planned, cert = job.plan_and_certify(
                lambda o: write_plan_checked(run, m, o), lambda c: write_certificate(run, m, c)
            )
            show_plan(console, run, planned, m)
            show_chain(console, cert.value.certificate)
        else:
            planned = job.plan(lambda o: write_plan_checked(run, m, o))
            show_plan(console, run, planned, m)
    write_mission(run, m)
    console.print(f"wrote {run.path}/plan.json and figures/")
    chain = cert.value.certificate.chain if job.chained else None
    if chain is not None and not chain.closed:
        # the plan is written, but it is not the plan auto promises: E + a margin that holds
        raise NotCertified(
            f"clearance margin auto: the safety chain does not close, so this plan (at E + "
            f"{chain.margin_m:.4g} m) guarantees no separation of E: {chain.reason}"
        )


# --------------------------------------------------------------------------- simulate
def sim_figures(run: RunFolder, m: Mission, log: SimulationLog) -> None:
    from fleetsync.coordination.qos import mu_hat

    run.draw_figure("sim_coordination", "fleetsync.mission.figures:coordination_figure",
                    log.t, log.gamma, log.gamma_dot, log.gamma_ddot, m.names)  # fmt: skip
    run.draw_figure(
        "sim_qos",
        "fleetsync.mission.figures:qos_figure",
        log.t,
        mu_hat(log.t, log.adjacency, m.network.qos_window_s),
        m.network.qos_window_s,
    )
    run.draw_figure("sim_x_tc", "fleetsync.mission.figures:x_tc_figure",
                    {m.following.type: (log.t, log.x_tc_norm)})  # fmt: skip
    run.draw_figure("sim_separation", "fleetsync.mission.figures:separation_figure",
                    {"flown": (log.t, log.x)}, m.clearance)  # fmt: skip


def metrics_table(metrics: FlightMetrics) -> Table:
    table = Table(title="simulation", title_justify="left", show_header=False)
    table.add_column("metric")
    table.add_column("value", justify="right")

    def fmt(value: object, unit: str = "") -> str:
        return format_value(value, unit, none="never")

    pair = metrics.min_separation_pair or ("-", "-")
    rows = [
        ("coordinated", fmt(metrics.coordinated)),
        (
            "coordination time",
            "already coordinated (0 s)"
            if metrics.already_coordinated
            else fmt(metrics.coordination_time_s, " s"),
        ),
        ("arrival spread", fmt(metrics.arrival_spread_s, " s")),
        ("final ||x_TC||", fmt(metrics.final_x_tc_norm)),
        (
            "min separation",
            f"{fmt(metrics.min_separation_m, ' m')} ({pair[0]}-{pair[1]} at "
            f"{fmt(metrics.min_separation_time_s, ' s')}), E = {metrics.clearance_m:g} m",
        ),
        ("kept E", fmt(metrics.separation_ok)),
        ("gamma_dot range", f"{metrics.gamma_dot_min:.3f} .. {metrics.gamma_dot_max:.3f}"),
        (
            "within v_max / a_max",
            f"{fmt(metrics.speed_limit_ok)} / {fmt(metrics.accel_limit_ok)}",
        ),
    ]
    for k, v in rows:
        table.add_row(k, v)
    return table


def verdict_table(verdict: VerdictRecord) -> Table:
    """The flight verdict (mission.verdict), one line per check: pass, or the worst case."""
    from rich.markup import escape

    title = "flight verdict: " + ("[green]every check passes[/]" if verdict.ok else "[red]FAILS[/]")
    table = Table(title=title, title_justify="left", show_header=False)
    table.add_column("check")
    table.add_column("result")
    table.add_column("detail")
    for c in verdict.checks:
        table.add_row(c.label, "[green]pass[/]" if c.ok else "[bold red]FAIL[/]",
                      escape(c.message))  # fmt: skip
    return table


class SimulationWriter:
    """Writes a flight's files: sim.npz, metrics.json and its figures."""

    def __init__(self, run: RunFolder, m: Mission) -> None:
        self.run = run
        self.m = m

    def write(self, outcome: SimulationOutcome) -> None:
        from fleetsync.mission.simulate import sim_arrays

        self.run.write_npz("sim.npz", **sim_arrays(self.m, outcome.log))
        self.run.write_json("metrics.json", outcome.metrics)
        sim_figures(self.run, self.m, outcome.log)


def show_simulation(console: Console, run: RunFolder, flown: StageResult[Flight]) -> FlightMetrics:
    metrics = FlightMetrics.from_document(flown.value.metrics)
    if flown.reused:
        _reused(console, run, "sim.npz, metrics.json")
    console.print(metrics_table(metrics))
    if metrics.verdict is not None:
        console.print(verdict_table(metrics.verdict))
    return metrics


def raise_if_flight_fails(metrics: FlightMetrics) -> None:
    """Exit 3 (after every file is written) when the flown state breaks the mission."""
    from fleetsync.mission.runner import ReusedSimulation

    verdict = ReusedSimulation(dict(metrics.document))
    if not verdict.ok:
        raise NotCertified(verdict.summary)


def command_simulate(
    target: Path,
    out: Path | None,
    force: bool,
    console: Console,
    *,
    plan_file: Path | None = None,
) -> None:
    """``fleetsync simulate``: plan (or reuse the folder's plan), fly it, write the results."""
    from fleetsync.mission.coldstart import (
        compile_in_background,
    )  # light: starts before numba imports

    m, run, stages = open_run(target, out, force, console)
    job = _mission_run(m, run, stages, plan_file=plan_file)
    auto = m.coordination.gains == "auto" and plan_file is None
    _refuse_stale_tuning(job, job.stages_to_fly(), auto)
    if auto or not job.check("simulate").reusable:
        job.compiling = compile_in_background(_mission_file(target))
    with run.figures_in_background(start=_computes(job, job.stages_to_fly())):
        if auto:
            job, _ = _tuning_job(job, target, stages, console,
                                 plan_writer(run, m, simulates=True))  # fmt: skip
            m = job.m
        planned = job.plan_to_fly(
            plan_writer(run, m, simulates=True), lambda c: write_certificate(run, m, c)
        )
        from fleetsync.mission.simulate import check_simulation

        check_simulation(m, list(planned.value.plan.trajectories))
        show_plan(console, run, planned, m)
        flown = job.simulate(planned.value, SimulationWriter(run, m).write)
        write_mission(run, m)
        metrics = show_simulation(console, run, flown)
    console.print(f"wrote {run.path}/sim.npz, metrics.json and figures/")
    raise_if_flight_fails(metrics)


def _mission_file(target: Path) -> Path:
    return target / "mission.yaml" if target.is_dir() else target


# --------------------------------------------------------------------------- view, export
@contextmanager
def _viewer_errors() -> Iterator[None]:
    """A run folder the viewer cannot read is the user's bad input (exit 2, naming the file);
    so is a --port that is taken; any other error of the viewer's code stays an internal
    error (exit 1)."""
    from fleetsync.web.errors import PortInUseError, RunDataError

    try:
        yield
    except RunDataError as exc:
        raise BadInput(str(exc)) from None
    except PortInUseError as exc:
        raise BadInput(f"--port: {exc}") from None


def _view_source(target: Path, out: Path, force: bool, plan_only: bool, console: Console) -> Path:
    """The run folder of a mission file: planned (and, unless plan_only, simulated) into out."""
    from fleetsync.mission.simulate import check_simulation

    m, run, stages = open_run(target, out, force, console)
    job = _mission_run(m, run, stages)
    names = job.stages_to_fly()[:-1] if plan_only else job.stages_to_fly()
    job.refuse_stale(names)
    with run.figures_in_background(start=_computes(job, names)):
        planned = job.plan_to_fly(
            plan_writer(run, m, simulates=not plan_only), lambda c: write_certificate(run, m, c)
        )
        write_mission(run, m)
        if not plan_only:
            check_simulation(m, list(planned.value.plan.trajectories))
            job.simulate(planned.value, SimulationWriter(run, m).write)
    return run.path


def command_view(
    target: Path,
    host: str,
    port: int,
    export: Path | None,
    fps: float | None,
    console: Console,
    *,
    out: Path | None = None,
    force: bool = False,
    plan_only: bool = False,
) -> None:
    """``fleetsync view``: serve the 3D viewer, or write a self-contained HTML file.

    A mission file is planned (and, unless plan_only, simulated) into the run folder out,
    or into a temporary folder removed afterwards; the viewer then reads that folder.
    """
    import tempfile

    if not target.exists():
        raise BadInput(f"{target}: no such run folder or mission file")
    if target.is_dir() and (plan_only or out is not None):
        raise BadInput("--plan-only and --out apply to a mission file, not a run folder")
    if export is not None and fps is not None and not (np.isfinite(fps) and fps > 0):
        raise BadInput(f"--fps must be finite and > 0 Hz, got {fps}")  # before any planning
    if export is not None:
        if export.is_dir():
            raise BadInput(f"--export {export}: is a folder; give the HTML file to write")
        writable_folder(export.parent, "--export")  # refused now, not after planning
    with contextlib.ExitStack() as stack:
        folder = target
        if not target.is_dir():
            if out is None:
                temporary = stack.enter_context(tempfile.TemporaryDirectory(prefix="fleetsync-"))
                out, force = Path(temporary) / "run", True
            folder = _view_source(target, out, force, plan_only, console)
        if export is not None:
            from fleetsync.web.export import DEFAULT_FPS, FrameRateError, default_fps, export_html
            from fleetsync.web.rundata import load_run

            with _viewer_errors():
                data = load_run(folder)
            rate = default_fps(data.duration_s) if fps is None else fps
            # only the user's --fps is bad input; any other ValueError is a bug (exit 1)
            try:
                with _viewer_errors():
                    path = export_html(data, export, fps=rate)
            except FrameRateError as exc:
                raise BadInput(f"--fps: {exc}") from None
            lowered = (
                f", {rate:.3g} frames per second of its {data.duration_s:.0f} s (lower than "
                f"{DEFAULT_FPS:g} to keep the file small; --fps sets it)"
                if rate < DEFAULT_FPS and fps is None
                else ""
            )
            console.print(
                f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB{lowered}); open it in a browser"
            )
            return
        from fleetsync.web.viewer import serve

        with _viewer_errors():
            serve(folder, host=host, port=port)


def command_export(
    run_dir: Path, fmt: str, out: Path | None, rate_hz: float, force: bool, console: Console
) -> None:
    """``fleetsync export``: per-vehicle files for flight stacks, from a run folder's plan."""
    from fleetsync.planner.export import sampled_csv, to_uav_trajectories, uav_trajectories_csv
    from fleetsync.web.rundata import read_plan

    if not Path(run_dir).is_dir():
        raise BadInput(f"{run_dir}: no such run folder")
    with _viewer_errors():
        _, names, trajectories = read_plan(Path(run_dir) / "plan.json")
    folder = RunFolder(out or Path(run_dir) / "export", force=True)
    target = folder.path
    files = [target / f for f in vehicle_files(names, ".csv")]
    clash = [f.name for f in files if f.exists()]
    if clash and not force:
        raise BadInput(f"{target}: already holds {', '.join(clash)}; pass --force to overwrite")
    if fmt == "csv" and not rate_hz > 0:
        raise BadInput(f"--rate must be > 0 Hz, got {rate_hz}")
    # the folder once, in the title, and each row its file's name: a row's full path would be
    # cut short (ellipsised) at the terminal's width, hiding the one part that differs
    table = Table(title=f"export ({fmt}) into {target}/", title_justify="left")
    for col in ("vehicle", "pieces", "max deviation [m]", "file"):
        table.add_column(col)
    for name, tr, f in zip(names, trajectories, files, strict=True):
        if fmt == "crazyswarm":
            poly = to_uav_trajectories(tr)
            text = uav_trajectories_csv(poly)
            dev = "0 (exact)" if poly.exact else f"{poly.max_deviation_m:.2e} (certified)"
            pieces = str(poly.n_pieces)
        else:
            text = sampled_csv(tr, rate_hz)
            dev, pieces = "-", "-"
        folder.write_text(f.name, text)
        table.add_row(name, pieces, dev, f.name)
    console.print(table)


# --------------------------------------------------------------------------- certify
def certificate_table(table: Sequence[CertificateRow]) -> Table:
    """Paper vs SDP(28) vs SDP(full): rate, kappas, (21) in the user's terms, separation
    (:func:`fleetsync.mission.certfile.display_row`)."""
    from fleetsync.mission.certfile import TABLE_COLUMNS, display_row

    out = Table(title="coordination certificates", title_justify="left")
    for col in TABLE_COLUMNS:
        out.add_column(col, justify="left" if col == "source" else "right")
    for r in table:
        out.add_row(*display_row(r))
    return out


def certificate_notes(cert: MissionCertificate) -> list[str]:
    """What the table means for this mission, and what to change when it is not certified."""
    said = cert.rho_statement or cert.rho_source
    rho = "" if cert.rho is None else f", rho = {cert.rho:.4g} m ({said})"
    notes = [
        f"QoS along the plan: mu = {cert.qos_mu:.4g} for T = {cert.qos_window_s:g} s "
        f"(worst window at t = {cert.qos_mu_t_s:.3g} s); ||x_TC(0)|| = {cert.x_tc0_norm:.4g}" + rho,
        f"initial coordination error of this mission: gamma_i(0) - o_i within "
        f"+-{cert.gamma_offset_s:.3g} s of a common value "
        f"({cert.gamma_offset_position_m:.3g} m along the path at v_d,max)",
        f"covers: {cert.covers}",
    ]
    if cert.qos_final_network_held_s:
        notes.append(
            f"the plan (t* = {cert.schedule_horizon_s:.3g} s) is shorter than the QoS window "
            f"T = {cert.qos_window_s:g} s (network.qos_window_s): mu_hat holds the final network "
            f"for {cert.qos_final_network_held_s:.3g} s more, as the certificates do after t*"
        )
    for r in cert.rows:
        notes.extend(_row_notes(r, cert.planned_separation_m))
    notes.extend(_network_notes(cert))
    notes.extend(_tuned_notes(cert.tuned))
    notes.append(
        "mission certified (Theorem 1, Remark 6): "
        + ("yes" if cert.certified else "no - " + "; ".join(cert.not_certified_because))
    )
    return notes


def _row_notes(r: CertificateRow, planned_separation_m: float) -> list[str]:
    """A row's notes: why it is invalid and what would validate it, what would restore (21),
    and why its separation bound is none."""
    if not r.valid:
        notes = [f"{r.source}: {r.reason}"]
        if r.valid_if:
            note = f"; {r.valid_if_note}" if r.valid_if_note else ""
            notes.append(f"{r.source}: valid if " + ", or ".join(r.valid_if) + note)
        return notes
    notes = [f"{r.source}: {line}" for line in r.restore]
    sep = r.separation
    if sep is not None and sep.guaranteed_m is not None and sep.guaranteed_m <= 0:
        # a valid row without kappa1 is a reachable set's: it loses each pair's timing gap
        # at the speed its paths reach (docs/math.md), the others sup ||xi|| at v_d,max
        timing = (
            "min(v_i, v_j) g_ij, the paths' top speed times the pair's timing gap"
            if r.kappa1 is None
            else "sqrt2 v_d,max sup||xi||"
        )
        notes.append(
            f"{r.source}: guaranteed separation: none (bound {sep.guaranteed_m:.4g} m = planned "
            f"{planned_separation_m:.4g} m - {_num(sep.timing_loss_m)} m lost to "
            f"timing ({timing}) - {_num(sep.following_loss_m)} m to following"
            f" (sqrt2 rho)); a positive one needs a planned separation above "
            f"{_num(sep.required_clearance_m)} m"
        )
    return notes


def _num(value: float | None) -> str:
    """A number of a note to 4 digits (``nan`` for one the file holds as null)."""
    return f"{math.nan if value is None else value:.4g}"


def _network_notes(cert: MissionCertificate) -> list[str]:
    """The flown range network, the full-state envelope, a lossy network's draws, no rho."""
    notes = []
    flown = cert.flown
    if flown is not None and flown.valid:
        notes.append(
            f"flown network: links may differ from the planned ones on "
            f"{flown.possible_link_intervals} sample intervals (position error <= "
            f"{_num3(flown.position_error_m)} m per vehicle from the certified errors), "
            f"certified over all of them (small gain {_num3(flown.small_gain)} < 1); "
            f"covers: {flown.covers}"
        )
    if cert.full_valid and ";" in cert.full_envelope:
        notes.append(
            f"SDP full: faster decay is certified too, with larger kappa1 ({cert.full_envelope};"
            f" the Floquet rate is {cert.full_floquet_rate_per_s:.4g} 1/s); (21) uses the first"
        )
    if cert.lossy is not None:
        notes.append(
            "lossy network: the table certifies the loss realisation of network.seed (the one "
            f"simulated); a flight draws its own: {cert.lossy.covers}"
        )
    if cert.network == "range" and cert.rho is not None and flown is None:
        notes.append("flown network: not certified (no valid full-state certificate)")
    if cert.rho is None:
        notes.append(
            "no guaranteed separation: give --rho or declare following.tracking_bound_m, the "
            "path-following error bound (14)"
        )
    return notes


def _num3(value: float | None) -> str:
    return f"{math.nan if value is None else value:.3g}"


def _tuned_notes(tuned: TunedGains | None) -> list[str]:
    """What ``--tune`` found."""
    if tuned is None:
        return []
    if not tuned.full_valid:
        return [
            f"tuned gains: none of the {tuned.evaluated} gains tried has a valid "
            "certificate for this network; tuned.yaml keeps the mission's own"
        ]
    met = tuned.admissible_met
    note = (
        f"tuned gains: a = {tuned.a:.4g}, b = {tuned.b:.4g}, "
        f"delta = {tuned.delta_m_per_s:.4g} ({tuned.objective} = "
        f"{format_value(tuned.value)}, certificate valid: {tuned.full_valid}, "
        f"(21) met: {format_value(met)})"
    )
    if tuned.objective == "separation" and met is False:
        note += "; no gains of the search meet (21), so no tuned separation is guaranteed"
    notes = [note]
    if tuned.at_edge:
        notes.append(
            f"tuned gains on the edge of the search: {tuned.at_edge}; better gains may "
            "lie beyond it (verify.tuning.tune_gains a_range, b_range, deltas)"
        )
    return notes


def _check_rho(rho: float | None) -> None:
    if rho is not None and not (np.isfinite(rho) and rho >= 0):
        raise BadInput(f"--rho must be a finite number >= 0, got {rho}")


def show_certificate(
    console: Console, run: RunFolder, certified: StageResult[CertifyOutcome]
) -> MissionCertificate:
    cert = certified.value.certificate
    if certified.reused:
        _reused(console, run, "certificate.json")
    console.print(certificate_table(cert.rows))
    for line in certificate_notes(cert):
        console.print(f"- {line}", highlight=False)
    show_chain(console, cert)
    return cert


def show_chain(console: Console, cert: MissionCertificate) -> None:
    """The safety chain's lines: rho and its source, the margin, the guaranteed separation."""
    from fleetsync.mission.safety import RHO_SOURCES

    if cert.rho_source:
        said = cert.rho_statement or RHO_SOURCES[cert.rho_source]
        console.print(f"- rho = {cert.rho:.4g} m, {said}", highlight=False)
    chain = cert.chain
    if chain is None:
        return
    console.print(
        f"- clearance margin {chain.margin_setting}: planned at E + "
        f"{chain.margin_m:.4g} m = {chain.planned_clearance_m:.4g} m "
        f"after {len(chain.rounds)} round(s)",
        highlight=False,
    )
    if chain.closed:
        console.print(
            f"- [green]guaranteed separation {chain.guaranteed_separation_m:.4g} m >= "
            f"E = {chain.clearance_m:g} m[/] (Remark 6, on the plan that is flown)"
        )
    else:
        console.print(f"- [red]the safety chain does not close:[/] {chain.reason}",
                      highlight=False)  # fmt: skip


def raise_if_not_certified(cert: MissionCertificate) -> None:
    """Exit 3 (after every file is written): the certificate does not promise the mission."""
    from fleetsync.mission.safety import CHAIN_NO_BOUND, CHAIN_NO_CERTIFICATE, CHAIN_NOT_COVERED

    reasons = list(cert.not_certified_because)
    chain = None if cert.chain is None else cert.chain.reason
    # the verdict already says why no row is valid, which network the rows cover instead, or
    # that the desired offsets leave no separation bound
    told = (CHAIN_NO_CERTIFICATE, CHAIN_NOT_COVERED, CHAIN_NO_BOUND, OFFSETS_REASON)
    implied = chain in told and bool(reasons)
    if cert.chain is not None and not cert.chain.closed and chain and not implied:
        reasons.append(chain)
    if not cert.certified or reasons:
        raise NotCertified("the mission is not certified: " + "; ".join(reasons))


def write_certificate(run: RunFolder, m: Mission, cert: CertifyOutcome) -> None:
    run.write_json("certificate.json", cert.certificate.to_document())
    run.draw_figure("certify_qos", "fleetsync.mission.figures:qos_figure", cert.times, cert.mu_hat,
                    m.network.qos_window_s, title="QoS along the plan (gamma = t)")  # fmt: skip


def command_certify(
    target: Path,
    out: Path | None,
    force: bool,
    rho: float | None,
    tune: bool,
    console: Console,
    *,
    plan_file: Path | None = None,
    apply: bool = False,
) -> None:
    """``fleetsync certify``: QoS, the three certificates, (21), separation; certificate.json.

    Uses the folder's plan when its inputs did not change (or ``--plan``); measures rho in a
    simulation when neither ``--rho``, ``following.tracking_bound_m`` nor ideal following
    gives it. With ``tune``: tuned.yaml (the gains as a coordination section); with ``apply``
    also mission_tuned.yaml, the mission with those gains (validated). Exit 3 when the
    mission is not certified (mission/certify.py).
    """
    _check_rho(rho)
    if apply and not tune:
        raise BadInput("--apply needs --tune (it applies the tuned gains)")
    m, run, stages = open_run(target, out, force, console)
    job = _mission_run(m, run, stages, plan_file=plan_file, rho=rho, tune=tune)
    auto = m.coordination.gains == "auto" and plan_file is None
    _refuse_stale_tuning(job, ["plan", "certify"], auto)
    with run.figures_in_background(start=_computes(job, ["plan", "certify"])):
        if auto:
            job, _ = _tuning_job(job, target, stages, console,
                                 lambda o: write_plan_checked(run, m, o), rho=rho)  # fmt: skip
            job.tune, m = tune, job.m
        planned, certified = job.plan_and_certify(
            lambda o: write_plan_checked(run, m, o), lambda c: write_certificate(run, m, c)
        )
    write_mission(run, m)
    show_plan(console, run, planned, m)
    cert = show_certificate(console, run, certified)
    console.print(f"wrote {run.path}/certificate.json")
    if tune:
        from fleetsync.mission.certify import tuned_fragment, tuned_mission_text

        run.write_text("tuned.yaml", tuned_fragment(cert))
        console.print(f"wrote {run.path}/tuned.yaml")
        if apply:
            source = _mission_file(target)
            text = tuned_mission_text(source.read_text(), source.name, cert)
            console.print(f"wrote {run.write_text('mission_tuned.yaml', text)}")
    raise_if_not_certified(cert)


# --------------------------------------------------------------------------- run
def summary_table(outcome: PlanOutcome, cert: MissionCertificate, metrics: FlightMetrics) -> Table:
    """The closing summary of ``run``: planned E and margin, guaranteed and flown separation."""
    plan = outcome.certificate.to_dict()
    best = max((r for r in cert.rows if r.valid),
               key=lambda r: r.admissible_error or 0, default=None)  # fmt: skip
    out = Table(title="mission summary", title_justify="left", show_header=False)
    out.add_column("item")
    out.add_column("value", justify="right")

    f = format_value

    out.add_row("plan feasible", f(plan["feasible"]))
    chain = cert.chain
    margin = 0.0 if chain is None else chain.margin_m
    clearance = plan["clearance_m"] if chain is None else chain.clearance_m
    out.add_row("clearance E, planned at", f"{f(clearance, ' m')}, E + {f(float(margin), ' m')}")
    out.add_row("certified separation of the plan", f(plan["min_separation_lower_m"], " m"))
    # the chain's last round (a row that meets (21)), else the best row that holds in flight
    guaranteed = cert.guaranteed_separation_m
    kept = "none" if guaranteed is None or guaranteed <= 0 else f(guaranteed, " m")
    if kept != "none" and cert.lossy is not None:
        # a flight draws its own loss realisation: the guarantee is the scenario statement
        kept += (
            f", {cert.lossy.statement}"
            if cert.lossy.all_certified
            else ", not for every realisation"
        )
    out.add_row("guaranteed separation (Remark 6)", kept)
    if cert.rho is not None and cert.rho_source:
        out.add_row("rho, and what it rests on",
                    f"{cert.rho:.4g} m, {cert.rho_statement or cert.rho_source}")  # fmt: skip
    out.add_row(
        "admissible error (21)",
        "no valid certificate" if best is None else f"{f(best.admissible_error)} ({best.source})",
    )
    out.add_row("coordination time", f(metrics.coordination_time_s, " s") if metrics.coordinated
                else "never coordinated")  # fmt: skip
    out.add_row("min separation in simulation", f(metrics.min_separation_m, " m"))
    out.add_row("arrival spread", f(metrics.arrival_spread_s, " s"))
    failed = [] if metrics.verdict is None else metrics.verdict.failed
    out.add_row("flight verdict", "[green]pass[/]" if not failed
                else "[red]FAILS[/]: " + ", ".join(failed))  # fmt: skip
    return out


def command_run(
    target: Path,
    out: Path | None,
    force: bool,
    rho: float | None,
    console: Console,
    tune: bool = False,
) -> None:
    """``fleetsync run``: plan, certify, simulate, figures and report.md in one folder.

    Each stage whose inputs did not change since the folder's last run is reused, so editing
    the network re-certifies and re-simulates but does not replan. With ``tune`` (or
    ``coordination.gains: auto``) the gains are searched first and the tuned mission is
    certified and flown (:mod:`fleetsync.mission.gaintuning`). Exit 3 when the plan, the
    certificate or the flight verdict fails, after every file is written.
    """
    from fleetsync.mission.coldstart import (
        compile_in_background,
    )  # light: starts before numba imports
    from fleetsync.mission.gaintuning import wants_tuning

    _check_rho(rho)
    m, run, stages = open_run(target, out, force, console)
    job = _mission_run(m, run, stages, rho=rho, certifies=True)
    tuning = wants_tuning(m, tune)
    every = ["plan", "certify", "simulate"]
    _refuse_stale_tuning(job, every, tuning)
    if tuning or not job.check("simulate").reusable:
        job.compiling = compile_in_background(_mission_file(target))
    with run.figures_in_background(start=_computes(job, every + ["tune"] * tuning)):
        tuned_note = []
        if tuning:
            job, tuned = _tuning_job(job, target, stages, console,
                                     plan_writer(run, m, simulates=True), rho=rho)  # fmt: skip
            m, tuned_note = job.m, [tuned.describe()]
        flight_files = SimulationWriter(run, m)
        planned, certified = job.plan_and_certify(
            plan_writer(run, m, simulates=True), lambda c: write_certificate(run, m, c)
        )
        from fleetsync.mission.report import mission_report
        from fleetsync.mission.simulate import check_simulation

        outcome = planned.value
        check_simulation(m, list(outcome.plan.trajectories))
        write_mission(run, m)
        lengths = [tr.length() for tr in outcome.plan.trajectories]  # the table's, the report's
        show_plan(console, run, planned, m, lengths)
        cert = show_certificate(console, run, certified)
        flown = job.simulate(outcome, flight_files.write)
        metrics = show_simulation(console, run, flown)
        report = mission_report(
            m,
            plan_doc=plan_document(m, outcome),
            lengths=lengths,
            certificate=cert,
            notes=tuned_note + certificate_notes(cert),
            metrics=metrics,
            timings=stages.timings,
        )
        run.write_text("report.md", report)
    timing = ", ".join(f"{k} {v:.2f} s" for k, v in stages.timings.items())
    console.print(summary_table(outcome, cert, metrics))
    console.print(f"stages: {timing}")
    console.print(f"wrote {run.path}/ (report.md, plan.json, certificate.json, sim.npz, "
                  "metrics.json, figures/)")  # fmt: skip
    reasons = []
    for check in (
        lambda: raise_if_flight_fails(metrics),
        lambda: raise_if_not_certified(cert),
    ):
        try:
            check()
        except NotCertified as exc:
            reasons.append(str(exc))
    if reasons:
        raise NotCertified("; and ".join(reasons))


# --------------------------------------------------------------------------- sweep
def command_sweep(
    mission_path: Path,
    runs: int,
    vary: list[str],
    out: Path | None,
    force: bool,
    scheduler: str | None,
    workers: int | None,
    console: Console,
    *,
    fixed_seeds: bool = False,
) -> None:
    """``fleetsync sweep``: N closed-loop runs on Dask; runs.csv, summary.json, figures."""
    import csv
    import io

    from fleetsync.mission import figures
    from fleetsync.mission.sweep import parse_variation, run_sweep

    m = load_mission(mission_path)
    variations = [parse_variation(v) for v in vary]
    folder = RunFolder(out or default_run_dir(m).with_name(default_run_dir(m).name + "-sweep"),
                       force=force)  # fmt: skip
    if (folder.path / "runs.csv").exists() and not force:
        raise BadInput(f"{folder.path}: already holds runs.csv; pass --force to overwrite")
    folder.path.joinpath("figures").mkdir(parents=True, exist_ok=True)
    where = scheduler or f"a local Dask cluster ({workers or 'one worker per core'})"
    console.print(f"{runs} runs of '{m.name}' on {where}")
    progress = Progress(
        TextColumn("[bold]runs[/]"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(), TimeRemainingColumn(), console=console, transient=True,
    )  # fmt: skip
    with progress:
        task = progress.add_task("runs", total=runs)
        result = run_sweep(
            m, variations, runs, scheduler=scheduler, workers=workers, fixed_seeds=fixed_seeds,
            progress=lambda done, total: progress.update(task, completed=done),
        )  # fmt: skip
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(result.rows[0]))
    writer.writeheader()
    writer.writerows(result.rows)
    folder.write_text("runs.csv", buffer.getvalue())
    folder.write_json("summary.json", result.summary)
    folder.write_figure("sweep_distributions", figures.sweep_figure(result.rows, m.clearance))
    s = result.summary
    console.print(
        f"kept E in {100 * s['fraction_kept_clearance']:.0f} % of runs, coordinated in "
        f"{100 * s['fraction_coordinated']:.0f} %; min separation median "
        f"{_metres(s['min_separation_m']['median'])}; flight verdict passed in "
        f"{100 * s['fraction_verdict_ok']:.0f} %"
    )
    if not variations:  # independent draws of one distribution: a scenario bound
        console.print(f"rho = {s['rho_m']:.4g} m {s['rho_statement']}")
    console.print(f"wrote {folder.path}/runs.csv, summary.json and figures/")
    if s["failed_runs"]:
        shown = ", ".join(s["failed_runs"][:10])
        more = f" and {len(s['failed_runs']) - 10} more" if len(s["failed_runs"]) > 10 else ""
        raise NotCertified(
            f"the flight verdict fails in {len(s['failed_runs'])} of {s['runs']} runs: "
            f"{shown}{more} (runs.csv has each check's worst value and time)"
        )


# --------------------------------------------------------------------------- paper
def command_paper(mission_path: Path, out: Path, force: bool, console: Console) -> None:
    """``fleetsync paper``: Section V (V-A, V-B, V-C, alpha ablation) with figures and a table."""
    from fleetsync.mission import figures
    from fleetsync.mission.paper import comparison_rows, reproduce_section_v
    from fleetsync.mission.report import markdown_table
    from fleetsync.planner import figures as plan_figures

    m = load_mission(mission_path)
    folder = RunFolder(out, force=force)
    if (folder.path / "paper.md").exists() and not force:
        raise BadInput(f"{folder.path}: already holds paper.md; pass --force to overwrite")
    folder.path.joinpath("figures").mkdir(parents=True, exist_ok=True)
    stages = Stages(console)
    bars: dict[str, float] = {}

    def progress(name: str) -> Callable[[float, float], None]:
        console.print(f"simulating {name}")
        bars[name] = time.perf_counter()
        return lambda done, total: None

    result = reproduce_section_v(m, stage=lambda name: stages.stage(name, f"{name}..."),
                                 progress=progress)  # fmt: skip
    runs = result.runs
    folder.write_figure(
        "fig3_paths",
        plan_figures.paths_figure(result.plan.plan, flown=runs["V-C"].log.x),
    )
    for fig, case in (("fig4_V-A", "V-A"), ("fig6_V-B", "V-B"), ("fig7_V-C", "V-C")):
        log = runs[case].log
        folder.write_figure(
            fig,
            figures.coordination_figure(
                log.t, log.gamma, log.gamma_dot, log.gamma_ddot, m.names, title=f"Section {case}"
            ),
        )
    folder.write_figure(
        "fig5_mu_hat",
        figures.qos_figure(
            runs["V-B"].log.t, result.mu_hat_v_b, m.network.qos_window_s, title="Fig. 5 (V-B)"
        ),
    )
    folder.write_figure(
        "fig8_x_tc",
        figures.x_tc_figure(
            {case: (runs[case].log.t, runs[case].log.x_tc_norm) for case in ("V-A", "V-B", "V-C")}
        ),
    )
    folder.write_figure("fig9_separation", figures.separation_figure(
        {"ideal": (runs["V-B"].log.t, runs["V-B"].log.x),
         "with alpha": (runs["V-C"].log.t, runs["V-C"].log.x),
         "without alpha": (runs["V-C no alpha"].log.t, runs["V-C no alpha"].log.x)},
        m.clearance))  # fmt: skip
    rows = comparison_rows(result)
    table = Table(title="Section V: the paper and fleetsync", title_justify="left")
    for col in ("quantity", "paper", "fleetsync", "note"):
        table.add_column(col)
    for row in rows:
        table.add_row(*row)
    console.print(table)
    metrics = {case: run.metrics for case, run in runs.items()}
    folder.write_json("paper_metrics.json", metrics)
    text = "\n".join([
        f"# Section V of Cichella et al. (2015), reproduced on '{m.name}'", "",
        markdown_table(["quantity", "paper", "fleetsync", "note"], rows), "",
        *[f"![{name}](figures/{name}.png)\n" for name in (
            "fig3_paths", "fig4_V-A", "fig5_mu_hat", "fig6_V-B", "fig7_V-C", "fig8_x_tc",
            "fig9_separation")],
    ])  # fmt: skip
    folder.write_text("paper.md", text)
    console.print(f"wrote {folder.path}/paper.md, paper_metrics.json and figures/")
