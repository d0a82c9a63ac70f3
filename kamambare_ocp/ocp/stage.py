"""What every stage offers the results layer and the command line (a structural type)."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from ..robot import Robot
from ..spec import Problem
from ..transcription import DAE, Grid, Guess, Solution


class Stage(Protocol):
    """A gait-stage optimal control problem built from a validated :class:`Problem`.

    Attributes: the problem, its resolved robot, the DAE and grid of its NLP, and the seconds
    from the problem object to a ready NLP (``build_time``).
    """

    problem: Problem
    robot: Robot
    dae: DAE
    grid: Grid
    build_time: float

    @property
    def n_joints(self) -> int:
        """Number of joint angles (the size of a multi-start perturbation)."""

    def initial_guess(self, perturb: np.ndarray | None = None) -> Guess:
        """The deterministic initial guess; ``perturb`` (n_joints,) shifts it."""

    def solve(self, guess: Guess | None = None) -> Solution:
        """The stage's solve plan from ``guess``."""

    def columns(self, sol: Solution) -> dict[str, np.ndarray]:
        """Named trajectory columns on the point grid, SI units (README, "Results")."""

    def energies(self, sol: Solution) -> dict[str, float]:
        """Energy terms (J) over the stage."""

    def energy_law(self, sol: Solution) -> dict[str, Any]:
        """How :meth:`energies` booked the friction and gear losses of ``sol``
        (:func:`kamambare_ocp.stages.common.energy_law`)."""

    def baseline(self) -> dict[str, Any]:
        """The reference the optimum is compared with."""

    def motors(self) -> list[str]:
        """Names of the driven motors, e.g. ``leg2_theta1``."""

    def holding_currents(self) -> dict[str, np.ndarray]:
        """Motor currents (A) that hold the robot still at the stage's ends, by place."""

    def resolved(self) -> dict[str, Any]:
        """Every bound and strategy setting resolved from defaults (for ``summary.json``)."""


__all__ = ["Stage"]
