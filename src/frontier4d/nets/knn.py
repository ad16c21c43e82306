"""k-nearest-neighbour graphs: dense ``cdist`` + ``topk`` on padded batches (DGCNN's dynamic, feature-space
graph) and the per-cloud spatial graph (``cKDTree``) shared by all layers of the default net."""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree


def knn(features: torch.Tensor, valid: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """k nearest neighbours of every point among the *valid* points of its own cloud (self included).

    Args:
        features: ``[B, N, C]`` coordinates (or features) the distances are measured in.
        valid: ``[B, N]`` bool, False for padding rows.
        k: neighbours wanted; at most ``N`` are returned.

    Returns:
        ``idx`` ``[B, N, k']`` (long, indices into dim 1, ``k' = min(k, N)``) ordered by distance, and
        ``nbr_valid`` ``[B, N, k']`` bool: False where a cloud has fewer than ``k'`` valid points; such a
        slot holds the point's own index (a duplicate of the self slot, harmless under a max). Padding
        rows are never a neighbour of a valid point; the rows of padding points themselves are
        meaningless (callers mask them).
    """
    if features.dim() != 3 or valid.shape != features.shape[:2]:
        raise ValueError(
            f"knn: features [B, N, C] and valid [B, N] expected, got {tuple(features.shape)} "
            f"and {tuple(valid.shape)}"
        )
    b, n, _ = features.shape
    kk = min(int(k), n)
    # low-dimensional (spatial) graphs: exact differences, so a point's distance to itself is exactly 0;
    # feature-space graphs (DGCNN's dynamic graph, C >> 3): the faster |a|^2 - 2ab + |b|^2 matmul form
    mode = "donot_use_mm_for_euclid_dist" if features.shape[-1] <= 4 else "use_mm_for_euclid_dist"
    d2 = torch.cdist(features, features, compute_mode=mode)
    if not bool(valid.all()):
        d2 = d2.masked_fill_(~valid.unsqueeze(1), float("inf"))
    dist, idx = torch.topk(d2, kk, dim=-1, largest=False, sorted=True)
    nbr_valid = torch.isfinite(dist)
    if not bool(nbr_valid.all()):
        # fewer valid points than k: fill the empty slots with the point itself, which is always among its
        # own neighbours, so a max over the slots equals the max over the valid neighbours
        self_idx = torch.arange(n, device=features.device).view(1, n, 1).expand(b, n, kk)
        idx = torch.where(nbr_valid, idx, self_idx)
    return idx, nbr_valid


def gather_neighbours(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``x [B, N, C]``, ``idx [B, M, k]`` -> ``[B, M, k, C]``: ``out[b, i, j] = x[b, idx[b, i, j]]``."""
    b, n, c = x.shape
    _, m, k = idx.shape
    offset = (torch.arange(b, device=x.device) * n).view(b, 1, 1)
    flat = (idx + offset).reshape(-1)
    return x.reshape(b * n, c).index_select(0, flat).view(b, m, k, c)


def spatial_knn(xy: np.ndarray, k: int) -> np.ndarray:
    """The shared spatial graph of one cloud: ``k`` nearest neighbours in (x, y), self included.

    ``xy [n, 2]`` -> ``int32 [n, k]`` row indices (scipy ``cKDTree``, ~1 ms at n = 600 vs ~4.4 ms for
    ``cdist`` + ``topk``). A cloud of fewer than ``k`` points fills the missing slots with the point itself
    (harmless under a max). The result depends only on ``xy``, so the graph computed when a state is
    observed (acting) is the one stored in the replay buffer and used by every update of it; neighbours
    tied at the k-th distance are resolved by the tree, deterministically.
    """
    n = int(xy.shape[0])
    out = np.empty((n, k), dtype=np.int32)
    if n == 0:
        return out
    kk = min(k, n)
    _, idx = cKDTree(np.asarray(xy, dtype=np.float64)).query(xy, k=kk)
    idx = np.asarray(idx).reshape(n, kk)
    out[:, :kk] = idx
    if kk < k:
        out[:, kk:] = np.arange(n, dtype=np.int32)[:, None]
    return out
