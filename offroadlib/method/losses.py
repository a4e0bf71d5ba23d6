"""InfoNCE, exactly equation (1) of the paper.

``L = -log( exp(z.z+ / tau) / (exp(z.z+ / tau) + sum_i exp(z.z-_i / tau)) )``, averaged over the batch.
It is a cross-entropy over ``logits: (B, 1 + n)`` whose column 0 is the positive. No memory bank:
positives and negatives are encoded at every step.

:func:`frame_supcon` is an option beyond the paper: the supervised contrastive loss (Khosla et al., 2020) over
every pair of a step's samples that share a frame, since anchor labels compare only within one frame.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from ..config import MIN_TAU
from ..errors import OffroadError

__all__ = ["info_nce_logits", "info_nce", "frame_supcon", "MIN_TAU"]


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


def frame_supcon(z: torch.Tensor, group: torch.Tensor, frame: torch.Tensor, tau: float = 0.07) -> torch.Tensor:
    """Supervised contrastive loss within frames: scalar, mean over the samples that have a positive and a negative.

    For sample ``i``: the positives are the other samples of its group (same frame, same label), the
    denominator runs over every other sample of its frame; samples of other frames take no part, as the
    labels say nothing across frames. ``L_i = -mean_p log(exp(z_i.z_p / tau) / sum_a exp(z_i.z_a / tau))``.

    Args:
        z: ``(N, D)`` unit vectors; group: ``(N,)`` int, one id per (frame, label); frame: ``(N,)`` int.
        tau: temperature (> ``MIN_TAU``).
    Raises:
        OffroadError: mismatched shapes, a bad temperature, or no sample with both a positive and a negative.

    Examples:
        >>> z = torch.eye(3)[[0, 0, 1, 2]]  # two copies of one patch, two orthogonal ones, one frame
        >>> g, f = torch.tensor([0, 0, 1, 2]), torch.zeros(4, dtype=torch.long)
        >>> round(float(frame_supcon(z, g, f, 0.1)), 4)  # only the two copies have a positive
        0.0001
    """
    if not (isinstance(tau, (int, float)) and tau > MIN_TAU and tau < float("inf")):
        raise OffroadError(f"temperature tau must be a finite number > {MIN_TAU}, got {tau}")
    if z.ndim != 2 or group.shape != (z.shape[0],) or frame.shape != (z.shape[0],):
        raise OffroadError(f"frame_supcon expects z (N, D), group (N,), frame (N,); got "
                           f"{tuple(z.shape)}, {tuple(group.shape)}, {tuple(frame.shape)}")
    if z.dtype in (torch.float16, torch.bfloat16):  # the softmax in float32 under autocast
        z = z.float()
    eye = torch.eye(z.shape[0], dtype=torch.bool, device=z.device)
    same_frame = (frame[:, None] == frame[None, :]) & ~eye  # (N, N)
    pos = (group[:, None] == group[None, :]) & ~eye
    logits = (z @ z.T / tau).masked_fill(~same_frame, -1e9)  # finite: a row with no partner stays finite
    log_prob = logits - torch.logsumexp(logits, dim=1, keepdim=True)
    n_pos, n_neg = pos.sum(1), (same_frame & ~pos).sum(1)
    use = (n_pos > 0) & (n_neg > 0)
    if not bool(use.any()):
        raise OffroadError("frame_supcon: no sample has both a positive and a negative in its frame")
    mean_pos = log_prob.masked_fill(~pos, 0.0).sum(1) / n_pos.clamp(min=1)
    return -mean_pos[use].mean()
