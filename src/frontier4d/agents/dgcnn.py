"""The learned ``dgcnn`` policy: argmax of the DGCNN frontier Q-network over the frontier rows.

``make_policy("dgcnn")`` loads the shipped weights ``frontier4d/weights/dgcnn.safetensors`` (+ the
``dgcnn.json`` sidecar naming its :class:`~frontier4d.nets.NetConfig`); ``checkpoint=`` may name another
``.safetensors`` file (with its sidecar), a training run folder (its final ``dgcnn.safetensors``, else its
latest checkpoint) or a checkpoint folder. The observation is voxel-down-sampled exactly as in training
(``NetConfig.voxel_size_m``, with the same spatial kNN graph) and the chosen compact frontier index is
mapped back to its observation row.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from frontier4d.agents.base import register_policy
from frontier4d.agents.dqn import WEIGHTS_DIR, load_policy_weights, resolve_device, resolve_weights
from frontier4d.errors import ActionError, CheckpointError
from frontier4d.nets import obs_action

SHIPPED_WEIGHTS = WEIGHTS_DIR / "dgcnn.safetensors"


def resolve_checkpoint(checkpoint: str | Path | None) -> Path:
    """The ``.safetensors`` file a checkpoint argument names (see the module docstring)."""
    if checkpoint is None and not SHIPPED_WEIGHTS.is_file():
        raise CheckpointError(
            f"no trained dgcnn weights are shipped ({SHIPPED_WEIGHTS} does not exist); train one with "
            "`frontier4d train --out RUN` and pass checkpoint=RUN/dgcnn.safetensors "
            "(--checkpoint on the command line)"
        )
    return resolve_weights(checkpoint, SHIPPED_WEIGHTS, "dgcnn.safetensors", "dgcnn")


class DGCNNPolicy:
    """Greedy policy of a trained frontier Q-network (paper: ``f* = argmax_f Q(X_t, f)``)."""

    name = "dgcnn"

    def __init__(self, checkpoint: str | Path | None = None, device: str = "cpu") -> None:
        self.device = resolve_device(device)
        self.checkpoint = resolve_checkpoint(checkpoint)
        self.net = load_policy_weights(self.checkpoint, self.device)
        self.config = self.net.config

    def reset(self, env: Any = None, seed: int | None = None) -> None:
        """Nothing to reset: the policy is deterministic and reads only the observation."""

    def _encode(self, obs: dict):
        return self.net.cloud_from_obs(obs)

    @torch.no_grad()
    def _q(self, cloud) -> np.ndarray:
        return self.net.forward_packed(self.net.pack([cloud], self.device)).cpu().numpy()

    def q_values(self, obs: dict) -> np.ndarray:
        """Q-value of every observation row (``-inf`` for non-frontier rows and voxel-dropped rows)."""
        cloud = self._encode(obs)
        out = np.full(len(np.asarray(obs["valid_mask"])), -np.inf, dtype=np.float32)
        if cloud.n_frontier == 0:
            return out
        out[cloud.rows[: cloud.n_frontier]] = self._q(cloud)
        return out

    def act(self, obs: dict) -> int:
        cloud = self._encode(obs)
        if cloud.n_frontier == 0:
            raise ActionError("dgcnn: the observation has no frontier point to choose")
        return obs_action(cloud, int(np.argmax(self._q(cloud))))


@register_policy("dgcnn")
def make_dgcnn(checkpoint: str | None = None, device: str = "cpu") -> DGCNNPolicy:
    return DGCNNPolicy(checkpoint=checkpoint, device=device)
