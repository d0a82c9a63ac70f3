"""Bounds on the work one command may ask for, so that a typo never starts a day-long run.

Every bound is refused with exit 2 and one line naming the field (problem files: in
:mod:`kamambare_ocp.spec`; command-line options: in :mod:`kamambare_ocp.cli`).  The paper's
cases use N = 100 (Radau 3: 300 points; the pushing stage solves in ~1.5 min); the benchmarks go
to N = 400.
"""

from __future__ import annotations

#: collocation intervals of a stage (``horizon.nodes``, ``--nodes``)
MAX_NODES = 1000
#: collocation points of a stage (intervals times points per interval), the NLP's size
MAX_POINTS = 4000
#: extra solves from perturbed guesses (``multistart.runs``, ``--multistart``)
MAX_MULTISTART_RUNS = 50
#: finest workspace boundary resolution, m (``--resolution``): a boundary point per mm
MIN_WORKSPACE_RESOLUTION = 1e-3
#: coarsest workspace resolution, m (beyond it the boundary has a handful of points)
MAX_WORKSPACE_RESOLUTION = 0.1
#: longest name of a problem, cycle or result, characters
MAX_NAME_LENGTH = 64

__all__ = [
    "MAX_MULTISTART_RUNS",
    "MAX_NAME_LENGTH",
    "MAX_NODES",
    "MAX_POINTS",
    "MAX_WORKSPACE_RESOLUTION",
    "MIN_WORKSPACE_RESOLUTION",
]
