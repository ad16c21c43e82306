"""torchrl on Explore-v0 out of the box: its ``GymEnv`` wrapper passes ``check_env_specs``; a collector
drives a masked categorical actor (torchrl's ``MaskedCategorical`` reading ``frontier_mask``) for a few
hundred frames with a PPO update per batch, and torchrl's random policy runs on the unmasked
``invalid_action="nearest"`` option. One torch thread, small generated maps (skipped without the ``rl``
extra)."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.rl

torchrl = pytest.importorskip("torchrl", reason="needs the rl extra: pip install 'frontier4d[rl]'")
torch = pytest.importorskip("torch")

from tensordict.nn import TensorDictModule  # noqa: E402
from torch import nn  # noqa: E402
from torchrl.collectors import Collector  # noqa: E402
from torchrl.envs import GymEnv  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402
from torchrl.modules import MaskedCategorical, ProbabilisticActor, ValueOperator  # noqa: E402
from torchrl.objectives import ClipPPOLoss  # noqa: E402
from torchrl.objectives.value import GAE  # noqa: E402

from frontier4d.env import small_observation_config  # noqa: E402

SMALL_MAPS = [f"generated:{i}:small" for i in range(4)]


def _env(**kw) -> GymEnv:
    env = GymEnv("frontier4d/Explore-v0", maps=SMALL_MAPS, config=small_observation_config(), **kw)
    env.set_seed(0)
    return env


class PointScores(nn.Module):
    """A logit per point row from its (x, y, b, d), and the frontier mask as the action mask."""

    def __init__(self) -> None:
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(4, 16), nn.Tanh(), nn.Linear(16, 1))

    def forward(self, points: torch.Tensor, frontier_mask: torch.Tensor):
        return self.mlp(points).squeeze(-1), frontier_mask.bool()


class PooledValue(nn.Module):
    """A state value from the mean of the valid rows' (x, y, b, d)."""

    def __init__(self) -> None:
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(4, 16), nn.Tanh(), nn.Linear(16, 1))

    def forward(self, points: torch.Tensor, valid_mask: torch.Tensor) -> torch.Tensor:
        w = valid_mask.unsqueeze(-1).to(points.dtype)
        return self.mlp((points * w).sum(-2) / w.sum(-2).clamp(min=1.0))


@pytest.mark.parametrize("invalid_action", ["nearest", "penalty"])
def test_gym_env_specs(invalid_action: str) -> None:
    # check_env_specs steps with random actions over all 1,024 rows: an unmasked option
    check_env_specs(_env(invalid_action=invalid_action), seed=0)


@pytest.mark.filterwarnings("ignore:The env passed to Collector is missing transforms:FutureWarning")
def test_collector_with_a_masked_actor_and_ppo_updates() -> None:
    torch.manual_seed(0)
    env = _env(categorical_action_encoding=True)
    actor = ProbabilisticActor(
        TensorDictModule(PointScores(), in_keys=["points", "frontier_mask"], out_keys=["logits", "mask"]),
        in_keys=["logits", "mask"],
        distribution_class=MaskedCategorical,
        spec=env.action_spec,
        return_log_prob=True,
    )
    critic = ValueOperator(PooledValue(), in_keys=["points", "valid_mask"])
    loss = ClipPPOLoss(actor, critic)
    advantage = GAE(gamma=0.99, lmbda=0.95, value_network=critic)
    optim = torch.optim.Adam(loss.parameters(), lr=1e-3)
    before = torch.nn.utils.parameters_to_vector(actor.parameters()).detach().clone()
    collector = Collector(env, actor, frames_per_batch=100, total_frames=300)
    frames = 0
    for batch in collector:
        n_frontier = batch["frontier_mask"].sum(-1)
        assert bool((batch["action"] < n_frontier).all())  # every sampled action is a frontier row
        assert torch.isfinite(batch["next", "reward"]).all()
        frames += batch.numel()
        with torch.no_grad():
            advantage(batch)
        out = loss(batch)
        optim.zero_grad()
        (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]).backward()
        optim.step()
        collector.update_policy_weights_()
    collector.shutdown()
    assert frames == 300
    after = torch.nn.utils.parameters_to_vector(actor.parameters()).detach()
    assert not torch.equal(before, after)


def test_random_collector_on_the_unmasked_option() -> None:
    torch.manual_seed(0)
    env = _env(invalid_action="nearest")
    collector = Collector(env, None, frames_per_batch=100, total_frames=200)  # torchrl's RandomPolicy
    rewards = []
    for batch in collector:
        assert batch["action"].shape[-1] == 1024  # one-hot over the padded rows, most of them invalid
        rewards.append(batch["next", "reward"].numpy())
    collector.shutdown()
    assert np.isfinite(np.concatenate(rewards)).all() and sum(r.size for r in rewards) == 200
