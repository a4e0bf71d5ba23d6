"""Dataset adapters (``import rugd|rellis3d|orfd|folder``) on broken copies of tiny fake datasets.

Every case runs the CLI in process and asserts: exit != 0, one ``error:`` line naming the bad file
(and the field or line where there is one), no traceback, and no file created or changed under the
test folder (a failed import leaves no manifest and no half-filled data folder).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from offroadlib.io import write_png

RNG = np.random.default_rng(0)
CMAP = "0 void 0 0 0\n1 dirt 108 64 20\n3 grass 0 102 0\n"
PAL = np.array([(0, 0, 0), (108, 64, 20), (0, 0, 0), (0, 102, 0)], np.uint8)
TF = ("os1_cloud_node-pylon_camera_node:\n  q: {w: -0.50507811, x: 0.51206185, y: 0.49024953, z: -0.49228464}\n"
      "  t: {x: -0.13165462, y: 0.03870398, z: -0.17253834}\n")
RT = "1 0 0 0.1 0 0 -1 0.2 0 1 0 0.3 0 0 0 1"


def _img(p: Path, h: int = 6, w: int = 8) -> None:
    write_png(p, RNG.integers(0, 255, (h, w, 3), dtype=np.uint8))


def fake_rugd(root: Path) -> Path:
    (root / "images").mkdir(parents=True)
    (root / "RUGD_annotation-colormap.txt").write_text(CMAP)
    for stem in ("trail-3_00001", "park-2_00001"):
        _img(root / "images" / f"{stem}.png")
        write_png(root / "annotations" / f"{stem}.png", PAL[RNG.choice([0, 1, 3], (6, 8))])
    return root


def fake_folder(root: Path) -> Path:
    for stem in ("a", "b"):
        _img(root / "imgs" / f"{stem}.png")
        write_png(root / "masks" / f"{stem}.png", RNG.integers(0, 3, (6, 8), dtype=np.uint8))
    return root


def fake_orfd(root: Path) -> Path:
    d = root / "training" / "s1"
    for ts in ("1623721491895", "1623721491991"):
        _img(d / "image_data" / f"{ts}.png", 12, 16)
        write_png(d / "dense_depth" / f"{ts}.png", np.full((12, 16), 512, np.uint16))
        (d / "calib").mkdir(parents=True, exist_ok=True)
        (d / "calib" / f"{ts}.txt").write_text(f"cam_K: 20 0 8 0 20 6 0 0 1\ncam_RT: {RT}\n"
                                                "lidar_R: 1 0 0 0 1 0 0 0 1\nlidar_T: 0 0 0\n")
        (d / "lidar_data").mkdir(exist_ok=True)
        RNG.standard_normal((10, 4)).astype(np.float32).tofile(d / "lidar_data" / f"{ts}.bin")
    return root


def fake_rellis(root: Path) -> Path:
    seq = root / "00003"
    for i in range(2):
        stem = f"frame{i:06d}-15816246{i}0_05{i}"
        p = seq / "pylon_camera_node" / f"{stem}.png"
        _img(p, 12, 16)
        p.rename(p.with_suffix(".jpg"))
        write_png(seq / "pylon_camera_node_label_id" / f"{stem}.png", np.full((12, 16), 3, np.uint8))
        (seq / "os1_cloud_node_kitti_bin").mkdir(parents=True, exist_ok=True)
        RNG.standard_normal((10, 4)).astype(np.float32).tofile(seq / "os1_cloud_node_kitti_bin" / f"{i:06d}.bin")
        (seq / "os1_cloud_node_semantickitti_label_id").mkdir(parents=True, exist_ok=True)
        np.arange(10, dtype=np.uint32).tofile(seq / "os1_cloud_node_semantickitti_label_id" / f"{i:06d}.label")
    (root / "calibration" / "00003").mkdir(parents=True)
    (root / "calibration" / "00003" / "camera_info.txt").write_text("20 21 8 6\n")
    (root / "calibration" / "00003" / "transforms.yaml").write_text(TF)
    np.savetxt(seq / "poses.txt", np.tile(np.eye(4)[:3].ravel(), (2, 1)))
    return root


FAKES = {"rugd": fake_rugd, "folder": fake_folder, "orfd": fake_orfd, "rellis3d": fake_rellis}


def _truncate(p: Path, n: int | None = None) -> None:
    """Cut a PNG to ``n`` bytes (default: half: the header stays readable, the pixel data is cut)."""
    b = p.read_bytes()
    p.write_bytes(b[: len(b) // 2 if n is None else n])


def _jpg_text(p: Path) -> None:
    p.write_text("not a jpeg")


RELLIS_IMG = "00003/pylon_camera_node/frame000000-1581624600_050.jpg"
RELLIS_MASK = "00003/pylon_camera_node_label_id/frame000000-1581624600_050.png"
ORFD = "training/s1"
TS = "1623721491895"


# (kind, case, break(root), extra CLI args, names in the error line)
CASES = [
    ("rugd", "root missing", lambda r: None, {"root": "nope"}, ["nope", "images"]),
    ("rugd", "image unreadable", lambda r: (r / "images/park-2_00001.png").write_text("x"), {}, ["park-2_00001.png", "image"]),
    ("rugd", "image truncated", lambda r: _truncate(r / "images/park-2_00001.png"), {}, ["park-2_00001.png"]),
    ("rugd", "images of two sizes", lambda r: _img(r / "images/park-2_00001.png", 7, 8), {}, ["images", "all images must have one size"]),
    ("rugd", "mask truncated", lambda r: _truncate(r / "annotations/park-2_00001.png", 40), {}, ["park-2_00001.png"]),
    ("rugd", "mask wrong size", lambda r: write_png(r / "annotations/park-2_00001.png", PAL[np.zeros((5, 8), int)]), {},
     ["park-2_00001.png", "mask"]),
    ("rugd", "mask colour unknown", lambda r: write_png(r / "annotations/park-2_00001.png", np.full((6, 8, 3), 7, np.uint8)),
     {}, ["annotations", "colormap"]),
    ("rugd", "mask without image", lambda r: write_png(r / "annotations/ghost_00001.png", PAL[np.zeros((6, 8), int)]), {},
     ["annotations", "ghost_00001"]),
    ("rugd", "colormap missing", lambda r: (r / "RUGD_annotation-colormap.txt").unlink(), {},
     ["RUGD_annotation-colormap.txt", "not found"]),
    ("rugd", "colormap malformed", lambda r: (r / "RUGD_annotation-colormap.txt").write_text("0 void 0 0\n"), {},
     ["RUGD_annotation-colormap.txt", "line 1"]),
    ("rugd", "colormap colour 300", lambda r: (r / "RUGD_annotation-colormap.txt").write_text("0 void 300 0 0\n"), {},
     ["RUGD_annotation-colormap.txt", "line 1"]),
    ("rugd", "split value unknown", lambda r: (r.parent / "split.csv").write_text("file,split\ntrail-3_00001.png,maybe\n"),
     {"split": "split.csv"}, ["split.csv", "line 2", "split"]),
    ("rugd", "split no key column", lambda r: (r.parent / "split.csv").write_text("name,split\na,train\n"),
     {"split": "split.csv"}, ["split.csv", "header"]),
    ("rugd", "split file missing", lambda r: None, {"split": "nosplit.csv"}, ["nosplit.csv", "not found"]),
    ("rugd", "test sequence unknown", lambda r: None, {"test-sequences": "mars-1"}, ["--test-sequences", "mars-1"]),
    ("folder", "root missing", lambda r: None, {"root": "nope"}, ["nope", "not found"]),
    ("folder", "no images", lambda r: [p.unlink() for p in (r / "imgs").iterdir()], {}, ["imgs", "no images"]),
    ("folder", "image unreadable", lambda r: (r / "imgs/b.png").write_text("x"), {}, ["b.png", "image"]),
    ("folder", "image truncated", lambda r: _truncate(r / "imgs/b.png"), {}, ["b.png"]),
    ("folder", "mask wrong size", lambda r: write_png(r / "masks/b.png", np.zeros((6, 9), np.uint8)), {}, ["b.png", "mask"]),
    ("folder", "mask truncated", lambda r: _truncate(r / "masks/b.png", 40), {}, ["b.png"]),
    ("folder", "mask without image", lambda r: write_png(r / "masks/zz.png", np.zeros((6, 8), np.uint8)), {}, ["masks", "zz"]),
    ("folder", "mask folder missing", lambda r: None, {"masks": "nomasks"}, ["nomasks", "not found"]),
    ("orfd", "root missing", lambda r: None, {"root": "nope"}, ["nope"]),
    ("orfd", "no sequence", lambda r: [p.rename(p.with_name("imgs")) for p in [r / ORFD / "image_data"]], {}, ["data", "ORFD"]),
    ("orfd", "calib missing", lambda r: (r / ORFD / "calib" / f"{TS}.txt").unlink(), {}, [f"{TS}.txt", "calibration"]),
    ("orfd", "calib non-numeric", lambda r: (r / ORFD / "calib" / f"{TS}.txt").write_text("cam_K: a b c\n"), {},
     [f"{TS}.txt", "line 1", "cam_K"]),
    ("orfd", "calib K of 8 values", lambda r: (r / ORFD / "calib" / f"{TS}.txt").write_text(f"cam_K: 1 2 3 4 5 6 7 8\ncam_RT: {RT}\n"),
     {}, [f"{TS}.txt", "cam_K"]),
    ("orfd", "calib differs", lambda r: (r / ORFD / "calib" / f"{TS}.txt").write_text(f"cam_K: 30 0 8 0 30 6 0 0 1\ncam_RT: {RT}\n"),
     {}, [".txt", "calibration differs"]),
    ("orfd", "calib RT non-rigid", lambda r: [p.write_text(f"cam_K: 20 0 8 0 20 6 0 0 1\ncam_RT: 2 0 0 0 0 2 0 0 0 0 2 0 0 0 0 1\n")
                                              for p in (r / ORFD / "calib").iterdir()], {}, [".txt", "cam_RT"]),
    ("orfd", "calib K NaN", lambda r: [p.write_text(f"cam_K: nan 0 8 0 20 6 0 0 1\ncam_RT: {RT}\n")
                                       for p in (r / ORFD / "calib").iterdir()], {}, [".txt", "cam_K"]),
    ("orfd", "depth missing", lambda r: (r / ORFD / "dense_depth" / f"{TS}.png").unlink(), {}, [f"{TS}.png", "depth"]),
    ("orfd", "depth wrong size", lambda r: write_png(r / ORFD / "dense_depth" / f"{TS}.png", np.zeros((5, 5), np.uint16)), {},
     [f"{TS}.png", "depth"]),
    ("orfd", "lidar 17 bytes", lambda r: (r / ORFD / "lidar_data" / f"{TS}.bin").write_bytes(b"\0" * 17), {},
     [f"{TS}.bin", "16"]),
    ("rellis3d", "no images", lambda r: None, {"root": "nope"}, ["nope", "RELLIS-3D"]),
    ("rellis3d", "image unreadable", lambda r: _jpg_text(r / RELLIS_IMG), {}, ["frame000000-1581624600_050.jpg", "image"]),
    ("rellis3d", "camera_info missing", lambda r: (r / "calibration/00003/camera_info.txt").unlink(), {}, ["00003", "camera_info.txt"]),
    ("rellis3d", "camera_info three numbers", lambda r: (r / "calibration/00003/camera_info.txt").write_text("1 2 3\n"), {},
     ["camera_info.txt", "fx fy cx cy"]),
    ("rellis3d", "camera_info words", lambda r: (r / "calibration/00003/camera_info.txt").write_text("fx fy cx cy\n"), {},
     ["camera_info.txt", "fx fy cx cy"]),
    ("rellis3d", "camera_info zero focal", lambda r: (r / "calibration/00003/camera_info.txt").write_text("0 21 8 6\n"),
     {}, ["camera_info.txt", "K"]),
    ("rellis3d", "transforms malformed", lambda r: (r / "calibration/00003/transforms.yaml").write_text("a: [\n"), {},
     ["transforms.yaml", "malformed YAML"]),
    ("rellis3d", "transforms missing key", lambda r: (r / "calibration/00003/transforms.yaml").write_text("other: 1\n"), {},
     ["transforms.yaml", "os1_cloud_node-pylon_camera_node"]),
    ("rellis3d", "transforms quaternion norm 2",
     lambda r: (r / "calibration/00003/transforms.yaml").write_text(TF.replace("w: -0.50507811", "w: -1.9")), {},
     ["transforms.yaml", "q"]),
    ("rellis3d", "lidar 17 bytes", lambda r: (r / "00003/os1_cloud_node_kitti_bin/000000.bin").write_bytes(b"\0" * 17), {},
     ["000000.bin", "16"]),
    ("rellis3d", "labels count differs", lambda r: np.arange(7, dtype=np.uint32).tofile(
        r / "00003/os1_cloud_node_semantickitti_label_id/000000.label"), {}, ["000000.label", "7 labels for 10 points"]),
    ("rellis3d", "mask wrong size", lambda r: write_png(r / RELLIS_MASK, np.full((5, 16), 3, np.uint8)), {},
     ["frame000000-1581624600_050.png", "mask"]),
    ("rellis3d", "mask id outside ontology", lambda r: write_png(r / RELLIS_MASK, np.full((12, 16), 200, np.uint8)), {},
     ["frame000000-1581624600_050.png", "ontology"]),
    ("rellis3d", "mask truncated", lambda r: _truncate(r / RELLIS_MASK, 40), {}, ["frame000000-1581624600_050.png"]),
    ("rellis3d", "poses 11 columns", lambda r: np.savetxt(r / "00003/poses.txt", np.zeros((2, 11))), {}, ["poses.txt", "12 values"]),
    ("rellis3d", "poses one line", lambda r: np.savetxt(r / "00003/poses.txt", np.eye(4)[:3].reshape(1, 12)), {},
     ["poses.txt", "no pose line"]),
    ("rellis3d", "pose NaN", lambda r: np.savetxt(r / "00003/poses.txt", np.full((2, 12), np.nan)), {}, ["poses.txt", "pose"]),
    ("rellis3d", "pose non-rigid", lambda r: np.savetxt(r / "00003/poses.txt", np.tile((2 * np.eye(4))[:3].ravel(), (2, 1))),
     {}, ["poses.txt", "pose"]),
    ("rellis3d", "calib Tr words", lambda r: (r / "00003/calib.txt").write_text("Tr: a b c\n"), {}, ["calib.txt", "Tr"]),
    ("rellis3d", "distortion words", lambda r: None, {"distortion": "a,b"}, ["--distortion"]),
    ("rellis3d", "distortion 3 values", lambda r: None, {"distortion": "0.1,0.2,0.3"}, ["distortion"]),
]


def _ids():
    return [f"{(c.values if hasattr(c, 'marks') else c)[0]}: {(c.values if hasattr(c, 'marks') else c)[1]}" for c in CASES]


@pytest.mark.parametrize("kind,case,breaker,extra,names", CASES, ids=_ids())
def test_adapter_refuses(tmp_path, fault, monkeypatch, kind, case, breaker, extra, names):
    root = FAKES[kind](tmp_path / "data")
    breaker(root)
    monkeypatch.chdir(tmp_path)
    extra = dict(extra)
    default_root = root / "imgs" if kind == "folder" else root
    argv = ["import", kind, "--root", extra.pop("root", str(default_root)), "--out", str(tmp_path / "out" / "m.yaml")]
    if kind == "folder":
        argv += ["--masks", extra.pop("masks", str(root / "masks"))]
    for k, v in extra.items():
        argv += [f"--{k}", v]
    fault.cli_refuses(argv, names, watch=[tmp_path], name=f"import {kind}: {case}")


@pytest.mark.parametrize("kind", sorted(FAKES))
def test_intact_fakes_import(tmp_path, kind):
    """The control: each unbroken fake imports (so every refusal above is due to its one fault)."""
    from offroadlib.cli import main

    root = FAKES[kind](tmp_path / "data")
    argv = ["import", kind, "--root", str(root / "imgs" if kind == "folder" else root), "--out", str(tmp_path / "o.yaml")]
    if kind == "folder":
        argv += ["--masks", str(root / "masks")]
    assert main(argv) == 0
    assert (tmp_path / "o.yaml").is_file()


def test_failed_import_keeps_the_previous_output(tmp_path, fault):
    """A failing re-import into the folder of an earlier good import changes none of its files."""
    from offroadlib.cli import main

    root = fake_rugd(tmp_path / "data")
    out = tmp_path / "out" / "m.yaml"
    assert main(["import", "rugd", "--root", str(root), "--out", str(out)]) == 0
    write_png(root / "annotations" / "park-2_00001.png", np.full((6, 8, 3), 9, np.uint8))
    fault.cli_refuses(["import", "rugd", "--root", root, "--out", out], ["colormap"], watch=[tmp_path / "out"],
                      name="re-import over a good output")
