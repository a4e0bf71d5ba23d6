"""The shared optimiser: the multi-tensor Adam gives the per-tensor Adam's weights bit for bit."""
from __future__ import annotations

import copy

import pytest
import torch

from offroadlib.method.encoder import PatchEncoder
from offroadlib.schedule import adam, cosine_decay


@pytest.mark.parametrize("weight_decay", [0.0, 1e-3])
def test_foreach_adam_equals_per_tensor_adam(weight_decay):
    torch.manual_seed(0)
    ref = PatchEncoder(6, 16, width=0.25, input_size=32)
    new, init = copy.deepcopy(ref), copy.deepcopy(ref.state_dict())
    opts = [torch.optim.Adam(ref.parameters(), lr=1e-3, weight_decay=weight_decay, foreach=False),
            adam(new.parameters(), lr=1e-3, weight_decay=weight_decay)]
    x = torch.rand(12, 6, 32, 32)
    for step in range(5):
        for model, opt in zip((ref, new), opts):
            for g in opt.param_groups:
                g["lr"] = cosine_decay(1e-3, step, 5)
            opt.zero_grad(set_to_none=True)
            model(x)[:, 0].sum().backward()
            opt.step()
    a, b = ref.state_dict(), new.state_dict()
    assert not torch.equal(a["head.weight"], init["head.weight"])  # the steps moved the weights
    for k in a:
        assert torch.equal(a[k], b[k]), k
