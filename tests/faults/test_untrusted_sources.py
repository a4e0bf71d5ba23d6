"""Untrusted files, checked in the source: nothing in ``offroadlib/`` may unpickle, load YAML unsafely,
``torch.load`` without ``weights_only=True``, ``np.load`` with ``allow_pickle=True``, ``eval``/``exec``,
or extract archives (which could write outside the run folder). An AST scan, so a new unsafe call fails here."""
from __future__ import annotations

import ast
from pathlib import Path

from .faultkit import REPO

PKG = REPO / "offroadlib"


def _name(node: ast.AST) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{_name(node.value)}.{node.attr}"
    return ""


def _kw(call: ast.Call, name: str):
    for k in call.keywords:
        if k.arg == name:
            return k.value
    return None


def unsafe_calls(source: str, filename: str = "<src>") -> list[str]:
    """``file:line: reason`` for every unsafe call in ``source``."""
    out = []
    for node in ast.walk(ast.parse(source, filename)):
        if not isinstance(node, ast.Call):
            continue
        n = _name(node.func)
        last = n.rsplit(".", 1)[-1]
        where = f"{filename}:{node.lineno}"
        if n in ("pickle.load", "pickle.loads", "cPickle.load", "dill.load", "joblib.load", "marshal.loads"):
            out.append(f"{where}: {n} unpickles")
        elif n in ("yaml.load", "yaml.unsafe_load", "yaml.full_load", "yaml.load_all", "yaml.unsafe_load_all"):
            loader = _kw(node, "Loader")
            if loader is None or "Safe" not in _name(loader):
                out.append(f"{where}: {n} without a SafeLoader")
        elif n == "torch.load":
            wo = _kw(node, "weights_only")
            if not (isinstance(wo, ast.Constant) and wo.value is True):
                out.append(f"{where}: torch.load without weights_only=True")
        elif last == "load" and n.split(".")[0] in ("np", "numpy"):
            ap = _kw(node, "allow_pickle")
            if isinstance(ap, ast.Constant) and ap.value is True:
                out.append(f"{where}: np.load(allow_pickle=True)")
        elif n in ("eval", "exec"):
            out.append(f"{where}: {n}")
        elif last in ("extractall", "unpack_archive"):
            out.append(f"{where}: {n} extracts an archive")
    return out


def test_scanner_catches_unsafe_calls():
    """The scanner itself, on known-bad and known-good snippets (so a pass below means something)."""
    bad = ("import pickle, yaml, torch, numpy as np\npickle.loads(b)\nyaml.load(s)\nyaml.load(s, Loader=yaml.Loader)\n"
           "torch.load(p)\ntorch.load(p, weights_only=False)\nnp.load(p, allow_pickle=True)\neval('1')\nt.extractall('.')\n")
    assert len(unsafe_calls(bad)) == 8
    good = ("yaml.safe_load(s)\nyaml.load(s, Loader=yaml.SafeLoader)\ntorch.load(p, weights_only=True)\n"
            "np.load(p, allow_pickle=False)\nnp.load(p)\n")
    assert unsafe_calls(good) == []


def test_library_has_no_unsafe_loads():
    files = sorted(PKG.rglob("*.py"))
    assert len(files) > 20
    found = [u for f in files for u in unsafe_calls(f.read_text(encoding="utf-8"), str(f.relative_to(REPO)))]
    assert found == [], "unsafe loads in the library:\n" + "\n".join(found)
