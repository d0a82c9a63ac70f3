"""Worker processes that finish work in the background while the caller goes on solving.

A :class:`Workers` pool runs picklable module-level callables in ``spawn``-ed processes (a
fresh interpreter each: no state inherited from CasADi or Ipopt) or, with ``fork=True``, in
copies of the caller made when the pool starts (no interpreter to start and nothing to import
again; the jobs see what the caller had built by then).  The workers ignore SIGINT,
so an interrupt reaches the caller alone, which then discards what is pending
(:meth:`Workers.close` cancels the queued jobs and waits for the running ones).  A job wrapped
in :class:`Interruptible` (a solve) is the exception: SIGINT stops it, from the terminal or
from :meth:`Workers.interrupt`.
"""

from __future__ import annotations

import importlib
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from types import TracebackType
from typing import Any


def _ignore_interrupts(modules: tuple[str, ...]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a forked worker had the caller's handler
    for m in modules:  # import while the caller's first solve runs, not at the first job
        importlib.import_module(m)


def _ready() -> None:
    """A job that does nothing: submitting one per worker starts them all at once."""


@dataclass(frozen=True)
class ByName:
    """A module-level function by its module and name, imported at the first call: it pickles
    without importing the module (the caller of a job that draws never imports the plots).

    ``parts`` > 1: the function does its work in that many parts, one per call with
    ``part=k, parts=parts`` (k = 0 .. parts - 1), which workers can run at once (the figures:
    :func:`kamambare_ocp.results.begin_save`); called without them, it does all of it.
    """

    module: str
    name: str
    parts: int = 1

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return getattr(importlib.import_module(self.module), self.name)(*args, **kwargs)


@dataclass(frozen=True)
class Interruptible:
    """A job that SIGINT and SIGTERM stop with :class:`~kamambare_ocp.errors.Interrupted`
    while it runs (:func:`kamambare_ocp.interrupts.handling`), e.g. a solve whose result is
    no longer wanted; the worker ignores SIGINT again once it ends."""

    fn: Callable[..., Any]

    def __call__(self, *args: Any) -> Any:
        from . import interrupts

        with interrupts.handling():
            return self.fn(*args)


def can_fork() -> bool:
    """Whether workers may be forked: on Linux (elsewhere, e.g. macOS, whose system
    libraries do not survive a fork, they are spawned), and only from a process that runs no
    other Python thread (a fork copies the calling thread alone: a lock another thread held,
    e.g. a notebook's Dask client's, would stay locked in the child)."""
    return (
        sys.platform.startswith("linux")
        and "fork" in multiprocessing.get_all_start_methods()
        and threading.active_count() == 1
    )


class Workers:
    """A pool of ``count`` worker processes.

    Parameters
    ----------
    count : int
        Number of processes (>= 1).
    preload : tuple of str
        Modules each worker imports when it starts.
    fork : bool
        Fork the workers from this process, all at once, now (where :func:`can_fork`;
        otherwise they are spawned).  Only from a process that runs no other thread.
    """

    def __init__(
        self, count: int = 2, preload: tuple[str, ...] = (), *, fork: bool = False
    ) -> None:
        method = "fork" if fork and can_fork() else "spawn"
        self._pool = ProcessPoolExecutor(
            max_workers=count,
            mp_context=multiprocessing.get_context(method),
            initializer=_ignore_interrupts,
            initargs=(preload,),
        )
        for _ in range(count):  # processes start on demand: start them now
            self._pool.submit(_ready)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        """Run ``fn(*args)`` in a worker; ``fn`` and ``args`` must pickle."""
        return self._pool.submit(fn, *args)

    def interrupt(self) -> None:
        """Send SIGINT to every worker: the :class:`Interruptible` jobs running stop, the
        others go on (the workers ignore it)."""
        for pid in list(getattr(self._pool, "_processes", None) or {}):
            try:
                os.kill(pid, signal.SIGINT)
            except ProcessLookupError:  # it ended meanwhile
                pass

    def close(self) -> None:
        """Cancel the queued jobs and wait for the running ones to end."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> Workers:
        return self

    def __exit__(
        self,
        _t: type[BaseException] | None,
        _e: BaseException | None,
        _tb: TracebackType | None,
    ) -> None:
        self.close()


__all__ = ["ByName", "Interruptible", "Workers", "can_fork"]
