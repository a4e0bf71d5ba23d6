"""The README's real-drives figure: `segment` folders of drives the model never saw, a few frames each.

    python docs/experiments/real_drive_figure.py OUT.png NAME=SEGMENTATION [NAME=SEGMENTATION ...] [--frames 3]

Each row is one drive: the frames spread evenly over its `segment` folder (``overlay/``, in frame order as
``segmentation.json`` lists them), beside the image itself. The clusters are those of the model's run folder
(K-means on its training anchors), so one colour is one cluster in every row."""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main(argv=None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    from offroadlib.io import read_json

    p = argparse.ArgumentParser()
    p.add_argument("out")
    p.add_argument("drives", nargs="+", help="NAME=SEGMENTATION_FOLDER")
    p.add_argument("--frames", type=int, default=3)
    a = p.parse_args(argv)
    rows = [d.split("=", 1) for d in a.drives]
    fig, ax = plt.subplots(len(rows), a.frames, figsize=(4.2 * a.frames, 2.6 * len(rows)), squeeze=False)
    for r, (name, seg) in enumerate(rows):
        seg = Path(seg)
        ids = list(read_json(seg / "segmentation.json")["frames"])  # frame id -> record, in frame order
        pick = [ids[i] for i in np.linspace(0, len(ids) - 1, a.frames).round().astype(int)]
        for c, fid in enumerate(pick):
            ov = next((seg / "overlay").glob(f"{fid}.*"))
            ax[r, c].imshow(Image.open(ov))
            ax[r, c].set_title(f"{name}: {fid}", fontsize=9)
            ax[r, c].set_xticks([])
            ax[r, c].set_yticks([])
    fig.tight_layout()
    fig.savefig(a.out, dpi=70)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
