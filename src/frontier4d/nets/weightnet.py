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
:mod:`frontier4d.agents.dqn` applies unchanged: the output is ``[B, K]`` and every action is valid.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch
from torch import nn

from frontier4d.config import check_fields
from frontier4d.errors import ConfigError

_NEG = float("-inf")


# Self-contained dense layers (padded [B, N, C] batches + masks), so this net does not follow the
# internals of the frontier net's packed kernels; same maths as frontier4d.nets.qnet.
def _knn(xy: torch.Tensor, valid: torch.Tensor, k: int) -> torch.Tensor:
    """``[B, N, k']`` indices of each point's nearest *valid* points (self included); slots beyond a
    cloud's valid count repeat the point itself (harmless under a max)."""
    n = xy.shape[1]
    kk = min(int(k), n)
    d2 = torch.cdist(xy, xy, compute_mode="donot_use_mm_for_euclid_dist")
    d2 = d2.masked_fill(~valid.unsqueeze(1), float("inf"))
    dist, idx = torch.topk(d2, kk, dim=-1, largest=False, sorted=True)
    self_idx = torch.arange(n, device=xy.device).view(1, n, 1).expand_as(idx)
    return torch.where(torch.isfinite(dist), idx, self_idx)


def _gather(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``x [B, N, C]``, ``idx [B, N, k]`` -> ``[B, N, k, C]``."""
    b, n, c = x.shape
    flat = (idx + (torch.arange(b, device=x.device) * n).view(b, 1, 1)).reshape(-1)
    return x.reshape(b * n, c).index_select(0, flat).view(*idx.shape, c)


def masked_max(x: torch.Tensor, mask: torch.Tensor, dim: int) -> torch.Tensor:
    """Max over ``dim`` where ``mask``; 0 where nothing is valid."""
    out = x.masked_fill(~mask.unsqueeze(-1), _NEG).amax(dim=dim)
    return torch.where(torch.isfinite(out), out, torch.zeros_like(out))


def normalise_points(points: torch.Tensor, valid: torch.Tensor, scale_m: float) -> torch.Tensor:
    """(x, y, b, d) -> ((x - x_a) / s, (y - y_a) / s, b, d / s), ``a`` = the valid point of least d
    (translation invariant, as the frontier net)."""
    d = points[..., 3].masked_fill(~valid, float("inf"))
    anchor = points[torch.arange(points.shape[0], device=points.device), d.argmin(dim=1), :2]
    xy = (points[..., :2] - anchor.unsqueeze(1)) / scale_m
    out = torch.cat([xy, points[..., 2:3], points[..., 3:4] / scale_m], dim=-1)
    return out * valid.unsqueeze(-1).to(out.dtype)


class EdgeConv(nn.Module):
    """EdgeConv (Wang et al. 2019) in its max-identity form: ``x'_i = max_j act(W [x_i, x_j - x_i] + c)
    = act((W1 - W2) x_i + c + max_j W2 x_j)`` (exact for one linear layer + a monotonic activation)."""

    def __init__(self, in_dim: int, out_dim: int, negative_slope: float = 0.2) -> None:
        super().__init__()
        self.in_dim = in_dim
        self.lin = nn.Linear(2 * in_dim, out_dim)
        self.negative_slope = negative_slope

    def forward(self, x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        w1, w2 = self.lin.weight[:, : self.in_dim], self.lin.weight[:, self.in_dim :]
        centre = x @ (w1 - w2).T + self.lin.bias
        nbr = _gather(x @ w2.T, idx).amax(dim=2)
        return nn.functional.leaky_relu(centre + nbr, self.negative_slope)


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
            kw["weights"] = tuple(float(v) for v in kw["weights"])
        for key in ("edge_widths", "head_widths"):
            if key in kw:
                kw[key] = tuple(int(v) for v in kw[key])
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


class WeightQNet(nn.Module):
    """Q(X_t, w) for every candidate weight ``w`` (the DGCNN encoder up to the global descriptor).

    Shapes:
        points ``[B, N, 4]``, valid ``[B, N]`` bool, frontier ``[B, N]`` bool -> q ``[B, K]``,
        ``K = len(config.weights)``. Padding rows never change the result.
    """

    def __init__(self, config: WeightNetConfig | None = None) -> None:
        super().__init__()
        self.config = (config or WeightNetConfig()).validate()
        cfg = self.config
        dims = [4, *cfg.edge_widths]
        self.edge_convs = nn.ModuleList(
            EdgeConv(dims[i], dims[i + 1], cfg.negative_slope) for i in range(len(cfg.edge_widths))
        )
        self.global_mlp = nn.Linear(sum(cfg.edge_widths), cfg.global_width)
        head: list[nn.Module] = []
        width = cfg.global_width
        for w in cfg.head_widths:
            head += [nn.Linear(width, w), nn.LeakyReLU(cfg.negative_slope)]
            width = w
        head.append(nn.Linear(width, len(cfg.weights)))
        self.head = nn.Sequential(*head)

    def descriptor(self, points: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """The 1-D global descriptor ``[B, global_width]`` (paper Fig. 3, before the frontier head)."""
        cfg = self.config
        valid = valid.bool()
        x = normalise_points(points, valid, cfg.coord_scale_m)
        if not cfg.dynamic_graph:
            idx = _knn(points[..., :2], valid, cfg.k)
        vmask = valid.unsqueeze(-1).to(x.dtype)
        feats = []
        for conv in self.edge_convs:
            if cfg.dynamic_graph:
                idx = _knn(x, valid, cfg.k)
            x = conv(x, idx) * vmask
            feats.append(x)
        g = nn.functional.leaky_relu(self.global_mlp(torch.cat(feats, dim=-1)), cfg.negative_slope)
        return masked_max(g, valid, dim=1)

    def forward(
        self,
        points: torch.Tensor,
        valid: torch.Tensor,
        frontier: torch.Tensor | None = None,
    ) -> torch.Tensor:
        return self.head(self.descriptor(points, valid))
