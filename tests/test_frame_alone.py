"""The frame network alone (``frame_weight`` 1, :func:`offroadlib.method.frame_net.frame_only`): the recipe trains
no window (nor pretrains one), every embedding path skips the windows, segmentation needs no distilled student, and
each of these gives what the full pair at weight 1 gave (the window part of the pair is zero)."""
import dataclasses
import warnings

import numpy as np
import pytest
import torch

from offroadlib.errors import OffroadError
from offroadlib.method.frame_net import FrameEmbed, fast_path_ready, frame_of, frame_only
from tests.test_recipe import TINY
from tests.test_train import make_texture_manifest


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    return make_texture_manifest(tmp_path_factory.mktemp("tex"), n_train=3, n_test=1)


@pytest.fixture(scope="module")
def runs(manifest, tmp_path_factory):
    from offroadlib.method.recipe import Recipe, train_recipe

    out = tmp_path_factory.mktemp("alone")
    return {w: (out / str(w), train_recipe(manifest, Recipe(**TINY, frame_backbone="scratch", frame_weight=w),
                                           out / str(w))) for w in (0.5, 1.0)}


def centre_of(f):
    return f.anchor_boxes()[:, :2] + f.anchor_boxes()[:, 2:] / 2


def test_the_recipe_trains_no_window_and_the_same_frame_network(runs):
    from offroadlib.method.checkpoint import load_model
    from offroadlib.method.encoder import build_model

    _, half = runs[0.5]
    out, alone = runs[1.0]
    assert half["train"]["windows_trained"] and not alone["train"]["windows_trained"]
    assert len(half["result"].history) == TINY["steps"] and alone["result"].history == []
    assert len(half["pretrain"]["history"]) == TINY["pretrain_steps"] and alone["pretrain"]["history"] == []
    cfg = alone["config"]
    torch.manual_seed(cfg.seed)  # the windows are left at their seeded start
    start = build_model(dataclasses.replace(cfg, frame=None)).state_dict()
    sd, sd_half = alone["model"].state_dict(), half["model"].state_dict()
    assert all(torch.equal(start[k], sd[k].cpu()) for k in start)
    assert not all(torch.equal(start[k], sd_half[k].cpu()) for k in start)
    frame = [k for k in sd if k.startswith("frame_net.")]  # skipping the windows leaves the frame network as it was
    assert frame and all(torch.equal(sd[k], sd_half[k]) for k in frame)
    assert np.all(alone["centres"][:, :cfg.dim] == 0) and np.abs(half["centres"][:, :cfg.dim]).max() > 0.01
    model, _ = load_model(out / "model")
    assert frame_only(model) and not frame_only(half["model"]) and not frame_only(None)
    assert fast_path_ready(None, model) and not fast_path_ready(None, half["model"])
    assert fast_path_ready(object(), half["model"]) and not fast_path_ready(None, None)
    assert (out / "model" / "loss.csv").read_text().strip() == "step,epoch,loss,lr"
    assert not (out / "model" / "checkpoint.pt").exists()


def test_no_embedding_path_runs_the_windows(manifest, runs, monkeypatch):
    """The windows are not run at weight 1 (each path's window function raises here), and the embedding is the
    pair's at weight 1: zero window part, the frame network's unit features."""
    from offroadlib.inference import dense, exact
    from offroadlib.inference.distill import DistillConfig, train_student
    from offroadlib.method import embed
    from offroadlib.method.frame_net import pair

    _, run = runs[1.0]
    model, cfg = run["model"], run["config"]
    img, f = manifest.load_image(manifest.frames[0]), manifest.frames_with_anchors("train")[0]
    c = centre_of(f)
    win = embed.embed_boxes(model, img, c, cfg)
    frame = FrameEmbed(frame_of(model))(img, c)
    want = pair(win, frame, 1.0)
    student = train_student(model, manifest, DistillConfig(steps=1, targets_per_frame=8), manifest.path.parent / "st",
                            teacher_cfg=cfg, centres=run["centres"], progress=False).student

    def boom(*a, **k):
        raise AssertionError("the windows were run")

    monkeypatch.setattr(embed, "embed_boxes", boom)
    monkeypatch.setattr(exact, "embed_views", boom)
    monkeypatch.setattr(dense.DenseEmbed, "_region", boom)
    for fn in (embed.encoder_embed_fn(model, cfg), exact.exact_embed_fn(model, cfg),
               dense.dense_embed_fn(student, frame=model.frame_net)):
        z = fn(img, c)  # (the frame part to rounding: torch's kernels may change with its thread and JIT state)
        assert z.shape == want.shape and np.all(z[:, :cfg.dim] == 0) and np.allclose(z, want, atol=1e-6)


def test_segmenting_the_frame_alone_needs_no_student(manifest, runs, tmp_path):
    from offroadlib.evaluation.pixel_eval import segment_frames
    from offroadlib.inference.dense import segment_dense, segment_fast
    from offroadlib.inference.distill import DistillConfig, train_student
    from offroadlib.inference.run_model import build_segmenter, load_run
    from offroadlib.method.embed import encoder_embed_fn
    from offroadlib.study.pipeline import distil_student

    out, run = runs[1.0]
    model, cfg, centres = run["model"], run["config"], run["centres"]
    img = manifest.load_image(manifest.frames[0])
    fg = int(round(cfg.fg_size))
    student = train_student(model, manifest, DistillConfig(steps=1, targets_per_frame=8), tmp_path / "st",
                            teacher_cfg=cfg, centres=centres, progress=False).student
    with_student = segment_fast(student, img, centres, stride=4, fg_size=fg, frame=model.frame_net)
    alone = segment_fast(None, img, centres, stride=4, fg_size=fg, frame=model.frame_net)
    assert alone.n_windows > 0 and len(np.unique(alone.labels[alone.valid])) > 1
    for k in ("labels", "similarity", "margin", "valid"):  # the student's part is multiplied by zero
        assert np.array_equal(getattr(alone, k), getattr(with_student, k)), k
    with warnings.catch_warnings():  # no "no distilled student" fallback
        warnings.simplefilter("error")
        dense_seg = segment_dense(model, cfg, img, centres, stride=4)
    assert np.array_equal(dense_seg.labels, alone.labels)
    frames = manifest.frames[:1]
    assert np.array_equal(segment_frames(encoder_embed_fn(model, cfg), manifest, frames, centres, 4)[0].labels,
                          alone.labels)
    assert distil_student(model, cfg, manifest, centres, 5, 0, tmp_path / "none") == (None, 0.0)
    fn, settings = build_segmenter(load_run(out), manifest, frames, False, 4, "bottom_half", 5, 0, progress=False)
    assert settings["path"] == "frame" and "student" not in settings and not (out / "student").exists()
    assert np.array_equal(fn(img).labels, alone.labels)
    half = runs[0.5][1]
    with pytest.raises(OffroadError, match="needs a student"):
        segment_fast(None, img, half["centres"], stride=4, fg_size=fg, frame=half["model"].frame_net)
    with pytest.raises(OffroadError, match="needs a student"):
        segment_fast(None, img, centres, stride=4, frame=model.frame_net)


def test_the_study_plots_the_frame_networks_loss_when_no_window_is_trained(runs):
    from offroadlib.study.seeds import loss_curves, train_seconds

    curves, kind = loss_curves({0: runs[1.0][1]["result"]})
    assert kind == "frame" and len(curves[0]) == TINY["frame_steps"]
    curves, kind = loss_curves({0: runs[0.5][1]["result"]})
    assert kind == "windows" and len(curves[0]) == TINY["steps"]
    res = runs[0.5][1]["result"]
    assert train_seconds(res) == pytest.approx(res.log["total_s"] + res.log["frame_net"]["seconds"])

