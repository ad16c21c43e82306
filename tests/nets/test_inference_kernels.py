"""Without a gradient the gather-max and the segment max skip remembering their winners (and widths that are
a multiple of ``kernels.LANES`` run eight channels at a time): the same values, bit for bit, signed zeros
included, as the kernels the backward pass needs, and the same Q-values from the whole net."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from frontier4d.nets import FrontierQNet, get_net_config
from frontier4d.nets.kernels import gather_max, segment_max


def _bits(t: torch.Tensor) -> np.ndarray:
    return t.detach().numpy().view(np.uint32)


def _values(rng: np.random.Generator, n: int, d: int) -> torch.Tensor:
    """Normal values, half of them rounded (ties), with zeros of both signs among them."""
    x = rng.standard_normal((n, d)).astype(np.float32)
    x[: n // 2] = x[: n // 2].round()
    x[rng.random((n, d)) < 0.1] = -0.0
    return torch.from_numpy(x)


@pytest.mark.parametrize(
    "m, n, d, k",
    [(1, 1, 1, 1), (50, 40, 8, 5), (600, 600, 32, 20), (0, 3, 4, 2), (30, 20, 12, 4), (9, 9, 128, 3)],
)
def test_gather_max_without_gradient_equals_the_training_kernel(m: int, n: int, d: int, k: int) -> None:
    rng = np.random.default_rng(m + d)
    proj = _values(rng, n, d)
    graph = rng.integers(0, n, (m, k)).astype(np.int32)
    gt = torch.from_numpy(graph.astype(np.int64))
    trained = gather_max(proj.clone().requires_grad_(True), graph, gt)
    with torch.no_grad():
        fast = gather_max(proj.clone().requires_grad_(True), graph, gt)
    assert fast.grad_fn is None and trained.grad_fn is not None
    assert np.array_equal(_bits(fast), _bits(trained))
    assert np.array_equal(_bits(gather_max(proj, graph, gt)), _bits(trained))  # a tensor needing no gradient


@pytest.mark.parametrize("sizes, d", [((5, 0, 7), 8), ((300,), 128), ((1, 2, 3), 12), ((0,), 16)])
def test_segment_max_without_gradient_equals_the_training_kernel(sizes: tuple, d: int) -> None:
    rng = np.random.default_rng(d + len(sizes))
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    x = _values(rng, int(offsets[-1]), d)
    seg = torch.from_numpy(np.repeat(np.arange(len(sizes)), sizes))
    trained = segment_max(x.clone().requires_grad_(True), offsets, seg)
    with torch.no_grad():
        fast = segment_max(x.clone().requires_grad_(True), offsets, seg)
    assert fast.grad_fn is None and trained.grad_fn is not None
    assert np.array_equal(_bits(fast), _bits(trained))


def test_net_q_values_with_and_without_gradient_are_equal() -> None:
    torch.manual_seed(0)
    net = FrontierQNet(get_net_config("default")).eval()
    rng = np.random.default_rng(3)
    clouds = []
    for n, nf in ((300, 60), (25, 4)):
        pts = np.zeros((n, 4), np.float32)
        pts[:, :2] = rng.random((n, 2)) * 8
        pts[:nf, 2] = 1
        pts[:, 3] = rng.random(n) * 10
        clouds.append((pts, nf))
    batch = net.pack(clouds)
    with torch.no_grad():
        fast = net.forward_packed(batch)
    assert torch.equal(fast, net.forward_packed(batch).detach())
