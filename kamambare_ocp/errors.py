"""Exception types that the command line turns into one-line messages and exit codes."""

from __future__ import annotations

#: Exit codes shared by every command.
EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_SOLVER_FAILED = 3
EXIT_VERIFY_FAILED = 4
EXIT_INTERRUPTED = 130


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

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        """Pickled with its field and reason (an error raised on a worker process)."""
        return type(self), (self.field, self.reason)


class UnreachableError(InputError):
    """A kinematic target outside the workspace (raised by inverse kinematics)."""


class SolverError(KamambareError):
    """The optimiser did not converge or the problem was found infeasible."""


class VerificationError(KamambareError):
    """A result fails the acceptance checks (re-simulation drift, damaged files)."""


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived: everything stops, nothing is saved (exit 130).

    A subclass of :class:`KeyboardInterrupt`, so that ``except Exception`` never swallows it.
    """
