"""The group-size channel: the observation's ``group_size``, the fifth point column, the widened net."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from frontier4d.env import ExploreEnv
from frontier4d.errors import ConfigError
from frontier4d.learning.imitate import with_group_channel
from frontier4d.nets import FrontierQNet, NetConfig, collate, compact_from_obs
from frontier4d.nets.cloud import group_channel
from frontier4d.nets.weights import load_policy_weights, save_policy_weights

SMALL = NetConfig(k=8, edge_widths=(8, 8), global_width=16, head_widths=(8,), voxel_size_m=0.25)


@pytest.fixture(scope="module")
def env_obs():
    env = ExploreEnv(maps=["generated:5"])
    obs, _ = env.reset(seed=4)
    return env, obs


def test_observation_group_size_counts_each_frontier_group(env_obs) -> None:
    env, obs = env_obs
    st = env.unwrapped.state
    assert env.observation_space.contains(obs)
    nf = st.n_frontier
    gs = obs["group_size"]
    assert nf > 0 and st.n_frontier_groups >= 1
    for g in np.unique(st.frontier_group_of_point[:nf]):
        rows = np.flatnonzero(st.frontier_group_of_point[:nf] == g)
        # the full (not down-sampled) frontier cells of that group
        assert np.all(gs[rows] == np.sum(st.frontier_groups == g))
    assert np.all(gs[nf:] == 0)
    assert gs[:nf].sum() >= nf  # every frontier row counts at least its own cell


def test_fifth_column_follows_rows_through_voxel_down_sampling(env_obs) -> None:
    _, obs = env_obs
    c = compact_from_obs(obs, voxel_size_m=0.5, k=4, group_feature=True)
    assert c.points.shape[1] == 5
    np.testing.assert_array_equal(c.points[:, :4], np.asarray(obs["points"])[c.rows])
    want = group_channel(np.asarray(obs["group_size"])[c.rows])
    want[c.n_frontier :] = 0.0
    np.testing.assert_array_equal(c.points[:, 4], want)
    assert group_channel(np.array([0.0, 1.0, 15.0]))[2] == pytest.approx(1.0)
    missing = {k: v for k, v in obs.items() if k != "group_size"}
    with pytest.raises(ConfigError, match="group_size"):
        compact_from_obs(missing, group_feature=True)


def test_widened_net_acts_exactly_as_the_original_and_round_trips(env_obs, tmp_path) -> None:
    _, obs = env_obs
    torch.manual_seed(0)
    net = FrontierQNet(SMALL).eval()
    wide = with_group_channel(net)
    assert wide.config.group_feature and wide.config.in_channels == 5
    with torch.no_grad():
        q4 = net.forward_packed(net.pack([net.cloud_from_obs(obs)]))
        q5 = wide.forward_packed(wide.pack([wide.cloud_from_obs(obs)]))
    # equal up to float rounding: a zero weight column adds nothing, but the matrix kernels may sum the
    # wider product in another order (a few ulp on some CPUs); the choice is the same
    assert torch.allclose(q4, q5, rtol=0.0, atol=1e-6) and int(q4.argmax()) == int(q5.argmax())
    # once the channel's weights are not zero, the group sizes change the scores
    with torch.no_grad():
        wide.edge_convs[0].lin.weight[:, 4] = 1.0
        q6 = wide.forward_packed(wide.pack([wide.cloud_from_obs(obs)]))
    assert not torch.equal(q5, q6)
    path = tmp_path / "wide.safetensors"
    save_policy_weights(wide, path)
    back = load_policy_weights(path)
    assert back.config.group_feature
    with torch.no_grad():
        assert torch.equal(back.forward_packed(back.pack([back.cloud_from_obs(obs)])), q6)


def test_channel_mismatch_is_a_clear_error(env_obs) -> None:
    _, obs = env_obs
    wide = with_group_channel(FrontierQNet(SMALL))
    four = compact_from_obs(obs, SMALL.voxel_size_m, k=SMALL.k)
    with pytest.raises(ConfigError, match="4 columns, this net reads 5"):
        wide.forward_packed(wide.pack([four]))


def test_padding_changes_no_output_with_the_fifth_channel(env_obs) -> None:
    _, obs = env_obs
    torch.manual_seed(1)
    net = FrontierQNet(NetConfig(**{**SMALL.to_dict(), "group_feature": True}))
    with torch.no_grad():
        net.edge_convs[0].lin.weight.normal_()
    c = net.cloud_from_obs(obs)
    small = (c.points[:5].copy(), min(3, c.n_frontier))
    with torch.no_grad():
        alone = net.forward(*collate([(c.points, c.n_frontier)]))
        padded = net.forward(*collate([small, (c.points, c.n_frontier)]))
    n = c.n_points
    torch.testing.assert_close(padded[1, :n], alone[0, :n], rtol=1e-5, atol=1e-5)
    assert torch.all(torch.isinf(padded[0, small[1] :]))
