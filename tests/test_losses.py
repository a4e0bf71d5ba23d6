"""InfoNCE against a hand-written loop and the analytic value -log(1/(n+1))."""
from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from offroadlib.errors import OffroadError
from offroadlib.method.losses import info_nce, info_nce_logits


def _loop(q, p, n, tau):
    total = 0.0
    for b in range(q.shape[0]):
        pos = math.exp(float(q[b] @ p[b]) / tau)
        neg = sum(math.exp(float(q[b] @ n[b, i]) / tau) for i in range(n.shape[1]))
        total += -math.log(pos / (pos + neg))
    return total / q.shape[0]


@pytest.mark.parametrize("b,n,tau", [(1, 1, 0.07), (5, 16, 0.07), (3, 4, 0.5)])
def test_matches_loop(b, n, tau):
    g = torch.Generator().manual_seed(b * 100 + n)
    q = F.normalize(torch.randn(b, 8, generator=g, dtype=torch.float64), dim=1)
    p = F.normalize(torch.randn(b, 8, generator=g, dtype=torch.float64), dim=1)
    neg = F.normalize(torch.randn(b, n, 8, generator=g, dtype=torch.float64), dim=2)
    assert float(info_nce(q, p, neg, tau)) == pytest.approx(_loop(q, p, neg, tau), rel=1e-6)
    assert info_nce_logits(q, p, neg, tau).shape == (b, 1 + n)


@pytest.mark.parametrize("n", [1, 16])
def test_equal_similarities(n):
    q = F.normalize(torch.randn(4, 8), dim=1)
    assert float(info_nce(q, q, q[:, None].expand(4, n, 8))) == pytest.approx(-math.log(1 / (n + 1)), rel=1e-5)


def test_perfect_separation_and_gradient():
    q = torch.eye(4)[:2].requires_grad_()
    neg = -torch.eye(4)[:2, None].expand(2, 3, 4)
    loss = info_nce(q, torch.eye(4)[:2], neg, 0.07)
    assert float(loss.detach()) < 1e-7  # exp(-2/0.07) * 3 ~ 1e-12
    bad = info_nce(q, -torch.eye(4)[:2], torch.eye(4)[:2, None].expand(2, 3, 4), 0.07)
    assert float(bad.detach()) > 2 / 0.07  # positive at -1, negatives at +1: about 2/tau + log(3)
    bad.backward()
    assert torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0


def test_validation():
    q = torch.zeros(2, 4)
    for tau in (0.0, 1e-5, -1.0, float("inf"), float("nan")):
        with pytest.raises(OffroadError, match="tau"):
            info_nce(q, q, q[:, None], tau)
    with pytest.raises(OffroadError, match="negatives"):
        info_nce(q, q, q, 0.07)
    with pytest.raises(OffroadError, match="negatives"):
        info_nce(q, q[:1], q[:, None], 0.07)
