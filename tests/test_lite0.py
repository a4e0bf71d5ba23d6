"""EfficientNet-Lite0 with its ImageNet weights (``offroadlib.method.lite0``), and the whole-frame network on it."""
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from skimage import data

from offroadlib.config import FRAME_BACKBONES, FrameConfig
from offroadlib.errors import OffroadError
from offroadlib.method.frame_net import FrameNet
from offroadlib.method.frame_train import train_frame_net
from offroadlib.method.lite0 import SHA256, VARIANTS, Lite0, SameConv, imagenet_weights, load_imagenet
from tests.test_frame_net import items_of, manifest  # noqa: F401  (the fixture)


@pytest.fixture(scope="module")
def imagenet():
    net = Lite0().eval()
    assert load_imagenet(net) == SHA256
    return net


@pytest.mark.parametrize("n", [7, 8, 9, 16])
def test_same_padding_is_tensorflows(n):
    """Output ceil(n / 2), and the odd pixel of padding after (TensorFlow's 'SAME'), against an explicit pad."""
    torch.manual_seed(0)
    conv = SameConv(2, 3, 5, 2, bias=False)
    x = torch.rand(1, 2, n, n + 1)
    y = conv(x)
    assert y.shape[-2:] == (-(-n // 2), -(-(n + 1) // 2))
    ph, pw = max((-(-n // 2) - 1) * 2 + 5 - n, 0), max((-(-(n + 1) // 2) - 1) * 2 + 5 - n - 1, 0)
    ref = F.conv2d(F.pad(x, [pw // 2, pw - pw // 2, ph // 2, ph - ph // 2]), conv.weight, stride=2)
    assert torch.allclose(y, ref)


def test_imagenet_weights_name_the_photographs(imagenet):
    """scikit-image's cat and cup of coffee at 224 px: their ImageNet classes come first (cats 281-285; espresso,
    cup, coffee mug 967 / 968 / 504). Random weights would not."""
    top = {}
    for name in ("chelsea", "coffee"):
        x = torch.as_tensor(getattr(data, name)()).permute(2, 0, 1)[None].float() / 255
        with torch.no_grad():
            top[name] = int(imagenet(F.interpolate(x, size=(224, 224), mode="bilinear", antialias=True)).argmax())
    assert 281 <= top["chelsea"] <= 285 and top["coffee"] in (967, 968, 504), top


def test_weights_are_checked_and_never_unpickled(tmp_path, monkeypatch):
    other = tmp_path / "other.pth"
    torch.save({"x": torch.zeros(1)}, other)
    with pytest.raises(OffroadError, match="SHA-256"):
        load_imagenet(Lite0(), other)
    with pytest.raises(OffroadError, match="cannot load as lite0"):
        load_imagenet(Lite0(), other, check=False)

    class Evil:
        def __reduce__(self):
            return (print, ("unpickled",))

    evil = tmp_path / "evil.pth"
    torch.save({"x": Evil()}, evil)
    with pytest.raises(OffroadError, match="evil.pth: cannot load"):
        load_imagenet(Lite0(), evil, check=False)
    monkeypatch.setenv("OFFROADLIB_LITE0_WEIGHTS", str(tmp_path / "missing.pth"))
    with pytest.raises(OffroadError, match="missing.pth: lite0 ImageNet weights not found"):
        imagenet_weights()
    with pytest.raises(OffroadError, match="backbone scratch or lite0-2"):
        FrameConfig(backbone="resnet")
    assert set(FRAME_BACKBONES) == {"scratch", *VARIANTS}  # the config's list is the variants the library builds


def test_frame_network_on_lite0_starts_from_imagenet_and_keeps_its_statistics(manifest, imagenet):  # noqa: F811
    """Training starts from the ImageNet weights, moves them (at a tenth of the head's rate), leaves the backbone's
    BatchNorm statistics as loaded, is seeded, and learns; the scratch layers are absent."""
    cfg = FrameConfig(dim=8, work_width=64, crop_width=60, steps=20, lr=3e-3, backbone="lite0")
    net, log = train_frame_net(items_of(manifest), cfg, seed=0)
    again, _ = train_frame_net(items_of(manifest), cfg, seed=0)
    ref, sd = imagenet.state_dict(), net.state_dict()
    assert log["backbone"] == "lite0" and log["imagenet_sha256"] == SHA256 and not hasattr(net, "s1")
    assert all(torch.equal(sd[k], again.state_dict()[k]) for k in sd)
    stats = [k for k in ref if "running" in k and f"lite.{k}" in sd]
    assert stats and all(torch.equal(sd[f"lite.{k}"], ref[k]) for k in stats)
    assert not torch.equal(sd["lite._blocks.0._depthwise_conv.weight"], ref["_blocks.0._depthwise_conv.weight"])
    assert log["loss_last"] < log["loss_first"]
    net.train()
    assert net.lite._bn0.training is False and net.head.training is True
    assert FrameNet(cfg).state_dict().keys() == sd.keys()


def test_frozen_stages_keep_their_imagenet_weights(manifest, imagenet):  # noqa: F811
    """``freeze`` 2: the stem and the stride-4 and stride-8 stages end training as loaded, the later stages and the
    head move; 0 and 4 freeze nothing and everything; a scratch network has no weights to keep."""
    cfg = FrameConfig(dim=8, work_width=64, crop_width=60, steps=10, lr=3e-3, backbone="lite0", freeze=2)
    net, log = train_frame_net(items_of(manifest), cfg, seed=0)
    ref, sd = imagenet.state_dict(), net.state_dict()
    last = net.lite.taps[1]  # the block that ends the stride-8 stage
    kept = [k for k in ref if k.startswith(("_conv_stem", "_bn0")) or
            (k.startswith("_blocks.") and int(k.split(".")[1]) <= last)]
    later = [k for k in ref if k.startswith("_blocks.") and int(k.split(".")[1]) > last and "running" not in k
             and f"lite.{k}" in sd and "num_batches" not in k]
    assert kept and later and all(torch.equal(sd[f"lite.{k}"], ref[k]) for k in kept)
    assert any(not torch.equal(sd[f"lite.{k}"], ref[k]) for k in later)
    assert log["loss_last"] < log["loss_first"]
    assert all(p.requires_grad for p in FrameNet(FrameConfig(backbone="lite0")).parameters())
    assert not any(p.requires_grad for p in FrameNet(FrameConfig(backbone="lite0", freeze=4)).lite.parameters())
    with pytest.raises(OffroadError, match="freeze 0-4"):
        FrameConfig(freeze=1)  # scratch
    with pytest.raises(OffroadError, match="freeze 0-4"):
        FrameConfig(backbone="lite0", freeze=5)


@pytest.mark.parametrize("variant,size", [("lite1", 240), ("lite2", 260)])
def test_larger_siblings_load_their_weights_and_name_the_photographs(variant, size):
    """Lite1 and Lite2 (``VARIANTS``): the layout loads the published file as it is (hash checked), the cat and the
    coffee come first at the variant's own input size, and the frame network takes the variant's four maps."""
    from offroadlib.method.lite0 import VARIANTS

    try:
        imagenet_weights(variant=variant)
    except OffroadError as exc:
        pytest.skip(str(exc))
    net = Lite0(variant=variant).eval()
    assert load_imagenet(net) == VARIANTS[variant].sha256 and len(net._blocks) == 21
    top = {}
    for name in ("chelsea", "coffee"):
        x = torch.as_tensor(getattr(data, name)()).permute(2, 0, 1)[None].float() / 255
        with torch.no_grad():
            top[name] = int(net(F.interpolate(x, size=(size, size), mode="bilinear", antialias=True)).argmax())
    assert 281 <= top["chelsea"] <= 285 and top["coffee"] in (967, 968, 504), top
    frame = FrameNet(FrameConfig(dim=8, backbone=variant)).eval()
    maps = frame.pyramid(torch.rand(1, 3, 64, 96))
    assert tuple(m.shape[1] for m in maps) == VARIANTS[variant].channels
    assert tuple(frame(torch.rand(1, 3, 64, 96)).shape) == (1, 8, 16, 24)
    with pytest.raises(OffroadError, match="cannot load as"):
        load_imagenet(Lite0(variant=variant), imagenet_weights(variant="lite0"), check=False)  # another layout
    with pytest.raises(OffroadError, match="not one of"):
        Lite0(variant="lite9")
