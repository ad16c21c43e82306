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
reset with its own seed from ``SeedSequence([seed, 0, episode])``) and written atomically: a new folder
``checkpoints/step_XXXXXXXX`` is written under a temporary name and renamed, then ``latest.json`` is
replaced. It holds weights (safetensors), the Adam state (torch.save of tensors, read back with
``weights_only=True``), the replay buffer (npz, no pickle), the python / numpy / torch RNG states and
the counters.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from frontier4d.config import check_fields
from frontier4d.errors import ConfigError
from frontier4d.learning.replay import ReplayBuffer, Sample, StateReplay, StateSample
from frontier4d.nets import (
    CompactCloud,
    FrontierQNet,
    NetConfig,
    collate,
    obs_action,
    segment_argmax,
)
from frontier4d.nets.kernels import segment_max
from frontier4d.nets.weights import load_policy_weights, save_policy_weights
from frontier4d.policies.dgcnn import cloud_and_mask, masked_scores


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
        A net with a ``NetConfig.tour_channel`` also reads its tour channel off ``env``, the environment
        that gave ``obs``, and a net with ``NetConfig.action_mask`` the frontier rows the dead-end rules
        keep (:func:`frontier4d.policies.dgcnn.decision_inputs`): ``CompactCloud.allowed``, which acting
        and the bootstrap of the next state respect (None when the rules keep none of the compact rows:
        then every row, as the ``dgcnn`` policy does)."""
        cfg = self.net_config
        if not (getattr(cfg, "tour_feature", False) or getattr(cfg, "masks_dead_ends", False)):
            return self.q.cloud_from_obs(obs)
        if env is None:
            raise ConfigError(
                "a net with the tour channel (NetConfig.tour_channel) or the dead-end mask "
                "(NetConfig.action_mask) needs encode(obs, env)"
            )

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
