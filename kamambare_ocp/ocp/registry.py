"""The stage registry: a stage class registers under the name problem files use in
``stage:``; the results layer asks the registry, never a concrete stage module."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

_STAGES: dict[str, type] = {}


def register_stage(name: str) -> Callable[[type], type]:
    """Class decorator: register a stage class under ``name`` (a problem's ``stage``)."""

    def deco(cls: type) -> type:
        if name in _STAGES and _STAGES[name] is not cls:
            raise ValueError(f"stage {name!r} registered twice")
        _STAGES[name] = cls
        cls.stage_name = name
        return cls

    return deco


def stage_class(name: str) -> type:
    """The class registered under ``name`` (KeyError naming the registered stages)."""
    try:
        return _STAGES[name]
    except KeyError:
        raise KeyError(f"no stage {name!r} (registered: {sorted(_STAGES)})") from None


def make_stage(problem: Any) -> Any:
    """The stage object of a validated problem (its ``stage`` names the class)."""
    return stage_class(problem.stage)(problem)


def registered() -> list[str]:
    return sorted(_STAGES)


_REPLAYS: dict[str, Callable[..., Any]] = {}


def register_replay(name: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: register the independent re-simulation of stage ``name``, a function
    ``(problem, robot, columns) -> report`` of a saved result's columns."""

    def deco(fn: Callable[..., Any]) -> Callable[..., Any]:
        _REPLAYS[name] = fn
        return fn

    return deco


def replay(problem: Any, robot: Any, columns: dict[str, Any]) -> dict[str, Any]:
    """Re-simulate a saved result of ``problem`` (its stage's registered replay)."""
    try:
        fn = _REPLAYS[problem.stage]
    except KeyError:
        raise KeyError(
            f"no re-simulation for stage {problem.stage!r} (importing kamambare_ocp.replay "
            "registers them)"
        ) from None
    return fn(problem, robot, columns)


__all__ = [
    "make_stage",
    "register_replay",
    "register_stage",
    "registered",
    "replay",
    "stage_class",
]
