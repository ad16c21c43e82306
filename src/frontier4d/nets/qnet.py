"""The DGCNN frontier Q-network of the paper (Sec. IV-C, Fig. 3), dense and padded, pure PyTorch.

Paper -> code:

* Input ``X_t = {F_t, O_t}``: the 4-D cloud ``(x, y, b, d)``, frontier rows first, as a padded batch
  ``points [B, N, 4]`` with ``valid [B, N]`` and ``frontier [B, N]`` masks (the environment contract).
* Extension: with ``NetConfig.group_feature`` each point carries a fifth channel, the size of its
  frontier group (:func:`frontier4d.nets.cloud.group_channel`), and with ``NetConfig.tour_feature`` one
  more, the cost of visiting its group first in the ``dtour`` tour
  (:func:`frontier4d.nets.cloud.tour_channel`); both pass through the normalisation as is. The tour
  channel also reaches the output through a learned skip weight (``NetConfig.tour_prior``).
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

Batches are *packed* (:func:`frontier4d.nets.pack`): clouds concatenated row-wise with no padding, the
neighbour max and the global max-pool done per cloud by the numba kernels of :mod:`frontier4d.nets.kernels`
(exact, with a sparse backward pass; torch fallback off the CPU). The shared spatial graph comes with the
batch (computed once per state by :func:`frontier4d.nets.knn.spatial_knn` and stored in the replay
buffer), so an update never runs a kNN for the default net. The padded interface
:meth:`FrontierQNet.forward` packs its input and scatters the Q-values back: padding rows never enter a
neighbourhood, the max-pool or the output (their Q is ``-inf``), and a cloud alone and the same cloud
inside any batch give equal Q-values.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from frontier4d.errors import ConfigError
from frontier4d.nets.cloud import CompactCloud, PackedBatch, compact_from_obs, pack
from frontier4d.nets.kernels import gather_max, segment_max
from frontier4d.nets.knn import gather_neighbours, knn
from frontier4d.nets.netconfig import NetConfig

_NEG = float("-inf")


def masked_max(x: torch.Tensor, mask: torch.Tensor, dim: int) -> torch.Tensor:
    """Max of ``x`` over ``dim`` where ``mask`` is True (mask broadcast on the trailing feature dim);
    0 where nothing is valid (never -inf or NaN). A padded reference for the packed kernels."""
    filled = x.masked_fill(~mask.unsqueeze(-1), _NEG)
    out = filled.amax(dim=dim)
    return torch.where(torch.isfinite(out), out, torch.zeros_like(out))


class EdgeConv(nn.Module):
    """EdgeConv (Wang et al. 2019, https://arxiv.org/abs/1801.07829), single linear layer form.

    ``x'_i = max_{j in kNN(i)} LeakyReLU(W [x_i, x_j - x_i] + c)``.

    With one linear layer and a monotonic activation the max commutes with the activation, so with
    ``W = [W1 | W2]``: ``x'_i = LeakyReLU((W1 - W2) x_i + c + max_j W2 x_j)`` ("max identity"): every
    point is projected once and only projected neighbours are max-gathered (a fused numba kernel).
    Both forms share the same parameters; ``forward(..., max_identity=False)`` is the naive
    gather + concat reference.

    Args:
        in_dim: ``D_in``; out_dim: ``D_out``; negative_slope: LeakyReLU slope.

    Shapes:
        x ``[M, D_in]`` packed rows, graph ``[M, k]`` global neighbour rows (numpy int32 + long tensor)
        -> ``[M, D_out]``; or padded x ``[B, N, D_in]`` with ``idx`` / ``nbr_valid [B, N, k]`` from
        :func:`frontier4d.nets.knn.knn` -> ``[B, N, D_out]``.
    """

    def __init__(self, in_dim: int, out_dim: int, negative_slope: float = 0.2) -> None:
        super().__init__()
        self.in_dim = in_dim
        self.lin = nn.Linear(2 * in_dim, out_dim)
        self.negative_slope = negative_slope

    def forward(
        self,
        x: torch.Tensor,
        graph_np,
        graph_t: torch.Tensor,
        max_identity: bool = True,
        use_numba: bool = True,
    ) -> torch.Tensor:
        if x.dim() == 3:
            return self._forward_padded(x, graph_np, graph_t, max_identity, use_numba)
        act = nn.functional.leaky_relu
        if max_identity:
            w1 = self.lin.weight[:, : self.in_dim]
            w2 = self.lin.weight[:, self.in_dim :]
            proj = x @ w2.T  # W2 x_j for every point
            centre = torch.addmm(self.lin.bias, x, (w1 - w2).T)  # (W1 - W2) x_i + c
            return act(centre + gather_max(proj, graph_np, graph_t, use_numba), self.negative_slope)
        m, k = graph_t.shape
        xj = x.index_select(0, graph_t.reshape(-1)).view(m, k, self.in_dim)  # [M, k, D_in]
        xi = x.unsqueeze(1).expand_as(xj)
        edge = act(self.lin(torch.cat([xi, xj - xi], dim=-1)), self.negative_slope)
        return edge.amax(dim=1)

    def _forward_padded(
        self, x: torch.Tensor, idx: torch.Tensor, nbr_valid: torch.Tensor, max_identity: bool, use_numba: bool
    ) -> torch.Tensor:
        """Padded form ``x [B, N, D_in]``, ``idx`` / ``nbr_valid [B, N, k]`` from :func:`knn` (the padded
        nets, e.g. :mod:`frontier4d.nets.weightnet`): flattened to rows and run through the same kernel."""
        b, n, _ = x.shape
        flat = (idx + (torch.arange(b, device=x.device) * n).view(b, 1, 1)).reshape(b * n, -1)
        if max_identity:
            out = self.forward(
                x.reshape(b * n, -1),
                flat.to(torch.int32).cpu().numpy(),
                flat,
                max_identity=True,
                use_numba=use_numba,
            )
            return out.view(b, n, -1)
        xj = gather_neighbours(x, idx)  # [B, N, k, D_in]
        xi = x.unsqueeze(2).expand_as(xj)
        edge = nn.functional.leaky_relu(self.lin(torch.cat([xi, xj - xi], dim=-1)), self.negative_slope)
        return masked_max(edge, nbr_valid, dim=2)


def normalise_points(points: torch.Tensor, valid: torch.Tensor, scale_m: float) -> torch.Tensor:
    """Padded: (x, y, b, d) -> ((x - x_a) / s, (y - y_a) / s, b, d / s), ``a``: valid point of least d."""
    d = points[..., 3].masked_fill(~valid, float("inf"))
    anchor_idx = d.argmin(dim=1)  # [B]
    anchor = points[torch.arange(points.shape[0], device=points.device), anchor_idx, :2]
    xy = (points[..., :2] - anchor.unsqueeze(1)) / scale_m
    out = torch.cat([xy, points[..., 2:3], points[..., 3:4] / scale_m, points[..., 4:]], dim=-1)
    return out * valid.unsqueeze(-1).to(out.dtype)


def normalise_packed(batch: PackedBatch, scale_m: float) -> torch.Tensor:
    """Packed form of :func:`normalise_points` (anchor = ``batch.anchor`` of each row's cloud)."""
    p = batch.points
    anchor_xy = p[:, :2].index_select(0, batch.anchor)
    return torch.cat([(p[:, :2] - anchor_xy) / scale_m, p[:, 2:3], p[:, 3:4] / scale_m, p[:, 4:]], dim=1)


def _feature_graph(x: torch.Tensor, batch: PackedBatch, k: int) -> tuple[np.ndarray, torch.Tensor]:
    """DGCNN's dynamic graph: kNN of each row in feature space among its own cloud (padded ``cdist`` +
    ``topk``), as global packed rows."""
    b = batch.batch_size
    lengths = np.diff(batch.offsets)
    n = max(int(lengths.max()) if b else 0, 1)
    pos = torch.arange(x.shape[0], device=x.device) - torch.from_numpy(batch.offsets[:-1]).to(
        x.device
    ).index_select(0, batch.seg)
    xp = torch.zeros((b, n, x.shape[1]), dtype=x.dtype, device=x.device)
    xp[batch.seg, pos] = x.detach()
    valid = torch.zeros((b, n), dtype=torch.bool, device=x.device)
    valid[batch.seg, pos] = True
    idx, _ = knn(xp, valid, k)  # [B, n, k']
    glob = idx + torch.from_numpy(batch.offsets[:-1]).to(x.device).view(b, 1, 1)
    g = glob[batch.seg, pos]  # [M, k']
    return g.cpu().numpy().astype(np.int32), g


def pack_padded(
    points: torch.Tensor, valid: torch.Tensor, frontier: torch.Tensor | None, k: int | None
) -> tuple[PackedBatch, np.ndarray, np.ndarray]:
    """A padded batch ``points [B, N, 4]`` + masks -> (packed batch, cloud of each row, padded row of each
    row). Padding rows are dropped; ``batch.points`` keeps the autograd link to ``points``; frontier rows
    are the rows ``frontier`` marks (none when ``frontier`` is None)."""
    valid_np = valid.detach().bool().cpu().numpy()
    b, n = valid_np.shape
    front_np = (
        np.zeros((b, n), bool) if frontier is None else frontier.detach().bool().cpu().numpy() & valid_np
    )
    bi, ri = np.nonzero(valid_np)  # packed row -> (cloud, padded row)
    rows_per = np.bincount(bi, minlength=b)
    offs = np.zeros(b + 1, dtype=np.int64)
    np.cumsum(rows_per, out=offs[1:])
    sel = points[torch.from_numpy(bi).to(points.device), torch.from_numpy(ri).to(points.device)]
    sel_np = sel.detach().cpu().numpy()
    clouds, f_local = [], []
    for i in range(b):
        clouds.append((sel_np[offs[i] : offs[i + 1]], 0))
        f_local.append(np.flatnonzero(front_np[i, ri[offs[i] : offs[i + 1]]]))
    batch = pack(clouds, k, points.device, frontier_rows=f_local)
    batch.points = sel  # keep the autograd link to points
    return batch, bi, ri


def input_channels(cfg) -> int:
    """Point columns a net of config ``cfg`` reads: (x, y, b, d) plus its optional channels (the weight
    method's config has none of them)."""
    return 4 + int(getattr(cfg, "group_feature", False)) + int(getattr(cfg, "tour_feature", False))


class CloudEncoderNet(nn.Module):
    """The DGCNN encoder shared by :class:`FrontierQNet` and the weight method's net, plus a head.

    Layers: ``edge_convs`` (EdgeConv x ``len(config.edge_widths)``), ``global_mlp`` (the concatenated
    EdgeConv outputs -> ``global_width``), and ``head`` (``head_in`` -> ``config.head_widths`` hidden
    layers with LeakyReLU -> ``n_out``). ``config`` must carry ``edge_widths``, ``global_width``,
    ``head_widths``, ``k``, ``dynamic_graph``, ``negative_slope`` and ``coord_scale_m``.
    """

    def __init__(self, config, head_in: int, n_out: int) -> None:
        super().__init__()
        self.config = config.validate()
        self.use_numba = True
        cfg = self.config
        dims = [input_channels(cfg), *cfg.edge_widths]
        self.edge_convs = nn.ModuleList(
            EdgeConv(dims[i], dims[i + 1], cfg.negative_slope) for i in range(len(cfg.edge_widths))
        )
        self.global_mlp = nn.Linear(sum(cfg.edge_widths), cfg.global_width)
        head: list[nn.Module] = []
        width = head_in
        for w in cfg.head_widths:
            head += [nn.Linear(width, w), nn.LeakyReLU(cfg.negative_slope)]
            width = w
        head.append(nn.Linear(width, n_out))
        self.head = nn.Sequential(*head)

    @property
    def graph_k(self) -> int | None:
        """k of the shared spatial graph the batches must carry (None for the dynamic-graph net)."""
        return None if self.config.dynamic_graph else self.config.k

    def cloud_from_obs(self, obs: dict) -> CompactCloud:
        """The observation as this net reads it: voxel size, spatial graph and input channels of its
        config (:func:`frontier4d.nets.compact_from_obs`)."""
        cfg = self.config
        return compact_from_obs(
            obs,
            cfg.voxel_size_m,
            k=self.graph_k,
            group_feature=getattr(cfg, "group_feature", False),
            tour_feature=getattr(cfg, "tour_feature", False),
        )

    def pack(self, clouds, device: torch.device | str | None = None) -> PackedBatch:
        """:func:`frontier4d.nets.pack` with this net's graph and device."""
        if device is None:
            device = next(self.parameters()).device
        return pack(clouds, self.graph_k, device)

    def encode(self, batch: PackedBatch, max_identity: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """``edge_convs`` on the normalised rows, concatenated (``local [M, sum(widths)]``), ``global_mlp``
        + LeakyReLU, max over each cloud's rows (``glob [B, global_width]``)."""
        cfg = self.config
        want = self.edge_convs[0].in_dim
        if batch.points.shape[1] != want:
            raise ConfigError(
                f"{type(self).__name__}: the points have {batch.points.shape[1]} columns, this net reads "
                f"{want} (NetConfig.group_feature={getattr(cfg, 'group_feature', False)}, "
                f"tour_feature={getattr(cfg, 'tour_feature', False)}); build clouds "
                "with net.cloud_from_obs(obs)"
            )
        x = normalise_packed(batch, cfg.coord_scale_m)
        if not cfg.dynamic_graph:
            if batch.graph is None or batch.graph_np.shape[1] != cfg.k:
                raise ValueError(
                    f"{type(self).__name__}: the batch must carry the k={cfg.k} spatial graph "
                    "(pack(..., k=net.graph_k))"
                )
            g_np, g_t = batch.graph_np, batch.graph
        feats = []
        for conv in self.edge_convs:
            if cfg.dynamic_graph:
                g_np, g_t = _feature_graph(x, batch, cfg.k)  # DGCNN: graph in feature space
            x = conv(x, g_np, g_t, max_identity=max_identity, use_numba=self.use_numba)
            feats.append(x)
        local = torch.cat(feats, dim=-1)
        g = nn.functional.leaky_relu(self.global_mlp(local), cfg.negative_slope)
        return local, segment_max(g, batch.offsets, batch.seg, self.use_numba)


class FrontierQNet(CloudEncoderNet):
    """Q(X_t, f) for every frontier point f of the 4-D cloud (paper Fig. 3).

    Two interfaces, the same parameters:

    * :meth:`forward_packed` ``(PackedBatch) -> [F]``: the Q-value of every frontier row, cloud by cloud
      (what the learner and the policy use);
    * :meth:`forward` ``(points [B, N, 4], valid [B, N], frontier [B, N]) -> q [B, N]``: padded batch,
      ``-inf`` where row i is not a frontier point.

    ``use_numba`` (attribute, default True) selects the numba max kernels on the CPU; False (or a
    non-CPU device) runs the torch reference reductions.
    """

    def __init__(self, config: NetConfig | None = None) -> None:
        cfg = config or NetConfig()
        # the head reads [EdgeConv outputs, global descriptor] of each frontier row -> one Q-value
        super().__init__(cfg, sum(cfg.edge_widths) + cfg.global_width, 1)
        if cfg.tour_feature:  # the skip connection of NetConfig.tour_prior
            self.tour_weight = nn.Parameter(torch.tensor(float(cfg.tour_prior)))

    def forward_packed(self, batch: PackedBatch, max_identity: bool | None = None) -> torch.Tensor:
        cfg = self.config
        mi = cfg.max_identity if max_identity is None else max_identity
        local, glob = self.encode(batch, mi)
        # obstacle points are dropped: the head runs on frontier rows only. Its first linear layer on
        # [local_i, glob] is split: W_l local_i + (W_g glob)[cloud of i], the glob part once per cloud
        first = self.head[0]
        nl = local.shape[1]
        h = torch.addmm(first.bias, local.index_select(0, batch.front_rows), first.weight[:, :nl].T)
        h = h + (glob @ first.weight[:, nl:].T).index_select(0, batch.front_seg)
        q = (h if len(self.head) == 1 else self.head[1:](h)).squeeze(-1)
        if cfg.tour_feature:  # the tour channel is the last column
            q = q - self.tour_weight * batch.points[:, -1].index_select(0, batch.front_rows)
        return q

    def forward(
        self,
        points: torch.Tensor,
        valid: torch.Tensor,
        frontier: torch.Tensor,
        max_identity: bool | None = None,
    ) -> torch.Tensor:
        batch, bi, ri = pack_padded(points, valid, frontier, self.graph_k)
        qf = self.forward_packed(batch, max_identity)
        out = torch.full(tuple(valid.shape), _NEG, dtype=qf.dtype, device=qf.device)
        fr = batch.front_rows.cpu().numpy()
        out[torch.from_numpy(bi[fr]).to(qf.device), torch.from_numpy(ri[fr]).to(qf.device)] = qf
        return out


def greedy_actions(q: torch.Tensor) -> torch.Tensor:
    """argmax over frontier rows of ``q`` from :meth:`FrontierQNet.forward` ([B, N] -> [B] long)."""
    return q.argmax(dim=1)
