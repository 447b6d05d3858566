"""The viewer's own error type: a run folder that cannot be shown, naming the file."""

from __future__ import annotations

from pathlib import Path

__all__ = ["PortInUseError", "RunDataError"]


class RunDataError(Exception):
    """A file of a run folder is missing, unreadable or not what its format says.

    The message names the file and what is wrong, so that a command line can print it as
    the one line a user needs (``fleetsync view`` maps it to its bad-input exit code 2).

    Parameters
    ----------
    path : str or Path
        The file (or folder) at fault.
    message : str
        What is wrong with it.
    """

    def __init__(self, path: str | Path, message: str) -> None:
        super().__init__(f"{path}: {message}")
        self.path = Path(path)
        self.message = message


class PortInUseError(OSError):
    """The port the viewer was asked to listen on is taken (another viewer, another server).

    Port 0 asks for any free port and never raises this. ``fleetsync view`` maps it to its
    bad-input exit code 2, naming ``--port``.

    Parameters
    ----------
    host : str
    port : int
    """

    def __init__(self, host: str, port: int) -> None:
        super().__init__(
            f"port {port} on {host} is in use (another viewer or server listens there); "
            "choose another, or 0 for any free port"
        )
        self.host = host
        self.port = port
