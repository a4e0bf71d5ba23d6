"""An animated preview of a segmented drive: overlay frames, evenly sampled, as one GIF (imageio + Pillow).

The preview is built after the drive is segmented, from the overlay PNGs on disk (at most
``max_frames`` of them, shrunk to ``width`` px), so segmenting a long drive never holds more than
a handful of frames in memory. Written atomically.

Examples:
    >>> import tempfile, pathlib, numpy as np
    >>> from offroadlib.io import write_png
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> files = [write_png(d / f"{i}.png", np.full((20, 40, 3), 40 * i, np.uint8)) for i in range(4)]
    >>> p = write_preview(d / "p.gif", files, width=20)
    >>> import imageio.v3 as iio
    >>> iio.imread(p, index=None).shape
    (4, 10, 20, 3)
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ..io import atomic_path

__all__ = ["write_preview"]


def write_preview(path: str | Path, frames: Sequence[str | Path], max_frames: int = 120, width: int = 320,
                  fps: float = 8.0) -> Optional[Path]:
    """Write an animated GIF of up to ``max_frames`` evenly spaced image files ``frames``; None when empty."""
    import imageio.v3 as iio
    from PIL import Image

    files = [Path(f) for f in frames if Path(f).is_file()]
    if not files:
        return None
    pick = np.unique(np.linspace(0, len(files) - 1, min(max_frames, len(files))).round().astype(int))
    thumbs = []
    for i in pick:  # at most max_frames small thumbnails in memory
        with Image.open(files[i]) as im:
            im = im.convert("RGB")
            h = max(1, round(im.height * width / im.width))
            thumbs.append(np.asarray(im.resize((width, h), Image.BILINEAR)))
    path = Path(path)
    with atomic_path(path) as tmp:
        iio.imwrite(tmp, np.stack(thumbs), extension=".gif", duration=1000.0 / fps, loop=0)
    return path
