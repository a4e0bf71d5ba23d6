"""Tests for offroadlib.evaluation.evaluate on a tiny hand-built manifest (and the real encoder when present)."""
import numpy as np
import pytest

from offroadlib.evaluation.baselines import handcrafted_embed_fn, random_init_embed_fn
from offroadlib.method.cluster import assign
from offroadlib.errors import OffroadError
from offroadlib.evaluation.evaluate import (anchor_scores, embed_anchors, eval_frames, evaluate_anchors,
                                 evaluate_segmentation, train_centres)
from offroadlib.io import write_png
from offroadlib.data.manifest import Manifest, load_manifest, save_manifest
from offroadlib.data.records import Anchor, Calibration, ClassInfo, Frame

H, W = 64, 96


def _scene(rng, split_at):
    """Bottom half: class 0 smooth grey | class 1 textured green | class 2 red; top half: 9 = ignored sky."""
    img = np.zeros((H, W, 3), np.uint8)
    mask = np.full((H, W), 9, np.int32)
    img[: H // 2] = (120, 160, 230)
    a, b = split_at
    img[H // 2:, :a] = (128, 128, 128)
    img[H // 2:, a:b] = np.where(rng.random((H // 2, b - a, 1)) < 0.5, (20, 90, 20), (90, 200, 90))
    img[H // 2:, b:] = (190, 40, 40)
    mask[H // 2:, :a], mask[H // 2:, a:b], mask[H // 2:, b:] = 0, 1, 2
    img = np.clip(img.astype(int) + rng.integers(-6, 7, img.shape), 0, 255).astype(np.uint8)
    return img, mask, [(a // 2, 0), ((a + b) // 2, 1), ((b + W) // 2, 2)]


@pytest.fixture(scope="module")
def manifest(tmp_path_factory) -> Manifest:
    root = tmp_path_factory.mktemp("evalset")
    rng = np.random.default_rng(0)
    frames = []
    for i, (split, cut) in enumerate([("train", (30, 60)), ("train", (36, 70)), ("test", (26, 62)), ("test", (40, 66))]):
        img, mask, cols = _scene(rng, cut)
        write_png(root / f"images/{i}.png", img)
        write_png(root / f"masks/{i}.png", mask.astype(np.uint8))
        # labels are per-frame ids: permute them per frame to check nothing assumes global ids
        perm = rng.permutation(3)
        anchors = [Anchor(box=(max(0, x - 4), y, 8, 8), label=int(perm[c])) for x, c in cols for y in (36, 48)]
        frames.append(Frame(id=f"f{i}", image=f"images/{i}.png", mask=f"masks/{i}.png", split=split, anchors=anchors))
    m = Manifest(dataset="synthetic", calibration=Calibration(image_size=(W, H)), ignore_ids=[9],
                 classes=[ClassInfo(id=c, name=n, color=(0, 0, 0)) for c, n in enumerate(["road", "grass", "red"])],
                 frames=frames)
    save_manifest(m, root / "manifest.yaml")
    return load_manifest(root / "manifest.yaml")


def test_handcrafted_pipeline_scores_clean_scene(manifest):
    fn = handcrafted_embed_fn(fg_size=8, bg_scale=None)
    centres, train = train_centres(fn, manifest, k=3, seed=0)
    assert fn.fitted and centres.shape == (3, fn.dim) and len(train.labels) == 12
    assert set(train.frame_ids) == {"f0", "f1"}
    res = evaluate_anchors(fn, centres, manifest=manifest, split="test")
    assert res["n_frames"] == 2 and res["accuracy"] == 1.0 and res["ari"] == 1.0
    seg = evaluate_segmentation(fn, manifest, None, centres, roi="bottom_half", stride=4)
    assert seg["n_frames"] == 2 and seg["frame_ids"] == ["f2", "f3"]
    assert seg["miou"] > 0.8 and seg["accuracy"] > 0.9
    assert set(seg["per_class_iou"]) == {0, 1, 2}          # sky (9) ignored, never scored
    assert seg["n_pixels"] == 2 * (H // 2) * W              # only the ROI is evaluated
    assert sorted(seg["mapping"].values()) == [0, 1, 2]
    assert len(seg["segmentations"]) == 2 and seg["seconds_per_frame"] > 0


def test_shuffled_centres_give_worse_anchor_scores_than_fitted(manifest):
    fn = handcrafted_embed_fn(fg_size=8, bg_scale=None)
    centres, _ = train_centres(fn, manifest, k=3, seed=0)
    test = embed_anchors(fn, manifest, "test")
    assert [f.id for f in test.frames] == ["f2", "f3"] and list(np.unique(test.frame_index)) == [0, 1]
    rng = np.random.default_rng(0)
    bad = rng.normal(size=centres.shape)
    good = anchor_scores(test, centres)
    worse = anchor_scores(test, bad)
    assert worse["accuracy"] < good["accuracy"]
    assert good["clusters"].shape == (len(test),)
    with pytest.raises(OffroadError, match="no annotated frames"):
        embed_anchors(fn, manifest, "val")


def test_eval_frames_never_returns_training_frames(manifest):
    assert [f.id for f in eval_frames(manifest)] == ["f2", "f3"]
    assert [f.id for f in eval_frames(manifest, 1)] == ["f2"]
    assert not {f.split for f in eval_frames(manifest)} & {"train"}


def test_evaluate_segmentation_errors(manifest):
    fn = handcrafted_embed_fn(fg_size=8, bg_scale=None)
    with pytest.raises(OffroadError, match="no frame"):
        evaluate_segmentation(fn, manifest, [], np.eye(3, fn.dim))


def test_random_encoder_embed_fn_through_segment_exact(manifest):
    """Integration with the real encoder: labels equal argmax over directly embedded windows."""
    from offroadlib.method.embed import embed_boxes
    from offroadlib.inference.segment import segment_exact, window_centers
    from offroadlib.config import TrainConfig

    cfg = TrainConfig(fg_size=16, bg_scale=2.0, input_size=32, width=0.25, dim=16)
    fn = random_init_embed_fn(cfg, seed=0, batch=64)
    model = fn.model
    assert fn.fg_size == 16 and not model.training
    centres, anchors = train_centres(fn, manifest, k=3, seed=0)
    assert anchors.features.shape == (12, 16)
    frame = manifest.frame("f2")
    img = manifest.load_image(frame)
    seg = segment_exact(fn, img, centres, stride=8, batch=50)
    c, g = window_centers(H, W, "bottom_half", 8, 16)
    lab, _, _ = assign(embed_boxes(model, img, c, cfg), centres)
    np.testing.assert_array_equal(seg.labels, g.fill(lab, -1))
    res = evaluate_segmentation(fn, manifest, ["f2"], centres, stride=8)
    assert 0 <= res["miou"] <= 1 and res["n_frames"] == 1


def test_real_rugd_handcrafted_beats_chance(tmp_path, shared):
    """Real RUGD frames (6 class groups, simulated anchors): pixel scores against the real masks."""
    from offroadlib.data.adapters.simulate import simulate_manifest_anchors
    from offroadlib.data.adapters.groups import grouped_manifest
    from offroadlib.data.adapters.rugd import import_rugd
    from offroadlib.evaluation.metrics import hungarian_scores

    root = shared("rugd_dev")
    m = import_rugd(root, tmp_path / "rugd" / "manifest.yaml",
                    test_sequences=("trail-3", "trail-4", "trail-6", "trail-11", "village", "trail-15"))
    g = grouped_manifest(m, None, tmp_path / "rugd" / "groups.yaml")
    g, _ = simulate_manifest_anchors(g, per_frame=20, seed=0)
    save_manifest(g, tmp_path / "rugd" / "groups_anchors.yaml")
    g = load_manifest(tmp_path / "rugd" / "groups_anchors.yaml")
    fn = handcrafted_embed_fn(fg_size=34, bg_scale=4.0)
    centres, train = train_centres(fn, g, k=6, seed=0)
    assert set(train.frame_ids) == {f.id for f in g.frames if f.split == "train"}
    test_ids = [f.id for f in g.frames if f.split == "test"][:3]
    res = evaluate_segmentation(fn, g, test_ids, centres, stride=16)
    assert res["n_frames"] == 3 and g.ignore_ids == [255]
    # chance level: every segmented pixel gets a uniform random cluster, same matching procedure
    rng = np.random.default_rng(0)
    rand = [np.where(s.valid, rng.integers(0, 6, s.labels.shape), -1) for s in res["segmentations"]]
    chance = hungarian_scores(rand, [g.load_mask(g.frame(i)) for i in test_ids], ignore_ids=[255], n_pred=6)
    assert chance["n_pixels"] == res["n_pixels"]
    assert res["accuracy"] > 1.5 * chance["accuracy"] and res["miou"] > 1.5 * chance["miou"]


def test_clip_background_window_and_stride_scale_with_each_manifests_width(manifest, tmp_path):
    """Two manifests of one scene at 96 and 192 px width: the model fitted at 96 px embeds the wide one
    with twice the clip and background and segments it with twice the window and stride."""
    from offroadlib.evaluation.evaluate import embed_at_width, scaled_stride, score_models
    from offroadlib.evaluation.baselines import HandcraftedEmbed

    calls: list[tuple[int, int, int]] = []

    class Spy(HandcraftedEmbed):
        def __call__(self, image, centers):
            calls.append((image.shape[1], self.fg_size, self.bg_size))
            return super().__call__(image, centers)

    frames = []
    for f in manifest.frames:  # the same frames, nearest-upscaled x2, boxes x2
        img = np.repeat(np.repeat(manifest.load_image(f), 2, 0), 2, 1)
        mask = np.repeat(np.repeat(manifest.load_mask(f), 2, 0), 2, 1)
        write_png(tmp_path / f"images/{f.id}.png", img)
        write_png(tmp_path / f"masks/{f.id}.png", mask.astype(np.uint8))
        frames.append(f.model_copy(update={"image": f"images/{f.id}.png", "mask": f"masks/{f.id}.png", "anchors": [
            Anchor(box=tuple(2 * v for v in a.box), label=a.label) for a in f.anchors]}))
    big = manifest.model_copy(update={"frames": frames, "calibration": Calibration(image_size=(2 * W, 2 * H))})
    save_manifest(big, tmp_path / "manifest.yaml")
    big = load_manifest(tmp_path / "manifest.yaml")
    fn = Spy(fg_size=8, bg_scale=2.0)
    centres, _ = train_centres(fn, manifest, k=3, seed=0)
    calls.clear()
    evals = {"small": (manifest, "test"), "big": (big, "test")}
    strides = {n: scaled_stride(4, m.calibration.width, W) for n, (m, _) in evals.items()}
    assert strides == {"small": 4, "big": 8}
    res = score_models({"hand": (fn, centres)}, evals, 3, n_seg=None, stride=strides, path="exact", keep=True,
                       train_width=W)["hand"]
    assert {(2 * W, 16, 32), (W, 8, 16)} == set(calls)          # anchors and windows: clip and background x2
    assert res["big"]["segs"][0].stride == 8 and res["small"]["segs"][0].stride == 4
    assert res["small"]["accuracy"] == 1.0 and res["big"]["n_frames"] == 2
    assert embed_at_width(fn, W, W) is fn and fn.fg_size == 8             # the fitted model itself is unchanged
