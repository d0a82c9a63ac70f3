"""Stages solved ahead on worker processes while the command's own process solves the first.

Once built and checked, the problems of a ``solve`` of several files or of a cycle are
independent: the later ones are solved on workers forked after the builds (a forked worker
finds its stage's NLP in :data:`BUILT` and solves exactly what this process built; a spawned
one builds it again), and their results come back in order with what their solves printed
and logged.
"""

from __future__ import annotations

import io
import os
import sys
from collections.abc import Callable, Iterator
from concurrent.futures import Future, wait
from contextlib import contextmanager, redirect_stdout
from typing import TYPE_CHECKING, Any

from .spec import Problem
from .workers import Interruptible

if TYPE_CHECKING:
    from .results import StageResult
    from .workers import Workers

#: the stages built in this process, by key, while they are being solved: a forked worker
#: finds them here
BUILT: dict[str, tuple[Any, float]] = {}


@contextmanager
def inherited(built: list[tuple[Any, float]]) -> Iterator[list[str]]:
    """Keys of the built stages (``build_checked``'s ``(stage, seconds)``) in :data:`BUILT`
    for the duration; enter it before the workers are forked."""
    keys = [f"{os.getpid()}-{id(b)}" for b in built]
    BUILT.update(zip(keys, built, strict=True))
    try:
        yield keys
    finally:
        for k in keys:
            BUILT.pop(k, None)


class _Captured(io.TextIOBase):
    """A stdout that records what is written (Ipopt's output) into ``events``."""

    def __init__(self, events: list[tuple[str, str]]) -> None:
        self.events = events

    def write(self, text: str) -> int:
        self.events.append(("out", text))
        return len(text)


def solve_here(problem: Problem, key: str) -> tuple[StageResult, list[tuple[str, str]]]:
    """Solve a stage on a worker (the one built as ``key`` if the worker has it, else built
    again): its result without the solver's own solution, and what the solve printed
    (``("out", text)``) and logged (``("log", message)``), in order."""
    from .results import solve_problem

    events: list[tuple[str, str]] = []
    with redirect_stdout(_Captured(events)):
        res = solve_problem(
            problem, verify=False, log=lambda m: events.append(("log", m)), built=BUILT.get(key)
        )
    res.solution = None
    return res, events


def submit_ahead(workers: Workers, problems: list[Problem], keys: list[str]) -> list[Future]:
    """Solve ``problems`` (built as ``keys``) on ``workers``, each stoppable by SIGINT."""
    solve = Interruptible(solve_here)
    return [workers.submit(solve, pr, key) for pr, key in zip(problems, keys, strict=True)]


def collected(job: Future, log: Callable[[str], None] | None) -> StageResult:
    """The result of a stage solved on a worker, once it is there; what that solve printed
    and logged is printed and logged here first."""
    res, events = job.result()
    for kind, text in events:
        if kind == "out":
            sys.stdout.write(text)
        elif log is not None:
            log(text)
    sys.stdout.flush()
    return res


def stop_ahead(jobs: list[Future], workers: Workers | None) -> None:
    """Stop the solves on workers whose results are not wanted (cancel the queued ones,
    interrupt the running ones: :meth:`~kamambare_ocp.workers.Workers.interrupt`)."""
    running = [j for j in jobs if not j.done() and not j.cancel()]
    if running and workers is not None:
        workers.interrupt()
        wait(running)


__all__ = ["BUILT", "collected", "inherited", "solve_here", "stop_ahead", "submit_ahead"]
