"""Worker processes that finish work in the background while the caller goes on solving.

A :class:`Workers` pool runs picklable module-level callables in ``spawn``-ed processes (a
fresh interpreter each: no state inherited from CasADi or Ipopt).  The workers ignore SIGINT,
so an interrupt reaches the caller alone, which then discards what is pending
(:meth:`Workers.close` cancels the queued jobs and waits for the running ones).
"""

from __future__ import annotations

import importlib
import multiprocessing
import signal
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from types import TracebackType
from typing import Any


def _ignore_interrupts(modules: tuple[str, ...]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for m in modules:  # import while the caller's first solve runs, not at the first job
        importlib.import_module(m)


def _ready() -> None:
    """A job that does nothing: submitting one per worker starts them all at once."""


@dataclass(frozen=True)
class ByName:
    """A module-level function by its module and name, imported at the first call: it pickles
    without importing the module (the caller of a job that draws never imports the plots)."""

    module: str
    name: str

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return getattr(importlib.import_module(self.module), self.name)(*args, **kwargs)


class Workers:
    """A pool of ``count`` spawned worker processes.

    Parameters
    ----------
    count : int
        Number of processes (>= 1).
    preload : tuple of str
        Modules each worker imports when it starts.
    """

    def __init__(self, count: int = 2, preload: tuple[str, ...] = ()) -> None:
        self._pool = ProcessPoolExecutor(
            max_workers=count,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_ignore_interrupts,
            initargs=(preload,),
        )
        for _ in range(count):  # processes start on demand: start them now
            self._pool.submit(_ready)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        """Run ``fn(*args)`` in a worker; ``fn`` and ``args`` must pickle."""
        return self._pool.submit(fn, *args)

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


__all__ = ["ByName", "Workers"]
