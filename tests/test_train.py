"""Training loop: outputs, exact resume, config validation, splits, profiling, CLI.

``make_texture_manifest`` (also used by test_embed / test_checkpoint) writes a tiny labelled world:
each frame is split into quadrants filled with four skimage textures in per-frame random order, and
anchors are boxes inside the quadrants whose label is the quadrant's texture position (so label ids
mean nothing across frames, as in the paper).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from offroadlib.errors import OffroadError
from offroadlib.data.manifest import Manifest, load_manifest
from offroadlib.io import write_png, write_yaml
from offroadlib.config import AugmentConfig, TrainConfig
from offroadlib.method.train import lr_at, profile_step, train

TINY = dict(fg_size=12.0, bg_scale=2.0, input_size=32, n_neg=4, jitter=3.0, batch_size=4, steps_per_epoch=3,
            steps=6, dim=8, width=0.125, num_threads=1)


def _textures(size: int = 256) -> list[np.ndarray]:
    from skimage import data, transform

    out = []
    tints = [(1.0, 0.6, 0.4), (0.4, 1.0, 0.4), (0.7, 0.7, 0.9), (0.9, 0.9, 0.5)]
    for tex, tint in zip([data.brick(), data.grass(), data.gravel(), data.brick().T], tints):
        t = transform.resize(tex.astype(np.float32) / 255.0, (size, size), anti_aliasing=True)
        out.append(np.clip(t[..., None] * np.asarray(tint)[None, None], 0, 1))
    return out


def make_texture_manifest(root: Path, n_train: int = 3, n_test: int = 2, size=(96, 64), per_region: int = 3,
                          box: int = 12, seed: int = 0, splits: bool = True) -> Manifest:
    """Write ``root/manifest.yaml`` with quadrant-texture frames; returns the loaded manifest."""
    rng = np.random.default_rng(seed)
    w, h = size
    tex = _textures()
    frames = []
    (root / "images").mkdir(parents=True, exist_ok=True)
    for i in range(n_train + n_test):
        perm = rng.permutation(4)
        img = np.zeros((h, w, 3), np.float32)
        anchors = []
        for q in range(4):
            x0, y0 = (q % 2) * (w // 2), (q // 2) * (h // 2)
            oy, ox = rng.integers(0, 256 - h // 2), rng.integers(0, 256 - w // 2)
            img[y0:y0 + h // 2, x0:x0 + w // 2] = tex[perm[q]][oy:oy + h // 2, ox:ox + w // 2]
            for _ in range(per_region):
                bx = rng.integers(x0, x0 + w // 2 - box + 1)
                by = rng.integers(y0, y0 + h // 2 - box + 1)
                anchors.append({"box": [int(bx), int(by), box, box], "label": int(q)})
        name = f"images/{i:03d}.png"
        write_png(root / name, (img * 255).astype(np.uint8))
        fr = {"id": f"{i:03d}", "image": name, "anchors": anchors}
        if splits:
            fr["split"] = "train" if i < n_train else "test"
        frames.append(fr)
    write_yaml(root / "manifest.yaml", {"version": 1, "dataset": "textures", "calibration": {"image_size": [w, h]},
                                        "frames": frames})
    return load_manifest(root / "manifest.yaml")


@pytest.fixture(scope="module")
def manifest(tmp_path_factory) -> Manifest:
    return make_texture_manifest(tmp_path_factory.mktemp("tex"))


def test_outputs_and_history(manifest, tmp_path):
    res = train(manifest, TrainConfig(**TINY), tmp_path, progress=False)
    for name in ("checkpoint.pt", "model.safetensors", "model.json", "loss.csv", "loss.png", "train_log.json"):
        assert (tmp_path / name).is_file(), name
    assert len(res.history) == 6 and [h["step"] for h in res.history] == list(range(1, 7))
    assert all(np.isfinite(h["loss"]) and h["loss"] > 0 for h in res.history)
    rows = (tmp_path / "loss.csv").read_text().splitlines()
    assert rows[0] == "step,epoch,loss,lr" and len(rows) == 7
    assert res.log["n_frames"] == 3 and res.log["n_anchors"] == 36 and len(res.log["epoch_s"]) == 2
    assert res.log["samples_per_s"] > 0 and not res.model.training


@pytest.mark.parametrize("extra", [{}, {"lr_schedule": "constant", "warmup_steps": 2, "ema": 0.0},
                                   {"fast_crop": False, "augment_impl": "kornia"}])
def test_resume_is_bit_exact(manifest, tmp_path, extra):
    cfg = {**TINY, **extra}
    full = train(manifest, TrainConfig(**cfg), tmp_path / "full", progress=False)
    train(manifest, TrainConfig(**cfg), tmp_path / "part", progress=False, stop_after_epoch=1)
    res = train(manifest, TrainConfig(**cfg), tmp_path / "part", resume=True, progress=False)
    a, b = full.model.state_dict(), res.model.state_dict()
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert [h["loss"] for h in res.history] == [h["loss"] for h in full.history]
    assert res.log["resumed_from_epoch"] == 1


def test_without_checkpoints_same_weights_no_file(manifest, tmp_path):
    """``checkpoints=False`` (cross-scene variants) writes no checkpoint and trains the same weights."""
    cfg = TrainConfig(**TINY)
    ref = train(manifest, cfg, tmp_path / "ref", progress=False)
    (tmp_path / "none").mkdir()
    (tmp_path / "none" / "checkpoint.pt").write_bytes(b"an older run's")
    res = train(manifest, cfg, tmp_path / "none", progress=False, checkpoints=False)
    assert not (tmp_path / "none" / "checkpoint.pt").exists() and "checkpoint" not in res.paths
    assert (tmp_path / "none" / "model.safetensors").is_file()
    a, b = ref.model.state_dict(), res.model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(OffroadError, match="without checkpoints"):
        train(manifest, cfg, tmp_path / "ref", resume=True, progress=False, checkpoints=False)


def test_untrained_saves_the_start(manifest, tmp_path):
    """``untrained=True`` takes no step: the saved model is the seeded start (or ``init_state``), no checkpoint."""
    from offroadlib.method.checkpoint import load_model
    from offroadlib.method.encoder import build_model

    cfg = TrainConfig(**TINY)
    torch.manual_seed(cfg.seed)
    start = build_model(cfg).state_dict()
    res = train(manifest, cfg, tmp_path / "u", progress=False, untrained=True)
    assert not res.history and not (tmp_path / "u" / "checkpoint.pt").exists()
    saved = load_model(tmp_path / "u")[0].state_dict()
    assert all(torch.equal(start[k], saved[k]) for k in start)
    trained = train(manifest, cfg, tmp_path / "t", progress=False).model.state_dict()
    assert not all(torch.equal(start[k], trained[k]) for k in start)  # the check could fail
    given = {k: v + 1 if v.is_floating_point() else v for k, v in start.items()}
    again = train(manifest, cfg, tmp_path / "g", progress=False, untrained=True, init_state=given)
    assert all(torch.equal(given[k], again.model.state_dict()[k]) for k in given)


def test_resume_with_more_steps_continues(manifest, tmp_path):
    """Extending a finished run (more steps) continues from its checkpoint and step count."""
    cfg = {**TINY, "steps": 3}
    train(manifest, TrainConfig(**cfg), tmp_path, progress=False)
    res = train(manifest, TrainConfig(**{**cfg, "steps": 6}), tmp_path, resume=True, progress=False)
    assert [h["step"] for h in res.history] == list(range(1, 2 * TINY["steps_per_epoch"] + 1))
    assert res.log["resumed_from_epoch"] == 1


def test_resume_refuses_changed_config(manifest, tmp_path):
    train(manifest, TrainConfig(**{**TINY, "steps": 3}), tmp_path, progress=False)
    with pytest.raises(OffroadError, match="config differs in \\['lr'\\]"):
        train(manifest, TrainConfig(**{**TINY, "lr": 0.5}), tmp_path, resume=True, progress=False)
    with pytest.raises(OffroadError, match="checkpoint not found"):
        train(manifest, TrainConfig(**TINY), tmp_path / "empty", resume=True, progress=False)


def test_same_seed_same_run_other_seed_differs(manifest, tmp_path):
    cfg = TrainConfig(**{**TINY, "steps": 3})
    a = train(manifest, cfg, tmp_path / "a", progress=False).history
    b = train(manifest, cfg, tmp_path / "b", progress=False).history
    c = train(manifest, TrainConfig(**{**TINY, "steps": 3, "seed": 1}), tmp_path / "c", progress=False).history
    assert [h["loss"] for h in a] == [h["loss"] for h in b]
    assert [h["loss"] for h in a] != [h["loss"] for h in c]


def test_supcon_trains_the_same_draws_with_another_loss(manifest, tmp_path):
    a = train(manifest, TrainConfig(**{**TINY, "steps": 3}), tmp_path / "a", progress=False).history
    b = train(manifest, TrainConfig(**{**TINY, "steps": 3, "loss": "supcon"}), tmp_path / "b", progress=False).history
    assert all(np.isfinite(h["loss"]) for h in b) and [h["loss"] for h in a] != [h["loss"] for h in b]
    assert TrainConfig.from_dict(TrainConfig(loss="supcon").to_dict()).loss == "supcon"
    with pytest.raises(OffroadError, match="loss must be one of"):
        TrainConfig(loss="triplet")


def test_config_validation_and_roundtrip():
    cfg = TrainConfig(bg_scale=None, steps=3)
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg and cfg.in_channels == 3
    with pytest.raises(OffroadError, match="unknown train config key"):
        TrainConfig.from_dict({"epoch": 3})
    assert TrainConfig.from_dict({"lr": 1, "steps": 3.0, "bg_scale": 3}).bg_scale == 3.0
    with pytest.raises(OffroadError, match="expected int"):
        TrainConfig.from_dict({"steps": "many"})
    with pytest.raises(OffroadError, match="tau"):
        TrainConfig(tau=1e-6)
    with pytest.raises(OffroadError, match="bg_scale"):
        TrainConfig(bg_scale=0.5)
    with pytest.raises(OffroadError, match="probability"):
        TrainConfig(augment=AugmentConfig(grey=1.5))
    with pytest.raises(OffroadError, match="batch_size"):
        TrainConfig(batch_size=0)
    with pytest.raises(OffroadError, match="lr_schedule"):
        TrainConfig(lr_schedule="step")
    with pytest.raises(OffroadError, match="ema"):
        TrainConfig(ema=1.0)
    with pytest.raises(OffroadError, match="augment_impl"):
        TrainConfig(augment_impl="numpy")
    # checkpoints written before these keys existed still load (the new keys take their defaults)
    old = {k: v for k, v in TrainConfig().to_dict().items() if k not in ("lr_schedule", "warmup_steps", "ema",
                                                                         "fast_crop", "augment_impl")}
    assert TrainConfig.from_dict(old) == TrainConfig()


def test_lr_schedule():
    c = TrainConfig(lr=0.1, lr_schedule="cosine", warmup_steps=4, steps=20, steps_per_epoch=10)
    lrs = [lr_at(c, k) for k in range(20)]
    assert lrs[:4] == pytest.approx([0.025, 0.05, 0.075, 0.1])  # linear warm-up
    assert all(a >= b for a, b in zip(lrs[3:], lrs[4:])) and lrs[-1] < 0.002  # cosine decay towards 0
    assert lrs[4 + 8] == pytest.approx(0.05)  # half-way through the decay
    const = TrainConfig(lr=0.1, lr_schedule="constant", steps=20, steps_per_epoch=10)
    assert {lr_at(const, k) for k in range(20)} == {0.1}


def test_ema_model_is_the_average(manifest, tmp_path):
    """With ``ema`` the saved model is the running average, not the last iterate; after one step the
    momentum is min(ema, 1/10) (warm-up), so the average is 0.1 * w0 + 0.9 * w1."""
    cfg = {**TINY, "steps": 1, "steps_per_epoch": 1}
    torch.manual_seed(TINY.get("seed", 0))
    from offroadlib.method.encoder import build_model

    w0 = build_model(TrainConfig(**cfg)).state_dict()
    raw = train(manifest, TrainConfig(**cfg, ema=0.0), tmp_path / "raw", progress=False).model.state_dict()
    avg = train(manifest, TrainConfig(**cfg, ema=0.75), tmp_path / "ema", progress=False).model.state_dict()
    name = next(k for k in w0 if k.endswith("weight") and w0[k].ndim == 4)
    assert not torch.equal(raw[name], w0[name])
    torch.testing.assert_close(avg[name], 0.1 * w0[name] + 0.9 * raw[name], atol=1e-6, rtol=1e-5)
    bn = next(k for k in w0 if k.endswith("running_mean"))
    assert torch.equal(avg[bn], raw[bn])  # BatchNorm statistics are the trained model's


def test_fast_crop_matches_bilinear_training(manifest):
    """Pre-scaled frames (the default) give nearly the batches per-step bilinear sampling gives: the
    same draws, windows moved by at most half a resized pixel."""
    import numpy as np

    from offroadlib.method.train_data import prepare, step_inputs

    cfg = TrainConfig(**{**TINY, "augment": None})
    data = prepare(manifest, "train")
    xs = []
    for fast in (True, False):
        data.scaled = None
        if fast:
            assert data.use_scaled_frames(cfg)
        x, ids = step_inputs(data, cfg, np.random.default_rng(0), torch.Generator().manual_seed(0), torch.device("cpu"))
        xs.append(x)
    b, n = TINY["batch_size"], TINY["n_neg"]
    ids = ids.reshape(b, 2 + n, 2)
    assert (ids[..., 0] == ids[:, :1, 0]).all()  # [frame, group]: every sample of a query's tuple is of its frame
    assert (ids[:, 1, 1] == ids[:, 0, 1]).all() and (ids[:, 2:, 1] != ids[:, :1, 1]).all()  # positive, negatives
    assert xs[0].shape == xs[1].shape == (TINY["batch_size"] * (2 + TINY["n_neg"]), 6, 32, 32)
    assert float((xs[0] - xs[1]).abs().mean()) < 0.03
    assert not data.use_scaled_frames(cfg, max_bytes=10) and "would not fit" in data.notes[-1]


def test_split_fallback_and_no_frames(tmp_path):
    m = make_texture_manifest(tmp_path / "nosplit", n_train=2, n_test=0, splits=False)
    res = train(m, TrainConfig(**{**TINY, "steps": 3, "bf16": True}), tmp_path / "run", progress=False)
    assert res.log["n_frames"] == 2 and any("no frame has a split" in n for n in res.log["notes"])
    with pytest.raises(OffroadError, match="no annotated frames"):
        train(m, TrainConfig(**TINY), tmp_path / "r2", split="test", progress=False)  # only 'train' falls back


def test_profile_step_keys(manifest):
    p = profile_step(manifest, TrainConfig(**TINY), steps=2, warmup=1)
    for k in ("sample_s", "augment_s", "forward_backward_s", "samples_per_s"):
        assert p[k] > 0, k
    assert p["step_s"] == pytest.approx(p["sample_s"] + p["augment_s"] + p["forward_backward_s"])


def test_cli_train(manifest, tmp_path, capsys):
    from offroadlib.cli import main

    args = ["train", "--manifest", str(manifest.path), "--out", str(tmp_path), "--no-progress", "--variant", "base"]
    for k, v in {**TINY, "steps": 3}.items():
        if k != "bg_scale":
            args += ["--set", f"{k}={v}"]
    assert main(args) == 0
    assert "final loss" in capsys.readouterr().out
    from offroadlib.method.checkpoint import load_model

    model, cfg = load_model(tmp_path)
    assert cfg.bg_scale is None and model.in_channels == 3 and not cfg.augment
    assert main(["train", "--manifest", str(manifest.path), "--out", str(tmp_path), "--set", "nope=1"]) == 1


def test_resume_refuses_changed_images(tmp_path):
    m = make_texture_manifest(tmp_path / "d", n_train=2, n_test=0)
    train(m, TrainConfig(**{**TINY, "steps": 3}), tmp_path / "run", progress=False)
    img = m.load_image(m.frames[0])
    write_png(m.resolve(m.frames[0].image), 255 - img)
    with pytest.raises(OffroadError, match="data hashes differ"):
        train(m, TrainConfig(**TINY), tmp_path / "run", resume=True, progress=False)
