"""Figures of the synthetic world for the README: ``python -m offroadlib.data.synth.figures OUT_DIR``.

Writes ``OUT_DIR/{A,B,C}.png``: three frames of each subset (top) with their ground-truth class masks
(bottom, in the manifest's display colours), and ``OUT_DIR/legend.png``.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from ...io import write_png
from ..manifest import load_manifest
from .generate import generate
from .styles import CLASSES

__all__ = ["subset_strip", "legend", "main"]


def subset_strip(subset: str, seed: int = 0, picks: tuple[int, ...] = (3, 16, 29), scale: int = 2,
                 width: int = 640, height: int = 360) -> np.ndarray:
    """``(2 * H / scale, len(picks) * W / scale, 3)`` uint8: frames of one subset over their masks."""
    with tempfile.TemporaryDirectory() as tmp:
        m = load_manifest(generate(subset, max(picks) + 1, seed, tmp, width=width, height=height, lidar=False,
                                   annotated_fraction=0.0, test_fraction=0.0, progress=False))
        pal = m.class_colors()
        cols = [np.concatenate([m.load_image(m.frames[i]), pal[m.load_mask(m.frames[i])]], 0) for i in picks]
    strip = np.concatenate(cols, 1)
    return strip[::scale, ::scale] if scale > 1 else strip


def legend(cell: int = 18) -> np.ndarray:
    """A colour key ``(cell * n, cell, 3)`` uint8, one swatch per class in ``CLASSES`` order (see README)."""
    return np.concatenate([np.full((cell, cell, 3), col, np.uint8) for _, _, col in CLASSES], 0)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0] if argv else "docs/synth")
    for s, seed in zip("ABC", (0, 1, 2)):
        write_png(out / f"{s}.png", subset_strip(s, seed))
    write_png(out / "legend.png", legend())
    print("wrote", ", ".join(str(out / f"{s}.png") for s in "ABC"), "and", out / "legend.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
