"""Dataset adapters (RUGD, RELLIS-3D, ORFD, plain folders), class grouping and anchor import.

Each adapter turns a dataset folder into a manifest (:mod:`offroadlib.data.manifest`); see
:mod:`offroadlib.data.adapters._common` for where files go. Heavy modules are imported lazily.
"""
from __future__ import annotations

from .groups import GroupMap, GroupTable, grouped_manifest, load_groups, normalise_name

__all__ = ["GroupMap", "GroupTable", "grouped_manifest", "load_groups", "normalise_name",
           "import_rugd", "import_rellis3d", "import_orfd", "import_folder"]


def __getattr__(name: str):
    mods = {"import_rugd": "rugd", "import_rellis3d": "rellis3d", "import_orfd": "orfd", "import_folder": "folder"}
    if name in mods:
        import importlib

        return getattr(importlib.import_module(f".{mods[name]}", __name__), name)
    raise AttributeError(name)
