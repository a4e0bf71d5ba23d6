"""The import graph of ``offroadlib``, read with ``ast`` (every import statement, including those
deferred into functions): it has no cycle.

Edges: ``import offroadlib.x``, ``from .x import name`` (to ``x``, or to the submodule ``x.name``
when there is one), ``from . import x``. A parent package is not counted as imported by its modules
(Python runs ``__init__`` first, but only explicit imports can form a cycle of ours).
"""
from __future__ import annotations

import ast
import graphlib
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "offroadlib"


def module_name(path: Path, root: Path = PKG) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def modules(root: Path = PKG) -> dict[str, Path]:
    return {module_name(p, root): p for p in sorted(root.rglob("*.py"))}


def _resolve(name: str, known: dict[str, Path]) -> str | None:
    """The longest known module that ``name`` starts with (``a.b.c`` -> ``a.b`` if ``a.b.c`` is not a module)."""
    parts = name.split(".")
    while parts:
        cand = ".".join(parts)
        if cand in known:
            return cand
        parts.pop()
    return None


def import_graph(root: Path = PKG) -> dict[str, set[str]]:
    """Module -> the package modules it imports (any import statement anywhere in the file)."""
    known = modules(root)
    top = root.name
    graph: dict[str, set[str]] = {m: set() for m in known}
    for mod, path in known.items():
        is_pkg = path.name == "__init__.py"
        here = mod.split(".") if is_pkg else mod.split(".")[:-1]  # the package a relative import starts from
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names if a.name.split(".")[0] == top]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here[:len(here) - (node.level - 1)] if node.level > 1 else here
                    base_name = ".".join(base + ([node.module] if node.module else []))
                elif node.module and node.module.split(".")[0] == top:
                    base_name = node.module
                else:
                    continue
                targets = [f"{base_name}.{a.name}" if f"{base_name}.{a.name}" in known else base_name
                           for a in node.names]
            for t in targets:
                r = _resolve(t, known)
                if r is not None and r != mod:
                    graph[mod].add(r)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError as exc:
        return list(exc.args[1])
    return None


def test_graph_reader_sees_deferred_and_relative_imports(tmp_path):
    pkg = tmp_path / "offroadlib"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from .sub import b\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "b.py").write_text("from ..a import f\nimport offroadlib.c\n")
    (pkg / "c.py").write_text("from offroadlib import a\n")
    g = import_graph(pkg)
    assert g["offroadlib.a"] == {"offroadlib.sub.b"} and g["offroadlib.sub.b"] == {"offroadlib.a", "offroadlib.c"}
    assert find_cycle(g) is not None
    (pkg / "a.py").write_text("def f():\n    pass\n")
    assert find_cycle(import_graph(pkg)) is None


def test_offroadlib_has_no_import_cycle():
    g = import_graph()
    assert len(g) > 50  # the walk found the package
    cycle = find_cycle(g)
    assert cycle is None, "import cycle (deferred imports included): " + " -> ".join(cycle)
