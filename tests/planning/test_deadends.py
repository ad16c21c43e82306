"""The fair dead-end rules as a mask: ``allowed_frontier_rows``, the ``dtour`` policy, a ``dgcnn`` net
trained with ``NetConfig.action_mask`` (acting and imitation)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from frontier4d.errors import ConfigError
from frontier4d.learning.dagger import Dataset, ImitateConfig, bc_loss
from frontier4d.learning.imitate import imitate
from frontier4d.nets import FrontierQNet, NetConfig
from frontier4d.nets.weights import save_policy_weights
from frontier4d.planning.deadends import (
    DEFAULT_RULES,
    MASK_MIN_CELLS,
    allowed_frontier_rows,
    dead_end_groups,
    env_allowed_rows,
    group_cell_counts,
)
from frontier4d.policies import available_policies, make_policy
from frontier4d.policies.dgcnn import masked_scores

TINY = NetConfig(k=8, edge_widths=(8, 8, 8, 8), global_width=16, head_widths=(8,), voxel_size_m=0.25)


class _State:
    """The fields of a FrontierState that the mask reads: four groups of 3 / 10 / 10 / 20 cells, one row
    each."""

    def __init__(self) -> None:
        sizes = [3, 10, 10, 20]
        self.frontier_groups = np.repeat(np.arange(4), sizes)
        self.n_frontier_groups = 4
        self.frontier_group_of_point = np.array([0, 1, 2, 3])
        self.n_frontier = 4


def test_allowed_rows_drop_closed_and_small_groups_with_fallbacks() -> None:
    st = _State()
    closed = np.array([False, True, False, False])
    assert allowed_frontier_rows(closed, st, min_cells=8).tolist() == [False, False, True, True]
    assert allowed_frontier_rows(closed, st).tolist() == [True, False, True, True]
    # only the small group is open: it is allowed rather than nothing
    closed = np.array([False, True, True, True])
    assert allowed_frontier_rows(closed, st, min_cells=8).tolist() == [True, False, False, False]
    # every group closed: every row
    assert allowed_frontier_rows(np.ones(4, bool), st, min_cells=8).all()
    assert group_cell_counts(st).tolist() == [3, 10, 10, 20]


def test_masked_scores() -> None:
    q = np.array([3.0, 1.0, 2.0], dtype=np.float32)
    m = masked_scores(q, np.array([False, True, True]))
    assert int(np.argmax(m)) == 2 and np.isneginf(m[0]) and m.dtype == q.dtype
    assert np.array_equal(masked_scores(q, np.zeros(3, bool)), q)  # nothing allowed: unmasked


def test_dtour_is_the_discount_half_tour_with_the_default_rules(small_env) -> None:
    assert "dtour" in available_policies()
    pol = make_policy("dtour")
    c = pol.config
    assert c.discount == 0.5 and c.filters_dead_ends and not c.privileged
    for f in dataclasses.fields(DEFAULT_RULES):
        assert getattr(c, f.name) == getattr(DEFAULT_RULES, f.name)
    env = small_env()
    obs, _ = env.reset(seed=4)
    pol.reset(env)
    path = []
    for _ in range(60):
        a = pol.act(obs)
        u = env.unwrapped
        allowed = env_allowed_rows(env)
        closed = dead_end_groups(u.sim.belief, u.state, DEFAULT_RULES)
        if (~closed).any() and (group_cell_counts(u.state) >= MASK_MIN_CELLS).any():
            # the tour's first stop is the nearest row of a kept group, which the mask allows
            assert allowed[a]
        path.append(a)
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    assert term


def _tiny_weights(tmp_path, dead_ends: bool):
    torch.manual_seed(0)
    path = tmp_path / f"tiny_dead_ends_{dead_ends}.safetensors"
    mask = "dead_ends" if dead_ends else None
    save_policy_weights(FrontierQNet(dataclasses.replace(TINY, action_mask=mask)), path)
    return path


def test_dgcnn_masks_dead_ends_when_its_weights_say_so(tmp_path, small_env) -> None:
    path = _tiny_weights(tmp_path, dead_ends=True)
    pol = make_policy("dgcnn", checkpoint=str(path))
    assert pol.dead_ends and pol.net.config.masks_dead_ends  # the sidecar carries the flag
    env = small_env()
    obs, _ = env.reset(seed=2)
    with pytest.raises(ConfigError, match="reset\\(env\\)"):
        pol.act(obs)
    pol.reset(env)
    plain = make_policy("dgcnn", checkpoint=str(path), dead_ends=False)
    plain.reset(env)
    masked = 0
    for _ in range(40):
        a = pol.act(obs)
        allowed = env_allowed_rows(env)
        q = pol.q_values(obs)
        finite_allowed = allowed & np.isfinite(q[: len(allowed)])
        if finite_allowed.any():
            assert allowed[a] and q[a] == q[: len(allowed)][finite_allowed].max()
        masked += bool((~allowed & np.isfinite(q[: len(allowed)])).any())
        b = plain.act(obs)
        assert q[b] == q.max()  # without the mask: the plain argmax
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    assert masked > 0  # the mask dropped some scored row
    with pytest.raises(ConfigError, match="dead_ends must be true or false"):
        make_policy("dgcnn", checkpoint=str(path), dead_ends="no")


def test_bc_loss_softmax_runs_over_the_allowed_rows_only() -> None:
    torch.manual_seed(0)
    net = FrontierQNet(TINY)
    rng = np.random.default_rng(0)
    pts = np.zeros((30, 4), np.float32)
    pts[:, :2] = rng.uniform(0, 4, size=(30, 2))
    pts[:, 3] = rng.uniform(0, 6, size=30)
    pts[:10, 2] = 1
    cloud = (pts, 10)
    allowed = np.zeros(10, bool)
    allowed[[2, 5, 7]] = True
    with torch.no_grad():
        q = net.forward_packed(net.pack([cloud]))
        want = torch.logsumexp(q[[2, 5, 7]], 0) - q[5]
        got = bc_loss(net, [cloud], [(np.array([5]), np.array([1.0]))], [allowed])
        full = bc_loss(net, [cloud], [(np.array([5]), np.array([1.0]))])
    assert float(got) == pytest.approx(float(want), rel=1e-5)
    assert float(full) > float(got)


def test_imitation_with_dead_ends_stores_masks_and_ships_the_flag(tmp_path) -> None:
    init = _tiny_weights(tmp_path, dead_ends=False)
    teacher = {"discount": 0.5, "pocket_min_cells": 256, "pocket_erode_cells": 2, "sparse_max_cells": 40}
    cfg = ImitateConfig(
        iterations=1,
        episodes_per_iter=1,
        epochs=1,
        batch_size=8,
        max_decisions=8,
        dead_ends=True,
        tour=teacher,
    )
    out = tmp_path / "run"
    imitate(out, ["generated:3"], init, cfg, seed=0, log=lambda s: None)
    ds = Dataset.load(out / "dataset.npz")
    assert len(ds.allowed) == len(ds) > 0
    for allowed, (rows, _), nf in zip(ds.allowed, ds.soft, ds.n_frontier, strict=True):
        assert allowed.shape == (nf,) and allowed[rows].all()
    pol = make_policy("dgcnn", checkpoint=str(out))
    assert pol.net.config.masks_dead_ends and pol.dead_ends


def test_the_known_window_changes_no_rule(small_env, monkeypatch) -> None:
    """The rules run on the box of known cells plus a margin; on the whole grid they close the same
    groups (a real episode, where most of the grid is still unknown early on)."""
    from frontier4d.planning import deadends

    env = small_env()
    obs, _ = env.reset(seed=1)
    pol = make_policy("dtour")
    pol.reset(env)
    rules = [DEFAULT_RULES, dataclasses.replace(DEFAULT_RULES, sparse_frac=0.6, pocket_min_cells=2000)]
    windowed = 0
    for _ in range(25):
        u = env.unwrapped
        for r in rules:
            box, _ = deadends._known_window(u.sim.belief, u.state, r)
            windowed += box.shape != u.sim.belief.shape
            got = dead_end_groups(u.sim.belief, u.state, r)
            with monkeypatch.context() as m:
                m.setattr(deadends, "_known_window", lambda b, s, c: (b, s))
                want = dead_end_groups(u.sim.belief, u.state, r)
            assert np.array_equal(got, want)
        obs, _, term, trunc, _ = env.step(pol.act(obs))
        if term or trunc:
            break
    assert windowed > 0  # the window was smaller than the grid somewhere
