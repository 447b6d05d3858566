"""What each ``fleetsync`` command does: run the pipeline's stages, print tables, write the run
folder. The CLI module only parses arguments and calls these functions.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from mission.errors import BadInput, NotCertified
from mission.loader import load_mission
from mission.runfolder import RunFolder
from mission.spec import Mission
from mission.summary import format_value

__all__ = ["Stages", "default_run_dir"]


def default_run_dir(m: Mission) -> Path:
    """``runs/<mission name>`` under the current folder."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in m.name)
    return Path("runs") / safe


class Stages:
    """A console that times and shows the stages of a command."""

    def __init__(self, console: Console) -> None:
        self.console = console
        self.timings: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str, status: str) -> Iterator[Callable[[str], None]]:
        """A spinner with ``status``; yields ``note(text)``, which shows the latest step."""
        from rich.markup import escape

        start = time.perf_counter()
        with self.console.status(f"[bold]{status}[/]", spinner="dots") as spinner:

            def note(text: str) -> None:
                spinner.update(f"[bold]{status}[/] - {escape(text)}")

            yield note
        self.timings[name] = time.perf_counter() - start
        self.console.print(f"[green]done[/] {name} in {self.timings[name]:.2f} s")

    @contextmanager
    def bar(self, name: str, description: str) -> Iterator[Callable[[float, float], None]]:
        """A progress bar; yields ``update(done, total)``."""
        start = time.perf_counter()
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
        self.timings[name] = time.perf_counter() - start
        self.console.print(f"[green]done[/] {name} in {self.timings[name]:.2f} s")


def _start(
    mission_path: Path, out: Path | None, force: bool, console: Console
) -> tuple[Mission, RunFolder, Stages]:
    """Load the mission and prepare its run folder (refusing to overwrite without force)."""
    m = load_mission(mission_path)
    run = RunFolder(out or default_run_dir(m), force=force)
    run.prepare()
    return m, run, Stages(console)


def write_mission(run: RunFolder, m: Mission) -> None:
    """The input as resolved (defaults filled in), so a run folder is self-describing."""
    doc = m.model_dump(mode="json", exclude={"vehicle_defaults"})
    run.write_text("mission.yaml", yaml.safe_dump(doc, sort_keys=False))


# --------------------------------------------------------------------------- plan
def plan_table(outcome: Any) -> Table:
    """Per vehicle: length, t*, certified speed range, max acceleration, closest neighbour."""
    cert = outcome.certificate
    d = cert.to_dict()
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
    for tr, v in zip(outcome.plan.trajectories, d["vehicles"], strict=True):
        sep = v["closest_separation_lower_m"]
        table.add_row(
            v["name"],
            f"{tr.length():.2f}",
            f"{tr.duration:.3f}",
            f"{v['speed_min_lower_mps']:.2f} - {v['speed_max_upper_mps']:.2f}",
            f"{v['accel_max_upper_mps2']:.2f}",
            str(v["closest_neighbour"] or "-"),
            "-" if sep is None else f">= {sep:.3f}",
        )
    return table


def plan_summary_lines(outcome: Any) -> list[str]:
    d = outcome.certificate.to_dict()
    lines = []
    if d["min_separation_lower_m"] is not None:
        a, b = d["min_separation_pair"]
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
    verdict = "[bold green]feasible[/]" if d["feasible"] else "[bold red]NOT feasible[/]"
    lines.append(f"plan is {verdict} (every certified bound against its limit)")
    for v in d["violations"]:
        lines.append(f"  [red]violation:[/] {v}")
    return lines


def plan_document(m: Mission, outcome: Any) -> dict[str, Any]:
    """plan.json (DESIGN.md): the curves and their certificate."""
    doc = outcome.plan.to_dict()
    doc["mission"] = m.name
    doc["given_paths"] = outcome.given
    doc["certified"] = outcome.certificate.to_dict()
    return doc


def write_plan(run: RunFolder, m: Mission, outcome: Any) -> None:
    from planner import figures as plan_figures

    run.write_json("plan.json", plan_document(m, outcome))
    plan = outcome.plan
    run.write_figure("plan_paths", plan_figures.paths_figure(plan))
    run.write_figure(
        "plan_speed_accel",
        plan_figures.speed_accel_figure(
            plan,
            v_min=[v.planning_limits.v_min for v in m.vehicles],
            v_max=[v.planning_limits.v_max for v in m.vehicles],
            a_max=[v.planning_limits.a_max for v in m.vehicles],
        ),
    )
    run.write_figure("plan_separation", plan_figures.separation_figure(plan, m.clearance))


def command_plan(mission_path: Path, out: Path | None, force: bool, console: Console) -> None:
    """``fleetsync plan``: plan, certify, write plan.json and figures; exit 3 if infeasible."""
    from mission.pipeline import plan_mission

    m, run, stages = _start(mission_path, out, force, console)
    with stages.stage("plan", "planning and certifying trajectories (CasADi/IPOPT)") as note:
        outcome = plan_mission(m, progress=note)
    console.print(plan_table(outcome))
    for line in plan_summary_lines(outcome):
        console.print(line)
    write_mission(run, m)
    if not outcome.certificate.feasible:
        raise NotCertified(
            "the given paths fail their certificate: " + "; ".join(outcome.certificate.violations)
        )
    write_plan(run, m, outcome)
    console.print(f"wrote {run.path}/plan.json and figures/")


# --------------------------------------------------------------------------- simulate
def sim_figures(run: RunFolder, m: Mission, log: Any) -> None:
    from coordination.qos import mu_hat
    from mission import figures

    run.write_figure(
        "sim_coordination",
        figures.coordination_figure(log.t, log.gamma, log.gamma_dot, log.gamma_ddot, m.names),
    )
    run.write_figure(
        "sim_qos",
        figures.qos_figure(
            log.t, mu_hat(log.t, log.adjacency, m.network.qos_window_s), m.network.qos_window_s
        ),
    )
    run.write_figure("sim_x_tc", figures.x_tc_figure({m.following.type: (log.t, log.x_tc_norm)}))
    run.write_figure(
        "sim_separation", figures.separation_figure({"flown": (log.t, log.x)}, m.clearance)
    )


def metrics_table(metrics: dict[str, Any]) -> Table:
    table = Table(title="simulation", title_justify="left", show_header=False)
    table.add_column("metric")
    table.add_column("value", justify="right")

    def fmt(value: Any, unit: str = "") -> str:
        return format_value(value, unit, none="never")

    pair = metrics.get("min_separation_pair") or ["-", "-"]
    rows = [
        ("coordinated", fmt(metrics["coordinated"])),
        ("coordination time", fmt(metrics["coordination_time_s"], " s")),
        ("arrival spread", fmt(metrics["arrival_spread_s"], " s")),
        ("final ||x_TC||", fmt(metrics["final_x_tc_norm"])),
        (
            "min separation",
            f"{fmt(metrics['min_separation_m'], ' m')} ({pair[0]}-{pair[1]} at "
            f"{fmt(metrics['min_separation_time_s'], ' s')}), E = {metrics['clearance_m']:g} m",
        ),
        ("kept E", fmt(metrics["separation_ok"])),
        ("gamma_dot range", f"{metrics['gamma_dot_min']:.3f} .. {metrics['gamma_dot_max']:.3f}"),
        (
            "within v_max / a_max",
            f"{fmt(metrics['speed_limit_ok'])} / {fmt(metrics['accel_limit_ok'])}",
        ),
    ]
    for k, v in rows:
        table.add_row(k, v)
    return table


def run_simulation(m: Mission, trajectories: list[Any], stages: Stages) -> Any:
    from mission.simulate import simulate_mission

    with stages.bar("simulate", "simulating") as update:
        return simulate_mission(m, trajectories, progress=update)


def write_simulation(run: RunFolder, m: Mission, outcome: Any) -> None:
    from mission.simulate import sim_arrays

    run.write_npz("sim.npz", **sim_arrays(m, outcome.log))
    run.write_json("metrics.json", outcome.metrics)
    sim_figures(run, m, outcome.log)


def command_simulate(mission_path: Path, out: Path | None, force: bool, console: Console) -> None:
    """``fleetsync simulate``: plan (or take the given paths), simulate, write the results."""
    from mission.pipeline import plan_mission
    from mission.simulate import check_simulation

    m, run, stages = _start(mission_path, out, force, console)
    with stages.stage("plan", "planning trajectories") as note:
        outcome = plan_mission(m, progress=note)
    check_simulation(m, list(outcome.plan.trajectories))
    write_mission(run, m)
    write_plan(run, m, outcome)
    sim = run_simulation(m, list(outcome.plan.trajectories), stages)
    console.print(metrics_table(sim.metrics))
    write_simulation(run, m, sim)
    console.print(f"wrote {run.path}/sim.npz, metrics.json and figures/")


def check_array(name: str, value: np.ndarray) -> None:
    if not np.all(np.isfinite(value)):
        raise BadInput(f"{name}: contains NaN or infinite values")


# --------------------------------------------------------------------------- view, export
def _view_source(target: Path, console: Console) -> Any:
    """A run folder as it is, or a mission file planned (and simulated) in memory."""
    from web.rundata import load_run, run_from_mission, sim_from_arrays

    if target.is_dir():
        return load_run(target)
    if not target.exists():
        raise BadInput(f"{target}: no such run folder or mission file")
    from mission.pipeline import plan_mission
    from mission.simulate import sim_arrays

    m = load_mission(target)
    stages = Stages(console)
    with stages.stage("plan", "planning trajectories") as note:
        outcome = plan_mission(m, progress=note)
    trajectories = list(outcome.plan.trajectories)
    sim = run_simulation(m, trajectories, stages)
    return run_from_mission(
        m,
        m.names,
        trajectories,
        sim=sim_from_arrays(sim_arrays(m, sim.log), len(m.names), source=str(target)),
        source=str(target),
        metrics=sim.metrics,
    )


def command_view(
    target: Path, host: str, port: int, export: Path | None, fps: float, console: Console
) -> None:
    """``fleetsync view``: serve the 3D viewer, or write a self-contained HTML file."""
    run = _view_source(target, console)
    if export is not None:
        from web.export import export_html

        try:
            path = export_html(run, export, fps=fps)
        except ValueError as exc:
            raise BadInput(f"--export: {exc}") from None
        console.print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB); open it in a browser")
        return
    from web.viewer import serve

    serve(run, host=host, port=port)


def command_export(
    run_dir: Path, fmt: str, out: Path | None, rate_hz: float, force: bool, console: Console
) -> None:
    """``fleetsync export``: per-vehicle files for flight stacks, from a run folder's plan."""
    from planner.export import sampled_csv, to_uav_trajectories, uav_trajectories_csv
    from web.rundata import load_run

    run = load_run(run_dir)
    folder = RunFolder(out or Path(run_dir) / "export", force=True)
    target = folder.path
    files = [target / f"{name}.csv" for name in run.names]
    clash = [f.name for f in files if f.exists()]
    if clash and not force:
        raise BadInput(f"{target}: already holds {', '.join(clash)}; pass --force to overwrite")
    table = Table(title=f"export ({fmt})", title_justify="left")
    for col in ("vehicle", "pieces", "max deviation [m]", "file"):
        table.add_column(col)
    for name, tr, f in zip(run.names, run.trajectories, files, strict=True):
        if fmt == "crazyswarm":
            poly = to_uav_trajectories(tr)
            text = uav_trajectories_csv(poly)
            dev = "0 (exact)" if poly.exact else f"{poly.max_deviation_m:.2e} (certified)"
            pieces = str(poly.n_pieces)
        else:
            if not rate_hz > 0:
                raise BadInput(f"--rate must be > 0 Hz, got {rate_hz}")
            text = sampled_csv(tr, rate_hz)
            dev, pieces = "-", "-"
        folder.write_text(f.name, text)
        table.add_row(name, pieces, dev, str(f))
    console.print(table)


# --------------------------------------------------------------------------- certify
def certificate_table(table: list[dict[str, Any]]) -> Table:
    """Paper vs SDP(28) vs SDP(full): rate, kappas, (21) in the user's terms, separation
    (:func:`mission.certify.display_row`)."""
    from mission.certify import TABLE_COLUMNS, display_row

    out = Table(title="coordination certificates", title_justify="left")
    for col in TABLE_COLUMNS:
        out.add_column(col, justify="left" if col == "source" else "right")
    for r in table:
        out.add_row(*display_row(r))
    return out


def certificate_notes(doc: dict[str, Any]) -> list[str]:
    """What the table means for this mission, and what to change when it is not certified."""
    notes = [
        f"QoS along the plan: mu = {doc['qos_mu']:.4g} for T = {doc['qos_window_s']:g} s "
        f"(worst window at t = {doc['qos_mu_t_s']:.3g} s); ||x_TC(0)|| = {doc['x_tc0_norm']:.4g}"
        + ("" if doc["rho"] is None else f", rho = {doc['rho']:.4g} m ({doc['rho_source']})"),
        f"initial coordination error of this mission: gamma_i(0) - o_i within "
        f"+-{doc['gamma_offset_s']:.3g} s of a common value "
        f"({doc['gamma_offset_position_m']:.3g} m along the path at v_d,max)",
        f"covers: {doc['covers']}",
    ]
    if doc.get("qos_final_network_held_s"):
        notes.append(
            f"the plan (t* = {doc['schedule_horizon_s']:.3g} s) is shorter than the QoS window "
            f"T = {doc['qos_window_s']:g} s (network.qos_window_s): mu_hat holds the final network "
            f"for {doc['qos_final_network_held_s']:.3g} s more, as the certificates do after t*"
        )
    for r in doc["table"]:
        if not r["valid"]:
            notes.append(f"{r['source']}: {r['reason']}")
            if r.get("valid_if"):
                note = f"; {r['valid_if_note']}" if r.get("valid_if_note") else ""
                notes.append(f"{r['source']}: valid if " + ", or ".join(r["valid_if"]) + note)
            continue
        notes.extend(f"{r['source']}: {line}" for line in r.get("restore", []))
        sep = r["guaranteed_separation_m"]
        if sep is not None and sep <= 0:
            notes.append(
                f"{r['source']}: guaranteed separation: none (bound {sep:.4g} m = planned "
                f"{doc['planned_separation_m']:.4g} m - {r['timing_loss_m']:.4g} m lost to "
                f"timing (sqrt2 v_d,max sup||xi||) - {r['following_loss_m']:.4g} m to following"
                f" (sqrt2 rho)); a positive one needs a planned separation above "
                f"{r['required_clearance_m']:.4g} m"
            )
    if "flown_links_planned" in doc:
        notes.append(
            f"flown range network (position error <= {doc['flown_position_error_m']:.3g} m per "
            f"vehicle from the certified errors): of {doc['flown_links_planned']} planned link-"
            f"samples {doc['flown_links_guaranteed']} are guaranteed, "
            f"{doc['flown_links_possible']} may differ; the guaranteed links alone have "
            f"mu = {doc['flown_guaranteed_qos_mu']:.4g}. covers: this schedule only (the flown "
            "links are classified, not certified)"
        )
    if doc["rho"] is None:
        notes.append(
            "no guaranteed separation: give --rho or declare following.tracking_bound_m, the "
            "path-following error bound (14)"
        )
    if "tuned_a" in doc:
        notes.append(
            f"tuned gains: a = {doc['tuned_a']:.4g}, b = {doc['tuned_b']:.4g}, "
            f"delta = {doc['tuned_delta_m_per_s']:.4g} ({doc['tuned_objective']} = {doc['tuned_value']:.4g}, certificate valid: {doc['tuned_full_valid']})"
        )
    notes.append(
        "mission certified (Theorem 1, Remark 6): "
        + ("yes" if doc["certified"] else "no - " + "; ".join(doc["not_certified_because"]))
    )
    return notes


def _check_rho(rho: float | None) -> None:
    if rho is not None and not (np.isfinite(rho) and rho >= 0):
        raise BadInput(f"--rho must be a finite number >= 0, got {rho}")


def run_certify(m: Mission, outcome: Any, stages: Stages, *, rho: float | None, tune: bool) -> Any:
    from mission.certify import certify_mission

    planned = outcome.certificate.to_dict()["min_separation_lower_m"]
    with stages.stage("certify", "certifying coordination (Clarabel)") as note:
        return certify_mission(
            m, list(outcome.plan.trajectories), planned_separation_m=planned, rho=rho,
            tune=tune, progress=note,
        )  # fmt: skip


def write_certificate(run: RunFolder, m: Mission, cert: Any) -> None:
    from mission import figures

    run.write_json("certificate.json", cert.document)
    run.write_figure(
        "certify_qos",
        figures.qos_figure(cert.times, cert.mu_hat, m.network.qos_window_s,
                           title="QoS along the plan (gamma = t)"),
    )  # fmt: skip


def command_certify(
    mission_path: Path,
    out: Path | None,
    force: bool,
    rho: float | None,
    tune: bool,
    console: Console,
    apply: bool = False,
) -> None:
    """``fleetsync certify``: QoS, the three certificates, (21), separation; certificate.json.

    With ``tune``: tuned.yaml (the gains as a coordination section); with ``apply`` also
    mission_tuned.yaml, the mission with those gains (validated).
    """
    from mission.pipeline import plan_mission

    _check_rho(rho)
    if apply and not tune:
        raise BadInput("--apply needs --tune (it applies the tuned gains)")
    m, run, stages = _start(mission_path, out, force, console)
    with stages.stage("plan", "planning trajectories") as note:
        outcome = plan_mission(m, progress=note)
    cert = run_certify(m, outcome, stages, rho=rho, tune=tune)
    console.print(certificate_table(cert.table))
    for line in certificate_notes(cert.document):
        console.print(f"- {line}", highlight=False)
    write_mission(run, m)
    write_plan(run, m, outcome)
    write_certificate(run, m, cert)
    console.print(f"wrote {run.path}/certificate.json")
    if tune:
        from mission.certify import tuned_fragment, tuned_mission_text

        run.write_text("tuned.yaml", tuned_fragment(cert.document))
        console.print(f"wrote {run.path}/tuned.yaml")
        if apply:
            text = tuned_mission_text(mission_path.read_text(), mission_path.name, cert.document)
            console.print(f"wrote {run.write_text('mission_tuned.yaml', text)}")
    if not cert.document["certified"]:
        # exit 3 (mission/certify.py): the files are written, the mission is not promised
        raise NotCertified(
            "the mission is not certified: " + "; ".join(cert.document["not_certified_because"])
        )


# --------------------------------------------------------------------------- run
def summary_table(outcome: Any, cert: Any, sim: Any) -> Table:
    plan = outcome.certificate.to_dict()
    best = max((r for r in cert.table if r["valid"]), key=lambda r: r["admissible_error"] or 0,
               default=None)  # fmt: skip
    metrics = sim.metrics
    out = Table(title="mission summary", title_justify="left", show_header=False)
    out.add_column("item")
    out.add_column("value", justify="right")

    f = format_value

    out.add_row("plan feasible", f(plan["feasible"]))
    out.add_row("certified separation", f(plan["min_separation_lower_m"], " m"))
    out.add_row(
        "admissible error (21)",
        "no valid certificate"
        if best is None
        else f"{f(best['admissible_error'])} ({best['source']})",
    )
    out.add_row("coordination time", f(metrics["coordination_time_s"], " s") if metrics["coordinated"]
                else "never coordinated")  # fmt: skip
    out.add_row("min separation in simulation", f(metrics["min_separation_m"], " m"))
    out.add_row("arrival spread", f(metrics["arrival_spread_s"], " s"))
    return out


def command_run(
    mission_path: Path,
    out: Path | None,
    force: bool,
    rho: float | None,
    console: Console,
) -> None:
    """``fleetsync run``: plan, certify, simulate, figures and report.md in one folder."""
    from mission.pipeline import plan_mission
    from mission.report import mission_report
    from mission.simulate import check_simulation

    _check_rho(rho)
    m, run, stages = _start(mission_path, out, force, console)
    with stages.stage("plan", "planning and certifying trajectories (CasADi/IPOPT)") as note:
        outcome = plan_mission(m, progress=note)
    check_simulation(m, list(outcome.plan.trajectories))
    console.print(plan_table(outcome))
    for line in plan_summary_lines(outcome):
        console.print(line)
    write_mission(run, m)
    write_plan(run, m, outcome)
    cert = run_certify(m, outcome, stages, rho=rho, tune=False)
    console.print(certificate_table(cert.table))
    for note in certificate_notes(cert.document):
        console.print(f"- {note}", highlight=False)
    write_certificate(run, m, cert)
    sim = run_simulation(m, list(outcome.plan.trajectories), stages)
    console.print(metrics_table(sim.metrics))
    write_simulation(run, m, sim)
    report = mission_report(
        m,
        plan_doc=plan_document(m, outcome),
        lengths=[tr.length() for tr in outcome.plan.trajectories],
        certificate=cert.document | {"notes": certificate_notes(cert.document)},
        metrics=sim.metrics,
        timings=stages.timings,
    )
    run.write_text("report.md", report)
    timing = ", ".join(f"{k} {v:.2f} s" for k, v in stages.timings.items())
    console.print(summary_table(outcome, cert, sim))
    console.print(f"stages: {timing}")
    console.print(f"wrote {run.path}/ (report.md, plan.json, certificate.json, sim.npz, "
                  "metrics.json, figures/)")  # fmt: skip
    if not outcome.certificate.feasible:
        raise NotCertified("the plan fails its certificate: "
                           + "; ".join(outcome.certificate.violations))  # fmt: skip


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
) -> None:
    """``fleetsync sweep``: N closed-loop runs on Dask; runs.csv, summary.json, figures."""
    import csv
    import io

    from mission import figures
    from mission.sweep import parse_variation, run_sweep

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
            m, variations, runs, scheduler=scheduler, workers=workers,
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
        f"{s['min_separation_m']['median']} m"
    )
    console.print(f"wrote {folder.path}/runs.csv, summary.json and figures/")


# --------------------------------------------------------------------------- paper
def command_paper(mission_path: Path, out: Path, force: bool, console: Console) -> None:
    """``fleetsync paper``: Section V (V-A, V-B, V-C, alpha ablation) with figures and a table."""
    from mission import figures
    from mission.paper import comparison_rows, reproduce_section_v
    from mission.report import markdown_table
    from planner import figures as plan_figures

    m = load_mission(mission_path)
    folder = RunFolder(out, force=force)
    if (folder.path / "paper.md").exists() and not force:
        raise BadInput(f"{folder.path}: already holds paper.md; pass --force to overwrite")
    folder.path.joinpath("figures").mkdir(parents=True, exist_ok=True)
    stages = Stages(console)
    bars: dict[str, Any] = {}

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
