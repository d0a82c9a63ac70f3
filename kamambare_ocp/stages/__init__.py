"""The gait stages.  Importing the package registers every stage and its re-simulation with
:mod:`kamambare_ocp.ocp.registry`; :func:`make_stage` and :func:`replay` are the registry's,
with the stages registered."""

from ..ocp.registry import make_stage, registered, replay
from . import leg_swing, pushing, pushing_simulation, swing  # noqa: F401 - registration

__all__ = ["make_stage", "registered", "replay"]
