"""The gait stages.  Importing the package registers every stage with
:mod:`kamambare_ocp.ocp.registry`; :func:`make_stage` is the registry's, with the stages
registered.  The stages' re-simulations are the layer above (:mod:`kamambare_ocp.replay`,
which registers them and exports :func:`~kamambare_ocp.replay.replay`)."""

from ..ocp.registry import make_stage, registered
from . import pushing, swing  # noqa: F401 - registration

__all__ = ["make_stage", "registered"]
