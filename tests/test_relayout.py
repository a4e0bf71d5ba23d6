"""tools/relayout.py, the stage-layout codemod: its table covers offroadlib, and its rewrites of
imports and references are right (the full run is checked on a scratch worktree: see its docstring)."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("relayout", ROOT / "tools" / "relayout.py")
relayout = importlib.util.module_from_spec(spec)
spec.loader.exec_module(relayout)


def test_every_module_is_mapped_or_kept():
    if (ROOT / "offroadlib" / "method").is_dir():
        pytest.skip("the layout is applied: the table has done its work")
    assert relayout.check_table(relayout.modules()) == []
    relayout.plan()  # every MOVES entry exists


def test_an_unknown_module_fails_loudly():
    mods = {"offroadlib": Path("x"), "offroadlib.manifest": Path("x"), "offroadlib.not_a_module_yet": Path("x")}
    assert relayout.check_table(mods) == ["not_a_module_yet"]


def test_remap_and_text_rewrites():
    assert relayout.remap("offroadlib.mapping.SemanticMap") == "offroadlib.mapping.bev.SemanticMap"
    assert relayout.remap("offroadlib.adapters.rugd") == "offroadlib.data.adapters.rugd"
    assert relayout.remap("offroadlib.io") == "offroadlib.io"
    text = ("from offroadlib.segment_drive import x; offroadlib.segment.segment_exact; "
            "see offroadlib/mapping.py and offroadlib/adapters/rugd.py; offroadlib.commands.train")
    assert relayout.rewrite_text(text) == (
        "from offroadlib.inference.segment_drive import x; offroadlib.inference.segment.segment_exact; "
        "see offroadlib/mapping/bev.py and offroadlib/data/adapters/rugd.py; offroadlib.commands.train")


def test_relative_imports_follow_both_ends():
    known = {"offroadlib", "offroadlib.io", "offroadlib.manifest", "offroadlib.geometry", "offroadlib.mapping",
             "offroadlib.study", "offroadlib.study.pipeline", "offroadlib.synth", "offroadlib.synth.rig",
             "offroadlib.synth.generate", "offroadlib.plots"}
    src = ("from .io import read_json\n"
           "from .geometry import CameraModel\n"
           "def f():\n    from .mapping import BevGrid  # deferred\n")
    out = relayout.rewrite_imports(src, "offroadlib.lidar", ROOT / "offroadlib" / "lidar.py", known)
    assert out.splitlines() == ["from ..io import read_json", "from .geometry import CameraModel", "def f():",
                                "    from .bev import BevGrid  # deferred"]
    src = "from .. import plots\nfrom ..manifest import Manifest\nfrom . import pipeline\n"
    out = relayout.rewrite_imports(src, "offroadlib.study.report", ROOT / "offroadlib" / "study" / "report.py", known)
    assert out.splitlines() == ["from .. import plots", "from ..data.manifest import Manifest", "from . import pipeline"]
    out = relayout.rewrite_imports("from . import rig\n", "offroadlib.synth.generate",
                                   ROOT / "offroadlib" / "synth" / "generate.py", known)
    assert out == "from . import rig\n"
    out = relayout.rewrite_imports("from offroadlib import geometry as g, mapping, plots\n", "tests.x",
                                   ROOT / "tests" / "x.py", known)
    assert out.splitlines() == ["from offroadlib.mapping import geometry as g, bev as mapping",
                                "from offroadlib import plots"]
