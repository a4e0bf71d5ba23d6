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


def test_view_scales_average_the_unit_embeddings_of_each_clip_size(setup):
    """Several views: the renormalised mean of single-view embeddings at clip x scale (slow reference: one
    compose + forward per scale); the exact path's embed function gives the same; the scales travel with the
    model file and through the width scaling of evaluation."""
    import dataclasses

    from offroadlib.evaluation.evaluate import embed_at_width
    from offroadlib.inference.exact import exact_embed_fn

    _, m = setup

    class Stub(torch.nn.Module):  # window statistics: the views differ wherever the texture does
        dim = 8

        def __init__(self):
            super().__init__()
            self.lin = torch.nn.Linear(12, 8)

        def forward(self, x):
            return torch.nn.functional.normalize(self.lin(torch.cat([x.mean((2, 3)), x.std((2, 3))], 1)), dim=1)

    torch.manual_seed(1)
    model = Stub().eval()
    f = m.frames[0]
    img = m.load_image(f)
    c = box_centers(f.anchor_boxes())
    cfg = dataclasses.replace(CFG, view_scales=(1.0, 1.5))
    ref = []
    with torch.no_grad():
        for s in (1.0, 1.5):
            x = compose(to_image_tensor(img)[None], torch.from_numpy(c), torch.zeros(len(c), dtype=torch.long),
                        12.0 * s, 2.0, 32)
            ref.append(model(x).numpy())
    want = ref[0] + ref[1]
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    z = embed_boxes(model, img, c, cfg)
    np.testing.assert_allclose(z, want, atol=1e-5)
    assert np.abs(z - ref[0]).max() > 1e-4  # the second view changes the embedding
    np.testing.assert_allclose(exact_embed_fn(model, cfg, batch=5, jit=False)(img, c), want, atol=1e-5)
    wide = embed_at_width(encoder_embed_fn(model, cfg), 2 * m.calibration.width, m.calibration.width)
    assert wide.cfg.view_scales == (1.0, 1.5) and wide.cfg.fg_size == 24.0


def test_view_scales_config_round_trip_and_refusals(tmp_path):
    from offroadlib.config import config_from_dict
    from offroadlib.method.recipe import Recipe

    cfg = TrainConfig(view_scales=[1, 1.5])
    d = cfg.to_dict()
    assert d["view_scales"] == [1.0, 1.5] and config_from_dict(d).view_scales == (1.0, 1.5)
    assert TrainConfig.from_dict({}).view_scales == (1.0,)  # model files from before: one view
    for bad in ("x", [], [1, 0], [True]):
        with pytest.raises(OffroadError, match="view_scales"):
            TrainConfig.from_dict({"view_scales": bad})
    r = Recipe(view_scales=[1, 2])
    assert r.train_config(1920).view_scales == (1.0, 2.0) and r.to_dict()["view_scales"] == [1.0, 2.0]
    with pytest.raises(OffroadError, match="view_scales"):
        Recipe(view_scales=["a"])
