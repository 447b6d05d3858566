"""The errors the user sees, each with the exit code of the README.

Exit codes: 0 ok, 2 bad input, 3 infeasible or not certified, 1 internal error.
"""

from __future__ import annotations

__all__ = ["BadInput", "FleetsyncError", "NotCertified", "OutputNotWritable"]


class FleetsyncError(Exception):
    """An error with a message meant for the user and a process exit code."""

    exit_code = 1


class BadInput(FleetsyncError):
    """The mission file, a run folder or an option is wrong (exit code 2)."""

    exit_code = 2


class OutputNotWritable(BadInput):
    """A result cannot be written where the command was told to write it (exit code 2).

    A read-only file system, a folder the user may not write, ``-o`` below a regular file
    or under ``/proc``: the input (the option naming the place) is wrong, not fleetsync.

    Parameters
    ----------
    path : str or os.PathLike
        The file or folder that could not be written.
    reason : str
        What the operating system said (``strerror``).
    option : str
        The option that names the place, for the message (``-o``, ``--export``).
    """

    def __init__(self, path: object, reason: str, option: str = "-o") -> None:
        super().__init__(
            f"{option} {path}: cannot write there ({reason}); give a folder you can write to"
        )
        self.path = path
        self.reason = reason


class NotCertified(FleetsyncError):
    """The mission is infeasible, or a result could not be certified (exit code 3).

    ``clearance_may_help`` is False where the clearance E plays no part in the failure (a
    vehicle that fails its own limits alone), so no message suggests a smaller E for it.
    """

    exit_code = 3

    def __init__(self, message: str, *, clearance_may_help: bool = True):
        super().__init__(message)
        self.clearance_may_help = clearance_may_help
