"""The real recipe: one call pretrains, fine-tunes and writes the run folder; train --profile real is that call."""
import json

import numpy as np
import pytest
import torch

from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import load_centres
from offroadlib.errors import OffroadError
from offroadlib.method.recipe import Recipe, recipe_from_profile, train_recipe
from tests.test_train import make_texture_manifest

TINY = dict(clip_1920=240.0, bg_scale=2.0, jitter_1920=30.0, input_size=32, width=0.125, dim=8, steps=3,
            batch_size=4, n_neg=2, pretrain_steps=3, pretrain_batch=8, K=3, num_threads=1, bf16="off", hue=0.0,
            frame_steps=2, frame_dim=4, frame_width=64)


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    return make_texture_manifest(tmp_path_factory.mktemp("tex"), n_train=3, n_test=1)


def test_sizes_scale_with_width():
    r = Recipe(clip_1920=96.0, jitter_1920=30.0)
    a, b = r.train_config(1920, torch.device("cpu")), r.train_config(960, torch.device("cpu"))
    assert (a.fg_size, b.fg_size, b.jitter) == (96.0, 48.0, 15.0)
    assert a.steps == r.steps and a.augment.hue == r.hue
    assert a.weight_decay == 0.0  # the chosen recipe has none (validation rows, README)
    assert Recipe(weight_decay=1e-3).train_config(1920, torch.device("cpu")).weight_decay == 1e-3


def test_flips_reach_training_and_pretraining():
    cpu = torch.device("cpu")
    default = Recipe().train_config(1920, cpu).augment
    assert (default.hflip, default.vflip) == (0.5, 0.5)
    aug = Recipe(vflip=0.0, hflip=0.25, rot90=0.5, blur=1.0).train_config(1920, cpu).augment
    assert (aug.hflip, aug.vflip, aug.rot90, default.rot90, aug.blur, default.blur) == (0.25, 0.0, 0.5, 0.0, 1.0, 0.0)
    assert (Recipe(loss="supcon").train_config(1920, cpu).loss, Recipe().train_config(1920, cpu).loss) == (
        "supcon", "info_nce")
    pre = Recipe(hflip=0.25).pretrain_config().augment
    assert (pre.hflip, pre.vflip) == (0.25, 0.0)  # pretraining never flips vertically
    with pytest.raises(OffroadError):
        Recipe(vflip=1.5).train_config(1920, cpu)


def test_profile_recipe_and_bad_keys():
    r = recipe_from_profile("real")
    assert r.K == 6 and r.pretrain_steps == 0 and r.arch == "alexnet_s2"  # the validation choice (README)
    assert recipe_from_profile("real", {"pretrain_steps": 5}).pretrain_steps == 5
    with pytest.raises(OffroadError, match="unknown recipe config key"):
        recipe_from_profile("real", {"stepz": 3})
    with pytest.raises(OffroadError, match="no 'recipe'"):
        recipe_from_profile("tiny")
    with pytest.raises(OffroadError, match="unknown profile"):
        recipe_from_profile("nope")


def test_train_recipe_writes_run_folder(manifest, tmp_path):
    run = train_recipe(manifest, Recipe(**TINY), tmp_path / "run")
    model, cfg = load_model(tmp_path / "run" / "model")
    centres, meta = load_centres(tmp_path / "run" / "clusters" / "centres.npz")
    assert centres.shape == (3, 8 + 4) and meta["fitted_on"] == "training anchors"  # window 8 + frame 4
    assert cfg.arch == "alexnet_s2" and cfg.fg_size == pytest.approx(12.0)
    p = json.loads((tmp_path / "run" / "pretrain.json").read_text())
    assert p["n_frames"] == 3  # train-split frames only: the test frame is never seen
    sd, sd2 = run["model"].state_dict(), model.state_dict()
    assert all(torch.equal(sd[k].cpu(), sd2[k]) for k in sd)


def test_pretraining_changes_the_start(manifest, tmp_path):
    pair = {**TINY, "frame_backbone": "scratch", "frame_weight": 0.5}  # (the frame network alone trains no window)
    a = train_recipe(manifest, Recipe(**pair), tmp_path / "a")["model"].state_dict()
    b = train_recipe(manifest, Recipe(**{**pair, "pretrain_steps": 0}), tmp_path / "b")["model"].state_dict()
    assert not torch.equal(a["head.weight"], b["head.weight"])


def test_cli_train_profile(manifest, tmp_path, capsys):
    from offroadlib.cli import main

    sets = [x for k, v in TINY.items() if k != "K" for x in ("--set", f"{k}={v}")]
    rc = main(["train", "--manifest", str(manifest.path), "--profile", "real", "--k", "2", "--out",
               str(tmp_path / "r"), "--no-progress", *sets])
    assert rc == 0
    assert load_centres(tmp_path / "r" / "clusters" / "centres.npz")[0].shape[0] == 2
    assert "wrote" in capsys.readouterr().out
    assert main(["train", "--manifest", str(manifest.path), "--profile", "real", "--set", "stepz=1",
                 "--out", str(tmp_path / "x")]) != 0


def test_bench_train_precision_prints_both_rates_and_scores(manifest, tmp_path, capsys):
    """bench train --precision trains the recipe twice (fp32, bf16) in one process and prints both rates
    and both models' scores on the manifest's held-out anchors."""
    from offroadlib.cli import main

    sets = [f"--set={k}={v}" for k, v in {**TINY, "frame_backbone": "scratch", "frame_weight": 0.5}.items() if k != "bf16"]
    rc = main(["bench", "train", "--precision", "--manifest", str(manifest.path), "--work", str(tmp_path),
               "--json", "--out", str(tmp_path / "r.json"), *sets])
    assert rc == 0
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["split"] == "test" and r["recipe"]["steps"] == TINY["steps"]
    for name in ("fp32", "bf16"):
        assert r[name]["train_samples_per_s"] > 0 and r[name]["pretrain_samples_per_s"] > 0  # (the pair: windows too)
        assert 0.0 <= r[name]["accuracy"] <= 1.0 and -1.0 <= r[name]["ari"] <= 1.0
        assert r[name]["frame_crops_per_s"] > 0 and r[name]["frame_seconds"] > 0  # the whole-frame network too
    assert r["speedup_frame"] == pytest.approx(r["bf16"]["frame_crops_per_s"] / r["fp32"]["frame_crops_per_s"])
    assert r["speedup_train"] == pytest.approx(r["bf16"]["train_samples_per_s"] / r["fp32"]["train_samples_per_s"])
    assert list(tmp_path.glob("tmp*")) == []  # the two trainings' folders are removed
    capsys.readouterr()
    rc = main(["bench", "train", "--precision", "--manifest", str(manifest.path), "--work", str(tmp_path),
               "--out", str(tmp_path / "alone.json"), *[f"--set={k}={v}" for k, v in TINY.items() if k != "bf16"]])
    alone = json.loads((tmp_path / "alone.json").read_text())  # the default: the frame network alone, no window
    assert rc == 0 and alone["speedup_train"] is None and alone["fp32"]["train_samples_per_s"] is None
    assert alone["speedup_frame"] > 0 and "the windows are not trained" in capsys.readouterr().out
    assert main(["bench", "train", "--precision", "--work", str(tmp_path)]) == 1
    assert "needs --manifest" in capsys.readouterr().err


def test_default_recipe_embeds_with_the_imagenet_frame_network_alone(manifest, tmp_path):
    """The real recipe's default: the frame network on lite0 from ImageNet weights, its embedding alone (the window
    part of every anchor embedding and centre is zero), saved and loaded with the model."""
    from offroadlib.method.checkpoint import load_model
    from offroadlib.method.embed import EncoderEmbed
    from offroadlib.method.frame_net import FrameEmbed, frame_of
    from offroadlib.method.lite0 import SHA256

    assert Recipe().frame_backbone == "lite0" and Recipe().frame_weight == 1.0
    run = train_recipe(manifest, Recipe(**TINY), tmp_path / "run")
    model, cfg = load_model(tmp_path / "run" / "model")
    net = frame_of(model)
    assert cfg.frame.backbone == "lite0" and cfg.frame.weight == 1.0 and hasattr(net, "lite")
    assert run["frame_net"]["imagenet_sha256"] == SHA256
    assert np.allclose(run["centres"][:, :cfg.dim], 0) and np.allclose(np.linalg.norm(run["centres"], axis=1), 1)
    f = manifest.frames_with_anchors("train")[0]
    img, c = manifest.load_image(f), f.anchor_boxes()[:, :2] + f.anchor_boxes()[:, 2:] / 2
    z = EncoderEmbed(model, cfg)(img, c)
    assert np.all(z[:, :cfg.dim] == 0) and np.allclose(z[:, cfg.dim:], FrameEmbed(net)(img, c), atol=1e-6)
