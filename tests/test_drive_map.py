"""``map``: layered BEV map of a segmented drive, grid_map layout, PNG/PLY, local map, partial data."""
from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from offroadlib.cli import main
from offroadlib.mapping.grid_layers import LayeredMap, grid_map_message, load_layers, save_layers
from offroadlib.mapping.bev import BevGrid



@pytest.fixture(scope="module")
def segmented(tiny_drive, tmp_path_factory):
    man, run = tiny_drive
    out = tmp_path_factory.mktemp("seg") / "seg"
    assert main(["segment", "--model", str(run), "--manifest", str(man), "--out", str(out), "--no-progress",
                 "--distill-steps", "5", "--no-preview"]) == 0
    return man, out


def test_grid_map_layout_puts_a_point_where_grid_map_expects_it(tmp_path):
    g = BevGrid((4.0, 2.0), 1.0, (10.0, 20.0))          # x 10..14 (W=4), y 20..22 (H=2)
    lm = LayeredMap(g, 2)
    lm.semantic.add_points(np.array([[13.5, 20.5]]), np.array([1]))   # cell col 3 (max x), row 0 (min y)
    lm.add_heights(np.array([[13.5, 20.5, 2.0], [13.6, 20.4, 4.0]]))
    p = save_layers(tmp_path / "m.npz", lm.layers(), g)
    with np.load(p) as z:
        lab = z["label"]
        assert lab.shape == (4, 2)                       # (size_x, size_y)
        # grid_map index (i, j): i grows towards -x, j towards -y; (0, 0) = +x/+y corner
        assert lab[0, 1] == 1 and np.isnan(lab).sum() == 7
        assert z["elevation"][0, 1] == 3.0 and z["elevation_variance"][0, 1] == 1.0 and z["point_count"][0, 1] == 2
        np.testing.assert_allclose(z["position"], [12.0, 21.0])
    layers, grid, meta = load_layers(p)
    assert layers["label"][0, 3] == 1 and grid.shape == (2, 4)
    msg = grid_map_message(lm.layers(), g)
    assert msg["info"]["length_x"] == 4.0 and msg["layers"][:2] == ["label", "confidence"]
    d = msg["data"][0]
    assert d["layout"]["dim"][0]["label"] == "column_index" and d["layout"]["dim"][0]["size"] == 2
    # column-major (size_x, size_y): element (i, j) at j * size_x + i
    assert d["data"][1 * 4 + 0] == 1


def test_flat_and_lidar_maps(segmented, tmp_path, capsys):
    man, seg = segmented
    for mode in ("flat", "lidar"):
        out = tmp_path / mode
        assert main(["map", "--manifest", str(man), "--segmentation", str(seg), "--out", str(out), "--mode", mode,
                     "--cell", "0.5", "--no-progress"]) == 0
        layers, grid, meta = load_layers(out / "map.npz")
        assert list(layers)[:2] == ["label", "confidence"] and "votes_3" in layers and "elevation" in layers
        known = ~np.isnan(layers["label"])
        assert known.sum() > 50
        votes = np.stack([layers[f"votes_{k}"] for k in range(4)], -1)
        np.testing.assert_array_equal(votes[known].argmax(-1), layers["label"][known])
        assert np.all(layers["confidence"][known] >= 0.25) and str(meta["frame_id"]) == "world"
        ok = ~np.isnan(layers["elevation"])
        assert np.all(layers["point_count"][ok] > 0) and abs(np.nanmedian(layers["elevation"])) < 3
        import open3d as o3d

        assert len(o3d.io.read_point_cloud(str(out / "map.ply")).points) == known.sum()
        local, lgrid, lmeta = load_layers(out / "local_map.npz")
        assert lgrid.shape == (40, 40) and str(lmeta["frame_id"]) == "base_link"
        assert (out / "map_labels.png").is_file() and json.loads((out / "map.json").read_text())["frames"] == 6


def test_camera_only_and_unposed(segmented, tmp_path, capsys):
    man, seg = segmented
    doc = yaml.safe_load(man.read_text())
    for f in doc["frames"]:
        f.pop("pose")
    (man.parent / "unposed.yaml").write_text(yaml.safe_dump(doc))
    assert main(["map", "--manifest", str(man.parent / "unposed.yaml"), "--segmentation", str(seg),
                 "--out", str(tmp_path / "u"), "--no-progress"]) == 0
    assert "no frame has a pose: only the last frame" in capsys.readouterr().out
    doc["calibration"].pop("K")
    (man.parent / "nok.yaml").write_text(yaml.safe_dump(doc))
    assert main(["map", "--manifest", str(man.parent / "nok.yaml"), "--segmentation", str(seg),
                 "--out", str(tmp_path / "k"), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "nok.yaml" in err and "field 'K'" in err and err.count("\n") == 1 and not (tmp_path / "k").exists()
