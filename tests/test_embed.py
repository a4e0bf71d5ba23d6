"""Embedding boxes and anchors: the same vectors as a direct forward, batch-size invariant, metadata right."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from offroadlib.method.embed import embed_boxes
from offroadlib.evaluation.evaluate import embed_anchors, encoder_embed_fn
from offroadlib.errors import OffroadError
from offroadlib.method.patches import box_centers, compose, to_image_tensor
from offroadlib.config import TrainConfig
from offroadlib.method.encoder import build_model

from test_train import make_texture_manifest  # noqa: E402  (tests/ is on sys.path under pytest)

CFG = TrainConfig(fg_size=12.0, bg_scale=2.0, input_size=32, dim=8, width=0.125)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    torch.manual_seed(0)
    model = build_model(CFG)
    model.train()(torch.rand(8, 6, 32, 32))  # move BN statistics away from their initial values
    return model, make_texture_manifest(tmp_path_factory.mktemp("emb"), n_train=2, n_test=1)


def test_embed_boxes_matches_forward_and_batching(setup):
    model, m = setup
    f = m.frames[0]
    img = m.load_image(f)
    c = box_centers(f.anchor_boxes())
    z = embed_boxes(model, img, c, CFG)
    assert z.dtype == np.float32 and z.shape == (12, 8) and not model.training
    np.testing.assert_allclose(np.linalg.norm(z, axis=1), 1, atol=1e-5)
    with torch.no_grad():
        x = compose(to_image_tensor(img)[None], torch.from_numpy(c), torch.zeros(12, dtype=torch.long), 12.0, 2.0, 32)
        want = model(x).numpy()
    np.testing.assert_allclose(z, want, atol=1e-5)
    np.testing.assert_allclose(embed_boxes(model, img, c, CFG, batch=5), z, atol=1e-5)
    t = torch.from_numpy(img).permute(2, 0, 1)  # (3, H, W) uint8 tensor accepted too
    np.testing.assert_allclose(embed_boxes(model, t, torch.from_numpy(c), CFG), z, atol=1e-6)
    assert embed_boxes(model, img, np.zeros((0, 2)), CFG).shape == (0, 8)
    with pytest.raises(OffroadError):
        embed_boxes(model, img, c, CFG, batch=0)


def test_embed_anchors(setup):
    model, m = setup
    tr = embed_anchors(encoder_embed_fn(model, CFG), m, split="train")
    assert len(tr) == 24 and tr.features.shape == (24, 8)
    assert list(np.unique(tr.frame_ids)) == ["000", "001"] and list(np.unique(tr.frame_index)) == [0, 1]
    np.testing.assert_array_equal(tr.labels[:12], m.frames[0].anchor_labels())
    np.testing.assert_allclose(tr.centers[:12], box_centers(m.frames[0].anchor_boxes()))
    te = embed_anchors(encoder_embed_fn(model, CFG), [m, m], split="test")
    assert len(te) == 24 and list(np.unique(te.manifest_index)) == [0, 1] and len(te.manifests) == 2
    np.testing.assert_allclose(te.features[:12], te.features[12:])
    assert len(embed_anchors(encoder_embed_fn(model, CFG), m, split=None)) == 36
