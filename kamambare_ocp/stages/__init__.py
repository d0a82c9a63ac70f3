"""The gait stages.  Importing the package registers every stage with
:mod:`kamambare_ocp.ocp.registry`; :func:`make_stage` is the registry's, with the stages
registered.  The stages' re-simulations are the layer above (:mod:`kamambare_ocp.replay`,
which registers them); :func:`replay` here is the registry's, for the importers that load
that layer themselves."""

from ..ocp.registry import make_stage, registered, replay
from . import pushing, swing  # noqa: F401 - registration

__all__ = ["make_stage", "registered", "replay"]
