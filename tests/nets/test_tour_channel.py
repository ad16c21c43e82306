"""The tour channel (``NetConfig.tour_channel``): the dtour costs per frontier row, the sixth point column,
widening a net, and the dgcnn policy and the imitation that add it from the bound environment."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from frontier4d.env import ExploreEnv
from frontier4d.errors import ConfigError
from frontier4d.learning.dagger import Dataset, ImitateConfig
from frontier4d.learning.imitate import imitate, with_input_channels
from frontier4d.nets import FrontierQNet, NetConfig, TourChannel, compact_from_obs
from frontier4d.nets.cloud import TOUR_CHANNEL_CAP_M, group_channel, tour_channel
from frontier4d.nets.weights import save_policy_weights
from frontier4d.planning.tours import choose_tour_row, tour_cost_rows
from frontier4d.policies import make_policy
from frontier4d.policies.dgcnn import decision_inputs
from frontier4d.policies.tour import DTOUR_CONFIG

SMALL = NetConfig(k=8, edge_widths=(8, 8), global_width=16, head_widths=(8,), voxel_size_m=0.25)


@pytest.fixture(scope="module")
def env_obs(dtour_env):
    """An env 22 dtour decisions in: 4 frontier groups, 3 of them stops with distinct costs."""
    return dtour_env("generated:5", 4, 22)


def _with_tour_cost(env, obs) -> dict:
    """The observation plus the ``tour_cost`` a tour-channel net reads (as the dgcnn policy adds it)."""
    return {**obs, "tour_cost": decision_inputs(env, NetConfig(tour_channel=TourChannel()))[1]}


def test_tour_costs_are_zero_on_the_dtour_choice_and_inf_off_its_stops(env_obs) -> None:
    env, _ = env_obs
    u = env.unwrapped
    st = u.state
    allowed, cost = decision_inputs(env, NetConfig(tour_channel=TourChannel(), action_mask="dead_ends"))
    assert cost.shape == allowed.shape == (st.n_frontier,) and cost.dtype == np.float32
    from frontier4d.planning.deadends import dead_end_groups

    closed = dead_end_groups(u.sim.belief, st, DTOUR_CONFIG)
    choice = choose_tour_row(st, DTOUR_CONFIG, None, closed)
    group = st.frontier_group_of_point[: st.n_frontier]
    assert np.all(cost[group == group[choice]] == 0.0)
    finite = np.isfinite(cost)
    assert np.all(cost[finite] >= 0.0)
    assert len(np.unique(group[finite])) <= DTOUR_CONFIG.k
    assert len(np.unique(cost[finite])) >= 3 and not finite.all()  # the fixture's state, see above
    # one cost per group: every row of a group reads the same
    for g in np.unique(group):
        assert len(np.unique(cost[group == g])) == 1
    np.testing.assert_array_equal(cost, tour_cost_rows(st, DTOUR_CONFIG, closed))
    none, nothing = decision_inputs(env, NetConfig())
    assert none is None and nothing is None


def test_sixth_column_follows_rows_and_maps_the_costs(env_obs) -> None:
    env, obs = env_obs
    _, cost = decision_inputs(env, NetConfig(tour_channel=TourChannel()))
    full = {**obs, "tour_cost": cost}
    c = compact_from_obs(full, voxel_size_m=0.5, k=4, group_feature=True, tour_feature=True)
    assert c.points.shape[1] == 6
    nf = c.n_frontier
    np.testing.assert_array_equal(c.points[:nf, 4], group_channel(np.asarray(obs["group_size"])[c.rows[:nf]]))
    np.testing.assert_array_equal(c.points[:nf, 5], tour_channel(cost[c.rows[:nf]]))
    assert np.all(c.points[nf:, 4:] == 0.0)
    only = compact_from_obs(full, voxel_size_m=0.5, tour_feature=True)
    np.testing.assert_array_equal(only.points[:, 4], c.points[:, 5])
    np.testing.assert_array_equal(
        tour_channel(np.array([0.0, 4.0, TOUR_CHANNEL_CAP_M, np.inf])), [0, 0.5, 2, 2]
    )
    with pytest.raises(ConfigError, match="tour_cost.*decision_inputs"):
        compact_from_obs(obs, tour_feature=True)
    with pytest.raises(ConfigError, match="fewer than its frontier rows"):
        compact_from_obs({**obs, "tour_cost": cost[:1]}, tour_feature=True)


def _same_scores(a: torch.Tensor, b: torch.Tensor) -> None:
    """Equal up to float rounding, and the same choice: a zero weight column adds nothing, but the matrix
    kernels may sum the wider product in another order (a few ulp on some CPUs)."""
    assert torch.allclose(a, b, rtol=0.0, atol=1e-6) and int(a.argmax()) == int(b.argmax())


def test_widening_keeps_the_outputs_and_puts_each_channel_in_its_place(env_obs) -> None:
    full = _with_tour_cost(*env_obs)
    torch.manual_seed(0)
    base = FrontierQNet(SMALL).eval()
    group = with_input_channels(base, group_feature=True)
    with torch.no_grad():
        group.edge_convs[0].lin.weight[:, 4] = 0.7  # the group channel matters now (x_i half)
        group.edge_convs[0].lin.weight[:, 9] = -0.3  # and its x_j - x_i half

    def q(net):
        with torch.no_grad():
            return net.forward_packed(net.pack([net.cloud_from_obs(full)]))

    both = with_input_channels(group, tour_feature=True)
    assert both.config.in_channels == 6 and both.config.group_feature and both.config.tour_feature
    _same_scores(q(group), q(both))
    w = both.edge_convs[0].lin.weight
    assert torch.all(w[:, 5] == 0) and torch.all(w[:, 11] == 0)
    assert torch.all(w[:, 4] == 0.7) and torch.all(w[:, 10] == -0.3)
    assert with_input_channels(both, group_feature=True) is both
    tour_only = with_input_channels(base, tour_feature=True)
    assert tour_only.config.in_channels == 5 and not tour_only.config.group_feature
    _same_scores(q(base), q(tour_only))
    with torch.no_grad():
        tour_only.edge_convs[0].lin.weight[:, 4] = 1.0
    assert not torch.equal(q(base), q(tour_only))


def test_policy_adds_the_channel_and_needs_the_env(env_obs, tmp_path) -> None:
    env, obs = env_obs
    torch.manual_seed(2)
    net = FrontierQNet(NetConfig.from_dict({**SMALL.to_dict(), "tour_channel": {"tour": "dtour"}})).eval()
    with torch.no_grad():
        net.edge_convs[0].lin.weight[:, 4] = -5.0  # a net that prefers the cheap stops
    path = tmp_path / "tour.safetensors"
    save_policy_weights(net, path)
    pol = make_policy("dgcnn", checkpoint=str(path))
    with pytest.raises(ConfigError, match="tour channel.*reset\\(env\\)"):
        pol.act(obs)
    pol.reset(env)
    a = pol.act(obs)
    _, cost = decision_inputs(env, net.config)
    assert 0 <= a < env.unwrapped.state.n_frontier
    q = pol.q_values(obs)
    assert np.isfinite(q[a]) and q[a] == np.max(q[np.isfinite(q)])
    assert pol.act(obs) == a  # deterministic
    assert np.isfinite(cost[a])


def test_imitation_trains_and_ships_a_tour_channel_net(tmp_path) -> None:
    torch.manual_seed(0)
    init = tmp_path / "init.safetensors"
    save_policy_weights(FrontierQNet(SMALL), init)
    teacher = {**{k: getattr(DTOUR_CONFIG, k) for k in ("discount", "pocket_min_cells", "sparse_max_cells")}}
    cfg = ImitateConfig(
        iterations=2,
        episodes_per_iter=1,
        epochs=1,
        batch_size=8,
        max_decisions=6,
        group_feature=True,
        tour_feature=True,
        dead_ends=True,
        tour={**teacher, "hidden_min_cells": 256},
    )
    out = tmp_path / "run"
    imitate(out, ["generated:3"], init, cfg, seed=0, log=lambda s: None)
    ds = Dataset.load(out / "dataset.npz")
    assert len(ds) > 0 and all(p.shape[1] == 6 for p in ds.points)
    tour = [p[:nf, 5] for p, nf in zip(ds.points, ds.n_frontier, strict=True)]
    assert all(
        ((t >= 0) & (t <= 2)).all() for t in tour
    )  # the channel's range: 0 .. 2 (capped / off the stops)
    assert sum((t == 0).any() for t in tour) >= 0.9 * len(tour)  # the tour's choice is (nearly always) kept
    pol = make_policy("dgcnn", checkpoint=str(out))
    assert pol.net.config.tour_feature and pol.net.config.group_feature and pol.dead_ends


def test_tour_prior_is_a_learned_skip_weight_saved_with_the_weights(env_obs, tmp_path) -> None:
    full = _with_tour_cost(*env_obs)
    torch.manual_seed(0)
    base = FrontierQNet(SMALL).eval()
    plain = with_input_channels(base, tour_feature=True)
    prior = with_input_channels(base, tour_feature=True, tour_prior=3.0)
    assert prior.config.tour_prior == 3.0 and prior.tour_weight.item() == 3.0
    cloud = prior.cloud_from_obs(full)
    with torch.no_grad():
        q0 = plain.forward_packed(plain.pack([cloud]))
        q3 = prior.forward_packed(prior.pack([cloud]))
    chan = torch.from_numpy(cloud.points[: cloud.n_frontier, -1])
    torch.testing.assert_close(q3, q0 - 3.0 * chan)
    # the weight is a parameter: a step of the optimiser moves it, and the saved file keeps the new value
    opt = torch.optim.SGD(prior.parameters(), lr=0.1)
    prior.forward_packed(prior.pack([cloud])).sum().backward()
    opt.step()
    learned = prior.tour_weight.item()
    assert learned != 3.0
    path = tmp_path / "prior.safetensors"
    save_policy_weights(prior, path)
    from frontier4d.nets.weights import load_policy_weights

    back = load_policy_weights(path)
    assert back.tour_weight.item() == pytest.approx(learned) and back.config.tour_prior == 3.0
    with pytest.raises(ConfigError, match="TourChannel.prior must be a finite number"):
        NetConfig(tour_channel=TourChannel(prior=float("nan"))).validate()
    with pytest.raises(ConfigError, match="tour_prior must be a finite number"):
        ImitateConfig(tour_prior=float("inf")).validate()


def test_dqn_training_reads_the_tour_channel_off_its_env(tmp_path) -> None:
    from frontier4d.cli import main
    from frontier4d.learning.dqn import DQNConfig, DQNLearner
    from frontier4d.nets import get_net_config
    from frontier4d.nets.weights import load_policy_weights

    cfg = get_net_config("tour")
    assert cfg.tour_feature and cfg.tour_prior == 8.0
    learner = DQNLearner(cfg, DQNConfig(), seed=0)
    env = ExploreEnv(maps=["generated:1"])
    obs, _ = env.reset(seed=0)
    with pytest.raises(ConfigError, match="needs encode\\(obs, env\\)"):
        learner.encode(obs)
    assert learner.encode(obs, env).points.shape[1] == 6
    out = tmp_path / "run"
    steps = ["--total-steps", "4", "--set", "learning_starts=2", "--set", "batch_size=2"]
    assert main(["train", "--maps", "generated:1", "--config", "tour", "--out", str(out), *steps]) == 0
    net = load_policy_weights(out / "dgcnn.safetensors")
    assert net.config.tour_feature and net.tour_weight.item() != 8.0  # updates ran and moved the weight


def test_no_finite_tour_reads_as_the_cap_never_nan(env_obs, monkeypatch) -> None:
    from frontier4d.planning import tours

    env, _ = env_obs
    st = env.unwrapped.state
    closed = np.zeros(st.n_frontier_groups, dtype=bool)
    monkeypatch.setattr(tours, "_first_costs", lambda d0, dd, discount: np.full(len(d0), np.inf))
    out = tours.tour_cost_rows(st, DTOUR_CONFIG, closed)
    assert np.all(np.isinf(out)) and np.all(tour_channel(out) == 2.0)


def test_one_tour_pass_gives_the_channel_and_the_choice(env_obs) -> None:
    import dataclasses

    from frontier4d.planning.deadends import dead_end_groups
    from frontier4d.planning.tours import TourConfig, tour_costs_and_choice

    env, _ = env_obs
    u = env.unwrapped
    st = u.state
    closed = dead_end_groups(u.sim.belief, st, DTOUR_CONFIG)
    for cfg in (DTOUR_CONFIG, dataclasses.replace(DTOUR_CONFIG, discount=1.0), TourConfig(k=2)):
        c = closed if cfg.filters_dead_ends else None
        rows, choice = tour_costs_and_choice(st, cfg, c)
        np.testing.assert_array_equal(rows, tour_cost_rows(st, cfg, c))
        assert choice == choose_tour_row(st, cfg, None, c)
    with pytest.raises(ConfigError, match="fair tour config"):
        tour_costs_and_choice(st, TourConfig(hidden_min_cells=256))


@pytest.mark.parametrize("commit", [0.0, 1.0])
def test_dagger_episode_with_one_shared_tour_pass_is_unchanged(monkeypatch, commit) -> None:
    # the dtour (or ctour) teacher and its tour-channel student share one pass of the rules and the
    # tour; with the sharing switched off (the teacher no longer reads as the student's channel tour)
    # the episode is the same
    import frontier4d.learning.dagger as imitate_mod
    from frontier4d.config import EnvConfig
    from frontier4d.policies.tour import CTOUR_CONFIG

    torch.manual_seed(0)
    channel = TourChannel("ctour" if commit else "dtour")
    fields = {"group_feature": True, "tour_channel": channel, "action_mask": "dead_ends"}
    net = FrontierQNet(NetConfig(**{**SMALL.__dict__, **fields})).eval()
    teacher = CTOUR_CONFIG if commit else DTOUR_CONFIG
    calls = []
    real = imitate_mod.tour_costs_and_choice
    monkeypatch.setattr(imitate_mod, "tour_costs_and_choice", lambda *a: calls.append(1) or real(*a))
    shared = imitate_mod.roll_episode(["generated:3"], EnvConfig(), net, teacher, 0.5, 7, 25)
    assert len(calls) == shared.decisions > 5
    monkeypatch.setattr(imitate_mod, "channel_tour_config", lambda config: None)
    alone = imitate_mod.roll_episode(["generated:3"], EnvConfig(), net, teacher, 0.5, 7, 25)
    assert len(calls) == shared.decisions  # not called again
    assert (shared.path_m, shared.decisions, shared.labels, shared.student) == (
        alone.path_m,
        alone.decisions,
        alone.labels,
        alone.student,
    )
    assert all(np.array_equal(a, b) for a, b in zip(shared.points, alone.points, strict=True))
    assert all(np.array_equal(a, b) for a, b in zip(shared.allowed, alone.allowed, strict=True))
