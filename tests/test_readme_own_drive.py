"""The README's "your own drive" commands, run exactly as written (tiny training settings appended to
``train``), on a tiny folder of frames with LabelMe polygons and on a tiny bag written by rosbags."""
from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bag_fixtures import write_bag

REPO = Path(__file__).resolve().parents[1]
# appended to the README's train line only: the same command in seconds
TINY_TRAIN = ["--set", "steps=4", "--set", "pretrain_steps=2", "--set", "pretrain_batch=4", "--set", "batch_size=4",
              "--set", "n_neg=2", "--set", "width=0.25", "--set", "dim=16", "--set", "frame_steps=2",
              "--set", "frame_width=64", "--set", "frame_dim=4", "--no-progress"]


def readme_commands(tag: str) -> list[list[str]]:
    """The ``python -m offroadlib`` lines of the README block after ``<!-- own-drive:TAG -->``."""
    text = (REPO / "README.md").read_text()
    block = re.search(rf"<!-- own-drive:{tag} -->\s*```bash\n(.*?)```", text, re.S)
    assert block, f"README has no own-drive:{tag} block"
    return [shlex.split(line) for line in block.group(1).splitlines() if line.strip()]


def _polygons(mask: np.ndarray, ignore) -> list[dict]:
    """LabelMe polygons a person could draw: the outline of each class's largest region (bottom half)."""
    from skimage.measure import approximate_polygon, find_contours, label, regionprops

    shapes = []
    h = mask.shape[0]
    for c in np.unique(mask[h // 2:]):
        if c in ignore:
            continue
        regions = label(mask == c)
        big = max(regionprops(regions), key=lambda r: r.area)
        if big.area < 150:
            continue
        contour = max(find_contours((regions == big.label).astype(float), 0.5), key=len)
        poly = approximate_polygon(contour, tolerance=1.0)[:, ::-1]   # (row, col) -> (x, y)
        shapes.append({"label": f"class{int(c)}", "shape_type": "polygon", "points": poly.tolist()})
    return shapes


def _run(argv: list[str], cwd: Path) -> str:
    assert argv[:3] == [".venv/bin/python", "-m", "offroadlib"], argv
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONWARNINGS="ignore")
    p = subprocess.run([sys.executable, *argv[1:]], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, f"{' '.join(argv)}\n{p.stdout}\n{p.stderr[-3000:]}"
    return p.stdout


@pytest.mark.slow
def test_readme_own_drive_commands(tiny_drive, tmp_path):
    from offroadlib.io import write_png
    from offroadlib.data.manifest import load_manifest

    from offroadlib.commands import train as train_cmd

    if "--profile" not in (train_cmd.__doc__ or ""):  # until issue 14's train --profile/--k lands on main
        pytest.skip("train has no --profile/--k yet (issue 14): the README's train line cannot run")
    man, _ = tiny_drive
    src = load_manifest(man)
    (tmp_path / "my_drive" / "labelme").mkdir(parents=True)
    for f in src.frames:  # the folder a user has: images, and LabelMe files drawn on some of them
        write_png(tmp_path / "my_drive" / "images" / f"{f.id}.png", src.load_image(f))
    for f in src.frames[::2]:
        (tmp_path / "my_drive" / "labelme" / f"{f.id}.json").write_text(json.dumps({
            "version": "5.4.1", "imagePath": f"../images/{f.id}.png", "imageData": None,
            "imageWidth": 160, "imageHeight": 96, "shapes": _polygons(src.load_mask(f), src.ignore_ids)}))
    write_bag(man, tmp_path / "my_drive.bag", ros=1)
    outs = []
    for argv in readme_commands("folder") + readme_commands("bag"):
        outs.append(_run(argv + (TINY_TRAIN if argv[3] == "train" else []), tmp_path))
    # the folder: frames renamed, LabelMe matched by original name, polygons became boxes
    anchored = load_manifest(tmp_path / "work" / "anchored.yaml")
    assert anchored.frames[0].id == f"images__{src.frames[0].id}"
    assert len(anchored.frames_with_anchors()) == 3 and "placed inside polygons" in outs[1]
    assert (tmp_path / "runs" / "my_drive" / "clusters" / "centres.npz").is_file() and "mean" in outs[3]
    seg = tmp_path / "runs" / "my_drive" / "segmentation"
    assert len(list((seg / "labels").glob("*.png"))) == len(src.frames) and (seg / "preview.gif").is_file()
    # the bag: frames at 5 Hz, segmented, mapped with LiDAR
    bag = load_manifest(tmp_path / "work" / "bag.yaml")
    assert len(bag.frames) == 3 and all(f.pose is not None and f.lidar for f in bag.frames)
    assert len(list((tmp_path / "runs" / "bag" / "segmentation" / "labels").glob("*.png"))) == 3
    mp = tmp_path / "runs" / "bag" / "map"
    for name in ("map.npz", "map_labels.png", "map_confidence.png", "map.ply", "local_map.npz", "map.json"):
        assert (mp / name).is_file(), name
    with np.load(mp / "map.npz") as z:
        assert "elevation" in z["layers"] and (~np.isnan(z["label"])).sum() > 20
