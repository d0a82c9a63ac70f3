"""Command-line acceptance options and a child-process CLI shared by the tests.

The small solves of the tests (a few nodes) are far from verify's defaults (1 mm, 10 mrad, 10 µm
into the surface); a test that needs such a solve written as an accepted ``<name>`` passes
:data:`LOOSE`.  The tests of the acceptance itself use the defaults.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

#: 10 m, 10 rad and 10 m into the surface: only an integrator failure or a damaged file fails.
LOOSE = ["--tolerance", "10", "--joint-tolerance", "10", "--surface-tolerance", "10"]


def start_cli(argv: list[str], timeout: float = 120.0) -> tuple[subprocess.Popen, threading.Timer]:
    """``python -m kamambare_ocp.cli *argv`` in a child process (this checkout's package first
    on its path; stdout and stderr merged, as text), killed after ``timeout`` s so that a hung
    child fails its test, never the suite.  Returns the process and its started timer."""
    root = Path(__file__).resolve().parents[1]
    path = os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])
    proc = subprocess.Popen(
        [sys.executable, "-m", "kamambare_ocp.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=dict(os.environ, PYTHONPATH=path),
    )
    timer = threading.Timer(timeout, proc.kill)
    timer.start()
    return proc, timer
