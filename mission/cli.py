"""The ``fleetsync`` command line: parses arguments and calls library functions, nothing else.

Exit codes: 0 ok, 2 bad input, 3 infeasible or not certified, 1 internal error. Heavy
libraries (casadi, cvxpy, viser) are imported inside the commands, so ``--help`` is instant.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from mission import __version__
from mission.errors import FleetsyncError

app = typer.Typer(
    name="fleetsync",
    help="Plan, certify, simulate and preview time-critical missions for fleets of multirotors.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console()
err_console = Console(stderr=True)

MissionArg = Annotated[Path, typer.Argument(help="Mission YAML file.", show_default=False)]


def _version(value: bool) -> None:
    if value:
        console.print(f"fleetsync {__version__}")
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
    """Load and check a mission file and print a short summary."""
    from mission.loader import load_mission
    from mission.summary import mission_summary

    m = load_mission(mission)
    console.print(mission_summary(m))


def main() -> None:
    """Console entry point: run the app, turning user-facing errors into exit codes."""
    try:
        app(standalone_mode=False)
    except FleetsyncError as exc:
        err_console.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        sys.exit(exc.exit_code)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        err_console.print("[bold red]aborted[/]")
        sys.exit(130)
    except KeyboardInterrupt:
        err_console.print("[bold red]interrupted[/]")
        sys.exit(130)
    except Exception as exc:
        # Usage errors of the click layer (vendored by recent typer) carry their own exit code.
        if callable(getattr(exc, "show", None)) and isinstance(
            getattr(exc, "exit_code", None), int
        ):
            exc.show()
            sys.exit(exc.exit_code)
        if os.environ.get("FLEETSYNC_DEBUG"):
            raise
        err_console.print(
            f"[bold red]internal error:[/] {type(exc).__name__}: {exc}\n"
            "This is a bug in fleetsync; rerun with FLEETSYNC_DEBUG=1 for the traceback.",
            highlight=False,
        )
        sys.exit(1)


if __name__ == "__main__":
    main()
