"""The README's own-drive figure from a `segment` folder and a `map` folder:

    python docs/experiments/own_drive_figure.py SEGMENTATION MAP FRAME_ID docs/figures/own_drive.png

Panels: the overlay of one frame, its label PNG, the drive's map (cropped to the mapped cells), the
map's confidence and the ego-centred local map of the last frame."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def main(seg: str, mp: str, frame: str, out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    from offroadlib.mapping.grid_layers import load_layers
    from offroadlib.plots import colorize, save_figure
    from offroadlib.io import read_json
    from offroadlib.inference.segment_drive import read_label_png

    seg, mp = Path(seg), Path(mp)
    pal = np.asarray(read_json(seg / "segmentation.json")["palette"], np.uint8)
    ov = next((seg / "overlay").glob(f"{frame}.*"))
    lab = read_label_png(seg / "labels" / f"{frame}.png")
    layers, grid, meta = load_layers(mp / "map.npz")
    local, _, _ = load_layers(mp / "local_map.npz")
    known = ~np.isnan(layers["label"])
    rows, cols = np.flatnonzero(known.any(1)), np.flatnonzero(known.any(0))
    crop = (slice(max(0, rows[0] - 4), rows[-1] + 5), slice(max(0, cols[0] - 4), cols[-1] + 5))
    white = (255, 255, 255)
    maplab = np.where(known, layers["label"], -1).astype(int)[crop]
    fig, ax = plt.subplots(1, 5, figsize=(19, 3.2), gridspec_kw={"width_ratios": [1.6, 1.6, 2.2, 2.2, 1]})
    ax[0].imshow(Image.open(ov))
    ax[0].set_title(f"overlay/{ov.name}")
    ax[1].imshow(colorize(lab, pal, white))
    ax[1].set_title(f"labels/{frame}.png (white: not segmented)")
    ax[2].imshow(colorize(maplab, pal, white), origin="lower")
    ax[2].set_title(f"map.npz 'label' ({str(meta['mode'])} mode, {float(meta['resolution']):g} m cells)")
    im = ax[3].imshow(np.where(known, layers["confidence"], np.nan)[crop], origin="lower", vmin=0, vmax=1, cmap="viridis")
    fig.colorbar(im, ax=ax[3], fraction=0.03)
    ax[3].set_title("'confidence' (votes of the label / all votes)")
    ll = np.where(np.isnan(local["label"]), -1, local["label"]).astype(int)
    ax[4].imshow(colorize(ll, pal, white), origin="lower")
    ax[4].set_title("local_map.npz")
    for a in ax:
        a.set_xticks([])
        a.set_yticks([])
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:5])
