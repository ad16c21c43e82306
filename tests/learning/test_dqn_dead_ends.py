"""Double DQN with the dead-end mask (``NetConfig.action_mask``): the learner acts and bootstraps only over
the frontier rows the fair dead-end rules keep, and the replay keeps each state's mask."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from frontier4d.errors import ConfigError
from frontier4d.learning.dqn import DQNConfig, DQNLearner
from frontier4d.learning.replay import StateReplay
from frontier4d.nets import NetConfig
from frontier4d.policies.dgcnn import decision_inputs

SMALL = NetConfig(
    k=8, edge_widths=(8, 8), global_width=16, head_widths=(8,), voxel_size_m=0.25, action_mask="dead_ends"
)


@pytest.fixture(scope="module")
def masked_env(dtour_env):
    """An env 35 dtour decisions in, where the rules close some frontier groups."""
    return dtour_env("generated:5", 4, 35)


def _learner(**kw) -> DQNLearner:
    torch.manual_seed(0)
    return DQNLearner(SMALL, DQNConfig(buffer_size=64, batch_size=4, **kw), seed=0)


def test_encode_attaches_the_kept_rows_and_acting_respects_them(masked_env) -> None:
    env, obs = masked_env
    learner = _learner()
    with pytest.raises(ConfigError, match="dead-end mask"):
        learner.encode(obs)
    cloud = learner.encode(obs, env)
    rows_allowed, _ = decision_inputs(env, SMALL)
    assert not rows_allowed.all()
    np.testing.assert_array_equal(cloud.allowed, rows_allowed[cloud.rows[: cloud.n_frontier]])
    assert cloud.allowed.any() and not cloud.allowed.all()
    # greedy: the best kept row, even where a dropped row scores higher
    q = learner.q_values(cloud)
    assert learner.act(cloud, epsilon=0.0) == int(np.argmax(np.where(cloud.allowed, q, -np.inf)))
    # exploring: only kept rows
    picks = {learner.act(cloud, epsilon=1.0) for _ in range(200)}
    assert picks <= set(np.flatnonzero(cloud.allowed).tolist()) and len(picks) > 1
    # a net without the mask reads every row, as before
    plain = DQNLearner(dataclasses.replace(SMALL, action_mask=None), DQNConfig(), seed=0)
    assert plain.encode(obs, env).allowed is None


def test_replay_keeps_the_masks_through_save_and_load(masked_env, tmp_path) -> None:
    env, obs = masked_env
    learner = _learner()
    masked = learner.encode(obs, env)
    unmasked = dataclasses.replace(masked, allowed=None)
    buf = StateReplay(8)
    buf.add(unmasked, 0, 1.0, masked, False, 0.99)
    buf.add(masked, 1, 0.5, unmasked, True, 0.99)
    path = tmp_path / "replay.npz"
    buf.save(path)
    back = StateReplay.load(path)
    for b in (buf, back):
        s = b.take(np.array([0, 1]))
        np.testing.assert_array_equal(s.next_allowed[0], masked.allowed)
        assert s.next_allowed[1] is None
    with pytest.raises(ConfigError, match="allowed has shape"):
        StateReplay(4).add(
            dataclasses.replace(masked, allowed=masked.allowed[:-1]), 0, 0.0, masked, False, 1.0
        )


def test_bootstrap_picks_the_best_kept_row_of_the_next_state(masked_env) -> None:
    env, obs = masked_env
    learner = _learner(gamma=0.9)
    cloud = learner.encode(obs, env)
    online = learner.q_values(cloud)
    # the next state: the same cloud with the online net's favourite row dropped
    best = int(np.argmax(online))
    keep = np.ones(cloud.n_frontier, dtype=bool)
    keep[best] = False
    nxt = dataclasses.replace(cloud, allowed=keep)
    learner.buffer.add(cloud, 0, 1.0, nxt, False, 0.9)
    batch = learner.buffer.take(np.array([0]))
    with torch.no_grad():
        learner.target.load_state_dict(learner.q.state_dict())
        for p in learner.target.parameters():
            p.add_(0.1)  # a target net that differs from the online one
        target = learner.target.forward_packed(
            learner.target.pack([(cloud.points, cloud.n_frontier, cloud.graph)])
        )
        loss, q_sa = learner._td_loss_packed(batch)
    a_star = int(np.argmax(np.where(keep, online, -np.inf)))
    assert a_star != best
    g = 1.0 + 0.9 * float(target[a_star])
    expected = torch.nn.functional.smooth_l1_loss(q_sa, torch.tensor([g], dtype=q_sa.dtype))
    assert float(loss) == pytest.approx(float(expected), rel=1e-5)
    # without the mask the bootstrap would read the dropped row
    g_plain = 1.0 + 0.9 * float(target[best])
    assert abs(g - g_plain) > 1e-6


def test_train_cli_dead_ends_flag(tmp_path, capsys) -> None:
    from frontier4d.cli import main
    from frontier4d.nets.weights import load_policy_weights

    out = tmp_path / "run"
    steps = ["--total-steps", "4", "--set", "learning_starts=2", "--set", "batch_size=2"]
    assert main(["train", "--maps", "generated:5", "--dead-ends", "--out", str(out), *steps]) == 0
    assert load_policy_weights(out / "dgcnn.safetensors").config.masks_dead_ends
    capsys.readouterr()
    assert main(["train", "--out", str(out), "--resume", "--dead-ends"]) != 0
    assert "a resumed run keeps its own" in capsys.readouterr().err
    assert main(["train", "--algo", "weight", "--dead-ends", "--out", str(tmp_path / "w"), *steps]) != 0
    assert "--dead-ends is for --algo dgcnn" in capsys.readouterr().err
