"""``segment``: streamed, resumable segmentation of a drive into label PNGs, scores, overlays, a preview."""
from __future__ import annotations

import json

import numpy as np
import pytest

from offroadlib.cli import main
from offroadlib.data.manifest import load_manifest
from offroadlib.inference.segment_drive import read_label_png, read_scores, select_frames



def test_fast_path_distils_once_writes_every_frame_and_resumes(tiny_drive, tmp_path, capsys):
    man, run = tiny_drive
    out = tmp_path / "seg"
    argv = ["segment", "--model", str(run), "--manifest", str(man), "--out", str(out), "--no-progress",
            "--distill-steps", "5"]
    assert main(argv) == 0
    assert (run / "student" / "student.safetensors").is_file()  # distilled next to the model
    m = load_manifest(man)
    for f in m.frames:
        lab = read_label_png(out / "labels" / f"{f.id}.png")
        assert lab.shape == (96, 160) and (lab[:48] == -1).all() and (lab[48:] >= 0).all() and lab.max() < 4
        sc = read_scores(out / "scores" / f"{f.id}.npz")
        assert sc["confidence"].shape == (96, 160) and (sc["confidence"][48:] != 0).all()
        assert (sc["margin"][48:] >= 0).all() and (sc["confidence"][:48] == 0).all()
        assert (out / "overlay" / f"{f.id}.jpg").is_file()
    import imageio.v3 as iio

    assert iio.imread(out / "preview.gif", index=None).shape[0] == len(m.frames)
    rec = json.loads((out / "segmentation.json").read_text())
    assert rec["status"] == "complete" and rec["settings"]["path"] == "fast" and rec["settings"]["window"] == 8
    capsys.readouterr()
    first = (out / "labels" / f"{m.frames[0].id}.png").stat().st_mtime_ns
    (out / "labels" / f"{m.frames[2].id}.png").unlink()   # an interrupted run: one frame missing
    assert main(argv) == 0
    assert "segmented 1 frame(s) of 6 (5 already done)" in capsys.readouterr().out
    assert (out / "labels" / f"{m.frames[0].id}.png").stat().st_mtime_ns == first  # done frames untouched
    # other settings refuse to mix into the same folder
    assert main(argv + ["--stride", "5"]) == 1
    assert "settings.stride" in capsys.readouterr().err


def test_exact_path_and_frame_selection(tiny_drive, tmp_path):
    man, run = tiny_drive
    out = tmp_path / "seg"
    assert main(["segment", "--model", str(run), "--manifest", str(man), "--out", str(out), "--no-progress",
                 "--exact", "--frames", "::2", "--no-preview", "--stride", "2", "--overlay", "png"]) == 0
    assert (out / "overlay" / f"{load_manifest(man).frames[0].id}.png").is_file()
    m = load_manifest(man)
    assert sorted(p.stem for p in (out / "labels").glob("*.png")) == [f.id for f in m.frames[::2]]
    assert not (out / "preview.gif").exists()
    # the exact labels equal a direct segment_exact call
    from offroadlib.inference.exact import exact_embed_fn
    from offroadlib.inference.run_model import load_run
    from offroadlib.inference.segment import segment_exact

    r = load_run(run)
    f = m.frames[0]
    s = segment_exact(exact_embed_fn(r.model, r.cfg), m.load_image(f), r.centres, stride=2, fg_size=8)
    np.testing.assert_array_equal(read_label_png(out / "labels" / f"{f.id}.png"), s.labels)


def test_select_frames_specs(tiny_drive):
    m = load_manifest(tiny_drive[0])
    assert len(select_frames(m, None)) == 6 and len(select_frames(m, "-2:")) == 2
    assert all(f.split == "test" for f in select_frames(m, "test"))
    from offroadlib.errors import OffroadError

    for bad in ("nope", "::0", "10:20"):
        with pytest.raises(OffroadError, match="--frames"):
            select_frames(m, bad)


def test_workers_segment_side_by_side_with_the_same_files_in_frame_order(tiny_drive, tmp_path):
    """Two workers give the files one worker gives, byte for byte in labels and scores; a frame that fails in a
    worker stops the run with its error and leaves no half-written file."""
    from offroadlib.colors import cluster_palette
    from offroadlib.errors import OffroadError
    from offroadlib.inference.run_model import build_segmenter, load_run
    from offroadlib.inference.segment_drive import segment_drive

    man, run = tiny_drive
    m, r = load_manifest(man), load_run(run)
    fn, settings = build_segmenter(r, m, m.frames, False, None, "bottom_half", 5, 0, progress=False)
    order = []
    seen = lambda n: order.append(n)  # noqa: E731
    outs = []
    for w in (1, 2, 3):
        out = tmp_path / f"w{w}"
        res = segment_drive(m, m.frames, out, fn, settings, cluster_palette(r.k), progress=False, preview=False,
                            workers=w, on_frame=seen)
        assert res.done == len(m.frames) and res.workers == w
        assert json.loads((out / "segmentation.json").read_text())["workers"] == w
        outs.append(out)
    assert order == list(range(1, len(m.frames) + 1)) * 3
    for f in m.frames:
        ref = (outs[0] / "labels" / f"{f.id}.png").read_bytes()
        for out in outs[1:]:
            assert (out / "labels" / f"{f.id}.png").read_bytes() == ref
            a, b = read_scores(outs[0] / "scores" / f"{f.id}.npz"), read_scores(out / "scores" / f"{f.id}.npz")
            assert np.array_equal(a["confidence"], b["confidence"]) and np.array_equal(a["margin"], b["margin"])
    bad = m.frames[3].id

    def failing(img, _n=[0]):
        _n[0] += 1
        if _n[0] == 4:
            raise OffroadError(f"frame {bad}: cannot segment")
        return fn(img)

    out = tmp_path / "bad"
    with pytest.raises(OffroadError, match="cannot segment"):
        segment_drive(m, m.frames, out, failing, settings, cluster_palette(r.k), progress=False, preview=False, workers=2)
    assert not list(out.rglob("*.tmp*"))
    assert len(list((out / "labels").glob("*.png"))) < len(m.frames)


def test_label_png_round_trip_and_bad_labels(tmp_path):
    """-1 is stored as 255 and read back as -1; ids past 254 or below -1 are refused, nothing written."""
    from offroadlib.errors import OffroadError
    from offroadlib.inference.segment_drive import blend, write_label_png

    lab = np.array([[-1, 0, 3], [2, 2, -1]])
    pal = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [9, 9, 9]], np.uint8)
    assert np.array_equal(read_label_png(write_label_png(tmp_path / "a.png", lab, pal)), lab)
    for bad in (np.array([[255]]), np.array([[-2]])):
        with pytest.raises(OffroadError, match="b.png"):
            write_label_png(tmp_path / "b.png", bad, pal)
    assert not (tmp_path / "b.png").exists()
    img = np.full((2, 3, 3), 201, np.uint8)
    ref = np.where((lab >= 0)[..., None], (img >> 1) + (pal[np.maximum(lab, 0)] >> 1), img)  # slow reference
    assert np.array_equal(blend(img, lab, pal), ref)
