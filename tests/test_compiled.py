"""Compiled, cached per-point functions (:mod:`kamambare_ocp.compiled`).

On the analytic oscillator OCP of tests/test_collocation_error.py (small functions, so each
compile takes well under a second):

* the compiled NLP gives the interpreted one's iterates bit for bit (objective, every point
  value, the multipliers, the iteration count);
* the first build compiles, a second build of the same NLP (a fresh object) compiles nothing
  and loads the libraries from the cache, and leaves no temporary files behind;
* a different NLP is a different library (the key is the code), never a stale one;
* without a compiler (``CC=/nonexistent``) or when the compiler produces nothing (``CC=true``)
  the build falls back to the interpreted functions with one warning and still solves;
* the switches: ``KAMAMBARE_OCP_COMPILE=0`` and ``compile=False`` (``solver.compile`` in a
  problem file) turn it off.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
from test_collocation_error import _oscillator

from kamambare_ocp import compiled
from kamambare_ocp.spec import Solver
from kamambare_ocp.transcription import Boundary, CollocationNLP, Guess, Solution, make_grid


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """Compilation on, into an empty temporary cache."""
    monkeypatch.setenv(compiled.ENV_SWITCH, "1")
    monkeypatch.setenv(compiled.ENV_CACHE, str(tmp_path / "cache"))
    monkeypatch.delenv(compiled.ENV_FLAGS, raising=False)
    return tmp_path / "cache"


def _build(N: int = 8, compile: bool | None = None) -> CollocationNLP:
    import casadi as ca

    xs, zs, us = ca.SX.sym("x", 2), ca.SX.sym("z", 1), ca.SX.sym("u", 1)
    term = ca.Function("terminal", [xs, zs, us], [xs - ca.DM([1.0, 0.0])])
    init = ca.Function("initial", [xs, zs, us], [us - 2.0])
    bnd = Boundary(np.zeros(2), init, np.ones(1), term, np.ones(2))
    return CollocationNLP(
        _oscillator(),
        bnd,
        make_grid("radau", 3, N, 1.0),
        solver_options={"tol": 1e-12},
        compile=compile,
    )


def _solve(nlp: CollocationNLP) -> Solution:
    g = nlp.grid
    P = g.points
    sol = nlp.solve(Guess(np.vstack([g.t, np.ones(P)]), np.zeros((1, P)), np.zeros((1, P))))
    assert sol.success, sol.status
    return sol


def test_compiled_equals_interpreted_and_second_build_hits_the_cache(cache) -> None:
    before = (compiled.STATS.compiled, compiled.STATS.cache_hits)
    nlp_c = _build()
    n_libs = compiled.STATS.compiled - before[0]
    assert nlp_c.compiled and n_libs >= 1
    assert compiled.STATS.cache_hits == before[1]
    libs = sorted(p.name for p in cache.iterdir() if p.name != compiled.INDEX_DIR)
    assert len(libs) == n_libs and all(n.endswith(".so") for n in libs)  # no temporaries
    sol_c = _solve(nlp_c)
    sol_i = _solve(_build(compile=False))
    assert sol_c.iterations == sol_i.iterations
    assert sol_c.objective == sol_i.objective
    for a, b in ((sol_c.x, sol_i.x), (sol_c.z, sol_i.z), (sol_c.u, sol_i.u)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(sol_c.lam_g, sol_i.lam_g)
    # a second build of the same NLP: loaded from the cache, nothing compiled
    mid = (compiled.STATS.compiled, compiled.STATS.cache_hits)
    nlp_2 = _build()
    assert nlp_2.compiled
    assert compiled.STATS.compiled == mid[0]
    assert compiled.STATS.cache_hits == mid[1] + n_libs
    assert sorted(p.name for p in cache.iterdir() if p.name != compiled.INDEX_DIR) == libs
    assert _solve(nlp_2).objective == sol_i.objective
    # another grid, the same point functions (time enters as an input): the same libraries
    nlp_3 = _build(N=12)
    assert nlp_3.compiled and compiled.STATS.compiled == mid[0]


def test_different_code_is_a_different_library(cache) -> None:
    import casadi as ca

    x = ca.SX.sym("x")
    f1 = ca.Function("f", [x], [ca.sin(x) + 1.0])
    f2 = ca.Function("f", [x], [ca.sin(x) + 2.0])
    (g1,) = compiled.compile_functions([f1], "t")
    (g2,) = compiled.compile_functions([f2], "t")
    assert g1.is_a("External") and g2.is_a("External")
    assert float(g1(0.5)) == float(f1(0.5)) and float(g2(0.5)) == float(f2(0.5))
    assert len([p for p in cache.iterdir() if p.name != compiled.INDEX_DIR]) == 2


def test_the_index_finds_a_cached_library_without_generating_code(cache, monkeypatch) -> None:
    """A second compile of the same function finds its library through the index of its
    serialisation's digest, with no code generation; an entry whose library is gone, or another
    function, generates the code again."""
    import casadi as ca

    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [ca.cos(x) * x])
    (g1,) = compiled.compile_functions([f], "ix")
    entries = list((cache / compiled.INDEX_DIR).iterdir())
    assert len(entries) == 1 and (cache / entries[0].read_text()).is_file()
    generate = compiled.generate_code
    calls = []
    monkeypatch.setattr(compiled, "generate_code", lambda *a: calls.append(a) or generate(*a))
    hits = compiled.STATS.cache_hits
    (g2,) = compiled.compile_functions([f], "ix")
    assert not calls and compiled.STATS.cache_hits == hits + 1
    assert g2.is_a("External") and float(g2(0.3)) == float(f(0.3))
    (cache / entries[0].read_text()).unlink()  # the library gone: the entry is not trusted
    (g3,) = compiled.compile_functions([f], "ix")
    assert len(calls) == 1 and float(g3(0.3)) == float(f(0.3))
    h = ca.Function("f", [x], [ca.cos(x) * x + 1.0])
    assert compiled.function_digest([h], "ix", "cc", ()) != compiled.function_digest(
        [f], "ix", "cc", ()
    )


@pytest.mark.parametrize("cc", ["/nonexistent", "true"])
def test_fallback_without_a_working_compiler(cache, monkeypatch, caplog, cc: str) -> None:
    monkeypatch.setenv("CC", cc)
    ref = _solve(_build(compile=False))
    failures = compiled.STATS.failures
    with caplog.at_level(logging.WARNING, logger="kamambare_ocp.compiled"):
        nlp = _build()
    assert not nlp.compiled
    assert compiled.STATS.failures > failures
    warnings = [r for r in caplog.records if r.name == "kamambare_ocp.compiled"]
    assert warnings and all("\n" not in r.getMessage() for r in warnings)
    assert "uncompiled" in warnings[0].getMessage()
    assert _solve(nlp).objective == ref.objective
    assert not cache.exists() or not list(cache.iterdir())  # nothing half-written left


def test_switches(cache, monkeypatch) -> None:
    assert not _build(compile=False).compiled
    monkeypatch.setenv(compiled.ENV_SWITCH, "0")
    assert not _build().compiled
    assert not compiled.compile_enabled(True)
    monkeypatch.setenv(compiled.ENV_SWITCH, "1")
    assert compiled.compile_enabled(None) and not compiled.compile_enabled(False)
    assert Solver().compile is True and Solver(compile=False).compile is False


def test_flags_by_size(monkeypatch) -> None:
    import casadi as ca

    monkeypatch.delenv(compiled.ENV_FLAGS, raising=False)
    x = ca.SX.sym("x")
    small = ca.Function("s", [x], [ca.sin(x)])
    e = x
    for _ in range(compiled.O1_MAX_INSTRUCTIONS):
        e = ca.sin(e)
    large = ca.Function("l", [x], [e])
    assert compiled.choose_flags(small) == compiled.FAST_FLAGS
    assert compiled.choose_flags(large) == compiled.LARGE_FLAGS
    monkeypatch.setenv(compiled.ENV_FLAGS, "-O2 -g")
    assert compiled.choose_flags(large) == ("-O2", "-g")
