"""Without a gradient the gather-max skips remembering its winners: the same values, bit for bit, as the
kernel the backward pass needs, and the same Q-values from the whole net."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from frontier4d.nets import FrontierQNet, get_net_config
from frontier4d.nets.kernels import gather_max


@pytest.mark.parametrize("m, n, d, k", [(1, 1, 1, 1), (50, 40, 8, 5), (600, 600, 32, 20), (0, 3, 4, 2)])
def test_gather_max_without_gradient_equals_the_training_kernel(m: int, n: int, d: int, k: int) -> None:
    rng = np.random.default_rng(m + d)
    proj = torch.from_numpy(rng.standard_normal((n, d)).astype(np.float32))
    proj[: n // 2] = proj[: n // 2].round()  # ties between neighbours
    graph = rng.integers(0, n, (m, k)).astype(np.int32)
    gt = torch.from_numpy(graph.astype(np.int64))
    trained = gather_max(proj.clone().requires_grad_(True), graph, gt)
    with torch.no_grad():
        fast = gather_max(proj.clone().requires_grad_(True), graph, gt)
    assert fast.grad_fn is None and trained.grad_fn is not None
    assert torch.equal(fast, trained.detach())
    assert torch.equal(gather_max(proj, graph, gt), trained.detach())  # a tensor that needs no gradient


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
