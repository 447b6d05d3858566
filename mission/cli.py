"""The ``fleetsync`` command line: parses arguments and calls library functions, nothing else.

Exit codes: 0 ok, 2 bad input, 3 infeasible or not certified, 1 internal error. Heavy
libraries (casadi, clarabel, viser) are imported inside the commands, so ``--help`` is instant.
"""

from __future__ import annotations

import gc
import os
import sys
from pathlib import Path
from typing import Annotated, NoReturn

import typer
from rich.console import Console

from fleetsync.mission.errors import FleetsyncError

app = typer.Typer(
    name="fleetsync",
    help="Plan, certify, simulate and preview time-critical missions for fleets of multirotors.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _console(stderr: bool = False) -> Console:
    """A console for this invocation: its width is the terminal's (``COLUMNS``) now.

    Not one made at import: that would keep the width of whatever terminal imported the
    module first for every later call of :func:`main` in the same process.
    """
    return Console(stderr=stderr)


MissionArg = Annotated[Path, typer.Argument(help="Mission YAML file.", show_default=False)]
TargetArg = Annotated[
    Path,
    typer.Argument(
        help="Mission YAML file, or a run folder (its mission.yaml; results go back into it).",
        show_default=False,
    ),
]
PlanOpt = Annotated[
    Path | None,
    typer.Option(
        "--plan",
        help="Use this plan.json instead of planning (certified on its polynomials first).",
        show_default=False,
    ),
]


def _version(value: bool) -> None:
    if value:
        from fleetsync.mission import __version__

        _console().print(f"fleetsync {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Show the version."),
    ] = False,
) -> None:
    """fleetsync: cooperative path following of multirotor fleets (Cichella et al. 2015)."""


@app.command()
def validate(mission: MissionArg) -> None:
    """Load and check a mission file and print a short summary.

    Exit 2 names every problem in the file; exit 3 a valid file that cannot be planned (an end
    point in an obstacle, a distance too long for the time at v_d,max, ...), with what to change.
    """
    from fleetsync.mission.errors import NotCertified
    from fleetsync.mission.loader import load_mission
    from fleetsync.mission.pipeline import pre_check_mission
    from fleetsync.mission.summary import mission_summary

    m = load_mission(mission)
    try:
        pre_check_mission(m)
    except NotCertified:
        _console().print(mission_summary(m, plannable=False))
        raise
    _console().print(mission_summary(m))


OutOpt = Annotated[
    Path | None,
    typer.Option(
        "--out", "-o", help="Run folder (default runs/<mission name>).", show_default=False
    ),
]
ForceOpt = Annotated[
    bool,
    typer.Option(
        "--force",
        help="Replace results made from other inputs (results whose inputs did not change are "
        "reused without it).",
    ),
]


@app.command()
def plan(mission: TargetArg, out: OutOpt = None, force: ForceOpt = False) -> None:
    """Plan certified trajectories (Problem 1) and write plan.json and figures."""
    from fleetsync.mission.commands import command_plan

    command_plan(mission, out, force, _console())


@app.command()
def simulate(
    mission: TargetArg, out: OutOpt = None, force: ForceOpt = False, plan: PlanOpt = None
) -> None:
    """Plan (or reuse the plan), then fly the closed loop: law (20), network, follower."""
    from fleetsync.mission.commands import command_simulate

    command_simulate(mission, out, force, _console(), plan_file=plan)


RhoOpt = Annotated[
    float | None,
    typer.Option(
        "--rho",
        help="Bound rho on the fleet's path-following (position) error (14), m, for (21) and "
        "the separation guarantee (default: following.tracking_bound_m, 0 for ideal "
        "following, else measured in simulation).",
        show_default=False,
    ),
]


@app.command()
def certify(
    mission: TargetArg,
    out: OutOpt = None,
    force: ForceOpt = False,
    plan: PlanOpt = None,
    rho: RhoOpt = None,
    tune: Annotated[
        bool,
        typer.Option(
            "--tune",
            help="Also search a, b, delta for the largest guaranteed separation (with rho) or "
            "admissible error (21); writes tuned.yaml.",
        ),
    ] = False,
    apply: Annotated[
        bool,
        typer.Option("--apply", help="With --tune: also write mission_tuned.yaml (validated)."),
    ] = False,
) -> None:
    """Certify coordination: QoS (mu, T), kappa1, kappa2, lambda (paper, SDP), (21), separation."""
    from fleetsync.mission.commands import command_certify

    command_certify(mission, out, force, rho, tune, _console(), plan_file=plan, apply=apply)


@app.command()
def run(
    mission: TargetArg,
    out: OutOpt = None,
    force: ForceOpt = False,
    rho: RhoOpt = None,
    tune: Annotated[
        bool,
        typer.Option(
            "--tune",
            help="First search a, b, delta (as certify --tune), then certify and fly the "
            "tuned gains; writes tuned.yaml and mission_tuned.yaml (the mission with them). "
            "The same as coordination.gains: auto.",
        ),
    ] = False,
) -> None:
    """Plan, certify and simulate a mission; write figures and report.md into one run folder."""
    from fleetsync.mission.commands import command_run

    command_run(mission, out, force, rho, _console(), tune=tune)


@app.command()
def view(
    target: Annotated[
        Path, typer.Argument(help="A run folder, or a mission YAML (planned and simulated first).")
    ],
    port: Annotated[
        int, typer.Option(help="Port of the viewer (0: any free port; a taken one is an error).")
    ] = 8080,
    host: Annotated[str, typer.Option(help="Address to listen on.")] = "127.0.0.1",
    export: Annotated[
        Path | None,
        typer.Option("--export", help="Write one self-contained HTML file instead of serving."),
    ] = None,
    fps: Annotated[
        float | None,
        typer.Option(
            help="Frames per second of mission time in the exported file (default 20, lower "
            "for a mission too long for 3000 frames).",
            show_default=False,
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            help="For a mission file: the run folder to write (default: a temporary one).",
            show_default=False,
        ),
    ] = None,
    force: ForceOpt = False,
    plan_only: Annotated[
        bool,
        typer.Option("--plan-only", help="For a mission file: plan only, do not simulate."),
    ] = False,
) -> None:
    """Show a mission in 3D in the browser (Viser), or export it as one HTML file."""
    from fleetsync.mission.commands import command_view

    command_view(
        target, host, port, export, fps, _console(), out=out, force=force, plan_only=plan_only
    )


@app.command()
def export(
    run_dir: Annotated[Path, typer.Argument(help="A run folder with plan.json.")],
    format: Annotated[
        str, typer.Option("--format", help="crazyswarm (uav_trajectories polynomials) or csv.")
    ] = "crazyswarm",
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Folder (default RUN/export).")
    ] = None,
    rate: Annotated[float, typer.Option(help="Sample rate of --format csv, Hz.")] = 100.0,
    force: ForceOpt = False,
) -> None:
    """Export the plan for a flight stack: one file per vehicle."""
    from fleetsync.mission.commands import command_export
    from fleetsync.mission.errors import BadInput

    if format not in ("crazyswarm", "csv"):
        raise BadInput(f"--format must be crazyswarm or csv, got {format!r}")
    command_export(run_dir, format, out, rate, force, _console())


@app.command()
def sweep(
    mission: MissionArg,
    runs: Annotated[int, typer.Option("--runs", "-n", help="Number of closed-loop runs.")] = 16,
    vary: Annotated[
        list[str] | None,
        typer.Option(
            "--vary",
            help="KEY (a seed: +1 per run), KEY=A:B (evenly spaced) or KEY=V1,V2; "
            "initial_gamma_spread=A:B draws gamma_i(0). Repeatable.",
        ),
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Folder (default runs/<name>-sweep).")
    ] = None,
    force: ForceOpt = False,
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", help="An existing Dask scheduler, tcp://HOST:PORT."),
    ] = None,
    workers: Annotated[
        int | None, typer.Option("--workers", help="Local worker processes (default: cores).")
    ] = None,
    fixed_seeds: Annotated[
        bool,
        typer.Option(
            "--fixed-seeds",
            help="Keep the mission's disturbance and loss seeds in every run "
            "(default: each run draws its own from the master seed).",
        ),
    ] = False,
) -> None:
    """Monte Carlo campaign on Dask: per-run metrics (runs.csv) and summary figures."""
    from fleetsync.mission.commands import command_sweep

    command_sweep(
        mission,
        runs,
        vary or [],
        out,
        force,
        scheduler,
        workers,
        _console(),
        fixed_seeds=fixed_seeds,
    )


@app.command()
def paper(
    mission: Annotated[
        Path | None,
        typer.Argument(
            help="The swap8 mission (default: the copy of examples/swap8.yaml installed with "
            "fleetsync).",
            show_default=False,
        ),
    ] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("runs/paper"),
    force: ForceOpt = False,
) -> None:
    """Reproduce the paper's Section V (V-A, V-B, V-C and the alpha ablation) with figures."""
    from fleetsync.mission.commands import command_paper
    from fleetsync.mission.paper import SWAP8_MISSION

    command_paper(mission or SWAP8_MISSION, out, force, _console())


def main() -> None:
    """Console entry point: run the app, turning user-facing errors into exit codes.

    Garbage collection is tuned for a short-lived process that builds large object graphs
    (numba's compiler, cvxpy's problems): young collections every 10,000 allocations instead
    of 700 (a warm ``run`` spent about 10 % of its time in 600 collections, most of them full
    ones over every imported module), and the heap is frozen before the interpreter exits,
    whose final collections over it took 0.5-1 s: what is left in reference cycles then goes
    back to the operating system with the process; exit handlers still run.

    OpenBLAS runs one thread unless ``OPENBLAS_NUM_THREADS`` says otherwise; set here, before
    any stage loads numpy or CasADi (whose IPOPT links a bundled OpenBLAS through MUMPS, out
    of threadpoolctl's reach). On the 2-core development machine a second BLAS thread in the
    planner only spun: circle-antipodal64 planned in 5.27 s wall / 9.54 s CPU with two,
    4.75 s / 4.75 s with one, clutter12 in 19.1 s / 36.2 s against 18.8 s / 18.8 s. That CPU
    is taken from the background compilation and the figure process. With a fixed count the
    plan also no longer depends on the machine's cores (circle-antipodal128 took a different
    path with two threads), and it is the plan ``bench/plan.py`` measures.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    gc.set_threshold(10_000, 10, 10)
    from fleetsync.mission.interrupt import install

    install()  # Ctrl-C during a kernel's compilation stops the command (mission.interrupt)
    try:
        _main()
    finally:
        gc.freeze()


def _exit_interrupted() -> NoReturn:
    from fleetsync.mission.interrupt import stop_listening

    stop_listening()
    _console(stderr=True).print("[bold red]interrupted[/]")
    sys.exit(130)


def _main() -> None:
    from rich.markup import escape

    from fleetsync.mission.interrupt import caused_by_interrupt

    try:
        # typer 0.2x turns a KeyboardInterrupt into Exit(130) and, not standalone, returns
        # that code instead of raising: an interrupted run exited 0 without a word
        code = app(standalone_mode=False)
        if isinstance(code, int) and code != 0:
            raise typer.Exit(code)
    except FleetsyncError as exc:
        # the message is plain text (field paths, names, YAML): never rich markup
        _console(stderr=True).print(
            f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True
        )
        sys.exit(exc.exit_code)
    except typer.Exit as exc:
        if exc.exit_code == 130:
            _exit_interrupted()
        sys.exit(exc.exit_code)
    except typer.Abort:
        _console(stderr=True).print("[bold red]aborted[/]")
        sys.exit(130)
    except KeyboardInterrupt:
        _exit_interrupted()
    except Exception as exc:
        if caused_by_interrupt(exc):
            # Ctrl-C inside a C extension's initialisation arrives as that module's error
            _exit_interrupted()
        # Usage errors of the click layer (vendored by recent typer) carry their own exit code.
        show, code = getattr(exc, "show", None), getattr(exc, "exit_code", None)
        if callable(show) and isinstance(code, int):
            show()
            sys.exit(code)
        if os.environ.get("FLEETSYNC_DEBUG"):
            raise
        _console(stderr=True).print(
            f"[bold red]internal error:[/] {type(exc).__name__}: {escape(str(exc))}\n"
            "This is a bug in fleetsync; rerun with FLEETSYNC_DEBUG=1 for the traceback.",
            highlight=False,
        )
        sys.exit(1)


if __name__ == "__main__":
    main()
