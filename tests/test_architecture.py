"""The package's layers: no import cycle, and no lower layer importing a higher one.

Every ``import`` in every module is read from the source (also those inside functions), so a
lazy import cannot hide a cycle; imports for type annotations only (``if TYPE_CHECKING``) are
not run and do not count.  The layers, lowest first, are those of the README's design
section; a module may import its own layer and the layers below.
"""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "kamambare_ocp"

#: (layer name, module prefixes), lowest first
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    (
        "base",
        (
            "errors",
            "robot",
            "spatial",
            "spec",
            "climb_spec",
            "__init__",
            # strict input, bounds, interrupts and atomic writes (issue 16)
            "strict",
            "limits",
            "linear_solvers",
            "interrupts",
            "atomic",
            "workers",
        ),
    ),
    (
        "model",
        (
            "kinematics",
            "dynamics",
            "motor",
            "closed_chain",
            "grip",
            "coupler",
            "stance",
            "paper_example",
            "workspace",
            "singularity",
            "urdf",
            "planar",
            "paper",
        ),
    ),
    ("transcription", ("transcription", "stage_form", "compiled", "model_cache", "mesh")),
    ("core", ("ocp",)),
    ("stages", ("stages", "gait", "climb_nlp")),
    ("replay", ("replay",)),
    ("verification", ("verification",)),
    (
        "results",
        (
            "measures",
            "results",
            "solve_ahead",
            "cycle",
            "climb",
            "climb_polish",
            "closed_loop_verification",
            "sweep_spec",
            "sweep_table",
            "execution",
            "robustness",
        ),
    ),
    (
        "plots",
        (
            "plots",
            "plots_workspace",
            "plots_singularity",
            "plots_grip",
            "plots_save",
            "analysis",
            "notebook",
            "scene",
            "animate",
            "viewer",
            "sweep",
            "sweep_plots",
            "plots_execution",
            "climb_plots",
        ),
    ),
    ("cli", ("cli", "cli_animate", "cli_execute", "cli_climb")),
]


def module_name(path: Path) -> str:
    rel = path.relative_to(PKG).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts = parts[:-1]
    return ".".join(parts)


def imports_of(path: Path) -> set[str]:
    """Package-internal modules imported anywhere in ``path`` (dotted, package-relative)."""
    me = module_name(path).split(".")
    pkg_parts = me if path.name == "__init__.py" else me[:-1]
    out: set[str] = set()
    tree = ast.parse(path.read_text())
    typing_only = {
        id(n)
        for block in ast.walk(tree)
        if isinstance(block, ast.If) and "TYPE_CHECKING" in ast.unparse(block.test)
        for stmt in block.body
        for n in ast.walk(stmt)
    }
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg_parts[: len(pkg_parts) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            elif node.module and node.module.startswith("kamambare_ocp"):
                mod = node.module[len("kamambare_ocp") :].lstrip(".")
            else:
                continue
            names = [a.name for a in node.names]
            for n in names:
                cand = f"{mod}.{n}" if mod else n
                out.add(cand if (PKG / (cand.replace(".", "/") + ".py")).exists() else mod)
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("kamambare_ocp."):
                    out.add(a.name[len("kamambare_ocp.") :])
    return {m for m in out if m and m != module_name(path)}


def graph() -> dict[str, set[str]]:
    mods = {module_name(p): p for p in PKG.rglob("*.py")}
    return {m: {i for i in imports_of(p) if i in mods} for m, p in mods.items()}


def layer(mod: str) -> int:
    head = mod.split(".")[0]
    for k, (_, prefixes) in enumerate(LAYERS):
        if head in prefixes:
            return k
    raise AssertionError(f"module {mod} is in no layer: add it to LAYERS")


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_every_module_has_a_layer() -> None:
    for m in graph():
        layer(m)


def test_no_import_cycle() -> None:
    found = cycles(graph())
    assert not found, f"import cycles: {found}"


def test_no_lower_layer_imports_a_higher_one() -> None:
    bad = [
        f"{m} ({LAYERS[layer(m)][0]}) imports {i} ({LAYERS[layer(i)][0]})"
        for m, deps in graph().items()
        for i in deps
        if layer(i) > layer(m)
    ]
    assert not bad, "\n".join(sorted(bad))


def test_the_solver_never_imports_matplotlib() -> None:
    top = [name for name, _ in LAYERS].index("replay")
    solver_side = [p for p in PKG.rglob("*.py") if layer(module_name(p)) <= top]
    for p in solver_side:
        src = p.read_text()
        assert "matplotlib" not in src, p


def test_the_checker_finds_a_cycle() -> None:
    """The cycle finder itself: a two-module cycle and a self-consistent chain."""
    assert cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_product_never_imports_the_paper_package() -> None:
    """The paper's closed forms (kamambare_ocp.paper) check the model in the tests only."""

    def in_paper(m: str) -> bool:
        return m == "paper" or m.startswith("paper.")

    users = [m for m, deps in graph().items() if not in_paper(m) and any(map(in_paper, deps))]
    assert not users, users


#: the modules and packages whose functions must fit on a screen (issue 10)
SHORT_FUNCTION_SCOPE = ("transcription.py", "stage_form.py", "mesh.py", "ocp", "stages", "replay")
MAX_FUNCTION_LINES = 80


def long_functions(paths: list[Path], limit: int, root: Path = PKG) -> list[str]:
    """``file:line name (n lines)`` of every function or method in ``paths`` longer than
    ``limit`` lines (from its ``def`` to its last line, docstring included), paths relative to
    ``root``."""
    out = []
    for p in paths:
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > limit:
                    out.append(f"{p.relative_to(root)}:{node.lineno} {node.name} ({n} lines)")
    return out


def test_no_function_of_the_core_and_the_stages_is_longer_than_80_lines() -> None:
    paths = [
        p
        for entry in SHORT_FUNCTION_SCOPE
        for p in ([PKG / entry] if entry.endswith(".py") else sorted((PKG / entry).rglob("*.py")))
    ]
    assert len(paths) > 10 and all(p.exists() for p in paths)
    long = long_functions(paths, MAX_FUNCTION_LINES)
    assert not long, "split these functions:\n" + "\n".join(long)


def test_the_length_check_finds_a_long_method(tmp_path: Path) -> None:
    """81 lines fail, 80 pass; methods count."""
    body80 = "\n".join(f"        x{k} = {k}" for k in range(79))
    src = tmp_path / "m.py"
    src.write_text(
        f"class A:\n    def ok(self):\n{body80}\n\n    def long(self):\n{body80}\n        y = 1\n"
    )
    assert long_functions([src], 80, tmp_path) == ["m.py:83 long (81 lines)"]
