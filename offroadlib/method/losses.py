"""InfoNCE, exactly equation (1) of the paper.

``L = -log( exp(z.z+ / tau) / (exp(z.z+ / tau) + sum_i exp(z.z-_i / tau)) )``, averaged over the batch.
It is a cross-entropy over ``logits: (B, 1 + n)`` whose column 0 is the positive. No memory bank:
positives and negatives are encoded at every step.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from ..config import MIN_TAU
from ..errors import OffroadError

__all__ = ["info_nce_logits", "info_nce", "MIN_TAU"]


def info_nce_logits(query: torch.Tensor, positive: torch.Tensor, negatives: torch.Tensor,
                    tau: float = 0.07) -> torch.Tensor:
    """Logits ``(B, 1 + n)``: column 0 = ``q.z+ / tau``, columns 1.. = ``q.z-_i / tau``.

    Args:
        query: ``(B, D)``; positive: ``(B, D)``; negatives: ``(B, n, D)`` (unit vectors in the method).
        tau: temperature (> ``MIN_TAU``).
    Raises:
        OffroadError: mismatched shapes or a temperature near zero / not finite.
    """
    if not (isinstance(tau, (int, float)) and tau > MIN_TAU and tau < float("inf")):
        raise OffroadError(f"temperature tau must be a finite number > {MIN_TAU}, got {tau}")
    if query.ndim != 2 or positive.shape != query.shape or negatives.ndim != 3 \
            or negatives.shape[0] != query.shape[0] or negatives.shape[2] != query.shape[1]:
        raise OffroadError(f"info_nce expects query (B, D), positive (B, D), negatives (B, n, D); got "
                           f"{tuple(query.shape)}, {tuple(positive.shape)}, {tuple(negatives.shape)}")
    l_pos = (query * positive).sum(dim=1, keepdim=True)  # (B, 1)
    l_neg = torch.einsum("bd,bnd->bn", query, negatives)  # b = batch, n = negative, d = feature: (B, n)
    return torch.cat([l_pos, l_neg], dim=1) / tau  # logits: (B, 1 + n)


def info_nce(query: torch.Tensor, positive: torch.Tensor, negatives: torch.Tensor, tau: float = 0.07) -> torch.Tensor:
    """InfoNCE loss (scalar, mean over the batch) of equation (1).

    Examples:
        >>> q = torch.nn.functional.normalize(torch.ones(2, 4), dim=1)
        >>> round(float(info_nce(q, q, q[:, None].expand(2, 16, 4))), 4)  # equal similarities: log(17)
        2.8332
    """
    logits = info_nce_logits(query, positive, negatives, tau)
    if logits.dtype in (torch.float16, torch.bfloat16):  # the softmax in float32 under autocast
        logits = logits.float()
    target = torch.zeros(logits.shape[0], dtype=torch.long, device=logits.device)
    return F.cross_entropy(logits, target)
