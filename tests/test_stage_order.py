"""Imports run one way through the pipeline's stages: a module imports its own stage, earlier stages
and the core helpers, never a later stage (deferred imports counted, read with ``ast``); every stage
is a package with a docstring, and no module is over 300 lines.
"""
from __future__ import annotations

import ast

from test_import_graph import PKG, import_graph

# the stages in the order the notebooks walk; "core" = the top-level helper modules
STAGES = ("core", "data", "method", "inference", "evaluation", "mapping", "benches", "study", "commands")


def stage_of(module: str) -> str | None:
    """Stage of ``offroadlib.<stage>.<...>``; ``core`` for a top-level module; None for the root package."""
    parts = module.split(".")
    if len(parts) == 1:
        return None  # offroadlib/__init__.py re-exports the public API from any stage
    return parts[1] if parts[1] in STAGES else "core"


def violations(graph: dict[str, set[str]]) -> list[str]:
    rank = {s: i for i, s in enumerate(STAGES)}
    out = []
    for mod, deps in sorted(graph.items()):
        s = stage_of(mod)
        if s is None:
            continue
        for d in sorted(deps):
            t = stage_of(d)
            if t is not None and rank[t] > rank[s]:
                out.append(f"{mod} ({s}) imports {d} ({t})")
    return out


def test_stage_rule_catches_a_backward_import():
    g = {"offroadlib.data.manifest": {"offroadlib.method.train"}, "offroadlib.method.train": {"offroadlib.io"},
         "offroadlib.io": set(), "offroadlib": {"offroadlib.method.train"}}
    assert violations(g) == ["offroadlib.data.manifest (data) imports offroadlib.method.train (method)"]


def test_imports_run_one_way_through_the_stages():
    bad = violations(import_graph())
    assert not bad, "a stage imports a later one:\n" + "\n".join(bad)


def test_every_stage_is_a_documented_package():
    for stage in STAGES[1:]:
        init = PKG / stage / "__init__.py"
        assert init.is_file(), f"no package {stage}/"
        assert ast.get_docstring(ast.parse(init.read_text())), f"{stage}/__init__.py has no docstring"


def test_no_module_is_over_300_lines():
    long = {str(p.relative_to(PKG)): n for p in PKG.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 300}
    assert not long, f"modules over 300 lines (split them along their seams): {long}"
