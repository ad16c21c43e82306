"""Dense k-nearest-neighbour graphs on padded, masked point batches (pairwise distances + ``topk``)."""

from __future__ import annotations

import torch


def knn(features: torch.Tensor, valid: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """k nearest neighbours of every point among the *valid* points of its own cloud (self included).

    Args:
        features: ``[B, N, C]`` coordinates (or features) the distances are measured in.
        valid: ``[B, N]`` bool, False for padding rows.
        k: neighbours wanted; at most ``N`` are returned.

    Returns:
        ``idx`` ``[B, N, k']`` (long, indices into dim 1, ``k' = min(k, N)``) ordered by distance, and
        ``nbr_valid`` ``[B, N, k']`` bool: False where a cloud has fewer than ``k'`` valid points and the
        slot was filled with a padding row. Padding rows are never a valid neighbour; the rows of padding
        points themselves are meaningless (callers mask them).
    """
    if features.dim() != 3 or valid.shape != features.shape[:2]:
        raise ValueError(f"knn: features [B, N, C] and valid [B, N] expected, got {tuple(features.shape)} "
                         f"and {tuple(valid.shape)}")
    n = features.shape[1]
    kk = min(int(k), n)
    # squared distances via |a|^2 - 2 a.b + |b|^2 (one matmul, as DGCNN); clamp the rounding below zero
    sq = (features * features).sum(-1)
    d2 = sq.unsqueeze(2) - 2.0 * torch.bmm(features, features.transpose(1, 2)) + sq.unsqueeze(1)
    d2 = d2.clamp_min(0.0)
    # a point is always its own nearest neighbour (exactly zero), whatever the rounding
    eye = torch.eye(n, dtype=torch.bool, device=features.device).unsqueeze(0)
    d2 = d2.masked_fill(eye, -1.0)
    d2 = d2.masked_fill(~valid.unsqueeze(1), float("inf"))
    dist, idx = torch.topk(d2, kk, dim=-1, largest=False, sorted=True)
    nbr_valid = torch.isfinite(dist)
    return idx, nbr_valid


def gather_neighbours(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``x [B, N, C]``, ``idx [B, M, k]`` -> ``[B, M, k, C]``: ``out[b, i, j] = x[b, idx[b, i, j]]``."""
    b, n, c = x.shape
    _, m, k = idx.shape
    offset = (torch.arange(b, device=x.device) * n).view(b, 1, 1)
    flat = (idx + offset).reshape(-1)
    return x.reshape(b * n, c).index_select(0, flat).view(b, m, k, c)
