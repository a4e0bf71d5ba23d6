"""The whole-frame network: its crops move points where the pixels go, the pair embedding, training, saving inside
the window model, and every embedding path (exact, batched exact, fast) giving the pair."""
import numpy as np
import pytest
import torch

from offroadlib.config import FrameConfig, TrainConfig
from offroadlib.errors import OffroadError
from offroadlib.method.frame_net import FrameEmbed, FrameNet, frame_input, frame_of, pair, sample_points
from offroadlib.method.frame_train import anchor_regions, augment_frames, crop_height, region_draw, train_frame_net
from tests.test_train import make_texture_manifest

SMALL = FrameConfig(dim=4, work_width=64, crop_width=60, steps=2)


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    return make_texture_manifest(tmp_path_factory.mktemp("tex"), n_train=3, n_test=1)


def items_of(m, split="train"):
    return [(m.load_image(f), f.anchor_boxes(), f.anchor_labels()) for f in m.frames_with_anchors(split)]


def test_config_checks_and_shapes():
    with pytest.raises(OffroadError, match="frame config"):
        FrameConfig(crop_min=0.0)
    with pytest.raises(OffroadError, match="frame config"):
        FrameConfig(dim=0)
    with pytest.raises(OffroadError, match="frame"):
        TrainConfig(frame=3)
    assert TrainConfig.from_dict({"frame": {"dim": 8}}).frame == FrameConfig(dim=8)
    net = FrameNet(FrameConfig(dim=8)).eval()
    assert tuple(net(torch.rand(2, 3, 40, 72)).shape) == (2, 8, 10, 18)
    assert sum(p.numel() for p in FrameNet().parameters()) == pytest.approx(0.79e6, rel=0.02)
    assert net.macs(272, 512) > net.macs(136, 256) > 0
    assert crop_height(FrameConfig(), 550, 688) == 384  # RUGD's aspect, to a multiple of 16
    with pytest.raises(OffroadError, match="FrameNet expects"):
        net(torch.rand(1, 1, 32, 32))


def test_frame_input_keeps_aspect_and_range():
    img = np.full((544, 1024, 3), 255, np.uint8)
    x = frame_input(img, 512)
    assert tuple(x.shape) == (1, 3, 272, 512) and float(x.max()) == pytest.approx(1.0)
    img.flags.writeable = False  # decoded frames can be read-only: no torch warning, the same tensor
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert torch.equal(frame_input(img, 512), x) and torch.equal(frame_input(img[:, ::-1], 512), x)


def test_crops_move_points_with_the_pixels():
    """A bright dot drawn at a point must land where augment_frames says the point went (crop, zoom, flips)."""
    gen = torch.Generator().manual_seed(0)
    h, w = 96, 160
    pts, imgs = [], []
    rng = np.random.default_rng(1)
    for _ in range(16):
        p = np.array([rng.uniform(40, w - 40), rng.uniform(30, h - 30)], np.float32)
        img = torch.zeros(1, 3, h, w)
        img[0, :, int(p[1]) - 1:int(p[1]) + 2, int(p[0]) - 1:int(p[0]) + 2] = 1.0
        imgs.append(img)
        pts.append(torch.tensor([[int(p[0]) + 0.5, int(p[1]) + 0.5]]))
    cfg = FrameConfig(work_width=w, crop_width=120, crop_min=0.5, hflip=0.5, vflip=0.5)
    out, kept, masks = augment_frames(gen, torch.cat(imgs), pts, cfg, (72, 120))
    assert tuple(out.shape) == (16, 3, 72, 120)
    checked = 0
    for i in range(16):
        if not bool(masks[i][0]):
            continue
        brightest = np.unravel_index(int(out[i, 0].argmax()), (72, 120))  # (row, col)
        x, y = kept[i][0].tolist()
        assert abs(brightest[1] + 0.5 - x) <= 2.0 and abs(brightest[0] + 0.5 - y) <= 2.0, (i, brightest, x, y)
        checked += 1
    assert checked >= 8


def test_pair_is_unit_and_averages_cosines():
    rng = np.random.default_rng(0)
    a, b, c, d = (rng.normal(size=(5, n)) for n in (6, 6, 3, 3))
    za, zb = pair(a, c), pair(b, d)
    unit = lambda v: v / np.linalg.norm(v, axis=1, keepdims=True)  # noqa: E731
    assert np.allclose(np.linalg.norm(za, axis=1), 1, atol=1e-6)
    mean_cos = ((unit(a) * unit(b)).sum(1) + (unit(c) * unit(d)).sum(1)) / 2
    assert np.allclose((za * zb).sum(1), mean_cos, atol=1e-6)


def test_sample_points_reads_the_cell():
    fmap = torch.zeros(1, 2, 4, 4)
    fmap[0, 0, 1, 2] = 1.0  # cell (row 1, col 2) of a map over a 16x16 input: pixels 8..12, 4..8
    z = sample_points(fmap, torch.tensor([[10.0, 6.0]]), (16, 16))
    assert z[0].tolist() == pytest.approx([1.0, 0.0])


def test_training_is_seeded_and_learns(manifest):
    cfg = FrameConfig(dim=8, work_width=64, crop_width=60, steps=40, lr=3e-3)
    net, log = train_frame_net(items_of(manifest), cfg, seed=0)
    again, _ = train_frame_net(items_of(manifest), cfg, seed=0)
    other, _ = train_frame_net(items_of(manifest), FrameConfig(**{**cfg.to_dict(), "steps": 2}), seed=1)
    sd, sd2 = net.state_dict(), again.state_dict()
    assert all(torch.equal(sd[k], sd2[k]) for k in sd)
    assert log["frames"] == 3 and log["loss_last"] < log["loss_first"]
    emb = FrameEmbed(net)
    fresh = FrameEmbed(FrameNet(cfg))

    def gap(fn):  # mean same-label minus different-label cosine of the training anchors, per frame
        out = []
        for img, boxes, labels in items_of(manifest):
            z = fn(img, boxes[:, :2] + boxes[:, 2:] / 2)
            s, same = z @ z.T, labels[:, None] == labels[None]
            out.append(s[same & ~np.eye(len(z), dtype=bool)].mean() - s[~same].mean())
        return float(np.mean(out))

    assert gap(emb) > gap(fresh) + 0.2
    assert not torch.equal(net.state_dict()["head.1.weight"], other.state_dict()["head.1.weight"])
    with pytest.raises(OffroadError, match="two anchor labels"):
        train_frame_net([(items_of(manifest)[0][0], np.zeros((2, 4)) + 10, np.zeros(2, np.int64))], cfg)


def test_bf16_training_is_seeded_learns_and_differs(manifest):
    """bf16 autocast of the network's forward pass: seeded, the loss still falls, other weights than fp32's, the
    log says which precision ran, and the weights stay float32."""
    cfg = FrameConfig(dim=8, work_width=64, crop_width=60, steps=20, lr=3e-3)
    net, log = train_frame_net(items_of(manifest), cfg, seed=0, bf16=True)
    again, _ = train_frame_net(items_of(manifest), cfg, seed=0, bf16=True)
    fp32, log32 = train_frame_net(items_of(manifest), cfg, seed=0)
    sd, sd2, sd3 = net.state_dict(), again.state_dict(), fp32.state_dict()
    assert all(torch.equal(sd[k], sd2[k]) for k in sd)
    assert not all(torch.equal(sd[k], sd3[k]) for k in sd)
    assert log["bf16"] is True and log32["bf16"] is False and log["loss_last"] < log["loss_first"]
    assert log["crops_per_s"] > 0 and all(v.dtype == torch.float32 for v in sd.values() if v.is_floating_point())


def test_anchor_regions_keep_one_label_and_draw_inside():
    """Two flat halves make two Felzenszwalb regions: the left one under two anchors of one label is kept and drawn
    from (every drawn pixel in it); the right one under anchors of two labels is dropped, its anchors draw in their
    boxes."""
    img = torch.zeros(1, 3, 40, 80)
    img[:, :, :, 40:] = 1.0
    boxes = torch.tensor([[5.0, 5, 10, 10], [20, 20, 10, 10], [50, 5, 10, 10], [60, 25, 10, 10]])
    labels = torch.tensor([0, 0, 1, 2])
    table = anchor_regions(img, boxes, labels)
    assert table[2][0] == table[2][1] >= 1400 and table[2][2:].tolist() == [0, 0]  # the half, but its smoothed edge
    pts = region_draw(torch.Generator().manual_seed(0), table, 80, boxes, 50).view(4, 50, 2)
    assert (pts[:2, :, 0] < 40).all() and pts[:2, :, 0].max() - pts[:2, :, 0].min() > 20  # the half, not the box
    lo, hi = boxes[2:, None, :2] + boxes[2:, None, 2:] * 0.25, boxes[2:, None, :2] + boxes[2:, None, 2:] * 0.75
    assert ((pts[2:] >= lo) & (pts[2:] <= hi)).all()


def test_anchor_regions_are_the_refine_stages_felzenszwalb():
    """The training regions are the superpixels the refinement segments with (``inference.refine`` re-exports the
    core ``offroadlib.superpixels``): on a textured photograph, every anchor's region is exactly its superpixel."""
    from skimage import data

    from offroadlib.inference.refine import superpixels

    rgb = data.astronaut()[::4, ::4].copy()  # 128 x 128
    seg = superpixels(rgb, "felzenszwalb", scale=100.0).reshape(-1)
    img = torch.as_tensor(rgb).permute(2, 0, 1)[None].float() / 255
    boxes = torch.tensor([[10.0, 10, 8, 8], [60, 70, 8, 8], [100, 30, 8, 8]])
    order, start, count = anchor_regions(img, boxes, torch.tensor([0, 1, 2]))
    for i, (x, y) in enumerate(((14, 14), (64, 74), (104, 34))):
        got = np.sort(order[start[i]:start[i] + count[i]].numpy())
        assert count[i] > 0 and np.array_equal(got, np.flatnonzero(seg == seg[y * 128 + x]))


def test_jitter_and_region_points_train_seeded_and_differ(manifest):
    """Colour jiggle and region points change the training (other weights), stay seeded, the loss falls, and the
    log counts the anchors with a region."""
    base = FrameConfig(dim=8, work_width=64, crop_width=60, steps=20, lr=3e-3)
    ref, _ = train_frame_net(items_of(manifest), base, seed=0)
    for kw in ({"jitter": 0.3}, {"region_points": 4}):
        cfg = FrameConfig(**{**base.to_dict(), **kw})
        net, log = train_frame_net(items_of(manifest), cfg, seed=0)
        again, _ = train_frame_net(items_of(manifest), cfg, seed=0)
        sd, sd2 = net.state_dict(), again.state_dict()
        assert all(torch.equal(sd[k], sd2[k]) for k in sd), kw
        assert not all(torch.equal(sd[k], ref.state_dict()[k]) for k in sd), kw
        assert log["loss_last"] < log["loss_first"], kw
        n = [len(b) for _, b, _ in items_of(manifest)]
        assert (log["region_anchors"] is None) == ("jitter" in kw)
        assert "jitter" in kw or all(0 <= r <= k for r, k in zip(log["region_anchors"], n))
    with pytest.raises(OffroadError, match="jitter"):
        FrameConfig(jitter=1.5)
    with pytest.raises(OffroadError, match="region_points"):
        FrameConfig(region_points=-1)


def test_frame_embed_caches_per_image(manifest):
    emb = FrameEmbed(FrameNet(SMALL))
    img = manifest.load_image(manifest.frames[0])
    c = np.array([[10.0, 10.0], [50.0, 40.0], [90.0, 60.0]], np.float32)
    whole = emb(img, c)
    assert np.allclose(np.concatenate([emb(img, c[:1]), emb(img, c[1:])]), whole, atol=1e-6)
    assert whole.shape == (3, 4) and np.allclose(np.linalg.norm(whole, axis=1), 1, atol=1e-5)
    assert not np.allclose(emb(img[:, ::-1].copy(), c), whole)  # another image: a new map


@pytest.fixture(scope="module")
def pair_run(manifest, tmp_path_factory):
    from offroadlib.method.recipe import Recipe, train_recipe
    from tests.test_recipe import TINY

    out = tmp_path_factory.mktemp("pair_run")  # the pair: the scratch network beside the windows
    return out, train_recipe(manifest, Recipe(**TINY, frame_backbone="scratch", frame_weight=0.5), out)


def test_model_saves_and_loads_with_its_frame_network(pair_run):
    from offroadlib.method.checkpoint import load_model

    out, run = pair_run
    model, cfg = load_model(out / "model")
    assert cfg.frame == run["config"].frame and cfg.frame.dim == 4 and model.embed_dim == cfg.dim + 4
    assert frame_of(model) is not None and run["centres"].shape == (3, cfg.dim + 4)
    sd, sd2 = run["model"].state_dict(), model.state_dict()
    assert any(k.startswith("frame_net.") for k in sd2) and all(torch.equal(sd[k].cpu(), sd2[k]) for k in sd)
    assert run["frame_net"]["steps"] == 2 and run["frame_net"]["frames"] == 3


def test_every_embedding_path_gives_the_pair(manifest, pair_run):
    from offroadlib.evaluation.evaluate import embed_at_width
    from offroadlib.inference.exact import exact_embed_fn
    from offroadlib.method.embed import embed_boxes, encoder_embed_fn

    _, run = pair_run
    model, cfg = run["model"], run["config"]
    img = manifest.load_image(manifest.frames[0])
    c = np.array([[30.0, 20.0], [60.0, 45.0]], np.float32)
    z = encoder_embed_fn(model, cfg)(img, c)
    window = embed_boxes(model, img, c, cfg)
    assert z.shape == (2, cfg.dim + 4) and np.allclose(z, pair(window, FrameEmbed(frame_of(model))(img, c)))
    assert np.allclose(exact_embed_fn(model, cfg, jit=False)(img, c), z, atol=1e-5)
    assert exact_embed_fn(model, cfg, jit=False, pair=False)(img, c).shape == (2, cfg.dim)
    scaled = embed_at_width(encoder_embed_fn(model, cfg), 192, 96)
    assert scaled.frame is not None and scaled(np.repeat(np.repeat(img, 2, 0), 2, 1), 2 * c).shape == z.shape
    tensor_z = encoder_embed_fn(model, cfg)(torch.from_numpy(img).permute(2, 0, 1), c)
    assert np.allclose(tensor_z, z, atol=1e-5)


def test_fast_path_scores_the_pair(manifest, pair_run, tmp_path):
    """The student learns the windows; segment_fast adds the frame's cosine; it labels as the pair of the
    student's embedding and the frame's does through the exact path."""
    from offroadlib.inference.dense import dense_embed_fn, segment_dense, segment_fast
    from offroadlib.inference.distill import DistillConfig, train_student
    from offroadlib.inference.segment import segment_exact

    _, run = pair_run
    model, cfg, centres = run["model"], run["config"], run["centres"]
    res = train_student(model, manifest, DistillConfig(steps=3, targets_per_frame=64), tmp_path, teacher_cfg=cfg,
                        centres=centres, progress=False)
    assert res.student.dim == cfg.dim
    img = manifest.load_image(manifest.frames[0])
    fast = segment_fast(res.student, img, centres, stride=4, frame=frame_of(model))
    ref = segment_exact(dense_embed_fn(res.student, frame=frame_of(model)), img, centres, stride=4)
    both = fast.valid & ref.valid
    assert both.any() and (fast.labels[both] == ref.labels[both]).mean() > 0.99
    assert np.allclose(fast.similarity[both], ref.similarity[both], atol=1e-4)
    with pytest.raises(OffroadError):
        segment_fast(res.student, img, centres, stride=4)  # pair centres need the frame network
    from offroadlib.inference.dense import attach_student

    attach_student(model, res.student)
    try:
        assert np.array_equal(segment_dense(model, cfg, img, centres, stride=4).labels, fast.labels)
    finally:
        attach_student(model, None)


def test_frame_weight_one_is_the_frame_alone(manifest, pair_run, tmp_path):
    """``FrameConfig.weight`` 1: every path's embedding is the frame network's alone (the window part zero), the
    fast path labels as the exact one, and K-means centres of it are the frame part's; 0.5 stays the library's pair."""
    import copy
    import dataclasses

    from offroadlib.inference.dense import dense_embed_fn, segment_fast
    from offroadlib.inference.distill import DistillConfig, train_student
    from offroadlib.inference.segment import segment_exact
    from offroadlib.method.embed import EncoderEmbed

    _, run = pair_run
    model, cfg = copy.deepcopy(run["model"]), run["config"]
    img = manifest.load_image(manifest.frames[0])
    f = manifest.frames_with_anchors("train")[0]
    c = f.anchor_boxes()[:, :2] + f.anchor_boxes()[:, 2:] / 2
    half = EncoderEmbed(model, cfg)(img, c)
    net = frame_of(model)
    net.cfg = dataclasses.replace(net.cfg, weight=1.0)
    z = EncoderEmbed(model, cfg)(img, c)
    alone = FrameEmbed(net)(img, c)
    assert np.all(z[:, :cfg.dim] == 0) and np.allclose(z[:, cfg.dim:], alone, atol=1e-6)
    assert np.abs(half[:, :cfg.dim]).max() > 0.1 and np.allclose(half[:, cfg.dim:] * np.sqrt(2), alone, atol=1e-5)
    with pytest.raises(OffroadError, match="weight"):
        FrameConfig(weight=0.0)
    centres = run["centres"].copy()
    centres[:, :cfg.dim] = 0
    res = train_student(model, manifest, DistillConfig(steps=2, targets_per_frame=32), tmp_path, teacher_cfg=cfg,
                        centres=centres, progress=False)
    fast = segment_fast(res.student, img, centres, stride=4, frame=net)
    ref = segment_exact(dense_embed_fn(res.student, frame=net), img, centres, stride=4)
    frame_only = segment_exact(FrameEmbed(net), img, centres[:, cfg.dim:], stride=4, fg_size=cfg.fg_size)
    both = fast.valid & ref.valid & frame_only.valid
    assert both.any() and np.array_equal(fast.labels[both], ref.labels[both])
    assert np.array_equal(ref.labels[both], frame_only.labels[both])
