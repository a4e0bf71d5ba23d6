"""What a study run reads before it starts: a profile (``offroadlib/profiles/<name>.yaml``: ``data``, how
to generate the synthetic subsets, and ``parameters``, plain values for the notebooks), its
``--set key=value`` overrides, and the numbered notebooks with the parameters their ``parameters``
cells declare. :mod:`offroadlib.study.runner` runs them.
"""
from __future__ import annotations

import ast
import json
from importlib import resources
from pathlib import Path
from typing import Any, Iterable

from ..errors import fail
from ..io import read_yaml
from ..overrides import parse_set

__all__ = ["REPO_ROOT", "DEFAULT_NOTEBOOKS", "PROFILES", "INJECTED", "load_profile", "apply_overrides",
           "notebook_parameters", "discover_notebooks"]

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_NOTEBOOKS = REPO_ROOT / "notebooks"
PROFILES = ("quick", "paper", "tiny", "real")
INJECTED = ("run_dir", "manifests")  # parameters the runner sets itself


def load_profile(name: str) -> dict[str, Any]:
    """Load profile ``name`` (quick, paper, tiny) or a YAML file path.

    Returns:
        ``{"name", "description", "data": {...}, "parameters": {...}}``.
    Raises:
        OffroadError: unknown profile, or a file without a ``parameters`` mapping.
    Examples:
        >>> p = load_profile("tiny")
        >>> p["name"], isinstance(p["parameters"]["seed"], int)
        ('tiny', True)
    """
    path = Path(name)
    if name in PROFILES:
        path = Path(str(resources.files("offroadlib") / "profiles" / f"{name}.yaml"))
    elif not path.is_file():
        raise fail(f"unknown profile '{name}' (choose from {', '.join(PROFILES)} or give a YAML file)")
    prof = read_yaml(path) or {}
    if not isinstance(prof.get("parameters"), dict):
        raise fail("profile has no 'parameters' mapping", path)
    prof.setdefault("name", path.stem)
    prof.setdefault("data", {})
    return prof


def apply_overrides(profile: dict[str, Any], sets: Iterable[str]) -> dict[str, Any]:
    """Return a copy of ``profile`` with ``key=value`` overrides applied.

    ``key`` is a parameter name, or ``data.<key>[.<key>...]`` for the data section. Values are
    parsed by :func:`offroadlib.overrides.parse_set` (``steps=20`` -> int, ``lr=1e-3`` -> float,
    ``x=[1, 2]`` -> list).

    Raises:
        OffroadError: a malformed item or a key the profile does not have (the error names it).
    Examples:
        >>> p = {"parameters": {"steps": 10, "K": 6}, "data": {"width": 320}}
        >>> q = apply_overrides(p, ["steps=20", "data.width=160"])
        >>> q["parameters"]["steps"], q["data"]["width"], p["parameters"]["steps"]
        (20, 160, 10)
    """
    out = json.loads(json.dumps(profile))
    for item in sets:
        key, value = parse_set(item)
        parts = key.split(".")
        node = out["parameters"]
        if parts[0] == "data" and len(parts) > 1:
            node, parts = out["data"], parts[1:]
        for p in parts[:-1]:
            if not isinstance(node, dict) or p not in node:
                raise fail(f"--set: unknown key '{key}'")
            node = node[p]
        if not isinstance(node, dict) or parts[-1] not in node:
            known = ", ".join(sorted(out["parameters"]))
            raise fail(f"--set: unknown key '{key}' (parameters: {known}; or data.<key>)")
        node[parts[-1]] = value
    return out


def notebook_parameters(path: str | Path) -> dict[str, Any]:
    """Names and default values declared in a notebook's ``parameters``-tagged cell.

    Raises:
        OffroadError: no parameters cell, or a value that is not a plain literal.
    """
    import nbformat

    path = Path(path)
    nb = nbformat.read(path, as_version=4)
    cells = [c for c in nb.cells if c.cell_type == "code" and "parameters" in c.get("metadata", {}).get("tags", [])]
    if not cells:
        raise fail("notebook has no cell tagged 'parameters'", path)
    params = {}
    for node in ast.parse(cells[0].source).body:
        if not (isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name)):
            raise fail(f"parameters cell line {node.lineno}: only 'name = literal' lines are allowed", path)
        try:
            params[node.targets[0].id] = ast.literal_eval(node.value)
        except ValueError:
            raise fail(f"parameters cell line {node.lineno}: '{node.targets[0].id}' is not a plain value", path) from None
    return params


def discover_notebooks(folder: str | Path) -> list[Path]:
    """The numbered notebooks ``NN_name.ipynb`` of ``folder``, in order."""
    folder = Path(folder)
    found = sorted(p for p in folder.glob("[0-9][0-9]_*.ipynb") if not p.name.startswith("."))
    if not found:
        raise fail("no numbered notebooks (NN_name.ipynb) found", folder)
    return found
