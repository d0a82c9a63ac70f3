"""kamambare_ocp: energy-optimal trajectories for the Kamambare I climbing quadruped.

Layers (each imports only the ones before it):
robot description -> kinematics / dynamics / motor -> transcription -> stages (OCPs) -> results
-> plots -> cli.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("kamambare_ocp")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
