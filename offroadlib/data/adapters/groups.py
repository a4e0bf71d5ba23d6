"""Class grouping: fine dataset classes -> traversability groups (shipped table, user-overridable).

The shipped table (``offroadlib/data/class_groups.yaml``) has six groups: smooth surface, loose
ground, grass, vegetation, obstacle, water; void and sky are ignored. ``K = 6`` clusters can then
be scored against groups instead of RUGD's 25 / RELLIS' 20 classes.

Examples:
    >>> import numpy as np
    >>> from offroadlib.data.records import ClassInfo
    >>> t = load_groups()
    >>> cls = [ClassInfo(id=0, name="void", color=(0, 0, 0)), ClassInfo(id=3, name="Grass", color=(0, 1, 0)),
    ...        ClassInfo(id=14, name="rock-bed", color=(1, 1, 0))]
    >>> gm = t.map_for(cls)
    >>> dict(gm), gm.ignored
    ({0: 255, 3: 2, 14: 4}, [0])
    >>> gm.apply(np.array([[0, 3], [14, 3]])).tolist()
    [[255, 2], [4, 2]]
"""
from __future__ import annotations

import re
from importlib import resources
from pathlib import Path
from typing import Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ...errors import OffroadError, fail
from ...io import read_yaml
from ..records import ClassInfo

__all__ = ["Group", "GroupTable", "GroupMap", "load_groups", "normalise_name", "grouped_manifest", "DEFAULT_TABLE"]

DEFAULT_TABLE = "class_groups.yaml"


def normalise_name(name: str) -> str:
    """Lower-case, runs of non-alphanumerics -> ``_``, stripped: ``'Rock-Bed '`` -> ``'rock_bed'``."""
    return re.sub(r"[^0-9a-z]+", "_", name.strip().lower()).strip("_")


class Group(BaseModel):
    model_config = ConfigDict(extra="forbid")
    id: int = Field(ge=0, le=254)
    name: str
    color: tuple[int, int, int]
    classes: list[str]


class GroupMap(dict):
    """``{class_id: group_id}`` (ignored classes -> ``ignore_id``) plus ``ignored`` class ids and
    a vectorised ``apply``."""

    def __init__(self, mapping: dict[int, int], ignored: list[int], ignore_id: int):
        super().__init__(mapping)
        self.ignored = sorted(ignored)
        self.ignore_id = int(ignore_id)
        n = max(mapping, default=0) + 1
        self.lut = np.full(n, -1, np.int32)
        self.lut[list(mapping)] = list(mapping.values())

    def apply(self, mask: np.ndarray, source: Optional[str] = None) -> np.ndarray:
        """Grouped mask ``(H, W)`` int32 of a class mask ``(H, W)`` (one LUT gather).

        Raises:
            OffroadError: the mask holds ids outside the class table (listed).
        """
        m = np.asarray(mask)
        if m.size == 0:
            return m.astype(np.int32)
        bad_range = (m < 0) | (m >= self.lut.size)
        out = self.lut[np.where(bad_range, 0, m)]
        bad = bad_range | (out < 0)
        if bad.any():
            ids = np.unique(m[bad]).tolist()
            raise fail(f"mask holds class ids {ids[:20]} that the class table does not list", source, None, "mask")
        return out.astype(np.int32)

    def apply_labels(self, labels: np.ndarray, source: Optional[str] = None) -> np.ndarray:
        """Grouped per-point labels ``(N,)`` int32 (same rule as :meth:`apply`)."""
        return self.apply(np.asarray(labels).reshape(-1), source).reshape(np.shape(labels))


class GroupTable(BaseModel):
    """A grouping table: ``groups`` (id, name, colour, member class names) and ``ignore`` names."""

    model_config = ConfigDict(extra="forbid")
    version: int = 1
    ignore_id: int = Field(default=255, ge=0, le=65535)
    ignore: list[str] = Field(default_factory=list)
    groups: list[Group]
    source: Optional[str] = Field(default=None, exclude=True)

    def lookup(self) -> dict[str, int]:
        """``{normalised class name: group id}``, ignored names map to ``ignore_id``; a group's own
        name maps to itself (so an already grouped manifest groups to itself)."""
        out: dict[str, int] = {normalise_name(n): self.ignore_id for n in self.ignore}
        for g in self.groups:
            out[normalise_name(g.name)] = g.id
        for g in self.groups:
            for n in g.classes:
                out[normalise_name(n)] = g.id
        return out

    def _group_of(self, name: str, table: dict[str, int]) -> Optional[int]:
        key = normalise_name(name)
        if key in table:
            return table[key]
        hits = {table[normalise_name(p)] for p in name.split("/") if normalise_name(p) in table}
        if len(hits) == 1:
            return hits.pop()
        if len(hits) > 1:
            raise fail(f"class '{name}' matches several groups ({sorted(hits)}) through its '/'-parts", self.source)
        return None

    def map_for(self, dataset_classes: list[ClassInfo]) -> GroupMap:
        """Map a dataset's classes to groups.

        Args:
            dataset_classes: the manifest's ``classes``.
        Returns:
            :class:`GroupMap` ``{class_id: group_id}`` (ignored classes -> ``ignore_id``), with
            ``.ignored`` (class ids) and ``.apply(mask)``.
        Raises:
            OffroadError: listing every class name the table does not know.
        """
        if not dataset_classes:
            raise fail("the dataset has no class table to group", self.source)
        table = self.lookup()
        mapping, ignored, unknown = {}, [], []
        for c in dataset_classes:
            g = self._group_of(c.name, table)
            if g is None:
                unknown.append(f"{c.id} '{c.name}'")
                continue
            mapping[c.id] = g
            if g == self.ignore_id:
                ignored.append(c.id)
        if unknown:
            raise fail(f"classes not in the grouping table: {', '.join(unknown)} (add them to a group or to "
                       "'ignore' in your own table and pass it with --groups FILE)", self.source)
        return GroupMap(mapping, ignored, self.ignore_id)

    def apply(self, mask: np.ndarray, dataset_classes: list[ClassInfo]) -> np.ndarray:
        """Grouped mask ``(H, W)`` int32 of a class mask; see :meth:`map_for`."""
        return self.map_for(dataset_classes).apply(mask)

    def group_classes(self) -> list[ClassInfo]:
        """The groups as a manifest class table (id, name, colour)."""
        return [ClassInfo(id=g.id, name=g.name, color=g.color) for g in self.groups]


def load_groups(path: Optional[str | Path] = None) -> GroupTable:
    """Load a grouping table (the shipped one when ``path`` is None).

    Raises:
        OffroadError: malformed table, duplicate group ids, a class in two groups.
    """
    if path is None:
        src = resources.files("offroadlib") / "data" / DEFAULT_TABLE
        path = Path(str(src))
    path = Path(path)
    raw = read_yaml(path)
    try:
        t = GroupTable.model_validate(raw)
    except ValidationError as exc:
        e = exc.errors()[0]
        raise fail(e["msg"].removeprefix("Value error, "), path, None, ".".join(str(p) for p in e["loc"])) from None
    t.source = str(path)
    ids = [g.id for g in t.groups]
    if len(set(ids)) != len(ids) or t.ignore_id in ids:
        raise fail(f"group ids must be unique and differ from ignore_id {t.ignore_id}, got {ids}", path, None, "groups")
    seen: dict[str, str] = {normalise_name(n): "ignore" for n in t.ignore}
    for g in t.groups:
        for n in g.classes:
            k = normalise_name(n)
            if k in seen and seen[k] != g.name:
                raise fail(f"class '{n}' is listed twice (in '{seen[k]}' and '{g.name}')", path, None, "groups")
            seen[k] = g.name
    return t


def grouped_manifest(manifest, table: Optional[GroupTable], out: str | Path):
    """Write a grouped copy of ``manifest`` for scoring: masks (and LiDAR labels) rewritten as group
    ids, ``classes`` = the groups, ``ignore_ids`` = ``[table.ignore_id]``.

    Files the new manifest can reach by a relative path (inside its folder) are referenced in place;
    others are hard-linked or copied into its data folder (see :mod:`offroadlib.data.adapters._common`).

    Args:
        manifest: a loaded :class:`~offroadlib.data.manifest.Manifest`.
        table: a :class:`GroupTable` (None: the shipped one).
        out: manifest path (``.yaml``) or folder.
    Returns:
        The new manifest, reloaded (validated).
    """
    from ...io import write_png
    from ._common import output_layout, staged_output, write_manifest
    from ._common import place_file

    table = table or load_groups()
    if not manifest.classes:
        raise fail("the manifest has no class table (no masks to group)", manifest.path, None, "classes")
    gm = table.map_for(manifest.classes)
    lay = output_layout(out)
    if lay.manifest.resolve() == manifest.path:
        raise fail("the grouped manifest must not overwrite its source", lay.manifest)
    new = manifest.model_copy(deep=True)
    new.classes = table.group_classes()
    new.ignore_ids = [table.ignore_id]

    root, data = lay.root.resolve(), lay.data.resolve()

    def ref(stage: Path, rel: str, kind: str, fid: str) -> str:
        src = manifest.resolve(rel)
        # reusable in place: inside the new manifest's folder, and not inside its data folder
        # (which the staged output replaces), unless data folder and manifest folder are one
        if src.is_relative_to(root) and (data == root or not src.is_relative_to(data)):
            return Path(os_relpath(src, root)).as_posix()
        dest = Path(kind) / f"{fid}{src.suffix}"
        place_file(src, stage / dest)
        return lay.rel(lay.data / dest)

    with staged_output(lay) as stage:
        for f, g in zip(manifest.frames, new.frames):
            g.image = ref(stage, f.image, "images", f.id)
            if f.lidar:
                g.lidar = ref(stage, f.lidar, "lidar", f.id)
            if f.depth:
                g.depth.path = ref(stage, f.depth.path, "depth", f.id)
            if f.mask:
                dest = Path("masks") / f"{f.id}.png"
                (stage / dest).parent.mkdir(parents=True, exist_ok=True)
                grouped = gm.apply(manifest.load_mask(f), f"{manifest.path}: frame '{f.id}'")
                write_png(stage / dest, grouped.astype(np.uint8 if table.ignore_id < 256 else np.uint16))
                g.mask = lay.rel(lay.data / dest)
            if f.lidar_labels:
                dest = Path("lidar_labels") / f"{f.id}.npy"
                (stage / dest).parent.mkdir(parents=True, exist_ok=True)
                lab = gm.apply_labels(manifest.load_lidar_labels(f), f"{manifest.path}: frame '{f.id}'")
                np.save(stage / dest, lab.astype(np.int32))
                g.lidar_labels = lay.rel(lay.data / dest)
    return write_manifest(new, lay)


def os_relpath(a: Path, b: Path) -> str:
    import os

    return os.path.relpath(a, b)
