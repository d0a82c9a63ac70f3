"""SIGINT and SIGTERM that stop a run for good, even while Ipopt or CVODES is running.

CasADi turns a ``KeyboardInterrupt`` raised inside Ipopt's iteration callback into the return
status ``NonIpopt_Exception_Thrown`` (or ``User_Requested_Stop``) and the exception is lost, so a
caller that reads the status would take an interrupt for a failed solve (and, in the swing's
friction-mode loop, for an infeasible mode pattern, and solve again).  While :func:`handling` is
active, a signal sets a flag and raises :class:`~kamambare_ocp.errors.Interrupted` (which also
makes Ipopt stop at its next callback); :func:`check` -- called after every solver run and
before a result is moved into place -- raises it again if the flag is set, whatever the solver
did with the first one.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

from .errors import Interrupted

_received: list[int] = []


def interrupted() -> bool:
    """True once SIGINT or SIGTERM arrived inside the current :func:`handling` block."""
    return bool(_received)


def check(where: str = "") -> None:
    """Raise :class:`Interrupted` if a signal arrived (call it after every solver run)."""
    if _received:
        name = signal.Signals(_received[0]).name
        raise Interrupted(f"{name}{' during ' + where if where else ''}")


def _handler(signum: int, _frame: FrameType | None) -> None:
    first = not _received
    _received.append(signum)
    if first:  # later signals only add to the record: they must not break the cleanup
        raise Interrupted(signal.Signals(signum).name)


@contextmanager
def handling() -> Iterator[None]:
    """Catch SIGINT and SIGTERM for the duration (main thread only; otherwise a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _received.clear()
    previous = {s: signal.signal(s, _handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        _received.clear()  # the record belongs to this run only


@contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back for a short critical section (a directory swap)."""
    sigs = {signal.SIGINT, signal.SIGTERM}
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


__all__ = ["check", "deferred", "handling", "interrupted"]
