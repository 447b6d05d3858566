"""The errors the user sees, each with the exit code of the README.

Exit codes: 0 ok, 2 bad input, 3 infeasible or not certified, 1 internal error.
"""

from __future__ import annotations

__all__ = ["BadInput", "FleetsyncError", "NotCertified"]


class FleetsyncError(Exception):
    """An error with a message meant for the user and a process exit code."""

    exit_code = 1


class BadInput(FleetsyncError):
    """The mission file, a run folder or an option is wrong (exit code 2)."""

    exit_code = 2


class NotCertified(FleetsyncError):
    """The mission is infeasible, or a result could not be certified (exit code 3)."""

    exit_code = 3
