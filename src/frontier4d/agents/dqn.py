"""Double DQN for the frontier Q-network (paper Sec. IV-D, Eq. 7-8, Table 1), one readable file.

Implementation details (paper -> code):

1. TD target, Eq. 8 (double DQN): ``G = r + gamma^n * Q(X', argmax_f Q(X', f; theta); theta')``: the online
   net picks the next frontier, the target net values it. The bootstrap is cut only when the episode
   *terminated* (95 % explored / no reachable frontier), never on truncation (the decision limit).
2. Eq. 7 update: Adam (lr 1e-3) on the Huber loss of ``G - Q(X, f; theta)`` (``loss="mse"`` for the
   plain squared error), gradients clipped to ``max_grad_norm``.
3. Target network ``theta' = theta`` every ``target_update_steps`` = 4,000 environment steps (Table 1).
4. Epsilon annealed linearly from ``epsilon_start`` to ``epsilon_end`` over 15,000 steps (Table 1);
   learning starts at 3,000 steps (Table 1); replay buffer 50,000 (Table 1).
5. Updates: ``paper_updates=True`` does what the paper did ("updated 32 times with a batch size equal to
   1" per step). The default samples the same 32 transitions per step as *one* minibatch. Both run the
   same code: clouds are *packed* (concatenated, no padding), each state's spatial kNN graph was computed
   once when it was observed and is stored in the replay buffer (:class:`StateReplay`, every state stored
   once), and the neighbour max / global max-pool are fused numba kernels with a sparse backward pass
   (:mod:`frontier4d.nets.kernels`). ``frontier4d bench net``, one CPU thread, ~540-point states: a batch-32
   update ~130-160 ms (~200-240 transitions/s), a batch-1 update ~7.5-8 ms (~125-135 transitions/s):
   batching gains only ~1.6-1.8x on a CPU because the cost is per point, not per call (the previous
   padded implementation: 22 vs 31 transitions/s).
6. Sample efficiency (options): ``n_step`` returns (default 1 = the paper; n > 1 propagates the sparse
   frontier reward faster but is biased off-policy), and a teacher warm start: while the buffer fills
   (the first ``learning_starts`` steps, whose actions the paper takes uniformly at random) each action
   comes from the greedy nearest-frontier teacher (least ``d`` among the frontier rows, computable from
   the observation) with probability ``prefill_teacher_prob``. On by default (0.5): the 3,000 warm-up
   decisions are the most expensive data in the run, and a half-teacher, half-random buffer shows the
   learner long, productive exploration trajectories as well as the bad actions it must learn to avoid.
   Set it to 0 for the paper's pure random warm-up.
7. Imitation warm start (DQfD, Hester et al. 2018, https://arxiv.org/abs/1704.03732), off by default:
   ``pretrain_demos`` greedy-teacher transitions are collected first (own episode seeds, same n-step
   returns and reward) into a demonstration buffer kept for the whole run; ``pretrain_updates`` updates
   on demonstrations only minimise TD + ``margin_weight * J_E`` with the large-margin loss
   ``J_E = max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E)``, ``l = margin`` (0.8) for ``a != a_E``
   (:func:`margin_loss`). Online batches are then drawn uniformly from replay and demonstrations together
   and J_E keeps acting on the demonstration rows. Measured on 4 HouseExpo train maps (default net,
   lr 1e-3, batch 32): J_E stays ~0.8 for the first ~400 updates, then falls (0.32 after 400 on 220
   demos; 81 % argmax agreement with the teacher on held-out demo states, chance 3 %): use >= 2,000
   pretraining updates. Records go to ``pretrain.jsonl``; a checkpoint is written right after.
8. Reward (:func:`shaped_reward`): the environment's Eq. 4-5 reward is 0.1 per m^2 of new area + 1 per
   drop in the number of frontier groups - 0.02 per primitive command (0.3 m forward, 15 degree turns),
   i.e. about -0.067 per metre driven. The area total of an episode is fixed by the map, so its return is
   roughly const + frontier drops - 0.067 * path_m - 0.02 * turns: a path-length proxy, but discounted
   per decision (gamma^100 = 0.37), so it favours early area over the path to 95 %. The learner-side
   options ``env_reward_weight`` / ``path_reward_per_m`` / ``explored_reward`` replace it, e.g. by
   ``-0.1 * metres + 10 * explored-ratio gain``, whose undiscounted return is a constant minus 0.1 x the
   evaluation metric (path length to 95 %). The environment's own reward is still what is logged.

Other networks / action sets (the ``weight`` and ``cnn`` baselines) reuse this loop and its checkpoints
by subclassing :class:`DQNLearner` and passing ``learner_cls`` to :func:`train`: the learner owns how
an observation becomes a stored state (``encode``), how many actions a state has (``n_actions``), how an
action index becomes an environment action (``env_action``), its network, replay buffer and weight files.

Checkpoints are taken at episode boundaries (so a resumed run continues exactly, every episode being
reset with the seed ``seed * 1_000_003 + episode``) and written atomically: a new folder
``checkpoints/step_XXXXXXXX`` is written under a temporary name and renamed, then ``latest.json`` is
replaced. It holds weights (safetensors), the Adam state (torch.save of tensors, read back with
``weights_only=True``), the replay buffer (npz, no pickle), the python / numpy / torch RNG states and
the counters.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import random
import shutil
import subprocess
import time
import warnings
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from frontier4d import interrupt
from frontier4d.agents.replay import ReplayBuffer, Sample, StateReplay, StateSample
from frontier4d.config import check_fields
from frontier4d.errors import CheckpointError, ConfigError, Frontier4DWarning
from frontier4d.nets import (
    NET_CONFIGS,
    CompactCloud,
    FrontierQNet,
    NetConfig,
    collate,
    obs_action,
    segment_argmax,
)
from frontier4d.nets.kernels import segment_max

WEIGHTS_FORMAT = "frontier4d-dgcnn-v1"
WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
"""Where shipped weights live (``frontier4d/weights/<algo>.safetensors`` + ``.json``)."""


@dataclass(frozen=True)
class DQNConfig:
    """Double-DQN hyper-parameters; defaults are the paper's Table 1 unless stated."""

    total_steps: int = 90_000
    """Environment steps (frontier decisions) to train for (paper: 90,000 update steps)."""
    buffer_size: int = 50_000
    """Replay buffer capacity in transitions (Table 1: 50,000)."""
    gamma: float = 0.99
    """Discount factor (Table 1: 0.99)."""
    learning_rate: float = 1e-3
    """Adam learning rate (Table 1: 0.001)."""
    target_update_steps: int = 4_000
    """Copy the online net into the target net every this many environment steps (Table 1: 4,000)."""
    epsilon_start: float = 1.0
    """Initial exploration rate."""
    epsilon_end: float = 0.05
    """Final exploration rate (not given in the paper; CleanRL's default)."""
    exploration_steps: int = 15_000
    """Environment steps over which epsilon is annealed linearly (Table 1: 15,000)."""
    learning_starts: int = 3_000
    """Environment steps before the first update (Table 1: 3,000)."""
    batch_size: int = 32
    """Transitions per update in batched mode; with paper_updates, the number of batch-1 updates."""
    updates_per_step: int = 1
    """Batched updates per environment step (batched mode only)."""
    paper_updates: bool = False
    """True: 32 (batch_size) updates of batch size 1 per environment step, as the paper did."""
    n_step: int = 1
    """n of the n-step return (1 = the paper's one-step target)."""
    prefill_teacher_prob: float = 0.5
    """Before learning_starts, take the greedy nearest-frontier teacher's action with this probability
    (else a uniform random frontier); 0 = the paper's random warm-up."""
    loss: str = "huber"
    """TD loss: "huber" (smooth L1) or "mse"."""
    max_grad_norm: float = 10.0
    """Gradient-norm clip (<= 0 disables)."""
    replay_dtype: str = "float32"
    """Storage type of replay clouds: "float32" or "float16" (half the memory, ~1 cm error at 64 m)."""
    log_every: int = 100
    """Write a training-metrics line every this many environment steps."""
    checkpoint_every: int = 2_000
    """Checkpoint at the first episode end after this many environment steps since the last one."""
    keep_checkpoints: int = 2
    """How many checkpoint folders to keep."""
    deterministic: bool = True
    """torch.use_deterministic_algorithms(True) and one CPU thread during training (bit-exact runs)."""
    replay_graphs: bool = True
    """Keep each stored state's spatial kNN graph in the replay buffer (no kNN in updates; ~2.5x memory)."""
    pretrain_demos: int = 0
    """DQfD warm start: teacher (greedy nearest-frontier) transitions collected before online learning."""
    pretrain_updates: int = 0
    """DQfD warm start: updates on demonstrations only (TD + margin loss) before online learning."""
    pretrain_target_every: int = 250
    """During pretraining, copy the online net into the target net every this many updates."""
    margin: float = 0.8
    """DQfD margin l(a_E, a) for a != a_E in J_E = max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E)."""
    margin_weight: float = 1.0
    """Weight of J_E (mean over the demonstration transitions of a batch), in pretraining and after."""
    env_reward_weight: float = 1.0
    """Reward shaping: weight of the environment's Eq. 4-5 reward (0 = use only the terms below)."""
    path_reward_per_m: float = 0.0
    """Reward shaping: minus this much per metre the robot travelled during the decision."""
    explored_reward: float = 0.0
    """Reward shaping: this much per unit of explored ratio gained during the decision (10 -> 0.1 per %)."""

    def validate(self) -> DQNConfig:
        for name in (
            "total_steps",
            "buffer_size",
            "target_update_steps",
            "batch_size",
            "updates_per_step",
            "n_step",
            "log_every",
            "checkpoint_every",
            "keep_checkpoints",
        ):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"DQNConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.learning_starts < 0 or self.exploration_steps < 0:
            raise ConfigError("DQNConfig.learning_starts and exploration_steps must be >= 0")
        if not 0 < self.gamma <= 1 or not self.learning_rate > 0:
            raise ConfigError("DQNConfig.gamma must be in (0, 1] and learning_rate > 0")
        for name in ("epsilon_start", "epsilon_end", "prefill_teacher_prob"):
            if not 0 <= getattr(self, name) <= 1:
                raise ConfigError(f"DQNConfig.{name} must be in [0, 1], got {getattr(self, name)}")
        if self.loss not in ("huber", "mse"):
            raise ConfigError(f"DQNConfig.loss must be 'huber' or 'mse', got {self.loss!r}")
        for name in ("pretrain_demos", "pretrain_updates"):
            if int(getattr(self, name)) < 0:
                raise ConfigError(f"DQNConfig.{name} must be >= 0, got {getattr(self, name)}")
        if self.pretrain_target_every < 1:
            raise ConfigError(
                f"DQNConfig.pretrain_target_every must be >= 1, got {self.pretrain_target_every}"
            )
        if self.pretrain_updates > 0 and self.pretrain_demos == 0:
            raise ConfigError("DQNConfig.pretrain_updates > 0 needs pretrain_demos > 0")
        for name in ("margin", "margin_weight", "path_reward_per_m", "explored_reward", "env_reward_weight"):
            if not math.isfinite(getattr(self, name)) or getattr(self, name) < 0:
                raise ConfigError(f"DQNConfig.{name} must be finite and >= 0, got {getattr(self, name)}")
        if self.replay_dtype not in ("float32", "float16"):
            raise ConfigError(f"DQNConfig.replay_dtype must be float32 or float16, got {self.replay_dtype!r}")
        return self

    @classmethod
    def from_dict(cls, data: dict) -> DQNConfig:
        check_fields(cls, data)
        return cls(**data).validate()


def linear_epsilon(step: int, cfg: DQNConfig) -> float:
    """Linear annealing from epsilon_start to epsilon_end over exploration_steps (CleanRL schedule)."""
    if cfg.exploration_steps == 0:
        return cfg.epsilon_end
    frac = min(1.0, step / cfg.exploration_steps)
    return cfg.epsilon_start + frac * (cfg.epsilon_end - cfg.epsilon_start)


def teacher_action(cloud: CompactCloud) -> int:
    """The greedy nearest-frontier teacher: the frontier row of least path distance d."""
    return int(np.argmin(cloud.points[: cloud.n_frontier, 3]))


def resolve_device(device: str) -> torch.device:
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
        raise ConfigError(f"device must be auto, cpu or cuda, got {device!r}")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError("device cuda requested but torch.cuda.is_available() is False")
    return torch.device(device)


class DQNLearner:
    """Online / target :class:`FrontierQNet`, Adam, replay buffer and the double-DQN update.

    The hooks below (``build_net`` .. ``load_weights``) are what a subclass replaces to train another
    network or action set with the same loop and checkpoints; here the actions are the frontier rows.
    """

    algo = "dgcnn"
    """Name recorded in a run's config.json (a resumed run must use the same learner)."""
    weights_file = "dgcnn.safetensors"
    """File name of the final weights in the run folder."""

    def __init__(
        self, net_config: NetConfig, config: DQNConfig, seed: int = 0, device: str | torch.device = "cpu"
    ) -> None:
        self.net_config = net_config.validate()
        self.config = config.validate()
        self.device = torch.device(device)
        torch.manual_seed(seed)
        self.q = self.build_net(self.net_config).to(self.device)
        self.target = copy.deepcopy(self.q).requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.q.parameters(), lr=config.learning_rate)
        self.buffer = self.build_buffer()
        self.demos: StateReplay | None = None
        """DQfD demonstration transitions (kept for the whole run), or None."""
        self.rng = np.random.default_rng(seed)
        self.updates = 0
        self.last_margin_loss: float | None = None

    # ---- hooks (network, action set, storage) ----
    def build_net(self, net_config: Any) -> torch.nn.Module:
        return FrontierQNet(net_config)

    def build_buffer(self) -> Any:
        if isinstance(self.q, FrontierQNet):
            return StateReplay(
                self.config.buffer_size,
                self.config.replay_dtype,
                store_graphs=self.config.replay_graphs,
                share_window=4 * self.config.n_step + 4,
            )
        return ReplayBuffer(self.config.buffer_size, self.config.replay_dtype)

    def build_demo_buffer(self, capacity: int) -> StateReplay:
        return StateReplay(
            capacity,
            self.config.replay_dtype,
            store_graphs=self.config.replay_graphs,
            demo=True,
            share_window=4 * self.config.n_step + 4,
        )

    @classmethod
    def net_config_from_dict(cls, data: dict) -> Any:
        return NetConfig.from_dict(data)

    def encode(self, obs: Any, env: Any = None) -> CompactCloud:
        """Observation -> the state stored in the replay buffer and fed to the network (with its spatial
        kNN graph for the shared-graph net: computed once here, reused by acting and every update).
        A net with ``NetConfig.tour_feature`` also reads its tour channel off ``env``, the environment
        that gave ``obs``, and a net with ``NetConfig.dead_ends`` the frontier rows the dead-end rules
        keep (:func:`frontier4d.agents.dgcnn.decision_inputs`): ``CompactCloud.allowed``, which acting
        and the bootstrap of the next state respect (None when the rules keep none of the compact rows:
        then every row, as the ``dgcnn`` policy does)."""
        cfg = self.net_config
        if not (getattr(cfg, "tour_feature", False) or getattr(cfg, "dead_ends", False)):
            return self.q.cloud_from_obs(obs)
        if env is None:
            raise ConfigError(
                "a net with the tour channel (NetConfig.tour_feature) or the dead-end mask "
                "(NetConfig.dead_ends) needs encode(obs, env)"
            )
        from frontier4d.agents.dgcnn import cloud_and_mask

        cloud, keep = cloud_and_mask(self.q, obs, env, cfg)
        if keep is not None and keep.any() and not keep.all():
            cloud = dataclasses.replace(cloud, allowed=keep)
        return cloud

    def n_actions(self, state: CompactCloud) -> int:
        """Number of valid actions in ``state`` (0 ends the episode)."""
        return int(state.n_frontier)

    def env_action(self, state: CompactCloud, action: int) -> Any:
        """Action index -> what ``env.step`` takes."""
        return obs_action(state, action)

    def teacher(self, state: CompactCloud) -> int:
        """The warm-up teacher's action (see ``prefill_teacher_prob``)."""
        return teacher_action(state)

    def store(
        self,
        state: CompactCloud,
        action: int,
        ret: float,
        next_state: CompactCloud,
        terminated: bool,
        discount: float,
        demo: bool = False,
    ) -> None:
        buf = self.demos if demo else self.buffer
        if isinstance(buf, StateReplay):
            buf.add(state, action, ret, next_state, terminated, discount)
        else:
            buf.add(
                state.points,
                state.n_frontier,
                action,
                ret,
                next_state.points,
                next_state.n_frontier,
                terminated,
                discount,
            )

    def save_weights(self, path: str | Path) -> None:
        save_policy_weights(self.q, path)

    def load_weights(self, path: str | Path) -> torch.nn.Module:
        return load_policy_weights(path, self.device)

    # ---- acting ----
    @torch.no_grad()
    def q_values(self, cloud: CompactCloud) -> np.ndarray:
        if isinstance(self.q, FrontierQNet):
            return self.q.forward_packed(self.q.pack([cloud], self.device)).cpu().numpy()
        pts, valid, front = collate([(cloud.points, cloud.n_frontier)], self.device)
        return self.q(pts, valid, front)[0, : cloud.n_frontier].cpu().numpy()

    def act(self, cloud: CompactCloud, epsilon: float, teacher_prob: float = 0.0) -> int:
        """Epsilon-greedy over the frontier rows; an exploratory action is the teacher's with
        probability ``teacher_prob``."""
        allowed = getattr(cloud, "allowed", None)
        if self.rng.random() < epsilon:
            if teacher_prob > 0 and self.rng.random() < teacher_prob:
                return self.teacher(cloud)
            if allowed is not None:
                return int(self.rng.choice(np.flatnonzero(allowed)))
            return int(self.rng.integers(self.n_actions(cloud)))
        q = self.q_values(cloud)
        if allowed is not None:
            from frontier4d.agents.dgcnn import masked_scores

            q = masked_scores(q, allowed)
        return int(np.argmax(q))

    # ---- learning ----
    def td_loss(self, batch: Sample | StateSample) -> tuple[torch.Tensor, torch.Tensor]:
        """(loss, Q(X, f)) of a sampled batch (Eq. 7-8, double DQN; + lambda_E J_E on demonstrations)."""
        if isinstance(batch, StateSample) and isinstance(self.q, FrontierQNet):
            return self._td_loss_packed(batch)
        dev = self.device
        pts, valid, front = collate(batch.obs, dev)
        q_all = self.q(pts, valid, front)
        with torch.no_grad():
            npts, nvalid, nfront = collate(batch.next_obs, dev)
            online, target = self.q(npts, nvalid, nfront), self.target(npts, nvalid, nfront)
            has_next = nfront.any(dim=1) & ~torch.from_numpy(batch.terminated).to(dev)
        return self.double_dqn_loss(q_all, batch, online, target, has_next)

    def double_dqn_loss(
        self,
        q_all: torch.Tensor,
        batch: Any,
        q_next_online: torch.Tensor,
        q_next_target: torch.Tensor,
        has_next: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(loss, Q(X, a)) from action-value rows ``[B, K]`` (Eq. 7-8): Q(X, a) of the taken actions
        (``q_all``, with gradient), the online net's next values pick ``a*``, the target net's value it,
        no bootstrap where ``has_next`` (bool ``[B]``) is False. Invalid actions may hold ``-inf``."""
        dev = q_all.device
        actions = torch.from_numpy(np.asarray(batch.actions)).to(dev).long()
        q_sa = q_all.gather(1, actions.unsqueeze(1)).squeeze(1)
        with torch.no_grad():
            a_star = q_next_online.argmax(dim=1, keepdim=True)  # online selects
            q_next = q_next_target.gather(1, a_star).squeeze(1)  # target evaluates
            q_next = torch.where(has_next, q_next, torch.zeros_like(q_next))
            g = torch.from_numpy(batch.rewards).to(dev) + torch.from_numpy(batch.discounts).to(dev) * q_next
        return self._loss(q_sa, g), q_sa.detach()

    def _loss(self, q_sa: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        if self.config.loss == "huber":
            return torch.nn.functional.smooth_l1_loss(q_sa, g)
        return torch.nn.functional.mse_loss(q_sa, g)

    def _td_loss_packed(self, batch: StateSample) -> tuple[torch.Tensor, torch.Tensor]:
        """The packed double-DQN loss: no padding, stored graphs, one packing of the next states shared
        by the online (selects) and target (evaluates) forward passes."""
        dev, q, cfg = self.device, self.q, self.config
        cur = q.pack(batch.obs, dev)
        qf = q.forward_packed(cur)  # [F] frontier rows
        rows = cur.front_offsets[:-1] + batch.actions
        q_sa = qf.index_select(0, torch.from_numpy(rows).to(dev))
        with torch.no_grad():
            nxt = q.pack(batch.next_obs, dev)
            q_online = q.forward_packed(nxt).cpu().numpy()
            for j, keep in enumerate(batch.next_allowed or ()):
                if keep is not None:  # the next state's dead-end mask: bootstrap over the kept rows
                    seg = q_online[nxt.front_offsets[j] : nxt.front_offsets[j + 1]]
                    seg[~keep] = -np.inf
            a_star = segment_argmax(q_online, nxt.front_offsets)  # online
            has = (a_star >= 0) & ~batch.terminated
            q_next = torch.zeros(len(rows), dtype=qf.dtype, device=dev)
            if has.any():
                sel = torch.from_numpy(np.flatnonzero(has)).to(dev)
                tgt_rows = torch.from_numpy((nxt.front_offsets[:-1] + a_star)[has]).to(dev)
                q_next[sel] = self.target.forward_packed(nxt).index_select(0, tgt_rows)  # target
            g = torch.from_numpy(batch.rewards).to(dev) + torch.from_numpy(batch.discounts).to(dev) * q_next
        loss = self._loss(q_sa, g)
        self.last_margin_loss = None
        if cfg.margin_weight > 0 and batch.demo.any():
            je = margin_loss(
                qf, q_sa, cur.front_offsets, cur.front_seg, batch.actions, batch.demo, cfg.margin, q.use_numba
            )
            self.last_margin_loss = float(je.detach())
            loss = loss + cfg.margin_weight * je
        return loss, q_sa.detach()

    def sample(self, batch_size: int, demos_only: bool = False) -> Sample | StateSample:
        """A minibatch drawn uniformly from the replay buffer and the demonstrations together (DQfD keeps
        its demonstrations for the whole run), or from the demonstrations only (pretraining)."""
        nd = len(self.demos) if self.demos is not None else 0
        if demos_only:
            return self.demos.sample(batch_size, self.rng)
        if nd == 0:
            return self.buffer.sample(batch_size, self.rng)
        idx = self.rng.integers(0, nd + len(self.buffer), size=batch_size)
        parts = [self.demos.take(idx[idx < nd])]
        if (idx >= nd).any():
            parts.append(self.buffer.take(idx[idx >= nd] - nd))
        return StateSample.concat(parts)

    def update_once(self, batch_size: int, demos_only: bool = False) -> tuple[float, float]:
        loss, q_sa = self.td_loss(self.sample(batch_size, demos_only))
        self.optimizer.zero_grad()
        loss.backward()
        if self.config.max_grad_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.q.parameters(), self.config.max_grad_norm)
        self.optimizer.step()
        self.updates += 1
        return float(loss.item()), float(q_sa.mean().item())

    def train_step(self) -> tuple[float, float, int]:
        """The updates of one environment step: (mean loss, mean Q, transitions used)."""
        cfg = self.config
        if cfg.paper_updates:
            res = [self.update_once(1) for _ in range(cfg.batch_size)]
            used = cfg.batch_size
        else:
            res = [self.update_once(cfg.batch_size) for _ in range(cfg.updates_per_step)]
            used = cfg.batch_size * cfg.updates_per_step
        return float(np.mean([r[0] for r in res])), float(np.mean([r[1] for r in res])), used

    def sync_target(self) -> None:
        self.target.load_state_dict(self.q.state_dict())


def margin_loss(
    qf: torch.Tensor,
    q_sa: torch.Tensor,
    front_offsets: np.ndarray,
    front_seg: torch.Tensor,
    actions: np.ndarray,
    demo: np.ndarray,
    margin: float,
    use_numba: bool = True,
) -> torch.Tensor:
    """DQfD's large-margin supervised loss (Hester et al. 2018, Eq. 2), mean over demonstration rows:
    ``J_E = max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E)``, ``l = margin`` for ``a != a_E`` and 0 for ``a_E``.

    It is >= 0 and 0 exactly when the expert's action beats every other one by at least ``margin``; it
    makes the greedy policy of the net copy the teacher while the TD loss fits the values. ``qf`` holds the
    Q-values of all frontier rows (packed, ``front_offsets``), ``actions`` the expert's local index.
    """
    expert = torch.from_numpy(front_offsets[:-1] + actions).to(qf.device)
    bonus = torch.full_like(qf, float(margin))
    bonus[expert] = 0.0
    best = segment_max((qf + bonus).unsqueeze(1), front_offsets, front_seg, use_numba).squeeze(1)
    d = torch.from_numpy(np.flatnonzero(demo)).to(qf.device)
    return (best - q_sa).index_select(0, d).mean()


class NStepAccumulator:
    """Turns one episode's (X, f, r) stream into n-step transitions ``(X_t, f_t, sum gamma^i r, X_t+n)``."""

    def __init__(self, n: int, gamma: float) -> None:
        self.n, self.gamma = n, gamma
        self.queue: deque = deque()

    def push(
        self,
        cloud: CompactCloud,
        action: int,
        reward: float,
        next_cloud: CompactCloud,
        terminated: bool,
        episode_over: bool,
    ) -> list[tuple]:
        self.queue.append((cloud, action, reward))
        out = []
        if len(self.queue) >= self.n:
            out.append(self._emit(next_cloud, terminated))
        if episode_over:
            while self.queue:
                out.append(self._emit(next_cloud, terminated))
        return out

    def _emit(self, next_cloud: CompactCloud, terminated: bool) -> tuple:
        g = 0.0
        for i, (_, _, r) in enumerate(self.queue):
            g += (self.gamma**i) * r
        disc = self.gamma ** len(self.queue)
        cloud, action, _ = self.queue.popleft()
        return cloud, action, g, next_cloud, terminated, (0.0 if terminated else disc)


# ------------------------------------------------------------------ run folder, checkpoints, loop
def git_revision() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=10,
        )
        rev = out.stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        return (rev + ("-dirty" if dirty else "")) if rev else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def save_net_weights(net: torch.nn.Module, path: str | Path, fmt: str) -> None:
    """``path`` (.safetensors, written atomically) + sidecar ``.json`` with ``fmt`` and ``net.config``."""
    path = Path(path)
    state = {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()}
    tmp = path.with_name(path.name + ".tmp")
    save_file(state, str(tmp), metadata={"format": fmt})
    os.replace(tmp, path)
    _atomic_write_text(
        path.with_suffix(".json"), json.dumps({"format": fmt, "net_config": net.config.to_dict()}, indent=2)
    )


def load_net_weights(
    path: str | Path, fmt: str, net_cls: type, config_cls: type, device: str | torch.device = "cpu"
) -> torch.nn.Module:
    """Rebuild ``net_cls(config)`` from :func:`save_net_weights` output; any problem: CheckpointError."""
    path = Path(path)
    side = path.with_suffix(".json")
    if not path.is_file():
        problem = "is a folder, not a .safetensors file" if path.is_dir() else "does not exist"
        raise CheckpointError(f"checkpoint {path} {problem}")
    if not side.is_file():
        raise CheckpointError(f"checkpoint {path} has no sidecar {side.name} naming its net config")
    try:
        meta = json.loads(side.read_text())
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"checkpoint sidecar {side} is unreadable: {exc}") from exc
    if not isinstance(meta, dict):
        raise CheckpointError(
            f"checkpoint sidecar {side} is not a sidecar (a JSON object with format and net_config), "
            f"got a {type(meta).__name__}"
        )
    fmt_found = meta.get("format")
    if fmt_found != fmt:
        raise CheckpointError(f"checkpoint {path}: format {fmt_found!r}, expected {fmt!r}")
    try:
        cfg = config_cls.from_dict(meta.get("net_config"))
    except ConfigError as exc:
        raise CheckpointError(f"checkpoint sidecar {side}: {exc}") from exc
    except (ValueError, TypeError) as exc:  # a field value the config's own checks do not reach
        raise CheckpointError(
            f"checkpoint sidecar {side}: its net_config is not a valid {config_cls.__name__} ({exc})"
        ) from exc
    net = net_cls(cfg)
    try:
        state = load_file(str(path))
    except Exception as exc:  # safetensors raises its own error types
        raise CheckpointError(f"checkpoint {path} is not a readable safetensors file: {exc}") from exc
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = " ".join(str(exc).strip().splitlines()[:3])
        raise CheckpointError(
            f"checkpoint {path} does not match its net config (wrong architecture): {first}"
        ) from exc
    return net.to(torch.device(device)).eval()


def resolve_weights(checkpoint: str | Path | None, shipped: Path, final_name: str, algo: str) -> Path:
    """The ``.safetensors`` file a ``checkpoint`` argument names: None = the shipped weights; a run
    folder (its final ``final_name``, else its latest checkpoint); a checkpoint folder; or a file."""
    if checkpoint is None:
        if not shipped.is_file():
            raise CheckpointError(
                f"no trained weights of the {algo} policy are shipped ({shipped} does not exist); "
                f"train them with `frontier4d train --algo {algo} --out RUN` and pass "
                f"checkpoint=RUN/{final_name} (--checkpoint on the command line)"
            )
        return shipped
    p = Path(checkpoint)
    if p.is_dir():
        for name in (final_name, "model.safetensors"):
            if (p / name).is_file():
                return p / name
        latest = p / "checkpoints" / "latest.json"
        if latest.is_file():
            try:
                name = json.loads(latest.read_text())["checkpoint"]
            except (ValueError, KeyError, TypeError) as exc:
                why = f"no key {exc}" if isinstance(exc, KeyError) else exc
                raise CheckpointError(f"{latest} is unreadable: {why}") from exc
            return p / "checkpoints" / name / "model.safetensors"
        raise CheckpointError(
            f"{p} holds no {algo} weights ({final_name}, model.safetensors or checkpoints/latest.json)"
        )
    if not p.is_file():
        raise CheckpointError(f"checkpoint {p} does not exist")
    return p


def save_policy_weights(net: FrontierQNet, path: str | Path) -> None:
    """Weights as ``path`` (.safetensors) + a sidecar ``.json`` naming the net config (``dgcnn`` reads it)."""
    save_net_weights(net, path, WEIGHTS_FORMAT)


def load_policy_weights(path: str | Path, device: str | torch.device = "cpu") -> FrontierQNet:
    """Rebuild the net from :func:`save_policy_weights` output; every problem is a CheckpointError."""
    return load_net_weights(path, WEIGHTS_FORMAT, FrontierQNet, NetConfig, device)


@dataclass
class TrainState:
    """Counters kept across checkpoints."""

    env_steps: int = 0
    episodes: int = 0
    last_checkpoint_step: int = 0
    metrics_bytes: int = 0
    demo_steps: int = 0
    """Teacher demonstration transitions collected (DQfD warm start; not counted in env_steps)."""
    pretrained: bool = False
    """True once the pretraining updates are done (a resumed run does not repeat them)."""
    log_window: dict = dataclasses.field(default_factory=dict)
    """The losses, mean Qs and margin losses of the updates since the last ``train`` metrics line (a
    checkpoint falls between two lines: the first line after a resume averages the same updates as an
    uninterrupted run's)."""


def _rng_states(learner: DQNLearner) -> dict:
    py = random.getstate()
    return {"python": [py[0], list(py[1]), py[2]], "numpy": learner.rng.bit_generator.state}


def save_checkpoint(run: Path, learner: DQNLearner, state: TrainState, keep: int) -> Path:
    ckdir = run / "checkpoints"
    ckdir.mkdir(parents=True, exist_ok=True)
    final = ckdir / f"step_{state.env_steps:08d}"
    tmp = ckdir / f".tmp_step_{state.env_steps:08d}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    learner.save_weights(tmp / "model.safetensors")
    save_file(
        {k: v.detach().cpu().contiguous() for k, v in learner.target.state_dict().items()},
        str(tmp / "target.safetensors"),
    )
    torch.save(learner.optimizer.state_dict(), tmp / "optimizer.pt")
    rng_t = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        rng_t["cuda"] = torch.cuda.get_rng_state()
    save_file(rng_t, str(tmp / "torch_rng.safetensors"))
    learner.buffer.save(tmp / "replay.npz")
    if learner.demos is not None:
        learner.demos.save(tmp / "demos.npz")
    (tmp / "state.json").write_text(
        json.dumps(
            {"counters": dataclasses.asdict(state), "updates": learner.updates, "rng": _rng_states(learner)}
        )
    )
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    _atomic_write_text(ckdir / "latest.json", json.dumps({"checkpoint": final.name}))
    olds = sorted(p for p in ckdir.iterdir() if p.is_dir() and p.name.startswith("step_"))
    for old in olds[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def _file_problem(path: Path, exc: BaseException) -> str:
    """What is wrong with a checkpoint file ``path`` that failed to load with ``exc``, in a few words."""
    if not path.exists():
        return "it is missing"
    if path.is_file() and path.stat().st_size == 0:
        return "it is empty"
    root = exc
    while root.__cause__ is not None:
        root = root.__cause__
    # a loader's own CheckpointError already says what is wrong (and names the file)
    text = str(exc) if isinstance(exc, CheckpointError) else f"{type(exc).__name__}: {exc}"
    if "pickle" in text.lower() or "weights_only" in text:  # numpy's / torch's hints on loading a pickle
        return f"it is not a file frontier4d wrote: {type(root).__name__}"  # unsafely do not apply
    text = (text.strip().splitlines() or [type(exc).__name__])[0]
    return text if len(text) <= 200 else text[:197] + "..."


def _damaged_checkpoint(ck: Path, name: str, problem: str) -> CheckpointError:
    """The error of a checkpoint folder ``ck`` whose file ``name`` cannot be used, with what to do."""
    latest = ck.parent / "latest.json"
    earlier = sorted(p.name for p in ck.parent.glob("step_*") if p.is_dir() and p.name < ck.name)
    if earlier:
        todo = (
            f'delete that folder and write {{"checkpoint": "{earlier[-1]}"}} into {latest} to resume '
            f"from the checkpoint before it, or delete {ck.parent.parent} and start the run again"
        )
    else:
        todo = f"the run keeps no earlier checkpoint: delete {ck.parent.parent} and start the run again"
    return CheckpointError(f"--resume: checkpoint {ck} is damaged: {name} cannot be used ({problem}); {todo}")


def _checkpoint_part(ck: Path, name: str, read: Callable[[Path], Any]) -> Any:
    """``read(ck / name)``; any failure (a missing, empty, truncated or foreign file: the file readers
    raise many error types) is one CheckpointError naming the file and what to do."""
    try:
        return read(ck / name)
    except Exception as exc:  # safetensors, torch and numpy raise their own error types
        raise _damaged_checkpoint(ck, name, _file_problem(ck / name, exc)) from exc


_COUNTER_TYPES = {f.name: f.type for f in dataclasses.fields(TrainState)}


def _checkpoint_meta(path: Path) -> tuple[TrainState, int, tuple, dict]:
    """(counters, updates, python RNG state, numpy RNG state) of a checkpoint's ``state.json``; a
    malformed one raises ValueError / KeyError / TypeError."""
    meta = json.loads(path.read_text())
    if not isinstance(meta, dict):
        raise TypeError(f"expected a JSON object, got {type(meta).__name__}")
    counters = meta["counters"]
    if not isinstance(counters, dict):
        raise TypeError("'counters' is not a JSON object")
    for k, v in counters.items():
        want = _COUNTER_TYPES.get(k)
        if want is None:
            raise KeyError(f"unknown counter {k!r}")
        ok = {
            "int": isinstance(v, int) and not isinstance(v, bool) and v >= 0,
            "bool": isinstance(v, bool),
            "dict": isinstance(v, dict),
        }.get(str(want), True)
        if not ok:
            raise TypeError(f"counter {k!r} is {v!r}, expected a {want}")
    updates = meta["updates"]
    if not isinstance(updates, int) or isinstance(updates, bool) or updates < 0:
        raise TypeError(f"'updates' is {updates!r}, expected a count")
    rng = meta["rng"]
    if not isinstance(rng, dict) or not isinstance(rng["numpy"], dict):
        raise TypeError("'rng' holds no numpy generator state")
    py = rng["python"]
    py_state = (py[0], tuple(py[1]), py[2])
    return TrainState(**counters), updates, py_state, rng["numpy"]


def load_checkpoint(run: Path, learner: DQNLearner) -> TrainState:
    latest = run / "checkpoints" / "latest.json"
    if not latest.is_file():
        raise CheckpointError(
            f"--resume: {run}/checkpoints/latest.json is not a file: the run's checkpoints are damaged; "
            "delete the folder and start it again"
        )
    try:
        name = json.loads(latest.read_text())["checkpoint"]
        if not isinstance(name, str) or not name.strip():
            raise TypeError(f"'checkpoint' is {name!r}, expected a step folder name")
        ck = run / "checkpoints" / name
    except (OSError, ValueError, KeyError, TypeError) as exc:
        why = f"no key {exc} in {latest.name}" if isinstance(exc, KeyError) else exc
        raise CheckpointError(f"--resume: cannot read the latest checkpoint of {run}: {why}") from exc
    if not ck.is_dir():
        raise CheckpointError(
            f"--resume: {latest} names the checkpoint {name!r}, which is not a folder in {ck.parent}: "
            "write the name of one that is into it, or delete the run folder and start it again"
        )
    counters, updates, py_state, np_state = _checkpoint_part(ck, "state.json", _checkpoint_meta)
    net = _checkpoint_part(ck, "model.safetensors", learner.load_weights)
    if net.config != learner.net_config:
        raise CheckpointError(f"checkpoint {ck} has a different net config than the run's config.json")
    learner.q.load_state_dict(net.state_dict())
    _checkpoint_part(ck, "target.safetensors", lambda p: learner.target.load_state_dict(load_file(str(p))))

    def set_optimizer(path: Path) -> None:
        learner.optimizer.load_state_dict(torch.load(path, weights_only=True, map_location=learner.device))

    _checkpoint_part(ck, "optimizer.pt", set_optimizer)

    def set_torch_rng(path: Path) -> None:
        rng_t = load_file(str(path))
        torch.set_rng_state(rng_t["torch"])
        if "cuda" in rng_t and torch.cuda.is_available():
            torch.cuda.set_rng_state(rng_t["cuda"])

    _checkpoint_part(ck, "torch_rng.safetensors", set_torch_rng)
    learner.buffer = _checkpoint_part(ck, "replay.npz", type(learner.buffer).load)
    if (ck / "demos.npz").exists():
        learner.demos = _checkpoint_part(ck, "demos.npz", StateReplay.load)

    def set_rngs(_path: Path) -> None:
        random.setstate(py_state)
        learner.rng.bit_generator.state = np_state

    _checkpoint_part(ck, "state.json", set_rngs)
    learner.updates = updates
    return counters


def episode_seed(seed: int, episode: int) -> int:
    return (seed * 1_000_003 + episode) % (2**63)


def shaped_reward(reward: float, prev_info: dict, info: dict, cfg: DQNConfig) -> float:
    """The reward the learner stores (the environment's reward is logged unchanged).

    ``env_reward_weight * r_env - path_reward_per_m * (metres travelled during the decision)
    + explored_reward * (explored-ratio gain during the decision)``, the differences taken between the
    ``info`` dicts before and after the step. With the defaults (1, 0, 0) it is the paper's Eq. 4-5
    reward. Why a path term: the evaluation metric is the path length until 95 % is explored, and the
    episode terminates there, so with ``env_reward_weight=0`` the undiscounted return is
    ``explored_reward * (0.95 - start ratio) - path_reward_per_m * (path to 95 %)``: a constant minus
    the metric. The explored term is ``Phi(s') - Phi(s)`` with ``Phi = explored_reward * ratio``, a
    potential-based shaping (exact for gamma = 1) that gives dense credit without moving the optimum.
    """
    if cfg.env_reward_weight == 1.0 and cfg.path_reward_per_m == 0.0 and cfg.explored_reward == 0.0:
        return float(reward)
    out = cfg.env_reward_weight * float(reward)
    if cfg.path_reward_per_m:
        out -= cfg.path_reward_per_m * (
            float(info.get("path_length_m") or 0.0) - float(prev_info.get("path_length_m") or 0.0)
        )
    if cfg.explored_reward:
        out += cfg.explored_reward * (
            float(info.get("explored_ratio") or 0.0) - float(prev_info.get("explored_ratio") or 0.0)
        )
    return out


def collect_demonstrations(
    learner: DQNLearner,
    env: Any,
    config: DQNConfig,
    seed: int,
    state: TrainState,
    log: Callable[[dict], None],
) -> None:
    """Fill ``learner.demos`` with ``config.pretrain_demos`` transitions of the greedy nearest-frontier
    teacher (``learner.teacher``), n-step and reward-shaped like the online transitions. Demonstration
    episodes use their own seeds (``episode_seed(seed, -1 - i)``), never an online episode's."""
    if learner.demos is None:
        learner.demos = learner.build_demo_buffer(config.pretrain_demos)
    nstep = NStepAccumulator(config.n_step, config.gamma)
    ep = 0
    while state.demo_steps < config.pretrain_demos:
        obs, info = env.reset(seed=episode_seed(seed, -1 - ep))
        cloud = learner.encode(obs, env)
        n, ret, t0 = 0, 0.0, time.perf_counter()
        while learner.n_actions(cloud) > 0:
            a = learner.teacher(cloud)
            prev = info
            obs, reward, term, trunc, info = env.step(learner.env_action(cloud, a))
            next_cloud = learner.encode(obs, env)
            state.demo_steps += 1
            n += 1
            ret += float(reward)
            r = shaped_reward(reward, prev, info, config)
            over = (
                term
                or trunc
                or learner.n_actions(next_cloud) == 0
                or state.demo_steps >= config.pretrain_demos
            )
            for c, act_i, g, nc, te, disc in nstep.push(cloud, a, r, next_cloud, bool(term), over):
                learner.store(c, act_i, g, nc, te, disc, demo=True)
            if over:
                break
            cloud = next_cloud
        log(
            {
                "kind": "demo_episode",
                "episode": ep,
                "demo_steps": state.demo_steps,
                "decisions": n,
                "return": ret,
                "steps_per_s": n / max(time.perf_counter() - t0, 1e-9),
                **{k: _num(info.get(k)) for k in ("explored_ratio", "path_length_m")},
            }
        )
        ep += 1


def pretrain(learner: DQNLearner, config: DQNConfig, log: Callable[[dict], None]) -> None:
    """DQfD pretraining: ``pretrain_updates`` batched updates on demonstrations only, loss =
    TD (Eq. 7-8) + ``margin_weight * J_E``; the target net follows every ``pretrain_target_every``."""
    t0 = time.perf_counter()
    losses, margins = [], []
    for u in range(config.pretrain_updates):
        loss, _ = learner.update_once(config.batch_size, demos_only=True)
        losses.append(loss)
        if learner.last_margin_loss is not None:
            margins.append(learner.last_margin_loss)
        if (u + 1) % config.pretrain_target_every == 0:
            learner.sync_target()
        if (u + 1) % config.log_every == 0 or u + 1 == config.pretrain_updates:
            log(
                {
                    "kind": "pretrain",
                    "update": u + 1,
                    "loss": float(np.mean(losses)),
                    "margin_loss": float(np.mean(margins)) if margins else None,
                    "updates_per_s": (u + 1) / max(time.perf_counter() - t0, 1e-9),
                }
            )
            losses, margins = [], []
    learner.sync_target()


def train(
    env_factory: Callable[[], Any],
    out_dir: str | Path,
    *,
    net_config: NetConfig,
    config: DQNConfig,
    seed: int = 0,
    device: str = "cpu",
    resume: bool = False,
    run_info: dict | None = None,
    stop_at_step: int | None = None,
    progress: Callable[[dict], None] | None = None,
    learner_cls: type[DQNLearner] = DQNLearner,
    init_weights: str | Path | None = None,
) -> dict:
    """Train a double-DQN frontier policy on the environments ``env_factory()`` builds.

    ``out_dir`` receives ``config.json`` (resolved net / DQN config, seed, git revision, ``run_info``),
    ``metrics.jsonl`` (one JSON object per line, ``"kind": "train"`` every ``log_every`` steps and
    ``"kind": "episode"`` per episode), ``checkpoints/``, the final ``dgcnn.safetensors`` + ``.json`` and
    ``learning_curve.png``. ``resume=True`` continues from the latest checkpoint (the saved configuration
    is used; ``config.total_steps`` may extend it); a run killed before its first checkpoint starts again
    from step 0 under its saved configuration. ``stop_at_step`` ends the loop abruptly at that step,
    without a checkpoint (tests use it to simulate a killed run). ``learner_cls`` is a
    :class:`DQNLearner` subclass for another network / action set (its ``weights_file`` replaces
    ``dgcnn.safetensors``). ``init_weights`` (a new run only) starts the online and target networks from
    saved weights of the same architecture (e.g. the shipped policy), so training can continue when a run
    folder with its replay buffer is gone; the replay buffer then starts empty. Returns a summary dict.
    """
    if init_weights is not None and resume:
        raise ConfigError("init_weights starts a new run; it cannot be combined with resume")
    init_state = None
    if init_weights is not None:  # checked before anything is written, so a bad file leaves no run behind
        probe = learner_cls(net_config, config.validate(), seed=seed, device=resolve_device(device))
        loaded = probe.load_weights(init_weights)
        init_state = loaded.state_dict()
        try:
            probe.q.load_state_dict(init_state)
        except RuntimeError as exc:
            theirs, ours = getattr(loaded, "config", None), getattr(probe.q, "config", None)
            if dataclasses.is_dataclass(theirs) and type(theirs) is type(ours):
                diff = [
                    f"{f.name}={getattr(theirs, f.name)!r} (this run: {getattr(ours, f.name)!r})"
                    for f in dataclasses.fields(theirs)
                    if getattr(theirs, f.name) != getattr(ours, f.name)
                ]
                why = "their network differs: " + ", ".join(diff)
            else:
                why = str(exc).splitlines()[0]
            msg = f"{init_weights}: weights do not fit this run's network ({why})"
            raise CheckpointError(msg) from None
        for field_name, preset in (("tour_commit_m", "ctour"), ("tour_split_m", "stour")):
            theirs = getattr(getattr(loaded, "config", None), field_name, 0.0)
            ours = getattr(net_config, field_name, 0.0)
            if theirs != ours:  # same shapes, another tour channel: the start would read inputs it never saw
                raise CheckpointError(
                    f"{init_weights}: their tour channel is another tour's ({field_name}={theirs!r}; "
                    f"this run: {ours!r}); start from them with the net config that matches (--config "
                    f"{preset} has {field_name}={getattr(NET_CONFIGS[preset], field_name)!r})"
                )
    run = Path(out_dir)
    cfg_path = run / "config.json"
    restart = False
    if resume:
        saved = read_run_config(run)
        if saved.get("algo", "dgcnn") != learner_cls.algo:
            raise CheckpointError(
                f"--resume: {run} was trained with --algo {saved.get('algo', 'dgcnn')}, "
                f"not {learner_cls.algo}"
            )
        net_config = learner_cls.net_config_from_dict(saved["net_config"])
        config = dataclasses.replace(DQNConfig.from_dict(saved["dqn_config"]), total_steps=config.total_steps)
        seed = int(saved["seed"])
        if not (run / "checkpoints" / "latest.json").exists():
            if saved.get("init_weights"):  # its start weights are not in the run folder
                raise CheckpointError(
                    f"--resume: {run} has no checkpoint yet (no checkpoints/latest.json) and started from "
                    f"{saved['init_weights']}: delete the folder and start it again with --init-weights"
                )
            # killed before its first checkpoint: start it again from step 0 under its saved config (the
            # same seed gives the same run as one never killed)
            restart = True
    elif cfg_path.exists():
        raise ConfigError(f"{run} already holds a run (config.json); use --resume or a new --out")
    env = env_factory()  # a bad map or env setting fails here, before a fresh run folder is written
    if not resume:
        from frontier4d.eval.records import output_folder

        output_folder(run, "run folder")  # a path that cannot be a folder is one clear error
        meta = {
            "net_config": net_config.to_dict(),
            "dqn_config": dataclasses.asdict(config.validate()),
            "seed": seed,
            "device": device,
            "git_revision": git_revision(),
            "algo": learner_cls.algo,
            "init_weights": None if init_weights is None else str(init_weights),
            **(run_info or {}),
        }
        _atomic_write_text(cfg_path, json.dumps(meta, indent=2))
    config = config.validate()
    dev = resolve_device(device)
    prev = (torch.are_deterministic_algorithms_enabled(), torch.get_num_threads())
    if config.deterministic:
        torch.use_deterministic_algorithms(True)
        if dev.type == "cpu":
            torch.set_num_threads(1)
    try:
        return _train_loop(
            env,
            run,
            net_config,
            config,
            seed,
            dev,
            resume and not restart,
            stop_at_step,
            progress,
            learner_cls,
            init_state,
        )
    finally:
        torch.use_deterministic_algorithms(prev[0])
        torch.set_num_threads(prev[1])


_RUN_KEYS = ("net_config", "dqn_config", "seed")


def read_run_config(run: Path) -> dict:
    """``run/config.json`` of a training run for ``--resume``; CheckpointError naming what is wrong."""
    path = run / "config.json"
    if run.exists() and not run.is_dir():
        raise CheckpointError(f"--resume: {run} is a file, not a training run folder")
    if not path.is_file():
        raise CheckpointError(f"--resume: {run} is not a training run (no config.json)")
    try:
        saved = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"--resume: {path} is unreadable ({_file_problem(path, exc)})") from exc
    if not isinstance(saved, dict):
        raise CheckpointError(f"--resume: {path} is not a training run config (expected a JSON object)")
    missing = [k for k in _RUN_KEYS if k not in saved]
    if missing:
        raise CheckpointError(f"--resume: {path} is not a training run config (no {', '.join(missing)})")
    maps = saved.get("maps")
    if maps is not None and not (isinstance(maps, list) and all(isinstance(m, str) for m in maps)):
        raise CheckpointError(f"--resume: {path}: 'maps' must be a list of map specs")
    return saved


def resume_metrics(path: Path, offset: int) -> None:
    """Make ``path`` (a run's ``metrics.jsonl``) continue where a checkpoint recorded it ``offset`` bytes
    long: the lines written after the checkpoint are cut. It is never extended (``truncate`` past the end
    pads with NUL bytes): a file shorter than recorded (emptied or edited by hand) is kept as it is, with a
    Frontier4DWarning, and the resumed run appends to it from a line start."""
    size = path.stat().st_size if path.exists() else 0
    if size > offset:
        with open(path, "r+b") as fh:
            fh.truncate(offset)
    elif size < offset:
        what = "is missing" if not path.exists() else f"holds {size} bytes"
        warnings.warn(
            f"{path} {what}, less than the {offset} bytes the checkpoint recorded (lines were removed or "
            "the file replaced): the resumed run appends its lines to what is left",
            Frontier4DWarning,
            stacklevel=3,
        )
        if size:
            with open(path, "rb") as fh:
                fh.seek(-1, os.SEEK_END)
                torn = fh.read(1) != b"\n"
            if torn:  # a torn last line: the next record starts on a line of its own
                with open(path, "ab") as fh:
                    fh.write(b"\n")


def _train_loop(
    env: Any,
    run: Path,
    net_config: NetConfig,
    config: DQNConfig,
    seed: int,
    dev: torch.device,
    resume: bool,
    stop_at_step: int | None,
    progress: Callable[[dict], None] | None,
    learner_cls: type[DQNLearner] = DQNLearner,
    init_state: dict | None = None,
) -> dict:
    random.seed(seed)
    learner = learner_cls(net_config, config, seed=seed, device=dev)
    if init_state is not None:
        learner.q.load_state_dict(init_state)
        learner.target.load_state_dict(learner.q.state_dict())
    metrics_path = run / "metrics.jsonl"
    state = TrainState()
    if resume:
        state = load_checkpoint(run, learner)
        resume_metrics(metrics_path, state.metrics_bytes)
    elif metrics_path.exists():
        metrics_path.unlink()

    if config.pretrain_demos > 0 and not state.pretrained:
        # DQfD warm start (its records go to pretrain.jsonl; metrics.jsonl stays online-only)
        with open(run / "pretrain.jsonl", "w") as pfile:

            def plog(rec: dict) -> None:
                pfile.write(json.dumps(rec) + "\n")
                pfile.flush()
                if progress is not None:
                    progress(rec)

            collect_demonstrations(learner, env, config, seed, state, plog)
            pretrain(learner, config, plog)
        state.pretrained = True
        state.metrics_bytes = metrics_path.stat().st_size if metrics_path.exists() else 0
        save_checkpoint(run, learner, state, config.keep_checkpoints)
    nstep = NStepAccumulator(config.n_step, config.gamma)
    t_log, steps_log, updates_log = time.perf_counter(), state.env_steps, learner.updates
    t_upd = 0.0
    window = state.log_window
    losses: list[float] = list(window.get("loss", []))
    qs: list[float] = list(window.get("mean_q", []))
    margins: list[float] = list(window.get("margin_loss", []))
    killed = False
    with open(metrics_path, "a") as mfile:

        def log(rec: dict) -> None:
            mfile.write(json.dumps(rec) + "\n")
            mfile.flush()
            if progress is not None:
                progress(rec)

        while state.env_steps < config.total_steps and not killed:
            obs, info = env.reset(seed=episode_seed(seed, state.episodes))
            cloud = learner.encode(obs, env)
            ep_return, ep_learn, ep_len, term, trunc = 0.0, 0.0, 0, False, False
            while learner.n_actions(cloud) > 0:
                warm = state.env_steps < config.learning_starts
                eps = 1.0 if warm else linear_epsilon(state.env_steps, config)
                a = learner.act(cloud, eps, config.prefill_teacher_prob if warm else 0.0)
                prev_info = info
                interrupt.check()  # a Ctrl-C swallowed during the last step stops the run here
                obs, reward, term, trunc, info = env.step(learner.env_action(cloud, a))
                next_cloud = learner.encode(obs, env)
                state.env_steps += 1
                ep_return += float(reward)
                r_learn = shaped_reward(reward, prev_info, info, config)
                ep_learn += r_learn
                ep_len += 1
                over = (
                    term
                    or trunc
                    or learner.n_actions(next_cloud) == 0
                    or state.env_steps >= config.total_steps
                )
                for c, act_i, g, nc, te, disc in nstep.push(cloud, a, r_learn, next_cloud, bool(term), over):
                    learner.store(c, act_i, g, nc, te, disc)
                if state.env_steps >= config.learning_starts and len(learner.buffer) > 0:
                    t0 = time.perf_counter()
                    loss, mq, _ = learner.train_step()
                    t_upd += time.perf_counter() - t0
                    losses.append(loss)
                    qs.append(mq)
                    if learner.last_margin_loss is not None:
                        margins.append(learner.last_margin_loss)
                if state.env_steps % config.target_update_steps == 0:
                    learner.sync_target()
                if state.env_steps % config.log_every == 0:
                    now = time.perf_counter()
                    dt = max(now - t_log, 1e-9)
                    log(
                        {
                            "kind": "train",
                            "step": state.env_steps,
                            "updates": learner.updates,
                            "loss": float(np.mean(losses)) if losses else None,
                            "mean_q": float(np.mean(qs)) if qs else None,
                            "margin_loss": float(np.mean(margins)) if margins else None,
                            "epsilon": eps,
                            "buffer": len(learner.buffer),
                            "mean_points": learner.buffer.mean_points(),
                            "env_steps_per_s": (state.env_steps - steps_log) / dt,
                            "updates_per_s": ((learner.updates - updates_log) / t_upd) if t_upd else None,
                        }
                    )
                    t_log, steps_log, updates_log, t_upd = now, state.env_steps, learner.updates, 0.0
                    losses, qs, margins = [], [], []
                if stop_at_step is not None and state.env_steps >= stop_at_step:
                    killed = True
                    break
                if over:
                    break
                cloud = next_cloud
            if killed:
                break
            log(
                {
                    "kind": "episode",
                    "step": state.env_steps,
                    "episode": state.episodes,
                    "return": ep_return,
                    "learner_return": ep_learn,
                    "decisions": ep_len,
                    "terminated": bool(term),
                    "truncated": bool(trunc),
                    **{k: _num(info.get(k)) for k in ("explored_ratio", "path_length_m", "collisions")},
                }
            )
            state.episodes += 1
            done = state.env_steps >= config.total_steps
            if done or state.env_steps - state.last_checkpoint_step >= config.checkpoint_every:
                state.last_checkpoint_step = state.env_steps
                mfile.flush()
                state.metrics_bytes = metrics_path.stat().st_size
                state.log_window = {"loss": losses, "mean_q": qs, "margin_loss": margins}
                save_checkpoint(run, learner, state, config.keep_checkpoints)
    if hasattr(env, "close"):
        env.close()
    if not killed:
        learner.save_weights(run / learner.weights_file)
        try:
            from frontier4d.viz.training import plot_learning_curve

            plot_learning_curve(metrics_path, run / "learning_curve.png")
        except ImportError:  # matplotlib missing: the metrics file is still there
            pass
        except (OSError, ValueError) as exc:  # the run and its weights are saved: no figure is no error
            warnings.warn(
                f"{run / 'learning_curve.png'} was not drawn ({exc}); the run finished and its metrics "
                f"are in {metrics_path}",
                Frontier4DWarning,
                stacklevel=2,
            )
    return {
        "env_steps": state.env_steps,
        "episodes": state.episodes,
        "updates": learner.updates,
        "killed": killed,
        "run": str(run),
    }


def _num(v: Any) -> float | None:
    if v is None:
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None
