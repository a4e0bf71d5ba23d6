"""Imports run one way through the pipeline's stages: a module imports its own stage, earlier stages
and the core helpers, never a later stage (deferred imports counted, read with ``ast``).

Skipped, with the reason, until the stage layout exists (``python tools/relayout.py`` applies it).
"""
from __future__ import annotations

import pytest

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
    if not (PKG / "method").is_dir():
        pytest.skip("the stage-package layout is not applied yet (python tools/relayout.py applies it)")
    bad = violations(import_graph())
    assert not bad, "a stage imports a later one:\n" + "\n".join(bad)
