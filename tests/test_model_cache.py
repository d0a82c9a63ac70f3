"""The model cache (:mod:`kamambare_ocp.model_cache`): a swing built from its entries equals
one built symbolically, bit for bit, and a fresh process finds them.

The cache is switched on in a temporary directory with the compile switch it shares
(``KAMAMBARE_OCP_COMPILE=1``) and the problems' ``solver.compile: false`` (interpreted per-point
functions: no C compiler run in the suite).

* a build from a warm cache (its scatter matrices' arrays too, not sorted again; arrays of
  another grid are sorted again) gives the NLP functions' values (``g``, ``jac_g``, ``grad_f``,
  ``hess_lag``), bounds, guess, selection, rows' values and the holding legs' map of a fresh
  symbolic build exactly, and a small solve the same iterations, objective and iterates (``==``);
  the pushing stage's NLP (its DAE and per-point functions from the cache) the same values;
* a second build in a new process reads both entries and writes none;
* a damaged entry, another problem or another package source is a miss (built, written);
  with the switch off nothing is read or written; concurrent writers of one key (processes)
  leave one whole entry and no temporary file; an entry whose compiled library was deleted
  is a miss in a new process;
* the shipped robot file parses to the same dictionary with libyaml's parser.
"""

from __future__ import annotations

import subprocess
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from kamambare_ocp import compiled, model_cache
from kamambare_ocp import transcription as tr
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages import make_stage

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """The model cache on, in an empty temporary directory, counters at zero."""
    monkeypatch.setenv(compiled.ENV_SWITCH, "1")
    monkeypatch.setenv(compiled.ENV_CACHE, str(tmp_path))
    monkeypatch.setattr(model_cache, "STATS", model_cache.ModelCacheStats())
    return tmp_path


def _problem(nodes: int = 6, **changes):  # noqa: ANN003, ANN202
    p = load_problem(ROOT / "problems" / "leg_on_air.yaml")
    solver = {"print_level": 0, "compile": False}
    return p.with_overrides(horizon={"nodes": nodes}, solver=solver, **changes)


def _values(stage) -> list[np.ndarray]:  # noqa: ANN001
    """The NLP's functions at the guess (and at a multiplier vector), its bounds, the guess."""
    nlp = stage.nlp
    w = nlp.pack(stage.initial_guess())
    lam = np.linspace(-1.0, 1.0, nlp.rows.size)
    out = [np.array(v) for v in nlp._fns["jac_g"](w, nlp.p_value)]
    out += [np.array(v) for v in nlp._fns["grad_f"](w, nlp.p_value)]
    out.append(np.array(nlp._fns["hess_lag"](w, nlp.p_value, 0.7, lam)))
    out += [np.array(nlp._g_fn(w, nlp.p_value)), w, nlp.lbx, nlp.ubx, nlp.lbg, nlp.ubg]
    sp = stage.split(stage.initial_guess())
    out += list(stage.rows.values(sp, stage.grid))
    if stage.holding is not None:
        out += [np.asarray(v) for v in stage.holding.numeric().values() if not isinstance(v, dict)]
    return out


def test_a_build_from_the_cache_equals_a_symbolic_build(cache, monkeypatch) -> None:
    fresh = make_stage(_problem())
    assert model_cache.STATS.stores == 2 and model_cache.STATS.hits == 0
    sorts = []
    arrays = tr._Assembler._arrays
    monkeypatch.setattr(tr._Assembler, "_arrays", lambda *a: sorts.append(1) or arrays(*a))
    warm = make_stage(_problem())
    assert not sorts  # the scatter matrices' arrays came from the cache
    assert model_cache.STATS.hits == 2 and model_cache.STATS.stores == 2
    assert warm.rows._sx is None  # the rows' expressions were not built
    assert warm.selection == fresh.selection and warm.nlp.rows == fresh.nlp.rows
    for a, b in zip(_values(warm), _values(fresh), strict=True):
        np.testing.assert_array_equal(a, b)
    assert warm.nlp.jac_sparsity == fresh.nlp.jac_sparsity
    assert warm.nlp.hess_sparsity == fresh.nlp.hess_sparsity
    a, b = warm.solve(), fresh.solve()
    assert a.success and b.success
    assert a.iterations == b.iterations and a.objective == b.objective
    for k in ("x", "z", "u"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    warm.build_nlp(([0, 1], []))  # another selection: declared from the rows' expressions
    assert warm.rows._sx is not None and warm.layout.row_blocks["clearance"].size == 2
    assert model_cache.STATS.stores == 3


def test_the_pushing_stage_from_the_cache_equals_a_symbolic_build(cache) -> None:
    p = load_problem(ROOT / "problems" / "pushing_stage.yaml")
    solver = {"print_level": 0, "compile": False}
    p = p.with_overrides(horizon={"nodes": 5}, transcription={"mesh": None}, solver=solver)
    fresh = make_stage(p)
    assert model_cache.STATS.stores == 1
    warm = make_stage(p)
    assert model_cache.STATS.hits == 1 and model_cache.STATS.stores == 1
    assert warm.nlp.point_functions is not fresh.nlp.point_functions
    nlp_w, nlp_f = warm.nlp, fresh.nlp
    w = nlp_f.pack(fresh.initial_guess())
    np.testing.assert_array_equal(nlp_w.pack(warm.initial_guess()), w)
    lam = np.linspace(-1.0, 1.0, nlp_f.rows.size)
    for nlp in (nlp_w, nlp_f):
        nlp.values = [np.array(v) for v in nlp._fns["jac_g"](w, nlp.p_value)]
        nlp.values += [np.array(v) for v in nlp._fns["grad_f"](w, nlp.p_value)]
        nlp.values.append(np.array(nlp._fns["hess_lag"](w, nlp.p_value, 0.3, lam)))
        nlp.values += [nlp.lbx, nlp.ubx, nlp.lbg, nlp.ubg]
    for a, b in zip(nlp_w.values, nlp_f.values, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_structure_that_does_not_fit_is_rebuilt() -> None:
    """The scatter arrays of an NLP on 6 intervals given to one on 7: sorted again, and the
    NLP equals one built without them (and one given its own arrays)."""
    from test_collocation_error import _oscillator

    dae, bnd = _oscillator(), tr.Boundary(np.zeros(2))

    def nlp(n: int, structure=None):  # noqa: ANN001, ANN202
        return tr.CollocationNLP(dae, bnd, tr.make_grid("radau", 3, n, 1.0), structure=structure)

    six, seven = nlp(6), nlp(7)
    for other in (nlp(7, six.structure), nlp(7, seven.structure)):
        w = np.linspace(0.1, 0.9, seven.lbx.size)
        for name in ("jac_g", "grad_f"):
            for a, b in zip(other._fns[name](w, []), seven._fns[name](w, []), strict=True):
                np.testing.assert_array_equal(np.array(a), np.array(b))
        lam = np.linspace(-1, 1, seven.rows.size)
        np.testing.assert_array_equal(
            np.array(other._fns["hess_lag"](w, [], 0.5, lam)),
            np.array(seven._fns["hess_lag"](w, [], 0.5, lam)),
        )


def test_a_new_process_reads_the_entries(cache) -> None:
    make_stage(_problem())
    code = (
        "from pathlib import Path\n"
        "from kamambare_ocp import model_cache\n"
        "from kamambare_ocp.spec import load_problem\n"
        "from kamambare_ocp.stages import make_stage\n"
        f"p = load_problem(Path({str(ROOT / 'problems' / 'leg_on_air.yaml')!r}))\n"
        "p = p.with_overrides(horizon={'nodes': 6}, solver={'print_level': 0, 'compile': False})\n"
        "make_stage(p)\n"
        "print(model_cache.STATS.hits, model_cache.STATS.stores)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert out.stdout.split() == ["2", "0"]


def test_misses_damage_and_the_switch(cache, monkeypatch) -> None:
    make_stage(_problem())
    entries = sorted((cache / model_cache.MODELS_DIR).glob("*.pkl"))
    assert len(entries) == 2 and not list(entries[0].parent.glob(".tmp-*"))
    entries[0].write_bytes(entries[0].read_bytes()[:100])  # truncated: a miss, rewritten
    make_stage(_problem())
    assert model_cache.STATS.failures == 1 and model_cache.STATS.stores == 3
    moved = {"leg_on_air": {"clearance": {"surface": 0.025}}}
    make_stage(_problem(**moved))  # another problem: other keys
    assert model_cache.STATS.stores == 5
    assert len(list(entries[0].parent.glob("*.pkl"))) == 4
    monkeypatch.setattr(model_cache, "source_digest", lambda: "another package")
    make_stage(_problem())  # another source: other keys
    assert model_cache.STATS.stores == 7
    monkeypatch.setenv(compiled.ENV_SWITCH, "0")
    hits = model_cache.STATS.hits
    make_stage(_problem())
    assert model_cache.STATS.stores == 7 and model_cache.STATS.hits == hits


def _store_entry(_: int) -> bool:
    """Store one entry under the same key (a process of the concurrent writers: equal
    entries, as two builds of one problem write)."""
    import casadi as ca

    x = ca.SX.sym("x")
    payload = {"f": ca.Function("f", [x], [2 * ca.sin(x)]), "a": np.arange(9.0)}
    return model_cache.store("test", "same", payload)


def test_concurrent_writers_leave_a_whole_entry(cache) -> None:
    import multiprocessing

    with multiprocessing.get_context("fork").Pool(4) as pool:
        assert all(pool.map(_store_entry, range(8)))
    got = model_cache.load("test", "same")
    assert float(got["f"](0.5)) == 2 * np.sin(0.5) and np.array_equal(got["a"], np.arange(9.0))
    assert [p.name for p in (cache / model_cache.MODELS_DIR).iterdir()] == ["test-same.pkl"]


def test_an_entry_whose_library_was_deleted_is_a_miss(cache) -> None:
    """An entry holding a compiled function: in a new process, after its library left the
    cache, reading it fails (counted) and gives None; the build then builds again."""
    import casadi as ca

    x = ca.SX.sym("x", 2)
    (f,) = compiled.compile_functions([ca.Function("mc_f", [x], [ca.sin(x) * x[0]])], "mctest")
    assert f.is_a("External")
    assert model_cache.store("test", "compiled", {"f": f})
    for lib in cache.glob("mctest-*.so"):
        lib.unlink()
    code = (
        "from kamambare_ocp import model_cache\n"
        "print(model_cache.load('test', 'compiled'), model_cache.STATS.failures)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert out.stdout.split() == ["None", "1"]


def test_shipped_robot_file_parses_the_same_with_libyaml() -> None:
    from kamambare_ocp.strict import load_shipped_yaml, load_yaml

    text = resources.files("kamambare_ocp").joinpath("data/kamambare_i.yaml").read_text()
    assert load_shipped_yaml(text) == load_yaml(text)
