"""Exception types that the command line turns into one-line messages and exit codes."""

from __future__ import annotations

#: Exit codes shared by every command.
EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_SOLVER_FAILED = 3
EXIT_VERIFY_FAILED = 4


class KamambareError(Exception):
    """Base class of the package's errors."""


class InputError(KamambareError):
    """Bad input: a malformed file, an unknown key, a value out of range, an unreachable target.

    Parameters
    ----------
    field
        Dotted path of the offending field (``"limits.current_max"``), or ``""``.
    reason
        Why the value is refused, in words.
    """

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}" if field else reason)


class UnreachableError(InputError):
    """A kinematic target outside the workspace (raised by inverse kinematics)."""


class SolverError(KamambareError):
    """The optimiser did not converge or the problem was found infeasible."""
