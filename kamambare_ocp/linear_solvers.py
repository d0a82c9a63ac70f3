"""Which of Ipopt's linear solvers this CasADi build can use, found out at run time.

Ipopt loads the HSL solvers (``ma27`` ... ``ma97``) and Pardiso from shared libraries when a
solve starts; without them the process can die (``ma97``: a segmentation fault).  So each
candidate is tried once on a one-variable NLP in a forked child process (a crash kills only the
child), and the answer is cached for the life of the process.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import threading

#: the values of Ipopt's ``linear_solver`` option (Ipopt 3.14)
IPOPT_LINEAR_SOLVERS = (
    "mumps",
    "spral",
    "ma27",
    "ma57",
    "ma77",
    "ma86",
    "ma97",
    "pardiso",
    "pardisomkl",
    "wsmp",
)

_PROBE = """
import casadi as ca
x = ca.MX.sym("x")
opts = {"linear_solver": NAME, "print_level": 0, "sb": "yes"}
s = ca.nlpsol("p", "ipopt", {"x": x, "f": (x - 1) ** 2, "g": x},
              {"print_time": False, "ipopt": opts})
s(x0=0, lbg=-10, ubg=10)
ok = s.stats()["success"]
"""


def _probe_child(name: str) -> None:
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        env: dict = {"NAME": name}
        exec(_PROBE, env)  # noqa: S102 - a fixed snippet, the name is a listed Ipopt value
        os._exit(0 if env["ok"] else 1)
    except BaseException:  # noqa: BLE001 - the child reports by its exit status only
        os._exit(1)


@functools.cache
def linear_solver_works(name: str) -> bool:
    """True if Ipopt solves a tiny NLP with ``linear_solver = name`` in this build."""
    if name not in IPOPT_LINEAR_SOLVERS:
        return False
    # a fork is fast (~10 ms) but safe only while this process runs one thread (a lock held by
    # another thread at the fork would stay held in the child); otherwise a new interpreter
    if hasattr(os, "fork") and sys.platform != "darwin" and threading.active_count() == 1:
        import casadi  # noqa: F401 - imported before the fork, so the child does not

        pid = os.fork()
        if pid == 0:  # pragma: no cover - the child
            _probe_child(name)
        _, status = os.waitpid(pid, 0)
        return status == 0
    code = _PROBE.replace("NAME", repr(name)) + "\nraise SystemExit(0 if ok else 1)\n"
    try:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120)
    except subprocess.TimeoutExpired:
        return False
    return r.returncode == 0


def available_linear_solvers() -> list[str]:
    """The linear solvers that work in this build (``mumps`` at least, normally)."""
    return [n for n in IPOPT_LINEAR_SOLVERS if linear_solver_works(n)]


def check_linear_solver(name: str) -> None:
    """Raise ``ValueError`` (for a pydantic validator) unless ``name`` works in this build."""
    if name not in IPOPT_LINEAR_SOLVERS:
        raise ValueError(
            f"unknown linear solver {name[:40]!r}; this build provides "
            f"{', '.join(available_linear_solvers())}"
        )
    if not linear_solver_works(name):
        raise ValueError(
            f"{name!r} is not available in this CasADi/Ipopt build (it provides "
            f"{', '.join(available_linear_solvers())})"
        )


__all__ = [
    "IPOPT_LINEAR_SOLVERS",
    "available_linear_solvers",
    "check_linear_solver",
    "linear_solver_works",
]
