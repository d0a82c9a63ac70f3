"""The interface every stage OCP offers to the results layer and the command line."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from ..robot import Robot
from ..spec import Problem
from ..transcription import DAE, Grid, Guess, Solution


class StageOCP(ABC):
    """A gait-stage optimal control problem built from a validated :class:`Problem`.

    Attributes
    ----------
    problem, robot, dae, grid
        The problem, its resolved robot, the DAE and the time grid.
    build_time
        Seconds from the problem object to a ready NLP.
    """

    problem: Problem
    robot: Robot
    dae: DAE
    grid: Grid
    build_time: float

    @abstractmethod
    def initial_guess(self, perturb: np.ndarray | None = None) -> Guess:
        """The deterministic initial guess; ``perturb`` (n_joints,) shifts it for multi-start."""

    @property
    @abstractmethod
    def n_joints(self) -> int:
        """Number of joint angles in the state."""

    @abstractmethod
    def solve(self, guess: Guess | None = None) -> Solution:
        """One Ipopt solve."""

    @abstractmethod
    def columns(self, sol: Solution) -> dict[str, np.ndarray]:
        """Named trajectory columns on the point grid, SI units (see README, "Results")."""

    @abstractmethod
    def energies(self, sol: Solution) -> dict[str, float]:
        """Energy terms (J) over the stage."""

    @abstractmethod
    def baseline(self) -> dict[str, Any]:
        """The reference the optimum is compared with (quintic swing / pseudo-inverse split)."""

    @abstractmethod
    def motors(self) -> list[str]:
        """Names of the driven motors, e.g. ``leg2_theta1``."""

    def holding_currents(self) -> dict[str, np.ndarray]:
        """Motor currents (A) that hold the robot still at the stage's ends, by place name.

        Used to refuse limits that can never be met before solving; stages override it.
        """
        return {}


def simulate_columns(
    problem: Problem, robot: Robot, columns: dict[str, np.ndarray]
) -> dict[str, Any]:
    """Forward-simulate saved voltages of a stage through an independent integrator.

    Dispatches on ``problem.stage``; returns the simulated columns and drift measures.
    """
    if problem.stage == "leg_on_air":
        from .leg_swing import simulate_swing

        return simulate_swing(problem, robot, columns)
    from .pushing_simulation import simulate_pushing

    return simulate_pushing(problem, robot, columns)


def holding_currents(ocp: StageOCP) -> dict[str, np.ndarray]:
    """Currents (A) that hold the robot still at the stage's ends (see StageOCP)."""
    if ocp.problem.stage == "leg_on_air":
        from .swing_checks import swing_holding_currents

        return swing_holding_currents(ocp)
    return ocp.holding_currents()


def make_ocp(problem: Problem) -> StageOCP:
    """The OCP of the problem's stage."""
    if problem.stage == "leg_on_air":
        from .leg_swing import LegSwingOCP

        return LegSwingOCP(problem)
    from .pushing import PushingOCP

    return PushingOCP(problem)


__all__ = ["StageOCP", "holding_currents", "make_ocp", "simulate_columns"]
