"""Max-reductions of the Q-network on packed (unpadded) clouds, with exact sparse backward passes.

Two reductions make up most of the network's time (measured, ``frontier4d bench net``):

* the EdgeConv neighbour max ``out[i] = max_{s < k} proj[graph[i, s]]`` (max identity, see
  :class:`frontier4d.nets.EdgeConv`), and
* the global max-pool ``glob[b] = max_{i in cloud b} g[i]``.

PyTorch's ``index_select`` + ``amax`` materialises the ``[M, k, D]`` neighbour tensor and its ``amax``
backward builds an equality mask of that size, counts ties and divides: at batch 32 x 600 points that is
~170 ms per layer on one CPU thread. The numba kernels here fuse the gather with the max, remember the
winning source row of each output element (``arg``) and scatter the gradient back to it: ~40x faster,
forward and backward. Ties send the whole gradient to one winner (the first slot in graph order), which is
a valid subgradient of the max, as is PyTorch's even split; forward values are identical. Without a
gradient (acting) no winners are kept, and a feature width that is a multiple of :data:`LANES` runs through
kernels that hold eight channels in registers: the same values bit for bit, about twice as fast.

The torch fallback (``index_select`` + ``amax``, ``scatter_reduce``) runs wherever the tensors are not on
the CPU (CUDA) or when ``use_numba=False``; tests check both give the same values and gradients.
"""

from __future__ import annotations

import numba
import numpy as np
import torch


@numba.njit(cache=True)
def _gather_max_fwd(proj, graph, out, arg):
    # ``arg`` empty (0 rows): no winners kept (inference, no backward), the same values about twice as fast
    m, k = graph.shape
    d = proj.shape[1]
    keep = arg.shape[0] > 0
    for i in range(m):
        j = graph[i, 0]
        for c in range(d):
            out[i, c] = proj[j, c]
            if keep:
                arg[i, c] = j
        for s in range(1, k):
            j = graph[i, s]
            for c in range(d):
                v = proj[j, c]
                if v > out[i, c]:
                    out[i, c] = v
                    if keep:
                        arg[i, c] = j


LANES = 8
"""Channels the inference kernels (:func:`_gather_max_lanes`, :func:`_segment_max_lanes`) take at a time:
a feature width that is a multiple of it runs through them."""


@numba.njit(cache=True, inline="always")
def _gt(v, best):  # pragma: no cover - numba
    return v if v > best else best


@numba.njit(cache=True, inline="always")
def _max_rows_lanes(x, rows, c, out, o):  # pragma: no cover - numba
    # out[o, c:c + 8] = the max over r in rows of x[r, c:c + 8] as _gather_max_fwd takes it (the first
    # of equals, ``v > best``), in eight scalars that stay in registers (the compiler cannot keep a row
    # of ``out`` there: it might alias ``x``)
    j = rows[0]
    a0, a1, a2, a3 = x[j, c], x[j, c + 1], x[j, c + 2], x[j, c + 3]
    a4, a5, a6, a7 = x[j, c + 4], x[j, c + 5], x[j, c + 6], x[j, c + 7]
    for s in range(1, rows.shape[0]):
        r = x[rows[s]]
        a0, a1, a2, a3 = _gt(r[c], a0), _gt(r[c + 1], a1), _gt(r[c + 2], a2), _gt(r[c + 3], a3)
        a4, a5, a6, a7 = _gt(r[c + 4], a4), _gt(r[c + 5], a5), _gt(r[c + 6], a6), _gt(r[c + 7], a7)
    out[o, c], out[o, c + 1], out[o, c + 2], out[o, c + 3] = a0, a1, a2, a3
    out[o, c + 4], out[o, c + 5], out[o, c + 6], out[o, c + 7] = a4, a5, a6, a7


@numba.njit(cache=True)
def _gather_max_lanes(proj, graph, out):  # pragma: no cover - numba
    # _gather_max_fwd without winners, eight channels at a time: the same comparisons in the same order,
    # so the same values bit for bit (signed zeros and NaN included), about twice as fast. The feature
    # width must be a multiple of LANES.
    for i in range(graph.shape[0]):
        for c in range(0, proj.shape[1], LANES):
            _max_rows_lanes(proj, graph[i], c, out, i)


@numba.njit(cache=True)
def _segment_max_lanes(x, offsets, out):  # pragma: no cover - numba
    # _segment_max_fwd without winners, eight channels at a time (see _gather_max_lanes): the same values
    for s in range(offsets.shape[0] - 1):
        lo, hi = offsets[s], offsets[s + 1]
        if hi <= lo:
            out[s, :] = 0.0
            continue
        rows = np.arange(lo, hi)
        for c in range(0, x.shape[1], LANES):
            _max_rows_lanes(x, rows, c, out, s)


@numba.njit(cache=True)
def _scatter_rows(grad, arg, out):
    m, d = grad.shape
    for i in range(m):
        for c in range(d):
            j = arg[i, c]
            if j >= 0:
                out[j, c] += grad[i, c]


@numba.njit(cache=True)
def _segment_max_fwd(x, offsets, out, arg):
    b = offsets.shape[0] - 1
    d = x.shape[1]
    for s in range(b):
        lo, hi = offsets[s], offsets[s + 1]
        if hi <= lo:
            for c in range(d):
                out[s, c] = 0.0
                arg[s, c] = -1
            continue
        for c in range(d):
            out[s, c] = x[lo, c]
            arg[s, c] = lo
        for i in range(lo + 1, hi):
            for c in range(d):
                v = x[i, c]
                if v > out[s, c]:
                    out[s, c] = v
                    arg[s, c] = i


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().contiguous().numpy()


class _ArgMaxFunction(torch.autograd.Function):
    """Shared sparse backward of the fused max kernels: the gradient of every output goes to the input
    row that won its max (``ctx.arg``), all other rows get zero."""

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        g = _np(grad)
        out = np.zeros((ctx.n_rows, g.shape[1]), dtype=g.dtype)
        _scatter_rows(g, ctx.arg, out)
        return torch.from_numpy(out), None


class _GatherMax(_ArgMaxFunction):
    @staticmethod
    def forward(ctx, proj: torch.Tensor, graph_np: np.ndarray) -> torch.Tensor:
        p = _np(proj)
        m = graph_np.shape[0]
        out = np.empty((m, p.shape[1]), dtype=p.dtype)
        arg = np.empty((m, p.shape[1]), dtype=np.int32)
        if m:
            _gather_max_fwd(p, graph_np, out, arg)
        ctx.arg = arg
        ctx.n_rows = p.shape[0]
        return torch.from_numpy(out)


class _SegmentMax(_ArgMaxFunction):
    @staticmethod
    def forward(ctx, x: torch.Tensor, offsets_np: np.ndarray) -> torch.Tensor:
        xn = _np(x)
        b = offsets_np.shape[0] - 1
        out = np.empty((b, xn.shape[1]), dtype=xn.dtype)
        arg = np.empty((b, xn.shape[1]), dtype=np.int32)
        _segment_max_fwd(xn, offsets_np, out, arg)
        ctx.arg = arg
        ctx.n_rows = xn.shape[0]
        return torch.from_numpy(out)


def gather_max(
    proj: torch.Tensor, graph_np: np.ndarray, graph_t: torch.Tensor, use_numba: bool = True
) -> torch.Tensor:
    """``out[i] = max_s proj[graph[i, s]]``: ``proj [M, D]``, ``graph [M', k]`` rows of proj -> ``[M', D]``.

    ``graph_np`` (int32/int64 numpy) drives the CPU kernel, ``graph_t`` (long tensor on ``proj``'s
    device) the torch fallback.
    """
    if use_numba and proj.device.type == "cpu":
        if torch.is_grad_enabled() and proj.requires_grad:
            return _GatherMax.apply(proj, graph_np)
        p = _np(proj)  # no gradient wanted: no winners to remember
        out = np.empty((graph_np.shape[0], p.shape[1]), dtype=p.dtype)
        if graph_np.shape[0]:
            if p.shape[1] % LANES == 0:
                _gather_max_lanes(p, graph_np, out)
            else:
                _gather_max_fwd(p, graph_np, out, np.empty((0, 0), dtype=np.int32))
        return torch.from_numpy(out)
    m, k = graph_t.shape
    return proj.index_select(0, graph_t.reshape(-1)).view(m, k, proj.shape[1]).amax(dim=1)


def segment_max(
    x: torch.Tensor, offsets_np: np.ndarray, seg_t: torch.Tensor, use_numba: bool = True
) -> torch.Tensor:
    """Max of ``x [M, D]`` over each segment ``offsets[b] .. offsets[b+1]`` -> ``[B, D]``; 0 for an empty one.

    ``seg_t`` (long ``[M]``, the segment of each row) is used by the torch fallback only.
    """
    if use_numba and x.device.type == "cpu":
        if not (torch.is_grad_enabled() and x.requires_grad) and x.shape[1] % LANES == 0:
            xn = _np(x)  # no gradient wanted: no winners to remember
            out = np.empty((offsets_np.shape[0] - 1, xn.shape[1]), dtype=xn.dtype)
            _segment_max_lanes(xn, offsets_np, out)
            return torch.from_numpy(out)
        return _SegmentMax.apply(x, offsets_np)
    b = offsets_np.shape[0] - 1
    out = torch.full((b, x.shape[1]), float("-inf"), dtype=x.dtype, device=x.device)
    out = out.scatter_reduce(0, seg_t.unsqueeze(1).expand(-1, x.shape[1]), x, "amax", include_self=True)
    return torch.where(torch.isfinite(out), out, torch.zeros_like(out))
