"""ltour: the tour with a learned dead-end filter (labels, loss, group probabilities, the policy)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from experiments.ltour import LTOUR_TOUR, collect_episode, filter_loss, group_probabilities, point_groups

from frontier4d.errors import CheckpointError, ConfigError
from frontier4d.nets import FrontierQNet, NetConfig, TourChannel
from frontier4d.nets.weights import save_policy_weights
from frontier4d.planning.tours import TourConfig, choose_tour_row, env_hidden_areas, tour_stops
from frontier4d.policies import available_policies, make_policy

SMALL = NetConfig(k=4, edge_widths=(8, 8), global_width=16, head_widths=(8,), group_feature=True)


@pytest.fixture
def filter_ckpt(tmp_path):
    torch.manual_seed(0)
    net = FrontierQNet(SMALL)
    net.eval()
    path = tmp_path / "ltour.safetensors"
    save_policy_weights(net, path)
    return net, path


def test_group_probabilities_are_point_means_and_empty_groups_stay_open() -> None:
    logits = np.array([0.0, 0.0, 10.0, -10.0])
    groups = np.array([0, 0, 2, 2])
    p = group_probabilities(logits, groups, 4)
    assert p[0] == pytest.approx(0.5)
    assert p[2] == pytest.approx(0.5, abs=1e-4)
    assert p[1] == 1.0 and p[3] == 1.0


def test_labels_are_the_true_hidden_areas_of_each_points_group(small_env, filter_ckpt) -> None:
    net, _ = filter_ckpt
    ep = collect_episode([], None, net, 256, seed=2, max_decisions=3, env=small_env())
    assert 1 <= len(ep.points) <= 3
    env = small_env()
    obs, _ = env.reset(seed=2)
    st = env.unwrapped.state
    cloud = net.cloud_from_obs(obs)
    groups = point_groups(st, cloud)
    sizes = np.bincount(st.frontier_groups, minlength=st.n_frontier_groups)[groups]
    assert np.array_equal(np.where(sizes >= LTOUR_TOUR.min_cells, groups, -1), ep.groups[0])
    assert np.array_equal(ep.points[0], cloud.points)
    want = (env_hidden_areas(env)[groups] >= 256).astype(np.float32)
    assert np.array_equal(ep.labels[0], want)
    assert ep.labels[0].shape == (cloud.n_frontier,)


def test_loss_weighs_groups_equally_and_trains(small_env, filter_ckpt) -> None:
    net, _ = filter_ckpt
    ep = collect_episode([], None, net, 256, seed=2, max_decisions=4, env=small_env())
    clouds = list(zip(ep.points, ep.n_frontier, strict=True))
    # flip every label to 1 - label: with logits 0 the loss is log 2 either way (weights sum to 1)
    with torch.no_grad():
        for prm in net.head[-1].parameters():
            prm.zero_()
    loss0 = float(filter_loss(net, clouds, ep.labels, ep.groups).detach())
    assert loss0 == pytest.approx(np.log(2.0), rel=1e-5)
    net.train()
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    for _ in range(100):
        loss = filter_loss(net, clouds, ep.labels, ep.groups)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < 0.5 * loss0


def test_area_weights_grow_with_the_hidden_area(small_env, filter_ckpt) -> None:
    net, _ = filter_ckpt
    ep = collect_episode([], None, net, 256, seed=2, max_decisions=3, env=small_env())
    assert [a.shape for a in ep.areas] == [lab.shape for lab in ep.labels]
    assert all(np.array_equal(a >= 256, lab > 0) for a, lab in zip(ep.areas, ep.labels, strict=True))
    clouds = list(zip(ep.points, ep.n_frontier, strict=True))
    ones = [np.ones_like(lab) for lab in ep.labels]
    with torch.no_grad():
        plain = float(filter_loss(net, clouds, ones, ep.groups))
        zero = float(filter_loss(net, clouds, ones, ep.groups, [np.zeros_like(a) for a in ep.areas]))
        # every group open with 256 cells behind it: every weight doubles (1 + log2(2))
        flat = float(filter_loss(net, clouds, ones, ep.groups, [np.full_like(a, 256) for a in ep.areas]))
        # closed groups keep weight 1 whatever the area says
        closed = [np.zeros_like(lab) for lab in ep.labels]
        same = float(filter_loss(net, clouds, closed, ep.groups, [np.full_like(a, 9999) for a in ep.areas]))
        base = float(filter_loss(net, clouds, closed, ep.groups))
    assert zero == pytest.approx(plain)
    assert flat == pytest.approx(2 * plain, rel=1e-5)
    assert same == pytest.approx(base)


def test_policy_keeps_the_groups_the_filter_believes_open(small_env, filter_ckpt, monkeypatch) -> None:
    _, path = filter_ckpt
    assert "ltour" in available_policies()
    with pytest.raises(ConfigError, match="threshold must be in"):
        make_policy("ltour", checkpoint=str(path), threshold=1.5)
    with pytest.raises(ConfigError, match="needs reset"):
        make_policy("ltour", checkpoint=str(path)).act({"points": np.zeros((2, 4)), "frontier_mask": [1, 0]})
    pol = make_policy("ltour", checkpoint=str(path), threshold=0.0)
    env = small_env()
    obs, _ = env.reset(seed=0)
    pol.reset(env)
    st = env.unwrapped.state
    # threshold 0 keeps every group: the policy is the discount-0.5 tour
    assert pol.act(obs) == choose_tour_row(st, LTOUR_TOUR)
    # a filter that closes every group: the tour's fallback keeps them all
    monkeypatch.setattr(pol, "open_groups", lambda obs, state: np.zeros(state.n_frontier_groups, bool))
    assert pol.act(obs) == choose_tour_row(st, LTOUR_TOUR)


def test_missing_and_wrong_checkpoints_are_clear_errors(tmp_path) -> None:
    with pytest.raises(CheckpointError):
        make_policy("ltour", checkpoint=str(tmp_path / "none.safetensors"))


def test_penalty_and_near_variants(small_env, filter_ckpt, monkeypatch) -> None:
    _, path = filter_ckpt
    env = small_env()
    obs, _ = env.reset(seed=0)
    st = env.unwrapped.state
    for _ in range(40):  # walk until there are a few tour stops
        stops = tour_stops(st, TourConfig(discount=0.5))
        if len(stops) >= 2:
            break
        obs, *_ = env.step(0)
        st = env.unwrapped.state
    assert len(stops) >= 2
    open_mask = np.ones(st.n_frontier_groups, bool)
    g0 = st.frontier_group_of_point[stops[0]]
    open_mask[g0] = False
    # penalty 0: the tour's own choice whatever the filter says; a huge penalty: never a closed group
    tour_choice = choose_tour_row(st, LTOUR_TOUR)
    for penalty, check in ((0.0, lambda a: a == tour_choice), (1e6, lambda a: a != stops[0])):
        pol = make_policy("ltour", checkpoint=str(path), penalty_m=penalty)
        pol.reset(env)
        monkeypatch.setattr(pol, "open_groups", lambda obs, state: open_mask)
        assert check(pol.act(obs))
    # near_m below the nearest stop's distance: nothing can be closed, the filter is ignored
    pol = make_policy("ltour", checkpoint=str(path), threshold=1.0, near_m=-1.0)
    pol.reset(env)
    assert pol.open_groups(obs, st)[g0]
    # the drop rule: the nearest stop's group closed, the tour goes to another stop
    pol = make_policy("ltour", checkpoint=str(path))
    pol.reset(env)
    monkeypatch.setattr(pol, "open_groups", lambda obs, state: open_mask)
    assert pol.act(obs) != stops[0]


def test_episodes_round_trip_and_train_cli(small_env, filter_ckpt, tmp_path, capsys) -> None:
    from experiments import ltour

    net, _ = filter_ckpt
    data = tmp_path / "data"
    data.mkdir()
    ep = collect_episode([], None, net, 256, seed=2, max_decisions=4, env=small_env())
    ltour.save_episode(ep, data / "ep1.npz")
    back, episode = ltour.load_episodes(data)
    assert len(back.points) == len(ep.points) and set(episode.tolist()) == {0}
    got, want = (
        back.labels + back.groups + back.points + back.areas,
        ep.labels + ep.groups + ep.points + ep.areas,
    )
    for a, b in zip(got, want, strict=True):
        assert np.array_equal(a, b)
    assert len(ltour.load_episodes(data, stride=2)[0].points) == (len(ep.points) + 1) // 2
    assert ltour.main(["train", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "r")]) == 2
    assert "holds no ep*.npz" in capsys.readouterr().err
    (data / "ep2.npz").write_text("not an npz")
    assert ltour.main(["train", "--data", str(data), "--out", str(tmp_path / "r")]) == 2
    assert "not an ltour episode file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        ltour.main(["train", "--data", str(data), "--out", str(tmp_path / "r"), "--epochs", "0"])


def test_no_shipped_filter_says_what_to_pass(tmp_path, monkeypatch) -> None:
    import experiments.ltour as module

    monkeypatch.setattr(module, "SHIPPED_FILTER", tmp_path / "absent.safetensors")
    with pytest.raises(
        CheckpointError, match=r"no ltour filter weights .* checkpoint=RUN/ltour\.safetensors"
    ):
        make_policy("ltour")


def test_collect_cli_runs_with_the_shipped_tour_channel_net(tmp_path, capsys) -> None:
    """``collect`` labels states with the shipped dgcnn net, which reads the tour channel off the env
    (before session 17 it failed: the collector gave the net no ``tour_cost``)."""
    from experiments import ltour
    from frontier4d.nets.weights import load_policy_weights
    from frontier4d.policies.dgcnn import SHIPPED_WEIGHTS

    shipped = load_policy_weights(SHIPPED_WEIGHTS)
    assert shipped.config.tour_feature  # what this test is about
    maps = tmp_path / "maps.txt"
    maps.write_text("generated:0\n")
    out = tmp_path / "data"
    args = ["collect", "--maps-file", str(maps), "--out", str(out), "--episodes", "1", "--workers", "1"]
    assert ltour.main([*args, "--max-decisions", "2"]) == 0
    assert "episode 7000000: 2 states" in capsys.readouterr().out
    data, _ = ltour.load_episodes(out)
    assert len(data.points) == 2
    assert all(p.shape[1] == shipped.config.in_channels for p in data.points)
    # the filter trained from the shipped net scores those states without a shape error
    p, y = ltour.group_scores(shipped, data, np.arange(2))
    assert p.shape == y.shape and len(p) >= 1
    # and the resumed collect skips the episode already written
    assert ltour.main([*args, "--max-decisions", "2"]) == 0
    assert "episode" not in capsys.readouterr().out


def test_filter_cloud_carries_the_tour_channel_of_the_env(dtour_env) -> None:
    """filter_cloud gives a tour-channel net the channel tour's costs of this very state (the column
    the dgcnn policy feeds it), and the ltour policy runs such a filter."""
    from experiments.ltour import filter_cloud

    from frontier4d.nets.cloud import tour_channel
    from frontier4d.planning.tours import tour_cost_rows
    from frontier4d.policies.dgcnn import channel_tour_config

    torch.manual_seed(0)
    cfg = NetConfig(k=4, edge_widths=(8,), global_width=8, head_widths=(8,), tour_channel=TourChannel())
    net = FrontierQNet(cfg)
    env, obs = dtour_env("generated:0", 0, 20)
    st = env.unwrapped.state
    cloud = filter_cloud(net, obs, env)
    assert cloud.points.shape[1] == cfg.in_channels
    from frontier4d.planning.deadends import DEFAULT_RULES, dead_end_groups

    closed = dead_end_groups(env.unwrapped.sim.belief, st, DEFAULT_RULES)
    want = tour_channel(tour_cost_rows(st, channel_tour_config(cfg), closed))
    rows = cloud.rows[: cloud.n_frontier]
    assert np.array_equal(cloud.points[: cloud.n_frontier, -1], want[rows])
    assert len(np.unique(want)) > 1  # the channel tells the rows apart here
