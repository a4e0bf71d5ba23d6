"""What each notebook needs from the data, and the one sentence that says why it is skipped.

A camera-only manifest (images and anchors, no intrinsics, no LiDAR) still runs every notebook that
needs only images and anchors; the notebooks that project labels into the world are skipped, each
with one sentence in the log, the run's ``state.json`` and the report's notebook table.

Examples:
    >>> from offroadlib.data.manifest import Manifest
    >>> from offroadlib.data.records import Calibration, Frame
    >>> m = Manifest(dataset="x", calibration=Calibration(image_size=(8, 8)), frames=[Frame(id="0", image="a.png")])
    >>> skip_reason("05_lidar_analysis", m)
    'the data has no camera intrinsics (calibration.K) and no LiDAR scans (frame.lidar)'
    >>> skip_reason("03_clustering", m) is None
    True
"""
from __future__ import annotations

from typing import Optional

from ..data.manifest import Manifest

__all__ = ["NEEDS", "missing", "skip_reason"]

# notebook -> what it cannot run without (pose-less drives still map: one ego-centred frame)
NEEDS: dict[str, tuple[str, ...]] = {"05_lidar_analysis": ("intrinsics", "lidar"), "06_mapping": ("intrinsics",)}
_WHAT = {"intrinsics": "camera intrinsics (calibration.K)", "lidar": "LiDAR scans (frame.lidar)"}


def missing(m: Manifest) -> set[str]:
    """The needs of :data:`NEEDS` that manifest ``m`` cannot meet."""
    gaps = set()
    if m.calibration.K is None:
        gaps.add("intrinsics")
    if not any(f.lidar for f in m.frames):
        gaps.add("lidar")
    return gaps


def skip_reason(name: str, m: Manifest) -> Optional[str]:
    """Why notebook ``name`` cannot run on ``m`` (one sentence), or None when it can."""
    lacks = [n for n in NEEDS.get(name, ()) if n in missing(m)]
    return "the data has no " + " and no ".join(_WHAT[n] for n in lacks) if lacks else None
