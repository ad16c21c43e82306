"""The weight method's network (after Niroui et al. 2019; paper Sec. V-B): the 4-D cloud -> Q(w).

The paper: "The structure of the neural network in weight method is presented in Fig. 3, which takes the
4D point-clouds-like information as input and outputs a scalar value" (the weight ``w`` of the cost
method, Eq. 6). Here the network is the DGCNN of :class:`frontier4d.nets.FrontierQNet` *up to the global
descriptor* (EdgeConv layers, concatenation, ``global_mlp``, masked max-pool over the valid points) with
an MLP head on that descriptor that outputs one Q-value per entry of a discrete set of weights
(``WeightNetConfig.weights``, default ``0, 0.1, ..., 1``).

Why Q-values over a discrete set rather than one scalar: the paper trains the weight method "under the
same training framework as our proposed method", i.e. double DQN, which needs a finite action set; a
continuous scalar output would need an actor-critic learner (Niroui et al. used A3C). With 11 weights
0.1 apart the cost method's choice barely changes between neighbours (Eq. 6 is linear in ``w``), so the
discretisation loses little, and ``w = 0.5`` (the cost method) is one of the actions.

The forward signature is the frontier net's (``points, valid, frontier``), so the double-DQN TD loss of
:mod:`frontier4d.learning.dqn` applies unchanged: the output is ``[B, K]`` and every action is valid.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch

from frontier4d.config import check_field_types, check_fields, number_tuple
from frontier4d.errors import ConfigError
from frontier4d.nets.cloud import PackedBatch
from frontier4d.nets.qnet import CloudEncoderNet, pack_padded


@dataclass(frozen=True)
class WeightNetConfig:
    """Architecture of :class:`WeightQNet`; encoder fields mean what they mean in ``NetConfig``."""

    weights: tuple[float, ...] = tuple(round(0.1 * i, 1) for i in range(11))
    """The action set: candidate values of ``w`` in Eq. 6 (each in [0, 1])."""
    k: int = 20
    """Neighbours per point in each EdgeConv graph."""
    edge_widths: tuple[int, ...] = (32, 32, 32, 32)
    """EdgeConv output widths (paper Fig. 3: 4 x 64)."""
    global_width: int = 128
    """Width of the global descriptor (paper: 1024)."""
    head_widths: tuple[int, ...] = (64, 32)
    """Hidden widths of the MLP on the global descriptor; a final linear layer gives ``len(weights)``."""
    dynamic_graph: bool = False
    """True: kNN in each layer's feature space (DGCNN); False: one (x, y) graph for all layers."""
    negative_slope: float = 0.2
    """LeakyReLU slope."""
    coord_scale_m: float = 8.0
    """Coordinates and distances are divided by this many metres."""
    voxel_size_m: float | None = 0.25
    """Voxel down-sampling of the observation before the network (None = every contour cell)."""

    def validate(self) -> WeightNetConfig:
        check_field_types(self)
        if len(self.weights) < 2 or any(not 0.0 <= float(w) <= 1.0 for w in self.weights):
            raise ConfigError(f"WeightNetConfig.weights must be >= 2 values in [0, 1], got {self.weights}")
        if self.k < 1 or len(self.edge_widths) < 1 or min(self.edge_widths) < 1 or self.global_width < 1:
            raise ConfigError("WeightNetConfig: k, edge_widths and global_width must be positive")
        if self.head_widths and min(self.head_widths) < 1:
            raise ConfigError(f"WeightNetConfig.head_widths must be positive, got {self.head_widths}")
        if not self.coord_scale_m > 0 or not 0 <= self.negative_slope < 1:
            raise ConfigError("WeightNetConfig: coord_scale_m must be > 0 and negative_slope in [0, 1)")
        if self.voxel_size_m is not None and not self.voxel_size_m > 0:
            raise ConfigError(f"WeightNetConfig.voxel_size_m must be > 0 or None, got {self.voxel_size_m}")
        return self

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for key in ("weights", "edge_widths", "head_widths"):
            d[key] = list(d[key])
        return d

    @classmethod
    def from_dict(cls, data: dict) -> WeightNetConfig:
        check_fields(cls, data)
        kw = dict(data)
        if "weights" in kw:
            kw["weights"] = number_tuple(f"{cls.__name__}.weights", kw["weights"], float)
        for key in ("edge_widths", "head_widths"):
            if key in kw:
                kw[key] = number_tuple(f"{cls.__name__}.{key}", kw[key])
        return cls(**kw).validate()


WEIGHT_NET_CONFIGS: dict[str, WeightNetConfig] = {
    "default": WeightNetConfig(),
    "paper": WeightNetConfig(
        k=20,
        edge_widths=(64, 64, 64, 64),
        global_width=1024,
        head_widths=(256, 128),
        dynamic_graph=True,
        voxel_size_m=None,
    ),
}


class WeightQNet(CloudEncoderNet):
    """Q(X_t, w) for every candidate weight ``w`` (the DGCNN encoder up to the global descriptor).

    Shapes:
        points ``[B, N, 4]``, valid ``[B, N]`` bool, frontier ``[B, N]`` bool -> q ``[B, K]``,
        ``K = len(config.weights)``. Padding rows never change the result.
    """

    def __init__(self, config: WeightNetConfig | None = None) -> None:
        cfg = config or WeightNetConfig()
        super().__init__(cfg, cfg.global_width, len(cfg.weights))  # head on the global descriptor only

    def descriptor_packed(self, batch: PackedBatch) -> torch.Tensor:
        """The 1-D global descriptor ``[B, global_width]`` of packed clouds (paper Fig. 3, before the
        frontier head), by the frontier net's encoder and kernels (``CloudEncoderNet.encode``)."""
        return self.encode(batch, max_identity=True)[1]

    def forward_packed(self, batch: PackedBatch) -> torch.Tensor:
        """``[B, K]`` Q-values of packed clouds."""
        return self.head(self.descriptor_packed(batch))

    def descriptor(self, points: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """:meth:`descriptor_packed` of a padded batch (padding rows are dropped before the encoder)."""
        batch, _, _ = pack_padded(points, valid, None, self.graph_k)
        return self.descriptor_packed(batch)

    def forward(
        self,
        points: torch.Tensor,
        valid: torch.Tensor,
        frontier: torch.Tensor | None = None,
    ) -> torch.Tensor:
        return self.head(self.descriptor(points, valid))
