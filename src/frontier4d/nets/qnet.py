"""The DGCNN frontier Q-network of the paper (Sec. IV-C, Fig. 3), dense and padded, pure PyTorch.

Paper -> code:

* Input ``X_t = {F_t, O_t}``: the 4-D cloud ``(x, y, b, d)``, frontier rows first, as a padded batch
  ``points [B, N, 4]`` with ``valid [B, N]`` and ``frontier [B, N]`` masks (the environment contract).
* "EdgeConv (D_in, D_out)" x 4: :class:`EdgeConv`, ``h(x_i, x_j - x_i)`` = one linear layer + LeakyReLU,
  max over the k nearest neighbours of ``x_i``. ``NetConfig.dynamic_graph`` chooses DGCNN's dynamic
  graph (kNN in each layer's input feature space) or one spatial graph on (x, y) shared by all layers.
* "outputs of all EdgeConv layers aggregated and processed by an mlp ... max-pooling ... 1D global
  descriptor": concatenate the four outputs, ``global_mlp`` (linear + LeakyReLU), max over valid points.
* "descriptor concatenated with the outputs of all EdgeConv layers": broadcast onto every point.
* "points that belong to the obstacle set are ignored ... three mlp layers generate scores": the head
  runs only on frontier rows (``head_widths`` hidden layers + a final linear to one Q-value).
* BatchNorm of DGCNN is left out: it breaks at batch size 1 (the paper's update scheme) and with padding.

Input normalisation (works on maps of any size): the robot position is not part of the observation, so
the network anchors the cloud at its valid point of smallest path distance ``d`` (the contour point
nearest the robot along free space), subtracts that point's (x, y) from every (x, y), and divides x, y and
d by ``NetConfig.coord_scale_m``. The result is translation invariant (the start frame's origin no longer
matters), neighbour offsets ``x_j - x_i`` keep their metric scale (local geometry looks the same on a
10 m and a 100 m map), and only absolute distances grow with the map, linearly.

Padding: padding rows never enter a neighbourhood (their distance is +inf), the global max-pool or the
output (their Q is ``-inf``); a cloud alone and the same cloud padded inside a batch give equal Q-values.
"""

from __future__ import annotations

import torch
from torch import nn

from frontier4d.nets.config import NetConfig
from frontier4d.nets.knn import gather_neighbours, knn

_NEG = float("-inf")


def masked_max(x: torch.Tensor, mask: torch.Tensor, dim: int) -> torch.Tensor:
    """Max of ``x`` over ``dim`` where ``mask`` is True (mask broadcast on the trailing feature dim);
    0 where nothing is valid (never -inf or NaN)."""
    filled = x.masked_fill(~mask.unsqueeze(-1), _NEG)
    out = filled.amax(dim=dim)          # amax: ~10x faster than max(), which also returns indices
    return torch.where(torch.isfinite(out), out, torch.zeros_like(out))


class EdgeConv(nn.Module):
    """EdgeConv (Wang et al. 2019, https://arxiv.org/abs/1801.07829), single linear layer form.

    ``x'_i = max_{j in kNN(i)} LeakyReLU(W [x_i, x_j - x_i] + c)``.

    With one linear layer and a monotonic activation the max commutes with the activation, so with
    ``W = [W1 | W2]``: ``x'_i = LeakyReLU((W1 - W2) x_i + c + max_j W2 x_j)`` ("max identity"): every
    point is projected once and only projected neighbours are gathered. Both forms share the same
    parameters; ``forward(..., max_identity=False)`` is the naive gather + concat reference.

    Args:
        in_dim: ``D_in``; out_dim: ``D_out``; negative_slope: LeakyReLU slope.

    Shapes:
        x ``[B, N, D_in]``, idx / nbr_valid ``[B, N, k]`` (from :func:`frontier4d.nets.knn.knn`) ->
        ``[B, N, D_out]``.
    """

    def __init__(self, in_dim: int, out_dim: int, negative_slope: float = 0.2) -> None:
        super().__init__()
        self.in_dim = in_dim
        self.lin = nn.Linear(2 * in_dim, out_dim)
        self.negative_slope = negative_slope

    def forward(self, x: torch.Tensor, idx: torch.Tensor, nbr_valid: torch.Tensor,
                max_identity: bool = True) -> torch.Tensor:
        act = nn.functional.leaky_relu
        if max_identity:
            w1 = self.lin.weight[:, : self.in_dim]
            w2 = self.lin.weight[:, self.in_dim:]
            proj = x @ w2.T                                           # W2 x_j for every point
            centre = x @ (w1 - w2).T + self.lin.bias                  # (W1 - W2) x_i + c
            nbr = gather_neighbours(proj, idx)                        # [B, N, k, D_out]
            return act(centre + nbr.amax(dim=2), self.negative_slope)
        xj = gather_neighbours(x, idx)                                # [B, N, k, D_in]
        xi = x.unsqueeze(2).expand_as(xj)
        edge = act(self.lin(torch.cat([xi, xj - xi], dim=-1)), self.negative_slope)
        return masked_max(edge, nbr_valid, dim=2)     # reference form: explicit mask


def normalise_points(points: torch.Tensor, valid: torch.Tensor, scale_m: float) -> torch.Tensor:
    """(x, y, b, d) -> ((x - x_a) / s, (y - y_a) / s, b, d / s) with ``a`` = the valid point of least d."""
    d = points[..., 3].masked_fill(~valid, float("inf"))
    anchor_idx = d.argmin(dim=1)                                      # [B]
    anchor = points[torch.arange(points.shape[0], device=points.device), anchor_idx, :2]
    xy = (points[..., :2] - anchor.unsqueeze(1)) / scale_m
    out = torch.cat([xy, points[..., 2:3], points[..., 3:4] / scale_m], dim=-1)
    return out * valid.unsqueeze(-1).to(out.dtype)


class FrontierQNet(nn.Module):
    """Q(X_t, f) for every frontier point f of the 4-D cloud (paper Fig. 3).

    Shapes:
        points ``[B, N, 4]`` float, valid ``[B, N]`` bool, frontier ``[B, N]`` bool (a subset of valid) ->
        q ``[B, N]``: the Q-value of row i, ``-inf`` where row i is not a frontier point.
        The device and dtype are those of ``points``.
    """

    def __init__(self, config: NetConfig | None = None) -> None:
        super().__init__()
        self.config = (config or NetConfig()).validate()
        cfg = self.config
        dims = [4, *cfg.edge_widths]
        self.edge_convs = nn.ModuleList(
            EdgeConv(dims[i], dims[i + 1], cfg.negative_slope) for i in range(len(cfg.edge_widths)))
        cat = sum(cfg.edge_widths)
        self.global_mlp = nn.Linear(cat, cfg.global_width)
        head: list[nn.Module] = []
        width = cat + cfg.global_width
        for w in cfg.head_widths:
            head += [nn.Linear(width, w), nn.LeakyReLU(cfg.negative_slope)]
            width = w
        head.append(nn.Linear(width, 1))
        self.head = nn.Sequential(*head)

    def forward(self, points: torch.Tensor, valid: torch.Tensor, frontier: torch.Tensor,
                max_identity: bool | None = None) -> torch.Tensor:
        cfg = self.config
        mi = cfg.max_identity if max_identity is None else max_identity
        valid = valid.bool()
        frontier = frontier.bool() & valid
        x = normalise_points(points, valid, cfg.coord_scale_m)
        if not cfg.dynamic_graph:
            idx, nbr_valid = knn(points[..., :2], valid, cfg.k)      # one spatial graph for all layers
        feats = []
        vmask = valid.unsqueeze(-1).to(x.dtype)
        for conv in self.edge_convs:
            if cfg.dynamic_graph:
                idx, nbr_valid = knn(x, valid, cfg.k)                 # DGCNN: graph in feature space
            x = conv(x, idx, nbr_valid, max_identity=mi) * vmask
            feats.append(x)
        local = torch.cat(feats, dim=-1)                              # [B, N, sum(widths)]
        g = nn.functional.leaky_relu(self.global_mlp(local), cfg.negative_slope)
        glob = masked_max(g, valid, dim=1)                            # [B, global_width]
        # obstacle points are dropped: run the head only up to the last frontier row of the batch
        n = points.shape[1]
        rows = torch.arange(n, device=points.device)
        last = int((frontier * (rows + 1)).max().item()) if n else 0
        rest = torch.full((points.shape[0], n - last), _NEG, dtype=points.dtype, device=points.device)
        if last == 0:
            return rest
        hin = torch.cat([local[:, :last], glob.unsqueeze(1).expand(-1, last, -1)], dim=-1)
        qf = self.head(hin).squeeze(-1).masked_fill(~frontier[:, :last], _NEG)
        return torch.cat([qf, rest], dim=1)


def greedy_actions(q: torch.Tensor) -> torch.Tensor:
    """argmax over frontier rows of ``q`` from :class:`FrontierQNet` ([B, N] -> [B] long)."""
    return q.argmax(dim=1)
