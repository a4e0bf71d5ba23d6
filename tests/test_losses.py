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


def _supcon_loop(z, group, frame, tau):
    terms = []
    for i in range(z.shape[0]):
        others = [a for a in range(z.shape[0]) if a != i and frame[a] == frame[i]]
        pos = [a for a in others if group[a] == group[i]]
        if not pos or len(pos) == len(others):
            continue
        den = sum(math.exp(float(z[i] @ z[a]) / tau) for a in others)
        terms.append(-sum(math.log(math.exp(float(z[i] @ z[p]) / tau) / den) for p in pos) / len(pos))
    return sum(terms) / len(terms)


@pytest.mark.parametrize("n,tau,seed", [(12, 0.07, 0), (30, 0.2, 1), (7, 0.5, 2)])
def test_frame_supcon_matches_loop(n, tau, seed):
    from offroadlib.method.losses import frame_supcon
    g = torch.Generator().manual_seed(seed)
    z = F.normalize(torch.randn(n, 8, generator=g, dtype=torch.float64), dim=1)
    frame = torch.randint(0, 3, (n,), generator=g)
    group = frame * 10 + torch.randint(0, 3, (n,), generator=g)  # labels mean something only within a frame
    assert float(frame_supcon(z, group, frame, tau)) == pytest.approx(_supcon_loop(z, group, frame, tau), rel=1e-6)


def test_frame_supcon_ignores_other_frames_and_keeps_finite_gradients():
    from offroadlib.method.losses import frame_supcon
    g = torch.Generator().manual_seed(5)
    z = F.normalize(torch.randn(6, 4, generator=g), dim=1)
    group, frame = torch.tensor([0, 0, 1, 1, 2, 3]), torch.tensor([0, 0, 0, 0, 1, 2])
    base = frame_supcon(z[:4], group[:4], frame[:4])
    zz = z.clone().requires_grad_(True)
    out = frame_supcon(zz, group, frame)  # samples 4 and 5 are alone in their frames: no pair, no term
    assert float(out.detach()) == pytest.approx(float(base), rel=1e-6)
    out.backward()
    assert torch.isfinite(zz.grad).all() and float(zz.grad[4:].abs().max()) == 0.0
    with pytest.raises(OffroadError, match="no sample"):
        frame_supcon(z[4:], group[4:], frame[4:])
    with pytest.raises(OffroadError, match="expects"):
        frame_supcon(z, group[:3], frame)
