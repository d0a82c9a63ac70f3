"""The independent re-simulations ("replays") of saved results, one module per stage.

A replay integrates a saved result's voltages with CVODES on a model written independently
of the collocation and reports how far the motion drifts from the saved one; verification
and results use it.  Importing the package registers each stage's replay with
:mod:`kamambare_ocp.ocp.registry` (``register_replay``); :func:`replay` re-simulates a saved
result of a problem through its stage's registered replay.
"""

from ..ocp.registry import replay
from . import pushing, swing  # noqa: F401 - registration

__all__ = ["replay"]
