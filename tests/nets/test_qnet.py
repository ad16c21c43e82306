"""FrontierQNet / EdgeConv / kNN: padding invariance, packing, max identity, numba kernels vs torch,
small clouds, brute-force kNN."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from frontier4d.errors import ActionError, ConfigError
from frontier4d.nets import (
    EdgeConv,
    FrontierQNet,
    NetConfig,
    collate,
    compact_from_obs,
    get_net_config,
    knn,
    obs_action,
    pack,
    spatial_knn,
    voxel_keep,
)

TINY = NetConfig(k=5, edge_widths=(8, 8, 8, 8), global_width=16, head_widths=(8, 8), voxel_size_m=None)
TINY_DYN = NetConfig(
    k=5, edge_widths=(8, 8), global_width=16, head_widths=(8,), dynamic_graph=True, voxel_size_m=None
)


def _cloud(rng: np.random.Generator, n: int, nf: int, extent: float = 20.0) -> np.ndarray:
    p = np.zeros((n, 4), dtype=np.float32)
    p[:, :2] = rng.uniform(-extent, extent, size=(n, 2))
    p[:nf, 2] = 1.0
    p[:, 3] = rng.uniform(0, 30, size=n)
    return p


def _q_single(net: FrontierQNet, p: np.ndarray, nf: int) -> torch.Tensor:
    pts, valid, front = collate([(p, nf)])
    with torch.no_grad():
        return net(pts, valid, front)[0]


TINY_NAIVE = NetConfig(k=5, edge_widths=(8, 8), global_width=8, head_widths=(4,), max_identity=False)


@pytest.mark.parametrize("cfg", [TINY, TINY_DYN, TINY_NAIVE])
def test_padding_changes_no_output(cfg: NetConfig) -> None:
    torch.manual_seed(0)
    net = FrontierQNet(cfg)
    rng = np.random.default_rng(1)
    a = _cloud(rng, 17, 6)
    b = _cloud(rng, 40, 11)
    alone = _q_single(net, a, 6)
    pts, valid, front = collate([(b, 11), (a, 6)])
    # extra, far-away padding garbage must not matter either
    pts[1, 17:] = 1000.0
    with torch.no_grad():
        batched = net(pts, valid, front)
    assert torch.isfinite(batched[1, :6]).all()
    torch.testing.assert_close(batched[1, :17], alone, rtol=1e-5, atol=1e-5)
    assert torch.isinf(batched[1, 6:]).all()
    assert torch.isfinite(batched[0, :11]).all() and torch.isinf(batched[0, 11:]).all()


def test_q_only_for_frontier_rows() -> None:
    torch.manual_seed(0)
    net = FrontierQNet(TINY)
    rng = np.random.default_rng(2)
    p = _cloud(rng, 30, 7)
    q = _q_single(net, p, 7)
    assert q.shape == (30,)
    assert torch.isfinite(q[:7]).all()
    assert torch.isneginf(q[7:]).all()
    assert int(q.argmax()) < 7


def test_max_identity_equals_naive_gather_concat() -> None:
    torch.manual_seed(3)
    conv = EdgeConv(6, 12)
    rng = np.random.default_rng(3)
    batch = pack([(_cloud(rng, 25, 4), 4), (_cloud(rng, 20, 3), 3), (_cloud(rng, 3, 1), 1)], k=8)
    x = torch.randn(48, 6)
    fast = conv(x, batch.graph_np, batch.graph, max_identity=True)
    naive = conv(x, batch.graph_np, batch.graph, max_identity=False)
    torch.testing.assert_close(fast, naive, rtol=1e-5, atol=1e-5)
    # the padded form (used by the padded nets) through the same kernel
    xp = torch.randn(3, 25, 6)
    valid = torch.ones(3, 25, dtype=torch.bool)
    valid[1, 20:] = False
    valid[2, 3:] = False  # fewer valid points than k
    idx, nv = knn(xp, valid, 8)
    m = valid.unsqueeze(-1)
    torch.testing.assert_close(
        conv(xp, idx, nv, max_identity=True) * m,
        conv(xp, idx, nv, max_identity=False) * m,
        rtol=1e-5,
        atol=1e-5,
    )
    # the whole net too
    cfg_f = NetConfig(k=6, edge_widths=(8, 8, 8), global_width=8, head_widths=(8,), dynamic_graph=True)
    net = FrontierQNet(cfg_f)
    rng = np.random.default_rng(4)
    pts, v, f = collate([(_cloud(rng, 30, 9), 9), (_cloud(rng, 12, 4), 4)])
    with torch.no_grad():
        torch.testing.assert_close(
            net(pts, v, f, max_identity=True), net(pts, v, f, max_identity=False), rtol=1e-5, atol=1e-5
        )


@pytest.mark.parametrize("cfg", [TINY, TINY_DYN])
def test_packed_equals_padded_and_clouds_alone(cfg: NetConfig) -> None:
    torch.manual_seed(0)
    net = FrontierQNet(cfg)
    rng = np.random.default_rng(8)
    clouds = [
        (_cloud(rng, 17, 6), 6),
        (np.zeros((0, 4), np.float32), 0),
        (_cloud(rng, 40, 11), 11),
        (_cloud(rng, 2, 2), 2),
    ]
    with torch.no_grad():
        qp = net.forward_packed(net.pack(clouds))
        padded = net(*collate(clouds))
    assert qp.shape == (19,)
    want = torch.cat([padded[0, :6], padded[2, :11], padded[3, :2]])
    torch.testing.assert_close(qp, want, rtol=1e-5, atol=1e-5)
    alone = torch.cat([net.forward_packed(net.pack([c])) for c in clouds]).detach()
    torch.testing.assert_close(qp, alone, rtol=1e-5, atol=1e-5)


def test_numba_kernels_equal_torch_reference_values_and_gradients() -> None:
    """The numba gather-max / segment-max (CPU) and the torch fallback (CUDA) agree, forward and backward."""
    torch.manual_seed(1)
    net = FrontierQNet(TINY)
    ref = FrontierQNet(TINY)
    ref.load_state_dict(net.state_dict())
    ref.use_numba = False
    rng = np.random.default_rng(9)
    clouds = [
        (_cloud(rng, 30, 7), 7),
        (_cloud(rng, 4, 2), 2),
        (np.zeros((0, 4), np.float32), 0),
        (_cloud(rng, 22, 5), 5),
    ]
    batch = net.pack(clouds)
    qa, qb = net.forward_packed(batch), ref.forward_packed(batch)
    torch.testing.assert_close(qa, qb, rtol=1e-5, atol=1e-6)
    w = torch.from_numpy(rng.normal(size=qa.shape[0]).astype(np.float32))
    (qa * w).sum().backward()
    (qb * w).sum().backward()
    for (name, pa), pb in zip(net.named_parameters(), ref.parameters(), strict=True):
        torch.testing.assert_close(pa.grad, pb.grad, rtol=1e-4, atol=1e-5, msg=name)


def test_kernel_gradients_by_gradcheck() -> None:
    from frontier4d.nets.kernels import gather_max, segment_max

    rng = np.random.default_rng(2)
    proj = torch.from_numpy(rng.normal(size=(9, 3))).requires_grad_(True)  # float64, no ties
    graph = rng.integers(0, 9, size=(7, 4)).astype(np.int32)
    gt = torch.from_numpy(graph).long()
    assert torch.autograd.gradcheck(lambda p: gather_max(p, graph, gt), (proj,))
    offs = np.array([0, 4, 4, 9], dtype=np.int64)
    seg = torch.tensor([0, 0, 0, 0, 2, 2, 2, 2, 2])
    assert torch.autograd.gradcheck(lambda p: segment_max(p, offs, seg), (proj,))
    out = segment_max(proj, offs, seg)
    assert torch.equal(out[1], torch.zeros(3, dtype=torch.float64))  # empty cloud -> 0


@pytest.mark.parametrize("n", [1, 2, 3])
def test_fewer_points_than_k(n: int) -> None:
    torch.manual_seed(0)
    net = FrontierQNet(NetConfig(k=20, edge_widths=(8, 8), global_width=8, head_widths=(4,)))
    rng = np.random.default_rng(n)
    q = _q_single(net, _cloud(rng, n, 1), 1)
    assert torch.isfinite(q[0]) and q.shape == (n,)
    # also inside a batch with a larger cloud and with an empty (terminal) cloud: no NaN anywhere
    pts, v, f = collate([(_cloud(rng, n, 1), 1), (_cloud(rng, 30, 5), 5), (np.zeros((0, 4), np.float32), 0)])
    with torch.no_grad():
        qb = net(pts, v, f)
    assert not torch.isnan(qb).any()
    assert torch.isneginf(qb[2]).all()


def test_gradients_finite_with_padding() -> None:
    torch.manual_seed(0)
    net = FrontierQNet(TINY)
    rng = np.random.default_rng(5)
    pts, v, f = collate([(_cloud(rng, 3, 2), 2), (_cloud(rng, 25, 5), 5)])
    q = net(pts, v, f)
    loss = q[0, 1] + q[1, 4]
    loss.backward()
    for p in net.parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all()


def test_translation_invariance() -> None:
    """Coordinates are taken relative to the least-d point: shifting the whole cloud changes nothing."""
    torch.manual_seed(0)
    net = FrontierQNet(TINY)
    rng = np.random.default_rng(6)
    p = _cloud(rng, 20, 5)
    shifted = p.copy()
    shifted[:, :2] += np.array([120.0, -75.0], dtype=np.float32)
    torch.testing.assert_close(_q_single(net, p, 5), _q_single(net, shifted, 5), rtol=1e-4, atol=1e-4)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 30), st.integers(1, 12), st.integers(0, 2**31 - 1))
def test_knn_matches_brute_force(n: int, k: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    pad = int(rng.integers(0, 5))
    x = rng.normal(size=(1, n + pad, 3)).astype(np.float32)
    valid = np.zeros((1, n + pad), dtype=bool)
    valid[0, :n] = True
    idx, nv = knn(torch.from_numpy(x), torch.from_numpy(valid), k)
    kk = min(k, n + pad)
    assert idx.shape == (1, n + pad, kk)
    for i in range(n):
        d = np.linalg.norm(x[0, :n] - x[0, i], axis=1).astype(np.float64)
        want = np.sort(d)[: min(kk, n)]
        got_idx = idx[0, i][nv[0, i]].numpy()
        assert len(got_idx) == min(kk, n)
        assert set(got_idx.tolist()) <= set(range(n))  # never a padding row
        assert got_idx[0] == i  # self first
        np.testing.assert_allclose(np.sort(d[got_idx]), want, atol=1e-4)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 40), st.integers(1, 12), st.integers(0, 2**31 - 1), st.booleans())
def test_spatial_knn_matches_brute_force(n: int, k: int, seed: int, on_grid: bool) -> None:
    """Neighbour distances equal the k smallest brute-force ones (grid points: many ties), self first."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-3, 3, size=(n, 2)).astype(np.float32)
    if on_grid:
        xy = np.unique(np.round(xy * 2) / 2, axis=0)
    n = len(xy)
    g = spatial_knn(xy, k)
    assert g.shape == (n, k) and g.dtype == np.int32
    for i in range(n):
        d = np.linalg.norm(xy - xy[i], axis=1)
        kk = min(k, n)
        np.testing.assert_allclose(np.sort(d[g[i, :kk]]), np.sort(d)[:kk], atol=1e-6)
        assert len(set(g[i, :kk].tolist())) == kk and g[i, 0] == i
        assert (g[i, kk:] == i).all()
    np.testing.assert_array_equal(g, spatial_knn(xy.copy(), k))  # deterministic


def test_voxel_keep_hand_example() -> None:
    p = np.array(
        [
            [0.01, 0.01, 1, 5.0],  # voxel (0, 0)
            [0.05, 0.02, 1, 3.0],  # voxel (0, 0), smaller d -> kept
            [0.30, 0.01, 1, 9.0],  # voxel (2, 0)
            [-0.01, 0.0, 1, 1.0],
        ],  # voxel (-1, 0)
        dtype=np.float32,
    )
    keep = voxel_keep(p, 0.125)
    assert keep.tolist() == [1, 2, 3]
    assert voxel_keep(p[keep], 0.125).tolist() == [0, 1, 2]  # idempotent


def test_compact_from_obs_and_action_mapping() -> None:
    n_max = 10
    pts = np.zeros((n_max, 4), np.float32)
    pts[:3, 0] = [1, 2, 3]
    pts[:2, 2] = 1
    pts[3:5, 0] = [4, 5]
    obs = {
        "points": pts,
        "frontier_mask": np.array([1, 1] + [0] * 8, np.int8),
        "valid_mask": np.array([1] * 5 + [0] * 5, np.int8),
    }
    c = compact_from_obs(obs)
    assert c.n_frontier == 2 and c.n_points == 5 and c.graph is None
    cg = compact_from_obs(obs, k=3)
    np.testing.assert_array_equal(cg.graph, spatial_knn(cg.points[:, :2], 3))
    b = pack([cg], k=3)
    np.testing.assert_array_equal(b.graph_np, cg.graph)  # the stored graph is reused
    assert obs_action(c, 1) == 1
    with pytest.raises(ActionError):
        obs_action(c, 2)


def test_named_configs() -> None:
    paper = get_net_config("paper")
    assert paper.edge_widths == (64, 64, 64, 64) and paper.global_width == 1024
    assert paper.head_widths == (256, 256, 128) and paper.dynamic_graph
    assert NetConfig.from_dict(paper.to_dict()) == paper
    with pytest.raises(ConfigError):
        get_net_config("huge")
    with pytest.raises(ConfigError):
        NetConfig.from_dict({"k": 3, "bogus": 1})
    with pytest.raises(ConfigError):
        NetConfig(k=0).validate()
