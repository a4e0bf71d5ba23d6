"""Dense student, fast segmentation, fast exact embedding and distillation (no timing here)."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from offroadlib.evaluation.baselines import random_encoder
from offroadlib.inference.dense import (attach_student, dense_embed_fn, dense_map, reflect_index, region_input,
                                        segment_dense, segment_fast)
from offroadlib.inference.exact import ExactEmbed, frozen
from offroadlib.inference.dense_encoder import DenseConfig, DenseStudent, sample_map
from offroadlib.inference.distill import DistillConfig, load_student, save_student, target_centers, train_student
from offroadlib.errors import OffroadError
from offroadlib.evaluation.evaluate import encoder_embed_fn
from offroadlib.method.patches import crop_and_resize, to_image_tensor
from offroadlib.inference.segment import segment_exact
from offroadlib.config import TrainConfig

TINY = DenseConfig(dim=8, widths=(8, 8, 16, 16), margin=16, fg_size=8)
TCFG = TrainConfig(fg_size=8, bg_scale=4.0, input_size=32, width=0.25, dim=8)


class ColourTeacher(torch.nn.Module):
    """A non-degenerate early-fusion teacher: mean colour of the foreground and background halves
    ``(B, 6, S, S)``, centred, through a fixed random projection to 8 dims, L2-normalised."""

    def __init__(self) -> None:
        super().__init__()
        self.dim = 8
        self.proj = torch.nn.Linear(6, 8, bias=False)
        torch.nn.init.orthogonal_(self.proj.weight, generator=torch.Generator().manual_seed(0))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.normalize(self.proj(x.mean(dim=(2, 3)) - 0.4), dim=1)


def _img(h=64, w=96, seed=0):
    return (np.random.default_rng(seed).random((h, w, 3)) * 255).astype(np.uint8)


def _student(seed=0, cfg=TINY):
    torch.manual_seed(seed)
    return DenseStudent(cfg).eval()


def test_reflect_index_matches_grid_sample_reflection():
    # region_input must show what the teacher's mirrored windows show: compare with crop_and_resize
    img = to_image_tensor(_img(20, 30))
    x, (ox, oy) = region_input(img, (0, 0, 16, 16), margin=8)          # 32 x 32 input from (-8, -8)
    assert x.shape == (1, 3, 32, 32) and (ox, oy) == (-8, -8)
    ref = crop_and_resize(img[None], torch.tensor([[7.5, 7.5]]), torch.tensor([0]), 32, 32)
    assert torch.allclose(x, ref, atol=1e-6)
    assert reflect_index(np.array([-1, 0, 3, 4, 9]), 4).tolist() == [0, 0, 3, 3, 1]


def test_region_input_pads_to_multiple_of_16_and_keeps_pixels():
    img = to_image_tensor(_img(40, 50))
    x, (ox, oy) = region_input(img, (5, 20, 45, 40), margin=3)
    assert x.shape[2] % 16 == 0 and x.shape[3] % 16 == 0 and x.shape[2] >= 26 and x.shape[3] >= 46
    assert torch.equal(x[0, :, 20 - oy, 5 - ox], img[:, 20, 5])
    xn, on = region_input(_img(40, 50), (5, 20, 45, 40), margin=3)  # the uint8 array path: same input
    assert on == (ox, oy) and torch.equal(xn, x) and xn.is_contiguous(memory_format=torch.channels_last)


def test_student_shapes_and_errors():
    m = _student()
    assert m(torch.rand(2, 3, 32, 48)).shape == (2, 8, 4, 6)
    assert DenseStudent(DenseConfig(dim=4, widths=(4, 4, 4, 4), out_stride=4)).eval()(
        torch.rand(1, 3, 32, 32)).shape == (1, 4, 8, 8)
    with pytest.raises(OffroadError, match="multiples of 16"):
        m(torch.rand(1, 3, 30, 48))
    with pytest.raises(ValueError, match="expected shape"):
        m(torch.rand(3, 32, 48))
    with pytest.raises(OffroadError, match="out_stride"):
        DenseConfig(out_stride=2)
    with pytest.raises(OffroadError, match="unknown dense config"):
        DenseConfig.from_dict({"depth": 3})


def test_sample_map_known_values():
    # map of stride 4 over a 16 x 32 input; channel 0 = column index, channel 1 = 1
    fmap = torch.stack([torch.arange(8.0).expand(4, 8), torch.ones(4, 8)])[None]
    # the centre of cell j sits at input u = 4 j + 1.5; between cells 2 and 3 -> value 2.5
    z = sample_map(fmap, torch.tensor([[[9.5, 5.5], [11.5, 1.5]]]), (16, 32))
    want = torch.nn.functional.normalize(torch.tensor([[2.0, 1.0], [2.5, 1.0]]), dim=1)
    assert z.shape == (1, 2, 2) and torch.allclose(z[0], want, atol=1e-6)
    g = sample_map(fmap, torch.zeros(1, 3, 5, 2), (16, 32))
    assert g.shape == (1, 3, 5, 2)


def test_segment_fast_matches_exact_geometry_and_dense_embed():
    img, st = _img(), _student()
    centres = np.random.default_rng(1).normal(size=(4, 8)).astype(np.float32)
    fast = segment_fast(st, img, centres, stride=3, jit=False)
    ref = segment_exact(dense_embed_fn(st, jit=False), img, centres, stride=3, batch=100)  # several batches
    assert fast.labels.shape == (64, 96) and fast.n_windows == ref.n_windows > 0
    assert np.array_equal(fast.valid, ref.valid) and fast.valid[32:].all() and not fast.valid[:32].any()
    assert np.array_equal(fast.labels, ref.labels)
    assert np.allclose(fast.similarity, ref.similarity, atol=1e-5)
    assert (fast.labels[~fast.valid] == -1).all() and set(np.unique(fast.labels[fast.valid])) <= set(range(4))
    # the frozen TorchScript copy gives the same labels (up to float ties); bf16 runs (eagerly) and mostly agrees
    assert (segment_fast(st, img, centres, stride=3).labels == fast.labels).mean() > 0.99
    assert (segment_fast(st, img, centres, stride=3, bf16=True).labels == fast.labels)[fast.valid].mean() > 0.8


def test_segment_fast_checks_centres_and_tiny_roi():
    st = _student()
    with pytest.raises(ValueError, match="centres"):
        segment_fast(st, _img(), np.zeros((3, 5), np.float32))
    with pytest.warns(RuntimeWarning, match="nothing segmented"):
        s = segment_fast(st, _img(10, 96), np.eye(8, dtype=np.float32)[:3])
    assert (s.labels == -1).all() and s.n_windows == 0


def test_frozen_retraces_after_weight_update():
    st = _student()
    x = torch.rand(1, 3, 32, 32)
    with torch.inference_mode():
        a = frozen(st, x)(x)
        assert torch.allclose(a, st(x), atol=1e-5)
    with torch.no_grad():
        st.head[-1].bias.add_(1.0)
    with torch.inference_mode():
        b = frozen(st, x)(x)
        assert torch.allclose(b, st(x), atol=1e-5) and not torch.allclose(a, b)


@pytest.mark.parametrize("jit", [False, True])
def test_exact_embed_equals_reference_encoder(jit):
    model = random_encoder(TCFG, seed=0)
    img = _img()
    c = np.array([[10.0, 40.0], [50.5, 50.0], [90.0, 60.0]], np.float32)
    ref = encoder_embed_fn(model, TCFG)(img, c)
    got = ExactEmbed(model, TCFG, batch=2, jit=jit)(img, c)  # two batches of different size
    assert got.shape == (3, 8) and np.allclose(got, ref, atol=1e-4)


def test_segment_dense_uses_attached_student_or_exact():
    model, img = random_encoder(TCFG, seed=0), _img()
    centres = np.random.default_rng(2).normal(size=(3, 8)).astype(np.float32)
    with pytest.warns(RuntimeWarning, match="no distilled student"):
        ex = segment_dense(model, TCFG, img, centres)
    assert np.array_equal(ex.labels, segment_exact(encoder_embed_fn(model, TCFG), img, centres).labels)
    st = _student()
    attach_student(model, st)
    assert np.array_equal(segment_dense(model, TCFG, img, centres).labels, segment_fast(st, img, centres).labels)
    with pytest.raises(OffroadError, match="path"):
        segment_dense(model, TCFG, img, centres, path="slow")


def test_target_centers_inside_roi_windows():
    c = target_centers(64, 96, 500, 8, "bottom_half", np.random.default_rng(0))
    assert c.shape == (500, 2) and c[:, 1].min() >= 32 + 3.5 and c[:, 1].max() <= 63 - 3.5
    assert c[:, 0].min() >= 3.5 and c[:, 0].max() <= 95 - 3.5


@pytest.fixture(scope="module")
def tiny_manifest(tmp_path_factory):
    from offroadlib.data.manifest import load_manifest
    from offroadlib.data.synth import generate

    d = tmp_path_factory.mktemp("dense_synth")
    return load_manifest(generate("A", 6, 0, d, width=128, height=96, annotated_fraction=0.34,
                                  test_fraction=0.34, lidar=False, progress=False))


def test_distillation_raises_agreement_and_round_trips(tiny_manifest, tmp_path):
    m = tiny_manifest
    teacher = ColourTeacher()
    test = [f for f in m.frames if f.split == "test"]
    img = m.load_image(test[0])
    fn = ExactEmbed(teacher, TCFG, jit=False)
    from offroadlib.evaluation.evaluate import train_centres

    centres, _ = train_centres(fn, m, k=4, seed=0)
    exact = segment_exact(fn, img, centres)
    assert len(np.unique(exact.labels[exact.valid])) >= 2
    cfg = DistillConfig(steps=40, batch=2, targets_per_frame=256, widths=(8, 16, 16, 16), lr=1e-2, seed=0,
                        device="cpu")
    res = train_student(teacher, m, cfg, tmp_path / "st", teacher_cfg=TCFG, centres=centres, progress=False)
    assert res.log["frames"] and not set(res.log["frames"]) & {f.id for f in test}  # test frames unused
    assert res.student.cfg.margin == 16 and res.student.cfg.fg_size == 8
    first, last = res.history[0]["cos"], np.mean([h["cos"] for h in res.history[-5:]])
    assert last > first + 0.1
    untrained = DenseStudent(res.student.cfg).eval()
    agree = lambda s: float((segment_fast(s, img, centres).labels == exact.labels)[exact.valid].mean())  # noqa: E731
    a_trained, a_untrained = agree(res.student), agree(untrained)
    assert a_trained > 0.7 and a_trained > a_untrained + 0.2, (a_trained, a_untrained)
    # save / load: same weights, same maps; metadata readable
    loaded = load_student(tmp_path / "st")
    box = (0, 48, 128, 96)
    assert torch.allclose(dense_map(loaded, img, box, jit=False)[0], dense_map(res.student, img, box, jit=False)[0],
                          atol=1e-6)
    meta = json.loads((tmp_path / "st" / "student.json").read_text())
    assert meta["dense_config"]["dim"] == 8 and meta["distill_config"]["steps"] == 40
    assert len(meta["history"]) == 40


def test_load_student_refuses_foreign_and_corrupt_files(tmp_path):
    paths = save_student(tmp_path / "s", _student())
    assert load_student(paths["student"]).dim == 8
    paths["student"].write_bytes(b"not a safetensors file")
    with pytest.raises(OffroadError, match="cannot read safetensors"):
        load_student(tmp_path / "s")
    paths["student_json"].write_text(json.dumps({"format": "other"}))
    with pytest.raises(OffroadError, match="not an offroadlib dense student"):
        load_student(tmp_path / "s")


def test_train_student_needs_teacher_cfg(tiny_manifest):
    with pytest.raises(OffroadError, match="teacher_cfg"):
        train_student(random_encoder(TCFG, seed=0), tiny_manifest, DistillConfig(steps=1), progress=False)


def test_reflected_crop_equals_the_reflect_index_gather():
    """The fast crop (slice + symmetric pad) is the slow reference's gather, pixel for pixel, on random
    sizes, offsets and pads, including pads wider than the image (the gather fallback)."""
    from offroadlib.inference.dense import _reflected_crop

    rng = np.random.default_rng(0)
    for _ in range(500):
        h, w = (int(v) for v in rng.integers(1, 40, 2))
        img = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
        top, left = (int(v) for v in rng.integers(-50, 50, 2))
        hp, wp = (int(v) for v in rng.integers(1, 90, 2))
        rows, cols = reflect_index(np.arange(top, top + hp), h), reflect_index(np.arange(left, left + wp), w)
        assert np.array_equal(_reflected_crop(img, top, left, hp, wp), img[rows[:, None], cols[None, :]])


def test_block_fill_matches_the_per_block_rule():
    """BlockGrid.fill (one take through the cached pixel-to-window index) against a loop over blocks."""
    from offroadlib.inference.segment import window_centers

    for border in ("clamp", "drop"):
        _, g = window_centers(37, 50, (3, 10, 47, 37), 4, 9, border)
        vals = np.arange(g.n_windows, dtype=np.float32) + 1
        got = g.fill(vals, -5.0)
        ref = np.full((37, 50), -5.0, np.float32)
        x0, y0, x1, y1 = g.roi
        for y in range(y0, y1):
            for x in range(x0, x1):
                r, c = g.row_of_block[(y - y0) // g.stride], g.col_of_block[(x - x0) // g.stride]
                if r >= 0 and c >= 0:
                    ref[y, x] = vals[r * len(g.xs) + c]
        assert np.array_equal(got, ref)
        assert np.array_equal(g.fill(vals, -5.0), got)  # second call through the cached index


def test_assign_grid_equals_sampling_the_map_and_scoring_every_column():
    """The fast path's scoring against the slow reference: read the map at every grid point with
    ``sample_map`` (grid_sample) and take the cosine to the normalised centres column by column."""
    from offroadlib.inference.grid_scores import assign_grid

    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    for _ in range(100):
        d, h, w = (int(v) for v in (rng.integers(2, 40), rng.integers(1, 12), rng.integers(1, 15)))
        big_h, big_w = 8 * h, 8 * w
        f = torch.randn(1, d, h, w)
        us = np.sort(rng.uniform(-5, big_w + 5, int(rng.integers(1, 30))))
        vs = np.sort(rng.uniform(-5, big_h + 5, int(rng.integers(1, 20))))
        c = torch.randn(int(rng.integers(1, 7)), d)
        gx, gy = torch.as_tensor(us, dtype=torch.float32), torch.as_tensor(vs, dtype=torch.float32)
        uv = torch.stack(torch.broadcast_tensors(gx[None, :], gy[:, None]), dim=-1)[None]
        z = sample_map(f, uv, (big_h, big_w), raw=True)[0].reshape(d, -1)
        cos = torch.nn.functional.normalize(c, dim=1) @ (z / torch.linalg.vector_norm(z, dim=0))
        lab, sim, mar = assign_grid(f[0], us, vs, (big_h, big_w), c)
        assert torch.equal(lab, cos.argmax(0))
        assert torch.allclose(sim, cos.max(0).values, atol=1e-4)
        if c.shape[0] >= 2:
            top = torch.topk(cos, 2, dim=0).values
            assert torch.allclose(mar, top[0] - top[1], atol=1e-4)


def test_frozen_is_traced_once_when_threads_ask_at_once(monkeypatch):
    """`segment`'s workers call the student together on their first frames: one traced copy, shared."""
    import threading

    from offroadlib.inference import exact as ex

    calls = []
    real = torch.jit.trace

    def slow_trace(*a, **k):
        calls.append(1)
        threading.Event().wait(0.2)  # the other thread arrives meanwhile
        return real(*a, **k)

    monkeypatch.setattr(torch.jit, "trace", slow_trace)
    net = DenseStudent(DenseConfig(dim=8, widths=(8, 8, 8, 8), fg_size=8)).eval()
    x = torch.rand(1, 3, 32, 48)
    got, start = [], threading.Barrier(3)

    def ask():
        start.wait()
        got.append(ex.frozen(net, x))

    threads = [threading.Thread(target=ask) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(calls) == 1 and len({id(g) for g in got}) == 1
