"""Shared fixtures: the robot description, a seeded RNG and a record of measured errors."""

from __future__ import annotations

import os

import numpy as np
import pytest

from kamambare_ocp.robot import Robot, load_robot

# The suite builds many NLPs on a machine with an empty cache: compiling each would cost more
# than it saves.  Only tests/test_compiled.py compiles (small functions, a temporary cache).
os.environ["KAMAMBARE_OCP_COMPILE"] = "0"
# Likewise the mesh refinement that a swing runs by default (transcription.mesh_tolerance):
# the suite's small swings would each refine to the paper's tolerance.  tests/test_mesh.py
# switches it back on where it tests it.
os.environ["KAMAMBARE_OCP_REFINE"] = "0"

#: Seed of every random sample in the reference tests (reproducible failures).
SEED = 20110601

#: Largest error measured by each comparison in this session, printed in the terminal summary.
_MEASURED: dict[str, float] = {}


@pytest.fixture(scope="session")
def robot() -> Robot:
    """The shipped description of Kamambare I."""
    return load_robot()


@pytest.fixture
def rng() -> np.random.Generator:
    """A NumPy generator with a fixed seed, fresh for every test."""
    return np.random.default_rng(SEED)


@pytest.fixture
def record_error():
    """``record_error(name, value)``: keep the largest error of a comparison for the summary."""

    def _record(name: str, value: float) -> float:
        value = float(value)
        _MEASURED[name] = max(value, _MEASURED.get(name, 0.0))
        return value

    return _record


def pytest_terminal_summary(terminalreporter, exitstatus, config):  # noqa: ARG001
    if not _MEASURED:
        return
    terminalreporter.section("measured max errors (reference comparisons)")
    width = max(len(k) for k in _MEASURED)
    for name in sorted(_MEASURED):
        terminalreporter.write_line(f"{name:<{width}}  {_MEASURED[name]:.3e}")
