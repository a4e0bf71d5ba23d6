"""Self-supervised pretraining: loss known values, sampling bounds, a run that learns, frame selection."""
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from offroadlib.errors import OffroadError
from offroadlib.config import AugmentConfig
from offroadlib.method.pretrain import PretrainConfig, _draw, contrastive_pairs_loss, pretrain, pretrain_frames
from offroadlib.config import TrainConfig
from offroadlib.method.encoder import build_model
from tests.test_train import make_texture_manifest

TINY = TrainConfig(fg_size=12.0, bg_scale=2.0, input_size=32, dim=8, width=0.125, arch="alexnet_s2")


def test_loss_matches_reference_and_chance():
    g = torch.Generator().manual_seed(0)
    z1 = F.normalize(torch.randn(5, 4, generator=g), dim=1)
    z2 = F.normalize(torch.randn(5, 4, generator=g), dim=1)
    lg = z1 @ z2.T / 0.2
    ref = 0.5 * (-torch.log_softmax(lg, 1).diag().mean() - torch.log_softmax(lg.T, 1).diag().mean())
    assert torch.allclose(contrastive_pairs_loss(z1, z2, 0.2), ref)
    same = torch.ones(6, 3) / 3 ** 0.5
    assert abs(float(contrastive_pairs_loss(same, same, 0.1)) - np.log(6)) < 1e-5


def test_draw_stays_in_frame_and_band():
    rng = np.random.default_rng(0)
    shapes = np.array([[60, 90], [40, 50]])
    cfg = PretrainConfig(y_from=0.5, shift=0.5)
    idx, c1, c2 = _draw(rng, shapes, 500, 10.0, cfg)
    h, w = shapes[idx, 0], shapes[idx, 1]
    assert (c1[:, 1] >= 0.5 * h).all() and (c1[:, 0] <= w).all()
    assert (np.abs(c2 - c1) <= 5.0 + 1e-4).all() and (c2[:, 0] < w).all() and (c2[:, 1] < h).all()


def test_pretrain_lowers_loss_and_is_seeded(tmp_path):
    m = make_texture_manifest(tmp_path / "t", n_train=3, n_test=1)
    frames = pretrain_frames(m, ("train",))
    assert len(frames) == 3
    cfg = PretrainConfig(steps=30, batch_size=12, lr=3e-3, augment=AugmentConfig(vflip=0.0, hue=0.0))
    runs = []
    for _ in range(2):
        torch.manual_seed(0)
        model = build_model(TINY)
        log = pretrain(model, frames, TINY, cfg, seed=0)
        runs.append((log, model.state_dict()["head.weight"].clone()))
    hist = runs[0][0]["history"]
    assert np.mean(hist[-10:]) < np.mean(hist[:5]) - 0.1, "pretraining did not learn"
    assert torch.equal(runs[0][1], runs[1][1])
    assert not model.training


def test_config_refuses_bad_values_and_zero_steps_is_noop(tmp_path):
    with pytest.raises(OffroadError):
        PretrainConfig(batch_size=1)
    with pytest.raises(OffroadError):
        PretrainConfig(shift=-1)
    m = make_texture_manifest(tmp_path / "t", n_train=1, n_test=1, splits=False)
    assert len(pretrain_frames(m, ("train",))) == 2  # no splits at all: every frame
    model = build_model(TINY)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    assert pretrain(model, pretrain_frames(m), TINY, PretrainConfig(steps=0))["history"] == []
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())
