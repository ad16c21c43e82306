"""Compact clouds: from the padded observation to (points, n_frontier), voxel down-sampling, batching.

A compact cloud is ``points`` float ``[n, 4]`` (only valid rows, frontier rows first) plus
``n_frontier``. The replay buffer stores these instead of the padded ``N_max`` arrays, and a sampled batch
is padded only to its own largest cloud (:func:`collate`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from frontier4d.errors import ActionError


@dataclass(frozen=True)
class CompactCloud:
    """One state: ``points[:n_frontier]`` are frontier points; ``rows[i]`` is row i's observation index."""

    points: np.ndarray
    n_frontier: int
    rows: np.ndarray

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])


def voxel_keep(points: np.ndarray, voxel_size_m: float) -> np.ndarray:
    """Indices (sorted) of one point per occupied voxel: the one of least ``d`` (ties: lowest index).

    The voxel grid is anchored at the frame origin, so a cloud that already holds one point per voxel is
    kept whole (down-sampling twice with the same size changes nothing).
    """
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    keys = np.floor(points[:, :2].astype(np.float64) / voxel_size_m).astype(np.int64)
    order = np.lexsort((np.arange(points.shape[0]), points[:, 3], keys[:, 1], keys[:, 0]))
    ks = keys[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = np.any(ks[1:] != ks[:-1], axis=1)
    return np.sort(order[first])


def compact_from_obs(obs: dict, voxel_size_m: float | None = None) -> CompactCloud:
    """The observation dict (points / frontier_mask / valid_mask) as a compact cloud, optionally
    voxel-down-sampled (frontier and obstacle points separately, so no frontier voxel is lost)."""
    pts = np.asarray(obs["points"], dtype=np.float32)
    valid = np.asarray(obs["valid_mask"]).astype(bool)
    front = np.asarray(obs["frontier_mask"]).astype(bool) & valid
    f_rows = np.flatnonzero(front)
    o_rows = np.flatnonzero(valid & ~front)
    if voxel_size_m is not None:
        f_rows = f_rows[voxel_keep(pts[f_rows], voxel_size_m)]
        o_rows = o_rows[voxel_keep(pts[o_rows], voxel_size_m)]
    rows = np.concatenate([f_rows, o_rows]).astype(np.int64)
    return CompactCloud(points=pts[rows], n_frontier=int(len(f_rows)), rows=rows)


def obs_action(cloud: CompactCloud, action: int) -> int:
    """Compact frontier index -> the observation row index the environment expects."""
    if not 0 <= action < cloud.n_frontier:
        raise ActionError(f"action {action} is not a frontier index (0 .. {cloud.n_frontier - 1})")
    return int(cloud.rows[action])


def collate(clouds: list[tuple[np.ndarray, int]], device: torch.device | str = "cpu",
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pad ``[(points [n_i, 4], n_frontier_i), ...]`` to ``max n_i`` -> (points, valid, frontier) tensors."""
    b = len(clouds)
    n = max((c[0].shape[0] for c in clouds), default=0)
    n = max(n, 1)
    pts = np.zeros((b, n, 4), dtype=np.float32)
    valid = np.zeros((b, n), dtype=bool)
    front = np.zeros((b, n), dtype=bool)
    for i, (p, nf) in enumerate(clouds):
        m = p.shape[0]
        pts[i, :m] = p
        valid[i, :m] = True
        front[i, :nf] = True
    dev = torch.device(device)
    return (torch.from_numpy(pts).to(dev), torch.from_numpy(valid).to(dev), torch.from_numpy(front).to(dev))
