"""Encoder: shapes, unit norm, input sizes 32/64/224, 3 or 6 channels, errors, BN untouched at build."""
from __future__ import annotations

import pytest
import torch

from offroadlib.config import ENCODER_ARCHS, TrainConfig
from offroadlib.method.encoder import PatchEncoder, ResNetEncoder, build_model
from offroadlib.errors import OffroadError

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


@pytest.mark.parametrize("size,ch", [(32, 6), (64, 6), (64, 3), (224, 6)])
def test_shapes_and_norm(size, ch):
    torch.manual_seed(0)
    m = PatchEncoder(ch, 16, width=0.125 if size == 224 else 0.25, input_size=size)
    x = torch.rand(3, ch, size, size)
    z = m(x)
    assert z.shape == (3, 16)
    torch.testing.assert_close(z.norm(dim=1), torch.ones(3))
    assert m.features(x).shape == (3, m.feature_dim)
    assert m.eval()(x[:1]).shape == (1, 16)


def test_macs_and_width():
    a, b = PatchEncoder(6, 128, 0.5, 64), PatchEncoder(6, 128, 0.25, 64)
    assert 20e6 < a.macs() < 35e6 and b.macs() < a.macs() / 2.5


def test_bn_statistics_untouched_by_construction():
    m = PatchEncoder(6, 8, 0.25, 64)
    bns = [mod for mod in m.modules() if isinstance(mod, torch.nn.BatchNorm2d)]
    assert all(int(bn.num_batches_tracked) == 0 and torch.equal(bn.running_var, torch.ones_like(bn.running_var))
               for bn in bns) and m.training


@pytest.mark.parametrize("device", DEVICES)
def test_gradients_and_device(device):
    m = PatchEncoder(6, 8, 0.25, 64).to(device)
    x = torch.rand(4, 6, 64, 64, device=device)
    z = m(x)
    assert z.device.type == device
    (z[:, 0]).sum().backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in m.parameters())


def test_errors():
    with pytest.raises(OffroadError, match="in_channels"):
        PatchEncoder(4)
    with pytest.raises(OffroadError, match="input_size"):
        PatchEncoder(6, input_size=16)
    m = PatchEncoder(6, 8, 0.25, 64)
    with pytest.raises(OffroadError, match="expects"):
        m(torch.rand(2, 3, 64, 64))
    with pytest.raises(OffroadError, match="expects"):
        m(torch.rand(2, 6, 32, 32))


def test_alexnet_s2_sees_space_at_32px():
    """conv3-conv5 run on maps larger than 1x1 at 32 px input with the stride-2 variant (not with the paper's)."""
    import torch.nn as nn

    def conv_maps(arch):
        m = PatchEncoder(6, 8, 0.25, 32, arch).eval()
        sizes = []
        hooks = [c.register_forward_hook(lambda mod, i, o: sizes.append(o.shape[-1]))
                 for c in m.conv if isinstance(c, nn.Conv2d)]
        m(torch.zeros(1, 6, 32, 32))
        for h in hooks:
            h.remove()
        return sizes

    assert conv_maps("alexnet")[2:] == [1, 1, 1]
    assert conv_maps("alexnet_s2")[2:] == [3, 3, 3]
    with pytest.raises(OffroadError):
        PatchEncoder(6, 8, 0.25, 32, "vgg")


@pytest.mark.parametrize("size,ch", [(32, 6), (64, 3)])
def test_resnet18_shapes_norm_and_build(size, ch):
    torch.manual_seed(0)
    m = ResNetEncoder(ch, 16, 0.125, size)
    x = torch.rand(3, ch, size, size)
    z = m(x)
    assert z.shape == (3, 16) and m.features(x).shape == (3, m.feature_dim)
    torch.testing.assert_close(z.norm(dim=1), torch.ones(3))
    b = build_model(TrainConfig(arch="resnet18", width=0.125, input_size=32, dim=16))
    assert isinstance(b, ResNetEncoder) and b.arch == "resnet18" and b.input_size == 32
    with pytest.raises(OffroadError, match="expects"):
        m(torch.rand(2, ch, size + 32, size + 32))
    with pytest.raises(OffroadError, match="arch"):
        TrainConfig(arch="vgg")


def test_resnet18_cost_and_spatial_maps():
    """Every 3x3 conv of stage 4 runs on a 4x4 map at 32 px; the cost is the docstring's (36 M MACs at width 0.25)."""
    import torch.nn as nn
    m = ResNetEncoder(6, 64, 0.25, 32).eval()
    sizes = []
    hooks = [c.register_forward_hook(lambda mod, i, o: sizes.append(o.shape[-1]))
             for c in m.conv.modules() if isinstance(c, nn.Conv2d) and c.kernel_size == (3, 3)]
    m(torch.zeros(1, 6, 32, 32))
    for h in hooks:
        h.remove()
    assert sizes[0] == 32 and sizes[-1] == 4 and min(sizes) == 4
    assert 30e6 < m.macs() < 40e6 and ResNetEncoder(6, 64, 0.125, 32).macs() < m.macs() / 3


def test_resnet18_trains_and_round_trips(tmp_path):
    """Gradients reach every weight; a saved resnet18 model loads back to the same embeddings."""
    cfg = TrainConfig(arch="resnet18", width=0.125, input_size=32, dim=8)
    m = build_model(cfg)
    (m(torch.rand(4, 6, 32, 32))[:, 0]).sum().backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in m.parameters())
    from offroadlib.method.checkpoint import load_model, save_model
    m.eval()
    x = torch.rand(2, 6, 32, 32)
    save_model(tmp_path, m, cfg.to_dict())
    back, cfg2 = load_model(tmp_path)
    assert cfg2.arch == "resnet18"
    torch.testing.assert_close(back(x), m(x))


def test_every_config_arch_builds():
    """Each name the config accepts builds an encoder of that arch (config.ENCODER_ARCHS is the one list)."""
    for arch in ENCODER_ARCHS:
        m = build_model(TrainConfig(arch=arch, width=0.125, input_size=32, dim=8))
        assert m.arch == arch and m(torch.rand(2, 6, 32, 32)).shape == (2, 8)
